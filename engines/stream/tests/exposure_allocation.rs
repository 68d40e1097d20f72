//! Images exposed over a rolling shutter's readout allocate nothing in the steady state: after
//! the history has filled (two seconds), a second of inputs at 100 Hz and images at 30 Hz, every
//! observation at its own instant (with and without a depth, plain and filter), makes no
//! heap allocation.

use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use vislink_core::Camera;
use vislink_filter::NoiseModel;
use vislink_integrators::Rk4;
use vislink_robots::FreeCamera;
use vislink_stream::{Observation, StreamConfig, StreamEstimator, StreamFilter};

static COUNTING: AtomicBool = AtomicBool::new(false);
static ALLOCATIONS: AtomicUsize = AtomicUsize::new(0);

/// The system allocator, counting allocations while `COUNTING` is set.
struct CountingAllocator;

#[allow(unsafe_code)]
// SAFETY: forwards every call to the system allocator unchanged.
unsafe impl GlobalAlloc for CountingAllocator {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        if COUNTING.load(Ordering::Relaxed) {
            ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
        }
        // SAFETY: same contract as the caller's.
        unsafe { System.alloc(layout) }
    }

    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: same contract as the caller's.
        unsafe { System.dealloc(ptr, layout) }
    }

    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        if COUNTING.load(Ordering::Relaxed) {
            ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
        }
        // SAFETY: same contract as the caller's.
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: CountingAllocator = CountingAllocator;

const TRACKS: usize = 40;
const READOUT: f64 = 0.03;

/// The allocations of the third second of a run (the first two fill the history).
fn steady_allocations(filter: bool) -> usize {
    let ids: Vec<String> = (0..TRACKS).map(|i| format!("t{i}")).collect();
    let point = |i: usize, t: f64| {
        let z = 3.0 + (i % 5) as f64 * 0.3 - 0.1 * t;
        let x = (-0.5 + (i % 8) as f64 * 0.12 - 0.05 * t) / z;
        let y = (-0.4 + (i / 8) as f64 * 0.15) / z;
        (500.0 * x, 500.0 * y, z)
    };
    let (camera, robot) = (Camera::new(500.0).unwrap(), Arc::new(FreeCamera));
    let config = StreamConfig::default();
    let mut stream = if filter {
        let noise = NoiseModel {
            features_px: 0.5,
            inputs_rel: 0.05,
            depth_rel: Some(0.3),
        };
        let filter = StreamFilter::new(noise);
        StreamEstimator::with_filter(camera, None, robot, Box::new(Rk4::new()), config, filter)
    } else {
        StreamEstimator::new(camera, None, robot, Box::new(Rk4::new()), config)
    }
    .unwrap();
    stream
        .start(0.0, &[0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0])
        .unwrap();
    let twist = [0.05, 0.0, 0.1, 0.0, 0.02, 0.0];
    let mut image = Vec::with_capacity(TRACKS);
    let mut exposures = Vec::with_capacity(TRACKS);
    let mut shot = 0usize;
    for k in 0..=300 {
        let t = k as f64 / 100.0;
        COUNTING.store(k > 200, Ordering::Relaxed);
        let whole = shot as f64 / 30.0 + READOUT;
        if whole <= t {
            image.clear();
            exposures.clear();
            for (i, id) in ids.iter().enumerate() {
                let at = whole - READOUT * (i as f64 + 0.5) / TRACKS as f64;
                let (x, y, z) = point(i, at);
                let depth = shot == 0 || (!filter && i % 2 == 0);
                image.push(Observation {
                    id,
                    x,
                    y,
                    z: depth.then_some(z),
                });
                exposures.push(at);
            }
            stream.image_exposed(whole, &image, &exposures).unwrap();
            shot += 1;
        }
        stream.input(t, &twist, &[]).unwrap();
    }
    COUNTING.store(false, Ordering::Relaxed);
    assert_eq!(stream.tracks().len(), TRACKS);
    ALLOCATIONS.swap(0, Ordering::Relaxed)
}

#[test]
fn images_exposed_over_a_readout_allocate_nothing_in_the_steady_state() {
    for filter in [false, true] {
        let n = steady_allocations(filter);
        assert_eq!(n, 0, "filter {filter}: {n} allocations in the steady state");
    }
}
