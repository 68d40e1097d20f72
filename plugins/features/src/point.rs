//! The math of one image point (math §1), the one home of the formulas that
//! [`Points`](crate::Points), [`PointCloud`](crate::PointCloud),
//! [`InverseDepthCloud`](crate::InverseDepthCloud) and
//! [`PointSetMoments`](crate::PointSetMoments) apply to each of their points: its projection
//! (§1.1), its interaction rows (§1.2, in depth `z` or inverse depth `ρ = 1/z`), its rate and
//! the rate's `3 × 3` Jacobian (§1.3), and its rigid move.
//!
//! A point `p = (x, y, z)` of the camera frame (x right, y down, z forward, `z > 0`) is the
//! image point `X = f x/z`, `Y = f y/z` (pixels relative to the principal point) with its
//! depth `z`; a world-fixed point moves as `ṗ = −V − Ω × p` along the camera twist `(V, Ω)`.
//! The layouts differ only in where a point's three numbers sit in the state and whether
//! they run eight points at a time; the arithmetic of each formula is written here once, so
//! the layouts compute the same numbers bit for bit where they use the same form.

#[allow(unused_imports)]
use crate::prelude::*;

use nalgebra::{Isometry3, Matrix3, Point3, Vector3};
use vislink_core::simd::{MulAdd, Unfused};
use vislink_core::{Scalar, Twist};

/// The camera-frame point `p = (X z/f, Y z/f, z)` of the image point `(X, Y)` at depth `z`
/// (math §1.1).
#[inline(always)]
pub(crate) fn point_of_image<T: Scalar>(f: T, x: T, y: T, z: T) -> Point3<T> {
    let k = z / f;
    Point3::new(x * k, y * k, z)
}

/// The image point and depth `(f x/z, f y/z, z)` of the camera-frame point `p` (math §1.1;
/// `z ≠ 0` is the caller's check). A rigid move `p_new = motion⁻¹ p` in its reference form
/// is [`point_of_image`], the isometry, then this projection (14 operations per point);
/// [`moved_depth`] and [`moved_inverse`] are the same move in fewer operations, equal to
/// rounding.
#[inline(always)]
pub(crate) fn image_of_point<T: Scalar>(f: T, p: &Point3<T>) -> [T; 3] {
    [f * p.x / p.z, f * p.y / p.z, p.z]
}

/// The interaction rows `L_X`, `L_Y`, `L_z` of the image point `(X, Y)` at depth `z` for a
/// camera of focal length `f` (math §1.2; columns `Vx, Vy, Vz, Ωx, Ωy, Ωz`):
///
/// ```text
/// L_X = [ −f/z,   0,   X/z,   X Y/f,      −(f + X²/f),  Y ]
/// L_Y = [   0,  −f/z,  Y/z,   f + Y²/f,   −X Y/f,      −X ]
/// L_z = [   0,    0,   −1,    −z Y/f,      z X/f,       0 ]
/// ```
///
/// With `f = 1` and the normalized `x = X/f`, `y = Y/f`, the first two are the classical
/// normalized rows `[−1/z, 0, x/z, x y, −(1 + x²), y]` and `[0, −1/z, y/z, 1 + y², −x y, −x]`
/// (the divisions by 1 are exact).
#[inline(always)]
pub(crate) fn interaction_rows<T: Scalar>(f: T, x: T, y: T, z: T) -> [[T; 6]; 3] {
    let zero = T::zero();
    [
        [-f / z, zero, x / z, x * y / f, -(f + x * x / f), y],
        [zero, -f / z, y / z, f + y * y / f, -x * y / f, -x],
        [zero, zero, -T::one(), -z * y / f, z * x / f, zero],
    ]
}

