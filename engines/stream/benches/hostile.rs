//! One image of hostile size fed to a stream estimator: 10⁶ labelled observations refused
//! by the capacity (100,000, the stream replay's), 10⁶ labelled with one label repeated at
//! the end (the duplicate check, `O(k log k)`), 10⁶ unlabelled detections with no live track
//! (nothing to assign), and 100,000 births at once. The goal: each under 2 s.
//!
//! `cargo bench -p vislink-stream --bench hostile`

use criterion::{BatchSize, Criterion, criterion_group, criterion_main};
use std::sync::Arc;
use std::time::Duration;
use vislink_core::Camera;
use vislink_integrators::Rk4;
use vislink_robots::FreeCamera;
use vislink_stream::{Observation, StreamConfig, StreamEstimator};

const K: usize = 1_000_000;

fn estimator(capacity: usize) -> StreamEstimator {
    let mut s = StreamEstimator::new(
        Camera::new(800.0).unwrap(),
        None,
        Arc::new(FreeCamera),
        Box::new(Rk4::new()),
        StreamConfig {
            capacity,
            ..StreamConfig::default()
        },
    )
    .unwrap();
    s.start(0.0, &[0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0]).unwrap();
    s.input(0.0, &[0.0, 0.0, 0.1, 0.0, 0.0, 0.0], &[]).unwrap();
    s
}

fn observations(ids: &[String]) -> Vec<Observation<'_>> {
    ids.iter()
        .enumerate()
        .map(|(i, id)| Observation {
            id,
            x: (i % 1000) as f64 * 0.5,
            y: (i / 1000) as f64 * 0.5,
            z: Some(2.0),
        })
        .collect()
}

fn hostile(c: &mut Criterion) {
    let mut ids: Vec<String> = (0..K).map(|i| format!("track-{i}")).collect();
    let mut group = c.benchmark_group("one image");
    group.sample_size(10);
    group.measurement_time(Duration::from_secs(20));
    let obs = observations(&ids);
    let mut s = estimator(100_000);
    group.bench_function("1e6 labelled, over the capacity", |b| {
        b.iter(|| assert!(s.image(0.1, &obs).is_err()));
    });
    ids[K - 1] = ids[7].clone();
    let obs = observations(&ids);
    let mut s = estimator(K);
    group.bench_function("1e6 labelled, one repeated", |b| {
        b.iter(|| assert!(s.image(0.1, &obs).is_err()));
    });
    let mut unlabelled = observations(&ids);
    for o in &mut unlabelled {
        o.id = "";
    }
    let mut s = estimator(100_000);
    // Each image 2 s after the last: the history (1 s) keeps one at a time.
    let mut t = 0.0;
    group.bench_function("1e6 unlabelled, no track", |b| {
        b.iter(|| {
            t += 2.0;
            assert_eq!(s.image(t, &unlabelled).unwrap().unassigned, K);
        });
    });
    let births = observations(&ids[..100_000]);
    group.bench_function("1e5 births", |b| {
        b.iter_batched(
            || estimator(100_000),
            |mut s| {
                assert_eq!(s.image(0.1, &births).unwrap().born, 100_000);
                s
            },
            BatchSize::PerIteration,
        );
    });
    group.finish();
}

criterion_group!(benches, hostile);
criterion_main!(benches);
