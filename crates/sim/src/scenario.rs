//! Scenario files (TOML): the robot, the camera, the landmarks, the controller, the failure
//! schedule and the schemes of a closed-loop run. The schema is documented in
//! `scenarios/README.md`.
//!
//! Every error names the file and the key (dotted from the document's root), and the line
//! and column where they are known: syntax errors, unknown keys and wrong types come with
//! the parser's position; out-of-range values are located by their key.
//!
//! ```
//! use vislink_sim::scenario::Scenario;
//! let paper = Scenario::bundled("paper")?;
//! assert_eq!(paper.landmarks().len(), 10);
//! let err = Scenario::from_toml("perod = 0.05\n", "mine.toml").unwrap_err().to_string();
//! assert!(err.starts_with("mine.toml:1:1: key `perod`"), "{err}");
//! # Ok::<(), vislink_sim::SimError>(())
//! ```

use crate::SimError;
use crate::controller::{Ibvs, Saturation, Sigma};
use crate::failure::FailureSchedule;
use crate::noise::{ImageFault, RawFault};
use crate::reconstruct::{EllipseTarget, FeatureKind, Reconstruct};
use crate::world::{World, ellipse_points};
use nalgebra::{Point3, Vector3};
use serde::Deserialize;
use serde::de::IgnoredAny;
use toml::de::DeTable;
use vislink_core::text::{Short, bounded, echo};
use vislink_core::{Camera, Kinematics, TwistMode};
use vislink_features::Points;
use vislink_tools::noise::{Noise, RawNoise};
use vislink_tools::toml_text::{
    KeyPath, MESSAGE_CHARS, error_key, find_key, in_table, line_column, top,
};
use vislink_tools::toml_values::{Exactly, exactly};
use vislink_tools::{FeatureContext, Registry, Robot, Source, Table, ToolsError, rules};

/// The bundled scenarios, by name: `(name, TOML text)`. `paper` is the default.
pub const BUNDLED: [(&str, &str); 9] = [
    ("paper", include_str!("../../../scenarios/paper.toml")),
    (
        "four-points",
        include_str!("../../../scenarios/four-points.toml"),
    ),
    ("blackout", include_str!("../../../scenarios/blackout.toml")),
    (
        "slow-camera",
        include_str!("../../../scenarios/slow-camera.toml"),
    ),
    ("ellipse", include_str!("../../../scenarios/ellipse.toml")),
    ("moments", include_str!("../../../scenarios/moments.toml")),
    ("noisy", include_str!("../../../scenarios/noisy.toml")),
    ("faults", include_str!("../../../scenarios/faults.toml")),
    (
        "unknown-depth",
        include_str!("../../../scenarios/unknown-depth.toml"),
    ),
];

/// A run without reconstruction, reported alongside the schemes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Baseline {
    /// While the image is lost, the controller keeps using the last measured features.
    Hold,
    /// While the image is lost, the robot stops (`q_dot = 0`).
    Stop,
}

impl Baseline {
    /// The name used in tables, flags and files: `hold` or `stop`.
    pub fn name(&self) -> &'static str {
        match self {
            Baseline::Hold => "hold",
            Baseline::Stop => "stop",
        }
    }

    /// The baseline called `name`, if any.
    pub fn by_name(name: &str) -> Option<Baseline> {
        match name {
            "hold" => Some(Baseline::Hold),
            "stop" => Some(Baseline::Stop),
            _ => None,
        }
    }
}