/// The interaction rows of the image point `(X, Y)` with inverse depth `ρ = 1/z`: §1.2's
/// `L_X`, `L_Y` with `1/z = ρ`, and `L_ρ = −ρ² L_z` (since `ρ̇ = −ż/z²`):
///
/// ```text
/// L_X = [ −f ρ,   0,   X ρ,   X Y/f,      −(f + X²/f),  Y ]
/// L_Y = [   0,  −f ρ,  Y ρ,   f + Y²/f,   −X Y/f,      −X ]
/// L_ρ = [   0,    0,   ρ²,    ρ Y/f,      −ρ X/f,       0 ]
/// ```
#[inline(always)]
#[cfg_attr(not(feature = "std"), allow(dead_code))]
pub(crate) fn inverse_interaction_rows<T: Scalar>(f: T, x: T, y: T, rho: T) -> [[T; 6]; 3] {
    let zero = T::zero();
    [
        [-f * rho, zero, x * rho, x * y / f, -(f + x * x / f), y],
        [zero, -f * rho, y * rho, f + y * y / f, -x * y / f, -x],
        [zero, zero, rho * rho, rho * y / f, -rho * x / f, zero],
    ]
}

/// The per-evaluation constants of the point rate (math §1.3), shared by every point layout
/// so that all compute the same numbers, bit for bit.
///
/// With `a = (x Ωy − y Ωx)/f` the rates of §1.3 factor as
/// `X_dot = (x Vz − f Vx)/z − x a − f Ωy + y Ωz`,
/// `Y_dot = (y Vz − f Vy)/z − y a + f Ωx − x Ωz`, `z_dot = z a − Vz`
/// (21 operations and one division per point). When the twist has `Vy = Ωx = Ωz = 0`
/// exactly (a camera moving in a horizontal plane about a vertical axis, such as the
/// Super-Scout's), [`RateCoefficients::planar`] is true and the terms that vanish are left
/// out: `X_dot = (x Vz − f Vx)/z − x a − f Ωy`, `Y_dot = (y Vz)/z − y a`, `a = x Ωy / f`
/// (13 operations and one division), the same values (the dropped terms are exact zeros).
#[derive(Debug, Clone, Copy)]
pub(crate) struct RateCoefficients<T: Scalar = f64> {
    planar: bool,
    vz: T,
    wz: T,
    f_vx: T,
    f_vy: T,
    f_wx: T,
    f_wy: T,
    wx_f: T,
    wy_f: T,
}

impl<T: Scalar> RateCoefficients<T> {
    /// The coefficients for a camera of focal length `f` (`inverse_f = 1/f`, kept by the
    /// feature so that no evaluation divides by `f`).
    pub(crate) fn new(f: T, inverse_f: T, twist: &Twist<T>) -> Self {
        let [vx, vy, vz, wx, wy, wz] = twist.to_array();
        let zero = T::zero();
        RateCoefficients {
            planar: vy == zero && wx == zero && wz == zero,
            vz,
            wz,
            f_vx: f * vx,
            f_vy: f * vy,
            f_wx: f * wx,
            f_wy: f * wy,
            wx_f: wx * inverse_f,
            wy_f: wy * inverse_f,
        }
    }

    /// Whether `Vy = Ωx = Ωz = 0`: [`rate`](RateCoefficients::rate) may then be called
    /// with `PLANAR = true`.
    #[inline(always)]
    pub(crate) fn planar(&self) -> bool {
        self.planar
    }

    /// `(X_dot, Y_dot, z_dot)` of one point; with `PLANAR` (only if
    /// [`planar`](RateCoefficients::planar)), without the terms that are exact zeros.
    #[inline(always)]
    pub(crate) fn rate<const PLANAR: bool>(&self, x: T, y: T, z: T) -> [T; 3] {
        self.rate_with::<PLANAR, Unfused>(x, y, z)
    }

