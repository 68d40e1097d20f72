//! An extended Kalman filter over the vision/motion link `ψ_dot = L(ψ) J(q) q_dot`: noisy
//! image measurements, noisy odometry, an unknown depth and a fault test on the innovations
//! (issue 11, "beyond the paper").
//!
//! The filter's state is the feature state `ψ` of any [`Feature`] (for
//! [`Points`](https://docs.rs/vislink-features): `X_i, Y_i` in pixels, `z_i` in metres), seen
//! by a camera on any [`Kinematics`], and it is advanced by any [`Integrator`] — the same
//! traits as the plain [`Estimator`](vislink_core::Estimator), so every plug-in works here.
//!
//! * [`Ekf::predict`] integrates the mean over one control period with the caller's scheme
//!   (`N` sub-steps, as Algorithm 4), and propagates the covariance `P` by the transition
//!   `Φ` of the linearized link, built alongside with the same sub-steps, plus the effect of
//!   the held inputs' noise.
//! * [`Ekf::update`] fuses an image (the [`ComponentKind::Measured`] components) with the
//!   standard EKF update in Joseph form, after testing every group of components (a point's
//!   `X, Y`) by its normalized innovation squared: a group over the gate is flagged as a
//!   fault and not fused.
//!
//! ```
//! use vislink_core::Camera;
//! use vislink_features::Points;
//! use vislink_filter::{Ekf, EkfConfig, NoiseModel};
//! use vislink_integrators::Rk4;
//! use vislink_superscout::SuperScout;
//!
//! let points = Points::new(Camera::new(800.0)?, 1);
//! let robot = SuperScout::new(0.1, 0.05, 0.02, 0.5)?;
//! let noise = NoiseModel { features_px: 0.5, inputs_rel: 0.02, depth_rel: Some(0.5) };
//! let mut ekf = Ekf::new(
//!     Box::new(points),
//!     Box::new(robot),
//!     Box::new(Rk4::new()),
//!     EkfConfig::default(),
//!     noise,
//! )?;
//! // One point at (40, −20) px, its depth guessed at 6 m ± 50 %.
//! ekf.initialize(0.0, &[40.0, -20.0, 6.0], &[0.0, 0.0, 0.0, 0.0])?;
//! ekf.predict(&[0.5, 0.1, 0.0], 0.05)?; // v (m/s), ω, ϖ (rad/s) for 50 ms
//! assert!(ekf.std_dev(0).unwrap() > 0.5); // the motion added uncertainty
//! let predicted = ekf.state().to_vec();
//! // An image 0.3 px from the prediction is fused...
//! let report = ekf.update(&[predicted[0] + 0.3, predicted[1], 0.0], None)?;
//! assert!(!report.fault && report.dof == 2);
//! assert!(ekf.std_dev(0).unwrap() < 0.5);
//! // ...one 50 px away is flagged as a fault and not fused.
//! let before = ekf.state().to_vec();
//! let report = ekf.update(&[before[0] + 50.0, before[1], 0.0], None)?;
//! assert!(report.fault && report.first_flagged == Some(0));
//! assert_eq!(ekf.state(), &before[..]);
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```
//!
//! Everything is allocated in [`Ekf::new`]; `predict` and `update` allocate nothing. The
//! matrices are dense row-major `Vec<f64>` (the transition is kept in the feature's
//! Jacobian blocks), which is right for the tens of states of a point target.

#![forbid(unsafe_code)]

mod error;
mod linalg;

pub use error::FilterError;

use vislink_core::{
    ComponentKind, CoreError, Estimator, EstimatorConfig, Feature, Integrator, Kinematics,
    MeasurementReport, Reconstructor, SubStep, SubStepObserver, TwistMode,
};

/// The noise of a vision-based task (the future `[noise]` table of a scenario).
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
/// valid gate, which [`Ekf::new`] refuses).
pub fn chi_square_2dof(false_alarm: f64) -> f64 {
    -2.0 * false_alarm.ln()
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
    fn validate(&self) -> Result<(), FilterError> {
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

/// An extended Kalman filter of a feature state `ψ` seen by a camera on a robot.
///
/// **Prediction** over a control period `[t_k, t_k + Ts)` with held inputs `q_dot_k`: the mean
/// is integrated by the caller's scheme in `N` sub-steps of `h = Ts / N` (as the plain
/// estimator). After every sub-step `[t_n, t_n + h]` the filter evaluates, at the midpoint
/// `(t_n + h/2, (ψ_n + ψ_{n+1})/2)`, `A = ∂φ/∂ψ` ([`System::rate_jacobian`](vislink_core::System::rate_jacobian), in the
/// feature's blocks) and `G = ∂φ/∂q_dot = L(ψ) J(q)` ([`Feature::interaction`],
/// [`Kinematics::jacobian`] at the configuration advanced to that instant), and accumulates
///
/// ```text
/// Φ ← (I + h A + h² A²/2 + h³ A³/6) Φ,    Γ ← (I + h A + h² A²/2 + h³ A³/6) Γ + h (I + h A/2) G
/// ```
///
/// so that `Φ ≈ ∂ψ_{k+1}/∂ψ_k` and `Γ ≈ ∂ψ_{k+1}/∂q_dot_k` (the variational equations
/// `Φ_dot = A Φ`, `Γ_dot = A Γ + G` by a midpoint exponential: second order in `h` over the
/// period; the tests check `Φ` against central differences of the scheme's prediction).
/// `Φ` keeps the feature's block-diagonal layout (a point's depth and image position move
/// independently of the other points for a given motion); `Γ` is dense (the common motion
/// correlates every point). The covariance becomes `P ← Φ P Φᵀ + Γ Σ_u Γᵀ`,
/// `Σ_u = diag(σ_i²)`, `σ_i = inputs_rel |q_dot_i| + input_floor`. This is exact for the
/// noise model ([`NoiseModel::inputs_rel`]: an input error *held* over the period, as an
/// odometry error is), where the white-noise form `G Σ Gᵀ h` per sub-step would
/// underestimate it by the factor `h / Ts`. With [`EkfConfig::inverse_depth`] the
/// covariance is kept in the coordinates `w` where the hidden components are inverted
/// (`ρ = 1/z`): `Φ` and `Γ` are mapped by `T = diag(dw/dψ)` at both ends of the period, and
/// [`covariance`](Ekf::covariance) maps `P` back to `ψ` (first order).
///
/// **Update** with an image: `H` selects the measured components (optionally masked),
/// `R = features_px² I`. The measured components are grouped by the feature's Jacobian blocks
/// (a point's `X, Y`); each group `g` is first tested alone, `d_g² = ν_gᵀ S_g⁻¹ ν_g` with
/// `S_g = P_gg + R_g`; a group over the gate is **flagged and not fused**: its own
/// measurement is ignored, so its state moves only through its correlation with the fused
/// groups (the common motion) and its variance is not reduced by it. The remaining components are fused at once:
/// `K = P Hᵀ S⁻¹`, `ψ ← ψ + K ν`, and `P ← (I − K H) P (I − K H)ᵀ + K R Kᵀ` (Joseph form,
/// which keeps `P` symmetric positive semi-definite).
pub struct Ekf {
    /// The mean: the plain estimator of the feature, the robot and the scheme, predicted
    /// sub-step by sub-step so that the filter linearizes along it.
    mean: Estimator,
    config: EkfConfig,
    noise: NoiseModel,
    dim: usize,
    udim: usize,
    /// The updated state, before it is handed to the mean.
    work: Vec<f64>,
    /// Every component: the mask of an update's re-anchoring of the mean.
    all: Vec<bool>,
    sub_configuration: Vec<f64>,
    /// Jacobian blocks `(offset, size)` and each block's offset in the block storage.
    blocks: Vec<(usize, usize, usize)>,
    jacobian: Vec<f64>,
    transition: Vec<f64>,
    step_block: Vec<f64>,
    block_tmp: Vec<f64>,
    interaction: Vec<f64>,
    robot_jacobian: Vec<f64>,
    input_gain: Vec<f64>,
    gamma: Vec<f64>,
    gamma_tmp: Vec<f64>,
    input_var: Vec<f64>,
    /// The covariance in the filter's coordinates `w` (hidden components inverted if
    /// `inverse_depth`), and in the state's `ψ` (what [`Ekf::covariance`] shows).
    p: Vec<f64>,
    p_tmp: Vec<f64>,
    p_state: Vec<f64>,
    /// `dw_i/dψ_i` at the current state and at the start of a prediction.
    scale: Vec<f64>,
    scale_start: Vec<f64>,
    hidden: Vec<bool>,
    mid: Vec<f64>,
    /// Measured components grouped by block: `groups[g] = (start, len)` into `measured`.
    measured: Vec<usize>,
    groups: Vec<(usize, usize)>,
    group_nis: Vec<f64>,
    group_flagged: Vec<bool>,
    selected: Vec<usize>,
    s: Vec<f64>,
    kt: Vec<f64>,
    innovation: Vec<f64>,
    solved: Vec<f64>,
}

