//! The prediction: the mean by the plain estimator, the covariance by the transition of the
//! linearized link accumulated after every sub-step.

use crate::{Ekf, EkfConfig, FilterError, NoiseModel, Workspace, linalg, structured};
use vislink_core::{CoreError, Reconstructor, SubStep, SubStepObserver};

impl Ekf {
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
        let fast = self.fast_algebra();
        let Ekf {
            mean,
            config,
            noise,
            dim,
            input_dim,
            blocks,
            hidden,
            filter_covariance,
            scratch,
            ..
        } = self;
        Self::coordinate_scale(
            config.inverse_depth,
            hidden,
            mean.state(),
            &mut scratch.scale_start,
        );
        scratch.input_transition.fill(0.0);
        for &(_, size, at) in blocks.iter() {
            linalg::identity(&mut scratch.transition[at..at + size * size], size);
        }
        let mut linearization = Linearization {
            dim: *dim,
            input_dim: *input_dim,
            config,
            noise,
            blocks,
            covariance: filter_covariance,
            hidden,
            fast,
            scratch,
        };
        mean.predict_sub_steps(inputs, period, &mut linearization)?;
        std::mem::swap(
            &mut self.filter_covariance,
            &mut self.scratch.next_covariance,
        );
        if fast && self.config.inverse_depth {
            // The structured prediction wrote the state's covariance alongside.
            std::mem::swap(
                &mut self.state_covariance,
                &mut self.scratch.innovation_covariance,
            );
            self.state_is_filter = false;
        } else {
            self.refresh_state_covariance_with(fast);
        }
        Ok(())
    }
}

/// The filter's linearization of one prediction, after every sub-step of the mean
/// ([`SubStepObserver`]): the transition `Φ` and the input gain `Γ` accumulated at each
/// sub-step's midpoint, and at the last sub-step the predicted covariance into the next covariance.
struct Linearization<'a> {
    /// The state's dimension `n`.
    dim: usize,
    /// The robot's number of inputs `m`.
    input_dim: usize,
    config: &'a EkfConfig,
    noise: &'a NoiseModel,
    /// The feature's Jacobian blocks, as [`Ekf`] keeps them.
    blocks: &'a [(usize, usize, usize)],
    /// The covariance `P` at the start of the period, in the filter's coordinates.
    covariance: &'a [f64],
    /// Whether each state component is hidden.
    hidden: &'a [bool],
    /// Whether the covariance is predicted block pair by block pair
    /// ([`structured::predict_covariance`]) rather than by the hand-written passes.
    fast: bool,
    /// The filter's buffers, `Φ` and `Γ` among them.
    scratch: &'a mut Workspace,
}

impl SubStepObserver for Linearization<'_> {
    fn sub_step(&mut self, step: SubStep<'_>) -> Result<(), CoreError> {
        let (n, m, h) = (self.dim, self.input_dim, step.h);
        let scratch = &mut *self.scratch;
        // Linearization at the sub-step's midpoint.
        for ((c, b), a) in scratch.midpoint.iter_mut().zip(step.before).zip(step.after) {
            *c = 0.5 * (b + a);
        }
        let t_mid = step.t + 0.5 * h;
        step.system
            .rate_jacobian(t_mid, &scratch.midpoint, &mut scratch.jacobian)?;
        step.kinematics.advance(
            step.configuration,
            step.inputs,
            t_mid - step.start,
            &mut scratch.sub_configuration,
        )?;
        step.kinematics
            .jacobian(&scratch.sub_configuration, &mut scratch.robot_jacobian)?;
        step.feature
            .interaction(&scratch.midpoint, &mut scratch.interaction)?;
        linalg::mul(
            &scratch.interaction,
            &scratch.robot_jacobian,
            &mut scratch.input_gain,
            n,
            6,
            m,
        );
        if self.fast && m == 3 && self.blocks.iter().all(|b| b.1 == 3) {
            step_blocks3(self.blocks, h, scratch);
        } else {
            step_blocks(self.blocks, h, m, scratch);
        }
        if step.index + 1 == step.count {
            // The end state first: its own error before any of the covariance's.
            step.feature.check_state(step.after)?;
            self.predict_covariance(step.after, step.inputs)?;
        }
        Ok(())
    }
}

