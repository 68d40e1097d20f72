//! The summary table of the book's Performance chapter, in one run: every scheme on the
//! paper scenario (10 points, N = 10), the dense point sets, `ode_solvers` on the identical
//! point system (equal step and equal accuracy), the ratios, and the performance targets with their verdicts.
//! Medians of repeated single-period timings (each period after an untimed
//! re-initialization).
//!
//! `cargo bench -p vislink-benches --bench table` (set `VISLINK_TABLE_QUICK=1` for fewer samples,
//! `VISLINK_TABLE_ONLY=simd` for the SIMD section alone, `VISLINK_TABLE_ONLY=paper` for
//! the paper scenario alone)

mod common;

use common::{Case, Layout, OdeSystem, median};
use std::collections::HashMap;
use std::hint::black_box;
use std::time::{Duration, Instant};
use vislink::core::simd::{self, SimdPath};
use vislink::core::{capability, convert};
use vislink::features::{InverseDepthCloud, PointCloud};
use vislink::registry::schemes;
use vislink::{
    Estimator, EstimatorConfig, Feature, Integrator, Reconstructor, Rk4, SuperScout, TwistMode,
};
use vislink_sim::convergence;

fn us(d: Duration) -> f64 {
    d.as_secs_f64() * 1e6
}

fn ms(d: Duration) -> f64 {
    d.as_secs_f64() * 1e3
}

fn per_point_step(d: Duration, n: usize, substeps: usize) -> f64 {
    d.as_secs_f64() * 1e9 / (n * substeps) as f64
}

fn timed(f: impl FnOnce()) -> Duration {
    let t0 = Instant::now();
    f();
    t0.elapsed()
}

struct Verdict(Vec<(String, bool)>);

impl Verdict {
    fn check(&mut self, what: String, ok: bool) {
        self.0.push((what, ok));
    }
}

fn main() {
    let quick = std::env::var_os("VISLINK_TABLE_QUICK").is_some();
    let small_samples = if quick { 2_000 } else { 20_000 };
    let mut verdict = Verdict(Vec::new());
    println!(
        "batch kernels: {} (the CPU's best: {}; the rows below but the SIMD section's run on it)",
        SimdPath::for_len(usize::MAX).name(),
        SimdPath::best().name()
    );
    println!();
    if std::env::var("VISLINK_TABLE_ONLY").as_deref() == Ok("simd") {
        simd_section(quick, &mut verdict);
        print_verdicts(&verdict);
        return;
    }

    // --- The paper scenario: 10 points, N = 10.
    let m = convergence::paper_like_motion().expect("paper-like motion");
    let (rk4_small, rk4_error) = paper_schemes(&m, small_samples);
    paper_ode_solvers(&m, small_samples, rk4_small, rk4_error, &mut verdict);
    if std::env::var("VISLINK_TABLE_ONLY").as_deref() == Ok("paper") {
        print_verdicts(&verdict);
        return;
    }

    // --- Dense point sets.
    println!();
    println!("dense point sets: N = 10, varying twist (ms per period, ns per point per sub-step)");
    println!("(cpu ms: the thread's own CPU time, without the time it waited for a core)");
    println!(
        "{:>8} {:<24} {:>8} {:>12} {:>12} {:>11} {:>9}",
        "n", "scheme", "layout", "ms/period", "ns/pt/step", "max error", "cpu ms"
    );
    for n in [1_000usize, 10_000, 100_000, 307_200] {
        dense(n, quick, &mut verdict);
    }

    println!();
    simd_section(quick, &mut verdict);
    print_verdicts(&verdict);
}

fn print_verdicts(verdict: &Verdict) {
    println!();
    println!("targets:");
    for (what, ok) in &verdict.0 {
        println!("  [{}] {what}", if *ok { "met" } else { "NOT met" });
    }
}

/// Reorders an `f32` cloud state into `(X, Y, z)` per point.
type ToPoints = Box<dyn Fn(&[f32], &mut [f32])>;

/// One period of a precision-`f32` estimator on a dense cloud, re-initialized before each
/// timed period, and its exact end (interleaved `(X, Y, z)`, in `f64`).
struct SingleCase {
    estimator: Estimator<f32>,
    feature: ToPoints,
    start: Vec<f32>,
    configuration: Vec<f32>,
    inputs: Vec<f32>,
    period: f64,
    exact_end: Vec<f64>,
}

