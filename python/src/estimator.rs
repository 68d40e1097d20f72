//! `vislink.Estimator`: the live estimator of a SETUP.toml's points, for a Python control
//! loop.

use crate::py_feature::ErrorSlot;
use crate::{arrays, fail};
use numpy::{PyArray1, PyArray2, PyArrayMethods};
use pyo3::prelude::*;
use pyo3::sync::MutexExt;
use pyo3::types::PyDict;
use std::path::PathBuf;
use std::sync::{Mutex, MutexGuard};
use vislink_core::{
    CoreError, EstimateStatus, EstimatorConfig, Feature, Kinematics, Reconstructor,
};
use vislink_registry::{Registry, noise};
use vislink_replay::{LiveArgument, LivePoints, ReplayError, ReplaySetup, live_points};

/// The estimator and the buffers its calls reuse.
struct LiveEstimator {
    estimator: vislink_core::Estimator,
    points: usize,
    /// The setup robot's starting configuration, for an initialization that gives none.
    start: Vec<f64>,
    /// A measurement's values and mask, in the state's layout.
    values: Vec<f64>,
    mask: Vec<bool>,
    /// Where a Python feature or robot leaves the exception of its failed call.
    callbacks: ErrorSlot,
}

impl LiveEstimator {
    /// The estimator's error, in the feature's terms (`X2`, `point 3`).
    fn refused(&self, py: Python<'_>, source: CoreError) -> PyErr {
        refusal(py, source, self.estimator.feature(), &self.callbacks)
    }
}

/// A reconstructor's refusal as Python's error: `NotInitializedError` for a call before
/// the start, else `VislinkError` in the feature's terms, with the exception a Python
/// callback raised (if one did) as its `__cause__`, traceback included.
pub(crate) fn refusal(
    py: Python<'_>,
    source: CoreError,
    feature: &dyn Feature,
    callbacks: &ErrorSlot,
) -> PyErr {
    let error = match source {
        CoreError::NotInitialized => crate::not_initialized(py, source.describe(feature)),
        _ => fail(source.describe(feature)),
    };
    if let Some(cause) = crate::py_feature::take_error(callbacks) {
        error.set_cause(py, Some(cause));
    }
    error
}

/// A refusal of the shared live builder in Python's terms: the argument named as in the
/// call (`points`, `substeps`), the message of the setup otherwise.
fn live_error(error: ReplayError) -> PyErr {
    match error {
        ReplayError::LiveArgument {
            argument: argument @ (LiveArgument::Points | LiveArgument::Substeps),
            message,
        } => {
            let name = if argument == LiveArgument::Points {
                "points"
            } else {
                "substeps"
            };
            fail(format!("`{name}` {message}"))
        }
        other => fail(other),
    }
}

/// `points` is 1 to the replay's limit.
pub(crate) fn check_points(points: usize) -> PyResult<()> {
    vislink_replay::check_live_points(points).map_err(live_error)
}

/// `substeps`, if given, is 1 to the tools' limit.
pub(crate) fn check_substeps(substeps: Option<usize>) -> PyResult<()> {
    vislink_replay::check_live_substeps(substeps).map_err(live_error)
}

/// The setup's feature is the image points the live classes take (`what`: `estimator`,
/// `filter`).
pub(crate) fn check_points_feature(setup: &ReplaySetup, what: &str) -> PyResult<()> {
    vislink_replay::check_live_feature(setup, what).map_err(live_error)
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
    live: Mutex<LiveEstimator>,
}

