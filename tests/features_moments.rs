//! Image moments (math §6): exact polygon moments against hand integration, sign
//! handling, and every moment rate against central differences of the exact moments of the
//! polygon of projected, exactly moved 3D vertices.

use crate::features_plane::{plane_frame, plane_through};
use crate::support::{self, assert_close};
use nalgebra::Point3;
use proptest::prelude::*;
use vislink::features::moments::{
    area_interaction, centroid_interaction, moment_interaction, moment_interaction_px,
};
use vislink::{Camera, ImageMoments, Plane, PlaneFit, Polygon, PolygonMoments};

const F: f64 = 800.0;
/// Small enough that the truncation error of central differences (~1e-8 relative) is far
/// below the tolerance; rounding stays ~1e-10.
const STEP: f64 = 1e-5;

fn factorial(n: usize) -> f64 {
    (1..=n).map(|k| k as f64).product()
}

fn binomial(n: usize, k: usize) -> f64 {
    factorial(n) / (factorial(k) * factorial(n - k))
}

/// ∬ over [x0, x1] × [y0, y1] of x^i y^j, integrated by hand.
fn rectangle_moment(x0: f64, x1: f64, y0: f64, y1: f64, i: usize, j: usize) -> f64 {
    let p =
        |a: f64, b: f64, k: usize| (b.powi(k as i32 + 1) - a.powi(k as i32 + 1)) / (k + 1) as f64;
    p(x0, x1, i) * p(y0, y1, j)
}

/// ∬ over the triangle (x0, y0), (x0 + a, y0), (x0, y0 + b) of x^i y^j: expand
/// (x0 + s)^i (y0 + t)^j and integrate s^p t^q over the right triangle, which is
/// a^(p+1) b^(q+1) p! q! / (p + q + 2)!.
fn triangle_moment(x0: f64, y0: f64, a: f64, b: f64, i: usize, j: usize) -> f64 {
    let mut sum = 0.0;
    for p in 0..=i {
        for q in 0..=j {
            sum += binomial(i, p)
                * binomial(j, q)
                * x0.powi((i - p) as i32)
                * y0.powi((j - q) as i32)
                * a.powi(p as i32 + 1)
                * b.powi(q as i32 + 1)
                * factorial(p)
                * factorial(q)
                / factorial(p + q + 2);
        }
    }
    sum
}

#[test]
fn polygon_moments_match_hand_integration() {
    let (x0, x1, y0, y1) = (-0.7, 1.9, 0.4, 2.3);
    let rectangle = [x0, y0, x1, y0, x1, y1, x0, y1];
    let triangle = [0.5, -1.0, 0.5 + 2.0, -1.0, 0.5, -1.0 + 1.5];
    // An L-shaped (non-convex) hexagon: [0,3]x[0,1] united with [0,1]x[1,2].
    let l_shape = [0.0, 0.0, 3.0, 0.0, 3.0, 1.0, 1.0, 1.0, 1.0, 2.0, 0.0, 2.0];
    for order in 0..=3 {
        for i in 0..=order {
            let j = order - i;
            let r = Polygon::new(&rectangle).unwrap().moment(i, j);
            assert_close(
                &format!("rectangle m{i}{j}"),
                &[r],
                &[rectangle_moment(x0, x1, y0, y1, i, j)],
                1e-13,
                0.0,
            );
            let t = Polygon::new(&triangle).unwrap().moment(i, j);
            assert_close(
                &format!("triangle m{i}{j}"),
                &[t],
                &[triangle_moment(0.5, -1.0, 2.0, 1.5, i, j)],
                1e-13,
                0.0,
            );
            let l = Polygon::new(&l_shape).unwrap().moment(i, j);
            let expected = rectangle_moment(0.0, 3.0, 0.0, 1.0, i, j)
                + rectangle_moment(0.0, 1.0, 1.0, 2.0, i, j);
            assert_close(&format!("L-shape m{i}{j}"), &[l], &[expected], 1e-13, 0.0);
        }
    }
    // Area, centroid and centred moments of the rectangle.
    let p = Polygon::new(&rectangle).unwrap();
    let (w, h) = (x1 - x0, y1 - y0);
    assert_close("area", &[p.area()], &[w * h], 1e-14, 0.0);
    let (xg, yg) = p.centroid().unwrap();
    assert_close(
        "centroid",
        &[xg, yg],
        &[(x0 + x1) / 2.0, (y0 + y1) / 2.0],
        1e-14,
        0.0,
    );
    assert_close(
        "mu20",
        &[p.centred_moment(2, 0)],
        &[w.powi(3) * h / 12.0],
        1e-12,
        0.0,
    );
    assert_close("mu11", &[p.centred_moment(1, 1)], &[0.0], 1e-12, 1.0);
    assert_close(
        "mu02",
        &[p.centred_moment(0, 2)],
        &[w * h.powi(3) / 12.0],
        1e-12,
        0.0,
    );
    assert_close("mu30", &[p.centred_moment(3, 0)], &[0.0], 1e-12, 1.0);
}

