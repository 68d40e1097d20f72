//! `vislink.Estimator`: the live estimator of a SETUP.toml's points, for a Python control
//! loop.

use crate::fail;
use numpy::{AllowTypeChange, PyArray1, PyArrayLike1};
use pyo3::prelude::*;
use pyo3::types::PyDict;
use std::path::PathBuf;
use std::sync::{Mutex, MutexGuard};
use vislink_core::{CoreError, EstimateStatus, EstimatorConfig, Feature, Kinematics, TwistMode};
use vislink_replay::ReplaySetup;
use vislink_tools::{Registry, noise, rules};

/// The estimator and the buffers its calls reuse.
struct Live {
    estimator: vislink_core::Estimator,
    points: usize,
    /// The setup robot's starting configuration, for an initialization that gives none.
    start: Vec<f64>,
    /// A measurement's values and mask, in the state's layout.
    values: Vec<f64>,
    mask: Vec<bool>,
}

impl Live {
    /// The estimator's error, in the feature's terms (`X2`, `point 3`).
    fn refused(&self, source: CoreError) -> PyErr {
        fail(source.describe(self.estimator.feature()))
    }
}

/// The values of a 1-D array-like (a numpy array, a list, ...) of `expected` floats named
/// `what`.
pub(crate) fn values(
    array: &PyArrayLike1<'_, f64, AllowTypeChange>,
    what: &str,
    expected: usize,
) -> PyResult<Vec<f64>> {
    let view = array.as_array();
    if view.len() != expected {
        return Err(fail(format!(
            "`{what}` has {} values, {expected} expected",
            view.len()
        )));
    }
    Ok(view.iter().copied().collect())
}

/// `points` is 1 to the replay's limit.
pub(crate) fn check_points(points: usize) -> PyResult<()> {
    if points == 0 || points > vislink_replay::MAX_POINTS {
        return Err(fail(format!(
            "`points` must be 1 to {}, got {points}",
            vislink_replay::MAX_POINTS
        )));
    }
    Ok(())
}

/// `substeps`, if given, is 1 to the tools' limit.
pub(crate) fn check_substeps(substeps: Option<usize>) -> PyResult<()> {
    if substeps.is_some_and(|n| n == 0 || n > rules::MAX_SUBSTEPS) {
        return Err(fail(format!(
            "`substeps` must be 1 to {}, got {}",
            rules::MAX_SUBSTEPS,
            substeps.unwrap_or(0)
        )));
    }
    Ok(())
}

/// The setup's feature is the image points the live classes take (`what`: `estimator`,
/// `filter`).
pub(crate) fn check_points_feature(setup: &ReplaySetup, what: &str) -> PyResult<()> {
    if setup.feature_kind != "points" {
        return Err(fail(format!(
            "{}: the live {what} takes `points`, not the feature kind `{}`",
            setup.file, setup.feature_kind
        )));
    }
    Ok(())
}

/// The setup text of a robot kind with its parameters, a camera of focal length `f` and a
/// scheme: what `from_names` and `with_feature` build their estimator from.
fn setup_text(
    robot: &str,
    scheme: &str,
    f: f64,
    substeps: usize,
    twist: &str,
    robot_params: Option<&Bound<'_, PyDict>>,
) -> PyResult<String> {
    let mut text = format!("[robot]\nkind = {}\n", toml_string(robot));
    if let Some(params) = robot_params {
        for (key, value) in params.iter() {
            let key: String = key.extract()?;
            if key.is_empty()
                || !key
                    .chars()
                    .all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-')
            {
                return Err(fail(format!("`{key}` is not a robot parameter's name")));
            }
            text.push_str(&format!("{key} = {}\n", toml_value(&value)?));
        }
    }
    text.push_str(&format!(
        "[camera]\nf = {f:?}\n[estimator]\nscheme = {}\nsubsteps = {substeps}\ntwist = {}\n",
        toml_string(scheme),
        toml_string(twist)
    ));
    Ok(text)
}

