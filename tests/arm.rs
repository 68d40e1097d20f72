//! The serial arm (`vislink::arm`) against its own exact geometry: its Jacobian against
//! finite differences of the forward kinematics, its exact solver against the world truth,
//! RK4's order on it, bad descriptions, and no allocation per control period.

use crate::closed_form::{blackout_errors, points_estimator};
use crate::support::{self, alloc_counter::count_allocations, assert_close, body_twist_fd};
use nalgebra::{Isometry3, Point3, Quaternion, UnitQuaternion, Vector3};
use proptest::prelude::*;
use std::f64::consts::PI;
use std::sync::Arc;
use vislink::arm::{ArmError, DhJoint, JointKind};
use vislink::registry::schemes;
use vislink::{Arm, Camera, CoreError, ExactKinematics, Kinematics, Reconstructor, TwistMode};
use vislink_sim::convergence::{self, Motion, OrderRow};
use vislink_sim::world::World;

const STEP: f64 = 1e-4;

/// Checks `J(q)` of `arm` against the body twist of its forward kinematics along
/// `q + δ q_dot` (central differences), and `J q_dot` against `twist`.
fn check_jacobian(arm: &Arm, q: &[f64], q_dot: &[f64]) {
    let n = q.len();
    let exact = body_twist_fd(
        |d| {
            let qd: Vec<f64> = q.iter().zip(q_dot).map(|(a, b)| a + d * b).collect();
            arm.camera_pose(&qd).unwrap()
        },
        STEP,
    );
    let twist = arm.twist(q, q_dot).unwrap().to_array();
    assert_close("arm twist", &twist, &exact.to_array(), 1e-6, 1e-3);
    let mut j = vec![0.0; 6 * n];
    arm.jacobian(q, &mut j).unwrap();
    let jv: Vec<f64> = (0..6)
        .map(|r| (0..n).map(|c| j[r * n + c] * q_dot[c]).sum())
        .collect();
    assert_close("J q_dot", &jv, &twist, 1e-12, 1e-12);
}

/// A random serial arm: 1 to 7 joints (a quarter of them prismatic), random DH
/// parameters, a random camera mount.
fn random_arm() -> impl Strategy<Value = Arm> {
    let joint = (
        prop_oneof![3 => Just(JointKind::Revolute), 1 => Just(JointKind::Prismatic)],
        -PI..PI,
        -0.5..0.5f64,
        -0.5..0.5f64,
        -PI..PI,
    )
        .prop_map(|(kind, theta, d, a, alpha)| DhJoint {
            kind,
            theta,
            d,
            a,
            alpha,
        });
    (
        proptest::collection::vec(joint, 1..=7),
        proptest::array::uniform3(-0.1..0.1f64),
        proptest::array::uniform3(-2.0..2.0f64),
    )
        .prop_map(|(joints, t, r)| {
            Arm::new(joints, Isometry3::new(Vector3::from(t), Vector3::from(r))).unwrap()
        })
}

proptest! {
    #![proptest_config(support::config(1000))]

    /// The UR5-like arm's geometric Jacobian (body twist in the camera frame) equals central
    /// differences of its forward kinematics, over 1000 random configurations and inputs.
    #[test]
    fn ur5_jacobian_matches_forward_kinematics(
        q in proptest::array::uniform6(-PI..PI),
        q_dot in proptest::array::uniform6(-1.0..1.0f64),
    ) {
        check_jacobian(&Arm::ur5_like(), &q, &q_dot);
    }

    /// The same for random arms with revolute and prismatic joints, mounted on a random
    /// base, and the exact displacement equals the world-frame forward kinematics
    /// `T_wc(q)⁻¹ T_wc(q + q_dot τ)`.
    #[test]
    fn random_arm_jacobian_and_displacement_match_forward_kinematics(
        arm in random_arm(),
        values in proptest::collection::vec((-PI..PI, -1.0..1.0f64), 7),
        base in (proptest::array::uniform3(-5.0..5.0f64), proptest::array::uniform3(-2.0..2.0f64)),
        tau in -1.0..1.0f64,
    ) {
        let arm = arm
            .with_base(Isometry3::new(Vector3::from(base.0), Vector3::from(base.1)))
            .unwrap();
        let n = arm.joints().len();
        let q: Vec<f64> = values[..n].iter().map(|v| v.0).collect();
        let q_dot: Vec<f64> = values[..n].iter().map(|v| v.1).collect();
        check_jacobian(&arm, &q, &q_dot);
        let mut q1 = vec![0.0; n];
        arm.advance(&q, &q_dot, tau, &mut q1).unwrap();
        let world = arm.camera_pose(&q).unwrap().inverse() * arm.camera_pose(&q1).unwrap();
        let relative = arm.displacement(&q, &q_dot, tau).unwrap();
        let p = Point3::new(0.3, -0.2, 1.5);
        let (a, b) = (world.inverse_transform_point(&p), relative.inverse_transform_point(&p));
        assert_close("displaced point", a.coords.as_slice(), b.coords.as_slice(), 1e-12, 1.0);
    }
}

