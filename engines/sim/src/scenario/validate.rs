//! The scenario's validation, one step per part of the file, in the order its errors are
//! reported: the timing, the schemes, the noise, the robot, the camera, the landmarks, the
//! reconstructed feature, the controller, the failure schedule, the blackout sway, the
//! faults and the baselines; then the views from the start and the goal.

use super::parser::Parser;
use super::parser::{KeyPath, in_table, top};
use super::raw::{RawBlackout, RawEllipse, RawPoint, RawPrecision, RawScenario, RawTwist};
use super::{Baseline, Scenario};
use crate::SimError;
use crate::noise::{ImageFault, RawFault};
use crate::world::{World, ellipse_points};
use nalgebra::{Point3, Vector3};
use vislink_core::TwistMode;
use vislink_core::text::quote;
use vislink_registry::camera::{CameraModel, IdealKeys, read_camera};
use vislink_registry::noise::{Noise, RawNoise};
use vislink_registry::precision::Precision;
use vislink_registry::toml_values::Exactly;
use vislink_registry::{RegistryError, Robot, ranges};

/// The run's timing: the control period (s), the number of periods, the sub-steps per
/// period and how the twist is held over a period.
struct Timing {
    period: f64,
    steps: usize,
    substeps: usize,
    twist_mode: TwistMode,
}

