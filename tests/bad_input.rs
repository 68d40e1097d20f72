//! Bad input returns typed errors; nothing panics, and a failed call changes nothing.

use proptest::prelude::*;
use vislink::core::CoreError;
use vislink::registry::schemes;
use vislink::{
    Camera, Estimator, EstimatorConfig, Feature, FreeCamera, Kinematics, Points, Reconstructor,
    SuperScout, Twist,
};

fn estimator(substeps: usize) -> Result<Estimator, CoreError> {
    Estimator::new(
        Box::new(Points::new(Camera::new(800.0).unwrap(), 2)),
        Box::new(SuperScout::new(0.1, 0.05, 0.0, 0.5).unwrap()),
        schemes::by_name("rk4").unwrap(),
        EstimatorConfig {
            substeps,
            ..EstimatorConfig::default()
        },
    )
}

const GOOD: [f64; 6] = [10.0, -5.0, 2.0, -30.0, 12.0, 3.0];
const Q: [f64; 4] = [0.0, 0.0, 0.0, 0.1];

#[test]
fn zero_substeps_is_refused() {
    assert!(matches!(estimator(0), Err(CoreError::ZeroSubsteps)));
}

#[test]
fn non_positive_depth_is_refused_with_the_point_index() {
    let mut e = estimator(10).unwrap();
    for z in [0.0, -1.0] {
        let mut s = GOOD;
        s[5] = z;
        let err = e.initialize(0.0, &s, &Q).unwrap_err();
        assert_eq!(err, CoreError::NonPositiveDepth { index: 1, depth: z });
        assert!(err.to_string().contains("point 1"), "{err}");
    }
    let points = Points::new(Camera::new(800.0).unwrap(), 1);
    let mut out = [0.0; 3];
    let err = points
        .rate(&[0.0, 0.0, 0.0], &Twist::ZERO, &mut out)
        .unwrap_err();
    assert!(matches!(err, CoreError::NonPositiveDepth { index: 0, .. }));
}

#[test]
fn non_finite_state_and_inputs_are_refused() {
    let mut e = estimator(10).unwrap();
    for bad in [f64::NAN, f64::INFINITY] {
        let mut s = GOOD;
        s[1] = bad;
        assert!(matches!(
            e.initialize(0.0, &s, &Q),
            Err(CoreError::NonFinite {
                what: "state",
                index: 1,
                ..
            })
        ));
    }
    e.initialize(0.0, &GOOD, &Q).unwrap();
    let err = e.predict(&[0.1, f64::NAN, 0.0], 0.05).unwrap_err();
    assert!(
        matches!(
            err,
            CoreError::NonFinite {
                what: "inputs",
                index: 1,
                ..
            }
        ),
        "{err}"
    );
    assert_eq!(e.state(), GOOD, "a failed predict changes nothing");
    let err = e.measure(&[f64::NAN; 6]).unwrap_err();
    assert!(matches!(err, CoreError::NonFinite { .. }));
    assert_eq!(e.state(), GOOD);
}

#[test]
fn non_positive_or_non_finite_period_is_refused() {
    let mut e = estimator(10).unwrap();
    e.initialize(0.0, &GOOD, &Q).unwrap();
    for ts in [0.0, -0.05, f64::NAN, f64::INFINITY] {
        let err = e.predict(&[0.1, 0.0, 0.0], ts).unwrap_err();
        assert!(
            matches!(
                err,
                CoreError::InvalidParameter {
                    what: "control period Ts (s)",
                    ..
                }
            ),
            "{err}"
        );
    }
    assert_eq!(e.time(), 0.0);
}

#[test]
fn wrong_lengths_and_missing_initialization_are_refused() {
    let mut e = estimator(10).unwrap();
    assert_eq!(
        e.predict(&[0.1, 0.0, 0.0], 0.05),
        Err(CoreError::NotInitialized)
    );
    assert!(matches!(
        e.initialize(0.0, &GOOD[..3], &Q),
        Err(CoreError::DimensionMismatch { .. })
    ));
    e.initialize(0.0, &GOOD, &Q).unwrap();
    assert!(matches!(
        e.predict(&[0.1, 0.0], 0.05),
        Err(CoreError::DimensionMismatch {
            what: "inputs",
            expected: 3,
            got: 2
        })
    ));
    assert!(matches!(
        e.set_configuration(&[0.0]),
        Err(CoreError::DimensionMismatch { .. })
    ));
}

