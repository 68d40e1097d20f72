//! # vislink-closed-form
//!
//! Closed-form solvers, chosen by name exactly like the numerical schemes: each is an
//! [`Integrator`] that moves the state by an exact rigid flow of the camera
//! ([`System::flow`]), applied to the feature through
//! [`RigidFeature::displace`](vislink_core::RigidFeature::displace). The estimator, the simulator and
//! the command line drive them like any scheme (`N` sub-steps per control period).
//!
//! - [`HeldTwist`] (`held-twist`): the twist at the start of each sub-step held over the
//!   sub-step, through the SE(3) exponential (the paper's Algorithm 3, "analytic, v_c
//!   constant"; math §3.5). Exact when the twist is constant over the period (a free
//!   camera; the Super-Scout with `ϖ = 0`), first order in `h = Ts/N` otherwise.
//! - [`ExactMotion`] (`exact`): the robot's exact camera displacement under its held inputs
//!   ([`ExactKinematics::displacement`](vislink_core::ExactKinematics::displacement): the
//!   Super-Scout's arc and pan, math §3.3; the free camera's exponential; an arm's
//!   forward kinematics at `q + q_dot τ`). The paper's "analytic, v_c variable" solution,
//!   for every robot that gives its displacement, exact at every sub-step.
//!
//! ## Which features they propagate
//!
//! Any feature that offers exact rigid displacement, the capability
//! [`RigidFeature`](vislink_core::RigidFeature) returned by
//! [`Feature::rigid`](vislink_core::Feature::rigid): moving the state under a rigid motion of
//! the camera. Features made of points (an ellipse's contour, a polygon for image moments)
//! offer it by keeping their points' `(X, Y, z)` in their state and moving them as
//! `vislink_features::Points` does. `exact` also needs the robot's exact displacement, the
//! capability [`ExactKinematics`](vislink_core::ExactKinematics) returned by
//! [`Kinematics::exact`](vislink_core::Kinematics::exact) (`held-twist` only needs its
//! twist). Each solver says its flow ([`Integrator::rigid_flow`]), and the estimator checks
//! both capabilities when it is built: a feature or a robot that lacks one is refused then
//! with [`CoreError::MissingCapability`], naming the capability, the plug-in and the scheme,
//! never in the middle of a run.
//!
//! ```
//! use vislink_core::{Camera, CoreError, Estimator, EstimatorConfig};
//! use vislink_features::Points;
//! use vislink_closed_form::ExactMotion;
//! # use vislink_core::Kinematics;
//! # struct Rail;
//! # impl Kinematics for Rail {
//! #     fn name(&self) -> String { "rail".into() }
//! #     fn input_dim(&self) -> usize { 1 }
//! #     fn configuration_dim(&self) -> usize { 1 }
//! #     fn input_name(&self, _: usize) -> String { "u".into() }
//! #     fn configuration_name(&self, _: usize) -> String { "s".into() }
//! #     fn jacobian(&self, _: &[f64], out: &mut [f64]) -> Result<(), CoreError> {
//! #         out.copy_from_slice(&[0.0, 0.0, 1.0, 0.0, 0.0, 0.0]); Ok(()) }
//! #     fn advance(&self, q: &[f64], u: &[f64], dt: f64, out: &mut [f64]) -> Result<(), CoreError> {
//! #         out[0] = q[0] + u[0] * dt; Ok(()) }
//! #     fn camera_pose(&self, q: &[f64]) -> Result<nalgebra::Isometry3<f64>, CoreError> {
//! #         Ok(nalgebra::Isometry3::translation(0.0, 0.0, q[0])) }
//! # }
//! // A robot with its twist but no exact displacement: `exact` refuses it when built.
//! let refused = Estimator::new(
//!     Box::new(Points::new(Camera::new(800.0)?, 1)),
//!     Box::new(Rail),
//!     Box::new(ExactMotion),
//!     EstimatorConfig::default(),
//! );
//! let message = refused.err().unwrap().to_string();
//! assert!(message.starts_with("robot `rail` does not offer the exact camera displacement"));
//! assert!(message.ends_with("which the `exact` scheme needs"));
//! # Ok::<(), CoreError>(())
//! ```
//!
//! Neither solver keeps a buffer or a history: a step allocates nothing.
//!
//! ## `exact` at every sub-step, or only at the end of the period
//!
//! `exact` is exact at every sub-step instant, so the number of sub-steps `N` only decides
//! how many intermediate states a period produces (for an observer of
//! `Estimator::predict_observed`). Two modes, through the same scheme and the same traits:
//!
//! - **every sub-step** (`N` from the configuration, e.g. the default 10): `N` rigid
//!   transforms of every point per period;
//! - **end of period** (`EstimatorConfig { substeps: 1, .. }`): one rigid transform of
//!   every point per period, `D = T_wc(q_k)⁻¹ T_wc(q_{k+1})`, when the caller needs only
//!   `ψ(t_{k+1})` (the cheapest reconstruction of a dense depth image; the book's
//!   Performance chapter gives its cost).
//!
//! Both give the same `ψ(t_{k+1})` to rounding; no separate scheme name is needed.
//!
//! ```
//! use vislink_core::{Camera, Estimator, EstimatorConfig, Reconstructor};
//! use vislink_features::Points;
//! use vislink_robots::SuperScout;
//! use vislink_closed_form::ExactMotion;
//!
//! let run = |substeps| -> Result<Vec<f64>, vislink_core::CoreError> {
//!     let mut e = Estimator::new(
//!         Box::new(Points::new(Camera::new(800.0)?, 2)),
//!         Box::new(SuperScout::new(0.1, 0.05, 0.02, 0.5)?),
//!         Box::new(ExactMotion),
//!         EstimatorConfig { substeps, ..EstimatorConfig::default() },
//!     )?;
//!     e.initialize(0.0, &[40.0, -20.0, 4.0, -60.0, 10.0, 3.5], &[0.0, 0.0, 0.0, 0.1])?;
//!     e.predict(&[0.8, 0.3, -0.25], 0.05)?;
//!     Ok(e.state().to_vec())
//! };
//! let (every, end) = (run(10)?, run(1)?);
//! for (a, b) in every.iter().zip(&end) {
//!     assert!((a - b).abs() < 1e-12 * a.abs().max(1.0));
//! }
//! # Ok::<(), vislink_core::CoreError>(())
//! ```

