//! The planar depth model (math §4): least-squares identification recovers a noiseless
//! plane and refuses degenerate point sets with the condition number; the plane dynamics
//! (4.3) and its exact displacement agree with the plane of exactly moved 3D points.

use crate::support::{self, assert_close, matrix_exponential_motion};
use nalgebra::{Point3, Vector3};
use proptest::prelude::*;
use vislink::features::FeatureError;
use vislink::{Camera, CoreError, Feature, Plane, PlaneDynamics, PlaneFit};

const F: f64 = 800.0;
const STEP: f64 = 1e-4;

/// The plane `π·p = 1` through three camera-frame points (cross product; independent of
/// vislink's fit).
pub fn plane_through(p: [Point3<f64>; 3]) -> Vector3<f64> {
    let n = (p[1] - p[0]).cross(&(p[2] - p[0]));
    n / n.dot(&p[0].coords)
}

/// A random plane holding a visible point, seen at least 17° away from edge-on, with two
/// orthonormal in-plane directions: `(centre, u, w)`.
pub fn plane_frame() -> impl Strategy<Value = (Point3<f64>, Vector3<f64>, Vector3<f64>)> {
    (
        (-200.0..200.0f64, -150.0..150.0f64, 1.5..6.0f64),
        proptest::array::uniform3(-1.0..1.0f64),
        -3.2..3.2f64,
    )
        .prop_filter_map("plane seen edge-on", |((x, y, z), n, spin)| {
            let c = Point3::new(x * z / F, y * z / F, z);
            let n = Vector3::from(n);
            if n.norm() < 0.2 {
                return None;
            }
            let n = n.normalize();
            if n.dot(&c.coords.normalize()).abs() < 0.3 {
                return None;
            }
            let helper = if n.x.abs() < 0.9 {
                Vector3::x()
            } else {
                Vector3::y()
            };
            let u0 = n.cross(&helper).normalize();
            let w0 = n.cross(&u0);
            let (s, k) = spin.sin_cos();
            Some((c, u0 * k + w0 * s, w0 * k - u0 * s))
        })
}

fn project(p: &Point3<f64>) -> [f64; 3] {
    [F * p.x / p.z, F * p.y / p.z, p.z]
}