#[test]
fn a_point_driven_behind_the_camera_is_reported_and_the_state_kept() {
    let mut e = estimator(10).unwrap();
    e.initialize(0.0, &GOOD, &Q).unwrap();
    // 2 m/s forward for 1.5 s: the points 2 m and 3 m ahead end behind the camera.
    let err = e.predict(&[2.0, 0.0, 0.0], 1.5).unwrap_err();
    assert!(
        matches!(
            err,
            CoreError::NonPositiveDepth { .. } | CoreError::NonFinite { .. }
        ),
        "{err}"
    );
    assert_eq!(e.state(), GOOD);
    assert_eq!(e.time(), 0.0);
}

#[test]
fn bad_parameters_are_refused() {
    assert!(Camera::new(0.0).is_err());
    assert!(Camera::new(f64::NAN).is_err());
    assert!(SuperScout::new(f64::NAN, 0.0, 0.0, 0.5).is_err());
    let err = FreeCamera
        .check_configuration(&[0.0, 0.0, 0.0, 2.0, 0.0, 0.0, 0.0])
        .unwrap_err();
    assert!(err.to_string().contains("quaternion"), "{err}");
    match schemes::by_name("rk5") {
        Err(vislink::registry::RegistryError::UnknownName { what, name, known }) => {
            assert_eq!((what, name.as_str()), ("scheme", "rk5"));
            assert!(known.contains("rk4") && known.contains("exact"));
        }
        Err(other) => panic!("unexpected error {other}"),
        Ok(_) => panic!("rk5 is not a scheme"),
    }
}

fn any_f64() -> impl Strategy<Value = f64> {
    prop_oneof![
        Just(f64::NAN),
        Just(f64::INFINITY),
        Just(f64::NEG_INFINITY),
        Just(0.0),
        Just(-0.0),
        Just(f64::MAX),
        Just(f64::MIN_POSITIVE),
        -1e6..1e6f64,
    ]
}

proptest! {
    #![proptest_config(crate::support::config(2000))]

    /// Whatever numbers come in, the estimator never panics; on error its state, time and
    /// configuration are unchanged.
    fn hostile_numbers_never_panic_cases(
        state in proptest::array::uniform6(any_f64()),
        q in proptest::array::uniform4(any_f64()),
        u in proptest::array::uniform3(any_f64()),
        ts in any_f64(),
        name in prop_oneof![Just("euler"), Just("rk4"), Just("held-twist"), Just("exact")],
    ) {
        crate::support::case();
        let mut e = Estimator::new(
            Box::new(Points::new(Camera::new(800.0).unwrap(), 2)),
            Box::new(SuperScout::new(0.1, 0.05, 0.0, 0.5).unwrap()),
            schemes::by_name(name).unwrap(),
            EstimatorConfig::default(),
        ).unwrap();
        if e.initialize(0.0, &state, &q).is_err() {
            e.initialize(0.0, &GOOD, &Q).unwrap();
        }
        let before = (e.state().to_vec(), e.time(), e.configuration().to_vec());
        match e.predict(&u, ts) {
            Ok(()) => {
                prop_assert!(e.state().iter().all(|v| v.is_finite()));
                prop_assert!(e.state().chunks(3).all(|p| p[2] > 0.0));
            }
            Err(_) => {
                prop_assert_eq!(e.state(), &before.0[..]);
                prop_assert_eq!(e.time(), before.1);
                prop_assert_eq!(e.configuration(), &before.2[..]);
            }
        }
    }
}

#[test]
fn hostile_numbers_never_panic() {
    crate::support::counted(
        "bad_input::hostile_numbers_never_panic",
        hostile_numbers_never_panic_cases,
    );
}

