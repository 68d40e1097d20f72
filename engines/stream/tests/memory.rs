//! The stream filter's memory: 600 tracks under inputs at 500 Hz for 1.1 s (a 1 s history of
//! about 550 events, the images' and one every 50 ms keeping the whole estimate) stay under
//! 64 MB of heap, and under the estimate [`StreamEstimator::memory_bytes`] a tool checks
//! against its limit up front; the history's copies grow linearly in the tracks (one 3 × 3
//! covariance block per track).

use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::Arc;
use std::sync::atomic::{AtomicUsize, Ordering};
use vislink_core::Camera;
use vislink_filter::NoiseModel;
use vislink_integrators::Rk4;
use vislink_robots::FreeCamera;
use vislink_stream::{Observation, StreamConfig, StreamEstimator, StreamFilter};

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

#[test]
fn six_hundred_filter_tracks_under_fast_inputs_stay_under_64_mb() {
    const TRACKS: usize = 600;
    const INPUT_RATE: f64 = 500.0;
    let ids: Vec<String> = (0..TRACKS).map(|i| format!("t{i}")).collect();
    // Points on a grid 3 to 5 m ahead of a camera moving slowly sideways.
    let point = |i: usize, t: f64| {
        let z = 3.0 + 2.0 * (i % 7) as f64 / 7.0 - 0.1 * t;
        let x = (-0.6 + 1.2 * (i % 25) as f64 / 25.0 - 0.05 * t) / z;
        let y = (-0.45 + 0.9 * (i / 25) as f64 / 24.0) / z;
        (800.0 * x, 800.0 * y, z)
    };
    let before = LIVE.load(Ordering::Relaxed);
    PEAK.store(before, Ordering::Relaxed);
    let noise = NoiseModel {
        features_px: 0.5,
        inputs_rel: 0.05,
        depth_rel: Some(0.3),
    };
    let config = StreamConfig::default();
    let mut stream = StreamEstimator::with_filter(
        Camera::new(800.0).unwrap(),
        None,
        Arc::new(FreeCamera),
        Box::new(Rk4::new()),
        config,
        StreamFilter::new(noise),
    )
    .unwrap();
    stream
        .start(0.0, &[0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0])
        .unwrap();
    let twist = [0.05, 0.0, 0.1, 0.0, 0.0, 0.0];
    let mut image = Vec::with_capacity(TRACKS);
    let (mut k, mut shot) = (0usize, 0usize);
    while (k as f64) / INPUT_RATE <= 1.1 {
        let t = k as f64 / INPUT_RATE;
        stream.input(t, &twist, &[]).unwrap();
        if (shot as f64) / 30.0 <= t {
            let ts = shot as f64 / 30.0;
            image.clear();
            image.extend(ids.iter().enumerate().map(|(i, id)| {
                let (x, y, z) = point(i, ts);
                Observation {
                    id,
                    x,
                    y,
                    z: (shot == 0).then_some(z),
                }
            }));
            stream.image(ts, &image).unwrap();
            shot += 1;
        }
        k += 1;
    }
    assert_eq!(stream.tracks().len(), TRACKS);
    let peak = PEAK.load(Ordering::Relaxed) - before;
    let estimate =
        StreamEstimator::memory_bytes(TRACKS, (6, 7), config.history, INPUT_RATE, 30.0, true);
    println!(
        "{TRACKS} filter tracks, inputs at {INPUT_RATE} Hz for 1.1 s: peak heap {:.1} MB, \
         estimate {:.1} MB",
        peak as f64 / 1e6,
        estimate as f64 / 1e6
    );
    assert!(peak < 64 << 20, "{peak} bytes");
    assert!(
        peak as u64 <= estimate,
        "{peak} bytes over the estimate {estimate}"
    );
    // The estimate is no loose bound either: within a factor 2 of the heap used.
    assert!(estimate < 2 * peak as u64, "{estimate} against {peak}");
}
