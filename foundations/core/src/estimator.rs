//! The `Estimator`: the paper's Algorithm 4, wiring a feature, a robot and a scheme.

#[allow(unused_imports)]
use crate::prelude::*;

use crate::capability;
use crate::kernels::{self, PeriodEnd};
use crate::{
    Boundary, ComponentKind, CoreError, Feature, FeatureSystem, Integrator, Kinematics, Scalar,
    System, SystemScratch, TwistMode,
};

/// The health of an [`Estimator`]'s reconstruction, for the controller that uses it.
#[derive(Debug, Clone, PartialEq)]
pub enum EstimateStatus {
    /// The reconstruction is valid and every reconstructed feature is in view.
    Valid,
    /// The reconstruction is valid, but a reconstructed feature has left the camera's view
    /// (e.g. a point outside the image bounds, [`Feature::out_of_view`]): the real feature
    /// would not be measured there either.
    OutOfView {
        /// The first state component out of view.
        component: usize,
        /// Since when (s) some feature has been out of view.
        since: f64,
    },
    /// A prediction failed at `since` (a reconstructed point crossing `z = 0`, a scheme that
    /// did not converge, ...): the estimate is invalid from then on. `predict`, `measure` and
    /// `reanchor` refuse with [`CoreError::EstimateInvalid`] until
    /// [`initialize`](crate::Reconstructor::initialize) is called again.
    Invalid {
        /// Time of the failure, seconds (the start of the failed period).
        since: f64,
        /// What failed.
        reason: CoreError,
    },
}

impl EstimateStatus {
    /// Whether the estimate can be used (valid, in view or not).
    pub fn is_valid(&self) -> bool {
        !matches!(self, EstimateStatus::Invalid { .. })
    }
}

/// One sub-step of a prediction, as [`Estimator::predict_sub_steps`] shows it: the period's
/// system and what it is made of, and the state before and after the step from `t` to
/// `t + h`.
pub struct SubStep<'a, T: Scalar = f64> {
    /// The period's system `φ(ψ, t) = L(ψ) J(q(t)) q_dot` (its rates and rate Jacobians).
    pub system: &'a mut dyn System<T>,
    /// The feature.
    pub feature: &'a dyn Feature<T>,
    /// The robot.
    pub kinematics: &'a dyn Kinematics<T>,
    /// The robot's configuration at the period's start.
    pub configuration: &'a [T],
    /// The inputs held over the period.
    pub inputs: &'a [T],
    /// The period's start time `t_k`, seconds.
    pub start: f64,
    /// The sub-step's start time `t`, seconds.
    pub t: f64,
    /// The sub-step's length, seconds.
    pub h: f64,
    /// Which sub-step, from 0, of how many.
    pub index: usize,
    /// The period's number of sub-steps `N`.
    pub count: usize,
    /// `ψ(t)`.
    pub before: &'a [T],
    /// `ψ(t + h)`.
    pub after: &'a [T],
}

/// What a caller does after every sub-step of [`Estimator::predict_sub_steps`] (a filter
/// linearizes the link there); an error ends the prediction, which then fails as a failed
/// integration does.
pub trait SubStepObserver<T: Scalar = f64> {
    /// Sees one sub-step.
    ///
    /// # Errors
    /// Whatever ends the prediction.
    fn sub_step(&mut self, step: SubStep<'_, T>) -> Result<(), CoreError>;
}

/// `observer(t + h, ψ(t + h))` after every sub-step ([`Estimator::predict_observed`]).
struct EndStates<'o, T>(&'o mut dyn FnMut(f64, &[T]));

impl<T: Scalar> SubStepObserver<T> for EndStates<'_, T> {
    fn sub_step(&mut self, step: SubStep<'_, T>) -> Result<(), CoreError> {
        (self.0)(step.t + step.h, step.after);
        Ok(())
    }
}

/// Settings of an [`Estimator`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EstimatorConfig {
    /// Sub-steps `N` per control period; the integration step is `h = Ts / N`.
    pub substeps: usize,
    /// Whether the twist is held over the period or re-evaluated at every sub-step.
    pub twist_mode: TwistMode,
}

impl Default for EstimatorConfig {
    /// The paper's setting: `N = 10`, twist re-evaluated at every sub-step.
    fn default() -> Self {
        EstimatorConfig {
            substeps: 10,
            twist_mode: TwistMode::Varying,
        }
    }
}

