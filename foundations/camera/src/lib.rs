//! # vislink-camera
//!
//! Calibrated cameras for vislink: the raw pixels a real camera records, with its focal
//! lengths, principal point and lens distortion, turned into the undistorted image that the
//! vision/motion link is written in, and back (math §14).
//!
//! - [`Intrinsics`]: `fx, fy, u0, v0` (OpenCV's and ROS's `fx, fy, cx, cy`);
//! - the [`Lens`] trait, a plug-in point over normalized image coordinates, with a default
//!   Newton inverse ([`newton_undistort`]) and the region where the model is invertible
//!   ([`InvertibleRegion`]); the built-in models [`NoDistortion`], [`PlumbBob`] (OpenCV's
//!   and ROS's radial-tangential `k1 k2 p1 p2 k3`) and [`Equidistant`] (OpenCV's fisheye
//!   `k1 k2 k3 k4`);
//! - [`CalibratedCamera`]: projection of camera-frame points to raw pixels, raw pixels to
//!   normalized coordinates and to the feature state `(X, Y) = (fx x, fx y)`, visibility;
//! - [`CameraInfo`]: a reader of ROS camera_info YAML files;
//! - the crate's one error type, [`CameraError`].
//!
//! The numeric code is generic over the scalar: [`Scalar`], the one scalar trait of vislink
//! (`vislink_core::Scalar`, re-exported here), `f64` by default or `f32`, so that a
//! `CalibratedCamera<T>` and a `vislink_core::Feature<T>` share the same bound. The crate
//! depends on `vislink-core` for that trait only.
//!
//! ```
//! use nalgebra::Point3;
//! use vislink_camera::{CalibratedCamera, Intrinsics, PlumbBob};
//!
//! let camera: CalibratedCamera = CalibratedCamera::new(
//!     Intrinsics::new(812.4, 809.1, 331.7, 244.2)?,
//!     Box::new(PlumbBob::new(-0.28, 0.09, 0.001, -0.0005, -0.01)?),
//!     Some((640.0, 480.0)),
//! )?;
//! let (u, v) = camera.project(&Point3::new(0.1, -0.05, 1.0))?;
//! assert!(camera.is_visible(u, v));
//! let (x, y) = camera.raw_to_normalized(u, v)?;
//! assert!((x - 0.1).abs() < 1e-12 && (y + 0.05).abs() < 1e-12);
//! # Ok::<(), vislink_camera::CameraError>(())
//! ```

mod camera;
mod camera_info;
mod equidistant;
mod error;
mod fold;
mod intrinsics;
mod lens;
mod plumb_bob;

pub use camera::CalibratedCamera;
pub use camera_info::{CameraInfo, LensModel, MAX_CAMERA_INFO_BYTES};
pub use equidistant::Equidistant;
pub use error::{CameraError, RegionLimit};
pub use intrinsics::Intrinsics;
pub use lens::{
    InvertibleRegion, Lens, MAX_CHECKED_RADIUS, MAX_NEWTON_ITERATIONS, MIN_RADIAL_SLOPE,
    NoDistortion, newton_undistort, newton_undistort_counted,
};
pub use plumb_bob::PlumbBob;
pub use vislink_core::Scalar;
