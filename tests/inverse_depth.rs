//! The inverse-depth point cloud (`InverseDepthCloud`, state `(X, Y, ρ = 1/z)` in
//! `PointCloud`'s blocks) against exact rigid-body geometry, against its own interaction
//! matrix and Jacobian, and against `PointCloud` on whole control periods.

use crate::support::alloc_counter::count_allocations;
use crate::support::{self, assert_close, matrix_exponential_motion, unit_motion, visible_point};
use nalgebra::Point3;
use proptest::prelude::*;
use vislink::core::se3_exp;
use vislink::core::{FeatureKernels, RigidFeature};
use vislink::features::PointCloud;
use vislink::registry::schemes;
use vislink::{
    Camera, ComponentKind, CoreError, Estimator, EstimatorConfig, Feature, InverseDepthCloud,
    Reconstructor, Twist, TwistMode,
};
use vislink_sim::convergence;

const F: f64 = 800.0;
const STEP: f64 = 1e-4;

/// `(X, Y, ρ)` of a camera-frame point, from geometry alone.
fn project(p: &Point3<f64>) -> [f64; 3] {
    [F * p.x / p.z, F * p.y / p.z, 1.0 / p.z]
}

/// The cloud's state of `points`, written from the geometry (not through the conversions).
fn state_of(cloud: &InverseDepthCloud, points: &[Point3<f64>]) -> Vec<f64> {
    let mut state = vec![0.0; 3 * points.len()];
    for (i, p) in points.iter().enumerate() {
        for (axis, v) in project(p).into_iter().enumerate() {
            state[cloud.index(i, axis)] = v;
        }
    }
    state
}

proptest! {
    #![proptest_config(support::config(1000))]

    /// The interaction rows equal central differences of the exact rigid motion of each 3D
    /// point (moved, reprojected, `ρ = 1/z`), column by column (a unit twist per column),
    /// and the rate equals `L v`: 1000 random visible configurations, with full and short
    /// blocks.
    fn interaction_matches_exact_motion_cases(
        points in proptest::collection::vec(visible_point(), 1..20), twist in support::twist()
    ) {
        support::twist_case(&twist);
        let n = points.len();
        let cloud = InverseDepthCloud::new(Camera::new(F).unwrap(), n);
        let state = state_of(&cloud, &points);
        let mut l = vec![0.0; 18 * n];
        cloud.interaction(&state, &mut l).unwrap();
        for column in 0..6 {
            // The exact motion of the unit twist over ±STEP, once for every point.
            let (plus, minus) = (unit_motion(column, STEP), unit_motion(column, -STEP));
            let label = |i| format!("point {i}, column {column}");
            let got = |i, a| l[6 * cloud.index(i, a) + column];
            support::assert_follows_motion(label, &points, (&plus, &minus), STEP, project, got);
        }
        let mut rate = vec![0.0; 3 * n];
        cloud.rate(&state, &twist, &mut rate).unwrap();
        let v = twist.to_array();
        for (row, r) in rate.iter().enumerate() {
            let lv: f64 = l[6 * row..6 * row + 6].iter().zip(&v).map(|(l, v)| l * v).sum();
            prop_assert!((lv - r).abs() <= 1e-9 * r.abs().max(1.0), "row {row}: {lv} vs {r}");
        }
        // The planar twist (`Vy = Ωx = Ωz = 0`) takes the rate's shorter path: also `L v`.
        let [vx, _, vz, _, wy, _] = v;
        let planar = [vx, 0.0, vz, 0.0, wy, 0.0];
        let mut short = vec![0.0; 3 * n];
        cloud.rate(&state, &Twist::from_array(planar), &mut short).unwrap();
        for (row, r) in short.iter().enumerate() {
            let lv: f64 = l[6 * row..6 * row + 6].iter().zip(&planar).map(|(l, v)| l * v).sum();
            prop_assert!((lv - r).abs() <= 1e-9 * r.abs().max(1.0), "planar row {row}: {lv} vs {r}");
        }
        // And the rate itself against the moving point (the twist at once).
        let (plus, minus) = (
            matrix_exponential_motion(&twist, STEP),
            matrix_exponential_motion(&twist, -STEP),
        );
        let label = |i| format!("rate of point {i}");
        let got = |i, a| rate[cloud.index(i, a)];
        support::assert_follows_motion(label, &points, (&plus, &minus), STEP, project, got);
    }

    /// The analytic Jacobian blocks equal central differences of the rate, in the layout
    /// the cloud declares (`PointCloud`'s).
    fn rate_jacobian_matches_differences_cases(
        points in proptest::collection::vec(visible_point(), 1..12), twist in support::twist()
    ) {
        support::twist_case(&twist);
        let cloud = InverseDepthCloud::new(Camera::new(F).unwrap(), points.len());
        let state = state_of(&cloud, &points);
        let layout = cloud.jacobian_layout();
        layout.check(cloud.dim()).unwrap();
        let len = layout.storage_len(cloud.dim());
        let (mut analytic, mut numeric) = (vec![0.0; len], vec![0.0; len]);
        cloud.rate_jacobian(&state, &twist, &mut analytic, &mut []).unwrap();
        let mut scratch = vec![0.0; 3 * cloud.dim()];
        vislink::core::finite_difference_jacobian(&cloud, &state, &twist, &mut numeric, &mut scratch)
            .unwrap();
        assert_close("inverse-depth rate Jacobian", &analytic, &numeric, 1e-6, 1e-3);
    }

    /// `displace` moves every point as rigid geometry does; `displace_sequence` equals the
    /// stepwise moves bit for bit; a rate range equals the whole rate's slice bit for bit.
    fn displacement_is_rigid_cases(
        points in proptest::collection::vec(visible_point(), 1..20), twist in support::twist()
    ) {
        support::twist_case(&twist);
        let n = points.len();
        let cloud = InverseDepthCloud::new(Camera::new(F).unwrap(), n);
        let start = state_of(&cloud, &points);
        let mut state = start.clone();
        let motion = se3_exp(&twist, 0.05);
        cloud.displace(&mut state, &motion).unwrap();
        let exact_motion = matrix_exponential_motion(&twist, 0.05);
        for (i, p) in points.iter().enumerate() {
            let exact = project(&exact_motion.inverse_transform_point(p));
            let got: Vec<f64> = (0..3).map(|a| state[cloud.index(i, a)]).collect();
            assert_close(&format!("moved point {i}"), &got, &exact, 1e-9, 1e-9);
        }
        let motions: Vec<_> = (1..=20).map(|k| se3_exp(&twist, 0.002 * k as f64)).collect();
        let (mut stepwise, mut sequence) = (vec![0.0; 3 * n], vec![0.0; 3 * n]);
        vislink::core::kernels::displace_stepwise(&cloud, &start, &mut stepwise, &motions).unwrap();
        cloud.displace_sequence(&start, &mut sequence, &motions).unwrap();
        prop_assert_eq!(&stepwise, &sequence);
        let mut whole = vec![0.0; 3 * n];
        cloud.rate(&start, &twist, &mut whole).unwrap();
        if n > 8 {
            let mut part = vec![0.0; 3 * n - 24];
            cloud.rate_range(24, &start[24..], &twist, &mut part).unwrap();
            prop_assert_eq!(&part[..], &whole[24..]);
        }
    }
}

