//! Rigid moves of whole blocks of points: one transform per motion, applied 8 points at a
//! time, and a period's sequence of moves in one pass per 16 motions.

use super::layout::{
    CloudLayout, LANES, block_in_view, depth_error, depths_positive, full_block_checks,
};
use super::pool::Pool;
#[cfg(feature = "parallel")]
use super::pool::{PARALLEL_MIN_MOVES, fold_in_parallel};
use super::rates::lanes;
use crate::point::{depth_transform, moved_depth};
use nalgebra::{Isometry3, Matrix3, Vector3};
use vislink_core::kernels::displace_stepwise;
use vislink_core::simd::{MulAdd, SimdKernel, SimdPath};
use vislink_core::{CoreError, FeatureKernels, RigidFeature, Scalar};

/// [`displace_block`] on a full block of [`LANES`] points, with the same operations.
#[inline(always)]
fn displace_full<T: Scalar, A: MulAdd>(
    f: T,
    m: &Matrix3<T>,
    t: &Vector3<T>,
    s: &mut [T; 3 * LANES],
) {
    displace_lanes::<T, A>(f, m, t, None, s);
}

/// A full block moved and reprojected into `dst`, read from `src` (out of place) or from
/// `dst` itself (`None`, in place): the same operations either way (the choice is a
/// constant where it is inlined).
#[inline(always)]
fn displace_lanes<T: Scalar, A: MulAdd>(
    f: T,
    m: &Matrix3<T>,
    t: &Vector3<T>,
    src: Option<&[T; 3 * LANES]>,
    dst: &mut [T; 3 * LANES],
) {
    // One array per component in and out (see `rate_full`): packed instructions of the
    // path's width.
    let [x, y, z] = lanes(src.unwrap_or(dst));
    let mut moved_lanes = [[T::zero(); LANES]; 3];
    for j in 0..LANES {
        let [mx, my, mz] = moved_depth::<T, A>(f, m, t, x[j], y[j], z[j]);
        moved_lanes[0][j] = mx;
        moved_lanes[1][j] = my;
        moved_lanes[2][j] = mz;
    }
    for (d, r) in dst.chunks_exact_mut(LANES).zip(&moved_lanes) {
        d.copy_from_slice(r);
    }
}

/// Moves the whole blocks of `out` (the first being block `first`) by the transform
/// `(m, t)` of `mover`, reading each block first from `state` if given (out of place, equal
/// lengths) or from `out` itself (in place), on `path` (the whole state's, chosen by the
/// caller); each block's depths are checked before and after its move, while it is in
/// cache, and the first failing block is named. Both batch layouts' single moves.
pub(crate) fn displace_blocks<T: Scalar, M: BlockMove<T>>(
    path: SimdPath,
    mover: &M,
    (m, t): (&Matrix3<T>, &Vector3<T>),
    first: usize,
    state: Option<&[T]>,
    out: &mut [T],
) -> Result<(), CoreError> {
    path.run(DisplaceBlocks {
        mover,
        m,
        t,
        first,
        state,
        out,
    })
}

/// [`displace_blocks`]' arguments, as a kernel of the SIMD paths.
struct DisplaceBlocks<'a, T: Scalar, M> {
    mover: &'a M,
    m: &'a Matrix3<T>,
    t: &'a Vector3<T>,
    first: usize,
    state: Option<&'a [T]>,
    out: &'a mut [T],
}

impl<T: Scalar, M: BlockMove<T>> SimdKernel for DisplaceBlocks<'_, T, M> {
    type Output = Result<(), CoreError>;

    #[inline(always)]
    fn run<A: MulAdd>(self) -> Self::Output {
        let DisplaceBlocks {
            mover,
            m,
            t,
            first,
            state,
            out,
        } = self;
        for (b, o) in out.chunks_mut(3 * LANES).enumerate() {
            let start = 3 * LANES * b;
            let s = state.map(|s| &s[start..start + o.len()]);
            let before = s.unwrap_or(&*o);
            if !depths_positive(before) {
                return Err(depth_error(first + b, before));
            }
            match <&mut [T; 3 * LANES]>::try_from(&mut *o) {
                Ok(dst) => match s.and_then(|s| <&[T; 3 * LANES]>::try_from(s).ok()) {
                    Some(src) => mover.full_from::<A>(m, t, src, dst),
                    None => mover.full::<A>(m, t, dst),
                },
                Err(_) => {
                    if let Some(s) = s {
                        o.copy_from_slice(s);
                    }
                    mover.partial::<A>(m, t, o);
                }
            }
            if !depths_positive(o) {
                return Err(depth_error(first + b, o));
            }
        }
        Ok(())
    }
}

