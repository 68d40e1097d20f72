//! `vislink.Filter`: the live reconstructor of a setup's scheme, the extended Kalman filter
//! (`ekf`, `ekf:<scheme>`) with its covariance, fault flags and innovations.

use crate::estimator::{Parts, check_points, check_points_feature, check_substeps, refusal};
use crate::py_feature::ErrorSlot;
use crate::{arrays, fail};
use numpy::{PyArray1, PyArray2, PyArrayMethods};
use pyo3::prelude::*;
use pyo3::sync::MutexExt;
use pyo3::types::PyDict;
use std::path::PathBuf;
use std::sync::{Mutex, MutexGuard};
use vislink_core::{CoreError, EstimatorConfig, Feature, Kinematics, Reconstructor};
use vislink_filter::Ekf;
use vislink_registry::{Registry, noise};
use vislink_replay::ReplaySetup;

/// The reconstructor and what its calls need.
struct LiveEstimator {
    reconstructor: Box<dyn Reconstructor + Send>,
    points: usize,
    start: Vec<f64>,
    mask: Vec<bool>,
    values: Vec<f64>,
    /// Whether `initialize` has been called (the getters refuse before).
    initialized: bool,
    /// Where a Python feature or robot leaves the exception of its failed call.
    callbacks: ErrorSlot,
}

impl LiveEstimator {
    /// The reconstructor's error, in the feature's terms.
    fn refused(&self, py: Python<'_>, e: CoreError) -> PyErr {
        refusal(py, e, self.reconstructor.feature(), &self.callbacks)
    }

    /// Refuses a read before `initialize`.
    fn started(&self, py: Python<'_>) -> PyResult<&Self> {
        match self.initialized {
            true => Ok(self),
            false => Err(self.refused(py, CoreError::NotInitialized)),
        }
    }
}

/// The reconstructor of scheme `name` (the plain estimator of a registered scheme, or the
/// extended Kalman filter of `ekf` / `ekf:<scheme>` with `noise`), as the tools build it,
/// kept `Send` so that the filter may be shared between Python threads behind its lock.
fn reconstructor(
    registry: &Registry,
    name: &str,
    feature: Box<dyn Feature>,
    kinematics: Box<dyn Kinematics>,
    config: EstimatorConfig,
    noise: Option<&noise::Noise>,
) -> Result<Box<dyn Reconstructor + Send>, String> {
    match noise::predictor(name) {
        None => {
            let integrator = registry.scheme(name).map_err(|e| e.to_string())?;
            let estimator = vislink_core::Estimator::new(feature, kinematics, integrator, config);
            Ok(Box::new(estimator.map_err(|e| e.to_string())?))
        }
        Some(scheme) => {
            let Some(noise) = noise else {
                return Err(format!(
                    "the filter `{name}` needs the `[noise]` table (at least `features_px`)"
                ));
            };
            let integrator = registry.scheme(scheme).map_err(|e| e.to_string())?;
            let ekf = Ekf::new(
                feature,
                kinematics,
                integrator,
                noise.filter_config(config.substeps, config.twist_mode),
                noise.model,
            );
            Ok(Box::new(ekf.map_err(|e| e.to_string())?))
        }
    }
}

/// The live filter of a SETUP.toml's image points with their depths, as the replay runs it
/// with `--scheme ekf`: the setup's `[noise]` table (required for a filter), robot, camera,
/// sub-steps and twist mode. Any plain scheme works too (then without covariance).
///
/// The state is `X1, Y1, Z1, X2, ...`. Every control period: `predict(inputs, period)`,
/// then, when an image came, `measure(state)` with NaN where nothing was measured. Driven
/// row by row over a log, it gives the replay's estimates and 1-σ bit for bit. It may be
/// shared between threads: its calls are serialized by a lock, waited for with the GIL
/// released.
#[pyclass(module = "vislink")]
pub(crate) struct Filter {
    live: Mutex<LiveEstimator>,
}

