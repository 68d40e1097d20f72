//! The front end on the inputs' clock: `[camera] time_offset` shifts every frame against the
//! inputs, and `[camera] readout` fuses each observation at its own row's instant.

use image::{GrayImage, Luma};
use nalgebra::{Isometry3, Point3, Vector3};
use std::path::PathBuf;
use vislink_core::{Twist, se3_exp};
use vislink_replay::ReplaySetup;
use vislink_vision::study::tum_setup;
use vislink_vision::{DepthImage, FrameSource, RowSource, Tracker, TrackerConfig, TumSource};

/// Every row of a run over the committed recording (a blackout from 0.3 to 0.8 s), the
/// frames stamped as recorded and the inputs' clock `offset` s ahead of them.
fn tum_rows(offset: f64) -> Vec<(f64, String, f64, f64, f64, RowSource)> {
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../data/tum-fr1-rpy");
    let mut setup = tum_setup(&dir).unwrap();
    setup.time_offset = offset;
    let mut tracker = Tracker::new(&setup, TrackerConfig::default()).unwrap();
    let mut source = TumSource::open(&dir).unwrap();
    let inputs = source.inputs().to_vec();
    let (mut next, mut t0, mut all) = (0, None, Vec::new());
    while let Some(frame) = source.next_frame().unwrap() {
        let first = *t0.get_or_insert(frame.t);
        while next < inputs.len() && inputs[next].t + offset <= tracker.image_instant(frame.t) {
            tracker
                .input(inputs[next].t + offset, inputs[next].twist)
                .unwrap();
            next += 1;
        }
        let rows = if (0.3..0.8).contains(&(frame.t - first)) {
            tracker.missing_frame(frame.t).unwrap()
        } else {
            tracker
                .frame_lazy(frame.t, &frame.gray, &frame.depth)
                .unwrap()
        };
        all.extend(
            rows.iter()
                .map(|r| (r.t, r.id.to_string(), r.u, r.v, r.z, r.source)),
        );
    }
    all
}

/// The same recording with its inputs' clock shifted by 37 ms, and `time_offset` saying so,
/// gives the same tracks: up to the first frame back from the blackout, the same labels and
/// sources at the same frame stamps, the same pixels and depths to rounding; from it on,
/// re-acquisition searches on whole pixels, so a rounding can move a refined match by a
/// fraction of a pixel and the runs agree on the number of rows only.
#[test]
fn a_time_offset_is_the_inputs_clock_shifted() {
    let (plain, shifted) = (tum_rows(0.0), tum_rows(0.037));
    let back = plain
        .iter()
        .position(|r| r.5 == RowSource::Reacquired)
        .expect("a re-acquisition after the blackout");
    assert!(
        back > 1000,
        "too few rows before the first frame back: {back}"
    );
    let mut largest: f64 = 0.0;
    for (a, b) in plain[..back].iter().zip(&shifted) {
        assert_eq!((a.0, &a.1, a.5), (b.0, &b.1, b.5));
        largest = largest.max((a.2 - b.2).hypot(a.3 - b.3));
        assert!((a.4 - b.4).abs() <= 1e-6 * a.4, "{a:?} against {b:?}");
    }
    let predicted = plain[..back]
        .iter()
        .filter(|r| r.5 == RowSource::Predicted)
        .count();
    println!(
        "time offset: {back} rows before the first frame back ({predicted} predicted), \
         largest pixel difference {largest:.2e} px; {} and {} rows in all",
        plain.len(),
        shifted.len()
    );
    assert!(predicted > 500, "too few predicted rows: {predicted}");
    assert!(largest < 1e-3, "{largest} px");
    assert!(plain.len().abs_diff(shifted.len()) * 100 <= plain.len());
}

const F: f64 = 500.0;
const PLANE_Z: f64 = 2.0;
const READOUT: f64 = 0.03;

/// A smooth texture on the plane (sums of sines of incommensurate frequencies).
fn texture(x: f64, y: f64) -> u8 {
    let s = (37.0 * x).sin() * (41.0 * y).cos()
        + 0.6 * (83.0 * x + 29.0 * y).sin()
        + 0.4 * (131.0 * y - 71.0 * x).cos();
    (127.5 + 60.0 * s).clamp(0.0, 255.0) as u8
}

