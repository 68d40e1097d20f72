//! The pinhole camera.

use crate::CoreError;
use nalgebra::{Point3, Vector3};

/// A pinhole camera: focal length `f` in pixels, principal point `(u0, v0)` in pixels, and
/// optionally the image size used for visibility tests.
///
/// Feature states use pixel coordinates **relative to the principal point**:
/// `X = f x / z`, `Y = f y / z` for a camera-frame point `(x, y, z)` (math §0.1, §1.1).
/// Raw image coordinates are `(X + u0, Y + v0)`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Camera {
    focal_px: f64,
    principal_point: (f64, f64),
    image_size: Option<(f64, f64)>,
}

impl Camera {
    /// A camera of focal length `focal_px` (pixels) with its principal point at the origin of
    /// the pixel frame and no image bounds.
    ///
    /// # Errors
    /// [`CoreError::InvalidParameter`] if `focal_px` is not finite and positive.
    pub fn new(focal_px: f64) -> Result<Self, CoreError> {
        if !(focal_px.is_finite() && focal_px > 0.0) {
            return Err(CoreError::InvalidParameter {
                what: "focal length f (px)",
                value: focal_px,
                requirement: "must be finite and positive",
            });
        }
        Ok(Camera {
            focal_px,
            principal_point: (0.0, 0.0),
            image_size: None,
        })
    }

    /// Sets the principal point `(u0, v0)` in raw pixels.
    ///
    /// # Errors
    /// [`CoreError::NonFinite`] if a coordinate is not finite.
    pub fn with_principal_point(mut self, u0: f64, v0: f64) -> Result<Self, CoreError> {
        CoreError::check_finite("principal point", &[u0, v0])?;
        self.principal_point = (u0, v0);
        Ok(self)
    }

    /// Sets the image size `(width, height)` in pixels, used by [`Camera::is_visible`].
    ///
    /// # Errors
    /// [`CoreError::InvalidParameter`] if a size is not finite and positive.
    pub fn with_image_size(mut self, width: f64, height: f64) -> Result<Self, CoreError> {
        for (what, v) in [("image width (px)", width), ("image height (px)", height)] {
            if !(v.is_finite() && v > 0.0) {
                return Err(CoreError::InvalidParameter {
                    what,
                    value: v,
                    requirement: "must be finite and positive",
                });
            }
        }
        self.image_size = Some((width, height));
        Ok(self)
    }

    /// Focal length `f`, pixels.
    pub fn focal_px(&self) -> f64 {
        self.focal_px
    }

    /// Principal point `(u0, v0)`, raw pixels.
    pub fn principal_point(&self) -> (f64, f64) {
        self.principal_point
    }

    /// Image size `(width, height)`, pixels, if set.
    pub fn image_size(&self) -> Option<(f64, f64)> {
        self.image_size
    }

    /// Projects a camera-frame point to centred pixel coordinates `(X, Y) = f (x, y) / z`
    /// (math §1.1), or `None` if the point is not strictly in front of the camera.
    pub fn project(&self, p: &Point3<f64>) -> Option<(f64, f64)> {
        if p.z > 0.0 && p.coords.iter().all(|c| c.is_finite()) {
            Some((self.focal_px * p.x / p.z, self.focal_px * p.y / p.z))
        } else {
            None
        }
    }

    /// Back-projects centred pixel coordinates `(X, Y)` at depth `z` to the camera-frame
    /// point `(X z / f, Y z / f, z)`.
    pub fn back_project(&self, x_px: f64, y_px: f64, z: f64) -> Point3<f64> {
        let k = z / self.focal_px;
        Point3::from(Vector3::new(x_px * k, y_px * k, z))
    }

    /// Whether the camera-frame point is visible: in front of the camera and, if an image
    /// size is set, projecting inside `[0, width) x [0, height)` in raw pixels.
    pub fn is_visible(&self, p: &Point3<f64>) -> bool {
        match (self.project(p), self.image_size) {
            (None, _) => false,
            (Some(_), None) => true,
            (Some((x, y)), Some((w, h))) => {
                let (u, v) = (x + self.principal_point.0, y + self.principal_point.1);
                (0.0..w).contains(&u) && (0.0..h).contains(&v)
            }
        }
    }
}
