//! The extended Kalman filter's cost (`ekf`), in two parts.
//!
//! First, at scale: a filter of 300 tracked points (900 states, a full image of 300
//! points), the structured prediction and faer's update against the hand-written
//! reference of the same filter ([`Algebra::HandWritten`]), and BDF4's Newton solve of a
//! large dense block by faer's LU against `vislink_integrators::linear::lu_solve`, all in one
//! run, with the verdicts of the performance targets (`[met]` / `[NOT met]`): the
//! prediction at least 10 times faster, the update at least 4 times.
//!
//! Then criterion on the paper scenario's 10 points (30 states), N = 10 sub-steps, varying
//! twist: one prediction over a control period (the mean by `rk4` or `exact`, the
//! covariance by the sub-stepped transition), one update with a full image (the per-point
//! fault tests, then the fusion, Joseph form), next to the plain `rk4` estimator's period.
//!
//! `cargo bench --bench filter` (set `VISLINK_FILTER_QUICK=1` for fewer samples)

mod common;

use criterion::Criterion;
use std::hint::black_box;
use std::time::{Duration, Instant};
use vislink::filter::{Algebra, Ekf, EkfConfig, NoiseModel};
use vislink::sim::convergence;
use vislink::tools::schemes;
use vislink::{Estimator, EstimatorConfig, Points, TwistMode};

/// One timing: the wall-clock time and the thread's CPU time ([`common::cpu_time`]).
#[derive(Clone, Copy)]
struct Timing {
    wall: Duration,
    cpu: Duration,
}

/// The medians (wall and CPU, each on its own) of `samples` timings of `run` on `state`,
/// each after an untimed `setup`.
fn median_of<S>(
    samples: usize,
    state: &mut S,
    mut setup: impl FnMut(&mut S),
    mut run: impl FnMut(&mut S),
) -> Timing {
    let (mut wall, mut cpu): (Vec<Duration>, Vec<Duration>) = (0..samples)
        .map(|_| {
            setup(state);
            let (t0, c0) = (Instant::now(), common::cpu_time());
            run(state);
            (t0.elapsed(), common::cpu_time() - c0)
        })
        .unzip();
    wall.sort();
    cpu.sort();
    Timing {
        wall: wall[samples / 2],
        cpu: cpu[samples / 2],
    }
}

fn ms(d: Duration) -> f64 {
    d.as_secs_f64() * 1e3
}

/// Prints one verdict line: the label, both times, the ratio and the target. The ratio is
/// that of the CPU times (the machine's cores are shared: the wall times include waits for
/// a core), the wall-clock ratio beside it.
fn verdict(label: &str, reference: Timing, fast: Timing, target: f64) -> bool {
    let ratio = reference.cpu.as_secs_f64() / fast.cpu.as_secs_f64();
    let wall = reference.wall.as_secs_f64() / fast.wall.as_secs_f64();
    let met = ratio >= target;
    println!(
        "[{}] \"{label}\": {:.3} ms against {:.3} ms hand-written (CPU), {ratio:.1}x faster \
         (target >= {target}x); wall {:.3} ms against {:.3} ms, {wall:.1}x",
        if met { "met" } else { "NOT met" },
        ms(fast.cpu),
        ms(reference.cpu),
        ms(fast.wall),
        ms(reference.wall),
    );
    met
}

/// The largest `|a_i − b_i|` relative to the largest `|b_i|`.
fn relative_difference(a: &[f64], b: &[f64]) -> f64 {
    let scale = b.iter().fold(0.0f64, |s, v| s.max(v.abs()));
    a.iter()
        .zip(b)
        .fold(0.0f64, |s, (x, y)| s.max((x - y).abs()))
        / scale
}

