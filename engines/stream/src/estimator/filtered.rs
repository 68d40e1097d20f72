//! The stream estimator with the filter: an extended Kalman filter of the live tracks with
//! one covariance block per track, so that births, deaths, predictions and updates cost
//! `O(n)` in the live tracks and the history keeps `9n` covariance entries per event.

use super::history::{Event, Stored};
use super::{ImageReport, StreamEstimator, Track};
use crate::StreamError;
use crate::association::{self, Gate};
use std::sync::Arc;
use vislink_core::{
    Boundary, Camera, FeatureSystem, ImageView, Integrator, Kinematics, SubStep, SubStepObserver,
    kernels,
};
use vislink_features::Points;
use vislink_filter::{
    EkfConfig, FilterError, NoiseModel, TRACK_BLOCK, TrackLinearization, birth_block, update_track,
};

/// The filter of a [`StreamEstimator`]: an extended Kalman filter of the live tracks whose
/// covariance is kept as one `3 × 3` block per track (`X, Y, z`), the cross-covariances
/// between tracks dropped (`vislink_filter::TrackLinearization`; the book's chapter on noise,
/// depth and faults measures this approximation against the dense filter).
///
/// - Between events the tracks' mean is predicted by the scheme, sub-step by sub-step, and
///   each track's covariance block by the linearized link and the input noise
///   (`P_i ← Φ_i P_i Φ_iᵀ + Γ_i Σ_u Γ_iᵀ`, one control period per stretch between two
///   events: the inputs' error is held over each stretch).
/// - An image's observations of live tracks (labelled) are fused track by track
///   (`vislink_filter::update_track`), each first tested by its normalized innovation
///   squared against `ekf.gate`: a point over it is flagged and not fused
///   ([`ImageReport::flagged`]).
/// - A track is born with the covariance block `diag(σ², σ², σ_z²)`, `σ = features_px`: with its observed depth `z` (`σ_z = depth_rel · z`, zero without
///   `depth_rel`), or, without one, at the depth [`birth_depth`](Self::birth_depth) (or the
///   mean depth of the live tracks) with `σ_z = depth_rel · z`: the depth is then estimated
///   from the motion, as the image positions it predicts are fused.
/// - A depth observed for a live track is refused ([`StreamError::DepthNotFused`]): the
///   measurement model is the image.
/// - Re-acquisition gates each detection by its Mahalanobis distance to the track's
///   prediction corrected by the common image motion ([`Gate::Mahalanobis`]). A detection
///   given to a track **re-anchors** it: its `X, Y` become the detection's, with the image
///   noise `σ²` as their variance and no correlation with its depth; its depth's variance is
///   kept. After a blackout the prediction has
///   drifted by the odometry's error, and a Kalman update linearized at the drifted state
///   can throw a depth behind the camera; the association has already judged the detection
///   against the corrected prediction. A track left without a detection stays predicted.
/// - An update that would move a depth on or behind the camera (a linearization too far
///   off) is not applied: that track's observation is flagged, not fused.
///
/// ```
/// use std::sync::Arc;
/// use vislink_core::Camera;
/// use vislink_filter::NoiseModel;
/// use vislink_integrators::Rk4;
/// use vislink_robots::FreeCamera;
/// use vislink_stream::{Observation, StreamConfig, StreamEstimator, StreamFilter};
///
/// let noise = NoiseModel { features_px: 0.5, inputs_rel: 0.02, depth_rel: Some(0.5) };
/// let filter = StreamFilter { birth_depth: Some(2.0), ..StreamFilter::new(noise) };
/// let mut stream = StreamEstimator::with_filter(
///     Camera::new(800.0)?,
///     None,
///     Arc::new(FreeCamera),
///     Box::new(Rk4::new()),
///     StreamConfig::default(),
///     filter,
/// )?;
/// stream.start(0.0, &[0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0])?;
/// // Moving sideways at 0.2 m/s past a point 3 m ahead whose depth the image does not give.
/// stream.input(0.0, &[0.2, 0.0, 0.0, 0.0, 0.0, 0.0], &[])?;
/// for k in 0..=30 {
///     let t = k as f64 / 30.0;
///     let x = 800.0 * (0.5 - 0.2 * t) / 3.0;
///     stream.image(t, &[Observation { id: "a", x, y: 0.0, z: None }])?;
/// }
/// // Born at 2 m ± 1 m; after one second of parallax, within a few centimetres of 3 m.
/// let [_, _, z] = stream.track("a").unwrap();
/// let [_, _, sigma_z] = stream.track_sigma("a").unwrap();
/// assert!((z - 3.0).abs() < 0.05 && sigma_z < 0.1, "{z} ± {sigma_z}");
/// # Ok::<(), Box<dyn std::error::Error>>(())
/// ```
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StreamFilter {
    /// The noise of the images, the inputs and the depths at birth.
    pub noise: NoiseModel,
    /// The filter's settings; its `substeps` and `twist_mode` are the
    /// [`StreamConfig`](super::StreamConfig)'s.
    pub ekf: EkfConfig,
    /// The depth a track born without one starts at, metres; `None`: the mean depth of the
    /// live tracks at the birth (a track born when none lives then needs its depth).
    pub birth_depth: Option<f64>,
}

