//! The reader of ROS camera_info YAML files.

use crate::{CalibratedCamera, CameraError, Equidistant, Intrinsics, Lens, NoDistortion, PlumbBob};
use saphyr::{LoadableYamlNode, MarkedYaml, Scalar as YamlScalar, YamlData};
use std::io::Read;
use std::path::{Path, PathBuf};
use vislink_core::Scalar;

/// The largest camera_info file the reader accepts, bytes (1 MiB; a real one is under 1 KiB).
pub const MAX_CAMERA_INFO_BYTES: u64 = 1 << 20;

/// A lens model and its coefficients, as a camera_info file gives them.
#[derive(Debug, Clone, PartialEq)]
#[non_exhaustive]
pub enum LensModel {
    /// No distortion ([`NoDistortion`]).
    None,
    /// `plumb_bob`: `[k1, k2, p1, p2, k3]` ([`PlumbBob`]).
    PlumbBob([f64; 5]),
    /// `equidistant`: `[k1, k2, k3, k4]` ([`Equidistant`]).
    Equidistant([f64; 4]),
}

impl LensModel {
    /// The lens, in the scalar type `T`.
    ///
    /// # Errors
    /// [`CameraError::InvalidParameter`] if a coefficient is not finite.
    pub fn lens<T: Scalar>(&self) -> Result<Box<dyn Lens<T>>, CameraError> {
        Ok(match *self {
            LensModel::None => Box::new(NoDistortion),
            LensModel::PlumbBob([k1, k2, p1, p2, k3]) => Box::new(PlumbBob::new(
                T::of(k1),
                T::of(k2),
                T::of(p1),
                T::of(p2),
                T::of(k3),
            )?),
            LensModel::Equidistant([k1, k2, k3, k4]) => Box::new(Equidistant::new(
                T::of(k1),
                T::of(k2),
                T::of(k3),
                T::of(k4),
            )?),
        })
    }
}

/// A camera calibration read from a ROS camera_info YAML file (the format of
/// `camera_calibration` and `camera_info_manager`):
///
/// ```yaml
/// image_width: 640
/// image_height: 480
/// camera_matrix: {rows: 3, cols: 3, data: [fx, 0, cx, 0, fy, cy, 0, 0, 1]}
/// distortion_model: plumb_bob          # or equidistant
/// distortion_coefficients: {rows: 1, cols: 5, data: [k1, k2, p1, p2, k3]}
/// ```
///
/// `camera_name`, `rectification_matrix` and `projection_matrix` (and any other key) are
/// accepted and ignored: vislink works on the raw, unrectified image. The camera matrix must
/// have no skew (`K = [[fx, 0, cx], [0, fy, cy], [0, 0, 1]]`). `rational_polynomial` is not
/// implemented and is refused.
#[derive(Debug, Clone, PartialEq)]
pub struct CameraInfo {
    /// `fx, fy, cx, cy` from `camera_matrix`.
    pub intrinsics: Intrinsics<f64>,
    /// `(image_width, image_height)`, pixels.
    pub image_size: (u32, u32),
    /// `distortion_model` and `distortion_coefficients`.
    pub lens: LensModel,
}

/// Where the document being read came from, for error messages.
struct Source<'a> {
    path: &'a Path,
}

