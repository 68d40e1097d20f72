//! Re-acquisition by appearance on a scene rendered exactly: a textured plane 2 m in front
//! of a camera that drifts, then rolls 60° during a 1 s blackout. The tracks seen just
//! before the blackout whose point is back in view must get their own label back (at least
//! 95 %), and at most 2 % a wrong one (found more than 2 px from their point's true
//! projection).

use image::{GrayImage, Luma};
use nalgebra::{Isometry3, Point3, Vector3};
use std::collections::HashMap;
use vislink_core::{Twist, se3_exp};
use vislink_replay::ReplaySetup;
use vislink_vision::consensus::CommonMotion;
use vislink_vision::{DepthImage, RowSource, Tracker, TrackerConfig};

const F: f64 = 500.0;
const U0: f64 = 320.0;
const V0: f64 = 240.0;
const PLANE_Z: f64 = 2.0;

/// A smooth random texture on the plane: value noise of three octaves, grey levels.
fn texture(x: f64, y: f64) -> f64 {
    fn hash(i: i64, j: i64, seed: u64) -> f64 {
        let mut h = (i as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15)
            ^ (j as u64).wrapping_mul(0xC2B2_AE3D_27D4_EB4F)
            ^ seed.wrapping_mul(0x1656_67B1_9E37_79F9);
        h ^= h >> 29;
        h = h.wrapping_mul(0xBF58_476D_1CE4_E5B9);
        h ^= h >> 32;
        (h >> 11) as f64 / (1u64 << 53) as f64
    }
    let octave = |scale: f64, seed: u64| {
        let (u, v) = (x / scale, y / scale);
        let (i, j) = (u.floor() as i64, v.floor() as i64);
        let (a, b) = (u - u.floor(), v - v.floor());
        let s = |t: f64| t * t * (3.0 - 2.0 * t);
        let (sa, sb) = (s(a), s(b));
        let top = hash(i, j, seed) * (1.0 - sa) + hash(i + 1, j, seed) * sa;
        let bottom = hash(i, j + 1, seed) * (1.0 - sa) + hash(i + 1, j + 1, seed) * sa;
        top * (1.0 - sb) + bottom * sb
    };
    let n = 0.5 * octave(0.03, 1) + 0.3 * octave(0.07, 2) + 0.2 * octave(0.17, 3);
    (n * 255.0).clamp(0.0, 255.0)
}

/// The plane seen from pose `T_wc` (world = the first camera frame): the grey image and
/// the depth image (1/5000 m).
fn render(pose: &Isometry3<f64>) -> (GrayImage, DepthImage) {
    let mut gray = GrayImage::new(640, 480);
    let mut depth = DepthImage::new(640, 480);
    let r = pose.rotation.to_rotation_matrix();
    let c = pose.translation.vector;
    for v in 0..480 {
        for u in 0..640 {
            let ray = Vector3::new((f64::from(u) - U0) / F, (f64::from(v) - V0) / F, 1.0);
            let d = r * ray;
            let s = (PLANE_Z - c.z) / d.z;
            let p = c + d * s;
            gray.put_pixel(u, v, Luma([texture(p.x, p.y).round() as u8]));
            depth.put_pixel(u, v, Luma([(s * 5000.0).round() as u16]));
        }
    }
    (gray, depth)
}

/// The camera's twist at `t`: a slow drift, a 60°/s roll during [1, 2) s.
fn twist(t: f64) -> Twist {
    let roll = if (1.0..2.0).contains(&t) {
        60f64.to_radians()
    } else {
        0.0
    };
    Twist {
        linear: Vector3::new(0.04, -0.02, 0.03),
        angular: Vector3::new(0.02, -0.03, roll),
    }
}

fn project(pose: &Isometry3<f64>, p: &Point3<f64>) -> (f64, f64) {
    let q = pose.inverse_transform_point(p);
    (F * q.x / q.z + U0, F * q.y / q.z + V0)
}

