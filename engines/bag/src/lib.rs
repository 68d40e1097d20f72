//! # vislink-bag
//!
//! ROS 2 bags in and out (the book's chapter "From a ROS 2 bag"): a
//! rosbag2 recording with MCAP storage (the default since ROS 2 Iron) read as it was
//! recorded, and vislink's answer written back as a bag that Foxglove, RViz and `ros2 bag
//! play` open.
//!
//! - [`Bag`] opens a rosbag2 directory (with its `metadata.yaml`) or an `.mcap` file and
//!   streams its messages in log-time order, chunk by chunk, with flat memory whatever the
//!   bag's size ([`reader`]); the CRCs of uncompressed chunks are checked, a truncated
//!   file is refused.
//! - [`msgs`] holds the messages as typed Rust structs decoded from CDR by `cdr-encoding`.
//! - [`FrameStream`] gives the decoded frames of an image topic (grey 8-bit; `mono8`,
//!   `mono16`, `rgb8`, `bgr8`, png, jpeg) with the depth image nearest in time (`16UC1` in
//!   mm, `32FC1` in m); [`camera_info`] the calibration of a `CameraInfo` topic as
//!   [`vislink_camera::CameraInfo`].
//! - [`MotionStream`] gives the camera's twist in its optical frame from a `TwistStamped`,
//!   `Odometry`, `Imu` or `/tf` topic (every twist brought into the optical frame through
//!   `/tf_static`), or an arm's joint velocities from `JointState` ([`motion`]).
//! - [`BagTable`] is the setup's `[bag]` table; [`info()`] what `vislink bag info` prints;
//!   [`replay`] the stream replay of a bag's motion beside a TRACKS.csv, and the output bag
//!   of `--out-bag` ([`BagWriter`]: `foxglove_msgs/msg/ImageAnnotations` and
//!   `sensor_msgs/msg/PointCloud2` at the image stamps).
//! - [`BagSource`] is a bag as the image front end's frame source
//!   ([`vislink_vision::FrameSource`]); [`source::track_bag`] is `vislink track --bag`.

pub mod config;
mod error;
pub mod frames;
pub mod info;
pub mod motion;
pub mod msgs;
pub mod reader;
pub mod replay;
pub mod source;
pub mod stream;
pub mod writer;

pub use config::BagTable;
pub use error::BagError;
pub use frames::{Decoded, DepthFrame, DepthValues, GreyFrame};
pub use info::{BagInfo, info};
pub use motion::{JointSample, MotionSample, MotionSource, MotionStream, TwistSample};
pub use reader::{Bag, RawMessage, TopicInfo};
pub use source::BagSource;
pub use stream::{Frame, FrameStream, camera_info};
pub use writer::BagWriter;
