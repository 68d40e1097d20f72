//! Replays of recordings from calibrated cameras: raw pixels `u<i>, v<i>` through a lens,
//! checked against the exact world (the free camera moved exactly, every landmark
//! projected through the lens at every row).

use super::{TempDir, record};
use nalgebra::{Isometry3, Point3};
use std::sync::Arc;
use vislink::{Camera, FreeCamera};
use vislink_camera::{CalibratedCamera, CameraInfo};
use vislink_replay::{self as replay, ReplayOverrides};
use vislink_sim::world::World;

/// A plumb-bob camera inline (the `[camera]` keys) and its calibrated camera.
const PLUMB_BOB: &str = "fx = 812.4\nfy = 809.1\nu0 = 331.7\nv0 = 244.2\n\
                         model = \"plumb_bob\"\nd = [-0.28, 0.09, 0.001, -0.0005, -0.01]\n\
                         width = 640\nheight = 480\n";

/// A fisheye camera_info file (the equidistant model).
const FISHEYE_YAML: &str = "image_width: 848\nimage_height: 800\ncamera_name: fisheye\n\
     camera_matrix: {rows: 3, cols: 3, data: [286.2, 0, 421.3, 0, 286.4, 398.9, 0, 0, 1]}\n\
     distortion_model: equidistant\n\
     distortion_coefficients: {rows: 1, cols: 4, data: [-0.0075, 0.043, -0.041, 0.0078]}\n";

/// The calibrated camera that `[camera] <keys>` describes, built directly.
fn plumb_bob() -> CalibratedCamera {
    CalibratedCamera::new(
        vislink_camera::Intrinsics::new(812.4, 809.1, 331.7, 244.2).unwrap(),
        Box::new(vislink_camera::PlumbBob::new(-0.28, 0.09, 0.001, -0.0005, -0.01).unwrap()),
        Some((640.0, 480.0)),
    )
    .unwrap()
}

/// A free camera's uneven motion in front of landmarks spread over the image, with the
/// exact `(X, Y, z)` of every landmark at every row in the feature camera of `fx`.
fn motion(fx: f64, spread: f64) -> super::Recording {
    let world = World {
        camera: Camera::new(fx).unwrap(),
        calibrated: None,
        landmarks: vec![
            Point3::new(0.0, 0.0, 3.0),
            Point3::new(spread, 0.7 * spread, 3.5),
            Point3::new(-spread, 0.6 * spread, 2.8),
            Point3::new(0.8 * spread, -0.7 * spread, 3.2),
            Point3::new(-0.9 * spread, -0.5 * spread, 4.0),
            Point3::new(0.3 * spread, 0.9 * spread, 2.6),
        ],
    };
    let twists: [[f64; 6]; 5] = [
        [0.10, 0.05, 0.20, 0.02, -0.05, 0.03],
        [-0.05, 0.08, 0.15, -0.03, 0.04, 0.10],
        [0.12, -0.06, 0.25, 0.04, 0.02, -0.06],
        [0.02, 0.02, 0.10, 0.00, 0.06, 0.00],
        [0.08, 0.04, -0.05, -0.03, -0.02, 0.04],
    ];
    let steps: Vec<(Vec<f64>, f64)> = (0..20)
        .map(|r| (twists[r % 5].to_vec(), 0.1 + 0.02 * (r % 3) as f64))
        .collect();
    let start = FreeCamera::configuration(&Isometry3::identity()).to_vec();
    record(Arc::new(FreeCamera), &world, &start, &steps)
}

/// The raw pixels of every landmark at row `r`: the exact state through the lens (`None`
/// for a point outside the lens's region, which has no raw pixel).
fn raw_or_none(
    rec: &super::Recording,
    camera: &CalibratedCamera,
    r: usize,
) -> Vec<Option<(f64, f64)>> {
    let fx = camera.intrinsics().fx();
    rec.truth[r]
        .chunks_exact(3)
        .map(|s| {
            let p = Point3::new(s[0] / fx * s[2], s[1] / fx * s[2], s[2]);
            camera.project(&p).ok()
        })
        .collect()
}

/// [`raw_or_none`] for a row where every point has a raw pixel.
fn raw_truth(rec: &super::Recording, camera: &CalibratedCamera, r: usize) -> Vec<(f64, f64)> {
    raw_or_none(rec, camera, r)
        .into_iter()
        .map(|p| p.expect("every point imaged"))
        .collect()
}

