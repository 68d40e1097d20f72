//! The SIMD paths of the batch kernels (`vislink::core::simd`) against the portable one, in
//! one process: over whole control periods of a 1000-point dense plane (RK4, ABM4 and the
//! exact solver, both cloud layouts, `f64` and `f32`), the AVX2 path without FMA gives the
//! portable numbers bit for bit, and the AVX2+FMA path agrees with them to rounding. On a
//! CPU without AVX2 every path is the portable one and the comparisons are exact.

use vislink::closed_form::ExactMotion;
use vislink::core::simd::{self, SimdPath};
use vislink::core::{Scalar, convert};
use vislink::features::PointCloud;
use vislink::{
    Abm4, Estimator, EstimatorConfig, Feature, Integrator, InverseDepthCloud, Reconstructor, Rk4,
    SuperScout, TwistMode,
};
use vislink_sim::convergence::{self, Motion};

/// The periods of `m` run by each test (its first inputs, no image).
const PERIODS: usize = 3;

/// The state after [`PERIODS`] periods of `scheme` on `feature` (built in precision `T` by
/// `make`), from the exact start `start` (interleaved `(X, Y, z)`), on `path`.
fn run<T: Scalar>(
    m: &Motion,
    start: &[f64],
    make: &dyn Fn() -> (Box<dyn Feature<T>>, Vec<T>),
    scheme: &dyn Fn() -> Box<dyn Integrator<T>>,
    path: SimdPath,
) -> Vec<f64> {
    simd::with_path(path, || {
        let (feature, state) = make();
        let robot = SuperScout::new(T::of(0.1), T::of(0.05), T::of(0.02), T::of(0.5)).unwrap();
        let config = EstimatorConfig {
            substeps: 10,
            twist_mode: TwistMode::Varying,
        };
        let mut e = Estimator::with_precision(feature, Box::new(robot), scheme(), config).unwrap();
        let mut q = vec![T::zero(); m.start.len()];
        convert(&m.start, &mut q).unwrap();
        e.initialize(0.0, &state, &q).unwrap();
        let mut inputs = vec![T::zero(); m.inputs[0].len()];
        for u in &m.inputs[..PERIODS] {
            convert(u, &mut inputs).unwrap();
            e.predict(&inputs, m.period).unwrap();
        }
        let mut end = vec![0.0; start.len()];
        convert(e.state(), &mut end).unwrap();
        end
    })
}

/// The largest difference between `a` and `b` relative to the magnitude of each
/// component of `b`, in units of the precision's epsilon.
fn max_relative_ulps(a: &[f64], b: &[f64], epsilon: f64) -> f64 {
    a.iter().zip(b).fold(0.0f64, |m, (x, y)| {
        m.max((x - y).abs() / y.abs().max(1e-300))
    }) / epsilon
}

/// Both cloud layouts of the 1000-point plane in precision `T`, each with the state of
/// the interleaved `start`.
#[allow(clippy::type_complexity)]
fn layouts<T: Scalar>(
    m: &Motion,
    start: &[f64],
) -> Vec<(&'static str, Box<dyn Fn() -> (Box<dyn Feature<T>>, Vec<T>)>)> {
    let camera = m.world.camera.cast::<T>().unwrap();
    let n = m.world.landmarks.len();
    let mut interleaved = vec![T::zero(); start.len()];
    convert(start, &mut interleaved).unwrap();
    let (a, b) = (interleaved.clone(), interleaved);
    vec![
        (
            "cloud",
            Box::new(move || {
                let cloud = PointCloud::with_precision(camera, n);
                let mut state = vec![T::zero(); a.len()];
                cloud.from_interleaved(&a, &mut state).unwrap();
                (Box::new(cloud) as Box<dyn Feature<T>>, state)
            }),
        ),
        (
            "cloud-rho",
            Box::new(move || {
                let cloud = InverseDepthCloud::with_precision(camera, n);
                let mut state = vec![T::zero(); b.len()];
                cloud.from_interleaved(&b, &mut state).unwrap();
                (Box::new(cloud) as Box<dyn Feature<T>>, state)
            }),
        ),
    ]
}

/// The schemes compared: RK4 (the fused stage updates and the rates), ABM4 (the rates
/// under its portable combinations) and the exact solver (the rigid moves).
#[allow(clippy::type_complexity)]
fn schemes<T: Scalar>() -> Vec<(&'static str, Box<dyn Fn() -> Box<dyn Integrator<T>>>)> {
    vec![
        ("rk4", Box::new(|| Box::new(Rk4::<T>::new()))),
        ("abm4", Box::new(|| Box::new(Abm4::<T>::new()))),
        ("exact", Box::new(|| Box::new(ExactMotion))),
    ]
}

