//! The one error type of vislink-stream.

use thiserror::Error;
use vislink_core::CoreError;
use vislink_core::text::ShortNumber;
use vislink_core::text::quote;
use vislink_filter::FilterError;

/// What can go wrong feeding a [`StreamEstimator`](crate::StreamEstimator).
#[derive(Debug, Clone, PartialEq, Error)]
#[non_exhaustive]
pub enum StreamError {
    /// An input or an image before [`start`](crate::StreamEstimator::start).
    #[error("the stream estimator is not started: call start(t0, configuration) first")]
    NotStarted,
    /// Inputs or an advance to a time before the estimator's present (only an image may be
    /// late).
    #[error(
        "{what} at t = {t} s is before the estimator's present t = {now} s (inputs come in \
         time order; only images may arrive late)", t = ShortNumber(*t), now = ShortNumber(*now))]
    TimeBackwards {
        /// What was fed.
        what: &'static str,
        /// Its time, s.
        t: f64,
        /// The estimator's time, s.
        now: f64,
    },
    /// A time that is not finite.
    #[error("{what}: the time {t} is not finite", t = ShortNumber(*t))]
    NonFiniteTime {
        /// What was fed.
        what: &'static str,
        /// The time.
        t: f64,
    },
    /// A new track's first observation has no depth, which the plain schemes need (a strict
    /// replay's refusal; otherwise the birth waits for an observation with one).
    #[error(
        "track `{}` {} at t = {t} s without a depth: a new track's first observation needs \
         `z` (the plain schemes integrate the depth, they cannot estimate it; without \
         --strict the birth waits for the track's first observation with a depth)",
        quote(.id),
        if *.returned { "ended earlier and is seen again" } else { "is born" }, t = ShortNumber(*t))]
    NoDepth {
        /// The track's label.
        id: String,
        /// The observation's time, s.
        t: f64,
        /// The observation's index in the image.
        index: usize,
        /// Whether the label had a track before that ended (it left the image or was
        /// retired).
        returned: bool,
    },
    /// A label whose earlier track ended (it left the image or was retired), seen again (a
    /// strict replay's refusal; otherwise a new track is born).
    #[error(
        "track `{}` ended earlier (its point left the image, or it was retired after its \
         misses) and is seen again at t = {t} s: without --strict a new track is born",
        quote(.id), t = ShortNumber(*t))]
    Reborn {
        /// The track's label.
        id: String,
        /// The observation's time, s.
        t: f64,
        /// The observation's index in the image.
        index: usize,
    },
    /// With the filter, a new track's first observation has no depth and there is none to
    /// start it at.
    #[error(
        "track `{}` is born at t = {t} s without a depth, and the filter cannot start it: \
         {reason}",
        quote(.id), t = ShortNumber(*t))]
    NoBirthDepth {
        /// The track's label.
        id: String,
        /// The observation's time, s.
        t: f64,
        /// What is missing.
        reason: &'static str,
    },
    /// With the filter, a depth observed for a live track: the filter's measurement model
    /// is the image, and dropping the depth silently would hide data.
    #[error(
        "track `{}` at t = {t} s: a depth is given for a live track, which the filter does \
         not fuse (its measurement model is the image; give a depth only at a track's \
         first observation, or replay with a plain scheme, which re-anchors it)",
        quote(.id), t = ShortNumber(*t))]
    DepthNotFused {
        /// The track's label.
        id: String,
        /// The observation's time, s.
        t: f64,
    },
    /// An observation's value is not a finite number, or a depth not positive.
    #[error("track `{}` at t = {t} s: {what} = {value} {requirement}", quote(.id), t = ShortNumber(*t),
        value = ShortNumber(*value))]
    BadObservation {
        /// The track's label.
        id: String,
        /// The observation's time, s.
        t: f64,
        /// Which value (`X`, `Y`, `z`).
        what: &'static str,
        /// The value.
        value: f64,
        /// What it must be.
        requirement: &'static str,
        /// The observation's index in the image.
        index: usize,
    },
    /// One image names a track twice.
    #[error(
        "track `{}` is observed twice in the image at t = {t} s (observations {} and {})",
        quote(.id), .first + 1, .index + 1, t = ShortNumber(*t))]
    DuplicateTrack {
        /// The track's label.
        id: String,
        /// The image's time, s.
        t: f64,
        /// The index in the image of its first observation.
        first: usize,
        /// The index in the image of the observation that repeats it.
        index: usize,
    },
    /// More live tracks than the capacity reserved.
    #[error(
        "{live} live tracks would exceed the capacity of {capacity} reserved \
         (StreamConfig::capacity)"
    )]
    Capacity {
        /// The tracks that would be live.
        live: usize,
        /// The capacity.
        capacity: usize,
        /// The index in the image of the first observation over the capacity, if known.
        index: Option<usize>,
    },
    /// An image's exposure instants do not match its observations one to one.
    #[error(
        "the image at t = {t} s has {observations} observations but {exposures} exposure \
         instants (one per observation)", t = ShortNumber(*t))]
    ExposureCount {
        /// The image's time, s.
        t: f64,
        /// Its observations.
        observations: usize,
        /// The exposure instants given.
        exposures: usize,
    },
    /// An observation exposed before the oldest estimate the history keeps: its motion to
    /// the image's time is not known.
    #[error(
        "track `{}`: exposed at t = {at} s, before the oldest estimate kept (t = {oldest} s) \
         of the image at t = {t} s: the history must reach back over the image's readout",
        quote(.id), at = ShortNumber(*at), oldest = ShortNumber(*oldest), t = ShortNumber(*t))]
    ExposureBeyondHistory {
        /// The track's label.
        id: String,
        /// The image's time, s.
        t: f64,
        /// The observation's exposure instant, s.
        at: f64,
        /// The oldest estimate kept, s.
        oldest: f64,
        /// The observation's index in the image.
        index: usize,
    },
    /// An invalid setting.
    #[error("{what} = {value} {requirement}", value = ShortNumber(*value))]
    InvalidSetting {
        /// The setting.
        what: &'static str,
        /// Its value.
        value: f64,
        /// What it must be.
        requirement: &'static str,
    },
    /// Integrating the inputs held since the last input event up to the next event (an
    /// image, inputs, an advance) failed: the held inputs are the likely cause, not the
    /// event.
    #[error("integrating the inputs held since t = {from} s up to t = {to} s: {source}")]
    Integration {
        /// The time of the estimate the integration started from, s.
        from: f64,
        /// The event's time, s.
        to: f64,
        /// What failed.
        source: Box<StreamError>,
    },
    /// The robot, the scheme or a reconstructed point failed (a point crossing `z = 0`).
    #[error(transparent)]
    Core(#[from] CoreError),
    /// The filter failed (an invalid noise model or setting, a singular innovation
    /// covariance).
    #[error(transparent)]
    Filter(#[from] FilterError),
}

impl StreamError {
    /// The index in the image of the observation an image's refusal is about, if it names
    /// one (to cite the observation's own line of a file).
    pub fn observation(&self) -> Option<usize> {
        match self {
            StreamError::NoDepth { index, .. }
            | StreamError::Reborn { index, .. }
            | StreamError::BadObservation { index, .. }
            | StreamError::DuplicateTrack { index, .. }
            | StreamError::ExposureBeyondHistory { index, .. } => Some(*index),
            StreamError::Capacity { index, .. } => *index,
            _ => None,
        }
    }

    /// The label of the track an image's refusal is about, if it names one.
    pub fn track(&self) -> Option<&str> {
        match self {
            StreamError::NoDepth { id, .. }
            | StreamError::Reborn { id, .. }
            | StreamError::NoBirthDepth { id, .. }
            | StreamError::DepthNotFused { id, .. }
            | StreamError::BadObservation { id, .. }
            | StreamError::DuplicateTrack { id, .. }
            | StreamError::ExposureBeyondHistory { id, .. } => Some(id),
            _ => None,
        }
    }
}
