//! Single precision: the same schemes, points and robot in `f32`, against the exact world
//! (computed in `f64`), on the paper-like scenario. What `f32` costs in accuracy, measured.

use crate::support;
use vislink::closed_form::ExactMotion;
use vislink::core::simd::{self, SimdPath};
use vislink::core::{RigidFeature, Scalar, convert};
use vislink::features::PointCloud;
use vislink::nalgebra::{Isometry3, Vector3};
use vislink::{
    Abm4, Estimator, EstimatorConfig, Euler, Feature, Integrator, InverseDepthCloud, Kinematics,
    Points, Reconstructor, Rk4, SuperScout, TwistMode,
};
use vislink_sim::convergence::{self, Motion};

/// The largest feature (px) and depth (m) errors against the truth over the motion, without
/// image, for an estimator of precision `T` built by `make`.
fn worst<T: Scalar>(m: &Motion, truth: &[Vec<f64>], mut estimator: Estimator<T>) -> (f64, f64) {
    let mut state = vec![T::zero(); truth[0].len()];
    let mut start = vec![T::zero(); m.start.len()];
    convert(&truth[0], &mut state).unwrap();
    convert(&m.start, &mut start).unwrap();
    estimator.initialize(0.0, &state, &start).unwrap();
    let (mut px, mut metres) = (0.0f64, 0.0f64);
    let mut inputs = vec![T::zero(); m.inputs[0].len()];
    let mut wide = vec![0.0; truth[0].len()];
    for (u, exact) in m.inputs.iter().zip(&truth[1..]) {
        convert(u, &mut inputs).unwrap();
        estimator.predict(&inputs, m.period).unwrap();
        convert(estimator.state(), &mut wide).unwrap();
        let e = convergence::state_error(exact, &wide);
        px = px.max(e.features_px);
        metres = metres.max(e.depth_m);
    }
    (px, metres)
}

fn estimator<T: Scalar>(
    m: &Motion,
    robot: Box<dyn Kinematics<T>>,
    scheme: Box<dyn Integrator<T>>,
) -> Estimator<T> {
    estimator_with(m, robot, scheme, 10)
}

fn estimator_with<T: Scalar>(
    m: &Motion,
    robot: Box<dyn Kinematics<T>>,
    scheme: Box<dyn Integrator<T>>,
    substeps: usize,
) -> Estimator<T> {
    let camera = m.world.camera.cast::<T>().unwrap();
    Estimator::with_precision(
        Box::new(Points::new(camera, m.world.landmarks.len())),
        robot,
        scheme,
        EstimatorConfig {
            substeps,
            twist_mode: TwistMode::Varying,
        },
    )
    .unwrap()
}

fn schemes<T: Scalar>() -> Vec<(&'static str, Box<dyn Integrator<T>>)> {
    vec![
        ("euler", Box::new(Euler::<T>::new())),
        ("rk4", Box::new(Rk4::<T>::new())),
        ("abm4", Box::new(Abm4::<T>::new())),
        ("exact", Box::new(ExactMotion)),
    ]
}

/// The paper-like robot (its documented parameters) in precision `T`.
fn robot<T: Scalar>() -> Box<dyn Kinematics<T>> {
    Box::new(SuperScout::new(T::of(0.1), T::of(0.05), T::of(0.02), T::of(0.5)).unwrap())
}

/// In `f32`, RK4, ABM4 and the exact solver reconstruct the paper-like scenario (10 points,
/// 20 periods without image) to well under 0.01 px of the exact world: they sit at the f32
/// rounding floor, far above their f64 error (so the run really is single precision).
/// Euler's error is its own truncation error, which f32 rounding does not move.
#[test]
fn f32_schemes_reconstruct_the_paper_scenario_to_a_hundredth_of_a_pixel() {
    let m = convergence::paper_like_motion().unwrap();
    let truth = convergence::truth(&m).unwrap();
    // The f64 robot of the motion is the documented one.
    let q = [0.0, 0.0, 0.0, 0.3];
    let u = [0.5, 0.2, -0.1];
    assert_eq!(
        m.kinematics.twist(&q, &u).unwrap(),
        robot::<f64>().twist(&q, &u).unwrap()
    );
    for ((name, single), (_, double)) in schemes::<f32>().into_iter().zip(schemes::<f64>()) {
        let (px32, z32) = worst(&m, &truth, estimator(&m, robot::<f32>(), single));
        let (px64, z64) = worst(&m, &truth, estimator(&m, robot::<f64>(), double));
        println!("{name}: f32 {px32:.3e} px, {z32:.3e} m; f64 {px64:.3e} px, {z64:.3e} m");
        // Really single precision: its rounding shows against f64 (whose error is far below).
        if name != "euler" {
            assert!(px32 < 1e-2, "{name}: {px32} px in f32");
            assert!(z32 < 1e-4, "{name}: {z32} m in f32");
            assert!(px32 > 10.0 * px64, "{name}: f32 {px32} vs f64 {px64}");
            assert!(px32 > 1e-6, "{name}: {px32} px is below f32 rounding");
        } else {
            assert!((px32 - px64).abs() < 1e-2 * px64, "euler: {px32} vs {px64}");
        }
    }
}

