//! A serial arm from Denavit–Hartenberg parameters with an eye-in-hand camera.

use crate::ArmError;
use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use std::f64::consts::FRAC_PI_2;
use vislink_core::{CoreError, ExactKinematics, Kinematics, Twist};

/// Tolerance on `|q| − 1` for the unit quaternions of the base pose and the camera mount.
const UNIT_TOLERANCE: f64 = 1e-9;

/// Whether a joint turns about or slides along its axis `z_{i−1}`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum JointKind {
    /// The joint value (rad) is added to the DH angle `θ_i`.
    Revolute,
    /// The joint value (m) is added to the DH offset `d_i`.
    Prismatic,
}

/// One joint and its link, in the standard (distal) Denavit–Hartenberg convention: the
/// transform from frame `i − 1` to frame `i` is
///
/// ```text
/// A_i = Rot_z(θ_i) · Trans_z(d_i) · Trans_x(a_i) · Rot_x(α_i)
/// ```
///
/// and joint `i` moves along or about the axis `z_{i−1}` of the previous frame. For a
/// [`JointKind::Revolute`] joint `θ_i = theta + q_i` (so `theta` is the joint's zero
/// offset); for a [`JointKind::Prismatic`] one `d_i = d + q_i`. Angles in radians, lengths
/// in metres.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DhJoint {
    /// Revolute or prismatic.
    pub kind: JointKind,
    /// `θ` (rad): the joint angle's offset (revolute) or the fixed angle (prismatic).
    pub theta: f64,
    /// `d` (m): the fixed offset along `z_{i−1}` (revolute) or the slide's offset
    /// (prismatic).
    pub d: f64,
    /// `a` (m): the link length along `x_i`.
    pub a: f64,
    /// `α` (rad): the link twist about `x_i`.
    pub alpha: f64,
}

impl DhJoint {
    /// A revolute joint with fixed `d`, `a`, `α` and no angle offset.
    pub fn revolute(d: f64, a: f64, alpha: f64) -> Self {
        DhJoint {
            kind: JointKind::Revolute,
            theta: 0.0,
            d,
            a,
            alpha,
        }
    }

    /// A prismatic joint with fixed `θ`, `a`, `α` and no slide offset.
    pub fn prismatic(theta: f64, a: f64, alpha: f64) -> Self {
        DhJoint {
            kind: JointKind::Prismatic,
            theta,
            d: 0.0,
            a,
            alpha,
        }
    }

    /// The same joint with `offset` added to its joint variable's zero (`θ` for a revolute
    /// joint, `d` for a prismatic one).
    pub fn with_offset(mut self, offset: f64) -> Self {
        match self.kind {
            JointKind::Revolute => self.theta += offset,
            JointKind::Prismatic => self.d += offset,
        }
        self
    }

    /// `A_i(q_i)`: frame `i` in frame `i − 1` for the joint value `value`.
    pub fn transform(&self, value: f64) -> Isometry3<f64> {
        let (theta, d) = match self.kind {
            JointKind::Revolute => (self.theta + value, self.d),
            JointKind::Prismatic => (self.theta, self.d + value),
        };
        let (s, c) = theta.sin_cos();
        let rotation = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), theta)
            * UnitQuaternion::from_axis_angle(&Vector3::x_axis(), self.alpha);
        Isometry3::from_parts(Translation3::new(self.a * c, self.a * s, d), rotation)
    }

    fn check(&self, joint: usize) -> Result<(), ArmError> {
        for (parameter, value) in [
            ("theta", self.theta),
            ("d", self.d),
            ("a", self.a),
            ("alpha", self.alpha),
        ] {
            if !value.is_finite() {
                return Err(ArmError::NonFiniteParameter {
                    joint,
                    parameter,
                    value,
                });
            }
        }
        Ok(())
    }
}

