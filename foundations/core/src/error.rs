//! The one error type of vislink-core.

#[allow(unused_imports)]
use crate::prelude::*;

use crate::text::ShortNumber;
use thiserror::Error;

/// Everything that can go wrong in the core: bad input to a feature, a robot, an integrator
/// or the estimator, and numerical failures a scheme detects.
///
/// Every variant names what was wrong and where (the component index, the parameter).
#[derive(Debug, Clone, PartialEq, Error)]
#[non_exhaustive]
pub enum CoreError {
    /// A point's depth is zero or negative: it is on or behind the camera's optical centre,
    /// so it cannot be projected (math §1.1 needs `z > 0`).
    #[error(
        "point {index}: depth z = {} m is not positive (the point is on or behind the camera)",
        ShortNumber(*.depth)
    )]
    NonPositiveDepth {
        /// Index of the point within its feature.
        index: usize,
        /// The offending depth, in metres.
        depth: f64,
    },
    /// A value that must be finite is NaN or infinite.
    #[error("{what}[{index}] = {} is not finite", ShortNumber(*.value))]
    NonFinite {
        /// What the value is (e.g. "state", "inputs", "configuration").
        what: &'static str,
        /// Its index in that vector.
        index: usize,
        /// The value itself.
        value: f64,
    },
    /// A slice has the wrong length.
    #[error("{what}: expected length {expected}, got {got}")]
    DimensionMismatch {
        /// What the slice is.
        what: &'static str,
        /// The length the callee needs.
        expected: usize,
        /// The length it was given.
        got: usize,
    },
    /// A scalar parameter is out of its valid range.
    #[error("{what} = {} is invalid: {requirement}", ShortNumber(*.value))]
    InvalidParameter {
        /// The parameter's name.
        what: &'static str,
        /// Its value.
        value: f64,
        /// What it must satisfy.
        requirement: &'static str,
    },
    /// The number of integration sub-steps per control period is zero.
    #[error("the number of sub-steps per control period must be at least 1, got 0")]
    ZeroSubsteps,
    /// An operation is not offered by this feature, robot or system.
    #[error("{what} is not supported by {by}")]
    Unsupported {
        /// The operation that was asked for.
        what: &'static str,
        /// The feature, robot or system that cannot do it.
        by: String,
    },
    /// A plug-in lacks a [capability](crate::capability) that a scheme or a tool needs: found
    /// when the scheme or the tool is built, never in the middle of a run.
    #[error("{plugin} does not offer {capability}, which {needed_by} needs")]
    MissingCapability {
        /// The capability.
        capability: crate::capability::Capability,
        /// The plug-in, with its kind: "feature `segment`", "robot `rail`".
        plugin: String,
        /// What needs it: "the `exact` scheme".
        needed_by: String,
    },
    /// The estimator was asked to predict before it was given an initial state.
    #[error("the estimator has no state yet: call `initialize` first")]
    NotInitialized,
    /// The estimate was marked invalid by an earlier failure (e.g. a reconstructed point
    /// crossing `z = 0`) and cannot be advanced or re-anchored until it is re-initialized.
    #[error(
        "the estimate has been invalid since t = {} s ({reason}); re-initialize it from a full measurement",
        ShortNumber(*.since)
    )]
    EstimateInvalid {
        /// Time of the failure, seconds.
        since: f64,
        /// What failed then.
        reason: String,
    },
    /// An implicit scheme's Newton iteration did not converge.
    #[error(
        "Newton iteration did not converge in {iterations} iterations at t = {} s \
         (last correction {correction:e}, tolerance {tolerance:e})",
        ShortNumber(*.t)
    )]
    NewtonDidNotConverge {
        /// Iterations performed.
        iterations: usize,
        /// Time of the implicit step's end, in seconds.
        t: f64,
        /// Largest scaled correction at the last iteration.
        correction: f64,
        /// The convergence tolerance.
        tolerance: f64,
    },
    /// An implicit scheme's explicit starter would need more sub-steps than it may take to
    /// stay stable on a stiff system (BDF4's RK4 starter, math §7.2).
    #[error(
        "{scheme}'s starter would need {needed:.0} sub-steps per step to be stable \
         (h ρ = {stiffness:.2e}, ρ a bound of the spectral radius of ∂φ/∂ψ); it takes at most \
         {limit}: use a smaller step (more sub-steps per period) or another scheme"
    )]
    TooStiff {
        /// The scheme's name.
        scheme: &'static str,
        /// `h ρ`, dimensionless.
        stiffness: f64,
        /// The sub-steps it would need (may be infinite).
        needed: f64,
        /// The most it may take.
        limit: usize,
    },
    /// A feature's `rate` and `interaction` disagree (`rate ≠ L v`), found by the optional
    /// consistency check ([`Estimator::set_consistency_check`](crate::Estimator::set_consistency_check)).
    #[error(
        "feature `{feature}`, component {component}: rate gives {}, \
         but its interaction matrix gives L v = {}",
        ShortNumber(*.from_rate),
        ShortNumber(*.from_interaction)
    )]
    InconsistentFeature {
        /// The feature's name.
        feature: String,
        /// The state component where they disagree.
        component: usize,
        /// The component of `rate`.
        from_rate: f64,
        /// The same component of `L v`.
        from_interaction: f64,
    },
    /// A robot's `twist` and `jacobian` disagree (`twist ≠ J q_dot`), found by
    /// [`check_twist`](crate::check_twist).
    #[error(
        "robot `{robot}`, twist component {component}: twist gives {}, \
         but its Jacobian gives J q_dot = {}",
        ShortNumber(*.from_twist),
        ShortNumber(*.from_jacobian)
    )]
    InconsistentKinematics {
        /// The robot's name.
        robot: String,
        /// The twist component (`0..6`: `Vx, Vy, Vz, Ωx, Ωy, Ωz`) where they disagree.
        component: usize,
        /// The component of `twist`.
        from_twist: f64,
        /// The same component of `J q_dot`.
        from_jacobian: f64,
    },
    /// A least-squares fit that a feature needs (e.g. the plane `1/z = A X + B Y + C`
    /// identified from its points, math §4.2) is degenerate: too few points (reported with
    /// an infinite condition number), image points collinear, or a condition number
    /// `σ_max/σ_min` above the configured threshold.
    #[error(
        "{what}: ill-conditioned fit (condition number {condition:e}, threshold {threshold:e})"
    )]
    IllConditioned {
        /// The fit and the feature (e.g. "plane fit of planar-ellipse(6)").
        what: &'static str,
        /// `σ_max/σ_min` of the fit's (scaled) design matrix; infinite if rank-deficient.
        condition: f64,
        /// The largest condition number the fit accepts.
        threshold: f64,
    },
    /// A reconstructor's own failure, as [`Reconstructor`](crate::Reconstructor) reports it
    /// (e.g. a filter's innovation covariance that is not positive definite).
    #[error("{by}: {message}")]
    Reconstruction {
        /// The reconstructor (e.g. `the filter`).
        by: String,
        /// What failed.
        message: String,
    },
    /// A small dense linear system is singular.
    #[error("singular {size}x{size} linear system ({context})")]
    Singular {
        /// Size of the system.
        size: usize,
        /// Where it arose.
        context: &'static str,
    },
}

