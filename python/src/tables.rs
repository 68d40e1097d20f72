//! `vislink.read_log`/`write_log` and `read_tracks`/`write_tracks`: the log formats as dicts
//! of numpy columns, read and written by the replay's own readers and writers (the same
//! checks and messages as `vislink replay`, at file, line and column).

use crate::fail;
use numpy::PyArray1;
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList};
use std::fs::File;
use std::path::{Path, PathBuf};
use vislink_registry::Registry;
use vislink_replay::{LogTable, ReplayError, ReplaySetup, TracksTable};

/// The setup at `path`, read as the command line reads it.
fn setup_at(path: &Path) -> Result<ReplaySetup, ReplayError> {
    ReplaySetup::from_file_with(path, &Registry::builtin())
}

/// The file at `path`, opened for `action`.
fn open(path: &Path, action: &'static str) -> Result<File, ReplayError> {
    File::open(path).map_err(|source| ReplayError::Io {
        path: path.display().to_string(),
        action,
        source,
    })
}

/// The table at `path` read by the replay's reader `read` for the setup at `setup`, with
/// the GIL released.
fn read_with<T: Send>(
    py: Python<'_>,
    path: &Path,
    setup: &Path,
    action: &'static str,
    read: impl FnOnce(&ReplaySetup, File, &str) -> Result<T, ReplayError> + Send,
) -> PyResult<T> {
    py.detach(|| {
        let setup = setup_at(setup)?;
        read(&setup, open(path, action)?, &path.display().to_string())
    })
    .map_err(fail)
}

/// Writes `text` to `path` through a [`vislink_io::Output`] (written aside, renamed at the
/// end), the setup guarded against being overwritten.
fn write_to(
    path: &Path,
    setup: &Path,
    write: impl FnOnce(&mut dyn std::io::Write, &str) -> Result<(), ReplayError>,
) -> Result<(), ReplayError> {
    let name = path.display().to_string();
    let mut output = vislink_io::Output::create(path, &[vislink_io::Input::new(setup, "setup")])?;
    write(&mut output, &name)?;
    output.commit()?;
    Ok(())
}

/// Column `j` of the row-major `values` of `width` columns.
fn column(values: &[f64], width: usize, j: usize) -> Vec<f64> {
    values
        .iter()
        .skip(j)
        .step_by(width.max(1))
        .copied()
        .collect()
}

/// Reads the log `path` (LOG.csv) for the setup `setup` (SETUP.toml) with the checks of
/// `vislink replay` and returns its columns, in the file's order, as a dict of 1-D float64
/// numpy arrays (`t`, the robot's inputs and logged configuration entries, the feature's
/// columns; raw pixels `u<i>, v<i>` as written); an empty cell (a component not measured in
/// that row) is NaN. Raises `VislinkError` with the command line's message (file, line,
/// column) for a log the replay would refuse.
#[pyfunction]
pub(crate) fn read_log<'py>(
    py: Python<'py>,
    path: PathBuf,
    setup: PathBuf,
) -> PyResult<Bound<'py, PyDict>> {
    let table = read_with(py, &path, &setup, "open the log", vislink_replay::read_log)?;
    let out = PyDict::new(py);
    let width = table.columns.len();
    for (j, name) in table.columns.iter().enumerate() {
        out.set_item(
            name,
            PyArray1::from_vec(py, column(&table.values, width, j)),
        )?;
    }
    Ok(out)
}

/// The columns of `columns` (a mapping of names to 1-D arrays of one length, in the
/// header's order), as names and row-major values.
fn numeric_columns(columns: &Bound<'_, PyDict>) -> PyResult<(Vec<String>, Vec<f64>, usize)> {
    let mut names = Vec::new();
    let mut data: Vec<Vec<f64>> = Vec::new();
    for (key, value) in columns.iter() {
        let name: String = key.extract()?;
        let floats = crate::arrays::floats(&value, &name)?;
        if floats.shape.len() != 1 {
            let shape = crate::arrays::shape_text(&floats.shape);
            return Err(fail(format!(
                "`{name}` must be a 1-D array, got shape {shape}"
            )));
        }
        if let Some(first) = data.first()
            && first.len() != floats.values.len()
        {
            return Err(fail(format!(
                "`{name}` has {} rows, `{}` has {}: every column must have the same length",
                floats.values.len(),
                names[0],
                first.len()
            )));
        }
        names.push(name);
        data.push(floats.values);
    }
    let rows = data.first().map_or(0, Vec::len);
    let values = (0..rows)
        .flat_map(|r| data.iter().map(move |c| c[r]))
        .collect();
    Ok((names, values, rows))
}