/// A TOML basic string of `text` (JSON's escapes are TOML's).
fn toml_string(text: &str) -> String {
    serde_json::Value::String(text.to_string()).to_string()
}

/// A robot parameter as a TOML value: a bool, an int, a float, a string or a list of them.
fn toml_value(value: &Bound<'_, PyAny>) -> PyResult<String> {
    if let Ok(b) = value.extract::<bool>() {
        return Ok(b.to_string());
    }
    if let Ok(i) = value.extract::<i64>() {
        return Ok(i.to_string());
    }
    if let Ok(f) = value.extract::<f64>() {
        return Ok(format!("{f:?}"));
    }
    if let Ok(s) = value.extract::<String>() {
        return Ok(toml_string(&s));
    }
    if let Ok(items) = value.extract::<Vec<Bound<'_, PyAny>>>() {
        let items: PyResult<Vec<String>> = items.iter().map(toml_value).collect();
        return Ok(format!("[{}]", items?.join(", ")));
    }
    Err(fail(format!(
        "a robot parameter must be a number, a string, a bool or a list of them, not {}",
        value.get_type().name()?
    )))
}

/// The live estimator of a SETUP.toml's image points with their depths: its `[robot]`,
/// `[camera]` and `[estimator]` scheme, sub-steps and twist mode, as `vislink replay` reads
/// them (the setup's `[feature]` must be `points`, the default).
///
/// The state is `X1, Y1, Z1, X2, Y2, Z2, ...`: pixels relative to the principal point
/// (`X = f x / z`, camera frame x right, y down, z forward) and depths in metres. Every
/// control period: `predict(inputs, period)`, then, when an image came, `measure(state)`
/// with NaN where nothing was measured. Driven row by row over a log, it gives the replay's
/// estimates bit for bit.
#[pyclass(module = "vislink")]
pub(crate) struct Estimator {
    // A pyclass may be shared between Python threads: the lock makes the estimator `Sync`.
    live: Mutex<Live>,
}

impl Estimator {
    fn live(&self) -> MutexGuard<'_, Live> {
        // A panic in a call (a bug) leaves the estimator as it was at the panic: the next
        // call's checks see it.
        self.live.lock().unwrap_or_else(|p| p.into_inner())
    }

    /// The estimator of `points` points of `setup`, its scheme and sub-steps replaced when
    /// given.
    fn of_setup(
        setup: &ReplaySetup,
        points: usize,
        scheme: Option<String>,
        substeps: Option<usize>,
    ) -> PyResult<Self> {
        check_points(points)?;
        check_points_feature(setup, "estimator")?;
        let Some(scheme) = scheme.or_else(|| setup.scheme.clone()) else {
            return Err(fail(format!(
                "{} names no `[estimator] scheme`: pass a scheme name",
                setup.file
            )));
        };
        if noise::predictor(&scheme).is_some() {
            return Err(fail(format!(
                "scheme `{scheme}` is a filter: the live estimator takes a plain scheme (the \
                 replay takes filters)"
            )));
        }
        let integrator = setup.registry.scheme(&scheme).map_err(fail)?;
        // The columns a log of these points has: the feature sizes itself from them, as in a
        // replay.
        let columns: Vec<String> = (1..=points)
            .flat_map(|i| ["X", "Y", "Z"].map(|axis| format!("{axis}{i}")))
            .collect();
        let feature = setup.feature(&columns).map_err(fail)?;
        let config = EstimatorConfig {
            substeps: substeps.unwrap_or(setup.substeps),
            twist_mode: setup.twist_mode,
        };
        let kinematics = Box::new(setup.robot.kinematics.clone());
        let estimator =
            vislink_core::Estimator::new(feature, kinematics, integrator, config).map_err(fail)?;
        Ok(Estimator {
            live: Mutex::new(Live {
                estimator,
                points,
                start: setup.robot.start.clone(),
                values: vec![0.0; 3 * points],
                mask: vec![false; 3 * points],
            }),
        })
    }
}