/// The exact solver's f32 error is rounding in its rigid moves (the displacement composed
/// from two camera poses, whose offsets cancel, and the reprojection of every point), once
/// per move: one move per period (`N = 1`, the same exact result in f64) is more accurate in
/// f32 than ten.
#[test]
fn the_f32_exact_solver_is_more_accurate_with_one_move_per_period() {
    let m = convergence::paper_like_motion().unwrap();
    let truth = convergence::truth(&m).unwrap();
    let run = |n| {
        worst(
            &m,
            &truth,
            estimator_with(&m, robot::<f32>(), Box::new(ExactMotion), n),
        )
    };
    let (ten, one) = (run(10), run(1));
    println!("exact f32: N = 10 {:.3e} px, N = 1 {:.3e} px", ten.0, one.0);
    assert!(one.0 < 0.5 * ten.0, "N = 1: {one:?}, N = 10: {ten:?}");
}

/// The f64 estimator built through `with_precision` is the `new` one, bit for bit.
#[test]
fn with_precision_in_f64_is_new() {
    let m = convergence::paper_like_motion().unwrap();
    let truth = convergence::truth(&m).unwrap();
    let generic = estimator::<f64>(&m, robot(), Box::new(Rk4::new()));
    let plain = Estimator::new(
        Box::new(Points::new(m.world.camera, m.world.landmarks.len())),
        robot(),
        Box::new(Rk4::new()),
        EstimatorConfig::default(),
    )
    .unwrap();
    assert_eq!(worst(&m, &truth, generic), worst(&m, &truth, plain));
}

/// The f32 control period allocates nothing after setup, as the f64 one (counting
/// allocator): every f32 scheme, 10 points and 400 (chunked periods), predicting and
/// measuring.
#[test]
fn an_f32_control_period_allocates_nothing() {
    use crate::support::alloc_counter::count_allocations;
    for m in [
        convergence::paper_like_motion().unwrap(),
        convergence::dense_plane_motion(400).unwrap(),
    ] {
        let truth = convergence::truth(&m).unwrap();
        let mut states = vec![vec![0.0f32; truth[0].len()]; truth.len()];
        for (s, t) in states.iter_mut().zip(&truth) {
            convert(t, s).unwrap();
        }
        let inputs: Vec<Vec<f32>> = m
            .inputs
            .iter()
            .map(|u| u.iter().map(|&x| x as f32).collect())
            .collect();
        for (name, scheme) in schemes::<f32>() {
            let mut e = estimator(&m, robot::<f32>(), scheme);
            let start: Vec<f32> = m.start.iter().map(|&x| x as f32).collect();
            e.initialize(0.0, &states[0], &start).unwrap();
            let (count, result) = count_allocations(|| {
                for (k, (u, image)) in inputs.iter().zip(&states[1..]).enumerate().take(6) {
                    e.predict(u, m.period)?;
                    if k % 2 == 1 {
                        e.measure(image)?;
                    }
                }
                Ok::<(), vislink::CoreError>(())
            });
            result.unwrap();
            assert_eq!(count, 0, "{name} (f32) allocated {count} times");
        }
    }
}

/// The replay example's setup with `extra` (e.g. `precision = "f32"`) in its `[estimator]`
/// table, written into `dir` as `name`.
fn single_setup(dir: &crate::replay::TempDir, name: &str, extra: &str) -> std::path::PathBuf {
    let example = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios/replay-example");
    let text = std::fs::read_to_string(example.join("setup.toml")).unwrap();
    let text = text.replace(
        "twist = \"varying\"",
        &format!("twist = \"varying\"\n{extra}"),
    );
    let path = dir.path(name);
    std::fs::write(&path, text).unwrap();
    path
}

