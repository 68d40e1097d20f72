//! One stream replay in progress: INPUTS.csv row by row, every image that reached the
//! controller by a row fused before the row's inputs are applied.

use super::read::{Image, Images, InputColumns, Table, input_columns, problem};
use super::write::{Associations, Estimates};
use super::{
    StreamOptions, StreamSummary, correction_at_centroid, image_error, reserved_bytes,
    stream_error, stream_estimator,
};
use crate::pixels::RawImage;
use crate::{LogProblem, ReplayError, ReplayOverrides, ReplaySetup};
use std::io::{Read, Write};
use vislink_registry::memory::{DEFAULT_LIMIT, StreamBudget};
use vislink_stream::{Observation, StreamError, StreamEstimator, TrackEventKind};

/// The files of a stream replay: the two readers and the outputs, each with its name for
/// messages.
pub(super) struct Files<'a, 'w, R1, R2, W> {
    pub(super) inputs: (R1, &'a str),
    pub(super) tracks: (R2, &'a str),
    pub(super) out: (W, &'a str),
    pub(super) associations: Option<(&'w mut dyn Write, &'a str)>,
}

/// A stream replay between two INPUTS.csv rows.
pub(super) struct Run<'a, 'w, R1: Read, R2: Read, W: Write> {
    setup: &'a ReplaySetup,
    overrides: &'a ReplayOverrides,
    options: StreamOptions,
    stream: StreamEstimator,
    inputs: Table<R1>,
    columns: InputColumns,
    images: Images<R2>,
    est: Estimates<W>,
    associations: Option<Associations<'w>>,
    summary: StreamSummary,
    /// The current INPUTS.csv row's inputs and logged configuration entries.
    values: Vec<f64>,
    logged: Vec<(usize, f64)>,
    /// The image being fused (its buffers reused).
    image: Image,
    budget: StreamBudget,
    /// The INPUTS.csv line whose inputs the estimator holds (0 before the first).
    held: u64,
    /// The previous INPUTS.csv row's time.
    previous: Option<f64>,
    /// The raw image, for a rolling shutter's rows.
    raw: RawImage,
    /// The exposure instants of the image being fused (a rolling shutter).
    exposures: Vec<f64>,
}

/// With a rolling shutter (`[camera] readout`), the instant each observation of `image` was
/// exposed at on the inputs' clock into `exposures` — `t + time_offset + (v/height − 1/2) ·
/// readout`, `v` its raw row clamped to the image, and not before the replay's `start` (the
/// motion before the first inputs is unknown) — and the instant the image is whole, its
/// readout's end; `None` for a global shutter. A point the lens gives no raw row is refused
/// at its line.
fn exposures(
    setup: &ReplaySetup,
    raw: &RawImage,
    image: &Image,
    start: f64,
    exposures: &mut Vec<f64>,
) -> Result<Option<f64>, (u64, LogProblem)> {
    let readout = setup.readout;
    let Some(height) = setup.image_height().filter(|_| readout > 0.0) else {
        return Ok(None);
    };
    let centre = image.t + setup.time_offset;
    exposures.clear();
    for (k, &(x, y, _)) in image.values.iter().enumerate() {
        let Some((_, v)) = raw.to_raw(x, y) else {
            let line = image.lines.get(k).copied().unwrap_or(image.line);
            return Err((line, LogProblem::NoRawRow { x, y }));
        };
        let row = v.clamp(0.0, height) / height - 0.5;
        exposures.push((centre + row * readout).max(start));
    }
    Ok(Some((centre + readout / 2.0).max(start)))
}

/// The memory budget of a replay of `stream` under the overrides' limit: the reservation
/// of the estimator's capacity, and the stream estimator's own estimate at the live tracks,
/// the setup's robot, history and scheme, and the rates of the events seen.
fn budget(
    setup: &ReplaySetup,
    overrides: &ReplayOverrides,
    stream: &StreamEstimator,
) -> StreamBudget {
    let filtered = stream.covariance().is_some();
    let k = setup.robot.kinematics.as_ref();
    let sizes = (k.input_dim(), k.configuration_dim());
    let history = setup.history;
    let reserved = reserved_bytes(setup, filtered)(stream.config().capacity);
    StreamBudget::new(
        overrides.memory_limit.unwrap_or(DEFAULT_LIMIT),
        history,
        Box::new(move |tracks, input_hz, image_hz| {
            let estimate =
                StreamEstimator::memory_bytes(tracks, sizes, history, input_hz, image_hz, filtered);
            estimate.saturating_add(reserved)
        }),
    )
}

impl<'a, 'w, R1: Read, R2: Read, W: Write> Run<'a, 'w, R1, R2, W> {
    /// The estimator of `setup`, both files' headers read and checked, the outputs'
    /// headers written.
    pub(super) fn open(
        setup: &'a ReplaySetup,
        overrides: &'a ReplayOverrides,
        options: StreamOptions,
        files: Files<'a, 'w, R1, R2, W>,
    ) -> Result<Self, ReplayError> {
        let (stream, scheme_name, substeps) = stream_estimator(setup, overrides)?;
        let filtered = stream.covariance().is_some();
        let associations = files
            .associations
            .map(|(out, name)| Associations::new(out, name, filtered))
            .transpose()?;
        let inputs = Table::open(files.inputs.0, files.inputs.1)?;
        let columns = input_columns(&inputs, setup)?;
        let images = Images::new(Table::open(files.tracks.0, files.tracks.1)?, setup)?;
        let raw = images.columns.raw.clone();
        let est = Estimates::new(files.out.0, files.out.1, raw, filtered)?;
        let budget = budget(setup, overrides, &stream);
        Ok(Run {
            budget,
            setup,
            overrides,
            options,
            stream,
            values: vec![0.0; columns.inputs.len()],
            logged: Vec::with_capacity(columns.logged.len()),
            inputs,
            columns,
            images,
            est,
            associations,
            summary: StreamSummary::empty(scheme_name, substeps),
            image: Image {
                t: 0.0,
                arrival: 0.0,
                line: 0,
                ids: Vec::new(),
                values: Vec::new(),
                lines: Vec::new(),
            },
            held: 0,
            previous: None,
            raw: setup.raw_image(),
            exposures: Vec::new(),
        })
    }

    /// Reads the next INPUTS.csv row; `false` at the end.
    pub(super) fn next_input_row(&mut self) -> Result<bool, ReplayError> {
        self.inputs.next()
    }

    /// The current INPUTS.csv row's time, inputs and logged entries, checked: times
    /// increasing, every cell a number.
    fn read_input_row(&mut self) -> Result<f64, ReplayError> {
        let (inputs, columns) = (&self.inputs, &self.columns);
        let t = inputs.number(columns.t)?;
        if let Some(before) = self.previous
            && t <= before
        {
            return Err(inputs.error(
                Some(columns.t),
                LogProblem::TimeNotIncreasing {
                    t,
                    previous: before,
                },
            ));
        }
        for (v, &j) in self.values.iter_mut().zip(&columns.inputs) {
            *v = inputs.number(j)?;
        }
        self.logged.clear();
        for &(j, i) in &columns.logged {
            self.logged.push((i, inputs.number(j)?));
        }
        Ok(t)
    }

    /// Starts the estimator at the first row's time `t`, in the setup's start configuration
    /// with the row's logged entries.
    fn start(&mut self, t: f64) -> Result<(), ReplayError> {
        let k = self.setup.robot.kinematics.as_ref();
        let mut q = self.setup.robot.start.clone();
        for &(i, v) in &self.logged {
            q[i] = v;
        }
        k.check_configuration(&q).map_err(|e| {
            self.inputs.error(
                None,
                LogProblem::Refused {
                    message: e.to_string(),
                    error: e,
                },
            )
        })?;
        self.stream
            .start(t, &q)
            .map_err(|e| stream_error(&self.inputs.name, self.inputs.line, e))?;
        self.summary.t_first = t;
        Ok(())
    }

    /// Replays the current INPUTS.csv row: the images that reached the controller by its
    /// time, then its inputs, held to the next row; its estimates written.
    pub(super) fn replay_input_row(&mut self) -> Result<(), ReplayError> {
        let t = self.read_input_row()?;
        let line = self.inputs.line;
        if self.previous.is_none() {
            self.start(t)?;
        }
        // Every image that reached the controller by this row, in arrival order.
        while self.images.next_until(t, &mut self.image)? {
            self.fuse_image()?;
        }
        self.budget.input(t);
        let held = self.held;
        let name = &self.inputs.name;
        self.stream
            .input(t, &self.values, &self.logged)
            .map_err(|e| match e {
                StreamError::Integration { .. } if held > 0 => stream_error(name, held, e),
                e => stream_error(name, line, e),
            })?;
        self.held = line;
        let summary = &mut self.summary;
        summary.max_live = summary.max_live.max(self.stream.tracks().len());
        self.est.write(t, &self.stream, self.previous)?;
        self.previous = Some(t);
        summary.input_rows += 1;
        if let Some(progress) = &self.overrides.progress {
            progress.add(1);
        }
        summary.t_last = t;
        Ok(())
    }

    /// Fuses the image just read, checked against the memory budget first; its track
    /// events counted (or refused, strict), its associations written.
    fn fuse_image(&mut self) -> Result<(), ReplayError> {
        let (image, stream, summary) = (&self.image, &mut self.stream, &mut self.summary);
        summary.images += 1;
        // The filter fuses the image positions of its live tracks, not their depths: an
        // RGB-D tracker's depth of a live track is left out rather than refused.
        let filtered = stream.covariance().is_some();
        let obs: Vec<Observation<'_>> = image
            .ids
            .iter()
            .zip(&image.values)
            .map(|(id, &(x, y, z))| {
                let z = z.filter(|_| !(filtered && stream.track(id).is_some()));
                Observation { id, x, y, z }
            })
            .collect();
        let unlabelled = image.ids.iter().filter(|id| id.is_empty()).count();
        summary.observations += (obs.len() - unlabelled) as u64;
        summary.unlabelled += unlabelled as u64;
        let born = obs
            .iter()
            .filter(|o| !o.id.is_empty() && stream.track(o.id).is_none())
            .count();
        let tracks_file = &self.images.table.name;
        self.budget
            .check_image(image.t, stream.tracks().len() + born)
            .map_err(|source| ReplayError::Memory {
                file: tracks_file.clone(),
                line: image.line,
                source: Box::new(source),
            })?;
        let start = summary.t_first;
        let exposed = exposures(self.setup, &self.raw, image, start, &mut self.exposures)
            .map_err(|(line, p)| problem(tracks_file, line, None, p))?;
        let report = match exposed {
            Some(whole) => stream.image_exposed(whole, &obs, &self.exposures),
            None => stream.image(image.t + self.setup.time_offset, &obs),
        }
        .map_err(|e| image_error(tracks_file, image, (&self.inputs.name, self.held), e))?;
        for event in stream.track_events() {
            let line = image.lines.get(event.index).copied().unwrap_or(image.line);
            if self.options.strict {
                return Err(stream_error(tracks_file, line, event.error(image.t)));
            }
            let first = match event.kind {
                TrackEventKind::WaitsForDepth => &mut summary.first_waiting_line,
                TrackEventKind::Reborn => &mut summary.first_reborn_line,
            };
            first.get_or_insert(line);
        }
        if unlabelled > 0 && !report.too_old {
            let a = stream.last_association();
            if let Some(c) = a.correction {
                let shift = correction_at_centroid(&c, &obs);
                summary.largest_correction_px = summary.largest_correction_px.max(shift);
            }
            if let Some(out) = self.associations.as_mut() {
                out.write(image, a)?;
            }
        }
        Ok(())
    }

    /// After the last INPUTS.csv row: the images arriving later counted, the outputs
    /// flushed, the estimator's counters in the summary.
    pub(super) fn finish(mut self) -> Result<StreamSummary, ReplayError> {
        if self.summary.input_rows == 0 {
            let line = self.inputs.line + 1;
            return Err(problem(&self.inputs.name, line, None, LogProblem::NoRows));
        }
        while self.images.next_until(f64::INFINITY, &mut self.image)? {
            self.summary.after_end += 1;
        }
        self.est.csv.flush().map_err(|e| ReplayError::Output {
            file: self.est.name.clone(),
            message: e.to_string(),
        })?;
        if let Some(a) = self.associations.as_mut() {
            a.csv.flush().map_err(|e| ReplayError::Output {
                file: a.name.clone(),
                message: e.to_string(),
            })?;
        }
        let counters = self.stream.counters();
        let summary = &mut self.summary;
        summary.births = counters.births;
        summary.deaths = counters.deaths;
        summary.late_images = counters.late_images;
        summary.too_old_images = counters.too_old_images;
        summary.associated = counters.associated;
        summary.unassigned = counters.unassigned;
        summary.flagged = counters.flagged;
        summary.waiting = counters.waiting;
        summary.reborn = counters.reborn;
        summary.retired = counters.retired;
        summary.estimate_rows = self.est.rows;
        Ok(self.summary)
    }
}