    /// [`rate`](RateCoefficients::rate) with multiply-add `M`: with [`Unfused`] exactly
    /// its operations (each `M` call is the plain expression it names), with
    /// [`Fused`](vislink_core::simd::Fused) the same formula with its products fused into
    /// the additions that follow them (the batch kernels' FMA path).
    #[inline(always)]
    pub(crate) fn rate_with<const PLANAR: bool, M: MulAdd>(&self, x: T, y: T, z: T) -> [T; 3] {
        let inv_z = T::one() / z;
        if PLANAR {
            let a = x * self.wy_f;
            return [
                // (x Vz − f Vx)/z − x a − f Ωy
                M::neg_mul_add(x, a, M::mul_sub(x, self.vz, self.f_vx) * inv_z) - self.f_wy,
                // y Vz / z − y a
                M::neg_mul_add(y, a, y * self.vz * inv_z),
                // z a − Vz
                M::mul_sub(z, a, self.vz),
            ];
        }
        let a = M::neg_mul_add(y, self.wx_f, x * self.wy_f);
        [
            // (x Vz − f Vx)/z − x a − f Ωy + y Ωz
            M::mul_add(
                y,
                self.wz,
                M::neg_mul_add(x, a, M::mul_sub(x, self.vz, self.f_vx) * inv_z) - self.f_wy,
            ),
            // (y Vz − f Vy)/z − y a + f Ωx − x Ωz
            M::neg_mul_add(
                x,
                self.wz,
                M::neg_mul_add(y, a, M::mul_sub(y, self.vz, self.f_vy) * inv_z) + self.f_wx,
            ),
            // z a − Vz
            M::mul_sub(z, a, self.vz),
        ]
    }

    /// `(X_dot, Y_dot, ρ_dot)` of one point held with its inverse depth `ρ = 1/z`, no
    /// division: with `a = (X Ωy − Y Ωx)/f` and `b = ρ Vz − a` (`= ρ̇/ρ = −ż/z`),
    /// `X_dot = X b − f Vx ρ − f Ωy + Y Ωz`, `Y_dot = Y b − f Vy ρ + f Ωx − X Ωz`,
    /// `ρ_dot = ρ b` (math §1.3 with `1/z = ρ`, regrouped: 18 operations, 9 with
    /// `PLANAR`, only if [`planar`](RateCoefficients::planar), where the terms that are
    /// exact zeros are left out), with multiply-add `M` (as in
    /// [`rate_with`](RateCoefficients::rate_with)).
    #[inline(always)]
    #[cfg_attr(not(feature = "std"), allow(dead_code))]
    pub(crate) fn rate_inverse_with<const PLANAR: bool, M: MulAdd>(
        &self,
        x: T,
        y: T,
        rho: T,
    ) -> [T; 3] {
        if PLANAR {
            let b = M::neg_mul_add(x, self.wy_f, rho * self.vz);
            return [
                M::neg_mul_add(self.f_vx, rho, x * b) - self.f_wy,
                y * b,
                rho * b,
            ];
        }
        let b = M::mul_sub(rho, self.vz, M::neg_mul_add(y, self.wx_f, x * self.wy_f));
        [
            M::mul_add(
                y,
                self.wz,
                M::neg_mul_add(self.f_vx, rho, x * b) - self.f_wy,
            ),
            M::neg_mul_add(
                x,
                self.wz,
                M::neg_mul_add(self.f_vy, rho, y * b) + self.f_wx,
            ),
            rho * b,
        ]
    }
}

/// The per-evaluation constants of the point rate's `3 × 3` Jacobian (math §1.3): the
/// twist's rotation scaled by `1/f` once (`Ωx/f`, `Ωy/f`), and `f Vx`, `f Vy`.
#[derive(Debug, Clone, Copy)]
pub(crate) struct JacobianCoefficients<T: Scalar = f64> {
    f_vx: T,
    f_vy: T,
    vz: T,
    wz: T,
    wx_f: T,
    wy_f: T,
}

impl<T: Scalar> JacobianCoefficients<T> {
    /// The coefficients for a camera of focal length `f` along `twist`.
    pub(crate) fn new(f: T, twist: &Twist<T>) -> Self {
        let [vx, vy, vz, wx, wy, wz] = twist.to_array();
        JacobianCoefficients {
            f_vx: f * vx,
            f_vy: f * vy,
            vz,
            wz,
            wx_f: wx / f,
            wy_f: wy / f,
        }
    }