#[test]
fn interaction_matches_exact_motion() {
    support::counted_twists(
        "inverse_depth::interaction_matches_exact_motion",
        interaction_matches_exact_motion_cases,
    );
}

#[test]
fn rate_jacobian_matches_differences() {
    support::counted_twists(
        "inverse_depth::rate_jacobian_matches_differences",
        rate_jacobian_matches_differences_cases,
    );
}

#[test]
fn displacement_is_rigid() {
    support::counted_twists(
        "inverse_depth::displacement_is_rigid",
        displacement_is_rigid_cases,
    );
}

proptest! {
    #![proptest_config(support::config(cfg_if_debug(100, 400)))]

    /// The fused period with its end checks (`displace_sequence_in_view`) gives the state,
    /// the first out-of-view component or the error of the stepwise moves followed by
    /// `check_state_in_view`: points leave the image and, over long motions, go behind
    /// the camera.
    #[test]
    fn fused_end_checks_are_the_stepwise_ones(
        points in proptest::collection::vec(visible_point(), 1..40),
        twist in support::twist(),
        duration in 0.01..3.0f64,
        bounded in any::<bool>(),
    ) {
        let n = points.len();
        let mut camera = Camera::new(F).unwrap();
        if bounded {
            camera = camera
                .with_principal_point(320.0, 240.0)
                .unwrap()
                .with_image_size(640.0, 480.0)
                .unwrap();
        }
        let cloud = InverseDepthCloud::new(camera, n);
        let start = state_of(&cloud, &points);
        let motions: Vec<_> = (0..10).map(|_| se3_exp(&twist, duration / 10.0)).collect();
        let (mut stepwise, mut fused) = (vec![0.0; 3 * n], vec![0.0; 3 * n]);
        let expected = vislink::core::kernels::displace_stepwise(&cloud, &start, &mut stepwise, &motions)
            .and_then(|()| cloud.check_state_in_view(&stepwise));
        let got = cloud.displace_sequence_in_view(&start, &mut fused, &motions);
        prop_assert_eq!(&got, &expected);
        if expected.is_ok() {
            prop_assert_eq!(&fused, &stepwise);
        }
    }
}

