//! The closed loop of the paper's §3.2: a Super-Scout servoes its camera to a goal view of
//! the landmarks with the controller of math eq. (8.1); while the image is lost the
//! controller runs on the features reconstructed by a scheme (the paper's eq. 25), or, for
//! a baseline, on the last frame or not at all.
//!
//! Each control step `k` (`t_k = k Ts`):
//! 1. the true robot has moved exactly under the inputs held over the previous period
//!    ([`Kinematics::advance`]); the true features are the landmarks reprojected exactly
//!    ([`World::observe`](crate::world::World::observe)); every landmark must be in the
//!    image, else the run stops with [`Outcome::LeftView`];
//! 2. the estimator predicts `ψ̃_k` from `ψ̃_{k−1}` over the period (Algorithm 4);
//! 3. if an image is available (and σ is back to 0) the estimator is re-anchored to it:
//!    each frame carries the points' `X, Y` and their depths `z` (the paper's simulation
//!    uses `L(s, z)` with known depth while the image is available); the `ekf` schemes fuse
//!    every image instead, and the controller runs on their estimate;
//! 4. `q_dot_k = sat((1 − σ) q_dot(s_k, z_k) + σ q_dot(s̃_k, z̃_k))`, σ = 1 without image.
//!
//! With a `[noise]` table ([`noise`](mod@crate::noise)) the images carry Gaussian noise on every
//! `X, Y`, the estimator gets the inputs as a noisy odometry reports them (the robot moves
//! under the true ones) and its configuration is re-read from the encoders at every step;
//! with `depth_rel` the depths are unknown: the images carry none, every method starts
//! from `depth_guess` times the true depths and the plain schemes re-anchor `X, Y` only.
//! `[[fault]]`s corrupt given images. The noise is drawn in the same order whatever the
//! method, so every method of a scenario sees the same noise.
//!
//! Everything runs against the truth: the reconstruction error `ψ_k − ψ̃_k` is measured at
//! every step without image, the task error `‖s_k − s*‖` at every step.

use crate::SimError;
use crate::controller::{Ibvs, blend};
use crate::failure::FailureSchedule;
use crate::metrics::{Metrics, NoiseMetrics, Statistic};
use crate::noise::{self, Noise, Rng};
use crate::reconstruct::Tracker;
use crate::scenario::{Baseline, Scenario};
use crate::schemes;
use std::io::Write;
use vislink_core::{Estimator, EstimatorConfig, Feature, Kinematics};
use vislink_filter::Ekf;

/// What keeps the controller running while the image is lost.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Method {
    /// Reconstruction by the scheme of this name (the names of the architecture chapter).
    Scheme(String),
    /// No reconstruction.
    Baseline(Baseline),
}

impl Method {
    /// The name in tables and files: the scheme's name, or `hold` / `stop`.
    pub fn name(&self) -> &str {
        match self {
            Method::Scheme(name) => name,
            Method::Baseline(b) => b.name(),
        }
    }
}

/// How a run ended.
#[derive(Debug, Clone, PartialEq)]
pub enum Outcome {
    /// It went to the end and `‖s − s*‖` is within the tolerance.
    Converged,
    /// It went to the end, but `‖s − s*‖` is above the tolerance.
    NotConverged,
    /// A landmark left the image in the true world (the run stops there).
    LeftView(SimError),
    /// The controller could not be evaluated (e.g. `C L_r J_r` ill-conditioned).
    ControllerFailed(SimError),
    /// The estimator failed (e.g. a reconstructed depth crossed zero).
    EstimatorFailed(SimError),
}

impl Outcome {
    /// Whether the run went to the end (converged or not).
    pub fn completed(&self) -> bool {
        matches!(self, Outcome::Converged | Outcome::NotConverged)
    }

    /// `converged`, `not converged`, or what stopped the run.
    pub fn describe(&self) -> String {
        match self {
            Outcome::Converged => "converged".into(),
            Outcome::NotConverged => "not converged".into(),
            Outcome::LeftView(e) => format!("stopped: {e}"),
            Outcome::ControllerFailed(e) => format!("controller failed: {e}"),
            Outcome::EstimatorFailed(e) => format!("estimator failed: {e}"),
        }
    }
}

