//! SETUP.toml: the robot, the camera and the estimator of a replay.

use super::ReplayError;
use super::robot::{self, ReplayRobot};
use crate::noise::{Noise, RawNoise};
use crate::rules;
use crate::toml_text::{self, line_column};
use crate::toml_values::Exactly;
use serde::Deserialize;
use std::ops::Range;
use std::path::Path;
use toml::Spanned;
use toml::de::{DeTable, ValueDeserializer};
use vislink_core::text::{Short, bounded};
use vislink_core::{Camera, TwistMode};

/// A problem in a setup, before it is placed in its file: a message, the byte span it is
/// about (toml's spans) and, where known, the key.
#[derive(Debug)]
pub(crate) struct SetupProblem {
    span: Option<Range<usize>>,
    key: Option<String>,
    message: String,
}

impl SetupProblem {
    /// A problem with no span of its own.
    pub(crate) fn message(message: String) -> Self {
        SetupProblem {
            span: None,
            key: None,
            message,
        }
    }

    pub(crate) fn at(key: String, span: Range<usize>, message: String) -> Self {
        SetupProblem {
            span: Some(span),
            key: Some(key),
            message,
        }
    }

    /// Places the problem in `file` whose text is `text`: line and column (1-based, in
    /// characters) of the span's start, and the key it is about if none was given
    /// ([`toml_text::key_for`]).
    pub(crate) fn into_error(self, file: &str, text: &str) -> ReplayError {
        let start = self.span.as_ref().map_or(0, |s| s.start);
        let (line, column) = line_column(text, start);
        let key = self.key.or_else(|| {
            self.span
                .and_then(|span| toml_text::key_for(text, span, &self.message))
        });
        ReplayError::Setup {
            file: file.into(),
            line,
            column,
            key: key.unwrap_or_else(|| "(top level)".into()),
            message: bounded(&self.message, toml_text::MESSAGE_CHARS),
        }
    }
}

impl From<toml::de::Error> for SetupProblem {
    fn from(e: toml::de::Error) -> Self {
        SetupProblem {
            span: e.span(),
            key: None,
            message: e.message().trim_end().to_string(),
        }
    }
}

/// A finite `f64` at `table.key`, or a problem at its span.
pub(crate) fn check_finite_key(
    table: &str,
    key: &str,
    value: &Spanned<f64>,
) -> Result<(), SetupProblem> {
    if value.get_ref().is_finite() {
        Ok(())
    } else {
        Err(SetupProblem::at(
            format!("{table}.{key}"),
            value.span(),
            format!("{} is not finite", Short(*value.get_ref())),
        ))
    }
}

