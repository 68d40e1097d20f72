//! The paper's Algorithms 1 and 2 through a blackout: RK4 through the `Estimator` on the
//! strong Super-Scout motion, against the exact geometry (the image conic of the 3D circle;
//! the moments of the polygon of the projected 3D vertices), at order ~4; the exact scheme
//! through `displace`; and the comparison "propagate the points, then recompute the ellipse"
//! against "integrate the ellipse" (Algorithm 1).

use crate::support::alloc_counter::count_allocations;
use nalgebra::{Isometry3, Matrix3, Point3, Vector3};
use vislink::features::{EllipseQuadric, ImageMoments, image_line};
use vislink::registry::schemes;
use vislink::{
    CameraPoints, Estimator, EstimatorConfig, Feature, PlanarEllipse, PlanarLine, PlaneFit, Points,
    PolygonMoments, Reconstructor, TwistMode,
};
use vislink_sim::convergence::{self, Motion};
use vislink_sim::world::configurations;

const POINTS: usize = 6;

fn motion() -> Motion {
    convergence::strong_superscout_motion().unwrap()
}

/// World → camera at every control instant `t_0 .. t_K`.
fn frames(m: &Motion) -> Vec<Isometry3<f64>> {
    configurations(m.kinematics.as_ref(), &m.start, &m.inputs, m.period)
        .unwrap()
        .iter()
        .map(|q| m.kinematics.camera_pose(q).unwrap().inverse())
        .collect()
}

/// A circle of radius 0.35 m on a vertical plane 6 m ahead, turned 17° from facing the
/// robot (world frame, z up), and `POINTS` points on it.
struct Circle {
    centre: Point3<f64>,
    u: Vector3<f64>,
    w: Vector3<f64>,
    radius: f64,
}

impl Circle {
    fn new() -> Self {
        Circle {
            centre: Point3::new(6.0, 0.1, 0.55),
            u: Vector3::new(0.3, 1.0, 0.0).normalize(),
            w: Vector3::z(),
            radius: 0.35,
        }
    }

    fn point(&self, t: f64) -> Point3<f64> {
        self.centre + (self.u * t.cos() + self.w * t.sin()) * self.radius
    }

    fn contour(&self, count: usize) -> Vec<Point3<f64>> {
        (0..count)
            .map(|k| self.point(0.3 + k as f64 * std::f64::consts::TAU / count as f64))
            .collect()
    }

    /// The exact image conic seen through `frame` (math §5.2).
    fn image(&self, frame: &Isometry3<f64>, f: f64) -> EllipseQuadric {
        let k = Matrix3::from_diagonal(&Vector3::new(f, f, 1.0));
        let g = k * Matrix3::from_columns(&[
            frame.rotation * self.u,
            frame.rotation * self.w,
            (frame * self.centre).coords,
        ]);
        let gi = g.try_inverse().unwrap();
        let r2 = 1.0 / (self.radius * self.radius);
        let q = gi.transpose() * Matrix3::from_diagonal(&Vector3::new(r2, r2, -1.0)) * gi;
        EllipseQuadric::from_matrix(&q).unwrap()
    }
}

fn points_state(points: &[Point3<f64>], frame: &Isometry3<f64>, f: f64) -> Vec<f64> {
    points
        .iter()
        .flat_map(|p| {
            let c = frame * p;
            [f * c.x / c.z, f * c.y / c.z, c.z]
        })
        .collect()
}

fn estimator(m: &Motion, feature: Box<dyn Feature>, scheme: &str, n: usize) -> Estimator {
    Estimator::new(
        feature,
        Box::new(m.kinematics.clone()),
        schemes::by_name(scheme).unwrap(),
        EstimatorConfig {
            substeps: n,
            twist_mode: TwistMode::Varying,
        },
    )
    .unwrap()
}

/// Largest `‖Ẽ − E‖` (px², dominated by E5) and largest centre error (px) over the blackout.
#[derive(Debug, Clone, Copy)]
struct EllipseError {
    e: f64,
    centre_px: f64,
}

fn ellipse_error(exact: &EllipseQuadric, estimate: &EllipseQuadric, worst: &mut EllipseError) {
    let e = exact
        .e
        .iter()
        .zip(&estimate.e)
        .map(|(a, b)| (a - b).powi(2))
        .sum::<f64>()
        .sqrt();
    let (a, b) = (exact.to_centred().unwrap(), estimate.to_centred().unwrap());
    worst.e = worst.e.max(e);
    worst.centre_px = worst.centre_px.max((a.xc - b.xc).hypot(a.yc - b.yc));
}