impl Estimator {
    /// The estimator, locked with the GIL released while waiting: a call that holds the lock
    /// and waits for the GIL (a Python feature's callback) never waits on a thread that
    /// holds the GIL and waits for the lock.
    fn live(&self, py: Python<'_>) -> MutexGuard<'_, LiveEstimator> {
        // A panic in a call (a bug) leaves the estimator as it was at the panic: the next
        // call's checks see it.
        self.live
            .lock_py_attached(py)
            .unwrap_or_else(|p| p.into_inner())
    }

    /// The estimator of `points` points of `setup`, its scheme and sub-steps replaced when
    /// given.
    fn of_setup(
        setup: &ReplaySetup,
        points: usize,
        scheme: Option<String>,
        substeps: Option<usize>,
    ) -> PyResult<Self> {
        let LivePoints {
            estimator, start, ..
        } = live_points(setup, points, scheme.as_deref(), substeps).map_err(live_error)?;
        Ok(Estimator {
            live: Mutex::new(LiveEstimator {
                estimator,
                points,
                start,
                values: vec![0.0; 3 * points],
                mask: vec![false; 3 * points],
                callbacks: ErrorSlot::default(),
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
        let setup = ReplaySetup::from_toml_str_with(&text, SETUP_NAME, &Registry::builtin())
            .map_err(|e| setup_error(&e, "Estimator.from_names"))?;
        Self::of_setup(&setup, points, None, None)
    }

    /// `Estimator.with_feature(feature, robot, scheme, substeps=10, twist="varying",
    /// **robot_params)`: the estimator of a feature implemented in Python on `robot`,
    /// integrated by the plain scheme `scheme` (see [`python_parts`] for the contracts).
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
        if noise::predictor(scheme).is_some() {
            return Err(fail(format!(
                "scheme `{scheme}` is a filter: the live estimator takes a plain scheme \
                 (`Filter.with_feature` takes the filter)"
            )));
        }
        let parts = python_parts(
            "Estimator.with_feature",
            feature,
            robot,
            (substeps, twist),
            robot_params,
            None,
        )?;
        let dim = parts.feature.dim();
        let integrator = Registry::builtin().scheme(scheme).map_err(fail)?;
        let estimator =
            vislink_core::Estimator::new(parts.feature, parts.kinematics, integrator, parts.config)
                .map_err(fail)?;
        Ok(Estimator {
            live: Mutex::new(LiveEstimator {
                estimator,
                points: dim / 3,
                start: parts.start,
                values: vec![0.0; dim],
                mask: vec![false; dim],
                callbacks: parts.errors,
            }),
        })
    }

    /// Starts (or restarts) the estimation at time `t` (s) from a full image.
    #[pyo3(signature = (t, state, configuration=None))]
    fn initialize(
        &self,
        py: Python<'_>,
        t: f64,
        state: &Bound<'_, PyAny>,
        configuration: Option<&Bound<'_, PyAny>>,
    ) -> PyResult<()> {
        let mut live = self.live(py);
        let dim = live.estimator.feature().dim();
        let state = arrays::vector(state, "state", dim)?;
        let dim = live.estimator.kinematics().configuration_dim();
        let configuration = match configuration {
            Some(q) => arrays::vector(q, "configuration", dim)?,
            None => live.start.clone(),
        };
        let result = live.estimator.initialize(t, &state, &configuration);
        result.map_err(|e| live.refused(py, e))
    }

    /// Predicts one control period of `period` seconds under the robot's `inputs`.
    fn predict(&self, py: Python<'_>, inputs: &Bound<'_, PyAny>, period: f64) -> PyResult<()> {
        let mut live = self.live(py);
        let dim = live.estimator.kinematics().input_dim();
        let inputs = arrays::vector(inputs, "inputs", dim)?;
        let result = live.estimator.predict(&inputs, period);
        result.map_err(|e| live.refused(py, e))
    }

    /// Predicts `k` control periods in one call: `inputs` is `k × m` (one row per period, a
    /// single row as `(m,)`), `periods` the `k` durations or one for all. Returns the states
    /// after each period, `k × dim`. Stops at the first refusal (the periods before it are
    /// applied, as `k` calls of `predict` would).
    fn predict_many<'py>(
        &self,
        py: Python<'py>,
        inputs: &Bound<'_, PyAny>,
        periods: &Bound<'_, PyAny>,
    ) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let mut live = self.live(py);
        let m = live.estimator.kinematics().input_dim();
        let (inputs, k) = arrays::rows(inputs, "inputs", m)?;
        let periods = match arrays::floats(periods, "periods")? {
            arrays::Floats { shape, values } if shape.is_empty() => vec![values[0]; k],
            arrays::Floats { shape, values } if shape == [k] => values,
            arrays::Floats { shape, .. } => {
                return Err(fail(format!(
                    "`periods` must be one duration or {k} (one per row of `inputs`), got \
                     shape {}",
                    arrays::shape_text(&shape)
                )));
            }
        };
        let dim = live.estimator.feature().dim();
        let mut states = Vec::with_capacity(k * dim);
        let estimator = &mut live.estimator;
        let result = py.detach(|| {
            for (row, &period) in inputs.chunks_exact(m).zip(&periods) {
                estimator.predict(row, period)?;
                states.extend_from_slice(estimator.state());
            }
            Ok(())
        });
        result.map_err(|e| live.refused(py, e))?;
        PyArray1::from_vec(py, states).reshape([k, dim])
    }

    /// Re-anchors what an image measured: NaN where nothing was measured.
    fn measure(&self, py: Python<'_>, state: &Bound<'_, PyAny>) -> PyResult<()> {
        let mut live = self.live(py);
        let dim = live.estimator.feature().dim();
        let given = arrays::vector(state, "state", dim)?;
        let LiveEstimator {
            estimator,
            values,
            mask,
            callbacks,
            ..
        } = &mut *live;
        if !estimator.is_initialized() {
            let error = CoreError::NotInitialized;
            return Err(refusal(py, error, estimator.feature(), callbacks));
        }
        values.copy_from_slice(estimator.state());
        let mut any = false;
        for ((value, measured), &v) in values.iter_mut().zip(mask.iter_mut()).zip(&given) {
            *measured = !v.is_nan();
            if *measured {
                *value = v;
                any = true;
            }
        }
        if !any {
            // Nothing given: nothing to re-anchor (a multistep scheme keeps its history).
            return Ok(());
        }
        let result = estimator.reanchor(values, mask);
        result.map_err(|e| refusal(py, e, estimator.feature(), callbacks))
    }

    /// Replaces the robot's configuration by a measured one.
    fn set_configuration(&self, py: Python<'_>, configuration: &Bound<'_, PyAny>) -> PyResult<()> {
        let mut live = self.live(py);
        let dim = live.estimator.kinematics().configuration_dim();
        let q = arrays::vector(configuration, "configuration", dim)?;
        let result = live.estimator.set_configuration(&q);
        result.map_err(|e| live.refused(py, e))
    }

    /// The state at the current time (a new float64 array); raises before `initialize`.
    #[getter]
    fn state<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let live = self.live(py);
        if !live.estimator.is_initialized() {
            return Err(live.refused(py, CoreError::NotInitialized));
        }
        Ok(PyArray1::from_slice(py, live.estimator.state()))
    }

    /// The robot's configuration at the current time; raises before `initialize`.
    #[getter]
    fn configuration<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let live = self.live(py);
        if !live.estimator.is_initialized() {
            return Err(live.refused(py, CoreError::NotInitialized));
        }
        Ok(PyArray1::from_slice(py, live.estimator.configuration()))
    }

