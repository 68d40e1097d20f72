//! A feature implemented in Python: an object with `dim` and `interaction(state)` (and
//! optionally `rate(state, twist)`), integrated by any scheme like a built-in feature.

use numpy::{
    AllowTypeChange, PyArray1, PyArray2, PyArrayLikeDyn, PyArrayMethods, PyUntypedArrayMethods,
};
use pyo3::prelude::*;
use std::sync::{Arc, Mutex};
use vislink_core::{ComponentKind, CoreError, Feature, RigidFeature, Twist, capability};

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

/// A Python object as a [`Feature`]. Every rate is one Python call of the object's method,
/// looked up once (the GIL taken, the state and the twist handed over as new arrays, a
/// float64 result read in place). New arrays cost less than reusing the last call's: the
/// checks that an array is no longer referenced and the borrow of its data for writing cost
/// more than making one.
///
/// The object has `dim` (an int: the state's size) and `interaction(state)` returning a
/// `dim × 6` array; optionally `rate(state, twist)` returning `dim` values (`twist` is
/// `[Vx, Vy, Vz, Ωx, Ωy, Ωz]`, camera frame; without it the rate is `interaction(state)`
/// times the twist, formed here), `hidden` (the indices of components the image does not
/// measure, e.g. depths), `names` (one per component) and `check_state(state)` (raising on
/// a state outside the feature's domain).
pub(crate) struct PyFeature {
    name: String,
    dim: usize,
    kinds: Vec<ComponentKind>,
    names: Vec<String>,
    /// The bound methods, looked up once.
    rate: Option<Py<PyAny>>,
    interaction: Py<PyAny>,
    check: Option<Py<PyAny>>,
    /// `displace(state, motion)`, the exact rigid motion, if the object has it.
    displace: Option<Py<PyAny>>,
    /// `L`'s buffer when the rate is formed from it.
    interaction_buffer: Mutex<Vec<f64>>,
    errors: ErrorSlot,
}

/// The object's bound method `name`, if it has one.
fn method(object: &Bound<'_, PyAny>, name: &str) -> PyResult<Option<Py<PyAny>>> {
    Ok(match object.hasattr(name)? {
        true => Some(object.getattr(name)?.unbind()),
        false => None,
    })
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
        let interaction =
            method(object, "interaction")?.ok_or_else(|| fail("has no method `interaction`"))?;
        let kinds = hidden_kinds(object, dim).map_err(|e| fail(&e))?;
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
            name: format!("python:{name}"),
            dim,
            kinds,
            names,
            rate: method(object, "rate")?,
            interaction,
            check: method(object, "check_state")?,
            displace: method(object, "displace")?,
            interaction_buffer: Mutex::new(vec![0.0; 6 * dim]),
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

    /// `L`'s buffer (a poisoned lock, left by a panic between two calls, holds a buffer as
    /// good as any).
    fn interaction_buffer(&self) -> std::sync::MutexGuard<'_, Vec<f64>> {
        self.interaction_buffer
            .lock()
            .unwrap_or_else(|p| p.into_inner())
    }

    /// Calls `callable` with the state (and the twist, if given) as new arrays.
    fn call<'py>(
        &self,
        py: Python<'py>,
        (callable, method): (&Py<PyAny>, &str),
        state: &[f64],
        twist: Option<&Twist>,
    ) -> Result<Bound<'py, PyAny>, CoreError> {
        let s = PyArray1::from_slice(py, state);
        let called = match twist {
            Some(twist) => {
                let v = PyArray1::from_slice(py, &twist.to_array());
                callable.bind(py).call1((s, v))
            }
            None => callable.bind(py).call1((s,)),
        };
        called.map_err(|e| self.raised(method, e))
    }

    /// Copies the `out.len()` values of `result`, an array of shape `shape`, into `out`:
    /// read in place when it is a float64 array, else converted (an int array, a list).
    fn read(
        &self,
        method: &str,
        result: &Bound<'_, PyAny>,
        shape: &[usize],
        out: &mut [f64],
    ) -> Result<(), CoreError> {
        let wrong = |got: &[usize]| {
            let message = match (shape, got) {
                ([n], [m]) => format!("returned {m} values for {n} components"),
                ([n], _) => format!("returned shape {got:?}, ({n},) expected"),
                (_, _) => format!("returned shape {got:?}, ({}, 6) expected", self.dim),
            };
            self.refused(method, message)
        };
        if let Ok(array) = result.cast::<numpy::PyArrayDyn<f64>>() {
            if array.shape() != shape {
                return Err(wrong(array.shape()));
            }
            if let Ok(values) = array.try_readonly() {
                for (o, v) in out.iter_mut().zip(values.as_array().iter()) {
                    *o = *v;
                }
                return Ok(());
            }
        }
        let values: PyArrayLikeDyn<'_, f64, AllowTypeChange> =
            result.extract().map_err(|e| self.refused(method, e))?;
        let values = values.as_array();
        if values.shape() != shape {
            return Err(wrong(values.shape()));
        }
        for (o, v) in out.iter_mut().zip(values.iter()) {
            *o = *v;
        }
        Ok(())
    }

    /// `L(state)` from the object's `interaction`, into `out` (`dim × 6`, row-major).
    fn interaction_into(
        &self,
        py: Python<'_>,
        state: &[f64],
        out: &mut [f64],
    ) -> Result<(), CoreError> {
        let result = self.call(py, (&self.interaction, "interaction"), state, None)?;
        self.read("interaction", &result, &[self.dim, 6], out)
    }
}

