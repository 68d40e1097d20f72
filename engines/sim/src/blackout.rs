//! The blackout study: how the reconstruction error of every scheme grows with the length
//! of the image loss, from 1 s to a minute (the `vislink blackout` command).
//!
//! # The motion
//! The paper's task converges in about 20 s, so "the paper's motion" is taken as:
//! 1. the closed-loop inputs of the scenario's full-image reference run
//!    ([`simulate::reference`]: the controller always on measured features), logged from
//!    the last image before the scenario's failure (`t_0 = (k_f − 1) Ts` for a failure at
//!    step `k_f`) to the end of the reference run;
//! 2. after it (the robot is then at the goal, its inputs near zero), the scenario's
//!    persistent sway ([`Scenario::sway`], `[blackout] sway`), `τ` seconds after the
//!    recorded inputs end: input `i` is `a_i sin(2π τ / P_i)`. The bundled scenarios' sway
//!    keeps the landmarks in view: `v = 0.1 sin(2π τ / 8 s)` m/s, `ω = 0.1 sin(2π τ / 12 s)`
//!    rad/s, `ϖ = −ω` (the pan turns back what the base turns, so the camera keeps facing
//!    the landmarks). Without a sway, the study measures up to the end of the recorded
//!    inputs and refuses longer lengths.
//!
//! The blackout is run **open loop** on these inputs: every scheme sees the same motion,
//! held per control period `Ts`, and is compared with the exact truth (the robot moved by
//! [`Kinematics::advance`](vislink_core::Kinematics::advance), the landmarks reprojected by [`World::observe`](crate::world::World::observe)).
//! The estimator starts from the exact state at `t_0` and predicts, period after period,
//! with the scenario's sub-steps and twist mode; no image comes back. Since the estimate over
//! a blackout does not depend on how long the blackout will last, the error of a blackout of
//! length `L` is the maximum over the first `L / Ts` periods of one run over the longest
//! length; each scheme is run once.
//!
//! A landmark leaving the image (behind the camera, or outside the image bounds) in the
//! true world is reported in [`BlackoutStudy::out_of_view`], not hidden: the errors are
//! still measured (a point outside the image still has exact coordinates), until a landmark
//! goes behind the camera, where the study stops ([`BlackoutStudy::measured_until`]).

use crate::SimError;
use crate::feature_convergence;
use crate::reconstruct::TRUTH;
use crate::scenario::Scenario;
use crate::simulate;
use vislink_core::text::{ShortNumber, quote};
use vislink_core::{Estimator, EstimatorConfig, Reconstructor};

/// The default blackout lengths of `vislink blackout`, seconds.
pub const DEFAULT_LENGTHS: [f64; 7] = [1.0, 2.0, 5.0, 10.0, 20.0, 30.0, 60.0];

/// The error a reconstruction must stay under to be usable by the controller: 1 pixel.
pub const THRESHOLD_PX: f64 = 1.0;

/// The first landmark leaving the image during the blackout (in the true world).
#[derive(Debug, Clone, PartialEq)]
pub struct OutOfView {
    /// Time since the last image, seconds.
    pub after_s: f64,
    /// What left: landmark, pixel, depth.
    pub error: SimError,
}

/// One scheme's errors over the blackout lengths.
#[derive(Debug, Clone, PartialEq)]
pub struct SchemeBlackout {
    /// The scheme's name.
    pub scheme: String,
    /// Per length (in [`BlackoutStudy::lengths`] order): `max ‖s − s̃‖` over the blackout,
    /// pixels (`s` = the `X_i, Y_i` of every point). NaN where it was not measured (the
    /// estimator failed, or the study stopped before).
    pub s_max_px: Vec<f64>,
    /// Per length: `max ‖z − z̃‖` over the blackout, millimetres.
    pub z_max_mm: Vec<f64>,
    /// How long the error stays under [`THRESHOLD_PX`]: the time since the last image of
    /// the last control instant before the first one with `‖s − s̃‖ ≥ 1` px, seconds (the
    /// whole measured blackout if it never reaches it).
    pub under_threshold_s: f64,
    /// Whether the error never reached [`THRESHOLD_PX`] over the measured blackout.
    pub never_reached: bool,
    /// If the estimator failed: the time since the last image and the error.
    pub failed: Option<(f64, SimError)>,
    /// Per length: the largest error (its measured components, pixels for image positions)
    /// of the scenario's registered `[reconstruct]` feature run alongside by the same
    /// scheme from its exact value at the last image; NaN where not measured. Empty without
    /// such a feature.
    pub feature_max: Vec<f64>,
}