/// The per-step record of a run: one row per control instant `t_0 .. t_K`, columns named
/// by [`columns`](Trace::columns).
///
/// Columns: `t` (s), `step`, `image` (1 when a frame was available), `sigma`, `saturated`
/// (1 when the inputs were scaled down), the true configuration `x, y, theta, pan`, the
/// inputs `v, omega, varpi` applied over `[t_k, t_k+1)` (NaN on the last row),
/// `task_error_px` (`‖s − s*‖`), `s_error_px` (`‖s − s̃‖`), `z_error_mm` (`‖z − z̃‖`), the
/// true state `X<i>, Y<i>, Z<i>` (pixels, metres) and the estimate `X<i>_est, Y<i>_est,
/// Z<i>_est` (before re-anchoring to the frame, if any; for `ekf`, the prediction before
/// the image is fused).
///
/// An `ekf` run adds `fault` (1 when the innovation test flagged a point in this step's
/// image), `flagged` (how many points), `nis` (the largest point's normalized innovation
/// squared, empty without image), and per point `sigmaX<i>, sigmaY<i>` (px), `sigmaZ<i>`
/// (m) and `covXY<i>` (px²): the 1-σ uncertainty of the estimate after this step's image,
/// if any, was fused.
#[derive(Debug, Clone)]
pub struct Trace {
    columns: Vec<String>,
    data: Vec<f64>,
}

const FIXED: [&str; 15] = [
    "t",
    "step",
    "image",
    "sigma",
    "saturated",
    "x",
    "y",
    "theta",
    "pan",
    "v",
    "omega",
    "varpi",
    "task_error_px",
    "s_error_px",
    "z_error_mm",
];

/// The number of columns of a closed-loop trace of `points` points: the fixed columns, the
/// true and the estimated `X, Y, Z` of every point, and with a filter its `fault, flagged,
/// nis` and every point's `sigmaX, sigmaY, sigmaZ, covXY`.
pub fn trace_width(points: usize, filter: bool) -> usize {
    FIXED.len() + 6 * points + if filter { 3 + 4 * points } else { 0 }
}

impl Trace {
    fn new(feature: &dyn Feature, rows: usize, filter: bool) -> Trace {
        let mut columns: Vec<String> = FIXED.iter().map(|c| c.to_string()).collect();
        let dim = feature.dim();
        columns.extend((0..dim).map(|i| feature.component_name(i)));
        columns.extend((0..dim).map(|i| format!("{}_est", feature.component_name(i))));
        if filter {
            columns.extend(["fault", "flagged", "nis"].map(String::from));
            for i in 1..=dim / 3 {
                columns.extend(["sigmaX", "sigmaY", "sigmaZ", "covXY"].map(|c| format!("{c}{i}")));
            }
        }
        let width = columns.len();
        debug_assert_eq!(width, trace_width(dim / 3, filter));
        Trace {
            columns,
            data: Vec::with_capacity(width * rows),
        }
    }

    /// The column names.
    pub fn columns(&self) -> &[String] {
        &self.columns
    }

    /// The index of column `name`.
    pub fn column(&self, name: &str) -> Option<usize> {
        self.columns.iter().position(|c| c == name)
    }

