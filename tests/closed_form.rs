//! The closed-form solvers (`exact`, `held-twist`) against exact world geometry: a long
//! Super-Scout blackout (every control instant and every sub-step), the held-twist solver's
//! exactness under a constant twist and its first-order convergence otherwise, its safety
//! for tiny rotations (math §3.5), and a user's own feature made of points.

use crate::support::{self, assert_close, matrix_exponential_motion};
use nalgebra::{Isometry3, Point3, Vector3};
use proptest::prelude::*;
use std::sync::Arc;
use vislink::core::{BlockLayout, Capability, SMALL_ANGLE};
use vislink::registry::schemes;
use vislink::{
    Camera, ComponentKind, CoreError, Estimator, EstimatorConfig, Feature, FreeCamera, Kinematics,
    Points, Reconstructor, RigidFeature, TwistMode,
};
use vislink_sim::convergence::{self, Motion, RunError};
use vislink_sim::world::{World, configurations};

const F: f64 = 800.0;

fn estimator(
    feature: Box<dyn Feature>,
    kinematics: Box<dyn Kinematics>,
    scheme: &str,
    substeps: usize,
    twist_mode: TwistMode,
) -> Estimator {
    Estimator::new(
        feature,
        kinematics,
        schemes::by_name(scheme).unwrap(),
        EstimatorConfig {
            substeps,
            twist_mode,
        },
    )
    .unwrap()
}

pub(crate) fn points_estimator(m: &Motion, scheme: &str, substeps: usize) -> Estimator {
    estimator(
        Box::new(Points::new(m.world.camera, m.world.landmarks.len())),
        Box::new(m.kinematics.clone()),
        scheme,
        substeps,
        TwistMode::Varying,
    )
}

fn worst(a: RunError, b: RunError) -> RunError {
    RunError {
        features_px: a.features_px.max(b.features_px),
        depth_m: a.depth_m.max(b.depth_m),
    }
}

const ZERO: RunError = RunError {
    features_px: 0.0,
    depth_m: 0.0,
};

/// Every state of a points-with-depth trajectory lies inside the 640×480 image (centred
/// coordinates) and in front of the camera.
fn assert_in_image(what: &str, state: &[f64]) {
    for (i, s) in state.chunks_exact(3).enumerate() {
        assert!(
            s[0].abs() < 320.0 && s[1].abs() < 240.0 && s[2] > 0.0,
            "{what}: point {i} leaves the image: {s:?}"
        );
    }
}

/// Runs `estimator` through `m` from the exact state and returns the worst errors against
/// the world truth at the control instants and at every sub-step instant
/// `t_k + n Ts/N` (the truth there: the exact configuration `advance(q_k, q_dot_k, n h)`,
/// forward kinematics, reprojection). With `in_image`, also checks that every true state
/// lies inside the 640×480 image.
pub(crate) fn blackout_errors(
    m: &Motion,
    est: &mut Estimator,
    substeps: usize,
    in_image: bool,
) -> (RunError, RunError) {
    let truth = convergence::truth(m).unwrap();
    let qs = configurations(m.kinematics.as_ref(), &m.start, &m.inputs, m.period).unwrap();
    est.initialize(0.0, &truth[0], &m.start).unwrap();
    let h = m.period / substeps as f64;
    let (mut at_periods, mut at_substeps) = (ZERO, ZERO);
    let mut observed: Vec<Vec<f64>> = Vec::with_capacity(substeps);
    for (k, u) in m.inputs.iter().enumerate() {
        observed.clear();
        est.predict_observed(u, m.period, &mut |_: f64, psi: &[f64]| {
            observed.push(psi.to_vec())
        })
        .unwrap();
        assert_eq!(observed.len(), substeps);
        for (n, psi) in observed.iter().enumerate() {
            let tau = (n + 1) as f64 * h;
            let mut q = vec![0.0; qs[k].len()];
            m.kinematics.advance(&qs[k], u, tau, &mut q).unwrap();
            let mut exact = vec![0.0; psi.len()];
            m.world
                .observe(
                    m.kinematics.as_ref(),
                    &q,
                    k as f64 * m.period + tau,
                    &mut exact,
                )
                .unwrap();
            if in_image {
                assert_in_image("truth at a sub-step", &exact);
            }
            at_substeps = worst(at_substeps, convergence::state_error(&exact, psi));
        }
        if in_image {
            assert_in_image("truth", &truth[k + 1]);
        }
        at_periods = worst(
            at_periods,
            convergence::state_error(&truth[k + 1], est.state()),
        );
    }
    (at_periods, at_substeps)
}

