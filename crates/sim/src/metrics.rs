//! Accuracy and task metrics of a closed-loop run (the paper's Table 1 and more).

use serde::Serialize;

/// Running mean, standard deviation (population) and maximum of a sample of non-negative
/// numbers, by Welford's update (no allocation, stable).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Statistic {
    count: usize,
    mean: f64,
    m2: f64,
    max: f64,
}

impl Statistic {
    /// Adds one sample.
    pub fn add(&mut self, x: f64) {
        self.count += 1;
        let delta = x - self.mean;
        self.mean += delta / self.count as f64;
        self.m2 += delta * (x - self.mean);
        self.max = if self.count == 1 { x } else { self.max.max(x) };
    }

    /// Number of samples.
    pub fn count(&self) -> usize {
        self.count
    }

    /// Mean; NaN without samples.
    pub fn mean(&self) -> f64 {
        if self.count == 0 { f64::NAN } else { self.mean }
    }

    /// Population standard deviation `sqrt(Σ (x − mean)² / count)`; NaN without samples.
    ///
    /// ```
    /// let mut s = vislink_sim::metrics::Statistic::default();
    /// for x in [1.0, 2.0, 3.0, 4.0] { s.add(x); }
    /// assert!((s.std() - 1.25f64.sqrt()).abs() < 1e-15);
    /// assert_eq!(s.max(), 4.0);
    /// ```
    pub fn std(&self) -> f64 {
        if self.count == 0 {
            f64::NAN
        } else {
            (self.m2 / self.count as f64).sqrt()
        }
    }

    /// Maximum; NaN without samples.
    pub fn max(&self) -> f64 {
        if self.count == 0 { f64::NAN } else { self.max }
    }
}

/// The metrics of one closed-loop run, as written to `summary.json` (DESIGN.md).
///
/// The reconstruction errors are taken at the control instants `t_k` without image (the
/// failure window): `‖s_k − s̃_k‖` over all points' `(X, Y)` in pixels, `‖z_k − z̃_k‖`
/// over all depths in millimetres, `s̃` being what the controller would use (the
/// reconstruction, or the held frame for a baseline). Statistics of an empty window are
/// NaN (`null` in JSON).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Metrics {
    /// Scheme or baseline name.
    pub scheme: String,
    /// Standard deviation of `‖s − s̃‖` over the failure window, pixels.
    pub s_std_px: f64,
    /// Maximum of `‖s − s̃‖` over the failure window, pixels.
    pub s_max_px: f64,
    /// Standard deviation of `‖z − z̃‖` over the failure window, millimetres.
    pub z_std_mm: f64,
    /// Maximum of `‖z − z̃‖` over the failure window, millimetres.
    pub z_max_mm: f64,
    /// Control instants in the failure window.
    pub window_steps: usize,
    /// `‖s − s*‖` at the start, pixels (true features).
    pub initial_error_px: f64,
    /// `‖s − s*‖` at the end of the run (or where it stopped), pixels.
    pub final_error_px: f64,
    /// Whether the run went to the end and `final_error_px` is within the scenario's
    /// tolerance.
    pub converged: bool,
    /// How the run ended: `converged`, `not converged`, or what stopped it.
    pub outcome: String,
    /// Time reached, seconds.
    pub end_time_s: f64,
    /// Largest `|v|` (m/s), `|ω|`, `|ϖ|` (rad/s) applied.
    pub max_inputs: [f64; 3],
    /// Control periods in which the inputs were saturated.
    pub saturated_steps: usize,
    /// `max_k ‖s_k − s_k^ref‖`, pixels: how far the true features stray from those of the
    /// same task run with an image at every step (the reference run), i.e. how well the
    /// failure is hidden from the task. NaN without a reference.
    pub deviation_px: f64,
}
