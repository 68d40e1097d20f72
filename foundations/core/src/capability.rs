//! Capabilities: what a feature or a robot can do beyond its contract, said in the types.
//!
//! Every scheme integrates any [`Feature`] on any [`Kinematics`] through their contract
//! methods. Some schemes and tools need more:
//!
//! - the closed-form schemes move a feature's state exactly under a rigid motion of the
//!   camera: the feature must be a [`RigidFeature`] (returned by [`Feature::rigid`]);
//! - the `exact` scheme also needs the robot's exact camera displacement: the robot must be
//!   an [`ExactKinematics`] (returned by [`Kinematics::exact`]);
//! - a simulation's truth, its image noise and the convergence study of a feature observe
//!   the feature from camera-frame points: it must be an [`ObservableFeature`] (returned by
//!   [`Feature::observable`]).
//!
//! A plug-in offers a capability by implementing its trait and returning `Some(self)` from
//! the accessor. What needs a capability asks for it once, when it is built
//! ([`Estimator::new`](crate::Estimator::new) for the closed-form schemes, through
//! [`check_flow`]), and refuses a plug-in that lacks it with
//! [`CoreError::MissingCapability`], naming the capability, the plug-in and what needs it:
//! never in the middle of a run.
//!
//! ```
//! use vislink_core::{ComponentKind, CoreError, Feature, capability};
//!
//! /// A feature with its interaction matrix only: no exact rigid move, no observation.
//! struct Depth;
//! impl Feature for Depth {
//!     fn name(&self) -> String { "depth".into() }
//!     fn dim(&self) -> usize { 1 }
//!     fn component_kind(&self, _: usize) -> ComponentKind { ComponentKind::Hidden }
//!     fn component_name(&self, _: usize) -> String { "z".into() }
//!     fn check_state(&self, s: &[f64]) -> Result<(), CoreError> { CoreError::check_len("state", 1, s) }
//!     fn interaction(&self, _: &[f64], out: &mut [f64]) -> Result<(), CoreError> {
//!         out.copy_from_slice(&[0.0, 0.0, -1.0, 0.0, 0.0, 0.0]);
//!         Ok(())
//!     }
//! }
//!
//! let refused = capability::rigid(&Depth, "the `held-twist` scheme").err().unwrap();
//! assert_eq!(
//!     refused.to_string(),
//!     "feature `depth` does not offer exact rigid displacement (implement `RigidFeature` \
//!      and return it from `Feature::rigid`), which the `held-twist` scheme needs"
//! );
//! ```

#[allow(unused_imports)]
use crate::prelude::*;

use crate::kernels::{self, displace_stepwise};
use crate::{CoreError, Feature, Flow, Kinematics, Scalar};
use nalgebra::{Isometry3, Point3};

/// A capability that a plug-in may offer (the module's documentation lists who needs which).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Capability {
    /// A feature's exact move under a rigid motion of the camera ([`RigidFeature`]).
    RigidDisplacement,
    /// A feature's state seen from camera-frame points ([`ObservableFeature`]).
    ObservationFromPoints,
    /// A robot's exact camera displacement under held inputs ([`ExactKinematics`]).
    ExactDisplacement,
}

impl core::fmt::Display for Capability {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.write_str(match self {
            Capability::RigidDisplacement => {
                "exact rigid displacement (implement `RigidFeature` and return it from \
                 `Feature::rigid`)"
            }
            Capability::ObservationFromPoints => {
                "observation from camera-frame points (implement `ObservableFeature` and \
                 return it from `Feature::observable`)"
            }
            Capability::ExactDisplacement => {
                "the exact camera displacement (implement `ExactKinematics` and return it \
                 from `Kinematics::exact`)"
            }
        })
    }
}

/// A feature whose state moves exactly under a rigid motion of the camera: what the
/// closed-form schemes integrate. Features made of points (an ellipse's contour, a polygon)
/// move their points; a feature offers it by returning `Some(self)` from
/// [`Feature::rigid`].
///
/// The provided methods are the reference compositions of [`displace`](RigidFeature::displace)
/// and the fused fast paths of a large state (a cloud moved by a whole period's motions in
/// one pass); an override gives the same numbers and the same first error, bit for bit.
pub trait RigidFeature<T: Scalar = f64>: Feature<T> {
    /// Moves the state exactly under a rigid displacement of the camera: `motion` is the new
    /// camera pose in the old camera frame (`T_wc(new) = T_wc(old) · motion`), so a fixed
    /// point moves as `p_new = motion⁻¹ p_old`.
    fn displace(&self, state: &mut [T], motion: &Isometry3<T>) -> Result<(), CoreError>;

    /// [`displace`](RigidFeature::displace) out of place: `out` becomes `state` moved by
    /// `motion` (equal lengths), in one pass. The result, and the error if any, equal
    /// copying then displacing. Default: exactly the copy and the displacement.
    fn displace_from(
        &self,
        state: &[T],
        out: &mut [T],
        motion: &Isometry3<T>,
    ) -> Result<(), CoreError> {
        CoreError::check_len("displaced state", state.len(), out)?;
        out.copy_from_slice(state);
        self.displace(out, motion)
    }

