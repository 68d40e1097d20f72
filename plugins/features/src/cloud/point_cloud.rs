//! [`PointCloud`]: image points with depth in the struct-of-arrays block layout, the same
//! vision/motion link as [`Points`](crate::Points) (math §1.3), with loops the compiler
//! vectorizes, optionally spread over a caller's thread pool.

use super::layout::{CloudLayout, LANES, check_block_range};
use super::moves::{BlockMove, DepthMove, displace_blocks};
use super::pool::Pool;
#[cfg(feature = "parallel")]
use super::pool::{in_parallel, in_parallel_in_place};
use super::rates::rate_blocks;
use crate::point::{JacobianCoefficients, RateCoefficients, interaction_rows};
use nalgebra::Isometry3;
use vislink_core::simd::SimdPath;
use vislink_core::{
    BlockLayout, Camera, ComponentKind, CoreError, Feature, FeatureKernels, ObservableFeature,
    PartNoun, RigidFeature, Scalar, Twist,
};

/// `n` image points with their depths, stored in blocks of [`LANES`] = 8 points interleaved
/// by component: block `b` holds points `8b .. 8b + k` (`k = 8`, or fewer in the last block)
/// as `(X_{8b} .. X_{8b+k−1}, Y_{8b} .., z_{8b} ..)`. `X_i, Y_i` are pixels relative to the
/// principal point (measured), `z_i` metres (hidden), exactly as in
/// [`Points`](crate::Points); only the order of the components differs
/// ([`PointCloud::index`], [`PointCloud::from_interleaved`]).
///
/// The rates are those of math §1.3, computed 8 points at a time with no branch in the
/// loop (the domain check `z > 0` is a separate pass), so that the loop compiles to packed
/// floating-point instructions; a scheme calls [`Feature::rate`] once per evaluation of `φ`
/// for the whole cloud (one virtual call, no per-point dispatch).
///
/// The rate Jacobian is exact (the 3×3 blocks of math §1.3), laid out as one dense block
/// per block of points ([`BlockLayout::Blocks`] of `24`, and `3k` for a short last block),
/// zero between different points. That layout costs 64 numbers per point instead of 9: for
/// an implicit scheme on a large cloud, [`Points`](crate::Points) and its `3 × 3` blocks are
/// the cheaper choice.
///
/// Generic over the scalar `T` of its states, `f64` by default
/// ([`with_precision`](PointCloud::with_precision) builds an `f32` cloud from a
/// `Camera<f32>`, and `with_pool` (feature `parallel`) takes either): the same operations
/// in the same order in both precisions, and the same blocks of [`LANES`] = 8 points. An
/// `f32` cloud holds them in half the bytes (half the memory traffic of a rate or move
/// pass, one AVX2 register per component of a block instead of two) and pays in accuracy:
/// on a dense plane of 1000 points through 20 periods without image (`N = 10`), its worst
/// point is 4.6e-4 px from the exact world with RK4 (equal to `f32`
/// [`Points`](crate::Points) bit for bit) and 2.6e-3 px with the exact solver, against
/// 1.2e-10 px and 2.6e-12 px in `f64`. On a VGA depth image (307 200 points, one thread,
/// the baseline x86-64 target) an `f32` rate evaluation takes 1.9 ns per point against
/// 2.1 ns, and a period's moves 1.7 ns per point and move against 2.6.
///
/// ```
/// use vislink_core::{Camera, Feature, Twist};
/// use vislink_features::{PointCloud, Points};
///
/// let camera = Camera::new(800.0)?;
/// let (points, cloud) = (Points::new(camera, 3), PointCloud::new(camera, 3));
/// let interleaved = [10.0, -5.0, 3.0, 0.0, 40.0, 4.0, -70.0, 2.0, 5.0];
/// let mut soa = [0.0; 9];
/// cloud.from_interleaved(&interleaved, &mut soa)?;
/// assert_eq!(soa, [10.0, 0.0, -70.0, -5.0, 40.0, 2.0, 3.0, 4.0, 5.0]);
///
/// // The same rates as `Points`, in the cloud's order.
/// let twist = Twist::from_array([0.1, 0.0, 0.5, 0.0, 0.2, 0.0]);
/// let (mut a, mut b, mut back) = ([0.0; 9], [0.0; 9], [0.0; 9]);
/// points.rate(&interleaved, &twist, &mut a)?;
/// cloud.rate(&soa, &twist, &mut b)?;
/// cloud.to_interleaved(&b, &mut back)?;
/// for (x, y) in a.iter().zip(&back) {
///     assert!((x - y).abs() <= 1e-12 * x.abs().max(1.0));
/// }
/// # Ok::<(), vislink_core::CoreError>(())
/// ```
#[derive(Clone, PartialEq)]
pub struct PointCloud<T: Scalar = f64> {
    /// The block layout, the camera's focal length and image bounds.
    layout: CloudLayout<T>,
    #[cfg(feature = "parallel")]
    pool: Option<Pool>,
}

