//! Ellipses (math §5): the rates (5.2) in the quadric form, the centred-moment form of
//! ViSP, their conversions, the exact displacement through the conic, and the paper's
//! Algorithm 1 feature, all against the exact image of a 3D ellipse under exact rigid motion.

use crate::features_plane::{plane_frame, plane_through};
use crate::support::{self, assert_close, matrix_exponential_motion, unit_motion};
use nalgebra::{Isometry3, Matrix3, Point3, Vector3};
use proptest::prelude::*;
use std::ops::Range;
use vislink::features::{EllipsePlane, EllipseQuadric};
use vislink::{
    Camera, Feature, ImageMoments, PlanarEllipse, Plane, PlaneFit, Polygon, RigidFeature, Twist,
};

const F: f64 = 800.0;
const STEP: f64 = 1e-5;
const POINTS: usize = 5;

/// A 3D ellipse: centre, in-plane unit axes, radii (camera frame, metres).
#[derive(Debug, Clone, Copy)]
pub struct Ellipse3 {
    pub centre: Point3<f64>,
    pub u: Vector3<f64>,
    pub w: Vector3<f64>,
    pub r1: f64,
    pub r2: f64,
}

impl Ellipse3 {
    /// The same ellipse seen after the camera moved `tau` seconds with `twist`.
    pub fn moved(&self, twist: &Twist, tau: f64) -> Ellipse3 {
        self.moved_by(&matrix_exponential_motion(twist, tau))
    }

    /// The same ellipse seen after the camera moved by `motion`.
    pub fn moved_by(&self, motion: &Isometry3<f64>) -> Ellipse3 {
        let at = |p: Point3<f64>| motion.inverse_transform_point(&p);
        let c = at(self.centre);
        Ellipse3 {
            centre: c,
            u: at(self.centre + self.u) - c,
            w: at(self.centre + self.w) - c,
            ..*self
        }
    }

    /// The point at parameter `t`.
    pub fn point(&self, t: f64) -> Point3<f64> {
        self.centre + self.u * (self.r1 * t.cos()) + self.w * (self.r2 * t.sin())
    }

    /// The exact image conic `Q = G⁻ᵀ diag(1/r1², 1/r2², −1) G⁻¹`, `G = K [u, w, c]`
    /// (math §5.2), normalized to `Q11 = 1`, as `E`.
    pub fn image(&self) -> [f64; 5] {
        let k = Matrix3::from_diagonal(&Vector3::new(F, F, 1.0));
        let g = k * Matrix3::from_columns(&[self.u, self.w, self.centre.coords]);
        let gi = g.try_inverse().unwrap();
        let d = Matrix3::from_diagonal(&Vector3::new(
            1.0 / (self.r1 * self.r1),
            1.0 / (self.r2 * self.r2),
            -1.0,
        ));
        let q = gi.transpose() * d * gi;
        EllipseQuadric::from_matrix(&q).unwrap().e
    }

    /// The plane holding the ellipse.
    pub fn plane(&self) -> Plane {
        Plane::from_vector(&plane_through([
            self.centre,
            self.centre + self.u,
            self.centre + self.w,
        ]))
    }

    /// The Algorithm 1 state: `E` then `POINTS` contour points with depth.
    pub fn state(&self, count: usize) -> Vec<f64> {
        let mut s = self.image().to_vec();
        for k in 0..count {
            let p = self.point(0.3 + k as f64 * std::f64::consts::TAU / count as f64);
            s.extend([F * p.x / p.z, F * p.y / p.z, p.z]);
        }
        s
    }
}

/// A random 3D ellipse entirely in front of the camera (0.3 m at least).
pub fn ellipse3() -> impl Strategy<Value = Ellipse3> {
    (plane_frame(), 0.05..0.6f64, 0.05..0.6f64).prop_filter_map(
        "ellipse crosses the camera plane",
        |((centre, u, w), r1, r2)| {
            let e = Ellipse3 {
                centre,
                u,
                w,
                r1,
                r2,
            };
            let reach = (r1 * u.z).hypot(r2 * w.z);
            (centre.z - reach > 0.3).then_some(e)
        },
    )
}

