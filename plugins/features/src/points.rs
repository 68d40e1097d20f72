//! Image points with depth (math §1; the paper's §2.1.1, eqs. 3, 4 and 13, corrected).

#[allow(unused_imports)]
use crate::prelude::*;

use alloc::sync::Arc;
use nalgebra::{Isometry3, Point3};
use vislink_core::simd::{MulAdd, Unfused};
use vislink_core::{
    BlockLayout, Camera, ComponentKind, CoreError, Feature, FeatureKernels, ImageView, PartNoun,
    Scalar, Twist,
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
#[derive(Debug, Clone)]
pub struct Points<T: Scalar = f64> {
    focal_px: T,
    /// `1/f`, so that a rate evaluation multiplies instead of dividing.
    inverse_focal: T,
    count: usize,
    /// `(u0, v0, width, height)` when the camera has an image size (and no `view`).
    bounds: Option<[T; 4]>,
    /// The image of a camera that is not the ideal rectangle ([`Points::with_view`]).
    view: Option<Arc<dyn ImageView<T>>>,
}

/// Equal parameters, and the same [`ImageView`] object (or none).
impl<T: Scalar> PartialEq for Points<T> {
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

impl<T: Scalar> Points<T> {
    /// `count` points seen by `camera`. Only its focal length matters to the rates; if the
    /// camera has an image size, [`Feature::out_of_view`] reports points that project
    /// outside `[0, width) × [0, height)` (raw pixels, `X + u0`, `Y + v0`).
    pub fn new(camera: Camera<T>, count: usize) -> Self {
        let (u0, v0) = camera.principal_point();
        Points {
            focal_px: camera.focal_px(),
            inverse_focal: T::one() / camera.focal_px(),
            count,
            bounds: camera.image_size().map(|(w, h)| [u0, v0, w, h]),
            view: None,
        }
    }

    /// `count` points seen by `camera` (its focal length), in view where `view` says so:
    /// [`Feature::out_of_view`] reports the first point whose state `(X, Y)`
    /// [`ImageView::leaves`] the image. This is how a calibrated camera's lens and raw image
    /// bounds enter (math §14.5); the camera's own image size, if any, is not used.
    pub fn with_view(camera: Camera<T>, count: usize, view: Arc<dyn ImageView<T>>) -> Self {
        Points {
            bounds: None,
            view: Some(view),
            ..Points::new(camera, count)
        }
    }

    /// Number of points.
    pub fn count(&self) -> usize {
        self.count
    }

    /// Focal length `f`, pixels.
    pub fn focal_px(&self) -> T {
        self.focal_px
    }

    /// The state of camera-frame points: `(f x/z, f y/z, z)` each.
    ///
    /// # Errors
    /// A wrong output length, or a point not strictly in front of the camera.
    pub fn state_from_points(&self, points: &[Point3<T>], out: &mut [T]) -> Result<(), CoreError> {
        if points.len() != self.count {
            return Err(CoreError::DimensionMismatch {
                what: "camera-frame points",
                expected: self.count,
                got: points.len(),
            });
        }
        CoreError::check_len("state", 3 * self.count, out)?;
        for (i, (p, s)) in points.iter().zip(out.chunks_exact_mut(3)).enumerate() {
            if p.z.is_nan() || p.z <= T::zero() {
                return Err(CoreError::NonPositiveDepth {
                    index: i,
                    depth: p.z.as_f64(),
                });
            }
            s[0] = self.focal_px * p.x / p.z;
            s[1] = self.focal_px * p.y / p.z;
            s[2] = p.z;
        }
        Ok(())
    }

    /// The camera-frame point `(X z/f, Y z/f, z)` of point `index` of `state`.
    pub fn point(&self, state: &[T], index: usize) -> Point3<T> {
        let s = &state[3 * index..3 * index + 3];
        let k = s[2] / self.focal_px;
        Point3::new(s[0] * k, s[1] * k, s[2])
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

/// The per-evaluation constants of the point rate (math §1.3), shared by [`Points`] and
/// [`PointCloud`](crate::PointCloud) so that both compute the same numbers, bit for bit.
///
/// With `a = (x Ωy − y Ωx)/f` the rates of §1.3 factor as
/// `X_dot = (x Vz − f Vx)/z − x a − f Ωy + y Ωz`,
/// `Y_dot = (y Vz − f Vy)/z − y a + f Ωx − x Ωz`, `z_dot = z a − Vz`
/// (21 operations and one division per point). When the twist has `Vy = Ωx = Ωz = 0`
/// exactly (a camera moving in a horizontal plane about a vertical axis, such as the
/// Super-Scout's), [`RateCoefficients::planar`] is true and the terms that vanish are left
/// out: `X_dot = (x Vz − f Vx)/z − x a − f Ωy`, `Y_dot = (y Vz)/z − y a`, `a = x Ωy / f`
/// (13 operations and one division), the same values (the dropped terms are exact zeros).
#[derive(Debug, Clone, Copy)]
pub(crate) struct RateCoefficients<T: Scalar = f64> {
    planar: bool,
    vz: T,
    wz: T,
    f_vx: T,
    f_vy: T,
    f_wx: T,
    f_wy: T,
    wx_f: T,
    wy_f: T,
}

impl<T: Scalar> RateCoefficients<T> {
    /// The coefficients for a camera of focal length `f` (`inverse_f = 1/f`, kept by the
    /// feature so that no evaluation divides by `f`).
    pub(crate) fn new(f: T, inverse_f: T, twist: &Twist<T>) -> Self {
        let [vx, vy, vz, wx, wy, wz] = twist.to_array();
        let zero = T::zero();
        RateCoefficients {
            planar: vy == zero && wx == zero && wz == zero,
            vz,
            wz,
            f_vx: f * vx,
            f_vy: f * vy,
            f_wx: f * wx,
            f_wy: f * wy,
            wx_f: wx * inverse_f,
            wy_f: wy * inverse_f,
        }
    }

    /// Whether `Vy = Ωx = Ωz = 0`: [`rate`](RateCoefficients::rate) may then be called
    /// with `PLANAR = true`.
    #[inline(always)]
    pub(crate) fn planar(&self) -> bool {
        self.planar
    }

    /// `(X_dot, Y_dot, z_dot)` of one point; with `PLANAR` (only if
    /// [`planar`](RateCoefficients::planar)), without the terms that are exact zeros.
    #[inline(always)]
    pub(crate) fn rate<const PLANAR: bool>(&self, x: T, y: T, z: T) -> [T; 3] {
        self.rate_with::<PLANAR, Unfused>(x, y, z)
    }

    /// [`rate`](RateCoefficients::rate) with multiply-add `M`: with [`Unfused`] exactly
    /// its operations (each `M` call is the plain expression it names), with
    /// [`Fused`](vislink_core::simd::Fused) the same formula with its products fused into
    /// the additions that follow them (the batch kernels' FMA path).
    #[inline(always)]
    pub(crate) fn rate_with<const PLANAR: bool, M: MulAdd>(&self, x: T, y: T, z: T) -> [T; 3] {
        let inv_z = T::one() / z;
        if PLANAR {
            let a = x * self.wy_f;
            return [
                // (x Vz − f Vx)/z − x a − f Ωy
                M::neg_mul_add(x, a, M::mul_sub(x, self.vz, self.f_vx) * inv_z) - self.f_wy,
                // y Vz / z − y a
                M::neg_mul_add(y, a, y * self.vz * inv_z),
                // z a − Vz
                M::mul_sub(z, a, self.vz),
            ];
        }
        let a = M::neg_mul_add(y, self.wx_f, x * self.wy_f);
        [
            // (x Vz − f Vx)/z − x a − f Ωy + y Ωz
            M::mul_add(
                y,
                self.wz,
                M::neg_mul_add(x, a, M::mul_sub(x, self.vz, self.f_vx) * inv_z) - self.f_wy,
            ),
            // (y Vz − f Vy)/z − y a + f Ωx − x Ωz
            M::neg_mul_add(
                x,
                self.wz,
                M::neg_mul_add(y, a, M::mul_sub(y, self.vz, self.f_vy) * inv_z) + self.f_wx,
            ),
            // z a − Vz
            M::mul_sub(z, a, self.vz),
        ]
    }

    /// `(X_dot, Y_dot, ρ_dot)` of one point held with its inverse depth `ρ = 1/z`, no
    /// division: with `a = (X Ωy − Y Ωx)/f` and `b = ρ Vz − a` (`= ρ̇/ρ = −ż/z`),
    /// `X_dot = X b − f Vx ρ − f Ωy + Y Ωz`, `Y_dot = Y b − f Vy ρ + f Ωx − X Ωz`,
    /// `ρ_dot = ρ b` (math §1.3 with `1/z = ρ`, regrouped: 18 operations, 9 with
    /// `PLANAR`, only if [`planar`](RateCoefficients::planar), where the terms that are
    /// exact zeros are left out), with multiply-add `M` (as in
    /// [`rate_with`](RateCoefficients::rate_with)).
    #[inline(always)]
    #[cfg_attr(not(feature = "std"), allow(dead_code))]
    pub(crate) fn rate_inverse_with<const PLANAR: bool, M: MulAdd>(
        &self,
        x: T,
        y: T,
        rho: T,
    ) -> [T; 3] {
        if PLANAR {
            let b = M::neg_mul_add(x, self.wy_f, rho * self.vz);
            return [
                M::neg_mul_add(self.f_vx, rho, x * b) - self.f_wy,
                y * b,
                rho * b,
            ];
        }
        let b = M::mul_sub(rho, self.vz, M::neg_mul_add(y, self.wx_f, x * self.wy_f));
        [
            M::mul_add(
                y,
                self.wz,
                M::neg_mul_add(self.f_vx, rho, x * b) - self.f_wy,
            ),
            M::neg_mul_add(
                x,
                self.wz,
                M::neg_mul_add(self.f_vy, rho, y * b) + self.f_wx,
            ),
            rho * b,
        ]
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
        let c = RateCoefficients::new(self.focal_px, self.inverse_focal, twist);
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
        format!("points({})", self.count)
    }

    fn dim(&self) -> usize {
        3 * self.count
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

    fn observe(&self, points: &[Point3<T>], state: &mut [T]) -> Result<(), CoreError> {
        self.state_from_points(points, state)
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
        let (f, zero) = (self.focal_px, T::zero());
        for (i, (s, rows)) in state
            .chunks_exact(3)
            .zip(out.chunks_exact_mut(18))
            .enumerate()
        {
            let (x, y, z) = (s[0], s[1], s[2]);
            Self::check_depth(i, z)?;
            rows.copy_from_slice(&[
                // L_X
                -f / z,
                zero,
                x / z,
                x * y / f,
                -(f + x * x / f),
                y,
                // L_Y
                zero,
                -f / z,
                y / z,
                f + y * y / f,
                -x * y / f,
                -x,
                // L_z
                zero,
                zero,
                -T::one(),
                -z * y / f,
                z * x / f,
                zero,
            ]);
        }
        Ok(())
    }

    fn jacobian_layout(&self) -> BlockLayout<'_> {
        BlockLayout::Uniform(3)
    }

    /// The `X` (or `Y`) component of the first point outside the image, if the camera has
    /// an image size.
    fn out_of_view(&self, state: &[T]) -> Option<usize> {
        if let Some(view) = &self.view {
            return state
                .chunks_exact(3)
                .enumerate()
                .find_map(|(i, s)| view.leaves(s[0], s[1]).map(|c| 3 * i + c));
        }
        let [u0, v0, w, h] = self.bounds?;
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
        CoreError::check_len("rate Jacobian output", 9 * self.count, out)?;
        let f = self.focal_px;
        let [vx, vy, vz, wx, wy, wz] = twist.to_array();
        let (wx_f, wy_f, two) = (wx / f, wy / f, T::of(2.0));
        for (i, (s, b)) in state
            .chunks_exact(3)
            .zip(out.chunks_exact_mut(9))
            .enumerate()
        {
            let (x, y, z) = (s[0], s[1], s[2]);
            Self::check_depth(i, z)?;
            // One division per point: the twist's rotation is scaled by 1/f once.
            let inv_z = T::one() / z;
            let vz_z = vz * inv_z;
            let inv_z2 = inv_z * inv_z;
            b.copy_from_slice(&[
                vz_z + y * wx_f - two * x * wy_f,
                x * wx_f + wz,
                (f * vx - x * vz) * inv_z2,
                -y * wy_f - wz,
                vz_z + two * y * wx_f - x * wy_f,
                (f * vy - y * vz) * inv_z2,
                z * wy_f,
                -z * wx_f,
                x * wy_f - y * wx_f,
            ]);
        }
        Ok(())
    }

    /// Moves every point rigidly: `p_new = motion⁻¹ p_old`, then reprojects.
    fn displace(&self, state: &mut [T], motion: &Isometry3<T>) -> Result<(), CoreError> {
        CoreError::check_len("state", self.dim(), state)?;
        let f = self.focal_px;
        let inverse = motion.inverse();
        for (i, s) in state.chunks_exact_mut(3).enumerate() {
            Self::check_depth(i, s[2])?;
            let k = s[2] / f;
            let p = inverse * Point3::new(s[0] * k, s[1] * k, s[2]);
            Self::check_depth(i, p.z)?;
            s[0] = f * p.x / p.z;
            s[1] = f * p.y / p.z;
            s[2] = p.z;
        }
        Ok(())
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
        let Some([u0, v0, w, h]) = self.bounds else {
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

    /// [`displace`](Feature::displace) reading `state` and writing `out` in one pass (the
    /// same operations, the same checks in the same order).
    fn displace_from(
        &self,
        state: &[T],
        out: &mut [T],
        motion: &Isometry3<T>,
    ) -> Result<(), CoreError> {
        CoreError::check_len("state", self.dim(), state)?;
        CoreError::check_len("displaced state", self.dim(), out)?;
        let f = self.focal_px;
        let inverse = motion.inverse();
        for (i, (s, o)) in state
            .chunks_exact(3)
            .zip(out.chunks_exact_mut(3))
            .enumerate()
        {
            Self::check_depth(i, s[2])?;
            let k = s[2] / f;
            let p = inverse * Point3::new(s[0] * k, s[1] * k, s[2]);
            Self::check_depth(i, p.z)?;
            o[0] = f * p.x / p.z;
            o[1] = f * p.y / p.z;
            o[2] = p.z;
        }
        Ok(())
    }
}