/// A serial arm with an eye-in-hand camera.
///
/// - Configuration `q = (q_1, ..., q_n)`: the joint values (rad for revolute joints, m for
///   prismatic ones), named `q1 .. qn`.
/// - Inputs `q_dot`: the joint velocities (rad/s, m/s), named `qd1 .. qdn`, held over each
///   control period.
/// - Geometry: the base pose `T_wb` in the world, the joints' [`DhJoint`] parameters (base
///   to flange), and the fixed camera pose in the flange frame `T_fc` (the hand-to-camera
///   transform): `T_wc(q) = T_wb · A_1(q_1) ⋯ A_n(q_n) · T_fc`, the camera frame being
///   vislink's (x right, y down, z along the optical axis; math §0.1).
///
/// **Jacobian** (the geometric Jacobian as the camera's body twist): with, in the base frame,
/// `z_{i−1}` and `o_{i−1}` the axis and origin of joint `i`, `p` the optical centre and `R`
/// the camera's orientation, column `i` of `J(q)` is
///
/// ```text
/// revolute:   V_i = Rᵀ (z_{i−1} × (p − o_{i−1})),   Ω_i = Rᵀ z_{i−1}
/// prismatic:  V_i = Rᵀ z_{i−1},                     Ω_i = 0
/// ```
///
/// (`v_c = J(q) q_dot`, rows `Vx, Vy, Vz, Ωx, Ωy, Ωz` in the camera frame, math §0.1),
/// from the joint axes, not by differencing. Under held inputs the joints move linearly,
/// `q(t + τ) = q(t) + q_dot τ`, so [`advance`](Kinematics::advance) is exact and the camera
/// displacement is the forward kinematics `T_wc(q)⁻¹ T_wc(q + q_dot τ)` (the `exact` solver's
/// input; the base pose cancels).
///
/// [`jacobian`](Kinematics::jacobian), [`twist`](Kinematics::twist),
/// [`advance`](Kinematics::advance), [`camera_pose`](Kinematics::camera_pose) and
/// [`displacement`](ExactKinematics::displacement) work in place on the stored chain and
/// allocate nothing.
#[derive(Debug, Clone, PartialEq)]
pub struct Arm {
    name: String,
    joints: Vec<DhJoint>,
    base: Isometry3<f64>,
    hand_to_camera: Isometry3<f64>,
}

fn check_transform(what: &'static str, pose: &Isometry3<f64>) -> Result<(), ArmError> {
    let q = pose.rotation.quaternion();
    let finite = pose.translation.vector.iter().all(|c| c.is_finite())
        && q.coords.iter().all(|c| c.is_finite());
    if !finite {
        return Err(ArmError::InvalidTransform {
            what,
            reason: "a coordinate is not finite",
        });
    }
    if (q.norm() - 1.0).abs() > UNIT_TOLERANCE {
        return Err(ArmError::InvalidTransform {
            what,
            reason: "its rotation quaternion is not of unit norm",
        });
    }
    Ok(())
}

impl Arm {
    /// An arm named `"arm"` with the given joints (base to flange), its base at the world
    /// origin, and the camera at `hand_to_camera` in the flange frame (the last DH frame).
    ///
    /// # Errors
    /// [`ArmError::NoJoints`] for an empty chain, [`ArmError::NonFiniteParameter`] naming the
    /// first bad DH parameter, [`ArmError::InvalidTransform`] for a non-finite or non-unit
    /// camera mount.
    pub fn new(joints: Vec<DhJoint>, hand_to_camera: Isometry3<f64>) -> Result<Self, ArmError> {
        if joints.is_empty() {
            return Err(ArmError::NoJoints);
        }
        for (i, joint) in joints.iter().enumerate() {
            joint.check(i + 1)?;
        }
        check_transform("hand-to-camera transform", &hand_to_camera)?;
        Ok(Arm {
            name: "arm".into(),
            joints,
            base: Isometry3::identity(),
            hand_to_camera,
        })
    }

