//! Re-acquisition through the stream estimator against the exact geometry of a camera that
//! turns and advances past fixed points, its odometry biased: the hostile sizes (many
//! detections and no track, as many tracks as detections) and dense features with many
//! stale tracks.

use nalgebra::{Isometry3, Point3, Vector3};
use rand::{RngExt, SeedableRng};
use rand_xoshiro::Xoshiro256PlusPlus;
use std::sync::Arc;
use vislink_core::{Camera, Twist, se3_exp};
use vislink_integrators::Rk4;
use vislink_robots::FreeCamera;
use vislink_stream::{Observation, StreamConfig, StreamEstimator};

const F: f64 = 500.0;
/// The camera's true twist, camera frame: forward at 0.2 m/s, turning at 0.1 rad/s about
/// its vertical axis.
const TRUE_TWIST: [f64; 6] = [0.0, 0.0, 0.2, 0.0, 0.1, 0.0];
/// What the odometry reads: a gyro bias of 0.25 rad/s about the vertical axis and the
/// forward speed 10 % high (0.5 s of blackout drift the image by about 60 px).
const LOGGED_TWIST: [f64; 6] = [0.0, 0.0, 0.22, 0.0, 0.35, 0.0];

fn estimator(capacity: usize) -> StreamEstimator {
    let mut stream = StreamEstimator::new(
        Camera::new(F).unwrap(),
        None,
        Arc::new(FreeCamera),
        Box::new(Rk4::new()),
        StreamConfig {
            capacity,
            ..StreamConfig::default()
        },
    )
    .unwrap();
    stream
        .start(0.0, &[0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0])
        .unwrap();
    stream
}

/// The camera pose at `t` under the true twist, `T_wc = exp(t ξ^)`.
fn pose(t: f64) -> Isometry3<f64> {
    let u = TRUE_TWIST;
    se3_exp(
        &Twist::new(
            Vector3::new(u[0], u[1], u[2]),
            Vector3::new(u[3], u[4], u[5]),
        ),
        t,
    )
}

/// Point `p` as the camera sees it at `t`: `(X, Y, z)`.
fn project(p: &Point3<f64>, t: f64) -> (f64, f64, f64) {
    let c = pose(t).inverse() * p;
    (F * c.x / c.z, F * c.y / c.z, c.z)
}

#[test]
fn thousands_of_detections_with_no_track_are_left_unassigned() {
    let mut stream = estimator(100_000);
    let mut s = Xoshiro256PlusPlus::seed_from_u64(3);
    let points: Vec<(f64, f64)> = (0..4000)
        .map(|_| {
            (
                640.0 * s.random::<f64>() - 320.0,
                480.0 * s.random::<f64>() - 240.0,
            )
        })
        .collect();
    let observations: Vec<Observation<'_>> = points
        .iter()
        .map(|&(x, y)| Observation {
            id: "",
            x,
            y,
            z: None,
        })
        .collect();
    let report = stream.image(0.0, &observations).unwrap();
    assert_eq!((report.associated, report.unassigned), (0, 4000));
    assert_eq!(stream.last_association().correction, None);
}

#[test]
fn as_many_detections_as_tracks_get_their_labels() {
    // The tracks seen, then every point again without its label, a pixel off, in another
    // order: every detection gets its own label or (a near rival) none, never a wrong one.
    let n = 300;
    let mut stream = estimator(100_000);
    let mut s = Xoshiro256PlusPlus::seed_from_u64(11);
    let points: Vec<(f64, f64)> = (0..n)
        .map(|_| {
            (
                640.0 * s.random::<f64>() - 320.0,
                480.0 * s.random::<f64>() - 240.0,
            )
        })
        .collect();
    let ids: Vec<String> = (0..n).map(|i| format!("t{i}")).collect();
    let labelled: Vec<Observation<'_>> = points
        .iter()
        .zip(&ids)
        .map(|(&(x, y), id)| Observation {
            id,
            x,
            y,
            z: Some(3.0),
        })
        .collect();
    stream.image(0.0, &labelled).unwrap();
    stream.input(0.0, &[0.0; 6], &[]).unwrap();
    let order: Vec<usize> = (0..n).map(|k| (k * 7) % n).collect();
    let unlabelled: Vec<Observation<'_>> = order
        .iter()
        .map(|&i| Observation {
            id: "",
            x: points[i].0 + s.random::<f64>() - 0.5,
            y: points[i].1 + s.random::<f64>() - 0.5,
            z: None,
        })
        .collect();
    stream.image(0.1, &unlabelled).unwrap();
    let audit = stream.last_association();
    let (mut right, mut wrong) = (0, 0);
    for (k, given) in audit.detections.iter().enumerate() {
        match given {
            Some((id, _)) if **id == *ids[order[k]] => right += 1,
            Some(_) => wrong += 1,
            None => {}
        }
    }
    let correction = audit.correction.unwrap();
    assert!(!correction.corrected, "{correction:?}");
    assert_eq!(wrong, 0);
    assert!(right >= n * 95 / 100, "{right} of {n}");
}

