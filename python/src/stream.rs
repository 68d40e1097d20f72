//! `vislink.StreamEstimator`: the live estimator of labelled tracks fed by events (inputs,
//! images, possibly late), the stream replay's core, for a Python control loop.

use crate::estimator::check_substeps;
use crate::{arrays, fail};
use numpy::{PyArray1, PyArray2, PyArrayMethods};
use pyo3::prelude::*;
use pyo3::sync::MutexExt;
use pyo3::types::PyDict;
use std::collections::HashMap;
use std::path::PathBuf;
use std::sync::{Mutex, MutexGuard};
use vislink_core::text::ShortNumber;
use vislink_registry::Registry;
use vislink_replay::{ReplayOverrides, ReplaySetup, stream_estimator};
use vislink_stream::Observation;

/// The stream estimator and what its calls need from the setup.
struct LiveEstimator {
    stream: vislink_stream::StreamEstimator,
    /// The setup robot's starting configuration, for a start that gives none.
    start: Vec<f64>,
    /// The robot's configuration names, for the logged entries of `input`.
    configuration_names: Vec<String>,
    /// The number of the robot's inputs.
    input_dim: usize,
    /// The time of `start`, once started.
    t0: Option<f64>,
    /// Whether an image stamped after the present is refused (else the held inputs are
    /// integrated up to it).
    refuse_future: bool,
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
    live: Mutex<LiveEstimator>,
}

impl LiveEstimator {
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

impl LiveEstimator {
    /// Refuses a call before `start`.
    fn started(&self, py: Python<'_>, call: &str) -> PyResult<f64> {
        self.t0.ok_or_else(|| {
            crate::not_initialized(
                py,
                format!("StreamEstimator.{call}: not started: call `start(t0)` first"),
            )
        })
    }

    /// Checks an event's time `t` (argument of `call`): finite, not before the start, and
    /// for an image from the future, the policy.
    fn check_time(&self, py: Python<'_>, call: &str, t: f64, image: bool) -> PyResult<()> {
        let t0 = self.started(py, call)?;
        if !t.is_finite() {
            return Err(fail(format!("`t` = {t} of `{call}` is not a finite time")));
        }
        if t < t0 {
            return Err(fail(format!(
                "`t` = {} s of `{call}` is before the start t0 = {} s",
                ShortNumber(t),
                ShortNumber(t0)
            )));
        }
        let now = self.stream.time();
        if image && self.refuse_future && t > now {
            return Err(fail(format!(
                "the image at `t` = {} s is after the present {} s (an image from the \
                 future; `future=\"refuse\"`): give the inputs up to it first",
                ShortNumber(t),
                ShortNumber(now)
            )));
        }
        Ok(())
    }
}

impl PyStreamEstimator {
    /// The estimator, locked with the GIL released while waiting: a call that holds the lock
    /// with the GIL released never waits on a thread that holds the GIL and waits for the
    /// lock.
    fn live(&self, py: Python<'_>) -> MutexGuard<'_, LiveEstimator> {
        // A panic in a call (a bug) leaves the estimator as it was at the panic: the next
        // call's checks see it.
        self.live
            .lock_py_attached(py)
            .unwrap_or_else(|p| p.into_inner())
    }
}

#[pymethods]
impl PyStreamEstimator {
    /// The stream estimator of `setup` (its robot, camera, scheme, sub-steps per stretch,
    /// twist mode, history and `[association]`), its scheme and sub-steps replaced when
    /// given. With the filter (`ekf`, `ekf:<scheme>`, the setup's `[noise]`), every track has
    /// a covariance (`sigma`), may be born without a depth, and re-acquisition gates by the
    /// Mahalanobis distance.
    ///
    /// `future` is the policy for an image stamped after the present (the last input's or
    /// `advance`'s time): `"advance"` (the default, as a replay of streams does) integrates
    /// the held inputs up to it and fuses it there; `"refuse"` raises, for a controller that
    /// must give every input first.
    #[new]
    #[pyo3(signature = (setup, scheme=None, substeps=None, future="advance"))]
    fn new(
        setup: PathBuf,
        scheme: Option<String>,
        substeps: Option<usize>,
        future: &str,
    ) -> PyResult<Self> {
        check_substeps(substeps)?;
        let refuse_future = match future {
            "advance" => false,
            "refuse" => true,
            other => {
                return Err(fail(format!(
                    "`future` is \"advance\" or \"refuse\", not {other:?}"
                )));
            }
        };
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
            .collect::<Vec<_>>();
        Ok(PyStreamEstimator {
            live: Mutex::new(LiveEstimator {
                stream,
                start: setup.robot.start.clone(),
                configuration_names,
                input_dim: kinematics.input_dim(),
                t0: None,
                refuse_future,
            }),
        })
    }