#[test]
fn reversed_vertex_order_negates_moments_and_not_the_features() {
    let ccw = [0.5, -1.0, 2.5, -1.0, 1.8, 0.9, 0.2, 0.3];
    let cw: Vec<f64> = ccw.chunks(2).rev().flatten().copied().collect();
    let (a, b) = (Polygon::new(&ccw).unwrap(), Polygon::new(&cw).unwrap());
    for (i, j) in [
        (0, 0),
        (1, 0),
        (0, 1),
        (2, 0),
        (1, 1),
        (0, 2),
        (2, 1),
        (0, 3),
    ] {
        assert_close(
            &format!("m{i}{j}"),
            &[b.moment(i, j)],
            &[-a.moment(i, j)],
            1e-14,
            0.0,
        );
    }
    assert!(a.area() > 0.0 && b.area() < 0.0);
    let (fa, fb) = (
        ImageMoments::of_polygon(&a).unwrap(),
        ImageMoments::of_polygon(&b).unwrap(),
    );
    assert_close("features", &fb.to_array(), &fa.to_array(), 1e-14, 0.0);
    assert!(fa.area > 0.0);
    let plane = Plane::new(0.1, 0.2, 0.5);
    let (la, lb) = (
        ImageMoments::interaction(&a, &plane).unwrap(),
        ImageMoments::interaction(&b, &plane).unwrap(),
    );
    assert_close(
        "interaction",
        la.as_flattened(),
        lb.as_flattened(),
        1e-13,
        0.0,
    );
    // Degenerate polygons are refused.
    assert!(
        ImageMoments::of_polygon(&Polygon::new(&[0.0, 0.0, 1.0, 1.0, 2.0, 2.0]).unwrap()).is_err()
    );
    assert!(Polygon::new(&[0.0, 1.0, 2.0]).is_err());
}

/// A random star-shaped (hence simple, possibly non-convex) planar polygon of 6 to 8
/// vertices in front of the camera.
fn polygon3() -> impl Strategy<Value = Vec<Point3<f64>>> {
    (
        plane_frame(),
        proptest::collection::vec((0.1..0.5f64, 0.2..1.0f64), 6..9),
    )
        .prop_filter_map("polygon crosses the camera plane", |((c, u, w), radii)| {
            let total: f64 = radii.iter().map(|r| r.1).sum();
            let mut angle = 0.0;
            let points: Vec<Point3<f64>> = radii
                .iter()
                .map(|(r, step)| {
                    angle += step / total * std::f64::consts::TAU;
                    c + (u * angle.cos() + w * angle.sin()) * *r
                })
                .collect();
            points.iter().all(|p| p.z > 0.3).then_some(points)
        })
}

fn state(points: &[Point3<f64>]) -> Vec<f64> {
    points
        .iter()
        .flat_map(|p| [F * p.x / p.z, F * p.y / p.z, p.z])
        .collect()
}

/// The points seen after the camera moved `tau` seconds with the unit twist `j` (its
/// elementary motion, `support::unit_motion`).
fn moved(points: &[Point3<f64>], j: usize, tau: f64) -> Vec<Point3<f64>> {
    let motion = crate::support::unit_motion(j, tau);
    points
        .iter()
        .map(|p| motion.inverse_transform_point(p))
        .collect()
}

/// Normalized and pixel moments of the projected polygon, `i + j <= 4`.
fn all_moments(points: &[Point3<f64>], scale: f64) -> Vec<f64> {
    let s = state(points);
    let p = Polygon::with_layout(&s, 3, scale).unwrap();
    let sign = p.area().signum();
    (0..=2usize)
        .flat_map(|o| (0..=o).map(move |i| (i, o - i)))
        .map(|(i, j)| sign * p.moment(i, j))
        .collect()
}

/// The analytic rows and their central differences, as `rows × 6` matrices.
struct Rows {
    analytic: Vec<[f64; 6]>,
    exact: Vec<[f64; 6]>,
}

impl Rows {
    fn new(analytic: Vec<[f64; 6]>) -> Self {
        let n = analytic.len();
        Rows {
            analytic,
            exact: vec![[0.0; 6]; n],
        }
    }

    /// Column `j` by central differences from the states moved by `±STEP`.
    fn set_column(
        &mut self,
        j: usize,
        moved: &[Vec<Point3<f64>>; 2],
        f: &dyn Fn(&[Point3<f64>]) -> Vec<f64>,
    ) {
        let (plus, minus) = (f(&moved[0]), f(&moved[1]));
        for (k, row) in self.exact.iter_mut().enumerate() {
            row[j] = (plus[k] - minus[k]) / (2.0 * STEP);
        }
    }

    /// Every row compared norm-wise (each row has one unit).
    fn check(&self, what: &str, names: &[String]) {
        for ((a, b), name) in self.analytic.iter().zip(&self.exact).zip(names) {
            assert_close(&format!("{what} {name}"), a, b, 1e-6, 0.0);
        }
    }
}

