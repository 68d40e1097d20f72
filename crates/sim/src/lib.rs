//! # vislink-sim
//!
//! The exact world simulation every scheme is scored against, the schemes by name, and the
//! convergence harness.
//!
//! - [`schemes`]: every scheme name of DESIGN.md and the [`Integrator`](vislink_core::Integrator)
//!   it builds.
//! - [`world`]: fixed 3D landmarks, a robot moved exactly under held inputs (its
//!   [`Kinematics::advance`](vislink_core::Kinematics::advance) and forward kinematics), and
//!   exact projection: the truth.
//! - [`convergence`]: runs a scheme through a blackout from the exact state and measures its
//!   error against the truth and its empirical order by halving the sub-step (MATH.md §7.5).
//! - [`replay`]: reconstructs the features over a recorded robot log (LOG.csv, SETUP.toml),
//!   streaming.

pub mod convergence;
mod error;
pub mod replay;
pub mod schemes;
pub mod world;

pub use error::SimError;
