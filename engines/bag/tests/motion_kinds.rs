//! Odometry, Imu and JointState motion against exact rigid motion: a base moving with a
//! constant body twist carries the camera at a static offset (given on `/tf_static` through an
//! intermediate frame); the twists the bag's messages give, brought into the camera frame, are
//! those of the camera's exact poses (`twist_between` of `T_WB(t) T_BC`).

use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use vislink_bag::msgs::{
    self, Header, Imu, JointState, Odometry, TfMessage, Time, TransformStamped,
};
use vislink_bag::{Bag, BagWriter, MotionSample, MotionSource, MotionStream};
use vislink_core::{Twist, se3_exp, twist_between};

fn tf(parent: &str, child: &str, x: &Isometry3<f64>) -> TransformStamped {
    let q = x.rotation;
    TransformStamped {
        header: Header {
            stamp: Time {
                sec: 10,
                nanosec: 0,
            },
            frame_id: parent.into(),
        },
        child_frame_id: child.into(),
        transform: msgs::Transform {
            translation: msgs::Vector3 {
                x: x.translation.x,
                y: x.translation.y,
                z: x.translation.z,
            },
            rotation: msgs::Quaternion {
                x: q.i,
                y: q.j,
                z: q.k,
                w: q.w,
            },
        },
    }
}

fn v3(v: &Vector3<f64>) -> msgs::Vector3 {
    msgs::Vector3 {
        x: v.x,
        y: v.y,
        z: v.z,
    }
}

#[test]
fn odometry_imu_and_joint_states_give_the_camera_motion() {
    let base_link = Isometry3::from_parts(
        Translation3::new(0.2, 0.0, 0.4),
        UnitQuaternion::from_euler_angles(0.0, 0.3, -0.2),
    );
    let link_optical = Isometry3::from_parts(
        Translation3::new(0.0, -0.03, 0.01),
        UnitQuaternion::from_euler_angles(
            -std::f64::consts::FRAC_PI_2,
            0.0,
            -std::f64::consts::FRAC_PI_2,
        ),
    );
    let b_c = base_link * link_optical;
    let xi = Twist::new(Vector3::new(0.5, 0.1, 0.0), Vector3::new(0.05, -0.1, 0.8));
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("kinds");
    let mut w = BagWriter::create(&path).unwrap();
    let stat = w
        .add_topic("/tf_static", "tf2_msgs/msg/TFMessage", b"")
        .unwrap();
    let odom = w.add_topic("/odom", "nav_msgs/msg/Odometry", b"").unwrap();
    let imu = w.add_topic("/imu", "sensor_msgs/msg/Imu", b"").unwrap();
    let joints = w
        .add_topic("/joints", "sensor_msgs/msg/JointState", b"")
        .unwrap();
    let t0 = Time {
        sec: 10,
        nanosec: 0,
    };
    let statics = TfMessage {
        transforms: vec![
            tf("base_link", "camera_link", &base_link),
            tf("camera_link", "optical", &link_optical),
        ],
    };
    w.write(stat, t0, &msgs::encode(&statics).unwrap()).unwrap();
    for k in 0..5i64 {
        let stamp = Time::from_nanoseconds(t0.nanoseconds() + k * 20_000_000).unwrap();
        let mut o = Odometry {
            header: Header {
                stamp,
                frame_id: "odom".into(),
            },
            child_frame_id: "base_link".into(),
            ..Default::default()
        };
        o.twist.twist.linear = v3(&xi.linear);
        o.twist.twist.angular = v3(&xi.angular);
        w.write(odom, stamp, &msgs::encode(&o).unwrap()).unwrap();
        let i = Imu {
            header: Header {
                stamp,
                frame_id: "base_link".into(),
            },
            angular_velocity: v3(&xi.angular),
            ..Default::default()
        };
        w.write(imu, stamp, &msgs::encode(&i).unwrap()).unwrap();
        let j = JointState {
            header: Header {
                stamp,
                frame_id: String::new(),
            },
            name: vec!["a".into(), "b".into()],
            position: vec![0.1 * k as f64, -0.2],
            velocity: vec![0.5, -1.5],
            effort: vec![],
        };
        w.write(joints, stamp, &msgs::encode(&j).unwrap()).unwrap();
    }
    w.finish().unwrap();

    let bag = Bag::open(&path).unwrap();
    let tau = 0.02;
    // The camera's exact motion under the base's twist, and under its rotation alone.
    let exact = |x: &Twist| twist_between(&b_c, &(se3_exp(x, tau) * b_c), tau);
    let rotation_only = Twist::new(Vector3::zeros(), xi.angular);
    for (topic, expected) in [("/odom", exact(&xi)), ("/imu", exact(&rotation_only))] {
        let source = MotionSource {
            topic: topic.into(),
            camera_frame: Some("optical".into()),
            fixed_frame: None,
        };
        let mut m = MotionStream::open(&bag, &source).unwrap();
        let mut n = 0;
        while let Some(s) = m.next_sample().unwrap() {
            let MotionSample::Twist(s) = s else {
                panic!("a twist")
            };
            assert!((s.twist.linear - expected.linear).norm() < 1e-12, "{topic}");
            assert!(
                (s.twist.angular - expected.angular).norm() < 1e-12,
                "{topic}"
            );
            n += 1;
        }
        assert_eq!(n, 5, "{topic}");
    }
    let source = MotionSource {
        topic: "/joints".into(),
        camera_frame: None,
        fixed_frame: None,
    };
    let mut m = MotionStream::open(&bag, &source).unwrap();
    let mut k = 0;
    while let Some(s) = m.next_sample().unwrap() {
        let MotionSample::Joints(j) = s else {
            panic!("joints")
        };
        assert_eq!(j.names, ["a", "b"]);
        assert_eq!(j.velocities, [0.5, -1.5]);
        assert_eq!(j.positions, [0.1 * k as f64, -0.2]);
        k += 1;
    }
    assert_eq!(k, 5);
    // A twist frame the static transforms do not reach is refused, naming it.
    let source = MotionSource {
        topic: "/odom".into(),
        camera_frame: Some("elsewhere".into()),
        fixed_frame: None,
    };
    let e = MotionStream::open(&bag, &source)
        .unwrap()
        .next_sample()
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("/odom") && e.contains("base_link") && e.contains("elsewhere"),
        "{e}"
    );
}