/// The component kinds of a feature of `dim` components whose `hidden` attribute (optional)
/// lists the hidden ones.
fn hidden_kinds(object: &Bound<'_, PyAny>, dim: usize) -> Result<Vec<ComponentKind>, String> {
    let mut kinds = vec![ComponentKind::Measured; dim];
    if let Ok(hidden) = object.getattr("hidden") {
        let hidden: Vec<usize> = hidden
            .extract()
            .map_err(|_| "has a `hidden` that is not a list of indices".to_string())?;
        for i in hidden {
            *kinds
                .get_mut(i)
                .ok_or_else(|| format!("hides component {i} of {dim}"))? = ComponentKind::Hidden;
        }
    }
    Ok(kinds)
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
        let Some(check) = &self.check else {
            return Ok(());
        };
        Python::attach(|py| {
            self.call(py, (check, "check_state"), state, None)
                .map(|_| ())
        })
    }

    fn rate(&self, state: &[f64], twist: &Twist, out: &mut [f64]) -> Result<(), CoreError> {
        CoreError::check_len("state", self.dim, state)?;
        CoreError::check_len("rate output", self.dim, out)?;
        Python::attach(|py| match &self.rate {
            Some(rate) => {
                let result = self.call(py, (rate, "rate"), state, Some(twist))?;
                self.read("rate", &result, &[self.dim], out)
            }
            None => {
                let mut l = std::mem::take(&mut *self.interaction_buffer());
                let formed = self.interaction_into(py, state, &mut l);
                if formed.is_ok() {
                    let v = twist.to_array();
                    for (o, row) in out.iter_mut().zip(l.chunks_exact(6)) {
                        *o = row.iter().zip(&v).map(|(a, b)| a * b).sum();
                    }
                }
                *self.interaction_buffer() = l;
                formed
            }
        })
    }

    fn interaction(&self, state: &[f64], out: &mut [f64]) -> Result<(), CoreError> {
        CoreError::check_len("state", self.dim, state)?;
        CoreError::check_len("interaction output", 6 * self.dim, out)?;
        Python::attach(|py| self.interaction_into(py, state, out))
    }

    /// Rigid when the object has `displace(state, motion)`.
    fn rigid(&self) -> Option<&dyn RigidFeature> {
        self.displace.as_ref().map(|_| self as &dyn RigidFeature)
    }
}

/// The object's `displace(state, motion)`, `motion` a 4 × 4 homogeneous matrix.
impl RigidFeature for PyFeature {
    fn displace(
        &self,
        state: &mut [f64],
        motion: &nalgebra::Isometry3<f64>,
    ) -> Result<(), CoreError> {
        let Some(displace) = &self.displace else {
            // Only a direct call reaches it: `rigid` offers the capability only with the method.
            return capability::rigid(self, "a `displace(state, motion)` call").map(|_| ());
        };
        CoreError::check_len("state", self.dim, state)?;
        let m = motion.to_homogeneous();
        Python::attach(|py| {
            let s = PyArray1::from_slice(py, state);
            let rows: Vec<Vec<f64>> = (0..4)
                .map(|r| (0..4).map(|c| m[(r, c)]).collect())
                .collect();
            let motion = PyArray2::from_vec2(py, &rows).map_err(|e| self.refused("displace", e))?;
            let result = displace
                .bind(py)
                .call1((s, motion))
                .map_err(|e| self.raised("displace", e))?;
            let mut out = vec![0.0; self.dim];
            self.read("displace", &result, &[self.dim], &mut out)?;
            state.copy_from_slice(&out);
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
