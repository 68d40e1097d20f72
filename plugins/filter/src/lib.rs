//! An extended Kalman filter over the vision/motion link `ψ_dot = L(ψ) J(q) q_dot`: noisy
//! image measurements, noisy odometry, an unknown depth and a fault test on the innovations
//! (beyond the paper).
//!
//! The filter's state is the feature state `ψ` of any [`Feature`] (for
//! [`Points`](https://docs.rs/vislink-features): `X_i, Y_i` in pixels, `z_i` in metres), seen
//! by a camera on any [`Kinematics`], and it is advanced by any [`Integrator`] — the same
//! traits as the plain [`Estimator`], so every plug-in works here.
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
//! use vislink_robots::SuperScout;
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
//! Jacobian blocks). Up to 63 states (21 points) the covariance algebra is a set of small
//! hand-written loops, right for the tens of states of a point target; from 64 states on
//! the prediction goes block pair by block pair (`O(n²)`, see [`Ekf`]) and the update's
//! Cholesky factorization, gain and Joseph form run on faer's blocked kernels.

#![forbid(unsafe_code)]

mod config;
mod error;
mod linalg;
mod predict;
mod reconstructor;
mod structured;
mod tracks;
mod update;

pub use config::{EkfConfig, NoiseModel, UpdateReport, chi_square_2dof, within_gate};
pub use error::FilterError;
pub use tracks::{
    TRACK_BLOCK, TrackLinearization, TrackUpdate, birth_block, track_words, tracks_memory_bytes,
    update_track,
};

use faer::dyn_stack::MemBuffer;
use vislink_core::{
    ComponentKind, CoreError, Estimator, EstimatorConfig, Feature, Integrator, Kinematics,
    Reconstructor,
};

/// The state dimension from which [`Algebra::Auto`] runs the structured prediction and
/// faer's update: below it the small hand-written loops are faster, and they keep the
/// figures of the small scenarios (the paper's 10 points, 30 states) as they were.
#[doc(hidden)]
pub const FAST_ALGEBRA_FROM_DIM: usize = 64;

/// Which implementation of the covariance algebra a filter runs (both compute the same
/// formulas of [`Ekf`], and agree to rounding); a switch for the tests and the benchmark,
/// which measure one against the other.
#[doc(hidden)]
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Algebra {
    /// The hand-written loops below [`FAST_ALGEBRA_FROM_DIM`] states, the fast path from there.
    #[default]
    Auto,
    /// The hand-written reference at every size: `Φ` applied to the rows then to the
    /// columns of `P`, the input term entry by entry (`O(n² (b + m))`, `b` the block size,
    /// `m` the inputs), and the update's Cholesky, gain and Joseph form as plain loops
    /// (`O(n² k)`, `k` the fused components).
    HandWritten,
    /// The fast path at every size: the prediction block pair by block pair over the
    /// upper triangle, the update's dense algebra on faer.
    Fast,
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
/// From 64 states on, the prediction uses that structure: every block
/// pair `I ≤ J` of the new covariance is `P_IJ ← Φ_I P_IJ Φ_Jᵀ + (Γ_I Σ_u) Γ_Jᵀ` (mirrored to
/// `P_JI`, symmetrized on the diagonal), one pass over the upper triangle, `O(n² (b + m))`
/// for blocks of size `b` and `m` inputs; the update's Cholesky factorization, gain and
/// Joseph form (below) run on faer's blocked kernels.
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
    /// The state's dimension `n`.
    dim: usize,
    /// The robot's number of inputs `m`.
    input_dim: usize,
    /// Jacobian blocks `(offset, size)` and each block's offset in the block storage.
    blocks: Vec<(usize, usize, usize)>,
    /// Whether each state component is hidden (a point's depth).
    hidden: Vec<bool>,
    /// Measured components grouped by block: `groups[g] = (start, len)` into `measured`.
    measured: Vec<usize>,
    groups: Vec<(usize, usize)>,
    /// Each group's normalized innovation squared at the last update.
    group_nis: Vec<f64>,
    /// Which groups the last update flagged.
    group_flagged: Vec<bool>,
    /// The covariance `P` in the filter's coordinates `w` (hidden components inverted if
    /// `inverse_depth`), `n × n` row-major.
    filter_covariance: Vec<f64>,
    /// The covariance `P` in the state's coordinates `ψ` (what [`Ekf::covariance`] shows),
    /// unless `state_is_filter`.
    state_covariance: Vec<f64>,
    /// Whether the state's covariance is `filter_covariance` itself (the fast path without
    /// inverse depth, where `T = I`: no copy), rather than `state_covariance`.
    state_is_filter: bool,
    /// Which implementation of the covariance algebra runs.
    algebra: Algebra,
    /// Buffers allocated once, so that `predict` and `update` allocate nothing.
    scratch: Workspace,
}

