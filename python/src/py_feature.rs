//! A feature implemented in Python: an object with `dim`, `rate(state, twist)` and
//! `interaction(state)`, integrated by any scheme like a built-in feature.

use numpy::{AllowTypeChange, PyArray1, PyArrayLike1, PyArrayLike2};
use pyo3::prelude::*;
use vislink_core::{ComponentKind, CoreError, Feature, Twist};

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
}

impl PyFeature {
    /// Reads the object's description once.
    pub(crate) fn new(object: &Bound<'_, PyAny>) -> PyResult<Self> {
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
        })
    }

    /// The Python error as the core's, naming the method.
    fn refused(&self, method: &str, error: impl std::fmt::Display) -> CoreError {
        CoreError::Reconstruction {
            by: format!("{}.{method}", self.name),
            message: error.to_string(),
        }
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
                .map_err(|e| self.refused("check_state", e))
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
                .map_err(|e| self.refused("rate", e))?;
            let values: PyArrayLike1<'_, f64, AllowTypeChange> =
                result.extract().map_err(|e| self.refused("rate", e))?;
            let values = values.as_array();
            if values.len() != self.dim {
                return Err(self.refused(
                    "rate",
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
                .map_err(|e| self.refused("interaction", e))?;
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
