//! # vislink-stream
//!
//! The estimator of a robot's recording as it comes: inputs (odometry, joint velocities) at
//! their own rate, images at theirs and at other instants, a set of point tracks that changes
//! (tracks born mid-run, occluded one by one, dying when they leave the image), and images
//! that reach the controller late. [`StreamEstimator`] integrates the vision/motion link of
//! the live tracks between events, fuses every image at the instant it was taken, and keeps
//! a bounded history so that a late image is fused at its exposure time and the estimate
//! re-integrated to the present (book: "In the control loop"); an image read out row by row
//! (a rolling shutter) has each observation fused at its own row's instant
//! ([`StreamEstimator::image_exposed`]). With a [`StreamFilter`]
//! ([`StreamEstimator::with_filter`]) it runs the extended Kalman filter of the live tracks
//! instead of the plain scheme: a covariance that grows and shrinks with them, births without
//! depth, the fault test, and a Mahalanobis gate for re-acquisition.
//!
//! It is the live API of a control loop and the engine of `vislink replay --inputs INPUTS.csv
//! --tracks TRACKS.csv`: the replay feeds it the files' events in the order a live loop would
//! have received them.
//!
//! ```
//! use std::sync::Arc;
//! use vislink_core::Camera;
//! use vislink_integrators::Rk4;
//! use vislink_robots::FreeCamera;
//! use vislink_stream::{Observation, StreamConfig, StreamEstimator};
//!
//! let mut stream = StreamEstimator::new(
//!     Camera::new(800.0)?,
//!     None,
//!     Arc::new(FreeCamera),
//!     Box::new(Rk4::new()),
//!     StreamConfig::default(),
//! )?;
//! // The camera at the origin, still; then moving forward at 0.5 m/s from t = 0.
//! stream.start(0.0, &[0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0])?;
//! stream.input(0.0, &[0.0, 0.0, 0.5, 0.0, 0.0, 0.0], &[])?;
//! // A point 2 m ahead, 100 px right of the principal point, seen at t = 0.1 s.
//! stream.image(0.1, &[Observation { id: "a", x: 100.0, y: 0.0, z: Some(1.95) }])?;
//! stream.advance(0.5)?;
//! let [x, _, z] = stream.track("a").unwrap();
//! // Exactly: x = f X/Z with X = 1.95 * 100 / 800 m fixed and Z = 1.95 - 0.5 * 0.4.
//! assert!((z - 1.75).abs() < 1e-12);
//! assert!((x - 800.0 * (1.95 * 100.0 / 800.0) / 1.75).abs() < 1e-9);
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

pub mod association;
mod error;
mod estimator;

pub use association::{AssociationConfig, CommonMotion, Correction, Gate};
pub use error::StreamError;
pub use estimator::{
    AssociationReport, ImageReport, Observation, StreamConfig, StreamCounters, StreamEstimator,
    StreamFilter, Track, TrackEvent, TrackEventKind,
};
