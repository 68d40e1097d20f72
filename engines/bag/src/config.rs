//! The setup's `[bag]` table: which topics of a bag hold the images, the depth, the
//! calibration and the motion.

use crate::BagError;
use crate::motion::MotionSource;
use serde::Deserialize;

/// The `[bag]` table of a setup:
///
/// ```toml
/// [bag]
/// image = "/camera/rgb/image_raw"                # Image or CompressedImage
/// depth = "/camera/depth_registered/image_raw"   # optional: 16UC1 (mm) or 32FC1 (m)
/// camera_info = "/camera/rgb/camera_info"        # optional: else the setup's [camera]
/// calibration_may_change = false                 # optional: a CameraInfo that changes is
///                                                # refused unless true
/// motion = "/camera/twist"   # TwistStamped, Odometry, JointState or Imu: the kind from
///                            # its type; or "/tf" with fixed_frame and camera_frame
/// fixed_frame = "world"                          # with motion = "/tf"
/// camera_frame = "camera_rgb_optical_frame"      # default: the images' frame_id
/// ```
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BagTable {
    /// The image topic.
    pub image: String,
    /// The depth topic, if any.
    pub depth: Option<String>,
    /// The calibration topic, if any.
    pub camera_info: Option<String>,
    /// Whether a calibration that changes during the bag is taken (the latest applies).
    #[serde(default)]
    pub calibration_may_change: bool,
    /// The motion topic.
    pub motion: String,
    /// The fixed frame of `/tf` poses.
    pub fixed_frame: Option<String>,
    /// The camera's optical frame.
    pub camera_frame: Option<String>,
}

#[derive(Deserialize)]
struct Document {
    bag: Option<BagTable>,
}

impl BagTable {
    /// The `[bag]` table of the setup text `text` (the file `file`, for messages).
    ///
    /// # Errors
    /// [`BagError::Setup`] for a setup without `[bag]`, an unknown key, a value of the wrong
    /// type (at its line, column and key).
    pub fn from_setup(text: &str, file: &str) -> Result<BagTable, BagError> {
        let source = vislink_registry::Source::new(text, file);
        let doc: Document = toml::from_str(text).map_err(|e| match source.toml_error(&e) {
            vislink_registry::RegistryError::Located {
                file,
                line,
                column,
                key,
                message,
            } => BagError::Setup {
                file: vislink_registry::located(&file, line, column, None, "")
                    .trim_end_matches([':', ' '])
                    .to_string(),
                key: key.unwrap_or_else(|| "(table)".into()),
                message,
            },
            other => BagError::Setup {
                file: file.to_string(),
                key: "(table)".into(),
                message: other.to_string(),
            },
        })?;
        doc.bag.ok_or_else(|| BagError::Setup {
            file: file.to_string(),
            key: "(table)".into(),
            message: "the setup has no [bag] table naming the image and motion topics (see \
                      `vislink bag info BAG` for a suggested one)"
                .into(),
        })
    }

    /// The motion source, its camera frame `camera_frame` or else `image_frame`.
    pub(crate) fn motion_source(&self, image_frame: Option<&str>) -> MotionSource {
        MotionSource {
            topic: self.motion.clone(),
            camera_frame: self
                .camera_frame
                .clone()
                .or_else(|| image_frame.map(String::from)),
            fixed_frame: self.fixed_frame.clone(),
        }
    }
}
