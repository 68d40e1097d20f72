//! The stream estimator with the filter, against the exact geometry of a camera translating
//! past fixed points: births without depth estimated from the motion, late images fused at
//! their exposure time, the covariance following births and deaths.

use std::sync::Arc;
use vislink_core::Camera;
use vislink_filter::NoiseModel;
use vislink_integrators::Rk4;
use vislink_robots::FreeCamera;
use vislink_stream::{Observation, StreamConfig, StreamEstimator, StreamFilter};

const F: f64 = 800.0;
/// The camera's velocity in its own (and the world's) frame, m/s: it does not rotate.
const V: [f64; 3] = [0.15, -0.05, 0.4];
/// Fixed points in the world frame (the camera's frame at t = 0), m.
const POINTS: [[f64; 3]; 4] = [
    [0.3, 0.2, 3.0],
    [-0.4, 0.1, 4.0],
    [0.1, -0.3, 2.5],
    [-0.2, -0.25, 5.0],
];

/// Point `i` as the camera sees it at `t`: `(X, Y, z)`, pixels and metres.
fn truth(i: usize, t: f64) -> [f64; 3] {
    let p = POINTS[i];
    let c = [p[0] - V[0] * t, p[1] - V[1] * t, p[2] - V[2] * t];
    [F * c[0] / c[2], F * c[1] / c[2], c[2]]
}

fn ids() -> [String; 4] {
    std::array::from_fn(|i| format!("p{i}"))
}

/// Images of 0.5 px, exact odometry, depths uncertain by `depth_rel`.
fn noise(depth_rel: f64) -> NoiseModel {
    NoiseModel {
        features_px: 0.5,
        inputs_rel: 0.0,
        depth_rel: Some(depth_rel),
    }
}

fn filtered(history: f64, birth_depth: Option<f64>) -> StreamEstimator {
    let noise = noise(0.5);
    let mut stream = StreamEstimator::with_filter(
        Camera::new(F).unwrap(),
        None,
        Arc::new(FreeCamera),
        Box::new(Rk4::new()),
        StreamConfig {
            history,
            ..StreamConfig::default()
        },
        StreamFilter {
            birth_depth,
            ..StreamFilter::new(noise)
        },
    )
    .unwrap();
    stream
        .start(0.0, &[0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0])
        .unwrap();
    stream
}

/// Inputs at 100 Hz, images at 30 Hz taken between them; point 0 has its depth at birth, the
/// others are born without one; point 3 is born at 1 s.
fn feed(
    stream: &mut StreamEstimator,
    delay: f64,
    end: f64,
    until: f64,
) -> Vec<(f64, Vec<[f64; 3]>)> {
    feed_with(stream, delay, end, until, false)
}

/// [`feed`] with every image stamped at its arrival instead of its exposure time.
fn feed_stamped(stream: &mut StreamEstimator, delay: f64, end: f64) -> Vec<(f64, Vec<[f64; 3]>)> {
    feed_with(stream, delay, end, end, true)
}

fn feed_with(
    stream: &mut StreamEstimator,
    delay: f64,
    end: f64,
    until: f64,
    stamped: bool,
) -> Vec<(f64, Vec<[f64; 3]>)> {
    let ids = ids();
    let mut images: Vec<(f64, f64)> = (0..)
        .map(|k| 0.013 + k as f64 / 30.0)
        .take_while(|&t| t < until)
        .map(|t| (t, t + delay))
        .collect();
    images.reverse();
    let mut estimates = Vec::new();
    for k in 0..=(end * 100.0).round() as usize {
        let t = k as f64 / 100.0;
        while images.last().is_some_and(|&(_, arrival)| arrival <= t) {
            let (shot, arrival) = images.pop().unwrap();
            let live = if shot < 1.0 { 3 } else { 4 };
            let obs: Vec<Observation<'_>> = (0..live)
                .map(|i| {
                    let [x, y, z] = truth(i, shot);
                    let first = (i == 0 && shot < 0.02) || (i == 3 && shot < 1.03);
                    Observation {
                        id: &ids[i],
                        x,
                        y,
                        z: (first && i == 0).then_some(z),
                    }
                })
                .collect();
            stream
                .image(if stamped { arrival } else { shot }, &obs)
                .unwrap();
        }
        stream
            .input(t, &[V[0], V[1], V[2], 0.0, 0.0, 0.0], &[])
            .unwrap();
        let states = stream
            .tracks()
            .iter()
            .map(|tr| stream.track(tr.id()).unwrap())
            .collect();
        estimates.push((t, states));
    }
    estimates
}

#[test]
fn births_without_depth_are_estimated_from_the_motion() {
    let mut stream = filtered(1.0, Some(2.0));
    feed(&mut stream, 0.0, 3.0, 3.0);
    let t = 3.0;
    for (i, id) in ids().iter().enumerate() {
        let [x, y, z] = stream.track(id).unwrap();
        let [tx, ty, tz] = truth(i, t);
        let sigma = stream.track_sigma(id).unwrap();
        eprintln!(
            "{id}: depth {z:.4} m (true {tz:.4}, sigma {:.4}), image error {:.2e} px",
            sigma[2],
            (x - tx).hypot(y - ty)
        );
        // Born 2 m away (up to 60 % off), estimated within 1 % and within its 3 sigma.
        assert!((z - tz).abs() < 0.01 * tz, "{id}: {z} against {tz}");
        assert!(
            (z - tz).abs() < 3.0 * sigma[2] + 1e-9,
            "{id}: {z} against {tz}"
        );
        assert!((x - tx).hypot(y - ty) < 0.5, "{id}");
    }
    assert_eq!(stream.counters().births, 4);
    assert_eq!(stream.counters().flagged, 0);
    // One 3 × 3 block per live track.
    assert_eq!(
        stream.covariance().unwrap().len(),
        9 * stream.tracks().len()
    );
}

