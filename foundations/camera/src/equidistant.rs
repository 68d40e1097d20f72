//! The equidistant (fisheye) lens of OpenCV (math §14.2).

use crate::CameraError;
use crate::error::RegionLimit;
use crate::lens::{
    InvertibleRegion, Lens, MAX_NEWTON_ITERATIONS, MIN_RADIAL_SLOPE, first_positive_root, outside,
    polynomial,
};
use std::f64::consts::FRAC_PI_2;
use vislink_core::Scalar;

/// The equidistant lens of OpenCV's fisheye module (ROS `"equidistant"`), coefficients
/// `k1 k2 k3 k4` (math §14.2):
///
/// ```text
/// r = sqrt(x² + y²),   θ = atan(r),   θd = θ (1 + k1 θ² + k2 θ⁴ + k3 θ⁶ + k4 θ⁸)
/// (xd, yd) = (θd / r) (x, y)
/// ```
///
/// Its invertible region is set by `θd(θ)`: up to the first angle `θmax` where
/// `dθd/dθ = 1 + 3 k1 θ² + 5 k2 θ⁴ + 7 k3 θ⁶ + 9 k4 θ⁸` falls below
/// [`MIN_RADIAL_SLOPE`](crate::MIN_RADIAL_SLOPE), and at most `π/2` (the plane `z = 0`), so
/// the region's radius is `tan θmax` (math §14.3). Its inverse solves `θd(θ) = |(xd, yd)|`
/// for `θ` by a Newton iteration kept inside `[0, θmax]` by bisection (math §14.4).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Equidistant<T: Scalar = f64> {
    k: [T; 4],
    theta_max: T,
    region: InvertibleRegion<T>,
}

impl<T: Scalar> Equidistant<T> {
    /// The lens of coefficients `k1 k2 k3 k4` (the order of OpenCV's fisheye `D`).
    ///
    /// # Errors
    /// [`CameraError::InvalidParameter`] if a coefficient is not finite.
    pub fn new(k1: T, k2: T, k3: T, k4: T) -> Result<Self, CameraError> {
        for (what, value) in [
            ("equidistant k1", k1),
            ("equidistant k2", k2),
            ("equidistant k3", k3),
            ("equidistant k4", k4),
        ] {
            CameraError::check_finite(what, value.as_f64())?;
        }
        let w = [k1.as_f64(), k2.as_f64(), k3.as_f64(), k4.as_f64()];
        // dθd/dθ − floor as a polynomial in t = θ².
        let slope = [
            1.0 - MIN_RADIAL_SLOPE,
            3.0 * w[0],
            5.0 * w[1],
            7.0 * w[2],
            9.0 * w[3],
        ];
        let theta_d =
            |theta: f64| theta * polynomial(&[1.0, w[0], w[1], w[2], w[3]], theta * theta);
        let region = match first_positive_root(&slope, FRAC_PI_2 * FRAC_PI_2) {
            Some(t) => InvertibleRegion {
                radius: T::of(t.sqrt().tan()),
                distorted_radius: T::of(theta_d(t.sqrt())),
                limit: RegionLimit::Monotonicity,
            },
            None => InvertibleRegion {
                radius: T::of(f64::INFINITY),
                distorted_radius: T::of(theta_d(FRAC_PI_2)),
                limit: RegionLimit::Unbounded,
            },
        };
        let theta_max = match region.limit {
            RegionLimit::Monotonicity => region.radius.atan(),
            _ => T::of(FRAC_PI_2),
        };
        Ok(Equidistant {
            k: [k1, k2, k3, k4],
            theta_max,
            region,
        })
    }

    /// The coefficients `[k1, k2, k3, k4]`.
    pub fn coefficients(&self) -> [T; 4] {
        self.k
    }

    /// `θd(θ) = θ (1 + k1 θ² + k2 θ⁴ + k3 θ⁶ + k4 θ⁸)`.
    pub fn theta_d(&self, theta: T) -> T {
        let [k1, k2, k3, k4] = self.k;
        let t = theta * theta;
        theta * (T::one() + t * (k1 + t * (k2 + t * (k3 + t * k4))))
    }