/// Central differences with a small step: the conic's coefficients of a small, off-centre
/// image ellipse vary fast (E5 ~ 1e4 px²), so the step 1e-4 leaves a truncation error of
/// ~1e-6; 1e-5 leaves ~1e-8, and rounding stays ~1e-10 (relative).
fn fd(f: impl Fn(f64) -> Vec<f64>) -> Vec<f64> {
    let (p, m) = (f(STEP), f(-STEP));
    p.iter()
        .zip(&m)
        .map(|(a, b)| (a - b) / (2.0 * STEP))
        .collect()
}

/// The sizes `(ℓ², ℓ², ℓ, ℓ, 1)` of the monomials `Y², XY, X, 2Y, 1` that multiply `E1..E5`
/// in the conic equation `X² + E1 Y² + E2 X Y + E3 X + 2 E4 Y + E5 = 0`, `ℓ` the largest
/// pixel coordinate on the image of `e`: an error `δ` in `E_i` moves the equation by about
/// `δ w_i` px² on the ellipse. This is each coefficient's sensitivity (E1, E2 have no unit,
/// E3, E4 are pixels, E5 px²).
fn monomial_sizes(e: &Ellipse3) -> [f64; 5] {
    let l = (0..32)
        .map(|k| e.point(k as f64 * std::f64::consts::TAU / 32.0))
        .fold(1.0f64, |m, p| {
            m.max((F * p.x / p.z).abs()).max((F * p.y / p.z).abs())
        });
    [l * l, l * l, l, l, 1.0]
}

/// Compares conic coefficients `E1..E5` (values, rates, or a column of `L_E`) coefficient by
/// coefficient, each with its own tolerance: `|got_i − want_i| ≤ rel (|want_i| + s / w_i)`,
/// `w` the monomial sizes ([`monomial_sizes`]) and `s = max_j |want_j| w_j` the largest term
/// `want` puts in the conic equation. So E1 is judged on the scale of E1 (what its error
/// does to the conic), not on the scale of E5 (~1e4 px² and more).
fn assert_conic_close(what: &str, got: &[f64], want: &[f64], w: &[f64; 5], rel: f64) {
    assert_eq!((got.len(), want.len()), (5, 5), "{what}: lengths");
    let s = want
        .iter()
        .zip(w)
        .fold(0.0f64, |m, (v, w)| m.max(v.abs() * w));
    for i in 0..5 {
        let allowed = rel * (want[i].abs() + s / w[i]);
        let error = (got[i] - want[i]).abs();
        assert!(
            error <= allowed,
            "{what}: E{} {} vs {} (difference {error:e}, allowed {allowed:e})",
            i + 1,
            got[i],
            want[i]
        );
    }
}

/// Compares interaction matrices (`rows × 6`, row-major) group of rows by group of rows,
/// each group with its own tolerance: `|got_ij − want_ij| ≤ rel (|want_ij| + s_g)`, `s_g`
/// the largest `|want|` in the rows of group `g` (rows of one unit and one sensitivity:
/// a point's `X`, its `z`; the centre `xc, yc`; the moments `n20, n11, n02`). A group is
/// not judged on the scale of a larger one.
fn assert_rows_close(what: &str, got: &[f64], want: &[f64], groups: &[Range<usize>], rel: f64) {
    assert_eq!(got.len(), want.len(), "{what}: lengths");
    for group in groups {
        let rows = 6 * group.start..6 * group.end;
        let scale = want[rows.clone()]
            .iter()
            .fold(0.0f64, |m, v| m.max(v.abs()));
        for k in rows {
            let allowed = rel * (want[k].abs() + scale);
            let error = (got[k] - want[k]).abs();
            assert!(
                error <= allowed,
                "{what}: row {}, column {}: {} vs {} (difference {error:e}, allowed {allowed:e})",
                k / 6,
                k % 6,
                got[k],
                want[k]
            );
        }
    }
}

