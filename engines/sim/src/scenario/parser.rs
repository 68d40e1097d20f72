//! The scenario's parser: its errors, located by key, and the tables read through the
//! registry (`[robot]`, `[controller]`, `[reconstruct]`) or checked on their own
//! (`[failure]`).

use super::raw::{FailureKind, RawEllipse, RawFailure};
use crate::SimError;
use crate::controller::{Saturation, Sigma};
use crate::failure::FailureSchedule;
use crate::reconstruct::{EllipseTarget, FeatureKind, Reconstruct};
use crate::world::{World, ellipse_points};
use nalgebra::{Point3, Vector3};
use toml::de::DeTable;
use vislink_core::Kinematics;
use vislink_core::text::{ShortNumber, quote};
use vislink_registry::camera::CameraModel;
use vislink_registry::config::Quoted;
use vislink_registry::toml_values::Exactly;
use vislink_registry::{FeatureContext, Registry, RegistryError, Robot, Source, Table};

/// Where a key sits in the document: its table (and index, for an array of tables) and
/// its name.
pub(super) struct KeyPath<'a> {
    /// The table and, for an array of tables, its index; `None` for the root table.
    pub(super) table: Option<(&'a str, Option<usize>)>,
    /// The key.
    pub(super) key: &'a str,
}

impl KeyPath<'_> {
    /// `key`, `table.key` or `table[i].key`.
    fn dotted(&self) -> String {
        match self.table {
            None => self.key.to_string(),
            Some((t, None)) => format!("{t}.{}", self.key),
            Some((t, Some(i))) => format!("{t}[{i}].{}", self.key),
        }
    }
}

/// A key of the document's root table.
pub(super) const fn top(key: &str) -> KeyPath<'_> {
    KeyPath { table: None, key }
}

/// A key of table `[table]`.
pub(super) const fn in_table<'a>(table: &'a str, key: &'a str) -> KeyPath<'a> {
    KeyPath {
        table: Some((table, None)),
        key,
    }
}

/// A scenario document being read: its text (for the positions of keys), the file it names
/// in messages, the registry its robot, schemes and features come from, and its parsed
/// tables (which the registry's robot and features read).
pub(super) struct Parser<'a> {
    pub(super) text: &'a str,
    pub(super) file: &'a str,
    pub(super) registry: &'a Registry,
    pub(super) document: DeTable<'a>,
    /// The scenario file's directory (a relative calibration file is relative to it).
    pub(super) base: Option<&'a std::path::Path>,
}

impl Parser<'_> {
    /// The document's text and name.
    fn source(&self) -> Source<'_> {
        Source::new(self.text, self.file)
    }

    /// An error at `path`, placed where the key is written (or at its table's header).
    pub(super) fn error(&self, path: KeyPath<'_>, message: impl Into<String>) -> SimError {
        self.located(self.source().error_at_key(&path.dotted(), &message.into()))
    }

    /// Checks `value` against `ok`, or reports `requirement` at `path`.
    pub(super) fn check<T: Quoted>(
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

    /// The outcome of a shared rule ([`vislink_registry::ranges`]), its message placed at `path`.
    pub(super) fn rule<T>(
        &self,
        path: KeyPath<'_>,
        outcome: Result<T, String>,
    ) -> Result<T, SimError> {
        outcome.map_err(|message| self.error(path, message))
    }

    /// Every one of `values` finite, or an error at `path`.
    pub(super) fn finite(&self, path: KeyPath<'_>, values: &[f64]) -> Result<(), SimError> {
        match values.iter().find(|v| !v.is_finite()) {
            None => Ok(()),
            Some(v) => Err(self.error(path, format!("{} is not a finite number", ShortNumber(*v)))),
        }
    }

    /// The parser's own error (syntax, unknown key, wrong type, a duplicate key), with its
    /// line, column and the key it is about.
    pub(super) fn toml_error(&self, e: &toml::de::Error) -> SimError {
        self.located(self.source().toml_error(e))
    }
}

impl Parser<'_> {
    /// A tools error of this file as the scenario's own: placed at a key, it is a
    /// [`SimError::Scenario`].
    pub(super) fn located(&self, e: RegistryError) -> SimError {
        match e {
            RegistryError::Located {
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
    pub(super) fn table(&self, name: &str) -> Result<Table<'_>, SimError> {
        match Table::of_document(self.source(), &self.document, name) {
            Some(t) => t.map_err(|e| self.located(e)),
            None => Err(self.error(top(name), format!("missing field `{name}`"))),
        }
    }

    /// The `[robot]` table: its `kind` looked up in the registry (which reads the kind's own
    /// keys), and the tools' `start` and `goal`, one value per configuration variable.
    pub(super) fn robot(&self) -> Result<(String, Robot, Vec<f64>, Vec<f64>), SimError> {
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
                e @ RegistryError::UnknownName { .. } => self.located(
                    self.source()
                        .error_at_value("robot.kind", &kind, &e.to_string()),
                ),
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
    pub(super) fn controller(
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

    /// The registered feature `name`, built from the `[reconstruct]` table; refused at its
    /// `feature` key unless it observes from points (the truth and the image noise need it).
    fn registered_feature(
        &self,
        name: &str,
        table: &Table<'_>,
        context: &FeatureContext<'_>,
    ) -> Result<std::sync::Arc<dyn vislink_core::Feature>, SimError> {
        let at = || in_table("reconstruct", "feature");
        let f = self
            .registry
            .feature(name, table, context)
            .map_err(|e| match e {
                RegistryError::UnknownName { known, .. } => self.error(
                    at(),
                    format!(
                        "unknown feature `{}`; known features: ellipse, moments, {known}",
                        quote(name)
                    ),
                ),
                e => self.located(e),
            })?;
        vislink_core::capability::observable(f.as_ref(), crate::reconstruct::TRUTH)
            .map_err(|e| self.error(at(), e.to_string()))?;
        Ok(std::sync::Arc::from(f))
    }

    /// The `[reconstruct]` table: `feature` (`ellipse`, `moments`, or a registered feature,
    /// which reads the rest of the table), the number of `points` on the target's contour
    /// and the `target` ellipse.
    pub(super) fn reconstruct(
        &self,
        ellipses: &[RawEllipse],
        model: &CameraModel,
    ) -> Result<Reconstruct, SimError> {
        let camera = model.camera;
        let view = model.view();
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
        let (kind, least, why) = feature_kind(feature.get_ref());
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
                    view: view.as_ref(),
                };
                Some(self.registered_feature(name, &table, &context)?)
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
        self.target(&ellipses[target], target, points, kind, built, camera)
    }

    /// The reconstructed feature's target: the `target`-th ellipse sampled at `points`.
    fn target(
        &self,
        e: &RawEllipse,
        target: usize,
        points: usize,
        kind: FeatureKind,
        feature: Option<std::sync::Arc<dyn vislink_core::Feature>>,
        camera: vislink_core::Camera,
    ) -> Result<Reconstruct, SimError> {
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
            world: World::new(camera, landmarks),
            feature,
        })
    }

    /// The `[failure]` table: when images are lost over the run's `steps` periods.
    pub(super) fn failure(
        &self,
        raw: &RawFailure,
        steps: usize,
    ) -> Result<FailureSchedule, SimError> {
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

/// The kind of the reconstructed feature `name`, the fewest contour points it needs and why.
fn feature_kind(name: &str) -> (FeatureKind, i64, &'static str) {
    match name {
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
    }
}
