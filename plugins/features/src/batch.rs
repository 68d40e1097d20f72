//! Image points with depth in a struct-of-arrays layout, for large point sets (dense depth
//! images): the same vision/motion link as [`Points`](crate::Points) (math §1.3), with
//! loops the compiler vectorizes.

use crate::points::RateCoefficients;
use nalgebra::{Isometry3, Matrix3, Vector3};
use vislink_core::{
    BlockLayout, Camera, ComponentKind, CoreError, Feature, Twist, displace_stepwise,
};

/// Points per block of a [`PointCloud`]'s state.
pub const LANES: usize = 8;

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
#[derive(Debug, Clone, PartialEq)]
pub struct PointCloud {
    focal_px: f64,
    /// `1/f`, so that a rate evaluation multiplies instead of dividing.
    inverse_focal: f64,
    count: usize,
    /// `(u0, v0, width, height)` when the camera has an image size.
    bounds: Option<[f64; 4]>,
    /// Jacobian block sizes: `3 · (points in the block)`.
    blocks: Vec<usize>,
    #[cfg(feature = "parallel")]
    pool: Option<Pool>,
}

/// Blocks of points per task of a parallel evaluation (24 576 numbers, 192 KiB).
#[cfg(feature = "parallel")]
const PARALLEL_BLOCKS: usize = 1024;

/// Fewest point moves (points times motions) for which a period's sequence of moves
/// ([`Feature::displace_sequence`]) goes to the pool: below, the fork-join (waking the
/// pool's threads: about 0.1 ms on the 2-core build machine) costs more than it saves
/// (one move of 100 000 points takes about 0.35 ms there, and took 0.5 ms on 2 threads).
#[cfg(feature = "parallel")]
const PARALLEL_MIN_MOVES: usize = 200_000;

/// A caller-provided rayon pool, compared by identity.
#[cfg(feature = "parallel")]
#[derive(Clone)]
struct Pool(std::sync::Arc<rayon::ThreadPool>);

#[cfg(feature = "parallel")]
impl PartialEq for Pool {
    fn eq(&self, other: &Self) -> bool {
        std::sync::Arc::ptr_eq(&self.0, &other.0)
    }
}

#[cfg(feature = "parallel")]
impl std::fmt::Debug for Pool {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "ThreadPool({} threads)", self.0.current_num_threads())
    }
}

impl PointCloud {
    /// `count` points seen by `camera` (see [`Points::new`](crate::Points::new) for the
    /// image bounds used by [`Feature::out_of_view`]). Allocates the block layout once.
    pub fn new(camera: Camera, count: usize) -> Self {
        let (u0, v0) = camera.principal_point();
        let mut blocks = vec![3 * LANES; count / LANES];
        if !count.is_multiple_of(LANES) {
            blocks.push(3 * (count % LANES));
        }
        PointCloud {
            focal_px: camera.focal_px(),
            inverse_focal: 1.0 / camera.focal_px(),
            count,
            bounds: camera.image_size().map(|(w, h)| [u0, v0, w, h]),
            blocks,
            #[cfg(feature = "parallel")]
            pool: None,
        }
    }

