//! # vislink-sim
//!
//! The exact world simulation every scheme is scored against, the convergence harness, and
//! the closed-loop experiment of the paper's §3 (a robot servoing its camera to a landmark
//! while the camera fails: the paper's Super-Scout, or any registered robot), with the
//! schemes, robots and features of a [`vislink_registry::Registry`].
//!
//! - [`world`]: fixed 3D landmarks (points, planar ellipse-shaped targets sampled as points),
//!   a robot moved exactly under held inputs, exact projection and visibility: the truth.
//! - [`convergence`]: runs a scheme through a blackout from the exact state and measures its
//!   error against the truth and its empirical order by halving the sub-step (math §7.5).
//! - [`failure`]: when the camera delivers an image (lost from a step on, lost over windows,
//!   a slow camera).
//! - [`controller`]: the image-based controller (math eq. 8.1), σ blending (the paper's
//!   eq. 25), input saturations.
//! - [`scenario`]: TOML scenario files, validated, with errors naming file, key and line.
//! - [`simulate`]: the closed loop, per scheme or baseline, with its [`metrics`].
//! - [`blackout`]: reconstruction error against the length of the image loss, per scheme.
//! - [`reconstruct`]: an ellipse or moment feature reconstructed alongside the points (the
//!   paper's Tables 2 and 3).
//! - [`noise`]: a simulation's seeded noise generator and image faults (the `[noise]` table
//!   and the filter are [`vislink_registry::noise`]'s).
//! - [`noise_study`]: a noisy scenario over many seeds, the plain reconstruction against the
//!   filter's, during and after the blackout.
//! - [`memory`]: what a simulation or study will hold in memory, before it starts.

pub mod blackout;
pub mod controller;
pub mod convergence;
mod error;
pub mod failure;
pub mod feature_convergence;
pub mod memory;
pub mod metrics;
pub mod noise;
pub mod noise_study;
pub mod reconstruct;
pub mod scenario;
pub mod simulate;
pub mod world;

pub use error::SimError;
