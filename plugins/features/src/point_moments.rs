//! Discrete moments of a set of image points (math §6.5): `m_ij = Σ_k x_k^i y_k^j` over the
//! points' normalized coordinates, as ViSP's discrete moment objects define them, and their
//! interaction matrix, the sum of the points' contributions.

use crate::point::interaction_rows;
use crate::{FeatureError, Points};
use vislink_core::{Camera, Feature};

/// The discrete moments of `n` image points with their depths, for a controller that servos
/// on them: the estimator integrates the points ([`points`](PointSetMoments::points), a
/// [`Points`] feature, `X, Y, z` per point), and [`moment`](PointSetMoments::moment) and
/// [`moment_interaction`](PointSetMoments::moment_interaction) give `m_ij` and its row of
/// the interaction matrix at any state it reconstructs (math §6.5).
///
/// Unlike a region's moments (math §6.2), a point set's are exact without a plane: every
/// point's depth is in the state, so the row `L_mij = Σ_k (i x^(i−1) y^j L_x,k +
/// j x^i y^(j−1) L_y,k)` uses each point's own `z_k`.
///
/// ```
/// use vislink_core::Camera;
/// use vislink_features::PointSetMoments;
///
/// let set = PointSetMoments::new(Camera::new(800.0)?, 2);
/// // Two points at (80, 0) px and (-40, 40) px, 2 m and 4 m ahead.
/// let state = [80.0, 0.0, 2.0, -40.0, 40.0, 4.0];
/// assert_eq!(set.moment(&state, 0, 0)?, 2.0);
/// assert!((set.moment(&state, 1, 0)? - 0.05).abs() < 1e-15); // 0.1 - 0.05
/// // Moving along the optical axis (Vz = 1 m/s), x = X/f grows as x Vz / z.
/// let row = set.moment_interaction(&state, 1, 0)?;
/// assert!((row[2] - (0.1 / 2.0 - 0.05 / 4.0)).abs() < 1e-15);
/// # Ok::<(), vislink_features::FeatureError>(())
/// ```
#[derive(Debug, Clone, PartialEq)]
pub struct PointSetMoments {
    focal_px: f64,
    points: Points,
}

impl PointSetMoments {
    /// A set of `count` points seen by `camera`.
    pub fn new(camera: Camera, count: usize) -> Self {
        PointSetMoments {
            focal_px: camera.focal_px(),
            points: Points::new(camera, count),
        }
    }

    /// The points as a [`Points`] feature.
    pub fn points(&self) -> &Points {
        &self.points
    }

    /// `m_ij = Σ_k x_k^i y_k^j`, `x_k = X_k / f`, `y_k = Y_k / f` (dimensionless).
    ///
    /// # Errors
    /// A state that is not a valid points state (length, finiteness, depths).
    pub fn moment(&self, state: &[f64], i: usize, j: usize) -> Result<f64, FeatureError> {
        self.points.check_state(state)?;
        let f = self.focal_px;
        Ok(state
            .chunks_exact(3)
            .map(|s| power(s[0] / f, i) * power(s[1] / f, j))
            .sum())
    }

    /// The row of `m_ij` in the interaction matrix (columns `Vx, Vy, Vz, Ωx, Ωy, Ωz`):
    /// `Σ_k (i x^(i−1) y^j L_x,k + j x^i y^(j−1) L_y,k)` with the normalized point rows
    /// `L_x = (−1/z, 0, x/z, x y, −(1 + x²), y)`, `L_y = (0, −1/z, y/z, 1 + y², −x y, −x)`
    /// (math §1.2, §6.5).
    ///
    /// # Errors
    /// A state that is not a valid points state.
    pub fn moment_interaction(
        &self,
        state: &[f64],
        i: usize,
        j: usize,
    ) -> Result<[f64; 6], FeatureError> {
        self.points.check_state(state)?;
        let f = self.focal_px;
        let mut row = [0.0; 6];
        for s in state.chunks_exact(3) {
            let (x, y, z) = (s[0] / f, s[1] / f, s[2]);
            // ∂(x^i y^j)/∂x and ∂/∂y (0 for a zero index).
            let dx = if i == 0 {
                0.0
            } else {
                i as f64 * power(x, i - 1) * power(y, j)
            };
            let dy = if j == 0 {
                0.0
            } else {
                j as f64 * power(x, i) * power(y, j - 1)
            };
            // The normalized point's rows: the pixel rows with f = 1.
            let [lx, ly, _] = interaction_rows(1.0, x, y, z);
            for ((r, a), b) in row.iter_mut().zip(lx).zip(ly) {
                *r += dx * a + dy * b;
            }
        }
        Ok(row)
    }
}

/// `x^n` by repeated multiplication (`x^0 = 1`).
fn power(x: f64, n: usize) -> f64 {
    (0..n).fold(1.0, |p, _| p * x)
}
