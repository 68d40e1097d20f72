//! Shared test support: proptest strategies for visible configurations, the counting
//! allocator, finite-difference helpers on exact geometry.

#![allow(dead_code)]

pub mod alloc_counter;
pub mod command;

use nalgebra::{Isometry3, Matrix3, Point3, Vector3};
use proptest::prelude::*;
use proptest::test_runner::{Config, RngSeed};
use vislink::core::{BlockLayout, capability};
use vislink::{ComponentKind, CoreError, Feature, ObservableFeature, RigidFeature, Twist};

/// A proptest configuration with a fixed seed (reproducible) and `cases` cases.
pub fn config(cases: u32) -> Config {
    Config {
        cases,
        rng_seed: RngSeed::Fixed(0x5eed_1ced),
        failure_persistence: None,
        ..Config::default()
    }
}

/// A camera-frame point that projects inside a 640x480 image (f = 800 px), 0.5 to 10 m away.
pub fn visible_point() -> impl Strategy<Value = Point3<f64>> {
    (-320.0..320.0f64, -240.0..240.0f64, 0.5..10.0f64)
        .prop_map(|(x, y, z)| Point3::new(x * z / 800.0, y * z / 800.0, z))
}

/// A camera twist with components up to 1 m/s and 1 rad/s, with exact zeros often: half
/// the twists are general (no zero component), a fifth have the Super-Scout's planar pattern
/// `(Vx, 0, Vz, 0, Ωy, 0)` (the only twists its camera has), a fifth a random subset of
/// components exactly zero (`+0.0` or `−0.0`), a tenth are the zero twist. Planar twists
/// take the point features' shorter rate path ([`is_planar`]).
pub fn twist() -> impl Strategy<Value = Twist> {
    let general = || proptest::array::uniform6(-1.0..1.0f64);
    prop_oneof![
        5 => general().prop_map(Twist::from_array),
        2 => proptest::array::uniform3(-1.0..1.0f64)
            .prop_map(|[vx, vz, wy]| Twist::from_array([vx, 0.0, vz, 0.0, wy, 0.0])),
        2 => (general(), 1..64u8, any::<bool>()).prop_map(|(mut v, mask, negative)| {
            for (i, c) in v.iter_mut().enumerate() {
                if mask & (1 << i) != 0 {
                    *c = if negative { -0.0 } else { 0.0 };
                }
            }
            Twist::from_array(v)
        }),
        1 => Just(Twist::from_array([0.0; 6])),
    ]
}

/// Whether `twist` has `Vy = Ωx = Ωz = 0` exactly (a camera moving in a horizontal plane
/// about a vertical axis, as the Super-Scout's): the point features' rates then leave out
/// the terms that are exact zeros.
pub fn is_planar(twist: &Twist) -> bool {
    let [_, vy, _, wx, _, wz] = twist.to_array();
    vy == 0.0 && wx == 0.0 && wz == 0.0
}

/// `p(t)` of a point fixed in the world while the camera moves `tau` seconds with the
/// constant twist `twist`: `exp(τ ξ^)⁻¹ p`, computed with nalgebra's general matrix
/// exponential of the 4×4 twist matrix (independent of vislink's closed form).
pub fn moved_point(p: &Point3<f64>, twist: &Twist, tau: f64) -> Point3<f64> {
    let motion = matrix_exponential_motion(twist, tau);
    motion.inverse_transform_point(p)
}

/// The unit twist along component `j` (`Vx, Vy, Vz, Ωx, Ωy, Ωz` for `j = 0..6`).
pub fn unit_twist(j: usize) -> Twist {
    let mut u = [0.0; 6];
    u[j] = 1.0;
    Twist::from_array(u)
}

/// `exp(τ ξ^)` of [`unit_twist`]`(j)` as the elementary rigid motion it is: a translation by
/// `τ` along axis `j`, or a rotation by `τ` about axis `j − 3` (nalgebra's axis-angle
/// rotation). Cheaper than [`matrix_exponential_motion`] in a debug build, and equal to it
/// (tested).
pub fn unit_motion(j: usize, tau: f64) -> Isometry3<f64> {
    let mut axis = Vector3::zeros();
    axis[j % 3] = 1.0;
    if j < 3 {
        Isometry3::translation(axis.x * tau, axis.y * tau, axis.z * tau)
    } else {
        Isometry3::from_parts(
            nalgebra::Translation3::identity(),
            nalgebra::UnitQuaternion::from_axis_angle(&nalgebra::Unit::new_unchecked(axis), tau),
        )
    }
}