/// A validated closed-loop scenario.
#[derive(Debug, Clone)]
pub struct Scenario {
    /// Short name (tables, file names).
    pub name: String,
    /// One-line description.
    pub description: String,
    /// Where it was read from (a path, or `<bundled NAME>`).
    pub source: String,
    /// Control period `Ts`, seconds.
    pub period: f64,
    /// Number of control periods `K`; the run covers `t_0 = 0 .. t_K = K Ts`.
    pub steps: usize,
    /// Sub-steps `N` per control period.
    pub substeps: usize,
    /// Twist held over the period or re-evaluated per sub-step.
    pub twist_mode: TwistMode,
    /// Scheme names, in table order (registered schemes, `ekf`, `ekf:<scheme>`).
    pub schemes: Vec<String>,
    /// Runs without reconstruction, reported alongside.
    pub baselines: Vec<Baseline>,
    /// The registry the robot, the schemes and a reconstructed plug-in feature come from.
    pub registry: Registry,
    /// The robot kind's name (`superscout`, or a plug-in's).
    pub robot_kind: String,
    /// The robot.
    pub robot: Robot,
    /// Start configuration (the robot's configuration variables, e.g. the Super-Scout's
    /// `(x, y, θ, ϑ)`, m and rad).
    pub start: Vec<f64>,
    /// Goal configuration, whose view defines `s*` and `z*`.
    pub goal: Vec<f64>,
    /// Landmarks and camera.
    pub world: World,
    /// Controller gain λ, 1/s.
    pub lambda: f64,
    /// Input limits.
    pub saturation: Saturation,
    /// How σ returns to 0 when the image comes back.
    pub sigma: Sigma,
    /// The task has converged when the final `‖s − s*‖` is below this, pixels.
    pub tolerance_px: f64,
    /// When images are available.
    pub failure: FailureSchedule,
    /// A feature reconstructed alongside the points by every scheme (`[reconstruct]`), if
    /// any: the paper's ellipse or moment experiment.
    pub reconstruct: Option<Reconstruct>,
    /// Noise on the images and the odometry (`[noise]`), if any: every method then sees
    /// noisy images and odometry, and the `ekf` schemes filter them (see
    /// [`noise`](crate::noise)).
    pub noise: Option<Noise>,
    /// Image-processing faults injected into the images (`[[fault]]`), in step order.
    pub faults: Vec<ImageFault>,
    /// The blackout study's inputs after the reference run's (`[blackout] sway`): input `i`
    /// is `a_i sin(2π τ / P_i)`, `[a_i, P_i]` (input units, s), one per input.
    pub sway: Option<Vec<[f64; 2]>>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawScenario {
    name: Option<String>,
    description: Option<String>,
    period: f64,
    duration: f64,
    #[serde(default = "default_substeps")]
    substeps: i64,
    #[serde(default)]
    twist: RawTwist,
    schemes: Option<Vec<String>>,
    #[serde(default)]
    baselines: Vec<Baseline>,
    /// Read from the document by the registry's robot ([`Parser::robot`]).
    #[serde(rename = "robot")]
    _robot: IgnoredAny,
    camera: RawCamera,
    #[serde(default)]
    ellipse: Vec<RawEllipse>,
    #[serde(default)]
    point: Vec<RawPoint>,
    /// Read from the document with the robot's input limits ([`Parser::controller`]).
    #[serde(rename = "controller")]
    _controller: IgnoredAny,
    failure: RawFailure,
    reconstruct: Option<IgnoredAny>,
    noise: Option<RawNoise>,
    #[serde(default)]
    fault: Vec<RawFault>,
    blackout: Option<RawBlackout>,
}

/// `[blackout]`: the study's inputs once the reference run's are spent.
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawBlackout {
    sway: Vec<Exactly<2>>,
}

fn default_substeps() -> i64 {
    10
}

#[derive(Deserialize, Default, Clone, Copy)]
#[serde(rename_all = "kebab-case")]
enum RawTwist {
    Constant,
    #[default]
    Varying,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawCamera {
    f: f64,
    width: f64,
    height: f64,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawEllipse {
    #[serde(deserialize_with = "exactly")]
    centre: [f64; 3],
    #[serde(deserialize_with = "exactly")]
    facing: [f64; 3],
    #[serde(deserialize_with = "exactly")]
    semi_axes: [f64; 2],
    points: i64,
    #[serde(default)]
    phase: f64,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawPoint {
    #[serde(deserialize_with = "exactly")]
    at: [f64; 3],
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawFailure {
    kind: FailureKind,
    step: Option<i64>,
    windows: Option<Vec<Exactly<2, i64>>>,
    every: Option<i64>,
}

#[derive(Deserialize, Clone, Copy, PartialEq, Eq)]
#[serde(rename_all = "kebab-case")]
enum FailureKind {
    None,
    From,
    Windows,
    SlowCamera,
}

/// A value as a message quotes it (a number in its short form, [`Short`]).
trait Quoted: Copy {
    fn quoted(self) -> String;
}

impl Quoted for f64 {
    fn quoted(self) -> String {
        Short(self).to_string()
    }
}

impl Quoted for i64 {
    fn quoted(self) -> String {
        self.to_string()
    }
}

struct Parser<'a> {
    text: &'a str,
    file: &'a str,
    registry: &'a Registry,
    document: DeTable<'a>,
}

impl Parser<'_> {
    /// An error at `path`, located by searching the document for the key.
    fn error(&self, path: KeyPath<'_>, message: impl Into<String>) -> SimError {
        let position = find_key(self.text, &path);
        SimError::Scenario {
            file: self.file.to_string(),
            line: position.map(|p| p.0),
            column: position.map(|p| p.1),
            key: Some(path.dotted()),
            message: message.into(),
        }
    }

    /// Checks `value` against `ok`, or reports `requirement` at `path`.
    fn check<T: Quoted>(
        &self,
        path: KeyPath<'_>,
        value: T,
        ok: impl Fn(T) -> bool,
        requirement: &str,
    ) -> Result<T, SimError> {
        if ok(value) {
            Ok(value)
        } else {
            Err(self.error(
                path,
                format!("{} is out of range: {requirement}", value.quoted()),
            ))
        }
    }

    /// The outcome of a shared rule ([`crate::rules`]), its message placed at `path`.
    fn rule<T>(&self, path: KeyPath<'_>, outcome: Result<T, String>) -> Result<T, SimError> {
        outcome.map_err(|message| self.error(path, message))
    }

    fn finite(&self, path: KeyPath<'_>, values: &[f64]) -> Result<(), SimError> {
        match values.iter().find(|v| !v.is_finite()) {
            None => Ok(()),
            Some(v) => Err(self.error(path, format!("{} is not a finite number", Short(*v)))),
        }
    }

    /// The parser's own error (syntax, unknown key, wrong type, a duplicate key), with its
    /// line, column and the key it is about.
    fn toml_error(&self, e: &toml::de::Error) -> SimError {
        let (line, column) = match e.span() {
            Some(span) => {
                let (line, column) = line_column(self.text, span.start);
                (Some(line), Some(column))
            }
            None => (None, None),
        };
        SimError::Scenario {
            file: self.file.to_string(),
            line,
            column,
            key: error_key(self.text, e),
            message: bounded(e.message().trim_end(), MESSAGE_CHARS),
        }
    }
}

impl Scenario {
    /// Reads and validates the scenario file at `path`.
    ///
    /// # Errors
    /// [`SimError::Io`] if it cannot be read or is larger than [`rules::MAX_TOML_BYTES`],
    /// [`SimError::Scenario`] if it is invalid.
    pub fn from_file(path: &std::path::Path) -> Result<Scenario, SimError> {
        Scenario::from_file_with(path, &Registry::builtin())
    }

    /// The bundled scenario called `name` (see [`BUNDLED`]).
    ///
    /// # Errors
    /// [`SimError::Scenario`] if there is none of that name.
    pub fn bundled(name: &str) -> Result<Scenario, SimError> {
        match BUNDLED.iter().find(|(n, _)| *n == name) {
            Some((n, text)) => Scenario::from_toml(text, &format!("<bundled {n}>")),
            None => Err(SimError::Scenario {
                file: format!("<bundled {}>", echo(name)),
                line: None,
                column: None,
                key: None,
                message: format!(
                    "no bundled scenario of that name; bundled: {}",
                    BUNDLED.map(|(n, _)| n).join(", ")
                ),
            }),
        }
    }

    /// Parses and validates a scenario from its TOML text; `file` names it in messages.
    ///
    /// # Errors
    /// [`SimError::Scenario`], naming the file, the key and where known the line and
    /// column: a syntax error, an unknown key, a value of the wrong type, a value out of
    /// range, an unknown scheme, landmarks not visible from the start or goal pose, or a
    /// goal view the controller cannot use.
    pub fn from_toml(text: &str, file: &str) -> Result<Scenario, SimError> {
        Scenario::from_toml_with(text, file, &Registry::builtin())
    }

    /// Parses and validates a scenario from its TOML text with the robots, schemes and
    /// features of `registry` (a user's plug-ins included); `file` names it in messages.
    ///
    /// # Errors
    /// As [`Scenario::from_toml`]; an unknown robot kind, scheme or feature lists the
    /// registered ones; a plug-in's parameter error is placed at its key.
    pub fn from_toml_with(
        text: &str,
        file: &str,
        registry: &Registry,
    ) -> Result<Scenario, SimError> {
        // A syntax error first (its position is not a key's), then the schema.
        let document = match DeTable::parse(text) {
            Ok(d) => d.into_inner(),
            Err(e) => {
                let parser = Parser {
                    text,
                    file,
                    registry,
                    document: DeTable::new(),
                };
                return Err(parser.toml_error(&e));
            }
        };
        let parser = Parser {
            text,
            file,
            registry,
            document,
        };
        let raw: RawScenario = toml::from_str(text).map_err(|e| parser.toml_error(&e))?;
        parser.validate(raw)
    }

    /// Reads and validates the scenario file at `path` with the robots, schemes and features
    /// of `registry`.
    ///
    /// # Errors
    /// As [`Scenario::from_file`].
    pub fn from_file_with(
        path: &std::path::Path,
        registry: &Registry,
    ) -> Result<Scenario, SimError> {
        let file = path.display().to_string();
        let text =
            vislink_io::read_text(path, "scenario file", rules::MAX_TOML_BYTES).map_err(|e| {
                SimError::Io {
                    file: file.clone(),
                    message: e.to_string(),
                }
            })?;
        Scenario::from_toml_with(&text, &file, registry)
    }

    /// The bundled scenario called `name` (see [`BUNDLED`]) with the robots, schemes and
    /// features of `registry`.
    ///
    /// # Errors
    /// As [`Scenario::bundled`].
    pub fn bundled_with(name: &str, registry: &Registry) -> Result<Scenario, SimError> {
        match BUNDLED.iter().find(|(n, _)| *n == name) {
            Some((n, text)) => Scenario::from_toml_with(text, &format!("<bundled {n}>"), registry),
            None => Scenario::bundled(name),
        }
    }

    /// The landmarks, world frame, metres.
    pub fn landmarks(&self) -> &[Point3<f64>] {
        &self.world.landmarks
    }

    /// The point feature of the scenario's landmarks.
    pub fn points(&self) -> Points {
        Points::new(self.world.camera, self.world.landmarks.len())
    }

    /// The state `(X*_i, Y*_i, z*_i)` seen from the goal configuration.
    ///
    /// # Errors
    /// A landmark behind the camera at the goal (never for a validated scenario).
    pub fn goal_state(&self) -> Result<Vec<f64>, SimError> {
        let mut s = vec![0.0; 3 * self.world.landmarks.len()];
        self.world
            .observe(self.robot.kinematics.as_ref(), &self.goal, 0.0, &mut s)?;
        Ok(s)
    }

    /// The controller of the scenario (goal view, gain).
    ///
    /// # Errors
    /// A goal view the controller cannot use (never for a validated scenario).
    pub fn controller(&self) -> Result<Ibvs, SimError> {
        let k = self.robot.kinematics.as_ref();
        Ibvs::new(
            self.points(),
            &self.goal_state()?,
            self.lambda,
            k.twist_components(),
            k.input_dim(),
        )
    }

    /// The duration `K Ts`, seconds.
    pub fn duration(&self) -> f64 {
        self.steps as f64 * self.period
    }
}

impl Parser<'_> {
    fn validate(&self, raw: RawScenario) -> Result<Scenario, SimError> {
        let period = self.check(
            top("period"),
            raw.period,
            |p| p.is_finite() && p > 0.0 && p <= 1.0,
            "the control period must be in (0, 1] seconds",
        )?;
        let duration = self.check(
            top("duration"),
            raw.duration,
            |d| d.is_finite() && d >= period && d / period <= 1e6,
            "the duration must be at least one period and at most 1e6 periods",
        )?;
        let steps = (duration / period).round() as usize;
        let substeps = self.rule(top("substeps"), rules::substeps(raw.substeps))?;
        let twist_mode = match raw.twist {
            RawTwist::Constant => TwistMode::Constant,
            RawTwist::Varying => TwistMode::Varying,
        };
        let schemes = match raw.schemes {
            Some(list) => list,
            None => self
                .registry
                .default_schemes()
                .into_iter()
                .map(String::from)
                .collect(),
        };
        for (i, name) in schemes.iter().enumerate() {
            if schemes[..i].contains(name) {
                return Err(self.error(
                    top("schemes"),
                    format!("scheme `{}` is listed twice", echo(name)),
                ));
            }
            vislink_tools::noise::check_scheme(self.registry, name)
                .map_err(|e| self.error(top("schemes"), e.to_string()))?;
            if raw.noise.is_none() && vislink_tools::noise::predictor(name).is_some() {
                let e = ToolsError::FilterNeedsNoise { name: name.clone() };
                return Err(self.error(top("schemes"), e.to_string()));
            }
        }
        let noise = match &raw.noise {
            Some(n) => Some(
                n.validate()
                    .map_err(|p| self.error(in_table("noise", p.key), p.message))?,
            ),
            None => None,
        };

        let (robot_kind, robot, start, goal) = self.robot()?;

        let c = &raw.camera;
        let f = self.rule(in_table("camera", "f"), rules::focal_length(c.f))?;
        for (key, v) in [("width", c.width), ("height", c.height)] {
            self.rule(in_table("camera", key), rules::image_dimension(v))?;
        }
        let camera = Camera::new(f)?
            .with_principal_point(c.width / 2.0, c.height / 2.0)?
            .with_image_size(c.width, c.height)?;

        let mut landmarks = Vec::new();
        for (i, e) in raw.ellipse.iter().enumerate() {
            let at = |key| KeyPath {
                table: Some(("ellipse", Some(i))),
                key,
            };
            self.finite(at("centre"), &e.centre)?;
            self.finite(at("facing"), &e.facing)?;
            self.finite(at("phase"), &[e.phase])?;
            self.check(
                at("points"),
                e.points,
                |n| (1..=10_000).contains(&n),
                "an ellipse carries 1..=10000 points",
            )?;
            for s in e.semi_axes {
                self.check(
                    at("semi_axes"),
                    s,
                    |s| s.is_finite() && s > 0.0,
                    "semi-axes must be positive (m)",
                )?;
            }
            let points = ellipse_points(
                Point3::from(e.centre),
                Vector3::from(e.facing),
                (e.semi_axes[0], e.semi_axes[1]),
                e.points as usize,
                e.phase,
            )
            .map_err(|err| self.error(at("facing"), err.to_string()))?;
            landmarks.extend(points);
        }
        for (i, p) in raw.point.iter().enumerate() {
            let at = KeyPath {
                table: Some(("point", Some(i))),
                key: "at",
            };
            self.finite(at, &p.at)?;
            landmarks.push(Point3::from(p.at));
        }
        if landmarks.len() < 2 {
            return Err(self.error(
                top("ellipse"),
                format!(
                    "{} landmark point(s): the controller needs at least 2 (add [[ellipse]] or [[point]] tables)",
                    landmarks.len()
                ),
            ));
        }
        let landmarks_len = landmarks.len();
        let world = World { camera, landmarks };
        let reconstruct = match &raw.reconstruct {
            Some(_) => Some(self.reconstruct(&raw.ellipse, camera)?),
            None => None,
        };

        let (lambda, saturation, sigma, tolerance_px) =
            self.controller(robot.kinematics.as_ref())?;

        let failure = self.failure(&raw.failure, steps)?;
        let sway = match &raw.blackout {
            Some(b) => {
                let inputs = robot.kinematics.input_dim();
                if b.sway.len() != inputs {
                    return Err(self.error(
                        in_table("blackout", "sway"),
                        format!(
                            "{} sway terms; the robot has {inputs} inputs (one [amplitude, \
                             period] per input)",
                            b.sway.len()
                        ),
                    ));
                }
                for Exactly([a, p]) in &b.sway {
                    self.finite(in_table("blackout", "sway"), &[*a, *p])?;
                    self.check(
                        in_table("blackout", "sway"),
                        *p,
                        |p| p > 0.0,
                        "a sway period must be positive (s)",
                    )?;
                }
                Some(b.sway.iter().map(|e| e.0).collect())
            }
            None => None,
        };
        let mut faults = Vec::with_capacity(raw.fault.len());
        for (i, f) in raw.fault.iter().enumerate() {
            let fault = f.validate(steps, landmarks_len).map_err(|p| {
                self.error(
                    KeyPath {
                        table: Some(("fault", Some(i))),
                        key: p.key,
                    },
                    p.message,
                )
            })?;
            faults.push(fault);
        }
        faults.sort_by_key(ImageFault::step);
        for (i, b) in raw.baselines.iter().enumerate() {
            if raw.baselines[..i].contains(b) {
                return Err(self.error(
                    top("baselines"),
                    format!("baseline `{}` is listed twice", b.name()),
                ));
            }
        }

        let scenario = Scenario {
            name: raw.name.unwrap_or_else(|| "scenario".into()),
            description: raw.description.unwrap_or_default(),
            source: self.file.to_string(),
            period,
            steps,
            substeps,
            twist_mode,
            schemes,
            baselines: raw.baselines,
            registry: self.registry.clone(),
            robot_kind,
            robot,
            start,
            goal,
            world,
            lambda,
            saturation,
            sigma,
            tolerance_px,
            failure,
            reconstruct,
            noise,
            faults,
            sway,
        };
        for (key, q) in [("start", &scenario.start), ("goal", &scenario.goal)] {
            scenario
                .world
                .check_visible(scenario.robot.kinematics.as_ref(), q, 0, 0.0)
                .map_err(|e| {
                    self.error(
                        in_table("robot", key),
                        format!("not every landmark is in view: {e}"),
                    )
                })?;
        }
        scenario
            .controller()
            .map_err(|e| self.error(in_table("robot", "goal"), e.to_string()))?;
        Ok(scenario)
    }

    /// A tools error of this file as the scenario's own: placed at a key, it is a
    /// [`SimError::Scenario`].
    fn located(&self, e: ToolsError) -> SimError {
        match e {
            ToolsError::Located {
                file,
                line,
                column,
                key,
                message,
            } => SimError::Scenario {
                file,
                line,
                column,
                key,
                message,
            },
            other => SimError::Tools(other),
        }
    }

    /// The top-level table `name` of the document.
    fn table(&self, name: &str) -> Result<Table<'_>, SimError> {
        let source = Source::new(self.text, self.file);
        match Table::of_document(source, &self.document, name) {
            Some(t) => t.map_err(|e| self.located(e)),
            None => Err(self.error(top(name), format!("missing field `{name}`"))),
        }
    }

