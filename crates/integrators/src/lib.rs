//! # vislink-integrators
//!
//! vislink's numerical schemes over the generic system `ψ_dot = φ(ψ, t)`, each an
//! [`vislink_core::Integrator`] that allocates only in `prepare` (MATH.md §7.2):
//!
//! - [`Euler`] (`euler`, order 1): `ψ_{n+1} = ψ_n + h φ(ψ_n, t_n)`;
//! - [`Rk4`] (`rk4`, order 4): the classical four-stage Runge–Kutta scheme, every stage
//!   evaluated at its own time (the paper's eq. 20, corrected).

mod euler;
mod rk4;

pub use euler::Euler;
pub use rk4::Rk4;