/// The scratch buffers of an [`Ekf`]: allocated in [`Ekf::new`], overwritten by every
/// prediction and update.
struct Workspace {
    /// The updated state `ψ`, before it is handed to the mean (`n`).
    updated_state: Vec<f64>,
    /// Every component: the mask of an update's re-anchoring of the mean (`n`).
    all_components: Vec<bool>,
    /// The configuration advanced to a sub-step's midpoint.
    sub_configuration: Vec<f64>,
    /// The rate Jacobian `A = ∂φ/∂ψ` at a sub-step's midpoint, in the feature's blocks.
    jacobian: Vec<f64>,
    /// The period's transition `Φ ≈ ∂ψ_{k+1}/∂ψ_k`, in the feature's blocks.
    transition: Vec<f64>,
    /// One block's sub-step transition, `A²` and `A³` (three `size × size` blocks).
    step_matrices: Vec<f64>,
    /// A block's product before it is copied back (`max block × max(n, max block)`).
    block_product: Vec<f64>,
    /// The feature's interaction matrix `L(ψ)` at a sub-step's midpoint (`n × 6`).
    interaction: Vec<f64>,
    /// The robot's Jacobian `J(q)` at a sub-step's midpoint (`6 × m`).
    robot_jacobian: Vec<f64>,
    /// The input gain `G = ∂φ/∂q_dot = L(ψ) J(q)` at a sub-step's midpoint (`n × m`).
    input_gain: Vec<f64>,
    /// The period's input transition `Γ ≈ ∂ψ_{k+1}/∂q_dot_k` (`n × m`).
    input_transition: Vec<f64>,
    /// One block's rows of `Γ` before they are copied back (`max block × m`).
    input_transition_block: Vec<f64>,
    /// The held inputs' variances `σ_i²`, the diagonal of `Σ_u` (`m`).
    input_variance: Vec<f64>,
    /// The predicted or updated covariance in the filter's coordinates, swapped in on
    /// success (`n × n`).
    next_covariance: Vec<f64>,
    /// `T = diag(dw_i/dψ_i)` at the current state (`n`).
    scale: Vec<f64>,
    /// `T` at the start of a prediction (`n`).
    scale_start: Vec<f64>,
    /// The state at a sub-step's midpoint (`n`).
    midpoint: Vec<f64>,
    /// The measured components an update tests or fuses.
    selected: Vec<usize>,
    /// The innovation covariance `S = H P Hᵀ + R` of the selected components, factored in
    /// place (`m_sel × m_sel`); after the gain, the fast update's `H P` and `r K − (M P) Hᵀ`
    /// (`m_sel × n`); in a structured prediction with inverse depth, the state's covariance,
    /// swapped in on success (`n × n`).
    innovation_covariance: Vec<f64>,
    /// The transposed gain `Kᵀ = S⁻¹ H P` (`m_sel × n`).
    gain_transposed: Vec<f64>,
    /// The innovation `ν = measurement − H ψ` of the selected components.
    innovation: Vec<f64>,
    /// `S⁻¹ ν`, or a row of `(M P)` at the selected columns in the Joseph form.
    solved: Vec<f64>,
    /// The structured prediction's products of one block pair (two `max block²` blocks).
    pair_product: Vec<f64>,
    /// `Γ Σ_u` in the filter's coordinates, for the structured prediction (`n × m`).
    weighted_input_transition: Vec<f64>,
    /// `1 / scale` at the end of a structured prediction (`n`).
    inverse_scale: Vec<f64>,
    /// faer's workspace for the Cholesky factorization of `S` (allocated once).
    stack: MemBuffer,
}