/// The camera panning at a constant twist: its pose at `t` (world = the pose at 0).
fn pose(t: f64) -> Isometry3<f64> {
    se3_exp(&twist(), t)
}

fn twist() -> Twist {
    Twist {
        linear: Vector3::new(0.05, 0.0, 0.02),
        angular: Vector3::new(0.0, 0.9, 0.0),
    }
}

/// The frame stamped `t` of a rolling-shutter camera: row `v` exposed at
/// `t + (v/480 − 1/2) · READOUT`, each row rendered exactly at its own pose.
fn render(t: f64) -> (GrayImage, DepthImage) {
    let mut gray = GrayImage::new(640, 480);
    let mut depth = DepthImage::new(640, 480);
    for v in 0..480 {
        let p = pose(t + (f64::from(v) / 480.0 - 0.5) * READOUT);
        let r = p.rotation.to_rotation_matrix();
        let c = p.translation.vector;
        for u in 0..640 {
            let ray = Vector3::new((f64::from(u) - 320.0) / F, (f64::from(v) - 240.0) / F, 1.0);
            let d = r * ray;
            let s = (PLANE_Z - c.z) / d.z;
            let w = c + d * s;
            gray.put_pixel(u, v, Luma([texture(w.x, w.y)]));
            depth.put_pixel(u, v, Luma([(s * ray.z * 5000.0).round() as u16]));
        }
    }
    (gray, depth)
}

/// The median distance, over a 0.3 s blackout, between the predicted rows and the exact
/// projection, at each frame's middle-row instant, of the point each track was seen on.
fn blackout_error(readout: f64) -> (f64, usize) {
    let setup = ReplaySetup::from_toml_str(
        &format!(
            "[robot]\nkind = \"camera\"\n[camera]\nf = 500.0\nimage_size = [640.0, 480.0]\n\
             readout = {readout}\n[estimator]\nscheme = \"exact\"\n"
        ),
        "rolling.toml",
    )
    .unwrap();
    let mut tracker = Tracker::new(&setup, TrackerConfig::default()).unwrap();
    let xi = twist();
    let inputs = xi.to_array();
    tracker.input(0.0, inputs).unwrap();
    let mut points = std::collections::HashMap::new();
    let mut errors = Vec::new();
    for k in 0..20 {
        let t = 0.1 + f64::from(k) / 30.0;
        if k < 10 {
            let (gray, depth) = render(t);
            let rows = tracker.frame(t, &gray, Some(&depth)).unwrap();
            // Each tracked row's point, from its pixel and the pose of its own row.
            for r in rows.iter().filter(|r| r.source == RowSource::Tracked) {
                let p = pose(t + (r.v / 480.0 - 0.5) * READOUT);
                let d = p.rotation * Vector3::new((r.u - 320.0) / F, (r.v - 240.0) / F, 1.0);
                let s = (PLANE_Z - p.translation.vector.z) / d.z;
                points.insert(r.id.to_string(), p.translation.vector + d * s);
            }
        } else {
            let rows = tracker.missing_frame(t).unwrap();
            let p = pose(t);
            for r in rows {
                if let Some(w) = points.get(&*r.id) {
                    let q = p.inverse_transform_point(&Point3::from(*w));
                    let (u, v) = (F * q.x / q.z + 320.0, F * q.y / q.z + 240.0);
                    errors.push((r.u - u).hypot(r.v - v));
                }
            }
        }
    }
    errors.sort_by(f64::total_cmp);
    (errors[errors.len() / 2], errors.len())
}

/// Rows rendered each at its own instant, the camera panning at 0.9 rad/s (about 15 px per
/// readout of 30 ms): with the readout in the setup, the blackout's predictions land on the
/// points; without it, each point is fused at the frame's stamp, up to half a readout off.
#[test]
fn a_rolling_shutter_is_fused_row_by_row() {
    let (modelled, n) = blackout_error(READOUT);
    let (ignored, _) = blackout_error(0.0);
    println!(
        "rolling shutter: blackout error median {modelled:.3} px with the readout, \
         {ignored:.3} px without ({n} predictions)"
    );
    assert!(n > 500, "too few predictions: {n}");
    assert!(modelled < 0.3, "{modelled} px");
    assert!(ignored > 3.0 * modelled, "{ignored} against {modelled} px");
}
