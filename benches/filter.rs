//! The extended Kalman filter's cost (`ekf`), in two parts.
//!
//! First, at scale: a filter of 300 tracked points (900 states, a full image of 300
//! points), the structured prediction and faer's update against the hand-written
//! reference of the same filter ([`Algebra::HandWritten`]), and BDF4's Newton solve of a
//! large dense block by faer's LU against nalgebra's, all in one
//! run, with the verdicts of the performance targets (`[met]` / `[NOT met]`): the
//! prediction at least 10 times faster, the update at least 4 times.
//!
//! Then criterion on the paper scenario's 10 points (30 states), N = 10 sub-steps, varying
//! twist: one prediction over a control period (the mean by `rk4` or `exact`, the
//! covariance by the sub-stepped transition), one update with a full image (the per-point
//! fault tests, then the fusion, Joseph form), next to the plain `rk4` estimator's period.
//!
//! Last, the stream filter over a tracker's cloud at a real recording's scale
//! ([`cloud`]: 24 s, about 4,900 tracks born and up to about 570 live, images at 30 Hz, the
//! twist at 100 Hz): the whole run timed on one core against real time (the target: under
//! 24 s) and its peak heap measured (the target: under 200 MB), next to the plain `rk4`
//! stream over the same events, then criterion on the filter's whole run.
//!
//! `cargo bench -p vislink-benches --bench filter` (set `VISLINK_FILTER_QUICK=1` for fewer samples)

mod cloud;
mod common;