/// One group per row, for `rows` rows.
fn each_row(rows: usize) -> Vec<Range<usize>> {
    (0..rows).map(|r| r..r + 1).collect()
}

/// Per-coefficient tolerance of the rates and interaction rows (relative to each
/// coefficient's own scale, see [`assert_conic_close`] and [`assert_rows_close`]).
const REL: f64 = 1e-6;

proptest! {
    #![proptest_config(support::config(1000))]

    /// The rate (5.2) of the quadric form equals central differences of the exact image
    /// conic of the moved 3D ellipse.
    fn quadric_rate_matches_exact_conic_cases(e in ellipse3(), twist in support::twist()) {
        support::twist_case(&twist);
        let ellipse = EllipseQuadric::new(e.image());
        let rate = ellipse.rate(&e.plane(), F, &twist);
        let exact = fd(|tau| e.moved(&twist, tau).image().to_vec());
        assert_close("E rate", &rate, &exact, 1e-6, 1e-9);
        // Each coefficient on its own scale (the norm-wise check above is E5's).
        assert_conic_close("E rate", &rate, &exact, &monomial_sizes(&e), REL);
    }

    /// Algorithm 1's full interaction matrix (ellipse rows with the plane fitted from the
    /// points, and the points rows) equals the exact motion of the ellipse and its points,
    /// column by column.
    #[test]
    fn algorithm1_interaction_matches_exact_motion(e in ellipse3()) {
        let feature = PlanarEllipse::with_points(Camera::new(F).unwrap(), POINTS, PlaneFit::default());
        let state = e.state(POINTS);
        let mut l = vec![0.0; 6 * feature.dim()];
        feature.interaction(&state, &mut l).unwrap();
        let w = monomial_sizes(&e);
        let mut exact_l = vec![0.0; l.len()];
        for j in 0..6 {
            let exact = fd(|tau| e.moved_by(&unit_motion(j, tau)).state(POINTS));
            let column: Vec<f64> = (0..feature.dim()).map(|r| l[6 * r + j]).collect();
            assert_close(&format!("L_E column {j}"), &column[..5], &exact[..5], 1e-6, 1e-9);
            assert_close(&format!("points column {j}"), &column[5..], &exact[5..], 1e-6, 1e-9);
            assert_conic_close(&format!("L_E column {j}"), &column[..5], &exact[..5], &w, REL);
            for (r, v) in exact.iter().enumerate() {
                exact_l[6 * r + j] = *v;
            }
        }
        // Each point row on its own scale (z in metres, not judged against pixels).
        assert_rows_close("points rows", &l[30..], &exact_l[30..], &each_row(3 * POINTS), REL);
    }

    /// The variant with the plane propagated by (4.3): its interaction matrix too.
    #[test]
    fn propagated_plane_interaction_matches_exact_motion(e in ellipse3()) {
        let feature = PlanarEllipse::with_propagated_plane(Camera::new(F).unwrap());
        let state_of = |e: &Ellipse3| {
            let p = e.plane();
            let mut s = e.image().to_vec();
            s.extend([p.a, p.b, p.c]);
            s
        };
        let mut l = vec![0.0; 48];
        feature.interaction(&state_of(&e), &mut l).unwrap();
        let w = monomial_sizes(&e);
        let mut exact_l = vec![0.0; 48];
        for j in 0..6 {
            let exact = fd(|tau| state_of(&e.moved_by(&unit_motion(j, tau))));
            let column: Vec<f64> = (0..8).map(|r| l[6 * r + j]).collect();
            assert_close(&format!("L_E column {j}"), &column[..5], &exact[..5], 1e-6, 1e-9);
            assert_close(&format!("plane column {j}"), &column[5..], &exact[5..], 1e-6, 1e-9);
            assert_conic_close(&format!("L_E column {j}"), &column[..5], &exact[..5], &w, REL);
            for (r, v) in exact.iter().enumerate() {
                exact_l[6 * r + j] = *v;
            }
        }
        assert_rows_close("plane rows", &l[30..], &exact_l[30..], &each_row(3), REL);
    }

    /// ViSP's form: the interaction matrix of (xc, yc, n20, n11, n02) (normalized) equals
    /// central differences of the exact conic converted to that form; the conversion is
    /// invertible.
    #[test]
    fn centred_form_interaction_matches_exact_conic(e in ellipse3()) {
        let centred = |e: &Ellipse3| {
            EllipseQuadric::new(e.image()).to_centred().unwrap().rescaled(1.0 / F)
        };
        let here = centred(&e);
        let back = here.rescaled(F).to_quadric().unwrap();
        assert_close("E -> centred -> E", &back.e, &e.image(), 1e-9, 1e-9);
        let l = here.interaction(&e.plane());
        let mut exact_l = [0.0; 30];
        for j in 0..6 {
            let exact = fd(|tau| centred(&e.moved_by(&unit_motion(j, tau))).to_array().to_vec());
            let column: Vec<f64> = l.iter().map(|row| row[j]).collect();
            assert_close(&format!("centred column {j}"), &column, &exact, 1e-6, 1e-9);
            for (r, v) in exact.iter().enumerate() {
                exact_l[6 * r + j] = *v;
            }
        }
        // The moments' rows (n20, n11, n02 ~ 1e-3) on their own scale, not the centre's: n11's
        // rounding is relative to the moment matrix (its largest entry), hence the groups.
        assert_rows_close("centred rows", l.as_flattened(), &exact_l, &[0..2, 2..5], 2.0 * REL);
    }

    /// `displace` is exact: the ellipse moved through its conic (homography of the plane
    /// fitted from the points) equals the image of the moved 3D ellipse, for finite motions.
    fn displace_moves_the_ellipse_exactly_cases(e in ellipse3(), twist in support::twist(), tau in 0.0..0.5f64) {
        let moved = e.moved(&twist, tau);
        prop_assume!(moved.centre.z - moved.r1.max(moved.r2) > 0.3);
        support::twist_case(&twist);
        let feature = PlanarEllipse::with_points(Camera::new(F).unwrap(), POINTS, PlaneFit::default());
        let mut state = e.state(POINTS);
        let motion = matrix_exponential_motion(&twist, tau);
        feature.displace(&mut state, &motion).unwrap();
        assert_close("displaced E", &state[..5], &moved.image(), 1e-9, 1e-9);
        assert_conic_close("displaced E", &state[..5], &moved.image(), &monomial_sizes(&moved), 1e-11);
    }
}

