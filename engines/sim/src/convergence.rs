//! The convergence harness: error of a scheme through a blackout against the exact world,
//! and its empirical order by halving the sub-step (math §7.5).
//!
//! A run starts the [`Estimator`] from the exact state at `t_0` (the last image), feeds it
//! the motion's inputs period after period with no image at all, and compares its state at
//! every control instant `t_k` with the truth: the landmarks moved by the robot's exact
//! motion and reprojected ([`World::observe`]). With `e(N) = max_k ‖s_k − s̃_k‖`, the
//! empirical order between `N` and `2N` sub-steps is `log2(e(N) / e(2N))`.
//!
//! ```
//! use vislink_core::TwistMode;
//! use vislink_sim::convergence;
//! use vislink_registry::schemes;
//!
//! let motion = convergence::strong_superscout_motion()?;
//! let rows = convergence::study(&motion, &|| schemes::by_name("rk4"), &[4, 8], TwistMode::Varying)?;
//! let order = rows[1].order_features.unwrap();
//! assert!((order - 4.0).abs() < 0.2, "RK4 order {order}");
//! # Ok::<(), vislink_sim::SimError>(())
//! ```

use crate::SimError;
use crate::world::{World, configurations};
use nalgebra::Point3;
use std::sync::Arc;
use vislink_core::{
    Camera, Estimator, EstimatorConfig, Integrator, Kinematics, Reconstructor, TwistMode,
};
use vislink_features::Points;
use vislink_robots::SuperScout;

/// An exact reference motion: a robot, the landmarks it sees, its start configuration and
/// its inputs, held over consecutive control periods.
#[derive(Clone)]
pub struct Motion {
    /// The robot.
    pub kinematics: Arc<dyn Kinematics>,
    /// The landmarks and the camera.
    pub world: World,
    /// Configuration at `t_0 = 0`.
    pub start: Vec<f64>,
    /// Inputs `q_dot_k`, one per control period.
    pub inputs: Vec<Vec<f64>>,
    /// Control period `Ts`, seconds.
    pub period: f64,
}

impl std::fmt::Debug for Motion {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Motion")
            .field("kinematics", &self.kinematics.name())
            .field("world", &self.world)
            .field("start", &self.start)
            .field("inputs", &self.inputs)
            .field("period", &self.period)
            .finish()
    }
}

/// Errors of one run, maxima over the control instants `t_1 .. t_K`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RunError {
    /// `max_k ‖s_k − s̃_k‖`, pixels (`s` stacks every point's `X, Y`).
    pub features_px: f64,
    /// `max_k ‖z_k − z̃_k‖`, metres.
    pub depth_m: f64,
}

/// One row of a convergence study.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OrderRow {
    /// Sub-steps per period `N`.
    pub substeps: usize,
    /// The run's errors.
    pub error: RunError,
    /// `log2(e_s(previous N) / e_s(N))` against the previous row, if any.
    pub order_features: Option<f64>,
    /// The same for the depths.
    pub order_depth: Option<f64>,
}

/// The truth: the points-with-depth state at every control instant `t_0 .. t_K`.
///
/// # Errors
/// A landmark behind the camera somewhere along the motion, or invalid inputs.
pub fn truth(motion: &Motion) -> Result<Vec<Vec<f64>>, SimError> {
    let qs = configurations(
        motion.kinematics.as_ref(),
        &motion.start,
        &motion.inputs,
        motion.period,
    )?;
    qs.iter()
        .enumerate()
        .map(|(k, q)| {
            let mut s = vec![0.0; 3 * motion.world.landmarks.len()];
            motion.world.observe(
                motion.kinematics.as_ref(),
                q,
                k as f64 * motion.period,
                &mut s,
            )?;
            Ok(s)
        })
        .collect()
}

/// Runs `scheme` with `substeps` sub-steps per period through the whole motion without any
/// image, from the exact state at `t_0`, and returns its largest errors against the truth.
///
/// # Errors
/// Any error of the estimator (e.g. a reconstructed point crossing `z = 0`) or of the truth.
pub fn run(
    motion: &Motion,
    scheme: Box<dyn Integrator>,
    substeps: usize,
    twist_mode: TwistMode,
) -> Result<RunError, SimError> {
    let truth = truth(motion)?;
    run_against(motion, &truth, scheme, substeps, twist_mode)
}

