//! How an image enters a stream estimator: labelled observations re-anchor or give birth,
//! unlabelled detections are associated first; and how tracks die.

use super::history::{Event, Stored};
use super::{ImageReport, StreamEstimator, Track, TrackEvent, TrackEventKind};
use crate::StreamError;
use crate::association;
use std::sync::Arc;

impl StreamEstimator {
    /// Re-anchors the live tracks an image observes and gives birth to the new ones; its
    /// unlabelled detections are first associated with the live tracks it does not name.
    pub(super) fn fuse(&mut self, event: &Event) -> Result<ImageReport, StreamError> {
        let t = event.t;
        let mut report = ImageReport::default();
        self.check_capacity(event)?;
        if event.observations.iter().any(|o| o.id.is_empty()) {
            self.associate(event, &mut report);
        }
        for (index, o) in event.observations.iter().enumerate() {
            if o.id.is_empty() {
                continue;
            }
            if o.z.is_none() && !self.index.contains_key(&*o.id) {
                // Its birth waits for an observation with a depth.
                let returned = self.labels.get(&*o.id).is_some_and(|&born| born < t);
                self.events.push(TrackEvent {
                    kind: TrackEventKind::WaitsForDepth,
                    index,
                    id: Arc::clone(&o.id),
                    returned,
                });
                report.waiting += 1;
                self.counters.waiting += 1;
                continue;
            }
            self.observe(&o.id, o, t, false, &mut report);
        }
        // The state was re-anchored: a multistep history starts afresh.
        self.restart_scheme();
        Ok(report)
    }

