//! Where the front end's time goes on a TUM RGB-D folder, by stage, with timers:
//! `cargo run --release -p vislink-vision --example profile -- [DIR]` (DIR defaults to the
//! committed excerpt). Prints the milliseconds per frame of reading the frames (their grey
//! PNGs; the same files through `image::open` beside it), of the tracker's frame
//! (Lucas–Kanade, detection, fusion, the depth PNGs it decodes), and of the
//! stages alone (the pyramid, the forward-backward search of the live tracks, the grid
//! detection), and the whole run as a multiple of real time.

use optical_flow_lk::{
    DEFAULT_MIN_EIGEN_THRESHOLD, DetectorContext, Grid, TrackParams, TrackerContext,
};
use std::path::PathBuf;
use std::time::Instant;
use vislink_vision::study::tum_setup;
use vislink_vision::{FrameSource, Tracker, TrackerConfig, TumSource};

fn ms(t: Instant) -> f64 {
    t.elapsed().as_secs_f64() * 1e3
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let dir = std::env::args_os().nth(1).map_or_else(
        || PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../data/tum-fr1-rpy"),
        PathBuf::from,
    );
    let setup = tum_setup(&dir)?;
    let mut tracker = Tracker::new(&setup, TrackerConfig::default())?;
    let mut source = TumSource::open(&dir)?;
    let inputs = source.inputs().to_vec();
    let (mut next, mut n) = (0, 0usize);
    let (mut decode, mut frame_ms) = (0.0, 0.0);
    let mut frames = Vec::new();
    let mut names = Vec::new();
    let start = Instant::now();
    let (mut t_first, mut t_last) = (None, 0.0);
    loop {
        let t = Instant::now();
        let Some(frame) = source.next_frame()? else {
            break;
        };
        decode += ms(t);
        t_first.get_or_insert(frame.t);
        t_last = frame.t;
        while next < inputs.len() && inputs[next].t <= frame.t {
            tracker.input(inputs[next].t, inputs[next].twist)?;
            next += 1;
        }
        let t = Instant::now();
        let rows = tracker.frame_lazy(frame.t, &frame.gray, &frame.depth)?;
        frame_ms += ms(t);
        let live: Vec<(f32, f32)> = rows.iter().map(|r| (r.u as f32, r.v as f32)).collect();
        names.push(frame.name.clone());
        frames.push((frame.gray, live));
        n += 1;
    }
    let total = start.elapsed().as_secs_f64();
    let span = t_last - t_first.unwrap_or(0.0);
    let per = |x: f64| x / n.max(1) as f64;
    println!(
        "{n} frames, {span:.3} s of recording in {total:.3} s: {:.1}x real time",
        span / total
    );
    println!(
        "per frame: reading the frame (its grey PNG) {:.3} ms, the tracker's frame {:.3} ms \
         (with the depth PNGs it decodes)",
        per(decode),
        per(frame_ms)
    );
    let t = Instant::now();
    for name in &names {
        std::hint::black_box(image::open(name)?.into_luma8());
    }
    println!(
        "the same grey PNGs through image::open(..).into_luma8(): {:.3} ms a frame",
        per(ms(t))
    );
    stages(&frames);
    Ok(())
}

/// The tracker's stages alone, on the frames and the tracks the run had.
fn stages(frames: &[(image::GrayImage, Vec<(f32, f32)>)]) {
    let params = TrackParams {
        window_size: 21,
        max_iterations: 30,
        min_eigen_threshold: DEFAULT_MIN_EIGEN_THRESHOLD,
    };
    let mut klt = TrackerContext::new();
    let mut detector = DetectorContext::new();
    let (mut pyramid, mut search, mut detect) = (0.0, 0.0, 0.0);
    let grid = Grid {
        cols: 8,
        rows: 6,
        max_per_cell: 4,
    };
    for (k, (gray, live)) in frames.iter().enumerate() {
        let t = Instant::now();
        klt.advance(gray, 3);
        pyramid += ms(t);
        if k > 0 {
            let t = Instant::now();
            std::hint::black_box(klt.track_fb(&frames[k - 1].1, None, params, 1.0));
            search += ms(t);
        }
        let t = Instant::now();
        std::hint::black_box(detector.detect_grid(gray, grid, 0.01, 10, live));
        detect += ms(t);
    }
    let per = |x: f64| x / frames.len().max(1) as f64;
    println!(
        "stages per frame: pyramid {:.3} ms, forward-backward search {:.3} ms, grid detection {:.3} ms",
        per(pyramid),
        per(search),
        per(detect)
    );
}
