//! Exact rigid motion: the SE(3) exponential of a body twist and its inverse, the logarithm
//! (math §3.5).

#[allow(unused_imports)]
use crate::prelude::*;

use crate::{Scalar, Twist};
use nalgebra::{Isometry3, Matrix3, Translation3, UnitQuaternion, Vector3};

/// Below this rotation angle (rad), `(θ − sin θ)/θ³` is evaluated by its Taylor series
/// (whose closed form cancels: it would lose `ε/(θ²/6)` relative accuracy).
pub const SMALL_ANGLE: f64 = 0.5;

/// The displacement of a camera that moves with the constant body twist `twist` for `tau`
/// seconds: `exp(τ ξ^)`, with `ξ^ = [[ [Ω]×, V ], [0, 0]]` (math §3.5).
///
/// The result `D` is the new camera pose expressed in the old camera frame
/// (`T_wc(t + τ) = T_wc(t) · D`), so a point fixed in the world moves in camera coordinates as
/// `p_new = D⁻¹ p_old = Rᵀ (p_old − t)`.
///
/// With `W = τ [Ω]×` and `θ = τ |Ω|`:
/// `R = I + (sin θ/θ) W + ((1 − cos θ)/θ²) W²`,
/// `t = (I + ((1 − cos θ)/θ²) W + ((θ − sin θ)/θ³) W²) τ V`.
/// The coefficients are evaluated without cancellation at every angle, including 0
/// ([`exp_coefficients`]). Valid for negative `tau`.
pub fn se3_exp<T: Scalar>(twist: &Twist<T>, tau: T) -> Isometry3<T> {
    let w = twist.angular * tau;
    let theta = w.norm();
    let (_, b, c) = exp_coefficients(theta);
    let wx = w.cross_matrix();
    let wx2 = wx * wx;
    // R = exp(W) is built from the scaled axis directly (a unit quaternion).
    let v = Matrix3::identity() + wx * b + wx2 * c;
    let t: Vector3<T> = v * (twist.linear * tau);
    let rotation = UnitQuaternion::from_scaled_axis(w);
    Isometry3::from_parts(Translation3::from(t), rotation)
}

/// `(sin θ/θ, (1 − cos θ)/θ², (θ − sin θ)/θ³)`, each accurate to rounding for every `θ ≥ 0`:
/// `sin θ/θ` by [`sinc`]; `(1 − cos θ)/θ² = ½ sinc(θ/2)²` (no cancellation); and
/// `(θ − sin θ)/θ³ = Σ_k (−1)^k θ^(2k)/(2k + 3)!` summed to `k = 6` below [`SMALL_ANGLE`] (the
/// next term is below 1e-18 there, and the closed form above it loses at most `6ε/θ²`).
pub fn exp_coefficients<T: Scalar>(theta: T) -> (T, T, T) {
    let half = sinc(T::of(0.5) * theta);
    let c = if theta < T::of(SMALL_ANGLE) {
        // Horner on θ², with the factorials (2k + 3)!, k = 0..6 (exact in f64).
        const FACTORIALS: [f64; 7] = [
            6.0,
            120.0,
            5040.0,
            362_880.0,
            39_916_800.0,
            6_227_020_800.0,
            1_307_674_368_000.0,
        ];
        let t2 = theta * theta;
        FACTORIALS
            .iter()
            .enumerate()
            .rev()
            .fold(T::zero(), |sum, (k, &f)| {
                let sign = if k % 2 == 0 { T::one() } else { -T::one() };
                sum * t2 + sign / T::of(f)
            })
    } else {
        (theta - theta.sin()) / (theta * theta * theta)
    };
    (sinc(theta), T::of(0.5) * half * half, c)
}

/// `sin(u)/u`, by its series `1 − u²/6 + u⁴/120` for `|u| < 1e-4` (math §3.1).
pub fn sinc<T: Scalar>(u: T) -> T {
    if u.abs() < T::of(1e-4) {
        let u2 = u * u;
        T::one() - u2 / T::of(6.0) + u2 * u2 / T::of(120.0)
    } else {
        u.sin() / u
    }
}