    /// The `[robot]` table: its `kind` looked up in the registry (which reads the kind's own
    /// keys), and the tools' `start` and `goal`, one value per configuration variable.
    fn robot(&self) -> Result<(String, Robot, Vec<f64>, Vec<f64>), SimError> {
        let mut table = self.table("robot")?;
        let kind = table
            .take_string("kind")
            .map_err(|e| self.located(e))?
            .ok_or_else(|| self.located(table.missing("kind")))?;
        let start = table.take("start");
        let goal = table.take("goal");
        let robot = self
            .registry
            .robot(kind.get_ref(), &table)
            .map_err(|e| match e {
                e @ ToolsError::UnknownName { .. } => {
                    let (line, column) = line_column(self.text, kind.span().start);
                    SimError::Scenario {
                        file: self.file.to_string(),
                        line: Some(line),
                        column: Some(column),
                        key: Some("robot.kind".into()),
                        message: e.to_string(),
                    }
                }
                e => self.located(e),
            })?;
        let n = robot.kinematics.configuration_dim();
        let configuration = |key: &str,
                             value: Option<toml::Spanned<toml::de::DeValue<'_>>>|
         -> Result<Vec<f64>, SimError> {
            let value = value.ok_or_else(|| self.located(table.missing(key)))?;
            let q: Vec<f64> = table.read(key, value).map_err(|e| self.located(e))?;
            if q.len() != n {
                return Err(self.error(
                    in_table("robot", key),
                    format!(
                        "invalid length {}, expected an array of exactly {n} values (the \
                         robot's configuration: {})",
                        q.len(),
                        (0..n)
                            .map(|i| robot.kinematics.configuration_name(i))
                            .collect::<Vec<_>>()
                            .join(", ")
                    ),
                ));
            }
            self.finite(in_table("robot", key), &q)?;
            Ok(q)
        };
        let start = configuration("start", start)?;
        let goal = configuration("goal", goal)?;
        Ok((kind.into_inner(), robot, start, goal))
    }

