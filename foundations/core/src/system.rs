//! The generic system `ψ_dot = φ(ψ, t)` that integrators advance, and its feature form.

#[allow(unused_imports)]
use crate::prelude::*;

use crate::capability::{self, ExactKinematics, RigidFeature};
use crate::kernels::{FeatureKernels, PeriodEnd, StageRates, SystemKernels, flow_stepwise};
use crate::{BlockLayout, CoreError, Feature, Kinematics, Scalar, Twist, se3_exp};
use core::sync::atomic::{AtomicUsize, Ordering};
use nalgebra::Isometry3;

/// Which rigid flow a closed-form solver asks a [`System`] for (see [`System::flow`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Flow {
    /// The twist at the start of the step held over the step: the SE(3) exponential of
    /// `h v_c(t)` (math §3.5, the paper's Algorithm 3, "analytic, v_c constant").
    HeldTwist,
    /// The robot's exact motion under its held inputs (math §3.3, the paper's
    /// "analytic, v_c variable" solution, for any robot that gives it).
    ExactMotion,
}

/// How the twist is evaluated inside a control period (architecture, "The three traits"; math §7.1).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum TwistMode {
    /// `v_c(t_k) = J(q_k) q_dot_k` held for the whole period (the paper's Algorithm 4,
    /// case 1): a modelling error of order `Ts` that no scheme removes.
    Constant,
    /// `v_c(t) = J(q(t)) q_dot_k` re-evaluated at every evaluation of `φ`, from the
    /// configuration advanced under the held inputs (math §7.1). The default.
    #[default]
    Varying,
}

/// An ordinary differential system `ψ_dot = φ(ψ, t)`: what an
/// [`Integrator`](crate::Integrator) advances.
///
/// Methods take `&mut self` so that a system may keep caller-owned scratch and counters.
///
/// # Example: a system of your own, with its Jacobian
///
/// The harmonic oscillator `x_dot = v`, `v_dot = −x`, integrated by a scheme that only sees
/// the trait (here a hand-written explicit midpoint step, to keep the example self-contained).
///
/// ```
/// use vislink_core::{BlockLayout, CoreError, System};
///
/// struct Oscillator { evaluations: usize }
///
/// impl System for Oscillator {
///     fn dim(&self) -> usize { 2 }
///     fn rate(&mut self, _t: f64, y: &[f64], out: &mut [f64]) -> Result<(), CoreError> {
///         self.evaluations += 1;
///         out[0] = y[1];
///         out[1] = -y[0];
///         Ok(())
///     }
///     fn jacobian_layout(&self) -> BlockLayout<'_> { BlockLayout::Uniform(2) }
///     fn rate_jacobian(&mut self, _t: f64, _y: &[f64], out: &mut [f64]) -> Result<(), CoreError> {
///         out.copy_from_slice(&[0.0, 1.0, -1.0, 0.0]);
///         Ok(())
///     }
/// }
///
/// let mut sys = Oscillator { evaluations: 0 };
/// let (mut y, h) = ([1.0, 0.0], 1e-3);
/// let (mut k, mut mid) = ([0.0; 2], [0.0; 2]);
/// for n in 0..1000 {
///     let t = n as f64 * h;
///     sys.rate(t, &y, &mut k)?;
///     for i in 0..2 { mid[i] = y[i] + 0.5 * h * k[i]; }
///     sys.rate(t + 0.5 * h, &mid, &mut k)?;
///     for i in 0..2 { y[i] += h * k[i]; }
/// }
/// assert!((y[0] - 1f64.cos()).abs() < 1e-6 && (y[1] + 1f64.sin()).abs() < 1e-6);
/// assert_eq!(sys.evaluations, 2000);
/// # Ok::<(), CoreError>(())
/// ```
pub trait System<T: Scalar = f64> {
    /// Dimension of `ψ`.
    fn dim(&self) -> usize;

    /// Writes `φ(ψ, t)` into `out`.
    fn rate(&mut self, t: f64, psi: &[T], out: &mut [T]) -> Result<(), CoreError>;

