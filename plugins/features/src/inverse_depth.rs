//! Image points with inverse depth in [`PointCloud`]'s struct-of-arrays layout: the rates
//! are polynomial in the state, so the rate loop has no division.

#[cfg(doc)]
use crate::PointCloud;
use crate::cloud::{
    BlockMove, CloudLayout, LANES, PointRate, check_block_range, displace_blocks, lanes,
    rate_blocks,
};
use crate::point::{
    JacobianCoefficients, RateCoefficients, inverse_interaction_rows, inverse_transform,
    moved_inverse,
};
use nalgebra::{Isometry3, Matrix3, Vector3};
use vislink_core::simd::{MulAdd, SimdPath};
use vislink_core::{
    BlockLayout, Camera, ComponentKind, CoreError, Feature, FeatureKernels, ObservableFeature,
    PartNoun, RigidFeature, Scalar, Twist,
};

/// `n` image points with their inverse depths, in [`PointCloud`]'s blocks of [`LANES`] = 8
/// points: block `b` holds `(X_{8b} .., Y_{8b} .., ρ_{8b} ..)`, `X_i, Y_i` pixels relative
/// to the principal point (measured), `ρ_i = 1/z_i` in 1/m (hidden, finite and `> 0`).
///
/// The point `P = (x, y, z)` of the camera frame (x right, y down, z forward, math §0)
/// has `X = f x/z`, `Y = f y/z`; a fixed point moves as `Ṗ = −v − ω × P` (math §1), so
/// with `a = (X Ωy − Y Ωx)/f`:
///
/// - `Ẋ = ρ (X Vz − f Vx) − X a − f Ωy + Y Ωz`,
/// - `Ẏ = ρ (Y Vz − f Vy) − Y a + f Ωx − X Ωz`,
/// - `ρ̇ = −ż/z² = ρ (ρ Vz − a)`,
///
/// polynomial in `(X, Y, ρ)`: the rate of a point costs no division, where
/// [`PointCloud`]'s needs `1/z`. They are computed regrouped around `b = ρ Vz − a`
/// (`= ρ̇/ρ`): `Ẋ = X b − f Vx ρ − f Ωy + Y Ωz`, `Ẏ = Y b − f Vy ρ + f Ωx − X Ωz`,
/// `ρ̇ = ρ b` (18 operations, 9 when `Vy = Ωx = Ωz = 0`), so they equal
/// [`PointCloud`]'s at rounding level, not bit for bit. No thread pool (unlike
/// `PointCloud::with_pool`). The interaction rows are
/// `[−f ρ, 0, X ρ, XY/f, −(f + X²/f), Y]`, `[0, −f ρ, Y ρ, f + Y²/f, −XY/f, −X]` and
/// `[0, 0, ρ², ρ Y/f, −ρ X/f, 0]`; the rate Jacobian is analytic, in [`PointCloud`]'s
/// dense `24 × 24` blocks. Rigid motions ([`RigidFeature::displace`]) move the homogeneous
/// point `ρ P = (X/f, Y/f, 1)` to `R (ρ P) + ρ t = ρ P_new`, one division per point.
///
/// Generic over the scalar `T` of its states, `f64` by default
/// ([`with_precision`](InverseDepthCloud::with_precision) builds an `f32` cloud from a
/// `Camera<f32>`), with [`PointCloud`]'s blocks of [`LANES`] = 8 points in both precisions
/// and the same operations in the same order. `f32` halves the bytes per block and pays in
/// accuracy: on a dense plane of 1000 points through 20 periods without image (`N = 10`),
/// the worst point is 4.7e-4 px from the exact world with RK4 and 3.4e-3 px with the exact
/// solver (about [`PointCloud`]'s in `f32`; 9.3e-11 px and 3.2e-12 px in `f64`). On a
/// VGA depth image (307 200 points, one thread, the baseline x86-64 target) an `f32` rate
/// evaluation takes 1.4 ns per point against 1.8, and a period's moves 1.6 ns per point and
/// move against 2.3.
///
/// ```
/// use vislink_core::{Camera, Feature, Twist};
/// use vislink_features::{InverseDepthCloud, PointCloud};
///
/// let camera = Camera::new(800.0)?;
/// let (cloud, inverse) = (PointCloud::new(camera, 3), InverseDepthCloud::new(camera, 3));
/// // (X, Y, z) per point, in pixels and metres.
/// let interleaved = [10.0, -5.0, 2.0, 0.0, 40.0, 4.0, -70.0, 2.0, 5.0];
/// let mut state = [0.0; 9];
/// inverse.from_interleaved(&interleaved, &mut state)?;
/// assert_eq!(state, [10.0, 0.0, -70.0, -5.0, 40.0, 2.0, 0.5, 0.25, 0.2]);
///
/// // The image rates are PointCloud's; the third rate is ρ̇ = −ż/z².
/// let twist = Twist::from_array([0.1, 0.0, 0.5, 0.0, 0.2, 0.0]);
/// let (mut soa, mut a, mut b) = ([0.0; 9], [0.0; 9], [0.0; 9]);
/// cloud.from_interleaved(&interleaved, &mut soa)?;
/// cloud.rate(&soa, &twist, &mut a)?;
/// inverse.rate(&state, &twist, &mut b)?;
/// for i in 0..6 {
///     assert!((a[i] - b[i]).abs() <= 1e-12 * a[i].abs().max(1.0));
/// }
/// for i in 6..9 {
///     let z = soa[i];
///     assert!((b[i] + a[i] / (z * z)).abs() <= 1e-12);
/// }
/// # Ok::<(), vislink_core::CoreError>(())
/// ```
#[derive(Clone, PartialEq)]
pub struct InverseDepthCloud<T: Scalar = f64> {
    /// [`PointCloud`]'s layout, bounds and Jacobian blocks.
    layout: CloudLayout<T>,
}

