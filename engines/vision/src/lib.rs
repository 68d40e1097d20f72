//! # vislink-vision
//!
//! The image front end of vislink: images in, tracks out, carried through blackouts by the
//! vision/motion link (book: "Front end").
//!
//! - [`Tracker`] takes the camera's inputs and its images (with registered depth) at their
//!   instants. Each frame, every track's pyramidal Lucas–Kanade search (the
//!   `optical-flow-lk` crate: 21 × 21 windows, 3 levels, forward-backward check) starts at
//!   the raw pixel the [`StreamEstimator`](vislink_stream::StreamEstimator) underneath
//!   predicts for the frame's instant; new Shi–Tomasi corners are born on a grid where the
//!   image has few, with the median depth of a small window of the depth image.
//! - A frame that does not come, is dropped, or carries nothing (blank, frozen) is a
//!   blackout: every track is reconstructed there.
//! - When the image returns, each track is searched for around its prediction by the
//!   normalized cross-correlation of its last-sight template warped by the homography of
//!   the predicted camera motion for the point's depth ([`appearance`]); a global
//!   assignment consistent with the common image motion decides; a translational
//!   Lucas–Kanade refines.
//! - [`FrameSource`] is where frames and inputs come from: [`TumSource`] (TUM RGB-D
//!   layout), [`ImageDirSource`] (images, timestamps, inputs); [`run`] drives a source to
//!   TRACKS.csv (`t,id,u,v,z,source`), the stream replay's format.

pub mod appearance;
mod config;
pub mod consensus;
mod decode;
pub mod depth;
mod error;
mod lens;
pub mod motion;
pub mod overlay;
pub mod run;
pub mod source;
pub mod study;
mod tracker;

pub use config::{Guess, TrackerConfig};
pub use error::VisionError;
/// The image crate the frames are given in ([`GrayImage`], [`DepthImage`]).
pub use image;
pub use image::GrayImage;
pub use lens::RawCamera;
pub use source::{
    DepthImage, Frame, FrameDepth, FrameSource, ImageDirSource, InputSample, TumSource,
};
pub use tracker::{RowSource, TrackRow, Tracker, TrackerCounters};
