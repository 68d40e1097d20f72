//! The fourth-order Adams–Bashforth–Moulton predictor-corrector (PECE).

#[allow(unused_imports)]
use crate::prelude::*;

use crate::multistep::{HistoryPolicy, StepGrid};
#[cfg(feature = "parallel")]
use crate::period::period_stage_rates;
use crate::period::{PieceRate, PieceSteps, check_period_lengths, piece_periods};
use crate::rk4::{CHUNK, Rk4, period_step, separable_chunks};
use core::ops::Range;
use vislink_core::kernels::{IntegratorKernels, PeriodEnd, SystemKernels, stepwise_period};
use vislink_core::simd::Unfused;
use vislink_core::{Boundary, CoreError, History, Integrator, Scalar, System};

/// Milne's factor for ABM4: the corrector's local error is about `−19/270 (ψ_C − ψ_P)`
/// (error constants AB4 `251/720`, AM `−19/720`, math §7.2).
const MILNE: f64 = 19.0 / 270.0;

/// ABM4 (`abm4`, order 4; `abm4-cont` with [`HistoryPolicy::CarryAcrossPeriods`]), PECE with
/// one correction (math §7.2):
///
/// ```text
/// P:  ψ̂       = ψ_n + (h/24)(55 φ_n − 59 φ_{n−1} + 37 φ_{n−2} − 9 φ_{n−3})
/// E:  φ̂       = φ(ψ̂, t_{n+1})
/// C:  ψ_{n+1} = ψ_n + (h/24)(9 φ̂ + 19 φ_n − 5 φ_{n−1} + φ_{n−2})
/// E:  φ_{n+1} = φ(ψ_{n+1}, t_{n+1})
/// ```
///
/// The second E is evaluated at the start of the next step, on the system that step is given
/// (so a period's last rate is never evaluated with inputs about to change, and `abm4-cont`
/// evaluates `φ(ψ_k, t_k)` with the **new** input, math §7.3). Each multistep step thus
/// costs exactly **2 evaluations** of `φ`.
///
/// History (rates `φ_n .. φ_{n−3}`, a fixed-capacity [`History`]): after a (re)start the
/// first 3 sub-steps are RK4 steps ([`Rk4::step_on`]), whose first stages are the rates
/// `φ_0, φ_1, φ_2`. A period of `N ≥ 3` sub-steps after a restart costs `3·4 + (N − 3)·2`
/// evaluations.
///
/// The constant-step assumption is checked, never assumed: a step whose `h` differs from the
/// last one, or that does not start where the last one ended (`t ≠ t_last + h_last`), or from
/// another state than the last result (a re-anchored state) **restarts** the history (it is
/// not rescaled). [`Integrator::restart`] restarts it too; [`Integrator::begin_period`]
/// restarts it on [`Boundary::InputsChanged`] unless the policy carries it across.
///
/// After each multistep step, [`Integrator::local_error_estimate`] is Milne's estimate
/// `(19/270) max_i |ψ_C,i − ψ_P,i|` (in the state's units), `None` after a starter step.
///
/// ```
/// use vislink_core::{FnSystem, Integrator};
/// use vislink_integrators::Abm4;
///
/// // y' = −y from y(0) = 1 over [0, 1] in 20 steps: error ~1e-7.
/// let mut abm = Abm4::new();
/// abm.prepare(1);
/// let mut sys = FnSystem::new(1, |_t, y: &[f64], out: &mut [f64]| { out[0] = -y[0]; Ok(()) });
/// let mut y = [1.0];
/// for n in 0..20 {
///     abm.step(&mut sys, n as f64 * 0.05, 0.05, &mut y)?;
/// }
/// assert!((y[0] - (-1.0f64).exp()).abs() < 1e-6);
/// assert!(abm.local_error_estimate().unwrap() < 1e-7);
/// # Ok::<(), vislink_core::CoreError>(())
/// ```
#[derive(Debug, Clone)]
pub struct Abm4<T: Scalar = f64> {
    policy: HistoryPolicy,
    rk4: Rk4<T>,
    rates: History<T>,
    grid: Option<StepGrid>,
    last_state: Vec<T>,
    /// The chunked step's record of its result (swapped with `last_state`).
    next_state: Vec<T>,
    predicted: Vec<T>,
    rate_hat: Vec<T>,
    chunk: Vec<T>,
    estimate: Option<f64>,
    starts: u64,
    starter_steps: u64,
    multistep_steps: u64,
    /// The pool of [`Abm4::with_pool`] and the buffers of its spans.
    #[cfg(feature = "parallel")]
    pool: Option<(std::sync::Arc<rayon::ThreadPool>, Vec<T>)>,
}