    /// The rows, in time order.
    pub fn rows(&self) -> std::slice::ChunksExact<'_, f64> {
        self.data.chunks_exact(self.columns.len())
    }

    /// Number of rows.
    pub fn len(&self) -> usize {
        self.data.len() / self.columns.len()
    }

    /// Whether there is no row.
    pub fn is_empty(&self) -> bool {
        self.data.is_empty()
    }

    /// The values of column `name` over time, if it exists.
    pub fn series(&self, name: &str) -> Option<Vec<f64>> {
        let c = self.column(name)?;
        Some(self.rows().map(|r| r[c]).collect())
    }

    fn push(&mut self) -> &mut [f64] {
        let width = self.columns.len();
        let start = self.data.len();
        self.data.resize(start + width, f64::NAN);
        &mut self.data[start..]
    }

    fn last_mut(&mut self) -> &mut [f64] {
        let width = self.columns.len();
        let start = self.data.len() - width;
        &mut self.data[start..]
    }

    /// Writes the trace as CSV (header row; NaN written as an empty cell).
    ///
    /// # Errors
    /// Any error of `out`.
    pub fn write_csv(&self, out: &mut dyn Write) -> std::io::Result<()> {
        writeln!(out, "{}", self.columns.join(","))?;
        for row in self.rows() {
            let mut first = true;
            for v in row {
                if !first {
                    out.write_all(b",")?;
                }
                first = false;
                if v.is_finite() {
                    write!(out, "{v}")?;
                }
            }
            out.write_all(b"\n")?;
        }
        Ok(())
    }
}

/// One closed-loop run.
#[derive(Debug, Clone)]
pub struct Run {
    /// What kept the controller running while the image was lost.
    pub method: Method,
    /// The metrics (also in `summary.json`).
    pub metrics: Metrics,
    /// How it ended.
    pub outcome: Outcome,
    /// The per-step record.
    pub trace: Trace,
}

/// The methods of a scenario in table order: its schemes, then its baselines.
pub fn methods(scenario: &Scenario) -> Vec<Method> {
    scenario
        .schemes
        .iter()
        .cloned()
        .map(Method::Scheme)
        .chain(scenario.baselines.iter().copied().map(Method::Baseline))
        .collect()
}

/// Runs the closed loop of `scenario` with `method` (and its [`reference()`] run, for
/// [`Metrics::deviation_px`]).
///
/// A landmark leaving the image, a controller or estimator failure end the run early and
/// are reported in [`Run::outcome`]; they are outcomes, not errors.
///
/// # Errors
/// [`SimError::SchemeNotBuilt`] or [`SimError::UnknownScheme`] for the scheme, an error
/// building the controller or the estimator, or a landmark not in view at the start.
pub fn run(scenario: &Scenario, method: &Method) -> Result<Run, SimError> {
    let reference = reference(scenario)?;
    run_inner(scenario, method, Some(&reference))
}

/// Runs `method` on `scenario` against a [`reference()`] run computed once (for studies
/// that run a scenario many times).
///
/// # Errors
/// As [`run`].
pub fn run_with_reference(
    scenario: &Scenario,
    method: &Method,
    reference: &Run,
) -> Result<Run, SimError> {
    run_inner(scenario, method, Some(reference))
}

/// The reference run: the same scenario with a noiseless, faultless image at every step
/// (no failure, no `[noise]`, no `[[fault]]`), the controller always on measured features. Its true features `s_k^ref` are what every
/// other run's are compared with (`deviation_px`).
///
/// # Errors
/// As [`run`].
pub fn reference(scenario: &Scenario) -> Result<Run, SimError> {
    let mut never = scenario.clone();
    never.failure = FailureSchedule::Never;
    never.noise = None;
    never.faults.clear();
    run_inner(&never, &Method::Baseline(Baseline::Hold), None)
}

/// What reconstructs the features of a scheme's run: the plain estimator (Algorithm 4) or
/// the extended Kalman filter (`ekf`, `ekf:<scheme>`).
enum Reconstruction {
    Plain(Box<Estimator>),
    Filter(Box<Ekf>),
}

impl Reconstruction {
    fn state(&self) -> &[f64] {
        match self {
            Reconstruction::Plain(e) => e.state(),
            Reconstruction::Filter(f) => f.state(),
        }
    }

    fn initialize(&mut self, frame: &[f64], q: &[f64]) -> Result<(), SimError> {
        match self {
            Reconstruction::Plain(e) => Ok(e.initialize(0.0, frame, q)?),
            Reconstruction::Filter(f) => Ok(f.initialize(0.0, frame, q)?),
        }
    }

