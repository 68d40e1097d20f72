//! Observations exposed before their image's time (a rolling shutter's rows): each carried
//! from its own instant to the image's time by the robot's motion the history recorded.
//!
//! The points feature's tracks evolve independently given the robot's inputs and
//! configuration (math §1.1: `ψ̇_i = L(ψ_i) J(q) q̇`, one block per point), so the state a
//! track reaches at `t` after being re-anchored to an observation at `a < t` is that
//! observation integrated alone from `a` to `t`, through the same inputs, configuration
//! re-anchorings and scheme as the live tracks.

use super::StreamEstimator;
use super::history::Event;
use crate::StreamError;
use std::sync::Arc;
use vislink_core::{Boundary, FeatureSystem, kernels};
use vislink_features::Points;

/// The most fixed-point iterations of a track's state predicted back to an exposure
/// instant; the map contracts by about the image motion over the readout relative to the
/// point's distance (a few per cent), so a handful reach rounding.
const MAX_ITERATIONS: usize = 30;

/// The relative step at which that fixed point has converged.
const CONVERGED: f64 = 1e-14;

impl StreamEstimator {
    /// The image `event` with its observations exposed before its time carried to it
    /// (`None` if it has none): a labelled observation with a depth is carried with it; one
    /// without, of a live track, with the track's depth predicted at its instant; with the
    /// filter, a birth without a depth with its birth depth. A plain birth without a depth
    /// waits, not carried; unlabelled detections are fused at the image's time.
    pub(super) fn carry_event(&mut self, event: &Event) -> Result<Option<Event>, StreamError> {
        let t = event.t;
        if event.observations.iter().all(|o| o.at >= t) {
            return Ok(None);
        }
        let mut carried =
            std::mem::replace(&mut self.carried, super::history::Entry::empty().event);
        carried.copy_from(event);
        let live = self.now.tracks.len();
        for (index, o) in carried.observations.iter_mut().enumerate() {
            if o.at >= t || o.id.is_empty() {
                continue;
            }
            let depth = match (o.z, self.index.get(&*o.id)) {
                (Some(z), _) => Some(z),
                (None, Some(&i)) => Some(
                    self.predicted_at(i, o.at)
                        .map_err(|e| at(e, &o.id, index))?[2],
                ),
                (None, None) => match self.filter {
                    Some(_) => self.birth_depth(&o.id, t, live).ok(),
                    None => None,
                },
            };
            let Some(z) = depth else { continue };
            let [x, y, z] = self
                .carry([o.x, o.y, z], o.at)
                .map_err(|e| at(e, &o.id, index))?;
            o.x = x;
            o.y = y;
            o.carried_z = Some(z);
        }
        Ok(Some(carried))
    }

    /// The state at the present of the point whose state at the instant `a` (within the
    /// history, at or before the present) is `s`, moved by the recorded motion: from the
    /// last estimate kept at or before `a` (its configuration advanced to `a` under its
    /// inputs), then stretch by stretch between the later events, each under the inputs and
    /// configuration after its event, by the scheme with the configured sub-steps.
    fn carry(&mut self, s: [f64; 3], a: f64) -> Result<[f64; 3], StreamError> {
        let end = self.now.time;
        let k = self.entries.partition_point(|e| e.after.time <= a);
        let start = match k {
            0 => &self.base,
            _ => &self.entries[k - 1].after,
        };
        if start.time > a {
            return Err(StreamError::ExposureBeyondHistory {
                id: String::new(),
                t: end,
                at: a,
                oldest: start.time,
                index: 0,
            });
        }
        let since = a - start.time;
        let mut q = std::mem::take(&mut self.carry_q);
        let mut inputs = std::mem::take(&mut self.carry_inputs);
        let mut next = std::mem::take(&mut self.carry_next);
        q.clone_from(&start.q);
        inputs.clone_from(&start.inputs);
        next.clone_from(&q);
        let advanced = self.kinematics.advance(&q, &inputs, since, &mut next);
        std::mem::swap(&mut q, &mut next);
        self.carry_next = next;
        let mut state = s;
        let result = advanced.map_err(StreamError::from).and_then(|()| {
            let mut from = a;
            for j in k..=self.entries.len() {
                let to = self.entries.get(j).map_or(end, |e| e.after.time).min(end);
                if to > from {
                    self.carry_stretch(&mut state, from, to - from, &mut q, &inputs)?;
                    from = to;
                }
                if let Some(e) = self.entries.get(j) {
                    q.clone_from(&e.after.q);
                    inputs.clone_from(&e.after.inputs);
                }
            }
            Ok(state)
        });
        self.carry_q = q;
        self.carry_inputs = inputs;
        result
    }

    /// One stretch of `dt` seconds from `t` of the one point `state` by the scheme, under
    /// `inputs` from configuration `q` (left at the stretch's end). The scheme is prepared
    /// for the point alone and restarted; the live tracks' next stretch prepares it again.
    fn carry_stretch(
        &mut self,
        state: &mut [f64; 3],
        t: f64,
        dt: f64,
        q: &mut Vec<f64>,
        inputs: &[f64],
    ) -> Result<(), StreamError> {
        let integrator = self.integrator.as_mut().ok_or(StreamError::NotStarted)?;
        integrator.prepare(3);
        integrator.restart();
        self.prepared = None;
        integrator.begin_period(Boundary::InputsChanged);
        let points = Points::new(self.camera, 1);
        let substeps = self.config.substeps;
        let from = *state;
        let mut system = FeatureSystem::new(
            &points,
            self.kinematics.as_ref(),
            t,
            q,
            inputs,
            self.config.twist_mode,
            &mut self.scratch,
        )?;
        let stepped = kernels::step_period(
            integrator.as_mut(),
            &mut system,
            t,
            dt / substeps as f64,
            substeps,
            &from,
            &mut state[..],
        );
        if let Err(e) = stepped {
            integrator.restart();
            return Err(e.into());
        }
        let mut next = std::mem::take(&mut self.carry_next);
        next.clone_from(q);
        let advanced = self.kinematics.advance(q, inputs, dt, &mut next);
        std::mem::swap(q, &mut next);
        self.carry_next = next;
        advanced.map_err(StreamError::from)
    }

    /// The state of live track `i` predicted back to the instant `a`: the state there that
    /// the recorded motion carries to the present estimate, by the fixed point
    /// `s ← s + (s_now − carry(s))` from `s = s_now`.
    fn predicted_at(&mut self, i: usize, a: f64) -> Result<[f64; 3], StreamError> {
        let target: [f64; 3] = std::array::from_fn(|c| self.now.state[3 * i + c]);
        let scale = 1.0 + target.iter().fold(0.0_f64, |m, v| m.max(v.abs()));
        let mut s = target;
        for _ in 0..MAX_ITERATIONS {
            let reached = self.carry(s, a)?;
            let mut step = 0.0_f64;
            for c in 0..3 {
                let d = target[c] - reached[c];
                s[c] += d;
                step = step.max(d.abs());
            }
            if step <= CONVERGED * scale {
                break;
            }
        }
        Ok(s)
    }
}

/// A carry's refusal named after observation `index` of track `id`.
fn at(e: StreamError, id: &Arc<str>, index: usize) -> StreamError {
    match e {
        StreamError::ExposureBeyondHistory { t, at, oldest, .. } => {
            StreamError::ExposureBeyondHistory {
                id: id.to_string(),
                t,
                at,
                oldest,
                index,
            }
        }
        other => other,
    }
}
