//! The one error type of vislink-sim.

use thiserror::Error;
use vislink_core::CoreError;

/// What can go wrong in a simulation, a scheme lookup or a convergence run.
#[derive(Debug, Clone, PartialEq, Error)]
#[non_exhaustive]
pub enum SimError {
    /// A scheme name that vislink does not know.
    #[error("unknown scheme `{name}`; known schemes: {known}")]
    UnknownScheme {
        /// The name asked for.
        name: String,
        /// The known names, comma-separated.
        known: String,
    },
    /// A scheme that is named in the design but not built yet.
    #[error("scheme `{name}` is not built yet")]
    SchemeNotBuilt {
        /// The scheme's name.
        name: String,
    },
    /// A landmark is not visible (behind the camera) where the truth needs it.
    #[error("landmark {index} is not in front of the camera at t = {t} s (depth {depth} m)")]
    LandmarkBehindCamera {
        /// Index of the landmark.
        index: usize,
        /// Time, seconds.
        t: f64,
        /// Its depth in the camera frame, metres.
        depth: f64,
    },
    /// A convergence study was given fewer than two sub-step counts, or a zero.
    #[error("invalid convergence study: {0}")]
    InvalidStudy(String),
    /// An error from the core (feature, robot, scheme, estimator).
    #[error(transparent)]
    Core(#[from] CoreError),
}
