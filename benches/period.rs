//! One control period (N = 10 sub-steps, twist re-evaluated per sub-step) for every built
//! scheme, on the convergence motion's first period with its 6 landmarks.
//!
//! `cargo bench --bench period`

use criterion::{Criterion, criterion_group, criterion_main};
use std::hint::black_box;
use vislink::sim::{SimError, convergence, schemes};
use vislink::{Estimator, EstimatorConfig, Points, TwistMode};

fn one_period(c: &mut Criterion) {
    let m = convergence::strong_superscout_motion().expect("built-in motion");
    let truth = convergence::truth(&m).expect("truth");
    let mut group = c.benchmark_group("control period, 6 points, N = 10");
    for name in schemes::NAMES {
        let scheme = match schemes::by_name(name) {
            Ok(s) => s,
            Err(SimError::SchemeNotBuilt { .. }) => continue,
            Err(e) => panic!("{e}"),
        };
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

criterion_group!(benches, one_period);
criterion_main!(benches);