impl SingleCase {
    /// RK4 in `f32` on `m` in `layout` (`Cloud` or `InverseCloud`), `N = 10`.
    fn rk4(m: &convergence::Motion, layout: common::Layout) -> SingleCase {
        let truth = convergence::truth(m).expect("truth");
        let n = m.world.landmarks.len();
        let camera = m.world.camera.cast::<f32>().expect("camera");
        let mut interleaved = vec![0.0f32; 3 * n];
        convert(&truth[0], &mut interleaved).expect("convert");
        let mut start = vec![0.0f32; 3 * n];
        let (feature, to_points): (Box<dyn Feature<f32>>, ToPoints) = match layout {
            Layout::InverseCloud => {
                let cloud = InverseDepthCloud::with_precision(camera, n);
                cloud
                    .from_interleaved(&interleaved, &mut start)
                    .expect("reorder");
                let back = cloud.clone();
                (
                    Box::new(cloud),
                    Box::new(move |s, o| back.to_interleaved(s, o).expect("reorder")),
                )
            }
            _ => {
                let cloud = PointCloud::with_precision(camera, n);
                cloud
                    .from_interleaved(&interleaved, &mut start)
                    .expect("reorder");
                let back = cloud.clone();
                (
                    Box::new(cloud),
                    Box::new(move |s, o| back.to_interleaved(s, o).expect("reorder")),
                )
            }
        };
        let robot = SuperScout::new(0.1f32, 0.05, 0.02, 0.5).expect("robot");
        let scheme: Box<dyn Integrator<f32>> = Box::new(Rk4::<f32>::new());
        let config = EstimatorConfig {
            substeps: 10,
            twist_mode: TwistMode::Varying,
        };
        let estimator =
            Estimator::with_precision(feature, Box::new(robot), scheme, config).expect("estimator");
        let mut configuration = vec![0.0f32; m.start.len()];
        convert(&m.start, &mut configuration).expect("convert");
        let mut inputs = vec![0.0f32; m.inputs[0].len()];
        convert(&m.inputs[0], &mut inputs).expect("convert");
        SingleCase {
            estimator,
            feature: to_points,
            start,
            configuration,
            inputs,
            period: m.period,
            exact_end: truth[1].clone(),
        }
    }

    fn time_period_cpu(&mut self) -> (Duration, Duration) {
        self.estimator
            .initialize(0.0, &self.start, &self.configuration)
            .expect("initialize");
        let (c0, t0) = (common::cpu_time(), Instant::now());
        self.estimator
            .predict(black_box(&self.inputs), self.period)
            .expect("predict");
        let (elapsed, c1) = (t0.elapsed(), common::cpu_time());
        black_box(self.estimator.state()[0]);
        (elapsed, c1.saturating_sub(c0))
    }

    /// Max-norm error of one period against the exact world (pixels and metres, in `f64`).
    fn error(&mut self) -> f64 {
        self.time_period_cpu();
        let mut points = vec![0.0f32; self.start.len()];
        (self.feature)(self.estimator.state(), &mut points);
        let mut wide = vec![0.0; points.len()];
        convert(&points, &mut wide).expect("convert");
        common::max_error(&wide, &self.exact_end)
    }
}

/// A timed period on the SIMD section's cases: `f64` ([`Case`]) or `f32`.
enum AnyCase {
    Double(Case),
    Single(SingleCase),
}

impl AnyCase {
    fn time(&mut self) -> (Duration, Duration) {
        match self {
            AnyCase::Double(c) => c.time_period_cpu(),
            AnyCase::Single(c) => c.time_period_cpu(),
        }
    }

    fn error(&mut self) -> f64 {
        match self {
            AnyCase::Double(c) => c.error(),
            AnyCase::Single(c) => c.error(),
        }
    }
}

