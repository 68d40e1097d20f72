//! The extended Kalman filter (vislink-filter) on the paper scenario: unknown depth
//! recovered from motion, noisy images and odometry, fault detection, allocation, and the
//! covariance's growth through a blackout.
//!
//! The truth is the paper scenario's reference motion (image at every step): its inputs are
//! replayed on the exact robot (`world::configurations`) and the landmarks reprojected
//! exactly (`World::observe`). Noise comes from the simulator's seeded generator
//! (`vislink_sim::noise::Rng`: xoshiro256++, ziggurat normals).

use crate::support::alloc_counter::count_allocations;
use vislink::registry::schemes;
use vislink_core::{CoreError, Kinematics, Reconstructor};
use vislink_features::Points;
use vislink_filter::{Ekf, EkfConfig, FilterError, NoiseModel, chi_square_2dof};
use vislink_sim::noise::Rng;
use vislink_sim::scenario::Scenario;
use vislink_sim::simulate;
use vislink_sim::world::configurations;

/// The paper scenario's blackout step (`[failure] kind = "from", step = 50`).
const BLACKOUT: usize = 50;
/// Control periods of blackout over which the reconstruction is compared (1 s).
const HORIZON: usize = 20;

/// The paper scenario's truth for the first `steps` periods: the robot, the inputs held per
/// period, and the exact state `(X_i, Y_i, z_i)` at `t_0 .. t_steps`.
struct Truth {
    scenario: Scenario,
    inputs: Vec<Vec<f64>>,
    configurations: Vec<Vec<f64>>,
    states: Vec<Vec<f64>>,
}

fn paper_truth(steps: usize) -> Truth {
    let scenario = Scenario::bundled("paper").unwrap();
    let trace = simulate::reference(&scenario).unwrap().trace;
    let series = |name: &str| trace.series(name).unwrap();
    let (v, w, p) = (series("v"), series("omega"), series("varpi"));
    let inputs: Vec<Vec<f64>> = (0..steps).map(|k| vec![v[k], w[k], p[k]]).collect();
    let robot = scenario.robot.kinematics.clone();
    let configurations = configurations(&robot, &scenario.start, &inputs, scenario.period).unwrap();
    let states = configurations
        .iter()
        .enumerate()
        .map(|(k, q)| {
            let mut s = vec![0.0; 3 * scenario.world.landmarks.len()];
            let t = k as f64 * scenario.period;
            scenario.world.observe(&robot, q, t, &mut s).unwrap();
            s
        })
        .collect();
    Truth {
        scenario,
        inputs,
        configurations,
        states,
    }
}

const NOISE: NoiseModel = NoiseModel {
    features_px: 0.5,
    inputs_rel: 0.02,
    depth_rel: Some(0.5),
};

fn filter(truth: &Truth, noise: NoiseModel, config: EkfConfig) -> Ekf {
    let s = &truth.scenario;
    Ekf::new(
        Box::new(s.points()),
        Box::new(s.robot.kinematics.clone()),
        schemes::by_name("rk4").unwrap(),
        EkfConfig {
            substeps: s.substeps,
            twist_mode: s.twist_mode,
            ..config
        },
        noise,
    )
    .unwrap()
}

/// `state` with Gaussian noise of `sigma` px on every `X, Y` (depths untouched).
fn noisy_frame(state: &[f64], sigma: f64, rng: &mut Rng) -> Vec<f64> {
    let mut out = state.to_vec();
    for p in out.chunks_exact_mut(3) {
        p[0] += sigma * rng.normal();
        p[1] += sigma * rng.normal();
    }
    out
}

/// The inputs as odometry reports them: each off by `rel · |u|` (a held error per period).
fn noisy_inputs(u: &[f64], rel: f64, rng: &mut Rng) -> Vec<f64> {
    u.iter().map(|u| u * (1.0 + rel * rng.normal())).collect()
}

fn max_depth_error(estimate: &[f64], truth: &[f64]) -> f64 {
    estimate
        .chunks_exact(3)
        .zip(truth.chunks_exact(3))
        .map(|(e, t)| ((e[2] - t[2]) / t[2]).abs())
        .fold(0.0, f64::max)
}

