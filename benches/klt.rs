//! The front end's speed, side by side with OpenCV on one thread, in one run.
//!
//! - At the start, `engines/vision/scripts/opencv_klt.py time` runs OpenCV on the same frames with
//!   `cv2.setNumThreads(1)` (skipped with a reason when python3 or cv2 is missing): per
//!   frame pair, `goodFeaturesToTrack` (the 150 strongest corners, quality 0.01, 10 px
//!   apart) on the last frame, then `calcOpticalFlowPyrLK` forward and back (21 × 21
//!   windows, 3 levels, 30 iterations; its Python binding builds both pyramids each call).
//!   Then the same work with `optical-flow-lk` over every frame pair, timed by this
//!   thread's CPU clock, and both printed side by side (`ours` and `opencv` lines, ms of
//!   CPU a frame pair, tracking alone and detection plus tracking).
//! - `per_frame/optical-flow-lk`: per frame of the recording, the new frame's pyramid and
//!   the forward-backward Lucas–Kanade of the 150 strongest Shi–Tomasi corners of the last
//!   frame, as the tracker runs it (one pyramid a frame, the last one reused);
//!   `per_frame/optical-flow-lk, both pyramids` builds both frames' pyramids as OpenCV's
//!   Python binding must; `per_frame/optical-flow-lk, detect and track` adds the
//!   detection on the last frame.
//! - `end_to_end`: the whole recording through `vislink track`'s pipeline (decoding the
//!   PNGs, tracking, detection, the exact reconstruction, TRACKS.csv), and its multiple of
//!   real time in CPU time of this thread and in wall-clock time.
//!
//! The recording is the committed excerpt, or the TUM folder in `VISLINK_BENCH_TUM`.

mod common;

use common::cpu_time;
use criterion::{Criterion, criterion_group, criterion_main};
use image::GrayImage;
use optical_flow_lk::{
    DEFAULT_MIN_EIGEN_THRESHOLD, DetectorContext, TrackParams, TrackerContext,
    good_features_to_track,
};
use std::hint::black_box;
use std::path::PathBuf;
use std::time::{Duration, Instant};
use vislink_vision::run::{SourcePaths, TrackFiles};

