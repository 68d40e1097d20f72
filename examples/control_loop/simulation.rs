//! The simulated control loop of the book's chapter "In the control loop": the paper's
//! Super-Scout servoing its pan camera on ten points at 50 Hz, a camera at 20 Hz whose images
//! reach the controller about 100 ms after their exposure, and a blackout of three seconds.
//! The features the controller uses come from one of three estimators ([`Handling`]); each
//! runs its own closed loop, so that every row of the table is a loop as it would run.
//!
//! The example (`examples/control_loop/main.rs`) prints the table and writes the figure;
//! the integration tests include this file too and check that the chapter's table and the
//! committed figure are what it computes.

use plotters::prelude::*;
use std::error::Error;
use std::sync::Arc;
use std::time::{Duration, Instant};
use vislink::Kinematics;
use vislink::Rk4;
use vislink::stream::{Observation, StreamConfig, StreamEstimator};
use vislink_sim::scenario::Scenario;
use vislink_sim::world::World;

/// The loop's timing: control period, camera, latency, blackout.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Settings {
    /// Control period `Ts`, s.
    pub period: f64,
    /// The run's length, s.
    pub duration: f64,
    /// Time between two exposures of the camera, s.
    pub frame_period: f64,
    /// The first exposure, s: the camera is not synchronized with the control loop.
    pub first_exposure: f64,
    /// Mean time from an image's exposure to its arrival at the controller, s.
    pub latency: f64,
    /// The latency varies by up to this much either way, image to image, s.
    pub jitter: f64,
    /// The images exposed in `[start, end)` are lost, s.
    pub blackout: (f64, f64),
}

impl Default for Settings {
    /// The chapter's loop: 50 Hz control, a 20 Hz camera 100 ms ± 5 ms late, the images
    /// exposed between 4 s and 7 s lost, 20 s in all.
    fn default() -> Self {
        Settings {
            period: 0.02,
            duration: 20.0,
            frame_period: 0.05,
            first_exposure: 0.007,
            latency: 0.1,
            jitter: 0.005,
            blackout: (4.0, 7.0),
        }
    }
}

impl Settings {
    /// The exposure time of image `j`, s.
    pub fn exposure(&self, j: usize) -> f64 {
        self.first_exposure + j as f64 * self.frame_period
    }

    /// When image `j` reaches the controller: its exposure, the latency and a deterministic
    /// jitter in `[−jitter, +jitter]`, s.
    pub fn arrival(&self, j: usize) -> f64 {
        let spread = ((j * 7919) % 21) as f64 / 10.0 - 1.0;
        self.exposure(j) + self.latency + self.jitter * spread
    }

    /// Whether image `j` is lost in the blackout.
    pub fn lost(&self, j: usize) -> bool {
        let t = self.exposure(j);
        t >= self.blackout.0 && t < self.blackout.1
    }

    /// The window without a new image at the controller, s: from the arrival of the last
    /// image before the blackout to the arrival of the first one after it.
    pub fn dark(&self) -> (f64, f64) {
        // The first image exposed at or after the blackout's end: the search ends there.
        let after = ((self.blackout.1 - self.first_exposure) / self.frame_period)
            .ceil()
            .max(0.0) as usize;
        match (0..after).find(|&j| self.lost(j)) {
            Some(first_lost) => (
                self.arrival(first_lost.saturating_sub(1)),
                self.arrival(after),
            ),
            None => (self.blackout.0, self.blackout.0),
        }
    }
}

/// Where the controller's features come from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Handling {
    /// vislink's stream estimator, every image passed with its exposure time: a late image
    /// is fused when it was taken and the estimate re-integrated to the present.
    Exposure,
    /// The same estimator, every image passed as if taken when it arrived.
    Arrival,
    /// No reconstruction: the last image that arrived, held.
    Hold,
}

impl Handling {
    /// The three, in table order.
    pub const ALL: [Handling; 3] = [Handling::Exposure, Handling::Arrival, Handling::Hold];

    /// The row's name in the table and the figure's legend.
    pub fn name(self) -> &'static str {
        match self {
            Handling::Exposure => "vislink, images at their exposure time",
            Handling::Arrival => "vislink, images at their arrival time",
            Handling::Hold => "last image held",
        }
    }
}

