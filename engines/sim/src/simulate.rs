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
use crate::noise::{ImageFault, Rng};
use crate::reconstruct::Tracker;
use crate::scenario::{Baseline, Scenario};
use std::sync::Arc;
use vislink_camera::CalibratedCamera;
use vislink_core::{EstimatorConfig, Feature, Kinematics, Reconstructor};
use vislink_registry::noise::{self, Noise};
use vislink_registry::precision::{self, Precision};

mod trace;

use trace::{ERRORS, LEAD};
pub use trace::{Trace, trace_width};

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
/// An unknown scheme ([`SimError::Tools`]), an error building the controller or the
/// estimator, or a landmark not in view at the start.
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

/// Mixed into the `[noise]` seed for the generator of the `[reconstruct]` feature's image
/// noise, so that its draws are a sequence of their own.
const FEATURE_NOISE_STREAM: u64 = 0x5EED_F0E5_7EA7_0001;

/// The noise of one run: the generator and its levels, drawn in the same order whatever
/// the method (every method of a scenario sees the same noise sequence).
struct NoiseSource {
    rng: Rng,
    noise: Noise,
    /// A calibrated camera: the noise is drawn on its raw pixels.
    lens: Option<Arc<CalibratedCamera>>,
}

impl NoiseSource {
    /// `frame`'s `X, Y` plus the image noise (the depths untouched); drawn at every step.
    /// With a calibrated camera the noise is added to the raw pixels of the exact image
    /// (the state distorted into the raw image), which are then undistorted, as a tracker's
    /// pixels would be.
    ///
    /// # Errors
    /// A noisy raw pixel that the lens cannot undistort.
    fn image(&mut self, frame: &mut [f64]) -> Result<(), SimError> {
        let sigma = self.noise.model.features_px;
        for p in frame.chunks_exact_mut(3) {
            let (du, dv) = (sigma * self.rng.normal(), sigma * self.rng.normal());
            match &self.lens {
                None => {
                    p[0] += du;
                    p[1] += dv;
                }
                Some(camera) => {
                    let error = |e: vislink_camera::CameraError| SimError::Camera(e.to_string());
                    let (u, v) = camera.state_to_raw(p[0], p[1]).map_err(error)?;
                    (p[0], p[1]) = camera.raw_to_state(u + du, v + dv).map_err(error)?;
                }
            }
        }
        Ok(())
    }