impl StreamFilter {
    /// The filter of `noise`, with the filter's default settings and no birth depth.
    pub fn new(noise: NoiseModel) -> Self {
        StreamFilter {
            noise,
            ekf: EkfConfig::default(),
            birth_depth: None,
        }
    }
}

/// The filter's part of a stream estimator.
pub(super) struct Filtering {
    settings: StreamFilter,
    /// Each period's linearization, track by track.
    linearization: TrackLinearization,
    /// The state before each sub-step of a prediction.
    previous: Vec<f64>,
    /// A prediction's or an update's covariance blocks, swapped in on success.
    next_covariance: Vec<f64>,
    /// The observations of live tracks an update fuses: the track and `(x, y)`.
    staged: Vec<(usize, f64, f64)>,
    /// The states after an update, swapped in on success.
    next_state: Vec<f64>,
    /// Whether each staged observation passed the fault test and was fused.
    fused: Vec<bool>,
    /// The tracks kept by a death test, by their index before it.
    pub(super) kept: Vec<usize>,
    /// `S⁻¹` of the association's candidates.
    inverse: Vec<[f64; 3]>,
}

impl StreamEstimator {
    /// A stream estimator that runs the filter `filter` ([`StreamFilter`]) instead of the
    /// plain scheme: the same events, with a covariance block for every live track
    /// ([`track_covariance`](Self::track_covariance), [`sigma`](Self::sigma)), births
    /// without a depth, and the fault test and the Mahalanobis gate on every image.
    /// `integrator` predicts the mean.
    ///
    /// # Errors
    /// As [`new`](Self::new); an invalid noise model or filter setting, or a birth depth that
    /// is not finite and positive.
    pub fn with_filter(
        camera: Camera,
        view: Option<Arc<dyn ImageView>>,
        kinematics: Arc<dyn Kinematics>,
        integrator: Box<dyn Integrator>,
        config: super::StreamConfig,
        filter: StreamFilter,
    ) -> Result<Self, StreamError> {
        let mut stream = Self::new(camera, view, Arc::clone(&kinematics), integrator, config)?;
        if let Some(z) = filter.birth_depth
            && !(z.is_finite() && z > 0.0)
        {
            return Err(StreamError::InvalidSetting {
                what: "birth depth (m)",
                value: z,
                requirement: "must be finite and positive",
            });
        }
        let settings = StreamFilter {
            ekf: EkfConfig {
                substeps: config.substeps,
                twist_mode: config.twist_mode,
                ..filter.ekf
            },
            ..filter
        };
        settings.noise.validate()?;
        settings.ekf.validate()?;
        let capacity = config.capacity;
        stream.filter = Some(Box::new(Filtering {
            settings,
            linearization: TrackLinearization::new(
                kinematics.input_dim(),
                kinematics.configuration_dim(),
                capacity,
            ),
            previous: Vec::with_capacity(3 * capacity),
            next_covariance: Vec::with_capacity(TRACK_BLOCK * capacity),
            staged: Vec::with_capacity(capacity),
            next_state: Vec::with_capacity(3 * capacity),
            fused: Vec::with_capacity(capacity),
            kept: Vec::with_capacity(capacity),
            inverse: Vec::new(),
        }));
        Ok(stream)
    }