/// math §3.3 and §9: the exact solver reproduces the true features to rounding over a
/// blackout of hundreds of control periods, at the control instants and at every sub-step
/// (`predict_observed`), on a long, varied motion with straight (`ω = 0`) and
/// frozen-heading (`ω + ϖ = 0`) periods.
#[test]
fn exact_solver_follows_a_long_superscout_blackout_to_rounding() {
    let m = convergence::long_superscout_motion().unwrap();
    assert!(m.inputs.len() >= 100);
    let straight = m
        .inputs
        .iter()
        .filter(|u| u[1] == 0.0 && u[2] != 0.0)
        .count();
    let frozen = m
        .inputs
        .iter()
        .filter(|u| u[1] != 0.0 && u[1] + u[2] == 0.0)
        .count();
    let still_pan = m.inputs.iter().filter(|u| u[2] == 0.0).count();
    let in_place = m.inputs.iter().filter(|u| u[0] == 0.0).count();
    println!(
        "long motion: {} periods, {straight} with ω = 0, {frozen} with ω + ϖ = 0, {still_pan} with ϖ = 0, {in_place} with v = 0",
        m.inputs.len()
    );
    assert!(straight >= 10 && frozen >= 10 && still_pan >= 10 && in_place >= 10);
    for substeps in [1, 10] {
        let mut est = points_estimator(&m, "exact", substeps);
        let (periods, subs) = blackout_errors(&m, &mut est, substeps, true);
        println!(
            "exact, N = {substeps}: control instants {:.3e} px / {:.3e} m, sub-steps {:.3e} px / {:.3e} m",
            periods.features_px, periods.depth_m, subs.features_px, subs.depth_m
        );
        for e in [periods, subs] {
            assert!(e.features_px < 1e-9, "{:e} px", e.features_px);
            assert!(e.depth_m < 1e-9, "{:e} m", e.depth_m);
        }
    }
    // The same motion is far from trivial for a first-order scheme: held-twist is off by
    // pixels at N = 1, so the check above could fail.
    let mut held = points_estimator(&m, "held-twist", 1);
    let (periods, _) = blackout_errors(&m, &mut held, 1, true);
    println!("held-twist, N = 1: {:.3e} px", periods.features_px);
    assert!(periods.features_px > 1e-2);
}

/// Points at depth 3 to 10 m projecting inside the image.
fn deep_point() -> impl Strategy<Value = Point3<f64>> {
    (-300.0..300.0f64, -220.0..220.0f64, 3.0..10.0f64)
        .prop_map(|(x, y, z)| Point3::new(x * z / F, y * z / F, z))
}

/// A pose of the free camera in the world.
fn pose() -> impl Strategy<Value = Isometry3<f64>> {
    (
        proptest::array::uniform3(-2.0..2.0f64),
        proptest::array::uniform3(-1.0..1.0f64),
    )
        .prop_map(|(t, r)| Isometry3::new(Vector3::from(t), Vector3::from(r)))
}

fn state_of(points: &[Point3<f64>]) -> Vec<f64> {
    let mut s = vec![0.0; 3 * points.len()];
    Points::new(Camera::new(F).unwrap(), points.len())
        .state_from_points(points, &mut s)
        .unwrap();
    s
}