/// One closed loop's record.
#[derive(Debug, Clone)]
pub struct Run {
    /// Where its features came from.
    pub handling: Handling,
    /// The control instants, s.
    pub t: Vec<f64>,
    /// `‖s − s̃‖` at each, pixels: the features the controller used against the exact world
    /// (NaN before the first image arrived).
    pub error: Vec<f64>,
    /// The true task error `‖s − s*‖` at each, pixels.
    pub task_error: Vec<f64>,
    /// When a point left the camera's image and the run ended, s.
    pub left_view: Option<f64>,
    /// The wall-clock time of every late image fed to the estimator (timing, not results).
    pub late_image_times: Vec<Duration>,
    /// The wall-clock time of the estimator's work at every control instant without an
    /// image: the advance to the instant and the new inputs.
    pub tick_times: Vec<Duration>,
}

/// An image on its way to the controller.
struct Frame {
    exposure: f64,
    arrival: f64,
    /// The exact `(X, Y, z)` of every point at the exposure time.
    state: Vec<f64>,
}

/// The index of the pan angle in the Super-Scout's configuration `(x, y, θ, ϑ)`: read from
/// its encoder at every control instant.
const PAN: usize = 3;

/// What the controller reads its features from.
struct Features {
    handling: Handling,
    stream: StreamEstimator,
    /// The labels of the points, `p0` to `p9`.
    ids: Vec<String>,
    /// The features the controller uses, `(X, Y, z)` per point; `None` before the first
    /// image.
    now: Option<Vec<f64>>,
    late_image_times: Vec<Duration>,
}

impl Features {
    /// An arrived image, passed to the estimator as the handling says.
    fn receive(&mut self, frame: &Frame) -> Result<(), Box<dyn Error>> {
        let observations: Vec<Observation<'_>> = self
            .ids
            .iter()
            .zip(frame.state.chunks_exact(3))
            .map(|(id, p)| Observation {
                id,
                x: p[0],
                y: p[1],
                z: Some(p[2]),
            })
            .collect();
        match self.handling {
            Handling::Exposure => {
                let clock = Instant::now();
                let report = self.stream.image(frame.exposure, &observations)?;
                if report.late {
                    self.late_image_times.push(clock.elapsed());
                }
            }
            Handling::Arrival => {
                self.stream.image(frame.arrival, &observations)?;
            }
            Handling::Hold => self.now = Some(frame.state.clone()),
        }
        Ok(())
    }

    /// The features at `t`, the present control instant: the estimate integrated to `t`.
    fn read(&mut self, t: f64) -> Result<Option<&[f64]>, Box<dyn Error>> {
        if self.handling != Handling::Hold {
            self.stream.advance(t)?;
            if self.stream.tracks().is_empty() {
                return Ok(None);
            }
            let estimate = self.now.get_or_insert_with(Vec::new);
            estimate.clear();
            for id in &self.ids {
                let state = self.stream.track(id).ok_or("a track died")?;
                estimate.extend(state);
            }
        }
        Ok(self.now.as_deref())
    }

    /// The inputs held from `t` on, and the pan encoder's reading at `t`.
    fn hold_inputs(&mut self, t: f64, inputs: &[f64], pan: f64) -> Result<(), Box<dyn Error>> {
        if self.handling != Handling::Hold {
            self.stream.input(t, inputs, &[(PAN, pan)])?;
        }
        Ok(())
    }
}

/// `‖a − b‖` over the points' `(X, Y)`, pixels.
fn image_distance(a: &[f64], b: &[f64]) -> f64 {
    a.chunks_exact(3)
        .zip(b.chunks_exact(3))
        .map(|(p, q)| (p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2))
        .sum::<f64>()
        .sqrt()
}

