//! Reading INPUTS.csv and TRACKS.csv row by row, with their lines for messages.

use crate::log::{Recent, embedded_newlines, record_line};
use crate::pixels::RawImage;
use crate::{Column, LogProblem, ReplayError, ReplaySetup};
use std::io::Read;

/// A CSV file read row by row, with its lines for messages.
pub(super) struct Table<R: Read> {
    pub(super) name: String,
    pub(super) reader: csv::Reader<Recent<R>>,
    pub(super) header: csv::StringRecord,
    pub(super) record: csv::StringRecord,
    pub(super) line: u64,
}

impl<R: Read> Table<R> {
    pub(super) fn open(source: R, name: &str) -> Result<Self, ReplayError> {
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
    pub(super) fn next(&mut self) -> Result<bool, ReplayError> {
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
    pub(super) fn column(&self, name: &str) -> Option<usize> {
        self.header.iter().position(|h| h.trim() == name)
    }

    pub(super) fn column_at(&self, j: usize) -> Column {
        Column {
            index: j + 1,
            name: self.header.get(j).unwrap_or("").trim().to_string(),
        }
    }

    pub(super) fn error(&self, j: Option<usize>, p: LogProblem) -> ReplayError {
        problem(&self.name, self.line, j.map(|j| self.column_at(j)), p)
    }

    /// The number in column `j` of the current row (required).
    pub(super) fn number(&self, j: usize) -> Result<f64, ReplayError> {
        self.optional(j)?
            .ok_or_else(|| self.error(Some(j), LogProblem::EmptyCell))
    }

    /// The number in column `j` of the current row, if not empty.
    pub(super) fn optional(&self, j: usize) -> Result<Option<f64>, ReplayError> {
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
    pub(super) fn only(&self, known: &[String]) -> Result<(), ReplayError> {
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

pub(super) fn problem(file: &str, line: u64, column: Option<Column>, p: LogProblem) -> ReplayError {
    ReplayError::Log {
        file: file.to_string(),
        line,
        column,
        problem: Box::new(p),
    }
}

/// INPUTS.csv's columns: `t`, the robot's inputs, its logged configuration entries.
pub(super) struct InputColumns {
    pub(super) t: usize,
    pub(super) inputs: Vec<usize>,
    /// `(column, configuration index)`.
    pub(super) logged: Vec<(usize, usize)>,
}

/// TRACKS.csv's columns.
pub(super) struct TrackColumns {
    pub(super) t: usize,
    pub(super) id: usize,
    pub(super) x: usize,
    pub(super) y: usize,
    pub(super) z: Option<usize>,
    pub(super) arrival: Option<usize>,
    /// `source` (written by `vislink track`): its `predicted` rows are not observations.
    pub(super) source: Option<usize>,
    /// The raw image, for `u, v` columns.
    pub(super) raw: Option<RawImage>,
    /// The setup's rolling-shutter readout and images' time offset, s: a row's arrival is
    /// taken on the inputs' clock, at the earliest when its image's readout ends.
    pub(super) readout: f64,
    pub(super) time_offset: f64,
    /// The largest `|X|`, `|Y|` accepted, pixels ([`crate::MAX_FOCAL_LENGTHS`] focal
    /// lengths).
    pub(super) limit: f64,
}

/// One image: the observations of one exposure time, in file order.
pub(super) struct Image {
    /// The image's time as stamped (the images' clock).
    pub(super) t: f64,
    /// When it reached the controller, on the inputs' clock.
    pub(super) arrival: f64,
    /// The TRACKS.csv line of its first row.
    pub(super) line: u64,
    /// Every row's label (empty for an unlabelled detection), values and line.
    pub(super) ids: Vec<String>,
    pub(super) values: Vec<(f64, f64, Option<f64>)>,
    pub(super) lines: Vec<u64>,
}

/// Reads TRACKS.csv image by image.
pub(super) struct Images<R: Read> {
    pub(super) table: Table<R>,
    pub(super) columns: TrackColumns,
    /// The first row of the next image, read ahead.
    pub(super) pending: Option<Row>,
    pub(super) done: bool,
    pub(super) last: Option<(f64, f64)>,
}

/// One TRACKS.csv row.
pub(super) struct Row {
    pub(super) t: f64,
    pub(super) arrival: f64,
    pub(super) line: u64,
    pub(super) id: String,
    pub(super) value: (f64, f64, Option<f64>),
}

impl<R: Read> Images<R> {
    pub(super) fn new(table: Table<R>, setup: &ReplaySetup) -> Result<Self, ReplayError> {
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
        let source = has("source");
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
        // Written by `vislink track` (tracked, predicted, reacquired): `predicted` rows skipped.
        known.push("source".into());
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
                source,
                raw,
                readout: setup.readout,
                time_offset: setup.time_offset,
                limit: crate::MAX_FOCAL_LENGTHS * setup.camera.focal_px(),
            },
            pending: None,
            done: false,
            last: None,
        })
    }

    /// The next row, checked: times in order, the arrival after the exposure, a raw pixel
    /// undistorted; rows the front end predicted skipped.
    pub(super) fn row(&mut self) -> Result<Option<Row>, ReplayError> {
        loop {
            if self.done || !self.table.next()? {
                self.done = true;
                return Ok(None);
            }
            // A row the front end predicted during a blackout carries no measurement.
            if !self.predicted() {
                return self.checked_row().map(Some);
            }
        }
    }

    /// Whether the current row is one the front end predicted (`source` = `predicted`).
    pub(super) fn predicted(&self) -> bool {
        self.columns
            .source
            .is_some_and(|j| self.table.record.get(j).unwrap_or("").trim() == "predicted")
    }

    /// The current row, checked: times in order, the arrival after the exposure, a raw
    /// pixel undistorted, the position within any image.
    pub(super) fn checked_row(&mut self) -> Result<Row, ReplayError> {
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
        for (what, value) in [("X", x), ("Y", y)] {
            if value.abs() > c.limit || value.is_nan() {
                let j = if what == "X" { c.x } else { c.y };
                let limit = c.limit;
                return Err(table.error(Some(j), LogProblem::BeyondAnyImage { what, value, limit }));
            }
        }
        // On the inputs' clock, and not before the image is whole (its readout ended).
        let arrival = arrival.max(t + c.readout / 2.0) + c.time_offset;
        Ok(Row {
            t,
            arrival,
            line: table.line,
            id,
            value: (x, y, z),
        })
    }

    /// The next image whose arrival is at or before `until`, into `image`; `false` if the
    /// next image arrives later or there is none.
    pub(super) fn next_until(
        &mut self,
        until: f64,
        image: &mut Image,
    ) -> Result<bool, ReplayError> {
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

/// The columns of INPUTS.csv: `t`, every input, the logged configuration entries.
pub(super) fn input_columns<R: Read>(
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