#[test]
fn quadric_rate_matches_exact_conic() {
    support::counted_twists(
        "features_ellipse::quadric_rate_matches_exact_conic",
        quadric_rate_matches_exact_conic_cases,
    );
}

#[test]
fn displace_moves_the_ellipse_exactly() {
    support::counted_twists(
        "features_ellipse::displace_moves_the_ellipse_exactly",
        displace_moves_the_ellipse_exactly_cases,
    );
}

/// The centred form agrees with the moments of a dense polygon inscribed in the image
/// ellipse (an independent computation of the same region), and the conic through points of
/// the image ellipse is that ellipse.
#[test]
fn centred_form_matches_dense_polygon_moments() {
    let e = Ellipse3 {
        centre: Point3::new(0.3, -0.2, 3.0),
        u: Vector3::new(1.0, 0.2, 0.3).normalize(),
        w: Vector3::new(-0.2, 1.0, 0.1).normalize(),
        r1: 0.5,
        r2: 0.3,
    };
    let w = e.u.cross(&e.w).cross(&e.u).normalize();
    let e = Ellipse3 { w, ..e };
    let centred = EllipseQuadric::new(e.image()).to_centred().unwrap();
    // The image of the ellipse, sampled densely (as pixels).
    let n = 20000;
    let xy: Vec<f64> = (0..n)
        .flat_map(|k| {
            let p = e.point(k as f64 * std::f64::consts::TAU / n as f64);
            [F * p.x / p.z, F * p.y / p.z]
        })
        .collect();
    let m = ImageMoments::of_polygon(&Polygon::new(&xy).unwrap()).unwrap();
    println!("centred form {centred:?}\ndense polygon {m:?}");
    assert_close(
        "centre and moments",
        &centred.to_array(),
        &[m.xg, m.yg, m.n20, m.n11, m.n02],
        1e-6,
        1.0,
    );
    assert!((centred.area() - m.area).abs() < 1e-6 * m.area);
    // A conic through 7 points of the image.
    let pts: Vec<(f64, f64)> = (0..7)
        .map(|k| (xy[2 * 2857 * k], xy[2 * 2857 * k + 1]))
        .collect();
    let (fit, condition) = EllipseQuadric::through_points(pts.into_iter(), F, 1e10).unwrap();
    println!("conic fit through 7 points: condition {condition:.3e}");
    assert_close("conic through points", &fit.e, &e.image(), 1e-8, 1e-9);
    // The plane source is visible to the user.
    let feature = PlanarEllipse::with_points(Camera::new(F).unwrap(), 4, PlaneFit::default());
    assert!(matches!(
        feature.plane_source(),
        EllipsePlane::FromPoints { count: 4, .. }
    ));
    // A state whose points are collinear is refused, naming the condition number.
    let mut state = e.state(4);
    for k in 0..4 {
        state[5 + 3 * k] = 10.0 * k as f64;
        state[5 + 3 * k + 1] = 5.0 * k as f64;
    }
    let err = feature.check_state(&state).unwrap_err();
    println!("{err}");
    assert!(matches!(err, vislink::CoreError::IllConditioned { .. }));
}

