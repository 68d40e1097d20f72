//! The stream replay: the robot's inputs (INPUTS.csv) and the image observations
//! (TRACKS.csv) as two files, as they come out of a recording (architecture, "Logs as
//! streams"), fed to a [`StreamEstimator`] in the order a live loop would have received them.

mod read;
mod run;
mod tracks_table;
mod write;

pub use tracks_table::{TracksTable, read_tracks, write_tracks};

use crate::{LogProblem, ReplayError, ReplayOverrides, ReplaySetup};
use read::{Image, problem};
use std::fs::File;
use std::io::{Read, Write};
use std::path::Path;
use vislink_core::text::quote;
use vislink_io::Input;
use vislink_registry::noise;
use vislink_stream::{Observation, StreamConfig, StreamError, StreamEstimator, StreamFilter};

/// What a stream replay did.
#[derive(Debug, Clone, PartialEq)]
pub struct StreamSummary {
    /// INPUTS.csv rows replayed (EST.csv has one row per live track at each).
    pub input_rows: u64,
    /// Images fed (groups of TRACKS.csv rows of one exposure time).
    pub images: u64,
    /// Labelled observations fed.
    pub observations: u64,
    /// Tracks born.
    pub births: u64,
    /// Tracks that died (reconstructed out of the image).
    pub deaths: u64,
    /// Late images fused at their exposure time (TRACKS.csv with `arrival`).
    pub late_images: u64,
    /// Images older than the history, skipped.
    pub too_old_images: u64,
    /// Unlabelled detections (an empty `id`), given to live tracks by re-acquisition or
    /// left unassigned.
    pub unlabelled: u64,
    /// Unlabelled detections given to a live track.
    pub associated: u64,
    /// Unlabelled detections left unassigned (clutter), not fused.
    pub unassigned: u64,
    /// With the filter: observations flagged by the fault test, not fused.
    pub flagged: u64,
    /// Observations of tracks waiting for a depth to be born (plain schemes), not fused.
    pub waiting: u64,
    /// The TRACKS.csv line of the first observation that waited, if any.
    pub first_waiting_line: Option<u64>,
    /// Tracks born again: labels seen after their earlier track ended.
    pub reborn: u64,
    /// The TRACKS.csv line of the first label born again, if any.
    pub first_reborn_line: Option<u64>,
    /// Tracks retired after their misses (`[tracks] max_missed`, `max_missed_s`).
    pub retired: u64,
    /// The largest common image motion that re-acquisition corrected, pixels: the shift of
    /// the correction at the centroid of the image's unlabelled detections.
    pub largest_correction_px: f64,
    /// Images that arrive after the last INPUTS row, not fused.
    pub after_end: u64,
    /// The most tracks live at once.
    pub max_live: usize,
    /// EST.csv rows written.
    pub estimate_rows: u64,
    /// The scheme.
    pub scheme: String,
    /// Sub-steps per stretch between events.
    pub substeps: usize,
    /// The first and last INPUTS times, s.
    pub t_first: f64,
    /// The last INPUTS time, s.
    pub t_last: f64,
}

impl StreamSummary {
    /// Nothing replayed yet, with `scheme` and its sub-steps.
    fn empty(scheme: String, substeps: usize) -> Self {
        StreamSummary {
            input_rows: 0,
            images: 0,
            observations: 0,
            births: 0,
            deaths: 0,
            late_images: 0,
            too_old_images: 0,
            unlabelled: 0,
            associated: 0,
            unassigned: 0,
            flagged: 0,
            waiting: 0,
            first_waiting_line: None,
            reborn: 0,
            first_reborn_line: None,
            retired: 0,
            largest_correction_px: 0.0,
            after_end: 0,
            max_live: 0,
            estimate_rows: 0,
            scheme,
            substeps,
            t_first: 0.0,
            t_last: 0.0,
        }
    }
}

