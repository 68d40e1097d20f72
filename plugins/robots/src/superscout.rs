//! The Super-Scout II: a unicycle cart with a camera on a pan platform.

use nalgebra::{Isometry3, Matrix3, Rotation3, Translation3, UnitQuaternion, Vector3};
use vislink_core::{CoreError, ExactKinematics, Kinematics, Scalar, Twist, sinc};

/// The Super-Scout II cart with a camera on a pan platform (the paper's §3.1, Fig. 2;
/// math §2).
///
/// - Configuration `q = (x, y, θ, ϑ)`: the base point `M = (x, y)` in the world (z up), the
///   heading `θ`, and the pan angle `ϑ` (`pan`) relative to the base.
/// - Inputs `q_dot = (v, ω, ϖ)`: the cart's linear and angular velocities and the pan
///   platform's angular velocity (`v`, `omega`, `varpi`).
/// - Parameters: `Dx`, the distance from `M` to the pan centre `P` along the heading; `Dy`,
///   its lateral offset to the left of the heading ([`SuperScout::with_dy`], 0 by default:
///   the `y` translation of ViSP's Pioneer-with-pan `mMp`); `Cx`, `Cy`, the camera centre in
///   the pan frame (along / left of the camera heading); the camera height `h`.
///
/// The camera looks horizontally along `φ = θ + ϑ`. Its Jacobian depends only on `ϑ`
/// (math §2.2):
///
/// ```text
///          v          ω                          ϖ
/// Vx  = [  sin ϑ,   −(Dx cos ϑ + Dy sin ϑ + Cx),   −Cx ]
/// Vy  = [  0,         0,                            0  ]
/// Vz  = [  cos ϑ,     Dx sin ϑ − Dy cos ϑ − Cy,    −Cy ]
/// Ωx  = [  0,         0,                 0  ]
/// Ωy  = [  0,        −1,                −1  ]
/// Ωz  = [  0,         0,                 0  ]
/// ```
///
/// Under held inputs the base follows a circular arc (a line when `ω = 0`), evaluated in the
/// cancellation-free sinc form of math §3.1, and the pan angle grows linearly; both
/// [`advance`](Kinematics::advance) and [`displacement`](ExactKinematics::displacement) are exact.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SuperScout<T: Scalar = f64> {
    dx: T,
    dy: T,
    cx: T,
    cy: T,
    height: T,
}

/// Camera axes at `φ = 0` in world coordinates (columns x right, y down, z optical axis):
/// `x_c = (0, −1, 0)`, `y_c = (0, 0, −1)`, `z_c = (1, 0, 0)` (math §2.1).
fn base_camera_rotation<T: Scalar>() -> UnitQuaternion<T> {
    let (o, z) = (T::one(), T::zero());
    let m = Matrix3::from_columns(&[
        Vector3::new(z, -o, z),
        Vector3::new(z, z, -o),
        Vector3::new(o, z, z),
    ]);
    UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(m))
}

impl<T: Scalar> SuperScout<T> {
    /// A Super-Scout with the given parameters (metres).
    ///
    /// # Errors
    /// [`CoreError::NonFinite`] if a parameter is not finite.
    pub fn new(dx: T, cx: T, cy: T, height: T) -> Result<Self, CoreError> {
        CoreError::check_finite(
            "Super-Scout parameters (dx, cx, cy, height)",
            &[dx, cx, cy, height],
        )?;
        Ok(SuperScout {
            dx,
            dy: T::zero(),
            cx,
            cy,
            height,
        })
    }

    /// `Dx`, metres.
    pub fn dx(&self) -> T {
        self.dx
    }

    /// The robot with the pan centre `Dy` metres to the left of the heading (right if
    /// negative): `P = M + Dx u(θ) + Dy u⊥(θ)` (math §2.1).
    ///
    /// # Errors
    /// [`CoreError::NonFinite`] if `dy` is not finite.
    pub fn with_dy(mut self, dy: T) -> Result<Self, CoreError> {
        CoreError::check_finite("Super-Scout parameter dy", &[dy])?;
        self.dy = dy;
        Ok(self)
    }

    /// `Dy`, metres: the pan centre's lateral offset, left of the heading.
    pub fn dy(&self) -> T {
        self.dy
    }

    /// `Cx`, metres.
    pub fn cx(&self) -> T {
        self.cx
    }

    /// `Cy`, metres.
    pub fn cy(&self) -> T {
        self.cy
    }

    /// Camera height `h`, metres.
    pub fn height(&self) -> T {
        self.height
    }

    /// `J(ϑ) q_dot` at the pan angle `pan`: `(Vx, 0, Vz, 0, Ωy, 0)` from the reduced
    /// Jacobian's rows.
    fn twist_at_pan(&self, pan: T, q_dot: &[T]) -> Twist<T> {
        let r = self.reduced_jacobian(pan);
        let dot = |row: &[T; 3]| row[0] * q_dot[0] + row[1] * q_dot[1] + row[2] * q_dot[2];
        let zero = T::zero();
        Twist::from_array([dot(&r[0]), zero, dot(&r[1]), zero, dot(&r[2]), zero])
    }

    /// The reduced Jacobian `J_r(ϑ)`: rows `(Vx, Vz, Ωy)` of `J`, row-major 3×3, with
    /// `det J_r = −Dx` (math §2.2, §8).
    pub fn reduced_jacobian(&self, pan: T) -> [[T; 3]; 3] {
        let (s, c) = pan.sin_cos();
        [
            [s, -(self.dx * c + self.cx) - self.dy * s, -self.cx],
            [c, self.dx * s - self.cy - self.dy * c, -self.cy],
            [T::zero(), -T::one(), -T::one()],
        ]
    }