impl<T: Scalar> std::fmt::Debug for PointCloud<T> {
    /// The layout's fields, then the pool (feature `parallel`).
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        self.layout.fmt_as_cloud(self.pool(), f)
    }
}

impl PointCloud {
    /// `count` points seen by `camera` (see [`Points::new`](crate::Points::new) for the
    /// image bounds used by [`Feature::out_of_view`]), in `f64` (the default precision;
    /// [`PointCloud::with_precision`] builds one in any precision). Allocates the block
    /// layout once.
    pub fn new(camera: Camera, count: usize) -> Self {
        Self::with_precision(camera, count)
    }
}

impl<T: Scalar> PointCloud<T> {
    /// [`new`](PointCloud::new) in the precision `T` of `camera`
    /// (`camera.cast::<f32>()?` for an `f32` cloud).
    ///
    /// ```
    /// use vislink_core::{Camera, Feature, Twist};
    /// use vislink_features::PointCloud;
    ///
    /// let camera = Camera::new(800.0)?.cast::<f32>()?;
    /// let cloud = PointCloud::with_precision(camera, 1);
    /// // A point on the optical axis, 2 m ahead; the camera moves forward at 1 m/s.
    /// let mut rate = [0.0f32; 3];
    /// let twist = Twist::from_array([0.0, 0.0, 1.0, 0.0, 0.0, 0.0]);
    /// cloud.rate(&[0.0, 0.0, 2.0], &twist, &mut rate)?;
    /// assert_eq!(rate, [0.0, 0.0, -1.0]);
    /// # Ok::<(), vislink_core::CoreError>(())
    /// ```
    pub fn with_precision(camera: Camera<T>, count: usize) -> Self {
        PointCloud {
            layout: CloudLayout::new(camera, count),
            #[cfg(feature = "parallel")]
            pool: None,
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
        PointCloud {
            layout: CloudLayout::new(camera, count).with_view(view),
            #[cfg(feature = "parallel")]
            pool: None,
        }
    }

    /// Like [`with_precision`](PointCloud::with_precision) (in `f64`,
    /// [`new`](PointCloud::new)), with whole-state rates ([`Feature::rate`]) and rigid
    /// transforms ([`RigidFeature::displace`], and a period's sequence of moves from
    /// 200 000 point moves on: below, waking the threads costs more) of large clouds spread
    /// over `pool` (feature
    /// `parallel`). The thread count is the pool's, chosen by the caller
    /// (`rayon::ThreadPoolBuilder::new().num_threads(2).build()`); nothing uses rayon's
    /// global pool. The work is split into fixed tasks of 1024 blocks (8192 points)
    /// whatever the thread count, each block computed exactly as serially, so the results
    /// equal the serial ones bit for bit, and an error is the first failing block's, as
    /// serially. Chunked steps ([`FeatureKernels::rate_range`]) stay on the calling thread.
    ///
    /// ```
    /// use std::sync::Arc;
    /// use vislink_core::{Camera, Feature, Twist};
    /// use vislink_features::PointCloud;
    ///
    /// let pool = Arc::new(rayon::ThreadPoolBuilder::new().num_threads(2).build().unwrap());
    /// let camera = Camera::new(800.0)?;
    /// let n = 20_000;
    /// let (serial, parallel) = (PointCloud::new(camera, n), PointCloud::with_pool(camera, n, pool));
    /// let interleaved: Vec<f64> = (0..n).flat_map(|i| [i as f64 % 300.0, -50.0, 4.0]).collect();
    /// let mut state = vec![0.0; 3 * n];
    /// serial.from_interleaved(&interleaved, &mut state)?;
    /// let twist = Twist::from_array([0.1, 0.0, 0.4, 0.0, 0.2, 0.0]);
    /// let (mut a, mut b) = (vec![0.0; 3 * n], vec![0.0; 3 * n]);
    /// serial.rate(&state, &twist, &mut a)?;
    /// parallel.rate(&state, &twist, &mut b)?;
    /// assert_eq!(a, b);
    /// # Ok::<(), vislink_core::CoreError>(())
    /// ```
    #[cfg(feature = "parallel")]
    pub fn with_pool(
        camera: Camera<T>,
        count: usize,
        pool: std::sync::Arc<rayon::ThreadPool>,
    ) -> Self {
        PointCloud {
            pool: Some(Pool(pool)),
            ..Self::with_precision(camera, count)
        }
    }

    /// The caller's pool, if any (feature `parallel`).
    fn pool(&self) -> Option<&Pool> {
        #[cfg(feature = "parallel")]
        return self.pool.as_ref();
        #[cfg(not(feature = "parallel"))]
        None
    }

    /// The pool to use for a state of length `len`, if any and worth it.
    #[cfg(feature = "parallel")]
    fn pool_for(&self, len: usize) -> Option<&rayon::ThreadPool> {
        Pool::for_len(self.pool(), len)
    }

    /// Number of points.
    pub fn count(&self) -> usize {
        self.layout.count()
    }

    /// Focal length `f`, pixels.
    pub fn focal_px(&self) -> T {
        self.layout.focal_px()
    }

    /// The state index of component `axis` (0 = `X`, 1 = `Y`, 2 = `z`) of point `point`.
    pub fn index(&self, point: usize, axis: usize) -> usize {
        self.layout.index(point, axis)
    }

    /// The point and axis of state component `index` (the inverse of
    /// [`index`](PointCloud::index)).
    pub fn point_of(&self, index: usize) -> (usize, usize) {
        self.layout.point_of(index)
    }

    /// Reorders a state in [`Points`](crate::Points)' layout `(X_1, Y_1, z_1, ...)` into this
    /// cloud's layout.
    ///
    /// # Errors
    /// Wrong lengths.
    pub fn from_interleaved(&self, interleaved: &[T], out: &mut [T]) -> Result<(), CoreError> {
        self.layout.interleaved_into_blocks(interleaved, out)
    }

    /// Reorders a state of this cloud into [`Points`](crate::Points)' layout.
    ///
    /// # Errors
    /// Wrong lengths.
    pub fn to_interleaved(&self, state: &[T], out: &mut [T]) -> Result<(), CoreError> {
        self.layout.blocks_into_interleaved(state, out)
    }

    /// The rates of whole blocks (`state`, `out`: equal lengths, whole blocks but the last)
    /// starting at block `first` ([`rate_blocks`](super::rates::rate_blocks) with math §1.3's
    /// rates), on the whole state's `path`.
    fn rate_blocks(
        &self,
        path: SimdPath,
        first: usize,
        state: &[T],
        twist: &Twist<T>,
        out: &mut [T],
    ) -> Result<(), CoreError> {
        rate_blocks(
            path,
            RateCoefficients::new(self.layout.focal_px(), self.layout.inverse_focal(), twist),
            first,
            state,
            out,
        )
    }
}

impl<T: Scalar> Feature<T> for PointCloud<T> {
    fn part_noun(&self) -> PartNoun {
        PartNoun::new("point", "points")
    }

