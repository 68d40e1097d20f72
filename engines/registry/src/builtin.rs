//! vislink's own schemes, robots and features, registered through the public calls of
//! [`Registry`] as a user's plug-ins are.

use crate::ranges;
use crate::table::ParamError;
use crate::toml_values::Exactly;
use crate::{FeatureContext, Registry, Robot};
use nalgebra::{Isometry3, Vector3};
use serde::Deserialize;
use std::sync::Arc;
use vislink_arm::{Arm, JointKind};
use vislink_closed_form::{ExactMotion, HeldTwist};
use vislink_core::{Feature, FeatureSet, Integrator};
use vislink_features::{InverseDepthCloud, PlanarLine, Points};
use vislink_integrators::{Abm4, Bdf4, Euler, Rk4};
use vislink_robots::{FreeCamera, SuperScout};

/// Registers every built-in.
pub(crate) fn register(registry: &mut Registry) {
    // The table schemes, in table order (schemes::NAMES), then the comparison variants
    // (schemes::VARIANTS).
    let [euler, rk4, abm4, bdf4, held, exact] = crate::schemes::NAMES;
    registry.add_table_scheme(euler, || Box::new(Euler::new()) as Box<dyn Integrator>);
    registry.add_table_scheme(rk4, || Box::new(Rk4::new()) as Box<dyn Integrator>);
    registry.add_table_scheme(abm4, || Box::new(Abm4::new()) as Box<dyn Integrator>);
    registry.add_table_scheme(bdf4, || Box::new(Bdf4::new()) as Box<dyn Integrator>);
    registry.add_table_scheme(held, || Box::new(HeldTwist) as Box<dyn Integrator>);
    registry.add_table_scheme(exact, || Box::new(ExactMotion) as Box<dyn Integrator>);
    let [abm4_cont, bdf4_cont] = crate::schemes::VARIANTS;
    let built = [
        registry
            .add_scheme(abm4_cont, || {
                Box::new(Abm4::carried()) as Box<dyn Integrator>
            })
            .map(drop),
        registry
            .add_scheme(bdf4_cont, || {
                Box::new(Bdf4::carried()) as Box<dyn Integrator>
            })
            .map(drop),
        registry.add_robot("superscout", superscout).map(drop),
        registry.add_robot("camera", free_camera).map(drop),
        registry.add_robot("arm", arm).map(drop),
        registry.add_feature("points", points).map(drop),
        registry.add_feature("lines", lines).map(drop),
        registry
            .add_feature("inverse-depth-points", inverse_depth_points)
            .map(drop),
    ];
    debug_assert!(
        built.iter().all(Result::is_ok),
        "a built-in's name is taken"
    );
    registry.set_log_columns("superscout", &["v", "omega", "varpi", "pan"]);
    registry.set_log_columns("camera", &["vx", "vy", "vz", "wx", "wy", "wz"]);
    registry.set_log_columns("arm", &["qd1", "q1"]);
}

/// `[robot] kind = "superscout"`: `dx`, `cx`, `cy` (m) and optionally `height` (m, default
/// 0: the camera height does not enter the features' motion, math §2.2).
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct SuperScoutParams {
    dx: f64,
    dy: Option<f64>,
    cx: f64,
    cy: f64,
    height: Option<f64>,
}

fn superscout(p: SuperScoutParams) -> Result<Robot, ParamError> {
    let dx = ranges::superscout_dx(p.dx).map_err(|m| ParamError::at("dx", m))?;
    let cx = ranges::offset(p.cx).map_err(|m| ParamError::at("cx", m))?;
    let cy = ranges::offset(p.cy).map_err(|m| ParamError::at("cy", m))?;
    let height = match p.height {
        Some(h) => ranges::offset(h).map_err(|m| ParamError::at("height", m))?,
        None => 0.0,
    };
    let dy = match p.dy {
        Some(d) => ranges::offset(d).map_err(|m| ParamError::at("dy", m))?,
        None => 0.0,
    };
    // x, y, θ are not logged: they start at 0 and are dead-reckoned. Neither J (a function of
    // the pan angle alone) nor the camera's displacement over a period (relative to its pose
    // at the period's start) depends on them. The pan encoder re-anchors entry 3.
    let single =
        SuperScout::new(dx as f32, cx as f32, cy as f32, height as f32)?.with_dy(dy as f32)?;
    Ok(
        Robot::new(SuperScout::new(dx, cx, cy, height)?.with_dy(dy)?)
            .logging(vec![3])
            .with_single_precision(single),
    )
}

/// `[robot] kind = "camera"`: a free-flying camera, no parameters.
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct NoParams {}

fn free_camera(_: NoParams) -> Result<Robot, ParamError> {
    // The pose is not logged; it starts at the identity (J = I does not depend on it).
    Ok(Robot::new(FreeCamera)
        .starting_at(vec![0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0])
        .with_single_precision(FreeCamera))
}

/// `[robot] kind = "arm"`: a serial arm with an eye-in-hand camera ([`vislink_arm::Arm`]),
/// either a named model (`model = "ur5-like"`) or a Denavit–Hartenberg table
/// (`dh = [[θ, d, a, α], ...]`, one row per joint, m and rad; `joints = ["revolute" |
/// "prismatic", ...]`, default all revolute), and optionally the hand-to-camera transform
/// `hand_to_camera = [tx, ty, tz, rx, ry, rz]` (translation in m, rotation vector in rad;
/// default: the model's, or the identity for a table). A log carries the joint velocities
/// `qd1..qdn` as inputs and the joint encoders `q1..qn`, which re-anchor the configuration
/// at every row.
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct ArmParams {
    model: Option<String>,
    dh: Option<Vec<Exactly<4>>>,
    joints: Option<Vec<String>>,
    hand_to_camera: Option<Exactly<6>>,
}