impl Ekf {
    /// A filter of `feature` seen by a camera on `kinematics`, its mean integrated by
    /// `integrator` (any scheme, e.g. `vislink_tools::schemes::by_name("rk4")`).
    ///
    /// # Errors
    /// An invalid `noise` or `config` ([`FilterError::InvalidNoise`],
    /// [`FilterError::InvalidSetting`], zero sub-steps), or a feature whose Jacobian layout
    /// does not cover its state.
    pub fn new(
        feature: Box<dyn Feature>,
        kinematics: Box<dyn Kinematics>,
        integrator: Box<dyn Integrator>,
        config: EkfConfig,
        noise: NoiseModel,
    ) -> Result<Self, FilterError> {
        noise.validate()?;
        config.validate()?;
        let dim = feature.dim();
        let udim = kinematics.input_dim();
        let qdim = kinematics.configuration_dim();
        let layout = feature.jacobian_layout();
        layout.check(dim)?;
        let mut blocks = Vec::new();
        let mut storage = 0;
        layout.for_each_block(dim, |offset, size| {
            blocks.push((offset, size, storage));
            storage += size * size;
        });
        let max_block = blocks.iter().map(|b| b.1).max().unwrap_or(0);
        let mut measured = Vec::with_capacity(dim);
        let mut groups = Vec::new();
        for &(offset, size, _) in &blocks {
            let start = measured.len();
            measured.extend(
                (offset..offset + size)
                    .filter(|&i| feature.component_kind(i) == ComponentKind::Measured),
            );
            if measured.len() > start {
                groups.push((start, measured.len() - start));
            }
        }
        let hidden = (0..dim)
            .map(|i| feature.component_kind(i) == ComponentKind::Hidden)
            .collect();
        let ngroups = groups.len();
        let mean = Estimator::new(
            feature,
            kinematics,
            integrator,
            EstimatorConfig {
                substeps: config.substeps,
                twist_mode: config.twist_mode,
            },
        )?;
        Ok(Ekf {
            mean,
            config,
            noise,
            dim,
            udim,
            work: vec![0.0; dim],
            all: vec![true; dim],
            sub_configuration: vec![0.0; qdim],
            blocks,
            jacobian: vec![0.0; storage],
            transition: vec![0.0; storage],
            step_block: vec![0.0; 3 * max_block * max_block],
            block_tmp: vec![0.0; max_block * dim.max(max_block)],
            interaction: vec![0.0; 6 * dim],
            robot_jacobian: vec![0.0; 6 * udim],
            input_gain: vec![0.0; dim * udim],
            gamma: vec![0.0; dim * udim],
            gamma_tmp: vec![0.0; max_block * udim],
            input_var: vec![0.0; udim],
            p: vec![0.0; dim * dim],
            p_tmp: vec![0.0; dim * dim],
            p_state: vec![0.0; dim * dim],
            scale: vec![1.0; dim],
            scale_start: vec![1.0; dim],
            hidden,
            mid: vec![0.0; dim],
            measured,
            groups,
            group_nis: vec![0.0; ngroups],
            group_flagged: vec![false; ngroups],
            selected: Vec::with_capacity(dim),
            s: vec![0.0; dim * dim],
            kt: vec![0.0; dim * dim],
            innovation: vec![0.0; dim],
            solved: vec![0.0; dim],
        })
    }