impl Source<'_> {
    fn error(&self, node: &MarkedYaml<'_>, key: &str, message: impl Into<String>) -> CameraError {
        CameraError::Calibration {
            path: self.path.to_path_buf(),
            line: node.span.start.line(),
            key: key.to_string(),
            message: message.into(),
        }
    }

    /// The value of `key` in the mapping `node` (whose dotted name is `parent`).
    fn get<'n, 'i>(
        &self,
        node: &'n MarkedYaml<'i>,
        parent: &str,
        key: &str,
    ) -> Result<&'n MarkedYaml<'i>, CameraError> {
        let dotted = if parent.is_empty() {
            key.to_string()
        } else {
            format!("{parent}.{key}")
        };
        let YamlData::Mapping(map) = &node.data else {
            let what = if parent.is_empty() {
                "(document)"
            } else {
                parent
            };
            return Err(self.error(node, what, "expected a mapping"));
        };
        map.iter()
            .find(|(k, _)| text(k) == Some(key))
            .map(|(_, v)| v)
            .ok_or_else(|| self.error(node, &dotted, "missing key"))
    }

    fn number(&self, node: &MarkedYaml<'_>, key: &str) -> Result<f64, CameraError> {
        let value = match &node.data {
            YamlData::Value(YamlScalar::Integer(i)) => Some(*i as f64),
            YamlData::Value(YamlScalar::FloatingPoint(f)) => Some(f.into_inner()),
            YamlData::Representation(s, _, _) => s.trim().parse().ok(),
            _ => None,
        };
        match value {
            Some(v) if v.is_finite() => Ok(v),
            Some(v) => Err(self.error(node, key, format!("{v} is not finite"))),
            None => Err(self.error(node, key, "expected a number")),
        }
    }

    fn count(&self, node: &MarkedYaml<'_>, key: &str) -> Result<u32, CameraError> {
        match &node.data {
            YamlData::Value(YamlScalar::Integer(i)) if *i > 0 && *i <= i64::from(u32::MAX) => {
                Ok(*i as u32)
            }
            _ => Err(self.error(node, key, "expected a positive integer")),
        }
    }

    /// The `data` of the matrix at `key` of `root`, checked to be `rows × cols` when given.
    fn matrix(
        &self,
        root: &MarkedYaml<'_>,
        key: &str,
        shape: (Option<u32>, Option<u32>),
    ) -> Result<(u32, u32, Vec<f64>), CameraError> {
        let node = self.get(root, "", key)?;
        let rows_node = self.get(node, key, "rows")?;
        let cols_node = self.get(node, key, "cols")?;
        let rows = self.count(rows_node, &format!("{key}.rows"))?;
        let cols = self.count(cols_node, &format!("{key}.cols"))?;
        for (want, got, node, part) in [
            (shape.0, rows, rows_node, "rows"),
            (shape.1, cols, cols_node, "cols"),
        ] {
            if let Some(want) = want.filter(|&w| w != got) {
                return Err(self.error(
                    node,
                    &format!("{key}.{part}"),
                    format!("expected {want}, got {got}"),
                ));
            }
        }
        let data_key = format!("{key}.data");
        let data_node = self.get(node, key, "data")?;
        let YamlData::Sequence(items) = &data_node.data else {
            return Err(self.error(data_node, &data_key, "expected a sequence of numbers"));
        };
        if items.len() as u64 != u64::from(rows) * u64::from(cols) {
            return Err(self.error(
                data_node,
                &data_key,
                format!(
                    "{} values for a {rows}x{cols} matrix (expected {})",
                    items.len(),
                    u64::from(rows) * u64::from(cols)
                ),
            ));
        }
        let data = items
            .iter()
            .enumerate()
            .map(|(i, item)| self.number(item, &format!("{data_key}[{i}]")))
            .collect::<Result<Vec<f64>, _>>()?;
        Ok((rows, cols, data))
    }

    fn intrinsics(&self, root: &MarkedYaml<'_>) -> Result<Intrinsics<f64>, CameraError> {
        let (_, _, k) = self.matrix(root, "camera_matrix", (Some(3), Some(3)))?;
        let data_node = self.get(
            self.get(root, "", "camera_matrix")?,
            "camera_matrix",
            "data",
        )?;
        for (index, want) in [(1, 0.0), (3, 0.0), (6, 0.0), (7, 0.0), (8, 1.0)] {
            if k[index] != want {
                return Err(self.error(
                    data_node,
                    "camera_matrix.data",
                    format!(
                        "entry {index} (row {}, column {}) is {}, expected {want}: the camera \
                         matrix must be [fx, 0, cx, 0, fy, cy, 0, 0, 1]",
                        index / 3,
                        index % 3,
                        k[index]
                    ),
                ));
            }
        }
        Intrinsics::new(k[0], k[4], k[2], k[5])
            .map_err(|error| self.error(data_node, "camera_matrix.data", error.to_string()))
    }

    fn lens(&self, root: &MarkedYaml<'_>) -> Result<LensModel, CameraError> {
        let model_node = self.get(root, "", "distortion_model")?;
        let model = text(model_node)
            .ok_or_else(|| self.error(model_node, "distortion_model", "expected a string"))?;
        let (needed, names) = match model {
            "plumb_bob" => (5, "k1 k2 p1 p2 k3"),
            "equidistant" => (4, "k1 k2 k3 k4"),
            "rational_polynomial" => {
                return Err(self.error(
                    model_node,
                    "distortion_model",
                    "rational_polynomial is not implemented; the supported models are \
                     plumb_bob and equidistant",
                ));
            }
            other => {
                return Err(self.error(
                    model_node,
                    "distortion_model",
                    format!(
                        "unknown model `{other}`; the supported models are plumb_bob and \
                         equidistant"
                    ),
                ));
            }
        };
        let (_, _, d) = self.matrix(root, "distortion_coefficients", (Some(1), None))?;
        if d.len() != needed {
            let node = self.get(
                self.get(root, "", "distortion_coefficients")?,
                "distortion_coefficients",
                "data",
            )?;
            return Err(self.error(
                node,
                "distortion_coefficients.data",
                format!(
                    "{model} needs {needed} coefficients ({names}), got {}",
                    d.len()
                ),
            ));
        }
        Ok(match model {
            "plumb_bob" => LensModel::PlumbBob([d[0], d[1], d[2], d[3], d[4]]),
            _ => LensModel::Equidistant([d[0], d[1], d[2], d[3]]),
        })
    }
}