    /// The `[controller]` table: the gain, the σ ramp, the tolerance, and one input limit
    /// `max_<input>` per input of the robot (`max_v`, `max_omega`, `max_varpi` for the
    /// Super-Scout).
    fn controller(
        &self,
        kinematics: &dyn Kinematics,
    ) -> Result<(f64, Saturation, Sigma, f64), SimError> {
        let mut table = self.table("controller")?;
        let limit_keys: Vec<String> = (0..kinematics.input_dim())
            .map(|i| format!("max_{}", kinematics.input_name(i)))
            .collect();
        let mut known: Vec<String> = ["lambda", "sigma_ramp", "tolerance_px"]
            .map(String::from)
            .to_vec();
        known.extend(limit_keys.iter().cloned());
        let values: Vec<_> = known.iter().map(|k| table.take(k)).collect();
        table.refuse_others(&known).map_err(|e| self.located(e))?;
        let mut read = Vec::with_capacity(known.len());
        for (key, value) in known.iter().zip(values) {
            read.push(match value {
                Some(v) => Some(table.read::<f64>(key, v).map_err(|e| self.located(e))?),
                None => None,
            });
        }
        let required = |i: usize| read[i].ok_or_else(|| self.located(table.missing(&known[i])));
        let lambda = self.check(
            in_table("controller", "lambda"),
            required(0)?,
            |l| l.is_finite() && l > 0.0 && l <= 100.0,
            "the gain must be in (0, 100] 1/s",
        )?;
        let mut limits = Vec::with_capacity(limit_keys.len());
        for (i, key) in limit_keys.iter().enumerate() {
            limits.push(self.check(
                in_table("controller", key),
                required(3 + i)?,
                |v| v > 0.0 && !v.is_nan(),
                "an input limit must be positive (use a large value for none)",
            )?);
        }
        let ramp = self.check(
            in_table("controller", "sigma_ramp"),
            read[1].unwrap_or(0.0),
            |r| r.is_finite() && r >= 0.0,
            "the sigma ramp must be a non-negative duration (s); 0 = step",
        )?;
        let sigma = if ramp > 0.0 {
            Sigma::Ramp { seconds: ramp }
        } else {
            Sigma::Step
        };
        let tolerance_px = self.check(
            in_table("controller", "tolerance_px"),
            read[2].unwrap_or(1.0),
            |t| t.is_finite() && t > 0.0,
            "the convergence tolerance must be positive (pixels)",
        )?;
        Ok((lambda, Saturation { limits }, sigma, tolerance_px))
    }

