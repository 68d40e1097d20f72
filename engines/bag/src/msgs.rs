//! The ROS 2 messages vislink reads and writes, as typed Rust structs decoded from and
//! encoded to CDR (the `cdr` message encoding of rosbag2: a 4-byte encapsulation header,
//! then the fields in order, each aligned to its size from the end of the header; OMG CDR
//! 1.0 as ROS 2's default middleware writes it) by the `cdr-encoding` crate through serde.
//!
//! The field order is the `.msg` definition's (ROS 2 Humble and later); fixed arrays
//! (`float64[9]`) have no length, sequences (`float64[]`, `uint8[]`) a `u32` count.

use serde::de::{self, SeqAccess, Visitor};
use serde::ser::SerializeTuple;
use serde::{Deserialize, Deserializer, Serialize, Serializer};

/// `builtin_interfaces/msg/Time`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
pub struct Time {
    /// Seconds.
    pub sec: i32,
    /// Nanoseconds, `0..1e9`.
    pub nanosec: u32,
}

impl Time {
    /// The time in seconds, `sec + nanosec·1e-9` (the time base of TRACKS.csv and `--drop`).
    pub fn seconds(&self) -> f64 {
        f64::from(self.sec) + f64::from(self.nanosec) * 1e-9
    }

    /// The time in nanoseconds (negative before 1970).
    pub fn nanoseconds(&self) -> i64 {
        i64::from(self.sec) * 1_000_000_000 + i64::from(self.nanosec)
    }

    /// The time of `ns` nanoseconds; `None` outside the `i32` seconds of the message.
    pub fn from_nanoseconds(ns: i64) -> Option<Time> {
        let sec = i32::try_from(ns.div_euclid(1_000_000_000)).ok()?;
        Some(Time {
            sec,
            nanosec: ns.rem_euclid(1_000_000_000) as u32,
        })
    }
}

/// `std_msgs/msg/Header`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
pub struct Header {
    /// The time of the data (the exposure of an image, the sample of a motion).
    pub stamp: Time,
    /// The coordinate frame the data is in.
    pub frame_id: String,
}

/// `sensor_msgs/msg/Image`: `data` borrowed from the bag's chunk.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Image<'a> {
    /// Stamp and optical frame.
    pub header: Header,
    /// Rows.
    pub height: u32,
    /// Columns.
    pub width: u32,
    /// The pixel encoding (`mono8`, `rgb8`, `16UC1`, ...).
    pub encoding: String,
    /// 1 if multi-byte pixels are big-endian.
    pub is_bigendian: u8,
    /// Bytes per row (at least `width` times the pixel size; the rest is padding).
    pub step: u32,
    /// `step · height` bytes.
    #[serde(borrow, with = "serde_bytes")]
    pub data: &'a [u8],
}

/// `sensor_msgs/msg/CompressedImage`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CompressedImage<'a> {
    /// Stamp and optical frame.
    pub header: Header,
    /// `png`, `jpeg` (image_transport writes e.g. `mono8; jpeg compressed mono8`).
    pub format: String,
    /// The encoded image.
    #[serde(borrow, with = "serde_bytes")]
    pub data: &'a [u8],
}

/// A fixed-size array of `f64` (`float64[N]`): a CDR array has no length prefix. serde
/// derives arrays up to 32 elements only, hence this type for the 36 of a covariance.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Fixed<const N: usize>(pub [f64; N]);

impl<const N: usize> Default for Fixed<N> {
    fn default() -> Self {
        Fixed([0.0; N])
    }
}

impl<const N: usize> Serialize for Fixed<N> {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        let mut t = s.serialize_tuple(N)?;
        for v in &self.0 {
            t.serialize_element(v)?;
        }
        t.end()
    }
}

