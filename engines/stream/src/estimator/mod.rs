//! The stream estimator: a changing set of point tracks, integrated between asynchronous
//! inputs and images, with a bounded history to fuse late images at their exposure time.

mod exposure;
mod filtered;
mod fusion;
mod history;

use crate::StreamError;
use crate::association::{AssociationConfig, Correction};
use filtered::Filtering;
pub use filtered::StreamFilter;
use history::{Entry, Event, Kind, Now, Stored};
use std::collections::{HashMap, VecDeque};
use std::hash::BuildHasher;
use std::sync::Arc;
use vislink_core::{
    Boundary, Camera, CoreError, FeatureSystem, ImageView, Integrator, Kinematics, SystemScratch,
    TwistMode, capability, kernels,
};
use vislink_features::Points;
use vislink_filter::FilterError;

/// The settings of a [`StreamEstimator`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StreamConfig {
    /// Sub-steps `N` of every stretch integrated at once: from one event (inputs, image) to
    /// the next, `h = Δt / N`. Default 10.
    pub substeps: usize,
    /// The twist held over a stretch or re-evaluated at every sub-step. Default varying.
    pub twist_mode: TwistMode,
    /// How far back an image may have been taken and still be fused at its exposure time,
    /// seconds (the history of inputs and states kept). Default 1 s; 0 keeps none.
    pub history: f64,
    /// The most live tracks: their state buffers are reserved for this many at the start,
    /// so that births and deaths up to it allocate no state memory. Default 1024.
    pub capacity: usize,
    /// How unlabelled detections are given the labels of the live tracks
    /// ([`association`](crate::association)).
    pub association: AssociationConfig,
    /// A track missed by this many images in a row is retired: an image that lists other
    /// tracks (an observation at all) but not it, neither by its label nor by an associated
    /// detection. An image with no observation (a blackout) misses nobody. `None`: never by
    /// count. Default `None`.
    pub max_missed: Option<usize>,
    /// A track missed for this long is retired: from the first image of its misses to an
    /// image that misses it again, s. `None`: never by time. Default `None`.
    pub max_missed_s: Option<f64>,
    /// The margin of the death test, pixels: a track not listed by an image dies when its
    /// reconstructed point is more than this far out of the image (the state moved this far
    /// towards the principal point in each axis still leaves). Default 0.
    pub view_margin_px: f64,
}

impl Default for StreamConfig {
    fn default() -> Self {
        StreamConfig {
            substeps: 10,
            twist_mode: TwistMode::Varying,
            history: 1.0,
            capacity: 1024,
            association: AssociationConfig::default(),
            max_missed: None,
            max_missed_s: None,
            view_margin_px: 0.0,
        }
    }
}

/// One observation of a track in an image: its label and its feature state `(X, Y)`
/// (pixels of the ideal camera relative to the principal point, math §1.1; a calibrated
/// camera's raw pixels undistorted, math §14.5), and its depth if known. An empty label is
/// an unlabelled detection, to be associated with a live track (re-acquisition).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Observation<'a> {
    /// The track's label.
    pub id: &'a str,
    /// `X`, pixels.
    pub x: f64,
    /// `Y`, pixels.
    pub y: f64,
    /// The depth `z`, metres, if the image gives it (required at a track's birth).
    pub z: Option<f64>,
}

/// A live track.
#[derive(Debug, Clone, PartialEq)]
pub struct Track {
    id: Arc<str>,
    born: f64,
    last_seen: f64,
    /// Whether the last observation was an unlabelled detection given to this track.
    associated: bool,
}

impl Track {
    /// The track's label.
    pub fn id(&self) -> &str {
        &self.id
    }

    /// When it was born (its first observation), s.
    pub fn born(&self) -> f64 {
        self.born
    }

    /// When it was last observed, s.
    pub fn last_seen(&self) -> f64 {
        self.last_seen
    }

    /// Whether its last observation was an unlabelled detection associated with it.
    pub fn associated(&self) -> bool {
        self.associated
    }
}

/// What a tracker's normal output made the estimator do with one observation, that a strict
/// consumer may refuse ([`TrackEvent::error`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TrackEventKind {
    /// A label with no live track, observed without a depth: with a plain scheme its birth
    /// waits for its first observation with one (the observation is not fused).
    WaitsForDepth,
    /// A label whose earlier track ended (it left the image or was retired), seen again:
    /// a new track is born.
    Reborn,
}

/// One [`TrackEventKind`] of an image, at its observation `index`.
#[derive(Debug, Clone, PartialEq)]
pub struct TrackEvent {
    /// What happened.
    pub kind: TrackEventKind,
    /// The observation's index in the image.
    pub index: usize,
    /// The track's label.
    pub id: Arc<str>,
    /// Whether the label had a track before that ended.
    pub returned: bool,
}

