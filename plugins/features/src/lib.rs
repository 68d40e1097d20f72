//! # vislink-features
//!
//! vislink's built-in visual features, each implementing [`vislink_core::Feature`] through
//! the same public trait a user implements.
//!
//! - [`Points`]: `n` image points with their depths, state `(X_1, Y_1, z_1, ..., X_n, Y_n,
//!   z_n)` in pixels and metres (MATH.md §1; the paper's §2.1.1).

mod batch;
mod points;

pub use batch::{LANES, PointCloud};
pub use points::Points;
