//! SETUP.toml: the robot, the camera, the feature and the estimator of a replay.

use crate::ReplayError;
use crate::pixels::RawImage;
use serde::Deserialize;
use std::path::Path;
use std::sync::Arc;
use toml::Spanned;
use toml::de::DeTable;
use vislink_camera::CalibratedCamera;
use vislink_core::text::ShortNumber;
use vislink_core::{Camera, Feature, ImageView, TwistMode};
use vislink_registry::camera::{CameraModel, IdealKeys, read_camera};
use vislink_registry::config::{checked, line_column};
use vislink_registry::noise::{Noise, RawNoise};
use vislink_registry::precision::Precision;
use vislink_registry::{FeatureContext, Registry, RegistryError, Robot, Source, Table, ranges};
use vislink_stream::{AssociationConfig, CommonMotion};

/// A tools error of the setup as a replay error: one placed at a key of the file is the
/// setup's own kind of error ([`ReplayError::Setup`]).
pub(crate) fn setup_error(e: RegistryError) -> ReplayError {
    match e {
        RegistryError::Located {
            file,
            line: Some(line),
            column: Some(column),
            key,
            message,
        } => ReplayError::Setup {
            file,
            line,
            column,
            key: key.unwrap_or_else(|| "(top level)".into()),
            message,
        },
        other => ReplayError::Tools(other),
    }
}

/// A toml parser's or serde's error of the setup, placed in it (at its start when toml
/// gives no place).
fn toml_error(source: &Source<'_>, e: &toml::de::Error) -> ReplayError {
    setup_error(source.problem(Some(e.span().unwrap_or(0..0)), e.message()))
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct SetupFile {
    robot: KindHead,
    /// Read by [`read_camera`] from the document (its keys depend on the kind of camera).
    #[serde(rename = "camera")]
    _camera: serde::de::IgnoredAny,
    #[serde(default)]
    estimator: EstimatorSection,
    noise: Option<NoiseSection>,
    feature: Option<FeatureHead>,
    association: Option<AssociationSection>,
    /// The topics of a ROS 2 bag, read by vislink-bag (`vislink replay --bag`).
    #[serde(rename = "bag")]
    _bag: Option<serde::de::IgnoredAny>,
    /// `[tracker]`: the image front end's settings, read by `vislink track` (vislink-vision).
    #[serde(rename = "tracker")]
    _tracker: Option<serde::de::IgnoredAny>,
    tracks: Option<TracksSection>,
}

/// `[tracks]`: a stream replay's track lifecycle.
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct TracksSection {
    max_missed: Option<Spanned<i64>>,
    max_missed_s: Option<Spanned<f64>>,
    margin_px: Option<Spanned<f64>>,
}

/// The default `[tracks] max_missed`: images in a row that miss a track before it is
/// retired (the book's "Track lifecycle" gives the measurement behind it).
pub const DEFAULT_MAX_MISSED: usize = 3;
/// The default `[tracks] max_missed_s`, s.
pub const DEFAULT_MAX_MISSED_S: f64 = 0.2;
/// The default `[tracks] margin_px`: how far a reconstructed point not listed by an image
/// may leave it before its track dies, px.
pub const DEFAULT_MARGIN_PX: f64 = 10.0;

/// A stream replay's track lifecycle (`[tracks]`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrackLifecycle {
    /// Images in a row that miss a track before it is retired; `None` (0 in the file):
    /// never by count.
    pub max_missed: Option<usize>,
    /// Seconds of misses before a track is retired; `None` (0 in the file): never by time.
    pub max_missed_s: Option<f64>,
    /// The death test's margin, px.
    pub margin_px: f64,
}

impl Default for TrackLifecycle {
    fn default() -> Self {
        TrackLifecycle {
            max_missed: Some(DEFAULT_MAX_MISSED),
            max_missed_s: Some(DEFAULT_MAX_MISSED_S),
            margin_px: DEFAULT_MARGIN_PX,
        }
    }
}

/// A finite value in `low..=high`.
fn within(low: f64, high: f64) -> impl Fn(f64) -> bool {
    move |v| v.is_finite() && (low..=high).contains(&v)
}

