//! Raw pixels in a log: a point's `u<i>, v<i>` columns instead of `X<i>, Y<i>`, turned into
//! the feature state through the camera and back (math §14.5).

use crate::LogProblem;
use std::sync::Arc;
use vislink_camera::CalibratedCamera;

/// The raw image a log's `u<i>, v<i>` columns are pixels of.
#[derive(Debug, Clone)]
pub(crate) enum RawImage {
    /// The ideal camera: `X = u − u0`, `Y = v − v0`.
    Ideal { u0: f64, v0: f64 },
    /// A calibrated camera: undistorted into the state, distorted back (math §14.5).
    Calibrated(Arc<CalibratedCamera>),
}

impl RawImage {
    /// The feature state `(X, Y)` of the raw pixel `(u, v)`.
    pub(crate) fn to_state(&self, u: f64, v: f64) -> Result<(f64, f64), LogProblem> {
        match self {
            RawImage::Ideal { u0, v0 } => Ok((u - u0, v - v0)),
            RawImage::Calibrated(camera) => {
                camera
                    .raw_to_state(u, v)
                    .map_err(|e| LogProblem::NotInvertible {
                        u,
                        v,
                        message: e.to_string(),
                    })
            }
        }
    }

    /// The 1-sigma `(σ_u, σ_v)` of the raw pixel of the state `(X, Y)` whose covariance is
    /// `[P_XX, P_XY, P_YY]`, to first order through the lens: `A P Aᵀ` with
    /// `A = ∂(u, v)/∂(X, Y) = diag(1, fy/fx) D`, `D` the lens's Jacobian at `(X, Y)/fx`
    /// (identity for the ideal camera); `None` where the lens gives no pixel.
    pub(crate) fn sigma_raw(&self, x: f64, y: f64, p: [f64; 3]) -> Option<(f64, f64)> {
        let a = match self {
            RawImage::Ideal { .. } => [[1.0, 0.0], [0.0, 1.0]],
            RawImage::Calibrated(camera) => {
                camera.state_to_raw(x, y).ok()?;
                let fx = camera.intrinsics().fx();
                let fy = camera.intrinsics().fy();
                let d = camera.lens().jacobian(x / fx, y / fx);
                [d[0], [fy / fx * d[1][0], fy / fx * d[1][1]]]
            }
        };
        let [pxx, pxy, pyy] = p;
        let var = |r: [f64; 2]| r[0] * r[0] * pxx + 2.0 * r[0] * r[1] * pxy + r[1] * r[1] * pyy;
        Some((var(a[0]).max(0.0).sqrt(), var(a[1]).max(0.0).sqrt()))
    }

    /// The raw pixel of the state `(X, Y)`, or `None` if the lens gives none (a point outside
    /// its invertible region).
    pub(crate) fn to_raw(&self, x: f64, y: f64) -> Option<(f64, f64)> {
        match self {
            RawImage::Ideal { u0, v0 } => Some((x + u0, y + v0)),
            RawImage::Calibrated(camera) => camera.state_to_raw(x, y).ok(),
        }
    }
}

/// How a state component appears in the log and in EST.csv.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) enum Pixel {
    /// As the state component itself.
    State,
    /// A point's `X` given as raw `u`; the point's `Y` (raw `v`) is component `partner`.
    U { partner: usize },
    /// A point's `Y` given as raw `v`; the point's `X` (raw `u`) is component `partner`.
    V { partner: usize },
}

/// `name` with its one-letter axis renamed by `axes` (`[(from, to); 2]`), if it is such an
/// axis followed by a point number (`X3` → `u3`).
fn renamed(name: &str, axes: [(&str, char); 2]) -> Option<String> {
    let (axis, digits) = name.split_at_checked(1)?;
    if digits.is_empty() || !digits.bytes().all(|b| b.is_ascii_digit()) {
        return None;
    }
    let (_, to) = axes.iter().find(|(from, _)| *from == axis)?;
    Some(format!("{to}{digits}"))
}

/// The raw-pixel column name of the state column `name`: `X<i>` → `u<i>`, `Y<i>` → `v<i>`.
pub(crate) fn raw_name(name: &str) -> Option<String> {
    renamed(name, [("X", 'u'), ("Y", 'v')])
}

/// The state column name of the raw-pixel column `name`: `u<i>` → `X<i>`, `v<i>` → `Y<i>`.
pub(crate) fn state_name(name: &str) -> Option<String> {
    renamed(name, [("u", 'X'), ("v", 'Y')])
}

#[cfg(test)]
mod tests {
    use super::*;
    use vislink_camera::{Intrinsics, PlumbBob};

    /// The raw 1-sigma of a calibrated camera is the covariance pushed through the
    /// derivative of the state-to-raw map, checked here against central differences of
    /// that map (the lens's own distortion, not its Jacobian).
    #[test]
    fn raw_sigmas_follow_the_lens_to_first_order() {
        let camera = Arc::new(
            CalibratedCamera::new(
                Intrinsics::new(812.4, 809.1, 331.7, 244.2).unwrap(),
                Box::new(PlumbBob::new(-0.28, 0.09, 0.001, -0.0005, -0.01).unwrap()),
                Some((640.0, 480.0)),
            )
            .unwrap(),
        );
        let raw = RawImage::Calibrated(Arc::clone(&camera));
        let (x, y) = (210.0, -140.0);
        let p = [4.0, 1.5, 2.25];
        let (su, sv) = raw.sigma_raw(x, y, p).unwrap();
        let h = 1e-3;
        let d = |dx: f64, dy: f64| {
            let a = camera.state_to_raw(x + dx, y + dy).unwrap();
            let b = camera.state_to_raw(x - dx, y - dy).unwrap();
            ((a.0 - b.0) / (2.0 * h), (a.1 - b.1) / (2.0 * h))
        };
        let (ux, vx) = d(h, 0.0);
        let (uy, vy) = d(0.0, h);
        let var = |a: f64, b: f64| a * a * p[0] + 2.0 * a * b * p[1] + b * b * p[2];
        assert!((su - var(ux, uy).sqrt()).abs() < 1e-6 * su, "{su}");
        assert!((sv - var(vx, vy).sqrt()).abs() < 1e-6 * sv, "{sv}");
        // The ideal camera: the state's own sigmas.
        let ideal = RawImage::Ideal {
            u0: 320.0,
            v0: 240.0,
        };
        assert_eq!(ideal.sigma_raw(x, y, p), Some((2.0, 1.5)));
    }
}
