//! `vislink.StreamEstimator`: the live estimator of labelled tracks fed by events (inputs,
//! images, possibly late), the stream replay's core, for a Python control loop.

use crate::estimator::check_substeps;
use crate::fail;
use numpy::{AllowTypeChange, PyArray1, PyArray2, PyArrayLike1, PyArrayLike2, PyArrayMethods};
use pyo3::prelude::*;
use pyo3::types::PyDict;
use std::collections::HashMap;
use std::path::PathBuf;
use std::sync::{Mutex, MutexGuard};
use vislink_replay::{ReplayOverrides, ReplaySetup, stream_estimator};
use vislink_stream::Observation;
use vislink_tools::Registry;

/// The stream estimator and what its calls need from the setup.
struct Live {
    stream: vislink_stream::StreamEstimator,
    /// The setup robot's starting configuration, for a start that gives none.
    start: Vec<f64>,
    /// The robot's configuration names, for the logged entries of `input`.
    configuration_names: Vec<String>,
}

/// The live estimator of a SETUP.toml's tracks fed by events, as the stream replay runs it:
/// `start(t0)`, then in the order they reach the controller `input(t, inputs)` (the inputs
/// held from `t` on) and `image(t, ids, xy, z)` (an image taken at `t`, fused at `t` even
/// when it comes late, through the history). Tracks are born at their first observation
/// (with a depth), die when reconstructed out of the image; an empty label is an unlabelled
/// detection given to a live track by re-acquisition. Driven over a recording's streams, it
/// gives `vislink.replay_streams`'s estimates bit for bit.
#[pyclass(name = "StreamEstimator", module = "vislink")]
pub(crate) struct PyStreamEstimator {
    // A pyclass may be shared between Python threads: the lock makes the estimator `Sync`.
    live: Mutex<Live>,
}

impl Live {
    /// The configuration entries named in `logged`, as `(index, value)` in the robot's
    /// order (the order a replay gives them).
    fn entries(&self, logged: Option<HashMap<String, f64>>) -> PyResult<Vec<(usize, f64)>> {
        let mut entries = Vec::new();
        for (name, value) in logged.unwrap_or_default() {
            let Some(i) = self.configuration_names.iter().position(|n| *n == name) else {
                return Err(fail(format!(
                    "`{name}` is not a configuration entry of the robot (its entries: {})",
                    self.configuration_names.join(", ")
                )));
            };
            entries.push((i, value));
        }
        entries.sort_by_key(|&(i, _)| i);
        Ok(entries)
    }
}

impl PyStreamEstimator {
    fn live(&self) -> MutexGuard<'_, Live> {
        // A panic in a call (a bug) leaves the estimator as it was at the panic: the next
        // call's checks see it.
        self.live.lock().unwrap_or_else(|p| p.into_inner())
    }
}

#[pymethods]
impl PyStreamEstimator {
    /// The stream estimator of `setup` (its robot, camera, scheme, sub-steps per stretch,
    /// twist mode, history and `[association]`), its scheme and sub-steps replaced when
    /// given. With the filter (`ekf`, `ekf:<scheme>`, the setup's `[noise]`), every track has
    /// a covariance (`sigma`), may be born without a depth, and re-acquisition gates by the
    /// Mahalanobis distance.
    #[new]
    #[pyo3(signature = (setup, scheme=None, substeps=None))]
    fn new(setup: PathBuf, scheme: Option<String>, substeps: Option<usize>) -> PyResult<Self> {
        check_substeps(substeps)?;
        let registry = Registry::builtin();
        let setup = ReplaySetup::from_file_with(&setup, &registry).map_err(fail)?;
        let overrides = ReplayOverrides {
            scheme,
            substeps,
            ..ReplayOverrides::default()
        };
        let (stream, _, _) = stream_estimator(&setup, &overrides).map_err(fail)?;
        let kinematics = setup.robot.kinematics.as_ref();
        let configuration_names = (0..kinematics.configuration_dim())
            .map(|i| kinematics.configuration_name(i))
            .collect();
        Ok(PyStreamEstimator {
            live: Mutex::new(Live {
                stream,
                start: setup.robot.start.clone(),
                configuration_names,
            }),
        })
    }