/// The UR5 table at `q = 0`: the arm stretched out, flange at
/// `(a2 + a3, −(d4 + d6), d1 − d5)` (composing the DH frames by hand), looking along −y.
#[test]
fn ur5_table_at_zero_is_the_stretched_arm() {
    let arm = Arm::ur5_like()
        .with_hand_to_camera(Isometry3::identity())
        .unwrap();
    let pose = arm.camera_pose(&[0.0; 6]).unwrap();
    let expected = [-0.425 - 0.39225, -(0.10915 + 0.0823), 0.089159 - 0.09465];
    assert_close(
        "flange at q = 0",
        pose.translation.vector.as_slice(),
        &expected,
        1e-15,
        1.0,
    );
    let axis = pose.rotation * Vector3::z();
    assert_close(
        "flange axis",
        axis.as_slice(),
        &[0.0, -1.0, 0.0],
        1e-15,
        1.0,
    );
}

/// An arm motion: the UR5-like arm from a bent configuration whose camera sees 6 landmarks
/// 0.8 to 1.5 m away, 8 periods of `Ts = 0.5` s of joint velocities up to 0.48 rad/s
/// changing direction every period (one period turns only the last joint, one only the
/// first).
pub(crate) fn arm_motion() -> Motion {
    let arm = Arm::ur5_like();
    let start = vec![0.2, -1.3, 1.6, -1.9, -1.57, 0.1];
    let camera_pose = arm.camera_pose(&start).unwrap();
    let landmarks = [
        (-0.15, -0.1, 1.2),
        (0.12, 0.08, 1.0),
        (0.0, 0.15, 1.5),
        (-0.1, 0.12, 0.9),
        (0.18, -0.12, 1.4),
        (0.03, -0.03, 0.8),
    ]
    .iter()
    .map(|&(x, y, z)| camera_pose * Point3::new(x, y, z))
    .collect();
    let inputs = [
        [0.18, -0.12, 0.15, 0.24, -0.18, 0.3],
        [-0.12, 0.18, -0.21, -0.12, 0.24, -0.36],
        [0.06, -0.06, 0.12, 0.3, 0.12, 0.18],
        [-0.15, 0.09, -0.06, -0.27, -0.18, -0.24],
        [0.0, 0.0, 0.0, 0.0, 0.0, 0.48],
        [0.12, 0.15, -0.18, 0.06, -0.12, -0.3],
        [-0.09, -0.18, 0.18, -0.18, 0.15, 0.12],
        [0.18, 0.0, 0.0, 0.0, 0.0, 0.0],
    ];
    Motion {
        kinematics: Arc::new(arm),
        world: World {
            camera: Camera::new(800.0).unwrap(),
            calibrated: None,
            landmarks,
        },
        start,
        inputs: inputs.iter().map(|u| u.to_vec()).collect(),
        period: 0.5,
    }
}

/// The exact solver on the arm (forward kinematics at `q + q_dot τ`) reproduces the world
/// truth at every control instant and every sub-step; the landmarks stay in front of the
/// camera (the truth checks it).
#[test]
fn exact_solver_is_exact_on_an_arm_motion() {
    let m = arm_motion();
    let truth = convergence::truth(&m).unwrap();
    let widest = truth
        .iter()
        .flat_map(|s| s.chunks_exact(3).map(|p| p[0].abs().max(p[1].abs())))
        .fold(0.0, f64::max);
    println!("arm motion: widest image coordinate {widest:.1} px");
    // In front of the camera (the truth checks it) and near the view: |x/z| and |y/z| stay
    // below 0.5 at every control instant.
    assert!(widest < 400.0, "{widest} px");
    for n in [1, 10] {
        let mut est = points_estimator(&m, "exact", n);
        let (periods, subs) = blackout_errors(&m, &mut est, n, false);
        println!(
            "arm, exact, N = {n}: {:.3e} px / {:.3e} m at the control instants, {:.3e} px / {:.3e} m at the sub-steps",
            periods.features_px, periods.depth_m, subs.features_px, subs.depth_m
        );
        for e in [periods, subs] {
            assert!(e.features_px < 1e-9 && e.depth_m < 1e-12, "{e:?}");
        }
    }
}

fn print_rows(name: &str, rows: &[OrderRow]) {
    for r in rows {
        println!(
            "arm, {name} N = {:3}: {:.3e} px, {:.3e} m, orders {:?} {:?}",
            r.substeps, r.error.features_px, r.error.depth_m, r.order_features, r.order_depth
        );
    }
}