impl TrackEvent {
    /// The event as the refusal a strict replay makes of it, at the image's time `t`.
    pub fn error(&self, t: f64) -> StreamError {
        match self.kind {
            TrackEventKind::WaitsForDepth => StreamError::NoDepth {
                id: self.id.to_string(),
                t,
                index: self.index,
                returned: self.returned,
            },
            TrackEventKind::Reborn => StreamError::Reborn {
                id: self.id.to_string(),
                t,
                index: self.index,
            },
        }
    }
}

/// The association of one image's unlabelled detections.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct AssociationReport {
    /// The image's time, s.
    pub t: f64,
    /// The common image motion found ([`Correction`]), if the image had detections and
    /// tracks to give them to.
    pub correction: Option<Correction>,
    /// For each observation of the image in order, if it was an unlabelled detection: the
    /// label it was given and its distance to the corrected prediction (pixels), or `None`
    /// (unassigned: clutter, or a feature the estimator does not track). `None` entries of
    /// labelled observations are left out: `detections[k]` is the image's `k`-th
    /// observation with an empty label.
    pub detections: Vec<Option<(Arc<str>, f64)>>,
    /// With the filter, for each unlabelled detection as in `detections`: the squared
    /// Mahalanobis distance to the corrected prediction of the track it was given
    /// ([`Gate::Mahalanobis`](crate::association::Gate::Mahalanobis)), `None` if
    /// unassigned; empty for the plain schemes.
    pub mahalanobis: Vec<Option<f64>>,
}

/// What feeding one image did.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ImageReport {
    /// Observations fused into live tracks.
    pub fused: usize,
    /// Tracks born.
    pub born: usize,
    /// The image was older than the estimator's present: it was fused at its exposure time
    /// and the history re-integrated to the present.
    pub late: bool,
    /// The image was older than the history: skipped, nothing fused.
    pub too_old: bool,
    /// Unlabelled detections given to a live track.
    pub associated: usize,
    /// Unlabelled detections left unassigned (not fused).
    pub unassigned: usize,
    /// With the filter: observations of live tracks (labelled or associated) flagged by the
    /// fault test (their innovation over the gate) and not fused.
    pub flagged: usize,
    /// Observations of tracks waiting for a depth to be born (plain schemes), not fused.
    pub waiting: usize,
    /// Tracks born again: labels whose earlier track ended.
    pub reborn: usize,
    /// Tracks retired after their misses ([`StreamConfig::max_missed`]).
    pub retired: usize,
}

/// Counts over the estimator's life.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct StreamCounters {
    /// Images fed.
    pub images: u64,
    /// Late images fused at their exposure time.
    pub late_images: u64,
    /// Images older than the history, skipped.
    pub too_old_images: u64,
    /// Tracks born (a label seen again after its track died counts again). A late image
    /// re-applies the later events: the counts of births, deaths, associations and flags
    /// are those of the events as last applied, not counted again.
    pub births: u64,
    /// Tracks that died: reconstructed out of the image.
    pub deaths: u64,
    /// Unlabelled detections given to a live track.
    pub associated: u64,
    /// Unlabelled detections left unassigned.
    pub unassigned: u64,
    /// With the filter: observations flagged by the fault test, not fused.
    pub flagged: u64,
    /// Observations of tracks waiting for a depth to be born (plain schemes), not fused.
    pub waiting: u64,
    /// Tracks born again (counted in `births` too): labels whose earlier track ended.
    pub reborn: u64,
    /// Tracks retired after their misses (not counted in `deaths`).
    pub retired: u64,
}