    /// Starts at time `t0` with no track and zero inputs, in `configuration` (None: the
    /// setup robot's start), its entries named in `logged` replaced (`{"pan": 0.1}`), as a
    /// stream replay starts at INPUTS.csv's first row.
    #[pyo3(signature = (t0, configuration=None, logged=None))]
    fn start(
        &self,
        t0: f64,
        configuration: Option<PyArrayLike1<'_, f64, AllowTypeChange>>,
        logged: Option<HashMap<String, f64>>,
    ) -> PyResult<()> {
        let mut live = self.live();
        let mut q: Vec<f64> = match configuration {
            Some(q) => q.as_array().iter().copied().collect(),
            None => live.start.clone(),
        };
        for (i, value) in live.entries(logged)? {
            if let Some(entry) = q.get_mut(i) {
                *entry = value;
            }
        }
        live.stream.start(t0, &q).map_err(fail)
    }

    /// The inputs `inputs` from `t` on (the robot's inputs, in its order); the held inputs
    /// are integrated up to `t` first. `logged` re-anchors configuration entries by name
    /// (`{"pan": 0.1}`, the Super-Scout's encoder), as INPUTS.csv's configuration columns.
    #[pyo3(signature = (t, inputs, logged=None))]
    fn input(
        &self,
        py: Python<'_>,
        t: f64,
        inputs: PyArrayLike1<'_, f64, AllowTypeChange>,
        logged: Option<HashMap<String, f64>>,
    ) -> PyResult<()> {
        let inputs: Vec<f64> = inputs.as_array().iter().copied().collect();
        let mut live = self.live();
        let entries = live.entries(logged)?;
        let stream = &mut live.stream;
        py.detach(|| stream.input(t, &inputs, &entries))
            .map_err(fail)
    }

