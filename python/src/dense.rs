//! Dense output of a replay (`vislink.replay(..., t_eval=...)`, `dense=True`): the estimate
//! at any instant of the log, not only at its rows.
//!
//! Between rows `k` and `k + 1` the replay holds row `k`'s inputs; the estimate at `t` in
//! `(t_k, t_{k+1})` is the scheme's own prediction from row `k`'s estimate (as EST.csv gives
//! it, after the row's re-anchoring) and the robot's configuration there, over `t − t_k`
//! with the same sub-steps: what the replay would give at `t` had the log a row there with
//! nothing measured. At a row's time it is that row's estimate, bit for bit.

use crate::estimator::check_points_feature;
use crate::{arrays, fail};
use numpy::PyArray1;
use pyo3::prelude::*;
use pyo3::sync::MutexExt;
use pyo3::types::PyDict;
use std::path::Path;
use std::sync::Mutex;
use vislink_core::{Estimator, EstimatorConfig, Reconstructor};
use vislink_registry::{Registry, noise};
use vislink_replay::ReplaySetup;

/// One row of the log as the dense output restarts from it.
struct Row {
    t: f64,
    /// EST.csv's estimate after the row.
    state: Vec<f64>,
    /// The robot's configuration after the row.
    configuration: Vec<f64>,
    /// The inputs held from the row on.
    inputs: Vec<f64>,
}

/// The estimates of a replay at any instant between its first and last rows: call it with
/// an array of times (or one time) for a dict of `t` and the state's columns (`X1, Y1, Z1,
/// ...`) at those times, like `scipy.integrate.solve_ivp`'s `sol`.
#[pyclass(module = "vislink")]
pub(crate) struct DenseOutput {
    names: Vec<String>,
    rows: Vec<Row>,
    /// The estimator that restarts from a row (its scheme and sub-steps the replay's).
    restart: Mutex<Estimator>,
}

/// A cell of the log: NaN when empty.
fn number(cell: &str, line: usize, name: &str) -> Result<f64, String> {
    let cell = cell.trim();
    if cell.is_empty() {
        return Ok(f64::NAN);
    }
    cell.parse()
        .map_err(|_| format!("line {line}, column `{name}`: `{cell}` is not a number"))
}

impl DenseOutput {
    /// The dense output of the replay of `log` with `setup` (scheme and sub-steps as the
    /// replay ran), whose EST.csv columns are `names` / `values`.
    pub(crate) fn new(
        setup: &Path,
        log: &Path,
        (scheme, substeps): (Option<&str>, Option<usize>),
        names: &[String],
        values: &[Vec<f64>],
    ) -> PyResult<Self> {
        let setup = ReplaySetup::from_file_with(setup, &Registry::builtin()).map_err(fail)?;
        check_points_feature(&setup, "dense output")?;
        let Some(scheme) = scheme.map(String::from).or_else(|| setup.scheme.clone()) else {
            return Err(fail(format!(
                "{} names no `[estimator] scheme`",
                setup.file
            )));
        };
        if noise::predictor(&scheme).is_some() {
            return Err(fail(format!(
                "`t_eval` and `dense` take a plain scheme, not the filter `{scheme}`"
            )));
        }
        let columns: Vec<String> = names
            .iter()
            .skip(1)
            .take_while(|n| *n != "measured")
            .cloned()
            .collect();
        if columns.first().is_none_or(|c| c != "X1") {
            return Err(fail(
                "`t_eval` and `dense` take a log of points in `X<i>, Y<i>, Z<i>` (not raw pixels)",
            ));
        }
        let restart = |setup: &ReplaySetup| -> PyResult<Estimator> {
            let feature = setup.feature(&columns).map_err(fail)?;
            let integrator = setup.registry.scheme(&scheme).map_err(fail)?;
            let config = EstimatorConfig {
                substeps: substeps.unwrap_or(setup.substeps),
                twist_mode: setup.twist_mode,
            };
            let kinematics = Box::new(setup.robot.kinematics.clone());
            Estimator::new(feature, kinematics, integrator, config).map_err(fail)
        };
        let mut driver = restart(&setup)?;
        let rows = drive(&setup, log, &columns, &mut driver, values)
            .map_err(|e| fail(format!("dense output of {}: {e}", log.display())))?;
        let mut state_names = vec!["t".to_string()];
        state_names.extend(columns.iter().cloned());
        Ok(DenseOutput {
            names: state_names,
            rows,
            restart: Mutex::new(restart(&setup)?),
        })
    }
}

