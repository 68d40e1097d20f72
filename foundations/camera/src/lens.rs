//! The [`Lens`] trait, its invertible region and the default Newton inverse (math §14.2–§14.4).

use crate::CameraError;
use crate::error::RegionLimit;
use std::fmt::Debug;
use vislink_core::Scalar;

/// Iteration cap of [`newton_undistort`].
pub const MAX_NEWTON_ITERATIONS: usize = 50;

/// The least slope `dρ/dr` (plumb bob) or `dθd/dθ` (equidistant) of a radial map inside its
/// invertible region (math §14.3). Where the slope falls to zero the map folds back and the
/// inverse is ambiguous; near that fold it is ill-conditioned (an error `e` in the distorted
/// radius becomes `e / slope` in the undistorted one), so the region stops where the slope
/// falls below this floor: rounding is then amplified at most twentyfold.
pub const MIN_RADIAL_SLOPE: f64 = 0.05;

/// The largest undistorted normalized radius checked for folds when a lens with tangential
/// terms has no radial bound: `tan 89.94°`. A lens is not trusted beyond it.
pub const MAX_CHECKED_RADIUS: f64 = 1000.0;

/// The disc of undistorted normalized image coordinates `r = sqrt(x² + y²) <= radius` in which
/// a lens model is trusted and invertible (math §14.3).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct InvertibleRegion<T: Scalar = f64> {
    /// Largest undistorted normalized radius `r`; infinite when unbounded.
    pub radius: T,
    /// The least distorted normalized radius on the region's boundary circle (`ρ(radius)` for
    /// a radial model): every distorted point nearer the centre is the image of exactly one
    /// point of the region. Infinite when unbounded.
    pub distorted_radius: T,
    /// What sets the radius.
    pub limit: RegionLimit,
}

impl<T: Scalar> InvertibleRegion<T> {
    /// The whole plane: `radius = distorted_radius = ∞`.
    pub fn unbounded() -> Self {
        InvertibleRegion {
            radius: T::of(f64::INFINITY),
            distorted_radius: T::of(f64::INFINITY),
            limit: RegionLimit::Unbounded,
        }
    }

    /// Whether the undistorted normalized point `(x, y)` lies in the region, allowing a
    /// relative rounding margin of 16 ε on the radius.
    pub fn contains(&self, x: T, y: T) -> bool {
        x.hypot(y) <= self.radius * (T::one() + T::of(16.0) * T::default_epsilon())
    }
}

/// A lens distortion model over **normalized** image coordinates `(x, y) = (X_c/Z_c, Y_c/Z_c)`
/// of a camera-frame point (math §14.1): the pinhole image on the plane `z = 1`, before the
/// intrinsics turn it into pixels.
///
/// A model maps the undistorted normalized point `(x, y)` to the distorted one
/// `(xd, yd) = distort(x, y)`, the point whose pixel `(fx xd + u0, fy yd + v0)` the real camera
/// records. It is a plug-in point: implement the four required methods (`name`, `distort`,
/// `jacobian`, `region`) and the inverse comes for free from [`newton_undistort`].
///
/// The trait is object-safe (`Box<dyn Lens>`), and `Send + Sync` so that a camera can be
/// shared between threads.
///
/// ```
/// use vislink_camera::{Lens, PlumbBob};
///
/// let lens: Box<dyn Lens> = Box::new(PlumbBob::new(-0.28, 0.09, 0.001, -0.0005, -0.01)?);
/// let (xd, yd) = lens.distort(0.3, -0.2);
/// let (x, y) = lens.undistort(xd, yd)?;
/// assert!((x - 0.3).abs() < 1e-12 && (y + 0.2).abs() < 1e-12);
/// # Ok::<(), vislink_camera::CameraError>(())
/// ```
pub trait Lens<T: Scalar = f64>: Send + Sync + Debug {
    /// The model's name, as in a ROS camera_info file (`"plumb_bob"`, `"equidistant"`).
    fn name(&self) -> &'static str;

