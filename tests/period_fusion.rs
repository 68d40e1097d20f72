//! `Estimator::predict` takes a whole control period at once (`IntegratorKernels::step_period`:
//! RK4 and ABM4 run every sub-step of one piece of a separable state before the next
//! piece); `predict_observed` goes sub-step by sub-step. Both must give the same states,
//! histories, error estimates, evaluation counts and errors, bit for bit.

use crate::support;
use vislink::core::FeatureKernels;
use vislink::features::PointCloud;
use vislink::registry::schemes;
use vislink::{
    CoreError, Estimator, EstimatorConfig, Feature, Kinematics, Points, Reconstructor, TwistMode,
};
use vislink_sim::convergence;

/// 403 points: 1209 components, three chunks of 480, 480 and 249 (a short last block of
/// the cloud).
const N: usize = 403;

fn estimator(m: &convergence::Motion, scheme: &str, cloud: bool, substeps: usize) -> Estimator {
    let n = m.world.landmarks.len();
    let feature: Box<dyn Feature> = if cloud {
        Box::new(PointCloud::new(m.world.camera, n))
    } else {
        Box::new(Points::new(m.world.camera, n))
    };
    Estimator::new(
        feature,
        Box::new(m.kinematics.clone()),
        schemes::by_name(scheme).unwrap(),
        EstimatorConfig {
            substeps,
            twist_mode: TwistMode::Varying,
        },
    )
    .unwrap()
}

/// The states of `truth` in the layout of `cloud` or `Points`.
pub(crate) fn layout(m: &convergence::Motion, cloud: bool, state: &[f64]) -> Vec<f64> {
    if !cloud {
        return state.to_vec();
    }
    let c = PointCloud::new(m.world.camera, m.world.landmarks.len());
    let mut out = vec![0.0; state.len()];
    c.from_interleaved(state, &mut out).unwrap();
    out
}

/// Bit-for-bit equality, naming the first differing component.
fn same(a: &[f64], b: &[f64], what: &str) {
    assert_eq!(a.len(), b.len(), "{what}: lengths");
    if let Some(i) = (0..a.len()).find(|&i| a[i].to_bits() != b[i].to_bits()) {
        panic!("{what}: component {i} differs: {} vs {}", a[i], b[i]);
    }
}

/// Every scheme, both layouts, 403 and 10 points, 1, 2 and 10 sub-steps (the closed-form
/// solvers also 17 and 20: more motions than one pass of the cloud's sequence takes), over
/// periods whose inputs change,
/// repeat (a continued ABM4 history) and follow a measurement (a restart): `predict`
/// equals `predict_observed` bit for bit, period after period.
#[test]
fn a_period_at_once_equals_the_period_sub_step_by_sub_step() {
    // 403 points (chunked periods) and 10 (whole-state periods through the stage rates).
    for n in [N, 10] {
        let m = convergence::dense_plane_motion(n).unwrap();
        let truth = convergence::truth(&m).unwrap();
        let u = &m.inputs;
        // (inputs, measure the truth after the period)
        let plan = [
            (&u[0], false),
            (&u[1], false),
            (&u[1], false),
            (&u[2], true),
            (&u[2], false),
            (&u[2], false),
            (&u[3], false),
        ];
        let names = schemes::NAMES.iter().chain(&schemes::VARIANTS);
        for name in names {
            for cloud in [false, true] {
                let closed_form = ["exact", "held-twist"].contains(name);
                let many: &[usize] = if closed_form { &[17, 20] } else { &[] };
                for &substeps in [1, 2, 10].iter().chain(many) {
                    let start = layout(&m, cloud, &truth[0]);
                    let mut fused = estimator(&m, name, cloud, substeps);
                    let mut stepwise = estimator(&m, name, cloud, substeps);
                    fused.initialize(0.0, &start, &m.start).unwrap();
                    stepwise.initialize(0.0, &start, &m.start).unwrap();
                    for (k, (inputs, measure)) in plan.iter().enumerate() {
                        let what =
                            format!("n = {n}, {name}, cloud {cloud}, N = {substeps}, period {k}");
                        fused.predict(inputs, m.period).unwrap();
                        let mut observed = 0;
                        stepwise
                            .predict_observed(inputs, m.period, &mut |_, _| observed += 1)
                            .unwrap();
                        assert_eq!(observed, substeps, "{what}");
                        same(fused.state(), stepwise.state(), &what);
                        assert_eq!(fused.evaluations(), stepwise.evaluations(), "{what}");
                        assert_eq!(
                            fused.integrator().local_error_estimate(),
                            stepwise.integrator().local_error_estimate(),
                            "{what}: local error estimate"
                        );
                        assert_eq!(fused.status(), stepwise.status(), "{what}: status");
                        // Still accurate: the comparison is not between two broken runs.
                        if k == 0 && substeps == 10 && ["rk4", "abm4", "exact"].contains(name) {
                            let mut end = fused.state().to_vec();
                            if cloud {
                                PointCloud::new(m.world.camera, n)
                                    .to_interleaved(fused.state(), &mut end)
                                    .unwrap();
                            }
                            let error = convergence::state_error(&truth[1], &end);
                            assert!(
                                error.features_px < 1e-8 && error.depth_m < 1e-10,
                                "{what}: {error:?}"
                            );
                        }
                        if *measure {
                            let image = layout(&m, cloud, &truth[k + 1]);
                            fused.measure(&image).unwrap();
                            stepwise.measure(&image).unwrap();
                        }
                    }
                }
            }
        }
    }
}