    /// The inputs `u` as odometry reports them, into `out`: each off by `inputs_rel |u_i|`
    /// (held over the period).
    fn odometry(&mut self, u: &[f64], out: &mut [f64]) {
        let rel = self.noise.model.inputs_rel;
        for (o, u) in out.iter_mut().zip(u) {
            *o = u * (1.0 + rel * self.rng.normal());
        }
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

/// The statistics a run gathers as it goes, for its [`Metrics`].
#[derive(Default)]
struct Tally {
    s: Statistic,
    z: Statistic,
    during: Statistic,
    before: Statistic,
    after: Statistic,
    deviation: Statistic,
    depth_at_loss: Option<f64>,
    flagged_steps: Vec<usize>,
    max_inputs: Vec<f64>,
    saturated_steps: usize,
    initial_error: f64,
    last_error: f64,
    end_time: f64,
}

/// The image of a step as the camera delivers it and what the estimator then gives.
struct Buffers {
    q: Vec<f64>,
    next_q: Vec<f64>,
    /// The true features `(X, Y, z)` of every point.
    truth: Vec<f64>,
    /// The image as the camera delivers it (noisy `X, Y`; the true depths when known, else
    /// the method's own).
    frame: Vec<f64>,
    /// The features the controller runs on while it has an image (the frame, or the
    /// filter's estimate).
    measured: Vec<f64>,
    /// The last frame (a baseline's features while the image is lost).
    held: Vec<f64>,
    /// The reconstruction.
    estimate: Vec<f64>,
    /// Every component, and the image components only (`X, Y`).
    all: Vec<bool>,
    image_only: Vec<bool>,
    /// Inputs held over the period, as the odometry reports them, and the controller's
    /// terms (from the image, from the reconstruction).
    q_dot: Vec<f64>,
    odometry: Vec<f64>,
    from_image: Vec<f64>,
    from_estimate: Vec<f64>,
}

/// One closed-loop run under way (the module documentation's steps 1 to 4).
struct ClosedLoop<'a> {
    scenario: &'a Scenario,
    method: &'a Method,
    reference: Option<&'a Run>,
    kinematics: &'a dyn Kinematics,
    controller: Ibvs,
    reconstructor: Option<Box<dyn Reconstructor>>,
    filter: bool,
    stop: bool,
    source: Option<NoiseSource>,
    depth_guess: Option<f64>,
    tracker: Option<Tracker>,
    trace: Trace,
    /// The trace's first column of the points' truth.
    base: usize,
    b: Buffers,
    tally: Tally,
    recovered_at: Option<f64>,
    previous_image: bool,
    next_fault: usize,
}

/// How a step ended: the run goes on, or it stopped (the outcome is set, or it is the last
/// step).
enum Step {
    Continue,
    Done(Option<Outcome>),
}

/// The reconstructor of scheme `name` for the scenario's points, in its precision.
fn reconstructor(
    scenario: &Scenario,
    name: &str,
    config: EstimatorConfig,
) -> Result<Box<dyn Reconstructor>, SimError> {
    let points = scenario.points();
    match scenario.precision {
        Precision::F64 => noise::reconstructor(
            &scenario.registry,
            name,
            Box::new(points.clone()),
            Box::new(scenario.robot.kinematics.clone()),
            config,
            scenario.noise.as_ref(),
        ),
        Precision::F32 => precision::single_points(
            "points",
            &scenario.world.camera,
            scenario.world.view().as_ref(),
            points.dim(),
        )
        .and_then(|single| {
            precision::single_reconstructor(
                name,
                &scenario.robot_kind,
                &scenario.robot,
                Box::new(points.clone()),
                single,
                config,
            )
        }),
    }
    .map_err(|e| match e {
        vislink_registry::RegistryError::Core(e) => SimError::Core(e),
        vislink_registry::RegistryError::Filter(e) => SimError::Filter(e),
        e => SimError::Tools(e),
    })
}

impl Buffers {
    /// The run's buffers for the start configuration `q`, `dim` feature components and
    /// `inputs` inputs.
    fn new(q: Vec<f64>, dim: usize, inputs: usize) -> Self {
        Buffers {
            next_q: vec![0.0; q.len()],
            q,
            truth: vec![0.0; dim],
            frame: vec![0.0; dim],
            measured: vec![0.0; dim],
            held: vec![0.0; dim],
            estimate: vec![0.0; dim],
            all: vec![true; dim],
            image_only: (0..dim).map(|i| i % 3 != 2).collect(),
            q_dot: vec![0.0; inputs],
            odometry: vec![0.0; inputs],
            from_image: vec![0.0; inputs],
            from_estimate: vec![0.0; inputs],
        }
    }
}

impl<'a> ClosedLoop<'a> {
    fn new(
        scenario: &'a Scenario,
        method: &'a Method,
        reference: Option<&'a Run>,
    ) -> Result<Self, SimError> {
        let kinematics = scenario.robot.kinematics.as_ref();
        let points = scenario.points();
        let dim = points.dim();
        let config = EstimatorConfig {
            substeps: scenario.substeps,
            twist_mode: scenario.twist_mode,
        };
        let scheme = match method {
            Method::Scheme(name) => Some(name.as_str()),
            Method::Baseline(_) => None,
        };
        let filter = scheme.is_some_and(|name| noise::predictor(name).is_some());
        let reconstructor = scheme
            .map(|name| reconstructor(scenario, name, config))
            .transpose()?;
        let inputs = kinematics.input_dim();
        let q = scenario.start.clone();
        let trace = Trace::new(&points, kinematics, scenario.steps + 1, filter);
        let base = LEAD.len() + kinematics.configuration_dim() + inputs + ERRORS.len();
        let tracker = match (scheme, &scenario.reconstruct) {
            (Some(name), Some(reconstruct)) => {
                let predictor = noise::predictor(name).unwrap_or(name);
                let tracker = Tracker::new(
                    reconstruct,
                    kinematics,
                    Box::new(scenario.robot.kinematics.clone()),
                    scenario.registry.scheme(predictor)?,
                    config,
                    &q,
                )?;
                Some(match scenario.noise {
                    Some(noise) => tracker.with_image_noise(
                        noise.seed ^ FEATURE_NOISE_STREAM,
                        noise.model.features_px,
                    ),
                    None => tracker,
                })
            }
            _ => None,
        };
        Ok(ClosedLoop {
            scenario,
            method,
            reference,
            kinematics,
            controller: scenario.controller()?,
            reconstructor,
            filter,
            stop: matches!(method, Method::Baseline(Baseline::Stop)),
            source: scenario.noise.map(|noise| NoiseSource {
                rng: Rng::new(noise.seed),
                noise,
                lens: scenario.world.calibrated.clone(),
            }),
            // Whether the depths are known (the paper's assumption): the images then carry
            // them.
            depth_guess: scenario.noise.and_then(|n| n.depth_guess),
            tracker,
            trace,
            base,
            b: Buffers::new(q, dim, inputs),
            tally: Tally {
                max_inputs: vec![0.0; inputs],
                ..Tally::default()
            },
            recovered_at: None,
            previous_image: true,
            next_fault: 0,
        })
    }

