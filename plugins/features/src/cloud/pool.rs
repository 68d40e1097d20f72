//! The glue to a caller-provided rayon thread pool (feature `parallel`): whole-state passes
//! split into fixed pieces of blocks, whatever the thread count, so that every block is
//! computed exactly as serially and an error is the first failing piece's. The pieces are
//! of either precision (the same blocks, half the bytes in `f32`).

#[cfg(feature = "parallel")]
use super::layout::LANES;
#[cfg(feature = "parallel")]
use vislink_core::{CoreError, Scalar};

/// Blocks of points per task of a parallel evaluation (24 576 numbers: 192 KiB of `f64`,
/// 96 KiB of `f32`).
#[cfg(feature = "parallel")]
pub(crate) const PARALLEL_BLOCKS: usize = 1024;

/// Fewest point moves (points times motions) for which a period's sequence of moves
/// ([`RigidFeature::displace_sequence`](vislink_core::RigidFeature::displace_sequence)) goes to the
/// pool: below, the fork-join (waking the pool's threads) costs more than it saves.
#[cfg(feature = "parallel")]
pub(crate) const PARALLEL_MIN_MOVES: usize = 200_000;

/// A caller-provided rayon pool, compared by identity.
#[cfg(feature = "parallel")]
#[derive(Clone)]
pub(crate) struct Pool(pub(crate) std::sync::Arc<rayon::ThreadPool>);

/// No pool without feature `parallel`: an `Option<&Pool>` is always `None`.
#[cfg(not(feature = "parallel"))]
#[derive(Debug, Clone, PartialEq)]
pub(crate) enum Pool {}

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

#[cfg(feature = "parallel")]
impl Pool {
    /// The pool to use for a state of length `len`, if any and worth it.
    pub(crate) fn for_len(pool: Option<&Pool>, len: usize) -> Option<&rayon::ThreadPool> {
        pool.filter(|_| len > 2 * PARALLEL_BLOCKS * 3 * LANES)
            .map(|p| p.0.as_ref())
    }
}

/// The numbers of `PARALLEL_BLOCKS` blocks: one task's piece of a state.
#[cfg(feature = "parallel")]
const SPAN: usize = PARALLEL_BLOCKS * 3 * LANES;

/// The error of the first failing piece (by index), if any.
#[cfg(feature = "parallel")]
fn first_error(found: Option<(usize, CoreError)>) -> Result<(), CoreError> {
    match found {
        None => Ok(()),
        Some((_, e)) => Err(e),
    }
}

/// Runs `task(first block, piece)` on every piece of `PARALLEL_BLOCKS` blocks of `state`
/// (and of `out`) on `pool`; the error of the first failing piece, if any.
#[cfg(feature = "parallel")]
pub(crate) fn in_parallel<T: Scalar>(
    pool: &rayon::ThreadPool,
    state: &[T],
    out: &mut [T],
    task: impl Fn(usize, &[T], &mut [T]) -> Result<(), CoreError> + Sync,
) -> Result<(), CoreError> {
    use rayon::prelude::*;
    first_error(pool.install(|| {
        state
            .par_chunks(SPAN)
            .zip(out.par_chunks_mut(SPAN))
            .enumerate()
            .filter_map(|(i, (s, o))| task(i * PARALLEL_BLOCKS, s, o).err().map(|e| (i, e)))
            .min_by_key(|(i, _)| *i)
    }))
}

/// Runs `task(first block, piece)` in place on every piece of `PARALLEL_BLOCKS` blocks of
/// `state` on `pool`; the error of the first failing piece, if any.
#[cfg(feature = "parallel")]
pub(crate) fn in_parallel_in_place<T: Scalar>(
    pool: &rayon::ThreadPool,
    state: &mut [T],
    task: impl Fn(usize, &mut [T]) -> Result<(), CoreError> + Sync,
) -> Result<(), CoreError> {
    use rayon::prelude::*;
    first_error(pool.install(|| {
        state
            .par_chunks_mut(SPAN)
            .enumerate()
            .filter_map(|(i, s)| task(i * PARALLEL_BLOCKS, s).err().map(|e| (i, e)))
            .min_by_key(|(i, _)| *i)
    }))
}

/// Runs `task(first block, piece of source, piece of out)` on every piece of
/// `PARALLEL_BLOCKS` blocks of `out` (and of `source`, if given) on `pool`, and combines
/// the pieces' results by `combine` (from `identity()`).
#[cfg(feature = "parallel")]
pub(crate) fn fold_in_parallel<T: Scalar, R: Send>(
    pool: &rayon::ThreadPool,
    source: Option<&[T]>,
    out: &mut [T],
    identity: impl Fn() -> R + Sync + Send,
    combine: impl Fn(R, R) -> R + Sync + Send,
    task: impl Fn(usize, Option<&[T]>, &mut [T]) -> R + Sync,
) -> R {
    use rayon::prelude::*;
    pool.install(|| {
        out.par_chunks_mut(SPAN)
            .enumerate()
            .map(|(i, o)| {
                let s = source.map(|s| &s[i * SPAN..i * SPAN + o.len()]);
                task(i * PARALLEL_BLOCKS, s, o)
            })
            .reduce(identity, combine)
    })
}
