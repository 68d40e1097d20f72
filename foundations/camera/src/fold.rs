//! Where a lens distortion stops being one-to-one: the first fold of a map of the plane,
//! radial and tangential terms together (math §14.3).
//!
//! A distortion `f` is one-to-one on the closed disc `D = {r <= R}` when
//!
//! 1. its Jacobian determinant is positive on `D` (a local diffeomorphism that keeps the
//!    orientation), and
//! 2. `f` is injective on the boundary circle `∂D`.
//!
//! This is the boundary-injectivity theorem (Meisters and Olech, "Locally one-to-one mappings
//! and a classical theorem on schlicht functions", Duke Math. J. 30, 1963): by degree theory
//! the number of preimages in `D` of a point `w` off `f(∂D)` is the winding number of the
//! closed curve `f(∂D)` around `w`, each preimage counting `+1` since `det J > 0`; a simple
//! closed curve winds at most once, so no point has two preimages.
//!
//! The check here asks a little more of every circle `r = ρ <= R`, which makes both
//! conditions hold and keeps the inverse well conditioned:
//!
//! - the least singular value of `J` is at least [`MIN_RADIAL_SLOPE`](crate::MIN_RADIAL_SLOPE)
//!   and `det J > 0` (an error `e` in the distorted point is at most `e / σ_min` in the
//!   undistorted one, the floor of the radial slope applied to every direction); for a
//!   purely radial map `σ_min = min(ρ'(r), ρ(r)/r)` and `ρ(r)/r` is the mean of `ρ'` over
//!   `[0, r]`, so this is exactly the radial slope floor;
//! - the image of the circle turns strictly around `f(0)`: the cross product of `f(p) − f(0)`
//!   with the circle's image tangent `J (−y, x)` is positive. A closed curve whose angle about
//!   a point increases strictly and turns once is star-shaped about it, so it is simple (the
//!   boundary is mapped injectively).
//!
//! The conditions are sampled: [`ANGLES`] directions on [`CIRCLES`] circles out to radius 2
//! (63°), then on circles 5 % apart out to the radius asked about, and the first failing circle is located by bisection (to `2⁻⁴⁴` of the scan step). For a polynomial lens
//! such as the plumb bob the Jacobian entries restricted to a circle are trigonometric
//! polynomials of degree at most 6, so by Bernstein's inequality they move by at most
//! `6 π / ANGLES ≈ 3.7 %` of their largest value between two samples: far less than the margin
//! between the floor and a real lens's Jacobian.

use crate::lens::Lens;
use vislink_core::Scalar;

/// Directions sampled on each circle.
pub(crate) const ANGLES: usize = 512;

/// Circles sampled out to the radius checked, before the bisection.
pub(crate) const CIRCLES: usize = 64;

/// Where a distortion first folds: the undistorted normalized point on the first circle
/// whose conditions fail, and that circle's radius.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Fold {
    /// Radius of the first failing circle.
    pub radius: f64,
    /// The failing point on it, normalized `x`.
    pub x: f64,
    /// See `x`.
    pub y: f64,
}

/// The first point of the circle of radius `r` where the conditions of the module fail.
fn failing_point<T: Scalar>(lens: &dyn Lens<T>, r: f64, floor: f64) -> Option<(f64, f64)> {
    let (cx, cy) = lens.distort(T::zero(), T::zero());
    let (cx, cy) = (cx.as_f64(), cy.as_f64());
    (0..ANGLES).find_map(|i| {
        let angle = std::f64::consts::TAU * i as f64 / ANGLES as f64;
        let (x, y) = (r * angle.cos(), r * angle.sin());
        let [[a, b], [c, d]] = lens
            .jacobian(T::of(x), T::of(y))
            .map(|row| row.map(T::as_f64));
        let (xd, yd) = lens.distort(T::of(x), T::of(y));
        let (fx, fy) = (xd.as_f64() - cx, yd.as_f64() - cy);
        // Least singular value of [[a, b], [c, d]]: sqrt((s − sqrt(s² − 4 det²)) / 2) with
        // s the squared Frobenius norm.
        let det = a * d - b * c;
        let s = a * a + b * b + c * c + d * d;
        let least = ((s - (s * s - 4.0 * det * det).max(0.0).sqrt()) / 2.0)
            .max(0.0)
            .sqrt();
        // The image tangent of the circle, J (−y, x), against the radius vector f(p) − f(0).
        let (tx, ty) = (-a * y + b * x, -c * y + d * x);
        let turning = fx * ty - fy * tx;
        let good = det > 0.0 && least >= floor && (r == 0.0 || turning > 0.0);
        (!good || !det.is_finite() || !turning.is_finite()).then_some((x, y))
    })
}

/// The radii of the circles scanned out to `up_to`: [`CIRCLES`] evenly spaced up to
/// `min(up_to, 2)`, then growing by 5 % each (a distortion's features scale with the radius).
fn scanned_radii(up_to: f64) -> impl Iterator<Item = f64> {
    let near = up_to.min(2.0);
    let even = (1..=CIRCLES).map(move |i| near * i as f64 / CIRCLES as f64);
    let far = std::iter::successors(Some(near * 1.05), |r| Some(r * 1.05))
        .take_while(move |&r| r < up_to)
        .chain((up_to > near).then_some(up_to));
    even.chain(far)
}

/// The first fold of `lens` within the disc of radius `up_to` (finite), if any, with the
/// conditioning floor `floor` on the Jacobian's least singular value.
pub(crate) fn first_fold<T: Scalar>(lens: &dyn Lens<T>, up_to: f64, floor: f64) -> Option<Fold> {
    let mut good = 0.0;
    let mut bad = None;
    for r in scanned_radii(up_to) {
        if failing_point(lens, r, floor).is_some() {
            bad = Some(r);
            break;
        }
        good = r;
    }
    let mut bad = bad?;
    for _ in 0..44 {
        let middle = 0.5 * (good + bad);
        if middle <= good || middle >= bad {
            break;
        }
        if failing_point(lens, middle, floor).is_some() {
            bad = middle;
        } else {
            good = middle;
        }
    }
    let (x, y) = failing_point(lens, bad, floor)?;
    Some(Fold { radius: good, x, y })
}

/// The least distorted radius `|f(p) − f(0)|` over the circle of radius `r`: every distorted
/// point nearer than it to `f(0)` is the image of one point of the disc.
pub(crate) fn inner_distorted_radius<T: Scalar>(lens: &dyn Lens<T>, r: f64) -> f64 {
    let (cx, cy) = lens.distort(T::zero(), T::zero());
    (0..ANGLES)
        .map(|i| {
            let angle = std::f64::consts::TAU * i as f64 / ANGLES as f64;
            let (xd, yd) = lens.distort(T::of(r * angle.cos()), T::of(r * angle.sin()));
            (xd - cx).as_f64().hypot((yd - cy).as_f64())
        })
        .fold(f64::INFINITY, f64::min)
}
