//! # vislink-features
//!
//! vislink's built-in visual features, each implementing [`vislink_core::Feature`] through
//! the same public trait a user implements.
//!
//! - [`Points`]: `n` image points with their depths, state `(X_1, Y_1, z_1, ..., X_n, Y_n,
//!   z_n)` in pixels and metres (math §1; the paper's §2.1.1).
//! - [`plane`]: the planar depth model `1/z = A X + B Y + C` ([`Plane`]), its least-squares
//!   identification from points ([`PlaneFit`]) and its dynamics ([`PlaneDynamics`],
//!   math §4).
//! - [`ellipse`]: ellipses in the paper's quadric form ([`EllipseQuadric`], rates 5.2) and in
//!   ViSP's centre + centred moments form ([`EllipseCentred`]); the paper's Algorithm 1
//!   ([`PlanarEllipse`], math §5).
//! - [`line`](mod@line): image lines `(ρ, θ)` with the plane that holds them ([`PlanarLine`]).
//! - [`moments`]: exact polygon moments ([`Polygon`]), moment rates, and the paper's
//!   Algorithm 2 ([`PolygonMoments`], math §6).
//! - [`point3d`]: 3D points in the camera frame ([`CameraPoints`]).
//! - [`PointCloud`]: many points in a struct-of-arrays layout (blocks of [`LANES`] points),
//!   whose rate loop vectorizes, for dense point sets such as a depth image; in `f64` or
//!   `f32`.
//! - [`InverseDepthCloud`]: the same layout with inverse depths `ρ = 1/z`, whose rates
//!   need no division; in `f64` or `f32`.
//!
//! One error type, [`FeatureError`], converts into [`vislink_core::CoreError`].

mod cloud;
pub mod ellipse;
mod error;
mod inverse_depth;
pub mod line;
mod lstsq;
pub mod moments;
pub mod plane;
pub mod point3d;
mod points;

pub use cloud::{LANES, PointCloud};
pub use ellipse::{EllipseCentred, EllipsePlane, EllipseQuadric, PlanarEllipse};
pub use error::FeatureError;
pub use inverse_depth::InverseDepthCloud;
pub use line::{PlanarLine, image_line, line_interaction};
pub use moments::{ImageMoments, Polygon, PolygonMoments};
pub use plane::{Plane, PlaneDynamics, PlaneEstimate, PlaneFit};
pub use point3d::CameraPoints;
pub use points::Points;
