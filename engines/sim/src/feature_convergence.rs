//! The convergence harness for any feature: a registered plug-in's, a built-in's, reconstructed
//! through the blackout of a [`Motion`] and scored against its exact value, with the
//! empirical order of a scheme by halving the sub-step (math §7.5).
//!
//! The truth at every control instant is the feature's state seen from the motion's
//! landmarks in the camera frame ([`ObservableFeature::observe`]), the robot moved exactly. With
//! `e(N) = max_k ‖ψ_k − ψ̃_k‖` over the feature's measured components (pixels, for image
//! positions), the order between `N` and `2N` sub-steps is `log2(e(N) / e(2N))`.
//!
//! ```
//! use vislink_core::TwistMode;
//! use vislink_features::Points;
//! use vislink_sim::{convergence, feature_convergence};
//! use vislink_registry::schemes;
//!
//! let motion = convergence::strong_superscout_motion()?;
//! let camera = motion.world.camera;
//! let points = || -> Result<Box<dyn vislink_core::Feature>, vislink_sim::SimError> {
//!     Ok(Box::new(Points::new(camera, 2)))
//! };
//! let rows = feature_convergence::study(
//!     &motion, &points, 2, &|| schemes::by_name("rk4"), &[4, 8], TwistMode::Varying,
//! )?;
//! assert!((rows[1].order.unwrap() - 4.0).abs() < 0.2, "{rows:?}");
//! # Ok::<(), vislink_sim::SimError>(())
//! ```

use crate::SimError;
use crate::convergence::Motion;
use crate::world::configurations;
use nalgebra::Point3;
use vislink_core::{
    ComponentKind, Estimator, EstimatorConfig, Feature, Integrator, ObservableFeature,
    Reconstructor, TwistMode, capability,
};

/// One row of a feature's convergence study.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FeatureOrderRow {
    /// Sub-steps per period `N`.
    pub substeps: usize,
    /// `max_k ‖ψ_k − ψ̃_k‖` over the measured components (all of them if none is measured).
    pub error: f64,
    /// `log2(e(previous N) / e(N))` against the previous row, if any.
    pub order: Option<f64>,
}

/// What builds the feature of a study, fresh for every run.
pub type FeatureBuild<'a> = dyn Fn() -> Result<Box<dyn Feature>, SimError> + 'a;

/// The exact state of `feature` at every control instant `t_0 .. t_K` of the motion: seen
/// from the first `points` landmarks in the camera frame.
///
/// # Errors
/// `points` more than the motion's landmarks; the feature's own refusal of the points (its
/// [`observe`](ObservableFeature::observe)); a robot error.
pub fn truth(
    motion: &Motion,
    feature: &dyn ObservableFeature,
    points: usize,
) -> Result<Vec<Vec<f64>>, SimError> {
    let landmarks = motion.world.landmarks.get(..points).ok_or_else(|| {
        SimError::InvalidStudy(format!(
            "{points} points asked for, the motion has {} landmarks",
            motion.world.landmarks.len()
        ))
    })?;
    let kinematics = motion.kinematics.as_ref();
    let qs = configurations(kinematics, &motion.start, &motion.inputs, motion.period)?;
    let mut seen: Vec<Point3<f64>> = Vec::with_capacity(points);
    qs.iter()
        .map(|q| {
            let pose = kinematics.camera_pose(q)?;
            seen.clear();
            seen.extend(landmarks.iter().map(|p| pose.inverse_transform_point(p)));
            let mut state = vec![0.0; feature.dim()];
            feature.observe(&seen, &mut state)?;
            Ok(state)
        })
        .collect()
}

/// `‖ψ − ψ̃‖` over the measured components of `feature` (all if none is measured).
fn error(feature: &dyn Feature, exact: &[f64], estimate: &[f64]) -> f64 {
    let any_measured =
        (0..feature.dim()).any(|c| feature.component_kind(c) == ComponentKind::Measured);
    let sum: f64 = (0..feature.dim())
        .filter(|&c| !any_measured || feature.component_kind(c) == ComponentKind::Measured)
        .map(|c| (exact[c] - estimate[c]).powi(2))
        .sum();
    sum.sqrt()
}