proptest! {
    #![proptest_config(support::config(1000))]

    /// A free camera's twist is its input, constant over each period: held-twist is exact
    /// there, equal to the exact solver (~1e-12) and to an independent truth (the world
    /// points seen from the start pose composed with nalgebra's matrix exponential of every
    /// period's twist), for any twists and any number of sub-steps.
    #[test]
    fn held_twist_is_exact_under_a_constant_twist(
        start in pose(),
        points in proptest::collection::vec(deep_point(), 4),
        twists in proptest::collection::vec(support::twist(), 3),
        substeps in prop_oneof![Just(1usize), Just(3), Just(10)],
    ) {
        // Rotations up to 0.5 rad/s keep every point in front over the 0.6 s.
        let twists: Vec<_> = twists.iter().map(|t| vislink::Twist::new(t.linear, t.angular * 0.5)).collect();
        let period = 0.2;
        let q0 = FreeCamera::configuration(&start);
        let make = |scheme: &str| {
            let mut e = estimator(
                Box::new(Points::new(Camera::new(F).unwrap(), 4)),
                Box::new(FreeCamera),
                scheme,
                substeps,
                TwistMode::Varying,
            );
            e.initialize(0.0, &state_of(&points), &q0).unwrap();
            e
        };
        let (mut held, mut exact) = (make("held-twist"), make("exact"));
        let landmarks: Vec<Point3<f64>> = points.iter().map(|p| start * p).collect();
        let mut pose = start;
        for twist in &twists {
            let u = twist.to_array();
            held.predict(&u, period).unwrap();
            exact.predict(&u, period).unwrap();
            pose *= matrix_exponential_motion(twist, period);
            let seen: Vec<Point3<f64>> =
                landmarks.iter().map(|l| pose.inverse_transform_point(l)).collect();
            let truth = state_of(&seen);
            assert_close("held-twist vs exact", held.state(), exact.state(), 1e-12, 1.0);
            assert_close("held-twist vs truth", held.state(), &truth, 1e-11, 1.0);
        }
    }

    /// math §3.5, small rotations: with `Ω = 0` held-twist is the pure-translation closed
    /// form `X = (X_n z_n − f Vx τ)/z`, `Y = (Y_n z_n − f Vy τ)/z`, `z = z_n − Vz τ` to
    /// rounding; with `|Ω| = 1e-9` rad/s it differs from it only by the rotation's own
    /// first-order effect, and equals to rounding the first-order solution of
    /// `p_dot = −V − Ω × p`, `p(τ) = p_0 − V τ − Ω × (p_0 τ − V τ²/2)` (second-order terms
    /// ~1e-17 m). A naive `(1 − cos θ)/θ²` (0 at θ = 1e-9 instead of 1/2) fails the latter
    /// by ~1e-7 px.
    #[test]
    fn held_twist_is_safe_for_tiny_rotations(
        p in deep_point(),
        linear in proptest::array::uniform3(-1.0..1.0f64),
        direction in proptest::array::uniform3(-1.0..1.0f64),
        tiny in prop_oneof![Just(0.0), Just(1e-9)],
        tau in 0.05..1.0f64,
        substeps in prop_oneof![Just(1usize), Just(4)],
    ) {
        let direction = Vector3::from(direction);
        prop_assume!(direction.norm() > 0.1);
        let omega = direction.normalize() * tiny;
        let v = Vector3::from(linear);
        let mut est = estimator(
            Box::new(Points::new(Camera::new(F).unwrap(), 1)),
            Box::new(FreeCamera),
            "held-twist",
            substeps,
            TwistMode::Varying,
        );
        let s0 = state_of(&[p]);
        est.initialize(0.0, &s0, &[0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0]).unwrap();
        est.predict(&[v.x, v.y, v.z, omega.x, omega.y, omega.z], tau).unwrap();
        let held = est.state();
        let z = s0[2] - v.z * tau;
        let translation = [(s0[0] * s0[2] - F * v.x * tau) / z, (s0[1] * s0[2] - F * v.y * tau) / z, z];
        let first_order = p.coords - v * tau - omega.cross(&(p.coords * tau - v * (0.5 * tau * tau)));
        let first_order = state_of(&[Point3::from(first_order)]);
        if tiny == 0.0 {
            assert_close("held-twist vs pure translation", held, &translation, 1e-13, 1.0);
        } else {
            // The rotation moves the image by about f |Ω| τ (1 + x²) ≲ 1.2e-6 px.
            let gap: f64 = held.iter().zip(&translation).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max);
            prop_assert!(gap < 2e-6, "held-twist vs pure translation: {gap:e}");
        }
        assert_close("held-twist vs first-order solution", held, &first_order, 1e-13, 1.0);
    }
}