    fn name(&self) -> String {
        format!("point-cloud({})", self.count())
    }

    fn dim(&self) -> usize {
        self.layout.dim()
    }

    fn component_kind(&self, index: usize) -> ComponentKind {
        self.layout.component_kind(index)
    }

    fn component_name(&self, index: usize) -> String {
        let (point, axis) = self.point_of(index);
        format!("{}{}", ["X", "Y", "Z"][axis.min(2)], point + 1)
    }

    /// Length, finiteness and positive depths, in one branch-free pass (the offender is
    /// searched only on failure).
    fn check_state(&self, state: &[T]) -> Result<(), CoreError> {
        self.layout.check_state(state)
    }

    fn rate(&self, state: &[T], twist: &Twist<T>, out: &mut [T]) -> Result<(), CoreError> {
        CoreError::check_len("state", self.dim(), state)?;
        CoreError::check_len("rate output", self.dim(), out)?;
        let path = SimdPath::for_len(self.dim());
        #[cfg(feature = "parallel")]
        if let Some(pool) = self.pool_for(state.len()) {
            return in_parallel(pool, state, out, |first, s, o| {
                self.rate_blocks(path, first, s, twist, o)
            });
        }
        self.rate_blocks(path, 0, state, twist, out)
    }

    fn interaction(&self, state: &[T], out: &mut [T]) -> Result<(), CoreError> {
        let f = self.focal_px();
        let check = |s: &[T]| self.layout.check_depths(s);
        self.layout
            .place_interaction(state, out, check, |x, y, z| interaction_rows(f, x, y, z))
    }

    fn jacobian_layout(&self) -> BlockLayout<'_> {
        self.layout.jacobian_layout()
    }

    fn rate_jacobian_scratch(&self) -> usize {
        0
    }

