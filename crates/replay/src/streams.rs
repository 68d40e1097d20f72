//! The stream replay: the robot's inputs (INPUTS.csv) and the image observations
//! (TRACKS.csv) as two files, as they come out of a recording (architecture, "Logs as
//! streams"), fed to a [`StreamEstimator`] in the order a live loop would have received them.

use crate::log::{RawImage, Recent, embedded_newlines, record_line, write_number};
use crate::{Column, LogProblem, ReplayError, ReplayOverrides, ReplaySetup};
use std::fs::File;
use std::io::{Read, Write};
use std::path::Path;
use vislink_core::text::echo;
use vislink_io::{Input, Output};
use vislink_stream::{Observation, StreamConfig, StreamError, StreamEstimator};
use vislink_tools::noise;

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

/// The tracks reserved by a stream replay: a state buffer for this many live tracks is
/// allocated at the start; more are refused with the row that would exceed it.
pub const STREAM_CAPACITY: usize = 100_000;

/// Replays `inputs` (INPUTS.csv) and `tracks` (TRACKS.csv) with the setup at `setup_path`,
/// writing the long-form estimates to `out` (EST.csv: `t,id,X,Y,Z,measured,associated`, or
/// `t,id,u,v,z,measured,associated` for raw pixels): one row per live track at every INPUTS
/// row; with `associations`, the association of every unlabelled detection there
/// (`line,t,track,distance_px,correction_px`). The outputs appear only complete: each is
/// written aside and renamed at the end, and removed on an error.
///
/// # Errors
/// The setup's; a file that cannot be read; an invalid row of either file (file, line,
/// column); a filter scheme (the stream replay runs the plain schemes); the estimator's
/// refusal of an observation (a track born without depth) at its TRACKS.csv line.
pub fn replay_stream_files(
    registry: &vislink_tools::Registry,
    setup_path: &Path,
    inputs: &Path,
    tracks: &Path,
    (out, associations): (&Path, Option<&Path>),
    overrides: &ReplayOverrides,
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
    let mut output = Output::create(out, &guarded)?;
    let mut audit = match associations {
        Some(path) => {
            let mut guarded = guarded.to_vec();
            guarded.push(Input::new(out, "estimates"));
            Some((Output::create(path, &guarded)?, path.display().to_string()))
        }
        None => None,
    };
    let summary = replay_streams(
        &setup,
        overrides,
        (inputs_file, &inputs.display().to_string()),
        (tracks_file, &tracks.display().to_string()),
        (&mut output, &out.display().to_string()),
        audit
            .as_mut()
            .map(|(o, name)| (o as &mut dyn Write, name.as_str())),
    )?;
    output.commit()?;
    if let Some((audit, _)) = audit {
        audit.commit()?;
    }
    Ok(summary)
}

/// A CSV file read row by row, with its lines for messages.
struct Table<R: Read> {
    name: String,
    reader: csv::Reader<Recent<R>>,
    header: csv::StringRecord,
    record: csv::StringRecord,
    line: u64,
}

impl<R: Read> Table<R> {
    fn open(source: R, name: &str) -> Result<Self, ReplayError> {
        let mut reader = csv::ReaderBuilder::new()
            .has_headers(true)
            .buffer_capacity(crate::log::CSV_BUFFER)
            .from_reader(Recent::new(source));
        let header = reader
            .headers()
            .cloned()
            .map_err(|e| crate::read_failed(&reader, &e, name, None))?;
        reader.get_mut().set_max_cells(header.len());
        let line = record_line(&reader, embedded_newlines(&header));
        if header.is_empty() || (header.len() == 1 && header[0].trim().is_empty()) {
            return Err(problem(name, line, None, LogProblem::NoHeader));
        }
        Ok(Table {
            name: name.to_string(),
            reader,
            header,
            record: csv::StringRecord::new(),
            line,
        })
    }

    /// The next row, or `false` at the end.
    fn next(&mut self) -> Result<bool, ReplayError> {
        let more = self
            .reader
            .read_record(&mut self.record)
            .map_err(|e| crate::read_failed(&self.reader, &e, &self.name, Some(&self.header)))?;
        if more {
            self.line = record_line(&self.reader, embedded_newlines(&self.record));
        }
        Ok(more)
    }

