//! The live estimator of image points that a binding builds from a setup: one builder for
//! the C and the Python bindings, so that both check the same sizes, refuse the same setups
//! and build the same estimator as a replay of the same setup would.

use crate::{MAX_POINTS, ReplayError, ReplaySetup};
use vislink_core::{Estimator, EstimatorConfig};
use vislink_registry::{noise, ranges};

/// The constructor argument a refusal of [`live_points`] is about, so that each binding
/// names it in its own terms (`points`, `scheme_or_null` in C; `points`, `scheme` in
/// Python).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LiveArgument {
    /// The number of image points.
    Points,
    /// The scheme's name (or its absence).
    Scheme,
    /// The sub-steps per control period.
    Substeps,
}

/// A live estimator of image points and what a binding keeps beside it.
pub struct LivePoints {
    /// The estimator of the setup's robot, its `points` feature and the plain scheme; not
    /// initialized yet.
    pub estimator: Estimator<f64>,
    /// The number of image points.
    pub points: usize,
    /// The robot's configuration at the start, from the setup's `[robot] start`.
    pub start: Vec<f64>,
    /// The scheme's name.
    pub scheme: String,
}

/// The columns a log of `points` points has, `X1, Y1, Z1, X2, ...`: a live class's feature
/// sizes itself from them, as in a replay.
pub fn point_columns(points: usize) -> Vec<String> {
    (1..=points)
        .flat_map(|i| ["X", "Y", "Z"].map(|axis| format!("{axis}{i}")))
        .collect()
}

/// Refuses a point count outside `1..=MAX_POINTS`.
pub fn check_live_points(points: usize) -> Result<(), ReplayError> {
    if points == 0 || points > MAX_POINTS {
        return Err(ReplayError::LiveArgument {
            argument: LiveArgument::Points,
            message: format!("must be 1 to {MAX_POINTS}, got {points}"),
        });
    }
    Ok(())
}

/// Refuses sub-steps, when given, outside `1..=ranges::MAX_SUBSTEPS`.
pub fn check_live_substeps(substeps: Option<usize>) -> Result<(), ReplayError> {
    match substeps {
        Some(n) if n == 0 || n > ranges::MAX_SUBSTEPS => Err(ReplayError::LiveArgument {
            argument: LiveArgument::Substeps,
            message: format!("must be 1 to {}, got {n}", ranges::MAX_SUBSTEPS),
        }),
        _ => Ok(()),
    }
}

/// Refuses a setup whose feature is not the image points the live classes take (`what`
/// names the class: `estimator`, `filter`).
pub fn check_live_feature(setup: &ReplaySetup, what: &str) -> Result<(), ReplayError> {
    if setup.feature_kind != "points" {
        return Err(ReplayError::LiveUnsupported(format!(
            "{}: the live {what} takes `points`, not the feature kind `{}`",
            setup.file, setup.feature_kind
        )));
    }
    Ok(())
}

/// The scheme the caller names, else the setup's `[estimator] scheme`; a filter is refused:
/// the live estimator integrates (the replay and the live filter filter).
fn plain_scheme(setup: &ReplaySetup, scheme: Option<&str>) -> Result<String, ReplayError> {
    let Some(scheme) = scheme.map(str::to_owned).or_else(|| setup.scheme.clone()) else {
        return Err(ReplayError::LiveArgument {
            argument: LiveArgument::Scheme,
            message: format!(
                "{} names no `[estimator] scheme`: pass a scheme name",
                setup.file
            ),
        });
    };
    if noise::predictor(&scheme).is_some() {
        return Err(ReplayError::LiveUnsupported(format!(
            "scheme `{scheme}` is a filter: the live estimator takes a plain scheme (the \
             replay takes filters)"
        )));
    }
    Ok(scheme)
}

/// The live estimator of `points` image points of `setup`: the setup's robot and camera,
/// its `points` feature sized as for a log of `points` points (`X1, Y1, Z1, ...`), the
/// scheme `scheme` (else the setup's) and `substeps` sub-steps per period (else the
/// setup's).
///
/// # Errors
/// [`ReplayError::LiveArgument`] for a point count outside `1..=MAX_POINTS`, sub-steps
/// outside `1..=MAX_SUBSTEPS`, no scheme or an unknown one;
/// [`ReplayError::LiveUnsupported`] for a feature other than points or a filter scheme;
/// the setup's feature errors as in a replay.
///
/// ```
/// use vislink_core::Reconstructor;
/// use vislink_replay::{ReplaySetup, live_points};
///
/// let setup = ReplaySetup::from_file(std::path::Path::new(concat!(
///     env!("CARGO_MANIFEST_DIR"),
///     "/../../scenarios/replay-example/setup.toml"
/// )))?;
/// let live = live_points(&setup, 4, Some("rk4"), None)?;
/// assert_eq!((live.points, live.scheme.as_str()), (4, "rk4"));
/// assert_eq!(live.estimator.feature().dim(), 12);
/// let refused = live_points(&setup, 0, None, None).err().map(|e| e.to_string());
/// assert_eq!(refused.as_deref(), Some("must be 1 to 100000, got 0"));
/// # Ok::<(), vislink_replay::ReplayError>(())
/// ```
pub fn live_points(
    setup: &ReplaySetup,
    points: usize,
    scheme: Option<&str>,
    substeps: Option<usize>,
) -> Result<LivePoints, ReplayError> {
    check_live_points(points)?;
    check_live_substeps(substeps)?;
    check_live_feature(setup, "estimator")?;
    let scheme = plain_scheme(setup, scheme)?;
    let integrator = setup
        .registry
        .scheme(&scheme)
        .map_err(|e| ReplayError::LiveArgument {
            argument: LiveArgument::Scheme,
            message: e.to_string(),
        })?;
    let feature = setup.feature(&point_columns(points))?;
    if feature.dim() != 3 * points {
        return Err(ReplayError::LiveUnsupported(format!(
            "{}: the setup's feature has {} components, not 3 per point",
            setup.file,
            feature.dim()
        )));
    }
    let config = EstimatorConfig {
        substeps: substeps.unwrap_or(setup.substeps),
        twist_mode: setup.twist_mode,
    };
    let kinematics = Box::new(setup.robot.kinematics.clone());
    let estimator = Estimator::new(feature, kinematics, integrator, config).map_err(|e| {
        ReplayError::LiveArgument {
            argument: LiveArgument::Substeps,
            message: e.to_string(),
        }
    })?;
    Ok(LivePoints {
        estimator,
        points,
        start: setup.robot.start.clone(),
        scheme,
    })
}