proptest! {
    #![proptest_config(support::config(1000))]

    /// Noiseless points of a random plane give back that plane to ~1e-12 (relative).
    #[test]
    fn fit_recovers_a_noiseless_plane(
        (c, u, w) in plane_frame(),
        offsets in proptest::collection::vec((-0.5..0.5f64, -0.5..0.5f64), 3..12),
    ) {
        let points: Vec<Point3<f64>> = offsets.iter().map(|(s, t)| c + u * *s + w * *t).collect();
        prop_assume!(points.iter().all(|p| p.z > 0.2));
        let state: Vec<f64> = points.iter().flat_map(project).collect();
        let truth = plane_through([c, c + u, c + w]);
        match PlaneFit::default().fit_state(F, &state) {
            Ok(fit) => {
                let got = fit.plane.vector();
                assert_close("fitted plane", got.as_slice(), truth.as_slice(), 1e-12 * fit.condition.max(1.0), 0.0);
            }
            // Random offsets may be nearly collinear: then the refusal must name a large
            // condition number.
            Err(FeatureError::IllConditioned { condition, threshold, .. }) => {
                prop_assert!(condition > threshold);
            }
            Err(e) => panic!("unexpected error {e}"),
        }
    }

    /// `plane_of_state` (the rates' fit) gives `fit_state`'s plane bit for bit and refuses
    /// exactly what it refuses, with the same error, at thresholds on both sides of the
    /// fit's condition number (where its cheap bound cannot decide) and for nearly
    /// collinear points.
    #[test]
    fn the_rates_plane_is_the_fits_plane(
        (c, u, w) in plane_frame(),
        offsets in proptest::collection::vec((-0.5..0.5f64, -0.5..0.5f64), 3..30),
        squash in prop_oneof![Just(1.0), 1e-7..1.0f64],
        scale in 0.5..2.0f64,
    ) {
        let points: Vec<Point3<f64>> =
            offsets.iter().map(|(s, t)| c + u * *s + w * (*t * squash)).collect();
        prop_assume!(points.iter().all(|p| p.z > 0.2));
        let state: Vec<f64> = points.iter().flat_map(project).collect();
        let reference = PlaneFit::default().fit_state(F, &state);
        let condition = match &reference {
            Ok(fit) => fit.condition,
            Err(FeatureError::IllConditioned { condition, .. }) => *condition,
            Err(e) => panic!("unexpected error {e}"),
        };
        let thresholds = [1e6, condition * scale, condition, condition * (1.0 + 1e-12), 1.0];
        for threshold in thresholds {
            let fit = PlaneFit::with_max_condition(threshold);
            let expected = fit.fit_state(F, &state).map(|f| f.plane);
            prop_assert_eq!(fit.plane_of_state(F, &state), expected, "threshold {}", threshold);
        }
    }

    /// (4.3) equals central differences of the plane through three exactly moved points,
    /// and `Plane::displaced` equals that plane for a finite motion.
    fn plane_dynamics_match_exact_motion_cases((c, u, w) in plane_frame(), twist in support::twist()) {
        support::twist_case(&twist);
        let at = |tau: f64| {
            let motion = matrix_exponential_motion(&twist, tau);
            plane_through([c, c + u, c + w].map(|p| motion.inverse_transform_point(&p)))
        };
        let plane = Plane::from_vector(&at(0.0));
        let fd = (at(STEP) - at(-STEP)) / (2.0 * STEP);
        let rate = plane.rate(&twist).vector();
        assert_close("plane rate", rate.as_slice(), fd.as_slice(), 1e-6, 1e-6);
        // The feature's interaction, column by column.
        let feature = PlaneDynamics::new(Camera::new(F).unwrap());
        let mut l = [0.0; 18];
        feature.interaction(&[plane.a, plane.b, plane.c], &mut l).unwrap();
        for j in 0..6 {
            let at = |tau: f64| {
                let motion = support::unit_motion(j, tau);
                plane_through([c, c + u, c + w].map(|p| motion.inverse_transform_point(&p)))
            };
            let fd = (at(STEP) - at(-STEP)) / (2.0 * STEP);
            assert_close(&format!("plane L column {j}"), &[l[j], l[6 + j], l[12 + j]], fd.as_slice(), 1e-6, 1e-6);
        }
        // Exact displacement over one second of this twist: refused only if the new optical
        // centre lay on the plane (at 1/|π'| from it, π' the plane of the moved points).
        let exact = at(1.0);
        let moved = plane.displaced(&matrix_exponential_motion(&twist, 1.0)).unwrap_or_else(|e| {
            panic!("the new centre is {:e} m from the plane, yet: {e}", 1.0 / exact.norm())
        });
        assert_close("displaced plane", moved.vector().as_slice(), exact.as_slice(), 1e-10, 1e-3);
    }
}

#[test]
fn plane_dynamics_match_exact_motion() {
    support::counted_twists(
        "features_plane::plane_dynamics_match_exact_motion",
        plane_dynamics_match_exact_motion_cases,
    );
}

