//! Scenario files (TOML): the robot, the camera, the landmarks, the controller, the failure
//! schedule and the schemes of a closed-loop run. The schema is documented in the book's
//! chapter "Scenario files" (`book/src/scenario-schema.md`).
//!
//! Every error names the file and the key (dotted from the document's root), and the line
//! and column where they are known: syntax errors, unknown keys and wrong types come with
//! the parser's position; out-of-range values are located by their key.
//!
//! ```
//! use vislink_sim::scenario::Scenario;
//! let paper = Scenario::bundled("paper")?;
//! assert_eq!(paper.world.landmarks.len(), 10);
//! let err = Scenario::from_toml("perod = 0.05\n", "mine.toml").unwrap_err().to_string();
//! assert!(err.starts_with("mine.toml:1:1: key `perod`"), "{err}");
//! # Ok::<(), vislink_sim::SimError>(())
//! ```

mod parser;
mod raw;
mod validate;

use crate::SimError;
use crate::controller::{Ibvs, Saturation, Sigma};
use crate::failure::FailureSchedule;
use crate::noise::ImageFault;
use crate::reconstruct::Reconstruct;
use crate::world::World;
use parser::Parser;
use raw::RawScenario;
use serde::Deserialize;
use toml::de::DeTable;
use vislink_core::TwistMode;
use vislink_core::text::quote;
use vislink_features::Points;
use vislink_registry::noise::Noise;
use vislink_registry::precision::Precision;
use vislink_registry::{Registry, Robot, ranges};

/// The bundled scenarios, by name: `(name, TOML text)`. `paper` is the default.
pub const BUNDLED: [(&str, &str); 10] = [
    ("paper", include_str!("../../../../scenarios/paper.toml")),
    (
        "four-points",
        include_str!("../../../../scenarios/four-points.toml"),
    ),
    (
        "blackout",
        include_str!("../../../../scenarios/blackout.toml"),
    ),
    (
        "slow-camera",
        include_str!("../../../../scenarios/slow-camera.toml"),
    ),
    (
        "ellipse",
        include_str!("../../../../scenarios/ellipse.toml"),
    ),
    (
        "moments",
        include_str!("../../../../scenarios/moments.toml"),
    ),
    ("noisy", include_str!("../../../../scenarios/noisy.toml")),
    ("faults", include_str!("../../../../scenarios/faults.toml")),
    (
        "unknown-depth",
        include_str!("../../../../scenarios/unknown-depth.toml"),
    ),
    (
        "paper-distorted",
        include_str!("../../../../scenarios/paper-distorted.toml"),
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
    /// The estimators' precision (`precision`, default `f64`): with `f32`, every scheme's
    /// estimator runs in single precision (the controller, the world and the tables stay
    /// `f64`).
    pub precision: Precision,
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

impl Scenario {
    /// Reads and validates the scenario file at `path`.
    ///
    /// # Errors
    /// [`SimError::Io`] if it cannot be read or is larger than [`ranges::MAX_TOML_BYTES`],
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
                file: format!("<bundled {}>", quote(name)),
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
        Scenario::parse(text, file, registry, None)
    }

    /// Parses and validates `text`; a relative `[camera] calibration` file is relative to
    /// `base` (refused without one).
    fn parse(
        text: &str,
        file: &str,
        registry: &Registry,
        base: Option<&std::path::Path>,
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
                    base,
                };
                return Err(parser.toml_error(&e));
            }
        };
        let parser = Parser {
            text,
            file,
            registry,
            document,
            base,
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
            vislink_io::read_text(path, "scenario file", ranges::MAX_TOML_BYTES).map_err(|e| {
                SimError::Io {
                    file: file.clone(),
                    message: e.to_string(),
                }
            })?;
        let base = path.parent().unwrap_or(std::path::Path::new(""));
        Scenario::parse(&text, &file, registry, Some(base))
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

    /// The point feature of the scenario's landmarks.
    pub fn points(&self) -> Points {
        match self.world.view() {
            Some(view) => Points::with_view(self.world.camera, self.world.landmarks.len(), view),
            None => Points::new(self.world.camera, self.world.landmarks.len()),
        }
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
