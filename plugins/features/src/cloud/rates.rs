//! The rate loops over whole blocks of points: branch-free, a constant trip count on full
//! blocks, so that they compile to packed floating-point instructions.

use super::layout::{LANES, depth_error, depths_positive, depths_positive_full};
#[cfg(doc)]
use crate::PointCloud;
use crate::point::RateCoefficients;
use vislink_core::simd::{MulAdd, SimdKernel, SimdPath};
use vislink_core::{CoreError, Scalar};

/// One point's three rates from its three state components `(X, Y, w)` (`w` the depth
/// `z` or the inverse depth `ρ`), for the block loops shared by [`PointCloud`] and
/// [`InverseDepthCloud`](crate::InverseDepthCloud), in precision `T`.
pub(crate) trait PointRate<T: Scalar>: Copy {
    /// Whether [`rate`](PointRate::rate) may be called with `PLANAR = true`.
    fn planar(&self) -> bool;
    /// The rates of one point; with `PLANAR`, without the terms that are exact zeros; with
    /// multiply-add `M` (the portable operations with [`Unfused`](vislink_core::simd::Unfused)).
    fn rate<const PLANAR: bool, M: MulAdd>(&self, x: T, y: T, w: T) -> [T; 3];
}

impl<T: Scalar> PointRate<T> for RateCoefficients<T> {
    #[inline(always)]
    fn planar(&self) -> bool {
        RateCoefficients::planar(self)
    }

    #[inline(always)]
    fn rate<const PLANAR: bool, M: MulAdd>(&self, x: T, y: T, z: T) -> [T; 3] {
        RateCoefficients::rate_with::<PLANAR, M>(self, x, y, z)
    }
}

/// The rates `c` of whole blocks (`state`, `out`: equal lengths, whole blocks but the last)
/// starting at block `first`, on `path` (the whole state's [`SimdPath::for_len`], chosen
/// by the caller once per whole-state call); each block's third components (depths) are
/// checked just before its rates (while it is in cache), the rate loop itself has no
/// branch.
pub(crate) fn rate_blocks<T: Scalar, C: PointRate<T>>(
    path: SimdPath,
    c: C,
    first: usize,
    state: &[T],
    out: &mut [T],
) -> Result<(), CoreError> {
    path.run(RateBlocks {
        portable: path == SimdPath::Portable,
        c,
        first,
        state,
        out,
    })
}

/// [`rate_blocks`]' arguments, as a kernel of the SIMD paths.
struct RateBlocks<'a, T: Scalar, C> {
    /// Whether the path is the portable one (its loop kept as the reference).
    portable: bool,
    c: C,
    first: usize,
    state: &'a [T],
    out: &'a mut [T],
}

impl<T: Scalar, C: PointRate<T>> SimdKernel for RateBlocks<'_, T, C> {
    type Output = Result<(), CoreError>;

    #[inline(always)]
    fn run<M: MulAdd>(self) -> Self::Output {
        if self.portable {
            rate_blocks_checked_first::<T, C, M>(self.c, self.first, self.state, self.out)
        } else {
            rate_blocks_with::<T, C, M>(self.c, self.first, self.state, self.out)
        }
    }
}

/// The SIMD paths' [`rate_blocks`] with multiply-add `M`, inlined into the path's
/// function: the same operations as the portable loop, in fewer instructions. The full
/// blocks are constant-size arrays (no length arithmetic per block), and each block's
/// depth check is a packed comparison and a minimum over its lanes
/// ([`depths_positive_full`]) before its rates; the short last block is checked and
/// computed on its own.
#[inline(always)]
fn rate_blocks_with<T: Scalar, C: PointRate<T>, M: MulAdd>(
    c: C,
    first: usize,
    state: &[T],
    out: &mut [T],
) -> Result<(), CoreError> {
    CoreError::check_len("rate output", state.len(), out)?;
    let (full, rest) = state.as_chunks::<{ 3 * LANES }>();
    let (full_out, rest_out) = out.as_chunks_mut::<{ 3 * LANES }>();
    let planar = c.planar();
    for (b, (s, o)) in full.iter().zip(full_out.iter_mut()).enumerate() {
        if !depths_positive_full(s) {
            return Err(depth_error(first + b, s));
        }
        if planar {
            rate_full::<true, T, C, M>(c, s, o);
        } else {
            rate_full::<false, T, C, M>(c, s, o);
        }
    }
    if !rest.is_empty() {
        if !depths_positive(rest) {
            return Err(depth_error(first + full.len(), rest));
        }
        if planar {
            rate_block::<true, T, C, M>(c, rest, rest_out);
        } else {
            rate_block::<false, T, C, M>(c, rest, rest_out);
        }
    }
    Ok(())
}

