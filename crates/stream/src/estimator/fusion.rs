//! How an image enters a stream estimator: labelled observations re-anchor or give birth,
//! unlabelled detections are associated first; and how tracks die.

use super::history::{Event, Stored};
use super::{ImageReport, StreamEstimator, Track};
use crate::StreamError;
use crate::association;
use std::sync::Arc;

impl StreamEstimator {
    /// Re-anchors the live tracks an image observes and gives birth to the new ones; its
    /// unlabelled detections are first associated with the live tracks it does not name.
    pub(super) fn fuse(&mut self, event: &Event) -> Result<ImageReport, StreamError> {
        let t = event.t;
        let mut report = ImageReport::default();
        let labelled = |o: &&Stored| !o.id.is_empty();
        self.check_capacity(event)?;
        if let Some(o) = event
            .observations
            .iter()
            .filter(labelled)
            .find(|o| o.z.is_none() && !self.index.contains_key(&*o.id))
        {
            return Err(StreamError::NoDepth {
                id: o.id.to_string(),
                t,
            });
        }
        if event.observations.iter().any(|o| o.id.is_empty()) {
            self.associate(event, &mut report);
        }
        for o in event.observations.iter().filter(labelled) {
            self.observe(&o.id, o, t, false, &mut report);
        }
        // The state was re-anchored: a multistep history starts afresh.
        self.restart_scheme();
        Ok(report)
    }

    /// The tracks live after the event's births within the capacity, else
    /// [`StreamError::Capacity`].
    pub(super) fn check_capacity(&self, event: &Event) -> Result<(), StreamError> {
        let births = event
            .observations
            .iter()
            .filter(|o| !o.id.is_empty() && !self.index.contains_key(&*o.id))
            .count();
        let live = self.now.tracks.len() + births;
        if live > self.config.capacity {
            return Err(StreamError::Capacity {
                live,
                capacity: self.config.capacity,
            });
        }
        Ok(())
    }

    /// Re-anchors live track `id` to `o`, or gives it birth.
    pub(super) fn observe(
        &mut self,
        id: &Arc<str>,
        o: &Stored,
        t: f64,
        associated: bool,
        report: &mut ImageReport,
    ) {
        match self.index.get(&**id) {
            Some(&i) => {
                let s = &mut self.now.state[3 * i..3 * i + 3];
                s[0] = o.x;
                s[1] = o.y;
                if let Some(z) = o.z {
                    s[2] = z;
                }
                let track = &mut self.now.tracks[i];
                track.last_seen = t;
                track.associated = associated;
                report.fused += 1;
            }
            None => {
                let i = self.now.tracks.len();
                self.now.tracks.push(Track {
                    id: Arc::clone(id),
                    born: t,
                    last_seen: t,
                    associated,
                });
                self.now.state.extend([o.x, o.y, o.z.unwrap_or(1.0)]);
                self.index.insert(Arc::clone(id), i);
                report.born += 1;
                self.counters.births += 1;
            }
        }
    }

    /// Gives the event's unlabelled detections to the live tracks it does not name
    /// ([`association::associate_gated`], the drift prior growing with the time since each
    /// track was last seen) and fuses those assigned.
    pub(super) fn associate(&mut self, event: &Event, report: &mut ImageReport) {
        self.collect_candidates(event);
        let outcome = association::associate_gated(
            &self.predicted,
            &self.detections,
            &self.config.association,
            association::Gate::Aged {
                age_s: &self.candidate_ages(event.t),
            },
        );
        let detections = event.observations.iter().filter(|o| o.id.is_empty());
        for (o, assigned) in detections.zip(&outcome.assigned) {
            if let Some((k, _)) = assigned {
                let id = Arc::clone(&self.now.tracks[self.candidates[*k]].id);
                self.observe(&id, o, event.t, true, report);
            }
        }
        self.record_association(event, &outcome, report);
    }

