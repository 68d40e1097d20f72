//! Accuracy and task metrics of a closed-loop run (the paper's Table 1 and more).

use serde::ser::SerializeMap;
use serde::{Serialize, Serializer};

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

/// The metrics of one closed-loop run, as written to `summary.json` (architecture, "Command line").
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
    /// Largest `|q_dot_i|` applied, per input (the Super-Scout's `|v|` m/s, `|ω|`, `|ϖ|`
    /// rad/s).
    pub max_inputs: Vec<f64>,
    /// Control periods in which the inputs were saturated.
    pub saturated_steps: usize,
    /// `max_k ‖s_k − s_k^ref‖`, pixels: how far the true features stray from those of the
    /// same task run with an image at every step (the reference run), i.e. how well the
    /// failure is hidden from the task. NaN without a reference.
    pub deviation_px: f64,
    /// The ellipse reconstructed alongside (scenario `[reconstruct] feature = "ellipse"`,
    /// a scheme's run only; absent from JSON otherwise).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub ellipse: Option<EllipseMetrics>,
    /// The moments reconstructed alongside (`[reconstruct] feature = "moments"`, a scheme's
    /// run only; absent from JSON otherwise).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub moments: Option<MomentMetrics>,
    /// A registered feature reconstructed alongside (`[reconstruct] feature = "<name>"`, a
    /// scheme's run only; absent from JSON otherwise).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub feature: Option<FeatureMetrics>,
    /// The noise metrics (a scenario with a `[noise]` table; absent from JSON otherwise).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub noise: Option<NoiseMetrics>,
}

/// The metrics of a run with noisy images and odometry. Image errors are the RMS
/// over the points of `‖(X_i, Y_i) − (X̃_i, Ỹ_i)‖` (pixels) at a control instant, averaged
/// over the instants named; NaN (`null`) without such instants.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct NoiseMetrics {
    /// Mean over the instants without image of the reconstruction's RMS image error (the
    /// estimate the controller runs on, before any re-anchoring), pixels.
    pub during_rms_px: f64,
    /// Mean over the instants with an image, after the first image loss, of the RMS image
    /// error of the features the controller runs on: the noisy image for a plain scheme or
    /// a baseline, the filter's estimate fused with it for `ekf`, pixels.
    pub after_rms_px: f64,
    /// Mean over the instants with an image before the first loss of the same error,
    /// pixels (how much a method removes of the image noise).
    pub before_rms_px: f64,
    /// Largest relative depth error `max_i |z_i − z̃_i| / z_i` of the estimate at the first
    /// instant without image (how far the depth has converged when the image is lost); NaN
    /// without image loss.
    pub depth_rel_error_at_loss: f64,
    /// The control steps at which the innovation test flagged a fault (`ekf` only; empty
    /// otherwise).
    pub flagged_steps: Vec<usize>,
}

/// Std and max over the failure window of `|E_i − Ẽ_i|` (i = 1..5; `E1, E2` without unit,
/// `E3, E4` px, `E5` px²) and of ε_El = `max_j |residual of Ẽ at (X̃_j, Ỹ_j)|` (px²), the
/// paper's Table 2 (eq. 28 with math §10's absolute value). In JSON: `E1_std, E1_max,
/// .., E5_max, eps_std, eps_max` (NaN as `null`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EllipseErrors {
    /// Std of `|E_i − Ẽ_i|`, i = 1..5.
    pub e_std: [f64; 5],
    /// Max of `|E_i − Ẽ_i|`, i = 1..5.
    pub e_max: [f64; 5],
    /// Std of ε_El, px².
    pub eps_std: f64,
    /// Max of ε_El, px².
    pub eps_max: f64,
}

impl EllipseErrors {
    /// From the statistics of `|E1 − Ẽ1|, .., |E5 − Ẽ5|, ε_El`.
    pub fn from_statistics(stats: &[Statistic; 6]) -> Self {
        EllipseErrors {
            e_std: std::array::from_fn(|i| stats[i].std()),
            e_max: std::array::from_fn(|i| stats[i].max()),
            eps_std: stats[5].std(),
            eps_max: stats[5].max(),
        }
    }
}