/// [`displace_full`] from `src` into `dst` (the same operations).
#[inline(always)]
fn displace_full_from<T: Scalar, A: MulAdd>(
    f: T,
    m: &Matrix3<T>,
    t: &Vector3<T>,
    src: &[T; 3 * LANES],
    dst: &mut [T; 3 * LANES],
) {
    displace_lanes::<T, A>(f, m, t, Some(src), dst);
}

/// Motions per pass of [`displace_sequence_blocks`] (their matrices are kept on the stack).
const SEQUENCE: usize = 16;

/// What one pass of a sequence of moves found: every depth strictly positive before and
/// after each move (`moved`), and, if asked, the end state's checks
/// ([`full_block_checks`]: `valid`, and the first block with a point out of view,
/// `first_out`, `usize::MAX` if none).
#[derive(Debug, Clone, Copy)]
struct PassChecks {
    moved: bool,
    valid: bool,
    first_out: usize,
}

impl PassChecks {
    const ALL: PassChecks = PassChecks {
        moved: true,
        valid: true,
        first_out: usize::MAX,
    };

    fn and(self, other: PassChecks) -> PassChecks {
        PassChecks {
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
pub(crate) trait BlockMove<T: Scalar>: Sync {
    /// The transform of one motion (the inverse of the camera's).
    fn transform(&self, motion: &Isometry3<T>) -> (Matrix3<T>, Vector3<T>);
    /// Moves a full block in place, with multiply-add `A`.
    fn full<A: MulAdd>(&self, m: &Matrix3<T>, t: &Vector3<T>, block: &mut [T; 3 * LANES]);
    /// Moves `src` into `dst` (the operations of a copy, then [`full`](BlockMove::full)).
    #[inline(always)]
    fn full_from<A: MulAdd>(
        &self,
        m: &Matrix3<T>,
        t: &Vector3<T>,
        src: &[T; 3 * LANES],
        dst: &mut [T; 3 * LANES],
    ) {
        *dst = *src;
        self.full::<A>(m, t, dst);
    }
    /// Moves a short block (fewer than [`LANES`] points) in place.
    fn partial<A: MulAdd>(&self, m: &Matrix3<T>, t: &Vector3<T>, block: &mut [T]);
}

/// `PointCloud`'s move of `(X, Y, z)` blocks for a camera of focal length `f` ([`depth_transform`],
/// [`moved_depth`]).
pub(crate) struct DepthMove<T: Scalar> {
    /// Focal length `f`, pixels.
    pub(crate) f: T,
}

impl<T: Scalar> BlockMove<T> for DepthMove<T> {
    fn transform(&self, motion: &Isometry3<T>) -> (Matrix3<T>, Vector3<T>) {
        depth_transform(motion, self.f)
    }
    #[inline(always)]
    fn full<A: MulAdd>(&self, m: &Matrix3<T>, t: &Vector3<T>, block: &mut [T; 3 * LANES]) {
        displace_full::<T, A>(self.f, m, t, block);
    }
    #[inline(always)]
    fn full_from<A: MulAdd>(
        &self,
        m: &Matrix3<T>,
        t: &Vector3<T>,
        src: &[T; 3 * LANES],
        dst: &mut [T; 3 * LANES],
    ) {
        displace_full_from::<T, A>(self.f, m, t, src, dst);
    }
    #[inline(always)]
    fn partial<A: MulAdd>(&self, m: &Matrix3<T>, t: &Vector3<T>, block: &mut [T]) {
        displace_block::<T, A>(self.f, m, t, block);
    }
}

/// Moves the blocks of `out` by every transform in turn, block by block (each block in
/// cache for all of them), reading each block first from `state` if given (the
/// operations of [`displace_blocks_from`], then of [`displace_blocks`]); with `end`, also
/// checks each moved block as [`FeatureKernels::check_state_in_view`] does (`Some(bounds)` of
/// the image, or `None` for the state's validity alone) while it is in cache. On `path`
/// (the whole state's, chosen by the caller).
fn displace_sequence_blocks<T: Scalar, M: BlockMove<T>>(
    path: SimdPath,
    mover: &M,
    transforms: &[(Matrix3<T>, Vector3<T>)],
    state: Option<&[T]>,
    out: &mut [T],
    end: Option<Option<[T; 4]>>,
    first_block: usize,
) -> PassChecks {
    path.run(SequenceBlocks {
        mover,
        transforms,
        state,
        out,
        end,
        first_block,
    })
}

/// [`displace_sequence_blocks`]' arguments, as a kernel of the SIMD paths.
struct SequenceBlocks<'a, T: Scalar, M> {
    mover: &'a M,
    transforms: &'a [(Matrix3<T>, Vector3<T>)],
    state: Option<&'a [T]>,
    out: &'a mut [T],
    end: Option<Option<[T; 4]>>,
    first_block: usize,
}

impl<T: Scalar, M: BlockMove<T>> SimdKernel for SequenceBlocks<'_, T, M> {
    type Output = PassChecks;

    #[inline(always)]
    fn run<A: MulAdd>(self) -> PassChecks {
        let SequenceBlocks {
            mover,
            transforms,
            state,
            out,
            end,
            first_block,
        } = self;
        sequence_blocks_with::<T, M, A>(mover, transforms, state, out, end, first_block)
    }
}

/// [`displace_sequence_blocks`] with multiply-add `A`.
#[inline(always)]
fn sequence_blocks_with<T: Scalar, M: BlockMove<T>, A: MulAdd>(
    mover: &M,
    transforms: &[(Matrix3<T>, Vector3<T>)],
    state: Option<&[T]>,
    out: &mut [T],
    end: Option<Option<[T; 4]>>,
    first_block: usize,
) -> PassChecks {
    let mut found = PassChecks::ALL;
    for (b, o) in out.chunks_mut(3 * LANES).enumerate() {
        let block = first_block + b;
        let start = 3 * LANES * b;
        let s = state.map(|s| &s[start..start + o.len()]);
        let mut moves = transforms.iter();
        match <&mut [T; 3 * LANES]>::try_from(&mut *o) {
            Ok(dst) => {
                if let Some(src) = s.and_then(|s| <&[T; 3 * LANES]>::try_from(s).ok()) {
                    found.moved &= depths_positive(src);
                    if let Some((r, t)) = moves.next() {
                        mover.full_from::<A>(r, t, src, dst);
                        found.moved &= depths_positive(dst);
                    }
                } else {
                    found.moved &= depths_positive(dst);
                }
                for (r, t) in moves {
                    mover.full::<A>(r, t, dst);
                    found.moved &= depths_positive(dst);
                }
                if let Some(bounds) = end {
                    let (valid, in_view) = full_block_checks(
                        dst,
                        bounds.unwrap_or([T::zero(), T::zero(), T::one(), T::one()]),
                    );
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
                    mover.partial::<A>(r, t, o);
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
fn displace_block<T: Scalar, A: MulAdd>(f: T, m: &Matrix3<T>, t: &Vector3<T>, state: &mut [T]) {
    let k = state.len() / 3;
    let (x, rest) = state.split_at_mut(k);
    let (y, z) = rest.split_at_mut(k);
    for ((x, y), z) in x.iter_mut().zip(y.iter_mut()).zip(z.iter_mut()) {
        [*x, *y, *z] = moved_depth::<T, A>(f, m, t, *x, *y, *z);
    }
}

impl<T: Scalar> CloudLayout<T> {
    /// The period's moves of `feature`, a feature in this layout whose blocks `mover` moves
    /// (on the pool for a large cloud): [`RigidFeature::displace_sequence`], and with `check`
    /// the end state's [`FeatureKernels::check_state_in_view`], in one pass per 16 motions. The
    /// stepwise fallback and the errors are `feature`'s; `pool`, if any, is the caller's
    /// (feature `parallel`).
    #[allow(clippy::too_many_arguments)]
    pub(crate) fn sequence_with<
        M: BlockMove<T>,
        F: FeatureKernels<T> + RigidFeature<T> + ?Sized,
    >(
        &self,
        pool: Option<&Pool>,
        mover: &M,
        feature: &F,
        state: &[T],
        out: &mut [T],
        motions: &[Isometry3<T>],
        check: bool,
    ) -> Result<Option<usize>, CoreError> {
        CoreError::check_len("state", self.dim(), state)?;
        CoreError::check_len("displaced state", self.dim(), out)?;
        #[cfg(not(feature = "parallel"))]
        let _ = pool;
        if motions.is_empty() {
            out.copy_from_slice(state);
            return if check {
                feature.check_state_in_view(out)
            } else {
                Ok(None)
            };
        }
        let path = SimdPath::for_len(self.dim());
        let mut found = PassChecks::ALL;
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
            let end = (check && g + 1 == groups).then_some(self.bounds());
            #[cfg(feature = "parallel")]
            if let Some(pool) = Pool::for_len(pool, state.len())
                .filter(|_| self.count().saturating_mul(motions.len()) >= PARALLEL_MIN_MOVES)
            {
                found = found.and(fold_in_parallel(
                    pool,
                    source,
                    out,
                    || PassChecks::ALL,
                    PassChecks::and,
                    |first, s, o| {
                        displace_sequence_blocks(path, mover, transforms, s, o, end, first)
                    },
                ));
                continue;
            }
            found = found.and(displace_sequence_blocks(
                path, mover, transforms, source, out, end, 0,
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
        if self.has_view() {
            return Ok(self.out_of_view(out));
        }
        Ok(match found.first_out {
            usize::MAX => None,
            block => self.first_out_of_view_from(out, block),
        })
    }
}
