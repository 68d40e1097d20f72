//! Image points with depth (math §1; the paper's §2.1.1, eqs. 3, 4 and 13, corrected).

#[allow(unused_imports)]
use crate::prelude::*;

use crate::point::{
    JacobianCoefficients, RateCoefficients, image_of_point, interaction_rows, point_of_image,
};
use alloc::sync::Arc;
use nalgebra::{Isometry3, Point3};
use vislink_core::{
    BlockLayout, Camera, ComponentKind, CoreError, Feature, FeatureKernels, ImageView,
    ObservableFeature, PartNoun, RigidFeature, Scalar, Twist,
};

/// `n` image points with their depths: state `ψ = (X_1, Y_1, z_1, ..., X_n, Y_n, z_n)`,
/// `X_i, Y_i` in pixels relative to the principal point, `z_i` in metres (interleaved, like
/// the replay CSV). `X` and `Y` are measured; `z` is hidden.
///
/// Per point, along a camera twist `(V, Ω)` (math §1.3):
///
/// ```text
/// X_dot = −f Vx/z + X Vz/z + (X Y/f) Ωx − (f + X²/f) Ωy + Y Ωz
/// Y_dot = −f Vy/z + Y Vz/z + (f + Y²/f) Ωx − (X Y/f) Ωy − X Ωz
/// z_dot = −Vz − (z Y/f) Ωx + (z X/f) Ωy
/// ```
///
/// The points are decoupled: the rate Jacobian is block-diagonal with 3×3 blocks
/// ([`BlockLayout::Uniform`]`(3)`), given analytically.
///
/// Generic over the scalar `T` of its states, `f64` by default (`Points::new` of a
/// `Camera<f32>` is an `f32` feature). `f32` pays in accuracy: over the 200 periods of a
/// 20 s blackout of 8 points (`N = 10`), 4.6e-4 px from the exact world with RK4 and
/// 1.5e-2 px with the exact solver, against 1e-9 px and 1.5e-11 px in `f64`.
///
/// ```
/// use vislink_core::{Camera, Feature, Twist};
/// use vislink_features::Points;
///
/// let points = Points::new(Camera::new(800.0)?, 1);
/// // A point on the optical axis, 2 m ahead; the camera moves forward at 1 m/s.
/// let mut rate = [0.0; 3];
/// points.rate(&[0.0, 0.0, 2.0], &Twist::from_array([0.0, 0.0, 1.0, 0.0, 0.0, 0.0]), &mut rate)?;
/// assert_eq!(rate, [0.0, 0.0, -1.0]);
/// # Ok::<(), vislink_core::CoreError>(())
/// ```
#[derive(Debug, Clone, PartialEq)]
pub struct Points<T: Scalar = f64> {
    sight: PointSight<T>,
}

/// What every point layout ([`Points`], the batch layouts) knows of its camera and its
/// points: the focal length and its inverse, the number of points and where the image is.
#[derive(Debug, Clone)]
pub(crate) struct PointSight<T: Scalar> {
    /// Focal length `f`, pixels.
    pub(crate) focal_px: T,
    /// `1/f`, so that a rate evaluation multiplies instead of dividing.
    pub(crate) inverse_focal: T,
    /// Number of points.
    pub(crate) count: usize,
    /// `(u0, v0, width, height)` when the camera has an image size (and no `view`).
    pub(crate) bounds: Option<[T; 4]>,
    /// The image of a camera that is not the ideal rectangle (`with_view`).
    pub(crate) view: Option<Arc<dyn ImageView<T>>>,
}

/// Equal parameters, and the same [`ImageView`] object (or none).
impl<T: Scalar> PartialEq for PointSight<T> {
    fn eq(&self, other: &Self) -> bool {
        let same_view = match (&self.view, &other.view) {
            (None, None) => true,
            (Some(a), Some(b)) => Arc::ptr_eq(a, b),
            _ => false,
        };
        self.focal_px == other.focal_px
            && self.count == other.count
            && self.bounds == other.bounds
            && same_view
    }
}

impl<T: Scalar> PointSight<T> {
    /// `count` points seen by `camera`, in view inside its image rectangle if it has one.
    pub(crate) fn new(camera: Camera<T>, count: usize) -> Self {
        let (u0, v0) = camera.principal_point();
        PointSight {
            focal_px: camera.focal_px(),
            inverse_focal: T::one() / camera.focal_px(),
            count,
            bounds: camera.image_size().map(|(w, h)| [u0, v0, w, h]),
            view: None,
        }
    }

