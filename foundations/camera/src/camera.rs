//! The calibrated camera: intrinsics, a lens and an image (math §14).

use crate::error::RegionLimit;
use crate::fold::first_fold;
use crate::lens::{InvertibleRegion, Lens, MAX_CHECKED_RADIUS};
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
/// refused with [`CameraError::OutsideRegion`]. A calibration whose distortion folds inside
/// the image is refused when the camera is made ([`CameraError::FoldsInImage`]), and so is
/// any lens whose distortion is not one-to-one over the region the camera would use
/// ([`CameraError::NotOneToOne`]). Every result is finite or an error
/// ([`CameraError::NotFinite`]).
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
    /// [`CameraError::InvalidParameter`] if a size is not finite and positive;
    /// [`CameraError::FoldsInImage`] if an image corner lies beyond the lens's fold (the
    /// calibration is not one-to-one over the image); [`CameraError::NotOneToOne`] if the
    /// distortion folds inside the region the camera would use (a user's lens whose region
    /// claims too much); the error of the lens's [`Lens::undistort`] if an image corner
    /// inside its region cannot be undistorted.
    pub fn new(
        intrinsics: Intrinsics<T>,
        lens: Box<dyn Lens<T>>,
        image_size: Option<(T, T)>,
    ) -> Result<Self, CameraError> {
        let mut region = lens.region();
        if let Some((width, height)) = image_size {
            CameraError::check_positive("image width (px)", width.as_f64())?;
            CameraError::check_positive("image height (px)", height.as_f64())?;
            if let Some(corners) = corner_region(&intrinsics, lens.as_ref(), width, height)?
                && corners.radius < region.radius
            {
                region = corners;
            }
        }
        check_one_to_one(lens.as_ref(), &region)?;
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
        let name = self.lens.name();
        let (xd, yd) = finite("distorting the normalized point", name, (x, y), (xd, yd))?;
        let pixel = self.intrinsics.to_pixel(xd, yd);
        finite("the raw pixel of the normalized point", name, (x, y), pixel)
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
        let name = self.lens.name();
        let (xd, yd) = self.intrinsics.to_normalized(u, v);
        let (xd, yd) = finite("normalizing the raw pixel", name, (u, v), (xd, yd))?;
        let (x, y) = self.lens.undistort(xd, yd)?;
        let (x, y) = finite("undistorting the raw pixel", name, (u, v), (x, y))?;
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
        finite(
            "the feature state of the raw pixel",
            self.lens.name(),
            (u, v),
            (f * x, f * y),
        )
    }

    /// The raw pixel of the feature state `(X, Y)`: the normalized point `(X / fx, Y / fx)`
    /// distorted back into the raw image (math §14.5).
    ///
    /// # Errors
    /// Those of [`CalibratedCamera::normalized_to_raw`].
    pub fn state_to_raw(&self, state_x: T, state_y: T) -> Result<(T, T), CameraError> {
        CameraError::check_finite("feature state X (px)", state_x.as_f64())?;
        CameraError::check_finite("feature state Y (px)", state_y.as_f64())?;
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

/// The disc through the farthest image corner, or `None` if a corner lies beyond the edge of
/// the lens's domain (a fisheye's corners beyond 90°).
///
/// # Errors
/// [`CameraError::FoldsInImage`] if a corner lies beyond the lens's fold; the error of the
/// lens's [`Lens::undistort`] if a corner inside its region cannot be undistorted.
fn corner_region<T: Scalar>(
    intrinsics: &Intrinsics<T>,
    lens: &dyn Lens<T>,
    width: T,
    height: T,
) -> Result<Option<InvertibleRegion<T>>, CameraError> {
    let mut corner_radius = T::zero();
    let mut corner_distorted = T::zero();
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
            Err(CameraError::OutsideRegion { limit, .. }) => {
                let region = lens.region();
                return match limit {
                    RegionLimit::Monotonicity | RegionLimit::Fold { .. } => {
                        Err(CameraError::FoldsInImage {
                            lens: lens.name(),
                            u: u.as_f64(),
                            v: v.as_f64(),
                            limit_radius: region.radius.as_f64(),
                            limit: region.limit,
                        })
                    }
                    _ => Ok(None),
                };
            }
            Err(error) => return Err(error),
        }
    }
    Ok(Some(InvertibleRegion {
        radius: corner_radius,
        distorted_radius: corner_distorted,
        limit: RegionLimit::ImageCorners,
    }))
}

/// Checks that any lens, a user's included, is one-to-one over the region the camera uses
/// (out to [`MAX_CHECKED_RADIUS`] if it is unbounded): a positive Jacobian determinant and
/// circles whose images turn around the centre (math §14.3), with no conditioning floor (a
/// built-in lens's region already has one).
///
/// # Errors
/// [`CameraError::NotOneToOne`] naming the first point where the distortion folds.
fn check_one_to_one<T: Scalar>(
    lens: &dyn Lens<T>,
    region: &InvertibleRegion<T>,
) -> Result<(), CameraError> {
    let up_to = region.radius.as_f64().min(MAX_CHECKED_RADIUS);
    match first_fold(lens, up_to, 0.0) {
        None => Ok(()),
        Some(fold) => Err(CameraError::NotOneToOne {
            lens: lens.name(),
            x: fold.x,
            y: fold.y,
            region_radius: region.radius.as_f64(),
        }),
    }
}

/// `output` if both its values are finite.
///
/// # Errors
/// [`CameraError::NotFinite`] naming the operation, the input and the output.
pub(crate) fn finite<T: Scalar>(
    operation: &'static str,
    lens: &'static str,
    input: (T, T),
    output: (T, T),
) -> Result<(T, T), CameraError> {
    if output.0.is_finite() && output.1.is_finite() {
        Ok(output)
    } else {
        Err(CameraError::NotFinite {
            operation,
            lens,
            input_x: input.0.as_f64(),
            input_y: input.1.as_f64(),
            output_x: output.0.as_f64(),
            output_y: output.1.as_f64(),
        })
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
