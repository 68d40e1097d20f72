//! Geometry is the judge: every interaction matrix and Jacobian against central finite
//! differences of exact rigid-body motion (move the 3D object or the robot exactly, then
//! reproject), over at least 1000 random visible configurations.

use crate::support::{self, assert_close, body_twist_fd, moved_point, visible_point};
use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};
use proptest::prelude::*;
use vislink::core::{BlockLayout, log_coefficient, se3_exp, se3_log, twist_between};
use vislink::{
    Camera, ExactKinematics, Feature, FreeCamera, Kinematics, Points, SuperScout, Twist,
};

const F: f64 = 800.0;
const STEP: f64 = 1e-4;

fn project(p: &Point3<f64>) -> [f64; 3] {
    [F * p.x / p.z, F * p.y / p.z, p.z]
}

/// The exact rate of `(X, Y, z)` of a fixed world point while the camera moves with
/// `twist`: central differences of the reprojection of the exactly moved point.
fn exact_rate(p: &Point3<f64>, twist: &Twist) -> [f64; 3] {
    let plus = project(&moved_point(p, twist, STEP));
    let minus = project(&moved_point(p, twist, -STEP));
    [0, 1, 2].map(|i| (plus[i] - minus[i]) / (2.0 * STEP))
}

/// [`exact_rate`] under the unit twist `j`, the point moved by its elementary motion
/// (`support::unit_motion`).
fn exact_unit_rate(p: &Point3<f64>, j: usize) -> [f64; 3] {
    let plus = project(&support::unit_motion(j, STEP).inverse_transform_point(p));
    let minus = project(&support::unit_motion(j, -STEP).inverse_transform_point(p));
    [0, 1, 2].map(|i| (plus[i] - minus[i]) / (2.0 * STEP))
}