impl CoreError {
    /// The message in the terms of `feature`'s user: a state component named as the feature
    /// names it ([`Feature::component_name`](crate::Feature::component_name): `Y1`, not
    /// `state[1]`) and a point numbered from 1, as logs and tables number them (`point 1`,
    /// not `point 0`). Other errors read as their [`Display`](std::fmt::Display).
    ///
    /// ```
    /// use vislink_core::{Camera, CoreError, Feature};
    /// # struct P;
    /// # impl vislink_core::Feature for P {
    /// #   fn name(&self) -> String { "p".into() }
    /// #   fn dim(&self) -> usize { 3 }
    /// #   fn component_kind(&self, i: usize) -> vislink_core::ComponentKind { vislink_core::ComponentKind::Measured }
    /// #   fn component_name(&self, i: usize) -> String { format!("{}1", ["X", "Y", "Z"][i]) }
    /// #   fn check_state(&self, _: &[f64]) -> Result<(), CoreError> { Ok(()) }
    /// #   fn rate(&self, _: &[f64], _: &vislink_core::Twist, _: &mut [f64]) -> Result<(), CoreError> { Ok(()) }
    /// #   fn interaction(&self, _: &[f64], _: &mut [f64]) -> Result<(), CoreError> { Ok(()) }
    /// # }
    /// let e = CoreError::NonFinite { what: "state", index: 1, value: f64::NAN };
    /// assert_eq!(e.describe(&P), "Y1 = NaN is not finite");
    /// let e = CoreError::NonPositiveDepth { index: 0, depth: -1.0 };
    /// assert!(e.describe(&P).starts_with("point 1: depth z = -1 m"));
    /// ```
    pub fn describe(&self, feature: &dyn crate::Feature) -> String {
        match self {
            CoreError::NonFinite {
                what: "state",
                index,
                value,
            } if *index < feature.dim() => format!(
                "{} = {} is not finite",
                feature.component_name(*index),
                ShortNumber(*value)
            ),
            CoreError::NonPositiveDepth { index, depth } => format!(
                "point {}: depth z = {} m is not positive (the point is on or behind the camera)",
                index + 1,
                ShortNumber(*depth)
            ),
            CoreError::InconsistentFeature {
                feature: name,
                component,
                from_rate,
                from_interaction,
            } if *component < feature.dim() => format!(
                "feature `{name}`, component {}: rate gives {}, but its interaction matrix gives \
                 L v = {}",
                feature.component_name(*component),
                ShortNumber(*from_rate),
                ShortNumber(*from_interaction)
            ),
            other => other.to_string(),
        }
    }

    /// Checks that every entry of `values` is finite, naming the first one that is not.
    pub fn check_finite<T: crate::Scalar>(
        what: &'static str,
        values: &[T],
    ) -> Result<(), CoreError> {
        match values.iter().position(|v| !v.is_finite()) {
            None => Ok(()),
            Some(index) => Err(CoreError::NonFinite {
                what,
                index,
                value: values[index].as_f64(),
            }),
        }
    }

    /// Checks that `values` has length `expected`.
    pub fn check_len<T>(
        what: &'static str,
        expected: usize,
        values: &[T],
    ) -> Result<(), CoreError> {
        if values.len() == expected {
            Ok(())
        } else {
            Err(CoreError::DimensionMismatch {
                what,
                expected,
                got: values.len(),
            })
        }
    }
}