    /// Starts at time `t0` with no track and zero inputs, in `configuration` (None: the
    /// setup robot's start), its entries named in `logged` replaced (`{"pan": 0.1}`), as a
    /// stream replay starts at INPUTS.csv's first row.
    #[pyo3(signature = (t0, configuration=None, logged=None))]
    fn start(
        &self,
        py: Python<'_>,
        t0: f64,
        configuration: Option<&Bound<'_, PyAny>>,
        logged: Option<HashMap<String, f64>>,
    ) -> PyResult<()> {
        let mut live = self.live(py);
        let mut q: Vec<f64> = match configuration {
            Some(q) => arrays::vector(q, "configuration", live.configuration_names.len())?,
            None => live.start.clone(),
        };
        for (i, value) in live.entries(logged)? {
            if let Some(entry) = q.get_mut(i) {
                *entry = value;
            }
        }
        live.stream.start(t0, &q).map_err(fail)?;
        live.t0 = Some(t0);
        Ok(())
    }

    /// The inputs `inputs` from `t` on (the robot's inputs, in its order); the held inputs
    /// are integrated up to `t` first. `logged` re-anchors configuration entries by name
    /// (`{"pan": 0.1}`, the Super-Scout's encoder), as INPUTS.csv's configuration columns.
    #[pyo3(signature = (t, inputs, logged=None))]
    fn input(
        &self,
        py: Python<'_>,
        t: f64,
        inputs: &Bound<'_, PyAny>,
        logged: Option<HashMap<String, f64>>,
    ) -> PyResult<()> {
        let mut live = self.live(py);
        live.check_time(py, "input", t, false)?;
        let m = live.input_dim;
        let inputs = arrays::vector(inputs, "inputs", m)?;
        let entries = live.entries(logged)?;
        let stream = &mut live.stream;
        py.detach(|| stream.input(t, &inputs, &entries))
            .map_err(fail)
    }

