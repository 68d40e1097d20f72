//! Capabilities in the types: a plug-in that lacks what a scheme or a tool needs is refused
//! when the scheme or the tool is built, with a message naming the capability and the
//! plug-in, never in the middle of a run; the built-ins offer every capability they have.

use crate::support;
use serde::Deserialize;
use std::cell::Cell;
use vislink::arm::DhJoint;
use vislink::core::{Capability, capability};
use vislink::registry::schemes;
use vislink::{
    Arm, Camera, CameraPoints, CoreError, Estimator, EstimatorConfig, Feature, FreeCamera,
    InverseDepthCloud, Kinematics, PlanarEllipse, PlanarLine, Plane, PlaneDynamics, PlaneFit,
    Points, PolygonMoments, Reconstructor, Registry, SuperScout,
};
use vislink_sim::SimError;
use vislink_sim::convergence::strong_superscout_motion;
use vislink_sim::feature_convergence;
use vislink_sim::scenario::Scenario;

/// Image points under the name `rates-only points`, interaction matrix only.
fn rates_only(points: Points) -> support::InteractionOnly<Points> {
    support::InteractionOnly {
        name: "rates-only points",
        inner: points,
    }
}

/// No table keys.
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct NoParams {}

/// The built-ins, the book's plug-ins and `rates-only`.
fn registry() -> Registry {
    let mut registry = crate::plugins::custom_tools::registry().unwrap();
    registry
        .add_feature(
            "rates-only",
            |_: NoParams, c: &vislink::FeatureContext<'_>| {
                let points = c.points.unwrap_or(1);
                Ok(Box::new(rates_only(Points::new(c.camera, points))))
            },
        )
        .unwrap();
    registry
}

const OBSERVATION: &str = "feature `rates-only points` does not offer observation from \
    camera-frame points (implement `ObservableFeature` and return it from \
    `Feature::observable`)";

/// Rigid displacement: both closed forms refuse the feature when the estimator is built,
/// naming it; every numerical scheme runs it.
#[test]
fn the_closed_forms_refuse_a_feature_without_a_rigid_move_when_built() {
    let camera = Camera::new(800.0).unwrap();
    for scheme in ["exact", "held-twist"] {
        let err = Estimator::new(
            Box::new(rates_only(Points::new(camera, 2))),
            Box::new(FreeCamera),
            schemes::by_name(scheme).unwrap(),
            EstimatorConfig::default(),
        )
        .err()
        .expect("refused when built");
        assert!(
            matches!(
                &err,
                CoreError::MissingCapability {
                    capability: Capability::RigidDisplacement,
                    ..
                }
            ),
            "{err}"
        );
        assert_eq!(
            err.to_string(),
            format!(
                "feature `rates-only points` does not offer exact rigid displacement (implement \
                 `RigidFeature` and return it from `Feature::rigid`), which the `{scheme}` \
                 scheme needs"
            )
        );
    }
    let state = [40.0, -20.0, 4.0, -60.0, 10.0, 3.5];
    let q0 = [0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0];
    let u = [0.1, 0.0, 0.3, 0.0, 0.2, 0.0];
    let run = |feature: Box<dyn Feature>| {
        let mut e = Estimator::new(
            feature,
            Box::new(FreeCamera),
            schemes::by_name("rk4").unwrap(),
            EstimatorConfig::default(),
        )
        .unwrap();
        e.initialize(0.0, &state, &q0).unwrap();
        e.predict(&u, 0.1).unwrap();
        e.state().to_vec()
    };
    let (bare, built_in) = (
        run(Box::new(rates_only(Points::new(camera, 2)))),
        run(Box::new(Points::new(camera, 2))),
    );
    support::assert_close("rk4, rates only", &bare, &built_in, 1e-12, 1.0);
}

// Exact displacement: `closed_form::exact_solver_refuses_a_robot_without_displacement`
// checks that `exact` refuses a robot without it when built, naming the robot, and that
// `held-twist` runs on it against the exact motion.

/// Observation from points: a scenario whose `[reconstruct]` feature lacks it is refused when
/// it is read, at the key, before any simulation.
#[test]
fn a_scenario_refuses_a_feature_without_observation_when_read() {
    let text = std::fs::read_to_string("scenarios/custom-tools.toml").unwrap();
    let text = text.replace(
        "feature = \"inverse-depth-point\"",
        "feature = \"rates-only\"",
    );
    let err = Scenario::from_toml_with(&text, "s.toml", &registry())
        .expect_err("refused when read")
        .to_string();
    assert!(err.contains(OBSERVATION), "{err}");
    assert!(
        err.contains("s.toml:") && err.contains("reconstruct"),
        "{err}"
    );
}

