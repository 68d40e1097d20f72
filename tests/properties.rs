//! Properties across the library (proptest, fixed seed): reversibility, frame invariance,
//! convergence of every scheme as the sub-step shrinks, and sets of features equal to the
//! union of their parts.

use crate::support::{self, assert_close};
use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};
use proptest::prelude::*;
use std::sync::Arc;
use vislink::RigidFeature;
use vislink::registry::schemes;
use vislink::{
    Camera, Estimator, EstimatorConfig, Feature, FeatureSet, FreeCamera, Integrator, Kinematics,
    Points, Reconstructor, SuperScout, Twist, TwistMode,
};
use vislink_sim::convergence::{self, Motion};
use vislink_sim::world::World;

/// Every table scheme, by its table name: each of them must build.
fn built_schemes() -> Vec<&'static str> {
    for name in schemes::NAMES {
        if let Err(e) = schemes::by_name(name) {
            panic!("the table scheme `{name}` does not build: {e}");
        }
    }
    schemes::NAMES.to_vec()
}

/// A random Super-Scout motion: a few periods of bounded inputs, landmarks 4 to 8 m ahead.
fn superscout_motion() -> impl Strategy<Value = Motion> {
    (
        proptest::collection::vec(
            (-0.8..0.8f64, -0.4..0.4f64, -0.4..0.4f64).prop_map(|(v, w, p)| vec![v, w, p]),
            3,
        ),
        proptest::collection::vec(
            (4.0..8.0f64, -1.5..1.5f64, 0.0..1.0f64).prop_map(|(x, y, z)| Point3::new(x, y, z)),
            4,
        ),
        -0.5..0.5f64,
    )
        .prop_map(|(inputs, landmarks, pan)| Motion {
            kinematics: Arc::new(SuperScout::new(0.1, 0.05, 0.02, 0.5).unwrap()),
            world: World {
                camera: Camera::new(800.0).unwrap(),
                calibrated: None,
                landmarks,
            },
            start: vec![0.0, 0.0, 0.0, pan],
            inputs,
            period: 0.3,
        })
}

fn estimator(motion: &Motion, scheme: &str, substeps: usize) -> Estimator {
    Estimator::new(
        Box::new(Points::new(
            motion.world.camera,
            motion.world.landmarks.len(),
        )),
        Box::new(motion.kinematics.clone()),
        schemes::by_name(scheme).unwrap(),
        EstimatorConfig {
            substeps,
            twist_mode: TwistMode::Varying,
        },
    )
    .unwrap()
}