    /// The same points in view where `view` says so (the camera's image size unused).
    pub(crate) fn with_view(self, view: Arc<dyn ImageView<T>>) -> Self {
        PointSight {
            bounds: None,
            view: Some(view),
            ..self
        }
    }
}

impl<T: Scalar> Points<T> {
    /// `count` points seen by `camera`. Only its focal length matters to the rates; if the
    /// camera has an image size, [`Feature::out_of_view`] reports points that project
    /// outside `[0, width) × [0, height)` (raw pixels, `X + u0`, `Y + v0`).
    pub fn new(camera: Camera<T>, count: usize) -> Self {
        Points {
            sight: PointSight::new(camera, count),
        }
    }

    /// `count` points seen by `camera` (its focal length), in view where `view` says so:
    /// [`Feature::out_of_view`] reports the first point whose state `(X, Y)`
    /// [`ImageView::leaves`] the image. This is how a calibrated camera's lens and raw image
    /// bounds enter (math §14.5); the camera's own image size, if any, is not used.
    pub fn with_view(camera: Camera<T>, count: usize, view: Arc<dyn ImageView<T>>) -> Self {
        Points {
            sight: PointSight::new(camera, count).with_view(view),
        }
    }

    /// Number of points.
    pub fn count(&self) -> usize {
        self.sight.count
    }

    /// Focal length `f`, pixels.
    pub fn focal_px(&self) -> T {
        self.sight.focal_px
    }

    /// The state of camera-frame points: `(f x/z, f y/z, z)` each.
    ///
    /// # Errors
    /// A wrong output length, or a point not strictly in front of the camera.
    pub fn state_from_points(&self, points: &[Point3<T>], out: &mut [T]) -> Result<(), CoreError> {
        if points.len() != self.sight.count {
            return Err(CoreError::DimensionMismatch {
                what: "camera-frame points",
                expected: self.sight.count,
                got: points.len(),
            });
        }
        CoreError::check_len("state", 3 * self.sight.count, out)?;
        for (i, (p, s)) in points.iter().zip(out.chunks_exact_mut(3)).enumerate() {
            if p.z.is_nan() || p.z <= T::zero() {
                return Err(CoreError::NonPositiveDepth {
                    index: i,
                    depth: p.z.as_f64(),
                });
            }
            s.copy_from_slice(&image_of_point(self.sight.focal_px, p));
        }
        Ok(())
    }

    /// The camera-frame point `(X z/f, Y z/f, z)` of point `index` of `state`.
    pub fn point(&self, state: &[T], index: usize) -> Point3<T> {
        let s = &state[3 * index..3 * index + 3];
        point_of_image(self.sight.focal_px, s[0], s[1], s[2])
    }

    /// Point `index`, `(X, Y, z)` in `s`, moved rigidly by `inverse` (`p_new = inverse p`,
    /// math §1.1 both ways), its depth checked before and after the move.
    fn moved(&self, index: usize, inverse: &Isometry3<T>, s: &[T]) -> Result<[T; 3], CoreError> {
        Self::check_depth(index, s[2])?;
        let p = inverse * point_of_image(self.sight.focal_px, s[0], s[1], s[2]);
        Self::check_depth(index, p.z)?;
        Ok(image_of_point(self.sight.focal_px, &p))
    }

    fn check_depth(index: usize, z: T) -> Result<(), CoreError> {
        if z > T::zero() {
            Ok(())
        } else if z.is_nan() {
            Err(CoreError::NonFinite {
                what: "state",
                index: 3 * index + 2,
                value: z.as_f64(),
            })
        } else {
            Err(CoreError::NonPositiveDepth {
                index,
                depth: z.as_f64(),
            })
        }
    }
}

/// The rates of points held as `(X, Y, z)` triples (equal lengths).
#[inline(always)]
fn rate_interleaved<T: Scalar, const PLANAR: bool>(
    c: RateCoefficients<T>,
    state: &[T],
    out: &mut [T],
) {
    for (s, o) in state.chunks_exact(3).zip(out.chunks_exact_mut(3)) {
        let [x_dot, y_dot, z_dot] = c.rate::<PLANAR>(s[0], s[1], s[2]);
        o[0] = x_dot;
        o[1] = y_dot;
        o[2] = z_dot;
    }
}

