//! `vislink.replay_streams`: the stream replay of a recording's inputs and tracks, the long
//! EST.csv (and the associations table) as numpy arrays.

use crate::fail;
use numpy::PyArray1;
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList, PyTuple};
use std::fs::File;
use std::io::Write;
use std::path::{Path, PathBuf};
use vislink_registry::{Registry, memory};
use vislink_replay::{ReplayError, ReplayOverrides, ReplaySetup};

/// The columns of the tables whose cells are text (the tracks' labels); every other cell is
/// a number.
const TEXT_COLUMNS: [&str; 2] = ["id", "track"];

/// One column's cells.
enum Cells {
    /// Numbers, an empty cell NaN.
    Numbers(Vec<f64>),
    /// Text, as written.
    Text(Vec<String>),
}

/// A CSV table parsed as the replay writes it, rows streaming through: each number is the
/// shortest decimal that reads back to the same `f64`, so parsing it gives the estimator's
/// value bit for bit. A label is quoted by the CSV writer when it must be, so complete lines
/// are read with a CSV reader rather than split at commas; a label holds no line break (the
/// replay refuses one), so a line is a row.
#[derive(Default)]
struct Table {
    names: Vec<String>,
    columns: Vec<Cells>,
    /// The bytes of a line not yet complete.
    pending: Vec<u8>,
}

impl Table {
    /// The complete lines `lines` (the header first).
    fn lines(&mut self, lines: &[u8]) -> std::io::Result<()> {
        let bad = |what: String| std::io::Error::new(std::io::ErrorKind::InvalidData, what);
        let mut reader = csv::ReaderBuilder::new()
            .has_headers(false)
            .flexible(true)
            .from_reader(lines);
        for record in reader.records() {
            let record = record.map_err(|e| bad(e.to_string()))?;
            if self.names.is_empty() {
                self.names = record.iter().map(String::from).collect();
                self.columns = self
                    .names
                    .iter()
                    .map(|name| {
                        if TEXT_COLUMNS.contains(&name.as_str()) {
                            Cells::Text(Vec::new())
                        } else {
                            Cells::Numbers(Vec::new())
                        }
                    })
                    .collect();
                continue;
            }
            if record.len() != self.names.len() {
                return Err(bad(format!(
                    "a row of {} cells under a header of {}",
                    record.len(),
                    self.names.len()
                )));
            }
            for (cell, column) in record.iter().zip(self.columns.iter_mut()) {
                match column {
                    Cells::Text(cells) => cells.push(cell.to_string()),
                    Cells::Numbers(cells) => cells.push(if cell.is_empty() {
                        f64::NAN
                    } else {
                        cell.parse::<f64>()
                            .map_err(|e| bad(format!("cell `{cell}`: {e}")))?
                    }),
                }
            }
        }
        Ok(())
    }

    /// The columns as a dict: numbers as 1-D float64 arrays, text as numpy arrays of str.
    fn into_dict(self, py: Python<'_>) -> PyResult<Bound<'_, PyDict>> {
        let out = PyDict::new(py);
        let array = py.import("numpy")?.getattr("array")?;
        for (name, column) in self.names.into_iter().zip(self.columns) {
            match column {
                Cells::Numbers(cells) => out.set_item(name, PyArray1::from_vec(py, cells))?,
                Cells::Text(cells) => {
                    // dtype=str keeps an empty column a str array, not float64.
                    let kwargs = PyDict::new(py);
                    kwargs.set_item("dtype", py.get_type::<pyo3::types::PyString>())?;
                    out.set_item(name, array.call((PyList::new(py, cells)?,), Some(&kwargs))?)?
                }
            }
        }
        Ok(out)
    }
}

impl Write for Table {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        self.pending.extend_from_slice(buf);
        if let Some(end) = self.pending.iter().rposition(|&b| b == b'\n') {
            let complete: Vec<u8> = self.pending.drain(..=end).collect();
            self.lines(&complete)?;
        }
        Ok(buf.len())
    }

    fn flush(&mut self) -> std::io::Result<()> {
        Ok(())
    }
}

/// The stream replay of `inputs` and `tracks` with `setup`, as `vislink replay --inputs
/// --tracks` runs it (the same setup reading, the same streaming core, the same names in
/// messages): the estimates, and the associations if asked.
fn run(
    setup: &Path,
    (inputs, tracks): (&Path, &Path),
    overrides: &ReplayOverrides,
    associations: bool,
) -> Result<(Table, Option<Table>), ReplayError> {
    let registry = Registry::builtin();
    let setup_read = ReplaySetup::from_file_with(setup, &registry)?;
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
    let mut estimates = Table::default();
    let mut audit = associations.then(Table::default);
    vislink_replay::replay_streams(
        &setup_read,
        overrides,
        (inputs_file, &inputs.display().to_string()),
        (tracks_file, &tracks.display().to_string()),
        (&mut estimates, "the estimates"),
        audit
            .as_mut()
            .map(|t| (t as &mut dyn Write, "the associations")),
    )?;
    Ok((estimates, audit))
}

/// Replays a recording as two streams, the robot's inputs `inputs` (INPUTS.csv) and the
/// image observations `tracks` (TRACKS.csv), with the setup `setup`, and returns the long
/// estimates: EST.csv's columns (`t, id, X, Y, Z, measured, associated`, or `t, id, u, v, z,
/// measured, associated` for raw pixels) as a dict, `id` a numpy array of str and the others
/// 1-D float64 arrays, equal bit for bit to the file `vislink replay --setup SETUP --inputs
/// INPUTS --tracks TRACKS --out EST.csv` writes. An empty cell is NaN.
///
/// With `associations`, returns `(estimates, associations)`, the second the table of
/// `--associations A.csv` (`line, t, track, distance_px, correction_px, corrected,
/// identity_score, correction_score`; `track` str).
///
/// `scheme` replaces the setup's `[estimator] scheme`, `substeps` its `substeps`. The GIL is
/// released while the replay runs.
///
/// Raises `VislinkError` with the command line's message (file, line, column or key).
#[pyfunction]
#[pyo3(signature = (setup, inputs, tracks, scheme=None, substeps=None, associations=false))]
pub(crate) fn replay_streams<'py>(
    py: Python<'py>,
    setup: PathBuf,
    inputs: PathBuf,
    tracks: PathBuf,
    scheme: Option<String>,
    substeps: Option<usize>,
    associations: bool,
) -> PyResult<Bound<'py, PyAny>> {
    let overrides = ReplayOverrides {
        scheme,
        substeps,
        memory_limit: Some(memory::DEFAULT_LIMIT),
        progress: None,
    };
    let (estimates, audit) = py
        .detach(|| run(&setup, (&inputs, &tracks), &overrides, associations))
        .map_err(fail)?;
    let estimates = estimates.into_dict(py)?;
    match audit {
        None => Ok(estimates.into_any()),
        Some(audit) => Ok(PyTuple::new(py, [estimates, audit.into_dict(py)?])?.into_any()),
    }
}