impl Filter {
    /// The filter, locked with the GIL released while waiting (see `Estimator::live`).
    fn live(&self, py: Python<'_>) -> MutexGuard<'_, LiveEstimator> {
        self.live
            .lock_py_attached(py)
            .unwrap_or_else(|p| p.into_inner())
    }

    fn of(
        reconstructor: Box<dyn Reconstructor + Send>,
        start: Vec<f64>,
        callbacks: ErrorSlot,
    ) -> Self {
        let dim = reconstructor.feature().dim();
        Filter {
            live: Mutex::new(LiveEstimator {
                reconstructor,
                points: dim / 3,
                start,
                mask: vec![false; dim],
                values: vec![0.0; dim],
                initialized: false,
                callbacks,
            }),
        }
    }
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
        let feature = setup
            .feature(&vislink_replay::point_columns(points))
            .map_err(fail)?;
        let config = EstimatorConfig {
            substeps: substeps.unwrap_or(setup.substeps),
            twist_mode: setup.twist_mode,
        };
        let reconstructor = reconstructor(
            &setup.registry,
            &scheme,
            feature,
            Box::new(setup.robot.kinematics.clone()),
            config,
            setup.noise.as_ref(),
        )
        .map_err(|e| fail(format!("{}: scheme `{scheme}`: {e}", setup.file)))?;
        Ok(Self::of(
            reconstructor,
            setup.robot.start.clone(),
            ErrorSlot::default(),
        ))
    }

    /// `Filter.with_feature(feature, robot, scheme="ekf", substeps=10, twist="varying",
    /// noise=None, **robot_params)`: the filter of a feature implemented in Python (the
    /// contract of `Estimator.with_feature`); `noise` holds the `[noise]` keys of a setup
    /// (`features_px`, `inputs_rel`, `depth_rel`, `false_alarm`), required for a filter.
    #[staticmethod]
    #[pyo3(signature = (feature, robot, scheme="ekf", substeps=10, twist="varying", noise=None, **robot_params))]
    fn with_feature(
        feature: &Bound<'_, PyAny>,
        robot: &Bound<'_, PyAny>,
        scheme: &str,
        substeps: usize,
        twist: &str,
        noise: Option<&Bound<'_, PyDict>>,
        robot_params: Option<&Bound<'_, PyDict>>,
    ) -> PyResult<Self> {
        let call = "Filter.with_feature";
        let Parts {
            feature,
            kinematics,
            start,
            config,
            errors,
            noise,
        } = crate::estimator::python_parts(
            call,
            feature,
            robot,
            (substeps, twist),
            robot_params,
            noise,
        )?;
        let registry = Registry::builtin();
        let reconstructor = reconstructor(
            &registry,
            scheme,
            feature,
            kinematics,
            config,
            noise.as_ref(),
        )
        .map_err(|e| fail(format!("{call}: scheme `{scheme}`: {e}")))?;
        Ok(Self::of(reconstructor, start, errors))
    }

    /// Starts at time `t` from a full state (the image and the depths, with the setup's
    /// `[noise]` uncertainties); `configuration` None is the setup robot's start.
    #[pyo3(signature = (t, state, configuration=None))]
    fn initialize(
        &self,
        py: Python<'_>,
        t: f64,
        state: &Bound<'_, PyAny>,
        configuration: Option<&Bound<'_, PyAny>>,
    ) -> PyResult<()> {
        let mut live = self.live(py);
        let state = arrays::vector(state, "state", live.values.len())?;
        let configuration = match configuration {
            Some(q) => arrays::vector(q, "configuration", live.start.len())?,
            None => live.start.clone(),
        };
        let result = live.reconstructor.initialize(t, &state, &configuration);
        result.map_err(|e| live.refused(py, e))?;
        live.initialized = true;
        Ok(())
    }

    /// Predicts one control period of `period` s under the robot's `inputs` (the mean by
    /// the scheme, the covariance by the linearized link and the input noise).
    fn predict(&self, py: Python<'_>, inputs: &Bound<'_, PyAny>, period: f64) -> PyResult<()> {
        let mut live = self.live(py);
        let inputs = arrays::floats(inputs, "inputs")?;
        if inputs.shape.len() != 1 {
            return Err(fail(format!(
                "`inputs` must be 1-D (one value per robot input), got shape {}",
                arrays::shape_text(&inputs.shape)
            )));
        }
        let result = live.reconstructor.predict(&inputs.values, period);
        result.map_err(|e| live.refused(py, e))
    }