    /// The memory a filter of `feature` on a robot of `inputs` inputs holds, in bytes: the
    /// five dense `dim × dim` matrices of [`Ekf::new`] (the covariance in the filter's
    /// coordinates and in the state's, a scratch copy, the innovation covariance and the
    /// gain), the feature's Jacobian blocks and every `dim`-sized buffer. A tool checks it
    /// against its memory limit before it builds a filter: at `n` points (`dim = 3n`) the
    /// dense part is `360 n²` bytes, 36 GB at 10,000 points.
    pub fn memory_bytes(feature: &dyn Feature, inputs: usize) -> u64 {
        let dim = feature.dim() as u128;
        let (mut storage, mut max_block) = (0u128, 0u128);
        feature
            .jacobian_layout()
            .for_each_block(feature.dim(), |_, size| {
                storage += (size * size) as u128;
                max_block = max_block.max(size as u128);
            });
        let u = inputs as u128;
        let words = 5 * dim * dim
            + 2 * storage
            + 3 * max_block * max_block
            + max_block * dim.max(max_block)
            + dim * (6 + 2 * u + 12)
            + max_block * u;
        u64::try_from(8 * words).unwrap_or(u64::MAX)
    }

    /// Starts (or restarts) the filter at time `t` (s) from a state guess and the robot's
    /// configuration, with the diagonal covariance of the noise model: `features_px²` on the
    /// measured components, `(depth_rel · ψ_i)²` on the hidden ones (zero if `depth_rel` is
    /// `None`).
    ///
    /// # Errors
    /// A non-finite `t`, or an invalid state or configuration (named by component).
    pub fn initialize(
        &mut self,
        t: f64,
        state: &[f64],
        configuration: &[f64],
    ) -> Result<(), FilterError> {
        CoreError::check_finite("initial time", &[t])?;
        self.mean.feature().check_state(state)?;
        self.check_inverse(state)?;
        self.mean.initialize(t, state, configuration)?;
        self.p_state.fill(0.0);
        for (i, x) in state.iter().enumerate() {
            let sigma = match self.mean.feature().component_kind(i) {
                ComponentKind::Measured => self.noise.features_px,
                ComponentKind::Hidden => self.noise.depth_rel.unwrap_or(0.0) * x.abs(),
            };
            self.p_state[i * self.dim + i] = sigma * sigma;
        }
        self.load_state_covariance();
        Ok(())
    }

