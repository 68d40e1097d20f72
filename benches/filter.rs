//! The extended Kalman filter's cost (`ekf`) on the paper scenario's 10 points
//! (30 states), N = 10 sub-steps, varying twist: one prediction over a control period (the
//! mean by `rk4` or `exact`, the covariance by the sub-stepped transition), one update with
//! a full image (the per-point fault tests, then the fusion, Joseph form), next to the plain
//! `rk4` estimator's period.
//!
//! `cargo bench --bench filter`

use criterion::{Criterion, criterion_group, criterion_main};
use std::hint::black_box;
use vislink::filter::{Ekf, EkfConfig, NoiseModel};
use vislink::sim::convergence;
use vislink::tools::schemes;
use vislink::{Estimator, EstimatorConfig, Points, TwistMode};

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

criterion_group!(benches, filter);
criterion_main!(benches);