/// The SE(3) exponential switches to its series at `SMALL_ANGLE` (1e-3 rad): on both sides
/// of the switch and around it, a held-twist step equals nalgebra's matrix exponential.
#[test]
fn held_twist_is_accurate_across_the_series_switch() {
    let p = Point3::new(1.2, -0.7, 4.0);
    let v = Vector3::new(0.6, -0.3, 0.8);
    let axis = Vector3::new(0.3, -0.8, 0.5).normalize();
    let tau = 0.5;
    let mut worst: f64 = 0.0;
    for theta in [
        2e-4,
        1e-3 * (1.0 - 1e-9),
        1e-3 * (1.0 + 1e-9),
        3e-3,
        0.2 * SMALL_ANGLE,
        0.9 * SMALL_ANGLE,
        SMALL_ANGLE * (1.0 - 1e-9),
        SMALL_ANGLE * (1.0 + 1e-9),
        1.1 * SMALL_ANGLE,
    ] {
        let twist = vislink::Twist::new(v, axis * (theta / tau));
        let mut est = estimator(
            Box::new(Points::new(Camera::new(F).unwrap(), 1)),
            Box::new(FreeCamera),
            "held-twist",
            1,
            TwistMode::Varying,
        );
        est.initialize(0.0, &state_of(&[p]), &[0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0])
            .unwrap();
        est.predict(&twist.to_array(), tau).unwrap();
        let reference = state_of(&[support::moved_point(&p, &twist, tau)]);
        let error = est
            .state()
            .iter()
            .zip(&reference)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max);
        println!("θ = {theta:.9e} rad: |held-twist − expm| = {error:.2e}");
        worst = worst.max(error);
    }
    assert!(worst < 1e-10, "{worst:e}");
}

/// The strong Super-Scout motion with the pan held still (`ϖ = 0`): the twist
/// `J(ϑ_k) q_dot_k` is then constant over each period.
fn still_pan_motion() -> Motion {
    let mut m = convergence::strong_superscout_motion().unwrap();
    for u in &mut m.inputs {
        u[2] = 0.0;
    }
    m
}

/// math §3.5: with `ϖ = 0` the Super-Scout's twist is constant over the period, so
/// held-twist is exact there (at any N, even 1), and equals the exact solver.
#[test]
fn held_twist_is_exact_on_the_superscout_with_the_pan_still() {
    let m = still_pan_motion();
    for n in [1, 7] {
        let e = convergence::run(
            &m,
            schemes::by_name("held-twist").unwrap(),
            n,
            TwistMode::Varying,
        )
        .unwrap();
        println!(
            "held-twist, ϖ = 0, N = {n}: {:.3e} px, {:.3e} m",
            e.features_px, e.depth_m
        );
        assert!(e.features_px < 1e-9 && e.depth_m < 1e-12, "{e:?}");
    }
    // With the pan turning the same solver at N = 1 is off by far more.
    let turning = convergence::strong_superscout_motion().unwrap();
    let e = convergence::run(
        &turning,
        schemes::by_name("held-twist").unwrap(),
        1,
        TwistMode::Varying,
    )
    .unwrap();
    assert!(e.features_px > 1.0, "{e:?}");
}

/// The largest gap between two estimators' states over the whole motion.
fn gap(m: &Motion, a: (&str, usize), b: (&str, usize)) -> RunError {
    let truth = convergence::truth(m).unwrap();
    let mut ea = points_estimator(m, a.0, a.1);
    let mut eb = points_estimator(m, b.0, b.1);
    ea.initialize(0.0, &truth[0], &m.start).unwrap();
    eb.initialize(0.0, &truth[0], &m.start).unwrap();
    let mut worst_gap = ZERO;
    for u in &m.inputs {
        ea.predict(u, m.period).unwrap();
        eb.predict(u, m.period).unwrap();
        worst_gap = worst(worst_gap, convergence::state_error(eb.state(), ea.state()));
    }
    worst_gap
}

