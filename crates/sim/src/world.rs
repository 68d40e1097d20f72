//! The exact world: fixed landmarks, a robot moved exactly, exact projection.

use crate::SimError;
use nalgebra::Point3;
use vislink_core::{Camera, Kinematics};

/// Fixed 3D landmarks (world frame) seen by a camera.
#[derive(Debug, Clone, PartialEq)]
pub struct World {
    /// The camera (intrinsics).
    pub camera: Camera,
    /// Landmark points, world frame, metres.
    pub landmarks: Vec<Point3<f64>>,
}

impl World {
    /// The points-with-depth state `(X_i, Y_i, z_i)` of every landmark seen from the camera
    /// of `kinematics` in configuration `q`: the landmarks expressed in the camera frame by
    /// the forward kinematics `T_wc(q)⁻¹`, then projected exactly (MATH.md §1.1).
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
