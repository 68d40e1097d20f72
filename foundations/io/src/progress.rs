//! A count of work done, published by a long computation and read by a display.

use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};

/// How far a long computation is (rows of a log replayed, seeds of a study run): the
/// computation adds to it as it goes, and a display on another thread reads it (the command
/// line's progress bar on a terminal). The libraries never draw anything themselves.
/// Clones share one count.
#[derive(Debug, Clone, Default)]
pub struct Progress {
    done: Arc<AtomicU64>,
    /// The total, 0 while unknown.
    total: Arc<AtomicU64>,
}

impl Progress {
    /// A count at zero, of unknown total.
    pub fn new() -> Self {
        Progress::default()
    }

    /// Adds `n` units done.
    pub fn add(&self, n: u64) {
        self.done.fetch_add(n, Ordering::Relaxed);
    }

    /// Sets the total number of units (known once the work is planned).
    pub fn set_total(&self, total: u64) {
        self.total.store(total, Ordering::Relaxed);
    }

    /// The units done so far.
    pub fn done(&self) -> u64 {
        self.done.load(Ordering::Relaxed)
    }

    /// The total, if known.
    pub fn total(&self) -> Option<u64> {
        match self.total.load(Ordering::Relaxed) {
            0 => None,
            n => Some(n),
        }
    }
}

/// Two handles on the same count.
impl PartialEq for Progress {
    fn eq(&self, other: &Self) -> bool {
        Arc::ptr_eq(&self.done, &other.done)
    }
}

impl Eq for Progress {}