/// Reconstructs a changing set of point tracks seen by a camera on a robot, fed the robot's
/// inputs and the images as they come, at their own instants (the live API of the stream
/// replay).
///
/// - [`input`](StreamEstimator::input) at `t`: integrates the held inputs up to `t`, then
///   holds the new ones (and re-anchors logged configuration entries);
/// - [`image`](StreamEstimator::image) taken at `t`: integrates up to `t` if it is in the
///   future, then fuses it: a known live track is re-anchored (its `X, Y`, and its depth if
///   given), a new label is born (with a plain scheme, at its first observation with a depth:
///   until then it waits, [`TrackEventKind::WaitsForDepth`]), a track not in the image goes
///   on predicted. An image older than the present (it arrived late) is fused
///   **at its exposure time**: the estimator goes back to its state at the last event before
///   `t`, fuses, and re-integrates the events since (inputs, other images) up to the
///   present, so the estimate at every later instant is what it would have been had the
///   image arrived at once. An image older than [`StreamConfig::history`] is skipped and
///   counted ([`ImageReport::too_old`]), never fused at a wrong time;
/// - [`image_exposed`](StreamEstimator::image_exposed): an image whose observations were
///   exposed at their own instants (a rolling shutter's rows), each fused at its instant;
/// - [`advance`](StreamEstimator::advance) to `t`: integrates to `t` (to read the estimate
///   there).
///
/// The track lifecycle of a real tracker's output:
/// - a track not listed by an image (by its label, or by a detection associated with it)
///   that lists others is *missed*; after [`StreamConfig::max_missed`] images or
///   [`StreamConfig::max_missed_s`] seconds of misses in a row it is retired: it leaves the
///   estimate (and the filter's state) and is no candidate for re-acquisition. An image
///   with no observation at all (a blackout) misses nobody;
/// - a track not listed by an image dies when its reconstructed point leaves the image by
///   more than [`StreamConfig::view_margin_px`] (the camera's image size or a calibrated
///   camera's raw image, [`ImageView`]); an image that lists it keeps it, whatever its
///   prediction says;
/// - a label seen again after its track ended starts a new track
///   ([`TrackEventKind::Reborn`]; with a plain scheme, at its first observation with a
///   depth). [`track_events`](Self::track_events) names each such event of an image.
///
/// Every stretch between two events is integrated with `N` sub-steps by the scheme, on the
/// built-in points feature of the live tracks (`Points`). The scheme's history
/// (ABM4, BDF4) restarts at a stretch of another length, at a re-anchored state and at a
/// birth or death. State buffers are reserved for [`StreamConfig::capacity`] tracks: no
/// stretch, image or input allocates in the steady state, late images included; a birth
/// allocates its label once, and the multistep schemes re-size their histories when the
/// number of tracks changes. The history keeps one copy of the estimate per event over
/// [`StreamConfig::history`] seconds, reused from event to event: after a birth each copy
/// grows once to hold the new track, so the steady state begins one history length after
/// the last birth.
pub struct StreamEstimator {
    /// The camera the tracks are integrated with: its focal length only. The view is
    /// tested once per stretch, by the death test (`death_view`), not also in the period.
    camera: Camera,
    /// The image a reconstructed track dies outside of, if the camera has one.
    death_view: Option<Arc<dyn ImageView>>,
    kinematics: Arc<dyn Kinematics>,
    /// The scheme of the plain estimator; with the filter it is the filter's own.
    integrator: Option<Box<dyn Integrator>>,
    prepared: Option<usize>,
    /// The filter of the live tracks, if the estimator runs one.
    filter: Option<Box<Filtering>>,
    config: StreamConfig,
    scratch: SystemScratch,
    now: Now,
    work: Vec<f64>,
    next_q: Vec<f64>,
    started: bool,
    /// The estimate before the first entry of `entries`.
    base: Now,
    /// The present estimate kept while an image is fused, put back if it fails.
    before: Now,
    entries: VecDeque<Entry>,
    spare: Vec<Entry>,
    /// Track buffers of history entries that keep no full snapshot, for later ones.
    spare_tracks: Vec<history::TrackBuffers>,
    /// The entries re-applied by a rewind.
    redo: VecDeque<Entry>,
    /// Every label seen, with the time of its first track's birth (infinite if none yet).
    labels: HashMap<Arc<str>, f64>,
    /// The track events of the last image.
    events: Vec<TrackEvent>,
    /// The empty label of every unlabelled detection.
    unlabelled: Arc<str>,
    index: HashMap<Arc<str>, usize>,
    /// The counts at `base`.
    base_counters: StreamCounters,
    /// The most observations of an image in the history, and those of the last image: an
    /// entry is given room for the widest unless it is a spike (over four times the last).
    widest_image: usize,
    last_image: usize,
    /// Scratch of the image checks: the labelled observations' hashes and indices.
    order: Vec<(u64, usize)>,
    /// Scratch of the association: which live tracks the image names.
    named: Vec<bool>,
    /// The association of the last image fused that had unlabelled detections.
    last_association: AssociationReport,
    /// The last association kept while an image is fused, put back if it fails.
    association_before: AssociationReport,
    /// Scratch of the association: the candidates' indices and predictions, the detections.
    candidates: Vec<usize>,
    predicted: Vec<(f64, f64)>,
    detections: Vec<(f64, f64)>,
    counters: StreamCounters,
    /// Scratch of an image exposed over its readout: its observations carried to its time.
    carried: Event,
    /// Scratch of the carry: the configuration and inputs of a stretch, and its end.
    carry_q: Vec<f64>,
    carry_inputs: Vec<f64>,
    carry_next: Vec<f64>,
}

