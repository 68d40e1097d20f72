//! The classical fourth-order Runge–Kutta scheme.

#[allow(unused_imports)]
use crate::prelude::*;

use crate::period::{
    PieceRate, PieceSteps, check_period_lengths, period_stage_rates, piece_periods,
};
use vislink_core::kernels::{
    IntegratorKernels, PeriodEnd, StageRates, SystemKernels, stepwise_period,
};
use vislink_core::simd::{MulAdd, SimdKernel, SimdPath};
use vislink_core::{CoreError, Integrator, Scalar, System};

/// Classical RK4 (`rk4`, order 4), math §7.2:
///
/// ```text
/// k1 = φ(ψ_n, t_n)
/// k2 = φ(ψ_n + (h/2) k1, t_n + h/2)
/// k3 = φ(ψ_n + (h/2) k2, t_n + h/2)
/// k4 = φ(ψ_n + h k3, t_n + h)
/// ψ_{n+1} = ψ_n + (h/6)(k1 + 2 k2 + 2 k3 + k4)
/// ```
///
/// Every stage uses the twist at its own time (the system's job). Four evaluations of `φ`
/// per step; the stage buffers are allocated in [`Integrator::prepare`].
///
/// On a large separable system ([`SystemKernels::independent_block_len`], e.g. points: their rates are
/// independent) the step is **chunked**: the four stages and the update are done on a
/// cache-sized piece of the state ([`CHUNK`] components) before the next, through
/// [`SystemKernels::rate_range`], so that the state goes through memory once per step instead of
/// about twenty times. Every component gets exactly the same operations in the same order:
/// the result is identical, bit for bit, to the unchunked step. (If a rate fails, the error
/// is the first failing chunk's.)
///
/// The stage updates of a state of at least [`SIMD_MIN_DIM`](vislink_core::simd::SIMD_MIN_DIM)
/// components run on the [`SimdPath`] chosen once per step or period
/// ([`SimdPath::for_len`]): on the AVX2+FMA path each update is one fused multiply-add
/// per component, and the result agrees with the portable one to rounding (bit for bit on
/// the AVX2 path without FMA). [`Rk4::step_on`], the multistep schemes' starter, keeps the
/// portable updates, as those schemes' own combinations do.
#[derive(Debug, Clone, Default)]
pub struct Rk4<T: Scalar = f64> {
    k: [Vec<T>; 4],
    probe: Vec<T>,
    chunk: Vec<T>,
    /// The pool of [`Rk4::with_pool`] and the stage buffers of its spans.
    #[cfg(feature = "parallel")]
    pool: Option<(std::sync::Arc<rayon::ThreadPool>, Vec<T>)>,
}

/// Spans per thread of a parallel period (the pieces handed out to the pool's threads, so
/// that a thread slowed by another job is helped by the others).
#[cfg(feature = "parallel")]
const SPANS_PER_THREAD: usize = 4;

/// Which stage of a step a rate is evaluated at: `t`, `t + h/2` or `t + h`.
#[derive(Debug, Clone, Copy)]
pub(crate) enum Stage {
    Start = 0,
    Half = 1,
    End = 2,
}

/// Components per piece of a chunked step (a multiple of the independent block length, 3
/// for points and 24 for a point cloud): five stage buffers of this length stay in the L1
/// cache.
pub const CHUNK: usize = 480;

/// The chunk length for independent blocks of `block` components, if chunking applies to a
/// state of length `dim`.
pub(crate) fn chunk_len(block: Option<usize>, dim: usize) -> Option<usize> {
    let g = block.filter(|&g| g > 0 && g <= CHUNK)?;
    let len = CHUNK / g * g;
    (dim > 2 * len).then_some(len)
}

/// The system's kernels and the piece length, if `system` is separable
/// ([`SystemKernels::independent_block_len`]) and its state of length `dim` large enough to
/// be stepped piece by piece.
pub(crate) fn separable_chunks<T: Scalar>(
    system: &mut dyn System<T>,
    dim: usize,
) -> Option<(&mut dyn SystemKernels<T>, usize)> {
    let kernels = system.kernels()?;
    let len = chunk_len(kernels.independent_block_len(), dim)?;
    Some((kernels, len))
}

