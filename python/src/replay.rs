//! `vislink.replay`: the replay of a recorded log, EST.csv's columns as numpy arrays.

use crate::dense::DenseOutput;
use crate::fail;
use numpy::{PyArray1, PyArray2, PyArrayMethods};
use pyo3::prelude::*;
use pyo3::types::PyDict;
use std::fs::File;
use std::io::Write;
use std::path::{Path, PathBuf};
use vislink_core::text::ShortNumber;
use vislink_registry::{Registry, memory};
use vislink_replay::{ReplayError, ReplayOverrides, ReplaySetup, ReplaySummary};

/// EST.csv's columns, parsed as the replay writes them: each number is written as the
/// shortest decimal that reads back to the same `f64`, so parsing it again gives the
/// estimator's value bit for bit. Rows stream through; no text of the whole file is kept.
#[derive(Default)]
struct Columns {
    names: Vec<String>,
    values: Vec<Vec<f64>>,
    /// The bytes of a line not yet complete.
    pending: Vec<u8>,
}

impl Columns {
    /// One complete line of EST.csv (the header first). An empty cell (the filter's `nis`
    /// where nothing was measured) is NaN.
    fn line(&mut self, line: &[u8]) -> std::io::Result<()> {
        let bad = |what: String| std::io::Error::new(std::io::ErrorKind::InvalidData, what);
        let text = std::str::from_utf8(line).map_err(|e| bad(e.to_string()))?;
        let text = text.strip_suffix('\r').unwrap_or(text);
        if self.names.is_empty() {
            self.names = text.split(',').map(String::from).collect();
            self.values = vec![Vec::new(); self.names.len()];
            return Ok(());
        }
        let mut cells = 0;
        for (cell, column) in text.split(',').zip(self.values.iter_mut()) {
            let value = if cell.is_empty() {
                f64::NAN
            } else {
                cell.parse::<f64>()
                    .map_err(|e| bad(format!("cell `{cell}`: {e}")))?
            };
            column.push(value);
            cells += 1;
        }
        if cells != self.names.len() {
            return Err(bad(format!(
                "a row of {cells} cells under a header of {}",
                self.names.len()
            )));
        }
        Ok(())
    }
}

impl Write for Columns {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        self.pending.extend_from_slice(buf);
        if let Some(end) = self.pending.iter().rposition(|&b| b == b'\n') {
            let complete: Vec<u8> = self.pending.drain(..=end).collect();
            for line in complete[..end].split(|&b| b == b'\n') {
                self.line(line)?;
            }
        }
        Ok(buf.len())
    }

    fn flush(&mut self) -> std::io::Result<()> {
        Ok(())
    }
}

/// EST.csv's columns and the replay's summary.
type Replayed = (Vec<String>, Vec<Vec<f64>>, ReplaySummary);

/// The replay of `log` with `setup`, as `vislink replay` runs it (the same setup reading,
/// the same streaming core, the same names in messages), into columns.
pub(crate) fn run(
    setup: &Path,
    log: &Path,
    overrides: &ReplayOverrides,
) -> Result<Replayed, ReplayError> {
    let registry = Registry::builtin();
    let setup_read = ReplaySetup::from_file_with(setup, &registry)?;
    let log_name = log.display().to_string();
    let input = File::open(log).map_err(|source| ReplayError::Io {
        path: log_name.clone(),
        action: "open the log",
        source,
    })?;
    let mut columns = Columns::default();
    let summary = vislink_replay::replay(
        &setup_read,
        overrides,
        input,
        &log_name,
        &mut columns,
        "the estimates",
    )?;
    Ok((columns.names, columns.values, summary))
}

/// What the command line warns about after a replay, as `vislink.VislinkWarning`s.
pub(crate) fn warn_summary(py: Python<'_>, summary: &ReplaySummary) -> PyResult<()> {
    if let Some(o) = &summary.first_out_of_view {
        crate::warn(
            py,
            &format!(
                "the reconstructed {} = {} left the image at t = {} s (line {} of the log); {} \
                 rows have the feature outside it (column out_of_view of the estimates): there \
                 the reconstruction follows what the camera could not see",
                o.column,
                ShortNumber(o.value),
                ShortNumber(o.t),
                o.line,
                summary.out_of_view_rows
            ),
        )?;
    }
    Ok(())
}