proptest! {
    #![proptest_config(support::config(1000))]

    /// `rate` (L v without forming L) equals the exact image motion.
    fn point_rate_matches_exact_motion_cases(p in visible_point(), twist in support::twist()) {
        support::twist_case(&twist);
        let points = Points::new(Camera::new(F).unwrap(), 1);
        let state = project(&p);
        let mut rate = [0.0; 3];
        points.rate(&state, &twist, &mut rate).unwrap();
        assert_close("rate", &rate, &exact_rate(&p, &twist), 1e-6, 1e-3);
    }

    /// Every column of `interaction` (the 2 image rows and the depth row) equals the exact
    /// image motion under the corresponding unit twist.
    #[test]
    fn point_interaction_matches_exact_motion(p in visible_point()) {
        let points = Points::new(Camera::new(F).unwrap(), 1);
        let state = project(&p);
        let mut l = [0.0; 18];
        points.interaction(&state, &mut l).unwrap();
        for j in 0..6 {
            let exact = exact_unit_rate(&p, j);
            let column = [l[j], l[6 + j], l[12 + j]];
            assert_close(&format!("L column {j}"), &column, &exact, 1e-6, 1e-3);
        }
    }

    /// The analytic 3x3 blocks of the rate Jacobian equal finite differences of `rate`.
    fn point_rate_jacobian_matches_differences_cases(
        a in visible_point(), b in visible_point(), twist in support::twist()
    ) {
        support::twist_case(&twist);
        let points = Points::new(Camera::new(F).unwrap(), 2);
        let mut state = [0.0; 6];
        state[..3].copy_from_slice(&project(&a));
        state[3..].copy_from_slice(&project(&b));
        assert_eq!(points.jacobian_layout(), BlockLayout::Uniform(3));
        let mut analytic = [0.0; 18];
        points.rate_jacobian(&state, &twist, &mut analytic, &mut []).unwrap();
        let mut numeric = [0.0; 18];
        let mut scratch = [0.0; 18];
        vislink::core::finite_difference_jacobian(&points, &state, &twist, &mut numeric, &mut scratch)
            .unwrap();
        assert_close("rate Jacobian", &analytic, &numeric, 1e-6, 1e-3);
    }

    /// The Super-Scout's J equals the body twist of its forward kinematics, differentiated
    /// along the configuration's own tangent (x_dot = v cos θ, y_dot = v sin θ, θ_dot = ω,
    /// ϑ_dot = ϖ), for random parameters, configurations and inputs.
    #[test]
    fn superscout_jacobian_matches_forward_kinematics(
        params in proptest::array::uniform4(-0.3..0.3f64),
        q in (-5.0..5.0f64, -5.0..5.0f64, -3.2..3.2f64, -1.6..1.6f64),
        u in proptest::array::uniform3(-1.0..1.0f64),
    ) {
        let robot = SuperScout::new(params[0], params[1], params[2], 0.5)
            .unwrap()
            .with_dy(params[3])
            .unwrap();
        let q = [q.0, q.1, q.2, q.3];
        let tangent = [u[0] * q[2].cos(), u[0] * q[2].sin(), u[1], u[2]];
        let pose = |d: f64| {
            let qd: Vec<f64> = q.iter().zip(&tangent).map(|(a, b)| a + d * b).collect();
            robot.camera_pose(&qd).unwrap()
        };
        let exact = body_twist_fd(pose, STEP).to_array();
        let twist = robot.twist(&q, &u).unwrap().to_array();
        assert_close("Super-Scout twist", &twist, &exact, 1e-6, 1e-3);
        // J itself, column by column (J q_dot for the unit inputs).
        let mut j = [0.0; 18];
        robot.jacobian(&q, &mut j).unwrap();
        let jv: Vec<f64> = (0..6).map(|r| (0..3).map(|c| j[3 * r + c] * u[c]).sum()).collect();
        assert_close("J q_dot", &jv, &twist, 1e-12, 1e-12);
    }

    /// The Super-Scout's `advance` (the sinc arc of math §3.1) solves the unicycle ODE:
    /// its time derivative equals (v cos θ, v sin θ, ω, ϖ) at every τ, and it starts at q.
    #[test]
    fn superscout_arc_solves_the_unicycle(
        q in (-5.0..5.0f64, -5.0..5.0f64, -3.2..3.2f64, -1.6..1.6f64),
        u in (-1.0..1.0f64, prop_oneof![Just(0.0), Just(1e-9), -1.0..1.0f64], -1.0..1.0f64),
        tau in -2.0..2.0f64,
    ) {
        let robot = SuperScout::new(0.1, 0.05, 0.02, 0.5).unwrap();
        let q = [q.0, q.1, q.2, q.3];
        let u = [u.0, u.1, u.2];
        let at = |t: f64| {
            let mut out = [0.0; 4];
            robot.advance(&q, &u, t, &mut out).unwrap();
            out
        };
        let (p, m, c) = (at(tau + STEP), at(tau - STEP), at(tau));
        let derivative: Vec<f64> = (0..4).map(|i| (p[i] - m[i]) / (2.0 * STEP)).collect();
        let ode = [u[0] * c[2].cos(), u[0] * c[2].sin(), u[1], u[2]];
        assert_close("arc derivative", &derivative, &ode, 1e-6, 1e-3);
        assert_close("arc start", &at(0.0), &q, 0.0, 1.0);
    }

    /// The Super-Scout's exact displacement (math §3.3, relative to the base at t_k)
    /// equals the world-frame forward kinematics T(q_k)⁻¹ T(q(t_k + τ)).
    #[test]
    fn superscout_displacement_matches_world_geometry(
        q in (-5.0..5.0f64, -5.0..5.0f64, -3.2..3.2f64, -1.6..1.6f64),
        u in (-1.0..1.0f64, prop_oneof![Just(0.0), -1.0..1.0f64], -1.0..1.0f64),
        tau in 0.0..2.0f64,
        dy in prop_oneof![Just(0.0), -0.3..0.3f64],
    ) {
        let robot = SuperScout::new(0.1, 0.05, 0.02, 0.5).unwrap().with_dy(dy).unwrap();
        let q = [q.0, q.1, q.2, q.3];
        let u = [u.0, u.1, u.2];
        let mut q1 = [0.0; 4];
        robot.advance(&q, &u, tau, &mut q1).unwrap();
        let world = robot.camera_pose(&q).unwrap().inverse() * robot.camera_pose(&q1).unwrap();
        let relative = robot.displacement(&q, &u, tau).unwrap();
        let landmark = Point3::new(3.0, -1.0, 0.7);
        let a = world.inverse_transform_point(&landmark);
        let b = relative.inverse_transform_point(&landmark);
        assert_close("displaced point", a.coords.as_slice(), b.coords.as_slice(), 1e-12, 10.0);
    }

    /// vislink's SE(3) exponential (closed form with small-angle series) equals nalgebra's
    /// general matrix exponential, at every scale of rotation down to zero.
    #[test]
    fn se3_exponential_matches_matrix_exponential(
        twist in support::twist(),
        scale in prop_oneof![Just(1.0), Just(1e-2), Just(1e-5), Just(1e-9), Just(0.0)],
        tau in -3.0..3.0f64,
    ) {
        let twist = Twist::new(twist.linear, twist.angular * scale);
        let ours = se3_exp(&twist, tau);
        let reference = support::matrix_exponential_motion(&twist, tau);
        let p = Point3::new(0.3, -0.2, 2.0);
        let (a, b) = (ours * p, reference * p);
        assert_close("exp(τξ) p", a.coords.as_slice(), b.coords.as_slice(), 1e-12, 1.0);
    }

    /// vislink's SE(3) logarithm inverts the exponential: the twist it finds, moved by
    /// nalgebra's general matrix exponential (not by `se3_exp`), lands on the pose it was
    /// given, for rotations from zero to nearly a half turn and at every time step.
    #[test]
    fn se3_logarithm_is_undone_by_the_matrix_exponential(
        axis in (-1.0..1.0f64, -1.0..1.0f64, -1.0..1.0f64),
        angle in prop_oneof![0.0..3.1f64, Just(0.0), Just(1e-9), Just(1e-5), Just(0.49), Just(0.51)],
        translation in (-2.0..2.0f64, -2.0..2.0f64, -2.0..2.0f64),
        tau in prop_oneof![0.01..1.0f64, -1.0..-0.01f64],
    ) {
        let axis = Vector3::new(axis.0, axis.1, axis.2 + 1e-3);
        let rotation = UnitQuaternion::from_scaled_axis(axis.normalize() * angle);
        let pose = Isometry3::from_parts(
            Translation3::new(translation.0, translation.1, translation.2),
            rotation,
        );
        let twist = se3_log(&pose, tau);
        let reference = support::matrix_exponential_motion(&twist, tau);
        for p in [Point3::new(0.3, -0.2, 2.0), Point3::new(-1.0, 0.5, 0.1)] {
            let (a, b) = (pose * p, reference * p);
            assert_close("exp(τ log(D)/τ) p", a.coords.as_slice(), b.coords.as_slice(), 1e-11, 1.0);
        }
    }

    /// The twist between two world poses of a camera moves a fixed world point, seen from
    /// the camera, from where the first pose sees it to where the second does.
    #[test]
    fn twist_between_poses_reproduces_the_second_pose(
        a in (-1.0..1.0f64, -1.0..1.0f64, -1.0..1.0f64),
        b in (-1.0..1.0f64, -1.0..1.0f64, -1.0..1.0f64),
        tau in 0.001..0.1f64,
    ) {
        let from = Isometry3::new(Vector3::new(1.0, 2.0, 0.5), Vector3::new(a.0, a.1, a.2));
        let to = Isometry3::new(Vector3::new(1.1, 1.9, 0.6), Vector3::new(b.0, b.1, b.2));
        let twist = twist_between(&from, &to, tau);
        let landmark = Point3::new(2.0, 1.0, 3.0);
        let seen = from.inverse_transform_point(&landmark);
        let moved = se3_exp(&twist, tau).inverse_transform_point(&seen);
        let expected = to.inverse_transform_point(&landmark);
        assert_close("point seen from the second pose", moved.coords.as_slice(),
            expected.coords.as_slice(), 1e-11, 1.0);
    }

    /// The free camera's J is the identity and its motion is the matrix exponential.
    #[test]
    fn free_camera_moves_by_the_exponential(twist in support::twist(), tau in 0.0..1.0f64) {
        let camera = FreeCamera;
        let start = nalgebra::Isometry3::new(
            nalgebra::Vector3::new(1.0, 2.0, 0.5),
            nalgebra::Vector3::new(0.1, -0.3, 0.2),
        );
        let q = FreeCamera::configuration(&start);
        let u = twist.to_array();
        let exact = body_twist_fd(|d| {
            let mut qd = [0.0; 7];
            camera.advance(&q, &u, d, &mut qd).unwrap();
            camera.camera_pose(&qd).unwrap()
        }, STEP);
        assert_close("free camera twist", &exact.to_array(), &u, 1e-6, 1e-3);
        let mut q1 = [0.0; 7];
        camera.advance(&q, &u, tau, &mut q1).unwrap();
        let reference = start * support::matrix_exponential_motion(&twist, tau);
        let p = Point3::new(0.3, -0.2, 2.0);
        let a = camera.camera_pose(&q1).unwrap() * p;
        let b = reference * p;
        assert_close("free camera pose", a.coords.as_slice(), b.coords.as_slice(), 1e-12, 1.0);
    }
}

