//! The exact world: fixed landmarks, a robot moved exactly, exact projection.

use crate::SimError;
use nalgebra::{Point3, Vector3};
use std::sync::Arc;
use vislink_camera::CalibratedCamera;
use vislink_core::{Camera, ImageView, Kinematics};
use vislink_registry::camera::CameraModel;

/// Fixed 3D landmarks (world frame) seen by a camera.
#[derive(Debug, Clone)]
pub struct World {
    /// The camera the feature states are written in (for a calibrated camera, its
    /// [`feature_camera`](CalibratedCamera::feature_camera)).
    pub camera: Camera,
    /// The calibrated camera, if the scenario has one: the exact world projects through its
    /// lens into its raw image (visibility, and the image noise in raw pixels).
    pub calibrated: Option<Arc<CalibratedCamera>>,
    /// Landmark points, world frame, metres.
    pub landmarks: Vec<Point3<f64>>,
}

/// The same camera parameters (the same calibrated camera object) and landmarks.
impl PartialEq for World {
    fn eq(&self, other: &Self) -> bool {
        let same_lens = match (&self.calibrated, &other.calibrated) {
            (None, None) => true,
            (Some(a), Some(b)) => Arc::ptr_eq(a, b),
            _ => false,
        };
        self.camera == other.camera && same_lens && self.landmarks == other.landmarks
    }
}

impl World {
    /// The landmarks seen by the ideal camera `camera`.
    pub fn new(camera: Camera, landmarks: Vec<Point3<f64>>) -> Self {
        World {
            camera,
            calibrated: None,
            landmarks,
        }
    }

    /// The landmarks seen by the camera of a `[camera]` table.
    pub fn calibrated(model: CameraModel, landmarks: Vec<Point3<f64>>) -> Self {
        World {
            camera: model.camera,
            calibrated: model.calibrated,
            landmarks,
        }
    }

    /// The image view of a calibrated camera, for the point features (`None` for the ideal
    /// camera, whose rectangle they test themselves).
    pub fn view(&self) -> Option<Arc<dyn ImageView>> {
        self.calibrated
            .as_ref()
            .map(|c| Arc::clone(c) as Arc<dyn ImageView>)
    }

    /// The points-with-depth state `(X_i, Y_i, z_i)` of every landmark seen from the camera
    /// of `kinematics` in configuration `q`: the landmarks expressed in the camera frame by
    /// the forward kinematics `T_wc(q)⁻¹`, then projected exactly (math §1.1).
    ///
    /// # Errors
    /// A landmark on or behind the camera, or an invalid configuration.
    pub fn observe(
        &self,
        kinematics: &dyn Kinematics,
        q: &[f64],
        t: f64,
        out: &mut [f64],
    ) -> Result<(), SimError> {
        let world_to_camera = kinematics.camera_pose(q)?.inverse();
        vislink_core::CoreError::check_len("observed state", 3 * self.landmarks.len(), out)?;
        let f = self.camera.focal_px();
        for (index, (landmark, s)) in self
            .landmarks
            .iter()
            .zip(out.chunks_exact_mut(3))
            .enumerate()
        {
            let p = world_to_camera * landmark;
            if p.z.is_nan() || p.z <= 0.0 {
                return Err(SimError::LandmarkBehindCamera {
                    index,
                    t,
                    depth: p.z,
                });
            }
            s[0] = f * p.x / p.z;
            s[1] = f * p.y / p.z;
            s[2] = p.z;
        }
        Ok(())
    }
}

/// A robot's exact configurations at the control instants `t_k = t_0 + k Ts` under inputs
/// held per period: `q_{k+1} = advance(q_k, q_dot_k, Ts)` (exact for robots whose
/// [`Kinematics::advance`] is exact, as the Super-Scout's arc and the free camera's
/// exponential are).
///
/// # Errors
/// Invalid inputs or configurations.
pub fn configurations(
    kinematics: &dyn Kinematics,
    start: &[f64],
    inputs: &[Vec<f64>],
    period: f64,
) -> Result<Vec<Vec<f64>>, SimError> {
    let mut out = Vec::with_capacity(inputs.len() + 1);
    out.push(start.to_vec());
    for u in inputs {
        let mut next = vec![0.0; start.len()];
        kinematics.advance(
            out.last().map(Vec::as_slice).unwrap_or(start),
            u,
            period,
            &mut next,
        )?;
        out.push(next);
    }
    Ok(out)
}