/// The 300-point filter, hand-written against fast, and BDF4's large dense solve.
fn at_scale(quick: bool) {
    const TRACKS: usize = 300;
    let m = convergence::dense_plane_motion(TRACKS).expect("dense plane");
    let truth = convergence::truth(&m).expect("truth");
    let config = EkfConfig {
        substeps: 10,
        twist_mode: TwistMode::Varying,
        ..EkfConfig::default()
    };
    let noise = NoiseModel {
        features_px: 0.5,
        inputs_rel: 0.02,
        depth_rel: Some(0.5),
    };
    let build = |algebra: Algebra| {
        let mut ekf = Ekf::new(
            Box::new(Points::new(m.world.camera, TRACKS)),
            Box::new(m.kinematics.clone()),
            schemes::by_name("rk4").expect("scheme"),
            config,
            noise,
        )
        .expect("filter");
        ekf.set_algebra(algebra);
        ekf
    };
    // A dense covariance, as in a running filter: a few periods with images.
    let mut warm = build(Algebra::Fast);
    warm.initialize(0.0, &truth[0], &m.start)
        .expect("initialize");
    for k in 0..3 {
        warm.predict(&m.inputs[k], m.period).expect("predict");
        warm.update(&truth[k + 1], None).expect("update");
    }
    let (state, covariance) = (warm.state().to_vec(), warm.covariance().to_vec());
    let (inputs, image) = (&m.inputs[3], &truth[4]);
    let dim = state.len();
    println!(
        "ekf at scale: {TRACKS} tracked points ({dim} states), rk4, N = 10, a full image of {TRACKS} points"
    );
    println!(
        "(medians of single calls, each after an untimed re-initialization; the thread's CPU time, wall time beside)"
    );
    let mut results = Vec::new();
    for algebra in [Algebra::HandWritten, Algebra::Fast] {
        let mut ekf = build(algebra);
        let reset = |ekf: &mut Ekf| {
            ekf.initialize(0.0, &state, &m.start).expect("initialize");
            ekf.set_covariance(&covariance).expect("covariance");
        };
        let samples = match (algebra, quick) {
            (Algebra::HandWritten, true) => 3,
            (Algebra::HandWritten, false) => 7,
            (_, true) => 5,
            (_, false) => 21,
        };
        let predict = median_of(samples * 3, &mut ekf, reset, |ekf| {
            ekf.predict(black_box(inputs), black_box(m.period))
                .expect("predict")
        });
        let predicted = ekf.covariance().to_vec();
        let update = median_of(samples, &mut ekf, reset, |ekf| {
            black_box(ekf.update(black_box(image), None).expect("update"));
        });
        let updated = ekf.covariance().to_vec();
        let name = if algebra == Algebra::Fast {
            "structured + faer"
        } else {
            "hand-written"
        };
        println!(
            "{name:<18} predict {:>9.3} ms (wall {:>9.3})   update {:>9.3} ms (wall {:>9.3})",
            ms(predict.cpu),
            ms(predict.wall),
            ms(update.cpu),
            ms(update.wall),
        );
        results.push((predict, update, predicted, updated));
    }
    let (reference, fast) = (&results[0], &results[1]);
    println!(
        "agreement: predicted covariance {:.1e}, updated covariance {:.1e} (largest difference / largest entry)",
        relative_difference(&fast.2, &reference.2),
        relative_difference(&fast.3, &reference.3),
    );
    verdict(
        &format!("ekf predict, {TRACKS} tracks"),
        reference.0,
        fast.0,
        10.0,
    );
    verdict(
        &format!("ekf update, {TRACKS} tracks"),
        reference.1,
        fast.1,
        4.0,
    );
    newton_solve(quick);
    println!();
}

/// BDF4's Newton solve of one large dense block `I − β h J` (the layout of a system
/// without blocks, e.g. `FnSystem`), hand-written LU against faer's.
fn newton_solve(quick: bool) {
    use vislink::integrators::linear::{FaerLu, lu_solve};
    const N: usize = 600;
    let (beta_h, samples) = (12.0 / 25.0 * 0.005, if quick { 3 } else { 11 });
    let jacobian: Vec<f64> = (0..N * N)
        .map(|k| (((k / N) * 37 + (k % N) * 11) % 101) as f64 / 50.0 - 1.0)
        .collect();
    let matrix: Vec<f64> = (0..N * N)
        .map(|k| if k / N == k % N { 1.0 } else { 0.0 } - beta_h * jacobian[k])
        .collect();
    let rhs: Vec<f64> = (0..N).map(|i| (i as f64 * 0.1).sin()).collect();
    let mut hand = (matrix.clone(), rhs.clone(), vec![0; N]);
    let reference = median_of(
        samples,
        &mut hand,
        |(a, x, _)| {
            a.copy_from_slice(&matrix);
            x.copy_from_slice(&rhs);
        },
        |(a, x, pivots)| lu_solve(a, N, pivots, x, 1.0, "bench").expect("lu"),
    );
    let mut faer = (FaerLu::new(), rhs.clone());
    let fast = median_of(
        samples,
        &mut faer,
        |(_, y)| y.copy_from_slice(&rhs),
        |(lu, y)| lu.solve(&matrix, N, y, 1.0, "bench").expect("faer lu"),
    );
    let (x, y) = (&hand.1, &faer.1);
    println!(
        "bdf4 Newton solve, one dense {N} x {N} block: hand-written LU {:.3} ms, faer LU {:.3} ms (CPU), \
         {:.1}x faster (wall {:.3} and {:.3} ms); solutions agree to {:.1e}",
        ms(reference.cpu),
        ms(fast.cpu),
        reference.cpu.as_secs_f64() / fast.cpu.as_secs_f64(),
        ms(reference.wall),
        ms(fast.wall),
        relative_difference(y, x),
    );
}