    /// Like [`new`](PointCloud::new), with whole-state rates ([`Feature::rate`]) and rigid
    /// transforms ([`Feature::displace`], and a period's sequence of moves from
    /// 200 000 point moves on: below, waking the threads costs more) of large clouds spread
    /// over `pool` (feature
    /// `parallel`). The thread count is the pool's, chosen by the caller
    /// (`rayon::ThreadPoolBuilder::new().num_threads(2).build()`); nothing uses rayon's
    /// global pool. The work is split into fixed tasks of 1024 blocks (8192 points)
    /// whatever the thread count, each block computed exactly as serially, so the results
    /// equal the serial ones bit for bit, and an error is the first failing block's, as
    /// serially. Chunked steps ([`Feature::rate_range`]) stay on the calling thread.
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
        camera: Camera,
        count: usize,
        pool: std::sync::Arc<rayon::ThreadPool>,
    ) -> Self {
        PointCloud {
            pool: Some(Pool(pool)),
            ..Self::new(camera, count)
        }
    }

    /// The pool to use for a state of length `len`, if any and worth it.
    #[cfg(feature = "parallel")]
    fn pool_for(&self, len: usize) -> Option<&rayon::ThreadPool> {
        self.pool
            .as_ref()
            .filter(|_| len > 2 * PARALLEL_BLOCKS * 3 * LANES)
            .map(|p| p.0.as_ref())
    }

    /// Runs `task(first block, piece)` on every piece of `PARALLEL_BLOCKS` blocks of
    /// `state` (and of `out`) on `pool`; the error of the first failing piece, if any.
    #[cfg(feature = "parallel")]
    fn in_parallel(
        pool: &rayon::ThreadPool,
        state: &[f64],
        out: &mut [f64],
        task: impl Fn(usize, &[f64], &mut [f64]) -> Result<(), CoreError> + Sync,
    ) -> Result<(), CoreError> {
        use rayon::prelude::*;
        let span = PARALLEL_BLOCKS * 3 * LANES;
        let first_error = pool.install(|| {
            state
                .par_chunks(span)
                .zip(out.par_chunks_mut(span))
                .enumerate()
                .filter_map(|(i, (s, o))| task(i * PARALLEL_BLOCKS, s, o).err().map(|e| (i, e)))
                .min_by_key(|(i, _)| *i)
        });
        match first_error {
            None => Ok(()),
            Some((_, e)) => Err(e),
        }
    }

    /// Number of points.
    pub fn count(&self) -> usize {
        self.count
    }

    /// Focal length `f`, pixels.
    pub fn focal_px(&self) -> f64 {
        self.focal_px
    }

    /// `1/f`, computed once.
    pub(crate) fn inverse_focal(&self) -> f64 {
        self.inverse_focal
    }

    /// The state index of component `axis` (0 = `X`, 1 = `Y`, 2 = `z`) of point `point`.
    pub fn index(&self, point: usize, axis: usize) -> usize {
        let (block, lane) = (point / LANES, point % LANES);
        let k = self.block_points(block);
        3 * LANES * block + axis * k + lane
    }

    /// The point and axis of state component `index` (the inverse of
    /// [`index`](PointCloud::index)).
    pub fn point_of(&self, index: usize) -> (usize, usize) {
        let block = index / (3 * LANES);
        let k = self.block_points(block).max(1);
        let within = index - 3 * LANES * block;
        (LANES * block + within % k, within / k)
    }

    fn block_points(&self, block: usize) -> usize {
        (self.count - (LANES * block).min(self.count)).min(LANES)
    }

    /// Reorders a state in [`Points`](crate::Points)' layout `(X_1, Y_1, z_1, ...)` into this
    /// cloud's layout.
    ///
    /// # Errors
    /// Wrong lengths.
    pub fn from_interleaved(&self, interleaved: &[f64], out: &mut [f64]) -> Result<(), CoreError> {
        CoreError::check_len("interleaved state", 3 * self.count, interleaved)?;
        CoreError::check_len("point-cloud state", 3 * self.count, out)?;
        for (i, p) in interleaved.chunks_exact(3).enumerate() {
            for (axis, &v) in p.iter().enumerate() {
                out[self.index(i, axis)] = v;
            }
        }
        Ok(())
    }

    /// Reorders a state of this cloud into [`Points`](crate::Points)' layout.
    ///
    /// # Errors
    /// Wrong lengths.
    pub fn to_interleaved(&self, state: &[f64], out: &mut [f64]) -> Result<(), CoreError> {
        CoreError::check_len("point-cloud state", 3 * self.count, state)?;
        CoreError::check_len("interleaved state", 3 * self.count, out)?;
        for (i, p) in out.chunks_exact_mut(3).enumerate() {
            for (axis, v) in p.iter_mut().enumerate() {
                *v = state[self.index(i, axis)];
            }
        }
        Ok(())
    }

    /// The rates of whole blocks (`state`, `out`: equal lengths, whole blocks but the last)
    /// starting at block `first` ([`rate_blocks`] with math §1.3's rates).
    fn rate_blocks(
        &self,
        first: usize,
        state: &[f64],
        twist: &Twist,
        out: &mut [f64],
    ) -> Result<(), CoreError> {
        rate_blocks(
            RateCoefficients::new(self.focal_px, self.inverse_focal, twist),
            first,
            state,
            out,
        )
    }

    /// The first point whose depth is not strictly positive (or NaN), as a typed error.
    fn check_depths(&self, state: &[f64]) -> Result<(), CoreError> {
        match state
            .chunks(3 * LANES)
            .position(|block| !depths_positive(block))
        {
            None => Ok(()),
            Some(b) => Err(depth_error(b, &state[3 * LANES * b..])),
        }
    }
}

/// Whether every depth of one block (`3k` numbers, `z` last) is strictly positive: a
/// branch-free reduction, false on NaN.
#[inline(always)]
pub(crate) fn depths_positive(block: &[f64]) -> bool {
    let k = block.len() / 3;
    block[2 * k..].iter().fold(true, |ok, &z| ok & (z > 0.0))
}

/// The error for the first bad depth of block `b` (which has one), named by point and
/// state index.
#[cold]
pub(crate) fn depth_error(b: usize, rest: &[f64]) -> CoreError {
    let block = &rest[..rest.len().min(3 * LANES)];
    let k = block.len() / 3;
    let lane = block[2 * k..]
        .iter()
        .position(|z| *z <= 0.0 || z.is_nan())
        .unwrap_or(0);
    let depth = block[2 * k + lane];
    if depth.is_nan() {
        CoreError::NonFinite {
            what: "state",
            index: 3 * LANES * b + 2 * k + lane,
            value: depth,
        }
    } else {
        CoreError::NonPositiveDepth {
            index: LANES * b + lane,
            depth,
        }
    }
}

/// Whether every `X, Y` of one block lies in `[0, w) × [0, h)` after adding `(u0, v0)`.
#[inline(always)]
pub(crate) fn block_in_view(block: &[f64], [u0, v0, w, h]: [f64; 4]) -> bool {
    let k = block.len() / 3;
    let (x, y) = (&block[..k], &block[k..2 * k]);
    x.iter().zip(y).fold(true, |ok, (&x, &y)| {
        let (u, v) = (x + u0, y + v0);
        ok & (u >= 0.0) & (u < w) & (v >= 0.0) & (v < h)
    })
}