proptest! {
    #![proptest_config(support::config(48))]

    /// Forward through the motion, then back with the inputs negated in reverse order: the
    /// robot retraces its path exactly, and every scheme returns to its starting state within
    /// its own error (a small multiple of its forward error against the truth).
    fn reversibility_cases(motion in superscout_motion()) {
        support::case();
        let truth = convergence::truth(&motion).unwrap();
        for name in built_schemes() {
            let forward = convergence::run(&motion, schemes::by_name(name).unwrap(), 10, TwistMode::Varying)
                .unwrap();
            let mut e = estimator(&motion, name, 10);
            e.initialize(0.0, &truth[0], &motion.start).unwrap();
            for u in &motion.inputs {
                e.predict(u, motion.period).unwrap();
            }
            for u in motion.inputs.iter().rev() {
                let back: Vec<f64> = u.iter().map(|x| -x).collect();
                e.predict(&back, motion.period).unwrap();
            }
            assert_close("configuration after the round trip", e.configuration(), &motion.start, 1e-12, 1.0);
            let error = convergence::state_error(&truth[0], e.state());
            let allowed = 4.0 * forward.features_px + 1e-9;
            prop_assert!(error.features_px <= allowed,
                "{}: round trip {:e} px, forward error {:e} px", name, error.features_px, forward.features_px);
        }
    }

    /// A landmark and a robot moved by the same rigid transform give the same features: for the
    /// Super-Scout a planar transform (rotation about the vertical, horizontal translation),
    /// for the free camera any transform of SE(3).
    fn frame_invariance_cases(
        motion in superscout_motion(),
        angle in -3.2..3.2f64,
        shift in (-10.0..10.0f64, -10.0..10.0f64),
        axis_angle in proptest::array::uniform3(-2.0..2.0f64),
        translation in proptest::array::uniform3(-10.0..10.0f64),
    ) {
        support::case();
        // Super-Scout: move the base pose and the landmarks by the planar transform.
        let planar = Isometry3::from_parts(
            Translation3::new(shift.0, shift.1, 0.0),
            UnitQuaternion::from_axis_angle(&Vector3::z_axis(), angle),
        );
        let q = &motion.start;
        let base = planar * Point3::new(q[0], q[1], 0.0);
        let moved = Motion {
            world: World {
                camera: motion.world.camera,
                calibrated: None,
                landmarks: motion.world.landmarks.iter().map(|p| planar * p).collect(),
            },
            start: vec![base.x, base.y, q[2] + angle, q[3]],
            ..motion.clone()
        };
        let (a, b) = (convergence::truth(&motion).unwrap(), convergence::truth(&moved).unwrap());
        for (sa, sb) in a.iter().zip(&b) {
            assert_close("Super-Scout features in a moved world", sa, sb, 1e-9, 100.0);
        }
        // Free camera: any rigid transform of the world.
        let g = Isometry3::new(Vector3::from(translation), Vector3::from(axis_angle));
        let camera = FreeCamera;
        let start = Isometry3::new(Vector3::new(0.0, 0.0, -5.0), Vector3::zeros());
        let world = World { camera: Camera::new(800.0).unwrap(), calibrated: None, landmarks: vec![Point3::new(0.3, -0.2, 1.0), Point3::new(-0.5, 0.4, 2.0)] };
        let moved_world = World { camera: world.camera, calibrated: None, landmarks: world.landmarks.iter().map(|p| g * p).collect() };
        let (mut sa, mut sb) = ([0.0; 6], [0.0; 6]);
        world.observe(&camera, &FreeCamera::configuration(&start), 0.0, &mut sa).unwrap();
        moved_world.observe(&camera, &FreeCamera::configuration(&(g * start)), 0.0, &mut sb).unwrap();
        assert_close("free-camera features in a moved world", &sa, &sb, 1e-9, 100.0);
    }

    /// Every scheme converges to the exact solution as the sub-step shrinks: its error at
    /// N = 40 is far below its error at N = 5 (or, for the exact solver, at rounding).
    fn every_scheme_converges_cases(motion in superscout_motion()) {
        support::case();
        for name in built_schemes() {
            let rows = convergence::study(&motion, &|| schemes::by_name(name), &[5, 40], TwistMode::Varying)
                .unwrap();
            let (coarse, fine) = (rows[0].error.features_px, rows[1].error.features_px);
            let scheme = schemes::by_name(name).unwrap();
            match scheme.order() {
                Some(order) => {
                    // Halving 3 times: the error falls by about 8^order; ask for half of that order.
                    let factor = 8f64.powf(order as f64 / 2.0);
                    prop_assert!(fine <= coarse / factor || fine < 1e-9,
                        "{}: {:e} px at N = 5, {:e} px at N = 40", name, coarse, fine);
                }
                None => prop_assert!(coarse < 1e-8 && fine < 1e-8,
                    "{} (exact): {:e}, {:e}", name, coarse, fine),
            }
        }
    }

    /// A set of features is itself a feature equal to the union of its parts: rates,
    /// interaction matrices, rate Jacobians and exact displacements agree with one
    /// feature holding all the points.
    fn feature_set_is_the_union_of_its_parts_cases(
        points in proptest::collection::vec(support::visible_point(), 5),
        twist in support::twist(),
        motion_axis in proptest::array::uniform3(-0.1..0.1f64),
    ) {
        support::case();
        let camera = Camera::new(800.0).unwrap();
        let whole = Points::new(camera, 5);
        let set = FeatureSet::new(vec![Box::new(Points::new(camera, 2)), Box::new(Points::new(camera, 3))]);
        prop_assert_eq!(set.dim(), whole.dim());
        let mut state = vec![0.0; 15];
        whole.state_from_points(&points, &mut state).unwrap();
        let (mut ra, mut rb) = (vec![0.0; 15], vec![0.0; 15]);
        whole.rate(&state, &twist, &mut ra).unwrap();
        set.rate(&state, &twist, &mut rb).unwrap();
        prop_assert_eq!(&ra, &rb);
        let (mut la, mut lb) = (vec![0.0; 90], vec![0.0; 90]);
        whole.interaction(&state, &mut la).unwrap();
        set.interaction(&state, &mut lb).unwrap();
        prop_assert_eq!(&la, &lb);
        let (mut ja, mut jb) = (vec![0.0; 45], vec![0.0; 45]);
        whole.rate_jacobian(&state, &twist, &mut ja, &mut []).unwrap();
        let mut scratch = vec![0.0; set.rate_jacobian_scratch()];
        set.rate_jacobian(&state, &twist, &mut jb, &mut scratch).unwrap();
        prop_assert_eq!(&ja, &jb);
        let motion = Isometry3::new(Vector3::new(0.05, -0.02, 0.1), Vector3::from(motion_axis));
        let (mut da, mut db) = (state.clone(), state.clone());
        whole.displace(&mut da, &motion).unwrap();
        set.displace(&mut db, &motion).unwrap();
        prop_assert_eq!(&da, &db);
        for i in 0..15 {
            prop_assert_eq!(whole.component_kind(i), set.component_kind(i));
        }
    }
}

#[test]
fn reversibility() {
    support::counted("properties::reversibility", reversibility_cases);
}

#[test]
fn frame_invariance() {
    support::counted("properties::frame_invariance", frame_invariance_cases);
}

#[test]
fn every_scheme_converges() {
    support::counted(
        "properties::every_scheme_converges",
        every_scheme_converges_cases,
    );
}

#[test]
fn feature_set_is_the_union_of_its_parts() {
    support::counted(
        "properties::feature_set_is_the_union_of_its_parts",
        feature_set_is_the_union_of_its_parts_cases,
    );
}

/// A set of features runs through the estimator exactly like the single feature.
#[test]
fn feature_set_reconstructs_like_the_whole() {
    let motion = convergence::strong_superscout_motion().unwrap();
    let truth = convergence::truth(&motion).unwrap();
    let camera = motion.world.camera;
    let run = |feature: Box<dyn Feature>, scheme: Box<dyn Integrator>| {
        let mut e = Estimator::new(
            feature,
            Box::new(motion.kinematics.clone()),
            scheme,
            EstimatorConfig::default(),
        )
        .unwrap();
        e.initialize(0.0, &truth[0], &motion.start).unwrap();
        for u in &motion.inputs {
            e.predict(u, motion.period).unwrap();
        }
        e.state().to_vec()
    };
    for name in built_schemes() {
        let whole = run(
            Box::new(Points::new(camera, 6)),
            schemes::by_name(name).unwrap(),
        );
        let set = run(
            Box::new(FeatureSet::new(vec![
                Box::new(Points::new(camera, 4)),
                Box::new(Points::new(camera, 2)),
            ])),
            schemes::by_name(name).unwrap(),
        );
        assert_eq!(whole, set, "{name}");
    }
    let _ = Twist::ZERO;
    let _ = Kinematics::<f64>::name(&FreeCamera);
}