impl<T: Scalar> std::fmt::Debug for InverseDepthCloud<T> {
    /// The layout as a [`PointCloud`] without a pool shows it.
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        /// The layout, formatted as a pool-less `PointCloud`.
        struct AsCloud<'a, T: Scalar>(&'a CloudLayout<T>);
        impl<T: Scalar> std::fmt::Debug for AsCloud<'_, T> {
            fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
                self.0.fmt_as_cloud(None, f)
            }
        }
        f.debug_struct("InverseDepthCloud")
            .field("layout", &AsCloud(&self.layout))
            .finish()
    }
}

/// The rates of math §1.3 in inverse depth, for [`rate_blocks`].
#[derive(Debug, Clone, Copy)]
struct InverseRate<T: Scalar>(RateCoefficients<T>);

impl<T: Scalar> PointRate<T> for InverseRate<T> {
    #[inline(always)]
    fn planar(&self) -> bool {
        self.0.planar()
    }

    #[inline(always)]
    fn rate<const PLANAR: bool, M: MulAdd>(&self, x: T, y: T, rho: T) -> [T; 3] {
        self.0.rate_inverse_with::<PLANAR, M>(x, y, rho)
    }
}

/// The error of a bad inverse depth, from [`depth_error`]'s (which names the point and
/// reads `ρ` as a depth): a negative `ρ` is a point behind the camera (depth `1/ρ`),
/// `ρ = 0` a point at infinity; a NaN stays [`CoreError::NonFinite`].
#[cold]
fn rho_error(error: CoreError) -> CoreError {
    match error {
        CoreError::NonPositiveDepth { depth: rho, .. } if rho == 0.0 => {
            CoreError::InvalidParameter {
                what: "inverse depth ρ of a point",
                value: rho,
                requirement: "finite and > 0 (ρ = 0 is a point at infinity)",
            }
        }
        CoreError::NonPositiveDepth { index, depth: rho } => CoreError::NonPositiveDepth {
            index,
            depth: 1.0 / rho,
        },
        e => e,
    }
}

impl InverseDepthCloud {
    /// `count` points seen by `camera` (the image bounds, if any, as for
    /// [`PointCloud::new`]), in `f64` (the default precision;
    /// [`InverseDepthCloud::with_precision`] builds one in any precision). Allocates the
    /// block layout once.
    pub fn new(camera: Camera, count: usize) -> Self {
        Self::with_precision(camera, count)
    }
}