    /// Block-diagonal layout of [`rate_jacobian`](System::rate_jacobian). Default: dense.
    fn jacobian_layout(&self) -> BlockLayout<'_> {
        BlockLayout::Uniform(self.dim())
    }

    /// Writes `∂φ/∂ψ (ψ, t)` into `out`, in the blocks of
    /// [`jacobian_layout`](System::jacobian_layout). Default: unsupported (an implicit scheme
    /// then falls back to finite differences of [`rate`](System::rate)).
    fn rate_jacobian(&mut self, t: f64, psi: &[T], out: &mut [T]) -> Result<(), CoreError> {
        let _ = (t, psi, out);
        Err(CoreError::Unsupported {
            what: "analytic rate Jacobian",
            by: "this system".into(),
        })
    }

    /// Moves `psi` from `t` to `t + h` by an exact rigid flow, for the closed-form solvers.
    /// Default: unsupported (a plain ODE has no camera). A [`FeatureSystem`] flows a
    /// [`RigidFeature`] (and, for [`Flow::ExactMotion`], on an [`ExactKinematics`]): the
    /// estimator checks both when it is built ([`capability::check_flow`]).
    fn flow(&mut self, kind: Flow, t: f64, h: f64, psi: &mut [T]) -> Result<(), CoreError> {
        let _ = (kind, t, h, psi);
        Err(CoreError::Unsupported {
            what: "rigid flow",
            by: "this system".into(),
        })
    }

    /// The system's fused kernels, if it offers any ([`SystemKernels`]): rates piece by
    /// piece of a separable state, a closed-form period in one pass. Schemes use them
    /// through the functions of [`kernels`](crate::kernels), which fall back to the
    /// contract methods above. A system that implements [`SystemKernels`] returns
    /// `Some(self)`. Default: `None`.
    fn kernels(&mut self) -> Option<&mut dyn SystemKernels<T>> {
        None
    }
}

/// A [`System`] from a closure `φ(t, ψ, out)`, for plain ODEs (test problems, user models).
pub struct FnSystem<F> {
    dim: usize,
    rate: F,
}

impl<F> FnSystem<F> {
    /// A system of dimension `dim` whose rate is `rate(t, ψ, out)`.
    pub fn new(dim: usize, rate: F) -> Self {
        FnSystem { dim, rate }
    }
}

impl<T: Scalar, F> System<T> for FnSystem<F>
where
    F: FnMut(f64, &[T], &mut [T]) -> Result<(), CoreError>,
{
    fn dim(&self) -> usize {
        self.dim
    }

    fn rate(&mut self, t: f64, psi: &[T], out: &mut [T]) -> Result<(), CoreError> {
        (self.rate)(t, psi, out)
    }
}

/// Caller-owned scratch of a [`FeatureSystem`], allocated once per feature and robot.
///
/// It also holds the table of the twists a period has evaluated (up to [`TWIST_TABLE`]
/// distinct stage times), allocated by [`SystemScratch::new`] (a `Default` scratch
/// allocates it at its first use).
#[derive(Debug, Clone, Default)]
pub struct SystemScratch<T: Scalar = f64> {
    configuration: Vec<T>,
    jacobian: Vec<T>,
    interaction: Vec<T>,
    consistency_tolerance: Option<f64>,
    twists: Vec<(f64, Twist<T>)>,
    motions: Vec<Isometry3<T>>,
    stage_twists: Vec<Twist<T>>,
}

/// Distinct stage times whose twists a [`FeatureSystem`] remembers over one period (RK4
/// with `N` sub-steps visits at most `3N`; beyond, the oldest entries are replaced), and
/// the most stage times [`SystemKernels::stage_rates`](crate::SystemKernels::stage_rates) evaluates at once.
pub const TWIST_TABLE: usize = 64;

/// The most sub-steps whose motions [`SystemKernels::flow_period`](crate::SystemKernels::flow_period) computes at once, before one
/// pass over the state (beyond, it flows sub-step by sub-step).
pub const FLOW_PERIOD_SUBSTEPS: usize = 64;

impl<T: Scalar> SystemScratch<T> {
    /// Scratch sized for `feature` on `kinematics`.
    pub fn new(feature: &dyn Feature<T>, kinematics: &dyn Kinematics<T>) -> Self {
        SystemScratch {
            configuration: vec![T::zero(); kinematics.configuration_dim()],
            jacobian: vec![T::zero(); feature.rate_jacobian_scratch()],
            interaction: Vec::new(),
            consistency_tolerance: None,
            twists: Vec::with_capacity(TWIST_TABLE),
            motions: Vec::with_capacity(FLOW_PERIOD_SUBSTEPS),
            stage_twists: Vec::with_capacity(TWIST_TABLE),
        }
    }

