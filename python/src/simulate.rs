//! `vislink.simulate`: every scheme and baseline of a scenario in closed loop, the summary
//! rows of `vislink simulate`.

use crate::fail;
use pyo3::IntoPyObjectExt;
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList};
use serde_json::Value;
use std::path::PathBuf;
use vislink_registry::{Registry, memory};
use vislink_sim::SimError;
use vislink_sim::scenario::Scenario;
use vislink_sim::simulate::{Method, methods, run_all};

/// The rows of `vislink simulate --out DIR`'s `summary.json`, one per run, as JSON values.
fn rows(scenario: &Scenario) -> Result<Vec<Value>, SimError> {
    memory::check(
        || {
            format!(
                "scenario `{}` ({} runs of {} steps × {} points, their traces kept)",
                vislink_core::text::quote(&scenario.name),
                methods(scenario).len() + 1,
                scenario.steps,
                scenario.world.landmarks.len()
            )
        },
        vislink_sim::memory::simulate(scenario),
        memory::DEFAULT_LIMIT,
    )?;
    let runs = run_all(scenario, &mut |_, _| {});
    let mut rows = Vec::with_capacity(runs.len());
    for (method, result) in runs {
        let baseline = matches!(method, Method::Baseline(_));
        let row = match result {
            Ok(run) => {
                let mut v = serde_json::to_value(&run.metrics).map_err(|e| SimError::Io {
                    file: "the summary".into(),
                    message: e.to_string(),
                })?;
                v["scenario"] = Value::String(scenario.name.clone());
                v["baseline"] = Value::Bool(baseline);
                v
            }
            Err(e) => serde_json::json!({
                "scheme": method.name(),
                "scenario": scenario.name,
                "baseline": baseline,
                "error": e.to_string(),
            }),
        };
        rows.push(row);
    }
    Ok(rows)
}

/// A JSON value as the Python object `json.loads` would give.
fn to_python<'py>(py: Python<'py>, value: &Value) -> PyResult<Bound<'py, PyAny>> {
    Ok(match value {
        Value::Null => py.None().into_bound(py),
        Value::Bool(b) => b.into_bound_py_any(py)?,
        Value::Number(n) => match (n.as_i64(), n.as_f64()) {
            (Some(i), _) => i.into_bound_py_any(py)?,
            (None, Some(f)) => f.into_bound_py_any(py)?,
            (None, None) => n.to_string().into_bound_py_any(py)?,
        },
        Value::String(s) => s.into_bound_py_any(py)?,
        Value::Array(items) => {
            let list = PyList::empty(py);
            for item in items {
                list.append(to_python(py, item)?)?;
            }
            list.into_any()
        }
        Value::Object(map) => {
            let dict = PyDict::new(py);
            for (k, v) in map {
                dict.set_item(k, to_python(py, v)?)?;
            }
            dict.into_any()
        }
    })
}

/// Simulates every scheme and baseline of a scenario in closed loop, as `vislink simulate`
/// does, and returns its summary rows: one dict per run (the schemes, then the baselines),
/// the objects of `vislink simulate --out DIR`'s `summary.json` (`scheme`, `s_std_px`,
/// `s_max_px`, `z_std_mm`, `z_max_mm`, `final_error_px`, `deviation_px`, `outcome`,
/// `baseline`, ...; a run that failed has `error` instead of the metrics). NaN metrics are
/// None, as in the JSON file. The traces are not returned.
///
/// `scenario` is a scenario file (TOML); `bundled` names a bundled scenario instead
/// (`paper`, `four-points`, `blackout`, ...); with neither, the bundled `paper`. The GIL is
/// released while the runs go.
///
/// Raises `VislinkError` for an unreadable or invalid scenario (file, line, key).
#[pyfunction]
#[pyo3(signature = (scenario=None, bundled=None))]
pub(crate) fn simulate<'py>(
    py: Python<'py>,
    scenario: Option<PathBuf>,
    bundled: Option<String>,
) -> PyResult<Bound<'py, PyList>> {
    if scenario.is_some() && bundled.is_some() {
        return Err(fail("give a scenario file or a bundled name, not both"));
    }
    let rows = py
        .detach(|| {
            let registry = Registry::builtin();
            let scenario = match (&scenario, &bundled) {
                (Some(path), _) => Scenario::from_file_with(path, &registry)?,
                (None, Some(name)) => Scenario::bundled_with(name, &registry)?,
                (None, None) => Scenario::bundled_with("paper", &registry)?,
            };
            rows(&scenario)
        })
        .map_err(fail)?;
    let list = PyList::empty(py);
    for row in &rows {
        list.append(to_python(py, row)?)?;
    }
    Ok(list)
}