impl TracksSection {
    /// Validates the table; a problem names `tracks.<key>` at its value.
    fn validate(&self, s: &Source<'_>) -> Result<TrackLifecycle, RegistryError> {
        let mut config = TrackLifecycle::default();
        let count = |v| (0..=1_000_000).contains(&v);
        let what = "0 (never) to 1000000 images";
        if let Some(v) = checked(s, "tracks.max_missed", &self.max_missed, count, what)? {
            config.max_missed = (v > 0).then_some(v as usize);
        }
        let what = "0 (never) to 3600 seconds";
        let seconds = within(0.0, 3600.0);
        if let Some(v) = checked(s, "tracks.max_missed_s", &self.max_missed_s, seconds, what)? {
            config.max_missed_s = (v > 0.0).then_some(v);
        }
        let what = "0 to 1e4 pixels";
        if let Some(v) = checked(
            s,
            "tracks.margin_px",
            &self.margin_px,
            within(0.0, 1e4),
            what,
        )? {
            config.margin_px = v;
        }
        Ok(config)
    }
}

/// `[association]`: how a stream replay gives unlabelled detections their labels.
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct AssociationSection {
    gate_px: Option<Spanned<f64>>,
    motion: Option<MotionSetting>,
    hypotheses: Option<Spanned<i64>>,
    gate_probability: Option<Spanned<f64>>,
    drift_px: Option<Spanned<f64>>,
    drift_px_per_s: Option<Spanned<f64>>,
    margin: Option<Spanned<f64>>,
    ambiguity_ratio: Option<Spanned<f64>>,
}

#[derive(Deserialize, Clone, Copy)]
#[serde(rename_all = "lowercase")]
enum MotionSetting {
    None,
    Translation,
    Similarity,
    Homography,
}

impl AssociationSection {
    /// Validates the table; a problem names `association.<key>` at its value.
    fn validate(&self, s: &Source<'_>) -> Result<AssociationConfig, RegistryError> {
        let mut c = AssociationConfig::default();
        let key = |name: &str| format!("association.{name}");
        let what = "the gate is a distance in (0, 1e4] pixels";
        let gate = |v: f64| v.is_finite() && v > 0.0 && v <= 1e4;
        if let Some(v) = checked(s, &key("gate_px"), &self.gate_px, gate, what)? {
            c.gate_px = v;
        }
        if let Some(m) = self.motion {
            c.motion = match m {
                MotionSetting::None => CommonMotion::None,
                MotionSetting::Translation => CommonMotion::Translation,
                MotionSetting::Similarity => CommonMotion::Similarity,
                MotionSetting::Homography => CommonMotion::Homography,
            };
        }
        let what = "1 to 1000000 motion hypotheses";
        let count = |v| (1..=1_000_000).contains(&v);
        if let Some(v) = checked(s, &key("hypotheses"), &self.hypotheses, count, what)? {
            c.hypotheses = v as usize;
        }
        let what = "the probability that a feature's detection falls in its gate is in (0, 1)";
        let p = |v: f64| v > 0.0 && v < 1.0;
        if let Some(v) = checked(s, &key("gate_probability"), &self.gate_probability, p, what)? {
            c.gate_probability = v;
        }
        let prior = [
            (
                &self.drift_px,
                "drift_px",
                1e-3,
                1e5,
                "the drift prior is in [1e-3, 1e5] px",
            ),
            (
                &self.drift_px_per_s,
                "drift_px_per_s",
                0.0,
                1e5,
                "the drift prior's growth is in [0, 1e5] px/s",
            ),
            (
                &self.margin,
                "margin",
                0.0,
                1e6,
                "the margin is in [0, 1e6]",
            ),
            (
                &self.ambiguity_ratio,
                "ambiguity_ratio",
                0.01,
                1.0,
                "the ratio test's ratio is in [0.01, 1] (1: off)",
            ),
        ];
        let slots = [
            &mut c.drift_px,
            &mut c.drift_px_per_s,
            &mut c.margin,
            &mut c.ambiguity_ratio,
        ];
        for ((value, name, low, high, what), slot) in prior.into_iter().zip(slots) {
            if let Some(v) = checked(s, &key(name), value, within(low, high), what)? {
                *slot = v;
            }
        }
        Ok(c)
    }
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
    birth_depth: Option<Spanned<f64>>,
}