/// The checks of [`Feature::check_state_in_view`] on a full block, lane by lane with no
/// branch (packed comparisons): whether every number is finite and every depth strictly
/// positive, and whether every point is in view ([`block_in_view`]'s comparisons).
#[inline(always)]
pub(crate) fn full_block_checks(b: &[f64; 3 * LANES], [u0, v0, w, h]: [f64; 4]) -> (bool, bool) {
    let (mut valid, mut in_view) = ([true; LANES], [true; LANES]);
    for j in 0..LANES {
        let (x, y, z) = (b[j], b[LANES + j], b[2 * LANES + j]);
        valid[j] = x.is_finite() & y.is_finite() & z.is_finite() & (z > 0.0);
        let (u, v) = (x + u0, y + v0);
        in_view[j] = (u >= 0.0) & (u < w) & (v >= 0.0) & (v < h);
    }
    (
        valid.iter().fold(true, |a, &b| a & b),
        in_view.iter().fold(true, |a, &b| a & b),
    )
}

/// One point's three rates from its three state components `(X, Y, w)` (`w` the depth
/// `z` or the inverse depth `ρ`), for the block loops shared by [`PointCloud`] and
/// [`InverseDepthCloud`](crate::InverseDepthCloud).
pub(crate) trait PointRate: Copy {
    /// Whether [`rate`](PointRate::rate) may be called with `PLANAR = true`.
    fn planar(&self) -> bool;
    /// The rates of one point; with `PLANAR`, without the terms that are exact zeros.
    fn rate<const PLANAR: bool>(&self, x: f64, y: f64, w: f64) -> [f64; 3];
}

impl PointRate for RateCoefficients {
    #[inline(always)]
    fn planar(&self) -> bool {
        RateCoefficients::planar(self)
    }

    #[inline(always)]
    fn rate<const PLANAR: bool>(&self, x: f64, y: f64, z: f64) -> [f64; 3] {
        RateCoefficients::rate::<PLANAR>(self, x, y, z)
    }
}

/// The rates `c` of whole blocks (`state`, `out`: equal lengths, whole blocks but the last)
/// starting at block `first`; each block's third components (depths) are checked just
/// before its rates (while it is in cache), the rate loop itself has no branch.
pub(crate) fn rate_blocks<C: PointRate>(
    c: C,
    first: usize,
    state: &[f64],
    out: &mut [f64],
) -> Result<(), CoreError> {
    for (b, (s, o)) in state
        .chunks(3 * LANES)
        .zip(out.chunks_mut(3 * LANES))
        .enumerate()
    {
        // Full blocks as fixed-size arrays: a constant trip count the compiler vectorizes
        // (the depth check too).
        let checked = match (
            <&[f64; 3 * LANES]>::try_from(s),
            <&mut [f64; 3 * LANES]>::try_from(&mut *o),
        ) {
            (Ok(s), Ok(o)) => {
                let positive = s[2 * LANES..].iter().fold(true, |ok, &z| ok & (z > 0.0));
                if positive {
                    if c.planar() {
                        rate_full::<true, C>(c, s, o);
                    } else {
                        rate_full::<false, C>(c, s, o);
                    }
                }
                positive
            }
            _ => {
                let positive = depths_positive(s);
                if positive {
                    if c.planar() {
                        rate_block::<true, C>(c, s, o);
                    } else {
                        rate_block::<false, C>(c, s, o);
                    }
                }
                positive
            }
        };
        if !checked {
            return Err(depth_error(first + b, s));
        }
    }
    Ok(())
}

/// The rates `c` of the `k` points of one block (math §1.3), branch-free.
#[inline(always)]
fn rate_block<const PLANAR: bool, C: PointRate>(c: C, state: &[f64], out: &mut [f64]) {
    let k = state.len() / 3;
    let (x, rest) = state.split_at(k);
    let (y, z) = rest.split_at(k);
    let (ox, rest) = out.split_at_mut(k);
    let (oy, oz) = rest.split_at_mut(k);
    let lanes = x.iter().zip(y).zip(z).zip(ox).zip(oy).zip(oz);
    for (((((&x, &y), &z), ox), oy), oz) in lanes {
        [*ox, *oy, *oz] = c.rate::<PLANAR>(x, y, z);
    }
}

/// [`rate_block`] on a full block of [`LANES`] points, with the same operations.
#[inline(always)]
fn rate_full<const PLANAR: bool, C: PointRate>(
    c: C,
    s: &[f64; 3 * LANES],
    o: &mut [f64; 3 * LANES],
) {
    for j in 0..LANES {
        let [x_dot, y_dot, z_dot] = c.rate::<PLANAR>(s[j], s[LANES + j], s[2 * LANES + j]);
        o[j] = x_dot;
        o[LANES + j] = y_dot;
        o[2 * LANES + j] = z_dot;
    }
}

/// [`displace_block`] on a full block of [`LANES`] points, with the same operations.
#[inline(always)]
fn displace_full(f: f64, m: &Matrix3<f64>, t: &Vector3<f64>, s: &mut [f64; 3 * LANES]) {
    for j in 0..LANES {
        let [qx, qy, qz] = moved(m, t, s[j], s[LANES + j], s[2 * LANES + j]);
        let scale = f / qz;
        s[j] = qx * scale;
        s[LANES + j] = qy * scale;
        s[2 * LANES + j] = qz;
    }
}

