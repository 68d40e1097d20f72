//! The calibrated camera: intrinsics, a lens and an image (math §14).

use crate::error::RegionLimit;
use crate::lens::{InvertibleRegion, Lens};
use crate::{CameraError, Intrinsics};
use nalgebra::Point3;
use vislink_core::{Camera, ImageView, Scalar};

/// A calibrated camera: [`Intrinsics`], a [`Lens`] and optionally the image size.
///
/// Three kinds of image coordinates meet here (math §14.1, §14.5):
///
/// - **raw pixels** `(u, v)`: what the camera records, origin at the image's top-left corner;
/// - **normalized** `(x, y) = (X_c / Z_c, Y_c / Z_c)`: the undistorted pinhole image of a
///   camera-frame point on the plane `z = 1`;
/// - **feature state** `(X, Y) = (fx x, fx y)`: the normalized point scaled by the one focal
///   length `fx`, so pixels of the ideal pinhole camera of focal length `f = fx`
///   ([`CalibratedCamera::feature_camera`]) relative to its principal point. Every feature's
///   interaction matrix is then the ideal camera's (math §1.1) unchanged, ellipses and
///   moments included, and the noise levels and tolerances keep their pixel units. With
///   `fx = fy = f` and no distortion this is the paper's `X = f x/z, Y = f y/z`.
///
/// The camera's invertible region is the lens's, cut at the farthest image corner when the
/// image size is known and the corners are nearer (math §14.3): the calibration saw no point
/// beyond the image, so the model is not trusted there. Points and pixels outside it are
/// refused with [`CameraError::OutsideRegion`].
#[derive(Debug)]
pub struct CalibratedCamera<T: Scalar = f64> {
    intrinsics: Intrinsics<T>,
    lens: Box<dyn Lens<T>>,
    image_size: Option<(T, T)>,
    region: InvertibleRegion<T>,
}

impl<T: Scalar> CalibratedCamera<T> {
    /// A camera of these intrinsics and lens, with the image `[0, width) × [0, height)` raw
    /// pixels if `image_size = Some((width, height))`.
    ///
    /// # Errors
    /// [`CameraError::InvalidParameter`] if a size is not finite and positive; the error of
    /// the lens's [`Lens::undistort`] if an image corner inside its region cannot be
    /// undistorted.
    pub fn new(
        intrinsics: Intrinsics<T>,
        lens: Box<dyn Lens<T>>,
        image_size: Option<(T, T)>,
    ) -> Result<Self, CameraError> {
        let mut region = lens.region();
        if let Some((width, height)) = image_size {
            CameraError::check_positive("image width (px)", width.as_f64())?;
            CameraError::check_positive("image height (px)", height.as_f64())?;
            let mut corner_radius = T::zero();
            let mut corner_distorted = T::zero();
            let mut all_inside = true;
            for (u, v) in [
                (T::zero(), T::zero()),
                (width, T::zero()),
                (T::zero(), height),
                (width, height),
            ] {
                let (xd, yd) = intrinsics.to_normalized(u, v);
                match lens.undistort(xd, yd) {
                    Ok((x, y)) => {
                        corner_radius = corner_radius.max(x.hypot(y));
                        corner_distorted = corner_distorted.max(xd.hypot(yd));
                    }
                    Err(CameraError::OutsideRegion { .. }) => all_inside = false,
                    Err(error) => return Err(error),
                }
            }
            if all_inside && corner_radius < region.radius {
                region = InvertibleRegion {
                    radius: corner_radius,
                    distorted_radius: corner_distorted,
                    limit: RegionLimit::ImageCorners,
                };
            }
        }
        Ok(CalibratedCamera {
            intrinsics,
            lens,
            image_size,
            region,
        })
    }

    /// The intrinsics.
    pub fn intrinsics(&self) -> &Intrinsics<T> {
        &self.intrinsics
    }

    /// The lens.
    pub fn lens(&self) -> &dyn Lens<T> {
        self.lens.as_ref()
    }

    /// The image size `(width, height)`, pixels, if known.
    pub fn image_size(&self) -> Option<(T, T)> {
        self.image_size
    }

    /// The camera's invertible region: the lens's, cut at the farthest image corner (math
    /// §14.3).
    pub fn region(&self) -> InvertibleRegion<T> {
        self.region
    }

    fn check_region(&self, x: T, y: T, distorted_radius: T) -> Result<(), CameraError> {
        if self.region.contains(x, y) {
            Ok(())
        } else {
            Err(CameraError::OutsideRegion {
                lens: self.lens.name(),
                radius: (x.hypot(y)).as_f64(),
                distorted_radius: distorted_radius.as_f64(),
                limit_radius: self.region.radius.as_f64(),
                limit_distorted_radius: self.region.distorted_radius.as_f64(),
                limit: self.region.limit,
            })
        }
    }

    /// The raw pixel `(u, v)` of the camera-frame point `p` (metres): `(x, y) = (p.x, p.y) / p.z`,
    /// distorted by the lens, then `(fx xd + u0, fy yd + v0)` (math §14.1, §14.2).
    ///
    /// # Errors
    /// [`CameraError::NotInFront`] if `p` is not finite with `p.z > 0`;
    /// [`CameraError::OutsideRegion`] if `(x, y)` is outside [`CalibratedCamera::region`].
    pub fn project(&self, p: &Point3<T>) -> Result<(T, T), CameraError> {
        if p.z <= T::zero() || !p.iter().all(|c| c.is_finite()) {
            return Err(CameraError::NotInFront {
                x: p.x.as_f64(),
                y: p.y.as_f64(),
                z: p.z.as_f64(),
            });
        }
        self.normalized_to_raw(p.x / p.z, p.y / p.z)
    }