    /// The 0-based index of column `name`, if the header has it.
    fn column(&self, name: &str) -> Option<usize> {
        self.header.iter().position(|h| h.trim() == name)
    }

    fn column_at(&self, j: usize) -> Column {
        Column {
            index: j + 1,
            name: self.header.get(j).unwrap_or("").trim().to_string(),
        }
    }

    fn error(&self, j: Option<usize>, p: LogProblem) -> ReplayError {
        problem(&self.name, self.line, j.map(|j| self.column_at(j)), p)
    }

    /// The number in column `j` of the current row (required).
    fn number(&self, j: usize) -> Result<f64, ReplayError> {
        self.optional(j)?
            .ok_or_else(|| self.error(Some(j), LogProblem::EmptyCell))
    }

    /// The number in column `j` of the current row, if not empty.
    fn optional(&self, j: usize) -> Result<Option<f64>, ReplayError> {
        let cell = self.record.get(j).unwrap_or("").trim();
        if cell.is_empty() {
            return Ok(None);
        }
        match cell.parse::<f64>() {
            Ok(v) if v.is_finite() => Ok(Some(v)),
            Ok(v) => Err(self.error(Some(j), LogProblem::NonFinite(v))),
            Err(_) => Err(self.error(Some(j), LogProblem::NotANumber(cell.to_string()))),
        }
    }

    /// Refuses any column not in `known`, naming the expected ones.
    fn only(&self, known: &[String]) -> Result<(), ReplayError> {
        let mut seen = std::collections::HashMap::new();
        for (j, name) in self.header.iter().map(str::trim).enumerate() {
            if let Some(first) = seen.insert(name, j + 1) {
                return Err(self.error(Some(j), LogProblem::DuplicateColumn { first }));
            }
            if !known.iter().any(|k| k == name) {
                return Err(self.error(
                    Some(j),
                    LogProblem::UnknownColumn {
                        expected: known[1..].join(", "),
                    },
                ));
            }
        }
        Ok(())
    }
}

fn problem(file: &str, line: u64, column: Option<Column>, p: LogProblem) -> ReplayError {
    ReplayError::Log {
        file: file.to_string(),
        line,
        column,
        problem: Box::new(p),
    }
}

/// INPUTS.csv's columns: `t`, the robot's inputs, its logged configuration entries.
struct InputColumns {
    t: usize,
    inputs: Vec<usize>,
    /// `(column, configuration index)`.
    logged: Vec<(usize, usize)>,
}

/// TRACKS.csv's columns.
struct TrackColumns {
    t: usize,
    id: usize,
    x: usize,
    y: usize,
    z: Option<usize>,
    arrival: Option<usize>,
    /// The raw image, for `u, v` columns.
    raw: Option<RawImage>,
}

/// One image: the observations of one exposure time, in file order.
struct Image {
    t: f64,
    arrival: f64,
    /// The TRACKS.csv line of its first row.
    line: u64,
    /// Every row's label (empty for an unlabelled detection), values and line.
    ids: Vec<String>,
    values: Vec<(f64, f64, Option<f64>)>,
    lines: Vec<u64>,
}

/// Reads TRACKS.csv image by image.
struct Images<R: Read> {
    table: Table<R>,
    columns: TrackColumns,
    /// The first row of the next image, read ahead.
    pending: Option<Row>,
    done: bool,
    last: Option<(f64, f64)>,
}

/// One TRACKS.csv row.
struct Row {
    t: f64,
    arrival: f64,
    line: u64,
    id: String,
    value: (f64, f64, Option<f64>),
}