/// Moves whole blocks (the first being block `first`) by `p_new = R p + t` and reprojects
/// them; each block's depths are checked before and after its move, while it is in cache.
fn displace_blocks(
    f: f64,
    r: &Matrix3<f64>,
    t: &Vector3<f64>,
    first: usize,
    state: &mut [f64],
) -> Result<(), CoreError> {
    for (b, s) in state.chunks_mut(3 * LANES).enumerate() {
        if !depths_positive(s) {
            return Err(depth_error(first + b, s));
        }
        match <&mut [f64; 3 * LANES]>::try_from(&mut *s) {
            Ok(full) => displace_full(f, r, t, full),
            Err(_) => displace_block(f, r, t, s),
        }
        if !depths_positive(s) {
            return Err(depth_error(first + b, s));
        }
    }
    Ok(())
}

/// [`displace_full`] from `src` into `dst` (the same operations).
#[inline(always)]
fn displace_full_from(
    f: f64,
    m: &Matrix3<f64>,
    t: &Vector3<f64>,
    src: &[f64; 3 * LANES],
    dst: &mut [f64; 3 * LANES],
) {
    for j in 0..LANES {
        let [qx, qy, qz] = moved(m, t, src[j], src[LANES + j], src[2 * LANES + j]);
        let scale = f / qz;
        dst[j] = qx * scale;
        dst[LANES + j] = qy * scale;
        dst[2 * LANES + j] = qz;
    }
}

/// [`displace_blocks`] from `state` into `out` (equal lengths), block by block.
fn displace_blocks_from(
    f: f64,
    r: &Matrix3<f64>,
    t: &Vector3<f64>,
    state: &[f64],
    out: &mut [f64],
) -> Result<(), CoreError> {
    let blocks = state.chunks(3 * LANES).zip(out.chunks_mut(3 * LANES));
    for (b, (s, o)) in blocks.enumerate() {
        if !depths_positive(s) {
            return Err(depth_error(b, s));
        }
        match (
            <&[f64; 3 * LANES]>::try_from(s),
            <&mut [f64; 3 * LANES]>::try_from(&mut *o),
        ) {
            (Ok(src), Ok(dst)) => displace_full_from(f, r, t, src, dst),
            _ => {
                o.copy_from_slice(s);
                displace_block(f, r, t, o);
            }
        }
        if !depths_positive(o) {
            return Err(depth_error(b, o));
        }
    }
    Ok(())
}

/// Motions per pass of [`displace_sequence_blocks`] (their matrices are kept on the stack).
const SEQUENCE: usize = 16;

/// The rigid transform `p_new = R p + t` of a motion (the inverse of the camera's), as
/// `(M, t)` with `M = R diag(1/f, 1/f, 1)`: a point `(X, Y, z)` of the image moves to
/// `q = z M (X, Y, 1) + t` ([`moved`]), since `p = z (X/f, Y/f, 1)`.
fn transform(motion: &Isometry3<f64>, f: f64) -> (Matrix3<f64>, Vector3<f64>) {
    let inverse = motion.inverse();
    let r = inverse.rotation.to_rotation_matrix().into_inner();
    let m = Matrix3::new(
        r[(0, 0)] / f,
        r[(0, 1)] / f,
        r[(0, 2)],
        r[(1, 0)] / f,
        r[(1, 1)] / f,
        r[(1, 2)],
        r[(2, 0)] / f,
        r[(2, 1)] / f,
        r[(2, 2)],
    );
    (m, inverse.translation.vector)
}

/// The moved 3D point `q = z M (X, Y, 1) + t` of the image point `(X, Y, z)` ([`transform`]'s
/// `(M, t)`): 11 operations, against 14 for projecting out `p` first.
#[inline(always)]
fn moved(m: &Matrix3<f64>, t: &Vector3<f64>, x: f64, y: f64, z: f64) -> [f64; 3] {
    let ux = m[(0, 0)] * x + m[(0, 1)] * y + m[(0, 2)];
    let uy = m[(1, 0)] * x + m[(1, 1)] * y + m[(1, 2)];
    let uz = m[(2, 0)] * x + m[(2, 1)] * y + m[(2, 2)];
    [z * ux + t.x, z * uy + t.y, z * uz + t.z]
}

/// What one pass of a sequence of moves found: every depth strictly positive before and
/// after each move (`moved`), and, if asked, the end state's checks
/// ([`full_block_checks`]: `valid`, and the first block with a point out of view,
/// `first_out`, `usize::MAX` if none).
#[derive(Debug, Clone, Copy)]
struct Found {
    moved: bool,
    valid: bool,
    first_out: usize,
}

impl Found {
    const ALL: Found = Found {
        moved: true,
        valid: true,
        first_out: usize::MAX,
    };

    fn and(self, other: Found) -> Found {
        Found {
            moved: self.moved & other.moved,
            valid: self.valid & other.valid,
            first_out: self.first_out.min(other.first_out),
        }
    }
}

