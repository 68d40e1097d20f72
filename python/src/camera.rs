//! `vislink.CalibratedCamera`: a calibrated camera (intrinsics, a lens, an image size), its
//! conversions between camera-frame points, raw pixels, normalized coordinates and feature
//! states, vectorised over numpy arrays of points.

use crate::fail;
use numpy::{AllowTypeChange, PyArray1, PyArrayDyn, PyArrayLikeDyn, PyArrayMethods};
use pyo3::prelude::*;
use std::path::PathBuf;
use vislink_camera::{
    CalibratedCamera, CameraError, CameraInfo, Equidistant, Intrinsics, Lens, LensModel,
    NoDistortion, PlumbBob,
};

/// A calibrated camera: focal lengths `fx, fy` and principal point `u0, v0` (pixels), a lens
/// model with its coefficients, and optionally the image size.
#[pyclass(name = "CalibratedCamera", module = "vislink", frozen)]
pub(crate) struct PyCalibratedCamera {
    camera: CalibratedCamera<f64>,
    /// The lens model's name, as a camera_info file gives it (`none`, `plumb_bob`,
    /// `equidistant`).
    model: &'static str,
    /// The lens's coefficients, in the camera_info order.
    coefficients: Vec<f64>,
}

/// The lens of `model` with the coefficients `d`, and the model's name.
fn lens_of(model: &str, d: &[f64]) -> PyResult<(Box<dyn Lens<f64>>, &'static str)> {
    let count = |expected: usize| {
        if d.len() == expected {
            Ok(())
        } else {
            Err(fail(format!(
                "the `{model}` lens takes {expected} coefficients in `d`, got {}",
                d.len()
            )))
        }
    };
    Ok(match model {
        "none" => {
            count(0)?;
            (Box::new(NoDistortion), "none")
        }
        "plumb_bob" => {
            count(5)?;
            let lens = PlumbBob::new(d[0], d[1], d[2], d[3], d[4]).map_err(fail)?;
            (Box::new(lens), "plumb_bob")
        }
        "equidistant" => {
            count(4)?;
            let lens = Equidistant::new(d[0], d[1], d[2], d[3]).map_err(fail)?;
            (Box::new(lens), "equidistant")
        }
        other => {
            return Err(fail(format!(
                "unknown lens model `{other}`: the models are `none`, `plumb_bob` (d = [k1, \
                 k2, p1, p2, k3]) and `equidistant` (d = [k1, k2, k3, k4])"
            )));
        }
    })
}

/// The points of `array` as rows of `width` coordinates: an `N × width` array, or a single
/// point of shape `(width,)`. Also whether it was the single point (the answer then has one
/// dimension too).
fn rows_of(
    array: &PyArrayLikeDyn<'_, f64, AllowTypeChange>,
    what: &str,
    width: usize,
) -> PyResult<(Vec<f64>, bool)> {
    let view = array.as_array();
    let shape = view.shape();
    let single = match shape {
        [n] if *n == width => true,
        [_, w] if *w == width => false,
        _ => {
            return Err(fail(format!(
                "`{what}` must be an N × {width} array (or one point of {width} values), got \
                 shape {shape:?}"
            )));
        }
    };
    Ok((view.iter().copied().collect(), single))
}

/// The answer's array: `values` as rows of `width`, or one point if `single`.
fn array_of<'py, T: numpy::Element>(
    py: Python<'py>,
    values: Vec<T>,
    width: usize,
    single: bool,
) -> PyResult<Bound<'py, PyArrayDyn<T>>> {
    let rows = values.len() / width.max(1);
    let flat = PyArray1::from_vec(py, values);
    let shape: Vec<usize> = match (single, width) {
        (true, 1) => Vec::new(),
        (true, _) => vec![width],
        (false, 1) => vec![rows],
        (false, _) => vec![rows, width],
    };
    flat.reshape(shape)
}