impl std::fmt::Debug for StreamEstimator {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("StreamEstimator")
            .field("kinematics", &self.kinematics.name())
            .field("integrator", &self.integrator.as_ref().map(|i| i.name()))
            .field("filter", &self.filter.is_some())
            .field("config", &self.config)
            .field("time", &self.now.time)
            .field("tracks", &self.now.tracks.len())
            .finish()
    }
}

/// Refuses a closed-form scheme on a robot without what its flow needs (the tracks are
/// points, which move rigidly), when the estimator is built.
fn check_scheme(
    integrator: &dyn Integrator,
    camera: Camera,
    kinematics: &dyn Kinematics,
) -> Result<(), CoreError> {
    match integrator.rigid_flow() {
        Some(kind) => {
            let needed_by = format!("the `{}` scheme", integrator.name());
            capability::check_flow(kind, &Points::new(camera, 1), kinematics, &needed_by)
        }
        None => Ok(()),
    }
}

impl StreamEstimator {
    /// An estimator of tracks seen by `camera` (the ideal camera the feature states are
    /// written in; with `view`, a calibrated camera's raw image decides what is in view),
    /// on `kinematics`, integrated by `integrator`.
    ///
    /// # Errors
    /// [`StreamError::InvalidSetting`] for zero sub-steps, a history that is negative or not
    /// finite, or a zero capacity; [`CoreError::MissingCapability`](vislink_core::CoreError)
    /// for the `exact` scheme on a robot without its exact displacement.
    pub fn new(
        camera: Camera,
        view: Option<Arc<dyn ImageView>>,
        kinematics: Arc<dyn Kinematics>,
        integrator: Box<dyn Integrator>,
        config: StreamConfig,
    ) -> Result<Self, StreamError> {
        let setting = |what, value: f64, requirement| StreamError::InvalidSetting {
            what,
            value,
            requirement,
        };
        if config.substeps == 0 {
            return Err(setting("substeps", 0.0, "must be at least 1"));
        }
        if !(config.history.is_finite() && config.history >= 0.0) {
            return Err(setting(
                "history (s)",
                config.history,
                "must be finite and non-negative",
            ));
        }
        if config.capacity == 0 {
            return Err(setting("capacity (tracks)", 0.0, "must be at least 1"));
        }
        let death_view = match &view {
            Some(v) => Some(Arc::clone(v)),
            None => camera
                .image_size()
                .map(|_| Arc::new(camera) as Arc<dyn ImageView>),
        };
        check_scheme(integrator.as_ref(), camera, kinematics.as_ref())?;
        let scratch = SystemScratch::new(&Points::new(camera, 1), kinematics.as_ref());
        let dim = 3 * config.capacity;
        let reserved = || Now {
            state: Vec::with_capacity(dim),
            tracks: Vec::with_capacity(config.capacity),
            misses: Vec::with_capacity(config.capacity),
            ..Now::default()
        };
        Ok(StreamEstimator {
            camera: Camera::new(camera.focal_px())?,
            death_view,
            kinematics,
            integrator: Some(integrator),
            prepared: None,
            filter: None,
            config,
            scratch,
            now: reserved(),
            work: Vec::with_capacity(dim),
            next_q: Vec::new(),
            started: false,
            base: reserved(),
            before: reserved(),
            entries: VecDeque::new(),
            spare: Vec::new(),
            spare_tracks: Vec::new(),
            redo: VecDeque::new(),
            labels: HashMap::new(),
            events: Vec::new(),
            unlabelled: Arc::from(""),
            index: HashMap::with_capacity(config.capacity),
            base_counters: StreamCounters::default(),
            widest_image: 0,
            last_image: 0,
            order: Vec::new(),
            named: Vec::with_capacity(config.capacity),
            last_association: AssociationReport::default(),
            association_before: AssociationReport::default(),
            candidates: Vec::new(),
            predicted: Vec::new(),
            detections: Vec::new(),
            counters: StreamCounters::default(),
            carried: history::Entry::empty().event,
            carry_q: Vec::new(),
            carry_inputs: Vec::new(),
            carry_next: Vec::new(),
        })
    }

    /// Starts at time `t0` in configuration `configuration`, with zero inputs and no track.
    ///
    /// # Errors
    /// A configuration the robot refuses; a time that is not finite.
    pub fn start(&mut self, t0: f64, configuration: &[f64]) -> Result<(), StreamError> {
        finite("start", t0)?;
        self.kinematics.check_configuration(configuration)?;
        self.now.time = t0;
        self.now.q.clear();
        self.now.q.extend_from_slice(configuration);
        self.next_q.clone_from(&self.now.q);
        self.now.inputs.clear();
        self.now.inputs.resize(self.kinematics.input_dim(), 0.0);
        self.now.inputs_changed = true;
        self.now.tracks.clear();
        self.now.misses.clear();
        self.now.state.clear();
        self.now.covariance.clear();
        self.index.clear();
        self.restart_scheme();
        self.spare.extend(self.entries.drain(..));
        self.base.copy_from(&self.now);
        self.counters = StreamCounters::default();
        self.base_counters = self.counters;
        self.started = true;
        Ok(())
    }