/// LOG.csv in raw pixels: row 0 and the rows in `imaged` give every point's `u, v` (row 0
/// with its depth), the other rows none.
fn raw_log(rec: &super::Recording, camera: &CalibratedCamera, imaged: &[usize]) -> String {
    let n = rec.truth[0].len() / 3;
    let mut header = vec!["t", "vx", "vy", "vz", "wx", "wy", "wz"]
        .into_iter()
        .map(String::from)
        .collect::<Vec<_>>();
    for i in 1..=n {
        header.extend([format!("u{i}"), format!("v{i}"), format!("Z{i}")]);
    }
    let mut out = header.join(",") + "\n";
    for r in 0..rec.times.len() {
        let mut row = vec![format!("{}", rec.times[r])];
        row.extend(rec.inputs[r].iter().map(|u| format!("{u}")));
        let shown = r == 0 || imaged.contains(&r);
        for (i, pixel) in raw_or_none(rec, camera, r).into_iter().enumerate() {
            match pixel.filter(|_| shown) {
                Some((u, v)) => row.extend([format!("{u}"), format!("{v}")]),
                None => row.extend([String::new(), String::new()]),
            }
            row.push(if r == 0 {
                format!("{}", rec.truth[r][3 * i + 2])
            } else {
                String::new()
            });
        }
        out += &(row.join(",") + "\n");
    }
    out
}

/// Replays `log` with `setup` (in a folder that also holds `extra` files), returning EST.csv.
fn replay_text(setup: &str, log: &str, extra: &[(&str, &str)], scheme: &str) -> String {
    let dir = TempDir::new("calibrated");
    let (s, l, o) = (
        dir.path("setup.toml"),
        dir.path("log.csv"),
        dir.path("est.csv"),
    );
    std::fs::write(&s, setup).unwrap();
    std::fs::write(&l, log).unwrap();
    for (name, text) in extra {
        std::fs::write(dir.path(name), text).unwrap();
    }
    let overrides = ReplayOverrides {
        scheme: Some(scheme.to_string()),
        ..ReplayOverrides::default()
    };
    replay::replay_files(&vislink::Registry::builtin(), &s, &l, &o, &overrides)
        .unwrap_or_else(|e| panic!("{scheme}: {e}"));
    std::fs::read_to_string(&o).unwrap()
}

/// The largest raw-pixel distance between EST.csv's `u<i>, v<i>` and the exact world, over
/// the rows in `rows`; checks the header's raw-pixel columns.
fn worst_raw_error(
    est: &str,
    rec: &super::Recording,
    camera: &CalibratedCamera,
    rows: impl Fn(usize) -> bool,
) -> f64 {
    let mut lines = est.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let n = rec.truth[0].len() / 3;
    assert_eq!(&header[..4], ["t", "u1", "v1", "Z1"], "{header:?}");
    assert_eq!(header[3 * n + 1], "measured");
    let mut worst = 0.0f64;
    for (r, line) in lines.enumerate() {
        if !rows(r) {
            continue;
        }
        let cells: Vec<f64> = line
            .split(',')
            .take(3 * n + 1)
            .map(|c| c.parse().unwrap())
            .collect();
        for (i, (u, v)) in raw_truth(rec, camera, r).into_iter().enumerate() {
            let d = (cells[1 + 3 * i] - u).hypot(cells[2 + 3 * i] - v);
            worst = worst.max(d);
        }
    }
    worst
}

#[test]
fn raw_pixel_logs_replay_at_rounding_through_a_plumb_bob_lens() {
    let camera = plumb_bob();
    let rec = motion(812.4, 0.9);
    let log = raw_log(&rec, &camera, &[8]);
    let setup = format!("[robot]\nkind = \"camera\"\n[camera]\n{PLUMB_BOB}");
    for (scheme, bound) in [("exact", 1e-9), ("rk4", 1e-7)] {
        let est = replay_text(&setup, &log, &[], scheme);
        let worst = worst_raw_error(&est, &rec, &camera, |r| r > 0 && r != 8);
        eprintln!("plumb bob, {scheme}: {worst:.1e} px from the exact world");
        assert!(worst < bound, "{scheme}: {worst:e} px from the exact world");
        // The measured rows are the measurements, read back through the lens.
        let measured = worst_raw_error(&est, &rec, &camera, |r| r == 0 || r == 8);
        assert!(measured < 1e-8, "{scheme}: measured rows {measured:e} px");
    }
}

#[test]
fn raw_pixel_logs_replay_at_rounding_with_a_camera_info_fisheye() {
    let info = CameraInfo::parse(FISHEYE_YAML, "fisheye.yaml").unwrap();
    let camera: CalibratedCamera = info.camera().unwrap();
    // Points out to about 60° off the axis, where the fisheye bends the most.
    let rec = motion(286.2, 2.4);
    let log = raw_log(&rec, &camera, &[]);
    let setup = "[robot]\nkind = \"camera\"\n[camera]\ncalibration = \"fisheye.yaml\"\n";
    for (scheme, bound) in [("exact", 1e-9), ("rk4", 1e-7)] {
        let est = replay_text(setup, &log, &[("fisheye.yaml", FISHEYE_YAML)], scheme);
        let worst = worst_raw_error(&est, &rec, &camera, |r| r > 0);
        eprintln!("fisheye, {scheme}: {worst:.1e} px from the exact world");
        assert!(worst < bound, "{scheme}: {worst:e} px from the exact world");
    }
}