/// RK4 converges at order 4 on the arm (the twist varies with `q` within each period), and
/// held-twist at order 1, against the world truth.
#[test]
fn rk4_is_fourth_order_and_held_twist_first_order_on_the_arm() {
    let m = arm_motion();
    let rows = convergence::study(
        &m,
        &|| schemes::by_name("rk4"),
        &[5, 10, 20, 40],
        TwistMode::Varying,
    )
    .unwrap();
    print_rows("rk4", &rows);
    for r in &rows[1..] {
        for order in [r.order_features.unwrap(), r.order_depth.unwrap()] {
            assert!(
                (order - 4.0).abs() < 0.2,
                "RK4 order {order} at N = {}",
                r.substeps
            );
        }
    }
    let rows = convergence::study(
        &m,
        &|| schemes::by_name("held-twist"),
        &[10, 20, 40],
        TwistMode::Varying,
    )
    .unwrap();
    print_rows("held-twist", &rows);
    for r in &rows[1..] {
        for order in [r.order_features.unwrap(), r.order_depth.unwrap()] {
            assert!((order - 1.0).abs() < 0.15, "held-twist order {order}");
        }
    }
}

/// A control period on the arm allocates nothing, for every table scheme.
#[test]
fn an_arm_control_period_allocates_nothing() {
    let m = arm_motion();
    let truth = convergence::truth(&m).unwrap();
    for name in schemes::NAMES {
        let mut e = points_estimator(&m, name, 10);
        e.initialize(0.0, &truth[0], &m.start).unwrap();
        let (count, result) = count_allocations(|| {
            for (u, image) in m.inputs.iter().zip(&truth[1..]) {
                e.predict(u, m.period)?;
                e.measure(image)?;
            }
            Ok::<(), CoreError>(())
        });
        result.unwrap();
        assert_eq!(count, 0, "{name} allocated {count} times on the arm");
    }
}

/// Bad descriptions get typed errors that say what and where; bad use gets the core's.
#[test]
fn bad_arms_are_refused_with_typed_errors() {
    let mount = Isometry3::identity();
    assert_eq!(Arm::new(vec![], mount).unwrap_err(), ArmError::NoJoints);

    let joints = vec![
        DhJoint::revolute(0.1, 0.0, 0.0),
        DhJoint::prismatic(0.0, 0.2, f64::NAN),
    ];
    let err = Arm::new(joints, mount).unwrap_err();
    assert!(
        matches!(
            err,
            ArmError::NonFiniteParameter {
                joint: 2,
                parameter: "alpha",
                ..
            }
        ),
        "{err:?}"
    );
    assert!(err.to_string().contains("joint 2"), "{err}");

    let err =
        Arm::from_table(&[JointKind::Revolute; 2], &[[0.0, 0.1, 0.0, 0.0]; 3], mount).unwrap_err();
    assert_eq!(
        err,
        ArmError::JointCount {
            what: "joint kinds for the DH table",
            expected: 3,
            got: 2
        }
    );

    let stretched = Isometry3::from_parts(
        nalgebra::Translation3::new(0.0, 0.0, 0.1),
        UnitQuaternion::new_unchecked(Quaternion::new(2.0, 0.0, 0.0, 0.0)),
    );
    let err = Arm::ur5_like().with_hand_to_camera(stretched).unwrap_err();
    assert!(matches!(
        err,
        ArmError::InvalidTransform {
            what: "hand-to-camera transform",
            ..
        }
    ));
    let err = Arm::ur5_like()
        .with_base(Isometry3::translation(f64::INFINITY, 0.0, 0.0))
        .unwrap_err();
    assert!(matches!(
        err,
        ArmError::InvalidTransform {
            what: "base pose",
            ..
        }
    ));

    // A configuration or inputs with the wrong number of joints, or not finite.
    let arm = Arm::ur5_like();
    let err = arm.camera_pose(&[0.0; 5]).unwrap_err();
    assert_eq!(
        err,
        CoreError::DimensionMismatch {
            what: "configuration",
            expected: 6,
            got: 5
        }
    );
    let err = arm.twist(&[0.0; 6], &[0.0; 7]).unwrap_err();
    assert!(matches!(
        err,
        CoreError::DimensionMismatch { what: "inputs", .. }
    ));
    let err = arm
        .displacement(&[0.0; 6], &[0.0; 6], f64::NAN)
        .unwrap_err();
    assert!(matches!(
        err,
        CoreError::NonFinite {
            what: "duration",
            ..
        }
    ));
    let mut q = [0.0; 6];
    q[3] = f64::NAN;
    let err = arm.jacobian(&q, &mut [0.0; 36]).unwrap_err();
    assert!(
        matches!(err, CoreError::NonFinite { index: 3, .. }),
        "{err:?}"
    );
    assert!(arm.jacobian(&[0.0; 6], &mut [0.0; 35]).is_err());
}
