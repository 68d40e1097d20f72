//! The paper's ellipse and moment experiments (its §3.3.1, Tables 2 and 3) in the closed
//! loop: every scheme reconstructs the ellipse (Algorithm 1) or the moments (Algorithm 2)
//! alongside the points; the truth is the exact world's (the image conic of the 3D ellipse,
//! the polygon of the true points); the exact solver is at rounding, RK4 far below Euler;
//! the route "points propagated, ellipse re-fitted" is measured against Algorithm 1's
//! integrated ellipse; bad `[reconstruct]` keys are refused with file and key.

use std::sync::OnceLock;
use vislink::{EllipseQuadric, Kinematics};
use vislink_sim::SimError;
use vislink_sim::failure::FailureSchedule;
use vislink_sim::metrics::{EllipseMetrics, MomentMetrics};
use vislink_sim::reconstruct::{EllipseTarget, FeatureKind};
use vislink_sim::scenario::Scenario;
use vislink_sim::simulate::{self, Method, Outcome, Run};

type Runs = Vec<(Method, Result<Run, SimError>)>;

/// Control instants without image in the tests: the full scenario (image lost from step 50
/// to step 400) takes over a minute in debug mode; a blackout of 20 periods (1 s) from step
/// 10 separates the schemes just as well.
const WINDOW: usize = 20;

/// A bundled feature scenario, shortened to the image lost from step 10 for `WINDOW`
/// instants, without baselines (they reconstruct nothing), simulated once for the whole
/// test binary.
fn shortened(name: &str) -> (Scenario, Runs) {
    let mut scenario = Scenario::bundled(name).unwrap();
    scenario.failure = FailureSchedule::From { step: 10 };
    scenario.steps = 10 + WINDOW - 1;
    scenario.baselines.clear();
    let runs = simulate::run_all(&scenario, &mut |_, _| {});
    (scenario, runs)
}

fn ellipse() -> &'static (Scenario, Runs) {
    static ELLIPSE: OnceLock<(Scenario, Runs)> = OnceLock::new();
    ELLIPSE.get_or_init(|| shortened("ellipse"))
}

fn moments() -> &'static (Scenario, Runs) {
    static MOMENTS: OnceLock<(Scenario, Runs)> = OnceLock::new();
    MOMENTS.get_or_init(|| shortened("moments"))
}

fn completed<'a>(runs: &'a Runs, name: &str) -> &'a Run {
    let run = runs
        .iter()
        .find(|(m, _)| m.name() == name)
        .and_then(|(_, r)| r.as_ref().ok())
        .unwrap_or_else(|| panic!("no completed run `{name}`"));
    assert!(
        matches!(run.outcome, Outcome::Converged | Outcome::NotConverged),
        "{name}: {}",
        run.metrics.outcome
    );
    run
}

fn ellipse_of<'a>(runs: &'a Runs, name: &str) -> &'a EllipseMetrics {
    let m = completed(runs, name).metrics.ellipse.as_ref().unwrap();
    assert_eq!(m.failed, None, "{name}");
    assert_eq!(m.refit_failed, None, "{name}");
    assert_eq!(m.window_steps, WINDOW, "{name}");
    m
}

fn moments_of<'a>(runs: &'a Runs, name: &str) -> &'a MomentMetrics {
    let m = completed(runs, name).metrics.moments.as_ref().unwrap();
    assert_eq!(m.failed, None, "{name}");
    assert_eq!(m.window_steps, WINDOW, "{name}");
    m
}

const SCHEMES: [&str; 6] = ["euler", "rk4", "abm4", "bdf4", "held-twist", "exact"];