impl<'de, const N: usize> Deserialize<'de> for Fixed<N> {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct V<const N: usize>;
        impl<'de, const N: usize> Visitor<'de> for V<N> {
            type Value = Fixed<N>;
            fn expecting(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
                write!(f, "{N} float64 values")
            }
            fn visit_seq<A: SeqAccess<'de>>(self, mut seq: A) -> Result<Fixed<N>, A::Error> {
                let mut out = [0.0; N];
                for (i, v) in out.iter_mut().enumerate() {
                    *v = seq
                        .next_element()?
                        .ok_or_else(|| de::Error::invalid_length(i, &self))?;
                }
                Ok(Fixed(out))
            }
        }
        d.deserialize_tuple(N, V::<N>)
    }
}

/// `sensor_msgs/msg/RegionOfInterest`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, Default)]
pub struct RegionOfInterest {
    /// Left column.
    pub x_offset: u32,
    /// Top row.
    pub y_offset: u32,
    /// Rows.
    pub height: u32,
    /// Columns.
    pub width: u32,
    /// Whether a rectified sub-window is meant.
    pub do_rectify: bool,
}

/// `sensor_msgs/msg/CameraInfo`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
pub struct CameraInfo {
    /// Stamp and optical frame.
    pub header: Header,
    /// Image rows.
    pub height: u32,
    /// Image columns.
    pub width: u32,
    /// `plumb_bob`, `equidistant`, `rational_polynomial`, or empty for none.
    pub distortion_model: String,
    /// The distortion coefficients.
    pub d: Vec<f64>,
    /// The camera matrix `[fx 0 cx; 0 fy cy; 0 0 1]`, row-major.
    pub k: Fixed<9>,
    /// The rectification rotation, row-major.
    pub r: Fixed<9>,
    /// The projection matrix (3 × 4), row-major.
    pub p: Fixed<12>,
    /// Horizontal binning.
    pub binning_x: u32,
    /// Vertical binning.
    pub binning_y: u32,
    /// Region of interest.
    pub roi: RegionOfInterest,
}

/// `geometry_msgs/msg/Vector3` (also `Point`'s layout).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, Default)]
pub struct Vector3 {
    /// x.
    pub x: f64,
    /// y.
    pub y: f64,
    /// z.
    pub z: f64,
}

/// `geometry_msgs/msg/Quaternion`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Quaternion {
    /// x.
    pub x: f64,
    /// y.
    pub y: f64,
    /// z.
    pub z: f64,
    /// w (the scalar part).
    pub w: f64,
}

impl Default for Quaternion {
    fn default() -> Self {
        Quaternion {
            x: 0.0,
            y: 0.0,
            z: 0.0,
            w: 1.0,
        }
    }
}

/// `geometry_msgs/msg/Pose`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, Default)]
pub struct Pose {
    /// The position (`geometry_msgs/msg/Point`).
    pub position: Vector3,
    /// The orientation.
    pub orientation: Quaternion,
}

/// `geometry_msgs/msg/Twist`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, Default)]
pub struct Twist {
    /// Linear velocity, m/s.
    pub linear: Vector3,
    /// Angular velocity, rad/s.
    pub angular: Vector3,
}

/// `geometry_msgs/msg/TwistStamped`: the twist of the frame `header.frame_id`, in it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
pub struct TwistStamped {
    /// Stamp and the frame of the twist.
    pub header: Header,
    /// The twist.
    pub twist: Twist,
}

/// `geometry_msgs/msg/PoseWithCovariance`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, Default)]
pub struct PoseWithCovariance {
    /// The pose.
    pub pose: Pose,
    /// Its covariance, row-major 6 × 6.
    pub covariance: Fixed<36>,
}

/// `geometry_msgs/msg/TwistWithCovariance`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, Default)]
pub struct TwistWithCovariance {
    /// The twist.
    pub twist: Twist,
    /// Its covariance, row-major 6 × 6.
    pub covariance: Fixed<36>,
}