/// 400 cases with optimizations, 100 in a debug build (test time; not a geometry test: the
/// fused period against the stepwise one).
const fn cfg_if_debug(debug: u32, release: u32) -> u32 {
    if cfg!(debug_assertions) {
        debug
    } else {
        release
    }
}

#[test]
fn names_kinds_conversions_and_bad_states() {
    let camera = Camera::new(F)
        .unwrap()
        .with_principal_point(320.0, 240.0)
        .unwrap()
        .with_image_size(640.0, 480.0)
        .unwrap();
    let n = 19;
    let cloud = InverseDepthCloud::new(camera, n);
    assert_eq!(cloud.dim(), 3 * n);
    assert_eq!(cloud.component_name(cloud.index(4, 0)), "X5");
    assert_eq!(cloud.component_name(cloud.index(18, 1)), "Y19");
    assert_eq!(cloud.component_name(cloud.index(0, 2)), "rho1");
    assert_eq!(
        cloud.component_kind(cloud.index(9, 2)),
        ComponentKind::Hidden
    );
    assert_eq!(
        cloud.component_kind(cloud.index(9, 1)),
        ComponentKind::Measured
    );
    let interleaved: Vec<f64> = (0..n)
        .flat_map(|i| [3.0 * i as f64, -2.0 * i as f64, 0.5 + 0.25 * i as f64])
        .collect();
    let mut state = vec![0.0; 3 * n];
    cloud.from_interleaved(&interleaved, &mut state).unwrap();
    assert_eq!(state[cloud.index(2, 2)], 1.0);
    let mut back = vec![0.0; 3 * n];
    cloud.to_interleaved(&state, &mut back).unwrap();
    assert_close("round trip", &back, &interleaved, 1e-15, 1.0);
    assert_eq!(cloud.check_state(&state), Ok(()));
    assert_eq!(cloud.out_of_view(&state), None);
    let twist = Twist::from_array([0.1, 0.0, 0.2, 0.0, 0.1, 0.0]);
    let mut out = vec![0.0; 3 * n];
    // Point 17 behind the camera (ρ < 0: depth 1/ρ), point 11 at infinity, point 5 off
    // the image.
    let mut bad = state.clone();
    bad[cloud.index(17, 2)] = -0.5;
    let behind = Err(CoreError::NonPositiveDepth {
        index: 17,
        depth: -2.0,
    });
    assert_eq!(cloud.check_state(&bad), behind);
    assert_eq!(cloud.rate(&bad, &twist, &mut out), behind);
    bad[cloud.index(11, 2)] = 0.0;
    assert!(matches!(
        cloud.check_state(&bad),
        Err(CoreError::InvalidParameter { value, .. }) if value == 0.0
    ));
    bad[cloud.index(5, 1)] = 300.0;
    assert_eq!(cloud.out_of_view(&bad), Some(cloud.index(5, 1)));
    bad[cloud.index(3, 0)] = f64::NAN;
    assert!(matches!(
        cloud.check_state(&bad),
        Err(CoreError::NonFinite { index, .. }) if index == cloud.index(3, 0)
    ));
    assert!(
        cloud
            .rate_range(5, &state[5..], &twist, &mut out[5..])
            .is_err()
    );
    assert!(cloud.rate(&state[1..], &twist, &mut out[1..]).is_err());
}

/// `scheme` over the first `periods` periods of `motion` with `substeps`, from `start`.
fn integrate(
    feature: Box<dyn Feature>,
    motion: &convergence::Motion,
    scheme: &str,
    substeps: usize,
    start: &[f64],
    periods: usize,
) -> Vec<Vec<f64>> {
    let mut e = Estimator::new(
        feature,
        Box::new(motion.kinematics.clone()),
        schemes::by_name(scheme).unwrap(),
        EstimatorConfig {
            substeps,
            twist_mode: TwistMode::Varying,
        },
    )
    .unwrap();
    e.initialize(0.0, start, &motion.start).unwrap();
    motion.inputs[..periods]
        .iter()
        .map(|u| {
            e.predict(u, motion.period).unwrap();
            e.state().to_vec()
        })
        .collect()
}

