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
    /// With the filter, the covariance of `state`: one `3 × 3` row-major block per track
    /// (`9n` entries, the state's units; the filter keeps no cross-covariance, so a history
    /// entry grows linearly in the tracks); empty for the plain schemes.
    pub(super) covariance: Vec<f64>,
}

impl Now {
    /// Copies `other` into `self`, reusing the buffers.
    pub(super) fn copy_from(&mut self, other: &Now) {
        self.copy_light_from(other);
        self.tracks.clone_from(&other.tracks);
        self.misses.clone_from(&other.misses);
        self.state.clone_from(&other.state);
        self.covariance.clone_from(&other.covariance);
    }

    /// Copies `other`'s time, configuration and inputs, without its tracks (left empty).
    fn copy_light_from(&mut self, other: &Now) {
        self.time = other.time;
        self.q.clone_from(&other.q);
        self.inputs.clone_from(&other.inputs);
        self.inputs_changed = other.inputs_changed;
        self.tracks.clear();
        self.misses.clear();
        self.state.clear();
        self.covariance.clear();
    }

    /// Whether the buffers that grow with the tracks hold memory.
    fn holds_tracks(&self) -> bool {
        self.tracks.capacity()
            + self.misses.capacity()
            + self.state.capacity()
            + self.covariance.capacity()
            > 0
    }

    /// The buffers that grow with the tracks, moved out (`self` keeps none).
    fn take_tracks(&mut self) -> TrackBuffers {
        TrackBuffers {
            tracks: std::mem::take(&mut self.tracks),
            misses: std::mem::take(&mut self.misses),
            state: std::mem::take(&mut self.state),
            covariance: std::mem::take(&mut self.covariance),
        }
    }
}

/// The buffers of an estimate that grow with the tracks (labels, states, covariance blocks),
/// kept apart while the history entry that held them keeps no snapshot.
#[derive(Debug, Default)]
pub(super) struct TrackBuffers {
    tracks: Vec<Track>,
    misses: Vec<(usize, f64)>,
    state: Vec<f64>,
    covariance: Vec<f64>,
}

/// The longest stretch of history without a full snapshot of the estimate, s: an image's
/// entry always keeps one, and inputs or advances keep one when the last is this old, so
/// that a rewind re-applies at most this long a stretch of events before the late image.
pub(super) const SNAPSHOT_GAP: f64 = 0.05;

/// The most spare track buffers kept for later snapshots; more are freed.
const SPARE_TRACK_BUFFERS: usize = 8;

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
    /// The instant the observation was exposed at, s: the image's time, or earlier for a
    /// rolling shutter's row ([`StreamEstimator::image_exposed`]).
    pub(super) at: f64,
    /// For an observation exposed before its image's time, once carried to it: the depth
    /// there of the point observed (its own depth, or its track's predicted depth at the
    /// exposure instant, moved with the robot's motion).
    pub(super) carried_z: Option<f64>,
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

/// An event and the estimate right after it: in full (`full`: the tracks, their states and
/// covariance), or only its time, configuration and inputs, the rest re-derived by a rewind
/// from the last full snapshot before it.
#[derive(Debug)]
pub(super) struct Entry {
    pub(super) event: Event,
    pub(super) after: Now,
    pub(super) full: bool,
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
            full: false,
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
                // The buffers that grow with the tracks come with a first snapshot.
                let mut entry = Entry::empty();
                entry.after.copy_light_from(&self.now);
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

    /// Fuses the late image `entry` at its time: back to the last full snapshot at or
    /// before it, the events from there to the image again, the image, then the later events
    /// again up to the present. The events are re-applied into new entries, so that an error
    /// puts the history back as it was (the caller restores the present estimate).
    pub(super) fn rewind(&mut self, entry: Entry) -> Result<ImageReport, StreamError> {
        let t = entry.event.t;
        let present = self.now.time;
        let k = self.entries.partition_point(|e| e.event.t <= t);
        let snapshot = self.entries.range(..k).rposition(|e| e.full);
        let from = snapshot.map_or(0, |j| j + 1);
        self.redo.extend(self.entries.drain(from..));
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
            self.reapply(0..k - from)?;
            let mut report = self.apply_and_record(entry)?;
            report.late = true;
            self.reapply(k - from..self.redo.len())?;
            if self.now.time < present {
                self.advance(present)?;
            }
            Ok(report)
        });
        match result {
            Ok(report) => {
                self.spare.extend(self.redo.drain(..));
                self.counters.late_images += 1;
                Ok(report)
            }
            Err(e) => {
                while self.entries.len() > from {
                    if let Some(new) = self.entries.pop_back() {
                        self.spare.push(new);
                    }
                }
                self.entries.extend(self.redo.drain(..));
                Err(e)
            }
        }
    }

    /// The events `redo[range]` applied again, each into a new entry.
    fn reapply(&mut self, range: std::ops::Range<usize>) -> Result<(), StreamError> {
        for i in range {
            let mut again = self.entry();
            again.event.copy_from(&self.redo[i].event);
            self.apply_and_record(again)?;
        }
        Ok(())
    }

    /// The present estimate back to the one after the last entry kept (the base if none),
    /// which must be a full snapshot.
    fn restore_last(&mut self) {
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
            self.snapshot(&mut entry);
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

    /// Keeps the present in `entry`: in full after an image or when the last full snapshot
    /// is [`SNAPSHOT_GAP`] old, else only its time, configuration and inputs (the track
    /// buffers it held set aside for a later snapshot).
    fn snapshot(&mut self, entry: &mut Entry) {
        let last = self
            .entries
            .iter()
            .rev()
            .find(|e| e.full)
            .map_or(self.base.time, |e| e.after.time);
        entry.full = entry.event.kind == Kind::Image || self.now.time - last >= SNAPSHOT_GAP;
        if entry.full {
            if !entry.after.holds_tracks()
                && let Some(buffers) = self.spare_tracks.pop()
            {
                entry.after.tracks = buffers.tracks;
                entry.after.misses = buffers.misses;
                entry.after.state = buffers.state;
                entry.after.covariance = buffers.covariance;
            }
            entry.after.copy_from(&self.now);
        } else {
            if entry.after.holds_tracks() && self.spare_tracks.len() < SPARE_TRACK_BUFFERS {
                self.spare_tracks.push(entry.after.take_tracks());
            }
            // Beyond the spare buffers kept, the entry's own are freed.
            entry.after.take_tracks();
            entry.after.copy_light_from(&self.now);
        }
    }

    /// Drops the history older than [`StreamConfig::history`]: the newest full snapshot at
    /// or before `present − history` becomes the base, with every entry up to it (the
    /// entries after it are kept, older than the horizon by less than [`SNAPSHOT_GAP`]).
    pub(super) fn prune(&mut self) {
        let horizon = self.now.time - self.config.history;
        let Some(last) = self
            .entries
            .iter()
            .take_while(|e| e.after.time <= horizon)
            .enumerate()
            .filter(|(_, e)| e.full)
            .map(|(i, _)| i)
            .last()
        else {
            return;
        };
        for i in 0..=last {
            if let Some(front) = self.entries.pop_front() {
                if i == last {
                    self.base.copy_from(&front.after);
                    self.base_counters = front.counters;
                }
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
            entry.after.covariance.clear();
            entry.after.covariance.shrink_to(9 * n);
        }
        self.spare.push(entry);
    }
}
