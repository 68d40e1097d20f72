//! A counting global allocator: counts the allocations made by the current thread, and the
//! bytes they ask for, so that tests running in parallel do not disturb each other's counts.

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;

thread_local! {
    static ALLOCATIONS: Cell<u64> = const { Cell::new(0) };
    static BYTES: Cell<u64> = const { Cell::new(0) };
}

/// Counts one allocation of `bytes` bytes on this thread.
fn count(bytes: usize) {
    ALLOCATIONS.with(|c| c.set(c.get() + 1));
    BYTES.with(|c| c.set(c.get().saturating_add(bytes as u64)));
}

/// The system allocator, counting allocations per thread.
pub struct CountingAllocator;

#[allow(unsafe_code)]
// SAFETY: forwards every call to the system allocator unchanged.
unsafe impl GlobalAlloc for CountingAllocator {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        count(layout.size());
        // SAFETY: same contract as the caller's.
        unsafe { System.alloc(layout) }
    }

    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: same contract as the caller's.
        unsafe { System.dealloc(ptr, layout) }
    }

    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        count(new_size);
        // SAFETY: same contract as the caller's.
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: CountingAllocator = CountingAllocator;

/// Number of allocations the current thread made while running `f`.
pub fn count_allocations<R>(f: impl FnOnce() -> R) -> (u64, R) {
    let before = ALLOCATIONS.with(|c| c.get());
    let result = f();
    let after = ALLOCATIONS.with(|c| c.get());
    (after - before, result)
}

/// What [`measure_allocations`] counted: allocations (and reallocations) of the current
/// thread, and the bytes they asked for in total (a reallocation counts its new size).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Allocated {
    /// Allocations and reallocations.
    pub count: u64,
    /// Bytes asked for.
    pub bytes: u64,
}

/// The allocations the current thread made while running `f`, and the bytes they asked for.
pub fn measure_allocations<R>(f: impl FnOnce() -> R) -> (Allocated, R) {
    let before = (ALLOCATIONS.with(|c| c.get()), BYTES.with(|c| c.get()));
    let result = f();
    let after = (ALLOCATIONS.with(|c| c.get()), BYTES.with(|c| c.get()));
    (
        Allocated {
            count: after.0 - before.0,
            bytes: after.1 - before.1,
        },
        result,
    )
}
