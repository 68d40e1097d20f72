//! Observations exposed at their own instants (a rolling shutter), against the exact world:
//! a camera moving with a known body twist (constant, or changing at every input), fixed
//! points projected exactly with a rolling shutter (each observation's row at its own
//! instant: `v = v0 + Y(pose(t + (v/h − 1/2) r))` solved by fixed-point iteration to
//! rounding). Fused at their instants, the reconstruction at later instants is the exact
//! projection to 1e-9 px; fused at the image's time instead it is off by pixels.

use nalgebra::{Isometry3, Point3, Vector3};
use std::sync::Arc;
use vislink_closed_form::ExactMotion;
use vislink_core::{Camera, Twist, se3_exp};
use vislink_filter::NoiseModel;
use vislink_robots::FreeCamera;
use vislink_stream::{Observation, StreamConfig, StreamError, StreamEstimator, StreamFilter};

const F: f64 = 500.0;
const V0: f64 = 240.0;
const HEIGHT: f64 = 480.0;
/// The readout time, top row to bottom, s.
const READOUT: f64 = 0.03;
/// The inputs' period, s.
const INPUT_DT: f64 = 0.01;
/// The images' nominal times (mid-readout) are `FIRST + k / 30` s.
const FIRST: f64 = 0.05;
const IMAGES: usize = 6;
const IDS: [&str; 9] = ["a", "b", "c", "d", "e", "f", "g", "h", "i"];

/// Fixed points, world frame (the camera's at t = 0), m.
fn points() -> Vec<Point3<f64>> {
    (0..IDS.len())
        .map(|i| {
            let (gx, gy) = ((i % 3) as f64 - 1.0, (i / 3) as f64 - 1.0);
            let z = 2.0 + 0.5 * (i % 4) as f64;
            Point3::new(0.5 * gx * z / 2.0, 0.4 * gy * z / 2.0, z)
        })
        .collect()
}

/// The body twist held over input period `j`: constant, or changing at every input.
fn twist(j: usize, varying: bool) -> Twist {
    let s = if varying { (j as f64 * 0.7).sin() } else { 0.0 };
    Twist {
        linear: Vector3::new(0.3 + 0.2 * s, -0.1, 0.2 - 0.1 * s),
        angular: Vector3::new(0.2, 0.6 - 0.4 * s, 0.1 + 0.3 * s),
    }
}

/// The camera pose `T_wc(t)`: the twists held over their periods, composed exactly.
fn pose(t: f64, varying: bool) -> Isometry3<f64> {
    let mut pose = Isometry3::identity();
    let mut j = 0;
    while (j + 1) as f64 * INPUT_DT <= t {
        pose *= se3_exp(&twist(j, varying), INPUT_DT);
        j += 1;
    }
    pose * se3_exp(&twist(j, varying), t - j as f64 * INPUT_DT)
}

/// Point `p` as the camera sees it at `t`: `(X, Y, z)`.
fn project(p: &Point3<f64>, t: f64, varying: bool) -> [f64; 3] {
    let c = pose(t, varying).inverse_transform_point(p);
    [F * c.x / c.z, F * c.y / c.z, c.z]
}

/// The instant point `p` is exposed at in the rolling-shutter image of nominal time `t`:
/// the row `v` with `v = V0 + Y(t + (v/h − 1/2) r)`, by fixed-point iteration to rounding.
fn exposure(p: &Point3<f64>, t: f64, readout: f64, varying: bool) -> f64 {
    let instant = |v: f64| t + (v / HEIGHT - 0.5) * readout;
    let mut v = V0 + project(p, t, varying)[1];
    for _ in 0..100 {
        let next = V0 + project(p, instant(v), varying)[1];
        if next == v {
            break;
        }
        v = next;
    }
    instant(v)
}

/// How the images are fed.
#[derive(Clone, Copy)]
struct Feed {
    varying: bool,
    /// Fused at their exposure instants, or all at the image's nominal time.
    exposed: bool,
    /// Each image reaches the estimator this long after its readout ends, s.
    latency: f64,
    filter: bool,
}

fn estimator(filter: bool) -> StreamEstimator {
    let (camera, kinematics) = (Camera::new(F).unwrap(), Arc::new(FreeCamera));
    let config = StreamConfig::default();
    let mut s = if filter {
        let noise = NoiseModel {
            features_px: 1.0,
            inputs_rel: 0.02,
            depth_rel: Some(0.1),
        };
        let filter = StreamFilter::new(noise);
        StreamEstimator::with_filter(
            camera,
            None,
            kinematics,
            Box::new(ExactMotion),
            config,
            filter,
        )
    } else {
        StreamEstimator::new(camera, None, kinematics, Box::new(ExactMotion), config)
    }
    .unwrap();
    s.start(0.0, &[0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0]).unwrap();
    s
}

/// Feeds the inputs and the rolling-shutter images up to `until` (depths at birth only for
/// the odd points; with the filter, at birth only), returns the estimator there.
fn run(feed: Feed, until: f64) -> StreamEstimator {
    let mut s = estimator(feed.filter);
    let world = points();
    let images: Vec<f64> = (0..IMAGES).map(|k| FIRST + k as f64 / 30.0).collect();
    let mut next_image = 0;
    let inputs = (until / INPUT_DT).ceil() as usize;
    for j in 0..=inputs {
        let t = j as f64 * INPUT_DT;
        while next_image < IMAGES && images[next_image] + READOUT / 2.0 + feed.latency <= t {
            feed_image(&mut s, feed, images[next_image], next_image == 0, &world);
            next_image += 1;
        }
        if t <= until {
            let xi = twist(j, feed.varying);
            let u = [xi.linear, xi.angular].map(|v| [v.x, v.y, v.z]).concat();
            s.input(t, &u, &[]).unwrap();
        }
    }
    s.advance(until).unwrap();
    s
}

