//! The one error type of vislink-filter.

use thiserror::Error;
use vislink_core::CoreError;
#[cfg(doc)]
use vislink_core::Reconstructor;
use vislink_core::text::ShortNumber;

/// Everything that can go wrong in the filter: an invalid noise model or setting, a singular
/// innovation covariance, or any error of the core (a bad state, inputs of the wrong length,
/// a reconstructed point crossing `z = 0`, ...).
#[derive(Debug, Clone, PartialEq, Error)]
#[non_exhaustive]
pub enum FilterError {
    /// A noise level of the [`NoiseModel`](crate::NoiseModel) is negative or not finite.
    #[error("noise model: {what} = {value} is invalid: {requirement}", value = ShortNumber(*value))]
    InvalidNoise {
        /// The field (e.g. "features_px").
        what: &'static str,
        /// Its value.
        value: f64,
        /// What it must satisfy.
        requirement: &'static str,
    },
    /// A setting of the [`EkfConfig`](crate::EkfConfig) is out of range.
    #[error("filter setting {what} = {value} is invalid: {requirement}", value = ShortNumber(*value))]
    InvalidSetting {
        /// The setting (e.g. "gate").
        what: &'static str,
        /// Its value.
        value: f64,
        /// What it must satisfy.
        requirement: &'static str,
    },
    /// The innovation covariance `S = H P Hᵀ + R` of the measured components is not positive
    /// definite (e.g. zero feature noise on a component whose variance is zero too).
    #[error(
        "innovation covariance is not positive definite at state component {component} \
         (pivot {pivot:e}); give the measurement a positive noise or the state a positive variance"
    )]
    SingularInnovation {
        /// The state component whose pivot failed.
        component: usize,
        /// The failed Cholesky pivot.
        pivot: f64,
    },
    /// A covariance given to [`Ekf::set_covariance`](crate::Ekf::set_covariance) is not
    /// symmetric with finite entries and a non-negative diagonal.
    #[error("covariance entry ({row}, {column}) = {value} is invalid: {requirement}", value = ShortNumber(*value))]
    InvalidCovariance {
        /// Row of the offending entry.
        row: usize,
        /// Its column.
        column: usize,
        /// Its value.
        value: f64,
        /// What it must satisfy.
        requirement: &'static str,
    },
    /// An error of the core: bad state, configuration or inputs, a failing scheme, ...
    #[error(transparent)]
    Core(#[from] CoreError),
}

impl FilterError {
    /// The error as a [`Reconstructor`] reports it: the core's as it is, the filter's own as
    /// [`CoreError::Reconstruction`].
    pub fn into_core(self) -> CoreError {
        match self {
            FilterError::Core(e) => e,
            other => CoreError::Reconstruction {
                by: "the filter".into(),
                message: other.to_string(),
            },
        }
    }
}