/// Reconstructs a feature's state from the last measurements and the robot's motion by
/// integrating the vision/motion link `ψ_dot = L(ψ) J(q) q_dot` (the paper's Algorithm 4).
///
/// Each control period `[t_k, t_k + Ts)`:
/// 1. [`predict`](crate::Reconstructor::predict) integrates `N` sub-steps with the held
///    inputs `q_dot_k`, the twist held or re-evaluated per sub-step ([`TwistMode`]), and
///    advances the robot's configuration;
/// 2. if an image arrived at `t_{k+1}`, [`measure`](Estimator::measure) re-anchors the
///    measured components (a point's `X`, `Y`) while the hidden ones (its depth `z`) keep
///    their integrated values; while the image is lost, nothing is re-anchored and the whole
///    state is predicted.
///
/// All buffers are allocated in [`new`](Estimator::new); `predict` and `measure` allocate
/// nothing. A failed `predict` leaves the state, time and configuration unchanged; if it
/// failed inside the integration (a reconstructed point crossing `z = 0`, a scheme that did
/// not converge), the estimate is marked invalid from then on ([`EstimateStatus::Invalid`])
/// until it is re-initialized. [`status`](Estimator::status) also reports a reconstructed
/// feature that left the image ([`EstimateStatus::OutOfView`]).
pub struct Estimator<T: Scalar = f64> {
    feature: Box<dyn Feature<T>>,
    kinematics: Box<dyn Kinematics<T>>,
    integrator: Box<dyn Integrator<T>>,
    config: EstimatorConfig,
    time: f64,
    state: Vec<T>,
    work: Vec<T>,
    /// The state before a sub-step, for an observer.
    previous: Vec<T>,
    configuration: Vec<T>,
    next_configuration: Vec<T>,
    last_inputs: Vec<T>,
    has_last_inputs: bool,
    measured: Vec<bool>,
    scratch: SystemScratch<T>,
    initialized: bool,
    evaluations: u64,
    status: EstimateStatus,
}

impl Estimator {
    /// An estimator of `feature` seen by a camera on `kinematics`, integrated by
    /// `integrator`, in `f64` (the default precision; [`Estimator::with_precision`] builds
    /// one in any precision).
    ///
    /// # Errors
    /// [`CoreError::ZeroSubsteps`] if `config.substeps == 0`.
    pub fn new(
        feature: Box<dyn Feature>,
        kinematics: Box<dyn Kinematics>,
        integrator: Box<dyn Integrator>,
        config: EstimatorConfig,
    ) -> Result<Self, CoreError> {
        Self::with_precision(feature, kinematics, integrator, config)
    }
}

