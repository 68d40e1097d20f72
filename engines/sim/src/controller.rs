//! The image-based visual-servoing controller of the paper (its eqs. 24 and 25; math §8),
//! for any robot, with the blending switch σ and the input saturations of a real robot.
//!
//! With `s = (X_1, Y_1, ..., X_n, Y_n)` (pixels), depths `z`, the robot's twist components
//! `a` (those its inputs can produce, [`Kinematics::twist_components`]: `Vx, Vz, Ωy` for the
//! Super-Scout), the reduced interaction matrix `L_r(s, z)` (the columns `a` of the points'
//! `L_X`, `L_Y` rows, 2n × k), the reduced robot Jacobian `J_r(q)` (rows `a` of `J(q)`,
//! k × m) and the combination matrix `C = L_r(s*, z*)⁺` (k × 2n, Moore–Penrose), the task
//! `e = C (s − s*)` decays as `ė = −λ e` under
//!
//! ```text
//! q_dot(s, z, q) = −λ (C L_r(s, z) J_r(q))⁻¹ C (s − s*)          (math eq. 8.1)
//! ```
//!
//! (the pseudo-inverse when `C L_r J_r` is not square: the least-squares inputs of minimum
//! norm, for a robot with fewer inputs than twist components or with inputs that produce the
//! same motion, e.g. a base's turn and a pan). During a camera failure the global controller is
//! `q_dot = (1 − σ) q_dot(s, z, q) + σ q_dot(s̃, z̃, q)` (the paper's eq. 25), `σ = 1` while
//! the image is lost; [`Sigma`] says how σ returns to 0 when it comes back.

use crate::SimError;
use nalgebra::{DMatrix, DVector, Matrix3, Vector3};
use vislink_core::{Feature, Kinematics};
use vislink_features::Points;

/// The largest condition number of `C L_r J_r` (and of `L_r(s*, z*)`) the controller
/// accepts by default.
pub const DEFAULT_MAX_CONDITION: f64 = 1e8;

/// Limits on the robot's inputs, one per input (`|v| ≤ 1` m/s, `|ω| ≤ 0.6` rad/s, ...).
///
/// [`apply`](Saturation::apply) scales the whole input vector by one factor so that every
/// component is within its limit: the direction of `q_dot` (hence of the camera's motion)
/// is kept, only its speed is reduced.
#[derive(Debug, Clone, PartialEq)]
pub struct Saturation {
    /// The largest `|q_dot_i|` of every input, in its units.
    pub limits: Vec<f64>,
}

impl Saturation {
    /// No limits on `inputs` inputs.
    pub fn none(inputs: usize) -> Saturation {
        Saturation {
            limits: vec![f64::INFINITY; inputs],
        }
    }