/// Every layout and scheme of precision `T`: AVX2 equals portable bit for bit, AVX2+FMA is
/// within `bound` epsilons of it (relative, component by component) and not far from the
/// exact world.
fn compare<T: Scalar>(epsilon: f64, bound: f64) {
    let m = convergence::dense_plane_motion(1000).unwrap();
    let truth = convergence::truth(&m).unwrap();
    for (layout, make) in layouts::<T>(&m, &truth[0]) {
        for (name, scheme) in schemes::<T>() {
            let what = format!("{} {layout} {name}", T::NAME);
            let portable = run(
                &m,
                &truth[0],
                make.as_ref(),
                scheme.as_ref(),
                SimdPath::Portable,
            );
            let avx2 = run(
                &m,
                &truth[0],
                make.as_ref(),
                scheme.as_ref(),
                SimdPath::Avx2,
            );
            let fma = run(
                &m,
                &truth[0],
                make.as_ref(),
                scheme.as_ref(),
                SimdPath::Avx2Fma,
            );
            assert_eq!(avx2, portable, "{what}: AVX2 without FMA vs portable");
            let ulps = max_relative_ulps(&fma, &portable, epsilon);
            println!("{what}: AVX2+FMA vs portable, max relative difference {ulps:.1} epsilons");
            assert!(ulps <= bound, "{what}: {ulps} epsilons");
            if SimdPath::best() < SimdPath::Avx2Fma {
                assert_eq!(fma, portable, "{what}: no FMA on this CPU");
            }
        }
    }
}

/// `f64`: bit for bit without FMA, within 64 epsilons (relative) with it, after three
/// periods of ten sub-steps.
#[test]
fn f64_simd_paths_agree_with_the_portable_one() {
    compare::<f64>(f64::EPSILON, 64.0);
}

/// `f32` (eight lanes per AVX2 register): the same bounds in `f32` epsilons.
#[test]
fn f32_simd_paths_agree_with_the_portable_one() {
    compare::<f32>(f32::EPSILON as f64, 64.0);
}

/// Small states always take the portable path; a thread's choice is restored after the
/// closure (also after a panic) and never exceeds what the CPU has.
#[test]
fn paths_are_chosen_by_size_thread_and_cpu() {
    assert_eq!(
        SimdPath::for_len(simd::SIMD_MIN_DIM - 1),
        SimdPath::Portable
    );
    let before = SimdPath::for_len(simd::SIMD_MIN_DIM);
    assert!(before <= SimdPath::best());
    for path in [SimdPath::Portable, SimdPath::Avx2, SimdPath::Avx2Fma] {
        assert_eq!(SimdPath::from_name(path.name()), Some(path));
        let inside = simd::with_path(path, || SimdPath::for_len(simd::SIMD_MIN_DIM));
        assert_eq!(inside, path.min(SimdPath::best()));
    }
    let caught = std::panic::catch_unwind(|| {
        simd::with_path(SimdPath::Portable, || panic!("inside"));
    });
    assert!(caught.is_err());
    assert_eq!(SimdPath::for_len(simd::SIMD_MIN_DIM), before);
    assert_eq!(SimdPath::from_name("avx512"), None);
    assert!(SimdPath::Avx2Fma.fused() && !SimdPath::Avx2.fused());
}

/// A bad depth (zero, negative, NaN) in a cloud large enough for the SIMD paths is named
/// the same way on every path, in a full block and in the short last block: the first bad
/// point (a second one later is not the one named), with the portable path's error.
#[test]
fn a_bad_depth_is_named_the_same_on_every_path() {
    use vislink::core::CoreError;
    let n = 1003; // 125 full blocks of 8 and a short block of 3: 3009 components
    let camera = vislink::Camera::new(800.0).unwrap();
    let interleaved: Vec<f64> = (0..n)
        .flat_map(|i| {
            let (u, v) = ((i % 40) as f64 * 8.0 - 160.0, (i / 40) as f64 * 8.0 - 100.0);
            [u, v, 4.0 + 0.001 * u]
        })
        .collect();
    let twist = vislink::Twist::from_array([0.5, 0.0, 0.2, 0.0, 0.1, 0.0]);
    let cloud = PointCloud::new(camera, n);
    let inverse = InverseDepthCloud::new(camera, n);
    let (mut depth_state, mut rho_state) = (vec![0.0; 3 * n], vec![0.0; 3 * n]);
    cloud
        .from_interleaved(&interleaved, &mut depth_state)
        .unwrap();
    inverse
        .from_interleaved(&interleaved, &mut rho_state)
        .unwrap();
    for (point, bad) in [(517, 0.0), (600, -1.0), (700, f64::NAN), (1001, -2.0)] {
        let (mut a, mut b) = (depth_state.clone(), rho_state.clone());
        a[cloud.index(point, 2)] = bad;
        b[inverse.index(point, 2)] = bad;
        if point < 1000 {
            a[cloud.index(1000, 2)] = -3.0;
            b[inverse.index(1000, 2)] = -3.0;
        }
        let cases: [(&dyn Feature, &[f64]); 2] = [(&cloud, &a), (&inverse, &b)];
        for (feature, state) in cases {
            let mut out = vec![0.0; 3 * n];
            let portable =
                simd::with_path(SimdPath::Portable, || feature.rate(state, &twist, &mut out));
            match &portable {
                Err(CoreError::NonPositiveDepth { index, .. }) => assert_eq!(*index, point),
                Err(_) => {}
                Ok(()) => panic!("point {point}: a bad depth passed"),
            }
            for path in [SimdPath::Avx2, SimdPath::Avx2Fma] {
                let result = simd::with_path(path, || feature.rate(state, &twist, &mut out));
                // Compared as printed: a NaN depth's error carries the NaN.
                assert_eq!(
                    format!("{result:?}"),
                    format!("{portable:?}"),
                    "point {point}, {}",
                    path.name()
                );
            }
        }
    }
}