/// How a batch layout's blocks move rigidly, for [`displace_sequence_blocks`]: the
/// per-motion transform `(M, t)` and its application to a full block, out of place, and
/// to a short last block. `PointCloud`'s `(X, Y, z)` blocks ([`DepthMove`]) and
/// `InverseDepthCloud`'s `(X, Y, ρ)` blocks share the pass, its checks and its pool.
pub(crate) trait BlockMove: Sync {
    /// The transform of one motion (the inverse of the camera's).
    fn transform(&self, motion: &Isometry3<f64>) -> (Matrix3<f64>, Vector3<f64>);
    /// Moves a full block in place.
    fn full(&self, m: &Matrix3<f64>, t: &Vector3<f64>, block: &mut [f64; 3 * LANES]);
    /// Moves `src` into `dst` (the operations of a copy, then [`full`](BlockMove::full)).
    #[inline(always)]
    fn full_from(
        &self,
        m: &Matrix3<f64>,
        t: &Vector3<f64>,
        src: &[f64; 3 * LANES],
        dst: &mut [f64; 3 * LANES],
    ) {
        *dst = *src;
        self.full(m, t, dst);
    }
    /// Moves a short block (fewer than [`LANES`] points) in place.
    fn partial(&self, m: &Matrix3<f64>, t: &Vector3<f64>, block: &mut [f64]);
}

/// `PointCloud`'s move of `(X, Y, z)` blocks for a camera of focal length `f` ([`transform`],
/// [`moved`]).
pub(crate) struct DepthMove {
    f: f64,
}

impl BlockMove for DepthMove {
    fn transform(&self, motion: &Isometry3<f64>) -> (Matrix3<f64>, Vector3<f64>) {
        transform(motion, self.f)
    }
    #[inline(always)]
    fn full(&self, m: &Matrix3<f64>, t: &Vector3<f64>, block: &mut [f64; 3 * LANES]) {
        displace_full(self.f, m, t, block);
    }
    #[inline(always)]
    fn full_from(
        &self,
        m: &Matrix3<f64>,
        t: &Vector3<f64>,
        src: &[f64; 3 * LANES],
        dst: &mut [f64; 3 * LANES],
    ) {
        displace_full_from(self.f, m, t, src, dst);
    }
    #[inline(always)]
    fn partial(&self, m: &Matrix3<f64>, t: &Vector3<f64>, block: &mut [f64]) {
        displace_block(self.f, m, t, block);
    }
}

/// Moves the blocks of `out` by every transform in turn, block by block (each block in
/// cache for all of them), reading each block first from `state` if given (the
/// operations of [`displace_blocks_from`], then of [`displace_blocks`]); with `end`, also
/// checks each moved block as [`Feature::check_state_in_view`] does (`Some(bounds)` of
/// the image, or `None` for the state's validity alone) while it is in cache.
fn displace_sequence_blocks<M: BlockMove>(
    mover: &M,
    transforms: &[(Matrix3<f64>, Vector3<f64>)],
    state: Option<&[f64]>,
    out: &mut [f64],
    end: Option<Option<[f64; 4]>>,
    first_block: usize,
) -> Found {
    let mut found = Found::ALL;
    for (b, o) in out.chunks_mut(3 * LANES).enumerate() {
        let block = first_block + b;
        let start = 3 * LANES * b;
        let s = state.map(|s| &s[start..start + o.len()]);
        let mut moves = transforms.iter();
        match <&mut [f64; 3 * LANES]>::try_from(&mut *o) {
            Ok(dst) => {
                if let Some(src) = s.and_then(|s| <&[f64; 3 * LANES]>::try_from(s).ok()) {
                    found.moved &= depths_positive(src);
                    if let Some((r, t)) = moves.next() {
                        mover.full_from(r, t, src, dst);
                        found.moved &= depths_positive(dst);
                    }
                } else {
                    found.moved &= depths_positive(dst);
                }
                for (r, t) in moves {
                    mover.full(r, t, dst);
                    found.moved &= depths_positive(dst);
                }
                if let Some(bounds) = end {
                    let (valid, in_view) =
                        full_block_checks(dst, bounds.unwrap_or([0.0, 0.0, 1.0, 1.0]));
                    found.valid &= valid;
                    if !(in_view | bounds.is_none()) {
                        found.first_out = found.first_out.min(block);
                    }
                }
            }
            Err(_) => {
                if let Some(s) = s {
                    o.copy_from_slice(s);
                }
                found.moved &= depths_positive(o);
                for (r, t) in moves {
                    mover.partial(r, t, o);
                    found.moved &= depths_positive(o);
                }
                if let Some(bounds) = end {
                    found.valid &=
                        o.iter().fold(true, |ok, v| ok & v.is_finite()) & depths_positive(o);
                    if let Some(bounds) = bounds
                        && !block_in_view(o, bounds)
                    {
                        found.first_out = found.first_out.min(block);
                    }
                }
            }
        }
    }
    found
}

/// Moves the `k` points of one block by `p_new = R p + t` and reprojects them.
#[inline(always)]
fn displace_block(f: f64, m: &Matrix3<f64>, t: &Vector3<f64>, state: &mut [f64]) {
    let k = state.len() / 3;
    let (x, rest) = state.split_at_mut(k);
    let (y, z) = rest.split_at_mut(k);
    for ((x, y), z) in x.iter_mut().zip(y.iter_mut()).zip(z.iter_mut()) {
        let [qx, qy, qz] = moved(m, t, *x, *y, *z);
        let s = f / qz;
        *x = qx * s;
        *y = qy * s;
        *z = qz;
    }
}