/// One blackout of the dense scene: the counts of tracks seen just before it, detections
/// given their right label, and wrong labels.
fn dense_blackout(seed: u64) -> (usize, usize, usize, usize) {
    const LIVE: usize = 60;
    const STALE: usize = 600;
    const BLACKOUT: (f64, f64) = (1.0, 1.5);
    let mut s = Xoshiro256PlusPlus::seed_from_u64(seed);
    // Points 3 to 6 m ahead, spread over the image at t = 0.
    let points: Vec<Point3<f64>> = (0..LIVE + STALE)
        .map(|_| {
            let z = 3.0 + 3.0 * s.random::<f64>();
            let (x, y) = (
                560.0 * s.random::<f64>() - 280.0,
                400.0 * s.random::<f64>() - 200.0,
            );
            Point3::new(x * z / F, y * z / F, z)
        })
        .collect();
    // The stale tracks are dropped by the tracker between 0.1 s and 0.9 s.
    let dropped: Vec<f64> = (0..STALE).map(|_| 0.1 + 0.8 * s.random::<f64>()).collect();
    let ids: Vec<String> = (0..points.len()).map(|i| format!("p{i}")).collect();
    let mut stream = estimator(10_000);
    let mut truth_of = Vec::new();
    for image in 0..50 {
        let t = image as f64 / 30.0;
        if t >= BLACKOUT.1 {
            break;
        }
        let dark = t >= BLACKOUT.0;
        if !dark {
            let observations: Vec<Observation<'_>> = (0..points.len())
                .filter(|&i| i < LIVE || t < dropped[i - LIVE])
                .map(|i| {
                    let (x, y, z) = project(&points[i], t);
                    Observation {
                        id: &ids[i],
                        x,
                        y,
                        z: (image == 0).then_some(z),
                    }
                })
                .collect();
            stream.image(t, &observations).unwrap();
        }
        stream.input(t, &LOGGED_TWIST, &[]).unwrap();
    }
    // The first image back: the live points unlabelled, shuffled, 0.5 px of noise, and 6
    // clutter detections.
    let t = BLACKOUT.1;
    let mut detections = Vec::new();
    for k in 0..LIVE {
        let i = (k * 37) % LIVE;
        let (x, y, _) = project(&points[i], t);
        detections.push((x + s.random::<f64>() - 0.5, y + s.random::<f64>() - 0.5));
        truth_of.push(Some(i));
    }
    for _ in 0..6 {
        detections.push((
            600.0 * s.random::<f64>() - 300.0,
            440.0 * s.random::<f64>() - 220.0,
        ));
        truth_of.push(None);
    }
    let observations: Vec<Observation<'_>> = detections
        .iter()
        .map(|&(x, y)| Observation {
            id: "",
            x,
            y,
            z: None,
        })
        .collect();
    stream.image(t, &observations).unwrap();
    let audit = stream.last_association();
    let (mut right, mut wrong, mut given) = (0, 0, 0);
    for (k, label) in audit.detections.iter().enumerate() {
        if let Some((id, _)) = label {
            given += 1;
            match truth_of[k] {
                Some(i) if **id == *ids[i] => right += 1,
                _ => wrong += 1,
            }
        }
    }
    (LIVE, right, wrong, given)
}

/// The goal for dense features: at least 80 % of the tracks seen just before the blackout
/// get their right label, at most 3 % of the assignments are wrong (`--nocapture` prints the
/// figures). The drift of a gyro bias is a rotation's homography: the rotation hypotheses
/// reach it among ten times more stale predictions than live ones, and the gate set by the
/// residuals keeps the clutter from the stale tracks.
#[test]
fn dense_features_among_ten_times_more_stale_tracks_are_reacquired() {
    let (mut live, mut right, mut wrong, mut given) = (0, 0, 0, 0);
    for seed in [5, 17, 29] {
        let c = dense_blackout(seed);
        eprintln!(
            "seed {seed}: {} live, {} right, {} wrong of {} given",
            c.0, c.1, c.2, c.3
        );
        live += c.0;
        right += c.1;
        wrong += c.2;
        given += c.3;
    }
    eprintln!(
        "{right} of {live} right ({:.1} %), {wrong} of {given} wrong",
        100.0 * right as f64 / live as f64
    );
    assert!(right * 100 >= live * 80, "{right} of {live} right");
    assert!(wrong * 100 <= given * 3, "{wrong} of {given} wrong");
}
