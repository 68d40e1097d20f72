//! A free-flying camera driven by its own body twist.

use nalgebra::{Isometry3, Quaternion, Translation3, UnitQuaternion};
use vislink_core::{CoreError, ExactKinematics, Kinematics, Scalar, Twist, se3_exp};

/// Tolerance on `|q| − 1` for the configuration's unit quaternion.
const UNIT_TOLERANCE: f64 = 1e-9;

/// [`UNIT_TOLERANCE`], or 100 ε of a coarser precision (`f32`: 1.2e-5).
fn unit_tolerance<T: Scalar>() -> T {
    T::of(UNIT_TOLERANCE).max(T::default_epsilon() * T::of(100.0))
}

/// A free-flying camera (6 DOF): its inputs are its body twist `(Vx, Vy, Vz, Ωx, Ωy, Ωz)`
/// in the camera frame, so `J = I₆`.
///
/// Configuration: the camera pose `T_wc` as `(tx, ty, tz, qw, qx, qy, qz)` (translation, then
/// a unit quaternion). Under a held twist the pose moves exactly as
/// `T_wc(t + τ) = T_wc(t) · exp(τ ξ^)` (math §3.5), so
/// [`displacement`](ExactKinematics::displacement) is the SE(3) exponential itself.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct FreeCamera;

impl FreeCamera {
    /// The configuration vector of a pose.
    pub fn configuration<T: Scalar>(pose: &Isometry3<T>) -> [T; 7] {
        let t = pose.translation.vector;
        let q = pose.rotation.quaternion();
        [t.x, t.y, t.z, q.w, q.i, q.j, q.k]
    }

    fn pose<T: Scalar>(q: &[T]) -> Isometry3<T> {
        let rotation = UnitQuaternion::new_unchecked(Quaternion::new(q[3], q[4], q[5], q[6]));
        Isometry3::from_parts(Translation3::new(q[0], q[1], q[2]), rotation)
    }
}

impl<T: Scalar> Kinematics<T> for FreeCamera {
    fn name(&self) -> String {
        "camera".into()
    }

    fn input_dim(&self) -> usize {
        6
    }

    fn configuration_dim(&self) -> usize {
        7
    }

    fn input_name(&self, index: usize) -> String {
        ["vx", "vy", "vz", "wx", "wy", "wz"][index].into()
    }

    fn configuration_name(&self, index: usize) -> String {
        ["tx", "ty", "tz", "qw", "qx", "qy", "qz"][index].into()
    }

    fn check_configuration(&self, q: &[T]) -> Result<(), CoreError> {
        CoreError::check_len("configuration", 7, q)?;
        CoreError::check_finite("configuration", q)?;
        let norm = (q[3] * q[3] + q[4] * q[4] + q[5] * q[5] + q[6] * q[6]).sqrt();
        if (norm - T::one()).abs() > unit_tolerance::<T>() {
            return Err(CoreError::InvalidParameter {
                what: "norm of the camera orientation quaternion (qw, qx, qy, qz)",
                value: norm.as_f64(),
                requirement: "must be 1",
            });
        }
        Ok(())
    }

    fn jacobian(&self, q: &[T], out: &mut [T]) -> Result<(), CoreError> {
        self.check_configuration(q)?;
        CoreError::check_len("Jacobian output", 36, out)?;
        out.fill(T::zero());
        for i in 0..6 {
            out[7 * i] = T::one();
        }
        Ok(())
    }

    fn twist(&self, q: &[T], q_dot: &[T]) -> Result<Twist<T>, CoreError> {
        self.check_configuration(q)?;
        self.check_inputs(q_dot)?;
        Ok(Twist::from_array([
            q_dot[0], q_dot[1], q_dot[2], q_dot[3], q_dot[4], q_dot[5],
        ]))
    }

    /// The body twist is the input itself, at every instant: no configuration to advance
    /// (the caller validated `q` and `q_dot` once per period).
    fn twist_after(
        &self,
        q: &[T],
        q_dot: &[T],
        _dt: T,
        _scratch: &mut [T],
    ) -> Result<Twist<T>, CoreError> {
        CoreError::check_len("configuration", 7, q)?;
        CoreError::check_len("inputs", 6, q_dot)?;
        Ok(Twist::from_array([
            q_dot[0], q_dot[1], q_dot[2], q_dot[3], q_dot[4], q_dot[5],
        ]))
    }

    fn advance(&self, q: &[T], q_dot: &[T], dt: T, out: &mut [T]) -> Result<(), CoreError> {
        CoreError::check_finite("duration", &[dt])?;
        CoreError::check_len("advanced configuration", 7, out)?;
        let motion = self.displacement(q, q_dot, dt)?;
        let mut pose = Self::pose(q) * motion;
        pose.rotation.renormalize();
        out.copy_from_slice(&Self::configuration(&pose));
        Ok(())
    }

    fn camera_pose(&self, q: &[T]) -> Result<Isometry3<T>, CoreError> {
        self.check_configuration(q)?;
        Ok(Self::pose(q))
    }

    fn exact(&self) -> Option<&dyn ExactKinematics<T>> {
        Some(self)
    }
}

impl<T: Scalar> ExactKinematics<T> for FreeCamera {
    fn displacement(&self, q: &[T], q_dot: &[T], tau: T) -> Result<Isometry3<T>, CoreError> {
        let twist = self.twist(q, q_dot)?;
        CoreError::check_finite("duration", &[tau])?;
        Ok(se3_exp(&twist, tau))
    }
}
