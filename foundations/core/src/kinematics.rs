//! The `Kinematics` trait: one robot carrying the camera.

#[allow(unused_imports)]
use crate::prelude::*;

use crate::capability::ExactKinematics;
use crate::{CoreError, Scalar, Twist};
use nalgebra::Isometry3;

/// One robot: maps its held inputs `q_dot` to the camera twist through its Jacobian
/// `v_c = J(q) q_dot`, advances its configuration `q` under held inputs, and gives the
/// camera's pose and, where it can, the camera's exact displacement under held inputs (the
/// [`ExactKinematics`] capability, returned by [`exact`](Kinematics::exact)).
///
/// The trait is object-safe and writes into caller-owned buffers.
///
/// # Example: a camera on a linear rail
///
/// One input, the rail speed `u` along the optical axis; configuration: the position `s`.
/// Its `twist` is the trait's default `J q_dot`; [`check_twist`] tests a robot that writes
/// its own.
///
/// ```
/// use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
/// use vislink_core::{CoreError, ExactKinematics, Kinematics, Twist, check_twist};
///
/// struct Rail;
///
/// impl Kinematics for Rail {
///     fn name(&self) -> String { "rail".into() }
///     fn input_dim(&self) -> usize { 1 }
///     fn configuration_dim(&self) -> usize { 1 }
///     fn input_name(&self, _: usize) -> String { "u".into() }
///     fn configuration_name(&self, _: usize) -> String { "s".into() }
///     fn jacobian(&self, _q: &[f64], out: &mut [f64]) -> Result<(), CoreError> {
///         out.copy_from_slice(&[0.0, 0.0, 1.0, 0.0, 0.0, 0.0]); // 6 x 1: Vz = u
///         Ok(())
///     }
///     // `twist` is the trait's default, J q_dot.
///     fn advance(&self, q: &[f64], q_dot: &[f64], dt: f64, out: &mut [f64]) -> Result<(), CoreError> {
///         out[0] = q[0] + q_dot[0] * dt;
///         Ok(())
///     }
///     fn camera_pose(&self, q: &[f64]) -> Result<Isometry3<f64>, CoreError> {
///         Ok(Isometry3::from_parts(Translation3::new(0.0, 0.0, q[0]), UnitQuaternion::identity()))
///     }
///     // The `exact` scheme needs the exact displacement: the rail offers it.
///     fn exact(&self) -> Option<&dyn ExactKinematics> { Some(self) }
/// }
///
/// impl ExactKinematics for Rail {
///     fn displacement(&self, _q: &[f64], q_dot: &[f64], tau: f64) -> Result<Isometry3<f64>, CoreError> {
///         Ok(Isometry3::translation(0.0, 0.0, q_dot[0] * tau))
///     }
/// }
///
/// let robot: Box<dyn Kinematics> = Box::new(Rail);
/// let mut q = [0.0];
/// robot.advance(&[1.0], &[0.5], 2.0, &mut q)?;
/// assert_eq!(q[0], 2.0);
/// assert_eq!(robot.twist(&q, &[0.5])?, Twist::from_array([0.0, 0.0, 0.5, 0.0, 0.0, 0.0]));
/// check_twist(robot.as_ref(), &q, &[0.5], 1e-15)?;
/// let exact = vislink_core::capability::exact(robot.as_ref(), "the `exact` scheme")?;
/// let d = exact.displacement(&q, &[0.5], 2.0)?;
/// assert_eq!(d.translation.z, 1.0);
/// # Ok::<(), CoreError>(())
/// ```
pub trait Kinematics<T: Scalar = f64>: Send + Sync {
    /// A short human-readable name (e.g. `"superscout"`).
    fn name(&self) -> String;

    /// Number of inputs `q_dot` (held over each control period).
    fn input_dim(&self) -> usize;

    /// Number of configuration variables `q`.
    fn configuration_dim(&self) -> usize;

    /// Name of input `index` (e.g. `"v"`, `"omega"`, `"varpi"`).
    fn input_name(&self, index: usize) -> String;

    /// Name of configuration variable `index` (e.g. `"pan"`).
    fn configuration_name(&self, index: usize) -> String;

    /// Checks a configuration: length, finiteness and any constraint of the robot.
    fn check_configuration(&self, q: &[T]) -> Result<(), CoreError> {
        CoreError::check_len("configuration", self.configuration_dim(), q)?;
        CoreError::check_finite("configuration", q)
    }