    /// The image taken at `t`: the labels `ids` (an empty label is an unlabelled
    /// detection), the feature states `xy` (N x 2, pixels relative to the principal point;
    /// a calibrated camera's `CalibratedCamera.raw_to_state`), and the depths `z` (N, NaN
    /// where unknown; required at a track's birth), None if none is known. Returns what it
    /// did: `{"fused", "born", "late", "too_old", "associated", "unassigned", "flagged"}`.
    #[pyo3(signature = (t, ids, xy, z=None))]
    fn image<'py>(
        &self,
        py: Python<'py>,
        t: f64,
        ids: Vec<String>,
        xy: PyArrayLike2<'_, f64, AllowTypeChange>,
        z: Option<PyArrayLike1<'_, f64, AllowTypeChange>>,
    ) -> PyResult<Bound<'py, PyDict>> {
        let xy = xy.as_array();
        if xy.shape() != [ids.len(), 2] {
            return Err(fail(format!(
                "`xy` must be {} x 2 (a row per label), got shape {:?}",
                ids.len(),
                xy.shape()
            )));
        }
        let depths: Vec<Option<f64>> = match &z {
            None => vec![None; ids.len()],
            Some(z) => {
                let z = z.as_array();
                if z.len() != ids.len() {
                    return Err(fail(format!(
                        "`z` has {} values, {} expected (one per label)",
                        z.len(),
                        ids.len()
                    )));
                }
                z.iter().map(|&d| (!d.is_nan()).then_some(d)).collect()
            }
        };
        let observations: Vec<Observation<'_>> = ids
            .iter()
            .zip(xy.rows())
            .zip(depths)
            .map(|((id, p), z)| Observation {
                id,
                x: p[0],
                y: p[1],
                z,
            })
            .collect();
        let mut live = self.live();
        let stream = &mut live.stream;
        let report = py.detach(|| stream.image(t, &observations)).map_err(fail)?;
        let out = PyDict::new(py);
        out.set_item("fused", report.fused)?;
        out.set_item("born", report.born)?;
        out.set_item("late", report.late)?;
        out.set_item("too_old", report.too_old)?;
        out.set_item("associated", report.associated)?;
        out.set_item("unassigned", report.unassigned)?;
        out.set_item("flagged", report.flagged)?;
        Ok(out)
    }

    /// Integrates the held inputs up to `t`, to read the estimate there.
    fn advance(&self, py: Python<'_>, t: f64) -> PyResult<()> {
        let mut live = self.live();
        let stream = &mut live.stream;
        py.detach(|| stream.advance(t)).map_err(fail)
    }

    /// The live tracks' labels, in birth order (the rows of `state`).
    #[getter]
    fn ids(&self) -> Vec<String> {
        self.live()
            .stream
            .tracks()
            .iter()
            .map(|t| t.id().to_string())
            .collect()
    }

    /// The live tracks' states `(X, Y, z)`, one row per track of `ids` (a new array).
    #[getter]
    fn state<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let live = self.live();
        let state = live.stream.state();
        let rows = state.len() / 3;
        PyArray1::from_slice(py, state).reshape([rows, 3])
    }

    /// The state `[X, Y, z]` of the live track `id`, or None if there is none.
    fn track<'py>(&self, py: Python<'py>, id: &str) -> Option<Bound<'py, PyArray1<f64>>> {
        let live = self.live();
        let state = live.stream.track(id)?;
        Some(PyArray1::from_slice(py, &state))
    }

    /// With the filter, every live track's 1-sigma `[σ_X, σ_Y, σ_z]` (px, px, m) in birth
    /// order, an `n × 3` array; None for the plain schemes.
    #[getter]
    fn sigma<'py>(&self, py: Python<'py>) -> PyResult<Option<Bound<'py, PyArray2<f64>>>> {
        let live = self.live();
        if live.stream.covariance().is_none() {
            return Ok(None);
        }
        let n = live.stream.tracks().len();
        let flat: Vec<f64> = (0..n)
            .flat_map(|i| live.stream.sigma(i).unwrap_or([f64::NAN; 3]))
            .collect();
        PyArray1::from_vec(py, flat).reshape([n, 3]).map(Some)
    }

    /// With the filter, the covariance of `state` flattened (`3n × 3n`, row-major by
    /// track); None for the plain schemes.
    #[getter]
    fn covariance<'py>(&self, py: Python<'py>) -> PyResult<Option<Bound<'py, PyArray2<f64>>>> {
        let live = self.live();
        let Some(p) = live.stream.covariance() else {
            return Ok(None);
        };
        let dim = live.stream.state().len();
        PyArray1::from_slice(py, p).reshape([dim, dim]).map(Some)
    }

    /// The live tracks in birth order: one dict per track, `{"id", "born", "last_seen",
    /// "associated"}` (times in s; `associated`: the last observation was an unlabelled
    /// detection given to it). EST.csv's `measured` at an input row is `last_seen` after the
    /// previous input row, its `associated` the same and `associated`.
    #[getter]
    fn tracks<'py>(&self, py: Python<'py>) -> PyResult<Vec<Bound<'py, PyDict>>> {
        let live = self.live();
        live.stream
            .tracks()
            .iter()
            .map(|track| {
                let out = PyDict::new(py);
                out.set_item("id", track.id())?;
                out.set_item("born", track.born())?;
                out.set_item("last_seen", track.last_seen())?;
                out.set_item("associated", track.associated())?;
                Ok(out)
            })
            .collect()
    }

    /// The estimator's present, s.
    #[getter]
    fn time(&self) -> f64 {
        self.live().stream.time()
    }

    /// The robot's configuration at the present (a new array).
    #[getter]
    fn configuration<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        PyArray1::from_slice(py, self.live().stream.configuration())
    }

    /// The counts so far: `images`, `late_images`, `too_old_images`, `births`, `deaths`,
    /// `associated`, `unassigned`, and `flagged` (the filter's fault test).
    #[getter]
    fn counters<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let c = self.live().stream.counters();
        let out = PyDict::new(py);
        out.set_item("images", c.images)?;
        out.set_item("late_images", c.late_images)?;
        out.set_item("too_old_images", c.too_old_images)?;
        out.set_item("births", c.births)?;
        out.set_item("deaths", c.deaths)?;
        out.set_item("associated", c.associated)?;
        out.set_item("unassigned", c.unassigned)?;
        out.set_item("flagged", c.flagged)?;
        Ok(out)
    }

    /// The association of the last image fused that had unlabelled detections: `{"t": t,
    /// "detections": [(label, distance_px) or None, ...]}`, one entry per unlabelled
    /// detection of that image in order (None: left unassigned).
    #[getter]
    fn last_association<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let live = self.live();
        let report = live.stream.last_association();
        let detections: Vec<Option<(String, f64)>> = report
            .detections
            .iter()
            .map(|d| d.as_ref().map(|(id, distance)| (id.to_string(), *distance)))
            .collect();
        let out = PyDict::new(py);
        out.set_item("t", report.t)?;
        out.set_item("detections", detections)?;
        Ok(out)
    }
}