    /// The first image: the truth at the start, the frame, the estimator started on it.
    fn start(&mut self) -> Result<(), SimError> {
        let world = &self.scenario.world;
        let b = &mut self.b;
        world.check_visible(self.kinematics, &b.q, 0, 0.0)?;
        world.observe(self.kinematics, &b.q, 0.0, &mut b.truth)?;
        b.frame.copy_from_slice(&b.truth);
        if let Some(source) = self.source.as_mut() {
            source.image(&mut b.frame)?;
        }
        if let Some(g) = self.depth_guess {
            for p in b.frame.chunks_exact_mut(3) {
                p[2] *= g;
            }
        }
        b.held.copy_from_slice(&b.frame);
        if let Some(r) = self.reconstructor.as_mut() {
            r.initialize(0.0, &b.frame, &b.q)?;
        }
        self.tally.initial_error = self.controller.feature_error(&b.truth);
        self.tally.last_error = self.tally.initial_error;
        Ok(())
    }

    /// Step 1 at `t_k`, `k > 0`: the true robot moved under the held inputs, the truth, the
    /// prediction over the period, the image of the step (noise, faults).
    fn advance(&mut self, k: usize, t: f64) -> Result<Option<Outcome>, SimError> {
        let period = self.scenario.period;
        let b = &mut self.b;
        self.kinematics
            .advance(&b.q, &b.q_dot, period, &mut b.next_q)?;
        std::mem::swap(&mut b.q, &mut b.next_q);
        let world = &self.scenario.world;
        if let Err(e) = world.check_visible(self.kinematics, &b.q, k, t) {
            return Ok(Some(Outcome::LeftView(e)));
        }
        world.observe(self.kinematics, &b.q, t, &mut b.truth)?;
        if let Some(r) = self.reconstructor.as_mut() {
            // With noisy odometry, the configuration is re-read from the encoders instead of
            // dead-reckoned.
            let predicted = r
                .predict(&b.odometry, period)
                .and_then(|()| match self.source {
                    Some(_) => r.set_configuration(&b.q),
                    None => Ok(()),
                });
            if let Err(err) = predicted {
                return Ok(Some(Outcome::EstimatorFailed(err.into())));
            }
        }
        if let Some(tracker) = self.tracker.as_mut() {
            tracker.step(self.kinematics, &b.q_dot, period, &b.q, t);
        }
        b.frame.copy_from_slice(&b.truth);
        if let Some(source) = self.source.as_mut() {
            source.image(&mut b.frame)?;
        }
        let faults: &[ImageFault] = &self.scenario.faults;
        while let Some(fault) = faults.get(self.next_fault).filter(|f| f.step() <= k) {
            if fault.step() == k {
                fault.apply(&mut b.frame);
            }
            self.next_fault += 1;
        }
        Ok(None)
    }

