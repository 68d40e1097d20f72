//! Image points in a struct-of-arrays layout, for large point sets (dense depth images):
//! the block layout and its checks ([`layout`]), the rate loops ([`rates`]), the rigid moves
//! ([`moves`]), the thread-pool glue ([`pool`]), and the [`PointCloud`] feature; all generic
//! over the scalar (`f64` or `f32`), with the same block layout in both.

mod layout;
mod moves;
mod point_cloud;
mod pool;
mod rates;

pub use layout::LANES;
pub use point_cloud::PointCloud;

pub(crate) use layout::{CloudLayout, check_block_range};
pub(crate) use moves::{BlockMove, displace_blocks};
pub(crate) use rates::{PointRate, lanes, rate_blocks};