use criterion::Criterion;
use std::alloc::{GlobalAlloc, Layout, System};
use std::hint::black_box;
use std::sync::Arc;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::{Duration, Instant};
use vislink::Camera;
use vislink::FreeCamera;
use vislink::filter::{Algebra, Ekf, EkfConfig, NoiseModel};
use vislink::registry::schemes;
use vislink::stream::{Observation, StreamConfig, StreamEstimator, StreamFilter};
use vislink::{Estimator, EstimatorConfig, Points, Reconstructor, TwistMode};
use vislink_sim::convergence;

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
/// without blocks, e.g. `FnSystem`): faer's blocked LU (the scheme's) against nalgebra's
/// dynamic LU (which allocates its matrix: the textbook loop order, for scale).
fn newton_solve(quick: bool) {
    use vislink::integrators::linear::FaerLu;
    const N: usize = 600;
    let (beta_h, samples) = (12.0 / 25.0 * 0.005, if quick { 3 } else { 11 });
    let jacobian: Vec<f64> = (0..N * N)
        .map(|k| (((k / N) * 37 + (k % N) * 11) % 101) as f64 / 50.0 - 1.0)
        .collect();
    let matrix: Vec<f64> = (0..N * N)
        .map(|k| if k / N == k % N { 1.0 } else { 0.0 } - beta_h * jacobian[k])
        .collect();
    let rhs: Vec<f64> = (0..N).map(|i| (i as f64 * 0.1).sin()).collect();
    let mut hand = (
        nalgebra::DMatrix::from_row_slice(N, N, &matrix),
        rhs.clone(),
    );
    let reference = median_of(
        samples,
        &mut hand,
        |(_, x)| x.copy_from_slice(&rhs),
        |(a, x)| {
            let mut b = nalgebra::DVectorViewMut::from_slice(x, N);
            assert!(a.clone().lu().solve_mut(&mut b), "nalgebra lu");
        },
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
        "bdf4 Newton solve, one dense {N} x {N} block: nalgebra LU {:.3} ms, faer LU {:.3} ms (CPU), \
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

/// The heap's live bytes and their peak since the last [`reset_peak`].
static LIVE: AtomicUsize = AtomicUsize::new(0);
static PEAK: AtomicUsize = AtomicUsize::new(0);

/// The system allocator, tracking the live heap and its peak.
struct PeakAllocator;

#[allow(unsafe_code)]
// SAFETY: forwards every call to the system allocator unchanged.
unsafe impl GlobalAlloc for PeakAllocator {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        let live = LIVE.fetch_add(layout.size(), Ordering::Relaxed) + layout.size();
        PEAK.fetch_max(live, Ordering::Relaxed);
        // SAFETY: same contract as the caller's.
        unsafe { System.alloc(layout) }
    }

    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        LIVE.fetch_sub(layout.size(), Ordering::Relaxed);
        // SAFETY: same contract as the caller's.
        unsafe { System.dealloc(ptr, layout) }
    }

    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        if new_size >= layout.size() {
            let live = LIVE.fetch_add(new_size - layout.size(), Ordering::Relaxed)
                + (new_size - layout.size());
            PEAK.fetch_max(live, Ordering::Relaxed);
        } else {
            LIVE.fetch_sub(layout.size() - new_size, Ordering::Relaxed);
        }
        // SAFETY: same contract as the caller's.
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: PeakAllocator = PeakAllocator;

/// The live heap now, the peak restarted from it.
fn reset_peak() -> usize {
    let live = LIVE.load(Ordering::Relaxed);
    PEAK.store(live, Ordering::Relaxed);
    live
}

/// What one run over the cloud did.
struct CloudRun {
    timing: Timing,
    /// The peak heap above the heap before the run (the estimator and its history), bytes.
    heap: usize,
    births: u64,
    max_live: usize,
    flagged: u64,
    observations: u64,
}

/// The stream estimator over the whole cloud: with the filter (`filtered`) or plain `rk4`.
fn run_cloud(cloud: &cloud::Cloud, filtered: bool) -> CloudRun {
    let before = reset_peak();
    let (t0, c0) = (Instant::now(), common::cpu_time());
    let camera = Camera::new(cloud::FOCAL)
        .and_then(|c| c.with_image_size(cloud::WIDTH, cloud::HEIGHT))
        .and_then(|c| c.with_principal_point(cloud::WIDTH / 2.0, cloud::HEIGHT / 2.0))
        .expect("camera");
    let integrator = schemes::by_name("rk4").expect("scheme");
    let config = StreamConfig::default();
    let mut stream = if filtered {
        let noise = NoiseModel {
            features_px: 1.0,
            inputs_rel: 0.05,
            depth_rel: Some(0.3),
        };
        StreamEstimator::with_filter(
            camera,
            None,
            Arc::new(FreeCamera),
            integrator,
            config,
            StreamFilter {
                birth_depth: Some(3.0),
                ..StreamFilter::new(noise)
            },
        )
    } else {
        StreamEstimator::new(camera, None, Arc::new(FreeCamera), integrator, config)
    }
    .expect("stream");
    stream
        .start(0.0, &[0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0])
        .expect("start");
    let (mut max_live, mut observations, mut image) = (0, 0u64, Vec::new());
    for event in &cloud.events {
        match event {
            cloud::Event::Input { t, twist } => stream.input(*t, twist, &[]).expect("input"),
            cloud::Event::Image {
                t,
                observations: seen,
            } => {
                image.clear();
                image.extend(seen.iter().map(|&(label, x, y, z, at_birth)| Observation {
                    id: &cloud.labels[label],
                    x,
                    y,
                    // The plain scheme takes every observation's depth (a track it buried
                    // may be seen again), the filter a birth's, where there is one.
                    z: if filtered { at_birth } else { Some(z) },
                }));
                observations += image.len() as u64;
                stream.image(*t, &image).expect("image");
                max_live = max_live.max(stream.tracks().len());
            }
        }
    }
    let counters = stream.counters();
    let timing = Timing {
        wall: t0.elapsed(),
        cpu: common::cpu_time() - c0,
    };
    drop(stream);
    CloudRun {
        timing,
        heap: PEAK.load(Ordering::Relaxed) - before,
        births: counters.births,
        max_live,
        flagged: counters.flagged,
        observations,
    }
}

/// The stream filter over the cloud, against real time and the memory budget.
fn cloud_figures(c: &mut Criterion, quick: bool) {
    const DURATION: f64 = 24.0;
    let cloud = cloud::cloud(DURATION);
    let verdict = |met: bool| if met { "[met]" } else { "[NOT met]" };
    for filtered in [true, false] {
        let run = run_cloud(&cloud, filtered);
        let name = if filtered { "ekf" } else { "rk4" };
        let (wall, cpu) = (run.timing.wall.as_secs_f64(), run.timing.cpu.as_secs_f64());
        let mb = run.heap as f64 / 1e6;
        println!(
            "cloud of {DURATION} s, {name}: {} births, up to {} live, {} observations ({} \
             flagged): {wall:.2} s wall, {cpu:.2} s CPU, {mb:.1} MB peak heap",
            run.births, run.max_live, run.observations, run.flagged
        );
        if filtered {
            println!(
                "  ekf faster than real time (CPU < {DURATION} s): {}; under 200 MB: {}",
                verdict(cpu < DURATION),
                verdict(mb < 200.0)
            );
        }
    }
    let mut group = c.benchmark_group("ekf stream cloud 24 s");
    group.sample_size(10);
    if quick {
        group.measurement_time(Duration::from_secs(1));
    }
    group.bench_function("whole run", |b| {
        b.iter(|| black_box(run_cloud(&cloud, true).births))
    });
    group.finish();
}

fn main() {
    let quick = std::env::var_os("VISLINK_FILTER_QUICK").is_some();
    let cloud_only = std::env::var_os("VISLINK_FILTER_CLOUD_ONLY").is_some();
    let mut c = Criterion::default().configure_from_args();
    if !cloud_only {
        at_scale(quick);
        filter(&mut c);
    }
    cloud_figures(&mut c, quick);
    c.final_summary();
}
