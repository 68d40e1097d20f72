//! The intrinsic parameters: focal lengths and principal point (math §14.1).

use crate::CameraError;
use vislink_core::Scalar;

/// The intrinsics of a calibrated camera: focal lengths `fx, fy` and principal point
/// `(u0, v0)`, all in pixels (OpenCV's and ROS's `fx, fy, cx, cy`, the camera matrix
/// `K = [[fx, 0, u0], [0, fy, v0], [0, 0, 1]]`).
///
/// They map a distorted normalized point `(xd, yd)` to the raw pixel
/// `(u, v) = (fx xd + u0, fy yd + v0)` (math §14.1), with `u` to the right and `v` down from
/// the image's top-left corner.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Intrinsics<T: Scalar = f64> {
    fx: T,
    fy: T,
    u0: T,
    v0: T,
}

impl<T: Scalar> Intrinsics<T> {
    /// Intrinsics of focal lengths `fx, fy` and principal point `(u0, v0)`, pixels.
    ///
    /// # Errors
    /// [`CameraError::InvalidParameter`] if `fx` or `fy` is not finite and positive, or `u0`
    /// or `v0` is not finite.
    pub fn new(fx: T, fy: T, u0: T, v0: T) -> Result<Self, CameraError> {
        CameraError::check_positive("focal length fx (px)", fx.as_f64())?;
        CameraError::check_positive("focal length fy (px)", fy.as_f64())?;
        CameraError::check_finite("principal point u0 (px)", u0.as_f64())?;
        CameraError::check_finite("principal point v0 (px)", v0.as_f64())?;
        Ok(Intrinsics { fx, fy, u0, v0 })
    }

    /// Focal length along `u`, pixels.
    pub fn fx(&self) -> T {
        self.fx
    }

    /// Focal length along `v`, pixels.
    pub fn fy(&self) -> T {
        self.fy
    }

    /// Principal point `(u0, v0)`, raw pixels.
    pub fn principal_point(&self) -> (T, T) {
        (self.u0, self.v0)
    }

    /// The raw pixel `(fx xd + u0, fy yd + v0)` of the distorted normalized point `(xd, yd)`.
    pub fn to_pixel(&self, xd: T, yd: T) -> (T, T) {
        (self.fx * xd + self.u0, self.fy * yd + self.v0)
    }

    /// The distorted normalized point `((u − u0) / fx, (v − v0) / fy)` of the raw pixel `(u, v)`.
    pub fn to_normalized(&self, u: T, v: T) -> (T, T) {
        ((u - self.u0) / self.fx, (v - self.v0) / self.fy)
    }
}