#[pymethods]
impl Estimator {
    /// `Estimator(setup, points, scheme=None, substeps=None)`: the estimator of `points`
    /// image points of the setup file `setup`. `scheme` replaces the setup's scheme (a plain
    /// scheme of `vislink.schemes()`: the filter is not live here); `substeps` its sub-steps
    /// per control period. Not initialized yet.
    #[new]
    #[pyo3(signature = (setup, points, scheme=None, substeps=None))]
    fn new(
        setup: PathBuf,
        points: usize,
        scheme: Option<String>,
        substeps: Option<usize>,
    ) -> PyResult<Self> {
        check_substeps(substeps)?;
        let setup = ReplaySetup::from_file_with(&setup, &Registry::builtin()).map_err(fail)?;
        Self::of_setup(&setup, points, scheme, substeps)
    }

    /// `Estimator.from_names(robot, points, scheme, f, substeps=1, twist="varying",
    /// **robot_params)`: the estimator of `points` image points on the robot kind `robot`
    /// (`vislink.robots()`) with its parameters (the `[robot]` keys of a setup: `dx`, `cx`,
    /// `cy`, `height` for `superscout`; none for `camera`), a camera of focal length `f`
    /// (px) and the scheme `scheme`, without a setup file. The same as a SETUP.toml with
    /// these tables.
    #[staticmethod]
    #[pyo3(signature = (robot, points, scheme, f, substeps=1, twist="varying", **robot_params))]
    fn from_names(
        robot: &str,
        points: usize,
        scheme: &str,
        f: f64,
        substeps: usize,
        twist: &str,
        robot_params: Option<&Bound<'_, PyDict>>,
    ) -> PyResult<Self> {
        let text = setup_text(robot, scheme, f, substeps, twist, robot_params)?;
        let setup = ReplaySetup::from_toml_str_with(&text, "<from_names>", &Registry::builtin())
            .map_err(fail)?;
        Self::of_setup(&setup, points, None, None)
    }

    /// `Estimator.with_feature(feature, robot, scheme, substeps=10, twist="varying",
    /// **robot_params)`: the estimator of a feature implemented in Python (an object with
    /// `dim`, `rate(state, twist)` and `interaction(state)`; optionally `hidden`, `names`
    /// and `check_state`) on `robot`, integrated by the plain scheme `scheme`. `robot` is a
    /// robot kind's name with its parameters, or a robot implemented in Python (`inputs` and
    /// `configuration`, lists of names; `jacobian(q)`, the 6 × m camera Jacobian;
    /// `advance(q, q_dot, dt)`; optionally `camera_pose(q)`, a 4 × 4 matrix). Each
    /// evaluation is one Python call.
    #[staticmethod]
    #[pyo3(signature = (feature, robot, scheme, substeps=10, twist="varying", **robot_params))]
    fn with_feature(
        feature: &Bound<'_, PyAny>,
        robot: &Bound<'_, PyAny>,
        scheme: &str,
        substeps: usize,
        twist: &str,
        robot_params: Option<&Bound<'_, PyDict>>,
    ) -> PyResult<Self> {
        check_substeps(Some(substeps))?;
        if noise::predictor(scheme).is_some() {
            return Err(fail(format!(
                "scheme `{scheme}` is a filter: the live estimator takes a plain scheme"
            )));
        }
        // A robot kind's name, read through a setup as the tools read it, or a Python robot.
        let (kinematics, start, config): (Box<dyn Kinematics>, Vec<f64>, EstimatorConfig) =
            match robot.extract::<String>() {
                Ok(kind) => {
                    let text = setup_text(&kind, scheme, 1.0, substeps, twist, robot_params)?;
                    let setup = ReplaySetup::from_toml_str_with(
                        &text,
                        "<with_feature>",
                        &Registry::builtin(),
                    )
                    .map_err(fail)?;
                    let config = EstimatorConfig {
                        substeps: setup.substeps,
                        twist_mode: setup.twist_mode,
                    };
                    (
                        Box::new(setup.robot.kinematics.clone()),
                        setup.robot.start.clone(),
                        config,
                    )
                }
                Err(_) => {
                    if robot_params.is_some_and(|p| !p.is_empty()) {
                        return Err(fail(
                            "a Python robot takes no robot parameters (its object holds them)",
                        ));
                    }
                    let twist_mode = match twist {
                        "varying" => TwistMode::Varying,
                        "constant" => TwistMode::Constant,
                        other => {
                            return Err(fail(format!(
                                "`twist` is \"varying\" or \"constant\", not {other:?}"
                            )));
                        }
                    };
                    let robot = crate::py_feature::PyRobot::new(robot)?;
                    let start = vec![0.0; robot.configuration_dim()];
                    let config = EstimatorConfig {
                        substeps,
                        twist_mode,
                    };
                    (Box::new(robot), start, config)
                }
            };
        let feature = crate::py_feature::PyFeature::new(feature)?;
        let dim = feature.dim();
        let integrator = Registry::builtin().scheme(scheme).map_err(fail)?;
        let estimator =
            vislink_core::Estimator::new(Box::new(feature), kinematics, integrator, config)
                .map_err(fail)?;
        Ok(Estimator {
            live: Mutex::new(Live {
                estimator,
                points: dim / 3,
                start,
                values: vec![0.0; dim],
                mask: vec![false; dim],
            }),
        })
    }

