//! # vislink (Python)
//!
//! vislink's Python binding, the `vislink` extension module built by maturin over PyO3 and
//! rust-numpy (`pip install ./python`). It calls the same Rust functions as the command
//! line, so its numbers are the CLI's bit for bit:
//! - `vislink.replay(setup, log, scheme=None, substeps=None)`: EST.csv's columns as a dict
//!   of numpy arrays ([`vislink_replay::replay`], the function behind `vislink replay`);
//! - `vislink.replay_streams(setup, inputs, tracks, ...)`: the stream replay of a
//!   recording's INPUTS.csv and TRACKS.csv, the long EST.csv (and the associations) as
//!   numpy arrays ([`vislink_replay::replay_streams`]);
//! - `vislink.simulate(scenario=None, bundled=None)`: the summary rows of `vislink
//!   simulate` (one dict per scheme and baseline, as its `summary.json`);
//! - `vislink.Estimator`: the live estimator of a SETUP.toml's points, for a Python control
//!   loop;
//! - `vislink.Filter`: the live reconstructor of a setup's scheme, the extended Kalman
//!   filter (`ekf`) with its covariance, fault flags and innovations;
//! - `vislink.StreamEstimator`: the live estimator of labelled tracks fed by events (inputs,
//!   images, late images), the stream replay's core (`vislink_stream::StreamEstimator`);
//! - `vislink.CalibratedCamera`: a calibrated camera (intrinsics, lens distortion, image
//!   size) converting arrays of points between camera frame, raw pixels, normalized
//!   coordinates and feature states (`vislink_camera::CalibratedCamera`);
//! - `vislink.schemes()`, `vislink.robots()`, `vislink.features()`: the built-in names;
//! - `vislink.check_feature(f, state)`: a Python feature's rate against its interaction
//!   matrix, and the matrix against finite differences of its rigid motion;
//! - `vislink.data_path()`: the bundled examples, for code that runs from any directory.
//!
//! Every failure raises `vislink.VislinkError` (a `ValueError`) carrying the Rust error's
//! text; a call before the start raises `vislink.NotInitializedError` (also a
//! `RuntimeError`); the command line's warnings are `vislink.VislinkWarning`s. Replays and
//! simulations release the GIL while they run; the live classes may be shared between
//! threads (their locks are waited for with the GIL released).

// PyO3's macros expand to `unsafe` FFI glue (module init, method trampolines) that the
// workspace denies elsewhere; this crate writes no `unsafe` of its own.
#![allow(unsafe_code)]

mod arrays;
mod camera;
mod check;
mod data;
mod dense;
mod estimator;
mod filter;
mod py_feature;
mod replay;
mod simulate;
mod stream;
mod streams;
mod tables;
mod tracker;

use pyo3::prelude::*;
use pyo3::types::IntoPyDict;
use vislink_registry::Registry;

pyo3::create_exception!(
    vislink,
    VislinkError,
    pyo3::exceptions::PyValueError,
    "A vislink call failed: an unreadable or invalid setup, log or scenario (the message \
     names the file, line, column or key), an unknown name, or an estimator that refused a \
     call. A subclass of ValueError; its message is the Rust error's text, as the command \
     line prints it."
);

pyo3::create_exception!(
    vislink,
    VislinkWarning,
    pyo3::exceptions::PyUserWarning,
    "What the command line warns about on its standard error (a reconstructed feature that \
     left the image), given to Python's `warnings.warn` with this category."
);

/// The error of a failed call, as a `VislinkError` with `error`'s text, the command line's
/// flags named as the Python arguments they are here.
pub(crate) fn fail(error: impl std::fmt::Display) -> PyErr {
    VislinkError::new_err(pythonic(&error.to_string()))
}

/// A message of the shared Rust code in the binding's terms: the command line's
/// `--scheme`/`--substeps` are the arguments `scheme`/`substeps` here.
fn pythonic(message: &str) -> String {
    message
        .replace("--scheme", "argument `scheme`")
        .replace("--substeps", "argument `substeps`")
}

