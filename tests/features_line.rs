//! Image lines `(ρ, θ)` with the plane that holds the 3D line: the derived interaction
//! matrix and the exact displacement against the exact image of a moved 3D line.

use crate::features_plane::plane_through;
use crate::support::{self, assert_close, matrix_exponential_motion, moved_point, unit_motion};
use nalgebra::{Isometry3, Point3, Vector3};
use proptest::prelude::*;
use vislink::features::image_line;
use vislink::{Camera, Feature, PlanarLine, Plane, RigidFeature, Twist};

const F: f64 = 800.0;
const STEP: f64 = 1e-4;

/// A 3D line (point, unit direction) and a second direction spanning, with it, a plane that
/// does not come near the optical centre.
fn line3() -> impl Strategy<Value = (Point3<f64>, Vector3<f64>, Vector3<f64>)> {
    (
        (-250.0..250.0f64, -200.0..200.0f64, 1.0..8.0f64),
        proptest::array::uniform3(-1.0..1.0f64),
        proptest::array::uniform3(-1.0..1.0f64),
    )
        .prop_filter_map("degenerate line or plane", |((x, y, z), u, r)| {
            let p = Point3::new(x * z / F, y * z / F, z);
            let (u, r) = (Vector3::from(u), Vector3::from(r));
            if u.norm() < 0.2 || r.norm() < 0.2 {
                return None;
            }
            let u = u.normalize();
            let r = (r - u * u.dot(&r)).try_normalize(1e-3)?;
            let n = u.cross(&r);
            // The plane n·q = n·p stays 0.3 m at least away from the centre; the image line
            // is well defined (the line is not nearly through the centre).
            let m = p.coords.cross(&u);
            (n.dot(&p.coords).abs() > 0.3 && m.x.hypot(m.y) > 0.2 * m.norm() && m.norm() > 0.2)
                .then_some((p, u, r))
        })
}

fn state_of(p: &Point3<f64>, u: &Vector3<f64>, r: &Vector3<f64>, near: f64) -> Vec<f64> {
    let plane = Plane::from_vector(&plane_through([*p, p + u, p + r]));
    let (rho, theta) = image_line(p, u, F, near).unwrap();
    vec![rho, theta, plane.a, plane.b, plane.c]
}

fn moved(
    p: &Point3<f64>,
    u: &Vector3<f64>,
    r: &Vector3<f64>,
    twist: &Twist,
    tau: f64,
    near: f64,
) -> Vec<f64> {
    moved_by(p, u, r, &matrix_exponential_motion(twist, tau), near)
}

/// The line's state seen after the camera moved by `motion`.
fn moved_by(
    p: &Point3<f64>,
    u: &Vector3<f64>,
    r: &Vector3<f64>,
    motion: &Isometry3<f64>,
    near: f64,
) -> Vec<f64> {
    let at = |x: Point3<f64>| motion.inverse_transform_point(&x);
    let q = at(*p);
    let (qu, qr) = (at(p + u) - q, at(p + r) - q);
    state_of(&q, &qu, &qr, near)
}

proptest! {
    #![proptest_config(support::config(1000))]

    /// Every column of the line's interaction matrix (ρ, θ rows and the plane rows) equals
    /// central differences of the exact image of the moved 3D line and plane.
    #[test]
    fn line_interaction_matches_exact_motion((p, u, r) in line3(), near in -3.0..3.0f64) {
        let line = PlanarLine::new(Camera::new(F).unwrap());
        let state = state_of(&p, &u, &r, near);
        // The public constructor agrees with the geometry.
        let built = line.state(&p, &u, &Plane::new(state[2], state[3], state[4]), near).unwrap();
        assert_close("state", &built, &state, 1e-12, 1.0);
        let mut l = [0.0; 30];
        line.interaction(&state, &mut l).unwrap();
        let mut exact = [0.0; 30];
        for j in 0..6 {
            let (a, b) = (
                moved_by(&p, &u, &r, &unit_motion(j, STEP), state[1]),
                moved_by(&p, &u, &r, &unit_motion(j, -STEP), state[1]),
            );
            for i in 0..5 {
                exact[6 * i + j] = (a[i] - b[i]) / (2.0 * STEP);
            }
        }
        // Row by row (each row has one unit): rho (px), theta (rad), then the plane.
        assert_close("L_rho", &l[..6], &exact[..6], 1e-6, 1e-6);
        assert_close("L_theta", &l[6..12], &exact[6..12], 1e-6, 1e-6);
        assert_close("plane rows", &l[12..], &exact[12..], 1e-6, 1e-6);
    }

    /// `displace` moves the line exactly (finite motions) and keeps θ continuous.
    fn line_displace_is_exact_cases((p, u, r) in line3(), twist in support::twist(), tau in 0.0..0.3f64) {
        let line = PlanarLine::new(Camera::new(F).unwrap());
        let mut state = state_of(&p, &u, &r, 0.0);
        let q = moved_point(&p, &twist, tau);
        prop_assume!(q.z > 0.2);
        let expected = moved(&p, &u, &r, &twist, tau, state[1]);
        let m = q.coords.cross(&(moved_point(&(p + u), &twist, tau) - q));
        prop_assume!(m.x.hypot(m.y) > 0.2 * m.norm());
        support::twist_case(&twist);
        line.displace(&mut state, &matrix_exponential_motion(&twist, tau)).unwrap();
        assert_close("displaced line", &state[..2], &expected[..2], 1e-9, 1.0);
        assert_close("displaced plane", &state[2..], &expected[2..], 1e-9, 1e-3);
    }
}

#[test]
fn line_displace_is_exact() {
    support::counted_twists(
        "features_line::line_displace_is_exact",
        line_displace_is_exact_cases,
    );
}

/// Lines through the optical centre, planes that do not hold the line and non-finite states
/// are refused with typed errors.
#[test]
fn line_refuses_degenerate_input() {
    use vislink::features::FeatureError;
    let line = PlanarLine::new(Camera::new(F).unwrap());
    let p = Point3::new(0.2, 0.1, 2.0);
    // Through the optical centre: its image is a point.
    assert!(matches!(
        image_line(&p, &p.coords, F, 0.0),
        Err(FeatureError::Degenerate { .. })
    ));
    // The plane z = 4 does not hold a line at z = 2.
    let err = line
        .state(&p, &Vector3::x(), &Plane::new(0.0, 0.0, 0.25), 0.0)
        .unwrap_err();
    assert!(err.to_string().contains("does not hold"), "{err}");
    // A plane parallel to the interpretation plane gives no 3D line.
    let err = line.check_state(&[0.0, 0.0, 1.0, 0.0, 0.0]).unwrap_err();
    println!("{err}");
    assert!(matches!(err, vislink::CoreError::InvalidParameter { .. }));
    assert!(matches!(
        line.check_state(&[f64::NAN, 0.0, 0.0, 0.0, 0.5]),
        Err(vislink::CoreError::NonFinite { index: 0, .. })
    ));
}