    /// Starts (or restarts) the estimation at time `t` (s) from a full image: `state` holds
    /// `X1, Y1, Z1, X2, ...` (`3 n` values). `configuration` is the robot's configuration
    /// (Super-Scout: `x, y, theta, pan`; free camera: `tx, ty, tz, qw, qx, qy, qz`); None
    /// starts from the setup robot's own start.
    #[pyo3(signature = (t, state, configuration=None))]
    fn initialize(
        &self,
        t: f64,
        state: PyArrayLike1<'_, f64, AllowTypeChange>,
        configuration: Option<PyArrayLike1<'_, f64, AllowTypeChange>>,
    ) -> PyResult<()> {
        let mut live = self.live();
        let dim = live.estimator.feature().dim();
        let state = values(&state, "state", dim)?;
        let dim = live.estimator.kinematics().configuration_dim();
        let configuration = match configuration {
            Some(q) => values(&q, "configuration", dim)?,
            None => live.start.clone(),
        };
        let result = live.estimator.initialize(t, &state, &configuration);
        result.map_err(|e| live.refused(e))
    }

    /// Predicts one control period of `period` seconds under the robot's `inputs` held over
    /// it (Super-Scout: `v, omega, varpi`; free camera: `vx, vy, vz, wx, wy, wz`). Call it
    /// every period, image or not. On failure nothing changes; a failure inside the
    /// integration marks the estimate invalid (`status`).
    fn predict(&self, inputs: PyArrayLike1<'_, f64, AllowTypeChange>, period: f64) -> PyResult<()> {
        let mut live = self.live();
        let dim = live.estimator.kinematics().input_dim();
        let view = inputs.as_array();
        if view.len() != dim {
            return Err(fail(format!(
                "`inputs` has {} values, {dim} expected",
                view.len()
            )));
        }
        let result = match view.as_slice() {
            Some(u) => live.estimator.predict(u, period),
            None => live.estimator.predict(&view.to_vec(), period),
        };
        result.map_err(|e| live.refused(e))
    }

