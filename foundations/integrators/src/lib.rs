//! # vislink-integrators
//!
//! vislink's numerical schemes over the generic system `ψ_dot = φ(ψ, t)`, each an
//! [`vislink_core::Integrator`] that allocates only in `prepare` (math §7.2). With
//! `φ_n = φ(ψ_n, t_n)` and `h = Ts/N`:
//!
//! - [`Euler`] (`euler`, order 1): `ψ_{n+1} = ψ_n + h φ_n`;
//! - [`Rk4`] (`rk4`, order 4): the classical four-stage Runge–Kutta scheme, every stage
//!   evaluated at its own time (the paper's eq. 20, corrected);
//! - [`Abm4`] (`abm4`, order 4): Adams–Bashforth–Moulton in PECE form, 2 evaluations of `φ`
//!   per step, Milne's predictor-corrector difference as local error estimate:
//!
//!   ```text
//!   ψ̂       = ψ_n + (h/24)(55 φ_n − 59 φ_{n−1} + 37 φ_{n−2} − 9 φ_{n−3})
//!   ψ_{n+1} = ψ_n + (h/24)(9 φ(ψ̂, t_{n+1}) + 19 φ_n − 5 φ_{n−1} + φ_{n−2})
//!   ```
//!
//! - [`Bdf4`] (`bdf4`, order 4): the implicit backward differentiation formula, solved by
//!   Newton iterations with the block-diagonal Jacobian of `φ` (`linear` solves the
//!   blocks, with `std`):
//!
//!   ```text
//!   ψ_{n+1} = (48 ψ_n − 36 ψ_{n−1} + 16 ψ_{n−2} − 3 ψ_{n−3})/25 + (12/25) h φ(ψ_{n+1}, t_{n+1})
//!   ```
//!
//! ## Multistep histories and the input jumps (math §7.3)
//!
//! The inputs `q_dot` jump at every control period, so `φ` is discontinuous in `t` at each
//! `t_k`; a history straddling a jump drops ABM4 and BDF4 to first order. By default
//! ([`HistoryPolicy::RestartEachPeriod`]) their fixed-capacity history restarts at every
//! boundary where the inputs changed, and the first 3 sub-steps after a restart are RK4
//! steps; it is carried across a boundary only when the inputs did not change. The
//! seed-like variants `abm4-cont` and `bdf4-cont` ([`HistoryPolicy::CarryAcrossPeriods`],
//! [`Abm4::carried`], [`Bdf4::carried`]) carry it across every boundary, to show the order
//! loss.
//!
//! Both assume a constant step and check it: a step with another `h`, or that does not start
//! where the last one ended (time or state, e.g. after re-anchoring), restarts the history
//! (it is never rescaled nor silently reused).
//!
//! ## On a thread pool (feature `parallel`)
//!
//! `Rk4::with_pool` and `Abm4::with_pool` run the chunked period at once of a large
//! separable system on a caller-provided rayon pool, through the system's thread-shareable
//! rates at the period's stage times ([`vislink_core::SystemKernels::stage_rates`]); the result
//! equals the serial one bit for bit.
//!
//! ## Without the standard library
//!
//! With `default-features = false` the crate is `no_std` with `alloc`: Euler, RK4 and ABM4,
//! in `f64` or `f32`. BDF4 (an implicit `f64` scheme for stiff systems, with Newton solves
//! and a stiffness estimate from the standard library's math) and `parallel` need `std`.

#![cfg_attr(not(feature = "std"), no_std)]

extern crate alloc;

/// What the standard prelude gives, from `alloc`, for the `no_std` build.
mod prelude {
    #[allow(unused_imports)]
    pub(crate) use alloc::{boxed::Box, format, string::String, vec, vec::Vec};
}

mod abm4;
#[cfg(feature = "std")]
mod bdf4;
mod euler;
#[cfg(feature = "std")]
pub mod linear;
mod multistep;
mod period;
mod rk4;

pub use abm4::Abm4;
#[cfg(feature = "std")]
pub use bdf4::Bdf4;
pub use euler::Euler;
pub use multistep::HistoryPolicy;
pub use rk4::{CHUNK, Rk4};