    fn set_configuration(&mut self, q: &[f64]) -> Result<(), SimError> {
        match self {
            Reconstruction::Plain(e) => Ok(e.set_configuration(q)?),
            Reconstruction::Filter(f) => Ok(f.set_configuration(q)?),
        }
    }

    fn predict(&mut self, inputs: &[f64], period: f64) -> Result<(), SimError> {
        match self {
            Reconstruction::Plain(e) => Ok(e.predict(inputs, period)?),
            Reconstruction::Filter(f) => Ok(f.predict(inputs, period)?),
        }
    }
}

/// The noise of one run: the generator and its levels, drawn in the same order whatever
/// the method (every method of a scenario sees the same noise sequence).
struct NoiseSource {
    rng: Rng,
    noise: Noise,
}

impl NoiseSource {
    /// `frame`'s `X, Y` plus the image noise (the depths untouched); drawn at every step.
    fn image(&mut self, frame: &mut [f64]) {
        let sigma = self.noise.model.features_px;
        for p in frame.chunks_exact_mut(3) {
            p[0] += sigma * self.rng.normal();
            p[1] += sigma * self.rng.normal();
        }
    }

    /// The inputs as odometry reports them: each off by `inputs_rel |u_i|` (held over the
    /// period).
    fn odometry(&mut self, u: &[f64; 3]) -> [f64; 3] {
        let rel = self.noise.model.inputs_rel;
        u.map(|u| u * (1.0 + rel * self.rng.normal()))
    }
}

/// RMS over the points of the image error `‖(X_i, Y_i) − (X̃_i, Ỹ_i)‖`, pixels.
fn rms_image_error(a: &[f64], b: &[f64]) -> f64 {
    let (sum, n) = a
        .chunks_exact(3)
        .zip(b.chunks_exact(3))
        .fold((0.0, 0usize), |(s, n), (a, b)| {
            (s + (a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2), n + 1)
        });
    (sum / n.max(1) as f64).sqrt()
}