    /// The current time `t_k` (s); raises before `initialize`.
    #[getter]
    fn time(&self, py: Python<'_>) -> PyResult<f64> {
        let live = self.live(py);
        if !live.estimator.is_initialized() {
            return Err(live.refused(py, CoreError::NotInitialized));
        }
        Ok(live.estimator.time())
    }

    /// Whether `initialize` has been called.
    #[getter]
    fn initialized(&self, py: Python<'_>) -> bool {
        self.live(py).estimator.is_initialized()
    }

    /// The number of points `n` (for a Python feature, its `dim` / 3).
    #[getter]
    fn points(&self, py: Python<'_>) -> usize {
        self.live(py).points
    }

    /// The state's dimension (`3 n` for points; a Python feature's `dim`).
    #[getter]
    fn dim(&self, py: Python<'_>) -> usize {
        self.live(py).estimator.feature().dim()
    }

    /// The number of the robot's inputs per period.
    #[getter]
    fn inputs(&self, py: Python<'_>) -> usize {
        self.live(py).estimator.kinematics().input_dim()
    }

    /// The sub-steps per control period.
    #[getter]
    fn substeps(&self, py: Python<'_>) -> usize {
        self.live(py).estimator.config().substeps
    }

    /// The estimate's health, a dict (`health`: `valid`, `out-of-view`, `invalid`).
    #[getter]
    fn status<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let live = self.live(py);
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

    fn __repr__(&self, py: Python<'_>) -> String {
        let live = self.live(py);
        format!(
            "Estimator(points={}, scheme={:?}, substeps={}, t={})",
            live.points,
            live.estimator.integrator().name(),
            live.estimator.config().substeps,
            live.estimator.time()
        )
    }
}

/// The name the binding gives the setup text it builds from arguments; messages citing it
/// are rewritten in the arguments' terms ([`setup_error`]).
const SETUP_NAME: &str = "<arguments>";