/// When the twist varies within the period (the Super-Scout with `ϖ ≠ 0`), held-twist
/// converges at order 1 to the true solution, which RK4 reaches at fine sub-steps: both its
/// error against the world truth and its gap to RK4 (N = 80) halve with the sub-step.
#[test]
fn held_twist_converges_at_order_one_to_the_true_solution() {
    let m = convergence::strong_superscout_motion().unwrap();
    let rk4 =
        convergence::run(&m, schemes::by_name("rk4").unwrap(), 80, TwistMode::Varying).unwrap();
    assert!(rk4.features_px < 1e-9, "RK4's limit is the truth: {rk4:?}");
    let substeps = [10, 20, 40, 80, 160];
    let rows = convergence::study(
        &m,
        &|| schemes::by_name("held-twist"),
        &substeps,
        TwistMode::Varying,
    )
    .unwrap();
    let gaps: Vec<RunError> = substeps
        .iter()
        .map(|&n| gap(&m, ("held-twist", n), ("rk4", 80)))
        .collect();
    for (r, g) in rows.iter().zip(&gaps) {
        println!(
            "held-twist N = {:3}: {:.3e} px, {:.3e} m (orders {:?} {:?}); gap to RK4(80) {:.3e} px",
            r.substeps,
            r.error.features_px,
            r.error.depth_m,
            r.order_features,
            r.order_depth,
            g.features_px
        );
    }
    for r in &rows[1..] {
        for order in [r.order_features.unwrap(), r.order_depth.unwrap()] {
            assert!(
                (order - 1.0).abs() < 0.1,
                "order {order} at N = {}",
                r.substeps
            );
        }
    }
    for pair in gaps.windows(2) {
        let order = (pair[0].features_px / pair[1].features_px).log2();
        assert!((order - 1.0).abs() < 0.1, "gap order {order}");
    }
    assert!(rows[4].error.features_px < rows[0].error.features_px / 10.0);
}

/// A user's own feature, defined here as a user would: a polygon (e.g. for image moments)
/// whose state is its vertices' `(X, Y, z)`, measured `X, Y` and hidden `z`. It gets the
/// closed-form solvers by implementing `displace` through `vislink_features::Points`.
struct Polygon {
    vertices: Points,
}

impl Polygon {
    fn new(camera: Camera, vertices: usize) -> Self {
        Polygon {
            vertices: Points::new(camera, vertices),
        }
    }

    /// The polygon's image area `m00` (px²) by the shoelace formula (math §6.3).
    fn image_area(state: &[f64]) -> f64 {
        let v: Vec<&[f64]> = state.chunks_exact(3).collect();
        let twice: f64 = (0..v.len())
            .map(|i| {
                let (a, b) = (v[i], v[(i + 1) % v.len()]);
                a[0] * b[1] - b[0] * a[1]
            })
            .sum();
        0.5 * twice
    }
}

impl Feature for Polygon {
    fn name(&self) -> String {
        format!("polygon({})", self.vertices.count())
    }
    fn dim(&self) -> usize {
        self.vertices.dim()
    }
    fn component_kind(&self, index: usize) -> ComponentKind {
        self.vertices.component_kind(index)
    }
    fn component_name(&self, index: usize) -> String {
        format!("vertex{}.{}", index / 3 + 1, ["X", "Y", "z"][index % 3])
    }
    fn check_state(&self, state: &[f64]) -> Result<(), CoreError> {
        self.vertices.check_state(state)
    }
    fn rate(
        &self,
        state: &[f64],
        twist: &vislink::Twist,
        out: &mut [f64],
    ) -> Result<(), CoreError> {
        self.vertices.rate(state, twist, out)
    }
    fn interaction(&self, state: &[f64], out: &mut [f64]) -> Result<(), CoreError> {
        self.vertices.interaction(state, out)
    }
    fn jacobian_layout(&self) -> BlockLayout<'_> {
        BlockLayout::Uniform(3)
    }
    fn rate_jacobian_scratch(&self) -> usize {
        self.vertices.rate_jacobian_scratch()
    }
    fn rate_jacobian(
        &self,
        state: &[f64],
        twist: &vislink::Twist,
        out: &mut [f64],
        scratch: &mut [f64],
    ) -> Result<(), CoreError> {
        self.vertices.rate_jacobian(state, twist, out, scratch)
    }
    fn rigid(&self) -> Option<&dyn RigidFeature> {
        Some(self)
    }
}

/// A user's polygon moves as its vertices do.
impl RigidFeature for Polygon {
    fn displace(&self, state: &mut [f64], motion: &Isometry3<f64>) -> Result<(), CoreError> {
        self.vertices.displace(state, motion)
    }
}

/// The same polygon without its rigid move: the closed-form solvers must refuse it by name.
fn rates_only_polygon(polygon: Polygon) -> support::InteractionOnly<Polygon> {
    support::InteractionOnly {
        name: "rates-only polygon",
        inner: polygon,
    }
}

/// A square target, 0.6 m wide, facing the Super-Scout 6.5 m ahead.
fn square_target(m: &Motion) -> Motion {
    let mut m = m.clone();
    m.world = World {
        camera: m.world.camera,
        calibrated: None,
        landmarks: vec![
            Point3::new(6.5, 0.3, 0.2),
            Point3::new(6.5, -0.3, 0.2),
            Point3::new(6.5, -0.3, 0.8),
            Point3::new(6.5, 0.3, 0.8),
        ],
    };
    m
}