#[test]
fn the_bundled_feature_scenarios_are_the_papers_task_with_the_papers_point_counts() {
    let paper = Scenario::bundled("paper").unwrap();
    for (name, kind, points) in [
        ("ellipse", FeatureKind::Ellipse, 25),
        ("moments", FeatureKind::Moments, 15),
    ] {
        let s = Scenario::bundled(name).unwrap();
        let r = s.reconstruct.as_ref().unwrap();
        assert_eq!((r.kind.clone(), r.world.landmarks.len()), (kind, points));
        assert_eq!(
            s.world.landmarks, paper.world.landmarks,
            "{name}: the same task"
        );
        assert_eq!(
            (&s.start, &s.goal, s.steps),
            (&paper.start, &paper.goal, paper.steps)
        );
        assert_eq!(s.schemes, paper.schemes);
    }
    assert!(paper.reconstruct.is_none());
}

/// The truth of Table 2 is the image conic built from the 3D ellipse; the truly projected
/// points lie on it, and the conic fitted through them is the same one.
#[test]
fn the_exact_image_conic_passes_through_the_projected_target_points() {
    let s = Scenario::bundled("ellipse").unwrap();
    let r = s.reconstruct.as_ref().unwrap();
    let f = s.world.camera.focal_px();
    let robot = s.robot.kinematics.as_ref();
    for q in [s.start.clone(), s.goal.clone(), vec![1.0, 0.4, 0.2, 0.05]] {
        let pose = robot.camera_pose(&q).unwrap();
        let conic: EllipseTarget = r.target;
        let conic = conic.image_conic(&pose, f).unwrap();
        let mut state = vec![0.0; 3 * r.world.landmarks.len()];
        r.world.observe(robot, &q, 0.0, &mut state).unwrap();
        let scale = state.iter().step_by(3).fold(0.0f64, |m, x| m.max(x * x));
        for p in state.chunks_exact(3) {
            let residual = conic.residual(p[0], p[1]).abs();
            assert!(residual < 1e-9 * scale, "residual {residual:e} at {q:?}");
        }
        let (fit, _) =
            EllipseQuadric::through_points(state.chunks_exact(3).map(|p| (p[0], p[1])), f, 1e12)
                .unwrap();
        for (a, b) in conic.e.iter().zip(fit.e) {
            assert!((a - b).abs() <= 1e-8 * a.abs().max(1.0), "{a} vs {b}");
        }
    }
}

/// The ellipse's coefficients at the start (the scale of each `E_i`, at least 1).
fn ellipse_scale(scenario: &Scenario) -> [f64; 5] {
    let r = scenario.reconstruct.as_ref().unwrap();
    let pose = scenario
        .robot
        .kinematics
        .camera_pose(&scenario.start)
        .unwrap();
    let e = r
        .target
        .image_conic(&pose, scenario.world.camera.focal_px())
        .unwrap()
        .e;
    e.map(|v| v.abs().max(1.0))
}

#[test]
fn table_2_exact_is_at_rounding_rk4_small_euler_larger() {
    let (scenario, runs) = ellipse();
    let scale = ellipse_scale(scenario);
    for name in SCHEMES {
        let m = ellipse_of(runs, name);
        println!(
            "{name:>10}: integrated E max {:?} eps max {:.3e}; re-fit E max {:?} eps max {:.3e}",
            m.integrated.e_max, m.integrated.eps_max, m.refit.e_max, m.refit.eps_max
        );
    }
    let exact = ellipse_of(runs, "exact");
    for e in [&exact.integrated, &exact.refit] {
        for (i, (error, scale)) in e.e_max.iter().zip(scale).enumerate() {
            assert!(
                *error < 1e-9 * scale,
                "exact E{}: {error:e} (scale {scale:e})",
                i + 1
            );
        }
    }
    // ε_El is px²: relative to the square of the image coordinates (~ 300 px).
    assert!(exact.integrated.eps_max < 1e-9 * 1e5);
    let (euler, rk4) = (ellipse_of(runs, "euler"), ellipse_of(runs, "rk4"));
    // E2 and E4 stay 0 for this symmetric target (axes aligned with the image, centre at the
    // camera's height): their errors are rounding for every scheme, no ordering to check.
    for i in [0, 2, 4] {
        assert!(
            rk4.integrated.e_max[i] < 1e-6 * scale[i],
            "rk4 E{} {:e}",
            i + 1,
            rk4.integrated.e_max[i]
        );
        assert!(
            euler.integrated.e_max[i] > 100.0 * rk4.integrated.e_max[i],
            "E{}: euler {:e} vs rk4 {:e}",
            i + 1,
            euler.integrated.e_max[i],
            rk4.integrated.e_max[i]
        );
    }
    assert!(euler.integrated.eps_max > 100.0 * rk4.integrated.eps_max);
}