    /// The distorted normalized point `(xd, yd)` of the undistorted normalized point `(x, y)`
    /// (math §14.2).
    fn distort(&self, x: T, y: T) -> (T, T);

    /// The Jacobian of [`Lens::distort`] at `(x, y)`, rows `(xd, yd)`, columns `(x, y)`:
    /// `[[∂xd/∂x, ∂xd/∂y], [∂yd/∂x, ∂yd/∂y]]`.
    fn jacobian(&self, x: T, y: T) -> [[T; 2]; 2];

    /// The disc in which the model is trusted and invertible (math §14.3).
    fn region(&self) -> InvertibleRegion<T>;

    /// The undistorted normalized point `(x, y)` whose distortion is `(xd, yd)` (math §14.4).
    ///
    /// The default is [`newton_undistort`].
    ///
    /// # Errors
    /// [`CameraError::OutsideRegion`] if the answer would leave [`Lens::region`];
    /// [`CameraError::NotConverged`] or [`CameraError::SingularJacobian`] if the iteration
    /// fails; [`CameraError::InvalidParameter`] if `(xd, yd)` is not finite.
    fn undistort(&self, xd: T, yd: T) -> Result<(T, T), CameraError> {
        newton_undistort(self, xd, yd)
    }
}

/// Largest component magnitude.
fn norm_inf<T: Scalar>(a: T, b: T) -> T {
    a.abs().max(b.abs())
}

/// The error for a point outside `region` of `lens`.
pub(crate) fn outside<T: Scalar, L: Lens<T> + ?Sized>(
    lens: &L,
    radius: T,
    distorted_radius: T,
) -> CameraError {
    let region = lens.region();
    CameraError::OutsideRegion {
        lens: lens.name(),
        radius: radius.as_f64(),
        distorted_radius: distorted_radius.as_f64(),
        limit_radius: region.radius.as_f64(),
        limit_distorted_radius: region.distorted_radius.as_f64(),
        limit: region.limit,
    }
}

/// Inverts a lens by Newton's method on `distort(x, y) = (xd, yd)` (math §14.4).
///
/// Starts from `(x, y) = (xd, yd)`; each iteration solves `J δ = distort(x, y) − (xd, yd)` with
/// the lens [`Lens::jacobian`] `J` and steps `x ← x − t δ`, halving `t` (up to 30 times) while
/// the residual does not decrease. It stops when a full step (`t = 1`) is at most
/// `ε^(2/3) max(1, |x|∞)` in normalized units (`ε` the scalar's machine epsilon; Newton's
/// quadratic convergence then leaves an error far below the step, about `1e-15` in `f64`),
/// or when no step decreases a residual already below `1024 ε max(1, |x|∞)` (its rounding
/// floor), after at most [`MAX_NEWTON_ITERATIONS`] iterations.
///
/// # Errors
/// [`CameraError::InvalidParameter`] if `(xd, yd)` is not finite;
/// [`CameraError::SingularJacobian`] if `|det J|` falls to rounding level;
/// [`CameraError::OutsideRegion`] if the answer leaves [`Lens::region`], or if the iteration
/// fails for a point whose distorted radius exceeds the region's;
/// [`CameraError::NotConverged`] if the cap is reached; [`CameraError::NotFinite`] if the
/// answer is not finite.
pub fn newton_undistort<T: Scalar, L: Lens<T> + ?Sized>(
    lens: &L,
    xd: T,
    yd: T,
) -> Result<(T, T), CameraError> {
    newton_undistort_counted(lens, xd, yd).map(|(point, _)| point)
}

