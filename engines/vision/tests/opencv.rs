//! The front end's Lucas–Kanade against OpenCV's `calcOpticalFlowPyrLK` on the committed
//! recording: the same Shi–Tomasi points of each frame tracked into the next with the same
//! window (21 × 21), levels (3) and iterations (30); the median distance between the two
//! trackers' results, over the points both track, must be at most 0.1 px. Runs python3
//! with cv2 (`scripts/opencv_klt.py track`); skipped with the reason printed when either is
//! missing.

use optical_flow_lk::{
    DEFAULT_MIN_EIGEN_THRESHOLD, TrackParams, TrackStatus, TrackerContext, good_features_to_track,
};
use std::fmt::Write as _;
use std::path::PathBuf;
use std::process::Command;

fn recording() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../data/tum-fr1-rpy")
}

fn opencv_available() -> Result<(), String> {
    match Command::new("python3").args(["-c", "import cv2"]).output() {
        Ok(o) if o.status.success() => Ok(()),
        Ok(o) => Err(format!(
            "python3 has no cv2: {}",
            String::from_utf8_lossy(&o.stderr)
                .lines()
                .last()
                .unwrap_or("")
        )),
        Err(e) => Err(format!("no python3: {e}")),
    }
}

#[test]
fn tracks_agree_with_opencv_frame_to_frame() {
    if let Err(reason) = opencv_available() {
        println!("skipped: {reason}");
        return;
    }
    let dir = recording();
    let text = std::fs::read_to_string(dir.join("associations.txt")).unwrap();
    let files: Vec<PathBuf> = text
        .lines()
        .filter(|l| !l.starts_with('#') && !l.trim().is_empty())
        .map(|l| dir.join(l.split_whitespace().nth(1).unwrap()))
        .take(20)
        .collect();
    let frames: Vec<_> = files
        .iter()
        .map(|f| image::open(f).unwrap().into_luma8())
        .collect();
    let params = TrackParams {
        window_size: 21,
        max_iterations: 30,
        min_eigen_threshold: DEFAULT_MIN_EIGEN_THRESHOLD,
    };
    let mut ctx = TrackerContext::new();
    let mut points_csv = String::from("pair,x,y\n");
    let mut ours: Vec<Option<(f32, f32)>> = Vec::new();
    for k in 0..frames.len() - 1 {
        let mut corners = good_features_to_track(&frames[k], 0.01, 10);
        corners.truncate(150);
        let pts: Vec<(f32, f32)> = corners.iter().map(|c| c.position()).collect();
        for p in &pts {
            writeln!(points_csv, "{k},{},{}", p.0, p.1).unwrap();
        }
        ctx.prepare(&frames[k], &frames[k + 1], 3);
        for r in ctx.track(&pts, None, params) {
            ours.push((r.status == TrackStatus::Tracked).then_some(r.pos));
        }
    }
    let work = tempfile::tempdir().unwrap();
    let (list, points, out) = (
        work.path().join("frames.txt"),
        work.path().join("points.csv"),
        work.path().join("opencv.csv"),
    );
    let names: Vec<String> = files.iter().map(|f| f.display().to_string()).collect();
    std::fs::write(&list, names.join("\n")).unwrap();
    std::fs::write(&points, points_csv).unwrap();
    let script = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("scripts/opencv_klt.py");
    let status = Command::new("python3")
        .arg(&script)
        .arg("track")
        .args([&list, &points, &out])
        .status()
        .unwrap();
    assert!(status.success(), "the OpenCV script failed");
    let theirs = std::fs::read_to_string(&out).unwrap();
    let theirs: Vec<(f32, f32, bool)> = theirs
        .lines()
        .skip(1)
        .map(|l| {
            let f: Vec<&str> = l.split(',').collect();
            (f[1].parse().unwrap(), f[2].parse().unwrap(), f[3] == "1")
        })
        .collect();
    assert_eq!(theirs.len(), ours.len(), "one OpenCV result per point");
    let mut d: Vec<f64> = ours
        .iter()
        .zip(&theirs)
        .filter_map(|(o, t)| match (o, t.2) {
            (Some(p), true) => Some(f64::from((p.0 - t.0).hypot(p.1 - t.1))),
            _ => None,
        })
        .collect();
    d.sort_by(f64::total_cmp);
    let median = d[d.len() / 2];
    let p90 = d[d.len() * 9 / 10];
    println!(
        "optical-flow-lk against OpenCV: {} points both tracked of {}, median {median:.4} px, \
         p90 {p90:.4} px",
        d.len(),
        ours.len()
    );
    assert!(d.len() * 2 > ours.len(), "too few points both tracked");
    assert!(median <= 0.1, "median {median} px");
}