/// A user feature whose `rate` has a sign error that its `interaction` does not have: the
/// debug-mode consistency check finds it at the first evaluation and names the component.
#[test]
fn consistency_check_catches_a_rate_that_disagrees_with_its_interaction() {
    use vislink::ComponentKind;
    struct Wrong(Points);
    impl Feature for Wrong {
        fn name(&self) -> String {
            "wrong points".into()
        }
        fn dim(&self) -> usize {
            self.0.dim()
        }
        fn component_kind(&self, i: usize) -> ComponentKind {
            self.0.component_kind(i)
        }
        fn component_name(&self, i: usize) -> String {
            self.0.component_name(i)
        }
        fn check_state(&self, s: &[f64]) -> Result<(), CoreError> {
            self.0.check_state(s)
        }
        fn rate(&self, s: &[f64], v: &Twist, out: &mut [f64]) -> Result<(), CoreError> {
            self.0.rate(s, v, out)?;
            out[4] = -out[4]; // the paper's kind of sign error, on the second point's Y
            Ok(())
        }
        fn interaction(&self, s: &[f64], out: &mut [f64]) -> Result<(), CoreError> {
            self.0.interaction(s, out)
        }
    }
    let build = || {
        Estimator::new(
            Box::new(Wrong(Points::new(Camera::new(800.0).unwrap(), 2))),
            Box::new(SuperScout::new(0.1, 0.05, 0.0, 0.5).unwrap()),
            schemes::by_name("rk4").unwrap(),
            EstimatorConfig::default(),
        )
        .unwrap()
    };
    // Off (the default): the wrong feature runs, and is silently wrong.
    let mut e = build();
    e.initialize(0.0, &GOOD, &Q).unwrap();
    e.predict(&[0.3, 0.1, 0.2], 0.05).unwrap();
    // On: the first evaluation is refused, naming the feature and the component.
    let mut e = build();
    e.set_consistency_check(Some(1e-9)).unwrap();
    e.initialize(0.0, &GOOD, &Q).unwrap();
    let err = e.predict(&[0.3, 0.1, 0.2], 0.05).unwrap_err();
    match &err {
        CoreError::InconsistentFeature {
            feature, component, ..
        } => {
            assert_eq!(feature, "wrong points");
            assert_eq!(*component, 4);
        }
        other => panic!("unexpected {other}"),
    }
    assert!(err.to_string().contains("component 4"), "{err}");
    assert!(e.set_consistency_check(Some(-1.0)).is_err());
    // The built-in points pass the check.
    let mut ok = estimator(10).unwrap();
    ok.set_consistency_check(Some(1e-12)).unwrap();
    ok.initialize(0.0, &GOOD, &Q).unwrap();
    ok.predict(&[0.3, 0.1, 0.2], 0.05).unwrap();
}