    /// With the filter, the covariance block of the live track at `index` (in
    /// [`tracks`](Self::tracks) order): `3 × 3` row-major over `(X, Y, z)`, the state's units
    /// (px², px·m, m²); `None` for the plain schemes or an index out of range.
    pub fn track_covariance(&self, index: usize) -> Option<[f64; TRACK_BLOCK]> {
        self.filter.as_ref()?;
        let block = self
            .now
            .covariance
            .get(TRACK_BLOCK * index..TRACK_BLOCK * (index + 1))?;
        block.try_into().ok()
    }

    /// An upper estimate of the heap a stream estimator holds with `tracks` live tracks on a
    /// robot of `inputs` inputs and `configuration` configuration entries, fed inputs at
    /// `input_hz` and images at `image_hz` over a history of `history` seconds
    /// ([`StreamConfig::history`](super::StreamConfig::history)), with the filter
    /// (`filtered`) or the plain scheme, in bytes: a tool checks it against its memory limit
    /// before a run. Every history entry keeps its event's time, configuration and inputs
    /// and room for an image of every track; the entries of images, and one every 50 ms of
    /// inputs, keep the whole estimate (per track its label, `(X, Y, z)` and, with the filter,
    /// its `3 × 3` covariance block: linear in the tracks); the pool of entries runs up to a
    /// quarter over the history; the filter adds its per-track linearization
    /// ([`vislink_filter::track_words`]) and its update's buffers.
    pub fn memory_bytes(
        tracks: usize,
        (inputs, configuration): (usize, usize),
        history: f64,
        input_hz: f64,
        image_hz: f64,
        filtered: bool,
    ) -> u64 {
        let n = tracks as f64;
        let per_track = std::mem::size_of::<Track>() as f64
            + 24.0
            + if filtered {
                8.0 * TRACK_BLOCK as f64
            } else {
                0.0
            };
        let light = 16.0 * (inputs + configuration) as f64 + 64.0;
        let estimate = n * per_track + light;
        let events = (history * (input_hz + image_hz)).ceil();
        let full = events.min((history * (image_hz + 1.0 / super::history::SNAPSHOT_GAP)).ceil());
        // Every entry is given room for the widest image's observations.
        let room = n * std::mem::size_of::<Stored>() as f64;
        let entries = 1.25 * events + 8.0;
        let history_bytes = entries * (light + room) + (full + 9.0) * n * per_track;
        // The label index and set, the association's and the scheme's buffers.
        let index = n * 96.0;
        let filter = if filtered {
            8.0 * n * (vislink_filter::track_words(inputs) + 2 * TRACK_BLOCK + 9) as f64
        } else {
            0.0
        };
        let bytes = history_bytes + 4.0 * estimate + index + filter + 8.0 * 48.0 * n;
        if bytes.is_finite() {
            // Saturating: a non-finite or huge estimate is `u64::MAX`.
            (bytes + f64::from(1 << 20)) as u64
        } else {
            u64::MAX
        }
    }

    /// Kept for the estimator's events: the filter's estimate is the present itself (the
    /// state and the covariance blocks), so a restore, a birth or a death has nothing to load.
    pub(super) fn filter_load(&mut self) -> Result<(), StreamError> {
        Ok(())
    }