impl<R: Read> Images<R> {
    fn new(table: Table<R>, setup: &ReplaySetup) -> Result<Self, ReplayError> {
        let has = |n: &str| table.column(n);
        let (x, y, raw) = match (has("X"), has("Y"), has("u"), has("v")) {
            (Some(x), Some(y), None, None) => (x, y, None),
            (None, None, Some(u), Some(v)) => (u, v, Some(setup.raw_image())),
            (Some(_), _, Some(j), _) | (Some(_), _, _, Some(j)) | (_, Some(_), Some(j), _) => {
                return Err(table.error(
                    Some(j),
                    LogProblem::MixedPixelColumns {
                        raw: table.column_at(j).name,
                        state: "X".into(),
                    },
                ));
            }
            (_, _, Some(_), None) => {
                return Err(table.error(None, LogProblem::MissingColumn("v".into())));
            }
            (_, _, None, Some(_)) => {
                return Err(table.error(None, LogProblem::MissingColumn("u".into())));
            }
            (None, _, None, None) => {
                return Err(table.error(None, LogProblem::MissingColumn("X (or u)".into())));
            }
            (Some(_), None, None, None) => {
                return Err(table.error(None, LogProblem::MissingColumn("Y".into())));
            }
        };
        let t = has("t").ok_or_else(|| table.error(None, LogProblem::MissingColumn("t".into())))?;
        let id =
            has("id").ok_or_else(|| table.error(None, LogProblem::MissingColumn("id".into())))?;
        let (depth, depth_name) = if raw.is_some() {
            (has("z"), "z")
        } else {
            (has("Z"), "Z")
        };
        let arrival = has("arrival");
        let mut known: Vec<String> = ["t", "id"].map(String::from).to_vec();
        known.extend(
            if raw.is_some() {
                ["u", "v"]
            } else {
                ["X", "Y"]
            }
            .map(String::from),
        );
        known.push(depth_name.into());
        known.push("arrival".into());
        table.only(&known)?;
        Ok(Images {
            table,
            columns: TrackColumns {
                t,
                id,
                x,
                y,
                z: depth,
                arrival,
                raw,
            },
            pending: None,
            done: false,
            last: None,
        })
    }

    /// The next row, checked: times in order, the arrival after the exposure, a raw pixel
    /// undistorted.
    fn row(&mut self) -> Result<Option<Row>, ReplayError> {
        if self.done || !self.table.next()? {
            self.done = true;
            return Ok(None);
        }
        let c = &self.columns;
        let table = &self.table;
        let t = table.number(c.t)?;
        let arrival = match c.arrival {
            Some(j) => {
                let a = table.number(j)?;
                if a < t {
                    return Err(
                        table.error(Some(j), LogProblem::ArrivalBeforeExposure { arrival: a, t })
                    );
                }
                a
            }
            None => t,
        };
        if let Some((previous_t, previous_arrival)) = self.last {
            let (what, j, now, before) = match c.arrival {
                Some(j) => ("arrival", j, arrival, previous_arrival),
                None => ("t", c.t, t, previous_t),
            };
            if now < before {
                return Err(table.error(
                    Some(j),
                    LogProblem::TimeBackwards {
                        what,
                        t: now,
                        previous: before,
                    },
                ));
            }
        }
        self.last = Some((t, arrival));
        let id = table.record.get(c.id).unwrap_or("").trim().to_string();
        let (a, b) = (table.number(c.x)?, table.number(c.y)?);
        let z = match c.z {
            Some(j) => table.optional(j)?,
            None => None,
        };
        let (x, y) = match &c.raw {
            Some(image) => image
                .to_state(a, b)
                .map_err(|p| table.error(Some(c.x), p))?,
            None => (a, b),
        };
        Ok(Some(Row {
            t,
            arrival,
            line: table.line,
            id,
            value: (x, y, z),
        }))
    }

    /// The next image whose arrival is at or before `until`, into `image`; `false` if the
    /// next image arrives later or there is none.
    fn next_until(&mut self, until: f64, image: &mut Image) -> Result<bool, ReplayError> {
        if self.pending.is_none() {
            self.pending = self.row()?;
        }
        match &self.pending {
            Some(first) if first.arrival <= until => {}
            _ => return Ok(false),
        }
        image.ids.clear();
        image.values.clear();
        image.lines.clear();
        let mut first = true;
        while let Some(row) = self.pending.take() {
            if !first && row.t != image.t {
                self.pending = Some(row);
                break;
            }
            if first {
                image.t = row.t;
                image.arrival = row.arrival;
                image.line = row.line;
                first = false;
            } else if row.arrival != image.arrival {
                let j = self.columns.arrival;
                return Err(problem(
                    &self.table.name,
                    row.line,
                    j.map(|j| self.table.column_at(j)),
                    LogProblem::ImageArrivalDiffers {
                        t: row.t,
                        first: image.arrival,
                        arrival: row.arrival,
                    },
                ));
            }
            image.ids.push(row.id);
            image.values.push(row.value);
            image.lines.push(row.line);
            self.pending = self.row()?;
        }
        Ok(true)
    }
}