/// The per-point `measured<i>` columns as a `rows × n` boolean array (n = 0 without them).
fn measured_points<'py>(
    py: Python<'py>,
    names: &[String],
    values: &[Vec<f64>],
) -> PyResult<Bound<'py, PyArray2<bool>>> {
    let columns: Vec<&Vec<f64>> = (1..)
        .map_while(|i| {
            let name = format!("measured{i}");
            names.iter().position(|n| *n == name).map(|j| &values[j])
        })
        .collect();
    let rows = values.first().map_or(0, Vec::len);
    let flat: Vec<bool> = (0..rows)
        .flat_map(|r| columns.iter().map(move |c| c[r] == 1.0))
        .collect();
    PyArray1::from_vec(py, flat).reshape([rows, columns.len()])
}

/// Replays the recorded log `log` (LOG.csv) with the setup `setup` (SETUP.toml) and returns
/// the estimates: EST.csv's columns (`t`, `X1`, `Y1`, `Z1`, ..., `measured`, and the
/// filter's or the image's columns when there are) as a dict of 1-D float64 numpy arrays,
/// in EST.csv's column order, equal bit for bit to the file `vislink replay --setup SETUP
/// --log LOG --out EST.csv` writes. An empty cell (`nis` where nothing was measured) is NaN.
///
/// `scheme` replaces the setup's `[estimator] scheme` (any name of `vislink.schemes()`, or
/// the filter `ekf`, `ekf:<scheme>`); `substeps` replaces its `substeps`. The GIL is released
/// while the replay runs.
///
/// `t_eval` (times within the log's) returns instead the estimates at those times (`t` and
/// the state's columns), as `scipy.integrate.solve_ivp` does; `dense=True` returns
/// `(estimates, sol)`, `sol` a `DenseOutput` giving them at any time (a plain scheme and a
/// log of points; see [`DenseOutput`]).
///
/// The dict also holds `measured_points`, the per-point mask: a `rows × n` boolean array
/// (the columns `measured1 … measuredn`). What the command line warns about (a point
/// reconstructed out of the image) is given to `warnings.warn` as a `VislinkWarning`.
///
/// Raises `VislinkError` with the command line's message (file, line, column or key), the
/// command line's flags named as the arguments.
#[pyfunction]
#[pyo3(signature = (setup, log, scheme=None, substeps=None, t_eval=None, dense=false))]
pub(crate) fn replay<'py>(
    py: Python<'py>,
    setup: PathBuf,
    log: PathBuf,
    scheme: Option<String>,
    substeps: Option<usize>,
    t_eval: Option<&Bound<'py, PyAny>>,
    dense: bool,
) -> PyResult<Bound<'py, PyAny>> {
    let overrides = ReplayOverrides {
        scheme: scheme.clone(),
        substeps,
        memory_limit: Some(memory::DEFAULT_LIMIT),
        progress: None,
    };
    let (names, values, summary) = py.detach(|| run(&setup, &log, &overrides)).map_err(fail)?;
    warn_summary(py, &summary)?;
    let output = match t_eval.is_some() || dense {
        true => Some(DenseOutput::new(
            &setup,
            &log,
            (scheme.as_deref(), substeps),
            &names,
            &values,
        )?),
        false => None,
    };
    let out = PyDict::new(py);
    let mask = measured_points(py, &names, &values)?;
    for (name, column) in names.into_iter().zip(values) {
        out.set_item(name, PyArray1::from_vec(py, column))?;
    }
    out.set_item("measured_points", mask)?;
    let Some(output) = output else {
        return Ok(out.into_any());
    };
    let estimates = match t_eval {
        Some(t) => output.__call__(py, t)?,
        None => out,
    };
    match dense {
        true => Ok((estimates, Bound::new(py, output)?)
            .into_pyobject(py)?
            .into_any()),
        false => Ok(estimates.into_any()),
    }
}