fn replay(
    setup: &std::path::Path,
    out: &std::path::Path,
    scheme: Option<&str>,
) -> Result<String, String> {
    let log =
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios/replay-example/log.csv");
    vislink_replay::replay_files(
        &vislink::Registry::builtin(),
        setup,
        &log,
        out,
        &vislink_replay::ReplayOverrides {
            scheme: scheme.map(String::from),
            ..Default::default()
        },
    )
    .map_err(|e| e.to_string())?;
    Ok(std::fs::read_to_string(out).unwrap())
}

/// `[estimator] precision = "f32"` replays the bundled example in single precision: the
/// same columns and rows as in f64, every number within 1e-3 of the f64 replay's (pixels
/// and metres), and not equal to it (the run really is f32).
#[test]
fn a_replay_in_f32_follows_the_f64_replay() {
    let dir = crate::replay::TempDir::new("f32");
    let double = single_setup(&dir, "double.toml", "");
    let single = single_setup(&dir, "single.toml", "precision = \"f32\"");
    for scheme in ["rk4", "exact", "abm4"] {
        let a = replay(&double, &dir.path("a.csv"), Some(scheme)).unwrap();
        let b = replay(&single, &dir.path("b.csv"), Some(scheme)).unwrap();
        let (mut worst, mut differ) = (0.0f64, false);
        let (la, lb): (Vec<&str>, Vec<&str>) = (a.lines().collect(), b.lines().collect());
        assert_eq!(la.len(), lb.len(), "{scheme}: rows");
        assert_eq!(la[0], lb[0], "{scheme}: header");
        for (x, y) in la[1..].iter().zip(&lb[1..]) {
            for (u, v) in x.split(',').zip(y.split(',')) {
                match (u.parse::<f64>(), v.parse::<f64>()) {
                    (Ok(u), Ok(v)) => {
                        worst = worst.max((u - v).abs());
                        differ |= u != v;
                    }
                    _ => assert_eq!(u, v, "{scheme}"),
                }
            }
        }
        println!("replay {scheme}: f32 against f64, largest difference {worst:.3e}");
        assert!(worst < 1e-3, "{scheme}: {worst}");
        assert!(differ, "{scheme}: the f32 replay equals the f64 one");
    }
}

/// What has no f32 version is refused by name: BDF4, the filter, a bad precision name
/// (placed at its key and line).
#[test]
fn what_f32_cannot_run_is_refused_clearly() {
    let dir = crate::replay::TempDir::new("f32-refused");
    let single = single_setup(&dir, "single.toml", "precision = \"f32\"");
    let e = replay(&single, &dir.path("o.csv"), Some("bdf4")).unwrap_err();
    assert!(e.contains("`bdf4` has no f32 version"), "{e}");
    let e = replay(&single, &dir.path("o.csv"), Some("ekf")).unwrap_err();
    assert!(e.contains("`ekf`") && e.contains("no f32 version"), "{e}");
    let bad = single_setup(&dir, "bad.toml", "precision = \"f16\"");
    let e = replay(&bad, &dir.path("o.csv"), None).unwrap_err();
    assert!(e.contains("precision") && e.contains("f16"), "{e}");
    assert!(
        e.contains(":17:") || e.contains(":18:") || e.contains(":19:"),
        "{e}"
    );
}

/// The paper's scenario text with `precision = "f32"` and the schemes that have an f32
/// version.
fn paper_in_f32(schemes: &str) -> String {
    let text = std::fs::read_to_string(
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios/paper.toml"),
    )
    .unwrap();
    let mut out = String::new();
    for line in text.lines() {
        if line.starts_with("schemes = ") {
            out.push_str(&format!("schemes = {schemes}\nprecision = \"f32\"\n"));
        } else {
            out.push_str(line);
            out.push('\n');
        }
    }
    out
}

