//! `vislink.Filter`: the live reconstructor of a setup's scheme, the extended Kalman filter
//! (`ekf`, `ekf:<scheme>`) with its covariance, fault flags and innovations.

use crate::estimator::{check_points, check_points_feature, check_substeps, values};
use crate::fail;
use numpy::{AllowTypeChange, PyArray1, PyArray2, PyArrayLike1};
use pyo3::prelude::*;
use pyo3::types::PyDict;
use std::path::PathBuf;
use vislink_core::{EstimatorConfig, Reconstructor};
use vislink_replay::ReplaySetup;
use vislink_tools::{Registry, noise};

/// The live filter of a SETUP.toml's image points with their depths, as the replay runs it
/// with `--scheme ekf`: the setup's `[noise]` table (required for a filter), robot, camera,
/// sub-steps and twist mode. Any plain scheme works too (then without covariance).
///
/// The state is `X1, Y1, Z1, X2, ...`. Every control period: `predict(inputs, period)`,
/// then, when an image came, `measure(state)` with NaN where nothing was measured (a filter
/// fuses the image's `X`, `Y` and refuses a depth after the start). Driven row by row over
/// a log, it gives the replay's estimates and 1-σ bit for bit. Not shared between threads:
/// use it from the thread that created it.
#[pyclass(module = "vislink", unsendable)]
pub(crate) struct Filter {
    reconstructor: Box<dyn Reconstructor>,
    points: usize,
    start: Vec<f64>,
    mask: Vec<bool>,
    values: Vec<f64>,
}

#[pymethods]
impl Filter {
    /// `Filter(setup, points, scheme=None, substeps=None)`: the filter of `points` image
    /// points of the setup file `setup`; `scheme` replaces the setup's (default `ekf` when
    /// the setup names none), `substeps` its sub-steps.
    #[new]
    #[pyo3(signature = (setup, points, scheme=None, substeps=None))]
    fn new(
        setup: PathBuf,
        points: usize,
        scheme: Option<String>,
        substeps: Option<usize>,
    ) -> PyResult<Self> {
        check_points(points)?;
        check_substeps(substeps)?;
        let setup = ReplaySetup::from_file_with(&setup, &Registry::builtin()).map_err(fail)?;
        check_points_feature(&setup, "filter")?;
        let scheme = scheme
            .or_else(|| setup.scheme.clone())
            .unwrap_or_else(|| "ekf".into());
        let columns: Vec<String> = (1..=points)
            .flat_map(|i| ["X", "Y", "Z"].map(|axis| format!("{axis}{i}")))
            .collect();
        let feature = setup.feature(&columns).map_err(fail)?;
        let config = EstimatorConfig {
            substeps: substeps.unwrap_or(setup.substeps),
            twist_mode: setup.twist_mode,
        };
        let reconstructor = noise::reconstructor(
            &setup.registry,
            &scheme,
            feature,
            Box::new(setup.robot.kinematics.clone()),
            config,
            setup.noise.as_ref(),
        )
        .map_err(|e| fail(format!("{}: scheme `{scheme}`: {e}", setup.file)))?;
        Ok(Filter {
            reconstructor,
            points,
            start: setup.robot.start.clone(),
            mask: vec![false; 3 * points],
            values: vec![0.0; 3 * points],
        })
    }

    /// Starts at time `t` from a full state (`3 n` values: the image and the depths, with
    /// the setup's `[noise]` uncertainties); `configuration` None is the setup robot's
    /// start.
    #[pyo3(signature = (t, state, configuration=None))]
    fn initialize(
        &mut self,
        t: f64,
        state: PyArrayLike1<'_, f64, AllowTypeChange>,
        configuration: Option<PyArrayLike1<'_, f64, AllowTypeChange>>,
    ) -> PyResult<()> {
        let state = values(&state, "state", 3 * self.points)?;
        let dim = self.start.len();
        let configuration = match configuration {
            Some(q) => values(&q, "configuration", dim)?,
            None => self.start.clone(),
        };
        let result = self.reconstructor.initialize(t, &state, &configuration);
        result.map_err(|e| self.refused(e))
    }