/// The stream estimator of `setup` with the overrides' scheme and sub-steps (with the filter
/// for `ekf`, `ekf:<scheme>`, from the setup's `[noise]`), as the stream replay builds it;
/// with the scheme's name and the sub-steps.
///
/// # Errors
/// No scheme, an unknown one, a filter without a `[noise]` table, sub-steps out of range,
/// placed where the setting came from.
pub fn stream_estimator(
    setup: &ReplaySetup,
    overrides: &ReplayOverrides,
) -> Result<(StreamEstimator, String, usize), ReplayError> {
    let (scheme_name, origin) = crate::scheme_of(setup, overrides)?;
    let substeps = crate::substeps_of(setup, overrides)?;
    let predictor = noise::predictor(&scheme_name);
    let filter = match (predictor, &setup.noise) {
        (None, _) => None,
        (Some(_), None) => {
            return Err(ReplayError::StreamSetting {
                origin,
                message: format!(
                    "scheme `{}` is a filter and needs a [noise] table (at least \
                     `features_px`, the image noise in px)",
                    quote(&scheme_name)
                ),
            });
        }
        (Some(_), Some(n)) => Some(StreamFilter {
            noise: n.model,
            ekf: n.filter_config(substeps, setup.twist_mode),
            birth_depth: setup.birth_depth,
        }),
    };
    let integrator = setup
        .registry
        .scheme(predictor.unwrap_or(&scheme_name))
        .map_err(|e| ReplayError::Scheme {
            origin: origin.clone(),
            source: Box::new(e),
        })?;
    let limit = overrides
        .memory_limit
        .unwrap_or(vislink_registry::memory::DEFAULT_LIMIT);
    let reserve = reserved_bytes(setup, filter.is_some());
    let config = StreamConfig {
        substeps,
        twist_mode: setup.twist_mode,
        history: setup.history,
        capacity: capacity_under(limit, reserve),
        association: setup.association,
        max_missed: setup.tracks.max_missed,
        max_missed_s: setup.tracks.max_missed_s,
        view_margin_px: setup.tracks.margin_px,
    };
    let stream = match filter {
        None => StreamEstimator::new(
            setup.camera,
            setup.view(),
            setup.robot.kinematics.clone(),
            integrator,
            config,
        ),
        Some(filter) => StreamEstimator::with_filter(
            setup.camera,
            setup.view(),
            setup.robot.kinematics.clone(),
            integrator,
            config,
            filter,
        ),
    }
    .map_err(|e| ReplayError::StreamSetting {
        origin: origin.clone(),
        message: e.to_string(),
    })?;

    Ok((stream, scheme_name, substeps))
}

/// The most tracks reserved by a stream replay: state buffers for this many live tracks
/// are allocated at the start (fewer under a memory limit too small for them,
/// [`capacity_under`]); more are refused with the row that would exceed it.
pub const STREAM_CAPACITY: usize = 100_000;

/// The heap a stream estimator of `setup` (with the filter if `filtered`) reserves for a
/// capacity of `n` tracks: its own estimate at `n` tracks with no event in its history
/// ([`StreamEstimator::memory_bytes`]).
pub(crate) fn reserved_bytes(setup: &ReplaySetup, filtered: bool) -> impl Fn(usize) -> u64 {
    let k = setup.robot.kinematics.as_ref();
    let sizes = (k.input_dim(), k.configuration_dim());
    let history = setup.history;
    move |n| StreamEstimator::memory_bytes(n, sizes, history, 0.0, 0.0, filtered)
}

/// The capacity of a stream replay under the memory limit `limit`: [`STREAM_CAPACITY`], or
/// the largest below it whose reservation (`reserve(n)`, bytes) takes at most a quarter of
/// what the limit leaves beside
/// [`STREAM_BASE_BYTES`](vislink_registry::memory::STREAM_BASE_BYTES) (the rest for the live
/// tracks and the history's entries), and at least one track.
pub fn capacity_under(limit: u64, reserve: impl Fn(usize) -> u64) -> usize {
    let room = limit.saturating_sub(vislink_registry::memory::STREAM_BASE_BYTES) / 4;
    if reserve(STREAM_CAPACITY) <= room {
        return STREAM_CAPACITY;
    }
    // The reservation grows with the tracks: the largest n with reserve(n) <= room.
    let (mut fits, mut over) = (0, STREAM_CAPACITY);
    while over - fits > 1 {
        let mid = fits + (over - fits) / 2;
        if reserve(mid) <= room {
            fits = mid;
        } else {
            over = mid;
        }
    }
    fits.max(1)
}

/// How a stream replay treats a tracker's normal output.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct StreamOptions {
    /// Refuse, at its TRACKS.csv line, the first observation of a track born without a
    /// depth (plain schemes) or of a label whose earlier track ended; otherwise the birth
    /// waits for a depth, the label is born again, and both are counted.
    pub strict: bool,
}

/// [`replay_stream_files_with`] with the default options (not strict).
///
/// # Errors
/// As [`replay_stream_files_with`].
pub fn replay_stream_files(
    registry: &vislink_registry::Registry,
    setup_path: &Path,
    inputs: &Path,
    tracks: &Path,
    outputs: (&Path, Option<&Path>),
    overrides: &ReplayOverrides,
) -> Result<StreamSummary, ReplayError> {
    replay_stream_files_with(
        registry,
        setup_path,
        inputs,
        tracks,
        outputs,
        overrides,
        StreamOptions::default(),
    )
}