/// The constant body twist that takes a camera through the displacement `motion` in `tau`
/// seconds: the inverse of [`se3_exp`], `ξ = log(D)/τ`, so that
/// `se3_exp(&se3_log(&d, τ), τ) = d` for every rotation angle below π.
///
/// `motion` is the new pose in the old camera frame, `D = T_wc(t)⁻¹ T_wc(t + τ)`, as
/// [`se3_exp`] returns it; the twist is expressed in the camera frame at `t` (the body twist
/// of math §3.5). With `Ω τ = θ a` the rotation's scaled axis (`θ ∈ [0, π]`) and
/// `W = [Ω τ]×`, the translation is `V τ = J⁻¹ t`, where
/// `J⁻¹ = I − W/2 + ((1 − (θ/2) cot(θ/2))/θ²) W²` inverts the `J` of [`se3_exp`]
/// ([`log_coefficient`]). At `θ = π` the axis's sign is nalgebra's choice: a half turn
/// is reached both ways.
///
/// `tau` must be non-zero (a time step between two poses); the result is then finite.
pub fn se3_log<T: Scalar>(motion: &Isometry3<T>, tau: T) -> Twist<T> {
    let w = motion.rotation.scaled_axis();
    let theta = w.norm();
    let wx = w.cross_matrix();
    let j_inv = Matrix3::identity() - wx * T::of(0.5) + wx * wx * log_coefficient(theta);
    let v: Vector3<T> = j_inv * motion.translation.vector;
    Twist::new(v / tau, w / tau)
}

/// The body twist, in the frame of the first pose, that takes `from` to `to` (two poses of
/// the camera in one fixed frame, `T_wc`) in `tau` seconds: `se3_log(from⁻¹ · to, τ)`. This
/// is how a camera's inputs are built from a motion-capture or odometry trajectory: each
/// held twist reproduces the next pose exactly under [`se3_exp`].
pub fn twist_between<T: Scalar>(from: &Isometry3<T>, to: &Isometry3<T>, tau: T) -> Twist<T> {
    se3_log(&(from.inverse() * to), tau)
}

/// `(1 − (θ/2) cot(θ/2))/θ²`, the `W²` coefficient of the inverse of the SE(3)
/// exponential's translation map, accurate to rounding for `θ ∈ [0, π]`: below
/// [`SMALL_ANGLE`] by the series `Σ_n 2^(2n) |B_2n| x^(2n−2) / (4 (2n)!)` in `x = θ/2`
/// (Bernoulli numbers; seven terms, the next below 1e-16 relative there), the closed form
/// above it (its cancellation costs about `4ε/θ²` per rounding of `x cot x`: below 5e-14
/// relative at the hand-over, and less above it).
pub fn log_coefficient<T: Scalar>(theta: T) -> T {
    if theta < T::of(SMALL_ANGLE) {
        // 2^(2n) |B_2n| / (2n)!, n = 1..7: 1/3, 1/45, 2/945, 1/4725, 2/93555,
        // 1382/638512875, 4/18243225.
        const SERIES: [f64; 7] = [
            1.0 / 3.0,
            1.0 / 45.0,
            2.0 / 945.0,
            1.0 / 4725.0,
            2.0 / 93555.0,
            1382.0 / 638_512_875.0,
            4.0 / 18_243_225.0,
        ];
        let x = T::of(0.5) * theta;
        let x2 = x * x;
        let sum = SERIES
            .iter()
            .rev()
            .fold(T::zero(), |sum, &c| sum * x2 + T::of(c));
        sum * T::of(0.25)
    } else {
        let x = T::of(0.5) * theta;
        (T::one() - x * x.cos() / x.sin()) / (theta * theta)
    }
}