impl<T: Scalar> Estimator<T> {
    /// [`Estimator::new`] in the precision `T` of its feature, robot and scheme, e.g.
    /// `Estimator::<f32>::with_precision(...)` for a single-precision controller.
    ///
    /// ```
    /// use vislink_core::{Camera, Estimator, EstimatorConfig, Twist, Reconstructor};
    /// # use vislink_core::{ComponentKind, CoreError, Feature, Integrator, Kinematics, System};
    /// # struct Still;
    /// # impl Kinematics<f32> for Still {
    /// #     fn name(&self) -> String { "still".into() }
    /// #     fn input_dim(&self) -> usize { 0 }
    /// #     fn configuration_dim(&self) -> usize { 0 }
    /// #     fn input_name(&self, _: usize) -> String { String::new() }
    /// #     fn configuration_name(&self, _: usize) -> String { String::new() }
    /// #     fn jacobian(&self, _: &[f32], _: &mut [f32]) -> Result<(), CoreError> { Ok(()) }
    /// #     fn advance(&self, _: &[f32], _: &[f32], _: f32, _: &mut [f32]) -> Result<(), CoreError> { Ok(()) }
    /// #     fn camera_pose(&self, _: &[f32]) -> Result<nalgebra::Isometry3<f32>, CoreError> {
    /// #         Ok(nalgebra::Isometry3::identity()) }
    /// # }
    /// # struct Depth;
    /// # impl Feature<f32> for Depth {
    /// #     fn name(&self) -> String { "depth".into() }
    /// #     fn dim(&self) -> usize { 1 }
    /// #     fn component_kind(&self, _: usize) -> ComponentKind { ComponentKind::Hidden }
    /// #     fn component_name(&self, _: usize) -> String { "z".into() }
    /// #     fn check_state(&self, _: &[f32]) -> Result<(), CoreError> { Ok(()) }
    /// #     fn rate(&self, _: &[f32], _: &Twist<f32>, out: &mut [f32]) -> Result<(), CoreError> { out[0] = 1.0; Ok(()) }
    /// #     fn interaction(&self, _: &[f32], out: &mut [f32]) -> Result<(), CoreError> { out.fill(0.0); Ok(()) }
    /// # }
    /// # struct Euler1;
    /// # impl Integrator<f32> for Euler1 {
    /// #     fn name(&self) -> String { "euler".into() }
    /// #     fn order(&self) -> Option<u32> { Some(1) }
    /// #     fn prepare(&mut self, _: usize) {}
    /// #     fn restart(&mut self) {}
    /// #     fn step(&mut self, s: &mut dyn System<f32>, t: f64, h: f64, psi: &mut [f32]) -> Result<(), CoreError> {
    /// #         let mut k = [0.0f32]; s.rate(t, psi, &mut k)?; psi[0] += h as f32 * k[0]; Ok(()) }
    /// # }
    /// let mut estimator = Estimator::<f32>::with_precision(
    ///     Box::new(Depth),
    ///     Box::new(Still),
    ///     Box::new(Euler1),
    ///     EstimatorConfig { substeps: 4, ..EstimatorConfig::default() },
    /// )?;
    /// estimator.initialize(0.0, &[2.0], &[])?;
    /// estimator.predict(&[], 0.5)?;
    /// assert_eq!(estimator.state(), [2.5f32]);
    /// # Ok::<(), CoreError>(())
    /// ```
    ///
    /// # Errors
    /// [`CoreError::ZeroSubsteps`] if `config.substeps == 0`;
    /// [`CoreError::MissingCapability`] for a closed-form scheme
    /// ([`Integrator::rigid_flow`]) on a feature or a robot that lacks what its flow needs
    /// ([`capability::check_flow`]).
    pub fn with_precision(
        feature: Box<dyn Feature<T>>,
        kinematics: Box<dyn Kinematics<T>>,
        mut integrator: Box<dyn Integrator<T>>,
        config: EstimatorConfig,
    ) -> Result<Self, CoreError> {
        if config.substeps == 0 {
            return Err(CoreError::ZeroSubsteps);
        }
        if let Some(kind) = integrator.rigid_flow() {
            let needed_by = format!("the `{}` scheme", integrator.name());
            capability::check_flow(kind, feature.as_ref(), kinematics.as_ref(), &needed_by)?;
        }
        let dim = feature.dim();
        integrator.prepare(dim);
        let measured = (0..dim)
            .map(|i| feature.component_kind(i) == ComponentKind::Measured)
            .collect();
        let scratch = SystemScratch::new(feature.as_ref(), kinematics.as_ref());
        let qdim = kinematics.configuration_dim();
        let udim = kinematics.input_dim();
        Ok(Estimator {
            feature,
            kinematics,
            integrator,
            config,
            time: 0.0,
            state: vec![T::zero(); dim],
            work: vec![T::zero(); dim],
            previous: vec![T::zero(); dim],
            configuration: vec![T::zero(); qdim],
            next_configuration: vec![T::zero(); qdim],
            last_inputs: vec![T::zero(); udim],
            has_last_inputs: false,
            measured,
            scratch,
            initialized: false,
            evaluations: 0,
            status: EstimateStatus::Valid,
        })
    }

    /// Refuses to go on from an invalid estimate.
    fn check_usable(&self) -> Result<(), CoreError> {
        if !self.initialized {
            return Err(CoreError::NotInitialized);
        }
        match &self.status {
            EstimateStatus::Invalid { since, reason } => Err(CoreError::EstimateInvalid {
                since: *since,
                reason: reason.to_string(),
            }),
            _ => Ok(()),
        }
    }

    /// Sets [`EstimateStatus::OutOfView`] or [`EstimateStatus::Valid`] from the current
    /// state (an invalid status is left alone).
    fn update_view_status(&mut self) {
        let out = self.feature.out_of_view(&self.state);
        self.set_view_status(out);
    }