/// Two points cross `z = 0` in one period: one in the second chunk at the third sub-step,
/// one in the first chunk later. A period at once processes the first chunk first, yet it
/// reports the stepwise period's error (the first failing sub-step's point) and leaves
/// the state unchanged.
#[test]
fn a_failing_period_at_once_reports_the_stepwise_error() {
    let m = convergence::dense_plane_motion(N).unwrap();
    let truth = convergence::truth(&m).unwrap();
    let inputs = [0.8, 0.0, 0.0];
    let twist = m.kinematics.twist(&m.start, &inputs).unwrap().to_array();
    let vz = twist[2];
    assert!(vz > 0.1, "the camera moves towards the target: vz = {vz}");
    let h = m.period / 10.0;
    let mut state = truth[0].clone();
    // Point 200 (components 600..603, the second chunk) and point 10 (the first chunk).
    state[3 * 200 + 2] = 2.5 * vz * h;
    state[3 * 10 + 2] = 7.5 * vz * h;
    for name in ["rk4", "abm4", "abm4-cont", "exact", "held-twist"] {
        for cloud in [false, true] {
            let start = layout(&m, cloud, &state);
            let mut fused = estimator(&m, name, cloud, 10);
            let mut stepwise = estimator(&m, name, cloud, 10);
            fused.initialize(0.0, &start, &m.start).unwrap();
            stepwise.initialize(0.0, &start, &m.start).unwrap();
            let a = fused.predict(&inputs, m.period).unwrap_err();
            let b = stepwise
                .predict_observed(&inputs, m.period, &mut |_, _| {})
                .unwrap_err();
            assert_eq!(a, b, "{name}, cloud {cloud}");
            let point = match b {
                CoreError::NonPositiveDepth { index, .. } => index,
                CoreError::NonFinite { index, .. } if !cloud => index / 3,
                e => panic!("{name}: unexpected error {e}"),
            };
            if !cloud {
                assert_eq!(point, 200, "{name}: the first failing sub-step's point");
            }
            assert_eq!(fused.state(), &start[..], "{name}: state unchanged");
            assert!(!fused.status().is_valid());
        }
    }
}

