//! The `[camera]` table of a setup or a scenario: the ideal pinhole camera of focal length
//! `f`, or a calibrated camera (intrinsics, lens distortion, image size) given inline or by a
//! ROS camera_info YAML file (math §14).

use crate::ranges;
use crate::toml_values::Exactly;
use crate::{RegistryError, Table};
use serde::Deserialize;
use std::path::Path;
use std::sync::Arc;
use toml::Spanned;
use vislink_camera::{CalibratedCamera, CameraInfo, Intrinsics, LensModel};
use vislink_core::{Camera, ImageView};

/// Which keys describe the ideal camera in this kind of file.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum IdealKeys {
    /// A replay setup: `f`, optional `principal_point = [u0, v0]` and
    /// `image_size = [width, height]`.
    Setup,
    /// A scenario: `f`, `width` and `height`, the principal point at the image's centre.
    Scenario,
}

/// The camera a `[camera]` table describes.
#[derive(Debug, Clone)]
pub struct CameraModel {
    /// The ideal camera the feature states are written in. For a calibrated camera it is
    /// [`CalibratedCamera::feature_camera`]: focal length `fx`, states relative to the
    /// principal point, no image size (the view is the calibrated camera's).
    pub camera: Camera,
    /// The calibrated camera, when the table gives one.
    pub calibrated: Option<Arc<CalibratedCamera>>,
    /// `readout`: the rolling shutter's readout time, top row to bottom, s (0: a global
    /// shutter). The observation at raw row `v` of an image of time `t` is exposed at
    /// `t + (v/height − 1/2) · readout`.
    pub readout: f64,
    /// `time_offset`: the images' clock against the inputs', s: an image stamped `t` was
    /// taken at `t + time_offset` on the inputs' clock.
    pub time_offset: f64,
}

impl CameraModel {
    /// The ideal camera alone.
    pub fn ideal(camera: Camera) -> Self {
        CameraModel {
            camera,
            calibrated: None,
            readout: 0.0,
            time_offset: 0.0,
        }
    }

    /// A calibrated camera, with its feature camera.
    ///
    /// # Errors
    /// That of [`CalibratedCamera::feature_camera`].
    pub fn calibrated(calibrated: CalibratedCamera) -> Result<Self, vislink_camera::CameraError> {
        Ok(CameraModel {
            camera: calibrated.feature_camera()?,
            calibrated: Some(Arc::new(calibrated)),
            readout: 0.0,
            time_offset: 0.0,
        })
    }

    /// The image view that point features take from this camera (the calibrated camera's
    /// lens and raw image), or `None` for the ideal camera, whose rectangle they test
    /// themselves.
    pub fn view(&self) -> Option<Arc<dyn ImageView>> {
        self.calibrated
            .as_ref()
            .map(|c| Arc::clone(c) as Arc<dyn ImageView>)
    }

    /// The raw image size `(width, height)`, pixels, if known: the calibrated camera's, or
    /// the ideal camera's.
    pub fn image_size(&self) -> Option<(f64, f64)> {
        match &self.calibrated {
            Some(c) => c.image_size(),
            None => self.camera.image_size(),
        }
    }
}

/// Every key a `[camera]` table may hold; which ones go together is checked after.
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct Keys {
    f: Option<Spanned<f64>>,
    principal_point: Option<Spanned<Exactly<2>>>,
    image_size: Option<Spanned<Exactly<2>>>,
    fx: Option<Spanned<f64>>,
    fy: Option<Spanned<f64>>,
    u0: Option<Spanned<f64>>,
    v0: Option<Spanned<f64>>,
    model: Option<Spanned<String>>,
    d: Option<Spanned<Vec<f64>>>,
    width: Option<Spanned<f64>>,
    height: Option<Spanned<f64>>,
    calibration: Option<Spanned<String>>,
    readout: Option<Spanned<f64>>,
    time_offset: Option<Spanned<f64>>,
}