/// Spans per thread of a parallel period (see [`Abm4::with_pool`]).
#[cfg(feature = "parallel")]
const SPANS_PER_THREAD: usize = 4;

impl<T: Scalar> Default for Abm4<T> {
    fn default() -> Self {
        Self::with_policy(HistoryPolicy::RestartEachPeriod)
    }
}

impl<T: Scalar> Abm4<T> {
    /// ABM4 with the canonical policy, `abm4` (call [`Integrator::prepare`] before stepping).
    pub fn new() -> Self {
        Self::default()
    }

    /// The seed-like variant `abm4-cont`: history carried across period boundaries (order 1
    /// on inputs that change, math §7.3).
    pub fn carried() -> Self {
        Self::with_policy(HistoryPolicy::CarryAcrossPeriods)
    }

    /// ABM4 with the given history policy.
    pub fn with_policy(policy: HistoryPolicy) -> Self {
        Abm4 {
            policy,
            rk4: Rk4::new(),
            rates: History::new(4, 0),
            grid: None,
            last_state: Vec::new(),
            next_state: Vec::new(),
            predicted: Vec::new(),
            rate_hat: Vec::new(),
            chunk: Vec::new(),
            estimate: None,
            starts: 0,
            starter_steps: 0,
            multistep_steps: 0,
            #[cfg(feature = "parallel")]
            pool: None,
        }
    }

    /// ABM4 with `policy` whose chunked periods ([`IntegratorKernels::step_period`] on a large
    /// separable system) run on `pool` (feature `parallel`), as [`Rk4::with_pool`]'s do:
    /// the state, its last result and its history cut into spans of whole chunks, each
    /// span's chunks stepped through the period (starters, PECE steps and the span's part
    /// of the history) as serially, with the rates of [`SystemKernels::stage_rates`]. The
    /// result, the history, Milne's estimate and the evaluation count equal the serial
    /// ones bit for bit; a failing period is run again serially (its error is the serial
    /// one). The thread count is the pool's; nothing uses rayon's global pool.
    #[cfg(feature = "parallel")]
    pub fn with_pool(policy: HistoryPolicy, pool: std::sync::Arc<rayon::ThreadPool>) -> Self {
        Abm4 {
            pool: Some((pool, Vec::new())),
            ..Self::with_policy(policy)
        }
    }

    /// The history policy.
    pub fn policy(&self) -> HistoryPolicy {
        self.policy
    }

    /// Number of times the history was started afresh (each begins with 3 RK4 steps).
    pub fn starts(&self) -> u64 {
        self.starts
    }

    /// Number of RK4 starter steps taken.
    pub fn starter_steps(&self) -> u64 {
        self.starter_steps
    }

    /// Number of ABM4 (PECE) steps taken.
    pub fn multistep_steps(&self) -> u64 {
        self.multistep_steps
    }
}