    /// Switches the rate/interaction consistency check on (`Some(tolerance)`) or off.
    ///
    /// When on, every evaluation of `φ` also fills the feature's interaction matrix `L` and
    /// checks `|L v − rate|∞ ≤ tolerance · max(1, |rate|∞)` component by component, returning
    /// [`CoreError::InconsistentFeature`] on the first disagreement: a debugging aid for a
    /// user feature whose `rate` and `interaction` disagree. It costs a full `L` per
    /// evaluation; the buffer is allocated here, not per evaluation.
    ///
    /// # Errors
    /// [`CoreError::InvalidParameter`] if the tolerance is not finite and positive.
    pub fn set_consistency_check(
        &mut self,
        feature: &dyn Feature<T>,
        tolerance: Option<f64>,
    ) -> Result<(), CoreError> {
        if let Some(tol) = tolerance {
            if !(tol.is_finite() && tol > 0.0) {
                return Err(CoreError::InvalidParameter {
                    what: "consistency-check tolerance",
                    value: tol,
                    requirement: "must be finite and positive",
                });
            }
            self.interaction.resize(6 * feature.dim(), T::zero());
        }
        self.consistency_tolerance = tolerance;
        Ok(())
    }
}

/// Checks `L v` against `rate` (see [`SystemScratch::set_consistency_check`]).
fn check_consistency<T: Scalar>(
    feature: &dyn Feature<T>,
    psi: &[T],
    twist: &Twist<T>,
    rate: &[T],
    interaction: &mut [T],
    tolerance: f64,
) -> Result<(), CoreError> {
    feature.interaction(psi, interaction)?;
    let v = twist.to_array();
    let scale = rate.iter().fold(T::one(), |m, r| m.max(r.abs()));
    for (component, (row, &from_rate)) in interaction.chunks_exact(6).zip(rate).enumerate() {
        let from_interaction = row
            .iter()
            .zip(&v)
            .fold(T::zero(), |sum, (&l, &v)| sum + l * v);
        if (from_interaction - from_rate).abs() > T::of(tolerance) * scale
            || !from_interaction.is_finite()
        {
            return Err(CoreError::InconsistentFeature {
                feature: feature.name(),
                component,
                from_rate: from_rate.as_f64(),
                from_interaction: from_interaction.as_f64(),
            });
        }
    }
    Ok(())
}

/// The vision/motion link over one control period as a [`System`]:
/// `φ(ψ, t) = L(ψ) v_c(t)`, `v_c(t) = J(q(t)) q_dot_k`, `q(t)` the configuration advanced from
/// `q_k` (at `t_k`) under the held inputs `q_dot_k` (math §7.1).
///
/// With [`TwistMode::Constant`] the twist is `v_c(t_k)` throughout.
pub struct FeatureSystem<'a, T: Scalar = f64> {
    feature: &'a dyn Feature<T>,
    /// The feature's kernels, looked up once ([`Feature::kernels`]).
    feature_kernels: Option<&'a dyn FeatureKernels<T>>,
    /// The feature's rigid move, looked up once ([`Feature::rigid`]).
    rigid: Option<&'a dyn RigidFeature<T>>,
    /// The robot's exact displacement, looked up once ([`Kinematics::exact`]).
    exact: Option<&'a dyn ExactKinematics<T>>,
    /// Their independent block length, unless the consistency check is on (it needs whole
    /// evaluations).
    block_len: Option<usize>,
    kinematics: &'a dyn Kinematics<T>,
    start_configuration: &'a [T],
    inputs: &'a [T],
    start_time: f64,
    mode: TwistMode,
    start_twist: Twist<T>,
    scratch: &'a mut SystemScratch<T>,
    evaluations: u64,
    /// Evaluations made through [`StageRates`] (from several threads).
    stage_evaluations: AtomicUsize,
    /// Where the last twist was found in `scratch.twists` (the period's table of evaluated
    /// stage times, searched from there: RK4's two half-step stages share one time, and a
    /// chunked step or period visits the same sequence of times once per chunk, so the
    /// next time is almost always at the cursor or just after it).
    cursor: usize,
    /// The next entry to replace once the table is full (round robin).
    replace: usize,
    /// The latest time in the table.
    latest: f64,
}