    /// The estimator's present, s.
    pub fn time(&self) -> f64 {
        self.now.time
    }

    /// The robot's configuration at the present.
    pub fn configuration(&self) -> &[f64] {
        &self.now.q
    }

    /// The live tracks, in birth order.
    pub fn tracks(&self) -> &[Track] {
        &self.now.tracks
    }

    /// The tracks' states `(X_i, Y_i, z_i)`, in the order of [`tracks`](Self::tracks).
    pub fn state(&self) -> &[f64] {
        &self.now.state
    }

    /// The state `[X, Y, z]` of live track `id`, if there is one.
    pub fn track(&self, id: &str) -> Option<[f64; 3]> {
        let &i = self.index.get(id)?;
        let s = &self.now.state[3 * i..3 * i + 3];
        Some([s[0], s[1], s[2]])
    }

    /// With the filter, the covariance blocks of [`state`](Self::state): one `3 × 3`
    /// row-major block per track in track order (`9n` entries, the state's units: px², px·m,
    /// m²; the tracks are uncorrelated, see [`StreamFilter`]); `None` for the plain schemes.
    pub fn covariance(&self) -> Option<&[f64]> {
        self.filter.as_ref().map(|_| &self.now.covariance[..])
    }

    /// With the filter, the 1-sigma `[σ_X, σ_Y, σ_z]` of live track `id` (px, px, m);
    /// `None` for the plain schemes or a label that is not live.
    pub fn track_sigma(&self, id: &str) -> Option<[f64; 3]> {
        self.sigma(*self.index.get(id)?)
    }

    /// With the filter, the 1-sigma of the live track at `index` (in [`tracks`](Self::tracks)
    /// order).
    pub fn sigma(&self, index: usize) -> Option<[f64; 3]> {
        let block = self.track_covariance(index)?;
        Some(std::array::from_fn(|k| block[4 * k].max(0.0).sqrt()))
    }

    /// The association of the last image fused that had unlabelled detections (for a late
    /// image, as made at its exposure time).
    pub fn last_association(&self) -> &AssociationReport {
        &self.last_association
    }

    /// What the tracker's output made the last image do (births waiting for a depth, labels
    /// born again), in observation order; for a late image, as fused at its exposure time.
    pub fn track_events(&self) -> &[TrackEvent] {
        &self.events
    }

    /// The counts so far.
    pub fn counters(&self) -> StreamCounters {
        self.counters
    }

    /// The settings.
    pub fn config(&self) -> StreamConfig {
        self.config
    }

    /// The inputs `inputs` from `t` on: integrates the held inputs up to `t`, re-anchors
    /// the configuration entries `configuration` (`(index, value)`: a logged joint, e.g. the
    /// pan angle), and holds `inputs` until the next input event.
    ///
    /// # Errors
    /// [`StreamError::TimeBackwards`] before the present; inputs the robot refuses; a failed
    /// integration (the estimate stays at the last good time).
    pub fn input(
        &mut self,
        t: f64,
        inputs: &[f64],
        configuration: &[(usize, f64)],
    ) -> Result<(), StreamError> {
        self.ready("inputs", t)?;
        self.kinematics.check_inputs(inputs)?;
        let mut entry = self.entry();
        entry.event.kind = Kind::Inputs;
        entry.event.t = t;
        entry.event.inputs.clear();
        entry.event.inputs.extend_from_slice(inputs);
        entry.event.configuration.clear();
        entry.event.configuration.extend_from_slice(configuration);
        entry.event.observations.clear();
        self.apply_and_record(entry).map(drop)
    }

    /// Integrates the held inputs up to `t` (to read the estimate there).
    ///
    /// # Errors
    /// [`StreamError::TimeBackwards`] before the present; a failed integration.
    pub fn advance(&mut self, t: f64) -> Result<(), StreamError> {
        self.ready("an advance", t)?;
        if t == self.now.time {
            return Ok(());
        }
        let mut entry = self.entry();
        entry.event.kind = Kind::Advance;
        entry.event.t = t;
        self.apply_and_record(entry).map(drop)
    }

