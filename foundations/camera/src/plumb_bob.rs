//! The plumb-bob (radial-tangential) lens of OpenCV and ROS (math §14.2).

use crate::CameraError;
use crate::error::RegionLimit;
use crate::fold::{first_fold, inner_distorted_radius};
use crate::lens::{
    InvertibleRegion, Lens, MAX_CHECKED_RADIUS, MIN_RADIAL_SLOPE, first_positive_root,
};
use vislink_core::Scalar;

/// The plumb-bob lens of OpenCV and ROS, coefficients `k1 k2 p1 p2 k3` in that order (math
/// §14.2):
///
/// ```text
/// r² = x² + y²,   a = 1 + k1 r² + k2 r⁴ + k3 r⁶
/// xd = x a + 2 p1 x y + p2 (r² + 2 x²)
/// yd = y a + p1 (r² + 2 y²) + 2 p2 x y
/// ```
///
/// Its invertible region is the disc where the whole map, tangential terms included, is
/// one-to-one and well conditioned (math §14.3): up to the first radius where the radial
/// slope `ρ'(r) = 1 + 3 k1 r² + 5 k2 r⁴ + 7 k3 r⁶` of `ρ(r) = r a(r)` falls below
/// [`MIN_RADIAL_SLOPE`](crate::MIN_RADIAL_SLOPE) (found exactly, as a polynomial root), and,
/// when `p1` or `p2` is not zero, up to the first circle where the Jacobian's least singular
/// value falls below that floor or the circle's image stops turning around the centre
/// (sampled, then bisected: a tangential fold, [`RegionLimit::Fold`](crate::RegionLimit::Fold),
/// which names where). Both conditions together make the map one-to-one on the disc (the
/// boundary-injectivity theorem). No lens is trusted beyond
/// [`MAX_CHECKED_RADIUS`](crate::MAX_CHECKED_RADIUS) once it has tangential terms. The inverse
/// is the default Newton iteration ([`newton_undistort`](crate::newton_undistort)).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlumbBob<T: Scalar = f64> {
    k1: T,
    k2: T,
    p1: T,
    p2: T,
    k3: T,
    region: InvertibleRegion<T>,
}

impl<T: Scalar> PlumbBob<T> {
    /// The lens of coefficients `k1 k2 p1 p2 k3` (the order of OpenCV's and ROS's `D`).
    ///
    /// # Errors
    /// [`CameraError::InvalidParameter`] if a coefficient is not finite.
    pub fn new(k1: T, k2: T, p1: T, p2: T, k3: T) -> Result<Self, CameraError> {
        for (what, value) in [
            ("plumb_bob k1", k1),
            ("plumb_bob k2", k2),
            ("plumb_bob p1", p1),
            ("plumb_bob p2", p2),
            ("plumb_bob k3", k3),
        ] {
            CameraError::check_finite(what, value.as_f64())?;
        }
        let (wk1, wk2, wk3) = (k1.as_f64(), k2.as_f64(), k3.as_f64());
        // ρ'(r) − floor as a polynomial in s = r².
        let slope = [1.0 - MIN_RADIAL_SLOPE, 3.0 * wk1, 5.0 * wk2, 7.0 * wk3];
        let radial = match cauchy_bound(&slope).and_then(|hi| first_positive_root(&slope, hi)) {
            None => InvertibleRegion::unbounded(),
            Some(s) => {
                let radius = s.sqrt();
                InvertibleRegion {
                    radius: T::of(radius),
                    distorted_radius: T::of(radius * (1.0 + s * (wk1 + s * (wk2 + s * wk3)))),
                    limit: RegionLimit::Monotonicity,
                }
            }
        };
        let mut lens = PlumbBob {
            k1,
            k2,
            p1,
            p2,
            k3,
            region: radial,
        };
        if p1 != T::zero() || p2 != T::zero() {
            lens.region = lens.tangential_region();
        }
        Ok(lens)
    }

