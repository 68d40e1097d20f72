//! `vislink.check_feature`: the checks the Rust features pass, run on a feature written in
//! Python: its `rate` against its `interaction` times random twists (the link
//! `ψ̇ = L(ψ) v`, book's math reference §1), and its `interaction` against central finite
//! differences of its exact rigid motion (`displace`), when it has one.

use crate::fail;
use crate::py_feature::{ErrorSlot, PyFeature, take_error};
use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use pyo3::prelude::*;
use pyo3::types::PyDict;
use vislink_core::{CoreError, Feature, RigidFeature, Twist};
use vislink_sim::noise::Rng;

/// The largest relative difference between `got` and `want` (scaled by `want`'s largest
/// magnitude, at least 1) and its component.
fn worst(got: &[f64], want: &[f64]) -> (f64, usize) {
    let scale = want.iter().fold(1.0f64, |m, v| m.max(v.abs()));
    got.iter()
        .zip(want)
        .map(|(g, w)| (g - w).abs() / scale)
        .enumerate()
        .fold((0.0, 0), |best, (i, d)| {
            if d > best.0 || d.is_nan() {
                (d, i)
            } else {
                best
            }
        })
}

/// The camera motion `exp(h e_j)` of the basis twist `e_j` (`Vx … Ωz`, camera frame) over
/// a time `h`: a translation along an axis or a rotation about one, both exact.
fn basis_motion(j: usize, h: f64) -> Isometry3<f64> {
    let mut axis = Vector3::zeros();
    axis[j % 3] = h;
    if j < 3 {
        Isometry3::from_parts(Translation3::from(axis), UnitQuaternion::identity())
    } else {
        Isometry3::from_parts(
            Translation3::identity(),
            UnitQuaternion::from_scaled_axis(axis),
        )
    }
}

/// The core's error as Python's, the callback's exception as its `__cause__`.
fn refused(py: Python<'_>, feature: &PyFeature, errors: &ErrorSlot, e: CoreError) -> PyErr {
    let error = fail(format!("check_feature: {}", e.describe(feature)));
    if let Some(cause) = take_error(errors) {
        error.set_cause(py, Some(cause));
    }
    error
}

/// The worst relative difference of `rate(state, v)` from `l v` over `twists` random twists
/// `v` (`l` the interaction matrix at `state`, row-major `dim x 6`); raises naming the worst
/// component and twist above `tolerance`.
fn check_rate(
    f: &PyFeature,
    (state, l): (&[f64], &[f64]),
    (twists, seed, tolerance): (usize, u64, f64),
    no: &dyn Fn(CoreError) -> PyErr,
) -> PyResult<f64> {
    let dim = state.len();
    // Seeded: the check gives the same verdict on every run.
    let mut random = Rng::new(seed);
    let (mut rate_worst, mut rate_at) = (0.0f64, (0, [0.0; 6]));
    let (mut rate, mut want) = (vec![0.0; dim], vec![0.0; dim]);
    for _ in 0..twists {
        let v: [f64; 6] = std::array::from_fn(|_| 2.0 * random.uniform() - 1.0);
        f.rate(state, &Twist::from_array(v), &mut rate)
            .map_err(no)?;
        for (i, w) in want.iter_mut().enumerate() {
            *w = (0..6).map(|j| l[6 * i + j] * v[j]).sum();
        }
        let (d, i) = worst(&rate, &want);
        if d > rate_worst || d.is_nan() {
            (rate_worst, rate_at) = (d, (i, v));
        }
    }
    if rate_worst > tolerance || rate_worst.is_nan() {
        let (i, v) = rate_at;
        return Err(fail(format!(
            "check_feature: `rate` differs from `interaction` times the twist by {rate_worst:.3e} \
             (relative) at component {i} (`{}`) for the twist {v:?}",
            f.component_name(i)
        )));
    }
    Ok(rate_worst)
}

