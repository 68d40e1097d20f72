//! The paper's experiment end to end (its §3.2–3.3): the closed loop on the bundled
//! scenarios, the controller against exact geometry, the baselines without reconstruction,
//! the slow camera, and the command line's outputs.

use std::sync::OnceLock;
use vislink::registry::schemes;
use vislink::{Camera, Kinematics, Points, SuperScout};
use vislink_sim::SimError;
use vislink_sim::controller::{Ibvs, Saturation};
use vislink_sim::scenario::{Baseline, Scenario};
use vislink_sim::simulate::{self, Method, Outcome, Run};

type Runs = Vec<(Method, Result<Run, SimError>)>;

/// The bundled default scenario, simulated once for the whole test binary.
fn paper() -> &'static (Scenario, Runs) {
    static PAPER: OnceLock<(Scenario, Runs)> = OnceLock::new();
    PAPER.get_or_init(|| {
        let scenario = Scenario::bundled("paper").unwrap();
        let runs = simulate::run_all(&scenario, &mut |_, _| {});
        (scenario, runs)
    })
}

fn slow_camera() -> &'static (Scenario, Runs) {
    static SLOW: OnceLock<(Scenario, Runs)> = OnceLock::new();
    SLOW.get_or_init(|| {
        let mut scenario = Scenario::bundled("slow-camera").unwrap();
        scenario.schemes = vec!["rk4".into(), "exact".into()];
        let runs = simulate::run_all(&scenario, &mut |_, _| {});
        (scenario, runs)
    })
}

fn find<'a>(runs: &'a Runs, name: &str) -> &'a Run {
    runs.iter()
        .find(|(m, _)| m.name() == name)
        .and_then(|(_, r)| r.as_ref().ok())
        .unwrap_or_else(|| panic!("no completed run `{name}`"))
}

#[test]
fn the_task_converges_despite_the_failure_for_every_built_scheme() {
    let (scenario, runs) = paper();
    assert_eq!(scenario.failure.first_loss(scenario.steps), Some(50));
    let mut built = 0;
    for (method, result) in runs {
        let Method::Scheme(name) = method else {
            continue;
        };
        match result {
            Ok(run) => {
                built += 1;
                let m = &run.metrics;
                println!(
                    "{name}: s std {:.3e} max {:.3e} px, z std {:.3e} max {:.3e} mm, final {:.3e} px",
                    m.s_std_px, m.s_max_px, m.z_std_mm, m.z_max_mm, m.final_error_px
                );
                assert_eq!(run.outcome, Outcome::Converged, "{name}: {}", m.outcome);
                assert!(m.converged && m.final_error_px <= scenario.tolerance_px);
                assert!(m.final_error_px < m.initial_error_px / 100.0);
                // The failure window is the whole run from step 50 on.
                assert_eq!(m.window_steps, scenario.steps + 1 - 50);
                assert_eq!(run.trace.len(), scenario.steps + 1);
            }
            Err(e) => panic!("{name}: {e}"),
        }
    }
    // Every table scheme is built and ran.
    assert_eq!(scenario.schemes, schemes::NAMES);
    assert_eq!(built, schemes::NAMES.len(), "every scheme ran");
}

#[test]
fn the_exact_solver_reconstructs_to_machine_precision() {
    let (_, runs) = paper();
    let exact = &find(runs, "exact").metrics;
    assert!(exact.s_max_px < 1e-9, "{:e} px", exact.s_max_px);
    assert!(exact.z_max_mm < 1e-9, "{:e} mm", exact.z_max_mm);
    // The run is indistinguishable from the one where the camera never failed.
    assert!(exact.deviation_px < 1e-9, "{:e} px", exact.deviation_px);
    // First-order schemes are visibly worse, and the table tells them apart.
    for name in ["euler", "held-twist"] {
        let m = &find(runs, name).metrics;
        assert!(
            m.s_max_px > 1e3 * exact.s_max_px.max(1e-12),
            "{name}: {:e}",
            m.s_max_px
        );
    }
}

