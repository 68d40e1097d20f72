//! A feature implemented in Python: an object with `dim`, `rate(state, twist)` and
//! `interaction(state)`, integrated by any scheme like a built-in feature.

use numpy::{AllowTypeChange, PyArray1, PyArray2, PyArrayLike1, PyArrayLike2};
use pyo3::prelude::*;
use std::sync::{Arc, Mutex};
use vislink_core::{ComponentKind, CoreError, Feature, Twist};

/// Where a Python feature or robot keeps the exception of its last failed call, for the
/// estimator to chain as the `__cause__` of the error it raises (the traceback kept).
pub(crate) type ErrorSlot = Arc<Mutex<Option<PyErr>>>;

/// The exception left in `slot`, if any (the slot emptied).
pub(crate) fn take_error(slot: &ErrorSlot) -> Option<PyErr> {
    slot.lock().unwrap_or_else(|p| p.into_inner()).take()
}

/// Keeps `error` in `slot` for the estimator's message and returns the core's error naming
/// `by`'s method.
fn keep(slot: &ErrorSlot, by: &str, method: &str, error: PyErr) -> CoreError {
    let message = Python::attach(|py| {
        let name = error
            .get_type(py)
            .name()
            .map(|n| n.to_string())
            .unwrap_or_else(|_| "Exception".into());
        format!("{name}: {}", error.value(py))
    });
    *slot.lock().unwrap_or_else(|p| p.into_inner()) = Some(error);
    CoreError::Reconstruction {
        by: format!("{by}.{method}"),
        message,
    }
}

/// A Python object as a [`Feature`]. Every rate is one Python call (the GIL taken, two numpy
/// arrays made, one read back): a prototype's cost, measured in the book's Python chapter.
///
/// The object has `dim` (an int: the state's size), `rate(state, twist)` returning `dim`
/// values (`twist` is `[Vx, Vy, Vz, Ωx, Ωy, Ωz]`, camera frame), `interaction(state)`
/// returning a `dim × 6` array; optionally `hidden` (the indices of components the image
/// does not measure, e.g. depths), `names` (one per component) and `check_state(state)`
/// (raising on a state outside the feature's domain).
pub(crate) struct PyFeature {
    object: Py<PyAny>,
    name: String,
    dim: usize,
    kinds: Vec<ComponentKind>,
    names: Vec<String>,
    checks: bool,
    /// Whether the object has `displace(state, motion)`, the exact rigid motion.
    displaces: bool,
    errors: ErrorSlot,
}

impl PyFeature {
    /// Reads the object's description once; its failed calls leave their exception in
    /// `errors`.
    pub(crate) fn new(object: &Bound<'_, PyAny>, errors: ErrorSlot) -> PyResult<Self> {
        let fail = |what: &str| crate::fail(format!("the Python feature {what}"));
        let dim: usize = object
            .getattr("dim")
            .and_then(|d| d.extract())
            .map_err(|_| fail("has no integer `dim`"))?;
        if dim == 0 || dim > 3 * vislink_replay::MAX_POINTS {
            return Err(fail(&format!(
                "has `dim` = {dim}: it must be 1 to {}",
                3 * vislink_replay::MAX_POINTS
            )));
        }
        for method in ["rate", "interaction"] {
            if !object.hasattr(method)? {
                return Err(fail(&format!("has no method `{method}`")));
            }
        }
        let mut kinds = vec![ComponentKind::Measured; dim];
        if let Ok(hidden) = object.getattr("hidden") {
            let hidden: Vec<usize> = hidden
                .extract()
                .map_err(|_| fail("has a `hidden` that is not a list of indices"))?;
            for i in hidden {
                *kinds
                    .get_mut(i)
                    .ok_or_else(|| fail(&format!("hides component {i} of {dim}")))? =
                    ComponentKind::Hidden;
            }
        }
        let names = match object.getattr("names") {
            Ok(names) => {
                let names: Vec<String> = names
                    .extract()
                    .map_err(|_| fail("has `names` that are not a list of strings"))?;
                if names.len() != dim {
                    return Err(fail(&format!(
                        "has {} names for {dim} components",
                        names.len()
                    )));
                }
                names
            }
            Err(_) => (0..dim).map(|i| format!("s{i}")).collect(),
        };
        let name = object
            .get_type()
            .name()
            .map(|n| n.to_string())
            .unwrap_or_else(|_| "feature".into());
        Ok(PyFeature {
            object: object.clone().unbind(),
            name: format!("python:{name}"),
            dim,
            kinds,
            names,
            checks: object.hasattr("check_state")?,
            displaces: object.hasattr("displace")?,
            errors,
        })
    }

    /// A wrong result of `method`, as the core's error.
    fn refused(&self, method: &str, error: impl std::fmt::Display) -> CoreError {
        CoreError::Reconstruction {
            by: format!("{}.{method}", self.name),
            message: error.to_string(),
        }
    }

    /// An exception raised by `method`, kept for the caller's `__cause__`.
    fn raised(&self, method: &str, error: PyErr) -> CoreError {
        keep(&self.errors, &self.name, method, error)
    }