    /// `∂(X_dot, Y_dot, z_dot)/∂(X, Y, z)` of one point, row-major (math §1.3; one division):
    ///
    /// ```text
    /// [ Vz/z + Y Ωx/f − 2X Ωy/f,   X Ωx/f + Ωz,               (f Vx − X Vz)/z² ]
    /// [ −Y Ωy/f − Ωz,              Vz/z + 2Y Ωx/f − X Ωy/f,   (f Vy − Y Vz)/z² ]
    /// [ z Ωy/f,                    −z Ωx/f,                   (X Ωy − Y Ωx)/f  ]
    /// ```
    #[inline(always)]
    pub(crate) fn depth_block(&self, x: T, y: T, z: T) -> [T; 9] {
        let Self {
            f_vx,
            f_vy,
            vz,
            wz,
            wx_f,
            wy_f,
        } = *self;
        let two = T::of(2.0);
        let inv_z = T::one() / z;
        let vz_z = vz * inv_z;
        let inv_z2 = inv_z * inv_z;
        [
            vz_z + y * wx_f - two * x * wy_f,
            x * wx_f + wz,
            (f_vx - x * vz) * inv_z2,
            -y * wy_f - wz,
            vz_z + two * y * wx_f - x * wy_f,
            (f_vy - y * vz) * inv_z2,
            z * wy_f,
            -z * wx_f,
            x * wy_f - y * wx_f,
        ]
    }

    /// `∂(X_dot, Y_dot, ρ_dot)/∂(X, Y, ρ)` of one point held with its inverse depth,
    /// row-major: [`RateCoefficients::rate_inverse_with`]'s rates differentiated, with
    /// `a = (X Ωy − Y Ωx)/f` (no division):
    ///
    /// ```text
    /// [ ρ Vz + Y Ωx/f − 2X Ωy/f,   X Ωx/f + Ωz,               X Vz − f Vx ]
    /// [ −Y Ωy/f − Ωz,              ρ Vz + 2Y Ωx/f − X Ωy/f,   Y Vz − f Vy ]
    /// [ −ρ Ωy/f,                   ρ Ωx/f,                    2ρ Vz − a   ]
    /// ```
    #[inline(always)]
    #[cfg_attr(not(feature = "std"), allow(dead_code))]
    pub(crate) fn inverse_block(&self, x: T, y: T, rho: T) -> [T; 9] {
        let Self {
            f_vx,
            f_vy,
            vz,
            wz,
            wx_f,
            wy_f,
        } = *self;
        let two = T::of(2.0);
        let rho_vz = rho * vz;
        [
            rho_vz + y * wx_f - two * x * wy_f,
            x * wx_f + wz,
            x * vz - f_vx,
            -y * wy_f - wz,
            rho_vz + two * y * wx_f - x * wy_f,
            y * vz - f_vy,
            -rho * wy_f,
            rho * wx_f,
            two * rho_vz - (x * wy_f - y * wx_f),
        ]
    }
}

/// The rigid move `p_new = R p + t` of a motion (the inverse of the camera's), prepared for
/// points held as `(X, Y, z)`: `(M, t)` with `M = R diag(1/f, 1/f, 1)`, so that a point
/// moves to `q = z M (X, Y, 1) + t` ([`moved_depth`]), since `p = z (X/f, Y/f, 1)`.
#[cfg_attr(not(feature = "std"), allow(dead_code))]
pub(crate) fn depth_transform<T: Scalar>(motion: &Isometry3<T>, f: T) -> (Matrix3<T>, Vector3<T>) {
    let inverse = motion.inverse();
    let r = inverse.rotation.to_rotation_matrix().into_inner();
    let m = Matrix3::new(
        r[(0, 0)] / f,
        r[(0, 1)] / f,
        r[(0, 2)],
        r[(1, 0)] / f,
        r[(1, 1)] / f,
        r[(1, 2)],
        r[(2, 0)] / f,
        r[(2, 1)] / f,
        r[(2, 2)],
    );
    (m, inverse.translation.vector)
}