/// One run of `scheme`, `substeps` sub-steps per period, from the exact state at `t_0`
/// through the whole motion without image: the error `‖ψ_k − ψ̃_k‖` (measured components)
/// at every instant `t_1, t_2, …` against `truth`, up to where the estimator failed, and
/// its error if it did.
pub fn errors(
    motion: &Motion,
    truth: &[Vec<f64>],
    feature: Box<dyn Feature>,
    scheme: Box<dyn Integrator>,
    (substeps, twist_mode): (usize, TwistMode),
) -> (Vec<f64>, Option<SimError>) {
    let config = EstimatorConfig {
        substeps,
        twist_mode,
    };
    let robot = Box::new(motion.kinematics.clone());
    let mut estimator = match Estimator::new(feature, robot, scheme, config) {
        Ok(e) => e,
        Err(e) => return (Vec::new(), Some(e.into())),
    };
    if let Err(e) = estimator.initialize(0.0, &truth[0], &motion.start) {
        return (Vec::new(), Some(e.into()));
    }
    let mut out = Vec::with_capacity(motion.inputs.len());
    for (u, exact) in motion.inputs.iter().zip(&truth[1..]) {
        if let Err(e) = estimator.predict(u, motion.period) {
            return (out, Some(e.into()));
        }
        out.push(error(estimator.feature(), exact, estimator.state()));
    }
    (out, None)
}

/// [`errors`]' largest, or its error.
fn run(
    motion: &Motion,
    truth: &[Vec<f64>],
    feature: Box<dyn Feature>,
    scheme: Box<dyn Integrator>,
    steps: (usize, TwistMode),
) -> Result<f64, SimError> {
    match errors(motion, truth, feature, scheme, steps) {
        (_, Some(e)) => Err(e),
        (errors, None) => Ok(errors.into_iter().fold(0.0, f64::max)),
    }
}

/// A convergence study of the feature that `feature` builds (seen from the first `points`
/// landmarks): one run per entry of `substeps`, each scheme fresh from `make_scheme`, with
/// the empirical orders between consecutive rows.
///
/// # Errors
/// Fewer than two sub-step counts, a zero; a feature that is not an [`ObservableFeature`]
/// (refused before any run, naming the capability); the truth's errors ([`truth`]); any
/// error of a run (a closed-form scheme and a feature or a robot without what its flow
/// needs, refused when the run's estimator is built).
pub fn study<E: Into<SimError>>(
    motion: &Motion,
    feature: &FeatureBuild<'_>,
    points: usize,
    make_scheme: &dyn Fn() -> Result<Box<dyn Integrator>, E>,
    substeps: &[usize],
    twist_mode: TwistMode,
) -> Result<Vec<FeatureOrderRow>, SimError> {
    if substeps.len() < 2 || substeps.contains(&0) {
        return Err(SimError::InvalidStudy(format!(
            "need at least two positive sub-step counts, got {substeps:?}"
        )));
    }
    let built = feature()?;
    let observable = capability::observable(built.as_ref(), "the convergence study's truth")?;
    let truth = truth(motion, observable, points)?;
    let mut rows: Vec<FeatureOrderRow> = Vec::with_capacity(substeps.len());
    for &n in substeps {
        let scheme = make_scheme().map_err(Into::into)?;
        let error = run(motion, &truth, feature()?, scheme, (n, twist_mode))?;
        let order = rows
            .last()
            .map(|prev| (prev.error / error).ln() / (n as f64 / prev.substeps as f64).ln());
        rows.push(FeatureOrderRow {
            substeps: n,
            error,
            order,
        });
    }
    Ok(rows)
}
