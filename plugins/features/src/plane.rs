//! The planar depth model `1/z = A X + B Y + C`: identification from points with depth, and
//! the plane's own dynamics (math §4; the paper's eq. 6).

use crate::FeatureError;
use crate::lstsq::{Condition, StreamingQr};
use nalgebra::{Isometry3, Vector3};
use vislink_core::{Camera, ComponentKind, CoreError, Feature, PartNoun, RigidFeature, Twist};

/// A plane not through the optical centre, as the inverse-depth model
/// `1/z = a x_n + b y_n + c` in **normalized** image coordinates (`x_n = X/f`); `(a, b, c) =
/// n/d` for the camera-frame plane `n·p = d`, `|n| = 1`, `d ≠ 0` (math §4.1). Units m⁻¹.
///
/// The pixel form of the paper's eq. (6), `1/z = A X + B Y + C`, is [`Plane::pixel`]:
/// `A = a/f`, `B = b/f` (m⁻¹ px⁻¹), `C = c`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Plane {
    /// `a`, m⁻¹ (coefficient of `x_n`).
    pub a: f64,
    /// `b`, m⁻¹ (coefficient of `y_n`).
    pub b: f64,
    /// `c`, m⁻¹ (inverse depth on the optical axis).
    pub c: f64,
}

impl Plane {
    /// The plane `1/z = a x_n + b y_n + c` (normalized coefficients, m⁻¹).
    pub fn new(a: f64, b: f64, c: f64) -> Self {
        Plane { a, b, c }
    }

    /// The camera-frame plane `n·p = d` (`n` need not be unit): `(a, b, c) = n/d`.
    ///
    /// # Errors
    /// [`FeatureError::Degenerate`] if `d` is zero (the plane holds the optical centre) or the
    /// result is not finite.
    pub fn from_normal_distance(
        normal: &Vector3<f64>,
        distance: f64,
    ) -> Result<Self, FeatureError> {
        let p = normal / distance;
        if distance == 0.0 || !p.iter().all(|v| v.is_finite()) {
            return Err(FeatureError::Degenerate {
                what: "plane from normal and distance",
                reason: "the plane holds the optical centre (d = 0)",
            });
        }
        Ok(Plane::from_vector(&p))
    }

    /// The pixel-form plane `1/z = A X + B Y + C` of a camera of focal length `focal_px`.
    pub fn from_pixel(a_px: f64, b_px: f64, c: f64, focal_px: f64) -> Self {
        Plane {
            a: a_px * focal_px,
            b: b_px * focal_px,
            c,
        }
    }

    /// `(A, B, C) = (a/f, b/f, c)`: the pixel form of the paper's eq. (6).
    pub fn pixel(&self, focal_px: f64) -> [f64; 3] {
        [self.a / focal_px, self.b / focal_px, self.c]
    }

    /// `π = (a, b, c)` as a vector (the plane `π·p = 1` in camera coordinates).
    pub fn vector(&self) -> Vector3<f64> {
        Vector3::new(self.a, self.b, self.c)
    }

    /// The plane of `π = (a, b, c)`.
    pub fn from_vector(v: &Vector3<f64>) -> Self {
        Plane {
            a: v.x,
            b: v.y,
            c: v.z,
        }
    }

    /// `1/z` at the normalized image point `(x_n, y_n)`.
    pub fn inverse_depth(&self, x_n: f64, y_n: f64) -> f64 {
        self.a * x_n + self.b * y_n + self.c
    }

    /// `1/z` at the pixel `(X, Y)` (relative to the principal point).
    pub fn inverse_depth_px(&self, x_px: f64, y_px: f64, focal_px: f64) -> f64 {
        (self.a * x_px + self.b * y_px) / focal_px + self.c
    }

    /// The plane dynamics (math eq. 4.3) along the camera twist `(V, Ω)`:
    /// `π_dot = −Ω × π + π (π · V)`, m⁻¹ s⁻¹.
    pub fn rate(&self, twist: &Twist) -> Plane {
        let p = self.vector();
        Plane::from_vector(&(-twist.angular.cross(&p) + p * p.dot(&twist.linear)))
    }

    /// The interaction matrix of (4.3): `π_dot = [π πᵀ | [π]×] v_c`, 3 × 6, rows `a, b, c`.
    pub fn interaction(&self) -> [[f64; 6]; 3] {
        let p = [self.a, self.b, self.c];
        let cross = [
            [0.0, -self.c, self.b],
            [self.c, 0.0, -self.a],
            [-self.b, self.a, 0.0],
        ];
        let mut out = [[0.0; 6]; 3];
        for i in 0..3 {
            for j in 0..3 {
                out[i][j] = p[i] * p[j];
                out[i][3 + j] = cross[i][j];
            }
        }
        out
    }