impl<T: Scalar> Abm4<T> {
    /// One PECE step piece by piece (see [`Rk4`]'s chunked step): the same operations on
    /// every component as the whole-state step, so the same result bit for bit.
    ///
    /// A continuing chunked PECE step that also checks, chunk by chunk, that `psi` is the
    /// last result, and records the new result, while each chunk is in cache (instead of a
    /// comparison and a copy over the whole state). On the first chunk that differs, the
    /// chunks already advanced are put back (they equalled the last result) and `false` is
    /// returned: the caller then restarts, exactly as if the whole state had been compared
    /// first.
    fn pece_chunked_checked(
        &mut self,
        system: &mut dyn SystemKernels<T>,
        t: f64,
        h: f64,
        psi: &mut [T],
        len: usize,
    ) -> Result<bool, CoreError> {
        let c = T::of(h / 24.0);
        let (newest, rest) = self.chunk.split_at_mut(CHUNK);
        let (predicted, rate_hat) = rest.split_at_mut(CHUNK);
        self.rates.push_slot();
        let mut difference = 0.0f64;
        let dim = psi.len();
        for offset in (0..dim).step_by(len) {
            let range = offset..(offset + len).min(dim);
            let n = range.len();
            if psi[range.clone()] != self.last_state[range.clone()] {
                psi[..offset].copy_from_slice(&self.last_state[..offset]);
                return Ok(false);
            }
            let y = &mut psi[range.clone()];
            let (f0, p, r) = (&mut newest[..n], &mut predicted[..n], &mut rate_hat[..n]);
            // The deferred second E of the previous step: φ_n on this step's system.
            system.rate_range(t, offset, y, f0)?;
            if let Some(slot) = self.rates.get_mut(0) {
                slot[range.clone()].copy_from_slice(f0);
            }
            let (f1, f2, f3) = match (self.rates.get(1), self.rates.get(2), self.rates.get(3)) {
                (Some(a), Some(b), Some(c)) => (a, b, c),
                _ => unreachable!("four rates are stored after three starter steps"),
            };
            let (f1, f2, f3) = (&f1[range.clone()], &f2[range.clone()], &f3[range.clone()]);
            let past = f0.iter().zip(f1).zip(f2).zip(f3);
            for ((p, y), (((f0, f1), f2), f3)) in p.iter_mut().zip(&*y).zip(past) {
                *p = *y
                    + c * (T::of(55.0) * *f0 - T::of(59.0) * *f1 + T::of(37.0) * *f2
                        - T::of(9.0) * *f3);
            }
            system.rate_range(t + h, offset, p, r)?;
            let rates = r.iter().zip(&*f0).zip(f1).zip(f2);
            for (y, (((r, f0), f1), f2)) in y.iter_mut().zip(rates) {
                *y += c * (T::of(9.0) * *r + T::of(19.0) * *f0 - T::of(5.0) * *f1 + *f2);
            }
            difference = y
                .iter()
                .zip(&*p)
                .fold(difference, |d, (y, p)| d.max((*y - *p).abs().as_f64()));
            self.next_state[range].copy_from_slice(y);
        }
        self.estimate = Some(MILNE * difference);
        self.multistep_steps += 1;
        core::mem::swap(&mut self.last_state, &mut self.next_state);
        Ok(true)
    }
}

/// The history slots of a period's step `i` (after its push): newest first, `usize::MAX`
/// where the history holds no such entry. The pattern repeats every 4 steps once the
/// history is full (from step 3 on), so 8 rows describe any period.
fn slot_rows<T: Scalar>(rates: &History<T>) -> [[usize; 4]; 8] {
    core::array::from_fn(|i| {
        core::array::from_fn(|age| rates.slot_after(i + 1, age).unwrap_or(usize::MAX))
    })
}

impl<T: Scalar> Abm4<T> {
    /// The whole period piece by piece (see [`IntegratorKernels::step_period`]): every sub-step of
    /// one piece of `len` components, RK4 starters and PECE steps, with the piece's part of
    /// the history, then the next piece. The operations on each component are those of the
    /// stepwise period, so the result, the history, the last result and the error estimate
    /// are the stepwise ones bit for bit.
    ///
    /// With `continuing`, the history is continued (the caller checked the step grid) and
    /// each piece of `from` is first compared with the last result: on the first that
    /// differs, `false` is returned (the pieces already advanced are garbage, to be redone
    /// after a restart, as the stepwise period would restart).
    #[allow(clippy::too_many_arguments)]
    fn period_chunked(
        &mut self,
        system: &mut dyn SystemKernels<T>,
        t: f64,
        h: f64,
        substeps: usize,
        from: &[T],
        psi: &mut [T],
        len: usize,
        continuing: bool,
    ) -> Result<bool, CoreError> {
        let already = if continuing { self.rates.len() } else { 0 };
        let starters = 3usize.saturating_sub(already).min(substeps);
        #[cfg(feature = "parallel")]
        if let Some(found) =
            self.period_parallel(system, t, h, substeps, from, psi, len, continuing, starters)
        {
            match found? {
                Some(difference) => {
                    return Ok(self.finish_period(t, h, substeps, starters, difference));
                }
                None => return Ok(false),
            }
        }
        let rows = slot_rows(&self.rates);
        let Abm4 {
            rates,
            chunk,
            last_state,
            ..
        } = self;
        let mut storage = rates.slots_mut();
        let slots: [&mut [T]; 4] = core::array::from_fn(|_| storage.next().unwrap_or_default());
        let mut steps = Abm4Steps {
            rate: |_: usize, time: f64, offset: usize, p: &[T], o: &mut [T]| {
                system.rate_range(time, offset, p, o)
            },
            last: last_state,
            slots,
            buffers: chunk,
            rows: &rows,
            h,
            substeps,
            starters,
            continuing,
            difference: 0.0,
        };
        match span_period(&mut steps, 0, len, t, substeps, from, psi)? {
            Some(difference) => Ok(self.finish_period(t, h, substeps, starters, difference)),
            None => Ok(false),
        }
    }

