//! Arrays from Python as a numpy user gives them: numpy arrays, lists or scalars of real
//! numbers, read as float64 through `numpy.asarray`, with the shapes numpy code expects
//! (`(2,)` for one point, `[]` for none, `(n, 2)` for many). A complex, string or object
//! array is refused (never truncated to its real part), and every message names the
//! argument, the shape expected and the shape and dtype given.

use crate::fail;
use numpy::{PyArrayDyn, PyArrayMethods};
use pyo3::prelude::*;

/// A float64 array read from a Python value: its shape and its values in C order.
pub(crate) struct Floats {
    /// The array's shape, as numpy gives it.
    pub(crate) shape: Vec<usize>,
    /// The values, row-major.
    pub(crate) values: Vec<f64>,
}

/// The shape as Python prints it: `(3,)`, `(2, 3)`, `()`.
pub(crate) fn shape_text(shape: &[usize]) -> String {
    match shape {
        [n] => format!("({n},)"),
        _ => format!(
            "({})",
            shape
                .iter()
                .map(usize::to_string)
                .collect::<Vec<_>>()
                .join(", ")
        ),
    }
}

/// The real numbers of `value` (argument `name`): any array-like numpy takes whose dtype is
/// a float, an integer or a bool.
pub(crate) fn floats(value: &Bound<'_, PyAny>, name: &str) -> PyResult<Floats> {
    let py = value.py();
    let numpy = py.import("numpy")?;
    let array = numpy
        .call_method1("asarray", (value,))
        .map_err(|e| fail(format!("`{name}` is not an array of numbers: {e}")))?;
    let dtype = array.getattr("dtype")?;
    let kind: String = dtype.getattr("kind")?.extract()?;
    let shape: Vec<usize> = array.getattr("shape")?.extract()?;
    if !matches!(kind.as_str(), "f" | "i" | "u" | "b") {
        return Err(fail(format!(
            "`{name}` must hold real numbers, got an array of dtype {} (shape {})",
            dtype.str()?,
            shape_text(&shape)
        )));
    }
    // `ascontiguousarray` makes a 0-d array 1-d: the shape is the one given.
    let array = numpy.call_method1("ascontiguousarray", (array, "float64"))?;
    let array = array.cast_into::<PyArrayDyn<f64>>()?;
    let readonly = array.readonly();
    let values = readonly.as_array().iter().copied().collect();
    Ok(Floats { shape, values })
}

/// A 1-D array of `expected` values (argument `name`); a scalar counts as one value.
pub(crate) fn vector(value: &Bound<'_, PyAny>, name: &str, expected: usize) -> PyResult<Vec<f64>> {
    let Floats { shape, values } = floats(value, name)?;
    match shape.as_slice() {
        [n] if *n == expected => Ok(values),
        [] if expected == 1 => Ok(values),
        _ => Err(fail(format!(
            "`{name}` must have shape ({expected},), got shape {}",
            shape_text(&shape)
        ))),
    }
}

/// Image points (argument `name`): `(n, 2)`, a single point as `(2,)`, none as `[]` or
/// `(0, 2)`; `rows` the number of points expected when known (`labels`: what they are
/// counted by, for the message). The points as `[x, y]` pairs.
pub(crate) fn points(
    value: &Bound<'_, PyAny>,
    name: &str,
    rows: Option<(usize, &str)>,
) -> PyResult<Vec<[f64; 2]>> {
    let Floats { shape, values } = floats(value, name)?;
    let n = match shape.as_slice() {
        [2] => 1,
        [0] => 0,
        [n, 2] => *n,
        _ => {
            return Err(fail(format!(
                "`{name}` must have shape (n, 2) (one row [x, y] per point; (2,) for one \
                 point, [] for none), got shape {}",
                shape_text(&shape)
            )));
        }
    };
    if let Some((expected, labels)) = rows
        && n != expected
    {
        return Err(fail(format!(
            "`{name}` has {n} point(s) (shape {}) for {expected} {labels}",
            shape_text(&shape)
        )));
    }
    Ok(values.chunks_exact(2).map(|p| [p[0], p[1]]).collect())
}

/// A table of rows of `columns` values (argument `name`): `(k, columns)`, or a single row
/// as `(columns,)`. The rows, flattened row-major, and their count.
pub(crate) fn rows(
    value: &Bound<'_, PyAny>,
    name: &str,
    columns: usize,
) -> PyResult<(Vec<f64>, usize)> {
    let Floats { shape, values } = floats(value, name)?;
    match shape.as_slice() {
        [n] if *n == columns => Ok((values, 1)),
        [k, n] if *n == columns => Ok((values, *k)),
        _ => Err(fail(format!(
            "`{name}` must have shape (k, {columns}) (one row per period), got shape {}",
            shape_text(&shape)
        ))),
    }
}