impl Serialize for EllipseErrors {
    fn serialize<S: Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        let mut map = serializer.serialize_map(Some(12))?;
        for i in 0..5 {
            map.serialize_entry(&format!("E{}_std", i + 1), &self.e_std[i])?;
            map.serialize_entry(&format!("E{}_max", i + 1), &self.e_max[i])?;
        }
        map.serialize_entry("eps_std", &self.eps_std)?;
        map.serialize_entry("eps_max", &self.eps_max)?;
        map.end()
    }
}

/// The ellipse reconstructed in a run (the paper's Table 2), by two routes from the same
/// estimator: Algorithm 1's integrated `Ẽ`, and the conic re-fitted through the estimator's
/// propagated points (`EllipseQuadric::through_points`).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct EllipseMetrics {
    /// Points in the feature's state.
    pub points: usize,
    /// Steps measured (the failure window, or until `failed`).
    pub window_steps: usize,
    /// Algorithm 1: `Ẽ` integrated with its rates.
    pub integrated: EllipseErrors,
    /// The points propagated, the ellipse re-fitted through them.
    pub refit: EllipseErrors,
    /// Why the feature's estimator stopped, if it did.
    pub failed: Option<String>,
    /// Why the re-fit was refused, if it was.
    pub refit_failed: Option<String>,
}

/// Std and max over the failure window of `|m00 − m̃00|` (px²), `|Xg − X̃g|`,
/// `|Yg − Ỹg|` (px), the paper's Table 3.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct MomentErrors {
    /// Std of `|m00 − m̃00|`, px².
    pub m00_std: f64,
    /// Max of `|m00 − m̃00|`, px².
    pub m00_max: f64,
    /// Std of `|Xg − X̃g|`, px.
    pub xg_std: f64,
    /// Max of `|Xg − X̃g|`, px.
    pub xg_max: f64,
    /// Std of `|Yg − Ỹg|`, px.
    pub yg_std: f64,
    /// Max of `|Yg − Ỹg|`, px.
    pub yg_max: f64,
}

impl MomentErrors {
    /// From the statistics of `|m00 − m̃00|, |Xg − X̃g|, |Yg − Ỹg|`.
    pub fn from_statistics(stats: &[Statistic; 3]) -> Self {
        MomentErrors {
            m00_std: stats[0].std(),
            m00_max: stats[0].max(),
            xg_std: stats[1].std(),
            xg_max: stats[1].max(),
            yg_std: stats[2].std(),
            yg_max: stats[2].max(),
        }
    }
}

/// The errors of a registered feature reconstructed alongside the points
/// ([`crate::reconstruct`]): `|ψ_i − ψ̃_i|` per component over the steps without image.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct FeatureMetrics {
    /// The feature's registered name.
    pub feature: String,
    /// Points on the target the feature is seen from.
    pub points: usize,
    /// Steps without image (or until `failed`).
    pub window_steps: usize,
    /// The components' names.
    pub components: Vec<String>,
    /// Standard deviation of each component's error (its units).
    pub std: Vec<f64>,
    /// Largest error of each component.
    pub max: Vec<f64>,
    /// What stopped the feature's estimator, if it stopped.
    pub failed: Option<String>,
}

/// The moments reconstructed in a run (the paper's Table 3, Algorithm 2).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct MomentMetrics {
    /// Contour points in the feature's state.
    pub points: usize,
    /// Steps measured (the failure window, or until `failed`).
    pub window_steps: usize,
    /// The moments of the polygon of the reconstructed points against those of the polygon
    /// of the true points (math §6.3 caveat).
    pub reconstruction: MomentErrors,
    /// The polygon of the true points against the true image ellipse (area `m00`, centre):
    /// the error of the polygon approximation itself, the same for every scheme.
    pub polygon_vs_ellipse: MomentErrors,
    /// Why the feature's estimator stopped, if it did.
    pub failed: Option<String>,
}