/// `exp(τ ξ^)` by nalgebra's Padé matrix exponential.
pub fn matrix_exponential_motion(twist: &Twist, tau: f64) -> Isometry3<f64> {
    let mut m = nalgebra::Matrix4::<f64>::zeros();
    let w = twist.angular.cross_matrix();
    m.fixed_view_mut::<3, 3>(0, 0).copy_from(&(w * tau));
    m.fixed_view_mut::<3, 1>(0, 3)
        .copy_from(&(twist.linear * tau));
    let e = m.exp();
    let r: Matrix3<f64> = e.fixed_view::<3, 3>(0, 0).into();
    let t: Vector3<f64> = e.fixed_view::<3, 1>(0, 3).into();
    let rot = nalgebra::Rotation3::from_matrix(&r);
    Isometry3::from_parts(
        t.into(),
        nalgebra::UnitQuaternion::from_rotation_matrix(&rot),
    )
}

/// The body twist `(R₀ᵀ Ċ, vee(R₀ᵀ Ṙ))` of a pose curve `pose(δ)` at `δ = 0`, by central
/// differences with step `step`.
pub fn body_twist_fd(pose: impl Fn(f64) -> Isometry3<f64>, step: f64) -> Twist {
    let p0 = pose(0.0);
    let (pp, pm) = (pose(step), pose(-step));
    let r0 = p0.rotation.to_rotation_matrix().into_inner();
    let dr = (pp.rotation.to_rotation_matrix().into_inner()
        - pm.rotation.to_rotation_matrix().into_inner())
        / (2.0 * step);
    let dc = (pp.translation.vector - pm.translation.vector) / (2.0 * step);
    let w = r0.transpose() * dr;
    Twist::new(
        r0.transpose() * dc,
        Vector3::new(
            0.5 * (w[(2, 1)] - w[(1, 2)]),
            0.5 * (w[(0, 2)] - w[(2, 0)]),
            0.5 * (w[(1, 0)] - w[(0, 1)]),
        ),
    )
}

/// Asserts `|a_i − b_i| ≤ rel · max(‖a‖∞, ‖b‖∞, floor)` for every entry: a norm-wise
/// relative comparison (entries that cancel to near zero are judged against the vector's
/// scale, not their own).
pub fn assert_close(what: &str, a: &[f64], b: &[f64], rel: f64, floor: f64) {
    assert_eq!(a.len(), b.len(), "{what}: lengths");
    let norm = |v: &[f64]| v.iter().fold(0.0f64, |m, x| m.max(x.abs()));
    let scale = norm(a).max(norm(b)).max(floor);
    for (i, (x, y)) in a.iter().zip(b).enumerate() {
        assert!(
            (x - y).abs() <= rel * scale,
            "{what}[{i}]: {x} vs {y} (difference {:e}, allowed {:e})",
            (x - y).abs(),
            rel * scale
        );
    }
}

thread_local! {
    static CASES: std::cell::Cell<usize> = const { std::cell::Cell::new(0) };
    static TWISTS: std::cell::Cell<TwistCounts> = const { std::cell::Cell::new(TwistCounts::NONE) };
}

/// The kinds of twists the cases of a property test ran with (see [`twist_case`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct TwistCounts {
    /// Cases.
    pub cases: usize,
    /// Twists with `Vy = Ωx = Ωz = 0` exactly ([`is_planar`]), the zero twist included.
    pub planar: usize,
    /// Planar twists with `Vx`, `Vz` and `Ωy` all non-zero: the Super-Scout's pattern.
    pub superscout: usize,
    /// The zero twist.
    pub zero: usize,
    /// Twists without any zero component.
    pub general: usize,
}

impl TwistCounts {
    const NONE: TwistCounts = TwistCounts {
        cases: 0,
        planar: 0,
        superscout: 0,
        zero: 0,
        general: 0,
    };
}

/// Counts one case of the property test running on this thread and the kind of its twist
/// (call it first in the body of a `proptest!` function that [`counted_twists`] runs).
pub fn twist_case(twist: &Twist) {
    let v = twist.to_array();
    let planar = is_planar(twist);
    TWISTS.with(|c| {
        let mut n = c.get();
        n.cases += 1;
        n.planar += usize::from(planar);
        n.superscout += usize::from(planar && v[0] != 0.0 && v[2] != 0.0 && v[4] != 0.0);
        n.zero += usize::from(v.iter().all(|x| *x == 0.0));
        n.general += usize::from(v.iter().all(|x| *x != 0.0));
        c.set(n);
    });
}

