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
