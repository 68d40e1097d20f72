//! A robot's `twist` says the same as its `jacobian`: every built-in robot, and the book's
//! pan-tilt base, at a thousand random configurations and inputs; a robot that gives only
//! its Jacobian gets `J q_dot` from the trait's default; an override that disagrees is
//! named, with its component.

use crate::plugins::custom_tools;

use vislink::arm::JointKind;
use vislink::core::check_twist;
use vislink::nalgebra::{Isometry3, Vector3};
use vislink::{Arm, CoreError, FreeCamera, Kinematics, SuperScout, Twist};
use vislink_sim::noise::Rng;

/// A random configuration of `robot` (a unit quaternion where the free camera has one) and
/// random inputs.
fn sample(robot: &dyn Kinematics, rng: &mut Rng) -> (Vec<f64>, Vec<f64>) {
    let mut q: Vec<f64> = (0..robot.configuration_dim())
        .map(|_| -3.0 + 6.0 * rng.uniform())
        .collect();
    if robot.configuration_dim() == 7 {
        let norm = q[3..7].iter().map(|v| v * v).sum::<f64>().sqrt();
        q[3..7].iter_mut().for_each(|v| *v /= norm);
    }
    let q_dot = (0..robot.input_dim())
        .map(|_| -2.0 + 4.0 * rng.uniform())
        .collect();
    (q, q_dot)
}

#[test]
fn every_robot_s_twist_is_its_jacobian_times_the_inputs() {
    let mount = Isometry3::new(Vector3::new(0.01, 0.02, 0.05), Vector3::new(0.1, -0.2, 0.3));
    let robots: Vec<Box<dyn Kinematics>> = vec![
        Box::new(SuperScout::new(0.1, 0.05, 0.02, 0.5).unwrap()),
        Box::new(SuperScout::new(-0.3, 0.0, -0.1, 0.0).unwrap()),
        Box::new(FreeCamera),
        Box::new(Arm::ur5_like()),
        Box::new(
            Arm::from_table(
                &[
                    JointKind::Revolute,
                    JointKind::Prismatic,
                    JointKind::Revolute,
                ],
                &[
                    [0.1, 0.2, 0.3, 0.5],
                    [0.0, 0.1, 0.2, -0.4],
                    [0.3, 0.0, 0.1, 1.0],
                ],
                mount,
            )
            .unwrap(),
        ),
        Box::new(custom_tools::PanTiltBase { h: 0.5, d: 0.05 }),
    ];
    let mut rng = Rng::new(7);
    for robot in &robots {
        for _ in 0..1000 {
            let (q, q_dot) = sample(robot.as_ref(), &mut rng);
            check_twist(robot.as_ref(), &q, &q_dot, 1e-13)
                .unwrap_or_else(|e| panic!("{}: {e} at q = {q:?}", robot.name()));
        }
    }
}

/// A camera on a rail along its optical axis, tilted by its one configuration angle: only
/// its Jacobian is written, or (`wrong`) a twist that forgets the rotation too.
struct TiltRail {
    wrong: bool,
}

impl Kinematics for TiltRail {
    fn name(&self) -> String {
        "tilt rail".into()
    }
    fn input_dim(&self) -> usize {
        2
    }
    fn configuration_dim(&self) -> usize {
        1
    }
    fn input_name(&self, i: usize) -> String {
        ["u", "tilt_rate"][i].into()
    }
    fn configuration_name(&self, _: usize) -> String {
        "tilt".into()
    }
    fn jacobian(&self, q: &[f64], out: &mut [f64]) -> Result<(), CoreError> {
        let (s, c) = q[0].sin_cos();
        out.copy_from_slice(&[0.0, 0.0, 0.0, -s, c, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0]);
        Ok(())
    }
    fn twist(&self, q: &[f64], q_dot: &[f64]) -> Result<Twist, CoreError> {
        if !self.wrong {
            // The trait's default, as a robot that writes no twist of its own gets it.
            let mut j = [0.0; 12];
            self.jacobian(q, &mut j)?;
            return Ok(Twist::from_array(std::array::from_fn(|r| {
                j[2 * r] * q_dot[0] + j[2 * r + 1] * q_dot[1]
            })));
        }
        let (s, c) = q[0].sin_cos();
        Ok(Twist::from_array([
            0.0,
            -s * q_dot[0],
            c * q_dot[0],
            0.0,
            0.0,
            0.0,
        ]))
    }
    fn advance(&self, q: &[f64], q_dot: &[f64], dt: f64, out: &mut [f64]) -> Result<(), CoreError> {
        out[0] = q[0] + q_dot[1] * dt;
        Ok(())
    }
    fn camera_pose(&self, _: &[f64]) -> Result<Isometry3<f64>, CoreError> {
        Ok(Isometry3::identity())
    }
}

/// The rail with the trait's own `twist`.
struct DefaultTwist(TiltRail);

impl Kinematics for DefaultTwist {
    fn name(&self) -> String {
        self.0.name()
    }
    fn input_dim(&self) -> usize {
        2
    }
    fn configuration_dim(&self) -> usize {
        1
    }
    fn input_name(&self, i: usize) -> String {
        self.0.input_name(i)
    }
    fn configuration_name(&self, i: usize) -> String {
        self.0.configuration_name(i)
    }
    fn jacobian(&self, q: &[f64], out: &mut [f64]) -> Result<(), CoreError> {
        self.0.jacobian(q, out)
    }
    fn advance(&self, q: &[f64], q_dot: &[f64], dt: f64, out: &mut [f64]) -> Result<(), CoreError> {
        self.0.advance(q, q_dot, dt, out)
    }
    fn camera_pose(&self, q: &[f64]) -> Result<Isometry3<f64>, CoreError> {
        self.0.camera_pose(q)
    }
}

#[test]
fn the_default_twist_is_the_jacobian_product_and_a_wrong_override_is_named() {
    let robot = DefaultTwist(TiltRail { wrong: false });
    let (q, q_dot) = ([0.4], [0.7, -0.3]);
    let by_hand = robot.0.twist(&q, &q_dot).unwrap();
    assert_eq!(robot.twist(&q, &q_dot).unwrap(), by_hand);
    check_twist(&robot, &q, &q_dot, 1e-15).unwrap();
    // Wrong lengths are refused by the default, not read out of bounds.
    assert!(robot.twist(&q, &[1.0]).is_err());

    let wrong = TiltRail { wrong: true };
    let err = check_twist(&wrong, &q, &q_dot, 1e-9).unwrap_err();
    let CoreError::InconsistentKinematics {
        robot, component, ..
    } = &err
    else {
        panic!("{err:?}");
    };
    assert_eq!((robot.as_str(), *component), ("tilt rail", 1));
    assert!(err.to_string().contains("J q_dot"), "{err}");
    assert!(check_twist(&wrong, &q, &q_dot, f64::NAN).is_err());
}