impl Keys {
    /// Where the value of `key` starts in the file (the table's keys are all known here).
    fn offset(&self, key: &str) -> Option<usize> {
        let start = |s: Option<std::ops::Range<usize>>| s.map(|r| r.start);
        start(match key {
            "f" => self.f.as_ref().map(Spanned::span),
            "principal_point" => self.principal_point.as_ref().map(Spanned::span),
            "image_size" => self.image_size.as_ref().map(Spanned::span),
            "fx" => self.fx.as_ref().map(Spanned::span),
            "fy" => self.fy.as_ref().map(Spanned::span),
            "u0" => self.u0.as_ref().map(Spanned::span),
            "v0" => self.v0.as_ref().map(Spanned::span),
            "model" => self.model.as_ref().map(Spanned::span),
            "d" => self.d.as_ref().map(Spanned::span),
            "width" => self.width.as_ref().map(Spanned::span),
            "height" => self.height.as_ref().map(Spanned::span),
            "calibration" => self.calibration.as_ref().map(Spanned::span),
            "readout" => self.readout.as_ref().map(Spanned::span),
            "time_offset" => self.time_offset.as_ref().map(Spanned::span),
            _ => None,
        })
    }
}

/// The value of an optional spanned key.
fn value<T: Clone>(v: &Option<Spanned<T>>) -> Option<T> {
    v.as_ref().map(|v| v.get_ref().clone())
}

/// Reads the `[camera]` table `table` of a file of kind `ideal`. A relative `calibration`
/// path is relative to `base` (the directory of the file; `None` for a bundled file, which
/// cannot name one).
///
/// The table holds one of:
/// - `f` (and the ideal keys of [`IdealKeys`]): the ideal pinhole camera of the paper;
/// - `fx, fy, u0, v0`, optional `model` (`"none"`, `"plumb_bob"` with
///   `d = [k1, k2, p1, p2, k3]`, `"equidistant"` with `d = [k1, k2, k3, k4]`) and `width,
///   height` (required in a scenario): a calibrated camera;
/// - `calibration = "camera.yaml"` alone: the calibrated camera of a ROS camera_info file;
///
/// and, in a setup, with any of them: `readout` (s, a rolling shutter's readout time top row
/// to bottom, finite, 0 to 1, default 0; it needs the image's height) and `time_offset` (s,
/// the images' clock against the inputs': an image stamped `t` was taken at
/// `t + time_offset` on the inputs' clock; finite, at most 60 in magnitude, default 0).
///
/// # Errors
/// [`RegistryError::Located`] at the key: a wrong type, an unknown key, keys of two kinds of
/// camera mixed, a missing key, a value out of range, the wrong number of coefficients, an
/// unknown model, a calibration file that cannot be read or is invalid (its own file, line
/// and key in the message).
pub fn read_camera(
    table: &Table<'_>,
    ideal: IdealKeys,
    base: Option<&Path>,
) -> Result<CameraModel, RegistryError> {
    let keys: Keys = table.deserialize()?;
    // A problem with a given key is placed at its value; a missing key at the header.
    let at = |key: &str, message: String| match keys.offset(key) {
        Some(offset) => table.error_at_value(key, offset, &message),
        None => table.missing_because(key, &message),
    };
    let model = camera_of(&keys, table, ideal, base, &at)?;
    with_timing(&keys, ideal, model, &at)
}

/// The rolling shutter's readout and the images' time offset of the keys, checked, on
/// `model`: readout in `[0, 1]` s and only with an image height, the offset finite and at
/// most 60 s in magnitude; neither in a scenario (the simulator's images are exposed at
/// once, on the inputs' clock).
fn with_timing(
    keys: &Keys,
    ideal: IdealKeys,
    mut model: CameraModel,
    at: &impl Fn(&str, String) -> RegistryError,
) -> Result<CameraModel, RegistryError> {
    for (key, given) in [
        ("readout", &keys.readout),
        ("time_offset", &keys.time_offset),
    ] {
        if given.is_some() && ideal == IdealKeys::Scenario {
            return Err(at(
                key,
                format!(
                    "`{key}` is a replay setup's key: a scenario's images are exposed at once, \
                     on the inputs' clock"
                ),
            ));
        }
    }
    if let Some(r) = value(&keys.readout) {
        if !(r.is_finite() && (0.0..=1.0).contains(&r)) {
            return Err(at(
                "readout",
                format!(
                    "the readout time must be finite, 0 to 1 s, found {}",
                    vislink_core::text::ShortNumber(r)
                ),
            ));
        }
        if r > 0.0 && model.image_size().is_none() {
            return Err(at(
                "readout",
                "a rolling shutter's readout needs the image's height, which gives each \
                 row's instant: add `image_size = [width, height]` (the ideal camera) or \
                 `width, height` (a calibrated camera)"
                    .to_string(),
            ));
        }
        model.readout = r;
    }
    if let Some(dt) = value(&keys.time_offset) {
        if !(dt.is_finite() && dt.abs() <= 60.0) {
            return Err(at(
                "time_offset",
                format!(
                    "the time offset must be finite, at most 60 s in magnitude, found {}",
                    vislink_core::text::ShortNumber(dt)
                ),
            ));
        }
        model.time_offset = dt;
    }
    Ok(model)
}