fn recording() -> PathBuf {
    std::env::var_os("VISLINK_BENCH_TUM").map_or_else(
        || PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../data/tum-fr1-rpy"),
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
const POINTS: usize = 150;

/// The 150 strongest corners of `frame`, as OpenCV's `goodFeaturesToTrack(frame, 150, 0.01,
/// 10)` picks them.
fn strongest(detector: &mut DetectorContext, frame: &GrayImage) -> Vec<(f32, f32)> {
    let corners = detector.detect(frame, 0.01, 10);
    corners.iter().take(POINTS).map(|c| c.position()).collect()
}

/// Our side of the side-by-side figures: over every frame pair, as the OpenCV script does,
/// the mean CPU time of the tracking alone (the new frame's pyramid and the
/// forward-backward search) and of the detection on the last frame plus the tracking.
fn ours_side_by_side(frames: &[GrayImage], repeat: usize) {
    let mut detector = DetectorContext::new();
    let mut ctx = TrackerContext::new();
    let (mut track, mut total, mut pairs) = (Duration::ZERO, Duration::ZERO, 0u32);
    for _ in 0..repeat {
        ctx.advance(&frames[0], LEVELS);
        for w in frames.windows(2) {
            let c0 = cpu_time();
            let points = strongest(&mut detector, &w[0]);
            let c1 = cpu_time();
            ctx.advance(&w[1], LEVELS);
            black_box(ctx.track_fb(&points, None, PARAMS, 1.0));
            let c2 = cpu_time();
            track += c2 - c1;
            total += c2 - c0;
            pairs += 1;
        }
    }
    let ms = |d: Duration| d.as_secs_f64() * 1e3 / f64::from(pairs.max(1));
    println!(
        "ours optical-flow-lk CPU time: track {:.3} ms, detect+track {:.3} ms per frame pair \
         (mean over {pairs} pairs, {POINTS} points, window {}, levels {LEVELS}, iterations {}; \
         one pyramid a frame, the last one reused)",
        ms(track),
        ms(total),
        PARAMS.window_size,
        PARAMS.max_iterations
    );
}

fn opencv_side_by_side(files: &[PathBuf]) {
    let list =
        std::env::temp_dir().join(format!("vislink-bench-frames-{}.txt", std::process::id()));
    let names: Vec<String> = files.iter().map(|f| f.display().to_string()).collect();
    if std::fs::write(&list, names.join("\n")).is_err() {
        println!("opencv: skipped (cannot write the frame list)");
        return;
    }
    let script =
        PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../engines/vision/scripts/opencv_klt.py");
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

/// One frame pair of the per-frame benches, as the tracker runs them: the next frame's
/// pyramid is built over the last one's, then `work(ctx, k)` runs on the pair `(k, k + 1)`
/// (the tracks of frame `k` into frame `k + 1`); after the last frame the loop starts again
/// from the first, without work.
fn next_pair(
    ctx: &mut TrackerContext,
    frames: &[GrayImage],
    k: &mut usize,
    work: impl FnOnce(&mut TrackerContext, usize),
) {
    let next = (*k + 1) % frames.len();
    ctx.advance(&frames[next], LEVELS);
    if next != 0 {
        work(ctx, *k);
    }
    *k = next;
}

fn per_frame(c: &mut Criterion) {
    let files = frame_files();
    opencv_side_by_side(&files);
    let frames: Vec<GrayImage> = files
        .iter()
        .map(|f| image::open(f).expect("a frame").into_luma8())
        .collect();
    ours_side_by_side(&frames, 3);
    let points: Vec<Vec<(f32, f32)>> = frames
        .iter()
        .map(|f| {
            let mut c = good_features_to_track(f, 0.01, 10);
            c.truncate(POINTS);
            c.iter().map(|c| c.position()).collect()
        })
        .collect();
    let mut group = c.benchmark_group("per_frame");
    group.bench_function("optical-flow-lk", |b| {
        let mut ctx = TrackerContext::new();
        let mut k = 0;
        ctx.advance(&frames[0], LEVELS);
        b.iter(|| {
            next_pair(&mut ctx, &frames, &mut k, |ctx, k| {
                black_box(ctx.track_fb(&points[k], None, PARAMS, 1.0));
            })
        });
    });
    group.bench_function("optical-flow-lk, detect and track", |b| {
        let (mut ctx, mut detector) = (TrackerContext::new(), DetectorContext::new());
        let mut k = 0;
        ctx.advance(&frames[0], LEVELS);
        b.iter(|| {
            next_pair(&mut ctx, &frames, &mut k, |ctx, k| {
                let points = strongest(&mut detector, &frames[k]);
                black_box(ctx.track_fb(&points, None, PARAMS, 1.0));
            })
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
    let registry = vislink::registry::Registry::builtin();
    let files = TrackFiles {
        setup: &setup,
        source: SourcePaths::Tum(&dir),
        out: &out,
        est: None,
        overlay: None,
    };
    let (start, c0) = (Instant::now(), cpu_time());
    let s = vislink_vision::run::track_files(&registry, files, &[]).expect("a run");
    let (took, cpu) = (
        start.elapsed().as_secs_f64(),
        (cpu_time() - c0).as_secs_f64(),
    );
    let span = s.t_last - s.t_first;
    println!(
        "end to end: {} frames, {span:.3} s of recording in {cpu:.3} s of CPU ({:.2} ms a \
         frame): {:.1}x real time on one core ({took:.3} s wall-clock: {:.1}x)",
        s.counters.frames,
        cpu * 1e3 / s.counters.frames.max(1) as f64,
        span / cpu,
        span / took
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
