//! One image of 20,000 observations whose tracks all die at once leaves no lasting cost: once
//! the history has turned over, the estimator holds about the memory of a run without the
//! spike (its buffers shrunk), not one 20,000-observation buffer per history entry. Counted
//! by a global allocator (this file holds one test, so nothing else allocates meanwhile).

use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::Arc;
use std::sync::atomic::{AtomicIsize, Ordering};
use vislink_core::Camera;
use vislink_integrators::Rk4;
use vislink_robots::FreeCamera;
use vislink_stream::{Observation, StreamConfig, StreamEstimator};

struct Counting;

static LIVE: AtomicIsize = AtomicIsize::new(0);

// SAFETY: forwards to the system allocator, counting the bytes live.
#[allow(unsafe_code)]
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        LIVE.fetch_add(layout.size() as isize, Ordering::Relaxed);
        // SAFETY: the caller's layout, forwarded.
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        LIVE.fetch_sub(layout.size() as isize, Ordering::Relaxed);
        // SAFETY: a pointer of this allocator, forwarded.
        unsafe { System.dealloc(ptr, layout) }
    }
}

#[global_allocator]
static ALLOCATOR: Counting = Counting;

/// Bytes live after 3 s of 100 Hz inputs and images of 5 tracks, with one image of `spike`
/// observations at 0.5 s that all leave the image by the next event.
fn run(spike: usize) -> isize {
    let camera = Camera::new(800.0)
        .and_then(|c| c.with_principal_point(320.0, 240.0))
        .and_then(|c| c.with_image_size(640.0, 480.0))
        .unwrap();
    let config = StreamConfig {
        capacity: 20_100,
        ..StreamConfig::default()
    };
    let before = LIVE.load(Ordering::Relaxed);
    let mut s = StreamEstimator::new(
        camera,
        None,
        Arc::new(FreeCamera),
        Box::new(Rk4::new()),
        config,
    )
    .unwrap();
    s.start(0.0, &[0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0]).unwrap();
    let ids: Vec<String> = (0..spike.max(5)).map(|i| format!("p{i}")).collect();
    // Moving left at 0.2 m/s: points at X = 310 px and 2 m leave within 0.05 s.
    let v = [-0.2, 0.0, 0.0, 0.0, 0.0, 0.0];
    for k in 0..300 {
        let t = k as f64 * 0.01;
        s.input(t, &v, &[]).unwrap();
        let t_image = t + 0.005;
        let obs: Vec<Observation<'_>> = if k == 50 {
            ids[..spike]
                .iter()
                .enumerate()
                .map(|(i, id)| Observation {
                    id,
                    x: 310.0,
                    y: (i % 400) as f64 - 200.0,
                    z: Some(2.0),
                })
                .collect()
        } else {
            // Five tracks re-anchored near the centre, labelled apart from the spike's.
            (0..5)
                .map(|i| Observation {
                    id: ["a", "b", "c", "d", "e"][i],
                    x: 10.0 * i as f64,
                    y: 0.0,
                    z: Some(2.0),
                })
                .collect()
        };
        s.image(t_image, &obs).unwrap();
    }
    let live = LIVE.load(Ordering::Relaxed) - before;
    assert!(s.counters().deaths >= spike as u64);
    drop(s);
    live
}

#[test]
fn a_spike_of_observations_leaves_no_lasting_cost() {
    let quiet = run(0);
    let spiked = run(20_000);
    println!("bytes held after 3 s: {quiet} without the spike, {spiked} with it");
    // The spike may leave the buffers of its size the estimator has once (the labels seen,
    // the scheme's stages, a few MB), not one ~1 MB buffer per history entry (~100 here).
    assert!(spiked - quiet < 16_000_000, "{quiet} vs {spiked}");
}
