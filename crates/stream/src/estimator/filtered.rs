//! The stream estimator with the filter: the extended Kalman filter of the live tracks,
//! resized as tracks are born and die, its covariance carried through the history.

use super::history::{Event, Stored};
use super::{ImageReport, StreamEstimator, Track};
use crate::StreamError;
use crate::association::{self, Gate};
use std::sync::Arc;
use vislink_core::{Camera, CoreError, ImageView, Integrator, Kinematics};
use vislink_features::Points;
use vislink_filter::{Ekf, EkfConfig, FilterError, NoiseModel};

/// The filter of a [`StreamEstimator`]: an extended Kalman filter of the live tracks
/// (`vislink_filter::Ekf`), whose state and covariance grow and shrink with them.
///
/// - Between events the tracks' mean is predicted by the scheme and their covariance by the
///   linearized link and the input noise ([`Ekf::predict`], one control period per stretch
///   between two events: the inputs' error is held over each stretch).
/// - An image's observations of live tracks (labelled, or unlabelled detections associated
///   with a track) are fused at once ([`Ekf::update`]), each point tested first by its
///   normalized innovation squared against `ekf.gate`: a point over it is flagged and not
///   fused ([`ImageReport::flagged`]).
/// - A track is born with the covariance `diag(σ², σ², σ_z²)`, `σ = features_px`, uncorrelated
///   with the others: with its observed depth `z` (`σ_z = depth_rel · z`, zero without
///   `depth_rel`), or, without one, at the depth [`birth_depth`](Self::birth_depth) (or the
///   mean depth of the live tracks) with `σ_z = depth_rel · z`: the depth is then estimated
///   from the motion, as the image positions it predicts are fused.
/// - A depth observed for a live track is refused ([`StreamError::DepthNotFused`]): the
///   measurement model is the image.
/// - Re-acquisition gates each detection by its Mahalanobis distance to the track's
///   prediction corrected by the common image motion ([`Gate::Mahalanobis`]). A detection
///   given to a track **re-anchors** it: its `X, Y` become the detection's, with the image
///   noise `σ²` as their variance and no correlation with anything else; its depth and the
///   depth's covariance with the other tracks are kept. After a blackout the prediction has
///   drifted by the odometry's error, and a Kalman update linearized at the drifted state
///   can throw a depth behind the camera; the association has already judged the detection
///   against the corrected prediction. A track left without a detection stays predicted.
/// - An update that would move a depth on or behind the camera (a linearization too far
///   off) is not applied: the image's observations are flagged, not fused.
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
    /// The filter of the live tracks, sized for `size` tracks (stale while none lives).
    ekf: Option<Ekf>,
    size: usize,
    /// An update's measurement and mask over the live tracks' states.
    measurement: Vec<f64>,
    mask: Vec<bool>,
    /// The tracks an update observes (labelled observations; associated detections
    /// re-anchor instead).
    staged: Vec<usize>,
    /// The covariance re-laid out at a birth or a death.
    relaid: Vec<f64>,
    /// The tracks kept by a death test, by their index before it.
    pub(super) kept: Vec<usize>,
    /// `S⁻¹` of the association's candidates.
    inverse: Vec<[f64; 3]>,
}