fn polygon_errors(m: &Motion, scheme: &str, substeps: usize) -> (RunError, f64) {
    let truth = convergence::truth(m).unwrap();
    let mut est = estimator(
        Box::new(Polygon::new(m.world.camera, m.world.landmarks.len())),
        Box::new(m.kinematics.clone()),
        scheme,
        substeps,
        TwistMode::Varying,
    );
    est.initialize(0.0, &truth[0], &m.start).unwrap();
    let (mut e, mut area) = (ZERO, 0.0f64);
    for (u, exact) in m.inputs.iter().zip(&truth[1..]) {
        est.predict(u, m.period).unwrap();
        e = worst(e, convergence::state_error(exact, est.state()));
        let (a, b) = (Polygon::image_area(exact), Polygon::image_area(est.state()));
        assert!(a.abs() > 100.0, "the target is seen: area {a} px²");
        area = area.max(((a - b) / a).abs());
    }
    (e, area)
}

/// A user's polygon, reconstructed by the closed forms through the Estimator by name:
/// `exact` to rounding over the long blackout, `held-twist` exactly with the pan still and
/// at order 1 with the pan turning; its image area follows.
#[test]
fn a_users_polygon_is_propagated_by_both_closed_forms() {
    let long = square_target(&convergence::long_superscout_motion().unwrap());
    let (e, area) = polygon_errors(&long, "exact", 10);
    println!(
        "polygon, exact, long blackout: {:.3e} px, {:.3e} m, area {area:.2e} (relative)",
        e.features_px, e.depth_m
    );
    assert!(e.features_px < 1e-9 && e.depth_m < 1e-9 && area < 1e-12);

    let still = square_target(&still_pan_motion());
    let (e, area) = polygon_errors(&still, "held-twist", 3);
    println!(
        "polygon, held-twist, ϖ = 0: {:.3e} px, area {area:.2e}",
        e.features_px
    );
    assert!(e.features_px < 1e-9 && area < 1e-12);

    let turning = square_target(&convergence::strong_superscout_motion().unwrap());
    let (e20, _) = polygon_errors(&turning, "held-twist", 20);
    let (e40, _) = polygon_errors(&turning, "held-twist", 40);
    let order = (e20.features_px / e40.features_px).log2();
    println!(
        "polygon, held-twist, ϖ ≠ 0: N = 20 {:.3e} px, N = 40 {:.3e} px, order {order:.3}",
        e20.features_px, e40.features_px
    );
    assert!((order - 1.0).abs() < 0.1);

    // Without a rigid move, the closed forms refuse the feature by its name when the
    // estimator is built, before any step.
    for scheme in ["exact", "held-twist"] {
        let err = Estimator::new(
            Box::new(rates_only_polygon(Polygon::new(turning.world.camera, 4))),
            Box::new(turning.kinematics.clone()),
            schemes::by_name(scheme).unwrap(),
            EstimatorConfig::default(),
        )
        .err()
        .expect("refused when built");
        assert!(
            matches!(
                &err,
                CoreError::MissingCapability { capability: Capability::RigidDisplacement, plugin, .. }
                    if plugin == "feature `rates-only polygon`"
            ),
            "{err}"
        );
        assert_eq!(
            err.to_string(),
            format!(
                "feature `rates-only polygon` does not offer exact rigid displacement \
                 (implement `RigidFeature` and return it from `Feature::rigid`), which the \
                 `{scheme}` scheme needs"
            )
        );
    }
    // The numerical schemes need only the rates: the same feature runs.
    let truth = convergence::truth(&turning).unwrap();
    let mut est = estimator(
        Box::new(rates_only_polygon(Polygon::new(turning.world.camera, 4))),
        Box::new(turning.kinematics.clone()),
        "rk4",
        4,
        TwistMode::Varying,
    );
    est.initialize(0.0, &truth[0], &turning.start).unwrap();
    est.predict(&turning.inputs[0], turning.period).unwrap();
}

