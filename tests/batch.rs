//! The batch point feature (`PointCloud`, blocks of 8 points interleaved by component)
//! against exact rigid-body geometry and against `Points`; chunked integration against
//! whole-state integration, bit for bit.

use crate::support::{self, ContractOnly, assert_close, matrix_exponential_motion, visible_point};
use nalgebra::{Isometry3, Point3};
use proptest::prelude::*;
use vislink::core::simd::{self, SimdPath};
use vislink::core::{BlockLayout, FeatureKernels, RigidFeature, se3_exp};
use vislink::features::PointCloud;
use vislink::registry::schemes;
use vislink::{
    Camera, ComponentKind, CoreError, Estimator, EstimatorConfig, Feature, Points, Reconstructor,
    Twist, TwistMode,
};
use vislink_sim::convergence;

const F: f64 = 800.0;
const STEP: f64 = 1e-4;

fn project(p: &Point3<f64>) -> [f64; 3] {
    [F * p.x / p.z, F * p.y / p.z, p.z]
}

/// The interleaved `(X, Y, z)` state of `points`, and the cloud's own state.
fn states(cloud: &PointCloud, points: &[Point3<f64>]) -> (Vec<f64>, Vec<f64>) {
    let interleaved: Vec<f64> = points.iter().flat_map(project).collect();
    let mut soa = vec![0.0; interleaved.len()];
    cloud.from_interleaved(&interleaved, &mut soa).unwrap();
    (interleaved, soa)
}

proptest! {
    #![proptest_config(support::config(1000))]

    /// Every point's `(X_dot, Y_dot, z_dot)` equals the central difference of its exactly
    /// moved and reprojected 3D point, for clouds with full and short blocks.
    fn cloud_rate_matches_exact_motion_cases(
        points in proptest::collection::vec(visible_point(), 1..21), twist in support::twist()
    ) {
        support::twist_case(&twist);
        let cloud = PointCloud::new(Camera::new(F).unwrap(), points.len());
        let (_, state) = states(&cloud, &points);
        let mut rate = vec![0.0; state.len()];
        cloud.rate(&state, &twist, &mut rate).unwrap();
        // The camera's exact motion over ±STEP (one matrix exponential per side, for every
        // point).
        let (plus, minus) = (
            matrix_exponential_motion(&twist, STEP),
            matrix_exponential_motion(&twist, -STEP),
        );
        let label = |i| format!("point {i}");
        let got = |i, a| rate[cloud.index(i, a)];
        support::assert_follows_motion(label, &points, (&plus, &minus), STEP, project, got);
    }

    /// The cloud computes exactly `Points`' rates (same formulas, another order), and its
    /// interaction matrix reproduces its rate (`L v`), row for row equal to `Points`' rows.
    fn cloud_equals_points_cases(
        points in proptest::collection::vec(visible_point(), 1..21), twist in support::twist()
    ) {
        support::twist_case(&twist);
        let n = points.len();
        let camera = Camera::new(F).unwrap();
        let (cloud, reference) = (PointCloud::new(camera, n), Points::new(camera, n));
        let (interleaved, state) = states(&cloud, &points);
        let (mut a, mut b) = (vec![0.0; 3 * n], vec![0.0; 3 * n]);
        reference.rate(&interleaved, &twist, &mut a).unwrap();
        cloud.rate(&state, &twist, &mut b).unwrap();
        let mut back = vec![0.0; 3 * n];
        cloud.to_interleaved(&b, &mut back).unwrap();
        prop_assert_eq!(&a, &back);
        let (mut la, mut lb) = (vec![0.0; 18 * n], vec![0.0; 18 * n]);
        reference.interaction(&interleaved, &mut la).unwrap();
        cloud.interaction(&state, &mut lb).unwrap();
        let v = twist.to_array();
        for i in 0..n {
            for axis in 0..3 {
                let row = cloud.index(i, axis);
                prop_assert_eq!(&lb[6 * row..6 * row + 6], &la[18 * i + 6 * axis..18 * i + 6 * axis + 6]);
                let lv: f64 = lb[6 * row..6 * row + 6].iter().zip(&v).map(|(l, v)| l * v).sum();
                prop_assert!((lv - b[row]).abs() <= 1e-9 * b[row].abs().max(1.0));
            }
        }
        prop_assert_eq!(cloud.component_kind(cloud.index(n - 1, 2)), ComponentKind::Hidden);
        prop_assert_eq!(cloud.component_name(cloud.index(n - 1, 1)), format!("Y{n}"));
    }

    /// The analytic Jacobian blocks equal central differences of the rate (zero between
    /// different points), in the layout the cloud declares.
    fn cloud_rate_jacobian_matches_differences_cases(
        points in proptest::collection::vec(visible_point(), 1..12), twist in support::twist()
    ) {
        support::twist_case(&twist);
        let cloud = PointCloud::new(Camera::new(F).unwrap(), points.len());
        let (_, state) = states(&cloud, &points);
        let layout = cloud.jacobian_layout();
        layout.check(cloud.dim()).unwrap();
        let len = layout.storage_len(cloud.dim());
        let (mut analytic, mut numeric) = (vec![0.0; len], vec![0.0; len]);
        cloud.rate_jacobian(&state, &twist, &mut analytic, &mut []).unwrap();
        let mut scratch = vec![0.0; 3 * cloud.dim()];
        vislink::core::finite_difference_jacobian(&cloud, &state, &twist, &mut numeric, &mut scratch)
            .unwrap();
        assert_close("cloud rate Jacobian", &analytic, &numeric, 1e-6, 1e-3);
    }

    /// `displace` moves every point exactly as rigid geometry does, and as `Points` does.
    fn cloud_displacement_is_rigid_cases(
        points in proptest::collection::vec(visible_point(), 1..21), twist in support::twist()
    ) {
        support::twist_case(&twist);
        let n = points.len();
        let camera = Camera::new(F).unwrap();
        let cloud = PointCloud::new(camera, n);
        let (mut interleaved, mut state) = states(&cloud, &points);
        let motion: Isometry3<f64> = se3_exp(&twist, 0.05);
        cloud.displace(&mut state, &motion).unwrap();
        Points::new(camera, n).displace(&mut interleaved, &motion).unwrap();
        let mut back = vec![0.0; 3 * n];
        cloud.to_interleaved(&state, &mut back).unwrap();
        assert_close("cloud vs points displace", &back, &interleaved, 1e-12, 1e-9);
        let exact_motion = matrix_exponential_motion(&twist, 0.05);
        for (i, p) in points.iter().enumerate() {
            let exact = project(&exact_motion.inverse_transform_point(p));
            let got: Vec<f64> = (0..3).map(|a| state[cloud.index(i, a)]).collect();
            assert_close(&format!("moved point {i}"), &got, &exact, 1e-9, 1e-9);
        }
    }
}