impl PyCalibratedCamera {
    /// Applies `convert` to each row of `input` (`IN` coordinates) with the GIL
    /// released; the first failure names its point (its row index, from 0 as numpy counts,
    /// and its coordinates).
    fn map<const IN: usize>(
        &self,
        py: Python<'_>,
        input: &PyArrayLikeDyn<'_, f64, AllowTypeChange>,
        (what, names, unit): (&str, &str, &str),
        convert: impl Fn(&CalibratedCamera<f64>, [f64; IN]) -> Result<(f64, f64), CameraError>
        + Send
        + Sync,
    ) -> PyResult<Py<PyArrayDyn<f64>>> {
        let (values, single) = rows_of(input, what, IN)?;
        let out = py.detach(|| {
            let mut out = Vec::with_capacity(values.len() / IN * 2);
            for (i, row) in values.chunks_exact(IN).enumerate() {
                let point: [f64; IN] = row.try_into().expect("rows of IN values");
                match convert(&self.camera, point) {
                    Ok((a, b)) => out.extend([a, b]),
                    Err(error) => {
                        let coordinates = point.map(|c| c.to_string()).join(", ");
                        return Err(format!(
                            "point {i} of `{what}`, {names} = ({coordinates}){unit}: {error}"
                        ));
                    }
                }
            }
            Ok(out)
        });
        Ok(array_of(py, out.map_err(fail)?, 2, single)?.unbind())
    }
}