/// The blackout study of a scenario.
#[derive(Debug, Clone, PartialEq)]
pub struct BlackoutStudy {
    /// The scenario's name.
    pub scenario: String,
    /// The time of the last image `t_0`, seconds.
    pub start_s: f64,
    /// The control period `Ts`, seconds.
    pub period: f64,
    /// Time since `t_0` at which the recorded closed-loop inputs end and the sway begins.
    pub recorded_s: f64,
    /// The blackout lengths, seconds, ascending.
    pub lengths: Vec<f64>,
    /// How far the errors were measured (the longest length, unless a landmark went behind
    /// the camera), seconds since `t_0`.
    pub measured_until: f64,
    /// The first landmark leaving the image, if any.
    pub out_of_view: Option<OutOfView>,
    /// One entry per scheme, in the order asked.
    pub schemes: Vec<SchemeBlackout>,
    /// The name of the registered `[reconstruct]` feature measured alongside
    /// ([`SchemeBlackout::feature_max`]), if the scenario has one.
    pub feature: Option<String>,
}

/// The sway's inputs `τ` seconds after the recorded inputs end: `a_i sin(2π τ / P_i)` for
/// every `[a_i, P_i]` of `sway` (see the module's doc), into `out`.
pub fn sway(sway: &[[f64; 2]], tau: f64, out: &mut [f64]) {
    for (o, [a, p]) in out.iter_mut().zip(sway) {
        *o = a * (std::f64::consts::TAU * tau / p).sin();
    }
}

/// Runs the blackout study of `scenario` for `lengths` (seconds; each rounded to a whole
/// number of control periods) and the schemes `names`.
///
/// # Errors
/// [`SimError::InvalidBlackout`] for no length, a length that is not finite or shorter than
/// a period, a scenario whose camera never fails (no failure instant to start from) or
/// fails at step 0, a length beyond the recorded motion of a scenario without a sway; an
/// unknown scheme (the scenario's registry's); a reference run that cannot start.
pub fn study(
    scenario: &Scenario,
    lengths: &[f64],
    names: &[&str],
) -> Result<BlackoutStudy, SimError> {
    study_counted(scenario, lengths, names, None)
}

/// [`study`], counting the schemes done in `progress` (its total set to their number).
///
/// # Errors
/// As [`study`].
pub fn study_counted(
    scenario: &Scenario,
    lengths: &[f64],
    names: &[&str],
    progress: Option<&vislink_io::Progress>,
) -> Result<BlackoutStudy, SimError> {
    if let Some(p) = progress {
        p.set_total(names.len() as u64);
    }
    let period = scenario.period;
    let lengths = sorted_lengths(lengths, period)?;
    let total = steps_of(lengths[lengths.len() - 1], period);
    let first = last_image(scenario)?;
    let motion = motion(scenario, first, total, lengths[lengths.len() - 1])?;
    let truth = truth(scenario, &motion, first)?;
    let t0 = first as f64 * period;
    let mut results = Vec::with_capacity(names.len());
    for name in names {
        results.push(scheme_blackout(
            scenario, name, &lengths, &motion, &truth, t0,
        )?);
        if let Some(p) = progress {
            p.add(1);
        }
    }
    Ok(BlackoutStudy {
        scenario: scenario.name.clone(),
        start_s: t0,
        period,
        recorded_s: motion.recorded_steps as f64 * period,
        lengths,
        measured_until: truth.measured as f64 * period,
        out_of_view: truth.out_of_view,
        schemes: results,
        feature: scenario
            .reconstruct
            .as_ref()
            .and_then(|r| r.feature.as_ref())
            .map(|f| f.name()),
    })
}