impl World {
    /// Checks that every landmark is visible from the camera of `kinematics` in
    /// configuration `q`: strictly in front of the camera and, if the camera has an image
    /// size, projecting inside the image ([`Camera::is_visible`]).
    ///
    /// # Errors
    /// [`SimError::LandmarkOutOfView`] naming the first landmark that is not visible, with
    /// the raw pixel it projects to and its depth; or an invalid configuration.
    pub fn check_visible(
        &self,
        kinematics: &dyn Kinematics,
        q: &[f64],
        step: usize,
        t: f64,
    ) -> Result<(), SimError> {
        let world_to_camera = kinematics.camera_pose(q)?.inverse();
        let (u0, v0) = self.camera.principal_point();
        for (index, landmark) in self.landmarks.iter().enumerate() {
            let p = world_to_camera * landmark;
            let (visible, (u, v)) = match &self.calibrated {
                Some(camera) => match camera.project(&p) {
                    Ok((u, v)) => (camera.is_visible(u, v), (u, v)),
                    Err(_) => (false, (f64::NAN, f64::NAN)),
                },
                None => (
                    self.camera.is_visible(&p),
                    match self.camera.project(&p) {
                        Some((x, y)) => (x + u0, y + v0),
                        None => (f64::NAN, f64::NAN),
                    },
                ),
            };
            if !visible {
                return Err(SimError::LandmarkOutOfView {
                    index,
                    step,
                    t,
                    u,
                    v,
                    depth: p.z,
                });
            }
        }
        Ok(())
    }
}

/// `count` points on a planar ellipse-shaped target (world frame, metres): centre
/// `centre`, plane normal `facing` (the side the target is seen from), semi-axis
/// `semi_axes.0` along the horizontal direction `u = facing × z_up` (normalized) and
/// `semi_axes.1` along `w = u × facing` (vertical when `facing` is horizontal). Point `i`
/// is `centre + a cos(α_i) u + b sin(α_i) w`, `α_i = phase + 2π i / count`.
///
/// # Errors
/// [`SimError::InvalidTarget`] for a `facing` that is zero, non-finite or vertical, a
/// non-positive semi-axis, or fewer than one point.
pub fn ellipse_points(
    centre: Point3<f64>,
    facing: Vector3<f64>,
    semi_axes: (f64, f64),
    count: usize,
    phase: f64,
) -> Result<Vec<Point3<f64>>, SimError> {
    let invalid = |what: &str| Err(SimError::InvalidTarget(what.to_string()));
    if count == 0 {
        return invalid("an ellipse needs at least one point");
    }
    if !(semi_axes.0 > 0.0
        && semi_axes.1 > 0.0
        && semi_axes.0.is_finite()
        && semi_axes.1.is_finite())
    {
        return invalid("the semi-axes must be finite and positive");
    }
    if !centre
        .coords
        .iter()
        .chain(facing.iter())
        .all(|c| c.is_finite())
        || !phase.is_finite()
    {
        return invalid("centre, facing and phase must be finite");
    }
    let n = match facing.try_normalize(1e-12) {
        Some(n) => n,
        None => return invalid("the facing direction is zero"),
    };
    let u = match n.cross(&Vector3::z()).try_normalize(1e-9) {
        Some(u) => u,
        None => return invalid("the facing direction is vertical (the target must not lie flat)"),
    };
    let w = u.cross(&n);
    Ok((0..count)
        .map(|i| {
            let alpha = phase + std::f64::consts::TAU * i as f64 / count as f64;
            centre + u * (semi_axes.0 * alpha.cos()) + w * (semi_axes.1 * alpha.sin())
        })
        .collect())
}