    /// The reconstruction errors of step `k` (kept without image) and how far the truth
    /// strays from the reference run's: `(‖s − s̃‖ px, ‖z − z̃‖ mm)`.
    fn score(&mut self, k: usize, image: bool) -> (f64, f64) {
        let b = &mut self.b;
        match self.reconstructor.as_ref() {
            Some(r) => b.estimate.copy_from_slice(r.state()),
            None => b.estimate.copy_from_slice(&b.held),
        }
        if self.depth_guess.is_some() {
            // Unknown depths: the image carries none; the method's own stand in.
            for (f, e) in b.frame.chunks_exact_mut(3).zip(b.estimate.chunks_exact(3)) {
                f[2] = e[2];
            }
        }
        let (mut s2, mut z2) = (0.0, 0.0);
        for (a, e) in b.truth.chunks_exact(3).zip(b.estimate.chunks_exact(3)) {
            s2 += (a[0] - e[0]).powi(2) + (a[1] - e[1]).powi(2);
            z2 += (a[2] - e[2]).powi(2);
        }
        let (s_error, z_error_mm) = (s2.sqrt(), z2.sqrt() * 1e3);
        let dim = b.truth.len();
        if let Some(row) = self.reference.and_then(|r| r.trace.row(k)) {
            let d2: f64 = b
                .truth
                .chunks_exact(3)
                .zip(row[self.base..self.base + dim].chunks_exact(3))
                .map(|(a, r)| (a[0] - r[0]).powi(2) + (a[1] - r[1]).powi(2))
                .sum();
            self.tally.deviation.add(d2.sqrt());
        }
        let tally = &mut self.tally;
        if !image {
            tally.s.add(s_error);
            tally.z.add(z_error_mm);
            tally.during.add(rms_image_error(&b.truth, &b.estimate));
            if tally.depth_at_loss.is_none() {
                tally.depth_at_loss = Some(
                    b.truth
                        .chunks_exact(3)
                        .zip(b.estimate.chunks_exact(3))
                        .map(|(a, e)| ((a[2] - e[2]) / a[2]).abs())
                        .fold(0.0, f64::max),
                );
            }
            if let Some(tracker) = self.tracker.as_mut() {
                tracker.measure();
            }
        }
        self.tally.last_error = self.controller.feature_error(&b.truth);
        (s_error, z_error_mm)
    }

    /// σ at `t`: 1 without image, then back to 0 as the scenario's σ says.
    fn sigma(&mut self, t: f64, image: bool) -> f64 {
        let sigma = if !image {
            self.recovered_at = None;
            1.0
        } else {
            if !self.previous_image {
                self.recovered_at = Some(t);
            }
            self.recovered_at
                .map_or(0.0, |tr| self.scenario.sigma.after_recovery(t - tr))
        };
        self.previous_image = image;
        sigma
    }

