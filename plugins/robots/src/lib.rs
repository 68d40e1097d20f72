//! # vislink-robots
//!
//! Robots for vislink, through the public [`vislink_core::Kinematics`] trait:
//!
//! - [`SuperScout`]: the Super-Scout II cart with a camera on a pan platform (the paper's
//!   §3.1; math §2 and §3);
//! - [`FreeCamera`]: a free-flying camera whose inputs are its own body twist (math §3.5).

mod free_camera;
mod superscout;

pub use free_camera::FreeCamera;
pub use superscout::SuperScout;
