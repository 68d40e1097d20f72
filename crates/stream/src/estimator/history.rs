//! The history of a stream estimator: every event with the estimate after it, over the last
//! `history` seconds, and the rewind that fuses a late image at its exposure time.

use super::{ImageReport, StreamEstimator, Track};
use crate::StreamError;
use std::sync::Arc;

/// The estimate at one time: the time, the robot's configuration, the inputs held since the
/// last input event, the live tracks and their states `(X, Y, z)` in track order.
#[derive(Debug, Default)]
pub(super) struct Now {
    pub(super) time: f64,
    pub(super) q: Vec<f64>,
    pub(super) inputs: Vec<f64>,
    /// Whether the inputs changed since the last integrated stretch (a multistep history
    /// restarts there).
    pub(super) inputs_changed: bool,
    pub(super) tracks: Vec<Track>,
    pub(super) state: Vec<f64>,
    /// With the filter, the covariance of `state`: one `3 × 3` row-major block per track
    /// (`9n` entries, the state's units; the filter keeps no cross-covariance, so a history
    /// entry grows linearly in the tracks); empty for the plain schemes.
    pub(super) covariance: Vec<f64>,
}

impl Now {
    /// Copies `other` into `self`, reusing the buffers.
    pub(super) fn copy_from(&mut self, other: &Now) {
        self.time = other.time;
        self.q.clone_from(&other.q);
        self.inputs.clone_from(&other.inputs);
        self.inputs_changed = other.inputs_changed;
        self.tracks.clone_from(&other.tracks);
        self.state.clone_from(&other.state);
        self.covariance.clone_from(&other.covariance);
    }
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) enum Kind {
    Inputs,
    Image,
    Advance,
}

/// An observation kept in the history.
#[derive(Debug, Clone)]
pub(super) struct Stored {
    pub(super) id: Arc<str>,
    pub(super) x: f64,
    pub(super) y: f64,
    pub(super) z: Option<f64>,
}

/// One event as fed, with its buffers reused from entry to entry.
#[derive(Debug)]
pub(super) struct Event {
    pub(super) kind: Kind,
    pub(super) t: f64,
    pub(super) inputs: Vec<f64>,
    pub(super) configuration: Vec<(usize, f64)>,
    pub(super) observations: Vec<Stored>,
}

/// An event and the estimate right after it.
#[derive(Debug)]
pub(super) struct Entry {
    pub(super) event: Event,
    pub(super) after: Now,
}

impl Entry {
    pub(super) fn empty() -> Self {
        Entry {
            event: Event {
                kind: Kind::Advance,
                t: 0.0,
                inputs: Vec::new(),
                configuration: Vec::new(),
                observations: Vec::new(),
            },
            after: Now::default(),
        }
    }
}

impl StreamEstimator {
    /// A history entry to fill: a spare one, with room for the widest image. When none is
    /// left, the pool grows by a quarter of the history at once (at least 4 entries), each
    /// sized for the present estimate, so that the jitter of the events per history window
    /// does not allocate again and again.
    pub(super) fn entry(&mut self) -> Entry {
        if self.spare.is_empty() {
            let more = (self.entries.len() / 4).max(4);
            self.spare.reserve(more + self.entries.len());
            self.entries.reserve(more);
            for _ in 0..more {
                let mut entry = Entry::empty();
                entry.after.copy_from(&self.now);
                entry.event.inputs.reserve(self.now.inputs.len());
                entry.event.configuration.reserve(self.now.q.len());
                self.spare.push(entry);
            }
        }
        let mut entry = self.spare.pop().unwrap_or_else(Entry::empty);
        entry.event.observations.clear();
        entry.event.observations.reserve(self.widest_image);
        entry
    }

    /// Fuses the late image `entry` at its time: back to the estimate after the last event
    /// at or before it, the image, then the later events again up to the present.
    pub(super) fn rewind(&mut self, entry: Entry) -> Result<ImageReport, StreamError> {
        let t = entry.event.t;
        let present = self.now.time;
        let k = self.entries.partition_point(|e| e.event.t <= t);
        self.redo.extend(self.entries.drain(k..));
        match self.entries.back() {
            Some(last) => self.now.copy_from(&last.after),
            None => self.now.copy_from(&self.base),
        }
        let result = (|| {
            self.after_restore()?;
            let mut report = self.apply_and_record(entry)?;
            report.late = true;
            while let Some(later) = self.redo.pop_front() {
                self.apply_and_record(later)?;
            }
            if self.now.time < present {
                self.advance(present)?;
            }
            Ok(report)
        })();
        // An error leaves the estimate where the re-integration stopped; the events not
        // re-applied are dropped with their estimates.
        self.spare.extend(self.redo.drain(..));
        if result.is_ok() {
            self.counters.late_images += 1;
        }
        result
    }

    /// Applies `entry`'s event, then keeps it with the estimate after it in the history.
    pub(super) fn apply_and_record(
        &mut self,
        mut entry: Entry,
    ) -> Result<ImageReport, StreamError> {
        let report = match self.apply(&entry.event) {
            Ok(report) => report,
            Err(e) => {
                self.spare.push(entry);
                return Err(e);
            }
        };
        if self.config.history > 0.0 {
            entry.after.copy_from(&self.now);
            self.entries.push_back(entry);
            self.prune();
        } else {
            self.spare.push(entry);
            self.base.copy_from(&self.now);
        }
        Ok(report)
    }

    /// Drops the history older than [`StreamConfig::history`]: the newest estimate at or
    /// before `present − history` becomes the base.
    pub(super) fn prune(&mut self) {
        let horizon = self.now.time - self.config.history;
        while self
            .entries
            .front()
            .is_some_and(|e| e.after.time <= horizon)
        {
            if let Some(front) = self.entries.pop_front() {
                self.base.copy_from(&front.after);
                self.spare.push(front);
            }
        }
    }
}