    /// The same plane seen from the displaced camera (`motion` is the new camera pose in the
    /// old camera frame, `p_new = motion⁻¹ p_old`): `π' = Rᵀ π / (1 − π·t)`. Exact.
    ///
    /// # Errors
    /// [`FeatureError::Degenerate`] if the new optical centre lies on the plane.
    pub fn displaced(&self, motion: &Isometry3<f64>) -> Result<Plane, FeatureError> {
        let p = self.vector();
        let t = motion.translation.vector;
        let denominator = 1.0 - p.dot(&t);
        let moved = motion.rotation.inverse_transform_vector(&p) / denominator;
        if denominator == 0.0 || !moved.iter().all(|v| v.is_finite()) {
            return Err(FeatureError::Degenerate {
                what: "displaced plane",
                reason: "the displaced optical centre lies on the plane",
            });
        }
        Ok(Plane::from_vector(&moved))
    }
}

/// The plane fitted to points and how well it is determined.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlaneEstimate {
    /// The least-squares plane.
    pub plane: Plane,
    /// Condition number `σ_max/σ_min` of the scaled design matrix `[X/f, Y/f, 1]`.
    pub condition: f64,
    /// Root-mean-square inverse-depth residual `1/z_i − (a x_i + b y_i + c)`, m⁻¹.
    pub rms_residual: f64,
}

/// Least-squares identification of the planar depth model from points with depth
/// (math §4.2): `min Σ_i (a x_i + b y_i + c − 1/z_i)²` on the scaled columns
/// `M = [X_i/f, Y_i/f, 1]`, solved by a QR factorization (Givens rotations, streamed row
/// by row, so a fit allocates nothing and can run inside every evaluation of a rate).
///
/// The fit is refused with a typed error when there are fewer than 3 points or when the
/// condition number of `M` (its singular values are those of the triangular factor) is above
/// [`max_condition`](PlaneFit::max_condition): collinear image points make `M` rank 2.
///
/// Why not a dense library QR/SVD (faer): the fit runs inside
/// [`Feature::rate`], which takes `&self` and no scratch, on
/// the allocation-free per-period path. A dense `l × 3` factorization needs an `l × 3`
/// workspace (heap or a caller's stack buffer, which `rate` does not have), whereas three
/// columns are factored exactly by streaming Givens rotations into a 3 × 3 triangle on the
/// stack, `O(l)` work; the condition number comes from nalgebra's fixed-size SVD of that
/// triangle (stack only).
///
/// ```
/// use vislink_features::{Plane, PlaneFit};
///
/// let f = 800.0;
/// let plane = Plane::new(0.1, -0.2, 0.25);
/// // Three image points on the plane, with their exact depths.
/// let mut state = Vec::new();
/// for (x, y) in [(-100.0, -50.0), (120.0, -40.0), (10.0, 90.0)] {
///     state.extend([x, y, 1.0 / plane.inverse_depth_px(x, y, f)]);
/// }
/// let fit = PlaneFit::default().fit_state(f, &state)?;
/// assert!((fit.plane.c - 0.25).abs() < 1e-12);
/// // Collinear image points do not determine a plane.
/// let collinear = [0.0, 0.0, 4.0, 10.0, 10.0, 4.1, 20.0, 20.0, 4.2];
/// assert!(PlaneFit::default().fit_state(f, &collinear).is_err());
/// # Ok::<(), vislink_features::FeatureError>(())
/// ```
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlaneFit {
    /// The largest accepted condition number of the scaled design matrix (default `1e6`;
    /// well-spread points give 5 to 50).
    pub max_condition: f64,
}

impl Default for PlaneFit {
    fn default() -> Self {
        PlaneFit { max_condition: 1e6 }
    }
}

impl PlaneFit {
    /// A fit that refuses condition numbers above `max_condition`.
    pub fn with_max_condition(max_condition: f64) -> Self {
        PlaneFit { max_condition }
    }

    /// Fits the plane to the points `(X_i, Y_i, z_i)` (pixels, metres) of an interleaved
    /// points-with-depth state (the layout of [`Points`](crate::Points)).
    ///
    /// # Errors
    /// Fewer than 3 points, a length not a multiple of 3, a depth not positive, or an
    /// ill-conditioned fit ([`FeatureError::IllConditioned`], with the condition number).
    pub fn fit_state(&self, focal_px: f64, state: &[f64]) -> Result<PlaneEstimate, FeatureError> {
        if !state.len().is_multiple_of(3) {
            return Err(CoreError::DimensionMismatch {
                what: "plane fit points (X, Y, z triples)",
                expected: 3 * (state.len() / 3 + 1),
                got: state.len(),
            }
            .into());
        }
        self.fit_points(focal_px, state.chunks_exact(3).map(|s| (s[0], s[1], s[2])))
    }