/// RMS over the points of the image error `‖(X, Y) − (X̃, Ỹ)‖`, pixels.
fn rms_image_error(estimate: &[f64], truth: &[f64]) -> f64 {
    let (sum, n) = estimate
        .chunks_exact(3)
        .zip(truth.chunks_exact(3))
        .fold((0.0, 0), |(s, n), (e, t)| {
            (s + (e[0] - t[0]).powi(2) + (e[1] - t[1]).powi(2), n + 1)
        });
    (sum / n as f64).sqrt()
}

/// Runs the filter with an image at every step up to `BLACKOUT`, from noisy `X, Y` and every
/// depth `depth_factor` times the truth; returns the filter and the first step from which
/// the largest relative depth error stays below 2 % (if any).
fn track(
    truth: &Truth,
    noise: NoiseModel,
    config: EkfConfig,
    depth_factor: f64,
    seed: u64,
) -> (Ekf, Option<usize>) {
    let mut rng = Rng::new(seed);
    let mut ekf = filter(truth, noise, config);
    let mut start = noisy_frame(&truth.states[0], noise.features_px, &mut rng);
    for p in start.chunks_exact_mut(3) {
        p[2] *= depth_factor;
    }
    ekf.initialize(0.0, &start, &truth.configurations[0])
        .unwrap();
    let mut converged = None;
    for k in 0..BLACKOUT {
        let u = noisy_inputs(&truth.inputs[k], noise.inputs_rel, &mut rng);
        ekf.predict(&u, truth.scenario.period).unwrap();
        let frame = noisy_frame(&truth.states[k + 1], noise.features_px, &mut rng);
        ekf.update(&frame, None).unwrap();
        if max_depth_error(ekf.state(), &truth.states[k + 1]) < 0.02 {
            converged.get_or_insert(k + 1);
        } else {
            converged = None;
        }
    }
    (ekf, converged)
}

#[test]
fn depth_wrong_by_half_converges_before_the_blackout() {
    let truth = paper_truth(BLACKOUT);
    let seeds: u64 = if cfg!(debug_assertions) { 10 } else { 50 };
    for factor in [1.5, 0.5] {
        let mut steps = Vec::new();
        let mut worst_final = 0.0f64;
        for seed in 0..seeds {
            let (ekf, converged) = track(&truth, NOISE, EkfConfig::default(), factor, seed);
            steps.extend(converged);
            let error = max_depth_error(ekf.state(), &truth.states[BLACKOUT]);
            worst_final = worst_final.max(error);
            // The filter knows it: its depth standard deviations shrank from 50 % to about
            // 1 %, and every depth error is within 3.5 of them.
            for (i, (e, t)) in ekf
                .state()
                .chunks_exact(3)
                .zip(truth.states[BLACKOUT].chunks_exact(3))
                .enumerate()
            {
                let sigma = ekf.std_dev(3 * i + 2).unwrap();
                assert!(
                    sigma < 0.02 * t[2],
                    "seed {seed}, point {i}: depth sigma {sigma} m"
                );
                assert!(
                    (e[2] - t[2]).abs() < 3.5 * sigma,
                    "seed {seed}, point {i}: depth error {} m, sigma {sigma} m",
                    e[2] - t[2]
                );
            }
        }
        steps.sort_unstable();
        let median = steps.get(steps.len() / 2).copied().unwrap_or(BLACKOUT);
        let latest = steps.last().copied().unwrap_or(BLACKOUT);
        // The same filter with its depth covariance in z instead of 1/z, for the record.
        let direct = EkfConfig {
            inverse_depth: false,
            ..EkfConfig::default()
        };
        let (ekf, converged) = track(&truth, NOISE, direct, factor, 1);
        println!(
            "depth x{factor}: in {} of {seeds} runs the largest relative depth error stays below \
             2 % before the blackout, from step {median} (t = {:.2} s) in the median run, step \
             {latest} at the latest; at most {:.2} % at step {BLACKOUT}. In z coordinates (seed \
             1): below 2 % from {converged:?}, {:.2} % at step {BLACKOUT}",
            steps.len(),
            median as f64 * truth.scenario.period,
            100.0 * worst_final,
            100.0 * max_depth_error(ekf.state(), &truth.states[BLACKOUT]),
        );
        // The filter's own 1-sigma is about 0.9 % per depth at the blackout, so the 2 % bound
        // on the largest of 10 errors is about 2.2 sigma: most, not all, runs reach it.
        assert!(
            steps.len() as f64 >= 0.8 * seeds as f64,
            "only {} of {seeds} runs converged",
            steps.len()
        );
        assert!(
            worst_final < 0.03,
            "largest final depth error {worst_final}"
        );
    }
}