/// The long-form EST.csv.
struct Estimates<W: Write> {
    csv: csv::Writer<W>,
    name: String,
    text: String,
    raw: Option<RawImage>,
    rows: u64,
}

impl<W: Write> Estimates<W> {
    fn new(out: W, name: &str, raw: Option<RawImage>) -> Result<Self, ReplayError> {
        let mut w = Estimates {
            csv: csv::Writer::from_writer(out),
            name: name.to_string(),
            text: String::new(),
            raw,
            rows: 0,
        };
        let header: [&str; 7] = if w.raw.is_some() {
            ["t", "id", "u", "v", "z", "measured", "associated"]
        } else {
            ["t", "id", "X", "Y", "Z", "measured", "associated"]
        };
        w.csv.write_record(header).map_err(|e| w.failed(e))?;
        Ok(w)
    }

    fn failed(&self, e: csv::Error) -> ReplayError {
        ReplayError::Output {
            file: self.name.clone(),
            message: e.to_string(),
        }
    }

    /// One row per live track at `t`; `measured` where the track was observed since
    /// `since` (the previous INPUTS row), `associated` where that observation was an
    /// unlabelled detection given to it.
    fn write(
        &mut self,
        t: f64,
        stream: &StreamEstimator,
        since: Option<f64>,
    ) -> Result<(), ReplayError> {
        let result = (|| {
            for (track, s) in stream.tracks().iter().zip(stream.state().chunks_exact(3)) {
                write_number(&mut self.csv, &mut self.text, t)?;
                self.csv.write_field(track.id())?;
                match &self.raw {
                    None => {
                        write_number(&mut self.csv, &mut self.text, s[0])?;
                        write_number(&mut self.csv, &mut self.text, s[1])?;
                    }
                    Some(image) => match image.to_raw(s[0], s[1]) {
                        Some((u, v)) => {
                            write_number(&mut self.csv, &mut self.text, u)?;
                            write_number(&mut self.csv, &mut self.text, v)?;
                        }
                        None => {
                            self.csv.write_field("")?;
                            self.csv.write_field("")?;
                        }
                    },
                }
                write_number(&mut self.csv, &mut self.text, s[2])?;
                let measured = match since {
                    Some(since) => track.last_seen() > since,
                    None => track.last_seen() == t,
                };
                self.csv.write_field(if measured { "1" } else { "0" })?;
                let associated = measured && track.associated();
                self.csv.write_field(if associated { "1" } else { "0" })?;
                self.csv.write_record(std::iter::empty::<&[u8]>())?;
                self.rows += 1;
            }
            Ok(())
        })();
        result.map_err(|e| self.failed(e))
    }
}

