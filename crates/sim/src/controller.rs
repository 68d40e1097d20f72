//! The image-based visual-servoing controller of the paper (its eqs. 24 and 25; math §8),
//! with the blending switch σ and the input saturations of a real robot.
//!
//! With `s = (X_1, Y_1, ..., X_n, Y_n)` (pixels), depths `z`, the reduced interaction
//! matrix `L_r(s, z)` (columns `Vx, Vz, Ωy` of the points' `L_X`, `L_Y` rows, 2n × 3), the
//! reduced robot Jacobian `J_r(ϑ)` (rows `Vx, Vz, Ωy`, 3 × 3) and the combination matrix
//! `C = L_r(s*, z*)⁺` (3 × 2n, Moore–Penrose), the task `e = C (s − s*)` decays as
//! `ė = −λ e` under
//!
//! ```text
//! q_dot(s, z, ϑ) = −λ (C L_r(s, z) J_r(ϑ))⁻¹ C (s − s*)          (math eq. 8.1)
//! ```
//!
//! During a camera failure the global controller is
//! `q_dot = (1 − σ) q_dot(s, z, ϑ) + σ q_dot(s̃, z̃, ϑ)` (the paper's eq. 25), `σ = 1` while
//! the image is lost; [`Sigma`] says how σ returns to 0 when it comes back.

use crate::SimError;
use nalgebra::{DMatrix, Matrix3, Vector3};
use vislink_core::Feature;
use vislink_features::Points;

/// The largest condition number of `C L_r J_r` (and of `L_r(s*, z*)`) the controller
/// accepts by default.
pub const DEFAULT_MAX_CONDITION: f64 = 1e8;

/// Limits on the robot's inputs `|v| ≤ v` (m/s), `|ω| ≤ omega`, `|ϖ| ≤ varpi` (rad/s).
///
/// [`apply`](Saturation::apply) scales the whole input vector by one factor so that every
/// component is within its limit: the direction of `q_dot` (hence of the camera's motion)
/// is kept, only its speed is reduced.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Saturation {
    /// Largest `|v|`, m/s.
    pub v: f64,
    /// Largest `|ω|`, rad/s.
    pub omega: f64,
    /// Largest `|ϖ|`, rad/s.
    pub varpi: f64,
}

impl Saturation {
    /// No limits.
    pub const NONE: Saturation = Saturation {
        v: f64::INFINITY,
        omega: f64::INFINITY,
        varpi: f64::INFINITY,
    };

    /// `q_dot` scaled by `min(1, min_i limit_i / |q_dot_i|)`, and whether it was scaled.
    ///
    /// ```
    /// use vislink_sim::controller::Saturation;
    /// let limits = Saturation { v: 1.0, omega: 0.5, varpi: 0.5 };
    /// let (q, scaled) = limits.apply([0.5, 1.0, -0.25]);
    /// assert!(scaled);
    /// assert_eq!(q, [0.25, 0.5, -0.125]);
    /// ```
    pub fn apply(&self, q_dot: [f64; 3]) -> ([f64; 3], bool) {
        let limits = [self.v, self.omega, self.varpi];
        let factor = q_dot
            .iter()
            .zip(limits)
            .map(|(q, l)| if q.abs() > l { l / q.abs() } else { 1.0 })
            .fold(1.0f64, f64::min);
        if factor < 1.0 {
            (q_dot.map(|q| q * factor), true)
        } else {
            (q_dot, false)
        }
    }
}

/// How the blending weight σ of the global controller (the paper's eq. 25) evolves.
///
/// σ is 1 whenever the image is lost (there is no measured `s` to use).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Sigma {
    /// σ = 0 as soon as an image is available again (the paper's default: no smoothing).
    Step,
    /// After the image comes back at `t_r`, σ falls smoothly from 1 to 0 over `seconds`:
    /// `σ(t) = (1 + cos(π (t − t_r) / seconds)) / 2`, a smooth function of time as the
    /// paper suggests when the estimate may have drifted. While σ > 0 the estimator is not
    /// re-anchored, so the controller blends the measured and the reconstructed features.
    Ramp {
        /// Duration of the return to σ = 0, seconds.
        seconds: f64,
    },
}

