//! LOG.csv as a table of numbers: read whole with the replay's own checks (the same messages,
//! at the same file, line and column), and written back so that it reads again the same.

use crate::log::{LogRecords, Row};
use crate::{LogProblem, ReplayError, ReplaySetup, log_error};
use std::io::{Read, Write};

/// A LOG.csv read whole: its header and its cells as numbers.
#[derive(Debug, Clone, PartialEq)]
pub struct LogTable {
    /// The header's names (surrounding blanks removed), in the file's order: `t`, the
    /// robot's inputs and logged configuration entries, the feature's columns (raw pixels
    /// `u<i>, v<i>` as written).
    pub columns: Vec<String>,
    /// The cells, row-major (`rows × columns.len()`), as written (raw pixels stay raw
    /// pixels); an empty cell (a component not measured in that row) is NaN.
    pub values: Vec<f64>,
    /// Each row's line in the file (1-based), for messages.
    pub lines: Vec<u64>,
}

impl LogTable {
    /// The number of rows.
    pub fn rows(&self) -> usize {
        self.values.len() / self.columns.len().max(1)
    }
}

/// Reads the log `log` (named `name` in messages) for `setup`'s robot and feature, with
/// the checks a replay makes before it integrates: the header's columns (the robot's, the
/// feature's; no mix of raw and state pixels), every cell a finite number or empty where a
/// component may be, a point's `X, Y` both given or both empty, raw pixels inside the lens's
/// invertible region, the first row complete, `t` increasing strictly, at least one row.
///
/// # Errors
/// [`ReplayError::Log`] at the file, line and column of the first problem, as the replay
/// reports it.
pub fn read_log<R: Read>(setup: &ReplaySetup, log: R, name: &str) -> Result<LogTable, ReplayError> {
    let mut records = LogRecords::open(log, name)?;
    let feature = setup.feature(&records.state_names())?;
    let layout = records.layout(setup, feature.as_ref())?;
    let mut row = Row::new(&layout);
    let mut table = LogTable {
        columns: layout.names().to_vec(),
        values: Vec::new(),
        lines: Vec::new(),
    };
    let mut previous: Option<f64> = None;
    while let Some(line) = records.next_record()? {
        row.read(records.record(), &layout)
            .map_err(|p| log_error(name, line, p))?;
        match previous {
            None => {
                if let Some(problem) = layout.missing_at_start(&row) {
                    return Err(log_error(name, line, problem));
                }
            }
            Some(before) if row.t <= before => {
                let column = layout.column(layout.time_column());
                let problem = LogProblem::TimeNotIncreasing {
                    t: row.t,
                    previous: before,
                };
                return Err(log_error(name, line, (Some(column), problem)));
            }
            Some(_) => {}
        }
        previous = Some(row.t);
        // The cells were checked by `row.read`: a finite number or empty.
        let cells = records.record().iter().map(|cell| {
            let cell = cell.trim();
            if cell.is_empty() {
                f64::NAN
            } else {
                cell.parse().unwrap_or(f64::NAN)
            }
        });
        table.values.extend(cells);
        table.lines.push(line);
    }
    if table.lines.is_empty() {
        let line = records.header_line() + 1;
        return Err(log_error(name, line, (None, LogProblem::NoRows)));
    }
    Ok(table)
}

/// The text of `table` as a LOG.csv: its header, then every row, numbers as the shortest
/// decimal that reads back to the same `f64`, NaN as an empty cell.
fn log_text(table: &LogTable, name: &str) -> Result<Vec<u8>, ReplayError> {
    let width = table.columns.len();
    if width == 0 || !table.values.len().is_multiple_of(width) {
        return Err(ReplayError::Output {
            file: name.into(),
            message: format!(
                "{} values are not whole rows of the {width} columns",
                table.values.len()
            ),
        });
    }
    let mut csv = csv::Writer::from_writer(Vec::new());
    let mut text = String::new();
    let result = (|| {
        csv.write_record(&table.columns)?;
        for row in table.values.chunks(width) {
            for &v in row {
                if v.is_nan() {
                    csv.write_field(b"")?;
                } else {
                    crate::log::write_number(&mut csv, &mut text, v)?;
                }
            }
            csv.write_record(std::iter::empty::<&[u8]>())?;
        }
        csv.into_inner().map_err(|e| e.into_error().into())
    })();
    result.map_err(|e: csv::Error| ReplayError::Output {
        file: name.into(),
        message: e.to_string(),
    })
}

/// Writes `table` to `out` (named `name` in messages) as a LOG.csv for `setup`: numbers as
/// the shortest decimal that reads back to the same `f64`, NaN as an empty cell. The text is
/// checked as [`read_log`] checks a log before anything is written, so a table that a replay
/// would refuse is refused here, with the line and column it would have in the file.
///
/// # Errors
/// [`ReplayError::Output`] for values that are not whole rows or a failed write; any error of
/// [`read_log`] on the text.
pub fn write_log<W: Write>(
    setup: &ReplaySetup,
    table: &LogTable,
    mut out: W,
    name: &str,
) -> Result<(), ReplayError> {
    let text = log_text(table, name)?;
    read_log(setup, text.as_slice(), name)?;
    out.write_all(&text)
        .and_then(|()| out.flush())
        .map_err(|e| ReplayError::Output {
            file: name.into(),
            message: e.to_string(),
        })
}