/// One sub-step of the transition and the input gain, block by block:
/// `Φ_b ← S_b Φ_b`, `Γ_b ← S_b Γ_b + h (I + h A_b / 2) G_b`, with
/// `S_b = I + h A_b + h²/2 A_b² + h³/6 A_b³` (`A_b` the midpoint Jacobian block: third order
/// per sub-step) and `G = L J` the midpoint input gain.
fn step_blocks(blocks: &[(usize, usize, usize)], h: f64, m: usize, scratch: &mut Workspace) {
    let Workspace {
        jacobian,
        transition,
        step_matrices,
        block_product,
        input_gain,
        input_transition,
        input_transition_block,
        ..
    } = scratch;
    for &(offset, size, at) in blocks {
        let a = &jacobian[at..at + size * size];
        let bb = size * size;
        let (stepped, rest) = step_matrices.split_at_mut(bb);
        let (a2, a3) = rest.split_at_mut(bb);
        let a3 = &mut a3[..bb];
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
        let tmp = &mut block_product[..bb];
        linalg::mul(stepped, &transition[at..at + bb], tmp, size, size, size);
        transition[at..at + bb].copy_from_slice(tmp);
        let rows = offset * m..(offset + size) * m;
        let gt = &mut input_transition_block[..size * m];
        linalg::mul(stepped, &input_transition[rows.clone()], gt, size, size, m);
        input_transition[rows.clone()].copy_from_slice(gt);
        linalg::mul(a2, &input_gain[rows.clone()], gt, size, size, m);
        for (g, b) in input_transition[rows].iter_mut().zip(gt.iter()) {
            *g += h * b;
        }
    }
}

/// [`step_blocks`] for the points' 3 × 3 blocks under 3 inputs, on fixed-size arrays.
fn step_blocks3(blocks: &[(usize, usize, usize)], h: f64, scratch: &mut Workspace) {
    use structured::{block3, mul3};
    let Workspace {
        jacobian,
        transition,
        input_gain,
        input_transition,
        ..
    } = scratch;
    for &(offset, _, at) in blocks {
        let a = block3(&jacobian[at..at + 9]);
        let a2 = mul3(&a, &a);
        let a3 = mul3(&a2, &a);
        let (mut stepped, mut half) = ([[0.0; 3]; 3], [[0.0; 3]; 3]);
        for r in 0..3 {
            for c in 0..3 {
                let id = if r == c { 1.0 } else { 0.0 };
                stepped[r][c] =
                    id + h * a[r][c] + h * h / 2.0 * a2[r][c] + h * h * h / 6.0 * a3[r][c];
                half[r][c] = id + 0.5 * h * a[r][c];
            }
        }
        let phi = mul3(&stepped, &block3(&transition[at..at + 9]));
        let rows = offset * 3..offset * 3 + 9;
        let g = mul3(&stepped, &block3(&input_transition[rows.clone()]));
        let gain = mul3(&half, &block3(&input_gain[rows]));
        for r in 0..3 {
            for c in 0..3 {
                transition[at + 3 * r + c] = phi[r][c];
                input_transition[offset * 3 + 3 * r + c] = g[r][c] + h * gain[r][c];
            }
        }
    }
}