    /// The scheme's state after a period at once whose last sub-step's predictor and
    /// corrector differ by `difference` at most.
    fn finish_period(
        &mut self,
        t: f64,
        h: f64,
        substeps: usize,
        starters: usize,
        difference: f64,
    ) -> bool {
        self.rates.advance(substeps);
        self.starter_steps += starters as u64;
        self.multistep_steps += (substeps - starters) as u64;
        self.estimate = (substeps > starters).then_some(MILNE * difference);
        // The stepwise period's accumulated times: `t_{i+1} = t_i + h`.
        let next_t = (0..substeps).fold(t, |ti, _| ti + h);
        self.grid = Some(StepGrid { next_t, h });
        true
    }
}

/// ABM4's sub-steps of a period's pieces ([`piece_periods`]) over a span of the state: its
/// part of the last result and of the history's four slots (`rows`: the slots of each
/// sub-step, [`slot_rows`]), four buffers of [`CHUNK`] numbers, and the largest
/// `|ψ_C − ψ_P|` of the last sub-steps so far (0 after a starter). The first `starters`
/// sub-steps are RK4 steps, whose first stages are the history's newest rates; with
/// `continuing`, a piece starts only from the last result.
struct Abm4Steps<'a, 'r, T, R> {
    rate: R,
    last: &'a mut [T],
    slots: [&'a mut [T]; 4],
    buffers: &'a mut [T],
    rows: &'r [[usize; 4]; 8],
    h: f64,
    substeps: usize,
    starters: usize,
    continuing: bool,
    difference: f64,
}

impl<T: Scalar, R: PieceRate<T>> PieceSteps<T> for Abm4Steps<'_, '_, T, R> {
    #[inline(always)]
    fn begin(&mut self, range: Range<usize>, from: &[T]) -> bool {
        !self.continuing || from == &self.last[range]
    }

    #[inline(always)]
    fn step(
        &mut self,
        i: usize,
        ti: f64,
        at: usize,
        range: Range<usize>,
        y: &mut [T],
    ) -> Result<(), CoreError> {
        let (n, h) = (y.len(), self.h);
        let row = self.rows[if i < 8 { i } else { 4 + i % 4 }];
        let (b1, rest) = self.buffers.split_at_mut(CHUNK);
        let (b2, rest) = rest.split_at_mut(CHUNK);
        let (b3, b4) = rest.split_at_mut(CHUNK);
        if i < self.starters {
            // An RK4 starter: its first stage is the history's newest rate.
            let k1 = &mut self.slots[row[0]][range];
            let stages = [k1, &mut b1[..n], &mut b2[..n], &mut b3[..n], &mut b4[..n]];
            return period_step::<T, Unfused>(&mut self.rate, i, ti, h, at, y, stages);
        }
        let (f0, [f1, f2, f3]) = split_rates(&mut self.slots, row, range);
        let (p, r) = (&mut b1[..n], &mut b2[..n]);
        let c = T::of(h / 24.0);
        // The deferred second E of the previous step: φ_n on this step's system.
        (self.rate)(2 * i, ti, at, y, f0)?;
        let past = f0.iter().zip(f1).zip(f2).zip(f3);
        for ((p, y), (((f0, f1), f2), f3)) in p.iter_mut().zip(&*y).zip(past) {
            *p = *y
                + c * (T::of(55.0) * *f0 - T::of(59.0) * *f1 + T::of(37.0) * *f2
                    - T::of(9.0) * *f3);
        }
        (self.rate)(2 * i + 2, ti + h, at, p, r)?;
        let rates = r.iter().zip(&*f0).zip(f1).zip(f2);
        for (y, (((r, f0), f1), f2)) in y.iter_mut().zip(rates) {
            *y += c * (T::of(9.0) * *r + T::of(19.0) * *f0 - T::of(5.0) * *f1 + *f2);
        }
        if i + 1 == self.substeps {
            self.difference = y
                .iter()
                .zip(&*p)
                .fold(self.difference, |d, (y, p)| d.max((*y - *p).abs().as_f64()));
        }
        Ok(())
    }