/// Writes `columns` (a dict of 1-D arrays, as `read_log` returns, in the header's order; NaN
/// for an empty cell) to `path` as a LOG.csv for the setup `setup`: numbers as the shortest
/// decimal that reads back to the same float64, so `write_log(p, s, read_log(f, s))` gives
/// back the bytes of a log written that way. The text is checked as `read_log` checks it
/// before the file is written (raising `VislinkError` at the line and column the file would
/// have); the file appears only complete.
#[pyfunction]
pub(crate) fn write_log(
    py: Python<'_>,
    path: PathBuf,
    setup: PathBuf,
    columns: &Bound<'_, PyDict>,
) -> PyResult<()> {
    let (names, values, rows) = numeric_columns(columns)?;
    let table = LogTable {
        columns: names,
        values,
        lines: (2..).take(rows).collect(),
    };
    py.detach(|| {
        let read = setup_at(&setup)?;
        write_to(&path, &setup, |out, name| {
            vislink_replay::write_log(&read, &table, out, name)
        })
    })
    .map_err(fail)
}

/// Reads the tracks `path` (TRACKS.csv) for the setup `setup` with the checks of
/// `vislink replay --tracks` and returns its columns, in the file's order, as a dict: `id`
/// (and `source`, if the file has it) as lists of str, every other column (`t`, `X, Y` or
/// raw `u, v`, the depth, `arrival`) a 1-D float64 numpy array, NaN for an empty cell (no
/// depth). Rows the front end predicted (`source` = `predicted`) are kept. Raises
/// `VislinkError` with the command line's message (file, line, column).
#[pyfunction]
pub(crate) fn read_tracks<'py>(
    py: Python<'py>,
    path: PathBuf,
    setup: PathBuf,
) -> PyResult<Bound<'py, PyDict>> {
    let table = read_with(
        py,
        &path,
        &setup,
        "open the tracks",
        vislink_replay::read_tracks,
    )?;
    let out = PyDict::new(py);
    let width = table.columns.len();
    for (j, name) in table.columns.iter().enumerate() {
        match (name.as_str(), &table.sources) {
            ("id", _) => out.set_item(name, PyList::new(py, &table.ids)?)?,
            ("source", Some(s)) => out.set_item(name, PyList::new(py, s)?)?,
            _ => out.set_item(
                name,
                PyArray1::from_vec(py, column(&table.values, width, j)),
            )?,
        }
    }
    Ok(out)
}

/// The labels of column `name` of `tracks` (a sequence of str).
fn labels(tracks: &Bound<'_, PyDict>, name: &str) -> PyResult<Option<Vec<String>>> {
    match tracks.get_item(name)? {
        None => Ok(None),
        Some(v) => v
            .extract::<Vec<String>>()
            .map(Some)
            .map_err(|_| fail(format!("`{name}` must be a sequence of str"))),
    }
}

/// Writes `tracks` (a dict as `read_tracks` returns: `id` and `source` as sequences of str,
/// the other columns 1-D arrays, in the header's order; NaN for an empty cell) to `path` as
/// a TRACKS.csv for the setup `setup`, numbers as the shortest decimal that reads back to
/// the same float64. The text is checked as `read_tracks` checks it before the file is
/// written (raising `VislinkError` at the line and column it would have); the file appears
/// only complete.
#[pyfunction]
pub(crate) fn write_tracks(
    py: Python<'_>,
    path: PathBuf,
    setup: PathBuf,
    tracks: &Bound<'_, PyDict>,
) -> PyResult<()> {
    let ids = labels(tracks, "id")?.ok_or_else(|| fail("`tracks` has no column `id`"))?;
    let sources = labels(tracks, "source")?;
    let numbers = PyDict::new(py);
    let mut order = Vec::new();
    for (key, value) in tracks.iter() {
        let name: String = key.extract()?;
        if name != "id" && name != "source" {
            numbers.set_item(&name, value)?;
        }
        order.push(name);
    }
    let (names, values, rows) = numeric_columns(&numbers)?;
    let width = order.len();
    let mut cells = vec![f64::NAN; rows * width];
    for (k, name) in names.iter().enumerate() {
        let j = order.iter().position(|n| n == name).unwrap_or(0);
        for r in 0..rows {
            cells[r * width + j] = values[r * names.len() + k];
        }
    }
    let table = TracksTable {
        columns: order,
        values: cells,
        lines: (2..).take(ids.len()).collect(),
        ids,
        sources,
    };
    py.detach(|| {
        let read = setup_at(&setup)?;
        write_to(&path, &setup, |out, name| {
            vislink_replay::write_tracks(&read, &table, out, name)
        })
    })
    .map_err(fail)
}