/// The streaming core of [`replay_stream_files`]: `inputs` and `tracks` are the files'
/// readers with their names for messages; the estimates go to `out`.
///
/// # Errors
/// As [`replay_stream_files`]; the output may then be partial (the file version removes it).
pub fn replay_streams<R1: Read, R2: Read, W: Write>(
    setup: &ReplaySetup,
    overrides: &ReplayOverrides,
    inputs: (R1, &str),
    tracks: (R2, &str),
    (out, out_name): (W, &str),
    associations: Option<(&mut dyn Write, &str)>,
) -> Result<StreamSummary, ReplayError> {
    let mut associations = associations
        .map(|(out, name)| Associations::new(out, name))
        .transpose()?;
    let (scheme_name, origin) = crate::scheme_of(setup, overrides)?;
    let substeps = crate::substeps_of(setup, overrides)?;
    if noise::predictor(&scheme_name).is_some() {
        return Err(ReplayError::StreamSetting {
            origin,
            message: format!(
                "the stream replay (--inputs, --tracks) runs the plain schemes; the filter \
                 `{}` replays one-table logs (--log)",
                echo(&scheme_name)
            ),
        });
    }
    let integrator = setup
        .registry
        .scheme(&scheme_name)
        .map_err(|e| ReplayError::Scheme {
            origin: origin.clone(),
            source: Box::new(e),
        })?;
    let config = StreamConfig {
        substeps,
        twist_mode: setup.twist_mode,
        history: setup.history,
        capacity: STREAM_CAPACITY,
        association: setup.association,
    };
    let mut stream = StreamEstimator::new(
        setup.camera,
        setup.view(),
        setup.robot.kinematics.clone(),
        integrator,
        config,
    )
    .map_err(|e| ReplayError::StreamSetting {
        origin: origin.clone(),
        message: e.to_string(),
    })?;

    let mut inputs = Table::open(inputs.0, inputs.1)?;
    let columns = input_columns(&inputs, setup)?;
    let mut images = Images::new(Table::open(tracks.0, tracks.1)?, setup)?;
    let raw = images.columns.raw.clone();
    let mut est = Estimates::new(out, out_name, raw)?;
    let mut summary = StreamSummary {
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
        largest_correction_px: 0.0,
        after_end: 0,
        max_live: 0,
        estimate_rows: 0,
        scheme: scheme_name,
        substeps,
        t_first: 0.0,
        t_last: 0.0,
    };
    let k = setup.robot.kinematics.as_ref();
    let mut values = vec![0.0; columns.inputs.len()];
    let mut logged: Vec<(usize, f64)> = Vec::with_capacity(columns.logged.len());
    let mut image = Image {
        t: 0.0,
        arrival: 0.0,
        line: 0,
        ids: Vec::new(),
        values: Vec::new(),
        lines: Vec::new(),
    };
    let mut previous: Option<f64> = None;
    while inputs.next()? {
        let t = inputs.number(columns.t)?;
        if let Some(before) = previous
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
        for (v, &j) in values.iter_mut().zip(&columns.inputs) {
            *v = inputs.number(j)?;
        }
        logged.clear();
        for &(j, i) in &columns.logged {
            logged.push((i, inputs.number(j)?));
        }
        let line = inputs.line;
        if previous.is_none() {
            let mut q = setup.robot.start.clone();
            for &(i, v) in &logged {
                q[i] = v;
            }
            k.check_configuration(&q).map_err(|e| {
                inputs.error(
                    None,
                    LogProblem::Refused {
                        message: e.to_string(),
                        error: e,
                    },
                )
            })?;
            stream
                .start(t, &q)
                .map_err(|e| stream_error(&inputs.name, line, e))?;
            summary.t_first = t;
        }
        // Every image that reached the controller by this row, in arrival order.
        while images.next_until(t, &mut image)? {
            summary.images += 1;
            let obs: Vec<Observation<'_>> = image
                .ids
                .iter()
                .zip(&image.values)
                .map(|(id, &(x, y, z))| Observation { id, x, y, z })
                .collect();
            let unlabelled = image.ids.iter().filter(|id| id.is_empty()).count();
            summary.observations += (obs.len() - unlabelled) as u64;
            summary.unlabelled += unlabelled as u64;
            let report = stream
                .image(image.t, &obs)
                .map_err(|e| stream_error(&images.table.name, image.line, e))?;
            if unlabelled > 0 && !report.too_old {
                let a = stream.last_association();
                if let Some(c) = a.correction {
                    let shift = correction_at_centroid(&c, &obs);
                    summary.largest_correction_px = summary.largest_correction_px.max(shift);
                }
                if let Some(out) = associations.as_mut() {
                    out.write(&image, a)?;
                }
            }
        }
        stream
            .input(t, &values, &logged)
            .map_err(|e| stream_error(&inputs.name, line, e))?;
        summary.max_live = summary.max_live.max(stream.tracks().len());
        est.write(t, &stream, previous)?;
        previous = Some(t);
        summary.input_rows += 1;
        if let Some(progress) = &overrides.progress {
            progress.add(1);
        }
        summary.t_last = t;
    }
    if summary.input_rows == 0 {
        return Err(problem(
            &inputs.name,
            inputs.line + 1,
            None,
            LogProblem::NoRows,
        ));
    }
    while images.next_until(f64::INFINITY, &mut image)? {
        summary.after_end += 1;
    }
    est.csv.flush().map_err(|e| ReplayError::Output {
        file: est.name.clone(),
        message: e.to_string(),
    })?;
    if let Some(a) = associations.as_mut() {
        a.csv.flush().map_err(|e| ReplayError::Output {
            file: a.name.clone(),
            message: e.to_string(),
        })?;
    }
    let counters = stream.counters();
    summary.births = counters.births;
    summary.deaths = counters.deaths;
    summary.late_images = counters.late_images;
    summary.too_old_images = counters.too_old_images;
    summary.associated = counters.associated;
    summary.unassigned = counters.unassigned;
    summary.estimate_rows = est.rows;
    Ok(summary)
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

/// `--associations A.csv`: every unlabelled detection's TRACKS.csv line, its time, the track
/// it was given (empty: none) and its distance to the corrected prediction.
struct Associations<'w> {
    csv: csv::Writer<&'w mut dyn Write>,
    name: String,
    text: String,
}