    /// Sets [`EstimateStatus::OutOfView`] (`out`: the first component out of view) or
    /// [`EstimateStatus::Valid`] (an invalid status is left alone).
    fn set_view_status(&mut self, out: Option<usize>) {
        self.status = match (out, &self.status) {
            (_, EstimateStatus::Invalid { .. }) => return,
            (None, _) => EstimateStatus::Valid,
            (Some(component), EstimateStatus::OutOfView { since, .. }) => {
                EstimateStatus::OutOfView {
                    component,
                    since: *since,
                }
            }
            (Some(component), EstimateStatus::Valid) => EstimateStatus::OutOfView {
                component,
                since: self.time,
            },
        };
    }

    /// Like [`predict`](crate::Reconstructor::predict), and calls `observer(t_n, ψ_n)` after every
    /// sub-step with the reconstructed state at `t_n = t_k + n h`, `n = 1..N`.
    pub fn predict_observed(
        &mut self,
        inputs: &[T],
        period: f64,
        observer: &mut dyn FnMut(f64, &[T]),
    ) -> Result<(), CoreError> {
        self.predict_with(inputs, period, Some(&mut EndStates(observer)))
    }

    /// Like [`predict`](crate::Reconstructor::predict), sub-step by sub-step, showing `observer` every
    /// sub-step with the period's system ([`SubStep`]): what a filter built on the
    /// estimator needs to linearize the link along the predicted mean. An error of the
    /// observer ends the prediction (nothing changes, the estimate is invalid as after any
    /// failed integration).
    ///
    /// # Errors
    /// As [`predict`](crate::Reconstructor::predict), or the observer's.
    pub fn predict_sub_steps(
        &mut self,
        inputs: &[T],
        period: f64,
        observer: &mut dyn SubStepObserver<T>,
    ) -> Result<(), CoreError> {
        self.predict_with(inputs, period, Some(observer))
    }

    /// [`predict`](crate::Reconstructor::predict) (no observer: the period at once) or sub-step by
    /// sub-step with an observer.
    fn predict_with(
        &mut self,
        inputs: &[T],
        period: f64,
        observer: Option<&mut dyn SubStepObserver<T>>,
    ) -> Result<(), CoreError> {
        self.check_usable()?;
        if !(period.is_finite() && period > 0.0) {
            return Err(CoreError::InvalidParameter {
                what: "control period Ts (s)",
                value: period,
                requirement: "must be finite and positive",
            });
        }
        self.kinematics.check_inputs(inputs)?;
        let boundary = if self.has_last_inputs && self.last_inputs == inputs {
            Boundary::InputsUnchanged
        } else {
            Boundary::InputsChanged
        };
        let out_of_view = match self.integrate_period(inputs, period, boundary, observer) {
            Ok(out_of_view) => out_of_view,
            Err(reason) => {
                // The history may hold part of a failed period; the estimate cannot go on.
                self.integrator.restart();
                self.has_last_inputs = false;
                self.status = EstimateStatus::Invalid {
                    since: self.time,
                    reason: reason.clone(),
                };
                return Err(reason);
            }
        };
        core::mem::swap(&mut self.state, &mut self.work);
        core::mem::swap(&mut self.configuration, &mut self.next_configuration);
        self.time += period;
        self.last_inputs.copy_from_slice(inputs);
        self.has_last_inputs = true;
        self.set_view_status(out_of_view);
        Ok(())
    }

