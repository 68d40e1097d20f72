//! The one error type of vislink-sim.

use thiserror::Error;
use vislink_core::CoreError;
use vislink_core::text::ShortNumber;
use vislink_filter::FilterError;

/// What can go wrong in a simulation, a study or a convergence run.
#[derive(Debug, Clone, PartialEq, Error)]
#[non_exhaustive]
pub enum SimError {
    /// A landmark is not visible (behind the camera) where the truth needs it.
    #[error(
        "landmark {index} is not in front of the camera at t = {} s (depth {} m)",
        ShortNumber(*.t),
        ShortNumber(*.depth)
    )]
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
    /// A noise study was given zero seeds, or a scenario without a `[noise]` table.
    #[error("invalid noise study: {0}")]
    InvalidNoiseStudy(String),
    /// A blackout study was given no length, a length shorter than a control period or not
    /// finite, or a scenario without a failure to start from.
    #[error("invalid blackout study: {0}")]
    InvalidBlackout(String),
    /// A landmark target is geometrically invalid (e.g. an ellipse facing straight up).
    #[error("invalid target: {0}")]
    InvalidTarget(String),
    /// A scenario file is invalid: a syntax error, an unknown key, a value of the wrong type
    /// or out of its range. Names the file, the key and, where known, the line and column.
    #[error("{}", vislink_registry::located(file, *line, *column, key.as_deref(), message))]
    Scenario {
        /// The scenario file (its path, or `<bundled NAME>`).
        file: String,
        /// Line, 1-based, where the problem is (if known).
        line: Option<usize>,
        /// Column, 1-based (if known).
        column: Option<usize>,
        /// The key, dotted from the document's root (e.g. `controller.lambda`), if known.
        key: Option<String>,
        /// What is wrong.
        message: String,
    },
    /// A scenario file could not be read (missing, too large, not UTF-8 text).
    #[error("{message}")]
    Io {
        /// The path.
        file: String,
        /// The operating system's message.
        message: String,
    },
    /// A landmark leaves the image (behind the camera or outside the image bounds) in the
    /// true world during a closed-loop run.
    #[error(
        "landmark {index} is out of the image at t = {t:.3} s (step {step}): pixel ({u:.1}, {v:.1}), depth {depth:.3} m"
    )]
    LandmarkOutOfView {
        /// Index of the landmark (0-based, in scenario order).
        index: usize,
        /// Control step `k`.
        step: usize,
        /// Time `t_k`, seconds.
        t: f64,
        /// Raw pixel column it projects to (NaN when behind the camera).
        u: f64,
        /// Raw pixel row.
        v: f64,
        /// Its depth in the camera frame, metres.
        depth: f64,
    },
    /// The visual-servoing controller cannot be evaluated: `C L_r J_r` (math eq. 8.1)
    /// or the goal's `L_r(s*, z*)` is singular or too ill-conditioned to invert.
    #[error(
        "the controller cannot be evaluated ({context}): condition number {condition:e} exceeds {limit:e}"
    )]
    IllConditioned {
        /// Which matrix, and when.
        context: String,
        /// Its condition number `σ_max / σ_min` (infinite if singular).
        condition: f64,
        /// The largest condition number accepted.
        limit: f64,
    },
    /// An error of the tools' shared layer: an unknown scheme, robot kind or feature (with
    /// the registered names), a plug-in's parameters, a memory limit.
    #[error(transparent)]
    Tools(#[from] vislink_registry::RegistryError),
    /// An error of the extended Kalman filter (the `ekf` scheme).
    #[error(transparent)]
    Filter(#[from] FilterError),
    /// An error from the core (feature, robot, scheme, estimator).
    #[error(transparent)]
    Core(#[from] CoreError),
    /// A calibrated camera's error (its message): a noisy raw pixel its lens cannot
    /// undistort.
    #[error("the simulated camera: {0}")]
    Camera(String),
}