/// Drives `estimator` over the log's rows as the replay does (initialize at the first row,
/// then predict under the previous row's inputs, the logged configuration entries set, the
/// measured cells re-anchored), keeping each row's configuration and inputs; the states are
/// EST.csv's (`values`).
fn drive(
    setup: &ReplaySetup,
    log: &Path,
    columns: &[String],
    estimator: &mut Estimator,
    values: &[Vec<f64>],
) -> Result<Vec<Row>, String> {
    let mut reader = csv::Reader::from_path(log).map_err(|e| e.to_string())?;
    let header = reader.headers().map_err(|e| e.to_string())?.clone();
    let index = |name: &str| -> Result<usize, String> {
        header
            .iter()
            .position(|h| h.trim() == name)
            .ok_or_else(|| format!("no column `{name}`"))
    };
    let kinematics = setup.robot.kinematics.as_ref();
    let inputs: Vec<usize> = (0..kinematics.input_dim())
        .map(|i| index(&kinematics.input_name(i)))
        .collect::<Result<_, _>>()?;
    let logged: Vec<(usize, usize)> = setup
        .robot
        .logged
        .iter()
        .map(|&q| Ok((q, index(&kinematics.configuration_name(q))?)))
        .collect::<Result<_, String>>()?;
    let cells: Vec<usize> = columns.iter().map(|c| index(c)).collect::<Result<_, _>>()?;
    let time = index("t")?;
    let mut rows: Vec<Row> = Vec::new();
    let mut q = setup.robot.start.clone();
    let mut mask = vec![false; cells.len()];
    let mut measured = vec![0.0; cells.len()];
    for (r, record) in reader.records().enumerate() {
        let record = record.map_err(|e| e.to_string())?;
        let line = r + 2;
        let get = |j: usize| number(record.get(j).unwrap_or(""), line, &header[j]);
        let t = get(time)?;
        for &(entry, j) in &logged {
            q[entry] = get(j)?;
        }
        let given: Vec<f64> = cells.iter().map(|&j| get(j)).collect::<Result<_, _>>()?;
        let refused = |e: vislink_core::CoreError| format!("line {line}: {e}");
        match rows.last() {
            None => estimator.initialize(t, &given, &q).map_err(refused)?,
            Some(previous) => {
                estimator
                    .predict(&previous.inputs, t - previous.t)
                    .map_err(refused)?;
                let mut now = estimator.configuration().to_vec();
                for &(entry, _) in &logged {
                    now[entry] = q[entry];
                }
                estimator.set_configuration(&now).map_err(refused)?;
                measured.copy_from_slice(estimator.state());
                for ((m, v), g) in mask.iter_mut().zip(&mut measured).zip(&given) {
                    *m = !g.is_nan();
                    if *m {
                        *v = *g;
                    }
                }
                if mask.contains(&true) {
                    estimator.reanchor(&measured, &mask).map_err(refused)?;
                }
            }
        }
        let state = (1..=cells.len())
            .map(|c| values.get(c).and_then(|column| column.get(r)).copied())
            .collect::<Option<Vec<f64>>>()
            .ok_or_else(|| format!("line {line}: no estimate"))?;
        rows.push(Row {
            t,
            state,
            configuration: estimator.configuration().to_vec(),
            inputs: inputs.iter().map(|&j| get(j)).collect::<Result<_, _>>()?,
        });
    }
    Ok(rows)
}

#[pymethods]
impl DenseOutput {
    /// The estimates at the times `t` (an array, or one time): a dict of `t` and the
    /// state's columns, each of `t`'s shape flattened. Times outside the log's first and
    /// last rows, or not finite, are refused.
    pub(crate) fn __call__<'py>(
        &self,
        py: Python<'py>,
        t: &Bound<'_, PyAny>,
    ) -> PyResult<Bound<'py, PyDict>> {
        let times = arrays::floats(t, "t")?.values;
        let (first, last) = match (self.rows.first(), self.rows.last()) {
            (Some(a), Some(b)) => (a.t, b.t),
            _ => return Err(fail("the log has no row")),
        };
        let dim = self.names.len() - 1;
        let mut columns = vec![Vec::with_capacity(times.len()); dim];
        let mut restart = self
            .restart
            .lock_py_attached(py)
            .unwrap_or_else(|p| p.into_inner());
        for &t in &times {
            if !(t >= first && t <= last) {
                return Err(fail(format!(
                    "`t` = {t} is outside the log's times [{first}, {last}]"
                )));
            }
            // The last row at or before `t`.
            let k = self.rows.partition_point(|row| row.t <= t) - 1;
            let row = &self.rows[k];
            let state: &[f64] = if t == row.t {
                &row.state
            } else {
                let refused = |e: vislink_core::CoreError| fail(format!("at t = {t}: {e}"));
                restart
                    .initialize(row.t, &row.state, &row.configuration)
                    .map_err(refused)?;
                restart.predict(&row.inputs, t - row.t).map_err(refused)?;
                restart.state()
            };
            for (column, v) in columns.iter_mut().zip(state) {
                column.push(*v);
            }
        }
        let out = PyDict::new(py);
        out.set_item("t", PyArray1::from_vec(py, times))?;
        for (name, column) in self.names.iter().skip(1).zip(columns) {
            out.set_item(name, PyArray1::from_vec(py, column))?;
        }
        Ok(out)
    }

    /// The log's first and last times, the interval the output covers.
    #[getter]
    fn interval(&self) -> (f64, f64) {
        (
            self.rows.first().map_or(f64::NAN, |r| r.t),
            self.rows.last().map_or(f64::NAN, |r| r.t),
        )
    }
}