#[test]
fn point_rate_matches_exact_motion() {
    support::counted_twists(
        "geometry::point_rate_matches_exact_motion",
        point_rate_matches_exact_motion_cases,
    );
}

#[test]
fn point_rate_jacobian_matches_differences() {
    support::counted_twists(
        "geometry::point_rate_jacobian_matches_differences",
        point_rate_jacobian_matches_differences_cases,
    );
}

/// The closed-form motions of the unit twists the interaction tests use are the matrix
/// exponential's.
#[test]
fn unit_motions_are_the_matrix_exponential() {
    let p = Point3::new(0.4, -0.3, 2.5);
    for j in 0..6 {
        for tau in [-0.7, -1e-4, 0.0, 1e-4, 1.3] {
            let a = support::unit_motion(j, tau).inverse_transform_point(&p);
            let b = moved_point(&p, &support::unit_twist(j), tau);
            assert_close(
                &format!("unit twist {j}, tau {tau}"),
                a.coords.as_slice(),
                b.coords.as_slice(),
                1e-14,
                1.0,
            );
        }
    }
}

/// The Super-Scout's camera pose built from its physical description alone (the plugin's
/// documentation: the paper's §3.1, Fig. 2), by composing rigid transforms, not from the
/// plugin's formulas: the cart's base point at `(x, y)` on the floor (world z up), heading
/// `θ` (a rotation about the vertical); the pan platform's centre `Dx` ahead of the base point
/// on the cart, turned by the pan angle about its own vertical axis; the camera centre `Cx`
/// along and `Cy` to the left of the platform's heading, at height `h`, its optical axis (z)
/// along that heading and its y axis pointing down (x to the right).
fn superscout_pose_from_parts(
    [dx, dy, cx, cy, height]: [f64; 5],
    [x, y, theta, pan]: [f64; 4],
) -> Isometry3<f64> {
    let vertical = Vector3::z_axis();
    let world_cart = Isometry3::from_parts(
        Translation3::new(x, y, 0.0),
        UnitQuaternion::from_axis_angle(&vertical, theta),
    );
    let cart_platform = Isometry3::from_parts(
        Translation3::new(dx, dy, 0.0),
        UnitQuaternion::from_axis_angle(&vertical, pan),
    );
    // Looking along the platform's x, the camera's y along the platform's −z (down).
    let platform_camera = Isometry3::from_parts(
        Translation3::new(cx, cy, height),
        UnitQuaternion::face_towards(&Vector3::x(), &-Vector3::z()),
    );
    world_cart * cart_platform * platform_camera
}