/// The parallel cloud (a pool of 2 threads, 20 000 points): the exact solver's period at
/// once equals the stepwise period and the serial cloud's, bit for bit.
#[test]
fn a_parallel_exact_period_at_once_equals_the_serial_stepwise_one() {
    let pool = support::pool_of_two();
    let m = convergence::dense_plane_motion(20_000).unwrap();
    let n = m.world.landmarks.len();
    let exact = support::exact_start(&m);
    let start = layout(&m, true, &exact);
    for substeps in [1, 10, 20] {
        let make = |parallel: bool| {
            let feature: Box<dyn Feature> = if parallel {
                Box::new(PointCloud::with_pool(m.world.camera, n, pool.clone()))
            } else {
                Box::new(PointCloud::new(m.world.camera, n))
            };
            let mut e = Estimator::new(
                feature,
                Box::new(m.kinematics.clone()),
                schemes::by_name("exact").unwrap(),
                EstimatorConfig {
                    substeps,
                    twist_mode: TwistMode::Varying,
                },
            )
            .unwrap();
            e.initialize(0.0, &start, &m.start).unwrap();
            e
        };
        let (mut fused, mut stepwise, mut serial) = (make(true), make(true), make(false));
        for u in &m.inputs[..2] {
            fused.predict(u, m.period).unwrap();
            stepwise
                .predict_observed(u, m.period, &mut |_, _| {})
                .unwrap();
            serial
                .predict_observed(u, m.period, &mut |_, _| {})
                .unwrap();
            let what = format!("N = {substeps}");
            same(fused.state(), stepwise.state(), &what);
            same(fused.state(), serial.state(), &what);
        }
    }
}

/// A point out of the image (and one back in): the exact solvers' period at once checks
/// the end state in the pass of its last moves; the status (out of view, and which
/// component) is the stepwise period's.
#[test]
fn a_period_at_once_reports_the_stepwise_view_status() {
    let m = convergence::dense_plane_motion(N).unwrap();
    let truth = convergence::truth(&m).unwrap();
    let mut state = truth[0].clone();
    state[3 * 150] = 1.0e4; // far right of the image: out of view
    for name in ["exact", "held-twist", "rk4", "abm4"] {
        for cloud in [false, true] {
            for substeps in [1, 10] {
                let what = format!("{name}, cloud {cloud}, N = {substeps}");
                let start = layout(&m, cloud, &state);
                let mut fused = estimator(&m, name, cloud, substeps);
                let mut stepwise = estimator(&m, name, cloud, substeps);
                fused.initialize(0.0, &start, &m.start).unwrap();
                stepwise.initialize(0.0, &start, &m.start).unwrap();
                fused.predict(&m.inputs[0], m.period).unwrap();
                stepwise
                    .predict_observed(&m.inputs[0], m.period, &mut |_, _| {})
                    .unwrap();
                same(fused.state(), stepwise.state(), &what);
                assert!(
                    matches!(fused.status(), vislink::EstimateStatus::OutOfView { .. }),
                    "{what}: {:?}",
                    fused.status()
                );
                assert_eq!(fused.status(), stepwise.status(), "{what}");
                // Back in view: the status follows.
                let image = layout(&m, cloud, &truth[1]);
                fused.measure(&image).unwrap();
                stepwise.measure(&image).unwrap();
                fused.predict(&m.inputs[1], m.period).unwrap();
                stepwise
                    .predict_observed(&m.inputs[1], m.period, &mut |_, _| {})
                    .unwrap();
                assert_eq!(fused.status(), &vislink::EstimateStatus::Valid, "{what}");
                assert_eq!(fused.status(), stepwise.status(), "{what}");
            }
        }
    }
}

/// More stage times than the twist table holds (RK4 with 30 sub-steps: 90 times) and more
/// sub-steps than the exact solvers compute at once (70): still the stepwise period.
#[test]
fn long_periods_at_once_equal_the_stepwise_periods() {
    let m = convergence::dense_plane_motion(N).unwrap();
    let truth = convergence::truth(&m).unwrap();
    for (name, substeps) in [("rk4", 30), ("abm4", 30), ("exact", 70), ("held-twist", 70)] {
        for cloud in [false, true] {
            let start = layout(&m, cloud, &truth[0]);
            let mut fused = estimator(&m, name, cloud, substeps);
            let mut stepwise = estimator(&m, name, cloud, substeps);
            fused.initialize(0.0, &start, &m.start).unwrap();
            stepwise.initialize(0.0, &start, &m.start).unwrap();
            for u in &m.inputs[..2] {
                fused.predict(u, m.period).unwrap();
                stepwise
                    .predict_observed(u, m.period, &mut |_, _| {})
                    .unwrap();
                let what = format!("{name}, cloud {cloud}, N = {substeps}");
                same(fused.state(), stepwise.state(), &what);
                assert_eq!(fused.evaluations(), stepwise.evaluations(), "{what}");
            }
        }
    }
}