#[test]
fn the_failure_happens_while_the_robot_still_moves() {
    let (scenario, runs) = paper();
    let run = find(runs, "exact");
    let (x, y) = (
        run.trace.series("x").unwrap(),
        run.trace.series("y").unwrap(),
    );
    let v = run.trace.series("v").unwrap();
    let path = |from: usize, to: usize| -> f64 {
        (from..to)
            .map(|k| ((x[k + 1] - x[k]).powi(2) + (y[k + 1] - y[k]).powi(2)).sqrt())
            .sum()
    };
    let before = path(0, 50);
    let after = path(50, scenario.steps);
    println!(
        "path before the failure {before:.3} m, after {after:.3} m, v(50) = {}",
        v[50]
    );
    assert!(after > 1.0 && after > before / 2.0);
    assert!(v[50].abs() > 0.3, "v = {} m/s at the failure", v[50]);
    let task = run.trace.series("task_error_px").unwrap();
    assert!(
        task[50] > 0.5 * task[0],
        "most of the task remains after the failure"
    );
}

#[test]
fn without_reconstruction_the_task_fails() {
    let (scenario, runs) = paper();
    let hold = find(runs, "hold");
    let stop = find(runs, "stop");
    println!(
        "hold: {}; stop: {}",
        hold.metrics.outcome, stop.metrics.outcome
    );
    for run in [hold, stop] {
        assert_ne!(run.outcome, Outcome::Converged, "{}", run.metrics.outcome);
        assert!(!run.metrics.converged);
        assert!(run.metrics.final_error_px > 10.0 * scenario.tolerance_px);
    }
    // Driving on the last features takes the landmark out of the image.
    assert!(
        matches!(hold.outcome, Outcome::LeftView(_)),
        "{}",
        hold.metrics.outcome
    );
    // Stopping freezes the robot where the image was lost.
    let v = stop.trace.series("v").unwrap();
    assert!(v[50..scenario.steps].iter().all(|&v| v == 0.0));
}

#[test]
fn with_a_slow_camera_reconstruction_refreshes_the_control_between_frames() {
    let (scenario, runs) = slow_camera();
    let rk4 = find(runs, "rk4");
    let hold = find(runs, "hold");
    let image = rk4.trace.series("image").unwrap();
    let sigma = rk4.trace.series("sigma").unwrap();
    // One frame every 4 periods; between frames the controller runs on reconstruction.
    for k in 0..=scenario.steps {
        assert_eq!(image[k] == 1.0, k % 4 == 0, "step {k}");
        assert_eq!(sigma[k], if k % 4 == 0 { 0.0 } else { 1.0 }, "step {k}");
    }
    let (r, h) = (&rk4.metrics, &hold.metrics);
    println!(
        "rk4: s max {:.3e} px, deviation {:.3e} px, final {:.3e}; hold: s max {:.3e} px, deviation {:.3e} px, final {:.3e}",
        r.s_max_px, r.deviation_px, r.final_error_px, h.s_max_px, h.deviation_px, h.final_error_px
    );
    assert_eq!(rk4.outcome, Outcome::Converged);
    // The features the controller uses between frames are the true ones (to rounding),
    // while the held frame is pixels off.
    assert!(r.s_max_px < 1e-6 && h.s_max_px > 1.0);
    // So the task follows the full-rate camera's trajectory, and holding does not.
    assert!(r.deviation_px < 1e-6, "{:e}", r.deviation_px);
    assert!(h.deviation_px > 1e6 * r.deviation_px);
}

#[test]
fn every_bundled_scenario_loads_and_its_reconstructions_converge() {
    for (name, _) in vislink_sim::scenario::BUNDLED {
        let mut scenario = Scenario::bundled(name).unwrap();
        // A noisy scenario's task is run on the filter (tests/noise.rs has the rest).
        let scheme = if scenario.noise.is_some() {
            "ekf"
        } else {
            "exact"
        };
        scenario.schemes = vec![scheme.into()];
        scenario.baselines = vec![Baseline::Stop];
        let runs = simulate::run_all(&scenario, &mut |_, _| {});
        let exact = find(&runs, scheme);
        assert_eq!(
            exact.outcome,
            Outcome::Converged,
            "{name}: {}",
            exact.metrics.outcome
        );
        if scenario.noise.is_none() {
            assert!(exact.metrics.s_max_px < 1e-9, "{name}");
        }
        // Without noise, stopping at the loss ends farther from the target. With noise both
        // tasks can end within the image noise of it, so one seed's comparison says nothing
        // (tests/noise.rs compares the methods over 100 seeds).
        if scenario.noise.is_none() && scenario.failure.first_loss(scenario.steps).is_some() {
            let stop = find(&runs, "stop");
            assert!(
                stop.metrics.final_error_px > exact.metrics.final_error_px,
                "{name}"
            );
        }
    }
}