/// `probe = y + c k`, element by element (`c k + y` with multiply-add `A`: with
/// [`Unfused`](vislink_core::simd::Unfused), the same two roundings).
#[inline(always)]
fn stage_probe<T: Scalar, A: MulAdd>(probe: &mut [T], y: &[T], c: T, k: &[T]) {
    for ((p, y), k) in probe.iter_mut().zip(y).zip(k) {
        *p = A::mul_add(c, *k, *y);
    }
}

/// `y += (h/6)(k1 + 2(k2 + k3) + k4)`, element by element (the last product and sum as
/// multiply-add `A`).
#[inline(always)]
fn combine<T: Scalar, A: MulAdd>(y: &mut [T], sixth: T, k1: &[T], k2: &[T], k3: &[T], k4: &[T]) {
    let stages = k1.iter().zip(k2).zip(k3).zip(k4);
    for (y, (((k1, k2), k3), k4)) in y.iter_mut().zip(stages) {
        *y = A::mul_add(sixth, *k1 + T::of(2.0) * (*k2 + *k3) + *k4, *y);
    }
}

/// One RK4 step of a piece `y` of the state (`stages`: `k1 .. k4` and the probe, of `y`'s
/// length), `rate(stage, ψ, out)` evaluating that piece's rates: the operations of the
/// whole-state step on these components, the stage updates with multiply-add `A`.
#[inline(always)]
pub(crate) fn step_with<T: Scalar, A: MulAdd>(
    mut rate: impl FnMut(Stage, &[T], &mut [T]) -> Result<(), CoreError>,
    h: f64,
    y: &mut [T],
    stages: [&mut [T]; 5],
) -> Result<(), CoreError> {
    let [k1, k2, k3, k4, probe] = stages;
    let half = T::of(0.5 * h);
    rate(Stage::Start, y, k1)?;
    stage_probe::<T, A>(probe, y, half, k1);
    rate(Stage::Half, probe, k2)?;
    stage_probe::<T, A>(probe, y, half, k2);
    rate(Stage::Half, probe, k3)?;
    stage_probe::<T, A>(probe, y, T::of(h), k3);
    rate(Stage::End, probe, k4)?;
    combine::<T, A>(y, T::of(h / 6.0), k1, k2, k3, k4);
    Ok(())
}

impl<T: Scalar> Rk4<T> {
    /// A new RK4 scheme (call [`Integrator::prepare`] before stepping).
    pub fn new() -> Self {
        Self::default()
    }

    /// RK4 whose chunked periods ([`IntegratorKernels::step_period`] on a large separable system)
    /// run on `pool` (feature `parallel`): the state is cut into spans of whole chunks,
    /// four per thread of the pool, each span's chunks stepped through the
    /// period as serially, with the rates of the system's [`SystemKernels::stage_rates`]. The
    /// thread count is the pool's, chosen by the caller; nothing uses rayon's global pool.
    /// Each component gets the serial operations: the result equals the serial one bit for
    /// bit, and a failing period is run again serially, so its error is the serial one. A
    /// system without [`SystemKernels::stage_rates`], or too small to split, runs serially.
    ///
    /// ```
    /// use std::sync::Arc;
    /// use vislink_core::{FnSystem, Integrator, IntegratorKernels, System};
    /// use vislink_integrators::Rk4;
    ///
    /// let pool = Arc::new(rayon::ThreadPoolBuilder::new().num_threads(2).build().unwrap());
    /// let mut parallel = Rk4::with_pool(pool);
    /// parallel.prepare(4);
    /// // A plain ODE offers no stage rates: the period runs serially, with the same result.
    /// let mut sys = FnSystem::new(4, |_t, y: &[f64], out: &mut [f64]| {
    ///     for (o, y) in out.iter_mut().zip(y) { *o = -y; }
    ///     Ok(())
    /// });
    /// let mut y = [0.0; 4];
    /// parallel.step_period(&mut sys, 0.0, 0.1, 10, &[1.0; 4], &mut y)?;
    /// assert!((y[0] - (-1.0f64).exp()).abs() < 1e-6);
    /// # Ok::<(), vislink_core::CoreError>(())
    /// ```
    #[cfg(feature = "parallel")]
    pub fn with_pool(pool: std::sync::Arc<rayon::ThreadPool>) -> Self {
        Rk4 {
            pool: Some((pool, Vec::new())),
            ..Self::default()
        }
    }