/// Runs the property test `test` (a `proptest!` function without `#[test]`, whose body
/// calls [`twist_case`] with its twist) and asserts that its cases covered every kind of
/// twist: at least a fifth planar (the points' shorter rate path), a tenth of the
/// Super-Scout's pattern, 2 % the zero twist, and at least a third general twists. Prints
/// the counts (`-- --nocapture`) and returns them.
pub fn counted_twists(name: &str, test: impl FnOnce()) -> TwistCounts {
    TWISTS.with(|c| c.set(TwistCounts::NONE));
    test();
    let n = TWISTS.with(|c| c.get());
    println!(
        "{name}: {} cases, {} planar twists ({} of the Super-Scout's pattern, {} zero), {} general",
        n.cases, n.planar, n.superscout, n.zero, n.general
    );
    assert!(n.cases > 0, "{name}: no case ran");
    assert!(
        5 * n.planar >= n.cases,
        "{name}: too few planar twists: {n:?}"
    );
    assert!(
        10 * n.superscout >= n.cases,
        "{name}: too few Super-Scout twists: {n:?}"
    );
    assert!(50 * n.zero >= n.cases, "{name}: too few zero twists: {n:?}");
    assert!(
        3 * n.general >= n.cases,
        "{name}: too few general twists: {n:?}"
    );
    n
}

/// Counts one case of the property test running on this thread (call it first in the
/// body of a `proptest!` function that [`counted`] runs).
pub fn case() {
    CASES.with(|c| c.set(c.get() + 1));
}

/// Runs the property test `test` (a `proptest!` function without `#[test]`, whose body
/// calls [`case`]) and prints one line: its name, the number of cases it ran and the time
/// (seen with `cargo test -- --nocapture`), and appends it to the file named by the
/// environment variable `VISLINK_CASES_FILE` when it is set (CI prints that file after the
/// one test run). The runner calls the body on this thread.
pub fn counted(name: &str, test: impl FnOnce()) {
    CASES.with(|c| c.set(0));
    let started = std::time::Instant::now();
    test();
    let cases = CASES.with(|c| c.get());
    let line = format!(
        "{name}: {cases} cases in {:.2} s",
        started.elapsed().as_secs_f64()
    );
    println!("{line}");
    if let Some(path) = std::env::var_os("VISLINK_CASES_FILE") {
        use std::io::Write;
        let mut file = std::fs::OpenOptions::new()
            .create(true)
            .append(true)
            .open(&path)
            .unwrap_or_else(|e| panic!("VISLINK_CASES_FILE {}: {e}", path.display()));
        writeln!(file, "{line}").expect("VISLINK_CASES_FILE is writable");
    }
}

/// The number at `key` of the `[robot]` table of the bundled scenario `name` (its
/// Super-Scout's `dx`, `cx`, `cy`, `height`), for a replay setup of the same robot.
pub fn bundled_robot_key(name: &str, key: &str) -> f64 {
    let text = vislink_sim::scenario::BUNDLED
        .iter()
        .find(|(n, _)| *n == name)
        .unwrap_or_else(|| panic!("no bundled scenario {name}"))
        .1;
    let mut in_robot = false;
    for line in text.lines().map(str::trim) {
        if line.starts_with('[') {
            in_robot = line == "[robot]";
        } else if in_robot
            && let Some((k, v)) = line.split_once('=')
            && k.trim() == key
        {
            let v = v.split('#').next().unwrap_or("").trim();
            return v
                .parse()
                .unwrap_or_else(|_| panic!("{name}: robot.{key} = {v}"));
        }
    }
    panic!("{name}: no robot.{key}")
}

/// A feature written from the book alone, under its own `name`: the contract's
/// interaction matrix and nothing else (`rate` the trait's default `L v`, no kernels, no
/// rigid move, no observation from points), what a plug-in without capabilities looks like.
pub struct InteractionOnly<F> {
    /// The name the feature gives (messages must speak of it).
    pub name: &'static str,
    /// The feature whose contract it forwards.
    pub inner: F,
}

impl<F: Feature> Feature for InteractionOnly<F> {
    fn name(&self) -> String {
        self.name.into()
    }
    fn dim(&self) -> usize {
        self.inner.dim()
    }
    fn component_kind(&self, index: usize) -> ComponentKind {
        self.inner.component_kind(index)
    }
    fn component_name(&self, index: usize) -> String {
        self.inner.component_name(index)
    }
    fn check_state(&self, state: &[f64]) -> Result<(), CoreError> {
        self.inner.check_state(state)
    }
    fn interaction(&self, state: &[f64], out: &mut [f64]) -> Result<(), CoreError> {
        self.inner.interaction(state, out)
    }
}