/// Collinear image points and fewer than three points are refused with typed errors; the
/// conversion to `CoreError` keeps the condition number.
#[test]
fn fit_refuses_degenerate_point_sets() {
    // Five points on one image line, various depths.
    let collinear: Vec<f64> = (0..5)
        .flat_map(|k| {
            let t = k as f64;
            [-100.0 + 40.0 * t, 30.0 + 15.0 * t, 2.0 + 0.3 * t]
        })
        .collect();
    let err = PlaneFit::default().fit_state(F, &collinear).unwrap_err();
    println!("collinear points: {err}");
    let FeatureError::IllConditioned {
        condition,
        threshold,
        ..
    } = err
    else {
        panic!("expected IllConditioned, got {err:?}");
    };
    assert!(
        condition > 1e12 && threshold == 1e6,
        "condition {condition:e}"
    );
    assert!(err.to_string().contains("condition number"));
    match CoreError::from(err) {
        CoreError::IllConditioned { condition: c, .. } => assert_eq!(c, condition),
        e => panic!("unexpected {e:?}"),
    }
    // Two points.
    let err = PlaneFit::default()
        .fit_state(F, &[0.0, 0.0, 2.0, 10.0, 5.0, 3.0])
        .unwrap_err();
    assert!(matches!(
        err,
        FeatureError::TooFewPoints {
            needed: 3,
            got: 2,
            ..
        }
    ));
    // A configurable threshold: well-spread points accepted at 1e6, refused at 1.5.
    let plane = Plane::new(0.1, -0.2, 0.3);
    let good: Vec<f64> = [
        (-150.0, -100.0),
        (140.0, -90.0),
        (20.0, 120.0),
        (-60.0, 40.0),
    ]
    .iter()
    .flat_map(|&(x, y)| [x, y, 1.0 / plane.inverse_depth_px(x, y, F)])
    .collect();
    let fit = PlaneFit::default().fit_state(F, &good).unwrap();
    println!("well-spread 4 points: condition {:.2}", fit.condition);
    assert!(fit.condition < 50.0);
    assert!(
        PlaneFit::with_max_condition(1.5)
            .fit_state(F, &good)
            .is_err()
    );
    // The rates' fit refuses the same sets with the same errors.
    for state in [&collinear[..], &[0.0, 0.0, 2.0, 10.0, 5.0, 3.0], &good[..5]] {
        assert_eq!(
            PlaneFit::default().plane_of_state(F, state),
            PlaneFit::default().fit_state(F, state).map(|f| f.plane)
        );
    }
    // Non-positive depth is named.
    let mut bad = good.clone();
    bad[5] = -1.0;
    assert_eq!(
        PlaneFit::default().plane_of_state(F, &bad),
        PlaneFit::default().fit_state(F, &bad).map(|f| f.plane)
    );
    assert!(matches!(
        PlaneFit::default().fit_state(F, &bad),
        Err(FeatureError::Core(CoreError::NonPositiveDepth {
            index: 1,
            ..
        }))
    ));
}

/// Condition numbers of typical configurations (math §4.2: ~7 for spread points, ~23 for
/// 10 points on a 90×50 px image ellipse), printed for the report.
#[test]
fn condition_numbers_of_typical_configurations() {
    let plane = Plane::new(0.05, 0.1, 0.25);
    let on_ellipse: Vec<f64> = (0..10)
        .flat_map(|k| {
            let t = k as f64 * std::f64::consts::TAU / 10.0;
            let (x, y) = (45.0 * t.cos() + 30.0, 25.0 * t.sin() - 20.0);
            [x, y, 1.0 / plane.inverse_depth_px(x, y, F)]
        })
        .collect();
    let spread: Vec<f64> = (0..10)
        .flat_map(|k| {
            let t = k as f64 * std::f64::consts::TAU / 10.0;
            let (x, y) = (300.0 * t.cos(), 220.0 * t.sin());
            [x, y, 1.0 / plane.inverse_depth_px(x, y, F)]
        })
        .collect();
    let a = PlaneFit::default().fit_state(F, &on_ellipse).unwrap();
    let b = PlaneFit::default().fit_state(F, &spread).unwrap();
    println!(
        "plane fit condition: 10 points on a 90x50 px ellipse {:.1}; 10 points spread over the image {:.1}",
        a.condition, b.condition
    );
    assert!(a.condition > 10.0 && a.condition < 60.0);
    assert!(b.condition < 10.0);
    assert_close(
        "fit",
        a.plane.vector().as_slice(),
        plane.vector().as_slice(),
        1e-12,
        0.0,
    );
}