fn filter(c: &mut Criterion) {
    let m = convergence::paper_like_motion().expect("paper-like motion");
    let truth = convergence::truth(&m).expect("truth");
    let n = m.world.landmarks.len();
    let config = EkfConfig {
        substeps: 10,
        twist_mode: TwistMode::Varying,
        ..EkfConfig::default()
    };
    let noise = NoiseModel {
        features_px: 0.5,
        inputs_rel: 0.02,
        depth_rel: Some(0.5),
    };
    let mut group = c.benchmark_group(format!("ekf, paper scenario, {n} points, N = 10"));
    for predictor in ["rk4", "exact"] {
        let mut ekf = Ekf::new(
            Box::new(Points::new(m.world.camera, n)),
            Box::new(m.kinematics.clone()),
            schemes::by_name(predictor).expect("scheme"),
            config,
            noise,
        )
        .expect("filter");
        ekf.initialize(0.0, &truth[0], &m.start)
            .expect("initialize");
        group.bench_function(format!("predict ({predictor})"), |b| {
            b.iter(|| {
                ekf.initialize(0.0, &truth[0], &m.start)
                    .expect("initialize");
                ekf.predict(black_box(&m.inputs[0]), black_box(m.period))
                    .expect("predict");
                black_box(ekf.state()[0])
            })
        });
    }
    let mut ekf = Ekf::new(
        Box::new(Points::new(m.world.camera, n)),
        Box::new(m.kinematics.clone()),
        schemes::by_name("rk4").expect("scheme"),
        config,
        noise,
    )
    .expect("filter");
    ekf.initialize(0.0, &truth[0], &m.start)
        .expect("initialize");
    ekf.predict(&m.inputs[0], m.period).expect("predict");
    let (state, covariance) = (ekf.state().to_vec(), ekf.covariance().to_vec());
    group.bench_function("update (full image)", |b| {
        b.iter(|| {
            ekf.initialize(0.0, &state, &m.start).expect("initialize");
            ekf.set_covariance(&covariance).expect("covariance");
            black_box(ekf.update(black_box(&truth[1]), None).expect("update"))
        })
    });
    group.bench_function("re-initialize (the update's baseline)", |b| {
        b.iter(|| {
            ekf.initialize(0.0, &state, &m.start).expect("initialize");
            ekf.set_covariance(&covariance).expect("covariance");
            black_box(ekf.state()[0])
        })
    });
    let mut plain = Estimator::new(
        Box::new(Points::new(m.world.camera, n)),
        Box::new(m.kinematics.clone()),
        schemes::by_name("rk4").expect("scheme"),
        EstimatorConfig {
            substeps: 10,
            twist_mode: TwistMode::Varying,
        },
    )
    .expect("estimator");
    group.bench_function("plain rk4 period (for comparison)", |b| {
        b.iter(|| {
            plain
                .initialize(0.0, &truth[0], &m.start)
                .expect("initialize");
            plain
                .predict(black_box(&m.inputs[0]), black_box(m.period))
                .expect("predict");
            black_box(plain.state()[0])
        })
    });
    group.finish();
}

fn main() {
    at_scale(std::env::var_os("VISLINK_FILTER_QUICK").is_some());
    let mut c = Criterion::default().configure_from_args();
    filter(&mut c);
    c.final_summary();
}
