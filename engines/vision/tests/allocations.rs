//! The steady per-frame tracking path's allocations, counted by a counting global
//! allocator on the committed recording: after a warm-up, the tracker's `frame` call
//! allocates a bounded number of blocks a frame (no growth with the run's length), and the
//! pyramid and search of `optical-flow-lk` allocate nothing.
//! `cargo test -p vislink-vision --test allocations -- --nocapture` prints the counts.

// A counting global allocator implements the `unsafe` trait `GlobalAlloc`, forwarding to
// the system allocator.
#![allow(unsafe_code)]

use std::alloc::{GlobalAlloc, Layout, System};
use std::path::PathBuf;
use std::sync::atomic::{AtomicU64, Ordering};
use vislink_vision::study::tum_setup;
use vislink_vision::{FrameSource, Tracker, TrackerConfig, TumSource};

struct Counting;

static BLOCKS: AtomicU64 = AtomicU64::new(0);

// SAFETY: every call is forwarded to the system allocator unchanged; only a counter is
// added.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        BLOCKS.fetch_add(1, Ordering::Relaxed);
        // SAFETY: the caller's contract is the system allocator's.
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: `ptr` came from `alloc` above, that is, from the system allocator.
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        BLOCKS.fetch_add(1, Ordering::Relaxed);
        // SAFETY: as `dealloc`.
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static COUNTING: Counting = Counting;

fn blocks() -> u64 {
    BLOCKS.load(Ordering::Relaxed)
}

#[test]
fn the_steady_frame_path_allocates_a_bounded_amount() {
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../data/tum-fr1-rpy");
    let setup = tum_setup(&dir).unwrap();
    let mut tracker = Tracker::new(&setup, TrackerConfig::default()).unwrap();
    let mut source = TumSource::open(&dir).unwrap();
    let inputs = source.inputs().to_vec();
    let mut next = 0;
    let mut per_frame = Vec::new();
    let mut frames = Vec::new();
    while let Some(frame) = source.next_frame().unwrap() {
        while next < inputs.len() && inputs[next].t <= frame.t {
            tracker.input(inputs[next].t, inputs[next].twist).unwrap();
            next += 1;
        }
        // The depth file decoded before the count: its decoder's buffers are the source's,
        // not the tracker's.
        let depth = frame.depth.get().unwrap().cloned();
        let before = blocks();
        tracker.frame(frame.t, &frame.gray, depth.as_ref()).unwrap();
        per_frame.push(blocks() - before);
        frames.push(frame.gray);
    }
    let steady = &per_frame[10..];
    let most = *steady.iter().max().unwrap();
    let mean = steady.iter().sum::<u64>() as f64 / steady.len() as f64;
    let c = tracker.counters();
    println!(
        "tracker.frame: {mean:.0} blocks a frame on average, at most {most}, over {} steady \
         frames ({} births, {} tracked)",
        steady.len(),
        c.births,
        c.tracked
    );
    // Bounded: no more per frame late in the run than early in it, and under 3 blocks per
    // track of the most the tracker keeps (150): the estimator's image event, the births'
    // labels and the frame's small lists, not the image or the pyramids.
    let (early, late) = steady.split_at(steady.len() / 2);
    let avg = |s: &[u64]| s.iter().sum::<u64>() as f64 / s.len() as f64;
    assert!(avg(late) <= 1.5 * avg(early) + 16.0, "{per_frame:?}");
    assert!(most < 3 * 150, "{per_frame:?}");

    // The Lucas–Kanade core itself: the pyramid and the forward-backward search of 150
    // points allocate nothing once warm.
    let mut klt = optical_flow_lk::TrackerContext::new();
    let params = optical_flow_lk::TrackParams {
        window_size: 21,
        max_iterations: 30,
        min_eigen_threshold: optical_flow_lk::DEFAULT_MIN_EIGEN_THRESHOLD,
    };
    let points: Vec<(f32, f32)> = (0..150)
        .map(|k| (40.0 + 4.0 * (k % 140) as f32, 40.0 + 2.5 * (k / 10) as f32))
        .collect();
    for f in &frames[..3] {
        klt.advance(f, 3);
        klt.track_fb(&points, None, params, 1.0);
    }
    let before = blocks();
    for f in &frames[3..] {
        klt.advance(f, 3);
        std::hint::black_box(klt.track_fb(&points, None, params, 1.0));
    }
    let core = blocks() - before;
    println!(
        "optical-flow-lk pyramid + search: {core} blocks over {} frames",
        frames.len() - 3
    );
    assert_eq!(core, 0);
}