    /// The image taken at `t` with `observations`: fused now if `t` is the present or
    /// later, at its exposure time through the history if it is earlier (see the type's
    /// documentation).
    ///
    /// # Errors
    /// An observation that is not finite or a depth that is not positive, a label twice in
    /// the image, more tracks than the capacity (checked before any work for the image's
    /// labels alone); with the filter, a depth for a live track or a birth it cannot start;
    /// a failed integration ([`StreamError::Integration`]). The refusals about one
    /// observation name it ([`StreamError::observation`]). A failed image changes nothing: the estimate, its time, the
    /// history and the counts are those before it (a multistep scheme's history restarts,
    /// as at any re-anchoring), so an input earlier than the refused image is still accepted.
    pub fn image(
        &mut self,
        t: f64,
        observations: &[Observation<'_>],
    ) -> Result<ImageReport, StreamError> {
        self.image_with(t, observations, None)
    }

    /// The image of time `t` whose observation `k` was exposed at its own instant
    /// `exposures[k] <= t` (a rolling shutter's rows, read out one after the other; the
    /// image's time is then that of its last row, when it is whole): every observation is
    /// fused at its own instant, and the image's lifecycle (misses, retirements, deaths,
    /// re-acquisition) is that of one image at `t`, as with [`image`](Self::image).
    ///
    /// The tracks evolve independently given the robot's motion, so fusing an observation
    /// at its instant and carrying it to `t` is carrying the measurement: the point observed
    /// at `exposures[k]` (with its own depth, or its track's depth predicted there) is moved
    /// to `t` by the robot's inputs and configuration over `[exposures[k], t]`, as the
    /// history recorded them, by the scheme; the track is then re-anchored there (the
    /// plain schemes), or updated by the filter with the carried position (the image noise
    /// unchanged: the carry over a readout is close to the identity, and the process noise
    /// over it is counted before the update rather than after). Unlabelled detections are
    /// associated with the predictions at `t` and fused there.
    ///
    /// # Errors
    /// As [`image`](Self::image); [`StreamError::ExposureCount`] unless there is one instant
    /// per observation; an instant not finite or after `t`
    /// ([`StreamError::BadObservation`]); an instant before the oldest estimate the history
    /// keeps, in an image that is not late ([`StreamError::ExposureBeyondHistory`]:
    /// [`StreamConfig::history`] must cover the readout; a late image with such a row is
    /// too old, skipped and counted as with [`image`](Self::image)).
    pub fn image_exposed(
        &mut self,
        t: f64,
        observations: &[Observation<'_>],
        exposures: &[f64],
    ) -> Result<ImageReport, StreamError> {
        if exposures.len() != observations.len() {
            return Err(StreamError::ExposureCount {
                t,
                observations: observations.len(),
                exposures: exposures.len(),
            });
        }
        self.image_with(t, observations, Some(exposures))
    }

    /// [`image`](Self::image), each observation exposed at its own instant if `exposures`.
    fn image_with(
        &mut self,
        t: f64,
        observations: &[Observation<'_>],
        exposures: Option<&[f64]>,
    ) -> Result<ImageReport, StreamError> {
        if !self.started {
            return Err(StreamError::NotStarted);
        }
        finite("an image", t)?;
        self.check_observations(t, observations)?;
        if let Some(exposures) = exposures {
            check_exposures(t, observations, exposures)?;
        }
        let counters = self.counters;
        let detections = observations.iter().any(|o| o.id.is_empty());
        if detections {
            self.association_before.clone_from(&self.last_association);
        }
        self.before.copy_from(&self.now);
        let result = self.image_unchecked(t, observations, exposures);
        if result.is_err() {
            // All or nothing: the estimate, the history and the counts as before the image.
            self.counters = counters;
            if detections {
                std::mem::swap(&mut self.last_association, &mut self.association_before);
            }
            self.now.copy_from(&self.before);
            self.after_restore()?;
        }
        result
    }

    /// [`image`](Self::image) after the checks of its observations; on an error the caller
    /// restores the estimate.
    fn image_unchecked(
        &mut self,
        t: f64,
        observations: &[Observation<'_>],
        exposures: Option<&[f64]>,
    ) -> Result<ImageReport, StreamError> {
        self.counters.images += 1;
        self.widest_image = self.widest_image.max(observations.len());
        self.last_image = observations.len();
        self.events.clear();
        let mut entry = self.entry();
        entry.event.observations.reserve(observations.len());
        entry.event.kind = Kind::Image;
        entry.event.t = t;
        entry.event.observations.clear();
        for (k, o) in observations.iter().enumerate() {
            let id = match self.labels.get_key_value(o.id) {
                _ if o.id.is_empty() => Arc::clone(&self.unlabelled),
                Some((id, _)) => Arc::clone(id),
                None => {
                    let id: Arc<str> = Arc::from(o.id);
                    self.labels.insert(Arc::clone(&id), f64::INFINITY);
                    id
                }
            };
            entry.event.observations.push(Stored {
                id,
                x: o.x,
                y: o.y,
                z: o.z,
                at: exposures.map_or(t, |e| e[k]),
                carried_z: None,
            });
        }
        if t >= self.now.time {
            return self.apply_and_record(entry);
        }
        // A late image is too old if any of its rows was exposed before the history.
        let oldest = exposures.map_or(t, |e| e.iter().fold(t, |m, &a| m.min(a)));
        if self.config.history == 0.0 || oldest < self.base.time {
            self.counters.too_old_images += 1;
            self.spare.push(entry);
            return Ok(ImageReport {
                too_old: true,
                ..ImageReport::default()
            });
        }
        self.rewind(entry)
    }

    /// The event's effect on the present estimate. A failed integration up to the event is
    /// told as one ([`StreamError::Integration`]): the held inputs are the likely cause.
    fn apply(&mut self, event: &Event) -> Result<ImageReport, StreamError> {
        let from = self.now.time;
        let listed = (event.kind == Kind::Image).then_some(event);
        self.advance_to(event.t, listed)
            .map_err(|e| StreamError::Integration {
                from,
                to: event.t,
                source: Box::new(e),
            })?;
        match event.kind {
            Kind::Advance => Ok(ImageReport::default()),
            Kind::Inputs => {
                for &(i, value) in &event.configuration {
                    if let Some(q) = self.now.q.get_mut(i) {
                        *q = value;
                    }
                }
                if !event.configuration.is_empty() {
                    self.kinematics.check_configuration(&self.now.q)?;
                    // The link's Jacobian moved with the configuration.
                    self.restart_scheme();
                    self.filter_configuration()?;
                }
                if self.now.inputs != event.inputs {
                    self.now.inputs.clone_from(&event.inputs);
                    self.now.inputs_changed = true;
                }
                Ok(ImageReport::default())
            }
            Kind::Image => {
                let before = self.now.tracks.len();
                let carried = self.carry_event(event)?;
                let fused = carried.as_ref().unwrap_or(event);
                let mut report = if self.filter.is_some() {
                    self.fuse_filtered(fused)?
                } else {
                    self.fuse(fused)?
                };
                if let Some(carried) = carried {
                    // Its buffers, for the next image exposed over its readout.
                    self.carried = carried;
                }
                self.note_births(event, before, &mut report);
                self.miss(event, &mut report)?;
                Ok(report)
            }
        }
    }

    /// Integrates the present estimate to `t` (no-op at the present) and lets the tracks
    /// reconstructed out of the image die.
    fn advance_to(&mut self, t: f64, listed: Option<&Event>) -> Result<(), StreamError> {
        let dt = t - self.now.time;
        if dt <= 0.0 {
            return Ok(());
        }
        loop {
            let n = self.now.tracks.len();
            let result = if n == 0 {
                self.kinematics
                    .advance(&self.now.q, &self.now.inputs, dt, &mut self.next_q)
                    .map_err(StreamError::from)
            } else if self.filter.is_some() {
                self.filter_predict(dt)
            } else {
                self.integrate_tracks(n, dt)
            };
            // A track reconstructed behind the camera has left every view: it dies, and the
            // stretch is integrated again without it.
            let Err(e) = result else { break };
            match behind_camera(&e) {
                Some(i) if i < n => self.counters.deaths += self.drop_tracks(|k, _| k == i)?,
                _ => return Err(e),
            }
        }
        self.kinematics.check_configuration(&self.next_q)?;
        std::mem::swap(&mut self.now.q, &mut self.next_q);
        self.now.time = t;
        self.now.inputs_changed = false;
        self.bury(listed)
    }

    /// One stretch of `dt` seconds of the `n` live tracks by the scheme, `N` sub-steps; the
    /// configuration at its end into `next_q`.
    fn integrate_tracks(&mut self, n: usize, dt: f64) -> Result<(), StreamError> {
        let Some(integrator) = self.integrator.as_mut() else {
            return Ok(());
        };
        if self.prepared != Some(n) {
            integrator.prepare(3 * n);
            integrator.restart();
            self.prepared = Some(n);
        }
        let points = Points::new(self.camera, n);
        integrator.begin_period(if self.now.inputs_changed {
            Boundary::InputsChanged
        } else {
            Boundary::InputsUnchanged
        });
        self.work.resize(3 * n, 0.0);
        let substeps = self.config.substeps;
        let result = (|| {
            let mut system = FeatureSystem::new(
                &points,
                self.kinematics.as_ref(),
                self.now.time,
                &self.now.q,
                &self.now.inputs,
                self.config.twist_mode,
                &mut self.scratch,
            )?;
            kernels::step_period(
                integrator.as_mut(),
                &mut system,
                self.now.time,
                dt / substeps as f64,
                substeps,
                &self.now.state,
                &mut self.work,
            )?;
            self.kinematics
                .advance(&self.now.q, &self.now.inputs, dt, &mut self.next_q)
        })();
        if let Err(e) = result {
            integrator.restart();
            return Err(e.into());
        }
        std::mem::swap(&mut self.now.state, &mut self.work);
        Ok(())
    }

    /// After the present estimate was restored from the history.
    fn after_restore(&mut self) -> Result<(), StreamError> {
        self.reindex();
        self.restart_scheme();
        self.next_q.clone_from(&self.now.q);
        self.filter_load()
    }

    /// Restarts the plain scheme's history (a multistep scheme's past rates no longer
    /// apply); the filter restarts its own when its estimate is reloaded.
    fn restart_scheme(&mut self) {
        if let Some(integrator) = self.integrator.as_mut() {
            integrator.restart();
        }
    }

    fn ready(&self, what: &'static str, t: f64) -> Result<(), StreamError> {
        if !self.started {
            return Err(StreamError::NotStarted);
        }
        finite(what, t)?;
        if t < self.now.time {
            return Err(StreamError::TimeBackwards {
                what,
                t,
                now: self.now.time,
            });
        }
        Ok(())
    }

    /// The image's observations checked before any work: at most the capacity of labels
    /// (each label once, so more labels are more tracks), finite values, positive depths,
    /// no label twice (by sorting the labels' hashes: `O(k log k)`).
    fn check_observations(
        &mut self,
        t: f64,
        observations: &[Observation<'_>],
    ) -> Result<(), StreamError> {
        let capacity = self.config.capacity;
        if let Some((index, _)) = observations
            .iter()
            .enumerate()
            .filter(|(_, o)| !o.id.is_empty())
            .nth(capacity)
        {
            return Err(StreamError::Capacity {
                live: capacity + 1,
                capacity,
                index: Some(index),
            });
        }
        for (index, o) in observations.iter().enumerate() {
            let bad = |what, value, requirement| StreamError::BadObservation {
                id: o.id.to_string(),
                t,
                what,
                value,
                requirement,
                index,
            };
            for (what, v) in [("X", o.x), ("Y", o.y)] {
                if !v.is_finite() {
                    return Err(bad(what, v, "is not finite"));
                }
            }
            if let Some(z) = o.z
                && !(z.is_finite() && z > 0.0)
            {
                return Err(bad("z", z, "must be finite and positive"));
            }
        }
        // The labels' hashes sorted with their positions: a repeated label is in a run of
        // equal hashes (almost always of one), compared there.
        let hasher =
            std::hash::BuildHasherDefault::<std::collections::hash_map::DefaultHasher>::default();
        self.order.clear();
        self.order.extend(
            (0..observations.len())
                .filter(|&k| !observations[k].id.is_empty())
                .map(|k| (hasher.hash_one(observations[k].id), k)),
        );
        self.order.sort_unstable();
        let mut repeat: Option<(usize, usize)> = None;
        for run in self
            .order
            .chunk_by(|a, b| a.0 == b.0)
            .filter(|r| r.len() > 1)
        {
            for (j, &(_, b)) in run.iter().enumerate() {
                let same = run[..j]
                    .iter()
                    .find(|(_, a)| observations[*a].id == observations[b].id);
                if let Some(&(_, a)) = same
                    && repeat.is_none_or(|(_, r)| b < r)
                {
                    repeat = Some((a, b));
                }
            }
        }
        if let Some((first, index)) = repeat {
            return Err(StreamError::DuplicateTrack {
                id: observations[index].id.to_string(),
                t,
                first,
                index,
            });
        }
        Ok(())
    }
}

/// Each observation's exposure instant finite and not after the image's time `t`.
fn check_exposures(
    t: f64,
    observations: &[Observation<'_>],
    exposures: &[f64],
) -> Result<(), StreamError> {
    let bad = exposures
        .iter()
        .position(|&at| !(at.is_finite() && at <= t));
    match bad {
        Some(index) => Err(StreamError::BadObservation {
            id: observations[index].id.to_string(),
            t,
            what: "the exposure instant",
            value: exposures[index],
            requirement: "must be finite and not after the image's time",
            index,
        }),
        None => Ok(()),
    }
}

/// The track a failed stretch reconstructed on or behind the camera, if that is the failure.
fn behind_camera(e: &StreamError) -> Option<usize> {
    match e {
        StreamError::Core(CoreError::NonPositiveDepth { index, .. })
        | StreamError::Filter(FilterError::Core(CoreError::NonPositiveDepth { index, .. })) => {
            Some(*index)
        }
        _ => None,
    }
}

fn finite(what: &'static str, t: f64) -> Result<(), StreamError> {
    if t.is_finite() {
        Ok(())
    } else {
        Err(StreamError::NonFiniteTime { what, t })
    }
}