/// `value` at `key` checked by one of the shared [`rules`], its message placed at the value.
pub(crate) fn rule(
    key: &str,
    value: &Spanned<f64>,
    check: fn(f64) -> Result<f64, String>,
) -> Result<f64, SetupProblem> {
    check(*value.get_ref()).map_err(|m| SetupProblem::at(key.into(), value.span(), m))
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct SetupFile {
    robot: RobotHead,
    camera: CameraSection,
    #[serde(default)]
    estimator: EstimatorSection,
    noise: Option<NoiseSection>,
}

/// The `[noise]` table with the keys' spans (the values are validated by
/// [`RawNoise::validate`], shared with scenario files). `seed` and `depth_guess` are read
/// only to be refused: a replay adds no noise, and its first row holds the depth guess.
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct NoiseSection {
    features_px: Spanned<f64>,
    inputs_rel: Option<Spanned<f64>>,
    depth_rel: Option<Spanned<f64>>,
    seed: Option<Spanned<serde::de::IgnoredAny>>,
    depth_guess: Option<Spanned<serde::de::IgnoredAny>>,
    false_alarm: Option<Spanned<f64>>,
}

impl NoiseSection {
    /// Validates the table; a problem names `noise.<key>` at its value.
    fn validate(&self) -> Result<Noise, SetupProblem> {
        if let Some(seed) = &self.seed {
            return Err(SetupProblem::at(
                "noise.seed".into(),
                seed.span(),
                "`seed` means nothing in a replay: no noise is added to logged data (it seeds \
                 a simulation's noise generator); remove it"
                    .into(),
            ));
        }
        if let Some(guess) = &self.depth_guess {
            return Err(SetupProblem::at(
                "noise.depth_guess".into(),
                guess.span(),
                "`depth_guess` means nothing in a replay: the first row's Z<i> are the depth \
                 guess (give their uncertainty with `depth_rel`); remove it"
                    .into(),
            ));
        }
        let raw = RawNoise {
            depth_guess: None,
            features_px: *self.features_px.get_ref(),
            inputs_rel: self.inputs_rel.as_ref().map_or(0.0, |v| *v.get_ref()),
            depth_rel: self.depth_rel.as_ref().map(|v| *v.get_ref()),
            seed: None,
            false_alarm: self.false_alarm.as_ref().map(|v| *v.get_ref()),
        };
        raw.validate().map_err(|p| {
            let span = match p.key {
                "inputs_rel" => self.inputs_rel.as_ref().map(Spanned::span),
                "depth_rel" => self.depth_rel.as_ref().map(Spanned::span),
                "false_alarm" => self.false_alarm.as_ref().map(Spanned::span),
                _ => None,
            }
            .unwrap_or_else(|| self.features_px.span());
            SetupProblem::at(format!("noise.{}", p.key), span, p.message)
        })
    }
}

/// The `[robot]` table as far as the dispatch needs it: its `kind`. The kind's own struct
/// then reads the whole table with `deny_unknown_fields`.
#[derive(Deserialize)]
struct RobotHead {
    kind: Spanned<String>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct CameraSection {
    f: Spanned<f64>,
    principal_point: Option<Spanned<Exactly<2>>>,
    image_size: Option<Spanned<Exactly<2>>>,
}

#[derive(Deserialize, Default)]
#[serde(deny_unknown_fields)]
struct EstimatorSection {
    scheme: Option<Spanned<String>>,
    substeps: Option<Spanned<i64>>,
    twist: Option<TwistSetting>,
}

#[derive(Deserialize, Clone, Copy)]
#[serde(rename_all = "lowercase")]
enum TwistSetting {
    Constant,
    Varying,
}

/// Where a setting came from, for messages.
#[derive(Debug, Clone, PartialEq)]
pub(crate) enum Origin {
    /// A key of the setup file: its line and column.
    Setup { line: usize, column: usize },
    /// Its default.
    Default,
}

/// A parsed, validated SETUP.toml:
///
/// ```toml
/// [robot]
/// kind = "superscout"   # or "camera" (a free-flying camera: no other key)
/// dx = 0.1              # m, base point M to pan centre P (superscout only)
/// cx = 0.05             # m, camera centre in the pan frame, along the camera heading
/// cy = 0.02             # m, idem, to the left
/// height = 0.5          # m, optional (default 0; it does not enter the features' motion)
///
/// [camera]
/// f = 800.0                       # focal length, px
/// principal_point = [320.0, 240.0]  # optional, raw px (the log's X, Y are relative to it)
/// image_size = [640.0, 480.0]       # optional, px
///
/// [estimator]
/// scheme = "rk4"        # any name of vislink_sim::schemes::NAMES (or --scheme)
/// substeps = 10         # N sub-steps per log row (or --substeps), 1..=10000; default 10
/// twist = "varying"     # or "constant"; default "varying"
///
/// [noise]               # optional; required by the filter schemes `ekf`, `ekf:<scheme>`
/// features_px = 0.5     # image noise of every logged X, Y, px (> 0, at most 1e4)
/// inputs_rel = 0.02     # odometry noise, relative to |q_dot_i| (0..=10); default 0
/// depth_rel = 0.5       # optional: the first row's depths are uncertain by this fraction
///                       # (0 < depth_rel <= 10); absent: they are known exactly
/// false_alarm = 1e-6    # optional: the fault gate's false-alarm probability per point and
///                       # image, in (0, 1); default 1e-6 (gate d² = 27.6)
/// ```
///
/// `[noise]` is the table of scenario files ([`crate::noise`]) except `seed`, which is
/// refused: a replay adds no noise to logged data. The plain schemes accept the table and
/// ignore it. Unknown keys are refused; every error names the file, the key and its line
/// and column.
#[derive(Debug, Clone)]
pub struct ReplaySetup {
    /// The setup's file name, for messages.
    pub file: String,
    /// The robot.
    pub robot: ReplayRobot,
    /// The camera. Only its focal length enters the reconstruction; the principal point and
    /// image size are recorded for the user (the log's `X`, `Y` are relative to the
    /// principal point).
    pub camera: Camera,
    /// The scheme's name, if the setup gives one (`--scheme` may override it or supply it).
    pub scheme: Option<String>,
    pub(crate) scheme_origin: Origin,
    /// Sub-steps per log row `N` (default 10, the paper's).
    pub substeps: usize,
    /// Twist held per row or re-evaluated per sub-step (default: re-evaluated).
    pub twist_mode: TwistMode,
    /// The `[noise]` table, if any (its `seed` is always 0: a replay adds no noise). The
    /// filter schemes need it; the plain schemes ignore it.
    pub noise: Option<Noise>,
}

impl ReplaySetup {
    /// Reads and validates the setup file at `path`.
    ///
    /// # Errors
    /// [`ReplayError::File`] if it cannot be read or is larger than
    /// [`rules::MAX_TOML_BYTES`], [`ReplayError::Setup`] if it is invalid.
    pub fn from_file(path: &Path) -> Result<Self, ReplayError> {
        let text = vislink_io::read_text(path, "setup file", rules::MAX_TOML_BYTES)?;
        Self::from_toml_str(&text, &path.display().to_string())
    }

    /// Parses and validates the setup `text`, naming it `file` in messages.
    ///
    /// # Errors
    /// [`ReplayError::Setup`] with the file, key, line and column.
    pub fn from_toml_str(text: &str, file: &str) -> Result<Self, ReplayError> {
        Self::parse(text, file).map_err(|p| p.into_error(file, text))
    }

    fn parse(text: &str, file: &str) -> Result<Self, SetupProblem> {
        let setup: SetupFile = toml::from_str(text)?;
        let kind_name = setup.robot.kind.get_ref().as_str();
        let Some(kind) = robot::kind(kind_name) else {
            return Err(SetupProblem::at(
                "robot.kind".into(),
                setup.robot.kind.span(),
                format!(
                    "unknown robot kind `{kind_name}`; known kinds: {}",
                    robot::kind_names()
                ),
            ));
        };
        let document = DeTable::parse(text)?.into_inner();
        let (_, table) = document
            .into_iter()
            .find(|(k, _)| k.get_ref() == "robot")
            .ok_or_else(|| SetupProblem::message("missing table [robot]".into()))?;
        let robot = (kind.build)(ValueDeserializer::from(table))?;

        let c = &setup.camera;
        let f = rule("camera.f", &c.f, rules::focal_length)?;
        let mut camera = Camera::new(f)
            .map_err(|e| SetupProblem::at("camera.f".into(), c.f.span(), e.to_string()))?;
        if let Some(pp) = &c.principal_point {
            let [u0, v0] = pp.get_ref().0;
            for c in [u0, v0] {
                rules::principal_point(c)
                    .map_err(|m| SetupProblem::at("camera.principal_point".into(), pp.span(), m))?;
            }
            camera = camera.with_principal_point(u0, v0).map_err(|e| {
                SetupProblem::at("camera.principal_point".into(), pp.span(), e.to_string())
            })?;
        }
        if let Some(size) = &c.image_size {
            let [w, h] = size.get_ref().0;
            for v in [w, h] {
                rules::image_dimension(v)
                    .map_err(|m| SetupProblem::at("camera.image_size".into(), size.span(), m))?;
            }
            camera = camera.with_image_size(w, h).map_err(|e| {
                SetupProblem::at("camera.image_size".into(), size.span(), e.to_string())
            })?;
        }

        let e = &setup.estimator;
        let (scheme, scheme_origin) = match &e.scheme {
            Some(s) => {
                let (line, column) = line_column(text, s.span().start);
                (Some(s.get_ref().clone()), Origin::Setup { line, column })
            }
            None => (None, Origin::Default),
        };
        let substeps = match &e.substeps {
            Some(n) => rules::substeps(*n.get_ref())
                .map_err(|m| SetupProblem::at("estimator.substeps".into(), n.span(), m))?,
            None => 10,
        };
        let twist_mode = match e.twist {
            Some(TwistSetting::Constant) => TwistMode::Constant,
            Some(TwistSetting::Varying) | None => TwistMode::Varying,
        };
        let noise = setup
            .noise
            .as_ref()
            .map(NoiseSection::validate)
            .transpose()?;
        Ok(ReplaySetup {
            file: file.into(),
            robot,
            camera,
            scheme,
            scheme_origin,
            substeps,
            twist_mode,
            noise,
        })
    }
}
