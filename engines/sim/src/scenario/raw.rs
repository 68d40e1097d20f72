//! The scenario file as the TOML parser reads it: the serde shapes of its tables, before
//! any value is checked.

use super::Baseline;
use crate::noise::RawFault;
use serde::Deserialize;
use serde::de::IgnoredAny;
use vislink_registry::noise::RawNoise;
use vislink_registry::toml_values::{Exactly, exactly};

/// The file's top level.
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawScenario {
    pub(super) name: Option<String>,
    pub(super) description: Option<String>,
    pub(super) period: f64,
    pub(super) duration: f64,
    #[serde(default = "default_substeps")]
    pub(super) substeps: i64,
    #[serde(default)]
    pub(super) twist: RawTwist,
    #[serde(default)]
    pub(super) precision: RawPrecision,
    pub(super) schemes: Option<Vec<String>>,
    #[serde(default)]
    pub(super) baselines: Vec<Baseline>,
    /// Read from the document by the registry's robot ([`Parser::robot`](super::parser::Parser::robot)).
    #[serde(rename = "robot")]
    _robot: IgnoredAny,
    /// Read from the document by `vislink_registry::camera::read_camera` (its keys depend on
    /// the kind of camera).
    #[serde(rename = "camera")]
    pub(super) _camera: serde::de::IgnoredAny,
    #[serde(default)]
    pub(super) ellipse: Vec<RawEllipse>,
    #[serde(default)]
    pub(super) point: Vec<RawPoint>,
    /// Read from the document with the robot's input limits ([`Parser::controller`](super::parser::Parser::controller)).
    #[serde(rename = "controller")]
    _controller: IgnoredAny,
    pub(super) failure: RawFailure,
    pub(super) reconstruct: Option<IgnoredAny>,
    pub(super) noise: Option<RawNoise>,
    #[serde(default)]
    pub(super) fault: Vec<RawFault>,
    pub(super) blackout: Option<RawBlackout>,
}

/// `[blackout]`: the study's inputs once the reference run's are spent.
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawBlackout {
    pub(super) sway: Vec<Exactly<2>>,
}

/// `substeps` when absent.
fn default_substeps() -> i64 {
    10
}

/// `twist`: held over the period or re-evaluated per sub-step.
#[derive(Deserialize, Default, Clone, Copy)]
#[serde(rename_all = "kebab-case")]
pub(super) enum RawTwist {
    Constant,
    #[default]
    Varying,
}

/// `precision`: the estimators' scalar.
#[derive(Deserialize, Default, Clone, Copy)]
pub(super) enum RawPrecision {
    #[default]
    #[serde(rename = "f64")]
    F64,
    #[serde(rename = "f32")]
    F32,
}

/// `[[ellipse]]`: a planar elliptic target sampled as landmark points.
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawEllipse {
    #[serde(deserialize_with = "exactly")]
    pub(super) centre: [f64; 3],
    #[serde(deserialize_with = "exactly")]
    pub(super) facing: [f64; 3],
    #[serde(deserialize_with = "exactly")]
    pub(super) semi_axes: [f64; 2],
    pub(super) points: i64,
    #[serde(default)]
    pub(super) phase: f64,
}

/// `[[point]]`: one landmark point.
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawPoint {
    #[serde(deserialize_with = "exactly")]
    pub(super) at: [f64; 3],
}

/// `[failure]`: when images are lost.
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawFailure {
    pub(super) kind: FailureKind,
    pub(super) step: Option<i64>,
    pub(super) windows: Option<Vec<Exactly<2, i64>>>,
    pub(super) every: Option<i64>,
}

/// `[failure] kind`.
#[derive(Deserialize, Clone, Copy, PartialEq, Eq)]
#[serde(rename_all = "kebab-case")]
pub(super) enum FailureKind {
    None,
    From,
    Windows,
    SlowCamera,
}
