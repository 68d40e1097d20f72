//! OpenCV as an outside reference: its `projectPoints` / `fisheye.projectPoints` must give
//! our raw pixels of the same camera-frame points, and its `undistortPoints` /
//! `fisheye.undistortPoints` our normalized points of those pixels.
//!
//! Skipped, with a message, when `python3` cannot import `cv2` (`.ci/run` installs
//! `opencv-python-headless`). OpenCV's undistortions are fixed-point iterations with a small
//! default iteration count (5 for the plumb bob), so they are run with a tight termination
//! criterion (100 iterations, ε = 1e-14) where OpenCV accepts one, and compared loosely: to
//! 1e-5 in normalized units, which the 5 default iterations meet (they leave about 4e-6 at
//! the corners of this image). With the criterion (OpenCV 4.x recent and 5) the two agree to
//! about 1e-14, and the projections to about 1e-13 px.

use crate::support::*;
use nalgebra::Point3;
use std::io::Write;
use std::process::{Command, Stdio};
use vislink_camera::CalibratedCamera;

/// Reads `x y z` lines from stdin; argv: model, fx fy cx cy, coefficients. Prints per point
/// `u v` (OpenCV's projection of the point) and `x y` (OpenCV's undistortion of the pixel given
/// after the point on the same line).
const SCRIPT: &str = r#"
import sys
import numpy as np
import cv2
model = sys.argv[1]
fx, fy, cx, cy = map(float, sys.argv[2:6])
d = np.array(list(map(float, sys.argv[6:])), dtype=np.float64)
rows = np.array([list(map(float, l.split())) for l in sys.stdin if l.strip()], dtype=np.float64)
points, pixels = rows[:, 0:3], rows[:, 3:5]
K = np.array([[fx, 0, cx], [0, fy, cy], [0, 0, 1]], dtype=np.float64)
zero = np.zeros(3)
criteria = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 100, 1e-14)
if model == "plumb_bob":
    projected, _ = cv2.projectPoints(points.reshape(-1, 1, 3), zero, zero, K, d)
    src = pixels.reshape(-1, 1, 2)
    try:
        undistorted = cv2.undistortPoints(src, K, d, criteria=criteria)
    except Exception:
        undistorted = cv2.undistortPoints(src, K, d)
else:
    projected, _ = cv2.fisheye.projectPoints(points.reshape(1, -1, 3), zero, zero, K, d)
    src = pixels.reshape(1, -1, 2)
    try:
        undistorted = cv2.fisheye.undistortPoints(src, K, d, criteria=criteria)
    except Exception:
        undistorted = cv2.fisheye.undistortPoints(src, K, d)
projected = projected.reshape(-1, 2)
undistorted = undistorted.reshape(-1, 2)
for (u, v), (x, y) in zip(projected, undistorted):
    print(repr(float(u)), repr(float(v)), repr(float(x)), repr(float(y)))
"#;

fn opencv_available() -> bool {
    Command::new("python3")
        .args(["-c", "import cv2"])
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .status()
        .is_ok_and(|s| s.success())
}

/// OpenCV's `(u, v, x, y)` for each point and our pixel of it.
fn opencv(args: &[String], input: &str) -> Vec<[f64; 4]> {
    let mut child = Command::new("python3")
        .args(["-c", SCRIPT])
        .args(args)
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("python3 runs");
    child
        .stdin
        .take()
        .expect("stdin")
        .write_all(input.as_bytes())
        .expect("the points are written");
    let output = child.wait_with_output().expect("python3 finishes");
    assert!(
        output.status.success(),
        "the OpenCV script failed: {}",
        String::from_utf8_lossy(&output.stderr)
    );
    String::from_utf8(output.stdout)
        .expect("utf-8")
        .lines()
        .map(|line| {
            let v: Vec<f64> = line
                .split_whitespace()
                .map(|t| t.parse().unwrap())
                .collect();
            [v[0], v[1], v[2], v[3]]
        })
        .collect()
}

/// Compares one camera with OpenCV on points drawn over its region (at most `max_angle`
/// degrees off the axis); returns the worst pixel and normalized differences.
fn compare(
    camera: &CalibratedCamera,
    model: &str,
    intrinsics: [f64; 4],
    coefficients: &[f64],
    max_angle: f64,
) -> (f64, f64) {
    let mut rng = Rng::seed_from_u64(31);
    let radius = camera.region().radius.min(max_angle.to_radians().tan());
    let points: Vec<Point3<f64>> = (0..2000)
        .map(|_| {
            let n = normalized_in_disc(&mut rng, radius);
            point_at(&mut rng, n)
        })
        .collect();
    let pixels: Vec<(f64, f64)> = points.iter().map(|p| camera.project(p).unwrap()).collect();
    let input: String = points
        .iter()
        .zip(&pixels)
        .map(|(p, (u, v))| format!("{:e} {:e} {:e} {:e} {:e}\n", p.x, p.y, p.z, u, v))
        .collect();
    let args: Vec<String> = std::iter::once(model.to_string())
        .chain(
            intrinsics
                .iter()
                .chain(coefficients)
                .map(|v| format!("{v:e}")),
        )
        .collect();
    let reference = opencv(&args, &input);
    assert_eq!(reference.len(), points.len());
    let (mut pixel, mut normalized): (f64, f64) = (0.0, 0.0);
    for ((p, (u, v)), [cu, cv, cx, cy]) in points.iter().zip(&pixels).zip(reference) {
        pixel = pixel.max((u - cu).abs().max((v - cv).abs()));
        let (x, y) = camera.raw_to_normalized(*u, *v).unwrap();
        assert!((x - p.x / p.z).abs() <= 1e-12 && (y - p.y / p.z).abs() <= 1e-12);
        normalized = normalized.max((x - cx).abs().max((y - cy).abs()));
    }
    (pixel, normalized)
}

#[test]
fn projections_and_undistortions_match_opencv() {
    if !opencv_available() {
        println!("skipped: python3 cannot import cv2 (pip install opencv-python-headless numpy)");
        return;
    }
    let (pixel, normalized) = compare(
        &plumb_bob_camera(),
        "plumb_bob",
        PLUMB_BOB_INTRINSICS,
        &PLUMB_BOB_K,
        90.0,
    );
    println!("plumb_bob against OpenCV: projection {pixel:.1e} px, undistortion {normalized:.1e}");
    assert!(pixel <= 1e-9, "{pixel:e}");
    assert!(normalized <= 1e-5, "{normalized:e}");

    let (pixel, normalized) = compare(
        &fisheye_camera(),
        "equidistant",
        FISHEYE_INTRINSICS,
        &FISHEYE_K,
        80.0,
    );
    println!(
        "equidistant against OpenCV: projection {pixel:.1e} px, undistortion {normalized:.1e}"
    );
    assert!(pixel <= 1e-9, "{pixel:e}");
    assert!(normalized <= 1e-5, "{normalized:e}");
}
