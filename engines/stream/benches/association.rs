//! Re-acquisition at hostile sizes, through the stream estimator (one image each, the
//! estimator built and its tracks seen untimed):
//!
//! - `no_track/4000`: one image of 4000 unlabelled detections and no live track (the goal:
//!   under 0.1 s);
//! - `reacquire/800x800`: 800 tracks seen, then one image of their 800 points again without
//!   labels, in another order and a pixel off (the goal: under 1 s);
//! - `reacquire/800x800-drifted`: the same 800 detections moved by a common 40 px shift and
//!   a 2° roll, which the common motion must find.
//!
//! `cargo bench -p vislink-stream --bench association`

use criterion::{BatchSize, Criterion, criterion_group, criterion_main};
use rand::{RngExt, SeedableRng};
use rand_xoshiro::Xoshiro256PlusPlus;
use std::sync::Arc;
use vislink_core::Camera;
use vislink_integrators::Rk4;
use vislink_robots::FreeCamera;
use vislink_stream::{Observation, StreamConfig, StreamEstimator};

fn estimator() -> StreamEstimator {
    let mut stream = StreamEstimator::new(
        Camera::new(500.0).expect("camera"),
        None,
        Arc::new(FreeCamera),
        Box::new(Rk4::new()),
        StreamConfig {
            capacity: 100_000,
            ..StreamConfig::default()
        },
    )
    .expect("estimator");
    stream
        .start(0.0, &[0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0])
        .expect("start");
    stream
}

/// `n` points spread over a 640 x 480 image.
fn points(n: usize, seed: u64) -> Vec<(f64, f64)> {
    let mut s = Xoshiro256PlusPlus::seed_from_u64(seed);
    (0..n)
        .map(|_| {
            (
                640.0 * s.random::<f64>() - 320.0,
                480.0 * s.random::<f64>() - 240.0,
            )
        })
        .collect()
}

fn unlabelled(points: &[(f64, f64)]) -> Vec<Observation<'_>> {
    points
        .iter()
        .map(|&(x, y)| Observation {
            id: "",
            x,
            y,
            z: None,
        })
        .collect()
}

/// The estimator after seeing `tracks` labelled at t = 0.
fn seen(tracks: &[(f64, f64)], ids: &[String]) -> StreamEstimator {
    let mut stream = estimator();
    let observations: Vec<Observation<'_>> = tracks
        .iter()
        .zip(ids)
        .map(|(&(x, y), id)| Observation {
            id,
            x,
            y,
            z: Some(3.0),
        })
        .collect();
    stream.image(0.0, &observations).expect("labelled image");
    stream.input(0.0, &[0.0; 6], &[]).expect("inputs");
    stream
}

fn association(c: &mut Criterion) {
    let mut group = c.benchmark_group("association");
    group.sample_size(10);
    let detections = points(4000, 3);
    let image = unlabelled(&detections);
    group.bench_function("no_track/4000", |b| {
        b.iter_batched(
            estimator,
            |mut stream| stream.image(0.0, &image).expect("image").unassigned,
            BatchSize::LargeInput,
        )
    });
    let tracks = points(800, 7);
    let ids: Vec<String> = (0..tracks.len()).map(|i| format!("t{i}")).collect();
    let mut s = Xoshiro256PlusPlus::seed_from_u64(19);
    let back: Vec<(f64, f64)> = (0..tracks.len())
        .map(|k| tracks[(k * 7) % tracks.len()])
        .map(|(x, y)| (x + s.random::<f64>() - 0.5, y + s.random::<f64>() - 0.5))
        .collect();
    let (c2, s2) = (2f64.to_radians().cos(), 2f64.to_radians().sin());
    let drifted: Vec<(f64, f64)> = back
        .iter()
        .map(|&(x, y)| (c2 * x - s2 * y + 40.0, s2 * x + c2 * y - 25.0))
        .collect();
    for (name, back) in [("800x800", &back), ("800x800-drifted", &drifted)] {
        let image = unlabelled(back);
        group.bench_function(format!("reacquire/{name}"), |b| {
            b.iter_batched(
                || seen(&tracks, &ids),
                |mut stream| stream.image(0.1, &image).expect("image").associated,
                BatchSize::LargeInput,
            )
        });
        // What the image did, once, for the record.
        let mut stream = seen(&tracks, &ids);
        let report = stream.image(0.1, &image).expect("image");
        let correction = stream.last_association().correction;
        println!(
            "{name}: {} of {} associated, corrected {:?}",
            report.associated,
            back.len(),
            correction.map(|c| (c.corrected, c.scores.identity, c.scores.correction))
        );
    }
    group.finish();
}

criterion_group!(benches, association);
criterion_main!(benches);