/// Algorithm 1 (ellipse + points, plane re-identified at every evaluation) run by `scheme`.
fn algorithm1(m: &Motion, scheme: &str, n: usize) -> EllipseError {
    let f = m.world.camera.focal_px();
    let (circle, frames) = (Circle::new(), frames(m));
    let contour = circle.contour(POINTS);
    let feature = PlanarEllipse::with_points(m.world.camera, POINTS, PlaneFit::default());
    let mut est = estimator(m, Box::new(feature.clone()), scheme, n);
    let mut start = circle.image(&frames[0], f).e.to_vec();
    start.extend(points_state(&contour, &frames[0], f));
    est.initialize(0.0, &start, &m.start).unwrap();
    let mut worst = EllipseError {
        e: 0.0,
        centre_px: 0.0,
    };
    for (u, frame) in m.inputs.iter().zip(&frames[1..]) {
        est.predict(u, m.period).unwrap();
        ellipse_error(
            &circle.image(frame, f),
            &feature.ellipse(est.state()),
            &mut worst,
        );
    }
    worst
}

/// The alternative: propagate the points by `scheme`, then fit the conic through them.
fn points_then_conic(m: &Motion, scheme: &str, n: usize) -> EllipseError {
    let f = m.world.camera.focal_px();
    let (circle, frames) = (Circle::new(), frames(m));
    let contour = circle.contour(POINTS);
    let mut est = estimator(m, Box::new(Points::new(m.world.camera, POINTS)), scheme, n);
    est.initialize(0.0, &points_state(&contour, &frames[0], f), &m.start)
        .unwrap();
    let mut worst = EllipseError {
        e: 0.0,
        centre_px: 0.0,
    };
    for (u, frame) in m.inputs.iter().zip(&frames[1..]) {
        est.predict(u, m.period).unwrap();
        let s = est.state();
        let (conic, _) =
            EllipseQuadric::through_points((0..POINTS).map(|i| (s[3 * i], s[3 * i + 1])), f, 1e12)
                .unwrap();
        ellipse_error(&circle.image(frame, f), &conic, &mut worst);
    }
    worst
}

fn order(a: f64, b: f64) -> f64 {
    (a / b).log2()
}

#[test]
fn algorithm1_ellipse_converges_at_order_four() {
    let m = motion();
    let substeps = [5, 10, 20, 40];
    let errors: Vec<EllipseError> = substeps.iter().map(|&n| algorithm1(&m, "rk4", n)).collect();
    for (k, (n, e)) in substeps.iter().zip(&errors).enumerate() {
        let o = (k > 0).then(|| order(errors[k - 1].e, e.e));
        println!(
            "Algorithm 1, rk4, N = {n:2}: max |E - E~| = {:.3e} px^2, max centre error = {:.3e} px, order {o:?}",
            e.e, e.centre_px
        );
    }
    for k in 2..substeps.len() {
        let o = order(errors[k - 1].e, errors[k].e);
        assert!((o - 4.0).abs() < 0.3, "order {o:.2} at N = {}", substeps[k]);
        let o = order(errors[k - 1].centre_px, errors[k].centre_px);
        assert!(
            (o - 4.0).abs() < 0.3,
            "centre order {o:.2} at N = {}",
            substeps[k]
        );
    }
    // The closed-form solver moves the ellipse exactly through its conic (`displace`).
    let exact = algorithm1(&m, "exact", 1);
    println!(
        "Algorithm 1, exact: max |E - E~| = {:.3e} px^2, centre {:.3e} px",
        exact.e, exact.centre_px
    );
    assert!(exact.centre_px < 1e-8 && exact.e < 1e-6);
}

/// "Propagate the points, then recompute the ellipse" against "integrate the ellipse"
/// (Algorithm 1), both at N = 10 (RK4) and with the exact scheme on the points.
#[test]
fn points_then_conic_against_integrated_ellipse() {
    let m = motion();
    let exact_points = points_then_conic(&m, "exact", 1);
    for n in [5, 10, 20] {
        let rk4_points = points_then_conic(&m, "rk4", n);
        let integrated = algorithm1(&m, "rk4", n);
        println!(
            "N = {n:2}: exact points + conic fit: |dE| {:.3e} px^2, centre {:.3e} px | rk4 points + conic fit: {:.3e} px^2, {:.3e} px | Algorithm 1 (rk4 ellipse): {:.3e} px^2, {:.3e} px",
            exact_points.e,
            exact_points.centre_px,
            rk4_points.e,
            rk4_points.centre_px,
            integrated.e,
            integrated.centre_px
        );
        assert!(exact_points.e < integrated.e && exact_points.centre_px < integrated.centre_px);
    }
}