/// `nav_msgs/msg/Odometry`: the pose in `header.frame_id`, the twist in `child_frame_id`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
pub struct Odometry {
    /// Stamp and the pose's frame.
    pub header: Header,
    /// The moving frame, the twist's frame.
    pub child_frame_id: String,
    /// The pose.
    pub pose: PoseWithCovariance,
    /// The twist, in `child_frame_id`.
    pub twist: TwistWithCovariance,
}

/// `geometry_msgs/msg/Transform`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, Default)]
pub struct Transform {
    /// The child frame's origin in the parent frame.
    pub translation: Vector3,
    /// The child frame's orientation in the parent frame.
    pub rotation: Quaternion,
}

/// `geometry_msgs/msg/TransformStamped`: the pose of `child_frame_id` in `header.frame_id`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
pub struct TransformStamped {
    /// Stamp and the parent frame.
    pub header: Header,
    /// The child frame.
    pub child_frame_id: String,
    /// The child's pose in the parent.
    pub transform: Transform,
}

/// `tf2_msgs/msg/TFMessage` (`/tf`, `/tf_static`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
pub struct TfMessage {
    /// The transforms.
    pub transforms: Vec<TransformStamped>,
}

/// `sensor_msgs/msg/JointState`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
pub struct JointState {
    /// Stamp.
    pub header: Header,
    /// The joints' names.
    pub name: Vec<String>,
    /// Positions, rad or m.
    pub position: Vec<f64>,
    /// Velocities, rad/s or m/s.
    pub velocity: Vec<f64>,
    /// Efforts.
    pub effort: Vec<f64>,
}

/// `sensor_msgs/msg/Imu`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
pub struct Imu {
    /// Stamp and the IMU's frame.
    pub header: Header,
    /// Orientation estimate.
    pub orientation: Quaternion,
    /// Its covariance.
    pub orientation_covariance: Fixed<9>,
    /// Angular velocity, rad/s, in the IMU's frame.
    pub angular_velocity: Vector3,
    /// Its covariance.
    pub angular_velocity_covariance: Fixed<9>,
    /// Linear acceleration, m/s².
    pub linear_acceleration: Vector3,
    /// Its covariance.
    pub linear_acceleration_covariance: Fixed<9>,
}

/// `sensor_msgs/msg/PointField`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PointField {
    /// The field's name (`x`, `y`, `z`, ...).
    pub name: String,
    /// Byte offset in a point.
    pub offset: u32,
    /// The element type (`FLOAT32` = 7, `FLOAT64` = 8, `UINT32` = 6, ...).
    pub datatype: u8,
    /// Elements.
    pub count: u32,
}

/// `sensor_msgs/msg/PointCloud2`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PointCloud2 {
    /// Stamp and frame.
    pub header: Header,
    /// 1 for an unordered cloud.
    pub height: u32,
    /// Points.
    pub width: u32,
    /// The fields of a point.
    pub fields: Vec<PointField>,
    /// Byte order of the data.
    pub is_bigendian: bool,
    /// Bytes per point.
    pub point_step: u32,
    /// Bytes per row.
    pub row_step: u32,
    /// The points.
    #[serde(with = "serde_bytes")]
    pub data: Vec<u8>,
    /// No invalid (NaN) points.
    pub is_dense: bool,
}

/// `foxglove_msgs/msg/Point2`: pixels, origin at the top-left corner of the top-left pixel.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, Default)]
pub struct Point2 {
    /// Column.
    pub x: f64,
    /// Row.
    pub y: f64,
}

/// `foxglove_msgs/msg/Color`, components in `[0, 1]`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, Default)]
pub struct Color {
    /// Red.
    pub r: f64,
    /// Green.
    pub g: f64,
    /// Blue.
    pub b: f64,
    /// Opacity.
    pub a: f64,
}