/// The convergence study observes its truth from the motion's landmarks: a feature without
/// observation is refused before any scheme is built, by the library and the command line.
#[test]
fn the_convergence_study_refuses_a_feature_without_observation_before_any_run() {
    let motion = strong_superscout_motion().unwrap();
    let camera = motion.world.camera;
    let build = || -> Result<Box<dyn Feature>, SimError> {
        Ok(Box::new(rates_only(Points::new(camera, 2))))
    };
    let built = Cell::new(0);
    let make = || {
        built.set(built.get() + 1);
        schemes::by_name("rk4")
    };
    let err = feature_convergence::study(
        &motion,
        &build,
        2,
        &make,
        &[4, 8],
        vislink::TwistMode::Varying,
    )
    .expect_err("refused")
    .to_string();
    assert!(err.contains(OBSERVATION), "{err}");
    assert_eq!(built.get(), 0, "no scheme was built");

    let mut out = Vec::new();
    let args = ["convergence", "--feature", "rates-only"];
    let result = vislink_cli::run_registered(args, &mut out, &registry());
    let err = result.expect_err("refused").to_string();
    assert!(err.contains(OBSERVATION), "{err}");
    assert!(out.is_empty(), "nothing printed");
}

/// Every built-in feature and robot offers the capabilities it has, through the same public
/// traits as a plug-in.
#[test]
fn the_built_ins_offer_their_capabilities() {
    let camera = Camera::new(800.0).unwrap();
    let observable_and_rigid: Vec<Box<dyn Feature>> = vec![
        Box::new(Points::new(camera, 3)),
        Box::new(vislink::features::PointCloud::new(camera, 3)),
        Box::new(InverseDepthCloud::new(camera, 3)),
        Box::new(CameraPoints::new(3)),
    ];
    for f in &observable_and_rigid {
        capability::rigid(f.as_ref(), "this test").unwrap();
        capability::observable(f.as_ref(), "this test").unwrap();
    }
    let rigid: Vec<Box<dyn Feature>> = vec![
        Box::new(PlanarEllipse::with_points(camera, 5, PlaneFit::default())),
        Box::new(PolygonMoments::new(camera, 5, PlaneFit::default())),
        Box::new(PlanarLine::new(camera)),
    ];
    for f in &rigid {
        capability::rigid(f.as_ref(), "this test").unwrap();
    }
    let robots: Vec<Box<dyn Kinematics>> = vec![
        Box::new(FreeCamera),
        Box::new(SuperScout::new(0.1, 0.05, 0.02, 0.5).unwrap()),
        Box::new(
            Arm::new(
                vec![
                    DhJoint::revolute(0.3, 0.0, 0.5),
                    DhJoint::prismatic(0.2, 0.1, 0.0),
                ],
                nalgebra::Isometry3::identity(),
            )
            .unwrap(),
        ),
    ];
    for r in &robots {
        capability::exact(r.as_ref(), "this test").unwrap();
    }
}

/// `rate` has a default from `interaction` (`L v`): every built-in's fused rate equals it,
/// on a state of each built-in feature that has no point layout of its own (the point
/// layouts are checked in the features crate).
#[test]
fn every_fused_rate_equals_the_interaction_times_the_twist() {
    let camera = Camera::new(800.0).unwrap();
    let a = 0.3f64;
    let ellipse = crate::features_ellipse::Ellipse3 {
        centre: nalgebra::Point3::new(0.1, -0.05, 2.0),
        u: nalgebra::Vector3::x(),
        w: nalgebra::Vector3::new(0.0, a.cos(), a.sin()),
        r1: 0.3,
        r2: 0.2,
    };
    let line = PlanarLine::new(camera)
        .state(
            &nalgebra::Point3::new(0.2, 0.5, 4.0),
            &nalgebra::Vector3::new(1.0, 0.0, 0.1),
            &Plane::new(0.0, 2.0, 0.0),
            0.0,
        )
        .unwrap();
    let polygon: Vec<f64> = (0..5)
        .flat_map(|k| {
            let t = f64::from(k) * std::f64::consts::TAU / 5.0;
            let (x, y) = (0.4 * t.cos(), 0.3 * t.sin());
            let z = 3.0 + 0.1 * x;
            [800.0 * x / z, 800.0 * y / z, z]
        })
        .collect();
    let cases: Vec<(Box<dyn Feature>, Vec<f64>)> = vec![
        (
            Box::new(PlanarEllipse::with_points(camera, 5, PlaneFit::default())),
            ellipse.state(5),
        ),
        (Box::new(PlanarLine::new(camera)), line.to_vec()),
        (Box::new(PlaneDynamics::new(camera)), vec![0.1, -0.2, 0.25]),
        (
            Box::new(PolygonMoments::new(camera, 5, PlaneFit::default())),
            polygon,
        ),
    ];
    let twist = vislink::Twist::from_array([0.3, -0.2, 0.5, 0.1, -0.4, 0.25]);
    for (feature, state) in cases {
        let mut fused = vec![0.0; feature.dim()];
        let mut from_l = vec![0.0; feature.dim()];
        feature.rate(&state, &twist, &mut fused).unwrap();
        vislink::core::rate_from_interaction(feature.as_ref(), &state, &twist, &mut from_l)
            .unwrap();
        support::assert_close(&feature.name(), &fused, &from_l, 1e-12, 1.0);
    }
}
