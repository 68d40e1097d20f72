//! The rate loops over whole blocks of points: branch-free, a constant trip count on full
//! blocks, so that they compile to packed floating-point instructions.

use super::layout::{LANES, depth_error, depths_positive};
#[cfg(doc)]
use crate::PointCloud;
use crate::points::RateCoefficients;
use vislink_core::{CoreError, Scalar};

/// One point's three rates from its three state components `(X, Y, w)` (`w` the depth
/// `z` or the inverse depth `ρ`), for the block loops shared by [`PointCloud`] and
/// [`InverseDepthCloud`](crate::InverseDepthCloud), in precision `T`.
pub(crate) trait PointRate<T: Scalar>: Copy {
    /// Whether [`rate`](PointRate::rate) may be called with `PLANAR = true`.
    fn planar(&self) -> bool;
    /// The rates of one point; with `PLANAR`, without the terms that are exact zeros.
    fn rate<const PLANAR: bool>(&self, x: T, y: T, w: T) -> [T; 3];
}

impl<T: Scalar> PointRate<T> for RateCoefficients<T> {
    #[inline(always)]
    fn planar(&self) -> bool {
        RateCoefficients::planar(self)
    }

    #[inline(always)]
    fn rate<const PLANAR: bool>(&self, x: T, y: T, z: T) -> [T; 3] {
        RateCoefficients::rate::<PLANAR>(self, x, y, z)
    }
}

/// The rates `c` of whole blocks (`state`, `out`: equal lengths, whole blocks but the last)
/// starting at block `first`; each block's third components (depths) are checked just
/// before its rates (while it is in cache), the rate loop itself has no branch.
pub(crate) fn rate_blocks<T: Scalar, C: PointRate<T>>(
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
                        rate_full::<true, T, C>(c, s, o);
                    } else {
                        rate_full::<false, T, C>(c, s, o);
                    }
                }
                positive
            }
            _ => {
                let positive = depths_positive(s);
                if positive {
                    if c.planar() {
                        rate_block::<true, T, C>(c, s, o);
                    } else {
                        rate_block::<false, T, C>(c, s, o);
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
fn rate_block<const PLANAR: bool, T: Scalar, C: PointRate<T>>(c: C, state: &[T], out: &mut [T]) {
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
fn rate_full<const PLANAR: bool, T: Scalar, C: PointRate<T>>(
    c: C,
    s: &[T; 3 * LANES],
    o: &mut [T; 3 * LANES],
) {
    for j in 0..LANES {
        let [x_dot, y_dot, z_dot] = c.rate::<PLANAR>(s[j], s[LANES + j], s[2 * LANES + j]);
        o[j] = x_dot;
        o[LANES + j] = y_dot;
        o[2 * LANES + j] = z_dot;
    }
}