/// The measured components of `feature` block by block (`blocks` as [`Ekf`] keeps them),
/// and the groups `(start, len)` of that list that a fault test judges together: one per
/// block with a measured component.
fn measured_groups(
    feature: &dyn Feature,
    blocks: &[(usize, usize, usize)],
) -> (Vec<usize>, Vec<(usize, usize)>) {
    let mut measured = Vec::with_capacity(feature.dim());
    let mut groups = Vec::new();
    for &(offset, size, _) in blocks {
        let start = measured.len();
        measured.extend(
            (offset..offset + size)
                .filter(|&i| feature.component_kind(i) == ComponentKind::Measured),
        );
        if measured.len() > start {
            groups.push((start, measured.len() - start));
        }
    }
    (measured, groups)
}

impl Workspace {
    /// The buffers of a `dim`-state filter under `input_dim` inputs, `qdim` configuration
    /// components, Jacobian blocks of `storage` numbers in all and at most `max_block`
    /// components each: every one allocated here, once.
    fn new(dim: usize, input_dim: usize, qdim: usize, storage: usize, max_block: usize) -> Self {
        Workspace {
            updated_state: vec![0.0; dim],
            all_components: vec![true; dim],
            sub_configuration: vec![0.0; qdim],
            jacobian: vec![0.0; storage],
            transition: vec![0.0; storage],
            step_matrices: vec![0.0; 3 * max_block * max_block],
            block_product: vec![0.0; max_block * dim.max(max_block)],
            interaction: vec![0.0; 6 * dim],
            robot_jacobian: vec![0.0; 6 * input_dim],
            input_gain: vec![0.0; dim * input_dim],
            input_transition: vec![0.0; dim * input_dim],
            input_transition_block: vec![0.0; max_block * input_dim],
            input_variance: vec![0.0; input_dim],
            next_covariance: vec![0.0; dim * dim],
            scale: vec![1.0; dim],
            scale_start: vec![1.0; dim],
            midpoint: vec![0.0; dim],
            selected: Vec::with_capacity(dim),
            innovation_covariance: vec![0.0; dim * dim],
            gain_transposed: vec![0.0; dim * dim],
            innovation: vec![0.0; dim],
            solved: vec![0.0; dim],
            pair_product: vec![0.0; 2 * max_block * max_block],
            weighted_input_transition: vec![0.0; dim * input_dim],
            inverse_scale: vec![1.0; dim],
            stack: MemBuffer::new(update::faer_scratch(dim)),
        }
    }
}