    /// One stretch of `dt` seconds of the live tracks by the filter: the mean by the scheme
    /// sub-step by sub-step, each track's covariance block by its linearization; the
    /// configuration at its end into `next_q`. On error nothing changes.
    pub(super) fn filter_predict(&mut self, dt: f64) -> Result<(), StreamError> {
        let n = self.now.tracks.len();
        let mut f = self.filter.take().ok_or(StreamError::NotStarted)?;
        let result = self.predict_tracks(&mut f, n, dt);
        if result.is_ok() {
            std::mem::swap(&mut self.now.state, &mut self.work);
            std::mem::swap(&mut self.now.covariance, &mut f.next_covariance);
        } else if let Some(integrator) = self.integrator.as_mut() {
            integrator.restart();
        }
        self.filter = Some(f);
        result
    }

    /// [`filter_predict`](Self::filter_predict)'s work: the end state into `work`, the
    /// covariance into `f.next_covariance`.
    fn predict_tracks(&mut self, f: &mut Filtering, n: usize, dt: f64) -> Result<(), StreamError> {
        let integrator = self.integrator.as_mut().ok_or(StreamError::NotStarted)?;
        if self.prepared != Some(n) {
            integrator.prepare(3 * n);
            integrator.restart();
            self.prepared = Some(n);
        }
        integrator.begin_period(if self.now.inputs_changed {
            Boundary::InputsChanged
        } else {
            Boundary::InputsUnchanged
        });
        let points = Points::new(self.camera, n);
        let kinematics = self.kinematics.as_ref();
        let substeps = self.config.substeps;
        let h = dt / substeps as f64;
        self.work.resize(3 * n, 0.0);
        f.previous.resize(3 * n, 0.0);
        f.linearization.begin(n);
        let mut system = FeatureSystem::new(
            &points,
            kinematics,
            self.now.time,
            &self.now.q,
            &self.now.inputs,
            self.config.twist_mode,
            &mut self.scratch,
        )?;
        // The times of the plain estimator's sub-steps: `t_{i+1} = t_i + h`.
        let mut t = self.now.time;
        for i in 0..substeps {
            if i == 0 {
                f.previous.copy_from_slice(&self.now.state);
                kernels::step_from(
                    integrator.as_mut(),
                    &mut system,
                    t,
                    h,
                    &self.now.state,
                    &mut self.work,
                )?;
            } else {
                f.previous.copy_from_slice(&self.work);
                integrator.step(&mut system, t, h, &mut self.work)?;
            }
            f.linearization.sub_step(SubStep {
                system: &mut system,
                feature: &points,
                kinematics,
                configuration: &self.now.q,
                inputs: &self.now.inputs,
                start: self.now.time,
                t,
                h,
                index: i,
                count: substeps,
                before: &f.previous,
                after: &self.work,
            })?;
            t += h;
        }
        f.next_covariance.clone_from(&self.now.covariance);
        f.linearization.predict(
            &mut f.next_covariance,
            &self.now.inputs,
            &f.settings.noise,
            &f.settings.ekf,
        )?;
        kinematics.advance(&self.now.q, &self.now.inputs, dt, &mut self.next_q)?;
        Ok(())
    }

    /// Kept for the estimator's events: the configuration is the present's own, which the
    /// next prediction reads.
    pub(super) fn filter_configuration(&mut self) -> Result<(), StreamError> {
        Ok(())
    }

    /// After the death test: the covariance blocks of the kept tracks (`filter.kept`, their
    /// old indices), in place.
    pub(super) fn filter_compact(&mut self) -> Result<(), StreamError> {
        let Some(f) = self.filter.as_ref() else {
            return Ok(());
        };
        for (a, &i) in f.kept.iter().enumerate() {
            if a != i {
                self.now
                    .covariance
                    .copy_within(TRACK_BLOCK * i..TRACK_BLOCK * (i + 1), TRACK_BLOCK * a);
            }
        }
        self.now.covariance.truncate(TRACK_BLOCK * f.kept.len());
        Ok(())
    }

