//! The `Integrator` trait: one scheme advancing a [`System`] by one sub-step.

#[allow(unused_imports)]
use crate::prelude::*;

use crate::kernels::IntegratorKernels;
use crate::{CoreError, Flow, Scalar, System};

/// What happened at a control-period boundary, as the [`Estimator`](crate::Estimator) tells
/// an integrator before the first sub-step of each period.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Boundary {
    /// The held inputs `q_dot` changed at this boundary: `φ(ψ, t)` jumps in `t`, so a
    /// history from the previous period describes another ODE (math §7.3).
    InputsChanged,
    /// The inputs are the same as over the previous period: the ODE continues smoothly.
    InputsUnchanged,
}

/// One numerical or closed-form scheme over a [`System`]: `ψ(t) → ψ(t + h)`.
///
/// Single-step schemes keep no history. Multistep schemes own a fixed-capacity history
/// ([`History`](crate::History)) allocated in [`prepare`](Integrator::prepare), so that
/// [`step`](Integrator::step) never allocates; they are told about period boundaries
/// ([`begin_period`](Integrator::begin_period)) and re-anchoring
/// ([`restart`](Integrator::restart)).
///
/// # Example: Heun's method, written by a user
///
/// ```
/// use vislink_core::{CoreError, FnSystem, Integrator, System};
///
/// #[derive(Default)]
/// struct Heun { k1: Vec<f64>, k2: Vec<f64>, probe: Vec<f64> }
///
/// impl Integrator for Heun {
///     fn name(&self) -> String { "heun".into() }
///     fn order(&self) -> Option<u32> { Some(2) }
///     fn prepare(&mut self, dim: usize) {
///         for b in [&mut self.k1, &mut self.k2, &mut self.probe] { b.resize(dim, 0.0); }
///     }
///     fn restart(&mut self) {}
///     fn step(&mut self, sys: &mut dyn System, t: f64, h: f64, psi: &mut [f64])
///         -> Result<(), CoreError> {
///         CoreError::check_len("state", self.k1.len(), psi)?;
///         sys.rate(t, psi, &mut self.k1)?;
///         for i in 0..psi.len() { self.probe[i] = psi[i] + h * self.k1[i]; }
///         sys.rate(t + h, &self.probe, &mut self.k2)?;
///         for i in 0..psi.len() { psi[i] += 0.5 * h * (self.k1[i] + self.k2[i]); }
///         Ok(())
///     }
/// }
///
/// // y' = y from y(0) = 1: one step of h = 0.1 gives 1 + h + h²/2.
/// let mut heun = Heun::default();
/// heun.prepare(1);
/// let mut sys = FnSystem::new(1, |_t, y: &[f64], out: &mut [f64]| { out[0] = y[0]; Ok(()) });
/// let mut y = [1.0];
/// heun.step(&mut sys, 0.0, 0.1, &mut y)?;
/// assert!((y[0] - 1.105).abs() < 1e-15);
/// # Ok::<(), CoreError>(())
/// ```
pub trait Integrator<T: Scalar = f64>: Send {
    /// The scheme's name, as used in scenarios, setups, flags and tables (the architecture chapter's names).
    fn name(&self) -> String;

    /// Nominal order of accuracy in the sub-step `h`; `None` for a closed-form (exact)
    /// solver.
    fn order(&self) -> Option<u32>;

    /// Allocates every buffer for states of dimension `dim`. Called once at setup (and
    /// again only if the dimension changes); [`step`](Integrator::step) then allocates
    /// nothing.
    fn prepare(&mut self, dim: usize);

    /// Drops any history: the next step starts afresh from the given state (after a
    /// re-anchoring to a measurement, or when the step size changes).
    fn restart(&mut self);

    /// Called before the first sub-step of each control period. The default restarts the
    /// history when the inputs changed (math §7.3, the canonical policy); schemes without
    /// history ignore it.
    fn begin_period(&mut self, boundary: Boundary) {
        if boundary == Boundary::InputsChanged {
            self.restart();
        }
    }

    /// Advances `psi` from `t` to `t + h` on `system`.
    fn step(
        &mut self,
        system: &mut dyn System<T>,
        t: f64,
        h: f64,
        psi: &mut [T],
    ) -> Result<(), CoreError>;

    /// The rigid flow the scheme moves the state by, if it is a closed-form solver: the
    /// [`Estimator`](crate::Estimator) then checks, when it is built, that the feature and
    /// the robot offer what that flow needs ([`capability::check_flow`](crate::capability::check_flow)),
    /// and refuses them by name otherwise. Default: `None` (a numerical scheme, which only
    /// evaluates rates).
    fn rigid_flow(&self) -> Option<Flow> {
        None
    }

    /// A local error estimate of the last step, if the scheme gives one (e.g. ABM4's
    /// predictor-corrector difference, Milne's device). Default: `None`.
    fn local_error_estimate(&self) -> Option<f64> {
        None
    }

    /// The scheme's fused kernels, if it offers any ([`IntegratorKernels`]): a step out of
    /// place, a whole period in one pass over a separable state. The estimator uses them
    /// through [`kernels::step_period`](crate::kernels::step_period) and
    /// [`kernels::step_from`](crate::kernels::step_from), which fall back to
    /// [`step`](Integrator::step). A scheme that implements [`IntegratorKernels`] returns
    /// `Some(self)`. Default: `None`.
    fn kernels(&mut self) -> Option<&mut dyn IntegratorKernels<T>> {
        None
    }
}

impl<T: Scalar, I: Integrator<T> + ?Sized> Integrator<T> for Box<I> {
    fn name(&self) -> String {
        (**self).name()
    }
    fn order(&self) -> Option<u32> {
        (**self).order()
    }
    fn prepare(&mut self, dim: usize) {
        (**self).prepare(dim)
    }
    fn restart(&mut self) {
        (**self).restart()
    }
    fn begin_period(&mut self, boundary: Boundary) {
        (**self).begin_period(boundary)
    }
    fn step(
        &mut self,
        system: &mut dyn System<T>,
        t: f64,
        h: f64,
        psi: &mut [T],
    ) -> Result<(), CoreError> {
        (**self).step(system, t, h, psi)
    }
    fn rigid_flow(&self) -> Option<Flow> {
        (**self).rigid_flow()
    }
    fn local_error_estimate(&self) -> Option<f64> {
        (**self).local_error_estimate()
    }
    fn kernels(&mut self) -> Option<&mut dyn IntegratorKernels<T>> {
        (**self).kernels()
    }
}