/// The number of control periods of a blackout `length` seconds long.
fn steps_of(length: f64, period: f64) -> usize {
    (length / period).round() as usize
}

/// The blackout lengths, each at least one `period` and at most 1e6 periods, ascending and
/// without repeats.
fn sorted_lengths(lengths: &[f64], period: f64) -> Result<Vec<f64>, SimError> {
    if lengths.is_empty() {
        return Err(SimError::InvalidBlackout("no blackout length".into()));
    }
    if let Some(l) = lengths
        .iter()
        .find(|l| !l.is_finite() || **l < period || **l / period > 1e6)
    {
        return Err(SimError::InvalidBlackout(format!(
            "blackout length {} s: it must be at least one control period ({} s) and at most \
             1e6 periods",
            ShortNumber(*l),
            ShortNumber(period)
        )));
    }
    let mut lengths = lengths.to_vec();
    lengths.sort_by(f64::total_cmp);
    lengths.dedup();
    Ok(lengths)
}

/// The step of the last image before the scenario's first image loss.
fn last_image(scenario: &Scenario) -> Result<usize, SimError> {
    let failure = scenario.failure.first_loss(scenario.steps).ok_or_else(|| {
        SimError::InvalidBlackout(format!(
            "scenario `{}`: the camera never fails, so there is no blackout to start from",
            quote(&scenario.name)
        ))
    })?;
    if failure == 0 {
        return Err(SimError::InvalidBlackout(
            "the image is lost at step 0: no last image to start from".into(),
        ));
    }
    Ok(failure - 1)
}

/// The blackout's motion (see the module's doc).
struct Motion {
    /// The robot's configuration at the last image.
    start: Vec<f64>,
    /// The number of periods of recorded inputs (the sway follows them).
    recorded_steps: usize,
    /// The inputs of every period of the longest blackout.
    inputs: Vec<Vec<f64>>,
}

/// The reference run's configuration at step `first` and its inputs from `first` on, then
/// the sway, over `total` periods (`longest` seconds, for the message of a motion too
/// short).
fn motion(
    scenario: &Scenario,
    first: usize,
    total: usize,
    longest: f64,
) -> Result<Motion, SimError> {
    let period = scenario.period;
    let reference = simulate::reference(scenario)?;
    let trace = &reference.trace;
    let robot = scenario.robot.kinematics.as_ref();
    let column = |name: String| {
        trace.column(&name).ok_or_else(|| {
            SimError::InvalidBlackout(format!("the reference trace lacks its column `{name}`"))
        })
    };
    let configuration: Vec<usize> = (0..robot.configuration_dim())
        .map(|i| column(robot.configuration_name(i)))
        .collect::<Result<_, _>>()?;
    let input_columns: Vec<usize> = (0..robot.input_dim())
        .map(|i| column(robot.input_name(i)))
        .collect::<Result<_, _>>()?;
    let Some(start_row) = trace.row(first) else {
        return Err(SimError::InvalidBlackout(format!(
            "the reference run stopped before step {first}"
        )));
    };
    let recorded: Vec<Vec<f64>> = trace
        .rows()
        .skip(first)
        .map(|r| input_columns.iter().map(|&c| r[c]).collect::<Vec<f64>>())
        .take_while(|u| u.iter().all(|x| x.is_finite()))
        .collect();
    let recorded_steps = recorded.len();
    if total > recorded_steps && scenario.sway.is_none() {
        return Err(SimError::InvalidBlackout(format!(
            "blackout length {} s goes past the scenario's recorded motion ({} s after the last \
             image): give the scenario a `[blackout] sway` to go on",
            ShortNumber(longest),
            ShortNumber(recorded_steps as f64 * period)
        )));
    }
    let sway_terms = scenario.sway.as_deref().unwrap_or(&[]);
    let inputs: Vec<Vec<f64>> = (0..total)
        .map(|k| match recorded.get(k) {
            Some(u) => u.clone(),
            None => {
                let mut u = vec![0.0; robot.input_dim()];
                sway(sway_terms, (k - recorded_steps) as f64 * period, &mut u);
                u
            }
        })
        .collect();
    Ok(Motion {
        start: configuration.iter().map(|&c| start_row[c]).collect(),
        recorded_steps,
        inputs,
    })
}