use vislink_core::kernels::{self, IntegratorKernels, PeriodEnd};
use vislink_core::{CoreError, Flow, Integrator, Scalar, System};

/// The held-twist closed form (`held-twist`): over each sub-step `[t_n, t_n + h]` the
/// camera twist `v_c(t_n)` is held, and the state is moved rigidly by the camera
/// displacement `exp(h ξ^(v_c(t_n)))` (math §3.5; the paper's Algorithm 3, whose printed
/// case formulas §3.5 replaces). Each point then moves as `p_new = Rᵀ (p_old − t)`.
///
/// - The SE(3) exponential ([`vislink_core::se3_exp`]) switches its coefficients to their
///   Taylor series below [`vislink_core::SMALL_ANGLE`], so tiny and zero rotations are
///   exact to rounding; with `Ω = 0` this is the pure-translation closed form
///   `X = (X_n z_n − f Vx h)/z`, `Y = (Y_n z_n − f Vy h)/z`, `z = z_n − Vz h`.
/// - With [`TwistMode::Varying`](vislink_core::TwistMode) (the default) the twist is
///   re-evaluated at every sub-step from the advanced configuration: the error is first
///   order in `h` when the twist varies within the period (the Super-Scout with `ϖ ≠ 0`) and
///   zero when it does not. With [`TwistMode::Constant`](vislink_core::TwistMode) the result
///   is the exact flow of the held-period model, `exp(Ts ξ^(v_c(t_k)))`, for any `N`.
///
/// ```
/// use vislink_core::{Camera, Estimator, EstimatorConfig, Reconstructor};
/// use vislink_features::Points;
/// use vislink_robots::FreeCamera;
/// use vislink_closed_form::HeldTwist;
///
/// // A point 100 px right of the centre, 4 m ahead; the camera slides right at 0.2 m/s
/// // and forward at 0.5 m/s for 1 s (pure translation, math §3.5 case 2).
/// let f = 800.0;
/// let mut estimator = Estimator::new(
///     Box::new(Points::new(Camera::new(f)?, 1)),
///     Box::new(FreeCamera),
///     Box::new(HeldTwist),
///     EstimatorConfig::default(),
/// )?;
/// estimator.initialize(0.0, &[100.0, 0.0, 4.0], &[0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0])?;
/// estimator.predict(&[0.2, 0.0, 0.5, 0.0, 0.0, 0.0], 1.0)?;
/// let z = 4.0 - 0.5;
/// let x = (100.0 * 4.0 - f * 0.2) / z;
/// assert!((estimator.state()[0] - x).abs() < 1e-12 && (estimator.state()[2] - z).abs() < 1e-14);
/// # Ok::<(), vislink_core::CoreError>(())
/// ```
#[derive(Debug, Clone, Copy, Default)]
pub struct HeldTwist;