/// Checks a [`Feature::rate_range`] call on a batch layout of `dim` numbers: the range
/// `offset .. offset + state.len()` is whole blocks inside the state (the last block may be
/// short at the state's end) and `out` has its length. Returns the range's first block.
pub(crate) fn check_block_range(
    dim: usize,
    offset: usize,
    state: &[f64],
    out: &[f64],
) -> Result<usize, CoreError> {
    let end = offset.saturating_add(state.len());
    let aligned =
        offset.is_multiple_of(3 * LANES) && (state.len().is_multiple_of(3 * LANES) || end == dim);
    if !aligned || end > dim {
        return Err(CoreError::DimensionMismatch {
            what: "rate range (whole blocks of 8 points inside the state)",
            expected: dim,
            got: end,
        });
    }
    CoreError::check_len("rate range output", state.len(), out)?;
    Ok(offset / (3 * LANES))
}

/// Checks that a rate Jacobian's output holds the `needed` numbers of its block storage.
pub(crate) fn check_block_storage(needed: usize, out: &[f64]) -> Result<(), CoreError> {
    if out.len() < needed {
        return Err(CoreError::DimensionMismatch {
            what: "rate Jacobian output",
            expected: needed,
            got: out.len(),
        });
    }
    Ok(())
}

/// Writes a batch layout's rate Jacobian: for each block of `k` points, its dense
/// `3k × 3k` block (row-major, zero between different points), with point `lane`'s `3 × 3`
/// derivatives `entries(c0, c1, c2)` (row-major, from its three components) placed at its
/// interleaved rows and columns `c k + lane`.
pub(crate) fn place_point_blocks(
    state: &[f64],
    out: &mut [f64],
    entries: impl Fn(f64, f64, f64) -> [f64; 9],
) {
    let mut start = 0;
    for s in state.chunks(3 * LANES) {
        let k = s.len() / 3;
        let n = 3 * k;
        let m = &mut out[start..start + n * n];
        m.fill(0.0);
        for lane in 0..k {
            let e = entries(s[lane], s[k + lane], s[2 * k + lane]);
            for row in 0..3 {
                for col in 0..3 {
                    m[(row * k + lane) * n + col * k + lane] = e[3 * row + col];
                }
            }
        }
        start += n * n;
    }
}

impl Feature for PointCloud {
    fn name(&self) -> String {
        format!("point-cloud({})", self.count)
    }

    fn dim(&self) -> usize {
        3 * self.count
    }

    fn component_kind(&self, index: usize) -> ComponentKind {
        if self.point_of(index).1 == 2 {
            ComponentKind::Hidden
        } else {
            ComponentKind::Measured
        }
    }

    fn component_name(&self, index: usize) -> String {
        let (point, axis) = self.point_of(index);
        format!("{}{}", ["X", "Y", "Z"][axis.min(2)], point + 1)
    }

    /// Length, finiteness and positive depths, in one branch-free pass (the offender is
    /// The points' `X, Y` and `z` in this feature's block layout.
    fn observe(
        &self,
        points: &[nalgebra::Point3<f64>],
        state: &mut [f64],
    ) -> Result<(), CoreError> {
        if points.len() != self.count() {
            return Err(CoreError::DimensionMismatch {
                what: "camera-frame points",
                expected: self.count(),
                got: points.len(),
            });
        }
        CoreError::check_len("state", self.dim(), state)?;
        let f = self.focal_px();
        for (i, p) in points.iter().enumerate() {
            if p.z.is_nan() || p.z <= 0.0 {
                return Err(CoreError::NonPositiveDepth {
                    index: i,
                    depth: p.z,
                });
            }
            state[self.index(i, 0)] = f * p.x / p.z;
            state[self.index(i, 1)] = f * p.y / p.z;
            state[self.index(i, 2)] = p.z;
        }
        Ok(())
    }

    /// searched only on failure).
    fn check_state(&self, state: &[f64]) -> Result<(), CoreError> {
        CoreError::check_len("state", self.dim(), state)?;
        let valid = state.chunks(3 * LANES).fold(true, |ok, block| {
            let finite = block.iter().fold(true, |ok, v| ok & v.is_finite());
            ok & finite & depths_positive(block)
        });
        if valid {
            return Ok(());
        }
        CoreError::check_finite("state", state)?;
        self.check_depths(state)
    }

    fn rate(&self, state: &[f64], twist: &Twist, out: &mut [f64]) -> Result<(), CoreError> {
        CoreError::check_len("state", self.dim(), state)?;
        CoreError::check_len("rate output", self.dim(), out)?;
        #[cfg(feature = "parallel")]
        if let Some(pool) = self.pool_for(state.len()) {
            return Self::in_parallel(pool, state, out, |first, s, o| {
                self.rate_blocks(first, s, twist, o)
            });
        }
        self.rate_blocks(0, state, twist, out)
    }

    /// Blocks of 8 points are separable: chunks of 24 components.
    fn separable_granule(&self) -> Option<usize> {
        Some(3 * LANES)
    }

    fn rate_range(
        &self,
        offset: usize,
        state: &[f64],
        twist: &Twist,
        out: &mut [f64],
    ) -> Result<(), CoreError> {
        let first = check_block_range(self.dim(), offset, state, out)?;
        self.rate_blocks(first, state, twist, out)
    }