/// Runs the closed loop of the paper's scenario (its robot, landmarks, camera, controller
/// and input limits) with `settings`' timing, the controller on the features of
/// `handling`.
///
/// A point leaving the camera's image ends the run ([`Run::left_view`]).
///
/// # Errors
/// The scenario, the estimator or the controller failing.
pub fn run(settings: &Settings, handling: Handling) -> Result<Run, Box<dyn Error>> {
    let scenario = Scenario::bundled("paper")?;
    let robot: Arc<dyn Kinematics> = Arc::clone(&scenario.robot.kinematics);
    let world = &scenario.world;
    let mut controller = scenario.controller()?;
    let points = world.landmarks.len();
    let config = StreamConfig {
        substeps: 10,
        ..StreamConfig::default()
    };
    let mut stream = StreamEstimator::new(
        world.camera,
        world.view(),
        Arc::clone(&robot),
        Box::new(Rk4::new()),
        config,
    )?;
    stream.start(0.0, &scenario.start)?;
    let mut features = Features {
        handling,
        stream,
        ids: (0..points).map(|i| format!("p{i}")).collect(),
        now: None,
        late_image_times: Vec::new(),
    };
    let steps = (settings.duration / settings.period).round() as usize;
    let mut out = Run::empty(handling, steps);
    // The true robot, the inputs it holds, the images on their way.
    let mut q = scenario.start.clone();
    let mut q_next = q.clone();
    let mut inputs = vec![0.0; robot.input_dim()];
    let mut truth = vec![0.0; 3 * points];
    let mut in_flight: Vec<Frame> = Vec::new();
    let mut next_frame = 0;
    for k in 0..=steps {
        let t = k as f64 * settings.period;
        // The images that reached the controller since the last instant, oldest first.
        in_flight.sort_by(|a, b| a.arrival.total_cmp(&b.arrival));
        let arrived = in_flight.partition_point(|f| f.arrival <= t);
        let fed = arrived > 0;
        for frame in in_flight.drain(..arrived) {
            features.receive(&frame)?;
        }
        let clock = Instant::now();
        let estimate = features.read(t)?;
        let reading = clock.elapsed();
        if world.check_visible(robot.as_ref(), &q, k, t).is_err() {
            // A point left the camera's image: the task is lost, the run ends.
            out.left_view = Some(t);
            break;
        }
        world.observe(robot.as_ref(), &q, t, &mut truth)?;
        out.t.push(t);
        out.task_error.push(controller.feature_error(&truth));
        out.error
            .push(estimate.map_or(f64::NAN, |s| image_distance(s, &truth)));
        // The controller: still until the first image arrives, then the paper's IBVS law
        // on the features, within the robot's input limits.
        match estimate {
            Some(s) => {
                controller.inputs(s, robot.as_ref(), &q, &mut inputs)?;
                scenario.saturation.apply(&mut inputs);
            }
            None => inputs.fill(0.0),
        }
        let clock = Instant::now();
        features.hold_inputs(t, &inputs, q[PAN])?;
        if !fed {
            out.tick_times.push(reading + clock.elapsed());
        }
        // The world over the period: the camera's exposures, then the robot's motion.
        let held = (robot.as_ref(), q.as_slice(), inputs.as_slice());
        expose(settings, world, held, t, &mut next_frame, &mut in_flight)?;
        robot.advance(&q, &inputs, settings.period, &mut q_next)?;
        std::mem::swap(&mut q, &mut q_next);
    }
    out.late_image_times = features.late_image_times;
    Ok(out)
}

impl Run {
    /// A run of `handling` with room for `steps + 1` instants and nothing recorded yet.
    fn empty(handling: Handling, steps: usize) -> Self {
        Run {
            handling,
            t: Vec::with_capacity(steps + 1),
            error: Vec::with_capacity(steps + 1),
            task_error: Vec::with_capacity(steps + 1),
            late_image_times: Vec::new(),
            tick_times: Vec::new(),
            left_view: None,
        }
    }
}

/// The camera's exposures during the period from `t`, while `robot` holds `inputs` from the
/// configuration `q`: each exposed image not lost is put `in_flight` with its arrival time;
/// `next_frame` counts the exposures.
fn expose(
    settings: &Settings,
    world: &World,
    (robot, q, inputs): (&dyn Kinematics, &[f64], &[f64]),
    t: f64,
    next_frame: &mut usize,
    in_flight: &mut Vec<Frame>,
) -> Result<(), Box<dyn Error>> {
    let end = t + settings.period;
    let mut q_exposed = q.to_vec();
    while settings.exposure(*next_frame) < end {
        let exposure = settings.exposure(*next_frame);
        robot.advance(q, inputs, exposure - t, &mut q_exposed)?;
        let mut state = vec![0.0; 3 * world.landmarks.len()];
        world.observe(robot, &q_exposed, exposure, &mut state)?;
        if !settings.lost(*next_frame) {
            in_flight.push(Frame {
                exposure,
                arrival: settings.arrival(*next_frame),
                state,
            });
        }
        *next_frame += 1;
    }
    Ok(())
}

/// The task has converged when the final true `‖s − s*‖` is below this, pixels (the paper
/// scenario's tolerance).
pub const TOLERANCE_PX: f64 = 1.0;

/// The largest and the root-mean-square of the finite values of `values` whose instant
/// `t` satisfies `keep`.
fn max_rms(t: &[f64], values: &[f64], keep: impl Fn(f64) -> bool) -> (f64, f64) {
    let kept: Vec<f64> = t
        .iter()
        .zip(values)
        .filter(|(t, v)| keep(**t) && v.is_finite())
        .map(|(_, v)| *v)
        .collect();
    let max = kept.iter().copied().fold(0.0, f64::max);
    let rms = (kept.iter().map(|v| v * v).sum::<f64>() / kept.len().max(1) as f64).sqrt();
    (max, rms)
}