    #[inline(always)]
    fn end(&mut self, range: Range<usize>, y: &[T]) {
        self.last[range].copy_from_slice(y);
    }
}

/// A span of the state starting at component `offset` through the period, piece by piece
/// of `len` components ([`piece_periods`] with `steps`): `Ok(None)` if a piece of `from` is
/// not the last result (with `continuing`), otherwise the largest difference of its pieces.
#[allow(clippy::too_many_arguments)]
fn span_period<T: Scalar, R: PieceRate<T>>(
    steps: &mut Abm4Steps<'_, '_, T, R>,
    offset: usize,
    len: usize,
    t: f64,
    substeps: usize,
    from: &[T],
    y: &mut [T],
) -> Result<Option<f64>, CoreError> {
    let h = steps.h;
    let whole = piece_periods(steps, offset, len, t, h, substeps, from, y)?;
    Ok(whole.then_some(steps.difference))
}

/// What one span of a parallel period found first (in the serial order of its chunks),
/// with the span's index: the period's outcome is the lowest span's event, else the
/// largest difference.
#[cfg(feature = "parallel")]
enum Outcome {
    Done(f64),
    Event(usize, Result<(), CoreError>),
}

#[cfg(feature = "parallel")]
impl Outcome {
    fn combine(self, other: Outcome) -> Outcome {
        match (self, other) {
            (Outcome::Done(a), Outcome::Done(b)) => Outcome::Done(a.max(b)),
            (Outcome::Done(_), event) | (event, Outcome::Done(_)) => event,
            (Outcome::Event(a, x), Outcome::Event(b, y)) => {
                if a <= b {
                    Outcome::Event(a, x)
                } else {
                    Outcome::Event(b, y)
                }
            }
        }
    }
}

#[cfg(feature = "parallel")]
impl<T: Scalar> Abm4<T> {
    /// The period's chunks on the pool (see [`Abm4::with_pool`]), if there is one and the
    /// state is large enough (`None`: run serially); the result as [`piece_period`]'s.
    #[allow(clippy::too_many_arguments)]
    fn period_parallel(
        &mut self,
        system: &mut dyn SystemKernels<T>,
        t: f64,
        h: f64,
        substeps: usize,
        from: &[T],
        psi: &mut [T],
        len: usize,
        continuing: bool,
        starters: usize,
    ) -> Option<Result<Option<f64>, CoreError>> {
        use rayon::prelude::*;
        let rows = slot_rows(&self.rates);
        let Abm4 {
            rates,
            last_state,
            pool,
            ..
        } = self;
        let (pool, scratch) = pool.as_mut()?;
        let spans = scratch.len() / (4 * CHUNK);
        let chunks = psi.len().div_ceil(len);
        if spans < 2 || chunks < 2 * spans {
            return None;
        }
        let stage_rates = period_stage_rates(system, t, h, substeps)?;
        let span = chunks.div_ceil(spans) * len;
        let mut storage = rates.slots_mut();
        let [s0, s1, s2, s3]: [&mut [T]; 4] =
            core::array::from_fn(|_| storage.next().unwrap_or_default());
        let outcome = pool.install(|| {
            psi.par_chunks_mut(span)
                .zip(from.par_chunks(span))
                .zip(last_state.par_chunks_mut(span))
                .zip(s0.par_chunks_mut(span))
                .zip(s1.par_chunks_mut(span))
                .zip(s2.par_chunks_mut(span))
                .zip(s3.par_chunks_mut(span))
                .zip(scratch.par_chunks_mut(4 * CHUNK))
                .enumerate()
                .map(|(s, (((((((ys, fs), ls), a), b), c), d), buffers))| {
                    let mut steps = Abm4Steps {
                        rate: |stage: usize, _: f64, offset: usize, p: &[T], o: &mut [T]| {
                            stage_rates.rate_at_stage(stage, offset, p, o)
                        },
                        last: ls,
                        slots: [a, b, c, d],
                        buffers,
                        rows: &rows,
                        h,
                        substeps,
                        starters,
                        continuing,
                        difference: 0.0,
                    };
                    let found = span_period(&mut steps, s * span, len, t, substeps, fs, ys);
                    match found {
                        Ok(Some(difference)) => Outcome::Done(difference),
                        Ok(None) => Outcome::Event(s, Ok(())),
                        Err(e) => Outcome::Event(s, Err(e)),
                    }
                })
                .reduce(|| Outcome::Done(0.0), Outcome::combine)
        });
        Some(match outcome {
            Outcome::Done(difference) => Ok(Some(difference)),
            Outcome::Event(_, Ok(())) => Ok(None),
            Outcome::Event(_, Err(e)) => Err(e),
        })
    }
}

/// The piece `range` of the history entries of one PECE step (`row`: their slots, newest
/// first, all stored and distinct): the newest mutable, the three older ones shared.
fn split_rates<'s, T>(
    slots: &'s mut [&mut [T]; 4],
    row: [usize; 4],
    range: core::ops::Range<usize>,
) -> (&'s mut [T], [&'s [T]; 3]) {
    let mut newest: &mut [T] = &mut [];
    let mut by_slot: [&[T]; 4] = [&[]; 4];
    for (slot, values) in slots.iter_mut().enumerate() {
        if slot == row[0] {
            newest = &mut values[range.clone()];
        } else {
            by_slot[slot] = &values[range.clone()];
        }
    }
    let older = |age: usize| by_slot.get(row[age]).copied().unwrap_or_default();
    (newest, [older(1), older(2), older(3)])
}