    /// The region once the tangential terms are counted: the radial region, cut at the first
    /// fold of the whole map (math §14.3), and at [`MAX_CHECKED_RADIUS`] if the radial region
    /// is unbounded.
    fn tangential_region(&self) -> InvertibleRegion<T> {
        let radial = self.region;
        let up_to = radial.radius.as_f64().min(MAX_CHECKED_RADIUS);
        match first_fold(self as &dyn Lens<T>, up_to, MIN_RADIAL_SLOPE) {
            Some(fold) => InvertibleRegion {
                radius: T::of(fold.radius),
                distorted_radius: T::of(inner_distorted_radius(self as &dyn Lens<T>, fold.radius)),
                limit: RegionLimit::Fold {
                    x: fold.x,
                    y: fold.y,
                },
            },
            None => InvertibleRegion {
                radius: T::of(up_to),
                distorted_radius: T::of(inner_distorted_radius(self as &dyn Lens<T>, up_to)),
                limit: match radial.limit {
                    RegionLimit::Unbounded => RegionLimit::CheckedRadius,
                    limit => limit,
                },
            },
        }
    }

    /// The coefficients `[k1, k2, p1, p2, k3]`.
    pub fn coefficients(&self) -> [T; 5] {
        [self.k1, self.k2, self.p1, self.p2, self.k3]
    }
}

/// A bound on the magnitude of every root of `Σ c_i s^i` (Cauchy's: `1 + max |c_i / c_n|`),
/// or `None` for a constant.
pub(crate) fn cauchy_bound(coefficients: &[f64]) -> Option<f64> {
    let n = coefficients.iter().rposition(|&c| c != 0.0)?;
    if n == 0 {
        return None;
    }
    let lead = coefficients[n].abs();
    Some(
        1.0 + coefficients[..n]
            .iter()
            .map(|c| c.abs() / lead)
            .fold(0.0, f64::max),
    )
}

impl<T: Scalar> Lens<T> for PlumbBob<T> {
    fn name(&self) -> &'static str {
        "plumb_bob"
    }

    /// `xd = x a + 2 p1 x y + p2 (r² + 2 x²)`, `yd = y a + p1 (r² + 2 y²) + 2 p2 x y`, with
    /// `a = 1 + k1 r² + k2 r⁴ + k3 r⁶` (math §14.2).
    fn distort(&self, x: T, y: T) -> (T, T) {
        let two = T::of(2.0);
        let r2 = x * x + y * y;
        let a = T::one() + r2 * (self.k1 + r2 * (self.k2 + r2 * self.k3));
        (
            x * a + two * self.p1 * x * y + self.p2 * (r2 + two * x * x),
            y * a + self.p1 * (r2 + two * y * y) + two * self.p2 * x * y,
        )
    }

    /// With `b = da/d(r²) = k1 + 2 k2 r² + 3 k3 r⁴`:
    /// `∂xd/∂x = a + 2 b x² + 2 p1 y + 6 p2 x`, `∂xd/∂y = ∂yd/∂x = 2 b x y + 2 p1 x + 2 p2 y`,
    /// `∂yd/∂y = a + 2 b y² + 6 p1 y + 2 p2 x`.
    fn jacobian(&self, x: T, y: T) -> [[T; 2]; 2] {
        let two = T::of(2.0);
        let six = T::of(6.0);
        let r2 = x * x + y * y;
        let a = T::one() + r2 * (self.k1 + r2 * (self.k2 + r2 * self.k3));
        let b = self.k1 + r2 * (two * self.k2 + T::of(3.0) * r2 * self.k3);
        let cross = two * b * x * y + two * self.p1 * x + two * self.p2 * y;
        [
            [
                a + two * b * x * x + two * self.p1 * y + six * self.p2 * x,
                cross,
            ],
            [
                cross,
                a + two * b * y * y + six * self.p1 * y + two * self.p2 * x,
            ],
        ]
    }

    fn region(&self) -> InvertibleRegion<T> {
        self.region
    }
}