impl<'a, T: Scalar> FeatureSystem<'a, T> {
    /// The system of `feature` seen from `kinematics`, over the period starting at
    /// `start_time` in configuration `start_configuration` with held `inputs`.
    ///
    /// # Errors
    /// Invalid configuration or inputs, or a scratch sized for another feature or robot.
    pub fn new(
        feature: &'a dyn Feature<T>,
        kinematics: &'a dyn Kinematics<T>,
        start_time: f64,
        start_configuration: &'a [T],
        inputs: &'a [T],
        mode: TwistMode,
        scratch: &'a mut SystemScratch<T>,
    ) -> Result<Self, CoreError> {
        kinematics.check_configuration(start_configuration)?;
        kinematics.check_inputs(inputs)?;
        CoreError::check_len(
            "system scratch (configuration)",
            kinematics.configuration_dim(),
            &scratch.configuration,
        )?;
        if scratch.jacobian.len() < feature.rate_jacobian_scratch() {
            return Err(CoreError::DimensionMismatch {
                what: "system scratch (rate Jacobian)",
                expected: feature.rate_jacobian_scratch(),
                got: scratch.jacobian.len(),
            });
        }
        let start_twist = kinematics.twist(start_configuration, inputs)?;
        scratch.twists.clear();
        let feature_kernels = feature.kernels();
        let block_len = match scratch.consistency_tolerance {
            None => feature_kernels.and_then(|k| k.independent_block_len()),
            Some(_) => None,
        };
        Ok(FeatureSystem {
            feature,
            feature_kernels,
            rigid: feature.rigid(),
            exact: kinematics.exact(),
            block_len,
            kinematics,
            start_configuration,
            inputs,
            start_time,
            mode,
            start_twist,
            scratch,
            evaluations: 0,
            stage_evaluations: AtomicUsize::new(0),
            cursor: 0,
            replace: 0,
            latest: f64::NEG_INFINITY,
        })
    }

    /// The camera twist used at time `t`: `v_c(t_k)` with [`TwistMode::Constant`], else
    /// `J(q(t)) q_dot_k` (evaluated once per distinct `t`).
    pub fn twist_at(&mut self, t: f64) -> Result<Twist<T>, CoreError> {
        match self.mode {
            TwistMode::Constant => Ok(self.start_twist),
            TwistMode::Varying => {
                let table = &self.scratch.twists;
                let len = table.len();
                // A time after every one in the table is new (a stepwise period's times
                // grow): no search.
                if t <= self.latest {
                    let mut j = self.cursor;
                    for _ in 0..len {
                        if j >= len {
                            j = 0;
                        }
                        if table[j].0 == t {
                            self.cursor = j;
                            return Ok(table[j].1);
                        }
                        j += 1;
                    }
                }
                self.latest = self.latest.max(t);
                let twist = self.kinematics.twist_after(
                    self.start_configuration,
                    self.inputs,
                    T::of(t - self.start_time),
                    &mut self.scratch.configuration,
                )?;
                let table = &mut self.scratch.twists;
                if table.len() < TWIST_TABLE {
                    self.cursor = table.len();
                    table.push((t, twist));
                } else {
                    self.cursor = self.replace;
                    table[self.replace] = (t, twist);
                    self.replace = (self.replace + 1) % TWIST_TABLE;
                }
                Ok(twist)
            }
        }
    }

    /// Number of evaluations of `φ` so far (calls of [`System::rate`], chunked ones counted
    /// at their first chunk, through [`SystemKernels::stage_rates`](crate::SystemKernels::stage_rates) included).
    pub fn evaluations(&self) -> u64 {
        self.evaluations + self.stage_evaluations.load(Ordering::Relaxed) as u64
    }