impl<T: Scalar> InverseDepthCloud<T> {
    /// [`new`](InverseDepthCloud::new) in the precision `T` of `camera`
    /// (`camera.cast::<f32>()?` for an `f32` cloud).
    ///
    /// ```
    /// use vislink_core::{Camera, Feature, Twist};
    /// use vislink_features::InverseDepthCloud;
    ///
    /// let camera = Camera::new(800.0)?.cast::<f32>()?;
    /// let cloud = InverseDepthCloud::with_precision(camera, 1);
    /// // A point on the optical axis, 2 m ahead (ρ = 0.5 /m); forward at 1 m/s.
    /// let mut rate = [0.0f32; 3];
    /// let twist = Twist::from_array([0.0, 0.0, 1.0, 0.0, 0.0, 0.0]);
    /// cloud.rate(&[0.0, 0.0, 0.5], &twist, &mut rate)?;
    /// assert_eq!(rate, [0.0, 0.0, 0.25]);
    /// # Ok::<(), vislink_core::CoreError>(())
    /// ```
    pub fn with_precision(camera: Camera<T>, count: usize) -> Self {
        InverseDepthCloud {
            layout: CloudLayout::new(camera, count),
        }
    }

    /// `count` points seen by `camera` (its focal length), in view where `view` says so (as
    /// [`Points::with_view`](crate::Points::with_view): a calibrated camera's lens and raw
    /// image bounds).
    pub fn with_view(
        camera: Camera<T>,
        count: usize,
        view: std::sync::Arc<dyn vislink_core::ImageView<T>>,
    ) -> Self {
        InverseDepthCloud {
            layout: CloudLayout::new(camera, count).with_view(view),
        }
    }

    /// Number of points.
    pub fn count(&self) -> usize {
        self.layout.count()
    }

    /// Focal length `f`, pixels.
    pub fn focal_px(&self) -> T {
        self.layout.focal_px()
    }

    /// The state index of component `axis` (0 = `X`, 1 = `Y`, 2 = `ρ`) of point `point`
    /// ([`PointCloud::index`]).
    pub fn index(&self, point: usize, axis: usize) -> usize {
        self.layout.index(point, axis)
    }

    /// The point and axis of state component `index` (the inverse of
    /// [`index`](InverseDepthCloud::index)).
    pub fn point_of(&self, index: usize) -> (usize, usize) {
        self.layout.point_of(index)
    }

    /// Converts a state in [`Points`](crate::Points)' layout `(X_1, Y_1, z_1, ...)`
    /// (pixels, metres) into this cloud's `(X.., Y.., ρ = 1/z ..)` blocks. The values are
    /// not checked ([`Feature::check_state`] does).
    ///
    /// # Errors
    /// Wrong lengths.
    pub fn from_interleaved(&self, interleaved: &[T], out: &mut [T]) -> Result<(), CoreError> {
        self.layout.interleaved_into_blocks(interleaved, out)?;
        for block in out.chunks_mut(3 * LANES) {
            let k = block.len() / 3;
            block[2 * k..].iter_mut().for_each(|w| *w = T::one() / *w);
        }
        Ok(())
    }

    /// Converts a state of this cloud into [`Points`](crate::Points)' layout
    /// `(X_1, Y_1, z_1 = 1/ρ_1, ...)`.
    ///
    /// # Errors
    /// Wrong lengths.
    pub fn to_interleaved(&self, state: &[T], out: &mut [T]) -> Result<(), CoreError> {
        self.layout.blocks_into_interleaved(state, out)?;
        out.chunks_exact_mut(3).for_each(|p| p[2] = T::one() / p[2]);
        Ok(())
    }
}

/// Moves the `k` points of one block (`3k` numbers) by [`inverse_transform`]'s `(m, u)`
/// ([`moved_inverse`]), with multiply-add `A`.
#[inline(always)]
fn displace_rho<T: Scalar, A: MulAdd>(m: &Matrix3<T>, u: &Vector3<T>, state: &mut [T]) {
    let k = state.len() / 3;
    let (x, rest) = state.split_at_mut(k);
    let (y, rho) = rest.split_at_mut(k);
    for ((x, y), rho) in x.iter_mut().zip(y.iter_mut()).zip(rho.iter_mut()) {
        [*x, *y, *rho] = moved_inverse::<T, A>(m, u, *x, *y, *rho);
    }
}