    /// An arm from a DH table: one row `[θ, d, a, α]` per joint (see [`DhJoint`] for which
    /// entry the joint variable is added to) and one [`JointKind`] per joint.
    ///
    /// # Errors
    /// [`ArmError::JointCount`] if `kinds` and `table` differ in length, and those of
    /// [`Arm::new`].
    pub fn from_table(
        kinds: &[JointKind],
        table: &[[f64; 4]],
        hand_to_camera: Isometry3<f64>,
    ) -> Result<Self, ArmError> {
        if kinds.len() != table.len() {
            return Err(ArmError::JointCount {
                what: "joint kinds for the DH table",
                expected: table.len(),
                got: kinds.len(),
            });
        }
        let joints = kinds
            .iter()
            .zip(table)
            .map(|(&kind, &[theta, d, a, alpha])| DhJoint {
                kind,
                theta,
                d,
                a,
                alpha,
            })
            .collect();
        Self::new(joints, hand_to_camera)
    }

    /// A 6-DOF arm with the UR5's standard DH table as published by Universal Robots,
    /// revolute joints, no offsets (values illustrative, not a calibrated robot):
    ///
    /// | joint | d (m) | a (m) | α (rad) |
    /// |---|---|---|---|
    /// | 1 | 0.089159 | 0 | π/2 |
    /// | 2 | 0 | −0.425 | 0 |
    /// | 3 | 0 | −0.39225 | 0 |
    /// | 4 | 0.10915 | 0 | π/2 |
    /// | 5 | 0.09465 | 0 | −π/2 |
    /// | 6 | 0.0823 | 0 | 0 |
    ///
    /// The camera looks along the flange's z axis, its centre 5 cm off that axis (along
    /// the flange's y) and 4 cm in front of the flange; its x and y axes are the flange's.
    /// Named `"ur5-like"`; base at the world origin (see [`Arm::with_base`]).
    pub fn ur5_like() -> Self {
        let joints = vec![
            DhJoint::revolute(0.089159, 0.0, FRAC_PI_2),
            DhJoint::revolute(0.0, -0.425, 0.0),
            DhJoint::revolute(0.0, -0.39225, 0.0),
            DhJoint::revolute(0.10915, 0.0, FRAC_PI_2),
            DhJoint::revolute(0.09465, 0.0, -FRAC_PI_2),
            DhJoint::revolute(0.0823, 0.0, 0.0),
        ];
        Arm {
            name: "ur5-like".into(),
            joints,
            base: Isometry3::identity(),
            hand_to_camera: Isometry3::translation(0.0, 0.05, 0.04),
        }
    }

    /// The same arm with its base at `base` (the base frame's pose in the world).
    ///
    /// # Errors
    /// [`ArmError::InvalidTransform`] for a non-finite or non-unit pose.
    pub fn with_base(mut self, base: Isometry3<f64>) -> Result<Self, ArmError> {
        check_transform("base pose", &base)?;
        self.base = base;
        Ok(self)
    }

    /// The same arm with the camera at `hand_to_camera` in the flange frame.
    ///
    /// # Errors
    /// [`ArmError::InvalidTransform`] for a non-finite or non-unit transform.
    pub fn with_hand_to_camera(mut self, hand_to_camera: Isometry3<f64>) -> Result<Self, ArmError> {
        check_transform("hand-to-camera transform", &hand_to_camera)?;
        self.hand_to_camera = hand_to_camera;
        Ok(self)
    }

    /// The same arm under another name (used in messages and by
    /// [`Kinematics::name`]).
    pub fn with_name(mut self, name: impl Into<String>) -> Self {
        self.name = name.into();
        self
    }

    /// The joints, base to flange.
    pub fn joints(&self) -> &[DhJoint] {
        &self.joints
    }

    /// The base pose `T_wb` in the world.
    pub fn base(&self) -> &Isometry3<f64> {
        &self.base
    }

    /// The camera pose `T_fc` in the flange frame.
    pub fn hand_to_camera(&self) -> &Isometry3<f64> {
        &self.hand_to_camera
    }

    /// The flange pose in the base frame, `A_1 ⋯ A_n`, for the joint values `value(i)`.
    fn flange(&self, value: impl Fn(usize) -> f64) -> Isometry3<f64> {
        self.joints
            .iter()
            .enumerate()
            .fold(Isometry3::identity(), |pose, (i, joint)| {
                pose * joint.transform(value(i))
            })
    }