/// The image point `(X, Y, z)` moved by [`depth_transform`]'s `(M, t)` and reprojected:
/// `q = z M (X, Y, 1) + t` (11 operations, against 14 for projecting out `p` first), then
/// `(q_x f/q_z, q_y f/q_z, q_z)`; with multiply-add `A` (with [`Unfused`],
/// `m00 x + m01 y + m02` and `z u + t` exactly).
#[inline(always)]
#[cfg_attr(not(feature = "std"), allow(dead_code))]
pub(crate) fn moved_depth<T: Scalar, A: MulAdd>(
    f: T,
    m: &Matrix3<T>,
    t: &Vector3<T>,
    x: T,
    y: T,
    z: T,
) -> [T; 3] {
    let ux = A::mul_add(m[(0, 1)], y, m[(0, 0)] * x) + m[(0, 2)];
    let uy = A::mul_add(m[(1, 1)], y, m[(1, 0)] * x) + m[(1, 2)];
    let uz = A::mul_add(m[(2, 1)], y, m[(2, 0)] * x) + m[(2, 2)];
    let (qx, qy, qz) = (
        A::mul_add(z, ux, t.x),
        A::mul_add(z, uy, t.y),
        A::mul_add(z, uz, t.z),
    );
    let scale = f / qz;
    [qx * scale, qy * scale, qz]
}

/// The rigid move `p_new = R p + t` of a motion (its inverse), prepared for points held as
/// `(X, Y, ρ)`: it acts on the homogeneous `ρ p = (X/f, Y/f, 1)` as
/// `M = diag(f, f, 1) R diag(1/f, 1/f, 1)` and `u = (f t_x, f t_y, t_z)`, so that
/// `q = M (X, Y, 1) + ρ u` is `ρ (f x', f y', z')` of the moved point `p_new = (x', y', z')`
/// ([`moved_inverse`]).
#[cfg_attr(not(feature = "std"), allow(dead_code))]
pub(crate) fn inverse_transform<T: Scalar>(
    motion: &Isometry3<T>,
    f: T,
) -> (Matrix3<T>, Vector3<T>) {
    let inverse = motion.inverse();
    let r = inverse.rotation.to_rotation_matrix().into_inner();
    let t = inverse.translation.vector;
    let m = Matrix3::new(
        r[(0, 0)],
        r[(0, 1)],
        f * r[(0, 2)],
        r[(1, 0)],
        r[(1, 1)],
        f * r[(1, 2)],
        r[(2, 0)] / f,
        r[(2, 1)] / f,
        r[(2, 2)],
    );
    (m, Vector3::new(f * t.x, f * t.y, t.z))
}

/// The point `(X, Y, ρ)` moved by [`inverse_transform`]'s `(M, u)`: `q = M (X, Y, 1) + ρ u`,
/// then `(q_x/q_z, q_y/q_z, ρ/q_z)` (one division, no projection of the 3D point), with
/// multiply-add `A` (with [`Unfused`], `m00 X + m01 Y + m02 + ρ u_x` exactly).
#[inline(always)]
#[cfg_attr(not(feature = "std"), allow(dead_code))]
pub(crate) fn moved_inverse<T: Scalar, A: MulAdd>(
    m: &Matrix3<T>,
    u: &Vector3<T>,
    x: T,
    y: T,
    rho: T,
) -> [T; 3] {
    let qx = A::mul_add(
        rho,
        u.x,
        A::mul_add(m[(0, 1)], y, m[(0, 0)] * x) + m[(0, 2)],
    );
    let qy = A::mul_add(
        rho,
        u.y,
        A::mul_add(m[(1, 1)], y, m[(1, 0)] * x) + m[(1, 2)],
    );
    let qz = A::mul_add(
        rho,
        u.z,
        A::mul_add(m[(2, 1)], y, m[(2, 0)] * x) + m[(2, 2)],
    );
    let s = T::one() / qz;
    [qx * s, qy * s, rho * s]
}