    /// The tracks live after the event's births within the capacity, else
    /// [`StreamError::Capacity`].
    pub(super) fn check_capacity(&self, event: &Event) -> Result<(), StreamError> {
        let (live, capacity) = (self.now.tracks.len(), self.config.capacity);
        // A plain scheme's births without a depth wait; the filter's are born.
        let waits = self.filter.is_none();
        let birth = |o: &Stored| {
            !(o.id.is_empty() || self.index.contains_key(&*o.id) || (waits && o.z.is_none()))
        };
        let births = event.observations.iter().filter(|o| birth(o)).count();
        if live + births > capacity {
            let index = event
                .observations
                .iter()
                .enumerate()
                .filter(|(_, o)| birth(o))
                .nth(capacity.saturating_sub(live))
                .map(|(k, _)| k);
            return Err(StreamError::Capacity {
                live: live + births,
                capacity,
                index,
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
                if let Some(z) = o.carried_z.or(o.z) {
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
                self.now.misses.push((0, t));
                self.now
                    .state
                    .extend([o.x, o.y, o.carried_z.or(o.z).unwrap_or(1.0)]);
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
            &self.association_config(),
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

    /// The association's settings, with the camera's focal length where they give none.
    pub(super) fn association_config(&self) -> association::AssociationConfig {
        let mut config = self.config.association;
        config.focal_px = config.focal_px.or(Some(self.camera.focal_px()));
        config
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
        self.candidates.clear();
        self.predicted.clear();
        self.named.clear();
        self.named.resize(self.now.tracks.len(), false);
        for o in event.observations.iter().filter(|o| !o.id.is_empty()) {
            if let Some(&i) = self.index.get(&*o.id) {
                self.named[i] = true;
            }
        }
        for i in 0..self.now.tracks.len() {
            if !self.named[i] {
                self.candidates.push(i);
                self.predicted
                    .push((self.now.state[3 * i], self.now.state[3 * i + 1]));
            }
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

    /// Removes the tracks whose reconstructed point has left the image by more than the
    /// margin, except those the image `listed` (if the event is one) names: the measurement
    /// wins over the prediction.
    pub(super) fn bury(&mut self, listed: Option<&Event>) -> Result<(), StreamError> {
        let Some(view) = self.death_view.clone() else {
            return Ok(());
        };
        let margin = self.config.view_margin_px;
        let inward = |v: f64| v - v.clamp(-margin, margin);
        let mut named = std::mem::take(&mut self.named);
        self.mark_named(listed, &mut named);
        let dropped =
            self.drop_tracks(|k, s| !named[k] && view.leaves(inward(s[0]), inward(s[1])).is_some());
        self.named = named;
        self.counters.deaths += dropped?;
        Ok(())
    }

    /// `named[i]`: whether `event` (if any) names live track `i` by its label.
    fn mark_named(&self, event: Option<&Event>, named: &mut Vec<bool>) {
        named.clear();
        named.resize(self.now.tracks.len(), false);
        let labelled = event.map_or(&[][..], |e| &e.observations);
        for o in labelled.iter().filter(|o| !o.id.is_empty()) {
            if let Some(&i) = self.index.get(&*o.id) {
                named[i] = true;
            }
        }
    }

    /// After an image's fusion: the tracks born from index `before` on, the labels born
    /// again among them counted ([`TrackEventKind::Reborn`]), every label's first birth kept.
    pub(super) fn note_births(&mut self, event: &Event, before: usize, report: &mut ImageReport) {
        let t = event.t;
        let n = self.now.tracks.len();
        self.now.misses.resize(n, (0, t));
        if n == before {
            return;
        }
        for (index, o) in event.observations.iter().enumerate() {
            if self.index.get(&*o.id).is_none_or(|&i| i < before) {
                continue;
            }
            let first = self.labels.entry(Arc::clone(&o.id)).or_insert(t);
            if *first < t {
                self.events.push(TrackEvent {
                    kind: TrackEventKind::Reborn,
                    index,
                    id: Arc::clone(&o.id),
                    returned: true,
                });
                report.reborn += 1;
                self.counters.reborn += 1;
            } else {
                *first = t;
            }
        }
        self.events.sort_by_key(|e| e.index);
    }

    /// After an image with at least one observation: the live tracks it lists (by label, or
    /// by a detection associated with them) are seen, the others missed once more; a track
    /// missed [`max_missed`](super::StreamConfig::max_missed) times or for
    /// [`max_missed_s`](super::StreamConfig::max_missed_s) is retired.
    pub(super) fn miss(
        &mut self,
        event: &Event,
        report: &mut ImageReport,
    ) -> Result<(), StreamError> {
        if event.observations.is_empty() {
            return Ok(());
        }
        let t = event.t;
        let (max_missed, max_missed_s) = (self.config.max_missed, self.config.max_missed_s);
        let mut retire = std::mem::take(&mut self.named);
        self.mark_named(Some(event), &mut retire);
        for (i, track) in self.now.tracks.iter().enumerate() {
            let misses = &mut self.now.misses[i];
            let listed = retire[i] || (track.associated && track.last_seen == t);
            *misses = match (listed, *misses) {
                (true, _) => (0, t),
                (false, (0, _)) => (1, t),
                (false, (k, since)) => (k + 1, since),
            };
            retire[i] = !listed
                && (max_missed.is_some_and(|m| misses.0 >= m)
                    || max_missed_s.is_some_and(|s| t - misses.1 >= s));
        }
        let retired = self.drop_tracks(|k, _| retire[k]);
        self.named = retire;
        let retired = retired?;
        report.retired += retired as usize;
        self.counters.retired += retired;
        Ok(())
    }

    /// Removes the tracks `dead(index, state)` names (with the filter, their rows and
    /// columns of the covariance too, and the filter is resized); returns how many.
    pub(super) fn drop_tracks(
        &mut self,
        dead: impl Fn(usize, &[f64]) -> bool,
    ) -> Result<u64, StreamError> {
        let before = self.now.tracks.len();
        if let Some(f) = self.filter.as_mut() {
            f.kept.clear();
        }
        let mut kept = 0;
        for i in 0..before {
            if !dead(i, &self.now.state[3 * i..3 * i + 3]) {
                if kept != i {
                    self.now.tracks.swap(kept, i);
                    self.now.misses.swap(kept, i);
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
            return Ok(0);
        }
        self.now.tracks.truncate(kept);
        self.now.misses.truncate(kept);
        self.now.state.truncate(3 * kept);
        self.reindex();
        self.filter_compact()?;
        Ok((before - kept) as u64)
    }

    /// Rebuilds the label index of the live tracks.
    pub(super) fn reindex(&mut self) {
        self.index.clear();
        for (i, track) in self.now.tracks.iter().enumerate() {
            self.index.insert(Arc::clone(&track.id), i);
        }
    }
}
