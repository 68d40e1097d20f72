//! The crate's one error type.

use std::path::PathBuf;
use thiserror::Error;
use vislink_core::text::ShortNumber;

/// Which bound limits a lens's invertible region (math §14.3).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum RegionLimit {
    /// The model is invertible over its whole domain: every normalized point for a plumb bob,
    /// every direction up to 90° off the axis for a fisheye.
    Unbounded,
    /// The radial map stops increasing (fast enough) there: beyond it two undistorted radii
    /// share one distorted radius.
    Monotonicity,
    /// The farthest image corner: the calibration saw no point beyond the image.
    ImageCorners,
    /// The distortion, tangential terms included, stops being one-to-one (or well
    /// conditioned) just beyond the region: at the undistorted normalized point `(x, y)` its
    /// Jacobian's least singular value falls below [`MIN_RADIAL_SLOPE`](crate::MIN_RADIAL_SLOPE)
    /// or the image of the circle through it stops turning around the centre (math §14.3).
    Fold {
        /// Normalized `x` of the first point found where the distortion folds.
        x: f64,
        /// Normalized `y` of that point.
        y: f64,
    },
    /// The largest radius checked for folds, [`MAX_CHECKED_RADIUS`](crate::MAX_CHECKED_RADIUS)
    /// (89.94° off the axis): no fold was found within it, nothing beyond it is trusted.
    CheckedRadius,
}

impl std::fmt::Display for RegionLimit {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            RegionLimit::Unbounded => "the edge of the model's domain",
            RegionLimit::Monotonicity => {
                "the fold of the radial map (its slope falls below MIN_RADIAL_SLOPE)"
            }
            RegionLimit::ImageCorners => "the farthest image corner",
            RegionLimit::Fold { x, y } => {
                return write!(
                    f,
                    "the fold of the distortion at normalized ({}, {}) (radius {}): beyond it \
                     two points would share a pixel",
                    ShortNumber(rounded(*x)),
                    ShortNumber(rounded(*y)),
                    ShortNumber(rounded(x.hypot(*y)))
                );
            }
            RegionLimit::CheckedRadius => {
                "the largest radius checked for folds (MAX_CHECKED_RADIUS, 89.94 degrees off the axis)"
            }
        })
    }
}

/// `x` rounded to 4 decimals (a location in a message), without a negative zero.
fn rounded(x: f64) -> f64 {
    (x * 1e4).round() / 1e4 + 0.0
}