impl StreamEstimator {
    /// A stream estimator that runs the filter `filter` ([`StreamFilter`]) instead of the
    /// plain scheme: the same events, with a covariance for every live track
    /// ([`covariance`](Self::covariance), [`sigma`](Self::sigma)), births without a depth,
    /// and the fault test and the Mahalanobis gate on every image. `integrator` predicts the
    /// mean.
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
        let integrator = stream.integrator.take().ok_or(StreamError::NotStarted)?;
        let ekf = Ekf::new(
            Box::new(Points::new(stream.camera, 1)),
            Box::new(kinematics),
            integrator,
            settings.ekf,
            settings.noise,
        )?;
        stream.filter = Some(Box::new(Filtering {
            settings,
            ekf: Some(ekf),
            size: 1,
            measurement: Vec::with_capacity(3 * config.capacity),
            mask: Vec::with_capacity(3 * config.capacity),
            staged: Vec::with_capacity(config.capacity),
            relaid: Vec::new(),
            kept: Vec::with_capacity(config.capacity),
            inverse: Vec::new(),
        }));
        Ok(stream)
    }

    /// The filter of `n ≥ 1` live tracks, rebuilt for them if it has another size.
    fn sized_filter(&mut self, n: usize) -> Result<&mut Ekf, StreamError> {
        let camera = self.camera;
        let f = self.filter.as_mut().ok_or(StreamError::NotStarted)?;
        if f.size != n || f.ekf.is_none() {
            let ekf = f.ekf.take().ok_or_else(lost)?;
            let (_, kinematics, integrator) = ekf.into_parts();
            f.ekf = Some(Ekf::new(
                Box::new(Points::new(camera, n)),
                kinematics,
                integrator,
                f.settings.ekf,
                f.settings.noise,
            )?);
            f.size = n;
        }
        f.ekf.as_mut().ok_or_else(lost)
    }

    /// Loads the present estimate (state and covariance) into the filter, resized to the
    /// live tracks: after a restore, a birth, a death or a correction of the mean.
    pub(super) fn filter_load(&mut self) -> Result<(), StreamError> {
        let n = self.now.tracks.len();
        if self.filter.is_none() || n == 0 {
            return Ok(());
        }
        let (t, state, q, covariance) = (
            self.now.time,
            std::mem::take(&mut self.now.state),
            std::mem::take(&mut self.now.q),
            std::mem::take(&mut self.now.covariance),
        );
        let result = self.sized_filter(n).and_then(|ekf| {
            ekf.initialize(t, &state, &q)?;
            ekf.set_covariance(&covariance)?;
            Ok(())
        });
        (self.now.state, self.now.q, self.now.covariance) = (state, q, covariance);
        result
    }

    /// The filter's estimate back into the present (state, covariance; the configuration
    /// into `next_q`).
    fn filter_store(&mut self) -> Result<(), StreamError> {
        let f = self.filter.as_ref().ok_or(StreamError::NotStarted)?;
        let ekf = f.ekf.as_ref().ok_or_else(lost)?;
        self.now.state.copy_from_slice(ekf.state());
        self.now.covariance.copy_from_slice(ekf.covariance());
        self.next_q.copy_from_slice(ekf.configuration());
        Ok(())
    }

    /// One stretch of `dt` seconds of the live tracks by the filter; the configuration at
    /// its end into `next_q`. On error the filter is reloaded from the present.
    pub(super) fn filter_predict(&mut self, dt: f64) -> Result<(), StreamError> {
        let n = self.now.tracks.len();
        let inputs = std::mem::take(&mut self.now.inputs);
        let result = self
            .sized_filter(n)
            .and_then(|ekf| Ok(ekf.predict(&inputs, dt)?));
        self.now.inputs = inputs;
        match result {
            Ok(()) => self.filter_store(),
            Err(e) => {
                self.filter_load()?;
                Err(e)
            }
        }
    }

    /// The present configuration into the filter (a logged joint re-anchored).
    pub(super) fn filter_configuration(&mut self) -> Result<(), StreamError> {
        let n = self.now.tracks.len();
        if self.filter.is_none() || n == 0 {
            return Ok(());
        }
        let q = std::mem::take(&mut self.now.q);
        let result = self
            .sized_filter(n)
            .and_then(|ekf| Ok(ekf.set_configuration(&q)?));
        self.now.q = q;
        result
    }

    /// After the death test: the covariance of the kept tracks (`filter.kept`, their old
    /// indices), and the filter resized.
    pub(super) fn filter_compact(&mut self) -> Result<(), StreamError> {
        let Some(f) = self.filter.as_mut() else {
            return Ok(());
        };
        let old = self.now.covariance.len().isqrt();
        let dim = 3 * f.kept.len();
        f.relaid.clear();
        f.relaid.resize(dim * dim, 0.0);
        for (a, &i) in f.kept.iter().enumerate() {
            for r in 0..3 {
                let row = &self.now.covariance[(3 * i + r) * old..(3 * i + r + 1) * old];
                for (b, &j) in f.kept.iter().enumerate() {
                    let to = (3 * a + r) * dim + 3 * b;
                    f.relaid[to..to + 3].copy_from_slice(&row[3 * j..3 * j + 3]);
                }
            }
        }
        std::mem::swap(&mut self.now.covariance, &mut f.relaid);
        self.filter_load()
    }

    /// The depth a track born without one starts at: the setting, else the mean depth of
    /// the first `live` tracks (those live before the image).
    fn birth_depth(&self, id: &str, t: f64, live: usize) -> Result<f64, StreamError> {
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
    /// at once, then the new tracks born.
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
        let n = self.now.tracks.len();
        let mut f = self.filter.take().ok_or(StreamError::NotStarted)?;
        f.measurement.clear();
        f.measurement.resize(3 * n, 0.0);
        f.mask.clear();
        f.mask.resize(3 * n, false);
        f.staged.clear();
        self.filter = Some(f);
        let mut moved = false;
        if event.observations.iter().any(|o| o.id.is_empty()) {
            moved = self.associate_filtered(event, &mut report);
        }
        for o in event.observations.iter().filter(labelled) {
            if let Some(&i) = self.index.get(&*o.id) {
                self.stage(i, o.x, o.y);
            }
        }
        if moved {
            self.filter_load()?;
        }
        let staged = self.filter.as_ref().is_some_and(|f| !f.staged.is_empty());
        if staged {
            self.filter_update(t, &mut report)?;
        }
        self.give_birth(event, &mut report)?;
        Ok(report)
    }

    /// Re-anchors live track `i` to the image point `(x, y)` of variance `r` (px²): its
    /// `X, Y` rows and columns of the covariance cleared, `r` on their diagonal.
    fn reanchor(&mut self, i: usize, x: f64, y: f64, r: f64) {
        let dim = self.now.state.len();
        self.now.state[3 * i] = x;
        self.now.state[3 * i + 1] = y;
        for c in [3 * i, 3 * i + 1] {
            self.now.covariance[c * dim..(c + 1) * dim].fill(0.0);
            for row in 0..dim {
                self.now.covariance[row * dim + c] = 0.0;
            }
            self.now.covariance[c * dim + c] = r;
        }
    }

    /// Stages the observation `(x, y)` of live track `i` for the update.
    fn stage(&mut self, i: usize, x: f64, y: f64) {
        if let Some(f) = self.filter.as_mut() {
            f.measurement[3 * i] = x;
            f.measurement[3 * i + 1] = y;
            f.mask[3 * i] = true;
            f.mask[3 * i + 1] = true;
            f.staged.push(i);
        }
    }

    /// Fuses the staged observations; the tracks whose observation passed the fault test
    /// are marked seen.
    fn filter_update(&mut self, t: f64, report: &mut ImageReport) -> Result<(), StreamError> {
        let mut f = self.filter.take().ok_or(StreamError::NotStarted)?;
        let result = match f.ekf.as_mut() {
            Some(ekf) => match ekf.update(&f.measurement, Some(&f.mask)) {
                // Not applied: every observation of the image is flagged.
                Err(FilterError::Core(CoreError::NonPositiveDepth { .. })) => Ok(true),
                Ok(_) => Ok(false),
                Err(e) => Err(StreamError::from(e)),
            },
            None => Err(lost()),
        };
        if let (Ok(refused), Some(ekf)) = (&result, f.ekf.as_ref()) {
            let flagged = ekf.group_flagged();
            for &i in &f.staged {
                if *refused || flagged[i] {
                    report.flagged += 1;
                } else {
                    let track = &mut self.now.tracks[i];
                    track.last_seen = t;
                    track.associated = false;
                    report.fused += 1;
                }
            }
        }
        self.filter = Some(f);
        result?;
        self.counters.flagged += report.flagged as u64;
        self.filter_store()
    }

    /// The image's new labelled tracks, born with their covariance block; the filter
    /// resized.
    fn give_birth(&mut self, event: &Event, report: &mut ImageReport) -> Result<(), StreamError> {
        let t = event.t;
        let old = self.now.tracks.len();
        // The start of the image's births without depth, from the tracks live before it.
        let mut start = None;
        for o in event.observations.iter().filter(|o| !o.id.is_empty()) {
            if self.index.contains_key(&*o.id) {
                continue;
            }
            let z = match (o.z, start) {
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
            self.index.insert(Arc::clone(&o.id), i);
            report.born += 1;
            self.counters.births += 1;
        }
        let n = self.now.tracks.len();
        if n == old {
            return Ok(());
        }
        let Some(f) = self.filter.as_mut() else {
            return Ok(());
        };
        let (from, dim) = (3 * old, 3 * n);
        f.relaid.clear();
        f.relaid.resize(dim * dim, 0.0);
        for r in 0..from {
            f.relaid[r * dim..r * dim + from]
                .copy_from_slice(&self.now.covariance[r * from..(r + 1) * from]);
        }
        let noise = f.settings.noise;
        let pixel = noise.features_px * noise.features_px;
        for i in old..n {
            let depth = noise.depth_rel.unwrap_or(0.0) * self.now.state[3 * i + 2];
            for (k, variance) in [pixel, pixel, depth * depth].into_iter().enumerate() {
                let c = 3 * i + k;
                f.relaid[c * dim + c] = variance;
            }
        }
        std::mem::swap(&mut self.now.covariance, &mut f.relaid);
        self.filter_load()
    }

    /// The association of the event's unlabelled detections with the filter's gate; the
    /// tracks given one are re-anchored to it. Returns whether a track was.
    fn associate_filtered(&mut self, event: &Event, report: &mut ImageReport) -> bool {
        self.collect_candidates(event);
        let dim = self.now.state.len();
        let Some(mut f) = self.filter.take() else {
            return false;
        };
        let r = f.settings.noise.features_px * f.settings.noise.features_px;
        f.inverse.clear();
        for &i in &self.candidates {
            let at = |a: usize, b: usize| self.now.covariance[(3 * i + a) * dim + 3 * i + b];
            let (a, b, c) = (at(0, 0) + r, at(0, 1), at(1, 1) + r);
            let det = a * c - b * b;
            // A degenerate covariance gates everything out (its distances are not numbers).
            f.inverse.push([c / det, -b / det, a / det]);
        }
        let outcome = association::associate_gated(
            &self.predicted,
            &self.detections,
            &self.config.association,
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

/// The filter's estimate was lost with a failed rebuild (not reached: the settings were
/// validated when the filter was first built).
fn lost() -> StreamError {
    StreamError::Core(CoreError::Reconstruction {
        by: "the stream filter".into(),
        message: "the filter could not be rebuilt for the live tracks".into(),
    })
}