    /// The period's chunks on the pool, if there is one and the state is large enough
    /// (`None`: run serially). The stage times are the serial period's (`t_{i+1} = t_i +
    /// h`, `t_i + h/2`), stage `2i + s` of sub-step `i` ([`Stage`] `s`).
    #[cfg(feature = "parallel")]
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
    ) -> Option<Result<(), CoreError>> {
        use rayon::prelude::*;
        let (pool, scratch) = self.pool.as_mut()?;
        let spans = scratch.len() / (5 * CHUNK);
        let chunks = psi.len().div_ceil(len);
        if spans < 2 || chunks < 2 * spans {
            return None;
        }
        let rates = period_stage_rates(system, t, h, substeps)?;
        let span = chunks.div_ceil(spans) * len;
        let path = SimdPath::for_len(psi.len());
        let first_error = pool.install(|| {
            psi.par_chunks_mut(span)
                .zip(from.par_chunks(span))
                .zip(scratch.par_chunks_mut(5 * CHUNK))
                .enumerate()
                .filter_map(|(s, ((ys, y0s), buffers))| {
                    path.run(Period {
                        rate: staged(rates),
                        offset: s * span,
                        len,
                        t,
                        h,
                        substeps,
                        from: y0s,
                        psi: ys,
                        stages: Stages::Pieces(buffers),
                    })
                    .err()
                    .map(|e| (s, e))
                })
                .min_by_key(|(s, _)| *s)
        });
        Some(match first_error {
            None => Ok(()),
            Some((_, e)) => Err(e),
        })
    }

    /// One RK4 step on caller-visible buffers, for schemes that start with RK4 (the
    /// multistep schemes' starter). Writes `φ(ψ_n, t_n)` into the first stage, which the
    /// caller may read back with [`Rk4::first_stage`].
    pub fn step_on(
        &mut self,
        system: &mut dyn System<T>,
        t: f64,
        h: f64,
        psi: &mut [T],
    ) -> Result<(), CoreError> {
        self.step_any(system, t, h, psi, true, SimdPath::Portable)
    }

    /// One step, piece by piece on a large separable system, else on the whole state; with
    /// `keep_first_stage`, the first stage is kept for [`Rk4::first_stage`]; the stage
    /// updates on `path`.
    fn step_any(
        &mut self,
        system: &mut dyn System<T>,
        t: f64,
        h: f64,
        psi: &mut [T],
        keep_first_stage: bool,
        path: SimdPath,
    ) -> Result<(), CoreError> {
        CoreError::check_len(
            "state (RK4 was prepared for another size)",
            self.probe.len(),
            psi,
        )?;
        match separable_chunks(system, psi.len()) {
            // The chunked step: every stage of one piece of `len` components, then the next.
            Some((kernels, len)) => path.run(Step {
                rate: ranged(kernels),
                t,
                h,
                psi,
                len,
                first: keep_first_stage.then_some(&mut self.k[0][..]),
                stages: Stages::Pieces(&mut self.chunk),
            }),
            None => {
                let [k1, k2, k3, k4] = &mut self.k;
                let len = psi.len();
                path.run(Step {
                    rate: move |_: usize, time: f64, _: usize, p: &[T], o: &mut [T]| {
                        system.rate(time, p, o)
                    },
                    t,
                    h,
                    psi,
                    len,
                    first: None,
                    stages: Stages::Whole([&mut k1[..], k2, k3, k4, &mut self.probe]),
                })
            }
        }
    }

    /// The whole period piece by piece: every sub-step of one piece of `len` components
    /// (in cache), then the next piece; each component gets the operations of
    /// [`stepwise_period`] over chunked steps, so the result is theirs bit for bit.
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
    ) -> Result<(), CoreError> {
        SimdPath::for_len(psi.len()).run(Period {
            rate: ranged(system),
            offset: 0,
            len,
            t,
            h,
            substeps,
            from,
            psi,
            stages: Stages::Pieces(&mut self.chunk),
        })
    }

    /// The chunked period through the system's [`SystemKernels::stage_rates`] (the period's
    /// twists computed once, indexed by stage instead of looked up by time at every rate of
    /// every piece): the parallel period's pieces on the calling thread, whose numbers are
    /// the serial ones bit for bit. `None` if the system offers no stage rates or the
    /// period has more sub-steps than its twist table.
    #[allow(clippy::too_many_arguments)]
    fn period_staged_chunked(
        &mut self,
        system: &mut dyn SystemKernels<T>,
        t: f64,
        h: f64,
        substeps: usize,
        from: &[T],
        psi: &mut [T],
        len: usize,
    ) -> Option<Result<(), CoreError>> {
        let rates = period_stage_rates(system, t, h, substeps)?;
        Some(SimdPath::for_len(psi.len()).run(Period {
            rate: staged(rates),
            offset: 0,
            len,
            t,
            h,
            substeps,
            from,
            psi,
            stages: Stages::Pieces(&mut self.chunk),
        }))
    }

    /// A small separable system's period at once through [`SystemKernels::stage_rates`] (the
    /// period's twists computed once, no lookup per evaluation): the operations of the
    /// stepwise period on the whole state. `None` if the system offers no stage rates.
    fn period_staged(
        &mut self,
        system: &mut dyn System<T>,
        t: f64,
        h: f64,
        substeps: usize,
        from: &[T],
        psi: &mut [T],
    ) -> Option<Result<(), CoreError>> {
        let rates = period_stage_rates(system.kernels()?, t, h, substeps)?;
        let [k1, k2, k3, k4] = &mut self.k;
        let stages = [&mut k1[..], k2, k3, k4, &mut self.probe];
        Some(SimdPath::for_len(psi.len()).run(Period {
            rate: staged(rates),
            offset: 0,
            len: psi.len(),
            t,
            h,
            substeps,
            from,
            psi,
            stages: Stages::Whole(stages),
        }))
    }

    /// `φ(ψ_n, t_n)` of the last step (its first stage).
    pub fn first_stage(&self) -> &[T] {
        &self.k[0]
    }
}