    /// The plane of [`fit_state`](PlaneFit::fit_state) alone, for the rates: the same plane
    /// and the same refusals (an ill-conditioned fit reports the same condition number),
    /// without the residual pass, and without the SVD of the triangular factor when the
    /// bound `‖R‖_F ‖R⁻¹‖_F` (at least the condition number) is already within
    /// [`max_condition`](PlaneFit::max_condition).
    ///
    /// # Errors
    /// As [`fit_state`](PlaneFit::fit_state).
    pub fn plane_of_state(&self, focal_px: f64, state: &[f64]) -> Result<Plane, FeatureError> {
        if !state.len().is_multiple_of(3) {
            return self.fit_state(focal_px, state).map(|fit| fit.plane);
        }
        let mut qr = StreamingQr::<3>::new();
        let inv_f = 1.0 / focal_px;
        for (index, s) in state.chunks_exact(3).enumerate() {
            let (x, y, z) = (s[0], s[1], s[2]);
            if z.is_nan() || z <= 0.0 {
                return Err(CoreError::NonPositiveDepth { index, depth: z }.into());
            }
            qr.push([x * inv_f, y * inv_f, 1.0], 1.0 / z);
        }
        if qr.rows() < 3 || !qr.condition_at_most(self.max_condition) {
            // The refusal, with its figures.
            return self.fit_state(focal_px, state).map(|fit| fit.plane);
        }
        let [a, b, c] = qr.solve();
        Ok(Plane { a, b, c })
    }

    /// Fits the plane to points `(X_i, Y_i, z_i)` (pixels, metres).
    ///
    /// # Errors
    /// As [`fit_state`](PlaneFit::fit_state).
    pub fn fit_points(
        &self,
        focal_px: f64,
        points: impl Iterator<Item = (f64, f64, f64)> + Clone,
    ) -> Result<PlaneEstimate, FeatureError> {
        let mut qr = StreamingQr::<3>::new();
        let inv_f = 1.0 / focal_px;
        for (index, (x, y, z)) in points.clone().enumerate() {
            if z.is_nan() || z <= 0.0 {
                return Err(CoreError::NonPositiveDepth { index, depth: z }.into());
            }
            qr.push([x * inv_f, y * inv_f, 1.0], 1.0 / z);
        }
        if qr.rows() < 3 {
            return Err(FeatureError::TooFewPoints {
                what: "plane fit",
                needed: 3,
                got: qr.rows(),
            });
        }
        let condition = qr.condition();
        if condition.is_nan() || condition > self.max_condition {
            return Err(FeatureError::IllConditioned {
                what: "plane fit",
                condition,
                threshold: self.max_condition,
            });
        }
        let [a, b, c] = qr.solve();
        let plane = Plane { a, b, c };
        let (mut sum, mut n) = (0.0, 0.0);
        for (x, y, z) in points {
            let r = 1.0 / z - plane.inverse_depth_px(x, y, focal_px);
            sum += r * r;
            n += 1.0;
        }
        Ok(PlaneEstimate {
            plane,
            condition,
            rms_residual: (sum / n).sqrt(),
        })
    }
}

/// The plane itself as a feature: state `π = (a, b, c)` (normalized, m⁻¹, all hidden),
/// propagated by its dynamics (math eq. 4.3), `π_dot = −Ω × π + π (π · V)`. This is the
/// alternative to re-identifying the plane from points at every step.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct PlaneDynamics;

impl PlaneDynamics {
    /// The plane feature (its rates do not depend on the camera's intrinsics).
    pub fn new(_camera: Camera) -> Self {
        PlaneDynamics
    }
}

impl Feature for PlaneDynamics {
    fn part_noun(&self) -> PartNoun {
        PartNoun::new("plane", "planes")
    }

    fn name(&self) -> String {
        "plane".into()
    }

    fn dim(&self) -> usize {
        3
    }

    fn component_kind(&self, _index: usize) -> ComponentKind {
        ComponentKind::Hidden
    }

    fn component_name(&self, index: usize) -> String {
        ["a", "b", "c"][index % 3].into()
    }

    fn check_state(&self, state: &[f64]) -> Result<(), CoreError> {
        CoreError::check_len("state", 3, state)?;
        CoreError::check_finite("state", state)
    }

    fn rate(&self, state: &[f64], twist: &Twist, out: &mut [f64]) -> Result<(), CoreError> {
        CoreError::check_len("state", 3, state)?;
        CoreError::check_len("rate output", 3, out)?;
        let r = Plane::new(state[0], state[1], state[2]).rate(twist);
        out.copy_from_slice(&[r.a, r.b, r.c]);
        Ok(())
    }

    fn interaction(&self, state: &[f64], out: &mut [f64]) -> Result<(), CoreError> {
        CoreError::check_len("state", 3, state)?;
        CoreError::check_len("interaction output", 18, out)?;
        let rows = Plane::new(state[0], state[1], state[2]).interaction();
        for (o, row) in out.chunks_exact_mut(6).zip(rows.iter()) {
            o.copy_from_slice(row);
        }
        Ok(())
    }

    fn rigid(&self) -> Option<&dyn RigidFeature> {
        Some(self)
    }
}

impl RigidFeature for PlaneDynamics {
    /// Exact: `π' = Rᵀ π / (1 − π·t)` ([`Plane::displaced`]).
    fn displace(&self, state: &mut [f64], motion: &Isometry3<f64>) -> Result<(), CoreError> {
        CoreError::check_len("state", 3, state)?;
        let moved = Plane::new(state[0], state[1], state[2]).displaced(motion)?;
        state.copy_from_slice(&[moved.a, moved.b, moved.c]);
        Ok(())
    }
}