#[test]
fn cloud_rate_matches_exact_motion() {
    support::counted_twists(
        "batch::cloud_rate_matches_exact_motion",
        cloud_rate_matches_exact_motion_cases,
    );
}

#[test]
fn cloud_equals_points() {
    support::counted_twists("batch::cloud_equals_points", cloud_equals_points_cases);
}

#[test]
fn cloud_rate_jacobian_matches_differences() {
    support::counted_twists(
        "batch::cloud_rate_jacobian_matches_differences",
        cloud_rate_jacobian_matches_differences_cases,
    );
}

#[test]
fn cloud_displacement_is_rigid() {
    support::counted_twists(
        "batch::cloud_displacement_is_rigid",
        cloud_displacement_is_rigid_cases,
    );
}

#[test]
fn index_and_point_of_are_inverse_and_cover_the_state() {
    for n in [1, 7, 8, 9, 23, 24, 25] {
        let cloud = PointCloud::new(Camera::new(F).unwrap(), n);
        let mut seen = vec![false; 3 * n];
        for i in 0..n {
            for axis in 0..3 {
                let index = cloud.index(i, axis);
                assert!(!seen[index], "n = {n}: index {index} used twice");
                seen[index] = true;
                assert_eq!(cloud.point_of(index), (i, axis));
            }
        }
        assert!(seen.iter().all(|s| *s));
        let sizes: usize = match cloud.jacobian_layout() {
            BlockLayout::Blocks(b) => b.iter().sum(),
            BlockLayout::Uniform(_) => unreachable!("a cloud declares its blocks"),
        };
        assert_eq!(sizes, 3 * n);
    }
}