fn percentile(values: &mut [f64], p: f64) -> f64 {
    values.sort_by(f64::total_cmp);
    let rank = ((p * values.len() as f64).ceil() as usize).clamp(1, values.len());
    values[rank - 1]
}

/// Seeds of the blackout comparison: enough that its 95th percentile is not the largest
/// error of a few runs (with 12 it would be the worst run alone).
#[cfg(debug_assertions)]
const SEEDS: u64 = 40;
#[cfg(not(debug_assertions))]
const SEEDS: u64 = 100;

#[test]
fn filter_beats_the_plain_scheme_from_one_noisy_frame_over_a_blackout() {
    let truth = paper_truth(BLACKOUT + HORIZON);
    let noise = NoiseModel {
        depth_rel: Some(0.05),
        ..NOISE
    };
    let s = &truth.scenario;
    let plain_estimator = || {
        vislink_core::Estimator::new(
            Box::new(s.points()),
            Box::new(s.robot.kinematics.clone()),
            schemes::by_name("rk4").unwrap(),
            vislink_core::EstimatorConfig {
                substeps: s.substeps,
                twist_mode: s.twist_mode,
            },
        )
        .unwrap()
    };
    // Errors over the blackout, per seed: the filter; the plain scheme run from t = 0 as in
    // the paper (re-anchored to every noisy frame, depth integrated from the true start
    // depth); the plain scheme started at the blackout from the last noisy frame and the
    // *exact* depths (the most generous baseline).
    let mut errors = [Vec::new(), Vec::new(), Vec::new()];
    let mut at_start = [0.0; 3];
    for seed in 0..SEEDS {
        let mut rng = Rng::new(1000 + seed);
        let mut ekf = filter(&truth, noise, EkfConfig::default());
        let mut plain = plain_estimator();
        let start = noisy_frame(&truth.states[0], noise.features_px, &mut rng);
        ekf.initialize(0.0, &start, &truth.configurations[0])
            .unwrap();
        plain
            .initialize(0.0, &start, &truth.configurations[0])
            .unwrap();
        let mut frame = start;
        for k in 0..BLACKOUT {
            let u = noisy_inputs(&truth.inputs[k], noise.inputs_rel, &mut rng);
            ekf.predict(&u, s.period).unwrap();
            plain.predict(&u, s.period).unwrap();
            frame = noisy_frame(&truth.states[k + 1], noise.features_px, &mut rng);
            ekf.update(&frame, None).unwrap();
            plain.measure(&frame).unwrap();
        }
        let mut generous = plain_estimator();
        let mut exact_depth = frame;
        for (p, t) in exact_depth
            .chunks_exact_mut(3)
            .zip(truth.states[BLACKOUT].chunks_exact(3))
        {
            p[2] = t[2];
        }
        generous
            .initialize(0.0, &exact_depth, &truth.configurations[BLACKOUT])
            .unwrap();
        at_start[0] += rms_image_error(ekf.state(), &truth.states[BLACKOUT]) / SEEDS as f64;
        at_start[1] += rms_image_error(plain.state(), &truth.states[BLACKOUT]) / SEEDS as f64;
        at_start[2] = at_start[1];
        let mut e = [0.0; 3];
        for k in BLACKOUT..BLACKOUT + HORIZON {
            let u = noisy_inputs(&truth.inputs[k], noise.inputs_rel, &mut rng);
            ekf.predict(&u, s.period).unwrap();
            plain.predict(&u, s.period).unwrap();
            generous.predict(&u, s.period).unwrap();
            let exact = &truth.states[k + 1];
            e[0] += rms_image_error(ekf.state(), exact) / HORIZON as f64;
            e[1] += rms_image_error(plain.state(), exact) / HORIZON as f64;
            e[2] += rms_image_error(generous.state(), exact) / HORIZON as f64;
        }
        for (list, e) in errors.iter_mut().zip(e) {
            list.push(e);
        }
    }
    let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len() as f64;
    let means = errors.each_ref().map(|v| mean(v));
    let p95 = errors.map(|mut v| percentile(&mut v, 0.95));
    println!(
        "blackout of {HORIZON} periods after step {BLACKOUT}, {SEEDS} seeds, 0.5 px / 2 %, \
         mean over the blackout of the RMS image error (px):\n\
         | method | mean | 95th percentile | at the blackout's start (mean) |\n\
         | ekf | {:.3} | {:.3} | {:.3} |\n\
         | rk4, re-anchored to every noisy frame | {:.3} | {:.3} | {:.3} |\n\
         | rk4 from the last noisy frame, exact depth | {:.3} | {:.3} | {:.3} |",
        means[0], p95[0], at_start[0], means[1], p95[1], at_start[1], means[2], p95[2], at_start[2]
    );
    assert!(means[0] < means[1], "mean: filter {means:?}");
    assert!(p95[0] < p95[1], "95th percentile: filter {p95:?}");
    assert!(means[0] < means[2], "mean: filter {means:?}");
}