impl<T: Scalar> Integrator<T> for Rk4<T> {
    fn name(&self) -> String {
        "rk4".into()
    }

    fn order(&self) -> Option<u32> {
        Some(4)
    }

    fn prepare(&mut self, dim: usize) {
        for k in &mut self.k {
            k.resize(dim, T::zero());
        }
        self.probe.resize(dim, T::zero());
        self.chunk.resize(5 * CHUNK, T::zero());
        #[cfg(feature = "parallel")]
        if let Some((pool, scratch)) = &mut self.pool {
            let spans = SPANS_PER_THREAD * pool.current_num_threads();
            scratch.resize(spans * 5 * CHUNK, T::zero());
        }
    }

    fn restart(&mut self) {}

    fn step(
        &mut self,
        system: &mut dyn System<T>,
        t: f64,
        h: f64,
        psi: &mut [T],
    ) -> Result<(), CoreError> {
        // Nobody reads the first stage back: it stays in the chunk buffers.
        let path = SimdPath::for_len(psi.len());
        self.step_any(system, t, h, psi, false, path)
    }

    fn kernels(&mut self) -> Option<&mut dyn IntegratorKernels<T>> {
        Some(self)
    }
}

impl<T: Scalar> IntegratorKernels<T> for Rk4<T> {
    /// On a separable system large enough for chunked steps, the period piece by piece
    /// (every sub-step of a piece while it is in cache); otherwise [`stepwise_period`].
    /// Bit for bit the stepwise result; if a rate fails, the period is run again stepwise
    /// (from the unchanged `from`) so that the error is the stepwise one.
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
            "state (RK4 was prepared for another size)",
            self.probe.len(),
            from,
            psi,
        )?;
        let result = match separable_chunks(system, psi.len()) {
            Some((kernels, len)) => {
                #[cfg(feature = "parallel")]
                if let Some(result) = self.period_parallel(kernels, t, h, substeps, from, psi, len)
                {
                    return result
                        .or_else(|_| stepwise_period(self, system, t, h, substeps, from, psi))
                        .map(|()| PeriodEnd::Unchecked);
                }
                match self.period_staged_chunked(kernels, t, h, substeps, from, psi, len) {
                    Some(result) => result,
                    None => self.period_chunked(kernels, t, h, substeps, from, psi, len),
                }
            }
            None => match self.period_staged(system, t, h, substeps, from, psi) {
                Some(result) => result,
                None => {
                    return stepwise_period(self, system, t, h, substeps, from, psi)
                        .map(|()| PeriodEnd::Unchecked);
                }
            },
        };
        result
            .or_else(|_| stepwise_period(self, system, t, h, substeps, from, psi))
            .map(|()| PeriodEnd::Unchecked)
    }
}