/// `(x, y, θ)` after `tau` seconds of the unicycle `x_dot = v cos θ`, `y_dot = v sin θ`,
/// `θ_dot = ω` from `(x, y, θ)`, integrated in closed form: the circular arc of radius `v/ω`
/// for `|ω τ| ≥ 1`; below (where that form cancels, and for the straight line `ω = 0`) the
/// integral `∫₀^τ e^{i(θ + ω s)} ds = τ e^{iθ} Σ_k (i ω τ)^k / (k + 1)!`, summed to 30 terms
/// (no cancellation).
fn unicycle(x: f64, y: f64, theta: f64, v: f64, omega: f64, tau: f64) -> (f64, f64, f64) {
    let (s, c) = theta.sin_cos();
    let end = theta + omega * tau;
    let u = omega * tau;
    if u.abs() >= 1.0 {
        let r = v / omega;
        return (x + r * (end.sin() - s), y - r * (end.cos() - c), end);
    }
    let (mut re, mut im) = (0.0, 0.0);
    let (mut power, mut factorial) = (1.0, 1.0);
    for k in 0..30u32 {
        factorial *= f64::from(k + 1);
        let term = power / factorial;
        match k % 4 {
            0 => re += term,
            1 => im += term,
            2 => re -= term,
            _ => im -= term,
        }
        power *= u;
    }
    (
        x + v * tau * (c * re - s * im),
        y + v * tau * (s * re + c * im),
        end,
    )
}