/// The tracks back in view after the blackout, those with their own label, those with a
/// wrong one, under `config`.
fn roll_in_a_blackout(config: TrackerConfig) -> (u32, u32, u32) {
    let setup = ReplaySetup::from_toml_str(
        "[robot]\nkind = \"camera\"\n[camera]\nf = 500.0\nprincipal_point = [320.0, 240.0]\n\
         image_size = [640.0, 480.0]\n[estimator]\nscheme = \"exact\"\n",
        "synthetic.toml",
    )
    .unwrap();
    let mut tracker = Tracker::new(&setup, config).unwrap();
    let dt = 1.0 / 30.0;
    let mut pose = Isometry3::identity();
    // Each track's point, from its last tracked position before the blackout.
    let mut points: HashMap<String, Point3<f64>> = HashMap::new();
    let (mut right, mut wrong, mut back_in_view) = (0, 0, 0);
    for k in 0..=66 {
        let t = k as f64 * dt;
        let xi = twist(t + 1e-9);
        let inputs = xi.to_array();
        let in_blackout = (1.0..2.0).contains(&(t + 1e-9));
        if in_blackout {
            tracker.missing_frame(t).unwrap();
        } else {
            let (gray, depth) = render(&pose);
            let rows = tracker.frame(t, &gray, Some(&depth)).unwrap().to_vec();
            if t < 1.0 {
                points.clear();
                for r in rows.iter().filter(|r| r.source == RowSource::Tracked) {
                    let d = pose.rotation * Vector3::new((r.u - U0) / F, (r.v - V0) / F, 1.0);
                    let s = (PLANE_Z - pose.translation.vector.z) / d.z;
                    points.insert(
                        r.id.to_string(),
                        Point3::from(pose.translation.vector + d * s),
                    );
                }
            } else if k == 60 {
                // The first frame after the blackout.
                let found: HashMap<&str, (f64, f64, RowSource)> = rows
                    .iter()
                    .map(|r| (&*r.id, (r.u, r.v, r.source)))
                    .collect();
                for (id, p) in &points {
                    let (u, v) = project(&pose, p);
                    if !(15.0..625.0).contains(&u) || !(15.0..465.0).contains(&v) {
                        continue;
                    }
                    back_in_view += 1;
                    if let Some(&(fu, fv, RowSource::Reacquired)) = found.get(id.as_str()) {
                        if (fu - u).hypot(fv - v) <= 2.0 {
                            right += 1;
                        } else {
                            wrong += 1;
                        }
                    }
                }
            }
        }
        // The camera moves exactly by the held twist until the next frame.
        tracker.input(t, inputs).unwrap();
        pose *= se3_exp(&xi, dt);
    }
    (back_in_view, right, wrong)
}

/// The same with either common motion of the predictions: the map of the image (the
/// default) and the camera pose correction.
#[test]
fn tracks_get_their_labels_back_after_a_60_degree_roll_in_a_blackout() {
    for common_motion in [CommonMotion::Image, CommonMotion::Pose] {
        let config = TrackerConfig {
            common_motion,
            ..TrackerConfig::default()
        };
        let (back_in_view, right, wrong) = roll_in_a_blackout(config);
        check_roll(common_motion, back_in_view, right, wrong);
    }
}

fn check_roll(common_motion: CommonMotion, back_in_view: u32, right: u32, wrong: u32) {
    let n = f64::from(back_in_view);
    println!(
        "synthetic 60 deg roll in a 1 s blackout, {common_motion:?}: {back_in_view} tracks \
         back in view, {right} their own label ({:.1} %), {wrong} a wrong one ({:.1} %)",
        100.0 * f64::from(right) / n,
        100.0 * f64::from(wrong) / n
    );
    assert!(
        back_in_view >= 50,
        "too few tracks back in view: {back_in_view}"
    );
    assert!(
        f64::from(right) >= 0.95 * n,
        "{right} of {back_in_view} got their label back"
    );
    assert!(
        f64::from(wrong) <= 0.02 * n,
        "{wrong} of {back_in_view} a wrong one"
    );
}

/// With 3 frames in 4 dropped, the prediction-aided tracker loses at least 25 % fewer
/// tracks in view than the same tracker started from the last positions (the committed
/// recording).
#[test]
fn predictions_lose_fewer_tracks_with_three_frames_in_four_dropped() {
    use vislink_vision::Guess;
    use vislink_vision::study::lost_tracks;
    let dir = std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../data/tum-fr1-rpy");
    let last = lost_tracks(&dir, 4, Guess::Last).unwrap();
    let predicted = lost_tracks(&dir, 4, Guess::Prediction).unwrap();
    println!(
        "1 frame in 4: lost in view {} from last positions, {} from predictions; mean life \
         {:.2} and {:.2} frames",
        last.lost_in_view,
        predicted.lost_in_view,
        last.mean_life(),
        predicted.mean_life()
    );
    assert!(
        last.lost_in_view > 20,
        "too few losses to compare: {}",
        last.lost_in_view
    );
    assert!(
        predicted.lost_in_view as f64 <= 0.75 * last.lost_in_view as f64,
        "{} against {}",
        predicted.lost_in_view,
        last.lost_in_view
    );
}