#[test]
fn bad_states_are_named_like_points() {
    let camera = Camera::new(F)
        .unwrap()
        .with_principal_point(320.0, 240.0)
        .unwrap()
        .with_image_size(640.0, 480.0)
        .unwrap();
    let n = 19;
    let (cloud, points) = (PointCloud::new(camera, n), Points::new(camera, n));
    let base: Vec<Point3<f64>> = (0..n)
        .map(|i| Point3::new(0.01 * i as f64, -0.02 * i as f64, 2.0 + 0.1 * i as f64))
        .collect();
    let (mut interleaved, mut state) = states(&cloud, &base);
    assert_eq!(cloud.check_state(&state), Ok(()));
    assert_eq!(cloud.out_of_view(&state), None);
    // Point 17 behind the camera, point 11 outside the image.
    interleaved[3 * 17 + 2] = -1.0;
    interleaved[3 * 11 + 1] = 300.0;
    cloud.from_interleaved(&interleaved, &mut state).unwrap();
    assert_eq!(cloud.check_state(&state), points.check_state(&interleaved));
    assert!(matches!(
        cloud.check_state(&state),
        Err(CoreError::NonPositiveDepth { index: 17, .. })
    ));
    let twist = Twist::from_array([0.1, 0.0, 0.2, 0.0, 0.1, 0.0]);
    let mut out = vec![0.0; 3 * n];
    assert!(matches!(
        cloud.rate(&state, &twist, &mut out),
        Err(CoreError::NonPositiveDepth { index: 17, .. })
    ));
    assert_eq!(cloud.out_of_view(&state), Some(cloud.index(11, 1)));
    assert_eq!(points.out_of_view(&interleaved), Some(3 * 11 + 1));
    state[cloud.index(3, 0)] = f64::NAN;
    assert!(matches!(
        cloud.check_state(&state),
        Err(CoreError::NonFinite { index, .. }) if index == cloud.index(3, 0)
    ));
}

/// Runs `scheme` over the first 5 periods of `motion` and returns the final state.
fn integrate(
    feature: Box<dyn Feature>,
    motion: &convergence::Motion,
    scheme: &str,
    start: &[f64],
) -> Vec<f64> {
    let mut e = Estimator::new(
        feature,
        Box::new(motion.kinematics.clone()),
        schemes::by_name(scheme).unwrap(),
        EstimatorConfig {
            substeps: 10,
            twist_mode: TwistMode::Varying,
        },
    )
    .unwrap();
    e.initialize(0.0, start, &motion.start).unwrap();
    for u in &motion.inputs[..5] {
        e.predict(u, motion.period).unwrap();
    }
    e.state().to_vec()
}

/// A state large enough for chunked steps (n = 1000 points): RK4 and ABM4 chunked equal the
/// whole-state steps bit for bit, for both layouts; the cloud equals points bit for bit
/// without fused multiply-adds (the AVX2 path, or the portable one on a CPU without it)
/// and to rounding with them (the default AVX2+FMA path); BDF4 and the exact solver agree
/// across layouts to rounding.
#[test]
fn chunked_integration_equals_whole_state_integration() {
    let m = convergence::dense_plane_motion(1000).unwrap();
    let n = m.world.landmarks.len();
    let truth = convergence::truth(&m).unwrap();
    let camera = m.world.camera;
    let cloud = PointCloud::new(camera, n);
    let mut start = vec![0.0; 3 * n];
    cloud.from_interleaved(&truth[0], &mut start).unwrap();
    for scheme in ["rk4", "abm4"] {
        let chunked = integrate(Box::new(cloud.clone()), &m, scheme, &start);
        let whole = integrate(Box::new(ContractOnly(cloud.clone())), &m, scheme, &start);
        assert_eq!(chunked, whole, "{scheme}: cloud chunked vs whole");
        let points = integrate(Box::new(Points::new(camera, n)), &m, scheme, &truth[0]);
        let points_whole = integrate(
            Box::new(ContractOnly(Points::new(camera, n))),
            &m,
            scheme,
            &truth[0],
        );
        assert_eq!(points, points_whole, "{scheme}: points chunked vs whole");
        let mut back = vec![0.0; 3 * n];
        cloud.to_interleaved(&chunked, &mut back).unwrap();
        assert_close(scheme, &back, &points, 1e-13, 1.0);
        let (unfused, points_unfused) = simd::with_path(SimdPath::Avx2, || {
            (
                integrate(Box::new(cloud.clone()), &m, scheme, &start),
                integrate(Box::new(Points::new(camera, n)), &m, scheme, &truth[0]),
            )
        });
        cloud.to_interleaved(&unfused, &mut back).unwrap();
        assert_eq!(back, points_unfused, "{scheme}: cloud vs points, no FMA");
        let error = convergence::state_error(&truth[5], &points);
        assert!(
            error.features_px < 1e-7 && error.depth_m < 1e-10,
            "{scheme}: {error:?}"
        );
    }
    for scheme in ["bdf4", "exact"] {
        let c = integrate(Box::new(cloud.clone()), &m, scheme, &start);
        let p = integrate(Box::new(Points::new(camera, n)), &m, scheme, &truth[0]);
        let mut back = vec![0.0; 3 * n];
        cloud.to_interleaved(&c, &mut back).unwrap();
        assert_close(scheme, &back, &p, 1e-12, 1e-9);
    }
}