    /// The `[reconstruct]` table: `feature` (`ellipse`, `moments`, or a registered feature,
    /// which reads the rest of the table), the number of `points` on the target's contour
    /// and the `target` ellipse.
    fn reconstruct(
        &self,
        ellipses: &[RawEllipse],
        camera: Camera,
    ) -> Result<Reconstruct, SimError> {
        let at = |key: &'static str| in_table("reconstruct", key);
        let mut table = self.table("reconstruct")?;
        let feature = table
            .take_string("feature")
            .map_err(|e| self.located(e))?
            .ok_or_else(|| self.located(table.missing("feature")))?;
        let points = match table.take("points") {
            Some(v) => table
                .read::<i64>("points", v)
                .map_err(|e| self.located(e))?,
            None => return Err(self.located(table.missing("points"))),
        };
        let target = match table.take("target") {
            Some(v) => table
                .read::<i64>("target", v)
                .map_err(|e| self.located(e))?,
            None => 0,
        };
        let (kind, least, why) = match feature.get_ref().as_str() {
            "ellipse" => (
                FeatureKind::Ellipse,
                5,
                "an ellipse needs at least 5 points (a conic has 5 coefficients)",
            ),
            "moments" => (
                FeatureKind::Moments,
                3,
                "a polygon's moments need at least 3 contour points",
            ),
            name => (
                FeatureKind::Registered(name.to_string()),
                1,
                "a feature is seen from at least 1 point",
            ),
        };
        if !matches!(kind, FeatureKind::Registered(_)) {
            table
                .refuse_others(&["feature", "points", "target"].map(String::from))
                .map_err(|e| self.located(e))?;
        }
        let points = self.check(
            at("points"),
            points,
            |n| (least..=10_000).contains(&n),
            &format!("{why}, and at most 10000"),
        )? as usize;
        let built = match &kind {
            FeatureKind::Registered(name) => {
                let context = FeatureContext {
                    camera,
                    columns: None,
                    points: Some(points),
                };
                let f = self
                    .registry
                    .feature(name, &table, &context)
                    .map_err(|e| match e {
                        ToolsError::UnknownName { known, .. } => self.error(
                            at("feature"),
                            format!(
                                "unknown feature `{}`; known features: ellipse, moments, {known}",
                                echo(name)
                            ),
                        ),
                        e => self.located(e),
                    })?;
                Some(std::sync::Arc::from(f))
            }
            _ => None,
        };
        if ellipses.is_empty() {
            return Err(self.error(
                at("feature"),
                "the reconstructed feature is that of an [[ellipse]] target, and there is none",
            ));
        }
        let target = self.check(
            at("target"),
            target,
            |t| t >= 0 && (t as usize) < ellipses.len(),
            &format!(
                "the index of an [[ellipse]] table, 0..={}",
                ellipses.len() - 1
            ),
        )? as usize;
        let e = &ellipses[target];
        let (centre, facing) = (Point3::from(e.centre), Vector3::from(e.facing));
        let semi_axes = (e.semi_axes[0], e.semi_axes[1]);
        let located = |err: SimError| {
            self.error(
                KeyPath {
                    table: Some(("ellipse", Some(target))),
                    key: "facing",
                },
                err.to_string(),
            )
        };
        let landmarks =
            ellipse_points(centre, facing, semi_axes, points, e.phase).map_err(located)?;
        Ok(Reconstruct {
            kind,
            target: EllipseTarget::new(centre, facing, semi_axes).map_err(located)?,
            world: World { camera, landmarks },
            feature: built,
        })
    }