fn run_against(
    motion: &Motion,
    truth: &[Vec<f64>],
    scheme: Box<dyn Integrator>,
    substeps: usize,
    twist_mode: TwistMode,
) -> Result<RunError, SimError> {
    let points = Points::new(motion.world.camera, motion.world.landmarks.len());
    let mut estimator = Estimator::new(
        Box::new(points),
        Box::new(motion.kinematics.clone()),
        scheme,
        EstimatorConfig {
            substeps,
            twist_mode,
        },
    )?;
    estimator.initialize(0.0, &truth[0], &motion.start)?;
    let mut worst = RunError {
        features_px: 0.0,
        depth_m: 0.0,
    };
    for (u, exact) in motion.inputs.iter().zip(&truth[1..]) {
        estimator.predict(u, motion.period)?;
        let e = state_error(exact, estimator.state());
        worst.features_px = worst.features_px.max(e.features_px);
        worst.depth_m = worst.depth_m.max(e.depth_m);
    }
    Ok(worst)
}

/// `‖s − s̃‖` (pixels) and `‖z − z̃‖` (metres) between two points-with-depth states.
pub fn state_error(exact: &[f64], estimate: &[f64]) -> RunError {
    let (mut s2, mut z2) = (0.0, 0.0);
    for (a, b) in exact.chunks_exact(3).zip(estimate.chunks_exact(3)) {
        s2 += (a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2);
        z2 += (a[2] - b[2]).powi(2);
    }
    RunError {
        features_px: s2.sqrt(),
        depth_m: z2.sqrt(),
    }
}

/// A convergence study: one [`run`] per entry of `substeps` (e.g. `[5, 10, 20, 40, 80]`),
/// each scheme fresh from `make_scheme` (any scheme: a built-in, a registry's
/// `|| registry.scheme("ralston3")`, a closure of the caller's), with the empirical orders
/// between consecutive rows.
///
/// # Errors
/// Fewer than two sub-step counts, a zero, or any error of a run.
pub fn study<E: Into<SimError>>(
    motion: &Motion,
    make_scheme: &dyn Fn() -> Result<Box<dyn Integrator>, E>,
    substeps: &[usize],
    twist_mode: TwistMode,
) -> Result<Vec<OrderRow>, SimError> {
    if substeps.len() < 2 || substeps.contains(&0) {
        return Err(SimError::InvalidStudy(format!(
            "need at least two positive sub-step counts, got {substeps:?}"
        )));
    }
    let truth = truth(motion)?;
    let mut rows: Vec<OrderRow> = Vec::with_capacity(substeps.len());
    for &n in substeps {
        let error = run_against(
            motion,
            &truth,
            make_scheme().map_err(Into::into)?,
            n,
            twist_mode,
        )?;
        let (order_features, order_depth) = match rows.last() {
            Some(prev) => {
                let ratio = n as f64 / prev.substeps as f64;
                (
                    Some((prev.error.features_px / error.features_px).ln() / ratio.ln()),
                    Some((prev.error.depth_m / error.depth_m).ln() / ratio.ln()),
                )
            }
            None => (None, None),
        };
        rows.push(OrderRow {
            substeps: n,
            error,
            order_features,
            order_depth,
        });
    }
    Ok(rows)
}

/// The standard convergence motion (math §9): a Super-Scout (`Dx = 0.1`, `Cx = 0.05`,
/// `Cy = 0.02`, `h = 0.5` m) on 8 long periods (`Ts = 0.5` s) of strong inputs, including a
/// period with `ω = 0` and one with `ω + ϖ = 0`, looking at 6 landmarks 5 to 7 m ahead
/// (`f = 800` px). On the paper's slow motion every fourth-order scheme is at rounding for
/// `N ≥ 10`; here they can be told apart.
///
/// # Errors
/// Never in practice (the parameters are valid); typed for uniformity.
pub fn strong_superscout_motion() -> Result<Motion, SimError> {
    let (robot, camera, landmarks) = strong_setup()?;
    let inputs = [
        [0.6, 0.4, -0.3],
        [0.5, 0.0, 0.5],
        [0.4, -0.5, 0.5],
        [0.7, 0.3, -0.6],
        [0.3, -0.4, 0.2],
        [0.5, 0.0, -0.4],
        [0.6, 0.5, -0.5],
        [0.4, -0.3, 0.6],
    ];
    Ok(Motion {
        kinematics: Arc::new(robot),
        world: World::new(camera, landmarks),
        start: vec![0.0, 0.0, 0.0, 0.0],
        inputs: inputs.iter().map(|u| u.to_vec()).collect(),
        period: 0.5,
    })
}

