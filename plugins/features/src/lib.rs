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
//! - [`PointSetMoments`]: the discrete moments of a set of points (ViSP's discrete moment
//!   objects) and their interaction matrix, from the points with their depths (math §6.5).
//! - [`PointCloud`]: many points in a struct-of-arrays layout (blocks of [`LANES`] points),
//!   whose rate loop vectorizes, for dense point sets such as a depth image; in `f64` or
//!   `f32`.
//! - [`InverseDepthCloud`]: the same layout with inverse depths `ρ = 1/z`, whose rates
//!   need no division; in `f64` or `f32`.
//!
//! One error type, [`FeatureError`], converts into [`vislink_core::CoreError`].
//!
//! With `default-features = false` the crate is `no_std` with `alloc` and holds [`Points`]
//! (in `f64` or `f32`) and [`FeatureError`]: what a controller on a microcontroller needs.
//! The other features use the standard library's math and come with the `std` feature (on
//! by default).

#![cfg_attr(not(feature = "std"), no_std)]

extern crate alloc;

/// What the standard prelude gives, from `alloc`, for the `no_std` build.
mod prelude {
    #[allow(unused_imports)]
    pub(crate) use alloc::{boxed::Box, format, string::String, vec, vec::Vec};
}

#[cfg(feature = "std")]
mod cloud;
#[cfg(feature = "std")]
pub mod ellipse;
mod error;
#[cfg(feature = "std")]
mod inverse_depth;
#[cfg(feature = "std")]
pub mod line;
#[cfg(feature = "std")]
mod lstsq;
#[cfg(feature = "std")]
pub mod moments;
#[cfg(feature = "std")]
pub mod plane;
mod point;
#[cfg(feature = "std")]
pub mod point3d;
#[cfg(feature = "std")]
mod point_moments;
mod points;

#[cfg(feature = "std")]
pub use cloud::{LANES, PointCloud};
#[cfg(feature = "std")]
pub use ellipse::{EllipseCentred, EllipsePlane, EllipseQuadric, PlanarEllipse};
pub use error::FeatureError;
#[cfg(feature = "std")]
pub use inverse_depth::InverseDepthCloud;
#[cfg(feature = "std")]
pub use line::{PlanarLine, image_line, line_interaction};
#[cfg(feature = "std")]
pub use moments::{ImageMoments, Polygon, PolygonMoments};
#[cfg(feature = "std")]
pub use plane::{Plane, PlaneDynamics, PlaneEstimate, PlaneFit};
#[cfg(feature = "std")]
pub use point_moments::PointSetMoments;
#[cfg(feature = "std")]
pub use point3d::CameraPoints;
pub use points::Points;

#[cfg(all(test, feature = "std"))]
mod tests {
    use super::*;
    use nalgebra::Point3;
    use vislink_core::{Camera, Feature, Twist, rate_from_interaction};

    /// Every point-based feature's fused `rate` equals the default one, the interaction
    /// matrix times the twist, on the states of the same camera-frame points.
    #[test]
    fn fused_rates_equal_the_interaction_times_the_twist() {
        let camera = Camera::new(800.0).unwrap();
        let points: Vec<Point3<f64>> = (0..11)
            .map(|i| {
                let i = f64::from(i);
                Point3::new(0.3 * (i * 0.7).sin(), -0.2 * (i * 1.3).cos(), 1.5 + 0.2 * i)
            })
            .collect();
        let features: Vec<Box<dyn Feature>> = vec![
            Box::new(Points::new(camera, points.len())),
            Box::new(PointCloud::new(camera, points.len())),
            Box::new(InverseDepthCloud::new(camera, points.len())),
            Box::new(CameraPoints::new(points.len())),
        ];
        let twist = Twist::from_array([0.3, -0.2, 0.5, 0.1, -0.4, 0.25]);
        for feature in features {
            let mut state = vec![0.0; feature.dim()];
            feature
                .observable()
                .unwrap()
                .observe(&points, &mut state)
                .unwrap();
            let mut fused = vec![0.0; feature.dim()];
            let mut from_l = vec![0.0; feature.dim()];
            feature.rate(&state, &twist, &mut fused).unwrap();
            rate_from_interaction(feature.as_ref(), &state, &twist, &mut from_l).unwrap();
            for (i, (a, b)) in fused.iter().zip(&from_l).enumerate() {
                assert!(
                    (a - b).abs() <= 1e-12 * b.abs().max(1.0),
                    "{} {}: {a} {b}",
                    feature.name(),
                    feature.component_name(i)
                );
            }
        }
    }
}