/// The portable path's [`rate_blocks`] (the `portable` rows of the benchmarks): each
/// block's depths checked just before its rates, the loop stopping at the first bad one.
#[inline(always)]
fn rate_blocks_checked_first<T: Scalar, C: PointRate<T>, M: MulAdd>(
    c: C,
    first: usize,
    state: &[T],
    out: &mut [T],
) -> Result<(), CoreError> {
    for (b, (s, o)) in state
        .chunks(3 * LANES)
        .zip(out.chunks_mut(3 * LANES))
        .enumerate()
    {
        // Full blocks as fixed-size arrays: a constant trip count the compiler vectorizes
        // (the depth check too).
        let checked = match (
            <&[T; 3 * LANES]>::try_from(s),
            <&mut [T; 3 * LANES]>::try_from(&mut *o),
        ) {
            (Ok(s), Ok(o)) => {
                let positive = s[2 * LANES..]
                    .iter()
                    .fold(true, |ok, &z| ok & (z > T::zero()));
                if positive {
                    if c.planar() {
                        rate_full::<true, T, C, M>(c, s, o);
                    } else {
                        rate_full::<false, T, C, M>(c, s, o);
                    }
                }
                positive
            }
            _ => {
                let positive = depths_positive(s);
                if positive {
                    if c.planar() {
                        rate_block::<true, T, C, M>(c, s, o);
                    } else {
                        rate_block::<false, T, C, M>(c, s, o);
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
fn rate_block<const PLANAR: bool, T: Scalar, C: PointRate<T>, M: MulAdd>(
    c: C,
    state: &[T],
    out: &mut [T],
) {
    let k = state.len() / 3;
    let (x, rest) = state.split_at(k);
    let (y, z) = rest.split_at(k);
    let (ox, rest) = out.split_at_mut(k);
    let (oy, oz) = rest.split_at_mut(k);
    let lanes = x.iter().zip(y).zip(z).zip(ox).zip(oy).zip(oz);
    for (((((&x, &y), &z), ox), oy), oz) in lanes {
        [*ox, *oy, *oz] = c.rate::<PLANAR, M>(x, y, z);
    }
}

/// [`rate_block`] on a full block of [`LANES`] points, with the same operations. The lanes
/// are read from and written to one array per component (the rates gathered on the
/// stack, then copied out whole), the form in which the compiler turns the eight lanes
/// into packed instructions of the path's width.
#[inline(always)]
fn rate_full<const PLANAR: bool, T: Scalar, C: PointRate<T>, M: MulAdd>(
    c: C,
    s: &[T; 3 * LANES],
    o: &mut [T; 3 * LANES],
) {
    let [x, y, w] = lanes(s);
    let mut rates = [[T::zero(); LANES]; 3];
    for j in 0..LANES {
        let [x_dot, y_dot, w_dot] = c.rate::<PLANAR, M>(x[j], y[j], w[j]);
        rates[0][j] = x_dot;
        rates[1][j] = y_dot;
        rates[2][j] = w_dot;
    }
    for (o, r) in o.chunks_exact_mut(LANES).zip(&rates) {
        o.copy_from_slice(r);
    }
}

/// The three components of a full block, one array of [`LANES`] each.
#[inline(always)]
pub(crate) fn lanes<T: Scalar>(s: &[T; 3 * LANES]) -> [[T; LANES]; 3] {
    let mut out = [[T::zero(); LANES]; 3];
    for (o, s) in out.iter_mut().zip(s.chunks_exact(LANES)) {
        o.copy_from_slice(s);
    }
    out
}
