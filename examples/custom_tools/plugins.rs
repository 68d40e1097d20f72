// The three plug-ins of the book's tutorials, as the chapters write them, and their
// registration: the module of examples/custom_tools/main.rs (also compiled by the tests and
// by the book's chapter "Your plug-ins in every tool").

use serde::Deserialize;
use vislink::core::{PartNoun, System, sinc};
use vislink::nalgebra::{
    Isometry3, Matrix3, Point3, Rotation3, Translation3, UnitQuaternion, Vector3,
};
use vislink::{
    ComponentKind, CoreError, ExactKinematics, Feature, FeatureContext, Integrator, Kinematics,
    ObservableFeature, ParamError, Registry, RigidFeature, Robot, Twist,
};

/// Ralston's RK3 (book: "Swapping integrators").
#[derive(Default)]
pub struct Ralston3 {
    k1: Vec<f64>,
    k2: Vec<f64>,
    k3: Vec<f64>,
    probe: Vec<f64>,
}

impl Integrator for Ralston3 {
    fn name(&self) -> String {
        "ralston3".into()
    }
    fn order(&self) -> Option<u32> {
        Some(3)
    }
    fn prepare(&mut self, dim: usize) {
        for buffer in [&mut self.k1, &mut self.k2, &mut self.k3, &mut self.probe] {
            buffer.resize(dim, 0.0);
        }
    }
    fn restart(&mut self) {}
    // The stages written index by index, as the book's formula is.
    #[allow(clippy::needless_range_loop)]
    fn step(
        &mut self,
        sys: &mut dyn System,
        t: f64,
        h: f64,
        psi: &mut [f64],
    ) -> Result<(), CoreError> {
        CoreError::check_len("state", self.k1.len(), psi)?;
        sys.rate(t, psi, &mut self.k1)?;
        for i in 0..psi.len() {
            self.probe[i] = psi[i] + 0.5 * h * self.k1[i];
        }
        sys.rate(t + 0.5 * h, &self.probe, &mut self.k2)?;
        for i in 0..psi.len() {
            self.probe[i] = psi[i] + 0.75 * h * self.k2[i];
        }
        sys.rate(t + 0.75 * h, &self.probe, &mut self.k3)?;
        for i in 0..psi.len() {
            psi[i] += h * (2.0 * self.k1[i] + 3.0 * self.k2[i] + 4.0 * self.k3[i]) / 9.0;
        }
        Ok(())
    }
}

/// A pan-tilt head on a holonomic base (book: "Adding a robot").
#[derive(Clone, Copy)]
pub struct PanTiltBase {
    /// Height of the pan and tilt axes above the base, m.
    pub h: f64,
    /// Optical centre ahead of the axes, m.
    pub d: f64,
}

impl PanTiltBase {
    fn columns(&self, q: &[f64]) -> [[f64; 5]; 6] {
        let (sp, cp) = q[3].sin_cos();
        let (st, ct) = q[4].sin_cos();
        let d = self.d;
        [
            [sp, -cp, -d * ct, -d * ct, 0.0],
            [cp * st, sp * st, 0.0, 0.0, -d],
            [cp * ct, sp * ct, 0.0, 0.0, 0.0],
            [0.0, 0.0, 0.0, 0.0, 1.0],
            [0.0, 0.0, -ct, -ct, 0.0],
            [0.0, 0.0, st, st, 0.0],
        ]
    }
}

impl Kinematics for PanTiltBase {
    fn name(&self) -> String {
        "pan-tilt base".into()
    }
    fn input_dim(&self) -> usize {
        5
    }
    fn configuration_dim(&self) -> usize {
        5
    }
    fn input_name(&self, i: usize) -> String {
        ["u", "w", "omega", "pan_rate", "tilt_rate"][i].into()
    }
    fn configuration_name(&self, i: usize) -> String {
        ["x", "y", "theta", "pan", "tilt"][i].into()
    }
    fn jacobian(&self, q: &[f64], out: &mut [f64]) -> Result<(), CoreError> {
        self.check_configuration(q)?;
        CoreError::check_len("Jacobian output", 30, out)?;
        for (row, values) in self.columns(q).iter().enumerate() {
            out[5 * row..5 * row + 5].copy_from_slice(values);
        }
        Ok(())
    }
    fn twist(&self, q: &[f64], q_dot: &[f64]) -> Result<Twist, CoreError> {
        self.check_configuration(q)?;
        self.check_inputs(q_dot)?;
        let j = self.columns(q);
        Ok(Twist::from_array(
            j.map(|row| (0..5).map(|c| row[c] * q_dot[c]).sum()),
        ))
    }
    fn advance(&self, q: &[f64], q_dot: &[f64], t: f64, out: &mut [f64]) -> Result<(), CoreError> {
        self.check_configuration(q)?;
        self.check_inputs(q_dot)?;
        let a = q_dot[2] * t;
        let (c1, c2) = (t * sinc(a), t * (0.5 * a).sin() * sinc(0.5 * a));
        let (fwd, left) = (c1 * q_dot[0] - c2 * q_dot[1], c2 * q_dot[0] + c1 * q_dot[1]);
        let (s, c) = q[2].sin_cos();
        out.copy_from_slice(&[
            q[0] + c * fwd - s * left,
            q[1] + s * fwd + c * left,
            q[2] + a,
            q[3] + q_dot[3] * t,
            q[4] + q_dot[4] * t,
        ]);
        Ok(())
    }
    fn camera_pose(&self, q: &[f64]) -> Result<Isometry3<f64>, CoreError> {
        self.check_configuration(q)?;
        let r0 = Matrix3::from_columns(&[
            Vector3::new(0.0, -1.0, 0.0),
            Vector3::new(0.0, 0.0, -1.0),
            Vector3::new(1.0, 0.0, 0.0),
        ]);
        let r0 = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(r0));
        let rotation = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), q[2] + q[3])
            * r0
            * UnitQuaternion::from_axis_angle(&Vector3::x_axis(), q[4]);
        let centre = Vector3::new(q[0], q[1], self.h) + rotation * Vector3::new(0.0, 0.0, self.d);
        Ok(Isometry3::from_parts(Translation3::from(centre), rotation))
    }

    fn exact(&self) -> Option<&dyn ExactKinematics> {
        Some(self)
    }
}