    /// The depth a track born without one starts at: the setting, else the mean depth of
    /// the first `live` tracks (those live before the image).
    pub(super) fn birth_depth(&self, id: &str, t: f64, live: usize) -> Result<f64, StreamError> {
        let no = |reason| StreamError::NoBirthDepth {
            id: id.to_string(),
            t,
            reason,
        };
        let f = self.filter.as_ref().ok_or(StreamError::NotStarted)?;
        if f.settings.noise.depth_rel.is_none() {
            return Err(no(
                "the noise model has no depth uncertainty (depth_rel): the depths are taken \
                 as known, so a track needs its depth at birth",
            ));
        }
        if let Some(z) = f.settings.birth_depth {
            return Ok(z);
        }
        if live == 0 {
            return Err(no(
                "no birth depth is set and no track is live to take the mean depth of",
            ));
        }
        Ok((0..live).map(|i| self.now.state[3 * i + 2]).sum::<f64>() / live as f64)
    }

    /// Fuses an image with the filter: its unlabelled detections associated with the live
    /// tracks it does not name (Mahalanobis gate), every observation of a live track fused
    /// into its own block, then the new tracks born.
    pub(super) fn fuse_filtered(&mut self, event: &Event) -> Result<ImageReport, StreamError> {
        let t = event.t;
        let labelled = |o: &&Stored| !o.id.is_empty();
        self.check_capacity(event)?;
        for o in event.observations.iter().filter(labelled) {
            match (self.index.contains_key(&*o.id), o.z) {
                (true, Some(_)) => {
                    return Err(StreamError::DepthNotFused {
                        id: o.id.to_string(),
                        t,
                    });
                }
                (false, None) => {
                    self.birth_depth(&o.id, t, self.now.tracks.len())?;
                }
                _ => {}
            }
        }
        let mut report = ImageReport::default();
        let mut f = self.filter.take().ok_or(StreamError::NotStarted)?;
        f.staged.clear();
        for o in event.observations.iter().filter(labelled) {
            if let Some(&i) = self.index.get(&*o.id) {
                f.staged.push((i, o.x, o.y));
            }
        }
        let updated = self.update_tracks(&mut f);
        self.filter = Some(f);
        updated?;
        let mut moved = false;
        if event.observations.iter().any(|o| o.id.is_empty()) {
            moved = self.associate_filtered(event, &mut report);
        }
        if let Some(f) = self.filter.as_ref() {
            for (&(i, _, _), &fused) in f.staged.iter().zip(&f.fused) {
                if fused {
                    let track = &mut self.now.tracks[i];
                    track.last_seen = t;
                    track.associated = false;
                    report.fused += 1;
                    moved = true;
                } else {
                    report.flagged += 1;
                }
            }
        }
        self.counters.flagged += report.flagged as u64;
        if moved {
            // The mean moved: a multistep scheme's past rates no longer apply.
            self.restart_scheme();
        }
        self.give_birth(event, &mut report)?;
        Ok(report)
    }

    /// Fuses the staged observations into their tracks' states and blocks, all or nothing;
    /// `f.fused` says which passed the fault test. A track's observation is fused alone
    /// (the blocks are independent).
    fn update_tracks(&mut self, f: &mut Filtering) -> Result<(), StreamError> {
        f.next_state.clone_from(&self.now.state);
        f.next_covariance.clone_from(&self.now.covariance);
        f.fused.clear();
        for &(i, x, y) in &f.staged {
            let update = update_track(
                &mut f.next_state[3 * i..3 * i + 3],
                &mut f.next_covariance[TRACK_BLOCK * i..TRACK_BLOCK * (i + 1)],
                (x, y),
                &f.settings.noise,
                &f.settings.ekf,
            )
            .map_err(|e| match e {
                FilterError::SingularInnovation { pivot, .. } => {
                    StreamError::Filter(FilterError::SingularInnovation {
                        component: 3 * i,
                        pivot,
                    })
                }
                other => other.into(),
            })?;
            f.fused.push(update.fused);
        }
        std::mem::swap(&mut self.now.state, &mut f.next_state);
        std::mem::swap(&mut self.now.covariance, &mut f.next_covariance);
        Ok(())
    }