    /// `dθd/dθ = 1 + 3 k1 θ² + 5 k2 θ⁴ + 7 k3 θ⁶ + 9 k4 θ⁸`.
    pub(crate) fn theta_d_slope(&self, theta: T) -> T {
        let [k1, k2, k3, k4] = self.k;
        let t = theta * theta;
        T::one()
            + t * (T::of(3.0) * k1
                + t * (T::of(5.0) * k2 + t * (T::of(7.0) * k3 + t * T::of(9.0) * k4)))
    }

    /// The scale `s(r) = θd / r` and `q(r) = s'(r) / r`; below `r = sqrt(ε)` their series
    /// `s = 1 + c r²`, `q = 2 c` with `c = k1 − 1/3` (from `atan r = r − r³/3 + ...`).
    fn scale(&self, r: T) -> (T, T) {
        if r < T::default_epsilon().sqrt() {
            let c = self.k[0] - T::of(1.0 / 3.0);
            return (T::one() + c * r * r, T::of(2.0) * c);
        }
        let theta = r.atan();
        let s = self.theta_d(theta) / r;
        let q = (self.theta_d_slope(theta) / (T::one() + r * r) - s) / (r * r);
        (s, q)
    }
}

impl<T: Scalar> Lens<T> for Equidistant<T> {
    fn name(&self) -> &'static str {
        "equidistant"
    }

    /// `(xd, yd) = (θd / r) (x, y)` with `θ = atan r` (math §14.2).
    fn distort(&self, x: T, y: T) -> (T, T) {
        let (s, _) = self.scale(x.hypot(y));
        (s * x, s * y)
    }

    /// With `s = θd / r` and `q = s'(r) / r`: `[[s + q x², q x y], [q x y, s + q y²]]`.
    fn jacobian(&self, x: T, y: T) -> [[T; 2]; 2] {
        let (s, q) = self.scale(x.hypot(y));
        [[s + q * x * x, q * x * y], [q * x * y, s + q * y * y]]
    }

    fn region(&self) -> InvertibleRegion<T> {
        self.region
    }

    /// Solves `θd(θ) = ρd = |(xd, yd)|` on `[0, θmax]`, where `θd` increases: Newton steps
    /// `θ ← θ − (θd(θ) − ρd) / θd'(θ)`, replaced by the bisection of the bracket when they
    /// leave it, until a Newton step is at most `ε^(2/3) max(1, θ)`; then `(x, y) = (tan θ / ρd) (xd, yd)`.
    fn undistort(&self, xd: T, yd: T) -> Result<(T, T), CameraError> {
        CameraError::check_finite("distorted normalized x", xd.as_f64())?;
        CameraError::check_finite("distorted normalized y", yd.as_f64())?;
        let rho = xd.hypot(yd);
        if rho == T::zero() {
            return Ok((T::zero(), T::zero()));
        }
        if rho > self.region.distorted_radius * (T::one() + T::of(16.0) * T::default_epsilon()) {
            return Err(outside(self, T::of(f64::NAN), rho));
        }
        let tolerance = T::default_epsilon().powf(T::of(2.0 / 3.0));
        let (mut lo, mut hi) = (T::zero(), self.theta_max);
        let mut theta = rho.min(hi);
        let mut last_step = T::of(f64::INFINITY);
        for _ in 0..MAX_NEWTON_ITERATIONS {
            let f = self.theta_d(theta) - rho;
            if f == T::zero() {
                break;
            }
            if f > T::zero() {
                hi = theta;
            } else {
                lo = theta;
            }
            let mut next = theta - f / self.theta_d_slope(theta);
            let newton = next > lo && next < hi;
            if !newton {
                next = (lo + hi) * T::of(0.5);
            }
            last_step = (next - theta).abs();
            theta = next;
            // Only a Newton step measures the distance to the root.
            if newton && last_step <= tolerance * T::one().max(theta) {
                let scale = theta.tan() / rho;
                return Ok((scale * xd, scale * yd));
            }
        }
        if self.theta_d(theta) == rho {
            let scale = theta.tan() / rho;
            return Ok((scale * xd, scale * yd));
        }
        Err(CameraError::NotConverged {
            lens: "equidistant",
            xd: xd.as_f64(),
            yd: yd.as_f64(),
            iterations: MAX_NEWTON_ITERATIONS,
            last_step: last_step.as_f64(),
        })
    }
}