/// The controller against geometry: along the robot's exact motion under the inputs of
/// eq. (8.1), the task `e = C (s − s*)` of the exactly reprojected landmarks obeys
/// `ė = −λ e` at `t_k` (central finite differences, math §8).
#[test]
fn the_controller_imposes_an_exponential_decrease_of_the_task() {
    let scenario = Scenario::bundled("paper").unwrap();
    let mut controller = scenario.controller().unwrap();
    let robot = scenario.robot.kinematics.as_ref();
    let n = scenario.world.landmarks.len();
    for q in [
        [0.0, 0.0, 0.0, 0.22],
        [1.0, 0.4, 0.3, -0.2],
        [2.5, 0.9, 0.1, -0.05],
    ] {
        let mut s = vec![0.0; 3 * n];
        scenario.world.observe(robot, &q, 0.0, &mut s).unwrap();
        let mut q_dot = [0.0; 3];
        controller.inputs(&s, robot, &q, &mut q_dot).unwrap();
        let mut e = [0.0; 3];
        controller.task(&s, &mut e);
        let task_at = |dt: f64| {
            let mut moved = [0.0; 4];
            robot.advance(&q, &q_dot, dt, &mut moved).unwrap();
            let mut s = vec![0.0; 3 * n];
            scenario.world.observe(robot, &moved, 0.0, &mut s).unwrap();
            let mut e = [0.0; 3];
            controller.task(&s, &mut e);
            e
        };
        let delta = 1e-5;
        let (plus, minus) = (task_at(delta), task_at(-delta));
        for i in 0..3 {
            let rate = (plus[i] - minus[i]) / (2.0 * delta);
            let expected = -controller.lambda() * e[i];
            assert!(
                (rate - expected).abs() <= 1e-6 * (1.0 + expected.abs()),
                "q = {q:?}, component {i}: de/dt = {rate}, -lambda e = {expected}"
            );
        }
    }
}

#[test]
fn a_rank_deficient_goal_view_is_a_typed_error() {
    // Points on the optical axis's vertical line, all at the same depth: the Vx and Ωy
    // columns of L_r are proportional (rank 2), so C L_r J_r cannot be inverted.
    let points = Points::new(Camera::new(800.0).unwrap(), 3);
    let goal = [0.0, -50.0, 2.0, 0.0, 0.0, 2.0, 0.0, 50.0, 2.0];
    let robot = SuperScout::new(0.1, 0.05, 0.0, 0.5).unwrap();
    let err = Ibvs::new(points, &goal, 0.5, robot.twist_components(), 3).unwrap_err();
    assert!(matches!(err, SimError::IllConditioned { .. }), "{err}");
    assert!(err.to_string().contains("condition number"), "{err}");
    // A state with a depth behind the camera is refused, not inverted.
    let points = Points::new(Camera::new(800.0).unwrap(), 2);
    let good = [-100.0, 20.0, 2.0, 100.0, -20.0, 2.5];
    let mut c = Ibvs::new(points, &good, 0.5, robot.twist_components(), 3).unwrap();
    let mut u = [0.0; 3];
    let bad = [-100.0, 20.0, -2.0, 100.0, -20.0, 2.5];
    assert!(c.inputs(&bad, &robot, &[0.0; 4], &mut u).is_err());
    let nan = [f64::NAN, 20.0, 2.0, 100.0, -20.0, 2.5];
    assert!(c.inputs(&nan, &robot, &[0.0; 4], &mut u).is_err());
    // The zero error gives zero inputs.
    c.inputs(&good, &robot, &[0.0, 0.0, 0.0, 0.3], &mut u)
        .unwrap();
    assert!(u.iter().all(|v| v.abs() < 1e-12), "{u:?}");
    assert_eq!(robot.input_dim(), 3);
}