/// The error of a call that needs the estimator started (`initialize`, `start`) first: a
/// `NotInitializedError`, both a `VislinkError` and a `RuntimeError`.
pub(crate) fn not_initialized(py: Python<'_>, error: impl std::fmt::Display) -> PyErr {
    let class = py
        .import("vislink")
        .and_then(|m| m.getattr("NotInitializedError"))
        .and_then(|c| c.cast_into::<pyo3::types::PyType>().map_err(PyErr::from));
    match class {
        Ok(class) => PyErr::from_type(class, error.to_string()),
        Err(e) => e,
    }
}

/// Emits `message` as a `vislink.VislinkWarning` through Python's `warnings.warn` (so a
/// filter set to "error" raises it).
pub(crate) fn warn(py: Python<'_>, message: &str) -> PyResult<()> {
    let category = py.get_type::<VislinkWarning>();
    let message = std::ffi::CString::new(message.replace('\0', " "))?;
    PyErr::warn(py, &category, &message, 1)
}

/// The names of the built-in schemes (`euler`, `rk4`, ...), as `--scheme` and a scenario's
/// `schemes` take them; the filter is `ekf` or `ekf:<scheme>`.
#[pyfunction]
fn schemes() -> Vec<String> {
    Registry::builtin()
        .scheme_names()
        .into_iter()
        .map(String::from)
        .collect()
}

/// The built-in robot kinds (`[robot] kind`: `superscout`, `camera`, `arm`).
#[pyfunction]
fn robots() -> Vec<String> {
    Registry::builtin()
        .robot_kinds()
        .into_iter()
        .map(String::from)
        .collect()
}

/// The built-in feature kinds (`[feature] kind`: `points`, `lines`, ...).
#[pyfunction]
fn features() -> Vec<String> {
    Registry::builtin()
        .feature_names()
        .into_iter()
        .map(String::from)
        .collect()
}

/// vislink: keeps a vision-based robot task running when the camera image is lost, by
/// integrating the vision/motion link. The replay of a recorded log, the simulations, the
/// live estimator and the calibrated cameras, with numpy arrays in and out.
#[pymodule]
fn vislink(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    m.add("VislinkError", m.py().get_type::<VislinkError>())?;
    m.add("VislinkWarning", m.py().get_type::<VislinkWarning>())?;
    // A call made before the estimator started: a VislinkError (so one `except` catches every
    // refusal) and a RuntimeError (an object in the wrong state, not a wrong value).
    let builtins = m.py().import("builtins")?;
    let not_initialized = builtins.getattr("type")?.call1((
        "NotInitializedError",
        (
            m.py().get_type::<VislinkError>(),
            m.py().get_type::<pyo3::exceptions::PyRuntimeError>(),
        ),
        [
            ("__module__", "vislink"),
            (
                "__doc__",
                "A call that needs the estimator started first (`initialize`, `start`): a \
                 VislinkError and a RuntimeError.",
            ),
        ]
        .into_py_dict(m.py())?,
    ))?;
    m.add("NotInitializedError", not_initialized)?;
    m.add_function(wrap_pyfunction!(schemes, m)?)?;
    m.add_function(wrap_pyfunction!(robots, m)?)?;
    m.add_function(wrap_pyfunction!(features, m)?)?;
    m.add_function(wrap_pyfunction!(replay::replay, m)?)?;
    m.add_function(wrap_pyfunction!(streams::replay_streams, m)?)?;
    m.add_function(wrap_pyfunction!(simulate::simulate, m)?)?;
    m.add_function(wrap_pyfunction!(check::check_feature, m)?)?;
    m.add_function(wrap_pyfunction!(data::data_path, m)?)?;
    m.add_function(wrap_pyfunction!(tables::read_log, m)?)?;
    m.add_function(wrap_pyfunction!(tables::write_log, m)?)?;
    m.add_function(wrap_pyfunction!(tables::read_tracks, m)?)?;
    m.add_function(wrap_pyfunction!(tables::write_tracks, m)?)?;
    m.add_class::<estimator::Estimator>()?;
    m.add_class::<dense::DenseOutput>()?;
    m.add_class::<filter::Filter>()?;
    m.add_class::<camera::PyCalibratedCamera>()?;
    m.add_class::<stream::PyStreamEstimator>()?;
    m.add_class::<tracker::PyTracker>()?;
    Ok(())
}