impl ExactKinematics for PanTiltBase {
    fn displacement(&self, q: &[f64], q_dot: &[f64], t: f64) -> Result<Isometry3<f64>, CoreError> {
        let mut end = [0.0; 5];
        self.advance(q, q_dot, t, &mut end)?;
        Ok(self.camera_pose(q)?.inverse() * self.camera_pose(&end)?)
    }
}

/// One point in inverse-depth form (book: "Implementing a custom feature").
pub struct InverseDepthPoint {
    /// Focal length, px.
    pub f: f64,
}

impl Feature for InverseDepthPoint {
    fn name(&self) -> String {
        "inverse-depth point".into()
    }
    fn dim(&self) -> usize {
        3
    }
    fn component_kind(&self, i: usize) -> ComponentKind {
        if i == 2 {
            ComponentKind::Hidden
        } else {
            ComponentKind::Measured
        }
    }
    fn component_name(&self, i: usize) -> String {
        ["X", "Y", "rho"][i].into()
    }
    // Messages and summaries speak of it as "1 point", "point 1 left the image".
    fn part_noun(&self) -> PartNoun {
        PartNoun::new("point", "points")
    }
    fn check_state(&self, s: &[f64]) -> Result<(), CoreError> {
        CoreError::check_len("state", 3, s)?;
        CoreError::check_finite("state", s)?;
        if s[2] < 0.0 {
            return Err(CoreError::InvalidParameter {
                what: "inverse depth rho (1/m)",
                value: s[2],
                requirement: "must be >= 0 (the point is in front of the camera)",
            });
        }
        Ok(())
    }
    // `rate` is the trait's default, `L v` from `interaction`.
    fn interaction(&self, s: &[f64], out: &mut [f64]) -> Result<(), CoreError> {
        let (f, x, y, rho) = (self.f, s[0], s[1], s[2]);
        out.copy_from_slice(&[
            -f * rho,
            0.0,
            x * rho,
            x * y / f,
            -(f + x * x / f),
            y,
            0.0,
            -f * rho,
            y * rho,
            f + y * y / f,
            -x * y / f,
            -x,
            0.0,
            0.0,
            rho * rho,
            rho * y / f,
            -rho * x / f,
            0.0,
        ]);
        Ok(())
    }

    fn rigid(&self) -> Option<&dyn RigidFeature> {
        Some(self)
    }

    fn observable(&self) -> Option<&dyn ObservableFeature> {
        Some(self)
    }
}

impl RigidFeature for InverseDepthPoint {
    fn displace(&self, s: &mut [f64], motion: &Isometry3<f64>) -> Result<(), CoreError> {
        let z = 1.0 / s[2];
        let p =
            motion.inverse_transform_point(&Point3::new(s[0] * z / self.f, s[1] * z / self.f, z));
        if p.z <= 0.0 {
            return Err(CoreError::NonPositiveDepth {
                index: 0,
                depth: p.z,
            });
        }
        s.copy_from_slice(&[self.f * p.x / p.z, self.f * p.y / p.z, 1.0 / p.z]);
        Ok(())
    }
}

impl ObservableFeature for InverseDepthPoint {
    fn observe(&self, points: &[Point3<f64>], s: &mut [f64]) -> Result<(), CoreError> {
        let [p] = points else {
            return Err(CoreError::DimensionMismatch {
                what: "points",
                expected: 1,
                got: points.len(),
            });
        };
        s.copy_from_slice(&[self.f * p.x / p.z, self.f * p.y / p.z, 1.0 / p.z]);
        Ok(())
    }
}

/// The `[robot]` keys of `kind = "pan-tilt"`.
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct PanTiltParams {
    /// Height of the pan and tilt axes above the base, m.
    h: f64,
    /// Optical centre ahead of the axes, m.
    d: f64,
}

/// The feature's table has no key of its own.
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct NoParams {}

/// The built-ins and the three plug-ins, under the names the tools know them by.
pub fn registry() -> Result<Registry, vislink::registry::RegistryError> {
    let mut registry = Registry::builtin();
    registry.add_scheme("ralston3", || Box::new(Ralston3::default()))?;
    registry.add_robot("pan-tilt", |p: PanTiltParams| {
        if !(p.h.is_finite() && p.d.is_finite() && p.d >= 0.0) {
            return Err(ParamError::at(
                "d",
                "the offset must be finite and non-negative",
            ));
        }
        Ok(Robot::new(PanTiltBase { h: p.h, d: p.d }))
    })?;
    registry.add_feature(
        "inverse-depth-point",
        |_: NoParams, c: &FeatureContext<'_>| {
            Ok(Box::new(InverseDepthPoint {
                f: c.camera.focal_px(),
            }))
        },
    )?;
    Ok(registry)
}