/// The paper's discussion predicts that propagating the points and re-fitting the ellipse
/// is more accurate than integrating `E`. Measured: it is, for every numerical scheme, on
/// `E5` (the largest coefficient) and on ε_El (the fitted conic fits the points it is
/// fitted to); `E1`, `E3` are equal within a factor of 2.
#[test]
fn table_2_refitting_the_propagated_points_beats_the_integrated_ellipse() {
    let (scenario, runs) = ellipse();
    let scale = ellipse_scale(scenario);
    for name in ["euler", "rk4", "abm4", "bdf4"] {
        let m = ellipse_of(runs, name);
        println!(
            "{name:>6}: E5 max integrated {:.3e} re-fit {:.3e}; eps max integrated {:.3e} re-fit {:.3e}",
            m.integrated.e_max[4], m.refit.e_max[4], m.integrated.eps_max, m.refit.eps_max
        );
        assert!(m.refit.e_max[4] < m.integrated.e_max[4], "{name} E5");
        assert!(m.refit.eps_max < m.integrated.eps_max, "{name} eps");
        for i in [0, 2] {
            // (or both at rounding)
            assert!(
                m.refit.e_max[i] < 2.0 * m.integrated.e_max[i] + 1e-12 * scale[i],
                "{name} E{}: re-fit {:e} integrated {:e}",
                i + 1,
                m.refit.e_max[i],
                m.integrated.e_max[i]
            );
        }
    }
}

#[test]
fn table_3_exact_is_at_rounding_rk4_small_euler_larger() {
    let (_, runs) = moments();
    for name in SCHEMES {
        let m = moments_of(runs, name).reconstruction;
        println!(
            "{name:>10}: m00 max {:.3e} px², Xg max {:.3e} px, Yg max {:.3e} px",
            m.m00_max, m.xg_max, m.yg_max
        );
    }
    let exact = moments_of(runs, "exact").reconstruction;
    // Areas ~ 1e4 px², centres ~ 1e2 px.
    assert!(exact.m00_max < 1e-9 * 1e4, "{exact:?}");
    assert!(
        exact.xg_max < 1e-9 * 1e2 && exact.yg_max < 1e-9 * 1e2,
        "{exact:?}"
    );
    let euler = moments_of(runs, "euler").reconstruction;
    let rk4 = moments_of(runs, "rk4").reconstruction;
    for (e, r) in [(euler.m00_max, rk4.m00_max), (euler.xg_max, rk4.xg_max)] {
        assert!(r < 1e-4 && e > 100.0 * r, "euler {e:e} vs rk4 {r:e}");
    }
    // Yg stays 0 (the target is centred at the camera's height and the motion is planar):
    // rounding for every scheme.
    for name in SCHEMES {
        let m = moments_of(runs, name).reconstruction;
        assert!(m.yg_max < 1e-9 * 1e2, "{name}: {m:?}");
    }
    // The polygon of 15 points is short of the ellipse by about 2.9 % of its area (math
    // §6.3), more than any scheme's error; it depends on the scheme only through the path
    // the robot took (the controller runs on the reconstruction).
    let polygon = moments_of(runs, "exact").polygon_vs_ellipse;
    let other = moments_of(runs, "euler").polygon_vs_ellipse;
    assert!((polygon.m00_max - other.m00_max).abs() < 1e-2 * polygon.m00_max);
    for name in SCHEMES {
        let m = moments_of(runs, name).reconstruction;
        assert!(polygon.m00_max > m.m00_max, "{name}: {m:?} vs {polygon:?}");
    }
}