    /// The time since each candidate's track was last seen, at `t`, s: what its drift
    /// prior grows with.
    pub(super) fn candidate_ages(&self, t: f64) -> Vec<f64> {
        self.candidates
            .iter()
            .map(|&i| t - self.now.tracks[i].last_seen)
            .collect()
    }

    /// The re-acquisition candidates (`candidates`): the live tracks the event does not
    /// name, with their predictions; and the event's unlabelled detections. O(n + k) in the
    /// live tracks and the event's observations.
    pub(super) fn collect_candidates(&mut self, event: &Event) {
        let mut named = vec![false; self.now.tracks.len()];
        for o in event.observations.iter().filter(|o| !o.id.is_empty()) {
            if let Some(&i) = self.index.get(&*o.id) {
                named[i] = true;
            }
        }
        self.candidates.clear();
        self.predicted.clear();
        for (i, _) in named.iter().enumerate().filter(|(_, n)| !**n) {
            self.candidates.push(i);
            self.predicted
                .push((self.now.state[3 * i], self.now.state[3 * i + 1]));
        }
        self.detections.clear();
        self.detections.extend(
            event
                .observations
                .iter()
                .filter(|o| o.id.is_empty())
                .map(|o| (o.x, o.y)),
        );
    }

    /// Keeps the association of the event's detections (`outcome`, over `candidates`) as
    /// the last one, and counts it.
    pub(super) fn record_association(
        &mut self,
        event: &Event,
        outcome: &association::Association,
        report: &mut ImageReport,
    ) {
        let mut result = std::mem::take(&mut self.last_association);
        result.t = event.t;
        result.correction = (!self.predicted.is_empty()).then_some(outcome.correction);
        result.detections.clear();
        result.mahalanobis.clone_from(&outcome.mahalanobis);
        for assigned in &outcome.assigned {
            match assigned {
                Some((k, distance)) => {
                    let id = Arc::clone(&self.now.tracks[self.candidates[*k]].id);
                    result.detections.push(Some((id, *distance)));
                    report.associated += 1;
                }
                None => {
                    result.detections.push(None);
                    report.unassigned += 1;
                }
            }
        }
        self.counters.associated += report.associated as u64;
        self.counters.unassigned += report.unassigned as u64;
        self.last_association = result;
    }

    /// Removes the tracks whose reconstructed point has left the image.
    pub(super) fn bury(&mut self) -> Result<(), StreamError> {
        let Some(view) = self.death_view.clone() else {
            return Ok(());
        };
        self.drop_tracks(|_, s| view.leaves(s[0], s[1]).is_some())
    }

    /// Removes the tracks `dead(index, state)` names (with the filter, their rows and
    /// columns of the covariance too, and the filter is resized); each counts as a death.
    pub(super) fn drop_tracks(
        &mut self,
        dead: impl Fn(usize, &[f64]) -> bool,
    ) -> Result<(), StreamError> {
        let before = self.now.tracks.len();
        if let Some(f) = self.filter.as_mut() {
            f.kept.clear();
        }
        let mut kept = 0;
        for i in 0..before {
            if !dead(i, &self.now.state[3 * i..3 * i + 3]) {
                if kept != i {
                    self.now.tracks.swap(kept, i);
                    self.now.state.copy_within(3 * i..3 * i + 3, 3 * kept);
                }
                // The kept tracks' old indices, for the covariance's compaction.
                if let Some(f) = self.filter.as_mut() {
                    f.kept.push(i);
                }
                kept += 1;
            }
        }
        if kept == before {
            return Ok(());
        }
        self.counters.deaths += (before - kept) as u64;
        self.now.tracks.truncate(kept);
        self.now.state.truncate(3 * kept);
        self.reindex();
        self.filter_compact()
    }

    /// Rebuilds the label index of the live tracks.
    pub(super) fn reindex(&mut self) {
        self.index.clear();
        for (i, track) in self.now.tracks.iter().enumerate() {
            self.index.insert(Arc::clone(&track.id), i);
        }
    }
}