    /// Steps 2 to 4 at `t_k`: the image taken in (the filter fuses it; a plain scheme is
    /// re-anchored once σ is back to 0), the trace's row, the controller's inputs.
    fn step(&mut self, k: usize) -> Result<Step, SimError> {
        let t = k as f64 * self.scenario.period;
        if k == 0 {
            self.start()?;
        } else if let Some(outcome) = self.advance(k, t)? {
            return Ok(Step::Done(Some(outcome)));
        }
        self.tally.end_time = t;
        let image = self.scenario.failure.image_at(k);
        let errors = self.score(k, image);
        let sigma = self.sigma(t, image);
        let mut report = None;
        if image
            && self.filter
            && let Some(r) = self.reconstructor.as_mut()
        {
            match r.apply_measurement(&self.b.frame, &self.b.image_only) {
                Ok(m) => report = Some(m),
                Err(err) => return Ok(Step::Done(Some(Outcome::EstimatorFailed(err.into())))),
            }
        }
        if report.is_some_and(|r| r.flagged > 0) {
            self.tally.flagged_steps.push(k);
        }
        let b = &mut self.b;
        match self.reconstructor.as_ref() {
            Some(r) if self.filter => b.measured.copy_from_slice(r.state()),
            _ => b.measured.copy_from_slice(&b.frame),
        }
        if image {
            let e = rms_image_error(&b.truth, &b.measured);
            match self.tally.depth_at_loss {
                Some(_) => self.tally.after.add(e),
                None => self.tally.before.add(e),
            }
        }
        self.record(k, t, image, sigma, errors, report);
        if image && sigma == 0.0 {
            let b = &mut self.b;
            b.held.copy_from_slice(&b.frame);
            if !self.filter
                && let Some(r) = self.reconstructor.as_mut()
            {
                let mask = if self.depth_guess.is_some() {
                    &b.image_only
                } else {
                    &b.all
                };
                if let Err(err) = r.apply_measurement(&b.frame, mask) {
                    return Ok(Step::Done(Some(Outcome::EstimatorFailed(err.into()))));
                }
            }
            if let Some(tracker) = self.tracker.as_mut() {
                tracker.reanchor();
            }
        }
        let b = &mut self.b;
        match self.reconstructor.as_ref() {
            Some(r) => b.estimate.copy_from_slice(r.state()),
            None => b.estimate.copy_from_slice(&b.held),
        }
        if k == self.scenario.steps {
            return Ok(Step::Done(None));
        }
        match self.control(sigma) {
            Ok(()) => Ok(Step::Continue),
            Err(e) => Ok(Step::Done(Some(Outcome::ControllerFailed(e)))),
        }
    }

    /// The trace's row of step `k` (the inputs are filled in by [`control`](Self::control)).
    fn record(
        &mut self,
        k: usize,
        t: f64,
        image: bool,
        sigma: f64,
        (s_error, z_error_mm): (f64, f64),
        report: Option<vislink_core::MeasurementReport>,
    ) {
        let b = &self.b;
        let dim = b.truth.len();
        let base = self.base;
        let configuration = self.kinematics.configuration_dim();
        let row = self.trace.push();
        row[..LEAD.len()].copy_from_slice(&[t, k as f64, f64::from(u8::from(image)), sigma, 0.0]);
        row[LEAD.len()..LEAD.len() + configuration].copy_from_slice(&b.q);
        // The inputs (NaN until the controller gives them) are left as pushed.
        row[base - ERRORS.len()..base].copy_from_slice(&[
            self.tally.last_error,
            s_error,
            z_error_mm,
        ]);
        row[base..base + dim].copy_from_slice(&b.truth);
        row[base + dim..base + 2 * dim].copy_from_slice(&b.estimate);
        if self.filter
            && let Some(r) = self.reconstructor.as_ref()
        {
            let extra = &mut row[base + 2 * dim..];
            match report {
                Some(m) => extra[..3].copy_from_slice(&[
                    f64::from(u8::from(m.flagged > 0)),
                    m.flagged as f64,
                    m.largest_nis.unwrap_or(f64::NAN),
                ]),
                None => extra[..3].copy_from_slice(&[0.0, 0.0, f64::NAN]),
            }
            if let Some(covariance) = r.covariance() {
                for (i, out) in extra[3..].chunks_exact_mut(4).enumerate() {
                    let c = |a: usize, b: usize| covariance[(3 * i + a) * dim + 3 * i + b];
                    out.copy_from_slice(&[c(0, 0).sqrt(), c(1, 1).sqrt(), c(2, 2).sqrt(), c(0, 1)]);
                }
            }
        }
    }

