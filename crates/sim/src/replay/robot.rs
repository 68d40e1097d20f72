//! The robot kinds a replay setup can name, and what each one reads from the log.
//!
//! Adding a kind is one entry of [`KINDS`]: its name, the log columns that identify it (used
//! to tell a user whose log belongs to another kind), and the function that builds it from
//! its `[robot]` table through a serde struct of its own (`deny_unknown_fields`).

use super::setup::{SetupProblem, check_finite_key, rule};
use crate::rules;
use crate::toml_values::Exactly;
use nalgebra::{Isometry3, Vector3};
use serde::Deserialize;
use serde::de::IgnoredAny;
use std::sync::Arc;
use toml::Spanned;
use toml::de::ValueDeserializer;
use vislink_arm::{Arm, JointKind};
use vislink_core::Kinematics;
use vislink_superscout::{FreeCamera, SuperScout};

/// A robot as the replay drives it: its kinematics, the configuration it starts from, and
/// the log columns that re-anchor parts of its configuration at every row.
#[derive(Clone)]
pub struct ReplayRobot {
    /// The kind's name in the setup (`superscout`, `camera`).
    pub kind: &'static str,
    /// The robot. Its inputs are read from the log columns named
    /// [`Kinematics::input_name`], in order.
    pub kinematics: Arc<dyn Kinematics>,
    /// The configuration the estimator starts from, before the logged columns of
    /// [`configuration_columns`](ReplayRobot::configuration_columns) overwrite their entries.
    pub start: Vec<f64>,
    /// `(column, index)`: the log column whose value, read at each row's `t`, replaces
    /// entry `index` of the configuration (e.g. the Super-Scout's `pan` encoder, entry 3).
    pub configuration_columns: Vec<(String, usize)>,
}

impl std::fmt::Debug for ReplayRobot {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("ReplayRobot")
            .field("kind", &self.kind)
            .field("kinematics", &self.kinematics.name())
            .field("start", &self.start)
            .field("configuration_columns", &self.configuration_columns)
            .finish()
    }
}

/// One robot kind of the setup's `[robot] kind = "..."`.
pub(crate) struct KindEntry {
    /// The name in the setup.
    pub name: &'static str,
    /// Log columns that only this kind has (to diagnose a log of another kind).
    pub log_columns: &'static [&'static str],
    /// Builds the robot from its `[robot]` table.
    pub build: fn(ValueDeserializer<'_>) -> Result<ReplayRobot, SetupProblem>,
}

/// Every robot kind a replay setup can name. Adding a kind is adding one entry here.
pub(crate) const KINDS: &[KindEntry] = &[
    KindEntry {
        name: "superscout",
        log_columns: &["v", "omega", "varpi", "pan"],
        build: build_superscout,
    },
    KindEntry {
        name: "camera",
        log_columns: &["vx", "vy", "vz", "wx", "wy", "wz"],
        build: build_camera,
    },
    KindEntry {
        name: "arm",
        log_columns: &["qd1", "q1"],
        build: build_arm,
    },
];

/// The entry of `name`, if it is a known kind.
pub(crate) fn kind(name: &str) -> Option<&'static KindEntry> {
    KINDS.iter().find(|k| k.name == name)
}

/// The known kind names, comma-separated, for messages.
pub(crate) fn kind_names() -> String {
    KINDS.iter().map(|k| k.name).collect::<Vec<_>>().join(", ")
}

/// `[robot] kind = "superscout"`: `dx`, `cx`, `cy` (m) and optionally `height` (m, default
/// 0: the camera height does not enter the features' motion, math §2.2).
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct SuperScoutSetup {
    #[serde(rename = "kind")]
    _kind: IgnoredAny,
    dx: Spanned<f64>,
    cx: Spanned<f64>,
    cy: Spanned<f64>,
    height: Option<Spanned<f64>>,
}

fn build_superscout(de: ValueDeserializer<'_>) -> Result<ReplayRobot, SetupProblem> {
    let s = SuperScoutSetup::deserialize(de)?;
    for (key, value) in [("dx", &s.dx), ("cx", &s.cx), ("cy", &s.cy)] {
        check_finite_key("robot", key, value)?;
    }
    rule("robot.dx", &s.dx, rules::superscout_dx)?;
    for (key, value) in [("robot.cx", &s.cx), ("robot.cy", &s.cy)] {
        rule(key, value, rules::offset)?;
    }
    if let Some(h) = &s.height {
        check_finite_key("robot", "height", h)?;
        rule("robot.height", h, rules::offset)?;
    }
    let height = s.height.map_or(0.0, |h| *h.get_ref());
    let robot = SuperScout::new(*s.dx.get_ref(), *s.cx.get_ref(), *s.cy.get_ref(), height)
        .map_err(|e| SetupProblem::message(e.to_string()))?;
    Ok(ReplayRobot {
        kind: "superscout",
        kinematics: Arc::new(robot),
        // x, y, θ are not logged: they start at 0 and are dead-reckoned by the estimator.
        // Neither J (a function of the pan angle alone) nor the camera's displacement over a
        // period (relative to its pose at the period's start) depends on them.
        start: vec![0.0; 4],
        configuration_columns: vec![("pan".into(), 3)],
    })
}