impl<T: Scalar> Points<T> {
    /// The rates of the points `first ..` held in `state` (equal lengths, checked by the
    /// callers), with the domain check in its own pass so that the rate loop has no branch.
    fn rate_points(
        &self,
        first: usize,
        state: &[T],
        twist: &Twist<T>,
        out: &mut [T],
    ) -> Result<(), CoreError> {
        // Branch-free: the depths are looked at again only if one is bad.
        let valid = state
            .chunks_exact(3)
            .fold(true, |ok, s| ok & (s[2] > T::zero()));
        if !valid
            && let Some(i) = state
                .chunks_exact(3)
                .position(|s| s[2] <= T::zero() || s[2].is_nan())
        {
            return Self::check_depth(first + i, state[3 * i + 2]).map_err(|e| match e {
                CoreError::NonFinite { what, value, .. } => CoreError::NonFinite {
                    what,
                    index: 3 * (first + i) + 2,
                    value,
                },
                e => e,
            });
        }
        let c = RateCoefficients::new(self.sight.focal_px, self.sight.inverse_focal, twist);
        if c.planar() {
            rate_interleaved::<T, true>(c, state, out);
        } else {
            rate_interleaved::<T, false>(c, state, out);
        }
        Ok(())
    }
}

impl<T: Scalar> Feature<T> for Points<T> {
    fn part_noun(&self) -> PartNoun {
        PartNoun::new("point", "points")
    }

    fn name(&self) -> String {
        format!("points({})", self.sight.count)
    }

    fn dim(&self) -> usize {
        3 * self.sight.count
    }

    fn component_kind(&self, index: usize) -> ComponentKind {
        if index % 3 == 2 {
            ComponentKind::Hidden
        } else {
            ComponentKind::Measured
        }
    }

    fn component_name(&self, index: usize) -> String {
        let axis = ["X", "Y", "Z"][index % 3];
        format!("{axis}{}", index / 3 + 1)
    }

    fn check_state(&self, state: &[T]) -> Result<(), CoreError> {
        CoreError::check_len("state", self.dim(), state)?;
        CoreError::check_finite("state", state)?;
        for (i, s) in state.chunks_exact(3).enumerate() {
            Self::check_depth(i, s[2])?;
        }
        Ok(())
    }

    fn rate(&self, state: &[T], twist: &Twist<T>, out: &mut [T]) -> Result<(), CoreError> {
        CoreError::check_len("state", self.dim(), state)?;
        CoreError::check_len("rate output", self.dim(), out)?;
        self.rate_points(0, state, twist, out)
    }

    fn interaction(&self, state: &[T], out: &mut [T]) -> Result<(), CoreError> {
        CoreError::check_len("state", self.dim(), state)?;
        CoreError::check_len("interaction output", 6 * self.dim(), out)?;
        for (i, (s, rows)) in state
            .chunks_exact(3)
            .zip(out.chunks_exact_mut(18))
            .enumerate()
        {
            Self::check_depth(i, s[2])?;
            let [lx, ly, lz] = interaction_rows(self.sight.focal_px, s[0], s[1], s[2]);
            rows[..6].copy_from_slice(&lx);
            rows[6..12].copy_from_slice(&ly);
            rows[12..].copy_from_slice(&lz);
        }
        Ok(())
    }

    fn jacobian_layout(&self) -> BlockLayout<'_> {
        BlockLayout::Uniform(3)
    }

    /// The `X` (or `Y`) component of the first point outside the image, if the camera has
    /// an image size.
    fn out_of_view(&self, state: &[T]) -> Option<usize> {
        if let Some(view) = &self.sight.view {
            return state
                .chunks_exact(3)
                .enumerate()
                .find_map(|(i, s)| view.leaves(s[0], s[1]).map(|c| 3 * i + c));
        }
        let [u0, v0, w, h] = self.sight.bounds?;
        state.chunks_exact(3).enumerate().find_map(|(i, s)| {
            if !(T::zero()..w).contains(&(s[0] + u0)) {
                Some(3 * i)
            } else if !(T::zero()..h).contains(&(s[1] + v0)) {
                Some(3 * i + 1)
            } else {
                None
            }
        })
    }

    fn rate_jacobian_scratch(&self) -> usize {
        0
    }

    /// The analytic 3×3 blocks of math §1.3.
    fn rate_jacobian(
        &self,
        state: &[T],
        twist: &Twist<T>,
        out: &mut [T],
        _scratch: &mut [T],
    ) -> Result<(), CoreError> {
        CoreError::check_len("state", self.dim(), state)?;
        CoreError::check_len("rate Jacobian output", 9 * self.sight.count, out)?;
        let c = JacobianCoefficients::new(self.sight.focal_px, twist);
        for (i, (s, b)) in state
            .chunks_exact(3)
            .zip(out.chunks_exact_mut(9))
            .enumerate()
        {
            Self::check_depth(i, s[2])?;
            b.copy_from_slice(&c.depth_block(s[0], s[1], s[2]));
        }
        Ok(())
    }

    fn rigid(&self) -> Option<&dyn RigidFeature<T>> {
        Some(self)
    }

    fn observable(&self) -> Option<&dyn ObservableFeature<T>> {
        Some(self)
    }

    fn kernels(&self) -> Option<&dyn FeatureKernels<T>> {
        Some(self)
    }
}