#[pymethods]
impl PyCalibratedCamera {
    /// A camera of focal lengths `fx, fy` and principal point `u0, v0` (pixels; OpenCV's and
    /// ROS's `fx, fy, cx, cy`), the lens `model` with coefficients `d`, and the image
    /// `[0, width) × [0, height)` raw pixels if both are given.
    #[new]
    #[pyo3(signature = (fx, fy, u0, v0, model="none", d=Vec::new(), width=None, height=None))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        fx: f64,
        fy: f64,
        u0: f64,
        v0: f64,
        model: &str,
        d: Vec<f64>,
        width: Option<f64>,
        height: Option<f64>,
    ) -> PyResult<Self> {
        let image_size = match (width, height) {
            (Some(w), Some(h)) => Some((w, h)),
            (None, None) => None,
            _ => return Err(fail("give both `width` and `height`, or neither")),
        };
        let intrinsics = Intrinsics::new(fx, fy, u0, v0).map_err(fail)?;
        let (lens, model) = lens_of(model, &d)?;
        let camera = CalibratedCamera::new(intrinsics, lens, image_size).map_err(fail)?;
        Ok(PyCalibratedCamera {
            camera,
            model,
            coefficients: d,
        })
    }

    /// The camera of a ROS camera_info YAML file (`camera_calibration`'s format): its camera
    /// matrix, distortion model and coefficients, and image size.
    #[staticmethod]
    fn from_camera_info(path: PathBuf) -> PyResult<Self> {
        let info = CameraInfo::from_file(&path).map_err(fail)?;
        let camera = info.camera::<f64>().map_err(fail)?;
        let (model, coefficients) = match &info.lens {
            LensModel::PlumbBob(d) => ("plumb_bob", d.to_vec()),
            LensModel::Equidistant(d) => ("equidistant", d.to_vec()),
            // `LensModel::None` and any model a later reader adds without coefficients.
            _ => ("none", Vec::new()),
        };
        Ok(PyCalibratedCamera {
            camera,
            model,
            coefficients,
        })
    }

    /// The horizontal focal length, pixels.
    #[getter]
    fn fx(&self) -> f64 {
        self.camera.intrinsics().fx()
    }

    /// The vertical focal length, pixels.
    #[getter]
    fn fy(&self) -> f64 {
        self.camera.intrinsics().fy()
    }

    /// The principal point's column, pixels.
    #[getter]
    fn u0(&self) -> f64 {
        self.camera.intrinsics().principal_point().0
    }

    /// The principal point's row, pixels.
    #[getter]
    fn v0(&self) -> f64 {
        self.camera.intrinsics().principal_point().1
    }

    /// The lens model: `none`, `plumb_bob` or `equidistant`.
    #[getter]
    fn model(&self) -> &'static str {
        self.model
    }

    /// The lens's coefficients (`[k1, k2, p1, p2, k3]`, `[k1, k2, k3, k4]` or none).
    #[getter]
    fn coefficients<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        PyArray1::from_slice(py, &self.coefficients)
    }

    /// The image size `(width, height)`, pixels, or None if unknown.
    #[getter]
    fn image_size(&self) -> Option<(f64, f64)> {
        self.camera.image_size()
    }

    /// The raw pixels `(u, v)` (N × 2) of camera-frame points `(X, Y, Z)` (N × 3, metres).
    fn project(
        &self,
        py: Python<'_>,
        points: PyArrayLikeDyn<'_, f64, AllowTypeChange>,
    ) -> PyResult<Py<PyArrayDyn<f64>>> {
        self.map::<3>(
            py,
            &points,
            ("points", "(X, Y, Z)", " m"),
            |c, [x, y, z]| c.project(&nalgebra::Point3::new(x, y, z)),
        )
    }

    /// The undistorted normalized coordinates `(x, y)` (N × 2) of raw pixels `(u, v)`.
    fn undistort(
        &self,
        py: Python<'_>,
        uv: PyArrayLikeDyn<'_, f64, AllowTypeChange>,
    ) -> PyResult<Py<PyArrayDyn<f64>>> {
        self.map::<2>(py, &uv, ("uv", "(u, v)", " px"), |c, [u, v]| {
            c.raw_to_normalized(u, v)
        })
    }

    /// The raw pixels `(u, v)` (N × 2) of undistorted normalized coordinates `(x, y)`.
    fn distort(
        &self,
        py: Python<'_>,
        xy: PyArrayLikeDyn<'_, f64, AllowTypeChange>,
    ) -> PyResult<Py<PyArrayDyn<f64>>> {
        self.map::<2>(py, &xy, ("xy", "(x, y)", ""), |c, [x, y]| {
            c.normalized_to_raw(x, y)
        })
    }

    /// The feature states `(X, Y) = (fx x, fx y)` (N × 2) of raw pixels `(u, v)`.
    fn raw_to_state(
        &self,
        py: Python<'_>,
        uv: PyArrayLikeDyn<'_, f64, AllowTypeChange>,
    ) -> PyResult<Py<PyArrayDyn<f64>>> {
        self.map::<2>(py, &uv, ("uv", "(u, v)", " px"), |c, [u, v]| {
            c.raw_to_state(u, v)
        })
    }

    /// The raw pixels `(u, v)` (N × 2) of feature states `(X, Y)`.
    fn state_to_raw(
        &self,
        py: Python<'_>,
        states: PyArrayLikeDyn<'_, f64, AllowTypeChange>,
    ) -> PyResult<Py<PyArrayDyn<f64>>> {
        self.map::<2>(py, &states, ("states", "(X, Y)", " px"), |c, [x, y]| {
            c.state_to_raw(x, y)
        })
    }

    /// Whether each raw pixel `(u, v)` (N × 2) is inside the image: a bool array of N.
    fn is_visible<'py>(
        &self,
        py: Python<'py>,
        uv: PyArrayLikeDyn<'_, f64, AllowTypeChange>,
    ) -> PyResult<Bound<'py, PyArrayDyn<bool>>> {
        let (values, single) = rows_of(&uv, "uv", 2)?;
        let visible = values
            .chunks_exact(2)
            .map(|p| self.camera.is_visible(p[0], p[1]))
            .collect();
        array_of(py, visible, 1, single)
    }

    fn __repr__(&self) -> String {
        let (u0, v0) = self.camera.intrinsics().principal_point();
        let size = match self.camera.image_size() {
            Some((w, h)) => format!(", width={w}, height={h}"),
            None => String::new(),
        };
        format!(
            "CalibratedCamera(fx={}, fy={}, u0={u0}, v0={v0}, model='{}', d={:?}{size})",
            self.camera.intrinsics().fx(),
            self.camera.intrinsics().fy(),
            self.model,
            self.coefficients
        )
    }
}