    /// Predicts one control period of `period` s under the robot's `inputs` (the mean by
    /// the scheme, the covariance by the linearized link and the input noise).
    fn predict(
        &mut self,
        inputs: PyArrayLike1<'_, f64, AllowTypeChange>,
        period: f64,
    ) -> PyResult<()> {
        let view = inputs.as_array();
        let inputs: Vec<f64> = view.iter().copied().collect();
        let result = self.reconstructor.predict(&inputs, period);
        result.map_err(|e| self.refused(e))
    }

    /// Fuses what was measured (`3 n` values, NaN where not measured); returns a dict:
    /// `flagged`, the points refused as faults (innovation over the gate), and `nis`, the
    /// largest normalized innovation squared (None for a plain scheme or nothing measured).
    fn measure<'py>(
        &mut self,
        py: Python<'py>,
        state: PyArrayLike1<'_, f64, AllowTypeChange>,
    ) -> PyResult<Bound<'py, PyDict>> {
        let view = state.as_array();
        if view.len() != 3 * self.points {
            return Err(fail(format!(
                "`state` has {} values, {} expected",
                view.len(),
                3 * self.points
            )));
        }
        for ((value, given), &v) in self.values.iter_mut().zip(&mut self.mask).zip(view) {
            *given = !v.is_nan();
            *value = if *given { v } else { 0.0 };
        }
        let out = PyDict::new(py);
        if !self.mask.contains(&true) {
            out.set_item("flagged", 0)?;
            out.set_item("nis", py.None())?;
            return Ok(out);
        }
        let report = self
            .reconstructor
            .apply_measurement(&self.values, &self.mask);
        let report = report.map_err(|e| self.refused(e))?;
        out.set_item("flagged", report.flagged)?;
        out.set_item("nis", report.largest_nis)?;
        Ok(out)
    }

    /// Replaces the robot's configuration by a measured one (taken as exact).
    fn set_configuration(
        &mut self,
        configuration: PyArrayLike1<'_, f64, AllowTypeChange>,
    ) -> PyResult<()> {
        let q = values(&configuration, "configuration", self.start.len())?;
        let result = self.reconstructor.set_configuration(&q);
        result.map_err(|e| self.refused(e))
    }

    /// The estimate `X1, Y1, Z1, X2, ...` (a new float64 array).
    #[getter]
    fn state<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        PyArray1::from_slice(py, self.reconstructor.state())
    }

    /// The 1-σ of every component (px, px, m), EST.csv's `sigma…` columns; NaN without a
    /// covariance.
    #[getter]
    fn sigma<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        let n = self.reconstructor.state().len();
        let sigma: Vec<f64> = (0..n)
            .map(|k| self.reconstructor.std_dev(k).unwrap_or(f64::NAN))
            .collect();
        PyArray1::from_vec(py, sigma)
    }

    /// The covariance of the state (`3 n × 3 n`), or None for a plain scheme.
    #[getter]
    fn covariance<'py>(&self, py: Python<'py>) -> PyResult<Option<Bound<'py, PyArray2<f64>>>> {
        let n = self.reconstructor.state().len();
        match self.reconstructor.covariance() {
            None => Ok(None),
            Some(p) => {
                let rows: Vec<Vec<f64>> = p.chunks_exact(n).map(<[f64]>::to_vec).collect();
                Ok(Some(PyArray2::from_vec2(py, &rows).map_err(fail)?))
            }
        }
    }

    /// The robot's configuration at the current time (a new float64 array).
    #[getter]
    fn configuration<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        PyArray1::from_slice(py, self.reconstructor.configuration())
    }

    /// The current time (s).
    #[getter]
    fn time(&self) -> f64 {
        self.reconstructor.time()
    }
}

impl Filter {
    /// The reconstructor's error, in the feature's terms.
    fn refused(&self, e: vislink_core::CoreError) -> PyErr {
        fail(e.describe(self.reconstructor.feature()))
    }
}