    /// Copies the `dim` values `result` (a 1-D array-like) of `method` into `out`.
    fn read_state(
        &self,
        method: &str,
        result: &Bound<'_, PyAny>,
        out: &mut [f64],
    ) -> Result<(), CoreError> {
        let values: PyArrayLike1<'_, f64, AllowTypeChange> =
            result.extract().map_err(|e| self.refused(method, e))?;
        let values = values.as_array();
        if values.len() != self.dim {
            return Err(self.refused(
                method,
                format!(
                    "returned {} values for {} components",
                    values.len(),
                    self.dim
                ),
            ));
        }
        for (o, v) in out.iter_mut().zip(values.iter()) {
            *o = *v;
        }
        Ok(())
    }
}

impl Feature for PyFeature {
    fn name(&self) -> String {
        self.name.clone()
    }

    fn dim(&self) -> usize {
        self.dim
    }

    fn component_kind(&self, index: usize) -> ComponentKind {
        self.kinds[index]
    }

    fn component_name(&self, index: usize) -> String {
        self.names[index].clone()
    }

    fn check_state(&self, state: &[f64]) -> Result<(), CoreError> {
        CoreError::check_len("state", self.dim, state)?;
        CoreError::check_finite("state", state)?;
        if !self.checks {
            return Ok(());
        }
        Python::attach(|py| {
            let array = PyArray1::from_slice(py, state);
            self.object
                .bind(py)
                .call_method1("check_state", (array,))
                .map(|_| ())
                .map_err(|e| self.raised("check_state", e))
        })
    }

    fn rate(&self, state: &[f64], twist: &Twist, out: &mut [f64]) -> Result<(), CoreError> {
        CoreError::check_len("state", self.dim, state)?;
        CoreError::check_len("rate output", self.dim, out)?;
        Python::attach(|py| {
            let s = PyArray1::from_slice(py, state);
            let v = PyArray1::from_slice(py, &twist.to_array());
            let result = self
                .object
                .bind(py)
                .call_method1("rate", (s, v))
                .map_err(|e| self.raised("rate", e))?;
            self.read_state("rate", &result, out)
        })
    }

    fn displace(
        &self,
        state: &mut [f64],
        motion: &nalgebra::Isometry3<f64>,
    ) -> Result<(), CoreError> {
        if !self.displaces {
            return Err(CoreError::Unsupported {
                what: "the exact rigid displacement (a `displace(state, motion)` method)",
                by: self.name.clone(),
            });
        }
        CoreError::check_len("state", self.dim, state)?;
        let m = motion.to_homogeneous();
        Python::attach(|py| {
            let s = PyArray1::from_slice(py, state);
            let rows: Vec<Vec<f64>> = (0..4)
                .map(|r| (0..4).map(|c| m[(r, c)]).collect())
                .collect();
            let motion = PyArray2::from_vec2(py, &rows).map_err(|e| self.refused("displace", e))?;
            let result = self
                .object
                .bind(py)
                .call_method1("displace", (s, motion))
                .map_err(|e| self.raised("displace", e))?;
            let mut out = vec![0.0; self.dim];
            self.read_state("displace", &result, &mut out)?;
            state.copy_from_slice(&out);
            Ok(())
        })
    }

    fn interaction(&self, state: &[f64], out: &mut [f64]) -> Result<(), CoreError> {
        CoreError::check_len("state", self.dim, state)?;
        CoreError::check_len("interaction output", 6 * self.dim, out)?;
        Python::attach(|py| {
            let s = PyArray1::from_slice(py, state);
            let result = self
                .object
                .bind(py)
                .call_method1("interaction", (s,))
                .map_err(|e| self.raised("interaction", e))?;
            let rows: PyArrayLike2<'_, f64, AllowTypeChange> = result
                .extract()
                .map_err(|e| self.refused("interaction", e))?;
            let rows = rows.as_array();
            if rows.shape() != [self.dim, 6] {
                return Err(self.refused(
                    "interaction",
                    format!(
                        "returned shape {:?}, ({}, 6) expected",
                        rows.shape(),
                        self.dim
                    ),
                ));
            }
            for (o, v) in out.iter_mut().zip(rows.iter()) {
                *o = *v;
            }
            Ok(())
        })
    }
}

/// A Python object as a robot ([`Kinematics`](vislink_core::Kinematics)): `inputs` and
/// `configuration` (lists of names, one per input and configuration variable),
/// `jacobian(q)` (the `6 × m` camera Jacobian, rows `Vx, Vy, Vz, Ωx, Ωy, Ωz` in the camera
/// frame) and `advance(q, q_dot, dt)` (the configuration after `dt` seconds under held
/// inputs); optionally `camera_pose(q)` (a 4 × 4 homogeneous matrix, camera to world),
/// which only a simulation's truth needs. Each call is one Python call.
pub(crate) struct PyRobot {
    object: Py<PyAny>,
    name: String,
    inputs: Vec<String>,
    configuration: Vec<String>,
    errors: ErrorSlot,
}