impl<T: Scalar> Integrator<T> for Abm4<T> {
    fn name(&self) -> String {
        self.policy.scheme_name("abm4")
    }

    fn order(&self) -> Option<u32> {
        Some(self.policy.order(4))
    }

    fn prepare(&mut self, dim: usize) {
        self.rk4.prepare(dim);
        if self.rates.dim() != dim {
            self.rates = History::new(4, dim);
        }
        for b in [
            &mut self.last_state,
            &mut self.next_state,
            &mut self.predicted,
            &mut self.rate_hat,
        ] {
            b.resize(dim, T::zero());
        }
        self.chunk.resize(4 * CHUNK, T::zero());
        #[cfg(feature = "parallel")]
        if let Some((pool, scratch)) = &mut self.pool {
            let spans = SPANS_PER_THREAD * pool.current_num_threads();
            scratch.resize(spans * 4 * CHUNK, T::zero());
        }
        self.restart();
    }

    fn restart(&mut self) {
        self.rates.clear();
        self.grid = None;
        self.estimate = None;
    }

    fn begin_period(&mut self, boundary: Boundary) {
        if self.policy.restarts_at(boundary) {
            self.restart();
        }
    }

    fn step(
        &mut self,
        system: &mut dyn System<T>,
        t: f64,
        h: f64,
        psi: &mut [T],
    ) -> Result<(), CoreError> {
        CoreError::check_len(
            "state (ABM4 was prepared for another size)",
            self.last_state.len(),
            psi,
        )?;
        let continuing = self
            .grid
            .is_some_and(|g| g.continues(t, h) && self.rates.len() >= 3);
        if let Some((kernels, len)) = separable_chunks(system, psi.len()).filter(|_| continuing) {
            // Any failure below leaves a history that must not be reused.
            self.grid = None;
            self.estimate = None;
            if self.pece_chunked_checked(kernels, t, h, psi, len)? {
                self.grid = Some(StepGrid { next_t: t + h, h });
                return Ok(());
            }
            // `psi` is not the last result (and is unchanged): restart below.
        }
        let continues = self
            .grid
            .is_some_and(|g| g.continues(t, h) && psi == self.last_state.as_slice());
        if !continues {
            self.restart();
            self.starts += 1;
        }
        // Any failure below leaves a history that must not be reused.
        self.grid = None;
        self.estimate = None;
        if self.rates.len() < 3 {
            self.rk4.step_on(system, t, h, psi)?;
            self.rates.push(self.rk4.first_stage());
            self.starter_steps += 1;
        } else {
            // (A continuing chunked step was taken above.)
            // The deferred second E of the previous step: φ_n on this step's system.
            system.rate(t, psi, self.rates.push_slot())?;
            let (f0, f1, f2, f3) = match (
                self.rates.get(0),
                self.rates.get(1),
                self.rates.get(2),
                self.rates.get(3),
            ) {
                (Some(a), Some(b), Some(c), Some(d)) => (a, b, c, d),
                _ => unreachable!("four rates are stored after three starter steps"),
            };
            let c = T::of(h / 24.0);
            let past = f0.iter().zip(f1).zip(f2).zip(f3);
            for ((p, y), (((f0, f1), f2), f3)) in self.predicted.iter_mut().zip(&*psi).zip(past) {
                *p = *y
                    + c * (T::of(55.0) * *f0 - T::of(59.0) * *f1 + T::of(37.0) * *f2
                        - T::of(9.0) * *f3);
            }
            system.rate(t + h, &self.predicted, &mut self.rate_hat)?;
            let rates = self.rate_hat.iter().zip(f0).zip(f1).zip(f2);
            for (y, (((r, f0), f1), f2)) in psi.iter_mut().zip(rates) {
                *y += c * (T::of(9.0) * *r + T::of(19.0) * *f0 - T::of(5.0) * *f1 + *f2);
            }
            let difference = psi
                .iter()
                .zip(&self.predicted)
                .fold(0.0f64, |d, (y, p)| d.max((*y - *p).abs().as_f64()));
            self.estimate = Some(MILNE * difference);
            self.multistep_steps += 1;
        }
        self.last_state.copy_from_slice(psi);
        self.grid = Some(StepGrid { next_t: t + h, h });
        Ok(())
    }