    /// Replaces the covariance `P` of the state `ψ` (`dim × dim`, row-major, state units
    /// squared), e.g. after [`initialize`](Ekf::initialize) with correlated initial errors.
    ///
    /// # Errors
    /// Not initialized, a wrong length, a non-finite or asymmetric entry (relative tolerance `1e-9`), or a
    /// negative diagonal entry.
    pub fn set_covariance(&mut self, covariance: &[f64]) -> Result<(), FilterError> {
        self.check_initialized()?;
        let n = self.dim;
        CoreError::check_len("covariance", n * n, covariance)?;
        for i in 0..n {
            for j in 0..n {
                let (a, b) = (covariance[i * n + j], covariance[j * n + i]);
                let requirement = if !a.is_finite() {
                    "must be finite"
                } else if i == j && a < 0.0 {
                    "a variance must be non-negative"
                } else if (a - b).abs() > 1e-9 * a.abs().max(b.abs()) {
                    "the covariance must be symmetric"
                } else {
                    continue;
                };
                return Err(FilterError::InvalidCovariance {
                    row: i,
                    column: j,
                    value: a,
                    requirement,
                });
            }
        }
        self.p_state.copy_from_slice(covariance);
        self.load_state_covariance();
        Ok(())
    }

    /// Replaces the robot's configuration by a measured one (e.g. the pan encoder reading
    /// logged at this instant), as [`Estimator::set_configuration`](vislink_core::Estimator)
    /// does for the plain estimator. The configuration is not part of the filter's state: it
    /// is taken as exact, and neither the state `ψ` nor its covariance `P` changes (the
    /// features' motion over the next period depends on it through `J(q)`). A configuration
    /// that differs from the current one restarts the scheme's history (a multistep
    /// scheme's past rates were evaluated along the old one).
    ///
    /// # Errors
    /// Not initialized, or an invalid configuration (named by component); on error nothing
    /// changes.
    pub fn set_configuration(&mut self, configuration: &[f64]) -> Result<(), FilterError> {
        self.check_initialized()?;
        Ok(self.mean.set_configuration(configuration)?)
    }

    /// Every entry of a covariance (row-major) finite, else [`CoreError::NonFinite`] naming
    /// the first entry that is not.
    fn check_covariance(what: &'static str, p: &[f64]) -> Result<(), FilterError> {
        match p.iter().position(|v| !v.is_finite()) {
            None => Ok(()),
            Some(index) => Err(CoreError::NonFinite {
                what,
                index,
                value: p[index],
            }
            .into()),
        }
    }

    /// With `inverse_depth`, the hidden components must be positive.
    fn check_inverse(&self, state: &[f64]) -> Result<(), FilterError> {
        if self.config.inverse_depth {
            for (index, (&z, &hidden)) in state.iter().zip(&self.hidden).enumerate() {
                if hidden && (z.is_nan() || z <= 0.0) {
                    return Err(CoreError::NonPositiveDepth { index, depth: z }.into());
                }
            }
        }
        Ok(())
    }

    /// `scale_i = dw_i/dψ_i` at `state`: `−1/ψ_i²` for an inverted hidden component, else 1.
    fn coordinate_scale(inverse: bool, hidden: &[bool], state: &[f64], scale: &mut [f64]) {
        for ((s, &h), &x) in scale.iter_mut().zip(hidden).zip(state) {
            *s = if inverse && h { -1.0 / (x * x) } else { 1.0 };
        }
    }

    /// `p ← T p_state T` at the current state (`T = diag(scale)`).
    fn load_state_covariance(&mut self) {
        Self::coordinate_scale(
            self.config.inverse_depth,
            &self.hidden,
            self.mean.state(),
            &mut self.scale,
        );
        let n = self.dim;
        for i in 0..n {
            for j in 0..n {
                self.p[i * n + j] = self.scale[i] * self.p_state[i * n + j] * self.scale[j];
            }
        }
    }

    /// `p_state ← T⁻¹ p T⁻¹` at the current state.
    fn refresh_state_covariance(&mut self) {
        Self::coordinate_scale(
            self.config.inverse_depth,
            &self.hidden,
            self.mean.state(),
            &mut self.scale,
        );
        let n = self.dim;
        for i in 0..n {
            for j in 0..n {
                self.p_state[i * n + j] = self.p[i * n + j] / (self.scale[i] * self.scale[j]);
            }
        }
    }

    /// The state estimate `ψ` (feature units: pixels, metres).
    pub fn state(&self) -> &[f64] {
        self.mean.state()
    }

    /// The covariance `P` of the state estimate `ψ`, `dim × dim` row-major (units of the
    /// components' product). With [`EkfConfig::inverse_depth`] the filter keeps it in inverse
    /// depth and this is its first-order image in `ψ` (`σ_z = z² σ_ρ`).
    pub fn covariance(&self) -> &[f64] {
        &self.p_state
    }

    /// The standard deviation `sqrt(P_ii)` of state component `index` (its units), or `None`
    /// for an index out of range.
    pub fn std_dev(&self, index: usize) -> Option<f64> {
        (index < self.dim).then(|| self.p_state[index * self.dim + index].max(0.0).sqrt())
    }

    /// The trace of `P` (sum of the variances; mixed units, for monitoring).
    pub fn covariance_trace(&self) -> f64 {
        (0..self.dim).map(|i| self.p_state[i * self.dim + i]).sum()
    }