impl<T: Scalar> FeatureKernels<T> for Points<T> {
    /// Points are separable one by one: chunks of 3 components.
    fn independent_block_len(&self) -> Option<usize> {
        Some(3)
    }

    fn rate_range(
        &self,
        offset: usize,
        state: &[T],
        twist: &Twist<T>,
        out: &mut [T],
    ) -> Result<(), CoreError> {
        let end = offset.saturating_add(state.len());
        if !offset.is_multiple_of(3) || !state.len().is_multiple_of(3) || end > self.dim() {
            return Err(CoreError::DimensionMismatch {
                what: "rate range (whole points inside the state)",
                expected: self.dim(),
                got: end,
            });
        }
        CoreError::check_len("rate range output", state.len(), out)?;
        self.rate_points(offset / 3, state, twist, out)
    }

    /// One pass for both checks (finiteness, depths and bounds of each point); only a
    /// state failing one of them is looked at again, by [`check_state`](Feature::check_state)
    /// and [`out_of_view`](Feature::out_of_view).
    fn check_state_in_view(&self, state: &[T]) -> Result<Option<usize>, CoreError> {
        let Some([u0, v0, w, h]) = self.sight.bounds else {
            self.check_state(state)?;
            return Ok(self.out_of_view(state));
        };
        CoreError::check_len("state", self.dim(), state)?;
        let (valid, in_view) = state.chunks_exact(3).fold((true, true), |(ok, seen), s| {
            let finite = s[0].is_finite() & s[1].is_finite() & s[2].is_finite();
            let (u, v) = (s[0] + u0, s[1] + v0);
            (
                ok & finite & (s[2] > T::zero()),
                seen & (u >= T::zero()) & (u < w) & (v >= T::zero()) & (v < h),
            )
        });
        if !valid {
            self.check_state(state)?;
        }
        Ok(if in_view {
            None
        } else {
            self.out_of_view(state)
        })
    }
}

impl<T: Scalar> RigidFeature<T> for Points<T> {
    /// Moves every point rigidly: `p_new = motion⁻¹ p_old`, then reprojects.
    fn displace(&self, state: &mut [T], motion: &Isometry3<T>) -> Result<(), CoreError> {
        CoreError::check_len("state", self.dim(), state)?;
        let inverse = motion.inverse();
        for (i, s) in state.chunks_exact_mut(3).enumerate() {
            let moved = self.moved(i, &inverse, s)?;
            s.copy_from_slice(&moved);
        }
        Ok(())
    }

    /// [`displace`](RigidFeature::displace) reading `state` and writing `out` in one pass (the
    /// same operations, the same checks in the same order).
    fn displace_from(
        &self,
        state: &[T],
        out: &mut [T],
        motion: &Isometry3<T>,
    ) -> Result<(), CoreError> {
        CoreError::check_len("state", self.dim(), state)?;
        CoreError::check_len("displaced state", self.dim(), out)?;
        let inverse = motion.inverse();
        for (i, (s, o)) in state
            .chunks_exact(3)
            .zip(out.chunks_exact_mut(3))
            .enumerate()
        {
            o.copy_from_slice(&self.moved(i, &inverse, s)?);
        }
        Ok(())
    }
}

impl<T: Scalar> ObservableFeature<T> for Points<T> {
    fn observe(&self, points: &[Point3<T>], state: &mut [T]) -> Result<(), CoreError> {
        self.state_from_points(points, state)
    }
}
