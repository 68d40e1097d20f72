//! The history of a stream estimator: every event with the estimate after it, over the last
//! `history` seconds, and the rewind that fuses a late image at its exposure time.

use super::{ImageReport, StreamCounters, StreamEstimator, Track};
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
    /// For each track: the images in a row that missed it, and the time of the first.
    pub(super) misses: Vec<(usize, f64)>,
    pub(super) state: Vec<f64>,
    /// With the filter, the covariance of `state` (`3n × 3n` row-major, the state's units);
    /// empty for the plain schemes.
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
        self.misses.clone_from(&other.misses);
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

impl Event {
    /// Copies `other` into `self`, reusing the buffers.
    pub(super) fn copy_from(&mut self, other: &Event) {
        self.kind = other.kind;
        self.t = other.t;
        self.inputs.clone_from(&other.inputs);
        self.configuration.clone_from(&other.configuration);
        self.observations.clone_from(&other.observations);
    }
}

/// An event and the estimate right after it.
#[derive(Debug)]
pub(super) struct Entry {
    pub(super) event: Event,
    pub(super) after: Now,
    /// The counts after the event.
    pub(super) counters: StreamCounters,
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
            counters: StreamCounters::default(),
        }
    }
}

impl StreamEstimator {
    /// A history entry to fill: a spare one. When none is left, the pool grows by a quarter of the history at once (at least 4 entries), each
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
        let spike = self.widest_image > 4 * self.last_image.max(16);
        let room = if spike {
            self.last_image
        } else {
            self.widest_image
        };
        entry.event.observations.reserve(room);
        entry
    }

    /// Fuses the late image `entry` at its time: back to the estimate after the last event
    /// at or before it, the image, then the later events again up to the present. The later
    /// events are re-applied into new entries, so that an error puts the history and the
    /// estimate back as they were.
    pub(super) fn rewind(&mut self, entry: Entry) -> Result<ImageReport, StreamError> {
        let t = entry.event.t;
        let present = self.now.time;
        let k = self.entries.partition_point(|e| e.event.t <= t);
        self.redo.extend(self.entries.drain(k..));
        self.restore_last();
        // The counts of the timeline from there on are those of the events re-applied; the
        // images fed stay counted.
        let session = self.counters;
        self.counters = self
            .entries
            .back()
            .map_or(self.base_counters, |e| e.counters);
        self.counters.images = session.images;
        self.counters.late_images = session.late_images;
        self.counters.too_old_images = session.too_old_images;
        let result = self.after_restore().and_then(|()| {
            let mut report = self.apply_and_record(entry)?;
            report.late = true;
            self.reapply(present)?;
            Ok(report)
        });
        match result {
            Ok(report) => {
                self.spare.extend(self.redo.drain(..));
                self.counters.late_images += 1;
                Ok(report)
            }
            Err(e) => {
                while self.entries.len() > k {
                    if let Some(new) = self.entries.pop_back() {
                        self.spare.push(new);
                    }
                }
                self.entries.extend(self.redo.drain(..));
                Err(e)
            }
        }
    }

    /// The events of `redo` applied again, each into a new entry, then the estimate advanced
    /// to `present`.
    fn reapply(&mut self, present: f64) -> Result<(), StreamError> {
        for i in 0..self.redo.len() {
            let mut again = self.entry();
            again.event.copy_from(&self.redo[i].event);
            self.apply_and_record(again)?;
        }
        if self.now.time < present {
            self.advance(present)?;
        }
        Ok(())
    }

    /// The present estimate back to the one after the last event kept (the base if none).
    pub(super) fn restore_last(&mut self) {
        match self.entries.back() {
            Some(last) => self.now.copy_from(&last.after),
            None => self.now.copy_from(&self.base),
        }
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
            entry.counters = self.counters;
            self.entries.push_back(entry);
            self.prune();
        } else {
            self.recycle(entry);
            self.base.copy_from(&self.now);
            self.base_counters = self.counters;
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
                self.base_counters = front.counters;
                self.recycle(front);
            }
        }
    }

    /// Puts `entry` back in the pool, its buffers shrunk if a spike (an image or a track
    /// count far above the present ones) left them more than four times too large, so that
    /// one huge image does not make every later entry hold its size.
    fn recycle(&mut self, mut entry: Entry) {
        let room = |now: usize| (4 * now).max(64);
        let observations = self
            .entries
            .back()
            .map_or(0, |e| e.event.observations.len());
        if entry.event.observations.capacity() > room(observations) {
            entry.event.observations.clear();
            entry.event.observations.shrink_to(observations);
            // The spike has left the history: the widest image is that of the ones kept.
            let kept = self.entries.iter().map(|e| e.event.observations.len());
            self.widest_image = kept.max().unwrap_or(0).max(self.last_image);
        }
        let n = self.now.tracks.len();
        if entry.after.tracks.capacity() > room(n) {
            entry.after.tracks.clear();
            entry.after.tracks.shrink_to(n);
            entry.after.misses.clear();
            entry.after.misses.shrink_to(n);
            entry.after.state.clear();
            entry.after.state.shrink_to(3 * n);
        }
        self.spare.push(entry);
    }
}