    /// Total number of evaluations of `φ` by the scheme in the predictions since
    /// construction (a cost counter, as [`Estimator::evaluations`](vislink_core::Estimator)).
    pub fn evaluations(&self) -> u64 {
        self.mean.evaluations()
    }

    /// The filter's time, seconds.
    pub fn time(&self) -> f64 {
        self.mean.time()
    }

    /// The robot's configuration at [`time`](Ekf::time).
    pub fn configuration(&self) -> &[f64] {
        self.mean.configuration()
    }

    /// The feature.
    pub fn feature(&self) -> &dyn Feature {
        self.mean.feature()
    }

    /// The noise model.
    pub fn noise(&self) -> &NoiseModel {
        &self.noise
    }

    /// The number of groups of measured components (for points: the number of points).
    pub fn group_count(&self) -> usize {
        self.groups.len()
    }

    /// The state components of measured group `group` (for point `i`: `3i, 3i + 1`), or
    /// `None` for a group out of range.
    pub fn group_components(&self, group: usize) -> Option<&[usize]> {
        let &(start, len) = self.groups.get(group)?;
        Some(&self.measured[start..start + len])
    }

    /// Every group's normalized innovation squared at the last update (0 for a group that was
    /// masked out entirely).
    pub fn group_nis(&self) -> &[f64] {
        &self.group_nis
    }

    /// Which groups the last update flagged as faults (and did not fuse).
    pub fn group_flagged(&self) -> &[bool] {
        &self.group_flagged
    }

    fn check_initialized(&self) -> Result<(), FilterError> {
        if self.mean.is_initialized() {
            Ok(())
        } else {
            Err(CoreError::NotInitialized.into())
        }
    }

    /// Predicts one control period of length `period` (s) under the held `inputs`: the mean
    /// by the scheme (the plain estimator's prediction, sub-step by sub-step), the
    /// covariance by `Φ P Φᵀ + Γ Σ_u Γᵀ` (see [`Ekf`]), linearized after every sub-step of
    /// the mean.
    ///
    /// # Errors
    /// Not initialized, an invalid `period` or `inputs`, a failure of the scheme, a state
    /// leaving the feature's domain, or a predicted covariance that overflows
    /// ([`CoreError::NonFinite`], e.g. under absurd inputs). On error the state and the
    /// covariance do not change, and the estimate is invalid until the filter is
    /// initialized again (as the plain estimator's after a failed integration).
    pub fn predict(&mut self, inputs: &[f64], period: f64) -> Result<(), FilterError> {
        self.check_initialized()?;
        let Ekf {
            mean,
            config,
            noise,
            dim,
            udim,
            sub_configuration,
            blocks,
            jacobian,
            transition,
            step_block,
            block_tmp,
            interaction,
            robot_jacobian,
            input_gain,
            gamma,
            gamma_tmp,
            input_var,
            p,
            p_tmp,
            scale,
            scale_start,
            hidden,
            mid,
            ..
        } = self;
        Self::coordinate_scale(config.inverse_depth, hidden, mean.state(), scale_start);
        gamma.fill(0.0);
        for &(_, size, at) in blocks.iter() {
            linalg::identity(&mut transition[at..at + size * size], size);
        }
        let mut linearization = Linearization {
            n: *dim,
            m: *udim,
            config,
            noise,
            sub_configuration,
            blocks,
            jacobian,
            transition,
            step_block,
            block_tmp,
            interaction,
            robot_jacobian,
            input_gain,
            gamma,
            gamma_tmp,
            input_var,
            p,
            p_tmp,
            scale,
            scale_start,
            hidden,
            mid,
        };
        mean.predict_sub_steps(inputs, period, &mut linearization)?;
        std::mem::swap(&mut self.p, &mut self.p_tmp);
        self.refresh_state_covariance();
        Ok(())
    }