/// The robot, camera and six landmarks that [`strong_superscout_motion`] and
/// [`long_superscout_motion`] share.
fn strong_setup() -> Result<(SuperScout, Camera, Vec<Point3<f64>>), SimError> {
    let robot = SuperScout::new(0.1, 0.05, 0.02, 0.5)?;
    let camera = Camera::new(800.0)?
        .with_principal_point(320.0, 240.0)?
        .with_image_size(640.0, 480.0)?;
    let landmarks = vec![
        Point3::new(6.0, 0.8, 0.9),
        Point3::new(6.5, -0.6, 0.2),
        Point3::new(5.5, 0.1, 0.6),
        Point3::new(7.0, 1.2, 0.4),
        Point3::new(6.2, -1.1, 0.8),
        Point3::new(5.8, 0.4, 0.1),
    ];
    Ok((robot, camera, landmarks))
}

/// A long blackout for the exact solvers (math §9: "over a blackout of hundreds of control
/// periods"): the Super-Scout of [`strong_superscout_motion`] for 200 periods of
/// `Ts = 0.1` s (20 s), looking at 8 landmarks 5 to 8 m ahead (`f = 800` px, 640×480).
///
/// The inputs are varied and deterministic: the cart drives back and forth
/// (`v` a sum of two sines, up to 0.75 m/s) while turning (`ω` a sine plus a pull of the
/// heading back towards 0), and the pan platform keeps the camera heading `φ = θ + ϑ` near
/// the landmarks while sweeping (`ϖ = −ω − 0.2 φ_k/Ts + 0.4 sin(..)`), computed from the
/// exact configuration at each `t_k`. Special periods recur: `ω = 0` (a straight line) every
/// 7th period, `ω + ϖ = 0` (camera heading frozen while the base turns) every 5th, `ϖ = 0`
/// (constant twist) every 11th, `v = 0` (turning in place) every 13th. Every landmark
/// stays in front of the camera throughout (the truth would fail otherwise).
///
/// # Errors
/// Never in practice (the parameters are valid); typed for uniformity.
pub fn long_superscout_motion() -> Result<Motion, SimError> {
    use std::f64::consts::TAU;
    let (robot, camera, mut landmarks) = strong_setup()?;
    landmarks.extend([Point3::new(8.0, -0.2, 0.7), Point3::new(7.4, 0.6, 0.3)]);
    let period = 0.1;
    let start = [0.0, 0.0, 0.0, 0.0];
    let mut q = start;
    let mut inputs = Vec::with_capacity(200);
    for k in 0..200usize {
        let t = k as f64 * period;
        let mut v = 0.6 * (TAU * t / 5.0).sin() + 0.15 * (TAU * t / 1.7).cos();
        let mut omega = 0.5 * (TAU * t / 3.1).sin() - 0.8 * q[2];
        if k % 7 == 3 {
            omega = 0.0;
        }
        if k % 13 == 9 {
            v = 0.0;
        }
        let phi = q[2] + q[3];
        let mut varpi = -omega - 0.2 * phi / period + 0.4 * (TAU * t / 2.3).sin();
        if k % 5 == 1 {
            varpi = -omega;
        }
        if k % 11 == 6 {
            varpi = 0.0;
        }
        let u = [v, omega, varpi];
        let mut next = [0.0; 4];
        robot.advance(&q, &u, period, &mut next)?;
        q = next;
        inputs.push(u.to_vec());
    }
    Ok(Motion {
        kinematics: Arc::new(robot),
        world: World::new(camera, landmarks),
        start: start.to_vec(),
        inputs,
        period,
    })
}