#[test]
fn summary_fields_and_the_cli_print_both_tables() {
    let (_, runs) = ellipse();
    let json = serde_json::to_value(&completed(runs, "rk4").metrics).unwrap();
    for key in ["E1_std", "E5_max", "eps_std", "eps_max"] {
        assert!(
            json["ellipse"]["integrated"][key].is_number(),
            "{key}: {json}"
        );
        assert!(json["ellipse"]["refit"][key].is_number(), "{key}: {json}");
    }
    let (_, runs) = moments();
    let json = serde_json::to_value(&completed(runs, "rk4").metrics).unwrap();
    assert!(json["moments"]["reconstruction"]["m00_max"].is_number());
    assert!(json.get("ellipse").is_none());

    // The command line on a scenario file: a shortened copy of scenarios/ellipse.toml.
    let text = include_str!("../scenarios/ellipse.toml")
        .replace("duration = 20.0", "duration = 2.55")
        .replace(
            "schemes = [\"euler\", \"rk4\", \"abm4\", \"bdf4\", \"held-twist\", \"exact\"]",
            "schemes = [\"rk4\", \"exact\"]",
        )
        .replace("baselines = [\"hold\", \"stop\"]", "baselines = []");
    let dir = std::env::temp_dir().join(format!("vislink-features-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("ellipse.toml");
    std::fs::write(&path, text).unwrap();
    let mut out = Vec::new();
    vislink_cli::run(&["simulate".into(), path.display().to_string()], &mut out).unwrap();
    let out = String::from_utf8(out).unwrap();
    println!("{out}");
    let _ = std::fs::remove_dir_all(&dir);
    assert!(out.contains("| scheme | std ‖s − s̃‖ (px)"), "{out}");
    assert!(out.contains("Ellipse (the paper's Table 2)"), "{out}");
    assert!(out.contains("| rk4 | Algorithm 1 |") && out.contains("| exact | re-fit |"));
}

fn refused(text: &str, key: &str, what: &str) {
    let err = Scenario::from_toml(text, "bad.toml")
        .unwrap_err()
        .to_string();
    println!("{err}");
    assert!(err.starts_with("bad.toml"), "{err}");
    assert!(err.contains(&format!("key `{key}`")), "{err}");
    assert!(err.contains(what), "{err}");
}

#[test]
fn bad_reconstruct_keys_are_refused_with_file_and_key() {
    let ellipse = include_str!("../scenarios/ellipse.toml");
    let moments = include_str!("../scenarios/moments.toml");
    refused(
        &ellipse.replace("points = 25 ", "points = 4 "),
        "reconstruct.points",
        "at least 5",
    );
    refused(
        &moments.replace("points = 15 ", "points = 2 "),
        "reconstruct.points",
        "at least 3",
    );
    refused(
        &ellipse.replace("feature = \"ellipse\"", "feature = \"hyperbola\""),
        "reconstruct.feature",
        "unknown feature `hyperbola`; known features: ellipse, moments, points, lines",
    );
    refused(
        &ellipse.replace("points = 25 ", "points = \"many\" "),
        "reconstruct.points",
        "invalid type",
    );
    refused(
        &ellipse.replace("target = 0 ", "target = 1 "),
        "reconstruct.target",
        "0..=0",
    );
    refused(
        &ellipse.replace("target = 0 ", "tagret = 0 "),
        "reconstruct.tagret",
        "unknown field",
    );
    // A scenario of free points only has no target for the feature.
    let start = ellipse.find("[[ellipse]]").unwrap();
    let end = ellipse.find("[controller]").unwrap();
    let points: String = (0..3)
        .map(|i| {
            format!(
                "[[point]]\nat = [4.5, {}, {}]\n",
                0.8 + 0.2 * i as f64,
                0.4 + 0.1 * (i % 2) as f64
            )
        })
        .collect();
    let text = format!("{}{points}\n{}", &ellipse[..start], &ellipse[end..]);
    refused(&text, "reconstruct.feature", "no");
}
