//! `vislink.Tracker`: the image front end (`vislink_vision::Tracker`) for a Python loop:
//! numpy images (8-bit grey, 16-bit registered depth) in, every live track's row out.

use crate::fail;
use numpy::{PyArray1, PyReadonlyArray2, PyUntypedArrayMethods};
use pyo3::prelude::*;
use pyo3::types::PyDict;
use std::path::PathBuf;
use std::sync::{Mutex, MutexGuard};
use vislink_registry::Registry;
use vislink_replay::ReplaySetup;
use vislink_vision::image;
use vislink_vision::{DepthImage, GrayImage, TrackRow, TrackerConfig};

/// The front end of a SETUP.toml's camera: `input(t, twist)` (the camera's body twist held
/// from `t` on), then `frame(t, image, depth)` at each image, `missing_frame(t)` for one
/// that does not come. Each returns every live track's row at `t`.
#[pyclass(name = "Tracker", module = "vislink")]
pub(crate) struct PyTracker {
    // A pyclass may be shared between Python threads: the lock makes the tracker `Sync`.
    live: Mutex<vislink_vision::Tracker>,
}

impl PyTracker {
    fn live(&self, py: Python<'_>) -> MutexGuard<'_, vislink_vision::Tracker> {
        use pyo3::sync::MutexExt;
        self.live
            .lock_py_attached(py)
            .unwrap_or_else(|p| p.into_inner())
    }
}

/// The rows as a dict of columns: `id`, `source` (lists of str), `u`, `v`, `z`, `sigma_u`,
/// `sigma_v` (float64 arrays; the sigmas NaN without the filter).
fn columns<'py>(py: Python<'py>, rows: &[TrackRow]) -> PyResult<Bound<'py, PyDict>> {
    let out = PyDict::new(py);
    let ids: Vec<&str> = rows.iter().map(|r| &*r.id).collect();
    let sources: Vec<&str> = rows.iter().map(|r| r.source.name()).collect();
    out.set_item("id", ids)?;
    out.set_item("source", sources)?;
    let column = |f: &dyn Fn(&TrackRow) -> f64| -> Vec<f64> { rows.iter().map(f).collect() };
    let nan = f64::NAN;
    for (name, values) in [
        ("u", column(&|r| r.u)),
        ("v", column(&|r| r.v)),
        ("z", column(&|r| r.z)),
        ("sigma_u", column(&|r| r.sigma.map_or(nan, |s| s.0))),
        ("sigma_v", column(&|r| r.sigma.map_or(nan, |s| s.1))),
    ] {
        out.set_item(name, PyArray1::from_vec(py, values))?;
    }
    Ok(out)
}

/// A `(height, width)` array of `name` as an image buffer (copied row by row).
fn image_of<T, P>(array: &PyReadonlyArray2<'_, T>) -> Option<image::ImageBuffer<P, Vec<T>>>
where
    T: numpy::Element + Copy + image::Primitive,
    P: image::Pixel<Subpixel = T>,
{
    let shape = array.shape();
    let (h, w) = (u32::try_from(shape[0]).ok()?, u32::try_from(shape[1]).ok()?);
    let values: Vec<T> = array.as_array().iter().copied().collect();
    image::ImageBuffer::from_raw(w, h, values)
}

/// The grey image argument: a 2-D uint8 array.
fn gray_of(value: &Bound<'_, PyAny>) -> PyResult<GrayImage> {
    let array: PyReadonlyArray2<'_, u8> = value.extract().map_err(|_| {
        fail(format!(
            "`image` must be a 2-D uint8 numpy array (height x width, grey), got {}",
            describe(value)
        ))
    })?;
    image_of(&array).ok_or_else(|| fail("`image` is too large"))
}

/// The depth argument: a 2-D uint16 array (the sensor's unit, 0 where it has none).
fn depth_of(value: &Bound<'_, PyAny>) -> PyResult<DepthImage> {
    let array: PyReadonlyArray2<'_, u16> = value.extract().map_err(|_| {
        fail(format!(
            "`depth` must be a 2-D uint16 numpy array (height x width, the sensor's unit, \
             0 where unknown), got {}",
            describe(value)
        ))
    })?;
    image_of(&array).ok_or_else(|| fail("`depth` is too large"))
}

/// A value's type, and its dtype and shape if it has them.
fn describe(value: &Bound<'_, PyAny>) -> String {
    let dtype = value
        .getattr("dtype")
        .and_then(|d| d.str().map(|s| s.to_string()));
    let shape = value
        .getattr("shape")
        .and_then(|s| s.extract::<Vec<usize>>())
        .map(|s| crate::arrays::shape_text(&s));
    match (dtype, shape) {
        (Ok(d), Ok(s)) => format!("dtype {d}, shape {s}"),
        _ => value
            .get_type()
            .name()
            .map_or_else(|_| "another type".into(), |n| format!("a {n}")),
    }
}