/// The SIMD section: at `n = 307200` on one thread, RK4 (`f64` in both cloud layouts,
/// `f32`) and the exact solver moving the cloud every sub-step, each on the portable
/// kernels (rows `portable`), AVX2 without FMA (`avx2`) and AVX2+FMA (`avx2-fma`). The
/// paths of one scheme and layout are timed alternately, period by period, so that they
/// see the host in the same state; medians of the wall times, the thread's CPU time
/// beside. Then diffsol's Tsit45 on the same inverse-depth cloud, at the accuracy of RK4.
/// The verdicts compare the thread's CPU times (the serial rows' work, without the waits
/// for a core of a shared host), the wall-time ratios printed beside. Returns nothing:
/// the verdicts go to `verdict`.
fn simd_section(quick: bool, verdict: &mut Verdict) {
    let n = 307_200;
    let samples = if quick { 3 } else { 11 };
    let m = convergence::dense_plane_motion(n).expect("dense motion");
    println!(
        "SIMD kernels: n = {n}, N = 10, varying twist, one thread (CPU's best path: {})",
        SimdPath::best().name()
    );
    println!(
        "{:<16} {:>6} {:>10} {:>10} {:>12} {:>12} {:>11} {:>9}",
        "scheme", "scalar", "layout", "kernels", "ms/period", "ns/pt/step", "max error", "cpu ms"
    );
    let paths = [SimdPath::Portable, SimdPath::Avx2, SimdPath::Avx2Fma];
    type Make<'a> = Box<dyn Fn() -> AnyCase + 'a>;
    let rows: [(&str, &str, Layout, Make<'_>); 5] = [
        (
            "rk4",
            "f64",
            Layout::Cloud,
            Box::new(|| AnyCase::Double(Case::new(&m, "rk4", Layout::Cloud, 10))),
        ),
        (
            "rk4",
            "f64",
            Layout::InverseCloud,
            Box::new(|| AnyCase::Double(Case::new(&m, "rk4", Layout::InverseCloud, 10))),
        ),
        (
            "rk4",
            "f32",
            Layout::Cloud,
            Box::new(|| AnyCase::Single(SingleCase::rk4(&m, Layout::Cloud))),
        ),
        (
            "rk4",
            "f32",
            Layout::InverseCloud,
            Box::new(|| AnyCase::Single(SingleCase::rk4(&m, Layout::InverseCloud))),
        ),
        (
            "exact",
            "f64",
            Layout::Cloud,
            Box::new(|| AnyCase::Double(Case::new(&m, "exact", Layout::Cloud, 10))),
        ),
    ];
    // (scheme, scalar, layout, path) -> ms
    let mut times: HashMap<(&str, &str, Layout, SimdPath), f64> = HashMap::new();
    let mut cpu_times: HashMap<(&str, &str, Layout, SimdPath), f64> = HashMap::new();
    let mut errors: HashMap<(&str, &str, Layout, SimdPath), f64> = HashMap::new();
    for (scheme, scalar, layout, make) in &rows {
        let mut cases: Vec<AnyCase> = paths.iter().map(|_| make()).collect();
        let mut samples_of = vec![Vec::new(); paths.len()];
        for (case, path) in cases.iter_mut().zip(paths) {
            let error = simd::with_path(path, || case.error());
            errors.insert((scheme, scalar, *layout, path), error);
        }
        for _ in 0..samples {
            for ((case, path), s) in cases.iter_mut().zip(paths).zip(&mut samples_of) {
                s.push(simd::with_path(path, || case.time()));
            }
        }
        for (path, s) in paths.iter().zip(samples_of) {
            let (mut wall, mut cpu): (Vec<Duration>, Vec<Duration>) = s.into_iter().unzip();
            wall.sort();
            cpu.sort();
            let (t, c) = (wall[wall.len() / 2], cpu[cpu.len() / 2]);
            times.insert((scheme, scalar, *layout, *path), ms(t));
            cpu_times.insert((scheme, scalar, *layout, *path), ms(c));
            println!(
                "{:<16} {:>6} {:>10} {:>10} {:>12.3} {:>12.2} {:>11.2e} {:>9.3}",
                scheme,
                scalar,
                layout.name(),
                path.name(),
                ms(t),
                per_point_step(t, n, 10),
                errors[&(*scheme, *scalar, *layout, *path)],
                ms(c)
            );
        }
    }
    let fastest = |scheme: &'static str, scalar: &'static str, path: SimdPath| {
        [Layout::Cloud, Layout::InverseCloud]
            .into_iter()
            .filter_map(|l| times.get(&(scheme, scalar, l, path)).map(|&t| (t, l)))
            .fold((f64::INFINITY, Layout::Cloud), |a, b| {
                if b.0 < a.0 { b } else { a }
            })
    };
    let best = SimdPath::best();
    // The same ratio in the thread's CPU time (on a shared host the wall time also counts
    // the waits for a core).
    let cpu_ratio = |a: (&'static str, &'static str, Layout),
                     b: (&'static str, &'static str, Layout)| {
        cpu_times[&(a.0, a.1, a.2, SimdPath::Portable)] / cpu_times[&(b.0, b.1, b.2, best)]
    };
    let (portable, portable_layout) = fastest("rk4", "f64", SimdPath::Portable);
    let (fast, fast_layout) = fastest("rk4", "f64", best);
    let rk4_speedup = cpu_ratio(("rk4", "f64", portable_layout), ("rk4", "f64", fast_layout));
    let peer = diffsol_peer(
        &m,
        samples,
        errors[&("rk4", "f64", Layout::InverseCloud, best)],
    );
    let rk4_rho = (
        times[&("rk4", "f64", Layout::InverseCloud, best)],
        cpu_times[&("rk4", "f64", Layout::InverseCloud, best)],
    );
    verdict.check(
        format!(
            "rk4 f64, n = 307200, one thread, against diffsol's Tsit45: {} {:.2} ms (cloud-rho; cpu {:.2} ms) vs Tsit45 {:.2} ms (cpu {:.2} ms; {}, rtol = atol = {:.0e}, {} steps, max error {:.2e}{}): {:.2}x in cpu time >= 5x (wall: {:.2}x)",
            best.name(),
            rk4_rho.0,
            rk4_rho.1,
            peer.wall_ms,
            peer.cpu_ms,
            peer.backend.name(),
            peer.tol,
            peer.steps,
            peer.error,
            if peer.matched { "" } else { ", RK4's error not reached at any tolerance tried" },
            peer.cpu_ms / rk4_rho.1,
            peer.wall_ms / rk4_rho.0,
        ),
        peer.cpu_ms / rk4_rho.1 >= 5.0,
    );
    verdict.check(
        format!(
            "rk4 f64, n = 307200, one thread: {} {fast:.2} ms ({}) vs portable {portable:.2} ms ({}): {:.2}x in cpu time >= 1.8x (wall: {:.2}x)",
            best.name(),
            fast_layout.name(),
            portable_layout.name(),
            rk4_speedup,
            portable / fast,
        ),
        rk4_speedup >= 1.8,
    );
    let (single, single_layout) = fastest("rk4", "f32", best);
    let single_speedup = cpu_ratio(
        ("rk4", "f64", portable_layout),
        ("rk4", "f32", single_layout),
    );
    let single_error = errors[&("rk4", "f32", single_layout, best)];
    verdict.check(
        format!(
            "rk4 f32, n = 307200, one thread: {} {single:.2} ms ({}, max error {single_error:.2e} against the exact world) vs portable f64 {portable:.2} ms ({}): {:.2}x in cpu time >= 3.5x (wall: {:.2}x)",
            best.name(),
            single_layout.name(),
            portable_layout.name(),
            single_speedup,
            portable / single,
        ),
        single_speedup >= 3.5,
    );
    let exact_portable = times[&("exact", "f64", Layout::Cloud, SimdPath::Portable)];
    let exact_fast = times[&("exact", "f64", Layout::Cloud, best)];
    let exact_speedup = cpu_ratio(
        ("exact", "f64", Layout::Cloud),
        ("exact", "f64", Layout::Cloud),
    );
    verdict.check(
        format!(
            "exact every sub-step, n = 307200, one thread: {} {exact_fast:.2} ms vs portable {exact_portable:.2} ms: {:.2}x in cpu time >= 1.8x (wall: {:.2}x)",
            best.name(),
            exact_speedup,
            exact_portable / exact_fast,
        ),
        exact_speedup >= 1.8,
    );
}

/// diffsol's Tsit45 row of the SIMD section (its faster backend).
struct PeerRow {
    /// The backend of the row.
    backend: common::DiffsolBackend,
    /// The tolerance chosen (relative and absolute).
    tol: f64,
    /// Its max-norm error against the exact world.
    error: f64,
    /// Whether that error is at most the target's.
    matched: bool,
    /// Accepted steps of the period.
    steps: usize,
    wall_ms: f64,
    cpu_ms: f64,
}

/// diffsol's `Tsit45` on the inverse-depth cloud of `m` (one thread; its rates are
/// vislink's, on the default kernels), on both its backends, each at the loosest
/// tolerance `10^-k` (`k = 3 .. 14`) whose error against the exact world is at most
/// `target_error` (RK4's), else the tightest tried; prints the calibrations and the rows,
/// and returns the faster backend's (CPU time).
fn diffsol_peer(m: &convergence::Motion, samples: usize, target_error: f64) -> PeerRow {
    let case = Case::new(m, "rk4", Layout::InverseCloud, 10);
    let feature = Layout::InverseCloud.feature(m);
    let cloud = case.inverse.clone().expect("inverse-depth cloud");
    let sys = OdeSystem {
        feature: feature.as_ref(),
        robot: m.kinematics.as_ref(),
        configuration: &case.configuration,
        inputs: &case.inputs,
    };
    let n = case.start.len();
    let mut exact = vec![0.0; n];
    cloud
        .to_interleaved(&case.exact_end, &mut exact)
        .expect("reorder");
    let error_of = |end: &[f64]| {
        let mut points = vec![0.0; n];
        cloud.to_interleaved(end, &mut points).expect("reorder");
        common::max_error(&points, &exact)
    };
    let mut rows = Vec::new();
    for backend in [
        common::DiffsolBackend::Nalgebra,
        common::DiffsolBackend::Faer,
    ] {
        let mut calibration = Vec::new();
        let mut chosen = None;
        for k in 3..=14 {
            let tol = 10f64.powi(-k);
            let run = common::diffsol_tsit45(backend, &sys, &case.start, m.period, tol);
            let error = error_of(&run.end);
            calibration.push(format!("{tol:.0e}: {error:.2e} ({} steps)", run.steps));
            if error <= target_error || k == 14 {
                chosen = Some((tol, error, error <= target_error));
                break;
            }
        }
        let (tol, error, matched) = chosen.expect("a tolerance");
        println!(
            "diffsol Tsit45 ({}) calibration, tolerance: max error (steps), target {target_error:.2e}: {}",
            backend.name(),
            calibration.join(", ")
        );
        let mut steps = 0;
        let (wall, cpu) = common::median_pair(samples, || {
            let run = common::diffsol_tsit45(backend, &sys, &case.start, m.period, tol);
            steps = run.steps;
            (run.wall, run.cpu)
        });
        rows.push(PeerRow {
            backend,
            tol,
            error,
            matched,
            steps,
            wall_ms: ms(wall),
            cpu_ms: ms(cpu),
        });
    }
    for row in &rows {
        println!(
            "{:<16} {:>6} {:>10} {:>10} {:>12.3} {:>12.2} {:>11.2e} {:>9.3}   ({}; rtol = atol = {:.0e}, {} steps; the steps timed, the solver made untimed)",
            "diffsol Tsit45",
            "f64",
            "cloud-rho",
            SimdPath::for_len(n).name(),
            row.wall_ms,
            row.wall_ms * 1e6 / (n / 3 * 10) as f64,
            row.error,
            row.cpu_ms,
            row.backend.name(),
            row.tol,
            row.steps,
        );
    }
    rows.into_iter()
        .min_by(|a, b| a.cpu_ms.total_cmp(&b.cpu_ms))
        .expect("two backends")
}

/// Every scheme on the paper's motion, in every layout; returns the best time of `rk4`
/// (µs per period) and its error.
fn paper_schemes(m: &convergence::Motion, small_samples: usize) -> (f64, f64) {
    println!("paper scenario: 10 points, N = 10 sub-steps, varying twist, Ts = 0.05 s");
    println!(
        "{:<22} {:>8} {:>12} {:>12} {:>11}",
        "scheme", "layout", "us/period", "ns/pt/step", "max error"
    );
    let mut rk4_small = f64::INFINITY;
    let mut rk4_error = 0.0;
    for layout in [Layout::Points, Layout::Cloud, Layout::InverseCloud] {
        let names = schemes::NAMES.iter().chain(&schemes::VARIANTS);
        let rows = names.map(|name| (name.to_string(), *name, 10)).chain([(
            "exact-end-of-period".to_string(),
            "exact",
            1,
        )]);
        for (label, name, substeps) in rows {
            let mut case = Case::new(m, name, layout, substeps);
            let error = case.error();
            for _ in 0..small_samples / 10 {
                case.time_period();
            }
            let t = median(small_samples, || case.time_period());
            if name == "rk4" {
                rk4_small = rk4_small.min(us(t));
                rk4_error = error;
            }
            println!(
                "{:<22} {:>8} {:>12.3} {:>12.2} {:>11.2e}",
                label,
                layout.name(),
                us(t),
                per_point_step(t, 10, 10),
                error
            );
        }
    }
    (rk4_small, rk4_error)
}

/// `ode_solvers` on the identical point system of the paper's motion (Rk4 at equal step,
/// Dopri5 at equal accuracy), its ratios to `rk4` and the paper scenario's targets.
fn paper_ode_solvers(
    m: &convergence::Motion,
    small_samples: usize,
    rk4_small: f64,
    rk4_error: f64,
    verdict: &mut Verdict,
) {
    let case = Case::new(m, "rk4", Layout::Points, 10);
    let feature = Layout::Points.feature(m);
    let sys = || OdeSystem {
        feature: feature.as_ref(),
        robot: m.kinematics.as_ref(),
        configuration: &case.configuration,
        inputs: &case.inputs,
    };
    let ode_rk4 = median(small_samples, || {
        timed(|| {
            black_box(common::ode_rk4_svector(sys(), &case.start, m.period, 10));
        })
    });
    let ode_rk4_dv = median(small_samples, || {
        timed(|| {
            black_box(common::ode_rk4_dvector(sys(), &case.start, m.period, 10));
        })
    });
    let ode_end = common::ode_rk4_dvector(sys(), &case.start, m.period, 10);
    let ode_error = common::max_error(&ode_end, &case.exact_end);
    println!(
        "{:<22} {:>8} {:>12.3} {:>12.2} {:>11.2e}",
        "ode_solvers Rk4",
        "svector",
        us(ode_rk4),
        per_point_step(ode_rk4, 10, 10),
        ode_error
    );
    println!(
        "{:<22} {:>8} {:>12.3} {:>12.2} {:>11.2e}",
        "ode_solvers Rk4",
        "dvector",
        us(ode_rk4_dv),
        per_point_step(ode_rk4_dv, 10, 10),
        ode_error
    );
    // Dopri5 at equal accuracy: the loosest tolerance whose error is at most RK4's.
    let mut chosen = None;
    for exp in 3..=14 {
        let tol = 10f64.powi(-exp);
        let end = common::ode_dopri5_svector(sys(), &case.start, m.period, tol);
        let error = common::max_error(&end, &case.exact_end);
        if error <= rk4_error.max(f64::MIN_POSITIVE) || exp == 14 {
            chosen = Some((tol, error));
            break;
        }
    }
    let (tol, dopri_error) = chosen.expect("a tolerance");
    let dopri = median(small_samples, || {
        timed(|| {
            black_box(common::ode_dopri5_svector(
                sys(),
                &case.start,
                m.period,
                tol,
            ));
        })
    });
    println!(
        "{:<22} {:>8} {:>12.3} {:>12.2} {:>11.2e}   (rtol = atol = {tol:.0e})",
        "ode_solvers Dopri5",
        "svector",
        us(dopri),
        per_point_step(dopri, 10, 10),
        dopri_error
    );
    println!(
        "ratios: ode_solvers Rk4 / vislink rk4 = {:.1} (svector), {:.1} (dvector); Dopri5 at equal accuracy / rk4 = {:.1}{}",
        us(ode_rk4) / rk4_small,
        us(ode_rk4_dv) / rk4_small,
        us(dopri) / rk4_small,
        if dopri_error <= rk4_error {
            ""
        } else {
            " (Dopri5 does not reach RK4's error at any tolerance tried)"
        }
    );
    // The ratio to ode_solvers' fastest form, timed period by period alternately so that
    // both see the host in the same state.
    let mut vislink_rk4 = Case::new(m, "rk4", Layout::Points, 10);
    let (mut ours, mut theirs) = (Vec::new(), Vec::new());
    for _ in 0..small_samples {
        ours.push(vislink_rk4.time_period());
        theirs.push(timed(|| {
            black_box(common::ode_rk4_svector(sys(), &case.start, m.period, 10));
        }));
    }
    ours.sort();
    theirs.sort();
    let (ours, theirs) = (ours[ours.len() / 2], theirs[theirs.len() / 2]);
    verdict.check(
        format!(
            "ratio to ode_solvers Rk4, n = 10: vislink rk4 (points) {:.3} us vs ode_solvers Rk4 (svector) {:.3} us, alternating: {:.2}x >= 4x",
            us(ours),
            us(theirs),
            us(theirs) / us(ours)
        ),
        us(theirs) / us(ours) >= 4.0,
    );
    verdict.check(
        format!("rk4, paper scenario: {rk4_small:.3} us <= 1.0 us"),
        rk4_small <= 1.0,
    );
    verdict.check(
        format!(
            "rk4, paper scenario: {:.1}x >= 5x faster than ode_solvers Rk4",
            us(ode_rk4) / rk4_small
        ),
        us(ode_rk4) / rk4_small >= 5.0,
    );
}

/// The median period times (ms) of a dense set, by label and layout.
type Times = HashMap<(&'static str, Layout), f64>;

/// The steady one-thread and two-thread period times (ms) of a dense set, by label.
type Steady = HashMap<&'static str, (f64, f64)>;

/// The rows and the targets of the dense set of `n` points.
fn dense(n: usize, quick: bool, verdict: &mut Verdict) {
    let m = convergence::dense_plane_motion(n).expect("dense motion");
    let samples = match (quick, n) {
        (true, _) => 3,
        (false, n) if n >= 100_000 => 11,
        _ => 101,
    };
    let mut times = dense_cases(&m, n, samples);
    let steady = if n >= 100_000 {
        dense_steady(&m, n, samples)
    } else {
        HashMap::new()
    };
    let bare = dense_displace(&m, n, samples);
    times.insert(("displace", Layout::Cloud), ms(bare));
    let ode = dense_ode_solvers(&m, n, samples, &times);
    if n >= 100_000 {
        dense_speedups(n, &times, &steady, verdict);
    }
    if n == 307_200 {
        dense_targets(&times, ode, verdict);
    }
}

/// Every scheme and layout of the dense table on `m`, timed after a re-initialization.
fn dense_cases(m: &convergence::Motion, n: usize, samples: usize) -> Times {
    let cases = [
        ("rk4", "rk4", Layout::Cloud, 10),
        ("rk4", "rk4", Layout::InverseCloud, 10),
        ("rk4", "rk4", Layout::Points, 10),
        ("rk4-2t", "rk4-2t", Layout::InverseCloud, 10),
        ("abm4", "abm4", Layout::Cloud, 10),
        ("abm4", "abm4", Layout::InverseCloud, 10),
        ("abm4-2t", "abm4-2t", Layout::InverseCloud, 10),
        ("abm4", "abm4", Layout::Points, 10),
        ("bdf4", "bdf4", Layout::Points, 10),
        ("exact", "exact", Layout::Cloud, 10),
        ("exact", "exact", Layout::InverseCloud, 10),
        ("exact-end-of-period", "exact", Layout::Cloud, 1),
        ("exact-end-of-period", "exact", Layout::Points, 1),
        ("exact", "exact", Layout::CloudParallel, 10),
        ("exact-end-of-period", "exact", Layout::CloudParallel, 1),
    ];
    let mut times = HashMap::new();
    for (label, name, layout, substeps) in cases {
        let mut case = Case::new(m, name, layout, substeps);
        let error = case.error();
        let (t, cpu) = common::median_pair(samples, || case.time_period_cpu());
        times.insert((label, layout), ms(t));
        println!(
            "{:>8} {:<24} {:>8} {:>12.3} {:>12.2} {:>11.2e} {:>9.3}",
            n,
            label,
            layout.name(),
            ms(t),
            per_point_step(t, n, 10),
            error,
            ms(cpu)
        );
    }
    times
}

/// The parallel speed-up, in the steady state of a control loop: a period timed after an
/// untimed one, so that each thread finds the state where the threads left it (after a
/// re-initialization on the calling thread, a state that fits in one core's cache is
/// fetched from that core by the other thread).
fn dense_steady(m: &convergence::Motion, n: usize, samples: usize) -> Steady {
    let mut steady = HashMap::new();
    // Each pair's periods alternate, one thread then two, so that both see the host in the
    // same state (a shared host's speed drifts over seconds).
    let pairs = [
        ("exact", Layout::Cloud, "exact", Layout::CloudParallel, 10),
        ("exact", Layout::Cloud, "exact", Layout::CloudParallel, 1),
        (
            "rk4",
            Layout::InverseCloud,
            "rk4-2t",
            Layout::InverseCloud,
            10,
        ),
        (
            "abm4",
            Layout::InverseCloud,
            "abm4-2t",
            Layout::InverseCloud,
            10,
        ),
    ];
    for (one, one_layout, two, two_layout, substeps) in pairs {
        let label = if substeps == 1 {
            "exact-end-of-period"
        } else {
            one
        };
        let mut serial = Case::new(m, one, one_layout, substeps);
        let mut parallel = Case::new(m, two, two_layout, substeps);
        let (mut a, mut b) = (Vec::new(), Vec::new());
        for _ in 0..2 * samples + 1 {
            a.push(serial.time_steady_period());
            b.push(parallel.time_steady_period());
        }
        let (a, a_cpu) = common::median_pair(a.len(), {
            let mut a = a.into_iter();
            move || a.next().expect("a sample")
        });
        let (b, b_cpu) = common::median_pair(b.len(), {
            let mut b = b.into_iter();
            move || b.next().expect("a sample")
        });
        steady.insert(label, (ms(a), ms(b)));
        for (name, layout, t, cpu) in [(one, one_layout, a, a_cpu), (two, two_layout, b, b_cpu)] {
            println!(
                "{:>8} {:<24} {:>8} {:>12.3} {:>12.2} {:>11} {:>9.3}   (steady, alternating; cpu: the process's, every thread)",
                n,
                if substeps == 1 { label } else { name },
                layout.name(),
                ms(t),
                per_point_step(t, n, 10),
                "",
                ms(cpu),
            );
        }
    }
    steady
}

/// The bare rigid transform, one per point: `RigidFeature::displace` on the cloud alone, without
/// the estimator's copy for an all-or-nothing update and its checks.
fn dense_displace(m: &convergence::Motion, n: usize, samples: usize) -> Duration {
    let cloud = Layout::Cloud.feature(m);
    let (mut moving, _) = common::exact_states(m, Layout::Cloud);
    let exact = capability::exact(m.kinematics.as_ref(), "the bench").expect("exact robot");
    let motion = exact
        .displacement(&m.start, &m.inputs[0], m.period)
        .expect("displacement");
    let rigid = capability::rigid(cloud.as_ref(), "the bench").expect("rigid cloud");
    let bare = median(samples, || {
        timed(|| rigid.displace(&mut moving, &motion).expect("displace"))
    });
    println!(
        "{:>8} {:<24} {:>8} {:>12.3} {:>12.2}   (RigidFeature::displace alone, per period)",
        n,
        "one rigid transform",
        "cloud",
        ms(bare),
        per_point_step(bare, n, 1) / 10.0,
    );
    bare
}

/// The best layout's time (ms) of `label` among the cloud, inverse-depth cloud and point
/// layouts, and which.
fn best<'a>(times: &HashMap<(&'a str, Layout), f64>, label: &'a str) -> (f64, Layout) {
    [Layout::Cloud, Layout::InverseCloud, Layout::Points]
        .into_iter()
        .filter_map(|layout| times.get(&(label, layout)).map(|&t| (t, layout)))
        .fold((f64::INFINITY, Layout::Cloud), |a, b| {
            if b.0 < a.0 { b } else { a }
        })
}