    fn local_error_estimate(&self) -> Option<f64> {
        self.estimate
    }

    fn kernels(&mut self) -> Option<&mut dyn IntegratorKernels<T>> {
        Some(self)
    }
}

impl<T: Scalar> IntegratorKernels<T> for Abm4<T> {
    /// On a separable system large enough for chunked steps, the period piece by piece
    /// (every sub-step of a piece, with its part of the history, while it is in cache);
    /// otherwise [`stepwise_period`]. The result and the scheme's state afterwards are the
    /// stepwise ones bit for bit. If a rate fails in a period that restarted the history,
    /// the period is run again stepwise (from the unchanged `from`), so the error is the
    /// stepwise one; in a period that continued it, the error is that of the first piece
    /// that fails (in the stepwise period, the first sub-step that fails): another failing
    /// point may be named, the state is unchanged either way.
    fn step_period(
        &mut self,
        system: &mut dyn System<T>,
        t: f64,
        h: f64,
        substeps: usize,
        from: &[T],
        psi: &mut [T],
    ) -> Result<PeriodEnd, CoreError> {
        check_period_lengths(
            "state (ABM4 was prepared for another size)",
            self.last_state.len(),
            from,
            psi,
        )?;
        let (kernels, len) = match separable_chunks(system, psi.len()) {
            Some(pieces) if substeps > 0 && self.rates.capacity() == 4 => pieces,
            _ => {
                stepwise_period(self, system, t, h, substeps, from, psi)?;
                return Ok(PeriodEnd::Unchecked);
            }
        };
        if self.grid.is_some_and(|g| g.continues(t, h)) {
            // Any failure below leaves a history that must not be reused.
            self.grid = None;
            self.estimate = None;
            if self.period_chunked(kernels, t, h, substeps, from, psi, len, true)? {
                return Ok(PeriodEnd::Unchecked);
            }
            // `from` is not the last result: restart, as the first sub-step would.
        }
        self.restart();
        match self.period_chunked(kernels, t, h, substeps, from, psi, len, false) {
            Ok(_) => self.starts += 1,
            Err(_) => {
                self.restart();
                stepwise_period(self, system, t, h, substeps, from, psi)?;
            }
        }
        Ok(PeriodEnd::Unchecked)
    }
}