impl PyRobot {
    /// Reads the object's description once; its failed calls leave their exception in
    /// `errors`.
    pub(crate) fn new(object: &Bound<'_, PyAny>, errors: ErrorSlot) -> PyResult<Self> {
        let fail = |what: &str| crate::fail(format!("the Python robot {what}"));
        let names = |attribute: &str| -> PyResult<Vec<String>> {
            object
                .getattr(attribute)
                .and_then(|n| n.extract())
                .map_err(|_| fail(&format!("has no `{attribute}` list of names")))
        };
        let (inputs, configuration) = (names("inputs")?, names("configuration")?);
        if inputs.is_empty() || inputs.len() > vislink_core::DEFAULT_TWIST_INPUTS {
            return Err(fail(&format!(
                "has {} inputs: 1 to {} are taken",
                inputs.len(),
                vislink_core::DEFAULT_TWIST_INPUTS
            )));
        }
        for method in ["jacobian", "advance"] {
            if !object.hasattr(method)? {
                return Err(fail(&format!("has no method `{method}`")));
            }
        }
        let name = object
            .get_type()
            .name()
            .map(|n| n.to_string())
            .unwrap_or_else(|_| "robot".into());
        Ok(PyRobot {
            object: object.clone().unbind(),
            name: format!("python:{name}"),
            inputs,
            configuration,
            errors,
        })
    }

    fn refused(&self, method: &str, error: impl std::fmt::Display) -> CoreError {
        CoreError::Reconstruction {
            by: format!("{}.{method}", self.name),
            message: error.to_string(),
        }
    }

    /// Calls `method` and copies the `len` values it returns (any shape) into `out`.
    fn call_into(
        &self,
        method: &str,
        args: impl for<'py> FnOnce(Python<'py>) -> Vec<Bound<'py, PyAny>>,
        out: &mut [f64],
    ) -> Result<(), CoreError> {
        Python::attach(|py| {
            let args =
                pyo3::types::PyTuple::new(py, args(py)).map_err(|e| self.refused(method, e))?;
            let result = self
                .object
                .bind(py)
                .call_method1(method, args)
                .map_err(|e| keep(&self.errors, &self.name, method, e))?;
            let array: numpy::PyArrayLikeDyn<'_, f64, AllowTypeChange> =
                result.extract().map_err(|e| self.refused(method, e))?;
            let view = array.as_array();
            if view.len() != out.len() {
                return Err(self.refused(
                    method,
                    format!("returned {} values, {} expected", view.len(), out.len()),
                ));
            }
            for (o, v) in out.iter_mut().zip(view.iter()) {
                *o = *v;
            }
            Ok(())
        })
    }
}

impl vislink_core::Kinematics for PyRobot {
    fn name(&self) -> String {
        self.name.clone()
    }

    fn input_dim(&self) -> usize {
        self.inputs.len()
    }

    fn configuration_dim(&self) -> usize {
        self.configuration.len()
    }

    fn input_name(&self, index: usize) -> String {
        self.inputs[index].clone()
    }

    fn configuration_name(&self, index: usize) -> String {
        self.configuration[index].clone()
    }

    fn jacobian(&self, q: &[f64], out: &mut [f64]) -> Result<(), CoreError> {
        self.check_configuration(q)?;
        CoreError::check_len("Jacobian output", 6 * self.inputs.len(), out)?;
        self.call_into(
            "jacobian",
            |py| vec![PyArray1::from_slice(py, q).into_any()],
            out,
        )
    }

    fn advance(&self, q: &[f64], q_dot: &[f64], dt: f64, out: &mut [f64]) -> Result<(), CoreError> {
        self.check_configuration(q)?;
        self.check_inputs(q_dot)?;
        CoreError::check_finite("duration", &[dt])?;
        CoreError::check_len("advanced configuration", self.configuration.len(), out)?;
        self.call_into(
            "advance",
            |py| {
                vec![
                    PyArray1::from_slice(py, q).into_any(),
                    PyArray1::from_slice(py, q_dot).into_any(),
                    pyo3::types::PyFloat::new(py, dt).into_any(),
                ]
            },
            out,
        )
    }

    fn camera_pose(&self, q: &[f64]) -> Result<nalgebra::Isometry3<f64>, CoreError> {
        self.check_configuration(q)?;
        let mut m = [0.0; 16];
        self.call_into(
            "camera_pose",
            |py| vec![PyArray1::from_slice(py, q).into_any()],
            &mut m,
        )?;
        let matrix = nalgebra::Matrix4::from_row_slice(&m);
        let rotation =
            nalgebra::Rotation3::from_matrix(&matrix.fixed_view::<3, 3>(0, 0).into_owned());
        let translation = nalgebra::Translation3::new(m[3], m[7], m[11]);
        Ok(nalgebra::Isometry3::from_parts(
            translation,
            nalgebra::UnitQuaternion::from_rotation_matrix(&rotation),
        ))
    }
}