/// `name` on `pool` (`rk4`, `abm4`, `abm4-cont`), or serially.
fn pooled(
    name: &str,
    pool: Option<&std::sync::Arc<rayon::ThreadPool>>,
) -> Box<dyn vislink::Integrator> {
    use vislink::integrators::HistoryPolicy;
    let policy = match name {
        "abm4" => HistoryPolicy::RestartEachPeriod,
        _ => HistoryPolicy::CarryAcrossPeriods,
    };
    match (name, pool) {
        ("rk4", Some(pool)) => Box::new(vislink::Rk4::with_pool(pool.clone())),
        ("rk4", None) => Box::new(vislink::Rk4::new()),
        (_, Some(pool)) => Box::new(vislink::Abm4::with_pool(policy, pool.clone())),
        (_, None) => Box::new(vislink::Abm4::with_policy(policy)),
    }
}

/// RK4 and ABM4 on a pool (2 threads, 20 000 points, every layout): the period at once
/// equals the serial period bit for bit, with the same evaluation count and error
/// estimate, over periods whose inputs change, repeat (ABM4 continues its history) and
/// after a re-anchoring; a period in which a point crosses `z = 0` gives the serial error
/// and leaves the state unchanged.
#[test]
fn a_parallel_period_equals_the_serial_one() {
    use vislink::features::InverseDepthCloud;
    let pool = support::pool_of_two();
    let m = convergence::dense_plane_motion(20_000).unwrap();
    let n = m.world.landmarks.len();
    let exact = support::exact_start(&m);
    let h = m.period / 10.0;
    let inputs = [0.8, 0.0, 0.0];
    let vz = m.kinematics.twist(&m.start, &inputs).unwrap().to_array()[2];
    for kind in ["points", "cloud", "cloud-rho"] {
        let feature = || -> Box<dyn Feature> {
            match kind {
                "points" => Box::new(Points::new(m.world.camera, n)),
                "cloud" => Box::new(PointCloud::new(m.world.camera, n)),
                _ => Box::new(InverseDepthCloud::new(m.world.camera, n)),
            }
        };
        let to_layout = |interleaved: &[f64]| -> Vec<f64> {
            let mut out = vec![0.0; interleaved.len()];
            match kind {
                "points" => out.copy_from_slice(interleaved),
                "cloud" => PointCloud::new(m.world.camera, n)
                    .from_interleaved(interleaved, &mut out)
                    .unwrap(),
                _ => InverseDepthCloud::new(m.world.camera, n)
                    .from_interleaved(interleaved, &mut out)
                    .unwrap(),
            }
            out
        };
        for name in ["rk4", "abm4", "abm4-cont"] {
            let make = |parallel: bool| {
                Estimator::new(
                    feature(),
                    Box::new(m.kinematics.clone()),
                    pooled(name, parallel.then_some(&pool)),
                    EstimatorConfig {
                        substeps: 10,
                        twist_mode: TwistMode::Varying,
                    },
                )
                .unwrap()
            };
            let kind = format!("{name}, {kind}");
            let start = to_layout(&exact);
            let (mut parallel, mut serial) = (make(true), make(false));
            parallel.initialize(0.0, &start, &m.start).unwrap();
            serial.initialize(0.0, &start, &m.start).unwrap();
            // Changing inputs, a repeated input (ABM4 continues its history), a re-anchored
            // state, then a repeat again.
            let sequence = [
                &m.inputs[0],
                &m.inputs[1],
                &m.inputs[1],
                &m.inputs[1],
                &m.inputs[2],
            ];
            for (k, u) in sequence.into_iter().enumerate() {
                if k == 3 {
                    let mut image = parallel.state().to_vec();
                    image[0] += 1e-3;
                    parallel.measure(&image).unwrap();
                    serial.measure(&image).unwrap();
                }
                parallel.predict(u, m.period).unwrap();
                serial.predict(u, m.period).unwrap();
                same(
                    parallel.state(),
                    serial.state(),
                    &format!("{kind}, period {k}"),
                );
                assert_eq!(parallel.evaluations(), serial.evaluations(), "{kind}");
                assert_eq!(
                    parallel.integrator().local_error_estimate(),
                    serial.integrator().local_error_estimate(),
                    "{kind}"
                );
            }
            if name == "rk4" {
                assert_eq!(
                    serial.evaluations(),
                    5 * 40,
                    "{kind}: four rates per sub-step"
                );
            }
            // Point 15 000 (late in the state) reaches z = 0 within the period.
            let mut failing = exact.clone();
            failing[3 * 15_000 + 2] = 2.5 * vz * h;
            let failing = to_layout(&failing);
            parallel.initialize(0.0, &failing, &m.start).unwrap();
            serial.initialize(0.0, &failing, &m.start).unwrap();
            let a = parallel.predict(&inputs, m.period).unwrap_err();
            let b = serial.predict(&inputs, m.period).unwrap_err();
            // (Compared as text: an inverse depth's error may carry a NaN.)
            assert_eq!(format!("{a:?}"), format!("{b:?}"), "{kind}");
            assert_eq!(parallel.state(), &failing[..], "{kind}: state unchanged");
        }
    }
}

