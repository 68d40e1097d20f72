//! One control period (N = 10 sub-steps, twist re-evaluated per sub-step) for every built
//! scheme: on the convergence motion's first period with its 6 landmarks, and on the paper
//! scenario (10 points on an elliptic planar target, slow inputs, Ts = 0.05 s) with both
//! point layouts, next to `ode_solvers` on the identical point system.
//!
//! `cargo bench -p vislink-benches --bench period`

mod common;

use common::{Case, Layout, OdeSystem};
use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use std::hint::black_box;
use std::time::{Duration, Instant};
use vislink::registry::schemes;
use vislink::{Estimator, EstimatorConfig, Points, Reconstructor, TwistMode};
use vislink_sim::convergence;

fn one_period(c: &mut Criterion) {
    let m = convergence::strong_superscout_motion().expect("built-in motion");
    let truth = convergence::truth(&m).expect("truth");
    let mut group = c.benchmark_group("control period, 6 points, N = 10");
    for name in schemes::NAMES {
        let scheme = schemes::by_name(name).expect("a built-in scheme");
        let mut e = Estimator::new(
            Box::new(Points::new(m.world.camera, m.world.landmarks.len())),
            Box::new(m.kinematics.clone()),
            scheme,
            EstimatorConfig {
                substeps: 10,
                twist_mode: TwistMode::Varying,
            },
        )
        .expect("estimator");
        group.bench_function(name, |b| {
            b.iter(|| {
                e.initialize(0.0, &truth[0], &m.start).expect("initialize");
                e.predict(black_box(&m.inputs[0]), black_box(m.period))
                    .expect("predict");
                black_box(e.state()[0])
            })
        });
    }
    group.finish();
}

/// Times `iters` control periods, each after an untimed re-initialization.
fn periods(case: &mut Case, iters: u64) -> Duration {
    (0..iters).map(|_| case.time_period()).sum()
}

fn paper_scenario(c: &mut Criterion) {
    let m = convergence::paper_like_motion().expect("paper-like motion");
    let mut group = c.benchmark_group("paper scenario, 10 points, N = 10");
    group.throughput(Throughput::Elements(10 * 10));
    group.warm_up_time(Duration::from_secs(1));
    group.measurement_time(Duration::from_secs(2));
    for layout in [Layout::Points, Layout::Cloud, Layout::InverseCloud] {
        for name in schemes::NAMES.iter().chain(&schemes::VARIANTS) {
            let mut case = Case::new(&m, name, layout, 10);
            group.bench_function(format!("{name}/{}", layout.name()), |b| {
                b.iter_custom(|iters| periods(&mut case, iters))
            });
        }
        let mut case = Case::new(&m, "exact", layout, 1);
        group.bench_function(format!("exact-end-of-period/{}", layout.name()), |b| {
            b.iter_custom(|iters| periods(&mut case, iters))
        });
    }
    let case = Case::new(&m, "rk4", Layout::Points, 10);
    let feature = Layout::Points.feature(&m);
    let sys = || OdeSystem {
        feature: feature.as_ref(),
        robot: m.kinematics.as_ref(),
        configuration: &case.configuration,
        inputs: &case.inputs,
    };
    group.bench_function("ode_solvers-rk4/svector", |b| {
        b.iter_custom(|iters| {
            let t0 = Instant::now();
            for _ in 0..iters {
                black_box(common::ode_rk4_svector(sys(), &case.start, m.period, 10));
            }
            t0.elapsed()
        })
    });
    group.bench_function("ode_solvers-rk4/dvector", |b| {
        b.iter_custom(|iters| {
            let t0 = Instant::now();
            for _ in 0..iters {
                black_box(common::ode_rk4_dvector(sys(), &case.start, m.period, 10));
            }
            t0.elapsed()
        })
    });
    group.finish();
}

criterion_group!(benches, one_period, paper_scenario);
criterion_main!(benches);
