//! The track lifecycle of a real tracker's output, on the exact geometry of a camera
//! translating past fixed points: tracks missed and retired (never by a blackout), a listed
//! track kept whatever its prediction says, the death test's margin, births that wait for a
//! depth, labels born again, and the filter's state following retirements.

use std::sync::Arc;
use vislink_core::Camera;
use vislink_filter::NoiseModel;
use vislink_integrators::Rk4;
use vislink_robots::FreeCamera;
use vislink_stream::{
    Observation, StreamConfig, StreamEstimator, StreamFilter, TrackEvent, TrackEventKind,
};

const F: f64 = 800.0;
/// The camera's velocity, m/s (no rotation).
const V: [f64; 6] = [0.2, 0.0, 0.0, 0.0, 0.0, 0.0];
const START: [f64; 7] = [0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0];
/// Fixed points in the world frame (the camera's at t = 0), m.
const POINTS: [[f64; 3]; 3] = [[0.0, 0.1, 2.0], [-0.2, -0.1, 3.0], [0.1, 0.0, 2.5]];
const IDS: [&str; 3] = ["p0", "p1", "p2"];

/// Point `i` as the camera sees it at `t`: `(X, Y, z)`.
fn truth(i: usize, t: f64) -> [f64; 3] {
    let p = POINTS[i];
    let c = [p[0] - V[0] * t, p[1] - V[1] * t, p[2] - V[2] * t];
    [F * c[0] / c[2], F * c[1] / c[2], c[2]]
}

/// A camera 640 × 480 with its principal point at the centre.
fn camera() -> Camera {
    Camera::new(F)
        .and_then(|c| c.with_principal_point(320.0, 240.0))
        .and_then(|c| c.with_image_size(640.0, 480.0))
        .unwrap()
}

fn plain(config: StreamConfig) -> StreamEstimator {
    let mut s = StreamEstimator::new(
        camera(),
        None,
        Arc::new(FreeCamera),
        Box::new(Rk4::new()),
        config,
    )
    .unwrap();
    s.start(0.0, &START).unwrap();
    s.input(0.0, &V, &[]).unwrap();
    s
}

/// The exact observations of points `which` at `t`, with depths where `depth(i)`.
fn shot(t: f64, which: &[usize], depth: impl Fn(usize) -> bool) -> Vec<Observation<'static>> {
    which
        .iter()
        .map(|&i| {
            let [x, y, z] = truth(i, t);
            Observation {
                id: IDS[i],
                x,
                y,
                z: depth(i).then_some(z),
            }
        })
        .collect()
}

fn ids(s: &StreamEstimator) -> Vec<&str> {
    s.tracks().iter().map(|t| t.id()).collect()
}

#[test]
fn a_track_missed_by_images_is_retired_and_a_blackout_misses_nobody() {
    let config = StreamConfig {
        max_missed: Some(3),
        ..StreamConfig::default()
    };
    let mut s = plain(config);
    s.image(0.0, &shot(0.0, &[0, 1, 2], |_| true)).unwrap();
    // The tracker drops p2: two images miss it, then a blackout of images with nothing.
    for t in [0.1, 0.2] {
        s.image(t, &shot(t, &[0, 1], |_| true)).unwrap();
    }
    for t in [0.3, 0.4, 0.5, 0.6] {
        let report = s.image(t, &[]).unwrap();
        assert_eq!(report.retired, 0);
    }
    assert_eq!(ids(&s), ["p0", "p1", "p2"]);
    // The third image that lists others retires it; its prediction was exact meanwhile.
    let [x, y, z] = s.track("p2").unwrap();
    let [tx, ty, tz] = truth(2, 0.6);
    assert!((x - tx).abs() < 1e-6 && (y - ty).abs() < 1e-6 && (z - tz).abs() < 1e-9);
    let report = s.image(0.7, &shot(0.7, &[0, 1], |_| true)).unwrap();
    assert_eq!(report.retired, 1);
    assert_eq!(ids(&s), ["p0", "p1"]);
    let c = s.counters();
    assert_eq!((c.retired, c.deaths, c.births), (1, 0, 3), "{c:?}");
}

#[test]
fn a_track_missed_for_too_long_is_retired() {
    let config = StreamConfig {
        max_missed_s: Some(0.25),
        ..StreamConfig::default()
    };
    let mut s = plain(config);
    s.image(0.0, &shot(0.0, &[0, 1, 2], |_| true)).unwrap();
    // First missed at 0.1 s: still there at 0.3 s (0.2 s of misses), retired at 0.4 s.
    for t in [0.1, 0.2, 0.3] {
        s.image(t, &shot(t, &[0, 1], |_| true)).unwrap();
        assert_eq!(s.tracks().len(), 3, "{t}");
    }
    let report = s.image(0.4, &shot(0.4, &[1], |_| true)).unwrap();
    assert_eq!((report.retired, ids(&s)), (1, vec!["p0", "p1"]));
    // p0, missed once, lives on; seen again, its misses start afresh.
    s.image(0.45, &shot(0.45, &[0, 1], |_| true)).unwrap();
    s.image(0.6, &shot(0.6, &[1], |_| true)).unwrap();
    assert_eq!(ids(&s), ["p0", "p1"]);
}