impl<'w> Associations<'w> {
    fn new(out: &'w mut dyn Write, name: &str) -> Result<Self, ReplayError> {
        let mut a = Associations {
            csv: csv::Writer::from_writer(out),
            name: name.to_string(),
            text: String::new(),
        };
        a.csv
            .write_record(["line", "t", "track", "distance_px", "correction_px"])
            .map_err(|e| a.failed(e))?;
        Ok(a)
    }

    fn failed(&self, e: csv::Error) -> ReplayError {
        ReplayError::Output {
            file: self.name.clone(),
            message: e.to_string(),
        }
    }

    fn write(
        &mut self,
        image: &Image,
        report: &vislink_stream::AssociationReport,
    ) -> Result<(), ReplayError> {
        let result = (|| {
            let rows = image
                .ids
                .iter()
                .zip(&image.values)
                .zip(&image.lines)
                .filter(|((id, _), _)| id.is_empty());
            for (((_, &(x, y, _)), &line), given) in rows.zip(&report.detections) {
                write_number(&mut self.csv, &mut self.text, line as f64)?;
                write_number(&mut self.csv, &mut self.text, image.t)?;
                match given {
                    Some((id, distance)) => {
                        self.csv.write_field(&**id)?;
                        write_number(&mut self.csv, &mut self.text, *distance)?;
                    }
                    None => {
                        self.csv.write_field("")?;
                        self.csv.write_field("")?;
                    }
                }
                let shift = report.correction.map_or(0.0, |c| c.shift((x, y)));
                write_number(&mut self.csv, &mut self.text, shift)?;
                self.csv.write_record(std::iter::empty::<&[u8]>())?;
            }
            Ok(())
        })();
        result.map_err(|e| self.failed(e))
    }
}

/// The stream estimator's refusal at a line of a file.
fn stream_error(file: &str, line: u64, e: StreamError) -> ReplayError {
    problem(file, line, None, LogProblem::Stream(e))
}

/// The columns of INPUTS.csv: `t`, every input, the logged configuration entries.
fn input_columns<R: Read>(
    table: &Table<R>,
    setup: &ReplaySetup,
) -> Result<InputColumns, ReplayError> {
    let k = setup.robot.kinematics.as_ref();
    let mut known = vec!["t".to_string()];
    known.extend((0..k.input_dim()).map(|i| k.input_name(i)));
    known.extend(setup.robot.logged.iter().map(|&i| k.configuration_name(i)));
    table.only(&known)?;
    let find = |name: &str| {
        table
            .column(name)
            .ok_or_else(|| table.error(None, LogProblem::MissingColumn(name.to_string())))
    };
    Ok(InputColumns {
        t: find("t")?,
        inputs: (0..k.input_dim())
            .map(|i| find(&k.input_name(i)))
            .collect::<Result<_, _>>()?,
        logged: setup
            .robot
            .logged
            .iter()
            .map(|&i| find(&k.configuration_name(i)).map(|j| (j, i)))
            .collect::<Result<_, _>>()?,
    })
}