/// With `f` alone, raw pixels are the state plus the principal point: the same replay as
/// the `X, Y` log, answered in raw pixels.
#[test]
fn raw_pixels_of_the_ideal_camera_are_offset_by_the_principal_point() {
    let rec = motion(800.0, 0.8);
    let n = rec.truth[0].len() / 3;
    let (u0, v0) = (320.0, 240.0);
    let setup = format!(
        "[robot]\nkind = \"camera\"\n[camera]\nf = 800.0\nprincipal_point = [{u0}, {v0}]\n"
    );
    let ideal = CalibratedCamera::new(
        vislink_camera::Intrinsics::new(800.0, 800.0, u0, v0).unwrap(),
        Box::new(vislink_camera::NoDistortion),
        None,
    )
    .unwrap();
    let raw = raw_log(&rec, &ideal, &[]);
    let est = replay_text(&setup, &raw, &[], "exact");
    let worst = worst_raw_error(&est, &rec, &ideal, |r| r > 0);
    assert!(worst < 1e-8, "{worst:e} px");
    // `t`, the states, `measured`, and one `measured<i>` per point.
    assert_eq!(est.lines().next().unwrap().split(',').count(), 4 * n + 2);
}

/// The out-of-view test uses the raw image: a point whose distorted pixel leaves the
/// 640 × 480 image is flagged exactly on the rows where the exact world's raw pixel does.
#[test]
fn out_of_view_is_decided_on_the_raw_image() {
    let camera = plumb_bob();
    let outside = |rec: &super::Recording, r: usize| {
        raw_or_none(rec, &camera, r)
            .iter()
            .any(|p| p.is_none_or(|(u, v)| !camera.is_visible(u, v)))
    };
    // The widest spread of the landmarks (in 5 % steps) that the camera sees whole at the
    // start: its motion then takes some of them out of the image.
    let rec = (1..40)
        .rev()
        .map(|k| motion(812.4, 0.05 * k as f64))
        .find(|rec| !outside(rec, 0))
        .unwrap();
    let flagged: Vec<usize> = (1..rec.times.len()).filter(|&r| outside(&rec, r)).collect();
    assert!(
        !flagged.is_empty(),
        "the motion takes a point out of the image"
    );
    let log = raw_log(&rec, &camera, &[]);
    let setup = format!("[robot]\nkind = \"camera\"\n[camera]\n{PLUMB_BOB}");
    let est = replay_text(&setup, &log, &[], "exact");
    let mut lines = est.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let column = header.iter().position(|c| *c == "out_of_view").unwrap();
    let got: Vec<usize> = lines
        .enumerate()
        .filter(|(_, l)| l.split(',').nth(column) == Some("1"))
        .map(|(r, _)| r)
        .collect();
    assert_eq!(got, flagged);
}