    /// Fuses an image: `measurement` has the state's length, its measured components (kind
    /// [`ComponentKind::Measured`], pixels) are used and its hidden entries ignored; `mask`
    /// (state length), if given, restricts the update to the measured components where it is
    /// true (a partial image). Every group is tested first; flagged groups are not fused (see
    /// [`Ekf`]).
    ///
    /// # Errors
    /// Not initialized, wrong lengths, a non-finite used measurement, a singular innovation
    /// covariance, an updated state outside the feature's domain, or an updated covariance
    /// that is not finite. On error the state and covariance do not change. A group whose
    /// statistic is not a number (an innovation too large to square) is flagged.
    pub fn update(
        &mut self,
        measurement: &[f64],
        mask: Option<&[bool]>,
    ) -> Result<UpdateReport, FilterError> {
        self.check_initialized()?;
        let n = self.dim;
        CoreError::check_len("measurement", n, measurement)?;
        if let Some(mask) = mask
            && mask.len() != n
        {
            return Err(CoreError::DimensionMismatch {
                what: "measurement mask",
                expected: n,
                got: mask.len(),
            }
            .into());
        }
        let used = |i: usize| mask.is_none_or(|m| m[i]);
        for &i in &self.measured {
            if used(i) && !measurement[i].is_finite() {
                return Err(CoreError::NonFinite {
                    what: "measurement",
                    index: i,
                    value: measurement[i],
                }
                .into());
            }
        }
        let r = self.noise.features_px * self.noise.features_px;
        let mut report = UpdateReport {
            nis: 0.0,
            dof: 0,
            fault: false,
            flagged: 0,
            first_flagged: None,
        };
        // Per-group tests.
        self.selected.clear();
        for g in 0..self.groups.len() {
            let (start, len) = self.groups[g];
            let first = self.selected.len();
            for &i in &self.measured[start..start + len] {
                if used(i) {
                    self.selected.push(i);
                }
            }
            let nis = self.nis_of(first, measurement, r)?;
            self.group_nis[g] = nis;
            // A NaN statistic (an overflowing innovation) is flagged too.
            let flagged = nis.is_nan() || nis > self.config.gate;
            self.group_flagged[g] = flagged;
            if flagged {
                self.selected.truncate(first);
                report.flagged += 1;
                report.first_flagged.get_or_insert(g);
            }
        }
        report.fault = report.flagged > 0;
        report.dof = self.selected.len();
        if self.selected.is_empty() {
            return Ok(report);
        }
        report.nis = self.nis_of(0, measurement, r)?;
        // Kᵀ = S⁻¹ H P (S factored by nis_of), m × n.
        let (m, sel) = (self.selected.len(), &self.selected);
        for (a, &i) in sel.iter().enumerate() {
            self.kt[a * n..(a + 1) * n].copy_from_slice(&self.p[i * n..(i + 1) * n]);
        }
        linalg::cholesky_solve(&self.s[..m * m], &mut self.kt[..m * n], m, n);
        // Mean.
        // In the filter's coordinates (w = ψ, or 1/ψ for an inverted hidden component).
        let inverse = self.config.inverse_depth;
        for ((w, &x), &h) in self
            .work
            .iter_mut()
            .zip(self.mean.state())
            .zip(&self.hidden)
        {
            *w = if inverse && h { 1.0 / x } else { x };
        }
        for a in 0..m {
            let nu = self.innovation[a];
            for (w, k) in self.work.iter_mut().zip(&self.kt[a * n..(a + 1) * n]) {
                *w += k * nu;
            }
        }
        for (w, &h) in self.work.iter_mut().zip(&self.hidden) {
            if inverse && h {
                *w = 1.0 / *w;
            }
        }
        self.mean.feature().check_state(&self.work)?;
        // Joseph form: M = I − K H; P ← M P Mᵀ + r K Kᵀ.
        let (p, tmp, kt) = (&self.p, &mut self.p_tmp, &self.kt);
        for i in 0..n {
            for j in 0..n {
                let kh: f64 = (0..m).map(|a| kt[a * n + i] * p[sel[a] * n + j]).sum();
                tmp[i * n + j] = p[i * n + j] - kh;
            }
        }
        for i in 0..n {
            // Row i of (M P) Mᵀ = row_i − Σ_a (M P)[i, sel_a] Kᵀ[a, :].
            for a in 0..m {
                self.solved[a] = tmp[i * n + sel[a]];
            }
            for j in 0..n {
                let c: f64 = (0..m).map(|a| self.solved[a] * kt[a * n + j]).sum();
                tmp[i * n + j] -= c;
            }
        }
        for i in 0..n {
            for j in i..n {
                let kk: f64 = (0..m).map(|a| kt[a * n + i] * kt[a * n + j]).sum();
                let v = 0.5 * (tmp[i * n + j] + tmp[j * n + i]) + r * kk;
                tmp[i * n + j] = v;
                tmp[j * n + i] = v;
            }
        }
        Self::check_covariance("updated covariance", &self.p_tmp)?;
        // The mean takes the updated state (and restarts its scheme's history).
        self.mean.reanchor(&self.work, &self.all)?;
        std::mem::swap(&mut self.p, &mut self.p_tmp);
        self.refresh_state_covariance();
        Ok(report)
    }

    /// NIS of the selected components `selected[first..]`: forms `S` (factored in place in
    /// `s`) and the innovation `ν` (in `innovation`).
    fn nis_of(&mut self, first: usize, measurement: &[f64], r: f64) -> Result<f64, FilterError> {
        let n = self.dim;
        let sel = &self.selected[first..];
        let m = sel.len();
        if m == 0 {
            return Ok(0.0);
        }
        for (a, &i) in sel.iter().enumerate() {
            for (b, &j) in sel.iter().enumerate() {
                self.s[a * m + b] = self.p[i * n + j] + if a == b { r } else { 0.0 };
            }
            self.innovation[a] = measurement[i] - self.mean.state()[i];
        }
        if let Err((a, pivot)) = linalg::cholesky(&mut self.s[..m * m], m) {
            return Err(FilterError::SingularInnovation {
                component: sel[a],
                pivot,
            });
        }
        self.solved[..m].copy_from_slice(&self.innovation[..m]);
        linalg::cholesky_solve(&self.s[..m * m], &mut self.solved[..m], m, 1);
        Ok((0..m)
            .map(|a| self.innovation[a] * self.solved[a])
            .sum::<f64>())
    }
}