/// Asserts that two rigid transforms are equal: rotation matrices entry by entry within
/// `rotation`, translations within `translation` metres.
fn assert_isometry_close(
    what: &str,
    a: &Isometry3<f64>,
    b: &Isometry3<f64>,
    rotation: f64,
    translation: f64,
) {
    let (ra, rb) = (
        a.rotation.to_rotation_matrix().into_inner(),
        b.rotation.to_rotation_matrix().into_inner(),
    );
    assert_close(
        &format!("{what}: rotation"),
        ra.as_slice(),
        rb.as_slice(),
        rotation,
        1.0,
    );
    let (ta, tb) = (a.translation.vector, b.translation.vector);
    assert_close(
        &format!("{what}: translation"),
        ta.as_slice(),
        tb.as_slice(),
        translation,
        1.0,
    );
}

/// The Super-Scout's parameters `(Dx, Cx, Cy, h)` and a configuration `(x, y, θ, pan)`.
fn superscout_parts() -> impl Strategy<Value = ([f64; 5], [f64; 4])> {
    (
        (
            -0.3..0.3f64,
            prop_oneof![Just(0.0), -0.3..0.3f64],
            -0.3..0.3f64,
            -0.3..0.3f64,
            0.1..1.5f64,
        ),
        (-5.0..5.0f64, -5.0..5.0f64, -3.2..3.2f64, -1.6..1.6f64),
    )
        .prop_map(|(p, q)| ([p.0, p.1, p.2, p.3, p.4], [q.0, q.1, q.2, q.3]))
}