/// `exact` needs the robot's displacement: a robot without it is refused by name when the
/// estimator is built, while
/// `held-twist` (which only needs the twist) runs on it.
#[test]
fn exact_solver_refuses_a_robot_without_displacement() {
    struct TwistOnly;
    impl Kinematics for TwistOnly {
        fn name(&self) -> String {
            "twist-only camera".into()
        }
        fn input_dim(&self) -> usize {
            6
        }
        fn configuration_dim(&self) -> usize {
            7
        }
        fn input_name(&self, i: usize) -> String {
            Kinematics::<f64>::input_name(&FreeCamera, i)
        }
        fn configuration_name(&self, i: usize) -> String {
            Kinematics::<f64>::configuration_name(&FreeCamera, i)
        }
        fn jacobian(&self, q: &[f64], out: &mut [f64]) -> Result<(), CoreError> {
            FreeCamera.jacobian(q, out)
        }
        fn twist(&self, q: &[f64], u: &[f64]) -> Result<vislink::Twist, CoreError> {
            FreeCamera.twist(q, u)
        }
        fn advance(&self, q: &[f64], u: &[f64], dt: f64, out: &mut [f64]) -> Result<(), CoreError> {
            FreeCamera.advance(q, u, dt, out)
        }
        fn camera_pose(&self, q: &[f64]) -> Result<Isometry3<f64>, CoreError> {
            FreeCamera.camera_pose(q)
        }
    }
    let robot: Arc<dyn Kinematics> = Arc::new(TwistOnly);
    let s0 = state_of(&[Point3::new(0.2, 0.1, 4.0)]);
    let q0 = [0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0];
    let u = [0.1, 0.0, 0.3, 0.0, 0.2, 0.0];
    let err = Estimator::new(
        Box::new(Points::new(Camera::new(F).unwrap(), 1)),
        Box::new(robot.clone()),
        schemes::by_name("exact").unwrap(),
        EstimatorConfig::default(),
    )
    .err()
    .expect("refused when built");
    assert_eq!(
        err.to_string(),
        "robot `twist-only camera` does not offer the exact camera displacement (implement \
         `ExactKinematics` and return it from `Kinematics::exact`), which the `exact` scheme \
         needs"
    );
    let mut held = estimator(
        Box::new(Points::new(Camera::new(F).unwrap(), 1)),
        Box::new(robot),
        "held-twist",
        2,
        TwistMode::Varying,
    );
    held.initialize(0.0, &s0, &q0).unwrap();
    held.predict(&u, 0.1).unwrap();
    let reference = state_of(&[support::moved_point(
        &Point3::new(0.2, 0.1, 4.0),
        &vislink::Twist::from_array(u),
        0.1,
    )]);
    assert_close(
        "held-twist, twist-only robot",
        held.state(),
        &reference,
        1e-12,
        1.0,
    );
}

/// The twist mode: `exact` follows the robot's true motion whatever the mode, while
/// `held-twist` with the twist held for the period (`TwistMode::Constant`) is the exact flow
/// of that model, `exp(Ts ξ^(v_c(t_k)))`, whatever the number of sub-steps.
#[test]
fn closed_forms_under_a_twist_held_for_the_period() {
    let m = convergence::strong_superscout_motion().unwrap();
    let exact = convergence::run(
        &m,
        schemes::by_name("exact").unwrap(),
        5,
        TwistMode::Constant,
    )
    .unwrap();
    assert!(
        exact.features_px < 1e-9 && exact.depth_m < 1e-12,
        "{exact:?}"
    );
    let truth = convergence::truth(&m).unwrap();
    let held = |n: usize| {
        let mut e = estimator(
            Box::new(Points::new(m.world.camera, m.world.landmarks.len())),
            Box::new(m.kinematics.clone()),
            "held-twist",
            n,
            TwistMode::Constant,
        );
        e.initialize(0.0, &truth[0], &m.start).unwrap();
        m.inputs
            .iter()
            .map(|u| {
                e.predict(u, m.period).unwrap();
                e.state().to_vec()
            })
            .collect::<Vec<_>>()
    };
    let (one, seven) = (held(1), held(7));
    let mut modelling: f64 = 0.0;
    for ((a, b), t) in one.iter().zip(&seven).zip(&truth[1..]) {
        assert_close("held-twist (Constant), N = 1 vs 7", a, b, 1e-12, 1.0);
        modelling = modelling.max(convergence::state_error(t, a).features_px);
    }
    println!("held-twist (Constant): modelling error {modelling:.3e} px at any N");
    assert!(modelling > 1.0);
}