/// `[robot] kind = "camera"`: a free-flying camera, no parameters.
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct CameraSetup {
    #[serde(rename = "kind")]
    _kind: IgnoredAny,
}

fn build_camera(de: ValueDeserializer<'_>) -> Result<ReplayRobot, SetupProblem> {
    CameraSetup::deserialize(de)?;
    Ok(ReplayRobot {
        kind: "camera",
        kinematics: Arc::new(FreeCamera),
        // The pose is not logged; it starts at the identity (J = I does not depend on it).
        start: vec![0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0],
        configuration_columns: Vec::new(),
    })
}

/// `[robot] kind = "arm"`: a serial arm with an eye-in-hand camera ([`vislink_arm::Arm`]),
/// either a named model (`model = "ur5-like"`) or a Denavit–Hartenberg table
/// (`dh = [[θ, d, a, α], ...]`, one row per joint, m and rad; `joints = ["revolute" |
/// "prismatic", ...]`, default all revolute), and optionally the hand-to-camera transform
/// `hand_to_camera = [tx, ty, tz, rx, ry, rz]` (translation in m, rotation vector in rad;
/// default: the model's, or the identity for a table). The log carries the joint velocities
/// `qd1..qdn` as inputs and the joint encoders `q1..qn`, which re-anchor the configuration
/// at every row.
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct ArmSetup {
    #[serde(rename = "kind")]
    _kind: IgnoredAny,
    model: Option<Spanned<String>>,
    dh: Option<Spanned<Vec<Exactly<4>>>>,
    joints: Option<Spanned<Vec<String>>>,
    hand_to_camera: Option<Spanned<Exactly<6>>>,
}

fn build_arm(de: ValueDeserializer<'_>) -> Result<ReplayRobot, SetupProblem> {
    let s = ArmSetup::deserialize(de)?;
    let arm_error = |key: &str, span: std::ops::Range<usize>, e: vislink_arm::ArmError| {
        SetupProblem::at(format!("robot.{key}"), span, e.to_string())
    };
    let mut arm = match (&s.model, &s.dh) {
        (Some(model), None) => match model.get_ref().as_str() {
            "ur5-like" => Arm::ur5_like(),
            other => {
                return Err(SetupProblem::at(
                    "robot.model".into(),
                    model.span(),
                    format!("unknown arm model `{other}` (known: ur5-like)"),
                ));
            }
        },
        (None, Some(table)) => {
            let kinds = match &s.joints {
                None => vec![JointKind::Revolute; table.get_ref().len()],
                Some(names) => names
                    .get_ref()
                    .iter()
                    .map(|n| match n.as_str() {
                        "revolute" => Ok(JointKind::Revolute),
                        "prismatic" => Ok(JointKind::Prismatic),
                        other => Err(SetupProblem::at(
                            "robot.joints".into(),
                            names.span(),
                            format!("unknown joint kind `{other}` (known: revolute, prismatic)"),
                        )),
                    })
                    .collect::<Result<_, _>>()?,
            };
            let rows: Vec<[f64; 4]> = table.get_ref().iter().map(|r| r.0).collect();
            Arm::from_table(&kinds, &rows, Isometry3::identity())
                .map_err(|e| arm_error("dh", table.span(), e))?
        }
        (Some(model), Some(_)) => {
            return Err(SetupProblem::at(
                "robot.model".into(),
                model.span(),
                "give either `model` or a `dh` table, not both".into(),
            ));
        }
        (None, None) => {
            return Err(SetupProblem::message(
                "[robot] kind = \"arm\" needs `model = \"ur5-like\"` or a `dh` table".into(),
            ));
        }
    };
    if let Some(t) = &s.hand_to_camera {
        let [tx, ty, tz, rx, ry, rz] = t.get_ref().0;
        let pose = Isometry3::new(Vector3::new(tx, ty, tz), Vector3::new(rx, ry, rz));
        arm = arm
            .with_hand_to_camera(pose)
            .map_err(|e| arm_error("hand_to_camera", t.span(), e))?;
    }
    let joints = arm.joints().len();
    Ok(ReplayRobot {
        kind: "arm",
        kinematics: Arc::new(arm),
        start: vec![0.0; joints],
        configuration_columns: (0..joints).map(|i| (format!("q{}", i + 1), i)).collect(),
    })
}