/// `ode_solvers` Rk4 on the dense set's identical point system, and its ratio to the best
/// `rk4`; returns its period time.
fn dense_ode_solvers(m: &convergence::Motion, n: usize, samples: usize, times: &Times) -> Duration {
    let case = Case::new(m, "rk4", Layout::Points, 10);
    let feature = Layout::Points.feature(m);
    let ode = median(samples.min(5), || {
        let sys = OdeSystem {
            feature: feature.as_ref(),
            robot: m.kinematics.as_ref(),
            configuration: &case.configuration,
            inputs: &case.inputs,
        };
        timed(|| {
            black_box(common::ode_rk4_dvector(sys, &case.start, m.period, 10));
        })
    });
    let (rk4, _) = best(times, "rk4");
    println!(
        "{:>8} {:<24} {:>8} {:>12.3} {:>12.2}   ratio ode_solvers / rk4 = {:.1}",
        n,
        "ode_solvers Rk4",
        "dvector",
        ms(ode),
        per_point_step(ode, n, 10),
        ms(ode) / rk4
    );
    ode
}

/// The two-thread targets of a large dense set: the steady speed-up of every parallel
/// scheme, with the speed-up after a re-initialization for comparison.
fn dense_speedups(n: usize, times: &Times, steady: &Steady, verdict: &mut Verdict) {
    let after_init = |one: (&str, Layout), two: (&str, Layout)| times[&one] / times[&two];
    let ratios = [
        (
            "rk4 (cloud-rho)",
            "rk4",
            after_init(
                ("rk4", Layout::InverseCloud),
                ("rk4-2t", Layout::InverseCloud),
            ),
        ),
        (
            "abm4 (cloud-rho)",
            "abm4",
            after_init(
                ("abm4", Layout::InverseCloud),
                ("abm4-2t", Layout::InverseCloud),
            ),
        ),
        (
            "exact",
            "exact",
            after_init(("exact", Layout::Cloud), ("exact", Layout::CloudParallel)),
        ),
        (
            "exact-end-of-period",
            "exact-end-of-period",
            after_init(
                ("exact-end-of-period", Layout::Cloud),
                ("exact-end-of-period", Layout::CloudParallel),
            ),
        ),
    ];
    for (what, label, after_init) in ratios {
        let (one, two) = steady[label];
        let speedup = one / two;
        verdict.check(
            format!(
                "{what}, n = {n}: 2 threads {speedup:.2}x >= 1.7x one thread (steady, alternating; {after_init:.2}x after a re-initialization)"
            ),
            speedup >= 1.7,
        );
    }
}