impl NoiseSection {
    /// `birth_depth`, validated.
    fn birth_depth(&self, s: &Source<'_>) -> Result<Option<f64>, RegistryError> {
        let depth = |v: f64| v.is_finite() && v > 0.0 && v <= 1e6;
        let what = "a depth in (0, 1e6] metres";
        checked(s, "noise.birth_depth", &self.birth_depth, depth, what)
    }

    /// Validates the table; a problem names `noise.<key>` at its value.
    fn validate(&self, s: &Source<'_>) -> Result<Noise, RegistryError> {
        if let Some(seed) = &self.seed {
            return Err(s.error_at_value(
                "noise.seed",
                seed,
                "`seed` means nothing in a replay: no noise is added to logged data (it seeds \
                 a simulation's noise generator); remove it",
            ));
        }
        if let Some(guess) = &self.depth_guess {
            return Err(s.error_at_value(
                "noise.depth_guess",
                guess,
                "`depth_guess` means nothing in a replay: the first row's Z<i> are the depth \
                 guess (give their uncertainty with `depth_rel`); remove it",
            ));
        }
        let value = |v: &Option<Spanned<f64>>| v.as_ref().map(|v| *v.get_ref());
        let raw = RawNoise {
            depth_guess: None,
            features_px: *self.features_px.get_ref(),
            inputs_rel: value(&self.inputs_rel).unwrap_or(0.0),
            depth_rel: value(&self.depth_rel),
            seed: None,
            false_alarm: value(&self.false_alarm),
        };
        raw.validate().map_err(|p| {
            let spanned = match p.key {
                "inputs_rel" => self.inputs_rel.as_ref(),
                "depth_rel" => self.depth_rel.as_ref(),
                "false_alarm" => self.false_alarm.as_ref(),
                _ => None,
            };
            let spanned = spanned.unwrap_or(&self.features_px);
            s.error_at_value(&format!("noise.{}", p.key), spanned, &p.message)
        })
    }
}

/// The `[robot]` table as far as the registry needs it: its `kind`. The kind's own struct
/// then reads the rest of the table (with `deny_unknown_fields`).
#[derive(Deserialize)]
struct KindHead {
    kind: Spanned<String>,
}

/// The `[feature]` table as far as the registry needs it: its `kind` (default `points`).
/// What the setup's tables built before the rest is validated.
struct Parts {
    robot_kind: String,
    robot: Robot,
    camera: CameraModel,
    feature_kind: String,
}

#[derive(Deserialize)]
struct FeatureHead {
    kind: Option<Spanned<String>>,
}

#[derive(Deserialize, Default)]
#[serde(deny_unknown_fields)]
struct EstimatorSection {
    scheme: Option<Spanned<String>>,
    substeps: Option<Spanned<i64>>,
    twist: Option<TwistSetting>,
    precision: Option<PrecisionSetting>,
    history: Option<Spanned<f64>>,
}