    /// Checks inputs: length and finiteness.
    fn check_inputs(&self, q_dot: &[T]) -> Result<(), CoreError> {
        CoreError::check_len("inputs", self.input_dim(), q_dot)?;
        CoreError::check_finite("inputs", q_dot)
    }

    /// Writes the robot Jacobian `J(q)` (`6 × input_dim`, row-major; rows
    /// `Vx, Vy, Vz, Ωx, Ωy, Ωz` of the camera's body twist) into `out`.
    fn jacobian(&self, q: &[T], out: &mut [T]) -> Result<(), CoreError>;

    /// The camera twist `v_c = J(q) q_dot`, camera frame.
    ///
    /// Default: [`jacobian`](Kinematics::jacobian) into a stack buffer, times `q_dot`, for
    /// robots of at most [`DEFAULT_TWIST_INPUTS`] inputs (a robot with more overrides it;
    /// [`CoreError::Unsupported`] otherwise). A robot overrides it with the product written
    /// out, which is cheaper; [`check_twist`] tests an override against `jacobian`.
    fn twist(&self, q: &[T], q_dot: &[T]) -> Result<Twist<T>, CoreError> {
        let m = self.input_dim();
        CoreError::check_len("inputs", m, q_dot)?;
        if m > DEFAULT_TWIST_INPUTS {
            return Err(CoreError::Unsupported {
                what: "the default twist J q_dot (more than 16 inputs)",
                by: self.name(),
            });
        }
        let mut jacobian = [T::zero(); 6 * DEFAULT_TWIST_INPUTS];
        let jacobian = &mut jacobian[..6 * m];
        self.jacobian(q, jacobian)?;
        Ok(Twist::from_array(product(jacobian, q_dot)))
    }

    /// Writes into `out` the configuration reached from `q` after `dt` seconds under the held
    /// inputs `q_dot`.
    fn advance(&self, q: &[T], q_dot: &[T], dt: T, out: &mut [T]) -> Result<(), CoreError>;

    /// The camera twist `J(q(t + dt)) q_dot` at `dt` seconds after the configuration `q`,
    /// under the held inputs `q_dot` (math §7.1): what
    /// [`FeatureSystem`](crate::FeatureSystem) evaluates at every distinct stage time of a
    /// control period. `scratch` holds [`configuration_dim`](Kinematics::configuration_dim)
    /// numbers.
    ///
    /// Default: [`advance`](Kinematics::advance) into `scratch`, then
    /// [`twist`](Kinematics::twist). A robot may override it with a cheaper formula (the
    /// Super-Scout's twist depends on the pan angle alone). The caller validates `q` and
    /// `q_dot` once per period (`check_configuration`, `check_inputs`); an override may skip
    /// re-validating their values on every call (lengths must still be checked), since a
    /// non-finite result propagates into the state, which the estimator checks at the end of
    /// the period.
    fn twist_after(
        &self,
        q: &[T],
        q_dot: &[T],
        dt: T,
        scratch: &mut [T],
    ) -> Result<Twist<T>, CoreError> {
        self.advance(q, q_dot, dt, scratch)?;
        self.twist(scratch, q_dot)
    }

    /// The components of the camera twist the inputs can produce at all, in the order
    /// `Vx, Vy, Vz, Ωx, Ωy, Ωz`: the rows of `J(q)` that are not identically zero whatever
    /// `q`. A controller works in that subspace (the paper's reduced `L_r J_r`, math §8).
    /// Default: all six.
    fn twist_components(&self) -> [bool; 6] {
        [true; 6]
    }

    /// The camera pose `T_wc(q)` in the world frame (forward kinematics): rotation columns
    /// are the camera axes (x right, y down, z optical) in world coordinates, translation
    /// the optical centre.
    fn camera_pose(&self, q: &[T]) -> Result<Isometry3<T>, CoreError>;

    /// The robot's exact camera displacement under held inputs ([`ExactKinematics`]), if it
    /// gives one: what the `exact` scheme needs, asked once when its estimator is built. A
    /// robot that implements [`ExactKinematics`] returns `Some(self)`. Default: `None`.
    fn exact(&self) -> Option<&dyn ExactKinematics<T>> {
        None
    }
}