#[pymethods]
impl PyTracker {
    /// The front end of `setup`'s camera (`[robot] kind = "camera"`, `[camera]`, its scheme;
    /// `[tracker]` over the defaults, depth in millimetres unless `depth_scale` says).
    #[new]
    fn new(setup: PathBuf) -> PyResult<Self> {
        let registry = Registry::builtin();
        let parsed = ReplaySetup::from_file_with(&setup, &registry).map_err(fail)?;
        let text = std::fs::read_to_string(&setup)
            .map_err(|e| fail(format!("{}: {e}", setup.display())))?;
        let defaults = TrackerConfig {
            depth_scale: 1000.0,
            ..TrackerConfig::default()
        };
        let config = TrackerConfig::from_setup(&text, &setup.display().to_string(), defaults)
            .map_err(fail)?;
        let tracker = vislink_vision::Tracker::new(&parsed, config).map_err(fail)?;
        Ok(PyTracker {
            live: Mutex::new(tracker),
        })
    }

    /// The camera's body twist `[vx, vy, vz, wx, wy, wz]` (m/s, rad/s, its optical frame)
    /// from `t` on.
    fn input(&self, py: Python<'_>, t: f64, twist: &Bound<'_, PyAny>) -> PyResult<()> {
        let w = crate::arrays::vector(twist, "twist", 6)?;
        let twist = [w[0], w[1], w[2], w[3], w[4], w[5]];
        let mut live = self.live(py);
        let tracker = &mut *live;
        py.detach(|| tracker.input(t, twist)).map_err(fail)
    }

    /// The image taken at `t` (a 2-D uint8 array) with its registered depth (a 2-D uint16
    /// array of the same shape) if any: every live track's row at `t` as columns `id`,
    /// `source` (`tracked`, `predicted`, `reacquired`), `u`, `v` (raw pixels), `z` (m),
    /// `sigma_u`, `sigma_v` (px, NaN without the filter).
    #[pyo3(signature = (t, image, depth=None))]
    fn frame<'py>(
        &self,
        py: Python<'py>,
        t: f64,
        image: &Bound<'_, PyAny>,
        depth: Option<&Bound<'_, PyAny>>,
    ) -> PyResult<Bound<'py, PyDict>> {
        let gray = gray_of(image)?;
        let depth = depth.map(depth_of).transpose()?;
        if let Some(d) = &depth
            && d.dimensions() != gray.dimensions()
        {
            return Err(fail(format!(
                "`depth` is {}x{} but `image` {}x{} (width x height): a registered depth \
                 image has the image's size",
                d.width(),
                d.height(),
                gray.width(),
                gray.height()
            )));
        }
        let mut live = self.live(py);
        let tracker = &mut *live;
        let rows = py
            .detach(|| {
                tracker
                    .frame(t, &gray, depth.as_ref())
                    .map(<[TrackRow]>::to_vec)
            })
            .map_err(fail)?;
        columns(py, &rows)
    }

    /// The instant, on the inputs' clock, at which the frame stamped `t` is whole:
    /// `t + time_offset + readout/2` (the setup's `[camera]`). Give the inputs up to it
    /// before the frame.
    fn image_instant(&self, py: Python<'_>, t: f64) -> f64 {
        self.live(py).image_instant(t)
    }

    /// A frame that does not come at `t` (a blackout): every live track reconstructed
    /// there, as `frame`'s columns.
    fn missing_frame<'py>(&self, py: Python<'py>, t: f64) -> PyResult<Bound<'py, PyDict>> {
        let mut live = self.live(py);
        let tracker = &mut *live;
        let rows = py
            .detach(|| tracker.missing_frame(t).map(<[TrackRow]>::to_vec))
            .map_err(fail)?;
        columns(py, &rows)
    }

    /// The counts so far: frames, blackout_frames, blank, frozen, gaps, births, tracked,
    /// lost_in_view, reacquired, ambiguous (candidates refused for a rival of nearly the same
    /// score), retired.
    fn counters<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let c = self.live(py).counters();
        let out = PyDict::new(py);
        for (name, value) in [
            ("frames", c.frames),
            ("blackout_frames", c.blackout_frames),
            ("blank", c.blank),
            ("frozen", c.frozen),
            ("gaps", c.gaps),
            ("births", c.births),
            ("tracked", c.tracked),
            ("lost_in_view", c.lost_in_view),
            ("reacquired", c.reacquired),
            ("ambiguous", c.ambiguous),
            ("retired", c.retired),
        ] {
            out.set_item(name, value)?;
        }
        Ok(out)
    }
}