impl Parser<'_> {
    /// The validated scenario of `raw`, or the first error in the order of the steps.
    pub(super) fn validate(&self, raw: RawScenario) -> Result<Scenario, SimError> {
        let Timing {
            period,
            steps,
            substeps,
            twist_mode,
        } = self.timing(&raw)?;
        let schemes = self.schemes(raw.schemes, raw.noise.is_none())?;
        let noise = self.noise(raw.noise.as_ref())?;

        let (robot_kind, robot, start, goal) = self.robot()?;
        let precision = self.precision(raw.precision, &schemes, &robot_kind, &robot)?;

        let model = self.camera()?;
        let landmarks = self.landmarks(&raw.ellipse, &raw.point)?;
        let landmarks_len = landmarks.len();
        let reconstruct = match &raw.reconstruct {
            Some(_) => Some(self.reconstruct(&raw.ellipse, &model)?),
            None => None,
        };
        let world = World::calibrated(model, landmarks);

        let (lambda, saturation, sigma, tolerance_px) =
            self.controller(robot.kinematics.as_ref())?;

        let failure = self.failure(&raw.failure, steps)?;
        let sway = self.sway(raw.blackout.as_ref(), robot.kinematics.input_dim())?;
        let faults = self.faults(&raw.fault, steps, landmarks_len)?;
        self.baselines(&raw.baselines)?;

        let scenario = Scenario {
            name: raw.name.unwrap_or_else(|| "scenario".into()),
            description: raw.description.unwrap_or_default(),
            source: self.file.to_string(),
            period,
            steps,
            substeps,
            twist_mode,
            precision,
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
        self.views(&scenario)?;
        Ok(scenario)
    }

    /// `period`, `duration` (a whole number of periods, rounded), `substeps` and `twist`.
    fn timing(&self, raw: &RawScenario) -> Result<Timing, SimError> {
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
        let substeps = self.rule(top("substeps"), ranges::substeps(raw.substeps))?;
        let twist_mode = match raw.twist {
            RawTwist::Constant => TwistMode::Constant,
            RawTwist::Varying => TwistMode::Varying,
        };
        Ok(Timing {
            period,
            steps,
            substeps,
            twist_mode,
        })
    }

    /// `precision`: with `f32`, every listed scheme and the robot must have an `f32`
    /// version.
    fn precision(
        &self,
        raw: RawPrecision,
        schemes: &[String],
        robot_kind: &str,
        robot: &Robot,
    ) -> Result<Precision, SimError> {
        if let RawPrecision::F64 = raw {
            return Ok(Precision::F64);
        }
        let refused = schemes
            .iter()
            .find_map(|name| vislink_registry::schemes::single(name).err())
            .or_else(|| {
                robot
                    .single
                    .is_none()
                    .then(|| RegistryError::NoSinglePrecision {
                        what: "robot kind",
                        name: robot_kind.to_string(),
                    })
            });
        match refused {
            Some(e) => Err(self.error(top("precision"), e.to_string())),
            None => Ok(Precision::F32),
        }
    }

    /// `schemes` (the registry's defaults when absent): each registered and listed once, and
    /// no filter (`ekf`) in a `noiseless` scenario.
    fn schemes(
        &self,
        listed: Option<Vec<String>>,
        noiseless: bool,
    ) -> Result<Vec<String>, SimError> {
        let schemes = match listed {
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
                    format!("scheme `{}` is listed twice", quote(name)),
                ));
            }
            vislink_registry::noise::check_scheme(self.registry, name)
                .map_err(|e| self.error(top("schemes"), e.to_string()))?;
            if noiseless && vislink_registry::noise::predictor(name).is_some() {
                let e = RegistryError::FilterNeedsNoise { name: name.clone() };
                return Err(self.error(top("schemes"), e.to_string()));
            }
        }
        Ok(schemes)
    }

    /// The `[noise]` table, if any.
    fn noise(&self, raw: Option<&RawNoise>) -> Result<Option<Noise>, SimError> {
        match raw {
            Some(n) => {
                Ok(Some(n.validate().map_err(|p| {
                    self.error(in_table("noise", p.key), p.message)
                })?))
            }
            None => Ok(None),
        }
    }

    /// The `[camera]` table: the ideal camera (`f`, `width`, `height`, the principal point
    /// at the image's centre) or a calibrated one (inline keys or a camera_info file).
    fn camera(&self) -> Result<CameraModel, SimError> {
        let table = self.table("camera")?;
        read_camera(&table, IdealKeys::Scenario, self.base).map_err(|e| self.located(e))
    }

    /// The landmarks: the points of every `[[ellipse]]`, then every `[[point]]`; at least 2.
    fn landmarks(
        &self,
        ellipses: &[RawEllipse],
        points: &[RawPoint],
    ) -> Result<Vec<Point3<f64>>, SimError> {
        let mut landmarks = Vec::new();
        for (i, e) in ellipses.iter().enumerate() {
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
        for (i, p) in points.iter().enumerate() {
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
        Ok(landmarks)
    }

    /// `[blackout] sway`, if any: one `[amplitude, period]` per input of the robot.
    fn sway(
        &self,
        raw: Option<&RawBlackout>,
        inputs: usize,
    ) -> Result<Option<Vec<[f64; 2]>>, SimError> {
        let Some(b) = raw else {
            return Ok(None);
        };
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
        Ok(Some(b.sway.iter().map(|e| e.0).collect()))
    }

    /// The `[[fault]]` tables, each within the run's `steps` and its `landmarks`, sorted by
    /// step.
    fn faults(
        &self,
        raw: &[RawFault],
        steps: usize,
        landmarks: usize,
    ) -> Result<Vec<ImageFault>, SimError> {
        let mut faults = Vec::with_capacity(raw.len());
        for (i, f) in raw.iter().enumerate() {
            let fault = f.validate(steps, landmarks).map_err(|p| {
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
        Ok(faults)
    }

    /// `baselines`: each listed once.
    fn baselines(&self, baselines: &[Baseline]) -> Result<(), SimError> {
        for (i, b) in baselines.iter().enumerate() {
            if baselines[..i].contains(b) {
                return Err(self.error(
                    top("baselines"),
                    format!("baseline `{}` is listed twice", b.name()),
                ));
            }
        }
        Ok(())
    }

    /// Every landmark in view from the start and the goal, and a goal view the controller
    /// can use.
    fn views(&self, scenario: &Scenario) -> Result<(), SimError> {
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
        Ok(())
    }
}