#[derive(Deserialize, Clone, Copy)]
enum PrecisionSetting {
    #[serde(rename = "f64")]
    F64,
    #[serde(rename = "f32")]
    F32,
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
/// kind = "superscout"   # or "camera" (a free-flying camera: no other key), "arm", or a
///                       # registered plug-in with its own keys
/// dx = 0.1              # m, base point M to pan centre P (superscout only)
/// cx = 0.05             # m, camera centre in the pan frame, along the camera heading
/// cy = 0.02             # m, idem, to the left
/// height = 0.5          # m, optional (default 0; it does not enter the features' motion)
///
/// [camera]
/// f = 800.0                       # focal length, px
/// principal_point = [320.0, 240.0]  # optional, raw px (the log's X, Y are relative to it;
///                                   # default: the centre of image_size, else [0, 0])
/// image_size = [640.0, 480.0]       # optional, px
/// # or a calibrated camera (math §14): the log may then give raw pixels u<i>, v<i>
/// # fx = 812.4, fy = 809.1, u0 = 331.7, v0 = 244.2   # px
/// # model = "plumb_bob"      # "none" (default), "plumb_bob" or "equidistant"
/// # d = [-0.28, 0.09, 0.001, -0.0005, -0.01]         # k1 k2 p1 p2 k3 (equidistant: k1..k4)
/// # width = 640, height = 480                         # optional, px
/// # or only: calibration = "camera.yaml"  (a ROS camera_info file, relative to the setup)
/// readout = 0.025       # optional, s: a rolling shutter's readout time, top row to bottom
///                       # (0 to 1, needs the image's height): the observation at raw row v
///                       # of an image of time t is fused at t + (v/height - 1/2) readout;
///                       # default 0 (a global shutter)
/// time_offset = 0.0     # optional, s: the images' clock against the inputs': an image
///                       # stamped t (and its arrival) is at t + time_offset on the inputs'
///                       # clock; default 0
///
/// [feature]             # optional: the logged feature, default `points`
/// kind = "points"       # or "lines", "inverse-depth-points", or a registered plug-in;
///                       # its own keys follow (its log columns are its component names)
///
/// [estimator]
/// scheme = "rk4"        # any registered scheme (or --scheme)
/// substeps = 10         # N sub-steps per log row (or --substeps), 1..=10000; default 10
/// twist = "varying"     # or "constant"; default "varying"
/// precision = "f64"     # or "f32" (the built-in points, robots and plain schemes in
///                       # single precision); default "f64"
/// history = 1.0         # s: how late an image of a stream replay (--tracks with an
///                       # `arrival` column) may come and still be fused; default 1
///
/// [association]         # optional: re-acquisition of a stream replay's unlabelled
///                       # detections (TRACKS.csv rows with an empty id)
/// gate_px = 15.0        # px: a detection is given to a track within this distance of its
///                       # prediction corrected by the common image motion; default 15
/// motion = "homography" # or "similarity", "translation", "none": the common motion;
///                       # default homography
/// hypotheses = 4000     # the most motion hypotheses tried (RANSAC); default 4000
/// gate_probability = 0.999  # with the filter: the gate is the Mahalanobis distance of
///                       # each detection within which a feature falls with this
///                       # probability (chi-square, 2 dof); default 0.999
/// drift_px = 10.0       # the drift prior (plain schemes): a prediction may have drifted
/// drift_px_per_s = 50.0 # by about drift_px + drift_px_per_s * (time since its track was
///                       # last seen), px; defaults 10 and 50
/// margin = 3.0          # a common-motion correction is applied only if it beats no
///                       # correction by this much (negative log-likelihood); default 3
/// ambiguity_ratio = 0.8 # a pair is left unassigned if a rival detection or prediction
///                       # costs less than its cost / ratio; 1 turns it off; default 0.8
///
/// [tracks]              # optional: a stream replay's track lifecycle
/// max_missed = 3        # a track missed by this many images in a row (images that list
///                       # other tracks) is retired; 0: never; default 3
/// max_missed_s = 0.2    # ... or missed for this long, s; 0: never; default 0.2
/// margin_px = 10.0      # a track no image lists dies when its reconstructed point is
///                       # this far out of the image, px; default 10
///
/// [noise]               # optional; required by the filter schemes `ekf`, `ekf:<scheme>`
/// features_px = 0.5     # image noise of every logged X, Y, px (> 0, at most 1e4)
/// inputs_rel = 0.02     # odometry noise, relative to |q_dot_i| (0..=10); default 0
/// depth_rel = 0.5       # optional: the first row's depths are uncertain by this fraction
///                       # (0 < depth_rel <= 10); absent: they are known exactly
/// false_alarm = 1e-6    # optional: the fault gate's false-alarm probability per point and
///                       # image, in (0, 1); default 1e-6 (gate d² = 27.6)
/// birth_depth = 2.0     # optional, stream replays: the depth (m) a track born without one
///                       # starts at, uncertain by depth_rel (needed then); default the
///                       # live tracks' mean depth
/// ```
///
/// `[noise]` is the table of scenario files ([`vislink_registry::noise`]) except `seed`, which
/// is refused: a replay adds no noise to logged data. The plain schemes accept the table and
/// ignore it. Unknown keys are refused; every error names the file, the key and its line
/// and column. Robot kinds, features and schemes are looked up in the setup's
/// [`Registry`] ([`Registry::builtin`] for [`ReplaySetup::from_toml_str`]).
#[derive(Debug, Clone)]
pub struct ReplaySetup {
    /// The setup's file name, for messages.
    pub file: String,
    /// The registry the robot, the feature and the schemes come from.
    pub registry: Registry,
    /// The robot kind's name.
    pub robot_kind: String,
    /// The robot.
    pub robot: Robot,
    /// The camera the feature states are written in. Its focal length enters the
    /// reconstruction; the principal point and image size tell where the image is (the
    /// log's `X`, `Y` are relative to the principal point; a point reconstructed outside the
    /// image is flagged). For a calibrated camera it is its
    /// [`feature_camera`](vislink_camera::CalibratedCamera::feature_camera).
    pub camera: Camera,
    /// The calibrated camera (`fx, fy, u0, v0`, a lens, `width, height`, or a camera_info
    /// file), if the setup gives one: raw-pixel logs are undistorted through it, and the
    /// reconstruction is distorted back (math §14.5).
    pub calibrated: Option<Arc<CalibratedCamera>>,
    /// The logged feature's kind (`points` by default).
    pub feature_kind: String,
    /// The setup's text (the feature is built from its `[feature]` table once the log's
    /// header is known).
    text: String,
    /// The scheme's name, if the setup gives one (`--scheme` may override it or supply it).
    pub scheme: Option<String>,
    pub(crate) scheme_origin: Origin,
    /// Sub-steps per log row `N` (default 10, the paper's).
    pub substeps: usize,
    /// Twist held per row or re-evaluated per sub-step (default: re-evaluated).
    pub twist_mode: TwistMode,
    /// The estimator's precision (`[estimator] precision`, default `f64`).
    pub precision: Precision,
    /// How late an image of a stream replay may arrive and still be fused at its exposure
    /// time, seconds (`[estimator] history`, 0..=60, default 1).
    pub history: f64,
    /// How a stream replay gives unlabelled detections their labels (`[association]`:
    /// `gate_px`, `motion`, `hypotheses`; the defaults of [`AssociationConfig`]).
    pub association: AssociationConfig,
    /// The `[noise]` table, if any (its `seed` is always 0: a replay adds no noise). The
    /// filter schemes need it; the plain schemes ignore it.
    pub noise: Option<Noise>,
    /// `[noise] birth_depth`: with the filter, the depth (m) a stream replay's track born
    /// without one starts at; `None`: the live tracks' mean depth.
    pub birth_depth: Option<f64>,
    /// A stream replay's track lifecycle (`[tracks]`).
    pub tracks: TrackLifecycle,
    /// `[camera] readout`: a rolling shutter's readout time, top row to bottom, s (0: a
    /// global shutter). A stream replay fuses the observation at raw row `v` of an image of
    /// time `t` at `t + (v/height − 1/2) · readout`, the image whole at
    /// `t + readout/2`.
    pub readout: f64,
    /// `[camera] time_offset`: the images' clock against the inputs', s: an image stamped
    /// `t` (and its arrival) is at `t + time_offset` on the inputs' clock.
    pub time_offset: f64,
}

impl ReplaySetup {
    /// Reads and validates the setup file at `path`, with the built-in registry.
    ///
    /// # Errors
    /// [`ReplayError::File`] if it cannot be read or is larger than
    /// [`ranges::MAX_TOML_BYTES`], [`ReplayError::Setup`] if it is invalid.
    pub fn from_file(path: &Path) -> Result<Self, ReplayError> {
        Self::from_file_with(path, &Registry::builtin())
    }