    /// The base pose `(x, y, θ)` after `tau` seconds from `(x, y, θ)` under held `(v, ω)`
    /// (math §3.1): `x + v τ sinc(ωτ/2) cos(θ + ωτ/2)`, idem with `sin`, `θ + ω τ`.
    pub fn arc(x: T, y: T, theta: T, v: T, omega: T, tau: T) -> (T, T, T) {
        let half = T::of(0.5) * omega * tau;
        let chord = v * tau * sinc(half);
        let mid = theta + half;
        (
            x + chord * mid.cos(),
            y + chord * mid.sin(),
            theta + omega * tau,
        )
    }

    /// The camera pose for the base `(x, y, θ)` and pan `ϑ` (math §2.1).
    fn pose(&self, x: T, y: T, theta: T, pan: T) -> Isometry3<T> {
        let phi = theta + pan;
        let (sp, cp) = phi.sin_cos();
        let (st, ct) = theta.sin_cos();
        let centre = Vector3::new(
            x + self.dx * ct + self.cx * cp - self.cy * sp - self.dy * st,
            y + self.dx * st + self.cx * sp + self.cy * cp + self.dy * ct,
            self.height,
        );
        let heading = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), phi);
        Isometry3::from_parts(Translation3::from(centre), heading * base_camera_rotation())
    }
}

impl<T: Scalar> Kinematics<T> for SuperScout<T> {
    fn name(&self) -> String {
        "superscout".into()
    }

    fn input_dim(&self) -> usize {
        3
    }

    fn configuration_dim(&self) -> usize {
        4
    }

    fn input_name(&self, index: usize) -> String {
        ["v", "omega", "varpi"][index].into()
    }

    fn configuration_name(&self, index: usize) -> String {
        ["x", "y", "theta", "pan"][index].into()
    }

    fn jacobian(&self, q: &[T], out: &mut [T]) -> Result<(), CoreError> {
        self.check_configuration(q)?;
        CoreError::check_len("Jacobian output", 18, out)?;
        let r = self.reduced_jacobian(q[3]);
        out.fill(T::zero());
        out[0..3].copy_from_slice(&r[0]); // Vx
        out[6..9].copy_from_slice(&r[1]); // Vz
        out[12..15].copy_from_slice(&r[2]); // Ωy
        Ok(())
    }

    /// `Vx`, `Vz` and `Ωy`: a cart with a pan camera moves in the horizontal plane and turns
    /// about the vertical.
    fn twist_components(&self) -> [bool; 6] {
        [true, false, true, false, true, false]
    }

    fn twist(&self, q: &[T], q_dot: &[T]) -> Result<Twist<T>, CoreError> {
        self.check_configuration(q)?;
        self.check_inputs(q_dot)?;
        Ok(self.twist_at_pan(q[3], q_dot))
    }

    /// `J(ϑ + ϖ dt) q_dot`: the twist depends on the pan angle alone, so nothing else is
    /// advanced (the caller validated `q` and `q_dot` once per period; `scratch` is unused).
    fn twist_after(
        &self,
        q: &[T],
        q_dot: &[T],
        dt: T,
        _scratch: &mut [T],
    ) -> Result<Twist<T>, CoreError> {
        CoreError::check_len("configuration", 4, q)?;
        CoreError::check_len("inputs", 3, q_dot)?;
        Ok(self.twist_at_pan(q[3] + q_dot[2] * dt, q_dot))
    }

    fn advance(&self, q: &[T], q_dot: &[T], dt: T, out: &mut [T]) -> Result<(), CoreError> {
        self.check_configuration(q)?;
        self.check_inputs(q_dot)?;
        CoreError::check_finite("duration", &[dt])?;
        CoreError::check_len("advanced configuration", 4, out)?;
        let (x, y, theta) = Self::arc(q[0], q[1], q[2], q_dot[0], q_dot[1], dt);
        out.copy_from_slice(&[x, y, theta, q[3] + q_dot[2] * dt]);
        Ok(())
    }

    fn camera_pose(&self, q: &[T]) -> Result<Isometry3<T>, CoreError> {
        self.check_configuration(q)?;
        Ok(self.pose(q[0], q[1], q[2], q[3]))
    }

    fn exact(&self) -> Option<&dyn ExactKinematics<T>> {
        Some(self)
    }
}

impl<T: Scalar> ExactKinematics<T> for SuperScout<T> {
    /// math §3.3: the base frame at `t_k` is taken as the world, so the result depends
    /// only on `ϑ_k`, the inputs and `τ`, and carries no rounding from large world
    /// coordinates.
    fn displacement(&self, q: &[T], q_dot: &[T], tau: T) -> Result<Isometry3<T>, CoreError> {
        self.check_configuration(q)?;
        self.check_inputs(q_dot)?;
        CoreError::check_finite("duration", &[tau])?;
        let pan = q[3];
        let zero = T::zero();
        let start = self.pose(zero, zero, zero, pan);
        let (x, y, theta) = Self::arc(zero, zero, zero, q_dot[0], q_dot[1], tau);
        let end = self.pose(x, y, theta, pan + q_dot[2] * tau);
        Ok(start.inverse() * end)
    }
}