/// [`newton_undistort`], also returning the number of Newton iterations it took.
///
/// # Errors
/// Those of [`newton_undistort`].
pub fn newton_undistort_counted<T: Scalar, L: Lens<T> + ?Sized>(
    lens: &L,
    xd: T,
    yd: T,
) -> Result<((T, T), usize), CameraError> {
    CameraError::check_finite("distorted normalized x", xd.as_f64())?;
    CameraError::check_finite("distorted normalized y", yd.as_f64())?;
    let region = lens.region();
    let tolerance = T::default_epsilon().powf(T::of(2.0 / 3.0));
    let residual = |x: T, y: T| {
        let (u, v) = lens.distort(x, y);
        (u - xd, v - yd)
    };
    let (mut x, mut y) = (xd, yd);
    let (mut fx, mut fy) = residual(x, y);
    let mut last_step = T::of(f64::INFINITY);
    let failure = |error: CameraError| {
        if xd.hypot(yd) > region.distorted_radius {
            outside(lens, T::of(f64::NAN), xd.hypot(yd))
        } else {
            error
        }
    };
    let mut iterations = 0;
    for iteration in 1..=MAX_NEWTON_ITERATIONS {
        iterations = iteration;
        if fx == T::zero() && fy == T::zero() {
            // An exact root (the optical axis, or a start that is already the answer).
            if !region.contains(x, y) {
                return Err(outside(lens, x.hypot(y), xd.hypot(yd)));
            }
            return Ok(((x, y), iteration - 1));
        }
        let before = norm_inf(fx, fy);
        let scale = T::one().max(norm_inf(x, y));
        let step = damped_step(lens, (xd, yd), (x, y), (fx, fy)).map_err(failure)?;
        let converged = if let Some(step) = &step {
            last_step = step.t * step.length;
            ((x, y), (fx, fy)) = (step.point, step.residual);
            // Only a full Newton step measures the distance to the root.
            step.t == T::one() && last_step <= tolerance * scale
        } else {
            // No step along δ decreases the residual: it is at its rounding floor.
            before <= T::of(1024.0) * T::default_epsilon() * scale
        };
        if converged {
            if !region.contains(x, y) {
                return Err(outside(lens, x.hypot(y), xd.hypot(yd)));
            }
            let (x, y) = crate::camera::finite("undistorting", lens.name(), (xd, yd), (x, y))?;
            return Ok(((x, y), iteration));
        }
        if step.is_none() || !last_step.is_finite() {
            break;
        }
    }
    Err(failure(CameraError::NotConverged {
        lens: lens.name(),
        xd: xd.as_f64(),
        yd: yd.as_f64(),
        iterations,
        last_step: last_step.as_f64(),
    }))
}

/// A damped Newton step of the undistortion: the new point and its residual, the damping
/// `t` and the full step's length `|δ|∞`.
struct DampedStep<T> {
    point: (T, T),
    residual: (T, T),
    t: T,
    length: T,
}

/// One Newton step of `distort(x, y) = (xd, yd)` from `(x, y)`, whose residual is
/// `(fx, fy)`: the direction `δ = J⁻¹ f`, then `t` halved from 1 (at most 30 times) until the
/// residual's max norm decreases; `None` if it never does.
///
/// # Errors
/// [`CameraError::SingularJacobian`] where the Jacobian's determinant is not finite or
/// below 16 ε of its scale.
fn damped_step<T: Scalar, L: Lens<T> + ?Sized>(
    lens: &L,
    (xd, yd): (T, T),
    (x, y): (T, T),
    (fx, fy): (T, T),
) -> Result<Option<DampedStep<T>>, CameraError> {
    let [[a, b], [c, d]] = lens.jacobian(x, y);
    let determinant = a * d - b * c;
    let magnitude = (a.abs() + b.abs()) * (c.abs() + d.abs());
    if !determinant.is_finite()
        || determinant.abs() <= T::of(16.0) * T::default_epsilon() * magnitude
    {
        return Err(CameraError::SingularJacobian {
            lens: lens.name(),
            xd: xd.as_f64(),
            yd: yd.as_f64(),
            x: x.as_f64(),
            y: y.as_f64(),
            determinant: determinant.as_f64(),
        });
    }
    let (dx, dy) = (
        (d * fx - b * fy) / determinant,
        (a * fy - c * fx) / determinant,
    );
    let before = norm_inf(fx, fy);
    let mut t = T::one();
    for _ in 0..30 {
        let (nx, ny) = (x - t * dx, y - t * dy);
        let (u, v) = lens.distort(nx, ny);
        let (gx, gy) = (u - xd, v - yd);
        if norm_inf(gx, gy) < before {
            return Ok(Some(DampedStep {
                point: (nx, ny),
                residual: (gx, gy),
                t,
                length: norm_inf(dx, dy),
            }));
        }
        t *= T::of(0.5);
    }
    Ok(None)
}