proptest! {
    #![proptest_config(support::config(1000))]

    /// The rates of m_ij (i + j <= 2), normalized and pixel, equal central differences of the
    /// exact moments of the polygon of the moved, reprojected 3D vertices; so do the closed
    /// forms L_m00, L_xg, L_yg and the rows of Algorithm 2's moment features (plane fitted
    /// from the points).
    #[test]
    fn moment_rates_match_exact_motion(points in polygon3()) {
        let s0 = state(&points);
        let plane = Plane::from_vector(&plane_through([points[0], points[2], points[4]]));
        let normalized = Polygon::with_layout(&s0, 3, 1.0 / F).unwrap();
        let pixel = Polygon::with_layout(&s0, 3, 1.0).unwrap();
        let (sn, sp) = (normalized.area().signum(), pixel.area().signum());
        let mn = |i, j| sn * normalized.moment(i, j);
        let mp = |i, j| sp * pixel.moment(i, j);
        let ij: Vec<(usize, usize)> = (0..=2usize).flat_map(|o| (0..=o).map(move |i| (i, o - i))).collect();
        let names: Vec<String> = ij.iter().map(|(i, j)| format!("m{i}{j}")).collect();
        let feature_names: Vec<String> = ["area", "Xg", "Yg", "N20", "N11", "N02"].map(String::from).to_vec();
        let feature = PolygonMoments::new(Camera::new(F).unwrap(), points.len(), PlaneFit::default());
        let m0 = ImageMoments::of_polygon(&normalized).unwrap();
        let l_centroid = centroid_interaction(&m0, &plane);
        let mut normalized_rows = Rows::new(ij.iter().map(|&(p, q)| moment_interaction(&mn, p, q, &plane)).collect());
        let mut pixel_rows = Rows::new(ij.iter().map(|&(p, q)| moment_interaction_px(&mp, p, q, &plane, F)).collect());
        let mut feature_rows = Rows::new(feature.moments_interaction(&s0).unwrap().to_vec());
        let mut closed_rows = Rows::new(vec![area_interaction(m0.area, m0.xg, m0.yg, &plane), l_centroid[0], l_centroid[1]]);
        for j in 0..6 {
            let m = [STEP, -STEP].map(|h| moved(&points, j, h));
            normalized_rows.set_column(j, &m, &|p| all_moments(p, 1.0 / F));
            pixel_rows.set_column(j, &m, &|p| all_moments(p, 1.0));
            feature_rows.set_column(j, &m, &|p| feature.moments(&state(p)).unwrap().to_array().to_vec());
            closed_rows.set_column(j, &m, &|p| {
                let s = state(p);
                ImageMoments::of_polygon(&Polygon::with_layout(&s, 3, 1.0 / F).unwrap()).unwrap().to_array()[..3].to_vec()
            });
        }
        normalized_rows.check("normalized", &names);
        pixel_rows.check("pixel", &names);
        feature_rows.check("Algorithm 2 features", &feature_names);
        closed_rows.check("closed form", &feature_names[..3]);
    }
}

proptest! {
    #![proptest_config(support::config(300))]

    /// The discrete moments of a point set (math §6.5): every row `L_mij`, `i + j ≤ 3`, equals
    /// the central difference of the exact moments of the points moved rigidly (the matrix
    /// exponential of the twist) and reprojected, for random sets of 1 to 12 visible points
    /// at their own depths and random twists.
    #[test]
    fn point_set_moment_rates_match_exact_motion(
        points in proptest::collection::vec(support::visible_point(), 1..12),
        twist in support::twist(),
    ) {
        use vislink::features::PointSetMoments;
        let set = PointSetMoments::new(Camera::new(F).unwrap(), points.len());
        let state_of = |tau: f64| -> Vec<f64> {
            points
                .iter()
                .flat_map(|p| {
                    let q = support::moved_point(p, &twist, tau);
                    [F * q.x / q.z, F * q.y / q.z, q.z]
                })
                .collect()
        };
        let (now, plus, minus) = (state_of(0.0), state_of(STEP), state_of(-STEP));
        let v = twist.to_array();
        for order in 0..=3usize {
            for i in 0..=order {
                let j = order - i;
                let rate = (set.moment(&plus, i, j).unwrap() - set.moment(&minus, i, j).unwrap())
                    / (2.0 * STEP);
                let row = set.moment_interaction(&now, i, j).unwrap();
                let predicted: f64 = row.iter().zip(&v).map(|(l, v)| l * v).sum();
                assert_close(
                    &format!("m{i}{j} rate"),
                    &[predicted],
                    &[rate],
                    1e-6,
                    1e-3,
                );
            }
        }
        // m00 is the count, and it does not move.
        prop_assert_eq!(set.moment(&now, 0, 0).unwrap(), points.len() as f64);
        prop_assert_eq!(set.moment_interaction(&now, 0, 0).unwrap(), [0.0; 6]);
    }
}

/// A point set's moments refuse an invalid state by name (a point behind the camera).
#[test]
fn point_set_moments_refuse_a_point_behind_the_camera() {
    let set = vislink::features::PointSetMoments::new(Camera::new(F).unwrap(), 2);
    let e = set
        .moment(&[10.0, 0.0, 2.0, 5.0, 5.0, -1.0], 1, 0)
        .unwrap_err()
        .to_string();
    assert!(e.contains("point 2") || e.contains("depth"), "{e}");
}
