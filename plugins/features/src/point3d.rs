//! 3D points in the camera frame (ViSP's `vpFeaturePoint3D`): the fourth feature family,
//! added through the public [`Feature`] trait only.

use nalgebra::{Isometry3, Point3, Vector3};
use vislink_core::{
    BlockLayout, ComponentKind, CoreError, Feature, ObservableFeature, PartNoun, RigidFeature,
    Twist,
};

/// `n` points given by their camera-frame coordinates `(x, y, z)` (metres), e.g. from a pose
/// estimate or a depth camera: state `(x_1, y_1, z_1, ..., x_n, y_n, z_n)`, all measured.
///
/// A world-fixed point moves as `ṗ = −V − Ω × p` (math eq. 0.1), so
/// `L = [−I₃ | [p]×]` and `∂ṗ/∂p = −[Ω]×` (3×3 blocks, [`BlockLayout::Uniform`]`(3)`).
/// [`displace`](RigidFeature::displace) is exact: `p_new = motion⁻¹ p_old`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CameraPoints {
    count: usize,
}

impl CameraPoints {
    /// `count` camera-frame points.
    pub fn new(count: usize) -> Self {
        CameraPoints { count }
    }

    /// Number of points.
    pub fn count(&self) -> usize {
        self.count
    }
}

impl Feature for CameraPoints {
    fn part_noun(&self) -> PartNoun {
        PartNoun::new("point", "points")
    }

    /// None: the measured components are camera-frame coordinates in metres, not pixels.
    fn image_points(&self, _state: &[f64], _visit: &mut dyn FnMut(usize, f64, f64)) {}

    fn name(&self) -> String {
        format!("camera-points({})", self.count)
    }

    fn dim(&self) -> usize {
        3 * self.count
    }

    fn component_kind(&self, _index: usize) -> ComponentKind {
        ComponentKind::Measured
    }

    fn component_name(&self, index: usize) -> String {
        format!("{}{}", ["x", "y", "z"][index % 3], index / 3 + 1)
    }

    fn check_state(&self, state: &[f64]) -> Result<(), CoreError> {
        CoreError::check_len("state", self.dim(), state)?;
        CoreError::check_finite("state", state)
    }

    fn rate(&self, state: &[f64], twist: &Twist, out: &mut [f64]) -> Result<(), CoreError> {
        CoreError::check_len("state", self.dim(), state)?;
        CoreError::check_len("rate output", self.dim(), out)?;
        for (s, o) in state.chunks_exact(3).zip(out.chunks_exact_mut(3)) {
            let p = Vector3::new(s[0], s[1], s[2]);
            let r = -twist.linear - twist.angular.cross(&p);
            o.copy_from_slice(r.as_slice());
        }
        Ok(())
    }

    fn interaction(&self, state: &[f64], out: &mut [f64]) -> Result<(), CoreError> {
        CoreError::check_len("state", self.dim(), state)?;
        CoreError::check_len("interaction output", 6 * self.dim(), out)?;
        for (s, rows) in state.chunks_exact(3).zip(out.chunks_exact_mut(18)) {
            let (x, y, z) = (s[0], s[1], s[2]);
            rows.copy_from_slice(&[
                -1.0, 0.0, 0.0, 0.0, -z, y, //
                0.0, -1.0, 0.0, z, 0.0, -x, //
                0.0, 0.0, -1.0, -y, x, 0.0,
            ]);
        }
        Ok(())
    }

    fn jacobian_layout(&self) -> BlockLayout<'_> {
        BlockLayout::Uniform(3)
    }

    fn rate_jacobian_scratch(&self) -> usize {
        0
    }

    /// `∂ṗ/∂p = −[Ω]×` per point.
    fn rate_jacobian(
        &self,
        state: &[f64],
        twist: &Twist,
        out: &mut [f64],
        _scratch: &mut [f64],
    ) -> Result<(), CoreError> {
        CoreError::check_len("state", self.dim(), state)?;
        CoreError::check_len("rate Jacobian output", 9 * self.count, out)?;
        let [_, _, _, wx, wy, wz] = twist.to_array();
        for b in out.chunks_exact_mut(9) {
            b.copy_from_slice(&[0.0, wz, -wy, -wz, 0.0, wx, wy, -wx, 0.0]);
        }
        Ok(())
    }

    fn rigid(&self) -> Option<&dyn RigidFeature> {
        Some(self)
    }

    fn observable(&self) -> Option<&dyn ObservableFeature> {
        Some(self)
    }
}

impl RigidFeature for CameraPoints {
    fn displace(&self, state: &mut [f64], motion: &Isometry3<f64>) -> Result<(), CoreError> {
        CoreError::check_len("state", self.dim(), state)?;
        for s in state.chunks_exact_mut(3) {
            let p = motion.inverse_transform_point(&Point3::new(s[0], s[1], s[2]));
            s.copy_from_slice(p.coords.as_slice());
        }
        Ok(())
    }
}

impl ObservableFeature for CameraPoints {
    /// The points' coordinates themselves.
    fn observe(&self, points: &[Point3<f64>], state: &mut [f64]) -> Result<(), CoreError> {
        if points.len() != self.count {
            return Err(CoreError::DimensionMismatch {
                what: "camera-frame points",
                expected: self.count,
                got: points.len(),
            });
        }
        CoreError::check_len("state", self.dim(), state)?;
        for (p, s) in points.iter().zip(state.chunks_exact_mut(3)) {
            s.copy_from_slice(&[p.x, p.y, p.z]);
        }
        Ok(())
    }
}