    /// The analytic 3×3 blocks of math §1.3, placed in each block of points' dense
    /// `3k × 3k` block (zero between different points).
    fn rate_jacobian(
        &self,
        state: &[T],
        twist: &Twist<T>,
        out: &mut [T],
        _scratch: &mut [T],
    ) -> Result<(), CoreError> {
        let c = JacobianCoefficients::new(self.focal_px(), twist);
        let check = |s: &[T]| self.layout.check_depths(s);
        self.layout
            .place_rate_jacobian(state, out, check, |x, y, z| c.depth_block(x, y, z))
    }

    /// The `X` (or `Y`) component of the first point (in point order) outside the image, if
    /// the camera has an image size.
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

impl<T: Scalar> FeatureKernels<T> for PointCloud<T> {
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
        self.rate_blocks(SimdPath::for_len(self.dim()), first, state, twist, out)
    }

    /// One pass over the blocks for both checks (each block's finiteness, depths and
    /// bounds while it is in cache); only a state failing one of them is looked at again,
    /// by [`check_state`](Feature::check_state) and [`out_of_view`](Feature::out_of_view).
    fn check_state_in_view(&self, state: &[T]) -> Result<Option<usize>, CoreError> {
        self.layout.check_state_in_view(state)
    }
}

impl<T: Scalar> RigidFeature<T> for PointCloud<T> {
    /// Moves every point rigidly, `p_new = motion⁻¹ p_old`, and reprojects (one rigid
    /// transform per point, 8 points at a time).
    fn displace(&self, state: &mut [T], motion: &Isometry3<T>) -> Result<(), CoreError> {
        CoreError::check_len("state", self.dim(), state)?;
        let mover = DepthMove { f: self.focal_px() };
        let (r, t) = mover.transform(motion);
        let path = SimdPath::for_len(self.dim());
        #[cfg(feature = "parallel")]
        if let Some(pool) = self.pool_for(state.len()) {
            return in_parallel_in_place(pool, state, |first, s| {
                displace_blocks(path, &mover, (&r, &t), first, None, s)
            });
        }
        displace_blocks(path, &mover, (&r, &t), 0, None, state)
    }

    /// [`displace`](RigidFeature::displace) reading `state` and writing `out` in one pass (the
    /// same operations and checks, block by block). With a thread pool on a large cloud:
    /// the copy and the parallel [`displace`](RigidFeature::displace).
    fn displace_from(
        &self,
        state: &[T],
        out: &mut [T],
        motion: &Isometry3<T>,
    ) -> Result<(), CoreError> {
        CoreError::check_len("state", self.dim(), state)?;
        CoreError::check_len("displaced state", self.dim(), out)?;
        #[cfg(feature = "parallel")]
        if self.pool_for(state.len()).is_some() {
            out.copy_from_slice(state);
            return self.displace(out, motion);
        }
        let mover = DepthMove { f: self.focal_px() };
        let (r, t) = mover.transform(motion);
        let path = SimdPath::for_len(self.dim());
        displace_blocks(path, &mover, (&r, &t), 0, Some(state), out)
    }

    /// Every motion of one block of 8 points while it is in cache, then the next block
    /// (up to 16 motions per pass over the state; on the pool for a large cloud), with the
    /// operations of the stepwise moves, so their result bit for bit. If a depth fails, the
    /// moves are made again stepwise
    /// ([`displace_stepwise`](vislink_core::kernels::displace_stepwise)) for the stepwise error.
    fn displace_sequence(
        &self,
        state: &[T],
        out: &mut [T],
        motions: &[Isometry3<T>],
    ) -> Result<(), CoreError> {
        self.sequence(state, out, motions, false).map(|_| ())
    }

    /// The end state's checks made in the last pass of the moves, block by block while
    /// each is in cache: one pass over the state for the whole period.
    fn displace_sequence_in_view(
        &self,
        state: &[T],
        out: &mut [T],
        motions: &[Isometry3<T>],
    ) -> Result<Option<usize>, CoreError> {
        self.sequence(state, out, motions, true)
    }
}

impl<T: Scalar> ObservableFeature<T> for PointCloud<T> {
    /// The points' `X, Y` and `z` in this feature's block layout.
    fn observe(&self, points: &[nalgebra::Point3<T>], state: &mut [T]) -> Result<(), CoreError> {
        self.layout.observe(points, state, |z| z)
    }
}

impl<T: Scalar> PointCloud<T> {
    /// [`RigidFeature::displace_sequence`], and with `check` the end state's
    /// [`FeatureKernels::check_state_in_view`] in the same pass (`Ok(None)` without `check`).
    fn sequence(
        &self,
        state: &[T],
        out: &mut [T],
        motions: &[Isometry3<T>],
        check: bool,
    ) -> Result<Option<usize>, CoreError> {
        let mover = DepthMove { f: self.focal_px() };
        self.layout
            .sequence_with(self.pool(), &mover, self, state, out, motions, check)
    }
}