    /// Calls `column(i, V_i, Ω_i)` with the camera-frame twist of a unit velocity of each
    /// joint `i` (see the type's documentation). `q` must have been checked.
    fn for_each_column(
        &self,
        q: &[f64],
        mut column: impl FnMut(usize, Vector3<f64>, Vector3<f64>),
    ) {
        let camera = self.flange(|i| q[i]) * self.hand_to_camera;
        let to_camera = camera.rotation.inverse();
        let centre = camera.translation.vector;
        let mut frame = Isometry3::identity();
        for (i, joint) in self.joints.iter().enumerate() {
            let axis = frame.rotation * Vector3::z();
            let (linear, angular) = match joint.kind {
                JointKind::Revolute => (axis.cross(&(centre - frame.translation.vector)), axis),
                JointKind::Prismatic => (axis, Vector3::zeros()),
            };
            column(i, to_camera * linear, to_camera * angular);
            frame *= joint.transform(q[i]);
        }
    }
}

impl Kinematics for Arm {
    fn name(&self) -> String {
        self.name.clone()
    }

    fn input_dim(&self) -> usize {
        self.joints.len()
    }

    fn configuration_dim(&self) -> usize {
        self.joints.len()
    }

    fn input_name(&self, index: usize) -> String {
        format!("qd{}", index + 1)
    }

    fn configuration_name(&self, index: usize) -> String {
        format!("q{}", index + 1)
    }

    fn jacobian(&self, q: &[f64], out: &mut [f64]) -> Result<(), CoreError> {
        self.check_configuration(q)?;
        let n = self.joints.len();
        CoreError::check_len("Jacobian output", 6 * n, out)?;
        self.for_each_column(q, |i, linear, angular| {
            for r in 0..3 {
                out[r * n + i] = linear[r];
                out[(r + 3) * n + i] = angular[r];
            }
        });
        Ok(())
    }

    fn twist(&self, q: &[f64], q_dot: &[f64]) -> Result<Twist, CoreError> {
        self.check_configuration(q)?;
        self.check_inputs(q_dot)?;
        let mut twist = Twist::ZERO;
        self.for_each_column(q, |i, linear, angular| {
            twist.linear += linear * q_dot[i];
            twist.angular += angular * q_dot[i];
        });
        Ok(twist)
    }

    fn advance(&self, q: &[f64], q_dot: &[f64], dt: f64, out: &mut [f64]) -> Result<(), CoreError> {
        self.check_configuration(q)?;
        self.check_inputs(q_dot)?;
        CoreError::check_finite("duration", &[dt])?;
        CoreError::check_len("advanced configuration", self.joints.len(), out)?;
        for ((o, a), b) in out.iter_mut().zip(q).zip(q_dot) {
            *o = a + b * dt;
        }
        Ok(())
    }

    fn camera_pose(&self, q: &[f64]) -> Result<Isometry3<f64>, CoreError> {
        self.check_configuration(q)?;
        Ok(self.base * self.flange(|i| q[i]) * self.hand_to_camera)
    }

    fn exact(&self) -> Option<&dyn ExactKinematics> {
        Some(self)
    }
}

impl ExactKinematics for Arm {
    /// `T_fc⁻¹ F(q)⁻¹ F(q + q_dot τ) T_fc`, `F` the flange pose in the base frame (the base
    /// pose cancels, so large world coordinates add no rounding).
    fn displacement(
        &self,
        q: &[f64],
        q_dot: &[f64],
        tau: f64,
    ) -> Result<Isometry3<f64>, CoreError> {
        self.check_configuration(q)?;
        self.check_inputs(q_dot)?;
        CoreError::check_finite("duration", &[tau])?;
        let start = self.flange(|i| q[i]);
        let end = self.flange(|i| q[i] + q_dot[i] * tau);
        let hand = &self.hand_to_camera;
        Ok(hand.inv_mul(&start.inv_mul(&end)) * hand)
    }
}