    /// Reads and validates the setup file at `path`, its robot kind, feature and schemes
    /// looked up in `registry`.
    ///
    /// # Errors
    /// As [`ReplaySetup::from_file`].
    pub fn from_file_with(path: &Path, registry: &Registry) -> Result<Self, ReplayError> {
        let text = vislink_io::read_text(path, "setup file", ranges::MAX_TOML_BYTES)?;
        let base = path.parent().unwrap_or(Path::new(""));
        Self::parse(&text, &path.display().to_string(), registry, Some(base))
    }

    /// Parses and validates the setup `text`, naming it `file` in messages, with the
    /// built-in registry.
    ///
    /// # Errors
    /// [`ReplayError::Setup`] with the file, key, line and column.
    pub fn from_toml_str(text: &str, file: &str) -> Result<Self, ReplayError> {
        Self::from_toml_str_with(text, file, &Registry::builtin())
    }

    /// Parses and validates the setup `text`, naming it `file` in messages, its robot kind,
    /// feature and schemes looked up in `registry`. A `calibration` file must be named by an
    /// absolute path (there is no setup directory to be relative to).
    ///
    /// # Errors
    /// [`ReplayError::Setup`] with the file, key, line and column.
    pub fn from_toml_str_with(
        text: &str,
        file: &str,
        registry: &Registry,
    ) -> Result<Self, ReplayError> {
        Self::parse(text, file, registry, None)
    }