macro_rules! forward_kinematics {
    ($ptr:ty) => {
        impl<T: Scalar, K: Kinematics<T> + ?Sized> Kinematics<T> for $ptr {
            fn name(&self) -> String {
                (**self).name()
            }
            fn input_dim(&self) -> usize {
                (**self).input_dim()
            }
            fn configuration_dim(&self) -> usize {
                (**self).configuration_dim()
            }
            fn input_name(&self, index: usize) -> String {
                (**self).input_name(index)
            }
            fn configuration_name(&self, index: usize) -> String {
                (**self).configuration_name(index)
            }
            fn check_configuration(&self, q: &[T]) -> Result<(), CoreError> {
                (**self).check_configuration(q)
            }
            fn check_inputs(&self, q_dot: &[T]) -> Result<(), CoreError> {
                (**self).check_inputs(q_dot)
            }
            fn jacobian(&self, q: &[T], out: &mut [T]) -> Result<(), CoreError> {
                (**self).jacobian(q, out)
            }
            fn twist(&self, q: &[T], q_dot: &[T]) -> Result<Twist<T>, CoreError> {
                (**self).twist(q, q_dot)
            }
            fn advance(&self, q: &[T], q_dot: &[T], dt: T, out: &mut [T]) -> Result<(), CoreError> {
                (**self).advance(q, q_dot, dt, out)
            }
            fn twist_after(
                &self,
                q: &[T],
                q_dot: &[T],
                dt: T,
                scratch: &mut [T],
            ) -> Result<Twist<T>, CoreError> {
                (**self).twist_after(q, q_dot, dt, scratch)
            }
            fn twist_components(&self) -> [bool; 6] {
                (**self).twist_components()
            }
            fn camera_pose(&self, q: &[T]) -> Result<Isometry3<T>, CoreError> {
                (**self).camera_pose(q)
            }
            fn exact(&self) -> Option<&dyn ExactKinematics<T>> {
                (**self).exact()
            }
        }
    };
}

forward_kinematics!(alloc::sync::Arc<K>);
forward_kinematics!(Box<K>);

/// The most inputs for which [`Kinematics::twist`]'s default forms `J q_dot` on the stack.
pub const DEFAULT_TWIST_INPUTS: usize = 16;

/// `J q_dot` for a row-major `6 × m` Jacobian.
fn product<T: Scalar>(jacobian: &[T], q_dot: &[T]) -> [T; 6] {
    let m = q_dot.len();
    let mut v = [T::zero(); 6];
    for (row, out) in jacobian.chunks_exact(m.max(1)).zip(&mut v) {
        *out = row
            .iter()
            .zip(q_dot)
            .fold(T::zero(), |sum, (&j, &u)| sum + j * u);
    }
    v
}

/// Checks a robot's [`twist`](Kinematics::twist) against its
/// [`jacobian`](Kinematics::jacobian) at one configuration and input: every component of
/// `twist(q, q_dot)` must equal that of `J(q) q_dot` within
/// `tolerance · max(1, |J q_dot|∞)`. The check a robot's tests run over many
/// configurations, as [`Estimator::set_consistency_check`](crate::Estimator::set_consistency_check)
/// does for a feature's `rate` and `interaction`. It allocates the `6 × m` Jacobian.
///
/// # Errors
/// [`CoreError::InconsistentKinematics`] at the first component that disagrees; the
/// robot's own errors for `q` or `q_dot`; [`CoreError::InvalidParameter`] for a tolerance
/// that is not finite and positive.
pub fn check_twist<T: Scalar>(
    kinematics: &dyn Kinematics<T>,
    q: &[T],
    q_dot: &[T],
    tolerance: f64,
) -> Result<(), CoreError> {
    if !(tolerance.is_finite() && tolerance > 0.0) {
        return Err(CoreError::InvalidParameter {
            what: "twist-check tolerance",
            value: tolerance,
            requirement: "must be finite and positive",
        });
    }
    let m = kinematics.input_dim();
    CoreError::check_len("inputs", m, q_dot)?;
    let mut jacobian = vec![T::zero(); 6 * m];
    kinematics.jacobian(q, &mut jacobian)?;
    let expected = product(&jacobian, q_dot);
    let got = kinematics.twist(q, q_dot)?.to_array();
    let scale = expected.iter().fold(T::one(), |s, v| s.max(v.abs()));
    for (component, (&from_twist, &from_jacobian)) in got.iter().zip(&expected).enumerate() {
        let off = (from_twist - from_jacobian).abs();
        // Beyond the tolerance, or NaN (which compares with nothing).
        let within = off.partial_cmp(&(T::of(tolerance) * scale));
        if !matches!(
            within,
            Some(core::cmp::Ordering::Less | core::cmp::Ordering::Equal)
        ) {
            return Err(CoreError::InconsistentKinematics {
                robot: kinematics.name(),
                component,
                from_twist: from_twist.as_f64(),
                from_jacobian: from_jacobian.as_f64(),
            });
        }
    }
    Ok(())
}