    /// The sub-steps of the exact solver over one period: `out` becomes `state` moved by
    /// `motions[0]`, then by `motions[1]`, and so on, each piece of the state moved by every
    /// motion while it is in cache. The result, and the error if any, equal
    /// [`displace_stepwise`]'s. Default: [`displace_stepwise`].
    fn displace_sequence(
        &self,
        state: &[T],
        out: &mut [T],
        motions: &[Isometry3<T>],
    ) -> Result<(), CoreError> {
        displace_stepwise(self, state, out, motions)
    }

    /// [`displace_sequence`](RigidFeature::displace_sequence), then the end state's
    /// [`kernels::check_state_in_view`], the checks made in the same pass as the last moves:
    /// its result, and the error of either. Default: the two calls.
    fn displace_sequence_in_view(
        &self,
        state: &[T],
        out: &mut [T],
        motions: &[Isometry3<T>],
    ) -> Result<Option<usize>, CoreError> {
        self.displace_sequence(state, out, motions)?;
        kernels::check_state_in_view(self, out)
    }
}

/// A feature whose state follows from the camera-frame positions of the points that make up
/// its target (a point's own position, a contour's points): what a simulation's exact world
/// gives as the truth of a feature reconstructed alongside, and what its image noise moves.
/// A feature offers it by returning `Some(self)` from [`Feature::observable`].
pub trait ObservableFeature<T: Scalar = f64>: Feature<T> {
    /// Writes the feature's state seen from `points` (camera frame, metres) into `state`.
    fn observe(&self, points: &[Point3<T>], state: &mut [T]) -> Result<(), CoreError>;
}

/// A robot that gives the exact camera displacement under its held inputs: what the `exact`
/// scheme moves the state by. A robot offers it by returning `Some(self)` from
/// [`Kinematics::exact`].
pub trait ExactKinematics<T: Scalar = f64>: Kinematics<T> {
    /// The exact camera displacement over `tau` seconds from configuration `q` under the held
    /// inputs `q_dot`: the camera pose at `t + τ` expressed in the camera frame at `t`,
    /// `D = T_wc(q(t))⁻¹ T_wc(q(t + τ))`. A fixed point moves as `p_new = D⁻¹ p_old`.
    fn displacement(&self, q: &[T], q_dot: &[T], tau: T) -> Result<Isometry3<T>, CoreError>;
}

fn missing(capability: Capability, plugin: String, needed_by: &str) -> CoreError {
    CoreError::MissingCapability {
        capability,
        plugin,
        needed_by: needed_by.into(),
    }
}

/// The feature's [`RigidFeature`] capability, or [`CoreError::MissingCapability`] naming it,
/// the feature and `needed_by` (what asks: "the `exact` scheme").
pub fn rigid<'a, T: Scalar, F: Feature<T> + ?Sized>(
    feature: &'a F,
    needed_by: &str,
) -> Result<&'a dyn RigidFeature<T>, CoreError> {
    feature.rigid().ok_or_else(|| {
        let plugin = format!("feature `{}`", feature.name());
        missing(Capability::RigidDisplacement, plugin, needed_by)
    })
}

/// The feature's [`ObservableFeature`] capability, or [`CoreError::MissingCapability`]
/// naming it, the feature and `needed_by`.
pub fn observable<'a, T: Scalar, F: Feature<T> + ?Sized>(
    feature: &'a F,
    needed_by: &str,
) -> Result<&'a dyn ObservableFeature<T>, CoreError> {
    feature.observable().ok_or_else(|| {
        let plugin = format!("feature `{}`", feature.name());
        missing(Capability::ObservationFromPoints, plugin, needed_by)
    })
}

/// The robot's [`ExactKinematics`] capability, or [`CoreError::MissingCapability`] naming
/// it, the robot and `needed_by`.
pub fn exact<'a, T: Scalar, K: Kinematics<T> + ?Sized>(
    kinematics: &'a K,
    needed_by: &str,
) -> Result<&'a dyn ExactKinematics<T>, CoreError> {
    kinematics.exact().ok_or_else(|| {
        let plugin = format!("robot `{}`", kinematics.name());
        missing(Capability::ExactDisplacement, plugin, needed_by)
    })
}

/// Checks that `feature` on `kinematics` offers what the rigid flow `kind` needs: a
/// [`RigidFeature`], and for [`Flow::ExactMotion`] an [`ExactKinematics`] too. What builds a
/// closed-form scheme's run calls it once ([`Estimator::new`](crate::Estimator::new) with
/// the scheme's [`Integrator::rigid_flow`](crate::Integrator::rigid_flow)).
///
/// # Errors
/// [`CoreError::MissingCapability`] for the first capability missing.
pub fn check_flow<T: Scalar>(
    kind: Flow,
    feature: &dyn Feature<T>,
    kinematics: &dyn Kinematics<T>,
    needed_by: &str,
) -> Result<(), CoreError> {
    rigid(feature, needed_by)?;
    if kind == Flow::ExactMotion {
        exact(kinematics, needed_by)?;
    }
    Ok(())
}