    fn integrate_period(
        &mut self,
        inputs: &[T],
        period: f64,
        boundary: Boundary,
        observer: Option<&mut dyn SubStepObserver<T>>,
    ) -> Result<Option<usize>, CoreError> {
        let Estimator {
            feature,
            kinematics,
            integrator,
            config,
            time,
            state,
            work,
            configuration,
            next_configuration,
            previous,
            scratch,
            evaluations,
            ..
        } = self;
        let (feature, kinematics) = (feature.as_ref(), kinematics.as_ref());
        integrator.begin_period(boundary);
        let mut system = FeatureSystem::new(
            feature,
            kinematics,
            *time,
            configuration,
            inputs,
            config.twist_mode,
            scratch,
        )?;
        let (n, h) = (config.substeps, period / config.substeps as f64);
        let end = match observer {
            // From the state into `work`: the state is left unchanged if the period fails,
            // without a separate copy.
            None => kernels::step_period(integrator, &mut system, *time, h, n, state, work)?,
            Some(observer) => {
                // The times of `stepwise_period`: `t_{i+1} = t_i + h`, so that a step
                // starts exactly at its predecessor's last stage time.
                let mut t = *time;
                for i in 0..n {
                    if i == 0 {
                        previous.copy_from_slice(state);
                        kernels::step_from(integrator, &mut system, t, h, state, work)?;
                    } else {
                        previous.copy_from_slice(work);
                        integrator.step(&mut system, t, h, work)?;
                    }
                    observer.sub_step(SubStep {
                        system: &mut system,
                        feature,
                        kinematics,
                        configuration,
                        inputs,
                        start: *time,
                        t,
                        h,
                        index: i,
                        count: n,
                        before: previous,
                        after: work,
                    })?;
                    t += h;
                }
                PeriodEnd::Unchecked
            }
        };
        *evaluations += system.evaluations();
        // The end state's validity and its view status, in one pass over it (or already
        // checked in the pass of the period's last flow).
        let out_of_view = match end {
            PeriodEnd::Checked { out_of_view } => out_of_view,
            PeriodEnd::Unchecked => kernels::check_state_in_view(feature, work)?,
        };
        kinematics.advance(configuration, inputs, T::of(period), next_configuration)?;
        kinematics.check_configuration(next_configuration)?;
        Ok(out_of_view)
    }

    /// Re-anchors the measured components (those of kind [`ComponentKind::Measured`]) to an
    /// image: `measurement` has the state's length; its hidden entries are ignored and the
    /// integrated hidden values are kept.
    ///
    /// # Errors
    /// A wrong length, a non-finite measured value, or a resulting invalid state. On error
    /// nothing changes.
    pub fn measure(&mut self, measurement: &[T]) -> Result<(), CoreError> {
        self.check_usable()?;
        CoreError::check_len("measurement", self.state.len(), measurement)?;
        self.work.copy_from_slice(&self.state);
        for ((w, m), &is_measured) in self.work.iter_mut().zip(measurement).zip(&self.measured) {
            if is_measured {
                *w = *m;
            }
        }
        self.commit_reanchor()
    }

    /// Re-anchors the components where `mask` is true to `values` (both of the state's
    /// length), e.g. depths from a depth sensor, or a partial image.
    ///
    /// # Errors
    /// Wrong lengths or a resulting invalid state; on error nothing changes.
    pub fn reanchor(&mut self, values: &[T], mask: &[bool]) -> Result<(), CoreError> {
        self.check_usable()?;
        let dim = self.state.len();
        CoreError::check_len("re-anchor values", dim, values)?;
        if mask.len() != dim {
            return Err(CoreError::DimensionMismatch {
                what: "re-anchor mask",
                expected: dim,
                got: mask.len(),
            });
        }
        self.work.copy_from_slice(&self.state);
        for ((w, v), &m) in self.work.iter_mut().zip(values).zip(mask) {
            if m {
                *w = *v;
            }
        }
        self.commit_reanchor()
    }

    fn commit_reanchor(&mut self) -> Result<(), CoreError> {
        self.feature.check_state(&self.work)?;
        core::mem::swap(&mut self.state, &mut self.work);
        self.integrator.restart();
        self.update_view_status();
        Ok(())
    }

    /// Switches on (`Some(tolerance)`) or off the debug-mode check that the feature's `rate`
    /// agrees with its `interaction` matrix at every evaluation (see
    /// [`SystemScratch::set_consistency_check`]). Off by default; meant for developing a
    /// feature of your own.
    ///
    /// # Errors
    /// A tolerance that is not finite and positive.
    pub fn set_consistency_check(&mut self, tolerance: Option<f64>) -> Result<(), CoreError> {
        self.scratch
            .set_consistency_check(self.feature.as_ref(), tolerance)
    }

    /// Whether [`initialize`](crate::Reconstructor::initialize) has been called.
    pub fn is_initialized(&self) -> bool {
        self.initialized
    }

    /// The health of the reconstruction: valid, out of view, or invalid since a failure.
    pub fn status(&self) -> &EstimateStatus {
        &self.status
    }