/// Guard rails of the estimate's status: a point driven behind the camera marks the
/// estimate invalid from then on (until re-initialized), and a reconstructed point leaving
/// the image is reported, without stopping the reconstruction.
#[test]
fn estimate_status_reports_invalid_and_out_of_view() {
    use vislink::core::EstimateStatus;
    let camera = Camera::new(800.0)
        .unwrap()
        .with_principal_point(320.0, 240.0)
        .unwrap()
        .with_image_size(640.0, 480.0)
        .unwrap();
    let mut e = Estimator::new(
        Box::new(Points::new(camera, 2)),
        Box::new(SuperScout::new(0.1, 0.05, 0.0, 0.5).unwrap()),
        schemes::by_name("rk4").unwrap(),
        EstimatorConfig::default(),
    )
    .unwrap();
    e.initialize(0.0, &GOOD, &Q).unwrap();
    assert_eq!(e.status(), &EstimateStatus::Valid);
    // Turning on the spot (pan platform): the points slide out of the 640 px wide image.
    let mut left_at = None;
    for k in 0..40 {
        e.predict(&[0.0, 0.0, 0.5], 0.05).unwrap();
        if let EstimateStatus::OutOfView { component, since } = e.status() {
            left_at.get_or_insert((k, *component, *since));
        }
    }
    let (k, component, since) = left_at.expect("the points leave the image");
    assert!(
        k > 0 && component % 3 == 0,
        "left at period {k}, component {component}"
    );
    assert!(since > 0.0 && e.status().is_valid());
    // Driving 2 m/s forward for 1.5 s takes the points (2 m and 3 m ahead) behind the camera.
    e.initialize(0.0, &GOOD, &Q).unwrap();
    let err = e.predict(&[2.0, 0.0, 0.0], 1.5).unwrap_err();
    assert!(
        matches!(e.status(), EstimateStatus::Invalid { since, .. } if *since == 0.0),
        "{:?}",
        e.status()
    );
    assert!(!e.status().is_valid());
    // From then on the estimator refuses to go on, naming the failure...
    let again = e.predict(&[0.0, 0.0, 0.0], 0.05).unwrap_err();
    assert!(
        matches!(again, CoreError::EstimateInvalid { .. }),
        "{again}"
    );
    assert!(again.to_string().contains(&err.to_string()), "{again}");
    assert!(matches!(
        e.measure(&GOOD),
        Err(CoreError::EstimateInvalid { .. })
    ));
    // ...until it is re-initialized from a full measurement.
    e.initialize(0.0, &GOOD, &Q).unwrap();
    assert_eq!(e.status(), &EstimateStatus::Valid);
    e.predict(&[0.1, 0.0, 0.0], 0.05).unwrap();
}

/// Guard rail: the plane that Algorithm 1 re-identifies from its points at every evaluation
/// degenerates during a blackout (the camera descends into the floor plane that holds the
/// target, so its image points become collinear). The estimator refuses with the condition
/// number and marks the estimate invalid; it never returns a silently wrong ellipse.
#[test]
fn a_plane_fit_that_degenerates_during_a_blackout_invalidates_the_estimate() {
    use nalgebra::Point3;
    use vislink::core::EstimateStatus;
    use vislink::{EllipseQuadric, PlanarEllipse, PlaneFit};
    let f = 800.0;
    let camera = Camera::new(f).unwrap();
    // An ellipse of 8 points on the floor, 0.5 m below the camera (camera y axis points down).
    let points: Vec<Point3<f64>> = (0..8)
        .map(|k| {
            let a = k as f64 * std::f64::consts::TAU / 8.0;
            Point3::new(0.4 * a.cos(), 0.5, 3.0 + 0.6 * a.sin())
        })
        .collect();
    let image: Vec<(f64, f64)> = points
        .iter()
        .map(|p| (f * p.x / p.z, f * p.y / p.z))
        .collect();
    let (ellipse, _) = EllipseQuadric::through_points(image.iter().copied(), f, 1e12).unwrap();
    let mut state = ellipse.e.to_vec();
    for (p, (x, y)) in points.iter().zip(&image) {
        state.extend([*x, *y, p.z]);
    }
    let mut e = Estimator::new(
        Box::new(PlanarEllipse::with_points(camera, 8, PlaneFit::default())),
        Box::new(FreeCamera),
        schemes::by_name("rk4").unwrap(),
        EstimatorConfig::default(),
    )
    .unwrap();
    e.initialize(0.0, &state, &[0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0])
        .unwrap();
    // Descend (+y is down) at 0.25 m/s: at t = 2 s the optical centre is in the floor plane.
    let down = [0.0, 0.25, 0.0, 0.0, 0.0, 0.0];
    let mut failure = None;
    for k in 0..60 {
        if let Err(err) = e.predict(&down, 0.05) {
            failure = Some((k, err));
            break;
        }
    }
    let (k, err) = failure.expect("the plane fit must fail before the camera reaches the plane");
    assert!(matches!(err, CoreError::IllConditioned { .. }), "{err}");
    assert!(err.to_string().contains("condition number"), "{err}");
    assert!(k > 5 && k < 40, "failed at period {k}");
    assert!(matches!(e.status(), EstimateStatus::Invalid { .. }));
    assert!(matches!(
        e.predict(&down, 0.05),
        Err(CoreError::EstimateInvalid { .. })
    ));
}
