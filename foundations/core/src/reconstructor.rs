//! The one interface of everything that reconstructs a feature over time: the plain
//! [`Estimator`](crate::Estimator) (the paper's Algorithm 4) and a filter built on the same
//! traits (e.g. `vislink_filter::Ekf`). The tools (simulation, replay, studies) hold a
//! `Box<dyn Reconstructor>` and do not care which.

#[allow(unused_imports)]
use crate::prelude::*;

use crate::{CoreError, Feature, Scalar};

/// What an [`apply_measurement`](Reconstructor::apply_measurement) did with the values it
/// was given.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct MeasurementReport {
    /// Groups of components (a filter's points) whose measurement was refused as a fault
    /// (its innovation over the gate): not used. Always 0 for the plain estimator.
    pub flagged: usize,
    /// The largest normalized innovation squared over the measured groups (dimensionless;
    /// infinite if it overflowed); `None` for a reconstructor without a covariance.
    pub largest_nis: Option<f64>,
}

/// A reconstruction of a feature's state from the robot's inputs and the measurements that
/// come: start it ([`initialize`](Reconstructor::initialize)), predict each control period
/// ([`predict`](Reconstructor::predict)), re-anchor the robot's configuration where it is
/// measured ([`set_configuration`](Reconstructor::set_configuration)) and take in each
/// measurement ([`apply_measurement`](Reconstructor::apply_measurement)): the plain
/// estimator re-anchors the measured components to it, a filter fuses them.
///
/// A failed call changes nothing. Object-safe: tools hold a `Box<dyn Reconstructor>`.
///
/// ```
/// use vislink_core::{Estimator, EstimatorConfig, Reconstructor};
/// # use vislink_core::{ComponentKind, CoreError, Feature, Integrator, Kinematics, System, Twist};
/// # struct Depth;
/// # impl Feature for Depth {
/// #     fn name(&self) -> String { "depth".into() }
/// #     fn dim(&self) -> usize { 1 }
/// #     fn component_kind(&self, _: usize) -> ComponentKind { ComponentKind::Measured }
/// #     fn component_name(&self, _: usize) -> String { "z".into() }
/// #     fn check_state(&self, s: &[f64]) -> Result<(), CoreError> { CoreError::check_finite("state", s) }
/// #     fn rate(&self, _: &[f64], v: &Twist, out: &mut [f64]) -> Result<(), CoreError> { out[0] = -v.linear.z; Ok(()) }
/// #     fn interaction(&self, _: &[f64], out: &mut [f64]) -> Result<(), CoreError> { out.copy_from_slice(&[0.0, 0.0, -1.0, 0.0, 0.0, 0.0]); Ok(()) }
/// # }
/// # struct Slide;
/// # impl Kinematics for Slide {
/// #     fn name(&self) -> String { "slide".into() }
/// #     fn input_dim(&self) -> usize { 1 }
/// #     fn configuration_dim(&self) -> usize { 1 }
/// #     fn input_name(&self, _: usize) -> String { "u".into() }
/// #     fn configuration_name(&self, _: usize) -> String { "s".into() }
/// #     fn camera_pose(&self, q: &[f64]) -> Result<nalgebra::Isometry3<f64>, CoreError> { Ok(nalgebra::Isometry3::translation(0.0, 0.0, q[0])) }
/// #     fn jacobian(&self, _: &[f64], out: &mut [f64]) -> Result<(), CoreError> { out.copy_from_slice(&[0.0, 0.0, 1.0, 0.0, 0.0, 0.0]); Ok(()) }
/// #     fn twist(&self, _: &[f64], u: &[f64]) -> Result<Twist, CoreError> { Ok(Twist::from_array([0.0, 0.0, u[0], 0.0, 0.0, 0.0])) }
/// #     fn advance(&self, q: &[f64], u: &[f64], t: f64, out: &mut [f64]) -> Result<(), CoreError> { out[0] = q[0] + u[0] * t; Ok(()) }
/// # }
/// # struct Euler;
/// # impl Integrator for Euler {
/// #     fn name(&self) -> String { "euler".into() }
/// #     fn order(&self) -> Option<u32> { Some(1) }
/// #     fn prepare(&mut self, _: usize) {}
/// #     fn restart(&mut self) {}
/// #     fn step(&mut self, sys: &mut dyn System, t: f64, h: f64, psi: &mut [f64]) -> Result<(), CoreError> {
/// #         let mut rate = vec![0.0; psi.len()];
/// #         sys.rate(t, psi, &mut rate)?;
/// #         psi.iter_mut().zip(&rate).for_each(|(p, r)| *p += h * r);
/// #         Ok(())
/// #     }
/// # }
/// // A depth seen by a camera sliding forward at 0.5 m/s.
/// let mut r: Box<dyn Reconstructor> = Box::new(Estimator::new(
///     Box::new(Depth), Box::new(Slide), Box::new(Euler), EstimatorConfig::default(),
/// )?);
/// r.initialize(0.0, &[2.0], &[0.0])?;
/// r.predict(&[0.5], 1.0)?;
/// assert!((r.state()[0] - 1.5).abs() < 1e-12);
/// // A measurement re-anchors it (a filter would fuse it).
/// r.apply_measurement(&[1.4], &[true])?;
/// assert_eq!(r.state(), [1.4]);
/// # Ok::<(), CoreError>(())
/// ```
pub trait Reconstructor<T: Scalar = f64> {
    /// Starts (or restarts) at time `t` (s) from `state` and the robot's `configuration`.
    ///
    /// # Errors
    /// A non-finite time, an invalid state or configuration.
    fn initialize(&mut self, t: f64, state: &[T], configuration: &[T]) -> Result<(), CoreError>;