    /// The calibrated camera's image as the point features test it, if the setup gives a
    /// calibrated camera.
    pub fn view(&self) -> Option<Arc<dyn ImageView>> {
        self.calibrated
            .as_ref()
            .map(|c| Arc::clone(c) as Arc<dyn ImageView>)
    }

    /// The raw image's height, pixels, if known: the calibrated camera's, or the ideal
    /// camera's.
    pub fn image_height(&self) -> Option<f64> {
        match &self.calibrated {
            Some(camera) => camera.image_size().map(|(_, h)| h),
            None => self.camera.image_size().map(|(_, h)| h),
        }
    }

    /// The raw image that a log's `u<i>, v<i>` columns are pixels of: the calibrated
    /// camera, or the ideal camera's principal point.
    pub(crate) fn raw_image(&self) -> RawImage {
        match &self.calibrated {
            Some(camera) => RawImage::Calibrated(Arc::clone(camera)),
            None => {
                let (u0, v0) = self.camera.principal_point();
                RawImage::Ideal { u0, v0 }
            }
        }
    }

    /// The logged feature, built from the `[feature]` table for a log of `columns`.
    ///
    /// # Errors
    /// The feature's own parameter errors, placed in the setup; an unknown kind.
    pub fn feature(&self, columns: &[String]) -> Result<Box<dyn Feature>, ReplayError> {
        let source = Source::new(&self.text, &self.file);
        let document = DeTable::parse(&self.text)
            .map_err(|e| toml_error(&source, &e))?
            .into_inner();
        let mut table = Table::in_document(source, &document, "feature").map_err(setup_error)?;
        let kind = table.take("kind");
        let view = self.view();
        let context = FeatureContext {
            camera: self.camera,
            columns: Some(columns),
            points: None,
            view: view.as_ref(),
        };
        self.registry
            .feature(&self.feature_kind, &table, &context)
            .map_err(|e| match (e, kind) {
                (e @ RegistryError::UnknownName { .. }, Some(kind)) => {
                    setup_error(source.error_at_value("feature.kind", &kind, &e.to_string()))
                }
                (e, _) => setup_error(e),
            })
    }

    fn parse(
        text: &str,
        file: &str,
        registry: &Registry,
        base: Option<&Path>,
    ) -> Result<Self, ReplayError> {
        let source = Source::new(text, file);
        let setup: SetupFile = toml::from_str(text).map_err(|e| toml_error(&source, &e))?;
        let document = DeTable::parse(text)
            .map_err(|e| toml_error(&source, &e))?
            .into_inner();
        let kind = &setup.robot.kind;
        let mut table = Table::in_document(source, &document, "robot").map_err(setup_error)?;
        table.take("kind");
        let robot = registry
            .robot(kind.get_ref(), &table)
            .map_err(|e| match e {
                e @ RegistryError::UnknownName { .. } => {
                    setup_error(source.error_at_value("robot.kind", kind, &e.to_string()))
                }
                e => setup_error(e),
            })?;
        let camera_table = Table::in_document(source, &document, "camera").map_err(setup_error)?;
        let camera = read_camera(&camera_table, IdealKeys::Setup, base).map_err(setup_error)?;
        let feature_kind = match setup.feature.as_ref().and_then(|f| f.kind.as_ref()) {
            Some(k) => k.get_ref().clone(),
            None => "points".to_string(),
        };
        let parts = Parts {
            robot_kind: kind.get_ref().clone(),
            robot,
            camera,
            feature_kind,
        };
        Self::parse_rest(setup, source, registry, parts).map_err(setup_error)
    }