proptest! {
    #![proptest_config(support::config(1000))]

    /// The Super-Scout's camera pose is the composition of its rigid parts (cart, pan
    /// platform with its lateral offset `Dy`, camera mount) for random parameters and configurations, and its twist
    /// `J(pan) q_dot` is the body twist of that composed pose along the unicycle's motion.
    #[test]
    fn superscout_camera_pose_is_its_rigid_parts(
        (params, q) in superscout_parts(),
        u in proptest::array::uniform3(-1.0..1.0f64),
    ) {
        let [dx, dy, cx, cy, height] = params;
        let robot = SuperScout::new(dx, cx, cy, height).unwrap().with_dy(dy).unwrap();
        let parts = superscout_pose_from_parts(params, q);
        assert_isometry_close("camera pose", &robot.camera_pose(&q).unwrap(), &parts, 1e-14, 1e-13);
        // The parts mean what they say: the camera at height h, looking horizontally along
        // θ + pan, its y axis down, its x axis to the right of the heading.
        let phi = q[2] + q[3];
        let axes = parts.rotation.to_rotation_matrix().into_inner();
        let heading = Vector3::new(phi.cos(), phi.sin(), 0.0);
        assert_close("optical axis", axes.column(2).as_slice(), heading.as_slice(), 1e-15, 1.0);
        assert_close("down", axes.column(1).as_slice(), (-Vector3::z()).as_slice(), 1e-15, 1.0);
        assert_close("right", axes.column(0).as_slice(), heading.cross(&Vector3::z()).as_slice(), 1e-15, 1.0);
        prop_assert!((parts.translation.vector.z - height).abs() < 1e-15);
        // J q_dot against the composed pose moved along (v cos θ, v sin θ, ω, ϖ).
        let tangent = [u[0] * q[2].cos(), u[0] * q[2].sin(), u[1], u[2]];
        let exact = body_twist_fd(|d| {
            let qd: [f64; 4] = std::array::from_fn(|i| q[i] + d * tangent[i]);
            superscout_pose_from_parts(params, qd)
        }, STEP);
        assert_close("J q_dot", &robot.twist(&q, &u).unwrap().to_array(), &exact.to_array(), 1e-6, 1e-3);
    }

    /// The Super-Scout's exact motion over a held input is the rigid motion of its parts:
    /// the cart moved along the unicycle's closed-form arc (radius v/ω, or the line for
    /// ω = 0), the platform turned by ϖ τ; `advance` reaches that configuration, and
    /// `displacement` is the composed camera pose at t_k inverted times the one at t_k + τ,
    /// including ω = 0, tiny ω (the sinc series), ω + ϖ = 0 and v = 0.
    #[test]
    fn superscout_displacement_is_the_motion_of_its_parts(
        (params, q) in superscout_parts(),
        v in prop_oneof![1 => Just(0.0), 4 => -1.0..1.0f64],
        omega in prop_oneof![1 => Just(0.0), 1 => Just(1e-9), 1 => -1e-3..1e-3f64, 3 => -1.0..1.0f64],
        varpi in prop_oneof![1 => Just(0.0), 1 => Just(f64::NAN), 4 => -1.0..1.0f64],
        tau in 0.0..2.0f64,
    ) {
        // NaN: the pan turns back against the cart (ω + ϖ = 0: the camera does not rotate).
        let varpi = if varpi.is_nan() { -omega } else { varpi };
        let [dx, dy, cx, cy, height] = params;
        let robot = SuperScout::new(dx, cx, cy, height).unwrap().with_dy(dy).unwrap();
        let u = [v, omega, varpi];
        let (x1, y1, theta1) = unicycle(q[0], q[1], q[2], v, omega, tau);
        let q1 = [x1, y1, theta1, q[3] + varpi * tau];
        let mut advanced = [0.0; 4];
        robot.advance(&q, &u, tau, &mut advanced).unwrap();
        assert_close("advanced configuration", &advanced, &q1, 1e-12, 1.0);
        let (start, end) = (superscout_pose_from_parts(params, q), superscout_pose_from_parts(params, q1));
        assert_isometry_close("camera pose at t + tau", &robot.camera_pose(&advanced).unwrap(), &end, 1e-12, 1e-11);
        assert_isometry_close(
            "displacement",
            &robot.displacement(&q, &u, tau).unwrap(),
            &(start.inverse() * end),
            1e-12,
            1e-11,
        );
        if omega + varpi == 0.0 {
            let r = robot.displacement(&q, &u, tau).unwrap().rotation;
            prop_assert!(r.angle() < 1e-15, "the camera turned by {}", r.angle());
        }
    }

    /// The free camera's pose is its configuration (translation, unit quaternion), and its
    /// `displacement` and `advance` under a held body twist are nalgebra's matrix exponential
    /// of the twist, from random poses.
    #[test]
    fn free_camera_displacement_is_the_matrix_exponential(
        translation in proptest::array::uniform3(-5.0..5.0f64),
        axis_angle in proptest::array::uniform3(-2.0..2.0f64),
        twist in support::twist(),
        tau in -1.0..1.0f64,
    ) {
        let start = Isometry3::new(Vector3::from(translation), Vector3::from(axis_angle));
        let q = FreeCamera::configuration(&start);
        let camera = FreeCamera;
        assert_isometry_close("pose of the configuration", &camera.camera_pose(&q).unwrap(), &start, 1e-15, 1e-15);
        let u = twist.to_array();
        let exact = support::matrix_exponential_motion(&twist, tau);
        assert_isometry_close("displacement", &camera.displacement(&q, &u, tau).unwrap(), &exact, 1e-12, 1e-12);
        let mut q1 = [0.0; 7];
        camera.advance(&q, &u, tau, &mut q1).unwrap();
        assert_isometry_close("advanced pose", &camera.camera_pose(&q1).unwrap(), &(start * exact), 1e-12, 1e-12);
    }
}

/// The X rate of every point of a probe state whose points have `Y = +∞`: all finite when
/// the rate left out the terms of a planar twist (`Y Ωz` and `Y Ωx / f`, where `∞ · 0` is
/// NaN), all not finite when it computed them. `x_index(i)` is point `i`'s `X` component.
fn took_planar_path(
    feature: &dyn Feature,
    state: &[f64],
    x_index: &dyn Fn(usize) -> usize,
    twist: &Twist,
) -> bool {
    let mut out = vec![0.0; state.len()];
    feature.rate(state, twist, &mut out).unwrap();
    let finite: Vec<bool> = (0..state.len() / 3)
        .map(|i| out[x_index(i)].is_finite())
        .collect();
    assert!(
        finite.iter().all(|f| *f == finite[0]),
        "{}: points took different paths for {twist:?}: {finite:?}",
        feature.name()
    );
    finite[0]
}