    fn interaction(&self, state: &[f64], out: &mut [f64]) -> Result<(), CoreError> {
        CoreError::check_len("state", self.dim(), state)?;
        CoreError::check_len("interaction output", 6 * self.dim(), out)?;
        self.check_depths(state)?;
        let f = self.focal_px;
        for i in 0..self.count {
            let (ix, iy, iz) = (self.index(i, 0), self.index(i, 1), self.index(i, 2));
            let (x, y, z) = (state[ix], state[iy], state[iz]);
            out[6 * ix..6 * ix + 6].copy_from_slice(&[
                -f / z,
                0.0,
                x / z,
                x * y / f,
                -(f + x * x / f),
                y,
            ]);
            out[6 * iy..6 * iy + 6].copy_from_slice(&[
                0.0,
                -f / z,
                y / z,
                f + y * y / f,
                -x * y / f,
                -x,
            ]);
            out[6 * iz..6 * iz + 6].copy_from_slice(&[0.0, 0.0, -1.0, -z * y / f, z * x / f, 0.0]);
        }
        Ok(())
    }

    fn jacobian_layout(&self) -> BlockLayout<'_> {
        BlockLayout::Blocks(&self.blocks)
    }

    fn rate_jacobian_scratch(&self) -> usize {
        0
    }

    /// The analytic 3×3 blocks of math §1.3, placed in each block of points' dense
    /// `3k × 3k` block (zero between different points).
    fn rate_jacobian(
        &self,
        state: &[f64],
        twist: &Twist,
        out: &mut [f64],
        _scratch: &mut [f64],
    ) -> Result<(), CoreError> {
        CoreError::check_len("state", self.dim(), state)?;
        check_block_storage(self.jacobian_layout().storage_len(self.dim()), out)?;
        self.check_depths(state)?;
        let f = self.focal_px;
        let [vx, vy, vz, wx, wy, wz] = twist.to_array();
        place_point_blocks(state, out, |x, y, z| {
            let z2 = z * z;
            [
                vz / z + y * wx / f - 2.0 * x * wy / f,
                x * wx / f + wz,
                (f * vx - x * vz) / z2,
                -y * wy / f - wz,
                vz / z + 2.0 * y * wx / f - x * wy / f,
                (f * vy - y * vz) / z2,
                z * wy / f,
                -z * wx / f,
                (x * wy - y * wx) / f,
            ]
        });
        Ok(())
    }

    /// The `X` (or `Y`) component of the first point (in point order) outside the image, if
    /// the camera has an image size.
    fn out_of_view(&self, state: &[f64]) -> Option<usize> {
        let bounds = self.bounds?;
        if state.len() != self.dim() {
            return None;
        }
        let first = state
            .chunks(3 * LANES)
            .position(|block| !block_in_view(block, bounds))?;
        self.first_out_of_view_from(state, first)
    }

    /// One pass over the blocks for both checks (each block's finiteness, depths and
    /// bounds while it is in cache); only a state failing one of them is looked at again,
    /// by [`check_state`](Feature::check_state) and [`out_of_view`](Feature::out_of_view).
    fn check_state_in_view(&self, state: &[f64]) -> Result<Option<usize>, CoreError> {
        let Some(bounds) = self.bounds else {
            self.check_state(state)?;
            return Ok(None);
        };
        CoreError::check_len("state", self.dim(), state)?;
        // The first block with a point out of view is kept, so that finding the point
        // looks at that block only.
        let (valid, first_out) = state.chunks(3 * LANES).enumerate().fold(
            (true, usize::MAX),
            |(ok, first_out), (b, block)| {
                let (valid, in_view) = match <&[f64; 3 * LANES]>::try_from(block) {
                    Ok(full) => full_block_checks(full, bounds),
                    Err(_) => (
                        block.iter().fold(true, |ok, v| ok & v.is_finite())
                            & depths_positive(block),
                        block_in_view(block, bounds),
                    ),
                };
                (
                    ok & valid,
                    if in_view { first_out } else { first_out.min(b) },
                )
            },
        );
        if !valid {
            self.check_state(state)?;
        }
        Ok(match first_out {
            usize::MAX => None,
            block => self.first_out_of_view_from(state, block),
        })
    }

    /// Moves every point rigidly, `p_new = motion⁻¹ p_old`, and reprojects (one rigid
    /// transform per point, 8 points at a time).
    fn displace(&self, state: &mut [f64], motion: &Isometry3<f64>) -> Result<(), CoreError> {
        CoreError::check_len("state", self.dim(), state)?;
        let f = self.focal_px;
        let (r, t) = transform(motion, f);
        #[cfg(feature = "parallel")]
        if let Some(pool) = self.pool_for(state.len()) {
            use rayon::prelude::*;
            let span = PARALLEL_BLOCKS * 3 * LANES;
            let first_error = pool.install(|| {
                state
                    .par_chunks_mut(span)
                    .enumerate()
                    .filter_map(|(i, s)| {
                        displace_blocks(f, &r, &t, i * PARALLEL_BLOCKS, s)
                            .err()
                            .map(|e| (i, e))
                    })
                    .min_by_key(|(i, _)| *i)
            });
            return match first_error {
                None => Ok(()),
                Some((_, e)) => Err(e),
            };
        }
        displace_blocks(f, &r, &t, 0, state)
    }

    /// [`displace`](Feature::displace) reading `state` and writing `out` in one pass (the
    /// same operations and checks, block by block). With a thread pool on a large cloud:
    /// the copy and the parallel [`displace`](Feature::displace).
    fn displace_from(
        &self,
        state: &[f64],
        out: &mut [f64],
        motion: &Isometry3<f64>,
    ) -> Result<(), CoreError> {
        CoreError::check_len("state", self.dim(), state)?;
        CoreError::check_len("displaced state", self.dim(), out)?;
        #[cfg(feature = "parallel")]
        if self.pool_for(state.len()).is_some() {
            out.copy_from_slice(state);
            return self.displace(out, motion);
        }
        let (r, t) = transform(motion, self.focal_px);
        displace_blocks_from(self.focal_px, &r, &t, state, out)
    }

    /// Every motion of one block of 8 points while it is in cache, then the next block
    /// (up to 16 motions per pass over the state; on the pool for a large cloud), with the
    /// operations of the stepwise moves, so their result bit for bit. If a depth fails,
    /// the moves are made again stepwise ([`displace_stepwise`]) for the stepwise error.
    fn displace_sequence(
        &self,
        state: &[f64],
        out: &mut [f64],
        motions: &[Isometry3<f64>],
    ) -> Result<(), CoreError> {
        self.sequence(state, out, motions, false).map(|_| ())
    }

    /// The end state's checks made in the last pass of the moves, block by block while
    /// each is in cache: one pass over the state for the whole period.
    fn displace_sequence_in_view(
        &self,
        state: &[f64],
        out: &mut [f64],
        motions: &[Isometry3<f64>],
    ) -> Result<Option<usize>, CoreError> {
        self.sequence(state, out, motions, true)
    }
}