    /// The robot.
    pub fn kinematics(&self) -> &dyn Kinematics<T> {
        self.kinematics.as_ref()
    }

    /// The scheme.
    pub fn integrator(&self) -> &dyn Integrator<T> {
        self.integrator.as_ref()
    }

    /// The settings.
    pub fn config(&self) -> EstimatorConfig {
        self.config
    }

    /// Which state components are measured in the image.
    pub fn measured_mask(&self) -> &[bool] {
        &self.measured
    }

    /// The feature, the robot and the scheme back, e.g. to build an estimator of another
    /// feature (a point set that gained or lost points) with the same robot and scheme.
    #[allow(clippy::type_complexity)]
    pub fn into_parts(
        self,
    ) -> (
        Box<dyn Feature<T>>,
        Box<dyn Kinematics<T>>,
        Box<dyn Integrator<T>>,
    ) {
        (self.feature, self.kinematics, self.integrator)
    }
}

/// The estimator's interface to the tools (its only home: call these with
/// [`Reconstructor`](crate::Reconstructor) in scope).
impl<T: Scalar> crate::Reconstructor<T> for Estimator<T> {
    /// Starts (or restarts) the estimation at time `t` from a full state (measured features
    /// and hidden components such as depth) and the robot's configuration.
    ///
    /// # Errors
    /// A non-finite `t`, or an invalid state or configuration (named by component).
    fn initialize(&mut self, t: f64, state: &[T], configuration: &[T]) -> Result<(), CoreError> {
        CoreError::check_finite("initial time", &[t])?;
        self.feature.check_state(state)?;
        self.kinematics.check_configuration(configuration)?;
        self.state.copy_from_slice(state);
        self.configuration.copy_from_slice(configuration);
        self.time = t;
        self.has_last_inputs = false;
        self.integrator.restart();
        self.initialized = true;
        self.status = EstimateStatus::Valid;
        self.update_view_status();
        Ok(())
    }

    /// Integrates one control period of length `period` under the held `inputs`: the state
    /// and configuration move from `t_k` to `t_k + period`.
    ///
    /// # Errors
    /// [`CoreError::NotInitialized`], an invalid `period` (not finite and positive) or
    /// `inputs`, a failure of the scheme, or a reconstructed state that leaves the
    /// feature's domain (e.g. a point crossing `z = 0`). On error nothing changes.
    ///
    /// Only the end state is needed, so the scheme takes the whole period at once
    /// ([`kernels::step_period`]: on a large separable feature, every sub-step of one
    /// piece of the state while it is in cache), with the same result as
    /// [`predict_observed`](Estimator::predict_observed).
    fn predict(&mut self, inputs: &[T], period: f64) -> Result<(), CoreError> {
        self.predict_with(inputs, period, None)
    }

    /// Replaces the robot's configuration by a measured one (e.g. the pan encoder reading).
    ///
    /// # Errors
    /// An invalid configuration; on error nothing changes.
    fn set_configuration(&mut self, configuration: &[T]) -> Result<(), CoreError> {
        self.kinematics.check_configuration(configuration)?;
        if self.configuration != configuration {
            self.configuration.copy_from_slice(configuration);
            self.integrator.restart();
        }
        Ok(())
    }

    /// Re-anchors the entries where `mask` is true ([`Estimator::reanchor`]).
    fn apply_measurement(
        &mut self,
        values: &[T],
        mask: &[bool],
    ) -> Result<crate::MeasurementReport, CoreError> {
        self.reanchor(values, mask)?;
        Ok(crate::MeasurementReport::default())
    }

    /// The reconstructed state at [`time`](crate::Reconstructor::time).
    fn state(&self) -> &[T] {
        &self.state
    }

    /// The robot's configuration at [`time`](crate::Reconstructor::time).
    fn configuration(&self) -> &[T] {
        &self.configuration
    }

    /// The current time `t_k`, seconds.
    fn time(&self) -> f64 {
        self.time
    }

    /// The feature.
    fn feature(&self) -> &dyn Feature<T> {
        self.feature.as_ref()
    }

    /// Total number of evaluations of `φ` since construction (a cost counter).
    fn evaluations(&self) -> u64 {
        self.evaluations
    }
}