/// The planar path of the point rates (`Vy = Ωx = Ωz = 0` exactly, every Super-Scout twist)
/// is what the geometry tests reach: `Points`, `PointCloud` and `InverseDepthCloud` (full
/// and short blocks) take it exactly for the planar twists of `support::twist()` (a fifth of
/// them at least, the zero twist included) and for the Super-Scout's own twists `J(ϑ) q_dot`,
/// and not for the other twists, nor for twists whose `Vy`, `Ωx` or `Ωz` is tiny but not
/// zero. (Which path ran is seen from outside: points at `Y = +∞` give a finite `X_dot` only
/// on the planar path, where the terms in `Y Ωx` and `Y Ωz` are left out.)
#[test]
fn planar_twists_reach_the_points_fast_path() {
    use proptest::strategy::ValueTree;
    use proptest::test_runner::TestRunner;
    use vislink::InverseDepthCloud;
    use vislink::features::PointCloud;
    let camera = Camera::new(F).unwrap();
    let probe = |i: usize| (10.0 * i as f64 - 35.0, f64::INFINITY, 1.0 + 0.5 * i as f64);
    // A feature, its probe state and where point i's X is in it.
    type Probe = (Box<dyn Feature>, Vec<f64>, Box<dyn Fn(usize) -> usize>);
    let mut features: Vec<Probe> = Vec::new();
    for n in [1, 5] {
        let state = (0..n)
            .flat_map(|i| {
                let (x, y, z) = probe(i);
                [x, y, z]
            })
            .collect();
        features.push((Box::new(Points::new(camera, n)), state, Box::new(|i| 3 * i)));
    }
    for n in [3, 8, 11, 16] {
        let (cloud, inverse) = (
            PointCloud::new(camera, n),
            InverseDepthCloud::new(camera, n),
        );
        let (mut a, mut b) = (vec![0.0; 3 * n], vec![0.0; 3 * n]);
        for i in 0..n {
            let (x, y, z) = probe(i);
            for (axis, v) in [x, y, z].into_iter().enumerate() {
                a[cloud.index(i, axis)] = v;
                b[inverse.index(i, axis)] = if axis == 2 { 1.0 / v } else { v };
            }
        }
        let at = cloud.clone();
        features.push((Box::new(cloud), a, Box::new(move |i| at.index(i, 0))));
        let at = inverse.clone();
        features.push((Box::new(inverse), b, Box::new(move |i| at.index(i, 0))));
    }
    let mut runner = TestRunner::new(support::config(1));
    let strategy = support::twist();
    let mut twists: Vec<Twist> = (0..400)
        .map(|_| strategy.new_tree(&mut runner).unwrap().current())
        .collect();
    let sampled_planar = twists.iter().filter(|t| support::is_planar(t)).count();
    assert!(
        5 * sampled_planar >= twists.len(),
        "{sampled_planar} planar twists in {}",
        twists.len()
    );
    // The Super-Scout's twists, at random pans and inputs.
    let robot = SuperScout::new(0.1, 0.05, 0.02, 0.5).unwrap();
    let inputs = (-1.6..1.6f64, proptest::array::uniform3(-1.0..1.0f64));
    for _ in 0..50 {
        let (pan, u) = inputs.new_tree(&mut runner).unwrap().current();
        twists.push(robot.twist(&[0.3, -0.2, 0.7, pan], &u).unwrap());
    }
    // Nearly planar twists: one of Vy, Ωx, Ωz tiny.
    for k in [1, 3, 5] {
        let mut v = [0.4, 0.0, -0.3, 0.0, 0.2, 0.0];
        v[k] = 1e-300;
        twists.push(Twist::from_array(v));
    }
    let mut planar = 0;
    for twist in &twists {
        planar += usize::from(support::is_planar(twist));
        for (feature, state, x_index) in &features {
            assert_eq!(
                took_planar_path(feature.as_ref(), state, x_index.as_ref(), twist),
                support::is_planar(twist),
                "{} with {twist:?}",
                feature.name()
            );
        }
    }
    println!(
        "{planar} of {} twists took the planar path in {} features",
        twists.len(),
        features.len()
    );
    assert!(planar >= sampled_planar + 50);
}