    /// Scales `q_dot` in place by `min(1, min_i limit_i / |q_dot_i|)`; whether it was scaled.
    ///
    /// ```
    /// use vislink_sim::controller::Saturation;
    /// let limits = Saturation { limits: vec![1.0, 0.5, 0.5] };
    /// let mut q = [0.5, 1.0, -0.25];
    /// assert!(limits.apply(&mut q));
    /// assert_eq!(q, [0.25, 0.5, -0.125]);
    /// ```
    pub fn apply(&self, q_dot: &mut [f64]) -> bool {
        let factor = q_dot
            .iter()
            .zip(&self.limits)
            .map(|(q, &l)| if q.abs() > l { l / q.abs() } else { 1.0 })
            .fold(1.0f64, f64::min);
        if factor < 1.0 {
            q_dot.iter_mut().for_each(|q| *q *= factor);
            true
        } else {
            false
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

/// `out = (1 − σ) measured + σ reconstructed`, the paper's eq. (25).
pub fn blend(sigma: f64, measured: &[f64], reconstructed: &[f64], out: &mut [f64]) {
    for ((o, m), r) in out.iter_mut().zip(measured).zip(reconstructed) {
        *o = (1.0 - sigma) * m + sigma * r;
    }
}

/// The controller of math eq. (8.1) for `n` points seen by a camera on a robot.
///
/// Built once from the goal state `(X*_i, Y*_i, z*_i)` and the robot's twist components:
/// `C = L_r(s*, z*)⁺` is computed by SVD and kept; [`inputs`](Ibvs::inputs) then allocates
/// nothing.
#[derive(Debug, Clone)]
pub struct Ibvs {
    points: Points,
    goal: Vec<f64>,
    /// The twist components the robot produces (columns of `L_r`, rows of `J_r`).
    components: Vec<usize>,
    /// `C`, row-major k × 2n.
    combination: Vec<f64>,
    lambda: f64,
    max_condition: f64,
    interaction: Vec<f64>,
    /// `J(q)`, 6 × m.
    jacobian: Vec<f64>,
}

impl Ibvs {
    /// The controller with gain `lambda` (1/s) driving `points` to the goal state
    /// `goal_state = (X*_1, Y*_1, z*_1, ...)` (pixels, metres), for a robot producing the
    /// twist components `components` ([`Kinematics::twist_components`]) with `inputs`
    /// inputs.
    ///
    /// # Errors
    /// An invalid goal state (length, finiteness, depth), a gain that is not finite and
    /// positive, no twist component, or [`SimError::IllConditioned`] if `L_r(s*, z*)` has not
    /// full column rank (e.g. fewer than two points, or all points on one vertical line).
    pub fn new(
        points: Points,
        goal_state: &[f64],
        lambda: f64,
        components: [bool; 6],
        inputs: usize,
    ) -> Result<Self, SimError> {
        points.check_state(goal_state)?;
        if !(lambda.is_finite() && lambda > 0.0) {
            return Err(vislink_core::CoreError::InvalidParameter {
                what: "controller gain lambda (1/s)",
                value: lambda,
                requirement: "must be finite and positive",
            }
            .into());
        }
        let components: Vec<usize> = (0..6).filter(|&c| components[c]).collect();
        let k = components.len();
        let n = points.count();
        let mut interaction = vec![0.0; 18 * n];
        points.interaction(goal_state, &mut interaction)?;
        let lr = DMatrix::from_fn(2 * n, k, |row, col| {
            interaction[6 * (3 * (row / 2) + row % 2) + components[col]]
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
        if k == 0 || 2 * n < k || condition.is_nan() || condition > DEFAULT_MAX_CONDITION {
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
        let combination = (0..k)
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
            components,
            combination,
            lambda,
            max_condition: DEFAULT_MAX_CONDITION,
            interaction,
            jacobian: vec![0.0; 6 * inputs],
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

    /// The task `e = C (s − s*)` for a points-with-depth state (its depths are ignored),
    /// written into `out` (k entries).
    pub fn task(&self, state: &[f64], out: &mut [f64]) {
        let m = self.goal.len();
        for (r, e) in out.iter_mut().enumerate().take(self.components.len()) {
            let row = &self.combination[r * m..(r + 1) * m];
            *e = state
                .chunks_exact(3)
                .flat_map(|p| [p[0], p[1]])
                .zip(&self.goal)
                .zip(row)
                .map(|((s, g), c)| c * (s - g))
                .sum();
        }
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

    /// The inputs `q_dot` of math eq. (8.1) for the points-with-depth state `state`
    /// (measured or reconstructed) and the robot `kinematics` at configuration `q`, written
    /// into `out`. No saturation is applied.
    ///
    /// # Errors
    /// An invalid state (e.g. a depth not positive), or [`SimError::IllConditioned`] if
    /// `C L_r(s, z) J_r(q)` is singular or its condition number exceeds
    /// [`DEFAULT_MAX_CONDITION`]. Allocates nothing when `C L_r J_r` is 3 × 3 (the
    /// Super-Scout's).
    pub fn inputs(
        &mut self,
        state: &[f64],
        kinematics: &dyn Kinematics,
        q: &[f64],
        out: &mut [f64],
    ) -> Result<(), SimError> {
        self.points.check_state(state)?;
        self.points.interaction(state, &mut self.interaction)?;
        kinematics.jacobian(q, &mut self.jacobian)?;
        let inputs = out.len();
        let m = self.goal.len();
        let k = self.components.len();
        // C L_r(s, z): k x k.
        let cl = |r: usize, col: usize| {
            let row = &self.combination[r * m..(r + 1) * m];
            let mut sum = 0.0;
            for (j, c) in row.iter().enumerate() {
                sum += c * self.interaction[6 * (3 * (j / 2) + j % 2) + self.components[col]];
            }
            sum
        };
        let jr = |r: usize, c: usize| self.jacobian[self.components[r] * inputs + c];
        let ill = |condition: f64, limit: f64| SimError::IllConditioned {
            context: "C L_r(s, z) J_r(q) of eq. (8.1)".into(),
            condition,
            limit,
        };
        let condition_of = |singular: &[f64]| {
            let (smax, smin) = singular
                .iter()
                .fold((0.0f64, f64::INFINITY), |(a, b), &s| (a.max(s), b.min(s)));
            if smin > 0.0 {
                smax / smin
            } else {
                f64::INFINITY
            }
        };
        let mut e = [0.0; 6];
        self.task(state, &mut e);
        if k == 3 && inputs == 3 {
            let m3 = Matrix3::from_fn(cl) * Matrix3::from_fn(jr);
            let singular = m3.svd(false, false).singular_values;
            let condition = condition_of(singular.as_slice());
            if condition.is_nan() || condition > self.max_condition {
                return Err(ill(condition, self.max_condition));
            }
            let e = Vector3::new(e[0], e[1], e[2]);
            let q = m3
                .lu()
                .solve(&(e * -self.lambda))
                .ok_or_else(|| ill(f64::INFINITY, self.max_condition))?;
            out.copy_from_slice(q.as_slice());
            return Ok(());
        }
        // Not square: the least-squares inputs of minimum norm, the directions of `C L_r J_r`
        // whose singular value is below `1 / max_condition` of the largest left out (inputs
        // that produce the same motion, e.g. a base's turn and a pan, share it).
        let m_full = DMatrix::from_fn(k, k, cl) * DMatrix::from_fn(k, inputs, jr);
        let svd = m_full.svd(true, true);
        let largest = svd.singular_values.iter().fold(0.0f64, |a, &s| a.max(s));
        if !(largest.is_finite() && largest > 0.0) {
            return Err(ill(
                condition_of(svd.singular_values.as_slice()),
                self.max_condition,
            ));
        }
        let rhs = DVector::from_iterator(k, e[..k].iter().map(|x| x * -self.lambda));
        let q = svd
            .solve(&rhs, largest / self.max_condition)
            .map_err(|_| ill(f64::INFINITY, self.max_condition))?;
        out.copy_from_slice(q.as_slice());
        Ok(())
    }
}
