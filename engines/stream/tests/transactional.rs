//! A refused image changes nothing: after it, the estimator is bit for bit the one that never
//! saw it (time, state, covariance, tracks, counters, history), and it accepts inputs earlier
//! than the refused image. Checked for an image on time and a late one, with a plain scheme
//! and with the filter, on the exact geometry of a camera translating past fixed points.

use std::sync::Arc;
use vislink_core::Camera;
use vislink_filter::NoiseModel;
use vislink_integrators::Rk4;
use vislink_robots::FreeCamera;
use vislink_stream::{Observation, StreamConfig, StreamEstimator, StreamFilter};

const F: f64 = 800.0;
/// The camera's velocity, m/s (no rotation).
const V: [f64; 6] = [0.15, -0.05, 0.4, 0.0, 0.0, 0.0];
const POINTS: [[f64; 3]; 3] = [[0.3, 0.2, 3.0], [-0.4, 0.1, 4.0], [0.1, -0.3, 2.5]];
const START: [f64; 7] = [0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0];

/// Point `i` as the camera sees it at `t`: `(X, Y, z)`.
fn truth(i: usize, t: f64) -> [f64; 3] {
    let p = POINTS[i];
    let c = [p[0] - V[0] * t, p[1] - V[1] * t, p[2] - V[2] * t];
    [F * c[0] / c[2], F * c[1] / c[2], c[2]]
}

fn estimator(filter: bool, capacity: usize) -> StreamEstimator {
    let config = StreamConfig {
        capacity,
        ..StreamConfig::default()
    };
    let camera = Camera::new(F).unwrap();
    let stream = if filter {
        let noise = NoiseModel {
            features_px: 0.5,
            inputs_rel: 0.01,
            depth_rel: Some(0.3),
        };
        StreamEstimator::with_filter(
            camera,
            None,
            Arc::new(FreeCamera),
            Box::new(Rk4::new()),
            config,
            StreamFilter::new(noise),
        )
    } else {
        StreamEstimator::new(
            camera,
            None,
            Arc::new(FreeCamera),
            Box::new(Rk4::new()),
            config,
        )
    };
    let mut stream = stream.unwrap();
    stream.start(0.0, &START).unwrap();
    stream.input(0.0, &V, &[]).unwrap();
    stream
}

/// The image of points `which` at `t`, with their depths if `depth`.
fn image(s: &mut StreamEstimator, t: f64, which: &[usize], depth: bool) {
    let ids: Vec<String> = which.iter().map(|i| format!("p{i}")).collect();
    let obs: Vec<Observation<'_>> = which
        .iter()
        .zip(&ids)
        .map(|(&i, id)| {
            let [x, y, z] = truth(i, t);
            Observation {
                id,
                x,
                y,
                z: depth.then_some(z),
            }
        })
        .collect();
    s.image(t, &obs).unwrap();
}

/// Everything observable of `s` equals `r`'s, bit for bit.
fn same(s: &StreamEstimator, r: &StreamEstimator) {
    assert_eq!(s.time().to_bits(), r.time().to_bits());
    assert_eq!(s.configuration(), r.configuration());
    assert_eq!(s.tracks(), r.tracks());
    assert_eq!(s.state(), r.state());
    assert_eq!(s.covariance(), r.covariance());
    assert_eq!(s.counters(), r.counters());
    assert_eq!(s.last_association(), r.last_association());
}

/// Runs the same events through `s` and `r`, `refuse` fed to `s` only (it must be refused).
fn check(filter: bool, refuse: impl Fn(&mut StreamEstimator) -> String, expected: &str) {
    let mut s = estimator(filter, 3);
    let mut r = estimator(filter, 3);
    for e in [&mut s, &mut r] {
        image(e, 0.1, &[0, 1], true);
        e.input(0.2, &V, &[]).unwrap();
        image(e, 0.3, &[0, 1], false);
        e.input(0.4, &V, &[]).unwrap();
    }
    let message = refuse(&mut s);
    assert!(message.contains(expected), "{message}");
    same(&s, &r);
    // An input earlier than the refused image, then a late image into the history, and the
    // two estimators go on equal.
    for e in [&mut s, &mut r] {
        e.input(0.45, &V, &[]).unwrap();
        image(e, 0.35, &[0, 1], false);
        image(e, 0.5, &[0, 1], false);
        e.advance(0.6).unwrap();
    }
    same(&s, &r);
    let [x, y, _] = s.track("p0").unwrap();
    let [tx, ty, _] = truth(0, 0.6);
    assert!((x - tx).abs() < 1e-6 && (y - ty).abs() < 1e-6);
}

/// An image at `t` of every point, `p2` born among them, each with depth `depth`, and one more
/// new label than the capacity allows if `overfull` (refused before any work).
fn refused_image(s: &mut StreamEstimator, t: f64, overfull: bool, depth: bool) -> String {
    let mut obs: Vec<Observation<'_>> = (0..3)
        .map(|i| {
            let [x, y, z] = truth(i, t);
            Observation {
                id: ["p0", "p1", "p2"][i],
                x,
                y,
                z: depth.then_some(z),
            }
        })
        .collect();
    if overfull {
        obs.push(Observation {
            id: "p3",
            x: 1.0,
            y: 2.0,
            z: Some(2.0),
        });
    }
    s.image(t, &obs).unwrap_err().to_string()
}

#[test]
fn an_image_over_the_capacity_changes_nothing() {
    for filter in [false, true] {
        // On time (the estimator integrates to t = 0.5 first), then late (t = 0.35: the
        // history is rewound and the events since re-applied).
        check(filter, |s| refused_image(s, 0.5, true, true), "capacity");
        check(filter, |s| refused_image(s, 0.35, true, true), "capacity");
    }
}

#[test]
fn a_depth_the_filter_does_not_fuse_changes_nothing() {
    // The filter refuses a depth given for a live track, after it has integrated to the image.
    check(
        true,
        |s| refused_image(s, 0.5, false, true),
        "does not fuse",
    );
    check(
        true,
        |s| refused_image(s, 0.35, false, true),
        "does not fuse",
    );
}

/// Two births at `t` that, with the two live tracks, exceed the capacity of 3: refused after
/// the estimator has integrated to the image (a late one: after the rewind).
fn births_over_the_capacity(s: &mut StreamEstimator, t: f64) -> String {
    let obs: Vec<Observation<'_>> = ["p2", "p3"]
        .iter()
        .map(|id| {
            let [x, y, z] = truth(2, t);
            Observation {
                id,
                x,
                y,
                z: Some(z),
            }
        })
        .collect();
    s.image(t, &obs).unwrap_err().to_string()
}

#[test]
fn births_over_the_capacity_after_the_integration_change_nothing() {
    for filter in [false, true] {
        check(filter, |s| births_over_the_capacity(s, 0.5), "capacity");
        check(filter, |s| births_over_the_capacity(s, 0.35), "capacity");
    }
}