/// A feature's contract and nothing else (no kernels: its separability and one-pass moves
/// hidden), what a user's feature without kernels looks like.
pub struct ContractOnly<F>(pub F);

impl<F: Feature> Feature for ContractOnly<F> {
    fn name(&self) -> String {
        self.0.name()
    }
    fn dim(&self) -> usize {
        self.0.dim()
    }
    fn component_kind(&self, index: usize) -> ComponentKind {
        self.0.component_kind(index)
    }
    fn component_name(&self, index: usize) -> String {
        self.0.component_name(index)
    }
    fn check_state(&self, state: &[f64]) -> Result<(), CoreError> {
        self.0.check_state(state)
    }
    fn rate(&self, state: &[f64], twist: &Twist, out: &mut [f64]) -> Result<(), CoreError> {
        self.0.rate(state, twist, out)
    }
    fn interaction(&self, state: &[f64], out: &mut [f64]) -> Result<(), CoreError> {
        self.0.interaction(state, out)
    }
    fn jacobian_layout(&self) -> BlockLayout<'_> {
        self.0.jacobian_layout()
    }
    fn rate_jacobian_scratch(&self) -> usize {
        self.0.rate_jacobian_scratch()
    }
    fn rate_jacobian(
        &self,
        state: &[f64],
        twist: &Twist,
        out: &mut [f64],
        scratch: &mut [f64],
    ) -> Result<(), CoreError> {
        self.0.rate_jacobian(state, twist, out, scratch)
    }
    fn out_of_view(&self, state: &[f64]) -> Option<usize> {
        self.0.out_of_view(state)
    }
    fn rigid(&self) -> Option<&dyn RigidFeature> {
        self.0.rigid().map(|_| self as &dyn RigidFeature)
    }
    fn observable(&self) -> Option<&dyn ObservableFeature> {
        self.0.observable().map(|_| self as &dyn ObservableFeature)
    }
}

/// The member's rigid move alone: the one-pass moves are the trait's references.
impl<F: Feature> RigidFeature for ContractOnly<F> {
    fn displace(&self, state: &mut [f64], motion: &Isometry3<f64>) -> Result<(), CoreError> {
        capability::rigid(&self.0, "a contract-only feature")?.displace(state, motion)
    }
}

impl<F: Feature> ObservableFeature for ContractOnly<F> {
    fn observe(&self, points: &[Point3<f64>], state: &mut [f64]) -> Result<(), CoreError> {
        capability::observable(&self.0, "a contract-only feature")?.observe(points, state)
    }
}

/// The pool of two threads the parallel tests run on.
pub fn pool_of_two() -> std::sync::Arc<rayon::ThreadPool> {
    std::sync::Arc::new(
        rayon::ThreadPoolBuilder::new()
            .num_threads(2)
            .build()
            .unwrap(),
    )
}

/// The exact state of the motion's points at its start, `X1, Y1, Z1, X2, ...` (from the
/// world's geometry).
pub fn exact_start(m: &vislink_sim::convergence::Motion) -> Vec<f64> {
    let mut exact = vec![0.0; 3 * m.world.landmarks.len()];
    m.world
        .observe(m.kinematics.as_ref(), &m.start, 0.0, &mut exact)
        .unwrap();
    exact
}

/// Asserts that `got(i, axis)`, a derivative of point `i`'s state along a motion, equals the
/// central difference of `project` (the state of a camera-frame point) between the point
/// seen after the camera's exact motions `plus` and `minus` (over `±step`), to `1e-6`
/// relative or `1e-3`: the geometry's judgement of a rate or of an interaction column.
pub fn assert_follows_motion(
    label: impl Fn(usize) -> String,
    points: &[Point3<f64>],
    (plus, minus): (&Isometry3<f64>, &Isometry3<f64>),
    step: f64,
    project: impl Fn(&Point3<f64>) -> [f64; 3],
    got: impl Fn(usize, usize) -> f64,
) {
    for (i, p) in points.iter().enumerate() {
        let plus = project(&plus.inverse_transform_point(p));
        let minus = project(&minus.inverse_transform_point(p));
        let exact: Vec<f64> = (0..3)
            .map(|a| (plus[a] - minus[a]) / (2.0 * step))
            .collect();
        let got: Vec<f64> = (0..3).map(|a| got(i, a)).collect();
        assert_close(&label(i), &got, &exact, 1e-6, 1e-3);
    }
}