/// The camera of the keys, without its timing ([`read_camera`]).
fn camera_of(
    keys: &Keys,
    table: &Table<'_>,
    ideal: IdealKeys,
    base: Option<&Path>,
    at: &impl Fn(&str, String) -> RegistryError,
) -> Result<CameraModel, RegistryError> {
    let given = |names: &[(&'static str, bool)]| -> Vec<&'static str> {
        names
            .iter()
            .filter(|(_, present)| *present)
            .map(|(n, _)| *n)
            .collect()
    };
    let ideal_keys = given(&[
        ("f", keys.f.is_some()),
        ("principal_point", keys.principal_point.is_some()),
        ("image_size", keys.image_size.is_some()),
    ]);
    let calibrated_keys = given(&[
        ("fx", keys.fx.is_some()),
        ("fy", keys.fy.is_some()),
        ("u0", keys.u0.is_some()),
        ("v0", keys.v0.is_some()),
        ("model", keys.model.is_some()),
        ("d", keys.d.is_some()),
    ]);
    let size_keys = given(&[
        ("width", keys.width.is_some()),
        ("height", keys.height.is_some()),
    ]);

    if let Some(file) = &keys.calibration {
        if let Some(other) = ideal_keys
            .iter()
            .chain(&calibrated_keys)
            .chain(&size_keys)
            .next()
        {
            return Err(at(
                other,
                format!(
                    "`{other}` cannot be given with `calibration`: the calibration file gives \
                     the whole camera; remove one of them"
                ),
            ));
        }
        return from_file(file.get_ref(), base).map_err(|m| at("calibration", m));
    }

    if !calibrated_keys.is_empty() {
        if let Some(other) = ideal_keys.first() {
            return Err(at(
                other,
                format!(
                    "`{other}` belongs to the ideal camera; a calibrated camera (`{}`) takes \
                     `fx, fy, u0, v0`, `model`, `d`, `width, height`",
                    calibrated_keys[0]
                ),
            ));
        }
        return inline(keys, ideal, at);
    }

    ideal_camera(keys, table, ideal, &ideal_keys, &size_keys, at)
}

/// The ideal camera of the keys `f` and, in a setup, `principal_point` and `image_size`
/// (the principal point defaults to the image's centre when only the size is given), or in
/// a scenario `width` and `height` (the principal point at the image's centre).
fn ideal_camera(
    keys: &Keys,
    table: &Table<'_>,
    ideal: IdealKeys,
    ideal_keys: &[&str],
    size_keys: &[&str],
    at: &impl Fn(&str, String) -> RegistryError,
) -> Result<CameraModel, RegistryError> {
    let Some(f) = value(&keys.f) else {
        return Err(table.missing_because(
            "f",
            "missing field `f` (the ideal camera), or `fx, fy, u0, v0` (a calibrated \
             camera), or `calibration` (a ROS camera_info file)",
        ));
    };
    let f = ranges::focal_length(f).map_err(|m| at("f", m))?;
    let located = |key: &'static str| move |e: vislink_core::CoreError| at(key, e.to_string());
    let camera = Camera::new(f).map_err(located("f"))?;
    let (principal_point, image_size) = match ideal {
        IdealKeys::Setup => {
            if let Some(key) = size_keys.first() {
                return Err(at(
                    key,
                    format!(
                        "`{key}` is a calibrated camera's key; the ideal camera's image is \
                         `image_size = [width, height]`"
                    ),
                ));
            }
            let principal_point = value(&keys.principal_point).map(|Exactly(p)| p);
            for c in principal_point.iter().flatten() {
                ranges::principal_point(*c).map_err(|m| at("principal_point", m))?;
            }
            let size = value(&keys.image_size).map(|Exactly(s)| s);
            for v in size.iter().flatten() {
                ranges::image_dimension(*v).map_err(|m| at("image_size", m))?;
            }
            let centre = size.map(|[w, h]| [w / 2.0, h / 2.0]);
            let key = if principal_point.is_some() {
                "principal_point"
            } else {
                "image_size"
            };
            (principal_point.or(centre).map(|p| (key, p)), size)
        }
        IdealKeys::Scenario => {
            if let Some(key) = ideal_keys.iter().find(|k| **k != "f") {
                return Err(at(
                    key,
                    format!(
                        "`{key}` is not a scenario's key: the ideal camera takes `f`, `width` \
                         and `height` (the principal point at the image's centre)"
                    ),
                ));
            }
            let (w, h) = size(keys, at)?;
            (Some(("width", [w / 2.0, h / 2.0])), Some([w, h]))
        }
    };
    let camera = match principal_point {
        Some((key, [u0, v0])) => camera.with_principal_point(u0, v0).map_err(located(key))?,
        None => camera,
    };
    let size_key = if ideal == IdealKeys::Setup {
        "image_size"
    } else {
        "width"
    };
    let camera = match image_size {
        Some([w, h]) => camera.with_image_size(w, h).map_err(located(size_key))?,
        None => camera,
    };
    Ok(CameraModel::ideal(camera))
}

/// `width` and `height`, both required.
fn size(
    keys: &Keys,
    at: &impl Fn(&str, String) -> RegistryError,
) -> Result<(f64, f64), RegistryError> {
    let mut out = [0.0; 2];
    for (slot, (key, given)) in out.iter_mut().zip([
        ("width", value(&keys.width)),
        ("height", value(&keys.height)),
    ]) {
        let value = given.ok_or_else(|| {
            at(
                key,
                format!("missing field `{key}` (the image size, pixels)"),
            )
        })?;
        *slot = ranges::image_dimension(value).map_err(|m| at(key, m))?;
    }
    Ok((out[0], out[1]))
}

/// The calibrated camera of the inline keys.
fn inline(
    keys: &Keys,
    ideal: IdealKeys,
    at: &impl Fn(&str, String) -> RegistryError,
) -> Result<CameraModel, RegistryError> {
    let mut values = [0.0; 4];
    for (slot, (key, given)) in values.iter_mut().zip([
        ("fx", value(&keys.fx)),
        ("fy", value(&keys.fy)),
        ("u0", value(&keys.u0)),
        ("v0", value(&keys.v0)),
    ]) {
        let value = given.ok_or_else(|| {
            at(
                key,
                format!("missing field `{key}`: a calibrated camera takes all of fx, fy, u0, v0"),
            )
        })?;
        *slot = if key.starts_with('f') {
            ranges::focal_length(value)
        } else {
            ranges::principal_point(value)
        }
        .map_err(|m| at(key, m))?;
    }
    let [fx, fy, u0, v0] = values;
    let (model, d) = (value(&keys.model), value(&keys.d));
    let lens = lens_model(model.as_deref(), d.as_deref()).map_err(|(key, m)| at(key, m))?;
    let image_size = match (ideal, keys.width.is_some() || keys.height.is_some()) {
        (IdealKeys::Scenario, _) | (IdealKeys::Setup, true) => Some(size(keys, at)?),
        (IdealKeys::Setup, false) => None,
    };
    let camera_error =
        |key: &'static str| move |e: vislink_camera::CameraError| at(key, e.to_string());
    let intrinsics = Intrinsics::new(fx, fy, u0, v0).map_err(camera_error("fx"))?;
    let lens = lens.lens().map_err(camera_error("d"))?;
    let calibrated =
        CalibratedCamera::new(intrinsics, lens, image_size).map_err(camera_error("d"))?;
    CameraModel::calibrated(calibrated).map_err(camera_error("fx"))
}

/// The lens of `model` and its coefficients `d`; an error names the key.
fn lens_model(model: Option<&str>, d: Option<&[f64]>) -> Result<LensModel, (&'static str, String)> {
    let model = model.unwrap_or("none");
    let expected = match model {
        "none" => 0,
        "plumb_bob" => 5,
        "equidistant" => 4,
        other => {
            return Err((
                "model",
                format!(
                    "unknown lens model `{}`; known: none, plumb_bob (d = [k1, k2, p1, p2, \
                     k3]), equidistant (d = [k1, k2, k3, k4])",
                    vislink_core::text::quote(other)
                ),
            ));
        }
    };
    let d = match (d, expected) {
        (None, 0) => &[][..],
        (None, n) => {
            return Err((
                "d",
                format!("missing field `d`: the `{model}` model takes {n} coefficients"),
            ));
        }
        (Some(d), 0) => {
            return Err((
                "d",
                format!(
                    "`d` holds {} coefficients, but the model is `none` (no distortion): set \
                     `model = \"plumb_bob\"` or `\"equidistant\"`, or remove `d`",
                    d.len()
                ),
            ));
        }
        (Some(d), n) if d.len() != n => {
            return Err((
                "d",
                format!(
                    "the `{model}` model takes {n} coefficients ({}), found {}",
                    if n == 5 {
                        "k1, k2, p1, p2, k3"
                    } else {
                        "k1, k2, k3, k4"
                    },
                    d.len()
                ),
            ));
        }
        (Some(d), _) => d,
    };
    if let Some(bad) = d.iter().find(|c| !c.is_finite() || c.abs() > 1e6) {
        return Err((
            "d",
            format!(
                "a distortion coefficient must be finite and at most 1e6, found {}",
                vislink_core::text::ShortNumber(*bad)
            ),
        ));
    }
    Ok(match expected {
        0 => LensModel::None,
        5 => LensModel::PlumbBob([d[0], d[1], d[2], d[3], d[4]]),
        _ => LensModel::Equidistant([d[0], d[1], d[2], d[3]]),
    })
}

/// The calibrated camera of the camera_info file `file` (relative to `base`).
fn from_file(file: &str, base: Option<&Path>) -> Result<CameraModel, String> {
    let path = Path::new(file);
    let path = match base {
        _ if path.is_absolute() => path.to_path_buf(),
        Some(base) => base.join(path),
        None => {
            return Err(format!(
                "a bundled file cannot name a calibration file (`{}`); write the setup or \
                 scenario to a file next to it",
                vislink_core::text::quote(file)
            ));
        }
    };
    let info = CameraInfo::from_file(&path).map_err(|e| e.to_string())?;
    let camera = info
        .camera()
        .map_err(|e| format!("{}: {e}", path.display()))?;
    CameraModel::calibrated(camera).map_err(|e| format!("{}: {e}", path.display()))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::Source;
    use toml::de::DeTable;

    fn read(text: &str, ideal: IdealKeys) -> Result<CameraModel, RegistryError> {
        let source = Source::new(text, "t.toml");
        let document = DeTable::parse(text).unwrap().into_inner();
        let table = Table::in_document(source, &document, "camera")?;
        read_camera(&table, ideal, None)
    }

    #[test]
    fn the_readout_and_the_time_offset_belong_to_a_setup() {
        let setup =
            "[camera]\nf = 500\nimage_size = [640, 480]\nreadout = 0.02\ntime_offset = -0.1\n";
        let model = read(setup, IdealKeys::Setup).unwrap();
        assert_eq!((model.readout, model.time_offset), (0.02, -0.1));
        let scenario = "[camera]\nf = 500\nwidth = 640\nheight = 480\nreadout = 0.02\n";
        let e = read(scenario, IdealKeys::Scenario).unwrap_err().to_string();
        assert!(
            e.contains("t.toml:5:") && e.contains("replay setup's key"),
            "{e}"
        );
        let inline = "[camera]\nfx = 500\nfy = 500\nu0 = 320\nv0 = 240\nreadout = 0.02\n";
        let e = read(inline, IdealKeys::Setup).unwrap_err().to_string();
        assert!(e.contains("readout") && e.contains("height"), "{e}");
        let sized = format!("{inline}width = 640\nheight = 480\n");
        assert_eq!(read(&sized, IdealKeys::Setup).unwrap().readout, 0.02);
    }
}