/// [`displace_rho`] on a full block, read into and written from one array per component
/// (the form in which the compiler packs the eight lanes at the path's width).
#[inline(always)]
fn displace_rho_full<T: Scalar, A: MulAdd>(m: &Matrix3<T>, u: &Vector3<T>, s: &mut [T; 3 * LANES]) {
    let [x, y, rho] = lanes(s);
    let mut moved = [[T::zero(); LANES]; 3];
    for j in 0..LANES {
        let [mx, my, mr] = moved_inverse::<T, A>(m, u, x[j], y[j], rho[j]);
        moved[0][j] = mx;
        moved[1][j] = my;
        moved[2][j] = mr;
    }
    for (d, r) in s.chunks_exact_mut(LANES).zip(&moved) {
        d.copy_from_slice(r);
    }
}

impl<T: Scalar> Feature<T> for InverseDepthCloud<T> {
    fn part_noun(&self) -> PartNoun {
        PartNoun::new("point", "points")
    }

    fn name(&self) -> String {
        format!("inverse-depth-cloud({})", self.count())
    }

    fn dim(&self) -> usize {
        self.layout.dim()
    }

    /// `X`, `Y` measured, `ρ` hidden.
    fn component_kind(&self, index: usize) -> ComponentKind {
        self.layout.component_kind(index)
    }

    /// `X<i>`, `Y<i>`, `rho<i>` (points from 1).
    fn component_name(&self, index: usize) -> String {
        let (point, axis) = self.point_of(index);
        format!("{}{}", ["X", "Y", "rho"][axis.min(2)], point + 1)
    }

    /// Length, finiteness and `ρ > 0`, in one branch-free pass.
    fn check_state(&self, state: &[T]) -> Result<(), CoreError> {
        self.layout.check_state(state).map_err(rho_error)
    }

    /// The rates of the type's documentation, 8 points at a time with no branch and no
    /// division in the loop (`ρ > 0` checked per block before).
    fn rate(&self, state: &[T], twist: &Twist<T>, out: &mut [T]) -> Result<(), CoreError> {
        CoreError::check_len("state", self.dim(), state)?;
        CoreError::check_len("rate output", self.dim(), out)?;
        let c = InverseRate(RateCoefficients::new(
            self.focal_px(),
            self.layout.inverse_focal(),
            twist,
        ));
        rate_blocks(SimdPath::for_len(self.dim()), c, 0, state, out).map_err(rho_error)
    }

    /// The rows of the type's documentation, in `(X, Y, ρ)`.
    fn interaction(&self, state: &[T], out: &mut [T]) -> Result<(), CoreError> {
        let f = self.focal_px();
        let check = |s: &[T]| self.check_state(s);
        self.layout
            .place_interaction(state, out, check, |x, y, rho| {
                inverse_interaction_rows(f, x, y, rho)
            })
    }

    /// [`PointCloud`]'s: one dense `3k × 3k` block per block of points.
    fn jacobian_layout(&self) -> BlockLayout<'_> {
        self.layout.jacobian_layout()
    }

    fn rate_jacobian_scratch(&self) -> usize {
        0
    }

    /// The analytic `3 × 3` derivatives of `(Ẋ, Ẏ, ρ̇)` with respect to `(X, Y, ρ)` (the
    /// type's rates differentiated), placed in each block of points' dense block.
    fn rate_jacobian(
        &self,
        state: &[T],
        twist: &Twist<T>,
        out: &mut [T],
        _scratch: &mut [T],
    ) -> Result<(), CoreError> {
        let c = JacobianCoefficients::new(self.focal_px(), twist);
        let check = |s: &[T]| self.check_state(s);
        self.layout
            .place_rate_jacobian(state, out, check, |x, y, rho| c.inverse_block(x, y, rho))
    }

    /// [`PointCloud`]'s (it reads `X, Y` only).
    fn out_of_view(&self, state: &[T]) -> Option<usize> {
        self.layout.out_of_view(state)
    }

    fn kernels(&self) -> Option<&dyn FeatureKernels<T>> {
        Some(self)
    }

    fn rigid(&self) -> Option<&dyn RigidFeature<T>> {
        Some(self)
    }

    fn observable(&self) -> Option<&dyn ObservableFeature<T>> {
        Some(self)
    }
}

impl<T: Scalar> FeatureKernels<T> for InverseDepthCloud<T> {
    /// Blocks of 8 points are separable: chunks of 24 components.
    fn independent_block_len(&self) -> Option<usize> {
        Some(3 * LANES)
    }

