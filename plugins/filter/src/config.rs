//! The filter's settings and noise model, and the report of an update.

#[cfg(doc)]
use crate::Ekf;
use crate::FilterError;
use vislink_core::{CoreError, TwistMode};

/// The noise of a vision-based task (a scenario's `[noise]` table).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NoiseModel {
    /// Standard deviation of every measured component (a point's `X`, `Y`), pixels; the image
    /// noise is white and independent between components.
    pub features_px: f64,
    /// Relative standard deviation of the inputs: input `i`, held over a control period, is
    /// off by a constant error of standard deviation `inputs_rel · |q_dot_i|` (plus the
    /// filter's floor [`EkfConfig::input_floor`]), independent between periods and inputs.
    pub inputs_rel: f64,
    /// Relative standard deviation of the initial hidden components (a point's depth):
    /// `σ(z_i) = depth_rel · z_i` at [`Ekf::initialize`]. `None`: the hidden components are
    /// known exactly at the start (zero initial variance).
    pub depth_rel: Option<f64>,
}

impl NoiseModel {
    /// Checks that every level is finite and non-negative.
    ///
    /// # Errors
    /// [`FilterError::InvalidNoise`] naming the first offending field.
    pub fn validate(&self) -> Result<(), FilterError> {
        let fields = [
            ("features_px", Some(self.features_px)),
            ("inputs_rel", Some(self.inputs_rel)),
            ("depth_rel", self.depth_rel),
        ];
        for (what, value) in fields {
            if let Some(value) = value
                && !(value.is_finite() && value >= 0.0)
            {
                return Err(FilterError::InvalidNoise {
                    what,
                    value,
                    requirement: "must be finite and non-negative",
                });
            }
        }
        Ok(())
    }
}

/// The chi-square threshold with 2 degrees of freedom (a point's `X, Y`) that a consistent
/// innovation exceeds with probability `false_alarm`: `d² = −2 ln(false_alarm)` (the
/// chi-square distribution with 2 dof is exponential with mean 2). `chi_square_2dof(1e-3)`
/// is `13.82` (the 99.9 % gate). `false_alarm` must be in `(0, 1)` (else the result is not a
/// valid gate, which [`Ekf::new`] refuses). The one chi-square gate of the workspace: the
/// filter's fault test and the stream's association (a detection within probability `p` of
/// its track, `chi_square_2dof(1 − p)`) both use it.
pub fn chi_square_2dof(false_alarm: f64) -> f64 {
    -2.0 * false_alarm.ln()
}

/// The gate's test: whether a normalized innovation squared (a squared Mahalanobis distance)
/// `d2` is within the gate `gate`, `0 ≤ d² ≤ gate`. A statistic that is not a number (an
/// overflowing innovation, a degenerate covariance) or negative (a covariance that is not
/// positive definite) is outside. The one gate test of the workspace: the filter's fault
/// tests (a point outside is flagged and not fused) and the stream's association (a
/// detection outside is not a candidate) both use it.
///
/// ```
/// use vislink_filter::{chi_square_2dof, within_gate};
/// let gate = chi_square_2dof(1e-3);
/// assert!(within_gate(13.8, gate) && !within_gate(13.9, gate));
/// assert!(!within_gate(f64::NAN, gate) && !within_gate(-1e-9, gate));
/// ```
pub fn within_gate(d2: f64, gate: f64) -> bool {
    (0.0..=gate).contains(&d2)
}

/// Settings of an [`Ekf`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EkfConfig {
    /// Sub-steps `N` per control period (mean and transition alike).
    pub substeps: usize,
    /// Whether the twist is held over the period or re-evaluated at every sub-step.
    pub twist_mode: TwistMode,
    /// The fault gate: a group of measured components (a point's `X, Y`) whose normalized
    /// innovation squared exceeds it is flagged and not fused. It applies to every group
    /// whatever its size; for 2-dof groups see [`chi_square_2dof`].
    pub gate: f64,
    /// Absolute floor added to every input's standard deviation (input units: m/s, rad/s),
    /// so that a zero input still carries some uncertainty.
    pub input_floor: f64,
    /// Whether the covariance of the hidden components (a point's depth `z`) is kept in
    /// inverse coordinates `ρ = 1/z` (the filter's mean stays `z`). A point's image motion is
    /// linear in `1/z` (math §1.2), so the update in `ρ` is exact for the depth where one
    /// in `z` overshoots; with a depth 50 % wrong the difference decides convergence. Needs
    /// positive hidden components.
    pub inverse_depth: bool,
}

impl Default for EkfConfig {
    /// `N = 10`, varying twist, the 99.9 % gate for 2 dof (13.82), input floor `1e-4`,
    /// inverse depth.
    fn default() -> Self {
        EkfConfig {
            substeps: 10,
            twist_mode: TwistMode::Varying,
            gate: chi_square_2dof(1e-3),
            input_floor: 1e-4,
            inverse_depth: true,
        }
    }
}

impl EkfConfig {
    /// Checks the settings: at least one sub-step, a finite positive gate, a finite
    /// non-negative input floor.
    ///
    /// # Errors
    /// [`CoreError::ZeroSubsteps`] or [`FilterError::InvalidSetting`] naming the setting.
    pub fn validate(&self) -> Result<(), FilterError> {
        if self.substeps == 0 {
            return Err(CoreError::ZeroSubsteps.into());
        }
        if !(self.gate.is_finite() && self.gate > 0.0) {
            return Err(FilterError::InvalidSetting {
                what: "gate",
                value: self.gate,
                requirement: "must be finite and positive",
            });
        }
        if !(self.input_floor.is_finite() && self.input_floor >= 0.0) {
            return Err(FilterError::InvalidSetting {
                what: "input_floor",
                value: self.input_floor,
                requirement: "must be finite and non-negative",
            });
        }
        Ok(())
    }
}

/// The outcome of one [`Ekf::update`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct UpdateReport {
    /// Normalized innovation squared `d² = νᵀ S⁻¹ ν` of the fused components (the groups not
    /// flagged), dimensionless.
    pub nis: f64,
    /// Its degrees of freedom: the number of fused components.
    pub dof: usize,
    /// Whether some group was flagged as a fault (its NIS over [`EkfConfig::gate`]).
    pub fault: bool,
    /// Number of groups flagged.
    pub flagged: usize,
    /// The first flagged group, if any (for points: the point index).
    pub first_flagged: Option<usize>,
}