/// The parallel cloud (a caller-provided pool of 2 threads) equals the serial one bit for
/// bit: rates, rigid transforms, a whole exact-solver run, and the first failing point.
#[test]
fn parallel_cloud_equals_serial_cloud() {
    let pool = support::pool_of_two();
    // 20 000 points: three parallel tasks of 8192 points.
    let m = convergence::dense_plane_motion(20_000).unwrap();
    let n = m.world.landmarks.len();
    let camera = m.world.camera;
    let (serial, parallel) = (
        PointCloud::new(camera, n),
        PointCloud::with_pool(camera, n, pool),
    );
    let mut start = vec![0.0; 3 * n];
    m.world
        .observe(m.kinematics.as_ref(), &m.start, 0.0, &mut start)
        .unwrap();
    let mut state = vec![0.0; 3 * n];
    serial.from_interleaved(&start, &mut state).unwrap();
    let twist = Twist::from_array([0.3, -0.1, 0.8, 0.05, 0.2, -0.1]);
    let (mut a, mut b) = (vec![0.0; 3 * n], vec![0.0; 3 * n]);
    serial.rate(&state, &twist, &mut a).unwrap();
    parallel.rate(&state, &twist, &mut b).unwrap();
    assert_eq!(a, b);
    let motion = se3_exp(&twist, 0.05);
    let (mut sa, mut sb) = (state.clone(), state.clone());
    serial.displace(&mut sa, &motion).unwrap();
    parallel.displace(&mut sb, &motion).unwrap();
    assert_eq!(sa, sb);
    let ends: Vec<Vec<f64>> = [serial.clone(), parallel.clone()]
        .into_iter()
        .map(|cloud| integrate(Box::new(cloud), &m, "exact", &state))
        .collect();
    assert_eq!(ends[0], ends[1]);
    // Two bad points in different tasks: both report the first, by index.
    let mut bad = state.clone();
    bad[serial.index(17_000, 2)] = -1.0;
    bad[serial.index(9_000, 2)] = 0.0;
    let expected = Err(CoreError::NonPositiveDepth {
        index: 9_000,
        depth: 0.0,
    });
    assert_eq!(serial.rate(&bad, &twist, &mut a), expected);
    assert_eq!(parallel.rate(&bad, &twist, &mut b), expected);
    assert_eq!(parallel.displace(&mut bad.clone(), &motion), expected);
}

/// The expected answer of `FeatureKernels::check_state_in_view`: the two calls it stands for.
fn two_calls(feature: &dyn Feature, state: &[f64]) -> Result<Option<usize>, CoreError> {
    feature.check_state(state)?;
    Ok(feature.out_of_view(state))
}

proptest! {
    #![proptest_config(support::config(200))]

    /// The one-pass check of a predicted state equals `check_state` then `out_of_view`
    /// (the same first error, the same component out of view), for both layouts, with and
    /// without image bounds, on states with a bad depth, a NaN or a point off the image.
    #[test]
    fn one_pass_check_equals_the_two_calls(
        n in 1usize..40,
        defects in proptest::collection::vec((0usize..40, 0usize..3, 0usize..5), 0..4),
        bounded in any::<bool>(),
    ) {
        let mut camera = Camera::new(F).unwrap();
        if bounded {
            camera = camera
                .with_principal_point(320.0, 240.0)
                .unwrap()
                .with_image_size(640.0, 480.0)
                .unwrap();
        }
        let (cloud, points) = (PointCloud::new(camera, n), Points::new(camera, n));
        let base: Vec<Point3<f64>> = (0..n)
            .map(|i| Point3::new(0.01 * i as f64, -0.02 * i as f64, 2.0 + 0.1 * i as f64))
            .collect();
        let (mut interleaved, mut state) = states(&cloud, &base);
        for (point, component, kind) in defects {
            let value = [-1.0, 0.0, f64::NAN, 1e4, -1e4][kind];
            interleaved[3 * (point % n) + component] = value;
        }
        // Written in directly (`from_interleaved` refuses a bad state).
        for i in 0..n {
            for c in 0..3 {
                state[cloud.index(i, c)] = interleaved[3 * i + c];
            }
        }
        // Compared through `Debug`: an error may carry a NaN.
        let same = |feature: &dyn FeatureKernels, state: &[f64]| {
            format!("{:?}", feature.check_state_in_view(state))
                == format!("{:?}", two_calls(feature, state))
        };
        prop_assert!(same(&points, &interleaved));
        prop_assert!(same(&cloud, &state));
        prop_assert!(same(&cloud, &state[..state.len() - 1]));
    }
}

