//! The one error type of vislink-features.

use thiserror::Error;
use vislink_core::CoreError;

/// Everything that can go wrong when building or evaluating a built-in feature: a fit that
/// is degenerate (too few points, collinear image points, ill-conditioned), a conic that is
/// not a real ellipse, a line that is not defined, or an error of the core.
///
/// [`Feature`](vislink_core::Feature) methods return [`CoreError`]; a `FeatureError` met
/// inside them is converted by `From` (a degenerate fit becomes
/// [`CoreError::IllConditioned`], keeping its condition number).
#[derive(Debug, Clone, PartialEq, Error)]
#[non_exhaustive]
pub enum FeatureError {
    /// A fit was given fewer points than it needs.
    #[error("{what}: {got} points given, at least {needed} needed")]
    TooFewPoints {
        /// The fit (e.g. "plane fit").
        what: &'static str,
        /// The number of points needed.
        needed: usize,
        /// The number of points given.
        got: usize,
    },
    /// A least-squares fit is ill-conditioned: the condition number `σ_max/σ_min` of its
    /// scaled design matrix is above the threshold (infinite when rank-deficient, e.g. image
    /// points on one line for the plane fit of math §4.2).
    #[error(
        "{what}: ill-conditioned fit, condition number {condition:e} above threshold \
         {threshold:e} (points collinear in the image or too close together)"
    )]
    IllConditioned {
        /// The fit.
        what: &'static str,
        /// `σ_max/σ_min` of the scaled design matrix.
        condition: f64,
        /// The largest condition number accepted.
        threshold: f64,
    },
    /// A conic is not a real, non-degenerate ellipse (math §5.1, §5.3).
    #[error("{what}: not a real ellipse ({reason})")]
    NotAnEllipse {
        /// Where the conic came from.
        what: &'static str,
        /// Which condition failed.
        reason: &'static str,
    },
    /// A geometric construction is undefined (e.g. a 3D line through the optical centre, a
    /// plane through the optical centre).
    #[error("{what}: {reason}")]
    Degenerate {
        /// The construction.
        what: &'static str,
        /// Why it is undefined.
        reason: &'static str,
    },
    /// An error of the core (bad state, depth, dimension).
    #[error(transparent)]
    Core(#[from] CoreError),
}

impl From<FeatureError> for CoreError {
    fn from(e: FeatureError) -> Self {
        match e {
            FeatureError::TooFewPoints { what, .. } => CoreError::IllConditioned {
                what,
                condition: f64::INFINITY,
                threshold: f64::INFINITY,
            },
            FeatureError::IllConditioned {
                what,
                condition,
                threshold,
            } => CoreError::IllConditioned {
                what,
                condition,
                threshold,
            },
            FeatureError::NotAnEllipse { what, reason } => CoreError::InvalidParameter {
                what,
                value: f64::NAN,
                requirement: reason,
            },
            FeatureError::Degenerate { what, reason } => CoreError::InvalidParameter {
                what,
                value: f64::NAN,
                requirement: reason,
            },
            FeatureError::Core(e) => e,
        }
    }
}