/// A pixel error in the table: one decimal from 1 px up, two significant digits below.
fn px(value: f64) -> String {
    if value >= 1.0 {
        format!("{value:.1}")
    } else {
        format!("{value:.1e}")
    }
}

/// The chapter's table: per run, the error of the features the controller used (max and
/// RMS over the run, max while no image arrives), the final task error and whether the
/// task converged.
pub fn table(settings: &Settings, runs: &[Run]) -> String {
    let (dark0, dark1) = settings.dark();
    let mut out = String::from(
        "| features from | max ‖s − s̃‖ (px) | RMS ‖s − s̃‖ (px) | max ‖s − s̃‖ without image (px) | final ‖s − s*‖ (px) | converged |\n\
         |---|---|---|---|---|---|\n",
    );
    for run in runs {
        let (max, rms) = max_rms(&run.t, &run.error, |_| true);
        let (dark, _) = max_rms(&run.t, &run.error, |t| t >= dark0 && t < dark1);
        let last = run.task_error.last().copied().unwrap_or(f64::NAN);
        let converged = match run.left_view {
            Some(t) => format!("no: a point left the image at t = {t:.2} s"),
            None if last < TOLERANCE_PX => "yes".to_string(),
            None => "no".to_string(),
        };
        out += &format!(
            "| {} | {} | {} | {} | {last:.2} | {converged} |\n",
            run.handling.name(),
            px(max),
            px(rms),
            px(dark),
        );
    }
    out
}

/// The figure `control-loop.svg`: `‖s − s̃‖` over time per run, log scale, the window
/// without image shaded. Deterministic: it shows no timing.
///
/// # Errors
/// A drawing error of plotters.
pub fn figure(settings: &Settings, runs: &[Run]) -> Result<String, Box<dyn Error>> {
    const FLOOR: f64 = 1e-14;
    const COLOURS: [RGBColor; 3] = [
        RGBColor(31, 119, 180),
        RGBColor(214, 39, 40),
        RGBColor(127, 127, 127),
    ];
    let mut svg = String::new();
    {
        let area = SVGBackend::with_string(&mut svg, (900, 560)).into_drawing_area();
        area.fill(&WHITE)?;
        let hi = runs
            .iter()
            .flat_map(|r| r.error.iter().copied())
            .filter(|e| e.is_finite())
            .fold(FLOOR, f64::max);
        let (lo, hi) = (FLOOR, hi * 30.0);
        let mut chart = ChartBuilder::on(&area)
            .caption(
                format!(
                    "Features the controller uses against the exact world: {} ms late images",
                    (settings.latency * 1e3).round()
                ),
                ("sans-serif", 18),
            )
            .margin(15)
            .x_label_area_size(40)
            .y_label_area_size(70)
            .build_cartesian_2d(0.0..settings.duration, (lo..hi).log_scale())?;
        chart
            .configure_mesh()
            .x_desc("t (s)")
            .y_desc("‖s − s̃‖ (px)")
            .y_label_formatter(&|v| format!("{v:.0e}"))
            .draw()?;
        let (dark0, dark1) = settings.dark();
        let grey = RGBColor(225, 225, 225);
        chart
            .draw_series(std::iter::once(Rectangle::new(
                [(dark0, lo), (dark1, hi)],
                grey.filled(),
            )))?
            .label(format!(
                "no image arrives (exposed in [{}, {}) s, lost)",
                settings.blackout.0, settings.blackout.1
            ))
            .legend(move |(a, b)| Rectangle::new([(a, b - 5), (a + 20, b + 5)], grey.filled()));
        for (run, colour) in runs.iter().zip(COLOURS) {
            // From the first image on: there is no estimate before.
            let points: Vec<(f64, f64)> = run
                .t
                .iter()
                .zip(&run.error)
                .filter(|(_, e)| e.is_finite())
                .map(|(t, e)| (*t, e.max(FLOOR)))
                .collect();
            chart
                .draw_series(LineSeries::new(points, colour.stroke_width(2)))?
                .label(run.handling.name())
                .legend(move |(a, b)| {
                    PathElement::new(vec![(a, b), (a + 20, b)], colour.stroke_width(2))
                });
        }
        chart
            .configure_series_labels()
            // Between the curves, where no data runs.
            .position(SeriesLabelPosition::Coordinate(420, 230))
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .draw()?;
        area.present()?;
    }
    Ok(svg)
}