fn run_inner(
    scenario: &Scenario,
    method: &Method,
    reference: Option<&Run>,
) -> Result<Run, SimError> {
    let robot = scenario.robot;
    let points = scenario.points();
    let dim = points.dim();
    let period = scenario.period;
    let mut controller = scenario.controller()?;
    let config = EstimatorConfig {
        substeps: scenario.substeps,
        twist_mode: scenario.twist_mode,
    };
    let filter_name = match method {
        Method::Scheme(name) => noise::predictor(name).map(|p| (name, p)),
        Method::Baseline(_) => None,
    };
    let mut estimator = match (method, filter_name) {
        (Method::Scheme(name), Some(_)) => {
            let noise = scenario.noise.as_ref().ok_or_else(|| SimError::Scenario {
                file: scenario.source.clone(),
                line: None,
                column: None,
                key: Some("noise".into()),
                message: format!("scheme `{name}` is a filter and needs a [noise] table"),
            })?;
            Some(Reconstruction::Filter(Box::new(noise::filter(
                name,
                Box::new(points),
                Box::new(robot),
                scenario.substeps,
                scenario.twist_mode,
                noise,
            )?)))
        }
        (Method::Scheme(name), None) => Some(Reconstruction::Plain(Box::new(Estimator::new(
            Box::new(points),
            Box::new(robot),
            schemes::by_name(name)?,
            config,
        )?))),
        (Method::Baseline(_), _) => None,
    };
    let is_filter = filter_name.is_some();
    let stop = matches!(method, Method::Baseline(Baseline::Stop));
    let mut source = scenario.noise.map(|noise| NoiseSource {
        rng: Rng::new(noise.seed),
        noise,
    });
    // Whether the depths are known (the paper's assumption): the images then carry them.
    let depth_guess = scenario.noise.and_then(|n| n.depth_guess);

    let mut q = scenario.start.to_vec();
    let mut next_q = vec![0.0; q.len()];
    let mut truth = vec![0.0; dim];
    // The image as the camera delivers it (noisy `X, Y`; the true depths when known, else
    // the method's own), and the features the controller runs on while it has an image.
    let mut frame = vec![0.0; dim];
    let mut measured = vec![0.0; dim];
    let mut held = vec![0.0; dim];
    let mut estimate = vec![0.0; dim];
    let all = vec![true; dim];
    let image_only: Vec<bool> = (0..dim).map(|i| i % 3 != 2).collect();
    let mut trace = Trace::new(&points, scenario.steps + 1, is_filter);
    let base = FIXED.len();

    scenario.world.check_visible(&robot, &q, 0, 0.0)?;
    scenario.world.observe(&robot, &q, 0.0, &mut truth)?;
    frame.copy_from_slice(&truth);
    if let Some(source) = source.as_mut() {
        source.image(&mut frame);
    }
    if let Some(g) = depth_guess {
        for p in frame.chunks_exact_mut(3) {
            p[2] *= g;
        }
    }
    held.copy_from_slice(&frame);
    if let Some(e) = estimator.as_mut() {
        e.initialize(&frame, &q)?;
    }
    // The feature reconstructed alongside (same scheme, same inputs), if any.
    let mut tracker = match (method, &scenario.reconstruct) {
        (Method::Scheme(name), Some(reconstruct)) => Some(Tracker::new(
            reconstruct,
            &robot,
            Box::new(robot),
            schemes::by_name(filter_name.map_or(name.as_str(), |(_, p)| p))?,
            config,
            &q,
        )?),
        _ => None,
    };

    let (mut s_stat, mut z_stat) = (Statistic::default(), Statistic::default());
    let (mut during, mut before, mut after) = (
        Statistic::default(),
        Statistic::default(),
        Statistic::default(),
    );
    let mut depth_at_loss = f64::NAN;
    let mut lost_once = false;
    let mut flagged_steps = Vec::new();
    let mut q_dot = [0.0; 3];
    let mut odometry = [0.0; 3];
    let mut max_inputs = [0.0f64; 3];
    let mut saturated_steps = 0;
    let mut recovered_at: Option<f64> = None;
    let mut previous_image = true;
    let mut outcome = None;
    let initial_error = controller.feature_error(&truth);
    let mut last_error = initial_error;
    let mut end_time = 0.0;
    let mut deviation = Statistic::default();
    let reference_rows = reference.map(|r| r.trace.rows());
    let mut reference_rows = reference_rows.into_iter().flatten();
    let mut faults = scenario.faults.iter().peekable();

    for k in 0..=scenario.steps {
        let t = k as f64 * period;
        if k > 0 {
            robot.advance(&q, &q_dot, period, &mut next_q)?;
            std::mem::swap(&mut q, &mut next_q);
            if let Err(e) = scenario.world.check_visible(&robot, &q, k, t) {
                outcome = Some(Outcome::LeftView(e));
                break;
            }
            scenario.world.observe(&robot, &q, t, &mut truth)?;
            if let Some(e) = estimator.as_mut() {
                // With noisy odometry, the configuration is re-read from the encoders (the
                // pan angle; the base pose does not enter J) instead of dead-reckoned.
                let predicted = e.predict(&odometry, period).and_then(|()| match source {
                    Some(_) => e.set_configuration(&q),
                    None => Ok(()),
                });
                if let Err(err) = predicted {
                    outcome = Some(Outcome::EstimatorFailed(err));
                    break;
                }
            }
            if let Some(tracker) = tracker.as_mut() {
                tracker.step(&robot, &q_dot, period, &q, t);
            }
            frame.copy_from_slice(&truth);
            if let Some(source) = source.as_mut() {
                source.image(&mut frame);
            }
            while let Some(fault) = faults.next_if(|f| f.step() <= k) {
                if fault.step() == k {
                    fault.apply(&mut frame);
                }
            }
        }
        end_time = t;
        let image = scenario.failure.image_at(k);
        match estimator.as_ref() {
            Some(e) => estimate.copy_from_slice(e.state()),
            None => estimate.copy_from_slice(&held),
        }
        if depth_guess.is_some() {
            // Unknown depths: the image carries none; the method's own stand in.
            for (f, e) in frame.chunks_exact_mut(3).zip(estimate.chunks_exact(3)) {
                f[2] = e[2];
            }
        }
        let (mut s2, mut z2) = (0.0, 0.0);
        for (a, b) in truth.chunks_exact(3).zip(estimate.chunks_exact(3)) {
            s2 += (a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2);
            z2 += (a[2] - b[2]).powi(2);
        }
        let (s_error, z_error_mm) = (s2.sqrt(), z2.sqrt() * 1e3);
        if let Some(row) = reference_rows.next() {
            let d2: f64 = truth
                .chunks_exact(3)
                .zip(row[base..base + dim].chunks_exact(3))
                .map(|(a, b)| (a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2))
                .sum();
            deviation.add(d2.sqrt());
        }
        if !image {
            s_stat.add(s_error);
            z_stat.add(z_error_mm);
            during.add(rms_image_error(&truth, &estimate));
            if !lost_once {
                lost_once = true;
                depth_at_loss = truth
                    .chunks_exact(3)
                    .zip(estimate.chunks_exact(3))
                    .map(|(a, b)| ((a[2] - b[2]) / a[2]).abs())
                    .fold(0.0, f64::max);
            }
            if let Some(tracker) = tracker.as_mut() {
                tracker.measure();
            }
        }

        let sigma = if !image {
            recovered_at = None;
            1.0
        } else {
            if !previous_image {
                recovered_at = Some(t);
            }
            recovered_at.map_or(0.0, |tr| scenario.sigma.after_recovery(t - tr))
        };
        previous_image = image;
        last_error = controller.feature_error(&truth);

        // The filter fuses every image it gets (its estimate is then what the controller
        // runs on); the plain schemes are re-anchored to the image once σ is back to 0.
        let mut report = None;
        if image && let Some(Reconstruction::Filter(f)) = estimator.as_mut() {
            match f.update(&frame, None) {
                Ok(r) => report = Some(r),
                Err(err) => {
                    outcome = Some(Outcome::EstimatorFailed(err.into()));
                    break;
                }
            }
        }
        if let Some(r) = report
            && r.fault
        {
            flagged_steps.push(k);
        }
        match estimator.as_ref() {
            Some(Reconstruction::Filter(f)) => measured.copy_from_slice(f.state()),
            _ => measured.copy_from_slice(&frame),
        }
        if image {
            let e = rms_image_error(&truth, &measured);
            if lost_once {
                after.add(e)
            } else {
                before.add(e)
            }
        }

        let row = trace.push();
        row[..base].copy_from_slice(&[
            t,
            k as f64,
            f64::from(u8::from(image)),
            sigma,
            0.0,
            q[0],
            q[1],
            q[2],
            q[3],
            f64::NAN,
            f64::NAN,
            f64::NAN,
            last_error,
            s_error,
            z_error_mm,
        ]);
        row[base..base + dim].copy_from_slice(&truth);
        row[base + dim..base + 2 * dim].copy_from_slice(&estimate);
        if let Some(Reconstruction::Filter(f)) = estimator.as_ref() {
            let extra = &mut row[base + 2 * dim..];
            if let Some(r) = report {
                let nis = f.group_nis().iter().copied().fold(0.0, f64::max);
                extra[..3].copy_from_slice(&[f64::from(u8::from(r.fault)), r.flagged as f64, nis]);
            } else {
                extra[..3].copy_from_slice(&[0.0, 0.0, f64::NAN]);
            }
            let covariance = f.covariance();
            for (i, out) in extra[3..].chunks_exact_mut(4).enumerate() {
                let c = |a: usize, b: usize| covariance[(3 * i + a) * dim + 3 * i + b];
                out.copy_from_slice(&[c(0, 0).sqrt(), c(1, 1).sqrt(), c(2, 2).sqrt(), c(0, 1)]);
            }
        }

        if image && sigma == 0.0 {
            held.copy_from_slice(&frame);
            if let Some(Reconstruction::Plain(e)) = estimator.as_mut() {
                let mask = if depth_guess.is_some() {
                    &image_only
                } else {
                    &all
                };
                if let Err(err) = e.reanchor(&frame, mask) {
                    outcome = Some(Outcome::EstimatorFailed(err.into()));
                    break;
                }
            }
            if let Some(tracker) = tracker.as_mut() {
                tracker.reanchor();
            }
        }
        match estimator.as_ref() {
            Some(e) => estimate.copy_from_slice(e.state()),
            None => estimate.copy_from_slice(&held),
        }
        if k == scenario.steps {
            break;
        }
        match control(
            &mut controller,
            &robot,
            &q,
            sigma,
            stop,
            &measured,
            &estimate,
        ) {
            Ok(u) => {
                let (u, saturated) = scenario.saturation.apply(u);
                q_dot = u;
                odometry = match source.as_mut() {
                    Some(source) => source.odometry(&u),
                    None => u,
                };
                for (m, x) in max_inputs.iter_mut().zip(u) {
                    *m = m.max(x.abs());
                }
                saturated_steps += usize::from(saturated);
                let row = trace.last_mut();
                row[4] = f64::from(u8::from(saturated));
                row[9..12].copy_from_slice(&u);
            }
            Err(e) => {
                outcome = Some(Outcome::ControllerFailed(e));
                break;
            }
        }
    }

    let outcome = outcome.unwrap_or(if last_error <= scenario.tolerance_px {
        Outcome::Converged
    } else {
        Outcome::NotConverged
    });
    let (ellipse, moments) = tracker.as_ref().map_or((None, None), Tracker::finish);
    let noise = scenario.noise.map(|_| NoiseMetrics {
        during_rms_px: during.mean(),
        after_rms_px: after.mean(),
        before_rms_px: before.mean(),
        depth_rel_error_at_loss: depth_at_loss,
        flagged_steps,
    });
    let metrics = Metrics {
        scheme: method.name().to_string(),
        s_std_px: s_stat.std(),
        s_max_px: s_stat.max(),
        z_std_mm: z_stat.std(),
        z_max_mm: z_stat.max(),
        window_steps: s_stat.count(),
        initial_error_px: initial_error,
        final_error_px: last_error,
        converged: outcome == Outcome::Converged,
        outcome: outcome.describe(),
        end_time_s: end_time,
        max_inputs,
        saturated_steps,
        deviation_px: deviation.max(),
        ellipse,
        moments,
        noise,
    };
    Ok(Run {
        method: method.clone(),
        metrics,
        outcome,
        trace,
    })
}