/// A setup error of the text built from `call`'s arguments, in the arguments' terms: no
/// file position, `robot.dx` as the robot parameter `dx`, `estimator.scheme` as `scheme`.
pub(crate) fn setup_error(error: &impl std::fmt::Display, call: &str) -> PyErr {
    let text = error.to_string();
    let mut message = text.as_str();
    if let Some(rest) = message.strip_prefix(SETUP_NAME) {
        // `:line:column: ` after the name.
        let rest = rest.trim_start_matches(|c: char| c == ':' || c.is_ascii_digit());
        message = rest.trim_start();
    }
    let message = message
        .replace("key `robot.", "robot parameter `")
        .replace("key `camera.f`", "argument `f`")
        .replace("key `camera.", "camera parameter `")
        .replace("key `estimator.", "argument `")
        .replace(SETUP_NAME, call);
    fail(format!("{call}: {message}"))
}

/// A feature, a robot and a configuration from Python arguments.
pub(crate) struct Parts {
    pub(crate) feature: Box<dyn Feature>,
    pub(crate) kinematics: Box<dyn Kinematics>,
    pub(crate) start: Vec<f64>,
    pub(crate) config: EstimatorConfig,
    pub(crate) errors: ErrorSlot,
    pub(crate) noise: Option<noise::Noise>,
}

/// The parts of `call` over a feature implemented in Python: an object with `dim`,
/// `rate(state, twist)` (all `dim` rates in one call: numpy arrays in and out, one call
/// per stage of the scheme) and `interaction(state)` (`dim × 6`); optionally `hidden`,
/// `names`, `check_state(state)` and `displace(state, motion)` (the state after the rigid
/// camera motion `motion`, a 4 × 4 matrix: the new camera pose in the old camera frame; what
/// `exact` and `held-twist` need). `robot` is a robot kind's name with its parameters
/// `robot_params`, or a robot implemented in Python (`inputs`, `configuration`,
/// `jacobian(q)`, `advance(q, q_dot, dt)`; optionally `camera_pose(q)`). `noise` (a filter's
/// `[noise]` keys) is read with the robot.
pub(crate) fn python_parts(
    call: &str,
    feature: &Bound<'_, PyAny>,
    robot: &Bound<'_, PyAny>,
    (substeps, twist): (usize, &str),
    robot_params: Option<&Bound<'_, PyDict>>,
    noise: Option<&Bound<'_, PyDict>>,
) -> PyResult<Parts> {
    check_substeps(Some(substeps))?;
    let errors = ErrorSlot::default();
    let kind = robot.extract::<String>().ok();
    let mut text = setup_text(
        kind.as_deref().unwrap_or("camera"),
        "rk4",
        1.0,
        substeps,
        twist,
        robot_params.filter(|_| kind.is_some()),
    )?;
    if let Some(noise) = noise {
        text.push_str("[noise]\n");
        push_table(&mut text, noise)?;
    }
    let setup = ReplaySetup::from_toml_str_with(&text, SETUP_NAME, &Registry::builtin())
        .map_err(|e| setup_error(&e, call))?;
    let config = EstimatorConfig {
        substeps: setup.substeps,
        twist_mode: setup.twist_mode,
    };
    let (kinematics, start): (Box<dyn Kinematics>, Vec<f64>) = match kind {
        Some(_) => (
            Box::new(setup.robot.kinematics.clone()),
            setup.robot.start.clone(),
        ),
        None => {
            if robot_params.is_some_and(|p| !p.is_empty()) {
                return Err(fail(format!(
                    "{call}: a Python robot takes no robot parameters (its object holds them)"
                )));
            }
            let robot = crate::py_feature::PyRobot::new(robot, errors.clone())?;
            let start = vec![0.0; robot.configuration_dim()];
            (Box::new(robot), start)
        }
    };
    let feature = crate::py_feature::PyFeature::new(feature, errors.clone())?;
    Ok(Parts {
        feature: Box::new(feature),
        kinematics,
        start,
        config,
        errors,
        noise: setup.noise,
    })
}

/// Appends the entries of `table` as TOML `key = value` lines.
fn push_table(text: &mut String, table: &Bound<'_, PyDict>) -> PyResult<()> {
    for (key, value) in table.iter() {
        let key: String = key.extract()?;
        if key.is_empty()
            || !key
                .chars()
                .all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-')
        {
            return Err(fail(format!("`{key}` is not a parameter's name")));
        }
        text.push_str(&format!("{key} = {}\n", toml_value(&value)?));
    }
    Ok(())
}