/// `precision = "f32"` in a scenario runs the paper's experiment with f32 estimators: every
/// reconstruction converges, RK4 and ABM4 stay under 0.01 px over the 17.5 s blackout.
#[test]
fn the_papers_experiment_runs_with_f32_estimators() {
    use vislink_sim::scenario::Scenario;
    use vislink_sim::simulate::{self, Method, Outcome};
    let text = paper_in_f32(r#"["euler", "rk4", "abm4", "exact"]"#);
    let scenario = Scenario::from_toml(&text, "paper-f32.toml").unwrap();
    let runs = simulate::run_all(&scenario, &mut |_, _| {});
    for (method, result) in &runs {
        let Method::Scheme(name) = method else {
            continue;
        };
        let run = result.as_ref().unwrap();
        let m = &run.metrics;
        println!(
            "f32 paper {name}: max {:.3e} px, {:.3e} mm",
            m.s_max_px, m.z_max_mm
        );
        assert_eq!(run.outcome, Outcome::Converged, "{name}");
        if ["rk4", "abm4"].contains(&name.as_str()) {
            assert!(m.s_max_px < 1e-2, "{name}: {} px", m.s_max_px);
        }
    }
}

/// A scenario in f32 that lists a scheme without an f32 version is refused at `precision`.
#[test]
fn an_f32_scenario_with_bdf4_is_refused_at_its_precision_key() {
    let text = paper_in_f32(r#"["rk4", "bdf4"]"#);
    let e = vislink_sim::scenario::Scenario::from_toml(&text, "paper-f32.toml")
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("paper-f32.toml:") && e.contains("precision"),
        "{e}"
    );
    assert!(e.contains("`bdf4` has no f32 version"), "{e}");
}

/// A feature whose state holds `Points`' `(X, Y, z)` triples in its own order (and with
/// `ρ = 1/z` for the inverse-depth cloud): a state's conversions from and to `Points'`
/// interleaved layout, in the feature's precision.
trait Layout<T: Scalar>: Feature<T> + Clone + 'static {
    fn state_of_points(&self, interleaved: &[T], state: &mut [T]);
    fn points_of_state(&self, state: &[T], interleaved: &mut [T]);
}

impl<T: Scalar> Layout<T> for Points<T> {
    fn state_of_points(&self, interleaved: &[T], state: &mut [T]) {
        state.copy_from_slice(interleaved);
    }
    fn points_of_state(&self, state: &[T], interleaved: &mut [T]) {
        interleaved.copy_from_slice(state);
    }
}

impl<T: Scalar> Layout<T> for PointCloud<T> {
    fn state_of_points(&self, interleaved: &[T], state: &mut [T]) {
        self.from_interleaved(interleaved, state).unwrap();
    }
    fn points_of_state(&self, state: &[T], interleaved: &mut [T]) {
        self.to_interleaved(state, interleaved).unwrap();
    }
}

impl<T: Scalar> Layout<T> for InverseDepthCloud<T> {
    fn state_of_points(&self, interleaved: &[T], state: &mut [T]) {
        self.from_interleaved(interleaved, state).unwrap();
    }
    fn points_of_state(&self, state: &[T], interleaved: &mut [T]) {
        self.to_interleaved(state, interleaved).unwrap();
    }
}

/// The states at `t_1 .. t_K` of a run of `feature` (precision `T`, `substeps` sub-steps of
/// `scheme` per period) through the motion without image, from the truth `start` at `t_0`:
/// in `Points`' layout, widened to `f64`.
fn trajectory<T: Scalar, F: Layout<T>>(
    m: &Motion,
    start: &[f64],
    feature: F,
    scheme: Box<dyn Integrator<T>>,
    substeps: usize,
) -> Vec<Vec<f64>> {
    let mut interleaved = vec![T::zero(); start.len()];
    let mut state = vec![T::zero(); start.len()];
    let mut q = vec![T::zero(); m.start.len()];
    convert(start, &mut interleaved).unwrap();
    feature.state_of_points(&interleaved, &mut state);
    convert(&m.start, &mut q).unwrap();
    let config = EstimatorConfig {
        substeps,
        twist_mode: TwistMode::Varying,
    };
    let mut estimator =
        Estimator::with_precision(Box::new(feature.clone()), robot::<T>(), scheme, config).unwrap();
    estimator.initialize(0.0, &state, &q).unwrap();
    let mut inputs = vec![T::zero(); m.inputs[0].len()];
    m.inputs
        .iter()
        .map(|u| {
            convert(u, &mut inputs).unwrap();
            estimator.predict(&inputs, m.period).unwrap();
            feature.points_of_state(estimator.state(), &mut interleaved);
            let mut wide = vec![0.0; start.len()];
            convert(&interleaved, &mut wide).unwrap();
            wide
        })
        .collect()
}