    /// The camera's displacement over `[t, t + h]` for a closed-form flow.
    fn motion(&mut self, kind: Flow, t: f64, h: f64) -> Result<Isometry3<T>, CoreError> {
        Ok(match kind {
            Flow::HeldTwist => se3_exp(&self.twist_at(t)?, T::of(h)),
            Flow::ExactMotion => {
                let exact = match self.exact {
                    Some(exact) => exact,
                    None => capability::exact(self.kinematics, "the exact-motion flow")?,
                };
                self.advance_configuration(t)?;
                exact.displacement(&self.scratch.configuration, self.inputs, T::of(h))?
            }
        })
    }

    /// The feature's rigid move, or the error naming the capability it lacks.
    fn rigid(&self) -> Result<&'a dyn RigidFeature<T>, CoreError> {
        match self.rigid {
            Some(rigid) => Ok(rigid),
            None => capability::rigid(self.feature, "a closed-form flow"),
        }
    }

    fn advance_configuration(&mut self, t: f64) -> Result<(), CoreError> {
        self.kinematics.advance(
            self.start_configuration,
            self.inputs,
            T::of(t - self.start_time),
            &mut self.scratch.configuration,
        )
    }
}

impl<T: Scalar> System<T> for FeatureSystem<'_, T> {
    fn dim(&self) -> usize {
        self.feature.dim()
    }

    fn rate(&mut self, t: f64, psi: &[T], out: &mut [T]) -> Result<(), CoreError> {
        self.evaluations += 1;
        let twist = self.twist_at(t)?;
        self.feature.rate(psi, &twist, out)?;
        match self.scratch.consistency_tolerance {
            None => Ok(()),
            Some(tolerance) => check_consistency(
                self.feature,
                psi,
                &twist,
                out,
                &mut self.scratch.interaction,
                tolerance,
            ),
        }
    }

    fn jacobian_layout(&self) -> BlockLayout<'_> {
        self.feature.jacobian_layout()
    }

    fn rate_jacobian(&mut self, t: f64, psi: &[T], out: &mut [T]) -> Result<(), CoreError> {
        let twist = self.twist_at(t)?;
        self.feature
            .rate_jacobian(psi, &twist, out, &mut self.scratch.jacobian)
    }

    fn flow(&mut self, kind: Flow, t: f64, h: f64, psi: &mut [T]) -> Result<(), CoreError> {
        let rigid = self.rigid()?;
        let motion = self.motion(kind, t, h)?;
        rigid.displace(psi, &motion)
    }

    /// Always offered: the rates piece by piece when the feature is separable, and the
    /// closed-form period's motions computed once, whatever the feature.
    fn kernels(&mut self) -> Option<&mut dyn SystemKernels<T>> {
        Some(self)
    }
}