    /// A batch of input events: `table` is `k × (1 + m)`, each row `[t, u_1, ..., u_m]` (the
    /// robot's `m` inputs held from `t` on), as `k` calls of `input` in order; stops at the
    /// first refusal (the rows before it are applied).
    fn inputs(&self, py: Python<'_>, table: &Bound<'_, PyAny>) -> PyResult<()> {
        let mut live = self.live(py);
        live.started(py, "inputs")?;
        let m = live.input_dim;
        let (rows, _) = arrays::rows(table, "table", 1 + m)?;
        for (k, row) in rows.chunks_exact(1 + m).enumerate() {
            live.check_time(py, "inputs", row[0], false)
                .map_err(|e| fail(format!("row {k} of `table`: {e}")))?;
            let stream = &mut live.stream;
            py.detach(|| stream.input(row[0], &row[1..], &[]))
                .map_err(|e| fail(format!("row {k} of `table`: {e}")))?;
        }
        Ok(())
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
        ids: &Bound<'_, PyAny>,
        xy: &Bound<'_, PyAny>,
        z: Option<&Bound<'_, PyAny>>,
    ) -> PyResult<Bound<'py, PyDict>> {
        let ids: Vec<String> = match ids.extract::<String>() {
            // One label as a string, with its point as `(2,)`.
            Ok(id) => vec![id],
            Err(_) => ids.extract().map_err(|_| {
                fail("`ids` must be a list of str labels (\"\" for an unlabelled detection)")
            })?,
        };
        let xy = arrays::points(xy, "xy", None)?;
        if xy.len() != ids.len() {
            return Err(fail(format!(
                "`ids` has {} label(s) and `xy` {} point(s): one label per point",
                ids.len(),
                xy.len()
            )));
        }
        let depths: Vec<Option<f64>> = match z {
            None => vec![None; ids.len()],
            Some(z) => {
                let z = arrays::floats(z, "z")?;
                let single = z.shape.is_empty() && ids.len() == 1;
                if !single && z.shape != [ids.len()] {
                    return Err(fail(format!(
                        "`z` must have shape ({},) (one depth per label, NaN where unknown), \
                         got shape {}",
                        ids.len(),
                        arrays::shape_text(&z.shape)
                    )));
                }
                z.values
                    .iter()
                    .map(|&d| (!d.is_nan()).then_some(d))
                    .collect()
            }
        };
        let observations: Vec<Observation<'_>> = ids
            .iter()
            .zip(&xy)
            .zip(depths)
            .map(|((id, p), z)| Observation {
                id,
                x: p[0],
                y: p[1],
                z,
            })
            .collect();
        let mut live = self.live(py);
        live.check_time(py, "image", t, true)?;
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
        let mut live = self.live(py);
        live.check_time(py, "advance", t, false)?;
        let stream = &mut live.stream;
        py.detach(|| stream.advance(t)).map_err(fail)
    }

    /// The live tracks' labels, in birth order (the rows of `state`).
    #[getter]
    fn ids(&self, py: Python<'_>) -> Vec<String> {
        self.live(py)
            .stream
            .tracks()
            .iter()
            .map(|t| t.id().to_string())
            .collect()
    }

    /// The live tracks' states `(X, Y, z)`, one row per track of `ids` (a new array).
    #[getter]
    fn state<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let live = self.live(py);
        live.started(py, "state")?;
        let state = live.stream.state();
        let rows = state.len() / 3;
        PyArray1::from_slice(py, state).reshape([rows, 3])
    }

    /// The state `[X, Y, z]` of the live track `id`, or None if there is none.
    fn track<'py>(&self, py: Python<'py>, id: &str) -> PyResult<Option<Bound<'py, PyArray1<f64>>>> {
        let live = self.live(py);
        live.started(py, "track")?;
        Ok(live
            .stream
            .track(id)
            .map(|state| PyArray1::from_slice(py, &state)))
    }

    /// With the filter, every live track's 1-sigma `[σ_X, σ_Y, σ_z]` (px, px, m) in birth
    /// order, an `n × 3` array; None for the plain schemes.
    #[getter]
    fn sigma<'py>(&self, py: Python<'py>) -> PyResult<Option<Bound<'py, PyArray2<f64>>>> {
        let live = self.live(py);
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
        let live = self.live(py);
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
        let live = self.live(py);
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
    fn time(&self, py: Python<'_>) -> PyResult<f64> {
        let live = self.live(py);
        live.started(py, "time")?;
        Ok(live.stream.time())
    }

    /// The robot's configuration at the present (a new array).
    #[getter]
    fn configuration<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let live = self.live(py);
        live.started(py, "configuration")?;
        Ok(PyArray1::from_slice(py, live.stream.configuration()))
    }

    /// The counts so far: `images`, `late_images`, `too_old_images`, `births`, `deaths`,
    /// `associated`, `unassigned`, and `flagged` (the filter's fault test).
    #[getter]
    fn counters<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let c = self.live(py).stream.counters();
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
        let live = self.live(py);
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