    /// Re-anchors what an image (and a depth sensor) measured: `state` holds `X1, Y1, Z1,
    /// X2, ...` (`3 n` values) with NaN where nothing was measured, as a log's empty cells: a
    /// point whose `X`, `Y` are given gets them, a given `Z` re-anchors that depth, the rest
    /// keeps its reconstructed value. A measurement with nothing given changes nothing.
    fn measure(&self, state: PyArrayLike1<'_, f64, AllowTypeChange>) -> PyResult<()> {
        let mut live = self.live();
        let view = state.as_array();
        let dim = live.estimator.feature().dim();
        if view.len() != dim {
            return Err(fail(format!(
                "`state` has {} values, {dim} expected",
                view.len()
            )));
        }
        let Live {
            estimator,
            values,
            mask,
            ..
        } = &mut *live;
        values.copy_from_slice(estimator.state());
        let mut any = false;
        for ((value, given), &v) in values.iter_mut().zip(mask.iter_mut()).zip(view.iter()) {
            *given = !v.is_nan();
            if *given {
                *value = v;
                any = true;
            }
        }
        let refused = |e: CoreError, estimator: &vislink_core::Estimator| {
            fail(e.describe(estimator.feature()))
        };
        if !any {
            // Nothing given: nothing to re-anchor (a multistep scheme keeps its history).
            return match estimator.is_initialized() {
                true => Ok(()),
                false => Err(refused(CoreError::NotInitialized, estimator)),
            };
        }
        let result = estimator.reanchor(values, mask);
        result.map_err(|e| refused(e, estimator))
    }

    /// Replaces the robot's configuration by a measured one (e.g. the Super-Scout's
    /// `x, y, theta, pan` with the pan encoder's reading).
    fn set_configuration(
        &self,
        configuration: PyArrayLike1<'_, f64, AllowTypeChange>,
    ) -> PyResult<()> {
        let mut live = self.live();
        let dim = live.estimator.kinematics().configuration_dim();
        let q = values(&configuration, "configuration", dim)?;
        let result = live.estimator.set_configuration(&q);
        result.map_err(|e| live.refused(e))
    }

    /// The state `X1, Y1, Z1, X2, ...` at the current time (a new float64 array).
    #[getter]
    fn state<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        PyArray1::from_slice(py, self.live().estimator.state())
    }

    /// The robot's configuration at the current time (a new float64 array).
    #[getter]
    fn configuration<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        PyArray1::from_slice(py, self.live().estimator.configuration())
    }

    /// The current time `t_k` (s).
    #[getter]
    fn time(&self) -> f64 {
        self.live().estimator.time()
    }

    /// Whether `initialize` has been called.
    #[getter]
    fn initialized(&self) -> bool {
        self.live().estimator.is_initialized()
    }

    /// The number of points `n` (for a Python feature, its `dim` / 3).
    #[getter]
    fn points(&self) -> usize {
        self.live().points
    }

    /// The state's dimension (`3 n` for points; a Python feature's `dim`).
    #[getter]
    fn dim(&self) -> usize {
        self.live().estimator.feature().dim()
    }

    /// The number of the robot's inputs per period.
    #[getter]
    fn inputs(&self) -> usize {
        self.live().estimator.kinematics().input_dim()
    }

    /// The sub-steps per control period.
    #[getter]
    fn substeps(&self) -> usize {
        self.live().estimator.config().substeps
    }

    /// The estimate's health, a dict: `health` is `"valid"`, `"out-of-view"` (a
    /// reconstructed point outside the setup's `[camera] image_size`; `point` is the first
    /// one, from 0, and `since` since when, s) or `"invalid"` (a prediction failed at
    /// `since`; `reason` says why) until the next `initialize`.
    #[getter]
    fn status<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let live = self.live();
        let out = PyDict::new(py);
        match live.estimator.status() {
            EstimateStatus::Valid => {
                out.set_item("health", "valid")?;
            }
            EstimateStatus::OutOfView { component, since } => {
                out.set_item("health", "out-of-view")?;
                out.set_item("point", component / 3)?;
                out.set_item("since", *since)?;
            }
            EstimateStatus::Invalid { since, reason } => {
                out.set_item("health", "invalid")?;
                out.set_item("since", *since)?;
                out.set_item("reason", reason.describe(live.estimator.feature()))?;
            }
        }
        Ok(out)
    }

    fn __repr__(&self) -> String {
        let live = self.live();
        format!(
            "Estimator(points={}, scheme={:?}, substeps={}, t={})",
            live.points,
            live.estimator.integrator().name(),
            live.estimator.config().substeps,
            live.estimator.time()
        )
    }
}