    /// Predicts one control period of `period` seconds under the held `inputs`.
    ///
    /// # Errors
    /// Not initialized, an invalid period or inputs, a failing scheme, a state leaving the
    /// feature's domain.
    fn predict(&mut self, inputs: &[T], period: f64) -> Result<(), CoreError>;

    /// Replaces the robot's configuration by a measured one (an encoder reading).
    ///
    /// # Errors
    /// An invalid configuration.
    fn set_configuration(&mut self, configuration: &[T]) -> Result<(), CoreError>;

    /// Takes in the measured entries of `values` (both of the state's length) where `mask`
    /// is true: the plain estimator re-anchors them; a filter fuses the measured components
    /// and refuses a hidden one it cannot fuse.
    ///
    /// # Errors
    /// Wrong lengths, a non-finite used value, a resulting invalid state, a measurement the
    /// reconstructor cannot take.
    fn apply_measurement(
        &mut self,
        values: &[T],
        mask: &[bool],
    ) -> Result<MeasurementReport, CoreError>;

    /// The reconstructed state at [`time`](Reconstructor::time).
    fn state(&self) -> &[T];

    /// The robot's configuration at [`time`](Reconstructor::time).
    fn configuration(&self) -> &[T];

    /// The current time, seconds.
    fn time(&self) -> f64;

    /// The feature reconstructed.
    fn feature(&self) -> &dyn Feature<T>;

    /// Evaluations of `φ` since construction (a cost counter).
    fn evaluations(&self) -> u64;

    /// The covariance of the state, row-major `dim × dim`, in the state's units, where the
    /// reconstructor has one (a filter); `None` otherwise.
    fn covariance(&self) -> Option<&[T]> {
        None
    }

    /// The 1-σ uncertainty of component `index`, `sqrt(P_kk)`, where there is a covariance.
    fn std_dev(&self, index: usize) -> Option<f64> {
        let n = self.state().len();
        let p = self.covariance()?;
        (index < n).then(|| p[index * n + index].max(T::zero()).sqrt().as_f64())
    }
}
