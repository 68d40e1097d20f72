//! # vislink-closed-form
//!
//! Closed-form solvers, chosen by name exactly like the numerical schemes: each is an
//! [`vislink_core::Integrator`] that moves the state by an exact rigid flow of the camera
//! ([`vislink_core::System::flow`]), applied to the feature through
//! [`vislink_core::Feature::displace`]. Any feature made of points (points, an ellipse's
//! contour, a polygon for moments) can therefore be propagated by them, on any robot that
//! gives its exact displacement.
//!
//! - [`HeldTwist`] (`held-twist`): the twist at the start of each sub-step held over the
//!   sub-step, through the SE(3) exponential (the paper's Algorithm 3, "analytic, v_c
//!   constant"; MATH.md §3.5). First order in `h` when the twist varies.
//! - [`ExactMotion`] (`exact`): the robot's exact displacement under its held inputs (the
//!   paper's "analytic, v_c variable" solution, MATH.md §3.3, for every robot that
//!   implements [`vislink_core::Kinematics::displacement`]).

use vislink_core::{CoreError, Flow, Integrator, System};

/// The held-twist closed form (`held-twist`): `ψ_{n+1}` is `ψ_n` moved rigidly by
/// `exp(h ξ^(v_c(t_n)))` (MATH.md §3.5; the paper's Algorithm 3).
#[derive(Debug, Clone, Copy, Default)]
pub struct HeldTwist;

/// The exact-motion closed form (`exact`): `ψ_{n+1}` is `ψ_n` moved rigidly by the robot's
/// exact camera displacement over `[t_n, t_n + h]` under the held inputs (MATH.md §3.3).
#[derive(Debug, Clone, Copy, Default)]
pub struct ExactMotion;

impl Integrator for HeldTwist {
    fn name(&self) -> &str {
        "held-twist"
    }

    /// First order in `h` when the twist varies inside the period (MATH.md §3.5, §7.4);
    /// exact when it does not.
    fn order(&self) -> Option<u32> {
        Some(1)
    }

    fn prepare(&mut self, _dim: usize) {}

    fn restart(&mut self) {}

    fn step(
        &mut self,
        system: &mut dyn System,
        t: f64,
        h: f64,
        psi: &mut [f64],
    ) -> Result<(), CoreError> {
        system.flow(Flow::HeldTwist, t, h, psi)
    }
}

impl Integrator for ExactMotion {
    fn name(&self) -> &str {
        "exact"
    }

    fn order(&self) -> Option<u32> {
        None
    }

    fn prepare(&mut self, _dim: usize) {}

    fn restart(&mut self) {}

    fn step(
        &mut self,
        system: &mut dyn System,
        t: f64,
        h: f64,
        psi: &mut [f64],
    ) -> Result<(), CoreError> {
        system.flow(Flow::ExactMotion, t, h, psi)
    }
}