/// Errors of the file, line, column and key for bad raw pixels and bad calibrations.
#[test]
fn bad_raw_pixels_and_calibrations_fail_clearly() {
    let camera = plumb_bob();
    let rec = motion(812.4, 0.9);
    let log = raw_log(&rec, &camera, &[]);
    let setup = format!("[robot]\nkind = \"camera\"\n[camera]\n{PLUMB_BOB}");
    let fails = |setup: &str, log: &str, extra: &[(&str, &str)]| -> String {
        let dir = TempDir::new("calibrated-bad");
        let (s, l, o) = (
            dir.path("setup.toml"),
            dir.path("log.csv"),
            dir.path("est.csv"),
        );
        std::fs::write(&s, setup).unwrap();
        std::fs::write(&l, log).unwrap();
        for (name, text) in extra {
            std::fs::write(dir.path(name), text).unwrap();
        }
        let e = replay::replay_files(
            &vislink::Registry::builtin(),
            &s,
            &l,
            &o,
            &ReplayOverrides::default(),
        )
        .unwrap_err();
        assert!(!o.exists(), "no EST.csv after an error: {e}");
        e.to_string()
    };
    // A raw pixel far outside the image: beyond what the lens can undistort.
    let mut lines: Vec<String> = log.lines().map(String::from).collect();
    let mut cells: Vec<String> = lines[3].split(',').map(String::from).collect();
    (cells[7], cells[8]) = ("-5000".into(), "-4000".into());
    lines[3] = cells.join(",");
    let bad = lines.join("\n") + "\n";
    let m = fails(
        &format!("{setup}[estimator]\nscheme = \"rk4\"\n"),
        &bad,
        &[],
    );
    assert!(
        m.contains("log.csv: line 4") && m.contains("`u1`") && m.contains("cannot be undistorted"),
        "{m}"
    );
    // Raw pixels and states mixed in one log.
    let mixed = log.replacen("u2,v2", "X2,Y2", 1);
    let m = fails(
        &format!("{setup}[estimator]\nscheme = \"rk4\"\n"),
        &mixed,
        &[],
    );
    assert!(m.contains("mixes raw pixels"), "{m}");
    // A calibration file: each problem names the YAML file, its line and key.
    let with_file = "[robot]\nkind = \"camera\"\n[camera]\ncalibration = \"cam.yaml\"\n\
                     [estimator]\nscheme = \"rk4\"\n";
    for (yaml, line, key) in [
        (
            FISHEYE_YAML.replace(
                "rows: 3, cols: 3, data: [286.2, 0,",
                "rows: 3, cols: 3, data: [",
            ),
            4,
            "camera_matrix",
        ),
        (
            FISHEYE_YAML.replace("equidistant", "rational_polynomial"),
            5,
            "distortion_model",
        ),
        (
            FISHEYE_YAML.replace(", 0.0078]", "]"),
            6,
            "distortion_coefficients",
        ),
        (
            FISHEYE_YAML.replace("[286.2,", "[-286.2,"),
            4,
            "camera_matrix",
        ),
    ] {
        let m = fails(with_file, &log, &[("cam.yaml", &yaml)]);
        assert!(
            m.contains("cam.yaml: line ") && m.contains(&format!("line {line}")) && m.contains(key),
            "{m}"
        );
        assert!(m.contains("camera.calibration"), "{m}");
    }
    // Inline keys: the wrong coefficient count, an unknown model, a non-positive fx.
    for (from, to, key) in [
        ("-0.01]", "]", "camera.d"),
        ("plumb_bob", "kannala", "camera.model"),
        ("fx = 812.4", "fx = -812.4", "camera.fx"),
        ("fy = 809.1\n", "", "camera.fy"),
    ] {
        let m = fails(&setup.replace(from, to), &log, &[]);
        assert!(m.contains("setup.toml:") && m.contains(key), "{m}");
    }
}

/// The example of `scenarios/calibrated-example/`: the plumb-bob camera's camera_info file,
/// a setup naming it, and a raw-pixel log of the free camera's motion with the image lost
/// after row 0. Regenerate with `VISLINK_BLESS=1 cargo test --test integration calibrated`.
#[test]
fn calibrated_example_is_up_to_date_and_replays_at_rounding() {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios/calibrated-example");
    let camera = plumb_bob();
    let rec = motion(812.4, 0.6);
    let files = [
        (
            "camera.yaml",
            "# A ROS camera_info file (camera_calibration's format) of a 640 x 480 camera with\n\
             # plumb-bob lens distortion.\n\
             image_width: 640\nimage_height: 480\ncamera_name: example\n\
             camera_matrix:\n  rows: 3\n  cols: 3\n  data: [812.4, 0, 331.7, 0, 809.1, 244.2, 0, 0, 1]\n\
             distortion_model: plumb_bob\n\
             distortion_coefficients:\n  rows: 1\n  cols: 5\n  data: [-0.28, 0.09, 0.001, -0.0005, -0.01]\n"
                .to_string(),
        ),
        (
            "setup.toml",
            "# A free-flying camera with a calibrated lens; the log is in raw pixels\n\
             # (generated by tests/replay/calibrated.rs; see book/src/calibrated-camera.md).\n\
             [robot]\nkind = \"camera\"\n\n[camera]\ncalibration = \"camera.yaml\"\n\n\
             [estimator]\nscheme = \"exact\"\n"
                .to_string(),
        ),
        ("log.csv", raw_log(&rec, &camera, &[8])),
    ];
    if std::env::var_os("VISLINK_BLESS").is_some() {
        std::fs::create_dir_all(&dir).unwrap();
        for (name, text) in &files {
            std::fs::write(dir.join(name), text).unwrap();
        }
    }
    for (name, text) in &files {
        let committed = std::fs::read_to_string(dir.join(name)).unwrap_or_default();
        assert_eq!(
            &committed, text,
            "scenarios/calibrated-example/{name} is stale: rerun with VISLINK_BLESS=1"
        );
    }
    let out = TempDir::new("calibrated-example");
    replay::replay_files(
        &vislink::Registry::builtin(),
        &dir.join("setup.toml"),
        &dir.join("log.csv"),
        &out.path("est.csv"),
        &ReplayOverrides::default(),
    )
    .unwrap();
    let est = std::fs::read_to_string(out.path("est.csv")).unwrap();
    let worst = worst_raw_error(&est, &rec, &camera, |r| r > 0 && r != 8);
    assert!(worst < 1e-9, "{worst:e} px from the exact world");
}
