//! The pinhole camera.

#[allow(unused_imports)]
use crate::prelude::*;

use crate::{CoreError, Scalar};
use nalgebra::{Point3, Vector3};

/// A pinhole camera: focal length `f` in pixels, principal point `(u0, v0)` in pixels, and
/// optionally the image size used for visibility tests.
///
/// Feature states use pixel coordinates **relative to the principal point**:
/// `X = f x / z`, `Y = f y / z` for a camera-frame point `(x, y, z)` (math §0.1, §1.1).
/// Raw image coordinates are `(X + u0, Y + v0)`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Camera<T: Scalar = f64> {
    focal_px: T,
    principal_point: (T, T),
    image_size: Option<(T, T)>,
}

impl<T: Scalar> Camera<T> {
    /// A camera of focal length `focal_px` (pixels) with its principal point at the origin of
    /// the pixel frame and no image bounds.
    ///
    /// # Errors
    /// [`CoreError::InvalidParameter`] if `focal_px` is not finite and positive.
    pub fn new(focal_px: T) -> Result<Self, CoreError> {
        if !(focal_px.is_finite() && focal_px > T::zero()) {
            return Err(CoreError::InvalidParameter {
                what: "focal length f (px)",
                value: focal_px.as_f64(),
                requirement: "must be finite and positive",
            });
        }
        Ok(Camera {
            focal_px,
            principal_point: (T::zero(), T::zero()),
            image_size: None,
        })
    }

    /// Sets the principal point `(u0, v0)` in raw pixels.
    ///
    /// # Errors
    /// [`CoreError::NonFinite`] if a coordinate is not finite.
    pub fn with_principal_point(mut self, u0: T, v0: T) -> Result<Self, CoreError> {
        CoreError::check_finite("principal point", &[u0, v0])?;
        self.principal_point = (u0, v0);
        Ok(self)
    }

    /// Sets the image size `(width, height)` in pixels, used by [`Camera::is_visible`].
    ///
    /// # Errors
    /// [`CoreError::InvalidParameter`] if a size is not finite and positive.
    pub fn with_image_size(mut self, width: T, height: T) -> Result<Self, CoreError> {
        for (what, v) in [("image width (px)", width), ("image height (px)", height)] {
            if !(v.is_finite() && v > T::zero()) {
                return Err(CoreError::InvalidParameter {
                    what,
                    value: v.as_f64(),
                    requirement: "must be finite and positive",
                });
            }
        }
        self.image_size = Some((width, height));
        Ok(self)
    }

    /// Focal length `f`, pixels.
    pub fn focal_px(&self) -> T {
        self.focal_px
    }

    /// Principal point `(u0, v0)`, raw pixels.
    pub fn principal_point(&self) -> (T, T) {
        self.principal_point
    }

    /// Image size `(width, height)`, pixels, if set.
    pub fn image_size(&self) -> Option<(T, T)> {
        self.image_size
    }

    /// Projects a camera-frame point to centred pixel coordinates `(X, Y) = f (x, y) / z`
    /// (math §1.1), or `None` if the point is not strictly in front of the camera.
    pub fn project(&self, p: &Point3<T>) -> Option<(T, T)> {
        if p.z > T::zero() && p.coords.iter().all(|c| c.is_finite()) {
            Some((self.focal_px * p.x / p.z, self.focal_px * p.y / p.z))
        } else {
            None
        }
    }

    /// Back-projects centred pixel coordinates `(X, Y)` at depth `z` to the camera-frame
    /// point `(X z / f, Y z / f, z)`.
    pub fn back_project(&self, x_px: T, y_px: T, z: T) -> Point3<T> {
        let k = z / self.focal_px;
        Point3::from(Vector3::new(x_px * k, y_px * k, z))
    }

    /// Whether the camera-frame point is visible: in front of the camera and, if an image
    /// size is set, projecting inside `[0, width) x [0, height)` in raw pixels.
    pub fn is_visible(&self, p: &Point3<T>) -> bool {
        match (self.project(p), self.image_size) {
            (None, _) => false,
            (Some(_), None) => true,
            (Some((x, y)), Some((w, h))) => {
                let (u, v) = (x + self.principal_point.0, y + self.principal_point.1);
                (T::zero()..w).contains(&u) && (T::zero()..h).contains(&v)
            }
        }
    }
}

impl<T: Scalar> Camera<T> {
    /// The camera in precision `U` (each parameter rounded by [`Scalar::of`]).
    ///
    /// # Errors
    /// A focal length or image size that rounds to zero or overflows in `U`.
    pub fn cast<U: Scalar>(&self) -> Result<Camera<U>, CoreError> {
        let of = |x: T| U::of(x.as_f64());
        let mut camera = Camera::new(of(self.focal_px))?
            .with_principal_point(of(self.principal_point.0), of(self.principal_point.1))?;
        if let Some((w, h)) = self.image_size {
            camera = camera.with_image_size(of(w), of(h))?;
        }
        Ok(camera)
    }
}

/// Where a point of a feature's state falls in the image: the test behind a point feature's
/// [`Feature::out_of_view`](crate::Feature::out_of_view), for cameras whose image is not the
/// rectangle of an ideal [`Camera`].
///
/// A point's state is `(X, Y)`, pixels of the ideal camera relative to its principal point
/// (`X = f x / z`, `Y = f y / z`, math §1.1). The ideal camera's image is the rectangle
/// `X + u0 ∈ [0, width)`, `Y + v0 ∈ [0, height)`, which the point features test themselves.
/// A calibrated camera with lens distortion (`vislink-camera`'s `CalibratedCamera`) maps the
/// point through its lens to raw pixels first and tests those (math §14): that camera is an
/// `ImageView`, handed to a point feature by its `with_view` constructor.
pub trait ImageView<T: Scalar = f64>: Send + Sync + core::fmt::Debug {
    /// `None` if the point of state `(X, Y)` is in view; otherwise the coordinate that leaves
    /// the image: `0` for `X` (raw `u` outside, or the point not imaged at all), `1` for `Y`
    /// (only raw `v` outside).
    fn leaves(&self, x: T, y: T) -> Option<usize>;
}

impl<T: Scalar> ImageView<T> for Camera<T> {
    /// The ideal camera's rectangle; every point is in view without an image size.
    fn leaves(&self, x: T, y: T) -> Option<usize> {
        let (w, h) = self.image_size?;
        let (u0, v0) = self.principal_point;
        if !(T::zero()..w).contains(&(x + u0)) {
            Some(0)
        } else if !(T::zero()..h).contains(&(y + v0)) {
            Some(1)
        } else {
            None
        }
    }
}