/// An irregular hexagon on the circle's plane (world frame).
fn hexagon() -> Vec<Point3<f64>> {
    let c = Circle::new();
    [
        (0.2, 0.35),
        (1.1, 0.25),
        (2.0, 0.4),
        (3.0, 0.3),
        (4.1, 0.45),
        (5.2, 0.2),
    ]
    .iter()
    .map(|&(t, r)| c.centre + (c.u * f64::cos(t) + c.w * f64::sin(t)) * r)
    .collect()
}

/// Algorithm 2 run by `scheme`: largest error of (area, Xg, Yg, N20, N11, N02) (norm,
/// pixels) and of the centre of gravity alone (px).
fn algorithm2(m: &Motion, scheme: &str, n: usize) -> (f64, f64) {
    let f = m.world.camera.focal_px();
    let (vertices, frames) = (hexagon(), frames(m));
    let feature = PolygonMoments::new(m.world.camera, vertices.len(), PlaneFit::default());
    let mut est = estimator(m, Box::new(feature.clone()), scheme, n);
    est.initialize(0.0, &points_state(&vertices, &frames[0], f), &m.start)
        .unwrap();
    let (mut worst, mut worst_centre) = (0.0f64, 0.0f64);
    for (u, frame) in m.inputs.iter().zip(&frames[1..]) {
        est.predict(u, m.period).unwrap();
        let exact: ImageMoments = feature.moments(&points_state(&vertices, frame, f)).unwrap();
        let got = feature.moments(est.state()).unwrap();
        let d: Vec<f64> = exact
            .to_array()
            .iter()
            .zip(got.to_array())
            .map(|(a, b)| a - b)
            .collect();
        worst = worst.max(d.iter().map(|v| v * v).sum::<f64>().sqrt());
        worst_centre = worst_centre.max(d[1].hypot(d[2]));
    }
    (worst, worst_centre)
}

#[test]
fn algorithm2_moments_converge_at_order_four() {
    let m = motion();
    let substeps = [5, 10, 20, 40];
    let errors: Vec<(f64, f64)> = substeps.iter().map(|&n| algorithm2(&m, "rk4", n)).collect();
    for (k, (n, e)) in substeps.iter().zip(&errors).enumerate() {
        let o = (k > 0).then(|| order(errors[k - 1].0, e.0));
        println!(
            "Algorithm 2, rk4, N = {n:2}: max |moments - moments~| = {:.3e} (px^2), max |g - g~| = {:.3e} px, order {o:?}",
            e.0, e.1
        );
    }
    for k in 2..substeps.len() {
        let o = order(errors[k - 1].0, errors[k].0);
        assert!((o - 4.0).abs() < 0.3, "order {o:.2} at N = {}", substeps[k]);
    }
    let exact = algorithm2(&m, "exact", 1);
    println!(
        "Algorithm 2, exact points: {:.3e} (px^2), centre {:.3e} px",
        exact.0, exact.1
    );
    assert!(exact.0 < 1e-6 && exact.0 < errors[3].0);
}

/// The line `(ρ, θ)` of a horizontal edge on the circle's wall, with the wall's plane
/// propagated by (4.3), through the same blackout: order ~4 against the exact image line.
#[test]
fn planar_line_converges_at_order_four() {
    let m = motion();
    let f = m.world.camera.focal_px();
    let (c, frames) = (Circle::new(), frames(&m));
    let (p0, dir) = (c.centre - c.w * 0.25, c.u);
    let exact = |frame: &Isometry3<f64>, near: f64| {
        let p = frame * p0;
        let plane =
            crate::features_plane::plane_through([p, frame * (p0 + c.u), frame * (p0 + c.w)]);
        let (rho, theta) = image_line(&p, &(frame.rotation * dir), f, near).unwrap();
        [rho, theta, plane.x, plane.y, plane.z]
    };
    let run = |scheme: &str, n: usize| {
        let mut est = estimator(&m, Box::new(PlanarLine::new(m.world.camera)), scheme, n);
        est.initialize(0.0, &exact(&frames[0], 0.0), &m.start)
            .unwrap();
        let (mut rho, mut theta) = (0.0f64, 0.0f64);
        for (u, frame) in m.inputs.iter().zip(&frames[1..]) {
            est.predict(u, m.period).unwrap();
            let s = est.state();
            let e = exact(frame, s[1]);
            rho = rho.max((s[0] - e[0]).abs());
            theta = theta.max((s[1] - e[1]).abs());
        }
        (rho, theta)
    };
    let substeps = [5, 10, 20, 40];
    let errors: Vec<(f64, f64)> = substeps.iter().map(|&n| run("rk4", n)).collect();
    for (k, (n, e)) in substeps.iter().zip(&errors).enumerate() {
        let o = (k > 0).then(|| order(errors[k - 1].0, e.0));
        println!(
            "planar line, rk4, N = {n:2}: max |rho - rho~| = {:.3e} px, max |theta - theta~| = {:.3e} rad, order {o:?}",
            e.0, e.1
        );
    }
    for k in 2..substeps.len() {
        let o = order(errors[k - 1].0, errors[k].0);
        assert!((o - 4.0).abs() < 0.3, "order {o:.2} at N = {}", substeps[k]);
    }
    let exact_run = run("exact", 1);
    println!(
        "planar line, exact: {:.3e} px, {:.3e} rad",
        exact_run.0, exact_run.1
    );
    assert!(exact_run.0 < 1e-9 && exact_run.1 < 1e-12);
}