/// The gate of the fault tests: a 2-dof false-alarm probability of `1e-6` per point and
/// image (27.6), so that the 10 points × 50 images × 100 runs of the clean test expect 0.05
/// false alarms; the 99.9 % gate (13.8) would expect 50 there.
fn fault_config() -> EkfConfig {
    EkfConfig {
        gate: chi_square_2dof(1e-6),
        ..EkfConfig::default()
    }
}

#[test]
fn a_swapped_point_is_flagged_within_one_period_and_clean_runs_raise_no_alarm() {
    let truth = paper_truth(BLACKOUT);
    let s = &truth.scenario;
    let noise = NoiseModel {
        depth_rel: Some(0.05),
        ..NOISE
    };
    let runs = SEEDS;
    let (mut false_alarms, mut at_default_gate, mut largest) = (0, 0, 0.0f64);
    let fault_step = 30;
    for seed in 0..runs {
        let mut rng = Rng::new(7000 + seed);
        let mut ekf = filter(&truth, noise, fault_config());
        let start = noisy_frame(&truth.states[0], noise.features_px, &mut rng);
        ekf.initialize(0.0, &start, &truth.configurations[0])
            .unwrap();
        for k in 0..BLACKOUT {
            let u = noisy_inputs(&truth.inputs[k], noise.inputs_rel, &mut rng);
            ekf.predict(&u, s.period).unwrap();
            let mut frame = noisy_frame(&truth.states[k + 1], noise.features_px, &mut rng);
            let faulty = seed % 2 == 0 && k + 1 == fault_step;
            if faulty {
                // Point 0's measurement swapped with point 5's (a data-association fault).
                for c in 0..2 {
                    frame.swap(c, 15 + c);
                }
            }
            // A glitch: point 3's X jumps by 6 px for one image (the gate of 27.6 with an
            // innovation variance near 0.4 px² flags jumps above about 3.3 px).
            let glitch = seed % 4 == 1 && k + 1 == fault_step + 5;
            if glitch {
                frame[9] += 6.0;
            }
            let before: Vec<f64> = ekf.state().to_vec();
            let report = ekf.update(&frame, None).unwrap();
            if glitch {
                assert!(
                    report.fault && report.flagged == 1,
                    "seed {seed}: glitch missed"
                );
                assert_eq!(report.first_flagged, Some(3));
            } else if faulty {
                assert!(report.fault, "seed {seed}: the swap was not flagged");
                assert_eq!(report.flagged, 2, "seed {seed}: {:?}", ekf.group_nis());
                assert!(ekf.group_flagged()[0] && ekf.group_flagged()[5]);
                assert_eq!(ekf.group_components(5), Some(&[15, 16][..]));
                assert_eq!(ekf.group_count(), 10);
                assert_eq!(ekf.group_components(10), None);
                assert_eq!(report.first_flagged, Some(0));
                // Flagged points are not fused: they move only through their correlation
                // with the fused points, and stay far from the swapped measurement.
                for i in [0, 5] {
                    let moved =
                        rms_image_error(&ekf.state()[3 * i..3 * i + 3], &before[3 * i..3 * i + 3]);
                    let error = rms_image_error(
                        &ekf.state()[3 * i..3 * i + 3],
                        &truth.states[k + 1][3 * i..3 * i + 3],
                    );
                    assert!(
                        moved < 1.0 && error < 2.0,
                        "seed {seed}, point {i}: moved {moved} px, error {error} px"
                    );
                }
                assert_eq!(report.dof, 16);
            } else {
                false_alarms += usize::from(report.fault);
                largest = ekf.group_nis().iter().copied().fold(largest, f64::max);
                at_default_gate += ekf
                    .group_nis()
                    .iter()
                    .filter(|&&d| d > EkfConfig::default().gate)
                    .count();
            }
        }
    }
    println!(
        "{runs} runs: {false_alarms} false alarms at gate {:.2}; largest clean point NIS {largest:.2}; \
         {at_default_gate} clean point tests over the 99.9 % gate (13.82)",
        fault_config().gate
    );
    assert_eq!(false_alarms, 0);
}