/// The global controller (the paper's eq. 25) before saturation.
fn control(
    controller: &mut Ibvs,
    robot: &vislink_superscout::SuperScout,
    q: &[f64],
    sigma: f64,
    stop: bool,
    measured: &[f64],
    reconstructed: &[f64],
) -> Result<[f64; 3], SimError> {
    let jr = robot.reduced_jacobian(q[3]);
    let from_image = if sigma < 1.0 {
        controller.inputs(measured, &jr)?
    } else {
        [0.0; 3]
    };
    let from_estimate = if sigma > 0.0 && !stop {
        controller.inputs(reconstructed, &jr)?
    } else {
        [0.0; 3]
    };
    Ok(blend(sigma, from_image, from_estimate))
}

/// Runs every method of `scenario` ([`methods`]) in order against one [`reference()`] run,
/// calling `progress(done, total)` after each. A method whose scheme is not built yet gives
/// `Err(SimError::SchemeNotBuilt)` in its slot; the others run.
pub fn run_all(
    scenario: &Scenario,
    progress: &mut dyn FnMut(usize, usize),
) -> Vec<(Method, Result<Run, SimError>)> {
    let methods = methods(scenario);
    let total = methods.len();
    let reference = reference(scenario);
    methods
        .into_iter()
        .enumerate()
        .map(|(i, m)| {
            let r = match &reference {
                Ok(reference) => run_inner(scenario, &m, Some(reference)),
                Err(e) => Err(e.clone()),
            };
            progress(i + 1, total);
            (m, r)
        })
        .collect()
}