    fn rate_range(
        &self,
        offset: usize,
        state: &[T],
        twist: &Twist<T>,
        out: &mut [T],
    ) -> Result<(), CoreError> {
        let first = check_block_range(self.dim(), offset, state, out)?;
        let c = InverseRate(RateCoefficients::new(
            self.focal_px(),
            self.layout.inverse_focal(),
            twist,
        ));
        rate_blocks(SimdPath::for_len(self.dim()), c, first, state, out).map_err(rho_error)
    }

    /// [`PointCloud`]'s one pass (finiteness, `ρ > 0`, bounds).
    fn check_state_in_view(&self, state: &[T]) -> Result<Option<usize>, CoreError> {
        self.layout.check_state_in_view(state).map_err(rho_error)
    }
}

impl<T: Scalar> RigidFeature<T> for InverseDepthCloud<T> {
    /// Moves every point rigidly, `p_new = motion⁻¹ p_old`, in homogeneous coordinates
    /// (see [`InverseDepthCloud`]); each block's `ρ` checked before and after its move.
    fn displace(&self, state: &mut [T], motion: &Isometry3<T>) -> Result<(), CoreError> {
        CoreError::check_len("state", self.dim(), state)?;
        let mover = RhoMove { f: self.focal_px() };
        let (m, u) = mover.transform(motion);
        let path = SimdPath::for_len(self.dim());
        displace_blocks(path, &mover, (&m, &u), 0, None, state).map_err(rho_error)
    }

    /// Every motion of one block of 8 points while it is in cache (the block read from
    /// `state` first), then the next block: one pass over the state for up to 16 motions,
    /// with the operations of the stepwise moves, so their result bit for bit; if a `ρ`
    /// fails, the moves are made again stepwise ([`displace_stepwise`](vislink_core::kernels::displace_stepwise)) for the stepwise
    /// error.
    fn displace_sequence(
        &self,
        state: &[T],
        out: &mut [T],
        motions: &[Isometry3<T>],
    ) -> Result<(), CoreError> {
        self.sequence(state, out, motions, false).map(|_| ())
    }

    /// [`displace_sequence`](vislink_core::RigidFeature::displace_sequence) with the end state's
    /// [`check_state_in_view`](vislink_core::FeatureKernels::check_state_in_view) made on each block after its
    /// last move, while it is in cache: one pass over the state for the whole period.
    fn displace_sequence_in_view(
        &self,
        state: &[T],
        out: &mut [T],
        motions: &[Isometry3<T>],
    ) -> Result<Option<usize>, CoreError> {
        self.sequence(state, out, motions, true)
    }
}

impl<T: Scalar> ObservableFeature<T> for InverseDepthCloud<T> {
    /// The points' `X, Y` and `ρ = 1/z` in this feature's block layout.
    fn observe(&self, points: &[nalgebra::Point3<T>], state: &mut [T]) -> Result<(), CoreError> {
        self.layout.observe(points, state, |z| T::one() / z)
    }
}

impl<T: Scalar> InverseDepthCloud<T> {
    /// [`RigidFeature::displace_sequence`], and with `check` the end state's
    /// [`FeatureKernels::check_state_in_view`] in the same pass (`Ok(None)` without `check`):
    /// [`PointCloud`]'s pass with the inverse-depth move.
    fn sequence(
        &self,
        state: &[T],
        out: &mut [T],
        motions: &[Isometry3<T>],
        check: bool,
    ) -> Result<Option<usize>, CoreError> {
        let mover = RhoMove { f: self.focal_px() };
        self.layout
            .sequence_with(None, &mover, self, state, out, motions, check)
    }
}

/// The move of `(X, Y, ρ)` blocks ([`inverse_transform`], [`displace_rho`]).
struct RhoMove<T: Scalar> {
    f: T,
}

impl<T: Scalar> BlockMove<T> for RhoMove<T> {
    fn transform(&self, motion: &Isometry3<T>) -> (Matrix3<T>, Vector3<T>) {
        inverse_transform(motion, self.f)
    }
    #[inline(always)]
    fn full<A: MulAdd>(&self, m: &Matrix3<T>, u: &Vector3<T>, block: &mut [T; 3 * LANES]) {
        displace_rho_full::<T, A>(m, u, block);
    }
    #[inline(always)]
    fn partial<A: MulAdd>(&self, m: &Matrix3<T>, u: &Vector3<T>, block: &mut [T]) {
        displace_rho::<T, A>(m, u, block);
    }
}