/// The largest distances (`‖s − s̃‖` in px, `‖z − z̃‖` in m) between two runs' states, or
/// a run's and the truth's at `t_1 .. t_K`.
fn largest(a: &[Vec<f64>], b: &[Vec<f64>]) -> (f64, f64) {
    a.iter().zip(b).fold((0.0f64, 0.0f64), |(px, m), (a, b)| {
        let e = convergence::state_error(a, b);
        (px.max(e.features_px), m.max(e.depth_m))
    })
}

/// The largest distance of one point (`|(X, Y) − (X̃, Ỹ)|` in px, `|z − z̃|` in m) between
/// two runs' states, or a run's and the truth's, over `t_1 .. t_K` and every point.
fn worst_point(a: &[Vec<f64>], b: &[Vec<f64>]) -> (f64, f64) {
    let pairs = a
        .iter()
        .zip(b)
        .flat_map(|(a, b)| a.chunks(3).zip(b.chunks(3)));
    pairs.fold((0.0f64, 0.0f64), |(px, m), (p, q)| {
        let d = (p[0] - q[0]).hypot(p[1] - q[1]);
        (px.max(d), m.max((p[2] - q[2]).abs()))
    })
}

/// RK4 or the exact solver in precision `T`.
fn scheme<T: Scalar>(name: &str) -> Box<dyn Integrator<T>> {
    match name {
        "rk4" => Box::new(Rk4::<T>::new()),
        "exact" => Box::new(ExactMotion),
        other => panic!("no scheme {other}"),
    }
}

/// The three layouts of points with depth in precision `T`: `Points`, `PointCloud` and
/// `InverseDepthCloud`, each run through the dense motion by `name` (`N = 10`).
fn three_layouts<T: Scalar>(m: &Motion, start: &[f64], name: &str) -> [Vec<Vec<f64>>; 3] {
    let camera = m.world.camera.cast::<T>().unwrap();
    let n = m.world.landmarks.len();
    [
        trajectory(m, start, Points::new(camera, n), scheme::<T>(name), 10),
        trajectory(
            m,
            start,
            PointCloud::with_precision(camera, n),
            scheme::<T>(name),
            10,
        ),
        trajectory(
            m,
            start,
            InverseDepthCloud::with_precision(camera, n),
            scheme::<T>(name),
            10,
        ),
    ]
}

/// The batch clouds in `f32` on a dense plane (1000 points, 20 periods without image, RK4
/// and the exact solver at `N = 10`): every point within a hundredth of a pixel of the
/// `f64` truth, as with `f32` `Points`. RK4's `f32` cloud is `f32` `Points` bit for bit
/// (the same rate operations, as in `f64`) without fused multiply-adds (the AVX2 path, or
/// the portable one), and to rounding on the default AVX2+FMA path (the bounds below
/// hold for both); the exact solver's block moves and the
/// inverse-depth coordinates differ from `Points`' by `f32` rounding, the size of the
/// error itself. In `f64` the three layouts agree far below a nanopixel.
#[test]
fn f32_clouds_reconstruct_a_dense_plane_as_f32_points_do() {
    let m = convergence::dense_plane_motion(1000).unwrap();
    let truth = convergence::truth(&m).unwrap();
    let labels = ["points", "cloud", "inverse"];
    for name in ["rk4", "exact"] {
        let single = three_layouts::<f32>(&m, &truth[0], name);
        let double = three_layouts::<f64>(&m, &truth[0], name);
        for (label, (s, d)) in labels.iter().zip(single.iter().zip(&double)) {
            let (px32, z32) = worst_point(&truth[1..], s);
            let (px64, z64) = worst_point(&truth[1..], d);
            let (norm32, _) = largest(&truth[1..], s);
            println!(
                "dense plane, {name} {label}: worst point f32 {px32:.3e} px, {z32:.3e} m \
                 (norm over the points {norm32:.3e} px); f64 {px64:.3e} px, {z64:.3e} m"
            );
            assert!(px32 < 1e-2, "{name} {label} f32: {px32} px");
            assert!(z32 < 1e-4, "{name} {label} f32: {z32} m");
            assert!(
                px32 > 10.0 * px64,
                "{name} {label}: f32 {px32} px vs f64 {px64} px"
            );
        }
        for (label, (s, d)) in labels.iter().zip(single.iter().zip(&double)).skip(1) {
            let (px32, z32) = worst_point(&single[0], s);
            let (px64, z64) = worst_point(&double[0], d);
            println!(
                "dense plane, {name} {label} vs points: f32 {px32:.3e} px, {z32:.3e} m; \
                 f64 {px64:.3e} px, {z64:.3e} m"
            );
            assert!(
                px32 < 1e-2 && z32 < 1e-4,
                "{name} {label} f32: {px32} px, {z32} m"
            );
            assert!(
                px64 < 1e-9 && z64 < 1e-11,
                "{name} {label} f64: {px64} px, {z64} m"
            );
        }
        if name == "rk4" {
            let (single, double) = simd::with_path(SimdPath::Avx2, || {
                (
                    three_layouts::<f32>(&m, &truth[0], name),
                    three_layouts::<f64>(&m, &truth[0], name),
                )
            });
            assert_eq!(single[1], single[0], "rk4: f32 cloud vs f32 points");
            assert_eq!(double[1], double[0], "rk4: f64 cloud vs f64 points");
        }
    }
}
/// A long blackout in `f32` (the Super-Scout's 200 periods of 0.1 s, 8 landmarks, `N = 10`,
/// `Points<f32>`), against the `f64` truth: RK4 stays within a thousandth of a pixel
/// (4.6e-4 px), the exact solver within a few hundredths (1.5e-2 px: its `f32` rounding
/// builds up over 2000 rigid moves, one reprojection each). Their `f64` errors are printed
/// beside (`--nocapture`); the bounds are loose.
#[test]
fn f32_points_through_a_long_blackout() {
    let m = convergence::long_superscout_motion().unwrap();
    let truth = convergence::truth(&m).unwrap();
    let n = m.world.landmarks.len();
    for name in ["rk4", "exact"] {
        let single = trajectory(
            &m,
            &truth[0],
            Points::new(m.world.camera.cast::<f32>().unwrap(), n),
            scheme::<f32>(name),
            10,
        );
        let double = trajectory(
            &m,
            &truth[0],
            Points::new(m.world.camera, n),
            scheme::<f64>(name),
            10,
        );
        let (px32, z32) = largest(&truth[1..], &single);
        let (px64, z64) = largest(&truth[1..], &double);
        println!(
            "long blackout, {name}: f32 {px32:.3e} px, {z32:.3e} m; f64 {px64:.3e} px, {z64:.3e} m"
        );
        assert!(px32 < 0.1, "{name}: {px32} px in f32");
        assert!(z32 < 1e-3, "{name}: {z32} m in f32");
    }
}