/// The four stage buffers and the probe of one piece of `n` components, cut from `buffers`
/// (five of [`CHUNK`] components).
#[inline(always)]
fn piece_stages<T>(buffers: &mut [T], n: usize) -> [&mut [T]; 5] {
    let (c1, rest) = buffers.split_at_mut(CHUNK);
    let (c2, rest) = rest.split_at_mut(CHUNK);
    let (c3, rest) = rest.split_at_mut(CHUNK);
    let (c4, cp) = rest.split_at_mut(CHUNK);
    [
        &mut c1[..n],
        &mut c2[..n],
        &mut c3[..n],
        &mut c4[..n],
        &mut cp[..n],
    ]
}

/// One RK4 step of `psi` piece by piece ([`Rk4::step_any`]): every stage of one piece of
/// `len` components, then the next (one piece, the whole state, when `len` is its length),
/// through `rate`; the first stages kept in `first` if given. A kernel of the SIMD paths.
struct Step<'a, T: Scalar, R> {
    rate: R,
    t: f64,
    h: f64,
    psi: &'a mut [T],
    len: usize,
    first: Option<&'a mut [T]>,
    stages: Stages<'a, T>,
}

impl<T: Scalar, R: PieceRate<T>> SimdKernel for Step<'_, T, R> {
    type Output = Result<(), CoreError>;

    #[inline(always)]
    fn run<A: MulAdd>(mut self) -> Self::Output {
        let dim = self.psi.len();
        let mut start = 0;
        // At least one piece: an empty state is stepped once, as a whole.
        loop {
            let end = (start + self.len).min(dim);
            let y = &mut self.psi[start..end];
            let [k1, k2, k3, k4, probe] = self.stages.cut(y.len());
            let k1 = match self.first.as_deref_mut() {
                Some(first) => &mut first[start..end],
                None => k1,
            };
            let stages = [k1, k2, k3, k4, probe];
            period_step::<T, A>(&mut self.rate, 0, self.t, self.h, start, y, stages)?;
            if end >= dim {
                return Ok(());
            }
            start = end;
        }
    }
}

