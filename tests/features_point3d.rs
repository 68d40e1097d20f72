//! The fourth feature family, camera-frame 3D points (added through the public `Feature`
//! trait only, no change to the core): interaction, rate Jacobian and displacement against
//! exact rigid motion.

use crate::support::{
    self, assert_close, matrix_exponential_motion, moved_point, unit_motion, visible_point,
};
use nalgebra::{Isometry3, Point3};
use proptest::prelude::*;
use vislink::core::finite_difference_jacobian;
use vislink::{CameraPoints, Feature, RigidFeature, Twist};

const STEP: f64 = 1e-4;

/// Central differences of the exactly moved points (one matrix exponential per side).
fn exact_rate(points: &[Point3<f64>], twist: &Twist) -> Vec<f64> {
    exact_rate_by(
        points,
        &matrix_exponential_motion(twist, STEP),
        &matrix_exponential_motion(twist, -STEP),
    )
}

/// Central differences of the points moved by `plus` and `minus` (the camera's motions over
/// `±STEP`).
fn exact_rate_by(
    points: &[Point3<f64>],
    plus: &Isometry3<f64>,
    minus: &Isometry3<f64>,
) -> Vec<f64> {
    points
        .iter()
        .flat_map(|x| {
            let d =
                (plus.inverse_transform_point(x) - minus.inverse_transform_point(x)) / (2.0 * STEP);
            [d.x, d.y, d.z]
        })
        .collect()
}

proptest! {
    #![proptest_config(support::config(1000))]

    fn camera_points_match_exact_motion_cases(
        p in visible_point(), q in visible_point(), twist in support::twist(), tau in 0.0..1.0f64
    ) {
        support::twist_case(&twist);
        let feature = CameraPoints::new(2);
        let state = [p.x, p.y, p.z, q.x, q.y, q.z];
        let mut l = [0.0; 36];
        feature.interaction(&state, &mut l).unwrap();
        for j in 0..6 {
            let exact = exact_rate_by(&[p, q], &unit_motion(j, STEP), &unit_motion(j, -STEP));
            let column: Vec<f64> = (0..6).map(|r| l[6 * r + j]).collect();
            assert_close(&format!("L column {j}"), &column, &exact, 1e-6, 1e-3);
        }
        let mut rate = [0.0; 6];
        feature.rate(&state, &twist, &mut rate).unwrap();
        let exact = exact_rate(&[p, q], &twist);
        assert_close("rate", &rate, &exact, 1e-6, 1e-3);
        let (mut analytic, mut numeric, mut scratch) = ([0.0; 18], [0.0; 18], [0.0; 18]);
        feature.rate_jacobian(&state, &twist, &mut analytic, &mut []).unwrap();
        finite_difference_jacobian(&feature, &state, &twist, &mut numeric, &mut scratch).unwrap();
        assert_close("rate Jacobian", &analytic, &numeric, 1e-6, 1e-3);
        let mut moved = state;
        feature.displace(&mut moved, &matrix_exponential_motion(&twist, tau)).unwrap();
        let (mp, mq) = (moved_point(&p, &twist, tau), moved_point(&q, &twist, tau));
        assert_close("displaced", &moved, &[mp.x, mp.y, mp.z, mq.x, mq.y, mq.z], 1e-12, 1.0);
    }
}

#[test]
fn camera_points_match_exact_motion() {
    support::counted_twists(
        "features_point3d::camera_points_match_exact_motion",
        camera_points_match_exact_motion_cases,
    );
}