/// The filter's linearization of one prediction, after every sub-step of the mean
/// ([`SubStepObserver`]): the transition `Φ` and the input gain `Γ` accumulated at each
/// sub-step's midpoint, and at the last sub-step the predicted covariance into `p_tmp`.
struct Linearization<'a> {
    n: usize,
    m: usize,
    config: &'a EkfConfig,
    noise: &'a NoiseModel,
    sub_configuration: &'a mut [f64],
    blocks: &'a [(usize, usize, usize)],
    jacobian: &'a mut [f64],
    transition: &'a mut [f64],
    step_block: &'a mut [f64],
    block_tmp: &'a mut [f64],
    interaction: &'a mut [f64],
    robot_jacobian: &'a mut [f64],
    input_gain: &'a mut [f64],
    gamma: &'a mut [f64],
    gamma_tmp: &'a mut [f64],
    input_var: &'a mut [f64],
    p: &'a [f64],
    p_tmp: &'a mut [f64],
    scale: &'a mut [f64],
    scale_start: &'a [f64],
    hidden: &'a [bool],
    mid: &'a mut [f64],
}

impl SubStepObserver for Linearization<'_> {
    fn sub_step(&mut self, step: SubStep<'_>) -> Result<(), CoreError> {
        let (n, m, h) = (self.n, self.m, step.h);
        let Linearization {
            blocks,
            jacobian,
            transition,
            step_block,
            block_tmp,
            interaction,
            robot_jacobian,
            input_gain,
            gamma,
            gamma_tmp,
            mid,
            sub_configuration,
            ..
        } = self;
        // Linearization at the sub-step's midpoint.
        for ((c, b), a) in mid.iter_mut().zip(step.before).zip(step.after) {
            *c = 0.5 * (b + a);
        }
        let t_mid = step.t + 0.5 * h;
        step.system.rate_jacobian(t_mid, mid, jacobian)?;
        step.kinematics.advance(
            step.configuration,
            step.inputs,
            t_mid - step.start,
            sub_configuration,
        )?;
        step.kinematics
            .jacobian(sub_configuration, robot_jacobian)?;
        step.feature.interaction(mid, interaction)?;
        linalg::mul(interaction, robot_jacobian, input_gain, n, 6, m);
        for &(offset, size, at) in blocks.iter() {
            let a = &jacobian[at..at + size * size];
            let bb = size * size;
            let (stepped, rest) = step_block.split_at_mut(bb);
            let (a2, a3) = rest.split_at_mut(bb);
            let a3 = &mut a3[..bb];
            // step = I + h A + h²/2 A² + h³/6 A³ (midpoint A: third order per sub-step).
            linalg::mul(a, a, a2, size, size, size);
            linalg::mul(a2, a, a3, size, size, size);
            for r in 0..size {
                for c in 0..size {
                    let k = r * size + c;
                    let id = if r == c { 1.0 } else { 0.0 };
                    stepped[k] = id + h * a[k] + h * h / 2.0 * a2[k] + h * h * h / 6.0 * a3[k];
                    // a2 ← I + h A / 2, the midpoint's transition to the sub-step's end.
                    a2[k] = id + 0.5 * h * a[k];
                }
            }
            let tmp = &mut block_tmp[..bb];
            linalg::mul(stepped, &transition[at..at + bb], tmp, size, size, size);
            transition[at..at + bb].copy_from_slice(tmp);
            let rows = offset * m..(offset + size) * m;
            let gt = &mut gamma_tmp[..size * m];
            linalg::mul(stepped, &gamma[rows.clone()], gt, size, size, m);
            gamma[rows.clone()].copy_from_slice(gt);
            linalg::mul(a2, &input_gain[rows.clone()], gt, size, size, m);
            for (g, b) in gamma[rows].iter_mut().zip(gt.iter()) {
                *g += h * b;
            }
        }
        if step.index + 1 == step.count {
            // The end state first: its own error before any of the covariance's.
            step.feature.check_state(step.after)?;
            self.predict_covariance(step.after, step.inputs)?;
        }
        Ok(())
    }
}