#[test]
fn a_listed_track_is_kept_whatever_its_prediction_says() {
    let mut s = plain(StreamConfig::default());
    // p0 seen 310 px left of the centre with a depth 20 times too small: its prediction
    // leaves the image at once (the camera moving right at 0.2 m/s); the next image, the
    // next event, still lists it.
    let obs = [Observation {
        id: "p0",
        x: -310.0,
        y: 0.0,
        z: Some(0.1),
    }];
    s.image(0.0, &obs).unwrap();
    let moved = [Observation {
        x: -305.0,
        ..obs[0]
    }];
    let report = s.image(0.1, &moved).unwrap();
    assert_eq!((report.fused, report.born), (1, 0));
    assert_eq!(s.track("p0").unwrap()[0], -305.0);
    // Not listed, its prediction leaves the image: it dies.
    s.image(0.2, &shot(0.2, &[1], |_| true)).unwrap();
    assert!(s.track("p0").is_none());
    let c = s.counters();
    assert_eq!((c.births, c.deaths), (2, 1), "{c:?}");
}

#[test]
fn the_death_test_has_a_margin() {
    // A point at X = f x / z moving outward at 0.2 m/s: out of the image's 320 px after the
    // time it takes, then 10 px further.
    for (margin, alive) in [(0.0, false), (30.0, true), (5.0, false)] {
        let config = StreamConfig {
            view_margin_px: margin,
            ..StreamConfig::default()
        };
        let mut s = plain(config);
        let obs = [Observation {
            id: "edge",
            x: -318.0,
            y: 0.0,
            z: Some(2.0),
        }];
        s.image(0.0, &obs).unwrap();
        // X = -318 - 800 * 0.2 t / 2: 12 px out of the image at t = 0.125 s.
        s.advance(0.125).unwrap();
        assert_eq!(s.track("edge").is_some(), alive, "margin {margin}");
    }
}

#[test]
fn a_birth_without_a_depth_waits_for_one() {
    let mut s = plain(StreamConfig::default());
    s.image(0.0, &shot(0.0, &[0, 1], |i| i == 0)).unwrap();
    let events = s.track_events().to_vec();
    let expected = TrackEvent {
        kind: TrackEventKind::WaitsForDepth,
        index: 1,
        id: Arc::from("p1"),
        returned: false,
    };
    assert_eq!(events, std::slice::from_ref(&expected));
    assert!(
        expected
            .error(0.0)
            .to_string()
            .contains("is born at t = 0 s without a depth")
    );
    let report = s.image(0.1, &shot(0.1, &[0, 1], |i| i == 0)).unwrap();
    assert_eq!((report.waiting, report.born), (1, 0));
    assert_eq!(ids(&s), ["p0"]);
    // Its first observation with a depth: born there, then integrated exactly.
    let report = s.image(0.2, &shot(0.2, &[0, 1], |_| true)).unwrap();
    assert_eq!(report.born, 1);
    assert!(s.track_events().is_empty());
    s.advance(0.5).unwrap();
    let [x, y, z] = s.track("p1").unwrap();
    let [tx, ty, tz] = truth(1, 0.5);
    assert!((x - tx).abs() < 1e-6 && (y - ty).abs() < 1e-6 && (z - tz).abs() < 1e-9);
    let c = s.counters();
    assert_eq!((c.waiting, c.births, c.reborn), (2, 2, 0), "{c:?}");
}

#[test]
fn a_label_seen_again_after_its_track_ended_is_born_again() {
    let config = StreamConfig {
        max_missed: Some(1),
        ..StreamConfig::default()
    };
    let mut s = plain(config);
    s.image(0.0, &shot(0.0, &[0, 1], |_| true)).unwrap();
    s.image(0.1, &shot(0.1, &[0], |_| true)).unwrap();
    assert_eq!(ids(&s), ["p0"]);
    // p1 is back without a depth: it waits, and is told as a return.
    s.image(0.2, &shot(0.2, &[0, 1], |i| i == 0)).unwrap();
    let event = s.track_events()[0].clone();
    assert!(event.returned && event.kind == TrackEventKind::WaitsForDepth);
    let m = event.error(0.2).to_string();
    assert!(m.contains("ended earlier and is seen again"), "{m}");
    // With a depth: born again, exact from there.
    let report = s.image(0.3, &shot(0.3, &[0, 1], |_| true)).unwrap();
    assert_eq!((report.born, report.reborn), (1, 1));
    assert_eq!(s.track_events()[0].kind, TrackEventKind::Reborn);
    assert!(
        s.track_events()[0]
            .error(0.3)
            .to_string()
            .contains("ended earlier")
    );
    let c = s.counters();
    assert_eq!(
        (c.births, c.reborn, c.retired, c.waiting),
        (3, 1, 1, 1),
        "{c:?}"
    );
    assert_eq!(s.tracks()[1].born(), 0.3);
}

#[test]
fn the_filter_drops_retired_tracks_from_its_state() {
    let noise = NoiseModel {
        features_px: 0.5,
        inputs_rel: 0.01,
        depth_rel: Some(0.3),
    };
    let config = StreamConfig {
        max_missed: Some(2),
        ..StreamConfig::default()
    };
    let filter = StreamFilter {
        birth_depth: Some(2.0),
        ..StreamFilter::new(noise)
    };
    let mut s = StreamEstimator::with_filter(
        camera(),
        None,
        Arc::new(FreeCamera),
        Box::new(Rk4::new()),
        config,
        filter,
    )
    .unwrap();
    s.start(0.0, &START).unwrap();
    s.input(0.0, &V, &[]).unwrap();
    // Births without a depth are the filter's as before: born at the birth depth.
    let report = s.image(0.0, &shot(0.0, &[0, 1, 2], |i| i == 0)).unwrap();
    assert_eq!((report.born, report.waiting), (3, 0));
    // One 3 x 3 covariance block per track.
    assert_eq!(s.covariance().unwrap().len(), 27);
    for t in [0.1, 0.2] {
        s.image(t, &shot(t, &[0, 2], |_| false)).unwrap();
    }
    assert_eq!(ids(&s), ["p0", "p2"]);
    assert_eq!(s.covariance().unwrap().len(), 18);
    assert_eq!(s.counters().retired, 1);
}