/// RK4 on the inverse-depth state converges with order 4 to the exact world (errors in
/// pixels and metres after converting back to `(X, Y, z)`), on the strong Super-Scout
/// motion (varying twist).
#[test]
fn rk4_is_fourth_order_in_inverse_depth() {
    let m = convergence::strong_superscout_motion().unwrap();
    let truth = convergence::truth(&m).unwrap();
    let n = m.world.landmarks.len();
    let cloud = InverseDepthCloud::new(m.world.camera, n);
    let mut start = vec![0.0; 3 * n];
    cloud.from_interleaved(&truth[0], &mut start).unwrap();
    let periods = m.inputs.len();
    let errors: Vec<(f64, f64)> = [5, 10, 20, 40]
        .iter()
        .map(|&substeps| {
            let run = integrate(
                Box::new(cloud.clone()),
                &m,
                "rk4",
                substeps,
                &start,
                periods,
            );
            let mut back = vec![0.0; 3 * n];
            run.iter()
                .zip(&truth[1..])
                .fold((0.0f64, 0.0f64), |w, (s, exact)| {
                    cloud.to_interleaved(s, &mut back).unwrap();
                    let e = convergence::state_error(exact, &back);
                    (w.0.max(e.features_px), w.1.max(e.depth_m))
                })
        })
        .collect();
    for pair in errors.windows(2) {
        for (coarse, fine) in [(pair[0].0, pair[1].0), (pair[0].1, pair[1].1)] {
            let order = (coarse / fine).log2();
            assert!(
                (order - 4.0).abs() <= 0.25,
                "order {order:.3} ({coarse:e} -> {fine:e}), errors {errors:?}"
            );
        }
    }
}

/// On the dense plane motion (1000 points): one RK4 period and five RK4/ABM4 periods in
/// inverse depth agree with `PointCloud`'s (converted) to ~1e-12 relative; the exact
/// solver agrees to rounding.
#[test]
fn periods_agree_with_point_cloud() {
    let m = convergence::dense_plane_motion(1000).unwrap();
    let n = m.world.landmarks.len();
    let truth = convergence::truth(&m).unwrap();
    let (cloud, inverse) = (
        PointCloud::new(m.world.camera, n),
        InverseDepthCloud::new(m.world.camera, n),
    );
    let (mut a, mut b) = (vec![0.0; 3 * n], vec![0.0; 3 * n]);
    cloud.from_interleaved(&truth[0], &mut a).unwrap();
    inverse.from_interleaved(&truth[0], &mut b).unwrap();
    for (scheme, periods, rel) in [
        ("rk4", 1, 1e-12),
        ("rk4", 5, 1e-12),
        ("abm4", 5, 1e-11),
        ("exact", 5, 1e-13),
    ] {
        let x = integrate(Box::new(cloud.clone()), &m, scheme, 10, &a, periods);
        let y = integrate(Box::new(inverse.clone()), &m, scheme, 10, &b, periods);
        let (mut cx, mut cy) = (vec![0.0; 3 * n], vec![0.0; 3 * n]);
        for (k, (x, y)) in x.iter().zip(&y).enumerate() {
            cloud.to_interleaved(x, &mut cx).unwrap();
            inverse.to_interleaved(y, &mut cy).unwrap();
            // Pixels and metres judged apart (their scales differ).
            let pick = |v: &[f64], depth: bool| -> Vec<f64> {
                v.chunks_exact(3)
                    .flat_map(|p| if depth { vec![p[2]] } else { vec![p[0], p[1]] })
                    .collect()
            };
            for depth in [false, true] {
                assert_close(
                    &format!("{scheme} period {} depth {depth}", k + 1),
                    &pick(&cy, depth),
                    &pick(&cx, depth),
                    rel,
                    1e-9,
                );
            }
            let e = convergence::state_error(&truth[k + 1], &cy);
            assert!(e.features_px < 1e-6 && e.depth_m < 1e-8, "{scheme}: {e:?}");
        }
    }
}

/// Control periods of RK4, ABM4 and the exact solver on the inverse-depth cloud allocate
/// nothing after setup (400 points: chunked steps).
#[test]
fn inverse_depth_periods_allocate_nothing() {
    let m = convergence::dense_plane_motion(400).unwrap();
    let n = m.world.landmarks.len();
    let truth = convergence::truth(&m).unwrap();
    let inverse = InverseDepthCloud::new(m.world.camera, n);
    let states: Vec<Vec<f64>> = truth
        .iter()
        .map(|s| {
            let mut out = vec![0.0; 3 * n];
            inverse.from_interleaved(s, &mut out).unwrap();
            out
        })
        .collect();
    for scheme in ["rk4", "abm4", "exact", "bdf4"] {
        let mut e = Estimator::new(
            Box::new(inverse.clone()),
            Box::new(m.kinematics.clone()),
            schemes::by_name(scheme).unwrap(),
            EstimatorConfig {
                substeps: 10,
                twist_mode: TwistMode::Varying,
            },
        )
        .unwrap();
        e.initialize(0.0, &states[0], &m.start).unwrap();
        let (count, result) = count_allocations(|| {
            for (k, (u, image)) in m.inputs.iter().zip(&states[1..]).take(6).enumerate() {
                e.predict(u, m.period)?;
                if k % 2 == 1 {
                    e.measure(image)?;
                }
            }
            Ok::<(), CoreError>(())
        });
        result.unwrap();
        assert_eq!(count, 0, "{scheme} allocated {count} times");
    }
}