/// The stage buffers of a period: five of [`CHUNK`] components cut for each piece
/// ([`piece_stages`]), or the whole state's `k1 .. k4` and probe (one piece).
enum Stages<'a, T> {
    Pieces(&'a mut [T]),
    Whole([&'a mut [T]; 5]),
}

impl<T> Stages<'_, T> {
    /// The stage buffers `k1 .. k4` and the probe of a piece of `n` components (the whole
    /// state's, of its length, for [`Stages::Whole`]).
    #[inline(always)]
    fn cut(&mut self, n: usize) -> [&mut [T]; 5] {
        match self {
            Stages::Pieces(buffers) => piece_stages(buffers, n),
            Stages::Whole([k1, k2, k3, k4, probe]) => {
                [&mut **k1, &mut **k2, &mut **k3, &mut **k4, &mut **probe]
            }
        }
    }
}

/// A piece's rate through the system's [`SystemKernels::rate_range`] at the stage's time.
#[inline(always)]
fn ranged<T: Scalar>(system: &mut dyn SystemKernels<T>) -> impl PieceRate<T> + '_ {
    move |_: usize, time: f64, offset: usize, p: &[T], o: &mut [T]| {
        system.rate_range(time, offset, p, o)
    }
}

/// A period's rate through the system's stage rates (the time is the stage's).
#[inline(always)]
fn staged<T: Scalar>(rates: &dyn StageRates<T>) -> impl PieceRate<T> + '_ {
    move |stage: usize, _: f64, offset: usize, p: &[T], o: &mut [T]| {
        rates.rate_at_stage(stage, offset, p, o)
    }
}

/// RK4's sub-steps of a period's pieces ([`piece_periods`]), the stage updates with
/// multiply-add `A`.
struct Rk4Steps<'a, T, R, A> {
    rate: R,
    h: f64,
    stages: Stages<'a, T>,
    path: core::marker::PhantomData<A>,
}

impl<T: Scalar, R: PieceRate<T>, A: MulAdd> PieceSteps<T> for Rk4Steps<'_, T, R, A> {
    #[inline(always)]
    fn step(
        &mut self,
        i: usize,
        ti: f64,
        at: usize,
        _: core::ops::Range<usize>,
        y: &mut [T],
    ) -> Result<(), CoreError> {
        let stages = self.stages.cut(y.len());
        period_step::<T, A>(&mut self.rate, i, ti, self.h, at, y, stages)
    }
}

/// Sub-step `i` (from `t_i = ti`) of a period's RK4 step of the piece `y` at offset `at`,
/// through the period's `rate` (stages `2i`, `2i + 1`, `2i + 2`), the stage updates with
/// multiply-add `A`: [`step_with`] at the stage times `t_i`, `t_i + h/2`, `t_i + h`.
#[inline(always)]
pub(crate) fn period_step<T: Scalar, A: MulAdd>(
    rate: &mut impl PieceRate<T>,
    i: usize,
    ti: f64,
    h: f64,
    at: usize,
    y: &mut [T],
    stages: [&mut [T]; 5],
) -> Result<(), CoreError> {
    let half = 0.5 * h;
    let time = |stage| match stage {
        Stage::Start => ti,
        Stage::Half => ti + half,
        Stage::End => ti + h,
    };
    let rate =
        |stage: Stage, p: &[T], o: &mut [T]| rate(2 * i + stage as usize, time(stage), at, p, o);
    step_with::<T, A>(rate, h, y, stages)
}

/// A period of RK4 steps over the pieces of `len` components of `psi` (from `from`; `psi`
/// starting at component `offset` of the state), through `rate`: [`Rk4`]'s chunked,
/// staged, whole-state and parallel periods. A kernel of the SIMD paths.
struct Period<'a, T: Scalar, R> {
    rate: R,
    offset: usize,
    len: usize,
    t: f64,
    h: f64,
    substeps: usize,
    from: &'a [T],
    psi: &'a mut [T],
    stages: Stages<'a, T>,
}

impl<T: Scalar, R: PieceRate<T>> SimdKernel for Period<'_, T, R> {
    type Output = Result<(), CoreError>;

    #[inline(always)]
    fn run<A: MulAdd>(self) -> Self::Output {
        let Period {
            rate,
            offset,
            len,
            t,
            h,
            substeps,
            from,
            psi,
            stages,
        } = self;
        let mut steps = Rk4Steps {
            rate,
            h,
            stages,
            path: core::marker::PhantomData::<A>,
        };
        piece_periods(&mut steps, offset, len, t, h, substeps, from, psi).map(|_| ())
    }
}