    fn parse_rest(
        setup: SetupFile,
        source: Source<'_>,
        registry: &Registry,
        parts: Parts,
    ) -> Result<Self, RegistryError> {
        let s = &source;
        let estimator = setup.estimator.validate(s)?;
        let noise = setup.noise.as_ref().map(|n| n.validate(s)).transpose()?;
        let birth_depth = match &setup.noise {
            Some(n) => n.birth_depth(s)?,
            None => None,
        };
        let association = setup.association.as_ref().map(|a| a.validate(s));
        let tracks = setup.tracks.as_ref().map(|t| t.validate(s));
        let readout = parts.camera.readout;
        if let Some(h) = &setup.estimator.history
            && readout > estimator.history
        {
            let message = format!(
                "the history ({} s) must cover the camera's readout ({} s): a rolling \
                 shutter's first rows are fused at their instants, that far back",
                ShortNumber(estimator.history),
                ShortNumber(readout)
            );
            return Err(s.error_at_value("estimator.history", h, &message));
        }
        Ok(ReplaySetup {
            file: source.file.into(),
            registry: registry.clone(),
            robot_kind: parts.robot_kind,
            robot: parts.robot,
            camera: parts.camera.camera,
            calibrated: parts.camera.calibrated,
            feature_kind: parts.feature_kind,
            text: source.text.to_string(),
            scheme: estimator.scheme,
            scheme_origin: estimator.scheme_origin,
            substeps: estimator.substeps,
            twist_mode: estimator.twist_mode,
            precision: estimator.precision,
            history: estimator.history,
            association: association.transpose()?.unwrap_or_default(),
            noise,
            birth_depth,
            tracks: tracks.transpose()?.unwrap_or_default(),
            readout,
            time_offset: parts.camera.time_offset,
        })
    }
}

/// The `[estimator]` table's settings, validated.
struct EstimatorSettings {
    scheme: Option<String>,
    scheme_origin: Origin,
    substeps: usize,
    twist_mode: TwistMode,
    precision: Precision,
    history: f64,
}

impl EstimatorSection {
    /// Validates the table; a problem names `estimator.<key>` at its value.
    fn validate(&self, s: &Source<'_>) -> Result<EstimatorSettings, RegistryError> {
        let (scheme, scheme_origin) = match &self.scheme {
            Some(name) => {
                let (line, column) = line_column(s.text, name.span().start);
                (Some(name.get_ref().clone()), Origin::Setup { line, column })
            }
            None => (None, Origin::Default),
        };
        let substeps = match &self.substeps {
            Some(n) => ranges::substeps(*n.get_ref())
                .map_err(|m| s.error_at_value("estimator.substeps", n, &m))?,
            None => 10,
        };
        let what = "the history of late images is 0 to 60 seconds";
        let history = checked(
            s,
            "estimator.history",
            &self.history,
            within(0.0, 60.0),
            what,
        )?;
        Ok(EstimatorSettings {
            scheme,
            scheme_origin,
            substeps,
            twist_mode: match self.twist {
                Some(TwistSetting::Constant) => TwistMode::Constant,
                Some(TwistSetting::Varying) | None => TwistMode::Varying,
            },
            precision: match self.precision {
                Some(PrecisionSetting::F32) => Precision::F32,
                Some(PrecisionSetting::F64) | None => Precision::F64,
            },
            history: history.unwrap_or(1.0),
        })
    }
}