    /// Step 4: the global controller (the paper's eq. 25), saturated; the inputs held over
    /// the next period, as the odometry reports them.
    fn control(&mut self, sigma: f64) -> Result<(), SimError> {
        let b = &mut self.b;
        if sigma < 1.0 {
            self.controller
                .inputs(&b.measured, self.kinematics, &b.q, &mut b.from_image)?;
        } else {
            b.from_image.fill(0.0);
        }
        if sigma > 0.0 && !self.stop {
            self.controller
                .inputs(&b.estimate, self.kinematics, &b.q, &mut b.from_estimate)?;
        } else {
            b.from_estimate.fill(0.0);
        }
        blend(sigma, &b.from_image, &b.from_estimate, &mut b.q_dot);
        let saturated = self.scenario.saturation.apply(&mut b.q_dot);
        match self.source.as_mut() {
            Some(source) => source.odometry(&b.q_dot, &mut b.odometry),
            None => b.odometry.copy_from_slice(&b.q_dot),
        }
        for (m, x) in self.tally.max_inputs.iter_mut().zip(&b.q_dot) {
            *m = m.max(x.abs());
        }
        self.tally.saturated_steps += usize::from(saturated);
        let inputs = b.q_dot.len();
        let at = self.base - ERRORS.len() - inputs;
        let row = self.trace.last_mut();
        row[4] = f64::from(u8::from(saturated));
        row[at..at + inputs].copy_from_slice(&b.q_dot);
        Ok(())
    }

    /// The run's outcome and metrics.
    fn finish(self, outcome: Option<Outcome>) -> Run {
        let tally = self.tally;
        let outcome = outcome.unwrap_or(if tally.last_error <= self.scenario.tolerance_px {
            Outcome::Converged
        } else {
            Outcome::NotConverged
        });
        let (ellipse, moments, feature) = self
            .tracker
            .as_ref()
            .map_or((None, None, None), Tracker::finish);
        let noise = self.scenario.noise.map(|_| NoiseMetrics {
            during_rms_px: tally.during.mean(),
            after_rms_px: tally.after.mean(),
            before_rms_px: tally.before.mean(),
            depth_rel_error_at_loss: tally.depth_at_loss.unwrap_or(f64::NAN),
            flagged_steps: tally.flagged_steps,
        });
        let metrics = Metrics {
            scheme: self.method.name().to_string(),
            s_std_px: tally.s.std(),
            s_max_px: tally.s.max(),
            z_std_mm: tally.z.std(),
            z_max_mm: tally.z.max(),
            window_steps: tally.s.count(),
            initial_error_px: tally.initial_error,
            final_error_px: tally.last_error,
            converged: outcome == Outcome::Converged,
            outcome: outcome.describe(),
            end_time_s: tally.end_time,
            max_inputs: tally.max_inputs,
            saturated_steps: tally.saturated_steps,
            deviation_px: tally.deviation.max(),
            ellipse,
            moments,
            feature,
            noise,
        };
        Run {
            method: self.method.clone(),
            metrics,
            outcome,
            trace: self.trace,
        }
    }
}

fn run_inner(
    scenario: &Scenario,
    method: &Method,
    reference: Option<&Run>,
) -> Result<Run, SimError> {
    let mut run = ClosedLoop::new(scenario, method, reference)?;
    for k in 0..=scenario.steps {
        if let Step::Done(outcome) = run.step(k)? {
            return Ok(run.finish(outcome));
        }
    }
    Ok(run.finish(None))
}

/// Runs every method of `scenario` ([`methods`]) in order against one [`reference()`] run,
/// calling `progress(done, total)` after each. A method that cannot run gives its error in
/// its slot; the others run.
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