/// The SE(3) exponential's coefficients are accurate to rounding at every angle, including
/// across the switch between series and closed form: against their Taylor series summed to
/// 30 terms (no cancellation for θ ≤ 2, so an independent reference).
#[test]
fn exponential_coefficients_are_accurate_at_every_angle() {
    let series = |theta: f64, offset: i32| {
        // Σ (−1)^k θ^(2k) / (2k + offset)!
        let mut sum = 0.0;
        for k in (0..30).rev() {
            let mut fact = 1.0;
            for i in 1..=(2 * k + offset) {
                fact *= i as f64;
            }
            sum += (-1f64).powi(k) * theta.powi(2 * k) / fact;
        }
        sum
    };
    let mut worst: f64 = 0.0;
    for i in 0..=400 {
        let theta = 10f64.powf(-8.0 + 8.3 * i as f64 / 400.0);
        let (a, b, c) = vislink::core::exp_coefficients(theta);
        for (got, want) in [
            (a, series(theta, 1)),
            (b, series(theta, 2)),
            (c, series(theta, 3)),
        ] {
            worst = worst.max(((got - want) / want).abs());
        }
    }
    println!("worst relative error of the exponential's coefficients: {worst:e}");
    assert!(worst < 1e-14, "{worst:e}");
}

/// A setup's `[robot] dy` reaches the Super-Scout (and its f32 twin): the twist of the robot
/// read from the file is the one of `SuperScout::with_dy`; a non-finite or huge `dy` is
/// refused at its key.
#[test]
fn the_setup_key_dy_is_the_pan_centres_lateral_offset() {
    use vislink_replay::ReplaySetup;
    let setup = |dy: &str| {
        format!(
            "[robot]\nkind = \"superscout\"\ndx = 0.1\n{dy}\ncx = 0.05\ncy = 0.02\n\n\
             [camera]\nf = 800.0\n\n[estimator]\nscheme = \"rk4\"\n"
        )
    };
    let read = ReplaySetup::from_toml_str(&setup("dy = -0.04"), "setup.toml").unwrap();
    let reference = SuperScout::new(0.1, 0.05, 0.02, 0.0)
        .unwrap()
        .with_dy(-0.04)
        .unwrap();
    let (q, u) = ([0.0, 0.0, 0.3, 0.7], [0.4, -0.2, 0.3]);
    assert_eq!(
        read.robot.kinematics.twist(&q, &u).unwrap(),
        reference.twist(&q, &u).unwrap()
    );
    // Dy moves the camera: the twist differs from the robot without it.
    let plain = ReplaySetup::from_toml_str(&setup(""), "setup.toml").unwrap();
    assert_ne!(
        plain.robot.kinematics.twist(&q, &u).unwrap(),
        reference.twist(&q, &u).unwrap()
    );
    let single = read.robot.single.as_ref().unwrap();
    let (qs, us) = (q.map(|x| x as f32), u.map(|x| x as f32));
    let a = single.twist(&qs, &us).unwrap().to_array();
    let b = reference.twist(&q, &u).unwrap().to_array();
    for (a, b) in a.iter().zip(&b) {
        assert!((*a as f64 - b).abs() < 1e-6, "f32 twin: {a} vs {b}");
    }
    let e = ReplaySetup::from_toml_str(&setup("dy = 1e9"), "setup.toml")
        .unwrap_err()
        .to_string();
    assert!(e.contains("setup.toml:4") && e.contains("dy"), "{e}");
}

/// The logarithm's `W²` coefficient is continuous where its series hands over to the closed
/// form, and equals `1/12` at zero (its limit: `(1 − x cot x)/(4x²) → 1/12`).
#[test]
fn log_coefficient_is_continuous_at_the_hand_over() {
    let below = log_coefficient(vislink::core::SMALL_ANGLE * (1.0 - 1e-12));
    let above = log_coefficient(vislink::core::SMALL_ANGLE * (1.0 + 1e-12));
    assert!(
        (below - above).abs() <= 5e-14 * above,
        "{below} against {above}"
    );
    assert!((log_coefficient(0.0_f64) - 1.0 / 12.0).abs() < 1e-17);
    // At a half turn cot(π/2) = 0: the coefficient is 1/π².
    let half_turn: f64 = log_coefficient(std::f64::consts::PI);
    assert!((half_turn - 1.0 / (std::f64::consts::PI * std::f64::consts::PI)).abs() < 1e-15);
}
