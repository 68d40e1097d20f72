//! Exact rigid motion: the SE(3) exponential of a body twist (MATH.md §3.5).

use crate::Twist;
use nalgebra::{Isometry3, Matrix3, Translation3, UnitQuaternion, Vector3};

/// Below this rotation angle (rad) the coefficients of [`se3_exp`] use their Taylor series.
pub const SMALL_ANGLE: f64 = 1e-3;

/// The displacement of a camera that moves with the constant body twist `twist` for `tau`
/// seconds: `exp(τ ξ^)`, with `ξ^ = [[ [Ω]×, V ], [0, 0]]` (MATH.md §3.5).
///
/// The result `D` is the new camera pose expressed in the old camera frame
/// (`T_wc(t + τ) = T_wc(t) · D`), so a point fixed in the world moves in camera coordinates as
/// `p_new = D⁻¹ p_old = Rᵀ (p_old − t)`.
///
/// With `W = τ [Ω]×` and `θ = τ |Ω|`:
/// `R = I + (sin θ/θ) W + ((1 − cos θ)/θ²) W²`,
/// `t = (I + ((1 − cos θ)/θ²) W + ((θ − sin θ)/θ³) W²) τ V`;
/// below [`SMALL_ANGLE`] the three coefficients are evaluated by their series, so the map is
/// accurate to rounding for every angle, including 0. Valid for negative `tau`.
pub fn se3_exp(twist: &Twist, tau: f64) -> Isometry3<f64> {
    let w = twist.angular * tau;
    let theta = w.norm();
    let (_, b, c) = exp_coefficients(theta);
    let wx = w.cross_matrix();
    let wx2 = wx * wx;
    // R = exp(W) is built from the scaled axis directly (a unit quaternion).
    let v = Matrix3::identity() + wx * b + wx2 * c;
    let t: Vector3<f64> = v * (twist.linear * tau);
    let rotation = UnitQuaternion::from_scaled_axis(w);
    Isometry3::from_parts(Translation3::from(t), rotation)
}

/// `(sin θ/θ, (1 − cos θ)/θ², (θ − sin θ)/θ³)`, by series for `θ <` [`SMALL_ANGLE`].
pub fn exp_coefficients(theta: f64) -> (f64, f64, f64) {
    if theta < SMALL_ANGLE {
        let t2 = theta * theta;
        (
            1.0 - t2 / 6.0 + t2 * t2 / 120.0,
            0.5 - t2 / 24.0 + t2 * t2 / 720.0,
            1.0 / 6.0 - t2 / 120.0 + t2 * t2 / 5040.0,
        )
    } else {
        let (s, c) = theta.sin_cos();
        (
            s / theta,
            (1.0 - c) / (theta * theta),
            (theta - s) / (theta * theta * theta),
        )
    }
}

/// `sin(u)/u`, by its series `1 − u²/6 + u⁴/120` for `|u| < 1e-4` (MATH.md §3.1).
pub fn sinc(u: f64) -> f64 {
    if u.abs() < 1e-4 {
        let u2 = u * u;
        1.0 - u2 / 6.0 + u2 * u2 / 120.0
    } else {
        u.sin() / u
    }
}
