//! The skeleton of a control period taken piece by piece, shared by the one-step methods
//! that run it ([`Rk4`](crate::Rk4)'s chunked, staged and parallel periods, and
//! [`Abm4`](crate::Abm4)'s starters and PECE steps): every sub-step of one piece of the
//! state while it is in cache, then the next piece, the times accumulated as the stepwise
//! period's (`t_{i+1} = t_i + h`), so that each component gets the stepwise operations.

use core::ops::Range;
use vislink_core::kernels::{StageRates, SystemKernels};
use vislink_core::{CoreError, Scalar, TWIST_TABLE};

/// The rate of a piece of the state in a period: `(stage, time, offset, ψ, out)` writes
/// `φ` of the components `offset .. offset + ψ.len()` at stage `stage` of the period
/// (`2i` at `t_i`, `2i + 1` at `t_i + h/2`, `2i + 2` at `t_i + h`), whose time is `time`.
pub(crate) trait PieceRate<T>:
    FnMut(usize, f64, usize, &[T], &mut [T]) -> Result<(), CoreError>
{
}

impl<T, F: FnMut(usize, f64, usize, &[T], &mut [T]) -> Result<(), CoreError>> PieceRate<T> for F {}

/// A one-step method's sub-steps on the pieces of a period, for [`piece_periods`].
pub(crate) trait PieceSteps<T: Scalar> {
    /// Whether the piece at `range` (of the span given to [`piece_periods`]) may start
    /// from `from`; `false` ends the period (a multistep history that does not continue).
    #[inline(always)]
    fn begin(&mut self, range: Range<usize>, from: &[T]) -> bool {
        let _ = (range, from);
        true
    }

    /// Sub-step `i`, from `t_i = ti`, of the piece `y` at `range` of the span, which is at
    /// offset `at` of the state.
    fn step(
        &mut self,
        i: usize,
        ti: f64,
        at: usize,
        range: Range<usize>,
        y: &mut [T],
    ) -> Result<(), CoreError>;

    /// After the last sub-step of the piece `y` at `range`.
    #[inline(always)]
    fn end(&mut self, range: Range<usize>, y: &[T]) {
        let _ = (range, y);
    }
}

/// Refuses a period whose state `psi` is not of the length the scheme was prepared for
/// (`prepared`; `what` names the scheme's refusal) or whose start `from` is not of the
/// state's length: the checks every scheme's fused period starts with.
pub(crate) fn check_period_lengths<T>(
    what: &'static str,
    prepared: usize,
    from: &[T],
    psi: &[T],
) -> Result<(), CoreError> {
    CoreError::check_len(what, prepared, psi)?;
    CoreError::check_len("state (out-of-place period)", psi.len(), from)
}

/// The period of `substeps` sub-steps of `h` from `t` over a span `psi` of the state
/// starting at component `offset` (from `from`, of equal length), piece by piece of `len`
/// components (the last may be shorter): each piece is copied from `from`, stepped through
/// every sub-step by `steps`, then the next. `Ok(false)` if a piece's
/// [`begin`](PieceSteps::begin) refused it (the pieces before it were advanced).
#[inline(always)]
#[allow(clippy::too_many_arguments)]
pub(crate) fn piece_periods<T: Scalar, S: PieceSteps<T>>(
    steps: &mut S,
    offset: usize,
    len: usize,
    t: f64,
    h: f64,
    substeps: usize,
    from: &[T],
    psi: &mut [T],
) -> Result<bool, CoreError> {
    let dim = psi.len();
    for start in (0..dim).step_by(len.max(1)) {
        let range = start..(start + len).min(dim);
        if !steps.begin(range.clone(), &from[range.clone()]) {
            return Ok(false);
        }
        let y = &mut psi[range.clone()];
        y.copy_from_slice(&from[range.clone()]);
        let mut ti = t;
        for i in 0..substeps {
            steps.step(i, ti, offset + start, range.clone(), y)?;
            ti += h;
        }
        steps.end(range, y);
    }
    Ok(true)
}

/// The stage times of a period of `substeps` steps of `h` from `t`, in `times`: stage `2i`
/// is `t_i`, `2i + 1` is `t_i + h/2`, `2i + 2` is `t_i + h = t_{i+1}`, with the serial
/// period's accumulated `t_{i+1} = t_i + h`. `None` if the period has no sub-step or more
/// than the twist table holds (`(TWIST_TABLE - 1) / 2`).
pub(crate) fn stage_times(
    t: f64,
    h: f64,
    substeps: usize,
    times: &mut [f64; TWIST_TABLE],
) -> Option<&[f64]> {
    if substeps == 0 || 2 * substeps + 1 > TWIST_TABLE {
        return None;
    }
    let mut ti = t;
    for i in 0..substeps {
        times[2 * i] = ti;
        times[2 * i + 1] = ti + 0.5 * h;
        ti += h;
    }
    times[2 * substeps] = ti;
    Some(&times[..2 * substeps + 1])
}

/// The system's rates at the stage times of the period ([`stage_times`],
/// [`SystemKernels::stage_rates`]): `None` if the period does not fit the twist table or
/// the system offers no stage rates.
pub(crate) fn period_stage_rates<T: Scalar>(
    system: &mut dyn SystemKernels<T>,
    t: f64,
    h: f64,
    substeps: usize,
) -> Option<&dyn StageRates<T>> {
    let mut times = [0.0; TWIST_TABLE];
    system.stage_rates(stage_times(t, h, substeps, &mut times)?)
}