impl Sigma {
    /// σ at `elapsed` seconds after the image came back.
    pub fn after_recovery(&self, elapsed: f64) -> f64 {
        match *self {
            Sigma::Step => 0.0,
            Sigma::Ramp { seconds } if elapsed < seconds => {
                0.5 * (1.0 + (std::f64::consts::PI * elapsed / seconds).cos())
            }
            Sigma::Ramp { .. } => 0.0,
        }
    }
}

/// `(1 − σ) a + σ b`, the paper's eq. (25).
pub fn blend(sigma: f64, measured: [f64; 3], reconstructed: [f64; 3]) -> [f64; 3] {
    std::array::from_fn(|i| (1.0 - sigma) * measured[i] + sigma * reconstructed[i])
}

/// The controller of math eq. (8.1) for `n` points seen by a Super-Scout.
///
/// Built once from the goal state `(X*_i, Y*_i, z*_i)`: `C = L_r(s*, z*)⁺` is computed by
/// SVD and kept; [`inputs`](Ibvs::inputs) then allocates nothing.
#[derive(Debug, Clone)]
pub struct Ibvs {
    points: Points,
    goal: Vec<f64>,
    /// `C`, row-major 3 × 2n.
    combination: Vec<f64>,
    lambda: f64,
    max_condition: f64,
    interaction: Vec<f64>,
}

impl Ibvs {
    /// The controller with gain `lambda` (1/s) driving `points` to the goal state
    /// `goal_state = (X*_1, Y*_1, z*_1, ...)` (pixels, metres).
    ///
    /// # Errors
    /// An invalid goal state (length, finiteness, depth), a gain that is not finite and
    /// positive, or [`SimError::IllConditioned`] if `L_r(s*, z*)` has not full column rank
    /// 3 (e.g. fewer than two points, or all points on one vertical line).
    pub fn new(points: Points, goal_state: &[f64], lambda: f64) -> Result<Self, SimError> {
        points.check_state(goal_state)?;
        if !(lambda.is_finite() && lambda > 0.0) {
            return Err(vislink_core::CoreError::InvalidParameter {
                what: "controller gain lambda (1/s)",
                value: lambda,
                requirement: "must be finite and positive",
            }
            .into());
        }
        let n = points.count();
        let mut interaction = vec![0.0; 18 * n];
        points.interaction(goal_state, &mut interaction)?;
        let lr = DMatrix::from_fn(2 * n, 3, |row, col| {
            interaction[6 * (3 * (row / 2) + row % 2) + 2 * col]
        });
        let svd = lr.clone().svd(true, true);
        let (smax, smin) = svd
            .singular_values
            .iter()
            .fold((0.0f64, f64::INFINITY), |(a, b), &s| (a.max(s), b.min(s)));
        let condition = if smin > 0.0 {
            smax / smin
        } else {
            f64::INFINITY
        };
        if n < 2 || condition.is_nan() || condition > DEFAULT_MAX_CONDITION {
            return Err(SimError::IllConditioned {
                context: format!("L_r(s*, z*) of the goal view, {n} points"),
                condition,
                limit: DEFAULT_MAX_CONDITION,
            });
        }
        let pinv = svd
            .pseudo_inverse(0.0)
            .map_err(|e| SimError::IllConditioned {
                context: format!("pseudo-inverse of L_r(s*, z*): {e}"),
                condition,
                limit: DEFAULT_MAX_CONDITION,
            })?;
        let combination = (0..3)
            .flat_map(|r| (0..2 * n).map(move |c| (r, c)))
            .map(|(r, c)| pinv[(r, c)])
            .collect();
        let goal = goal_state
            .chunks_exact(3)
            .flat_map(|p| [p[0], p[1]])
            .collect();
        Ok(Ibvs {
            points,
            goal,
            combination,
            lambda,
            max_condition: DEFAULT_MAX_CONDITION,
            interaction,
        })
    }

