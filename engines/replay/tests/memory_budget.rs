//! A stream replay under `--max-memory 64M` with 600 filter tracks (inputs at 500 Hz for
//! 1.1 s, images at 30 Hz) runs and stays under the limit: the budget is the stream
//! estimator's own estimate (per-track covariance blocks), not a full copy per history
//! entry; a limit below what the replay needs is refused at the first image's line, up front.

use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicUsize, Ordering};
use vislink_replay::{ReplayOverrides, ReplaySetup, replay_streams};

static LIVE: AtomicUsize = AtomicUsize::new(0);
static PEAK: AtomicUsize = AtomicUsize::new(0);

/// The system allocator, tracking the live heap and its peak.
struct PeakAllocator;

#[allow(unsafe_code)]
// SAFETY: forwards every call to the system allocator unchanged.
unsafe impl GlobalAlloc for PeakAllocator {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        let live = LIVE.fetch_add(layout.size(), Ordering::Relaxed) + layout.size();
        PEAK.fetch_max(live, Ordering::Relaxed);
        // SAFETY: same contract as the caller's.
        unsafe { System.alloc(layout) }
    }

    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        LIVE.fetch_sub(layout.size(), Ordering::Relaxed);
        // SAFETY: same contract as the caller's.
        unsafe { System.dealloc(ptr, layout) }
    }

    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        let old = layout.size();
        let live = if new_size >= old {
            LIVE.fetch_add(new_size - old, Ordering::Relaxed) + (new_size - old)
        } else {
            LIVE.fetch_sub(old - new_size, Ordering::Relaxed) - (old - new_size)
        };
        PEAK.fetch_max(live, Ordering::Relaxed);
        // SAFETY: same contract as the caller's.
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: PeakAllocator = PeakAllocator;

const SETUP: &str = "[robot]\nkind = \"camera\"\n[camera]\nf = 800.0\n[estimator]\n\
                     scheme = \"ekf\"\n[noise]\nfeatures_px = 0.5\ninputs_rel = 0.05\n\
                     depth_rel = 0.3\n";
const TRACKS: usize = 600;

/// INPUTS.csv at 500 Hz for 1.1 s (the camera moving slowly sideways and forward) and
/// TRACKS.csv of 600 points on a grid 3 to 5 m ahead at 30 Hz, depths in the first image.
fn files() -> (String, String) {
    let mut inputs = String::from("t,vx,vy,vz,wx,wy,wz\n");
    for k in 0..=550 {
        inputs.push_str(&format!("{},0.05,0,0.1,0,0,0\n", f64::from(k) / 500.0));
    }
    let mut tracks = String::from("t,id,X,Y,Z\n");
    for shot in 0..33 {
        let t = f64::from(shot) / 30.0;
        for i in 0..TRACKS {
            let z = 3.0 + 2.0 * (i % 7) as f64 / 7.0 - 0.1 * t;
            let x = 800.0 * (-0.6 + 1.2 * (i % 25) as f64 / 25.0 - 0.05 * t) / z;
            let y = 800.0 * (-0.45 + 0.9 * (i / 25) as f64 / 24.0) / z;
            let depth = if shot == 0 {
                z.to_string()
            } else {
                String::new()
            };
            tracks.push_str(&format!("{t},p{i},{x},{y},{depth}\n"));
        }
    }
    (inputs, tracks)
}

fn replay(limit: u64, inputs: &str, tracks: &str) -> Result<u64, String> {
    let setup = ReplaySetup::from_toml_str(SETUP, "setup.toml").unwrap();
    let overrides = ReplayOverrides {
        memory_limit: Some(limit),
        ..ReplayOverrides::default()
    };
    let mut out = std::io::sink();
    replay_streams(
        &setup,
        &overrides,
        (inputs.as_bytes(), "inputs.csv"),
        (tracks.as_bytes(), "tracks.csv"),
        (&mut out, "est.csv"),
        None,
    )
    .map(|s| s.max_live as u64)
    .map_err(|e| e.to_string())
}

#[test]
fn six_hundred_filter_tracks_replay_under_64_mb() {
    let (inputs, tracks) = files();
    let before = LIVE.load(Ordering::Relaxed);
    PEAK.store(before, Ordering::Relaxed);
    let live = replay(64 << 20, &inputs, &tracks).unwrap();
    // The capacity reserved under 64M: a quarter of what the limit leaves beside the base.
    let capacity = vislink_replay::capacity_under(64 << 20, |n| 1000 * n as u64);
    assert_eq!(capacity, (48 << 20) / 4 / 1000);
    let peak = PEAK.load(Ordering::Relaxed) - before;
    println!(
        "{live} filter tracks, inputs at 500 Hz for 1.1 s under --max-memory 64M: peak heap \
         {:.1} MB",
        peak as f64 / 1e6
    );
    assert_eq!(live, TRACKS as u64);
    assert!(peak < 64 << 20, "{peak} bytes");
    // A limit under the replay's base and estimate: refused at the first image, up front.
    let e = replay(16 << 20, &inputs, &tracks).unwrap_err();
    assert!(
        e.contains("tracks.csv: line 2") && e.contains("600 live tracks"),
        "{e}"
    );
}
