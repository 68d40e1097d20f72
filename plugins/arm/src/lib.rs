//! # vislink-arm
//!
//! A serial arm carrying an eye-in-hand camera, through the public
//! [`vislink_core::Kinematics`] trait, like every other robot of vislink.
//!
//! - [`Arm`]: a chain of revolute or prismatic joints described by their standard
//!   Denavit–Hartenberg parameters ([`DhJoint`]), a base pose in the world and a fixed
//!   hand-to-camera transform. Configuration: the joint values `q` (rad or m); inputs: the
//!   joint velocities `q_dot`, held over each control period.
//! - Its Jacobian is the geometric one (joint axes and origins from the forward kinematics),
//!   expressed as the camera's body twist in the camera frame; under held joint velocities
//!   the joints move linearly, so [`Kinematics::advance`](vislink_core::Kinematics::advance)
//!   and [`ExactKinematics::displacement`](vislink_core::ExactKinematics::displacement) are exact and
//!   the `exact` solver applies (math §3.3 for an arm: forward kinematics of
//!   `q + q_dot τ`).
//! - [`Arm::ur5_like`]: a 6-DOF arm with the UR5's published DH table (illustrative).
//!
//! ```
//! use vislink_arm::Arm;
//! use vislink_core::Kinematics;
//!
//! let arm = Arm::ur5_like();
//! assert_eq!((arm.configuration_dim(), arm.input_dim()), (6, 6));
//! // Only the last joint turns: the camera spins at 0.5 rad/s about the flange axis, which
//! // is parallel to its optical axis here.
//! let q = [0.0, -1.2, 1.5, -1.8, -1.57, 0.3];
//! let twist = arm.twist(&q, &[0.0, 0.0, 0.0, 0.0, 0.0, 0.5])?;
//! assert!((twist.angular.z - 0.5).abs() < 1e-12);
//! # Ok::<(), vislink_core::CoreError>(())
//! ```

mod arm;
mod error;

pub use arm::{Arm, DhJoint, JointKind};
pub use error::ArmError;