/// The worst relative difference of every column `j` of `l` (the interaction matrix at
/// `state`) from the central difference of `displace` along the basis motion `exp(±h e_j)`;
/// raises naming the worst entry above the tolerance (at least the difference's own error).
fn check_interaction(
    f: &PyFeature,
    (state, l): (&[f64], &[f64]),
    (step, tolerance): (f64, f64),
    no: &dyn Fn(CoreError) -> PyErr,
) -> PyResult<f64> {
    let dim = state.len();
    let mut displaced = [state.to_vec(), state.to_vec()];
    let (mut fd_worst, mut fd_at) = (0.0f64, (0, 0));
    let mut column = vec![0.0; dim];
    for j in 0..6 {
        for (s, sign) in displaced.iter_mut().zip([1.0, -1.0]) {
            s.copy_from_slice(state);
            f.displace(s, &basis_motion(j, sign * step)).map_err(no)?;
        }
        let difference: Vec<f64> = displaced[0]
            .iter()
            .zip(&displaced[1])
            .map(|(a, b)| (a - b) / (2.0 * step))
            .collect();
        for (i, c) in column.iter_mut().enumerate() {
            *c = l[6 * i + j];
        }
        let (d, i) = worst(&column, &difference);
        if d > fd_worst || d.is_nan() {
            (fd_worst, fd_at) = (d, (i, j));
        }
    }
    // A central difference is exact to O(h²) plus rounding O(ε / h).
    let allowed = tolerance.max(10.0 * step * step + 1e3 * f64::EPSILON / step);
    if fd_worst > allowed || fd_worst.is_nan() {
        let (i, j) = fd_at;
        let axis = ["Vx", "Vy", "Vz", "Ωx", "Ωy", "Ωz"][j];
        return Err(fail(format!(
            "check_feature: `interaction`[{i}, {j}] (`{}` by {axis}) differs from the finite \
             difference of `displace` by {fd_worst:.3e} (relative)",
            f.component_name(i)
        )));
    }
    Ok(fd_worst)
}

/// Checks a feature written in Python at `state`: its `rate(state, v)` against
/// `interaction(state) @ v` for `twists` random twists `v` (components in `[-1, 1)`), and,
/// when it has `displace`, each column `j` of `interaction(state)` against the central
/// difference `(displace(state, exp(h e_j)) − displace(state, exp(−h e_j))) / 2h`. Returns
/// `{"rate": worst, "interaction": worst or None}`, the largest relative differences; raises
/// `VislinkError` naming the worst component and twist when one exceeds `tolerance`.
#[pyfunction]
#[pyo3(signature = (feature, state, twists=20, seed=0, step=1e-6, tolerance=1e-6))]
pub(crate) fn check_feature<'py>(
    py: Python<'py>,
    feature: &Bound<'py, PyAny>,
    state: &Bound<'py, PyAny>,
    twists: usize,
    seed: u64,
    step: f64,
    tolerance: f64,
) -> PyResult<Bound<'py, PyDict>> {
    let errors = ErrorSlot::default();
    let f = PyFeature::new(feature, errors.clone())?;
    let dim = f.dim();
    let state = crate::arrays::vector(state, "state", dim)?;
    if !(step > 0.0 && step.is_finite()) {
        return Err(fail(format!("`step` = {step} must be a positive time")));
    }
    let no = |e| refused(py, &f, &errors, e);
    f.check_state(&state).map_err(no)?;
    let mut l = vec![0.0; 6 * dim];
    f.interaction(&state, &mut l).map_err(no)?;
    let rate_worst = check_rate(&f, (&state, &l), (twists, seed, tolerance), &no)?;
    let out = PyDict::new(py);
    out.set_item("rate", rate_worst)?;
    if !feature.hasattr("displace")? {
        out.set_item("interaction", py.None())?;
        return Ok(out);
    }
    let fd_worst = check_interaction(&f, (&state, &l), (step, tolerance), &no)?;
    out.set_item("interaction", fd_worst)?;
    Ok(out)
}