#[test]
fn saturation_keeps_the_direction_of_the_inputs() {
    let limits = Saturation {
        limits: vec![1.0, 0.5, 0.6],
    };
    let mut q = [2.0, 0.2, -0.3];
    assert!(limits.apply(&mut q));
    assert!((q[0] - 1.0).abs() < 1e-15 && (q[1] - 0.1).abs() < 1e-15);
    let mut q = [0.5, 0.1, 0.1];
    assert!(!limits.apply(&mut q));
    assert_eq!(q, [0.5, 0.1, 0.1]);
    // The bundled scenario saturates at the start, as a real robot would.
    let (scenario, runs) = paper();
    let exact = &find(runs, "exact").metrics;
    assert!(exact.saturated_steps > 0);
    for (m, l) in exact.max_inputs.iter().zip(&scenario.saturation.limits) {
        assert!(*m <= l + 1e-12, "{m} over {l}");
    }
}

fn temp_dir(tag: &str) -> std::path::PathBuf {
    let dir = std::env::temp_dir().join(format!("vislink-test-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    dir
}

#[test]
fn the_command_line_prints_the_table_and_writes_summary_traces_and_plots() {
    let dir = temp_dir("out");
    let args: Vec<String> = ["simulate", "--bundled", "four-points", "--out"]
        .iter()
        .map(|s| s.to_string())
        .chain([dir.display().to_string()])
        .collect();
    let mut out = Vec::new();
    vislink_cli::run(&args, &mut out).unwrap();
    let table = String::from_utf8(out).unwrap();
    println!("{table}");
    for name in schemes::NAMES {
        assert!(table.contains(&format!("| {name} |")), "row {name}");
    }
    assert!(table.contains("| hold (no reconstruction) |"));
    assert!(table.contains("| stop (no reconstruction) |"));
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).unwrap()).unwrap();
    let objects = summary.as_array().unwrap();
    assert_eq!(objects.len(), schemes::NAMES.len() + 2);
    let exact = objects.iter().find(|o| o["scheme"] == "exact").unwrap();
    for key in [
        "s_std_px",
        "s_max_px",
        "z_std_mm",
        "z_max_mm",
        "final_error_px",
        "converged",
    ] {
        assert!(!exact[key].is_null(), "summary key {key}");
    }
    assert_eq!(exact["converged"], true);
    let csv = std::fs::read_to_string(dir.join("trace-exact.csv")).unwrap();
    let header = csv.lines().next().unwrap();
    assert!(header.starts_with("t,step,image,sigma"));
    assert!(header.contains("X4_est"));
    assert_eq!(csv.lines().count(), 402);
    for plot in [
        "path.svg",
        "task-error.svg",
        "reconstruction-error.svg",
        "features-exact.svg",
    ] {
        let svg = std::fs::read_to_string(dir.join(plot)).unwrap();
        assert!(svg.contains("<svg") && svg.contains("<text"), "{plot}");
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn the_command_line_refuses_bad_arguments() {
    let run = |args: &[&str]| {
        let args: Vec<String> = args.iter().map(|s| s.to_string()).collect();
        vislink_cli::run(&args, &mut Vec::new())
    };
    let err = run(&["--baseline", "pray"]).unwrap_err().to_string();
    assert!(err.contains("unknown baseline `pray`"), "{err}");
    let err = run(&["simulate", "--frobnicate"]).unwrap_err().to_string();
    assert!(err.contains("--frobnicate"), "{err}");
    let err = run(&["simulate", "no/such/file.toml"])
        .unwrap_err()
        .to_string();
    assert!(err.contains("no/such/file.toml"), "{err}");
    let err = run(&["--bundled", "nope"]).unwrap_err().to_string();
    assert!(err.contains("nope") && err.contains("paper"), "{err}");
}

#[test]
fn the_controller_and_the_truth_allocate_nothing_per_period() {
    use crate::support::alloc_counter::count_allocations;
    let scenario = Scenario::bundled("paper").unwrap();
    let mut controller = scenario.controller().unwrap();
    let robot = scenario.robot.kinematics.as_ref();
    let mut s = vec![0.0; 3 * scenario.world.landmarks.len()];
    let mut q = scenario.start.to_vec();
    let mut next = vec![0.0; 4];
    let mut u = [0.0; 3];
    let (count, result) = count_allocations(|| {
        for k in 0..20 {
            scenario.world.check_visible(robot, &q, k, 0.0)?;
            scenario.world.observe(robot, &q, 0.0, &mut s)?;
            controller.inputs(&s, robot, &q, &mut u)?;
            scenario.saturation.apply(&mut u);
            robot.advance(&q, &u, scenario.period, &mut next)?;
            std::mem::swap(&mut q, &mut next);
        }
        Ok::<(), SimError>(())
    });
    result.unwrap();
    assert_eq!(count, 0, "{count} allocations");
}

#[test]
fn a_smooth_sigma_blends_measured_and_reconstructed_features_after_a_blackout() {
    let mut scenario = Scenario::bundled("blackout").unwrap();
    scenario.schemes = vec!["euler".into()];
    scenario.baselines.clear();
    scenario.sigma = vislink_sim::controller::Sigma::Ramp { seconds: 0.5 };
    let run = find(&simulate::run_all(&scenario, &mut |_, _| {}), "euler").clone();
    let sigma = run.trace.series("sigma").unwrap();
    let s_error = run.trace.series("s_error_px").unwrap();
    // The image comes back at step 200: σ falls from 1 to 0 over 0.5 s (10 periods).
    assert_eq!(sigma[199], 1.0);
    assert_eq!(sigma[200], 1.0);
    assert!(sigma[201] < 1.0 && sigma[201] > sigma[205] && sigma[205] > sigma[209]);
    assert!(sigma[209] > 0.0 && sigma[210] == 0.0);
    // Meanwhile the estimate is not re-anchored: Euler's drift is still there at step 205,
    // and gone after the first re-anchoring.
    assert!(s_error[205] > 1e-3, "{}", s_error[205]);
    assert!(
        s_error[212] < s_error[205] / 10.0,
        "{} vs {}",
        s_error[212],
        s_error[205]
    );
    assert_eq!(run.outcome, Outcome::Converged, "{}", run.metrics.outcome);
}

#[test]
fn the_command_line_fails_when_a_reconstruction_run_loses_the_landmarks() {
    // A gain far beyond what a 50 ms loop can take: the camera overshoots at once and the
    // target leaves the image in the true world, with or without the camera failure.
    let text = include_str!("../scenarios/paper.toml")
        .replace("lambda = 0.4 ", "lambda = 60.0 ")
        .replace("max_v = 1.0 ", "max_v = 100.0 ")
        .replace("max_omega = 0.6 ", "max_omega = 100.0 ")
        .replace("max_varpi = 0.6 ", "max_varpi = 100.0 ");
    let dir = temp_dir("unstable");
    std::fs::create_dir_all(&dir).unwrap();
    let file = dir.join("unstable.toml");
    std::fs::write(&file, text).unwrap();
    let mut out = Vec::new();
    let err = vislink_cli::run(&[file.display().to_string()], &mut out).unwrap_err();
    let message = err.to_string();
    assert!(
        matches!(err, vislink_cli::CliError::RunsStopped { .. }),
        "{message}"
    );
    assert!(
        message.contains("rk4") && message.contains("out of the image"),
        "{message}"
    );
    // The table was printed all the same.
    assert!(String::from_utf8(out).unwrap().contains("| exact |"));
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn ellipse_targets_are_sampled_on_their_plane_and_ellipse() {
    use nalgebra::{Point3, Vector3};
    use vislink_sim::world::ellipse_points;
    let centre = Point3::new(4.0, -1.0, 0.6);
    let facing = Vector3::new(-0.8, 0.6, 0.0);
    let (a, b) = (0.3, 0.2);
    let points = ellipse_points(centre, facing, (a, b), 12, 0.3).unwrap();
    assert_eq!(points.len(), 12);
    let n = facing.normalize();
    // The horizontal axis of the plane, and the vertical one.
    let u = Vector3::new(-n.y, n.x, 0.0);
    for p in &points {
        let d = p - centre;
        assert!(d.dot(&n).abs() < 1e-15, "on the plane");
        let (x, y) = (d.dot(&u), d.z);
        assert!(
            ((x / a).powi(2) + (y / b).powi(2) - 1.0).abs() < 1e-14,
            "on the ellipse"
        );
    }
    // A target lying flat, or a degenerate one, is refused by name.
    for (facing, axes, count) in [
        (Vector3::new(0.0, 0.0, 1.0), (a, b), 4),
        (Vector3::zeros(), (a, b), 4),
        (facing, (0.0, b), 4),
        (facing, (a, b), 0),
    ] {
        let err = ellipse_points(centre, facing, axes, count, 0.0).unwrap_err();
        assert!(matches!(err, SimError::InvalidTarget(_)), "{err}");
    }
}