impl PointCloud {
    /// The first component out of view, looking from block `block` on (every block before
    /// it known to be in view); `state` of the cloud's length, the camera with bounds.
    pub(crate) fn first_out_of_view_from(&self, state: &[f64], block: usize) -> Option<usize> {
        let [u0, v0, w, h] = self.bounds?;
        (LANES * block..self.count).find_map(|i| {
            let (ix, iy) = (self.index(i, 0), self.index(i, 1));
            if !(0.0..w).contains(&(state[ix] + u0)) {
                Some(ix)
            } else if !(0.0..h).contains(&(state[iy] + v0)) {
                Some(iy)
            } else {
                None
            }
        })
    }

    /// [`Feature::displace_sequence`], and with `check` the end state's
    /// [`Feature::check_state_in_view`] in the same pass (`Ok(None)` without `check`).
    fn sequence(
        &self,
        state: &[f64],
        out: &mut [f64],
        motions: &[Isometry3<f64>],
        check: bool,
    ) -> Result<Option<usize>, CoreError> {
        let mover = DepthMove { f: self.focal_px };
        self.sequence_with(&mover, self, state, out, motions, check)
    }

    /// The period's moves of `feature`, a feature in this layout whose blocks `mover` moves
    /// (on the pool for a large cloud): [`Feature::displace_sequence`], and with `check`
    /// the end state's [`Feature::check_state_in_view`], in one pass per 16 motions. The
    /// stepwise fallback and the errors are `feature`'s.
    pub(crate) fn sequence_with<M: BlockMove, F: Feature + ?Sized>(
        &self,
        mover: &M,
        feature: &F,
        state: &[f64],
        out: &mut [f64],
        motions: &[Isometry3<f64>],
        check: bool,
    ) -> Result<Option<usize>, CoreError> {
        CoreError::check_len("state", self.dim(), state)?;
        CoreError::check_len("displaced state", self.dim(), out)?;
        if motions.is_empty() {
            out.copy_from_slice(state);
            return if check {
                feature.check_state_in_view(out)
            } else {
                Ok(None)
            };
        }
        let mut found = Found::ALL;
        let groups = motions.len().div_ceil(SEQUENCE).max(1);
        for g in 0..groups {
            let group = &motions
                [(g * SEQUENCE).min(motions.len())..((g + 1) * SEQUENCE).min(motions.len())];
            let mut transforms = [(Matrix3::identity(), Vector3::zeros()); SEQUENCE];
            for (tr, motion) in transforms.iter_mut().zip(group) {
                *tr = mover.transform(motion);
            }
            let transforms = &transforms[..group.len()];
            // The first group reads `state`; a later one moves `out` further in place.
            let source = (g == 0).then_some(state);
            let end = (check && g + 1 == groups).then_some(self.bounds);
            #[cfg(feature = "parallel")]
            if let Some(pool) = self
                .pool_for(state.len())
                .filter(|_| self.count.saturating_mul(motions.len()) >= PARALLEL_MIN_MOVES)
            {
                use rayon::prelude::*;
                let span = PARALLEL_BLOCKS * 3 * LANES;
                found = found.and(pool.install(|| {
                    out.par_chunks_mut(span)
                        .enumerate()
                        .map(|(i, o)| {
                            let s = source.map(|s| &s[i * span..i * span + o.len()]);
                            displace_sequence_blocks(
                                mover,
                                transforms,
                                s,
                                o,
                                end,
                                i * PARALLEL_BLOCKS,
                            )
                        })
                        .reduce(|| Found::ALL, Found::and)
                }));
                continue;
            }
            found = found.and(displace_sequence_blocks(
                mover, transforms, source, out, end, 0,
            ));
        }
        if !found.moved {
            displace_stepwise(feature, state, out, motions)?;
        }
        if !check {
            return Ok(None);
        }
        if !found.valid {
            feature.check_state(out)?;
        }
        Ok(match found.first_out {
            usize::MAX => None,
            block => self.first_out_of_view_from(out, block),
        })
    }
}