/// Inputs of the paper-like motions: 20 control periods of `Ts = 0.05` s (1 s) of slow,
/// smoothly varying inputs, `|v| ≤ 1` m/s, `|ω|, |ϖ| ≤ 0.3` rad/s, the pan moving in every
/// period (so the twist varies within each period).
fn paper_like_inputs() -> Vec<Vec<f64>> {
    use std::f64::consts::TAU;
    (0..20)
        .map(|k| {
            let t = k as f64 * 0.05;
            vec![
                0.5 + 0.3 * (TAU * t).sin(),
                0.25 * (TAU * t / 2.0).cos(),
                -0.2 + 0.1 * (TAU * t / 1.5).sin(),
            ]
        })
        .collect()
}

/// The paper-like scenario of the performance benchmarks (book: Performance): a Super-Scout
/// (`Dx = 0.1`, `Cx = 0.05`, `Cy = 0.02`, `h = 0.5` m; `f = 800` px, 640×480) looking at 10
/// points on an ellipse (semi-axes 0.6 m across, 0.35 m high) drawn on a tilted planar
/// target 3.6 to 4.4 m ahead, driven by slow paper-like inputs (`|v| ≤ 1` m/s,
/// `|ω|, |ϖ| ≤ 0.3` rad/s) for 20 periods of `Ts = 0.05` s.
///
/// # Errors
/// Never in practice (the parameters are valid); typed for uniformity.
pub fn paper_like_motion() -> Result<Motion, SimError> {
    use std::f64::consts::TAU;
    let robot = SuperScout::new(0.1, 0.05, 0.02, 0.5)?;
    let camera = Camera::new(800.0)?
        .with_principal_point(320.0, 240.0)?
        .with_image_size(640.0, 480.0)?;
    // World x is the camera's optical axis at the start; the target plane leans back
    // (depth grows with the lateral coordinate y).
    let landmarks = (0..10)
        .map(|k| {
            let a = TAU * k as f64 / 10.0;
            let (y, up) = (0.6 * a.cos(), 0.35 * a.sin());
            Point3::new(4.0 + 0.6 * y, y, 0.5 + up)
        })
        .collect();
    Ok(Motion {
        kinematics: Arc::new(robot),
        world: World::new(camera, landmarks),
        start: vec![0.0, 0.0, 0.0, 0.0],
        inputs: paper_like_inputs(),
        period: 0.05,
    })
}

/// A dense point set for the performance benchmarks: `n` points of a planar target seen as
/// a depth image, on the robot, camera and inputs of [`paper_like_motion`]. The points are
/// the back-projections of a regular grid of pixels covering the 640×480 image
/// (`n = 307 200` is every pixel of a VGA depth image) onto the plane
/// `z (1 + 0.3 x/z + 0.2 y/z) = 4` m in the starting camera frame (depths 3.4 to 4.9 m).
///
/// # Errors
/// `n = 0`, or a failure of the robot's forward kinematics (never in practice).
pub fn dense_plane_motion(n: usize) -> Result<Motion, SimError> {
    if n == 0 {
        return Err(SimError::InvalidStudy(
            "a dense target needs n > 0 points".into(),
        ));
    }
    let mut motion = paper_like_motion()?;
    let camera = motion.world.camera;
    let f = camera.focal_px();
    let pose = motion.kinematics.camera_pose(&motion.start)?;
    let cols = ((n as f64 * 4.0 / 3.0).sqrt().ceil() as usize).clamp(1, 640);
    let rows = n.div_ceil(cols);
    motion.world.landmarks = (0..n)
        .map(|i| {
            let (r, c) = (i / cols, i % cols);
            let x = ((c as f64 + 0.5) * 640.0 / cols as f64 - 320.0) / f;
            let y = ((r as f64 + 0.5) * 480.0 / rows as f64 - 240.0) / f;
            let z = 4.0 / (1.0 + 0.3 * x + 0.2 * y);
            pose * Point3::new(x * z, y * z, z)
        })
        .collect();
    Ok(motion)
}