/// A cloud that records whether a rate range ran on a rayon worker thread.
struct Recording {
    inner: PointCloud,
    on_pool: std::sync::atomic::AtomicBool,
}

impl Feature for Recording {
    fn name(&self) -> String {
        self.inner.name()
    }
    fn dim(&self) -> usize {
        self.inner.dim()
    }
    fn component_kind(&self, index: usize) -> vislink::ComponentKind {
        self.inner.component_kind(index)
    }
    fn component_name(&self, index: usize) -> String {
        self.inner.component_name(index)
    }
    fn check_state(&self, state: &[f64]) -> Result<(), CoreError> {
        self.inner.check_state(state)
    }
    fn rate(
        &self,
        state: &[f64],
        twist: &vislink::Twist,
        out: &mut [f64],
    ) -> Result<(), CoreError> {
        self.inner.rate(state, twist, out)
    }
    fn interaction(&self, state: &[f64], out: &mut [f64]) -> Result<(), CoreError> {
        self.inner.interaction(state, out)
    }
    fn kernels(&self) -> Option<&dyn FeatureKernels> {
        Some(self)
    }
}

impl FeatureKernels for Recording {
    fn independent_block_len(&self) -> Option<usize> {
        self.inner.independent_block_len()
    }
    fn rate_range(
        &self,
        offset: usize,
        state: &[f64],
        twist: &vislink::Twist,
        out: &mut [f64],
    ) -> Result<(), CoreError> {
        if rayon::current_thread_index().is_some() {
            self.on_pool
                .store(true, std::sync::atomic::Ordering::Relaxed);
        }
        self.inner.rate_range(offset, state, twist, out)
    }
}

/// RK4 and ABM4 on a pool evaluate a large separable feature's rates on the pool's threads,
/// a small one's on the caller's.
#[test]
fn a_parallel_period_runs_on_the_pool() {
    let pool = support::pool_of_two();
    for (name, n, expected) in [
        ("rk4", 20_000, true),
        ("rk4", N, false),
        ("abm4", 20_000, true),
        ("abm4-cont", N, false),
    ] {
        let m = convergence::dense_plane_motion(n).unwrap();
        let exact = support::exact_start(&m);
        let start = layout(&m, true, &exact);
        let feature = std::sync::Arc::new(Recording {
            inner: PointCloud::new(m.world.camera, n),
            on_pool: false.into(),
        });
        let mut e = Estimator::new(
            Box::new(feature.clone()),
            Box::new(m.kinematics.clone()),
            pooled(name, Some(&pool)),
            EstimatorConfig {
                substeps: 10,
                twist_mode: TwistMode::Varying,
            },
        )
        .unwrap();
        e.initialize(0.0, &start, &m.start).unwrap();
        e.predict(&m.inputs[0], m.period).unwrap();
        let on_pool = feature.on_pool.load(std::sync::atomic::Ordering::Relaxed);
        assert_eq!(on_pool, expected, "{name}, n = {n}");
    }
}