/// Every error of vislink-camera: invalid parameters, points the lens cannot invert or
/// project, and camera_info files that cannot be read.
///
/// Every variant names what was wrong and where (the parameter, the file, its line, the key).
#[derive(Debug, Error)]
#[non_exhaustive]
pub enum CameraError {
    /// A parameter is out of its domain (not finite, a non-positive focal length, ...).
    #[error("{what} = {}: {requirement}", ShortNumber(*value))]
    InvalidParameter {
        /// What the parameter is.
        what: &'static str,
        /// Its value.
        value: f64,
        /// What it must satisfy.
        requirement: &'static str,
    },
    /// A point is outside the region where the lens model is invertible (math §14.3): its
    /// undistorted normalized radius `r = sqrt(x² + y²)` exceeds the region's radius, or its
    /// distorted radius exceeds the region's and no undistorted point was found.
    #[error(
        "normalized radius {} (distorted {}) is outside the invertible region r <= {} \
         (distorted <= {}) of the {lens} lens, set by {limit}",
        ShortNumber(*radius), ShortNumber(*distorted_radius), ShortNumber(*limit_radius),
        ShortNumber(*limit_distorted_radius)
    )]
    OutsideRegion {
        /// The lens model's name.
        lens: &'static str,
        /// The undistorted normalized radius of the point; NaN if no undistortion was found.
        radius: f64,
        /// The distorted normalized radius of the point.
        distorted_radius: f64,
        /// The region's undistorted radius.
        limit_radius: f64,
        /// The region's distorted radius.
        limit_distorted_radius: f64,
        /// What sets the region's radius.
        limit: RegionLimit,
    },
    /// The Newton iteration of an undistortion did not converge within its iteration cap.
    #[error(
        "undistorting ({}, {}) with the {lens} lens did not converge in {iterations} \
         iterations (last step {} in normalized units)",
        ShortNumber(*xd), ShortNumber(*yd), ShortNumber(*last_step)
    )]
    NotConverged {
        /// The lens model's name.
        lens: &'static str,
        /// Distorted normalized coordinates that were to be undistorted.
        xd: f64,
        /// See `xd`.
        yd: f64,
        /// Iterations done.
        iterations: usize,
        /// Size of the last Newton step.
        last_step: f64,
    },
    /// The lens Jacobian became singular during an undistortion.
    #[error(
        "undistorting ({}, {}) with the {lens} lens: the Jacobian is singular at ({}, {}) \
         (determinant {})",
        ShortNumber(*xd), ShortNumber(*yd), ShortNumber(*x), ShortNumber(*y), ShortNumber(*determinant)
    )]
    SingularJacobian {
        /// The lens model's name.
        lens: &'static str,
        /// Distorted normalized coordinates that were to be undistorted.
        xd: f64,
        /// See `xd`.
        yd: f64,
        /// Undistorted iterate where the Jacobian is singular.
        x: f64,
        /// See `x`.
        y: f64,
        /// The Jacobian's determinant there.
        determinant: f64,
    },
    /// A calibration whose distortion is not one-to-one over the image: an image corner lies
    /// beyond the lens's fold, so two points of the image would share a pixel (math §14.3).
    #[error(
        "the {lens} calibration folds inside the image: the image corner ({}, {}) px lies \
         beyond {limit}; the distortion is one-to-one only for r <= {}, so the calibration is \
         refused",
        ShortNumber(*u), ShortNumber(*v), ShortNumber(rounded(*limit_radius))
    )]
    FoldsInImage {
        /// The lens model's name.
        lens: &'static str,
        /// The raw pixel of the image corner beyond the fold.
        u: f64,
        /// See `u`.
        v: f64,
        /// The lens region's undistorted radius.
        limit_radius: f64,
        /// What sets it (where the distortion folds).
        limit: RegionLimit,
    },
    /// A lens (a user's included) whose distortion is not one-to-one over the region the
    /// camera would use: its Jacobian determinant stops being positive, or a circle's image
    /// stops turning around the centre, at `(x, y)` (math §14.3).
    #[error(
        "the {lens} distortion folds at normalized ({}, {}) (radius {}), inside the region \
         r <= {} the camera would use: two points there would share a pixel, so the lens is \
         refused",
        ShortNumber(rounded(*x)), ShortNumber(rounded(*y)), ShortNumber(rounded(x.hypot(*y))), ShortNumber(*region_radius)
    )]
    NotOneToOne {
        /// The lens model's name.
        lens: &'static str,
        /// Normalized `x` of the first point found where the distortion folds.
        x: f64,
        /// See `x`.
        y: f64,
        /// The undistorted radius of the region the camera would use.
        region_radius: f64,
    },
    /// A lens function's result is not finite (an overflow of a finite input far outside any
    /// image).
    #[error(
        "{operation} of ({}, {}) with the {lens} lens gives the non-finite ({}, {})",
        ShortNumber(*input_x), ShortNumber(*input_y), ShortNumber(*output_x), ShortNumber(*output_y)
    )]
    NotFinite {
        /// What was computed (`"distorting the normalized point"`, ...).
        operation: &'static str,
        /// The lens model's name.
        lens: &'static str,
        /// The input.
        input_x: f64,
        /// See `input_x`.
        input_y: f64,
        /// The non-finite output.
        output_x: f64,
        /// See `output_x`.
        output_y: f64,
    },
    /// A point to project is not strictly in front of the camera, or not finite.
    #[error(
        "camera-frame point ({}, {}, {}) m is not finite and in front of the camera (z > 0)",
        ShortNumber(*x), ShortNumber(*y), ShortNumber(*z)
    )]
    NotInFront {
        /// Camera-frame coordinates, metres.
        x: f64,
        /// See `x`.
        y: f64,
        /// See `x`.
        z: f64,
    },
    /// A calibration file cannot be read.
    #[error("{}: {source}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// What the operating system said.
        source: std::io::Error,
    },
    /// A calibration file is larger than the reader accepts (or, not a regular file, gave
    /// more bytes than that).
    #[error(
        "{}: {}, more than the {limit} bytes a camera_info file may have",
        path.display(),
        match size {
            Some(size) => format!("{size} bytes"),
            None => "not a regular file (a device or a pipe) that gave more bytes".to_string(),
        }
    )]
    TooLarge {
        /// The file.
        path: PathBuf,
        /// Its size, bytes, when it is a regular file (or text) with a size.
        size: Option<u64>,
        /// The limit, bytes.
        limit: u64,
    },
    /// A calibration file is not valid YAML.
    #[error("{}: line {line}, column {column}: invalid YAML: {message}", path.display())]
    Syntax {
        /// The file.
        path: PathBuf,
        /// Line, from 1.
        line: usize,
        /// Column, from 1.
        column: usize,
        /// The parser's message.
        message: String,
    },
    /// A calibration file is valid YAML but not a usable camera_info.
    #[error("{}: line {line}: `{key}`: {message}", path.display())]
    Calibration {
        /// The file.
        path: PathBuf,
        /// Line of the key (or of the mapping that lacks it), from 1.
        line: usize,
        /// The key, dotted from the document root (`camera_matrix.data`).
        key: String,
        /// What is wrong.
        message: String,
    },
}

impl CameraError {
    /// Checks that `value` is finite.
    pub(crate) fn check_finite(what: &'static str, value: f64) -> Result<(), CameraError> {
        if value.is_finite() {
            Ok(())
        } else {
            Err(CameraError::InvalidParameter {
                what,
                value,
                requirement: "must be finite",
            })
        }
    }

    /// Checks that `value` is finite and positive.
    pub(crate) fn check_positive(what: &'static str, value: f64) -> Result<(), CameraError> {
        if value.is_finite() && value > 0.0 {
            Ok(())
        } else {
            Err(CameraError::InvalidParameter {
                what,
                value,
                requirement: "must be finite and positive",
            })
        }
    }
}