impl<T: Scalar> SystemKernels<T> for FeatureSystem<'_, T> {
    /// The feature's independent block length, unless the consistency check is on (it needs
    /// whole evaluations).
    fn independent_block_len(&self) -> Option<usize> {
        self.block_len
    }

    /// One piece of `φ`; the piece at `offset = 0` counts as one evaluation.
    fn rate_range(
        &mut self,
        t: f64,
        offset: usize,
        psi: &[T],
        out: &mut [T],
    ) -> Result<(), CoreError> {
        if offset == 0 {
            self.evaluations += 1;
        }
        let twist = self.twist_at(t)?;
        feature_rate_range(self.feature, self.feature_kernels, offset, psi, &twist, out)
    }

    /// The twists of `times` computed now (the values [`FeatureSystem::twist_at`] gives the
    /// serial evaluations), then the feature's
    /// [`FeatureKernels::rate_range`](crate::kernels::FeatureKernels::rate_range) with them.
    /// `None` for a feature that is not separable, with the consistency check on, beyond
    /// [`TWIST_TABLE`] times, or if a twist fails (the serial path then reports it).
    fn stage_rates(&mut self, times: &[f64]) -> Option<&dyn StageRates<T>> {
        if SystemKernels::independent_block_len(self).is_none() || times.len() > TWIST_TABLE {
            return None;
        }
        self.scratch.stage_twists.clear();
        for &t in times {
            // `twist_at`'s value, without its table (the times are distinct here).
            let twist = match self.mode {
                TwistMode::Constant => self.start_twist,
                TwistMode::Varying => self
                    .kinematics
                    .twist_after(
                        self.start_configuration,
                        self.inputs,
                        T::of(t - self.start_time),
                        &mut self.scratch.configuration,
                    )
                    .ok()?,
            };
            self.scratch.stage_twists.push(twist);
        }
        Some(self)
    }

    /// Through [`RigidFeature::displace_from`]: one pass over the state.
    fn flow_from(
        &mut self,
        kind: Flow,
        t: f64,
        h: f64,
        from: &[T],
        psi: &mut [T],
    ) -> Result<(), CoreError> {
        let rigid = self.rigid()?;
        let motion = self.motion(kind, t, h)?;
        rigid.displace_from(from, psi, &motion)
    }

    /// The period's motions computed first (up to [`FLOW_PERIOD_SUBSTEPS`] sub-steps; beyond,
    /// [`flow_stepwise`]), then [`RigidFeature::displace_sequence_in_view`]: for point features,
    /// one pass over the state per period, the end state's check included (returned as
    /// [`PeriodEnd::Checked`]). If anything fails, the period is flowed again stepwise (from
    /// the unchanged `from`), so that the error is the stepwise one.
    fn flow_period(
        &mut self,
        kind: Flow,
        t: f64,
        h: f64,
        substeps: usize,
        from: &[T],
        psi: &mut [T],
    ) -> Result<PeriodEnd, CoreError> {
        if substeps == 0 || substeps > FLOW_PERIOD_SUBSTEPS {
            flow_stepwise(self, kind, t, h, substeps, from, psi)?;
            return Ok(PeriodEnd::Unchecked);
        }
        self.scratch.motions.clear();
        let mut fused = Ok(());
        let mut ti = t;
        for _ in 0..substeps {
            match self.motion(kind, ti, h) {
                Ok(motion) => self.scratch.motions.push(motion),
                Err(e) => {
                    fused = Err(e);
                    break;
                }
            }
            ti += h;
        }
        let fused = fused.and_then(|()| {
            self.rigid()?
                .displace_sequence_in_view(from, psi, &self.scratch.motions)
        });
        match fused {
            Ok(out_of_view) => Ok(PeriodEnd::Checked { out_of_view }),
            // The moves or the end state's check failed: the stepwise moves give the
            // stepwise error (or succeed, and the estimator's check names the failure).
            Err(_) => {
                flow_stepwise(self, kind, t, h, substeps, from, psi)?;
                Ok(PeriodEnd::Unchecked)
            }
        }
    }
}

/// [`FeatureKernels::rate_range`](crate::kernels::FeatureKernels::rate_range) of a feature, or the error that it offers none.
fn feature_rate_range<T: Scalar>(
    feature: &dyn Feature<T>,
    kernels: Option<&dyn FeatureKernels<T>>,
    offset: usize,
    psi: &[T],
    twist: &Twist<T>,
    out: &mut [T],
) -> Result<(), CoreError> {
    match kernels {
        Some(kernels) => kernels.rate_range(offset, psi, twist, out),
        None => Err(CoreError::Unsupported {
            what: "chunked rate evaluation",
            by: feature.name(),
        }),
    }
}

/// [`SystemKernels::stage_rates`]' view: the feature's rates at the stored stage twists; the
/// chunk at `offset = 0` counts as one evaluation (calls at offset 0 made concurrently from
/// several threads may be counted once).
impl<T: Scalar> StageRates<T> for FeatureSystem<'_, T> {
    fn rate_at_stage(
        &self,
        stage: usize,
        offset: usize,
        psi: &[T],
        out: &mut [T],
    ) -> Result<(), CoreError> {
        let twist = self
            .scratch
            .stage_twists
            .get(stage)
            .ok_or(CoreError::DimensionMismatch {
                what: "stage index (times given to stage_rates)",
                expected: self.scratch.stage_twists.len(),
                got: stage,
            })?;
        if offset == 0 {
            // A relaxed load and store, not an atomic increment (a locked instruction per
            // evaluation is a visible share of a small period; the book's performance
            // chapter has the measurement): exact as long as calls at offset 0 are not
            // concurrent, as in the built-in schemes (one thread steps the piece that holds
            // offset 0).
            let count = self.stage_evaluations.load(Ordering::Relaxed);
            self.stage_evaluations.store(count + 1, Ordering::Relaxed);
        }
        feature_rate_range(self.feature, self.feature_kernels, offset, psi, twist, out)
    }
}