fn arm(p: ArmParams) -> Result<Robot, ParamError> {
    let arm_error = |key: &str, e: vislink_arm::ArmError| ParamError::at(key, e.to_string());
    let mut arm = match (&p.model, &p.dh) {
        (Some(model), None) => match model.as_str() {
            "ur5-like" => Arm::ur5_like(),
            other => {
                return Err(ParamError::at(
                    "model",
                    format!(
                        "unknown arm model `{}` (known: ur5-like)",
                        vislink_core::text::quote(other)
                    ),
                ));
            }
        },
        (None, Some(table)) => {
            let kinds = match &p.joints {
                None => vec![JointKind::Revolute; table.len()],
                Some(names) => names
                    .iter()
                    .map(|n| match n.as_str() {
                        "revolute" => Ok(JointKind::Revolute),
                        "prismatic" => Ok(JointKind::Prismatic),
                        other => Err(ParamError::at(
                            "joints",
                            format!(
                                "unknown joint kind `{}` (known: revolute, prismatic)",
                                vislink_core::text::quote(other)
                            ),
                        )),
                    })
                    .collect::<Result<_, _>>()?,
            };
            let rows: Vec<[f64; 4]> = table.iter().map(|r| r.0).collect();
            Arm::from_table(&kinds, &rows, Isometry3::identity()).map_err(|e| arm_error("dh", e))?
        }
        (Some(_), Some(_)) => {
            return Err(ParamError::at(
                "model",
                "give either `model` or a `dh` table, not both",
            ));
        }
        (None, None) => {
            return Err(ParamError::new(
                "[robot] kind = \"arm\" needs `model = \"ur5-like\"` or a `dh` table",
            ));
        }
    };
    if let Some(Exactly([tx, ty, tz, rx, ry, rz])) = p.hand_to_camera {
        let pose = Isometry3::new(Vector3::new(tx, ty, tz), Vector3::new(rx, ry, rz));
        arm = arm
            .with_hand_to_camera(pose)
            .map_err(|e| arm_error("hand_to_camera", e))?;
    }
    let joints = arm.joints().len();
    Ok(Robot::new(arm).logging((0..joints).collect()))
}

/// A set of features' optional size.
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct CountParams {
    count: Option<usize>,
}

/// The count of a numbered feature: the table's `count`, a simulation's number of target
/// points divided by the points each takes, or the largest `i` of the log columns
/// `<prefix><i>` (bounded by the columns there are: a huge `i` in a short header leaves a
/// column missing, which the replay names).
fn count(
    params: &CountParams,
    context: &FeatureContext<'_>,
    prefixes: &[&str],
    per_item: usize,
) -> usize {
    if let Some(n) = params.count {
        return n;
    }
    if let Some(points) = context.points {
        return points;
    }
    let Some(columns) = context.columns else {
        return 0;
    };
    let largest = columns
        .iter()
        .filter_map(|name| {
            prefixes.iter().find_map(|p| {
                let digits = name.trim().strip_prefix(p)?;
                let ok = !digits.is_empty()
                    && digits.bytes().all(|b| b.is_ascii_digit())
                    && !digits.starts_with('0');
                if ok {
                    digits.parse::<usize>().ok()
                } else {
                    None
                }
            })
        })
        .max()
        .unwrap_or(0);
    largest.min(columns.len() / per_item + 1)
}

/// `points` (the default feature): points with their depth `X<i>, Y<i>, Z<i>` (math §1).
fn points(p: CountParams, context: &FeatureContext<'_>) -> Result<Box<dyn Feature>, ParamError> {
    let n = count(&p, context, &["X", "Y", "Z"], 3);
    Ok(match context.view {
        Some(view) => Box::new(Points::with_view(context.camera, n, Arc::clone(view))),
        None => Box::new(Points::new(context.camera, n)),
    })
}

/// `lines`: image lines with the plane of their 3D line, `rho<i>, theta<i>, a<i>, b<i>, c<i>`
/// (math §11.1).
fn lines(p: CountParams, context: &FeatureContext<'_>) -> Result<Box<dyn Feature>, ParamError> {
    let n = count(&p, context, &["rho", "theta", "a", "b", "c"], 5);
    let members: Vec<Box<dyn Feature>> = (0..n)
        .map(|_| Box::new(PlanarLine::new(context.camera)) as Box<dyn Feature>)
        .collect();
    Ok(Box::new(FeatureSet::numbered(members)))
}

/// `inverse-depth-points`: points in inverse-depth form `X<i>, Y<i>, rho<i>` (math §11.3).
fn inverse_depth_points(
    p: CountParams,
    context: &FeatureContext<'_>,
) -> Result<Box<dyn Feature>, ParamError> {
    let n = count(&p, context, &["X", "Y", "rho"], 3);
    Ok(match context.view {
        Some(view) => Box::new(InverseDepthCloud::with_view(
            context.camera,
            n,
            Arc::clone(view),
        )),
        None => Box::new(InverseDepthCloud::new(context.camera, n)),
    })
}