/// The identity lens: `(xd, yd) = (x, y)`, the ideal pinhole.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct NoDistortion;

impl<T: Scalar> Lens<T> for NoDistortion {
    fn name(&self) -> &'static str {
        "none"
    }

    /// `(xd, yd) = (x, y)`.
    fn distort(&self, x: T, y: T) -> (T, T) {
        (x, y)
    }

    /// The identity matrix.
    fn jacobian(&self, _x: T, _y: T) -> [[T; 2]; 2] {
        [[T::one(), T::zero()], [T::zero(), T::one()]]
    }

    /// The whole plane.
    fn region(&self) -> InvertibleRegion<T> {
        InvertibleRegion::unbounded()
    }

    /// `(x, y) = (xd, yd)`, exactly.
    fn undistort(&self, xd: T, yd: T) -> Result<(T, T), CameraError> {
        CameraError::check_finite("distorted normalized x", xd.as_f64())?;
        CameraError::check_finite("distorted normalized y", yd.as_f64())?;
        Ok((xd, yd))
    }
}

/// Evaluates the polynomial `Σ c_i s^i` by Horner's rule.
pub(crate) fn polynomial(coefficients: &[f64], s: f64) -> f64 {
    coefficients.iter().rev().fold(0.0, |acc, &c| acc * s + c)
}

/// Every real root of `Σ c_i s^i` in `[lo, hi]`, sorted: the roots of the derivative split the
/// interval into pieces on which the polynomial is monotone, and a piece whose ends differ in
/// sign holds exactly one root, found by bisection.
pub(crate) fn real_roots(coefficients: &[f64], lo: f64, hi: f64) -> Vec<f64> {
    let degree = coefficients.iter().rposition(|&c| c != 0.0).unwrap_or(0);
    if degree == 0 {
        return Vec::new();
    }
    let derivative: Vec<f64> = (1..=degree).map(|i| i as f64 * coefficients[i]).collect();
    let mut breaks = vec![lo];
    breaks.extend(real_roots(&derivative, lo, hi));
    breaks.push(hi);
    let mut roots: Vec<f64> = Vec::new();
    for pair in breaks.windows(2) {
        let (mut a, mut b) = (pair[0], pair[1]);
        let (fa, fb) = (polynomial(coefficients, a), polynomial(coefficients, b));
        if fa == 0.0 {
            roots.push(a);
            continue;
        }
        if fa.signum() == fb.signum() {
            continue;
        }
        for _ in 0..200 {
            let m = 0.5 * (a + b);
            if m <= a || m >= b {
                break;
            }
            if polynomial(coefficients, m).signum() == fa.signum() {
                a = m;
            } else {
                b = m;
            }
        }
        roots.push(b);
    }
    if polynomial(coefficients, hi) == 0.0 {
        roots.push(hi);
    }
    roots.dedup();
    roots
}

/// The least `s` in `(0, hi]` where `Σ c_i s^i` (positive at `s = 0`) falls to zero, if any.
pub(crate) fn first_positive_root(coefficients: &[f64], hi: f64) -> Option<f64> {
    real_roots(coefficients, 0.0, hi)
        .into_iter()
        .find(|&s| s > 0.0)
}