/// `foxglove_msgs/msg/CircleAnnotation`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, Default)]
pub struct CircleAnnotation {
    /// The image's stamp.
    pub timestamp: Time,
    /// The centre, pixels.
    pub position: Point2,
    /// Diameter, pixels.
    pub diameter: f64,
    /// Line thickness, pixels.
    pub thickness: f64,
    /// Fill colour.
    pub fill_color: Color,
    /// Outline colour.
    pub outline_color: Color,
}

/// `foxglove_msgs/msg/PointsAnnotation` (`type` 1 = points, 2 = line loop, 3 = line strip,
/// 4 = line list).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
pub struct PointsAnnotation {
    /// The image's stamp.
    pub timestamp: Time,
    /// The kind of drawing.
    #[serde(rename = "type")]
    pub kind: u8,
    /// The points, pixels.
    pub points: Vec<Point2>,
    /// Outline colour.
    pub outline_color: Color,
    /// Per-point colours (may be empty).
    pub outline_colors: Vec<Color>,
    /// Fill colour.
    pub fill_color: Color,
    /// Size of the points or thickness of the lines, pixels.
    pub thickness: f64,
}

/// `foxglove_msgs/msg/TextAnnotation`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
pub struct TextAnnotation {
    /// The image's stamp.
    pub timestamp: Time,
    /// The text's bottom-left corner, pixels.
    pub position: Point2,
    /// The text.
    pub text: String,
    /// Font size, pixels.
    pub font_size: f64,
    /// Text colour.
    pub text_color: Color,
    /// Background colour.
    pub background_color: Color,
}

/// `foxglove_msgs/msg/ImageAnnotations`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
pub struct ImageAnnotations {
    /// Circles.
    pub circles: Vec<CircleAnnotation>,
    /// Points and lines.
    pub points: Vec<PointsAnnotation>,
    /// Texts.
    pub texts: Vec<TextAnnotation>,
}

/// The CDR encapsulation headers: plain CDR, big- and little-endian.
const CDR_BE: [u8; 2] = [0x00, 0x00];
const CDR_LE: [u8; 2] = [0x00, 0x01];

/// Decodes a CDR message (its encapsulation header first) as `T`.
///
/// # Errors
/// A message shorter than the header, another representation than plain CDR (XCDR2,
/// parameter lists), or a body that does not decode as `T` (the message names the field
/// type that failed).
pub fn decode<'a, T: Deserialize<'a>>(data: &'a [u8]) -> Result<T, String> {
    if data.len() < 4 {
        return Err(format!(
            "{} bytes: shorter than the 4-byte CDR header",
            data.len()
        ));
    }
    let (head, body) = data.split_at(4);
    let decoded = match [head[0], head[1]] {
        CDR_LE => cdr_encoding::from_bytes::<T, byteorder::LittleEndian>(body),
        CDR_BE => cdr_encoding::from_bytes::<T, byteorder::BigEndian>(body),
        other => {
            return Err(format!(
                "unknown CDR representation {:#04x}{:02x} (only plain CDR, 0x0000 and 0x0001, \
                 is read)",
                other[0], other[1]
            ));
        }
    };
    decoded
        .map(|(value, _)| value)
        .map_err(|e| format!("cannot decode as {}: {e}", short_type::<T>()))
}

/// Encodes `value` as a little-endian CDR message, its encapsulation header first.
///
/// # Errors
/// A value serde cannot encode in CDR (none of this module's messages).
pub fn encode<T: Serialize>(value: &T) -> Result<Vec<u8>, String> {
    let mut out = vec![CDR_LE[0], CDR_LE[1], 0, 0];
    cdr_encoding::to_writer::<T, byteorder::LittleEndian, _>(&mut out, value)
        .map_err(|e| format!("cannot encode {}: {e}", short_type::<T>()))?;
    Ok(out)
}

/// The last path segment of `T`'s name, for messages.
fn short_type<T>() -> &'static str {
    let name = std::any::type_name::<T>();
    let name = name.split('<').next().unwrap_or(name);
    name.rsplit("::").next().unwrap_or(name)
}