/// Replays `inputs` (INPUTS.csv) and `tracks` (TRACKS.csv) with the setup at `setup_path`,
/// writing the long-form estimates to `out` (EST.csv: `t,id,X,Y,Z,measured,associated`, or
/// `t,id,u,v,z,measured,associated` for raw pixels): one row per live track at every INPUTS
/// row; with `associations`, the association of every unlabelled detection there
/// (`line,t,track,distance_px,correction_px`). The outputs appear only complete: each is
/// written aside and renamed at the end, and removed on an error.
///
/// # Errors
/// The setup's; a file that cannot be read; an invalid row of either file (file, line,
/// column); a filter scheme without a `[noise]` table; the estimator's refusal of an
/// observation (a repeated label, a depth for a live track with the filter; with
/// `options.strict`, a track born without depth for a plain scheme or a label born again)
/// at its own TRACKS.csv line; a failed integration at the INPUTS.csv line whose inputs
/// were held.
pub fn replay_stream_files_with(
    registry: &vislink_registry::Registry,
    setup_path: &Path,
    inputs: &Path,
    tracks: &Path,
    (out, associations): (&Path, Option<&Path>),
    overrides: &ReplayOverrides,
    options: StreamOptions,
) -> Result<StreamSummary, ReplayError> {
    let setup = ReplaySetup::from_file_with(setup_path, registry)?;
    let open = |path: &Path, action| {
        File::open(path).map_err(|source| ReplayError::Io {
            path: path.display().to_string(),
            action,
            source,
        })
    };
    let (inputs_file, tracks_file) = (
        open(inputs, "open the inputs")?,
        open(tracks, "open the tracks")?,
    );
    let guarded = [
        Input::new(setup_path, "setup"),
        Input::new(inputs, "inputs"),
        Input::new(tracks, "tracks"),
    ];
    // Both outputs opened before anything is written, never one file, committed together.
    let mut outputs = vislink_io::Outputs::new();
    let est = outputs.add(out, "estimates", &guarded)?;
    let audit = match associations {
        Some(path) => Some((
            outputs.add(path, "associations", &guarded)?,
            path.display().to_string(),
        )),
        None => None,
    };
    let (output, audit) = match &audit {
        Some((a, name)) => {
            let (o, a) = outputs.pair(est, *a);
            (o, Some((a as &mut dyn Write, name.as_str())))
        }
        None => (outputs.get(est), None),
    };
    let summary = replay_streams_with(
        &setup,
        overrides,
        options,
        (inputs_file, &inputs.display().to_string()),
        (tracks_file, &tracks.display().to_string()),
        (output, &out.display().to_string()),
        audit,
    )?;
    outputs.commit()?;
    Ok(summary)
}

/// [`replay_streams_with`] with the default options (not strict).
///
/// # Errors
/// As [`replay_streams_with`].
pub fn replay_streams<R1: Read, R2: Read, W: Write>(
    setup: &ReplaySetup,
    overrides: &ReplayOverrides,
    inputs: (R1, &str),
    tracks: (R2, &str),
    out: (W, &str),
    associations: Option<(&mut dyn Write, &str)>,
) -> Result<StreamSummary, ReplayError> {
    let options = StreamOptions::default();
    replay_streams_with(setup, overrides, options, inputs, tracks, out, associations)
}

/// The streaming core of [`replay_stream_files_with`]: `inputs` and `tracks` are the files'
/// readers with their names for messages; the estimates go to `out`.
///
/// # Errors
/// As [`replay_stream_files_with`]; the output may then be partial (the file version
/// removes it).
pub fn replay_streams_with<R1: Read, R2: Read, W: Write>(
    setup: &ReplaySetup,
    overrides: &ReplayOverrides,
    options: StreamOptions,
    inputs: (R1, &str),
    tracks: (R2, &str),
    out: (W, &str),
    associations: Option<(&mut dyn Write, &str)>,
) -> Result<StreamSummary, ReplayError> {
    let files = run::Files {
        inputs,
        tracks,
        out,
        associations,
    };
    let mut run = run::Run::open(setup, overrides, options, files)?;
    while run.next_input_row()? {
        run.replay_input_row()?;
    }
    run.finish()
}

/// The shift of correction `c` at the centroid of the unlabelled detections of `obs`.
fn correction_at_centroid(c: &vislink_stream::Correction, obs: &[Observation<'_>]) -> f64 {
    let detections = obs.iter().filter(|o| o.id.is_empty());
    let (n, x, y) = detections.fold((0.0, 0.0, 0.0), |(n, x, y), o| (n + 1.0, x + o.x, y + o.y));
    if n == 0.0 {
        return 0.0;
    }
    c.shift((x / n, y / n))
}

/// The estimator's refusal of `image` at the line of the observation it names (its own row),
/// else at the image's first row; a failed integration up to the image at the INPUTS.csv
/// line `inputs` whose inputs were held.
fn image_error(file: &str, image: &Image, inputs: (&str, u64), e: StreamError) -> ReplayError {
    if let StreamError::Integration { .. } = e
        && inputs.1 > 0
    {
        return stream_error(inputs.0, inputs.1, e);
    }
    let index = e.observation().or_else(|| {
        let id = e.track()?;
        image.ids.iter().position(|i| i == id)
    });
    let line = index
        .and_then(|k| image.lines.get(k).copied())
        .unwrap_or(image.line);
    stream_error(file, line, e)
}

/// The stream estimator's refusal at a line of a file.
fn stream_error(file: &str, line: u64, e: StreamError) -> ReplayError {
    problem(file, line, None, LogProblem::Stream(e))
}