/// The exact world along the motion.
struct Truth {
    /// The states `(X_i, Y_i, z_i)` at the instants `0..=measured` after the last image,
    /// one after the other (room for every period of the motion).
    states: Vec<f64>,
    /// The first landmark leaving the image, if any.
    out_of_view: Option<OutOfView>,
    /// The number of periods measured: all of them, unless a landmark went behind the
    /// camera.
    measured: usize,
}

impl Truth {
    /// The exact state at instant `k` after the last image.
    fn at(&self, k: usize, dim: usize) -> &[f64] {
        &self.states[dim * k..dim * (k + 1)]
    }
}

/// The robot moved exactly along `motion` from the last image at step `first`, and the
/// landmarks observed after every period.
fn truth(scenario: &Scenario, motion: &Motion, first: usize) -> Result<Truth, SimError> {
    let period = scenario.period;
    let robot = scenario.robot.kinematics.as_ref();
    let world = &scenario.world;
    let dim = 3 * world.landmarks.len();
    let total = motion.inputs.len();
    let t0 = first as f64 * period;
    let mut q = motion.start.clone();
    let mut next = vec![0.0; q.len()];
    let mut truth = vec![0.0; dim * (total + 1)];
    world.observe(robot, &q, t0, &mut truth[..dim])?;
    let mut out_of_view = None;
    let mut measured = total;
    for (k, u) in motion.inputs.iter().enumerate() {
        robot.advance(&q, u, period, &mut next)?;
        std::mem::swap(&mut q, &mut next);
        let t = t0 + (k + 1) as f64 * period;
        if out_of_view.is_none()
            && let Err(error) = world.check_visible(robot, &q, first + k + 1, t)
        {
            out_of_view = Some(OutOfView {
                after_s: (k + 1) as f64 * period,
                error,
            });
        }
        if world
            .observe(robot, &q, t, &mut truth[dim * (k + 1)..dim * (k + 2)])
            .is_err()
        {
            measured = k;
            break;
        }
    }
    Ok(Truth {
        states: truth,
        out_of_view,
        measured,
    })
}