proptest! {
    #![proptest_config(support::config(100))]

    /// The one-pass out-of-place rigid move equals the copy then the in-place move, bit
    /// for bit, and fails with the same error (a point behind the camera before or after
    /// the move), for both layouts.
    #[test]
    fn out_of_place_displace_equals_copy_then_displace(
        n in 1usize..40,
        twist in proptest::array::uniform6(-1.0f64..1.0),
        behind in proptest::option::of(0usize..40),
        tau in 0.01f64..3.0,
    ) {
        let camera = Camera::new(F).unwrap();
        let (cloud, points) = (PointCloud::new(camera, n), Points::new(camera, n));
        let base: Vec<Point3<f64>> = (0..n)
            .map(|i| Point3::new(0.1 * i as f64 - 1.0, -0.05 * i as f64, 0.5 + 0.1 * i as f64))
            .collect();
        let (mut interleaved, mut state) = states(&cloud, &base);
        if let Some(i) = behind {
            interleaved[3 * (i % n) + 2] = -0.5;
            state[cloud.index(i % n, 2)] = -0.5;
        }
        // Long moves (tau up to 3 s at up to 1 m/s) carry some points behind the camera.
        let motion = se3_exp(&Twist::from_array(twist), tau);
        let features: [(&dyn RigidFeature, &[f64]); 2] =
            [(&points, &interleaved), (&cloud, &state)];
        for (feature, start) in features {
            let mut in_place = start.to_vec();
            let expected = feature.displace(&mut in_place, &motion);
            let mut out = vec![0.0; start.len()];
            let got = feature.displace_from(start, &mut out, &motion);
            prop_assert_eq!(format!("{got:?}"), format!("{expected:?}"));
            if expected.is_ok() {
                prop_assert_eq!(&out, &in_place);
            }
        }
    }
}

/// A chunked ABM4 step checks chunk by chunk that it continues from its last result: a
/// state changed between steps (here in its last chunk, after the first chunks were
/// already advanced) restarts the scheme from the changed state, exactly like a fresh
/// ABM4 started there, and leaves no trace of the abandoned multistep step.
#[test]
fn chunked_abm4_restarts_when_the_state_was_changed_between_steps() {
    use vislink::core::{FeatureSystem, SystemScratch};
    use vislink::integrators::Abm4;
    use vislink::{Integrator, Kinematics};
    let n = 400; // 1200 components: 3 chunks of 480 or fewer.
    let m = convergence::dense_plane_motion(n).unwrap();
    let cloud = PointCloud::new(m.world.camera, n);
    let truth = convergence::truth(&m).unwrap();
    let mut start = vec![0.0; 3 * n];
    cloud.from_interleaved(&truth[0], &mut start).unwrap();
    let robot: &dyn Kinematics = m.kinematics.as_ref();
    let mut scratch = SystemScratch::new(&cloud, robot);
    let mut system = FeatureSystem::new(
        &cloud,
        robot,
        0.0,
        &m.start,
        &m.inputs[0],
        TwistMode::Varying,
        &mut scratch,
    )
    .unwrap();
    let h = m.period / 10.0;
    let mut abm = Abm4::new();
    abm.prepare(start.len());
    let mut psi = start.clone();
    for i in 0..5 {
        abm.step(&mut system, i as f64 * h, h, &mut psi).unwrap();
    }
    assert_eq!((abm.starts(), abm.multistep_steps()), (1, 2));
    let last = psi.len() - 1;
    psi[last] *= 1.0 + 1e-9;
    let changed = psi.clone();
    abm.step(&mut system, 5.0 * h, h, &mut psi).unwrap();
    assert_eq!((abm.starts(), abm.multistep_steps()), (2, 2));
    let mut fresh = Abm4::new();
    fresh.prepare(start.len());
    let mut expected = changed;
    fresh.step(&mut system, 5.0 * h, h, &mut expected).unwrap();
    assert_eq!(psi, expected);
}