#[test]
fn predict_and_update_allocate_nothing_after_construction() {
    let truth = paper_truth(3);
    let mut ekf = filter(&truth, NOISE, EkfConfig::default());
    let s = &truth.scenario;
    let mask = vec![true; truth.states[0].len()];
    let (count, result) = count_allocations(|| {
        ekf.initialize(0.0, &truth.states[0], &truth.configurations[0])?;
        for k in 0..3 {
            ekf.predict(&truth.inputs[k], s.period)?;
            ekf.update(&truth.states[k + 1], Some(&mask))?;
        }
        Ok::<(), FilterError>(())
    });
    result.unwrap();
    assert_eq!(count, 0, "{count} allocations in initialize/predict/update");
}

#[test]
fn covariance_grows_through_a_blackout_and_shrinks_with_images() {
    let truth = paper_truth(BLACKOUT + HORIZON);
    let s = &truth.scenario;
    let mut ekf = filter(&truth, NOISE, EkfConfig::default());
    ekf.initialize(0.0, &truth.states[0], &truth.configurations[0])
        .unwrap();
    for k in 0..BLACKOUT {
        ekf.predict(&truth.inputs[k], s.period).unwrap();
        let predicted = ekf.covariance_trace();
        ekf.update(&truth.states[k + 1], None).unwrap();
        assert!(
            ekf.covariance_trace() < predicted,
            "step {k}: an image did not shrink the covariance"
        );
    }
    let mut previous = ekf.covariance_trace();
    let sigma_x0 = ekf.std_dev(0).unwrap();
    for k in BLACKOUT..BLACKOUT + HORIZON {
        ekf.predict(&truth.inputs[k], s.period).unwrap();
        let trace = ekf.covariance_trace();
        assert!(trace > previous, "step {k}: trace {trace} after {previous}");
        previous = trace;
    }
    assert!(ekf.std_dev(0).unwrap() > sigma_x0);
    // A partial image (point 0 only) shrinks point 0's variance.
    let mut mask = vec![false; truth.states[0].len()];
    mask[0] = true;
    mask[1] = true;
    let before = ekf.std_dev(0).unwrap();
    let report = ekf
        .update(&truth.states[BLACKOUT + HORIZON], Some(&mask))
        .unwrap();
    assert_eq!(report.dof, 2);
    assert!(ekf.std_dev(0).unwrap() < before);
}