    /// Re-anchors live track `i` to the image point `(x, y)` of variance `r` (px²): its
    /// `X, Y` rows and columns of its block cleared, `r` on their diagonal.
    fn reanchor(&mut self, i: usize, x: f64, y: f64, r: f64) {
        self.now.state[3 * i] = x;
        self.now.state[3 * i + 1] = y;
        let block = &mut self.now.covariance[TRACK_BLOCK * i..TRACK_BLOCK * (i + 1)];
        let depth = block[8];
        block.copy_from_slice(&[r, 0.0, 0.0, 0.0, r, 0.0, 0.0, 0.0, depth]);
    }

    /// The image's new labelled tracks, born with their covariance blocks.
    fn give_birth(&mut self, event: &Event, report: &mut ImageReport) -> Result<(), StreamError> {
        let t = event.t;
        let old = self.now.tracks.len();
        // The start of the image's births without depth, from the tracks live before it.
        let mut start = None;
        for o in event.observations.iter().filter(|o| !o.id.is_empty()) {
            if self.index.contains_key(&*o.id) {
                continue;
            }
            let z = match (o.carried_z.or(o.z), start) {
                (Some(z), _) => z,
                (None, Some(z)) => z,
                (None, None) => *start.insert(self.birth_depth(&o.id, t, old)?),
            };
            let i = self.now.tracks.len();
            self.now.tracks.push(Track {
                id: Arc::clone(&o.id),
                born: t,
                last_seen: t,
                associated: false,
            });
            self.now.state.extend([o.x, o.y, z]);
            if let Some(f) = self.filter.as_ref() {
                let block = birth_block(&f.settings.noise, z);
                self.now.covariance.extend_from_slice(&block);
            }
            self.index.insert(Arc::clone(&o.id), i);
            report.born += 1;
            self.counters.births += 1;
        }
        Ok(())
    }

    /// The association of the event's unlabelled detections with the filter's gate; the
    /// tracks given one are re-anchored to it. Returns whether a track was.
    fn associate_filtered(&mut self, event: &Event, report: &mut ImageReport) -> bool {
        self.collect_candidates(event);
        let Some(mut f) = self.filter.take() else {
            return false;
        };
        let r = f.settings.noise.features_px * f.settings.noise.features_px;
        f.inverse.clear();
        for &i in &self.candidates {
            let block = &self.now.covariance[TRACK_BLOCK * i..TRACK_BLOCK * (i + 1)];
            let (a, b, c) = (block[0] + r, block[1], block[4] + r);
            let det = a * c - b * b;
            // A degenerate covariance gates everything out (its distances are not numbers).
            f.inverse.push([c / det, -b / det, a / det]);
        }
        let outcome = association::associate_gated(
            &self.predicted,
            &self.detections,
            &self.association_config(),
            Gate::Mahalanobis {
                inverse: &f.inverse,
                age_s: &self.candidate_ages(event.t),
            },
        );
        self.filter = Some(f);
        let mut moved = false;
        let assigned: Vec<Option<usize>> = outcome
            .assigned
            .iter()
            .map(|a| a.map(|(k, _)| self.candidates[k]))
            .collect();
        let detections = event.observations.iter().filter(|o| o.id.is_empty());
        for (o, track) in detections.zip(&assigned) {
            if let Some(i) = *track {
                self.reanchor(i, o.x, o.y, r);
                let track = &mut self.now.tracks[i];
                track.last_seen = event.t;
                track.associated = true;
                report.fused += 1;
                moved = true;
            }
        }
        self.record_association(event, &outcome, report);
        moved
    }
}