    fn failure(&self, raw: &RawFailure, steps: usize) -> Result<FailureSchedule, SimError> {
        let at = |key: &'static str| in_table("failure", key);
        let unexpected = |key: &'static str, present: bool| {
            if present {
                Err(self.error(at(key), "not used by this failure kind"))
            } else {
                Ok(())
            }
        };
        let require = |key: &'static str, v: Option<i64>| {
            v.ok_or_else(|| self.error(at(key), "missing: this failure kind needs it"))
        };
        let max = steps as i64;
        Ok(match raw.kind {
            FailureKind::None => {
                unexpected("step", raw.step.is_some())?;
                unexpected("windows", raw.windows.is_some())?;
                unexpected("every", raw.every.is_some())?;
                FailureSchedule::Never
            }
            FailureKind::From => {
                unexpected("windows", raw.windows.is_some())?;
                unexpected("every", raw.every.is_some())?;
                let step = require("step", raw.step)?;
                let step = self.check(at("step"), step, |s| s >= 1 && s <= max, &format!("the failure step must be in 1..={max} (step 0 needs an image to start from)"))?;
                FailureSchedule::From {
                    step: step as usize,
                }
            }
            FailureKind::Windows => {
                unexpected("step", raw.step.is_some())?;
                unexpected("every", raw.every.is_some())?;
                let list = raw.windows.as_ref().ok_or_else(|| {
                    self.error(at("windows"), "missing: this failure kind needs it")
                })?;
                let mut windows = Vec::with_capacity(list.len());
                for Exactly(w) in list {
                    if !(w[0] >= 1 && w[0] < w[1] && w[1] <= max + 1) {
                        return Err(self.error(
                            at("windows"),
                            format!(
                                "window [{}, {}] is out of range: need 1 <= start < end <= {}",
                                w[0],
                                w[1],
                                max + 1
                            ),
                        ));
                    }
                    windows.push(w[0] as usize..w[1] as usize);
                }
                FailureSchedule::Windows(windows)
            }
            FailureKind::SlowCamera => {
                unexpected("step", raw.step.is_some())?;
                unexpected("windows", raw.windows.is_some())?;
                let every = require("every", raw.every)?;
                let every = self.check(
                    at("every"),
                    every,
                    |e| (1..=10_000).contains(&e),
                    "one frame every 1..=10000 periods",
                )?;
                FailureSchedule::SlowCamera {
                    every: every as usize,
                }
            }
        })
    }
}