impl Linearization<'_> {
    /// `next_covariance ← Φ P Φᵀ + Γ Σ Γᵀ` in the filter's coordinates (`Φ`
    /// block-diagonal), with the period's end state `end`: block pair by block pair if
    /// `fast` ([`structured::predict_covariance`]), else by the hand-written reference
    /// ([`hand_written_covariance`]). Both take `Γ Σ_u` from
    /// [`structured::weight_inputs`].
    ///
    /// # Errors
    /// A predicted covariance that is not finite.
    fn predict_covariance(&mut self, end: &[f64], inputs: &[f64]) -> Result<(), CoreError> {
        let (n, m) = (self.dim, self.input_dim);
        let (config, blocks) = (self.config, self.blocks);
        let scratch = &mut *self.scratch;
        // To the filter's coordinates: Φ_w = T(ψ_end) Φ T(ψ_start)⁻¹, Γ_w = T(ψ_end) Γ.
        Ekf::coordinate_scale(config.inverse_depth, self.hidden, end, &mut scratch.scale);
        for &(offset, size, at) in blocks {
            for r in 0..size {
                let s = scratch.scale[offset + r];
                for c in 0..size {
                    scratch.transition[at + r * size + c] *= s / scratch.scale_start[offset + c];
                }
                for g in &mut scratch.input_transition[(offset + r) * m..(offset + r + 1) * m] {
                    *g *= s;
                }
            }
        }
        for (var, u) in scratch.input_variance.iter_mut().zip(inputs) {
            let sigma = self.noise.inputs_rel * u.abs() + config.input_floor;
            *var = sigma * sigma;
        }
        structured::weight_inputs(
            m,
            &scratch.input_transition,
            &scratch.input_variance,
            &mut scratch.weighted_input_transition,
        );
        let finite = if self.fast {
            let Workspace {
                transition,
                input_transition,
                next_covariance,
                scale,
                pair_product,
                weighted_input_transition,
                innovation_covariance,
                inverse_scale,
                ..
            } = scratch;
            structured::predict_covariance(
                n,
                m,
                blocks,
                structured::Inputs {
                    phi: transition,
                    gamma: input_transition,
                    weighted: weighted_input_transition,
                },
                self.covariance,
                next_covariance,
                pair_product,
                config.inverse_depth.then(|| {
                    // The state's covariance `T⁻¹ P T⁻¹` at the end, swapped in on success.
                    for (t, s) in inverse_scale.iter_mut().zip(scale.iter()) {
                        *t = 1.0 / *s;
                    }
                    (&mut innovation_covariance[..n * n], &inverse_scale[..])
                }),
            )
        } else {
            hand_written_covariance(n, m, blocks, self.covariance, scratch);
            false
        };
        if finite {
            return Ok(());
        }
        // An overflowing covariance (huge inputs or noise) is an error, not a NaN sigma.
        Ekf::check_covariance("predicted covariance", &scratch.next_covariance)
            .map_err(FilterError::into_core)
    }
}

/// The hand-written reference of [`structured::predict_covariance`] (in `next_covariance`):
/// `Φ` on the rows of `P`, then on its columns, then the input term `(Γ Σ_u) Γᵀ` entry by
/// entry, symmetrized.
fn hand_written_covariance(
    n: usize,
    m: usize,
    blocks: &[(usize, usize, usize)],
    covariance: &[f64],
    scratch: &mut Workspace,
) {
    let Workspace {
        transition,
        block_product,
        input_transition,
        weighted_input_transition: weighted,
        next_covariance,
        ..
    } = scratch;
    next_covariance.copy_from_slice(covariance);
    for &(offset, size, at) in blocks {
        // Rows of the block: P[rows, :] ← Φ_b P[rows, :].
        let phi = &transition[at..at + size * size];
        let rows = offset * n..(offset + size) * n;
        let tmp = &mut block_product[..size * n];
        linalg::mul(phi, &next_covariance[rows.clone()], tmp, size, size, n);
        next_covariance[rows].copy_from_slice(tmp);
    }
    for &(offset, size, at) in blocks {
        // Columns of the block: P[:, cols] ← P[:, cols] Φ_bᵀ.
        let phi = &transition[at..at + size * size];
        for r in 0..n {
            let row = &mut next_covariance[r * n + offset..r * n + offset + size];
            let tmp = &mut block_product[..size];
            for (c, t) in tmp.iter_mut().enumerate() {
                *t = (0..size).map(|k| row[k] * phi[c * size + k]).sum();
            }
            row.copy_from_slice(tmp);
        }
    }
    for r in 0..n {
        for c in r..n {
            let q: f64 = (0..m)
                .map(|k| weighted[r * m + k] * input_transition[c * m + k])
                .sum();
            let v = 0.5 * (next_covariance[r * n + c] + next_covariance[c * n + r]) + q;
            next_covariance[r * n + c] = v;
            next_covariance[c * n + r] = v;
        }
    }
}