    /// Fuses what was measured (NaN where not measured); returns a dict: `flagged`, the
    /// points refused as faults, and `nis`, the largest normalized innovation squared (None
    /// for a plain scheme or nothing measured).
    fn measure<'py>(
        &self,
        py: Python<'py>,
        state: &Bound<'_, PyAny>,
    ) -> PyResult<Bound<'py, PyDict>> {
        let mut live = self.live(py);
        let given = arrays::vector(state, "state", live.values.len())?;
        live.started(py)?;
        let LiveEstimator {
            reconstructor,
            mask,
            values,
            callbacks,
            ..
        } = &mut *live;
        for ((value, measured), &v) in values.iter_mut().zip(mask.iter_mut()).zip(&given) {
            *measured = !v.is_nan();
            *value = if *measured { v } else { 0.0 };
        }
        let out = PyDict::new(py);
        if !mask.contains(&true) {
            out.set_item("flagged", 0)?;
            out.set_item("nis", py.None())?;
            return Ok(out);
        }
        let report = reconstructor.apply_measurement(values, mask);
        let report = report.map_err(|e| refusal(py, e, reconstructor.feature(), callbacks))?;
        out.set_item("flagged", report.flagged)?;
        out.set_item("nis", report.largest_nis)?;
        Ok(out)
    }

    /// Replaces the robot's configuration by a measured one (taken as exact).
    fn set_configuration(&self, py: Python<'_>, configuration: &Bound<'_, PyAny>) -> PyResult<()> {
        let mut live = self.live(py);
        let q = arrays::vector(configuration, "configuration", live.start.len())?;
        let result = live.reconstructor.set_configuration(&q);
        result.map_err(|e| live.refused(py, e))
    }

    /// The estimate `X1, Y1, Z1, X2, ...` (a new float64 array); raises before
    /// `initialize`.
    #[getter]
    fn state<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let live = self.live(py);
        let live = live.started(py)?;
        Ok(PyArray1::from_slice(py, live.reconstructor.state()))
    }

    /// The 1-σ of every component (px, px, m), EST.csv's `sigma…` columns; NaN without a
    /// covariance; raises before `initialize`.
    #[getter]
    fn sigma<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let live = self.live(py);
        let live = live.started(py)?;
        let n = live.reconstructor.state().len();
        let sigma: Vec<f64> = (0..n)
            .map(|k| live.reconstructor.std_dev(k).unwrap_or(f64::NAN))
            .collect();
        Ok(PyArray1::from_vec(py, sigma))
    }

    /// The covariance of the state (`dim × dim`), or None for a plain scheme; raises before
    /// `initialize`.
    #[getter]
    fn covariance<'py>(&self, py: Python<'py>) -> PyResult<Option<Bound<'py, PyArray2<f64>>>> {
        let live = self.live(py);
        let live = live.started(py)?;
        let n = live.reconstructor.state().len();
        match live.reconstructor.covariance() {
            None => Ok(None),
            Some(p) => PyArray1::from_slice(py, p).reshape([n, n]).map(Some),
        }
    }

    /// The robot's configuration at the current time; raises before `initialize`.
    #[getter]
    fn configuration<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let live = self.live(py);
        let live = live.started(py)?;
        Ok(PyArray1::from_slice(py, live.reconstructor.configuration()))
    }

    /// The current time (s); raises before `initialize`.
    #[getter]
    fn time(&self, py: Python<'_>) -> PyResult<f64> {
        let live = self.live(py);
        Ok(live.started(py)?.reconstructor.time())
    }

    /// Whether `initialize` has been called.
    #[getter]
    fn initialized(&self, py: Python<'_>) -> bool {
        self.live(py).initialized
    }

    /// The number of points (a Python feature's `dim` / 3).
    #[getter]
    fn points(&self, py: Python<'_>) -> usize {
        self.live(py).points
    }
}