/// The targets of the camera-sized dense set (n = 307200), `ode` being `ode_solvers`
/// Rk4's period time.
fn dense_targets(times: &Times, ode: Duration, verdict: &mut Verdict) {
    let (rk4, rk4_layout) = best(times, "rk4");
    let (abm4, abm4_layout) = best(times, "abm4");
    let (exact, exact_layout) = best(times, "exact");
    let end = times[&("exact-end-of-period", Layout::Cloud)];
    verdict.check(
        format!(
            "rk4, n = 307200: {rk4:.2} ms <= 25 ms (best layout: {})",
            rk4_layout.name()
        ),
        rk4 <= 25.0,
    );
    verdict.check(
        format!(
            "rk4, n = 307200: {:.1}x >= 7x faster than ode_solvers Rk4",
            ms(ode) / rk4
        ),
        ms(ode) / rk4 >= 7.0,
    );
    verdict.check(
        format!(
            "abm4 / rk4, n = 307200: {:.2} <= 0.7 (best layouts: {} / {})",
            abm4 / rk4,
            abm4_layout.name(),
            rk4_layout.name()
        ),
        abm4 / rk4 <= 0.7,
    );
    verdict.check(
        format!("exact end of period, n = 307200: {end:.3} ms <= 1.2 x 0.55 ms"),
        end <= 0.66,
    );
    let bare = times[&("displace", Layout::Cloud)];
    verdict.check(
        format!("one rigid transform per point (displace alone), n = 307200: {bare:.3} ms <= 1.2 x 0.55 ms"),
        bare <= 0.66,
    );
    verdict.check(
        format!(
            "exact every sub-step, n = 307200: {exact:.2} ms <= 6 ms (best layout: {})",
            exact_layout.name()
        ),
        exact <= 6.0,
    );
    let exact_2t = times[&("exact", Layout::CloudParallel)];
    verdict.check(
        format!("exact every sub-step, 2 threads, n = 307200: {exact_2t:.2} ms <= 6 ms"),
        exact_2t <= 6.0,
    );
}