/// A late image is fused at its exposure time: once it has arrived, the estimate is the one
/// the same images would have given on time.
#[test]
fn late_images_give_the_estimates_of_images_on_time() {
    let delay = 0.09;
    let mut stream = filtered(1.0, Some(2.0));
    let late = feed(&mut stream, delay, 2.0, 2.0);
    assert!(
        stream.counters().late_images > 50,
        "{:?}",
        stream.counters()
    );
    // At the end the late stream has fused the images taken up to 2 s − delay.
    let on_time = feed(&mut filtered(1.0, Some(2.0)), 0.0, 2.0, 2.0 - delay);
    let (a, b) = (&on_time.last().unwrap().1, &late.last().unwrap().1);
    assert_eq!(a.len(), b.len());
    let mut worst: f64 = 0.0;
    for (p, q) in a.iter().zip(b) {
        for k in 0..3 {
            worst = worst.max((p[k] - q[k]).abs() / p[k].abs().max(1.0));
        }
    }
    eprintln!("late against on time: {worst:.2e} (relative)");
    assert!(worst < 1e-12, "{worst}");
    // Not fusing at the exposure time (the same images stamped at their arrival) is off.
    let stamped = feed_stamped(&mut filtered(1.0, Some(2.0)), delay, 2.0);
    let c = &stamped.last().unwrap().1;
    let off = a
        .iter()
        .zip(c)
        .map(|(p, q)| (p[0] - q[0]).abs())
        .fold(0.0, f64::max);
    eprintln!("stamped at arrival: {off:.2} px off");
    assert!(off > 1.0, "{off}");
}

#[test]
fn a_birth_without_depth_needs_a_depth_to_start_at() {
    let noise = noise(0.5);
    let mut stream = StreamEstimator::with_filter(
        Camera::new(F).unwrap(),
        None,
        Arc::new(FreeCamera),
        Box::new(Rk4::new()),
        StreamConfig::default(),
        StreamFilter::new(noise),
    )
    .unwrap();
    stream
        .start(0.0, &[0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0])
        .unwrap();
    let blind = [Observation {
        id: "a",
        x: 1.0,
        y: 2.0,
        z: None,
    }];
    let e = stream.image(0.1, &blind).unwrap_err().to_string();
    assert!(e.contains("no birth depth"), "{e}");
    // With a live track, its depth is the start.
    let seen = [Observation {
        id: "b",
        x: 5.0,
        y: 2.0,
        z: Some(3.0),
    }];
    stream.image(0.1, &seen).unwrap();
    stream.image(0.2, &blind).unwrap();
    assert_eq!(stream.track("a").unwrap()[2], 3.0);
    // A depth for a live track is refused, and the image changes nothing.
    let before = stream.state().to_vec();
    let again = [Observation {
        id: "b",
        x: 5.0,
        y: 2.0,
        z: Some(3.0),
    }];
    let e = stream.image(0.3, &again).unwrap_err().to_string();
    assert!(e.contains("does not fuse"), "{e}");
    assert_eq!(stream.state(), &before[..]);
}

/// A track reconstructed on or behind the camera has left every view: it dies (even without
/// an image size), and the others go on, with the plain scheme and with the filter.
#[test]
fn a_track_passed_by_the_camera_dies() {
    let noise = noise(0.1);
    for filtered in [false, true] {
        let (camera, robot, rk4) = (
            Camera::new(F).unwrap(),
            Arc::new(FreeCamera),
            Box::new(Rk4::new()),
        );
        let mut stream = if filtered {
            let filter = StreamFilter::new(noise);
            StreamEstimator::with_filter(camera, None, robot, rk4, StreamConfig::default(), filter)
        } else {
            StreamEstimator::new(camera, None, robot, rk4, StreamConfig::default())
        }
        .unwrap();
        stream
            .start(0.0, &[0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0])
            .unwrap();
        stream
            .input(0.0, &[0.0, 0.0, 1.0, 0.0, 0.0, 0.0], &[])
            .unwrap();
        let near = Observation {
            id: "near",
            x: 80.0,
            y: 0.0,
            z: Some(1.0),
        };
        let far = Observation {
            id: "far",
            x: -40.0,
            y: 20.0,
            z: Some(5.0),
        };
        stream.image(0.0, &[near, far]).unwrap();
        stream.advance(1.5).unwrap();
        assert_eq!(stream.counters().deaths, 1, "filter {filtered}");
        assert!(stream.track("near").is_none());
        let [x, y, z] = stream.track("far").unwrap();
        // Exactly: the point (−0.25, 0.125, 5) m seen from 1.5 m ahead.
        assert!((z - 3.5).abs() < 1e-9, "{z}");
        assert!((x - F * -0.25 / 3.5).abs() < 1e-6 && (y - F * 0.125 / 3.5).abs() < 1e-6);
        if filtered {
            assert_eq!(stream.covariance().unwrap().len(), 9);
        }
    }
}
