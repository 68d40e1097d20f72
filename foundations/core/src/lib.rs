//! # vislink-core
//!
//! The core of vislink: the types and traits every feature, robot and scheme goes through.
//!
//! vislink reconstructs visual features while the camera image is lost, by integrating the
//! vision/motion link `ψ_dot = L(ψ) J(q) q_dot` (Folio & Cadenat, "Treating image loss by
//! using the vision/motion link", §2). This crate holds:
//!
//! - [`Twist`] (the camera's body twist) and [`Camera`] (pinhole, pixels);
//! - the three traits: [`Feature`] (a visual primitive and its state), [`Kinematics`] (a robot
//!   carrying the camera) and [`Integrator`] (a scheme);
//! - the [capabilities](capability) that some schemes and tools need beyond them, said in the
//!   types: [`RigidFeature`], [`ObservableFeature`], [`ExactKinematics`];
//! - the generic system `ψ_dot = φ(ψ, t)` ([`System`]) and its feature form
//!   ([`FeatureSystem`]);
//! - a fixed-capacity [`History`] for multistep schemes;
//! - the [`Estimator`] (the paper's Algorithm 4) and the [`Reconstructor`] interface it shares
//!   with filters built on the same traits;
//! - the SE(3) exponential ([`se3_exp`], math §3.5);
//! - the crate's one error type, [`CoreError`].
//!
//! Conventions (math §0): camera frame x right, y down, z forward; pixel coordinates
//! relative to the principal point; twists in the camera frame; SI units.
//!
//! Everything is generic over the scalar ([`Scalar`]: `f64`, the default, or `f32`).
//!
//! # Without the standard library
//!
//! The crate is `no_std` with `alloc` when its default feature `std` is off
//! (`default-features = false`): for a controller on a microcontroller with a
//! single-precision FPU. `std` adds the `std::error::Error` impls through the standard
//! library's error trait and nalgebra's standard-library math; without it, nalgebra's
//! `libm` carries the transcendental functions.

#![cfg_attr(not(feature = "std"), no_std)]

extern crate alloc;

/// What the standard prelude gives, from `alloc`, for the `no_std` build.
mod prelude {
    #[allow(unused_imports)]
    pub(crate) use alloc::{
        borrow::ToOwned,
        boxed::Box,
        format,
        string::{String, ToString},
        vec,
        vec::Vec,
    };
}

mod camera;
pub mod capability;
mod error;
mod estimator;
mod feature;
mod feature_set;
mod history;
mod integrator;
pub mod kernels;
mod kinematics;
mod reconstructor;
mod rigid;
mod scalar;
pub mod simd;
mod system;
pub mod text;
mod twist;

pub use camera::{Camera, ImageView};
pub use capability::{Capability, ExactKinematics, ObservableFeature, RigidFeature};
pub use error::CoreError;
pub use estimator::{EstimateStatus, Estimator, EstimatorConfig, SubStep, SubStepObserver};
pub use feature::{
    BlockLayout, ComponentKind, Feature, PartNoun, RATE_STACK_DIM, finite_difference_jacobian,
    first_outside, rate_from_interaction,
};
pub use feature_set::FeatureSet;
pub use history::History;
pub use integrator::{Boundary, Integrator};
pub use kernels::{FeatureKernels, IntegratorKernels, PeriodEnd, StageRates, SystemKernels};
pub use kinematics::{DEFAULT_TWIST_INPUTS, Kinematics, check_twist};
pub use reconstructor::{MeasurementReport, Reconstructor};
pub use rigid::{
    SMALL_ANGLE, exp_coefficients, log_coefficient, se3_exp, se3_log, sinc, twist_between,
};
pub use scalar::{Scalar, convert};
pub use system::{
    FLOW_PERIOD_SUBSTEPS, FeatureSystem, Flow, FnSystem, System, SystemScratch, TWIST_TABLE,
    TwistMode,
};
pub use twist::Twist;