fn feed_image(s: &mut StreamEstimator, feed: Feed, t: f64, first: bool, world: &[Point3<f64>]) {
    let instants: Vec<f64> = world
        .iter()
        .map(|p| exposure(p, t, READOUT, feed.varying))
        .collect();
    let observations: Vec<Observation<'_>> = world
        .iter()
        .zip(&instants)
        .enumerate()
        .map(|(i, (p, &at))| {
            let [x, y, z] = project(p, at, feed.varying);
            let depth = (first || (i % 2 == 1 && !feed.filter)).then_some(z);
            Observation {
                id: IDS[i],
                x,
                y,
                z: depth,
            }
        })
        .collect();
    let report = if feed.exposed {
        s.image_exposed(t + READOUT / 2.0, &observations, &instants)
    } else {
        s.image(t, &observations)
    }
    .unwrap();
    assert_eq!(report.fused + report.born, IDS.len());
    if feed.exposed {
        assert_eq!(report.late, feed.latency > 0.0);
    }
}

/// The largest pixel error of the reconstruction at `t` against the exact projection.
fn error_px(s: &StreamEstimator, t: f64, varying: bool) -> f64 {
    let mut worst = 0.0_f64;
    for (id, p) in IDS.iter().zip(points()) {
        let [x, y, _] = s.track(id).unwrap();
        let [tx, ty, _] = project(&p, t, varying);
        worst = worst.max((x - tx).hypot(y - ty));
    }
    worst
}

fn feed(varying: bool, exposed: bool) -> Feed {
    Feed {
        varying,
        exposed,
        latency: 0.0,
        filter: false,
    }
}

#[test]
fn observations_fused_at_their_instants_are_exact() {
    let last = FIRST + (IMAGES - 1) as f64 / 30.0 + READOUT / 2.0;
    for varying in [false, true] {
        for blackout in [0.0, 0.1, 0.3] {
            let t = last + blackout;
            let exposed = error_px(&run(feed(varying, true), t), t, varying);
            let stamped = error_px(&run(feed(varying, false), t), t, varying);
            println!(
                "varying {varying}, {blackout} s after: exposed {exposed:.2e} px, at the \
                 image's time {stamped:.2} px"
            );
            assert!(exposed < 1e-9, "{exposed} px");
            assert!(stamped > 1.0, "{stamped} px");
        }
    }
}

#[test]
fn late_rolling_shutter_images_are_fused_at_their_instants() {
    let t = FIRST + (IMAGES - 1) as f64 / 30.0 + READOUT / 2.0 + 0.2;
    for varying in [false, true] {
        let late = Feed {
            latency: 0.025,
            ..feed(varying, true)
        };
        let e = error_px(&run(late, t), t, varying);
        assert!(e < 1e-9, "{e} px");
    }
}

#[test]
fn the_filter_fuses_each_observation_at_its_instant() {
    let t = FIRST + (IMAGES - 1) as f64 / 30.0 + READOUT / 2.0 + 0.2;
    for varying in [false, true] {
        let filtered = |exposed| Feed {
            filter: true,
            ..feed(varying, exposed)
        };
        let exposed = error_px(&run(filtered(true), t), t, varying);
        let stamped = error_px(&run(filtered(false), t), t, varying);
        println!("filter, varying {varying}: exposed {exposed:.2e} px, stamped {stamped:.2} px");
        // Exact observations carried exactly: every innovation is zero.
        assert!(exposed < 1e-9, "{exposed} px");
        assert!(stamped > 1.0, "{stamped} px");
    }
}

#[test]
fn exposure_instants_are_checked() {
    let mut s = estimator(false);
    let o = Observation {
        id: "a",
        x: 0.0,
        y: 0.0,
        z: Some(2.0),
    };
    let e = s.image_exposed(0.1, &[o], &[]).unwrap_err();
    assert!(matches!(e, StreamError::ExposureCount { .. }), "{e}");
    for bad in [0.2, f64::NAN] {
        let e = s.image_exposed(0.1, &[o], &[bad]).unwrap_err();
        assert!(e.to_string().contains("exposure instant"), "{e}");
        assert_eq!(e.observation(), Some(0));
    }
    // Before the oldest estimate kept: refused, nothing changed.
    s.input(0.5, &[0.0; 6], &[]).unwrap();
    let mut short = StreamEstimator::new(
        Camera::new(F).unwrap(),
        None,
        Arc::new(FreeCamera),
        Box::new(ExactMotion),
        StreamConfig {
            history: 0.0,
            ..StreamConfig::default()
        },
    )
    .unwrap();
    short
        .start(0.0, &[0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0])
        .unwrap();
    short.input(0.5, &[0.0; 6], &[]).unwrap();
    let e = short.image_exposed(0.6, &[o], &[0.4]).unwrap_err();
    assert!(
        matches!(e, StreamError::ExposureBeyondHistory { .. }),
        "{e}"
    );
    assert!(e.to_string().contains("history"), "{e}");
    assert!(short.tracks().is_empty() && short.time() == 0.5);
}