impl Linearization<'_> {
    /// `p_tmp ← Φ P Φᵀ + Γ Σ Γᵀ` in the filter's coordinates (`Φ` block-diagonal), with the
    /// period's end state `end`.
    ///
    /// # Errors
    /// A predicted covariance that is not finite.
    fn predict_covariance(&mut self, end: &[f64], inputs: &[f64]) -> Result<(), CoreError> {
        let (n, m) = (self.n, self.m);
        let Linearization {
            config,
            noise,
            blocks,
            transition,
            block_tmp,
            gamma,
            input_var,
            p,
            p_tmp,
            scale,
            scale_start,
            hidden,
            ..
        } = self;
        // To the filter's coordinates: Φ_w = T(ψ_end) Φ T(ψ_start)⁻¹, Γ_w = T(ψ_end) Γ.
        Ekf::coordinate_scale(config.inverse_depth, hidden, end, scale);
        for &(offset, size, at) in blocks.iter() {
            for r in 0..size {
                for c in 0..size {
                    transition[at + r * size + c] *= scale[offset + r] / scale_start[offset + c];
                }
                for g in &mut gamma[(offset + r) * m..(offset + r + 1) * m] {
                    *g *= scale[offset + r];
                }
            }
        }
        p_tmp.copy_from_slice(p);
        for &(offset, size, at) in blocks.iter() {
            // Rows of the block: P[rows, :] ← Φ_b P[rows, :].
            let phi = &transition[at..at + size * size];
            let rows = offset * n..(offset + size) * n;
            let tmp = &mut block_tmp[..size * n];
            linalg::mul(phi, &p_tmp[rows.clone()], tmp, size, size, n);
            p_tmp[rows].copy_from_slice(tmp);
        }
        for &(offset, size, at) in blocks.iter() {
            // Columns of the block: P[:, cols] ← P[:, cols] Φ_bᵀ.
            let phi = &transition[at..at + size * size];
            for r in 0..n {
                let row = &mut p_tmp[r * n + offset..r * n + offset + size];
                let tmp = &mut block_tmp[..size];
                for (c, t) in tmp.iter_mut().enumerate() {
                    *t = (0..size).map(|k| row[k] * phi[c * size + k]).sum();
                }
                row.copy_from_slice(tmp);
            }
        }
        for (var, u) in input_var.iter_mut().zip(inputs) {
            let sigma = noise.inputs_rel * u.abs() + config.input_floor;
            *var = sigma * sigma;
        }
        for r in 0..n {
            for c in r..n {
                let q: f64 = (0..m)
                    .map(|k| gamma[r * m + k] * input_var[k] * gamma[c * m + k])
                    .sum();
                let v = 0.5 * (p_tmp[r * n + c] + p_tmp[c * n + r]) + q;
                p_tmp[r * n + c] = v;
                p_tmp[c * n + r] = v;
            }
        }
        // An overflowing covariance (huge inputs or noise) is an error, not a NaN sigma.
        Ekf::check_covariance("predicted covariance", p_tmp).map_err(FilterError::into_core)
    }
}

impl FilterError {
    /// The error as a [`Reconstructor`] reports it: the core's as it is, the filter's own as
    /// [`CoreError::Reconstruction`].
    pub fn into_core(self) -> CoreError {
        match self {
            FilterError::Core(e) => e,
            other => CoreError::Reconstruction {
                by: "the filter".into(),
                message: other.to_string(),
            },
        }
    }
}

impl Reconstructor for Ekf {
    fn initialize(
        &mut self,
        t: f64,
        state: &[f64],
        configuration: &[f64],
    ) -> Result<(), CoreError> {
        Ekf::initialize(self, t, state, configuration).map_err(FilterError::into_core)
    }

    fn predict(&mut self, inputs: &[f64], period: f64) -> Result<(), CoreError> {
        Ekf::predict(self, inputs, period).map_err(FilterError::into_core)
    }

    fn set_configuration(&mut self, configuration: &[f64]) -> Result<(), CoreError> {
        Ekf::set_configuration(self, configuration).map_err(FilterError::into_core)
    }

    /// Fuses the measured components where `mask` is true ([`Ekf::update`]); a hidden
    /// component in the mask (a depth) is refused: the measurement model is the image.
    fn apply_measurement(
        &mut self,
        values: &[f64],
        mask: &[bool],
    ) -> Result<MeasurementReport, CoreError> {
        if let Some(index) = (0..self.dim.min(mask.len()))
            .find(|&i| mask[i] && self.mean.feature().component_kind(i) == ComponentKind::Hidden)
        {
            return Err(CoreError::Unsupported {
                what: "a measurement of a hidden component (a depth)",
                by: format!(
                    "the filter, for component {} (its measurement model is the image)",
                    self.mean.feature().component_name(index)
                ),
            });
        }
        let report = self
            .update(values, Some(mask))
            .map_err(FilterError::into_core)?;
        let largest_nis = (0..self.groups.len())
            .filter(|&g| {
                self.group_components(g)
                    .is_some_and(|c| c.iter().any(|&k| mask[k]))
            })
            // A statistic that is not a number overflowed: infinite.
            .map(|g| match self.group_nis[g] {
                d if d.is_nan() => f64::INFINITY,
                d => d,
            })
            .reduce(f64::max);
        Ok(MeasurementReport {
            flagged: report.flagged,
            largest_nis,
        })
    }

    fn state(&self) -> &[f64] {
        self.mean.state()
    }

    fn configuration(&self) -> &[f64] {
        self.mean.configuration()
    }

    fn time(&self) -> f64 {
        self.mean.time()
    }

    fn feature(&self) -> &dyn Feature {
        self.mean.feature()
    }

    fn evaluations(&self) -> u64 {
        self.mean.evaluations()
    }

    fn covariance(&self) -> Option<&[f64]> {
        Some(&self.p_state)
    }
}