#[test]
fn bad_noise_settings_and_measurements_get_typed_errors() {
    let truth = paper_truth(1);
    let s = &truth.scenario;
    let bad = NoiseModel {
        features_px: -0.5,
        ..NOISE
    };
    assert!(matches!(
        bad.validate(),
        Err(FilterError::InvalidNoise {
            what: "features_px",
            ..
        })
    ));
    let nan_depth = NoiseModel {
        depth_rel: Some(f64::NAN),
        ..NOISE
    };
    assert!(matches!(
        Ekf::new(
            Box::new(s.points()),
            Box::new(s.robot.kinematics.clone()),
            schemes::by_name("rk4").unwrap(),
            EkfConfig::default(),
            nan_depth
        ),
        Err(FilterError::InvalidNoise {
            what: "depth_rel",
            ..
        })
    ));
    let gate = EkfConfig {
        gate: 0.0,
        ..EkfConfig::default()
    };
    assert!(matches!(
        Ekf::new(
            Box::new(Points::new(s.world.camera, 2)),
            Box::new(s.robot.kinematics.clone()),
            schemes::by_name("euler").unwrap(),
            gate,
            NOISE
        ),
        Err(FilterError::InvalidSetting { what: "gate", .. })
    ));
    let mut ekf = filter(&truth, NOISE, EkfConfig::default());
    assert!(matches!(
        ekf.predict(&truth.inputs[0], s.period),
        Err(FilterError::Core(CoreError::NotInitialized))
    ));
    let n = truth.states[0].len();
    let mut p = vec![0.0; n * n];
    assert!(matches!(
        ekf.set_covariance(&p),
        Err(FilterError::Core(CoreError::NotInitialized))
    ));
    ekf.initialize(0.0, &truth.states[0], &truth.configurations[0])
        .unwrap();
    p[n + 2] = 1.0; // P[1, 2] without P[2, 1]
    assert!(matches!(
        ekf.set_covariance(&p),
        Err(FilterError::InvalidCovariance {
            row: 1,
            column: 2,
            ..
        })
    ));
    p[2 * n + 1] = 1.0;
    p[4 * n + 4] = -1.0;
    assert!(matches!(
        ekf.set_covariance(&p),
        Err(FilterError::InvalidCovariance {
            row: 4,
            column: 4,
            ..
        })
    ));
    assert!(ekf.std_dev(n).is_none());
    ekf.initialize(0.0, &truth.states[0], &truth.configurations[0])
        .unwrap();
    let mut frame = truth.states[0].clone();
    assert!(matches!(
        ekf.update(&frame[1..], None),
        Err(FilterError::Core(CoreError::DimensionMismatch { .. }))
    ));
    frame[4] = f64::NAN;
    assert!(matches!(
        ekf.update(&frame, None),
        Err(FilterError::Core(CoreError::NonFinite { index: 4, .. }))
    ));
    // Zero noise everywhere: the innovation covariance is singular.
    let exact = NoiseModel {
        features_px: 0.0,
        inputs_rel: 0.0,
        depth_rel: None,
    };
    let mut ekf = filter(&truth, exact, EkfConfig::default());
    ekf.initialize(0.0, &truth.states[0], &truth.configurations[0])
        .unwrap();
    assert!(matches!(
        ekf.update(&truth.states[0], None),
        Err(FilterError::SingularInnovation { component: 0, .. })
    ));
    assert_eq!(s.robot.kinematics.input_dim(), 3);
}

/// The covariance transition is the derivative of the prediction: from `P = ε² e_j e_jᵀ` and
/// no input noise, one period gives `P = ε² φ φᵀ` with `φ = Φ e_j`, and `φ` must match central
/// finite differences of the predicted mean (the scheme's flow) in `ψ_j`.
#[test]
fn the_covariance_transition_is_the_derivative_of_the_prediction() {
    let truth = paper_truth(30);
    let s = &truth.scenario;
    let exact = NoiseModel {
        features_px: 0.5,
        inputs_rel: 0.0,
        depth_rel: None,
    };
    let n = truth.states[0].len();
    for (inverse_depth, k) in [(true, 0), (true, 25), (false, 25)] {
        let config = EkfConfig {
            input_floor: 0.0,
            inverse_depth,
            ..EkfConfig::default()
        };
        let (x0, q0, u) = (&truth.states[k], &truth.configurations[k], &truth.inputs[k]);
        for j in [0, 1, 2, 13, 14] {
            let predict = |delta: f64| {
                let mut ekf = filter(&truth, exact, config);
                let mut x = x0.clone();
                x[j] += delta;
                ekf.initialize(0.0, &x, q0).unwrap();
                let mut p = vec![0.0; n * n];
                p[j * n + j] = 1.0;
                ekf.set_covariance(&p).unwrap();
                ekf.predict(u, s.period).unwrap();
                (ekf.state().to_vec(), ekf.covariance().to_vec())
            };
            let step = 1e-4 * x0[j].abs().max(1.0);
            let (plus, minus) = (predict(step).0, predict(-step).0);
            let fd: Vec<f64> = plus
                .iter()
                .zip(&minus)
                .map(|(a, b)| (a - b) / (2.0 * step))
                .collect();
            let (_, p) = predict(0.0);
            let scale = fd.iter().fold(0.0f64, |m, v| m.max(v.abs()));
            for a in 0..n {
                for b in 0..n {
                    let err = (p[a * n + b] - fd[a] * fd[b]).abs();
                    assert!(
                        err < 1e-4 * scale * scale,
                        "step {k}, component {j}: P[{a},{b}] = {} vs {}",
                        p[a * n + b],
                        fd[a] * fd[b]
                    );
                }
            }
        }
    }
}