/// Conics that are not real ellipses, and states with points behind the camera, are refused.
#[test]
fn ellipse_refuses_bad_input() {
    use vislink::features::FeatureError;
    // X² − Y² + ... is a hyperbola; X² + Y² + 1 = 0 is imaginary.
    for e in [[-1.0, 0.0, 0.0, 0.0, -1.0], [1.0, 0.0, 0.0, 0.0, 1.0]] {
        assert!(matches!(
            EllipseQuadric::new(e).to_centred(),
            Err(FeatureError::NotAnEllipse { .. })
        ));
    }
    assert!(
        EllipseQuadric::from_matrix(&Matrix3::from_diagonal(&Vector3::new(0.0, 1.0, -1.0)))
            .is_err()
    );
    let feature = PlanarEllipse::with_points(Camera::new(F).unwrap(), 3, PlaneFit::default());
    let mut state = vec![1.0, 0.0, 0.0, 0.0, -100.0];
    state.extend([-50.0, -20.0, 2.0, 60.0, -30.0, 2.5, 0.0, 70.0, 3.0]);
    feature.check_state(&state).unwrap();
    state[10] = -2.5;
    assert!(matches!(
        feature.check_state(&state),
        Err(vislink::CoreError::NonPositiveDepth { index: 1, .. })
    ));
    state[10] = 2.5;
    state[4] = 100.0;
    assert!(matches!(
        feature.check_state(&state),
        Err(vislink::CoreError::InvalidParameter { .. })
    ));
    // Too few points for the plane.
    let two = PlanarEllipse::with_points(Camera::new(F).unwrap(), 2, PlaneFit::default());
    let err = two
        .check_state(&[
            1.0, 0.0, 0.0, 0.0, -100.0, -50.0, -20.0, 2.0, 60.0, -30.0, 2.5,
        ])
        .unwrap_err();
    assert!(
        matches!(err, vislink::CoreError::IllConditioned { .. }),
        "{err}"
    );
}