/// The scheme `name` run open loop over the motion from the exact state at the last image
/// (`t0`), its errors against the truth per blackout length.
fn scheme_blackout(
    scenario: &Scenario,
    name: &str,
    lengths: &[f64],
    motion: &Motion,
    truth: &Truth,
    t0: f64,
) -> Result<SchemeBlackout, SimError> {
    let period = scenario.period;
    let dim = 3 * scenario.world.landmarks.len();
    let measured = truth.measured;
    let mut estimator = Estimator::new(
        Box::new(scenario.points()),
        Box::new(scenario.robot.kinematics.clone()),
        scenario.registry.scheme(name)?,
        EstimatorConfig {
            substeps: scenario.substeps,
            twist_mode: scenario.twist_mode,
        },
    )?;
    estimator.initialize(t0, truth.at(0, dim), &motion.start)?;
    // Errors at the instants 1..=measured (NaN after a failure).
    let mut s_errors = vec![f64::NAN; measured];
    let mut z_errors = vec![f64::NAN; measured];
    let mut failed = None;
    for k in 0..measured {
        if let Err(e) = estimator.predict(&motion.inputs[k], period) {
            failed = Some(((k + 1) as f64 * period, SimError::from(e)));
            break;
        }
        let exact = truth.at(k + 1, dim);
        let (mut s2, mut z2) = (0.0, 0.0);
        for (a, b) in exact.chunks_exact(3).zip(estimator.state().chunks_exact(3)) {
            s2 += (a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2);
            z2 += (a[2] - b[2]).powi(2);
        }
        s_errors[k] = s2.sqrt();
        z_errors[k] = z2.sqrt() * 1e3;
    }
    let max_over = |errors: &[f64], l: f64| {
        let n = steps_of(l, period);
        if n > measured || errors[..n].iter().any(|e| e.is_nan()) {
            f64::NAN
        } else {
            errors[..n].iter().fold(0.0, |m: f64, e| m.max(*e))
        }
    };
    let valid = s_errors.iter().take_while(|e| !e.is_nan()).count();
    let crossing = s_errors[..valid].iter().position(|e| *e >= THRESHOLD_PX);
    Ok(SchemeBlackout {
        scheme: name.to_string(),
        s_max_px: lengths.iter().map(|l| max_over(&s_errors, *l)).collect(),
        z_max_mm: lengths.iter().map(|l| max_over(&z_errors, *l)).collect(),
        under_threshold_s: crossing.unwrap_or(valid) as f64 * period,
        never_reached: crossing.is_none(),
        failed,
        feature_max: feature_blackout(scenario, name, lengths, motion)?,
    })
}

/// The scenario's registered `[reconstruct]` feature (a plug-in's, `points`, ...) run by the
/// scheme `name` over the motion from its exact value at the last image, seen from the
/// target's points (an [`ObservableFeature`](vislink_core::ObservableFeature)): its largest error per blackout length (NaN past a failure). Empty
/// without such a feature.
fn feature_blackout(
    scenario: &Scenario,
    name: &str,
    lengths: &[f64],
    motion: &Motion,
) -> Result<Vec<f64>, SimError> {
    let Some(reconstruct) = &scenario.reconstruct else {
        return Ok(Vec::new());
    };
    let Some(feature) = &reconstruct.feature else {
        return Ok(Vec::new());
    };
    let exact = crate::convergence::Motion {
        kinematics: scenario.robot.kinematics.clone(),
        world: reconstruct.world.clone(),
        start: motion.start.clone(),
        inputs: motion.inputs.clone(),
        period: scenario.period,
    };
    let points = reconstruct.world.landmarks.len();
    let observable = vislink_core::capability::observable(feature.as_ref(), TRUTH)?;
    let truth = feature_convergence::truth(&exact, observable, points)?;
    let (errors, _) = feature_convergence::errors(
        &exact,
        &truth,
        Box::new(feature.clone()),
        scenario.registry.scheme(name)?,
        (scenario.substeps, scenario.twist_mode),
    );
    Ok(lengths
        .iter()
        .map(|l| match errors.get(..steps_of(*l, scenario.period)) {
            Some(errors) => errors.iter().fold(0.0, |m: f64, e| m.max(*e)),
            None => f64::NAN,
        })
        .collect())
}

impl BlackoutStudy {
    /// The study as CSV: `scheme,length_s,s_max_px,z_max_mm` (NaN written as an empty cell).
    pub fn to_csv(&self) -> String {
        let mut out = String::from("scheme,length_s,s_max_px,z_max_mm\n");
        let cell = |v: f64| {
            if v.is_finite() {
                v.to_string()
            } else {
                String::new()
            }
        };
        for s in &self.schemes {
            for (i, l) in self.lengths.iter().enumerate() {
                out.push_str(&format!(
                    "{},{},{},{}\n",
                    s.scheme,
                    l,
                    cell(s.s_max_px[i]),
                    cell(s.z_max_mm[i])
                ));
            }
        }
        out
    }
}