/// The string of a scalar node.
fn text<'n>(node: &'n MarkedYaml<'_>) -> Option<&'n str> {
    match &node.data {
        YamlData::Value(YamlScalar::String(s)) => Some(s.as_ref()),
        YamlData::Representation(s, _, _) => Some(s.as_ref()),
        _ => None,
    }
}

impl CameraInfo {
    /// Reads a camera_info YAML file.
    ///
    /// # Errors
    /// [`CameraError::Io`] if the file cannot be read; [`CameraError::TooLarge`] past
    /// [`MAX_CAMERA_INFO_BYTES`]; those of [`CameraInfo::parse`].
    pub fn from_file(path: impl AsRef<Path>) -> Result<Self, CameraError> {
        let path = path.as_ref();
        let io = |source| CameraError::Io {
            path: path.to_path_buf(),
            source,
        };
        let file = std::fs::File::open(path).map_err(io)?;
        let mut bytes = Vec::new();
        file.take(MAX_CAMERA_INFO_BYTES + 1)
            .read_to_end(&mut bytes)
            .map_err(io)?;
        if bytes.len() as u64 > MAX_CAMERA_INFO_BYTES {
            // A device or a pipe has no size to report: only that it gave too much.
            let size = std::fs::metadata(path)
                .ok()
                .filter(std::fs::Metadata::is_file)
                .map(|m| m.len().max(bytes.len() as u64));
            return Err(CameraError::TooLarge {
                path: path.to_path_buf(),
                size,
                limit: MAX_CAMERA_INFO_BYTES,
            });
        }
        let text = String::from_utf8(bytes)
            .map_err(|e| io(std::io::Error::new(std::io::ErrorKind::InvalidData, e)))?;
        Self::parse(&text, path)
    }

    /// Parses the text of a camera_info YAML file; `path` only names it in error messages.
    ///
    /// # Errors
    /// [`CameraError::TooLarge`] past [`MAX_CAMERA_INFO_BYTES`]; [`CameraError::Syntax`] if the
    /// text is not YAML; [`CameraError::Calibration`] (with the line and the key) for a
    /// missing key, a matrix of the wrong size, a camera matrix with skew or a non-positive
    /// focal length, an unknown or unimplemented distortion model, or the wrong number of
    /// coefficients.
    pub fn parse(text: &str, path: impl AsRef<Path>) -> Result<Self, CameraError> {
        let path = path.as_ref();
        if text.len() as u64 > MAX_CAMERA_INFO_BYTES {
            return Err(CameraError::TooLarge {
                path: PathBuf::from(path),
                size: Some(text.len() as u64),
                limit: MAX_CAMERA_INFO_BYTES,
            });
        }
        let documents = MarkedYaml::load_from_str(text).map_err(|e| CameraError::Syntax {
            path: path.to_path_buf(),
            line: e.marker().line(),
            column: e.marker().col() + 1,
            message: e.info().to_string(),
        })?;
        let source = Source { path };
        let Some(root) = documents.first() else {
            return Err(CameraError::Calibration {
                path: path.to_path_buf(),
                line: 1,
                key: "(document)".to_string(),
                message: "the file is empty".to_string(),
            });
        };
        let width_node = source.get(root, "", "image_width")?;
        let height_node = source.get(root, "", "image_height")?;
        let image_size = (
            source.count(width_node, "image_width")?,
            source.count(height_node, "image_height")?,
        );
        let intrinsics = source.intrinsics(root)?;
        let lens = source.lens(root)?;
        Ok(CameraInfo {
            intrinsics,
            image_size,
            lens,
        })
    }

    /// The calibrated camera of this calibration, in the scalar type `T`.
    ///
    /// # Errors
    /// Those of [`LensModel::lens`] and [`CalibratedCamera::new`].
    pub fn camera<T: Scalar>(&self) -> Result<CalibratedCamera<T>, CameraError> {
        let (u0, v0) = self.intrinsics.principal_point();
        let intrinsics = Intrinsics::new(
            T::of(self.intrinsics.fx()),
            T::of(self.intrinsics.fy()),
            T::of(u0),
            T::of(v0),
        )?;
        let size = (
            T::of(f64::from(self.image_size.0)),
            T::of(f64::from(self.image_size.1)),
        );
        CalibratedCamera::new(intrinsics, self.lens.lens()?, Some(size))
    }
}