/// The ellipse with its plane propagated by (4.3) instead of re-identified from points.
#[test]
fn propagated_plane_ellipse_converges_at_order_four() {
    let m = motion();
    let f = m.world.camera.focal_px();
    let (circle, frames) = (Circle::new(), frames(&m));
    let feature = PlanarEllipse::with_propagated_plane(m.world.camera);
    let state_at = |frame: &Isometry3<f64>| {
        let plane = crate::features_plane::plane_through([
            frame * circle.centre,
            frame * (circle.centre + circle.u),
            frame * (circle.centre + circle.w),
        ]);
        let mut s = circle.image(frame, f).e.to_vec();
        s.extend(plane.iter());
        s
    };
    let run = |scheme: &str, n: usize| {
        let mut est = estimator(&m, Box::new(feature.clone()), scheme, n);
        est.initialize(0.0, &state_at(&frames[0]), &m.start)
            .unwrap();
        let mut worst = EllipseError {
            e: 0.0,
            centre_px: 0.0,
        };
        for (u, frame) in m.inputs.iter().zip(&frames[1..]) {
            est.predict(u, m.period).unwrap();
            ellipse_error(
                &circle.image(frame, f),
                &feature.ellipse(est.state()),
                &mut worst,
            );
        }
        worst
    };
    let (a, b, c) = (run("rk4", 10), run("rk4", 20), run("rk4", 40));
    println!(
        "ellipse + propagated plane, rk4: N = 10: {:.3e} px^2 ({:.3e} px), N = 20: {:.3e} px^2, N = 40: {:.3e} px^2, orders {:.2} {:.2}",
        a.e,
        a.centre_px,
        b.e,
        c.e,
        order(a.e, b.e),
        order(b.e, c.e)
    );
    assert!((order(b.e, c.e) - 4.0).abs() < 0.3);
    let exact = run("exact", 1);
    assert!(exact.centre_px < 1e-8, "{exact:?}");
}

/// The per-control-period path of every new feature allocates nothing (the plane fit runs
/// inside every rate evaluation), nor does computing Algorithm 2's moments.
#[test]
fn new_features_allocate_nothing_per_period() {
    let m = motion();
    let f = m.world.camera.focal_px();
    let (circle, frames) = (Circle::new(), frames(&m));
    let contour = circle.contour(POINTS);
    let mut ellipse_state = circle.image(&frames[0], f).e.to_vec();
    ellipse_state.extend(points_state(&contour, &frames[0], f));
    let hexagon_state = points_state(&hexagon(), &frames[0], f);
    let camera_points: Vec<f64> = contour
        .iter()
        .flat_map(|p| (frames[0] * p).coords.iter().copied().collect::<Vec<_>>())
        .collect();
    let camera = m.world.camera;
    type Make = Box<dyn Fn() -> Box<dyn Feature>>;
    let cases: Vec<(Make, Vec<f64>)> = vec![
        (
            Box::new(move || {
                Box::new(PlanarEllipse::with_points(
                    camera,
                    POINTS,
                    PlaneFit::default(),
                ))
            }),
            ellipse_state,
        ),
        (
            Box::new(move || Box::new(PolygonMoments::new(camera, 6, PlaneFit::default()))),
            hexagon_state.clone(),
        ),
        (
            Box::new(|| Box::new(CameraPoints::new(POINTS))),
            camera_points,
        ),
    ];
    for (make, start) in &cases {
        for scheme in ["rk4", "exact"] {
            let name = make().name();
            let mut est = estimator(&m, make(), scheme, 10);
            est.initialize(0.0, start, &m.start).unwrap();
            let (count, result) = count_allocations(|| {
                for u in &m.inputs {
                    est.predict(u, m.period)?;
                }
                Ok::<(), vislink::CoreError>(())
            });
            result.unwrap();
            assert_eq!(count, 0, "{name} with {scheme} allocated {count} times");
        }
    }
    let feature = PolygonMoments::new(m.world.camera, 6, PlaneFit::default());
    let (count, result) = count_allocations(|| {
        feature
            .moments(&hexagon_state)
            .and_then(|_| feature.moments_interaction(&hexagon_state))
    });
    result.unwrap();
    assert_eq!(count, 0, "moments allocated {count} times");
}
