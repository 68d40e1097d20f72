//! The front end's speed, side by side with OpenCV on one thread.
//!
//! - `per_frame/optical-flow-lk`: per frame of the recording, the new frame's pyramid and
//!   the forward-backward Lucas–Kanade of the 150 strongest Shi–Tomasi corners of the
//!   last frame (21 × 21 windows, 3 levels, 30 iterations), as the tracker runs it;
//!   `per_frame/optical-flow-lk, both pyramids` builds both frames' pyramids as OpenCV's
//!   Python binding must. OpenCV's `calcOpticalFlowPyrLK` (forward and back, the same
//!   window, levels, iterations) is timed by `scripts/opencv_klt.py time` at the start of
//!   the run with `cv2.setNumThreads(1)`, its figures printed beside (skipped with a
//!   reason when python3 or cv2 is missing).
//! - `end_to_end`: the whole recording through `vislink track`'s pipeline (decoding the
//!   PNGs, tracking, detection, the exact reconstruction), and its multiple of real time.
//!
//! The recording is the committed excerpt, or the TUM folder in `VISLINK_BENCH_TUM`.

use criterion::{Criterion, criterion_group, criterion_main};
use image::GrayImage;
use optical_flow_lk::{
    DEFAULT_MIN_EIGEN_THRESHOLD, TrackParams, TrackerContext, good_features_to_track,
};
use std::hint::black_box;
use std::path::PathBuf;
use std::time::Instant;
use vislink_vision::run::{SourcePaths, TrackFiles};

fn recording() -> PathBuf {
    std::env::var_os("VISLINK_BENCH_TUM").map_or_else(
        || PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../data/tum-fr1-rpy"),
        PathBuf::from,
    )
}

/// The grey frames of the recording's associations.txt, in order.
fn frame_files() -> Vec<PathBuf> {
    let dir = recording();
    let text = std::fs::read_to_string(dir.join("associations.txt")).expect("associations.txt");
    text.lines()
        .filter(|l| !l.starts_with('#') && !l.trim().is_empty())
        .map(|l| dir.join(l.split_whitespace().nth(1).expect("a file")))
        .collect()
}

const PARAMS: TrackParams = TrackParams {
    window_size: 21,
    max_iterations: 30,
    min_eigen_threshold: DEFAULT_MIN_EIGEN_THRESHOLD,
};
const LEVELS: usize = 3;

fn opencv_side_by_side(files: &[PathBuf]) {
    let list =
        std::env::temp_dir().join(format!("vislink-bench-frames-{}.txt", std::process::id()));
    let names: Vec<String> = files.iter().map(|f| f.display().to_string()).collect();
    if std::fs::write(&list, names.join("\n")).is_err() {
        println!("opencv: skipped (cannot write the frame list)");
        return;
    }
    let script = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("scripts/opencv_klt.py");
    match std::process::Command::new("python3")
        .arg(&script)
        .arg("time")
        .arg(&list)
        .output()
    {
        Ok(out) if out.status.success() => print!("{}", String::from_utf8_lossy(&out.stdout)),
        Ok(out) => println!(
            "opencv: skipped ({})",
            String::from_utf8_lossy(&out.stderr)
                .lines()
                .last()
                .unwrap_or("failed")
        ),
        Err(e) => println!("opencv: skipped (python3: {e})"),
    }
    let _ = std::fs::remove_file(&list);
}

fn per_frame(c: &mut Criterion) {
    let files = frame_files();
    opencv_side_by_side(&files);
    let frames: Vec<GrayImage> = files
        .iter()
        .map(|f| image::open(f).expect("a frame").into_luma8())
        .collect();
    let points: Vec<Vec<(f32, f32)>> = frames
        .iter()
        .map(|f| {
            let mut c = good_features_to_track(f, 0.01, 10);
            c.truncate(150);
            c.iter().map(|c| c.position()).collect()
        })
        .collect();
    let mut group = c.benchmark_group("per_frame");
    group.bench_function("optical-flow-lk", |b| {
        let mut ctx = TrackerContext::new();
        let mut k = 0;
        ctx.advance(&frames[0], LEVELS);
        b.iter(|| {
            let next = (k + 1) % frames.len();
            if next == 0 {
                ctx.advance(&frames[0], LEVELS);
                k = 0;
                return;
            }
            ctx.advance(&frames[next], LEVELS);
            black_box(ctx.track_fb(&points[k], None, PARAMS, 1.0));
            k = next;
        });
    });
    group.bench_function("optical-flow-lk, both pyramids", |b| {
        let mut ctx = TrackerContext::new();
        let mut k = 0;
        b.iter(|| {
            let next = (k + 1) % (frames.len() - 1);
            ctx.prepare(&frames[k], &frames[k + 1], LEVELS);
            black_box(ctx.track_fb(&points[k], None, PARAMS, 1.0));
            k = next;
        });
    });
    group.finish();
}

fn end_to_end(c: &mut Criterion) {
    let dir = recording();
    let work = tempfile::tempdir().expect("a temporary folder");
    let setup = work.path().join("setup.toml");
    let calibration = dir.join("camera_info.yaml");
    let text = format!(
        "[robot]\nkind = \"camera\"\n[camera]\ncalibration = \"{}\"\n[estimator]\nscheme = \"exact\"\n",
        calibration.display()
    );
    std::fs::write(&setup, text).expect("the setup");
    let out = work.path().join("tracks.csv");
    let registry = vislink_tools::Registry::builtin();
    let files = TrackFiles {
        setup: &setup,
        source: SourcePaths::Tum(&dir),
        out: &out,
        est: None,
        overlay: None,
    };
    let start = Instant::now();
    let s = vislink_vision::run::track_files(&registry, files, &[]).expect("a run");
    let took = start.elapsed().as_secs_f64();
    println!(
        "end to end: {} frames, {:.3} s of recording in {:.3} s: {:.1}x real time",
        s.counters.frames,
        s.t_last - s.t_first,
        took,
        (s.t_last - s.t_first) / took
    );
    let mut group = c.benchmark_group("end_to_end");
    group.sample_size(10);
    group.bench_function("recording", |b| {
        b.iter(|| {
            black_box(vislink_vision::run::track_files(&registry, files, &[]).expect("a run"))
        })
    });
    group.finish();
}

criterion_group!(benches, per_frame, end_to_end);
criterion_main!(benches);