/// An `f32` cloud on a caller's pool (2 threads, 20 000 points) equals the serial `f32`
/// cloud bit for bit: rates, a rigid move, and a period's sequence of 16 moves (320 000
/// point moves, on the pool).
#[test]
fn parallel_f32_cloud_equals_serial_f32_cloud() {
    let pool = support::pool_of_two();
    let m = convergence::dense_plane_motion(20_000).unwrap();
    let truth = convergence::truth(&m).unwrap();
    let camera = m.world.camera.cast::<f32>().unwrap();
    let n = m.world.landmarks.len();
    let serial = PointCloud::with_precision(camera, n);
    let parallel = PointCloud::with_pool(camera, n, pool);
    let mut interleaved = vec![0.0f32; 3 * n];
    convert(&truth[0], &mut interleaved).unwrap();
    let mut state = vec![0.0f32; 3 * n];
    serial.from_interleaved(&interleaved, &mut state).unwrap();
    let twist = vislink::Twist::from_array([0.3f32, 0.05, 0.8, -0.02, 0.1, 0.04]);
    let (mut a, mut b) = (vec![0.0f32; 3 * n], vec![0.0f32; 3 * n]);
    serial.rate(&state, &twist, &mut a).unwrap();
    parallel.rate(&state, &twist, &mut b).unwrap();
    assert_eq!(a, b, "rates");
    let motion = Isometry3::new(
        Vector3::new(0.01f32, -0.005, 0.03),
        Vector3::new(0.002f32, 0.01, -0.003),
    );
    let (mut a, mut b) = (state.clone(), state.clone());
    serial.displace(&mut a, &motion).unwrap();
    parallel.displace(&mut b, &motion).unwrap();
    assert_eq!(a, b, "displace");
    let motions = vec![motion; 16];
    let (mut a, mut b) = (vec![0.0f32; 3 * n], vec![0.0f32; 3 * n]);
    let sa = serial
        .displace_sequence_in_view(&state, &mut a, &motions)
        .unwrap();
    let sb = parallel
        .displace_sequence_in_view(&state, &mut b, &motions)
        .unwrap();
    assert_eq!((a, sa), (b, sb), "sequence of moves");
}