/// The exact-motion closed form (`exact`): over each sub-step `[t_n, t_n + h]` the state is
/// moved rigidly by the robot's exact camera displacement under the held inputs,
/// `D = T_wc(q(t_n))⁻¹ T_wc(q(t_n + h))` from
/// [`ExactKinematics::displacement`](vislink_core::ExactKinematics::displacement) at the configuration
/// advanced to `t_n` (math §3.3). The result is exact at every sub-step instant (the
/// sub-steps only serve observers, e.g. `Estimator::predict_observed`), for any twist mode:
/// this solver follows the robot's true motion, not a held-twist model.
///
/// ```
/// use vislink_core::{Camera, Estimator, EstimatorConfig, Reconstructor};
/// use vislink_features::Points;
/// use vislink_robots::SuperScout;
/// use vislink_closed_form::ExactMotion;
///
/// // The Super-Scout's camera looks straight ahead (pan 0) at a point 5 m away on its
/// // axis; the cart drives straight at 0.4 m/s for 2 s (ω = ϖ = 0): the depth falls by
/// // 0.8 m and the point stays on the axis.
/// let mut estimator = Estimator::new(
///     Box::new(Points::new(Camera::new(800.0)?, 1)),
///     Box::new(SuperScout::new(0.1, 0.05, 0.0, 0.5)?),
///     Box::new(ExactMotion),
///     EstimatorConfig { substeps: 1, ..EstimatorConfig::default() },
/// )?;
/// estimator.initialize(0.0, &[0.0, 0.0, 5.0], &[0.0, 0.0, 0.0, 0.0])?;
/// estimator.predict(&[0.4, 0.0, 0.0], 2.0)?;
/// let s = estimator.state();
/// assert!(s[0].abs() < 1e-12 && (s[2] - 4.2).abs() < 1e-14);
/// # Ok::<(), vislink_core::CoreError>(())
/// ```
#[derive(Debug, Clone, Copy, Default)]
pub struct ExactMotion;

/// The [`Integrator`] of a closed-form solver: every step, the stepping out of place and the
/// whole period are the system's own flow ([`System::flow`], [`SystemKernels::flow_from`](vislink_core::SystemKernels::flow_from),
/// [`SystemKernels::flow_period`](vislink_core::SystemKernels::flow_period)) of the given [`Flow`]; the two solvers differ only in their
/// name, their order and the flow.
macro_rules! closed_form_integrator {
    ($solver:ty, $flow:expr, $name:literal, $order:expr, $order_doc:literal) => {
        impl<T: Scalar> Integrator<T> for $solver {
            fn name(&self) -> String {
                $name.into()
            }

            #[doc = $order_doc]
            fn order(&self) -> Option<u32> {
                $order
            }

            /// The flow it moves the state by: the estimator refuses, when it is built, a
            /// feature or a robot that lacks what the flow needs.
            fn rigid_flow(&self) -> Option<Flow> {
                Some($flow)
            }

            fn prepare(&mut self, _dim: usize) {}

            fn restart(&mut self) {}

            fn step(
                &mut self,
                system: &mut dyn System<T>,
                t: f64,
                h: f64,
                psi: &mut [T],
            ) -> Result<(), CoreError> {
                system.flow($flow, t, h, psi)
            }

            fn kernels(&mut self) -> Option<&mut dyn IntegratorKernels<T>> {
                Some(self)
            }
        }

        impl<T: Scalar> IntegratorKernels<T> for $solver {
            /// One pass: [`SystemKernels::flow_from`](vislink_core::SystemKernels::flow_from).
            fn step_from(
                &mut self,
                system: &mut dyn System<T>,
                t: f64,
                h: f64,
                from: &[T],
                psi: &mut [T],
            ) -> Result<(), CoreError> {
                kernels::flow_from(system, $flow, t, h, from, psi)
            }

            /// The whole period through [`SystemKernels::flow_period`](vislink_core::SystemKernels::flow_period) (for point features:
            /// every sub-step's rigid transform of one piece of the state while it is in
            /// cache), with the end state's check made in that pass.
            fn step_period(
                &mut self,
                system: &mut dyn System<T>,
                t: f64,
                h: f64,
                substeps: usize,
                from: &[T],
                psi: &mut [T],
            ) -> Result<PeriodEnd, CoreError> {
                kernels::flow_period(system, $flow, t, h, substeps, from, psi)
            }
        }
    };
}

closed_form_integrator!(
    HeldTwist,
    Flow::HeldTwist,
    "held-twist",
    Some(1),
    "1: first order in the sub-step when the twist varies within the period (math \
     §3.5, §7.4); exact when it does not."
);
closed_form_integrator!(
    ExactMotion,
    Flow::ExactMotion,
    "exact",
    None,
    "`None`: exact, no truncation error in the sub-step."
);
