//! The one error type of vislink-arm.

use thiserror::Error;

/// What can be wrong with an arm's description. Errors of use (a configuration or inputs of
/// the wrong length, a non-finite joint value) come from the
/// [`Kinematics`](vislink_core::Kinematics) methods as [`vislink_core::CoreError`].
#[derive(Debug, Clone, PartialEq, Error)]
#[non_exhaustive]
pub enum ArmError {
    /// The chain has no joint: the camera could not move.
    #[error("an arm needs at least one joint, got none")]
    NoJoints,
    /// A Denavit–Hartenberg parameter is NaN or infinite.
    #[error(
        "joint {joint} (from 1): DH parameter {parameter} = {} is not finite",
        vislink_core::text::ShortNumber(*.value)
    )]
    NonFiniteParameter {
        /// Joint number, counted from 1 (base side), as in DH tables.
        joint: usize,
        /// Which parameter: `theta`, `d`, `a` or `alpha`.
        parameter: &'static str,
        /// The offending value.
        value: f64,
    },
    /// Two descriptions of the same chain list different numbers of joints.
    #[error("{what}: expected {expected} joints, got {got}")]
    JointCount {
        /// What was given with the wrong number of joints.
        what: &'static str,
        /// The number of joints of the rest of the description.
        expected: usize,
        /// The number given.
        got: usize,
    },
    /// The base pose or the hand-to-camera transform is not a rigid transform.
    #[error("{what} is not a rigid transform: {reason}")]
    InvalidTransform {
        /// Which transform (`base pose` or `hand-to-camera transform`).
        what: &'static str,
        /// What is wrong with it.
        reason: &'static str,
    },
}