    /// The gain λ, 1/s.
    pub fn lambda(&self) -> f64 {
        self.lambda
    }

    /// The goal features `s* = (X*_1, Y*_1, ...)`, pixels.
    pub fn goal(&self) -> &[f64] {
        &self.goal
    }

    /// The task `e = C (s − s*)` for a points-with-depth state (its depths are ignored).
    pub fn task(&self, state: &[f64]) -> [f64; 3] {
        let m = self.goal.len();
        std::array::from_fn(|r| {
            let row = &self.combination[r * m..(r + 1) * m];
            state
                .chunks_exact(3)
                .flat_map(|p| [p[0], p[1]])
                .zip(&self.goal)
                .zip(row)
                .map(|((s, g), c)| c * (s - g))
                .sum()
        })
    }

    /// `‖s − s*‖` in pixels for a points-with-depth state.
    pub fn feature_error(&self, state: &[f64]) -> f64 {
        state
            .chunks_exact(3)
            .flat_map(|p| [p[0], p[1]])
            .zip(&self.goal)
            .map(|(s, g)| (s - g) * (s - g))
            .sum::<f64>()
            .sqrt()
    }

    /// The inputs `q_dot = (v, ω, ϖ)` of math eq. (8.1) for the points-with-depth state
    /// `state` (measured or reconstructed) and the reduced robot Jacobian
    /// `reduced_jacobian = J_r(ϑ)`
    /// ([`SuperScout::reduced_jacobian`](vislink_superscout::SuperScout::reduced_jacobian)).
    /// No saturation is applied.
    ///
    /// # Errors
    /// An invalid state (e.g. a depth not positive), or [`SimError::IllConditioned`] if
    /// `C L_r(s, z) J_r(ϑ)` is singular or its condition number exceeds
    /// [`DEFAULT_MAX_CONDITION`]. Allocates nothing.
    pub fn inputs(
        &mut self,
        state: &[f64],
        reduced_jacobian: &[[f64; 3]; 3],
    ) -> Result<[f64; 3], SimError> {
        self.points.check_state(state)?;
        self.points.interaction(state, &mut self.interaction)?;
        let m = self.goal.len();
        // C L_r(s, z): 3 x 3.
        let mut cl = Matrix3::<f64>::zeros();
        for r in 0..3 {
            let row = &self.combination[r * m..(r + 1) * m];
            for (j, c) in row.iter().enumerate() {
                let l = &self.interaction[6 * (3 * (j / 2) + j % 2)..];
                for col in 0..3 {
                    cl[(r, col)] += c * l[2 * col];
                }
            }
        }
        let jr = Matrix3::from_fn(|r, c| reduced_jacobian[r][c]);
        let m3 = cl * jr;
        let singular = m3.svd(false, false).singular_values;
        let (smax, smin) = (singular.max(), singular.min());
        let condition = if smin > 0.0 {
            smax / smin
        } else {
            f64::INFINITY
        };
        if condition.is_nan() || condition > self.max_condition {
            return Err(SimError::IllConditioned {
                context: "C L_r(s, z) J_r(pan) of eq. (8.1)".into(),
                condition,
                limit: self.max_condition,
            });
        }
        let e = Vector3::from(self.task(state));
        let q = m3
            .lu()
            .solve(&(e * -self.lambda))
            .ok_or_else(|| SimError::IllConditioned {
                context: "C L_r(s, z) J_r(pan) of eq. (8.1)".into(),
                condition: f64::INFINITY,
                limit: self.max_condition,
            })?;
        Ok([q.x, q.y, q.z])
    }
}