    /// The raw pixel of the undistorted normalized point `(x, y)`.
    ///
    /// # Errors
    /// [`CameraError::OutsideRegion`] if `(x, y)` is outside [`CalibratedCamera::region`];
    /// [`CameraError::InvalidParameter`] if it is not finite.
    pub fn normalized_to_raw(&self, x: T, y: T) -> Result<(T, T), CameraError> {
        CameraError::check_finite("normalized x", x.as_f64())?;
        CameraError::check_finite("normalized y", y.as_f64())?;
        let (xd, yd) = self.lens.distort(x, y);
        self.check_region(x, y, xd.hypot(yd))?;
        Ok(self.intrinsics.to_pixel(xd, yd))
    }

    /// The undistorted normalized point of the raw pixel `(u, v)`: `(xd, yd) = ((u − u0) / fx,
    /// (v − v0) / fy)`, then the lens's [`Lens::undistort`] (math §14.4).
    ///
    /// # Errors
    /// [`CameraError::OutsideRegion`] if the answer would leave [`CalibratedCamera::region`];
    /// the lens's other undistortion errors; [`CameraError::InvalidParameter`] if `(u, v)` is
    /// not finite.
    pub fn raw_to_normalized(&self, u: T, v: T) -> Result<(T, T), CameraError> {
        CameraError::check_finite("raw pixel u", u.as_f64())?;
        CameraError::check_finite("raw pixel v", v.as_f64())?;
        let (xd, yd) = self.intrinsics.to_normalized(u, v);
        let (x, y) = self.lens.undistort(xd, yd)?;
        self.check_region(x, y, xd.hypot(yd))?;
        Ok((x, y))
    }

    /// The feature state `(X, Y) = (fx x, fx y)` of the raw pixel `(u, v)`, where `(x, y)` is
    /// [`CalibratedCamera::raw_to_normalized`] (math §14.5).
    ///
    /// # Errors
    /// Those of [`CalibratedCamera::raw_to_normalized`].
    pub fn raw_to_state(&self, u: T, v: T) -> Result<(T, T), CameraError> {
        let (x, y) = self.raw_to_normalized(u, v)?;
        let f = self.intrinsics.fx();
        Ok((f * x, f * y))
    }

    /// The raw pixel of the feature state `(X, Y)`: the normalized point `(X / fx, Y / fx)`
    /// distorted back into the raw image (math §14.5).
    ///
    /// # Errors
    /// Those of [`CalibratedCamera::normalized_to_raw`].
    pub fn state_to_raw(&self, state_x: T, state_y: T) -> Result<(T, T), CameraError> {
        let f = self.intrinsics.fx();
        self.normalized_to_raw(state_x / f, state_y / f)
    }

    /// The ideal pinhole camera that the feature states are written in: focal length `fx`,
    /// principal point at the origin, no image size (the view is this camera's, through
    /// its [`ImageView`]). Features built on it with their `with_view` constructor and this
    /// camera as the view see the raw image through the lens (math §14.5).
    ///
    /// # Errors
    /// [`CameraError::InvalidParameter`] if the focal length is not a valid
    /// [`Camera`]'s (never for a camera built by [`CalibratedCamera::new`]).
    pub fn feature_camera(&self) -> Result<Camera<T>, CameraError> {
        Camera::new(self.intrinsics.fx()).map_err(|_| CameraError::InvalidParameter {
            what: "focal length fx (px)",
            value: self.intrinsics.fx().as_f64(),
            requirement: "must be finite and positive",
        })
    }

    /// Whether the raw pixel `(u, v)` is inside the image `[0, width) × [0, height)`; always
    /// `true` (for finite pixels) when the image size is unknown.
    pub fn is_visible(&self, u: T, v: T) -> bool {
        match self.image_size {
            None => u.is_finite() && v.is_finite(),
            Some((width, height)) => u >= T::zero() && u < width && v >= T::zero() && v < height,
        }
    }
}

/// A calibrated camera's image seen from the feature state: the point `(X, Y)` goes to raw
/// pixels through [`CalibratedCamera::state_to_raw`] and is in view when
/// [`CalibratedCamera::is_visible`]. A point outside the lens's invertible region has no
/// trusted raw pixel and is out of view (`Some(0)`), as is one whose raw `u` is outside the
/// image; `Some(1)` when only `v` is.
impl<T: Scalar> ImageView<T> for CalibratedCamera<T> {
    fn leaves(&self, x: T, y: T) -> Option<usize> {
        let Ok((u, v)) = self.state_to_raw(x, y) else {
            return Some(0);
        };
        match self.image_size {
            None => None,
            Some((width, height)) => {
                if !(u >= T::zero() && u < width) {
                    Some(0)
                } else if !(v >= T::zero() && v < height) {
                    Some(1)
                } else {
                    None
                }
            }
        }
    }
}