impl Ekf {
    /// A filter of `feature` seen by a camera on `kinematics`, its mean integrated by
    /// `integrator` (any scheme, e.g. `vislink_registry::schemes::by_name("rk4")`).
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
        let input_dim = kinematics.input_dim();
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
        let (measured, groups) = measured_groups(&*feature, &blocks);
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
            input_dim,
            blocks,
            hidden,
            measured,
            groups,
            group_nis: vec![0.0; ngroups],
            group_flagged: vec![false; ngroups],
            filter_covariance: vec![0.0; dim * dim],
            state_covariance: vec![0.0; dim * dim],
            state_is_filter: false,
            algebra: Algebra::Auto,
            scratch: Workspace::new(dim, input_dim, qdim, storage, max_block),
        })
    }

    /// Chooses the implementation of the covariance algebra (the default is
    /// [`Algebra::Auto`]); both agree to rounding.
    #[doc(hidden)]
    pub fn set_algebra(&mut self, algebra: Algebra) {
        self.algebra = algebra;
    }

    /// Whether the structured prediction and faer's update run.
    fn fast_algebra(&self) -> bool {
        match self.algebra {
            Algebra::Auto => self.dim >= FAST_ALGEBRA_FROM_DIM,
            Algebra::HandWritten => false,
            Algebra::Fast => true,
        }
    }

    /// The memory a filter of `feature` on a robot of `inputs` inputs holds, in bytes: the
    /// five dense `dim × dim` matrices of [`Ekf::new`] (the covariance in the filter's
    /// coordinates and in the state's, a scratch copy, the innovation covariance and the
    /// gain), faer's Cholesky workspace, the feature's Jacobian blocks and every
    /// `dim`-sized buffer. A tool checks it against its memory limit before it builds a
    /// filter: at `n` points (`dim = 3n`) the dense part is `360 n²` bytes, 36 GB at 10,000
    /// points.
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
            + 5 * max_block * max_block
            + max_block * dim.max(max_block)
            + dim * (6 + 3 * u + 13)
            + max_block * u;
        let stack = update::faer_scratch(feature.dim()).size_bytes() as u128;
        u64::try_from(8 * words + stack).unwrap_or(u64::MAX)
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
        self.state_covariance.fill(0.0);
        for (i, x) in state.iter().enumerate() {
            let sigma = match self.mean.feature().component_kind(i) {
                ComponentKind::Measured => self.noise.features_px,
                ComponentKind::Hidden => self.noise.depth_rel.unwrap_or(0.0) * x.abs(),
            };
            self.state_covariance[i * self.dim + i] = sigma * sigma;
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
        self.state_covariance.copy_from_slice(covariance);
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
    pub(crate) fn check_covariance(what: &'static str, p: &[f64]) -> Result<(), FilterError> {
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
    pub(crate) fn coordinate_scale(
        inverse: bool,
        hidden: &[bool],
        state: &[f64],
        scale: &mut [f64],
    ) {
        for ((s, &h), &x) in scale.iter_mut().zip(hidden).zip(state) {
            *s = if inverse && h { -1.0 / (x * x) } else { 1.0 };
        }
    }

    /// `scratch.scale` at the current state ([`coordinate_scale`](Self::coordinate_scale)).
    fn scale_at_state(&mut self) {
        Self::coordinate_scale(
            self.config.inverse_depth,
            &self.hidden,
            self.mean.state(),
            &mut self.scratch.scale,
        );
    }

    /// `filter_covariance ← T state_covariance T` at the current state (`T = diag(scale)`).
    fn load_state_covariance(&mut self) {
        self.state_is_filter = false;
        self.scale_at_state();
        congruence(
            &self.state_covariance,
            &mut self.filter_covariance,
            &self.scratch.scale,
            |si, p, sj| si * p * sj,
        );
    }

    /// `state_covariance ← T⁻¹ filter_covariance T⁻¹` at the current state.
    fn refresh_state_covariance(&mut self) {
        self.state_is_filter = false;
        self.scale_at_state();
        congruence(
            &self.filter_covariance,
            &mut self.state_covariance,
            &self.scratch.scale,
            |si, p, sj| p / (si * sj),
        );
    }

    /// [`refresh_state_covariance`](Self::refresh_state_covariance), or with `fast` and
    /// without inverse depth (`T = I`) nothing: the state's covariance is then the
    /// filter's (the same numbers, without a pass over `n²` entries).
    fn refresh_state_covariance_with(&mut self, fast: bool) {
        if fast && !self.config.inverse_depth {
            self.state_is_filter = true;
        } else {
            self.refresh_state_covariance();
        }
    }

    /// The covariance of the state `ψ`, wherever it is kept.
    fn state_covariance(&self) -> &[f64] {
        if self.state_is_filter {
            &self.filter_covariance
        } else {
            &self.state_covariance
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
        self.state_covariance()
    }

    /// The standard deviation `sqrt(P_ii)` of state component `index` (its units), or `None`
    /// for an index out of range.
    pub fn std_dev(&self, index: usize) -> Option<f64> {
        (index < self.dim).then(|| {
            self.state_covariance()[index * self.dim + index]
                .max(0.0)
                .sqrt()
        })
    }

    /// The trace of `P` (sum of the variances; mixed units, for monitoring).
    pub fn covariance_trace(&self) -> f64 {
        (0..self.dim)
            .map(|i| self.state_covariance()[i * self.dim + i])
            .sum()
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

    /// The settings.
    pub fn config(&self) -> EkfConfig {
        self.config
    }

    /// The feature, the robot and the mean's scheme back, e.g. to build the filter of a
    /// point set that gained or lost points with [`Ekf::new`] and carry the estimate over
    /// ([`initialize`](Ekf::initialize), then [`set_covariance`](Ekf::set_covariance)).
    #[allow(clippy::type_complexity)]
    pub fn into_parts(self) -> (Box<dyn Feature>, Box<dyn Kinematics>, Box<dyn Integrator>) {
        self.mean.into_parts()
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
}

/// `to[i][j] = entry(scale[i], from[i][j], scale[j])` over the `n × n` matrices (`n` the
/// length of `scale`): a congruence by `diag(scale)` or its inverse, in the entry's own
/// order of operations.
fn congruence(from: &[f64], to: &mut [f64], scale: &[f64], entry: impl Fn(f64, f64, f64) -> f64) {
    let n = scale.len();
    for ((row_to, row_from), &si) in to.chunks_exact_mut(n).zip(from.chunks_exact(n)).zip(scale) {
        for ((t, &p), &sj) in row_to.iter_mut().zip(row_from).zip(scale) {
            *t = entry(si, p, sj);
        }
    }
}
