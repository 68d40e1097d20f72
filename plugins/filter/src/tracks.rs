//! The filter of a tracker's cloud: one `3 × 3` covariance block per point track, the
//! tracks' cross-covariances dropped, so that every prediction, update, birth and death
//! costs `O(n)` in the live tracks.

use crate::{EkfConfig, FilterError, NoiseModel};
use vislink_core::{CoreError, SubStep, SubStepObserver};

/// Entries of one track's covariance block: `3 × 3` row-major over `(X, Y, z)`.
pub const TRACK_BLOCK: usize = 9;

/// The 64-bit words a [`TrackLinearization`] holds per track under `inputs` inputs (its
/// transition, input transition, rate Jacobian, interaction and midpoint), and a history
/// entry per track adds [`TRACK_BLOCK`] for the covariance: the filter's state grows as
/// `8 (57 + 9) n` bytes for `n` tracks of a 6-input camera, against the dense filter's
/// `360 n²` ([`Ekf::memory_bytes`](crate::Ekf::memory_bytes)).
pub fn track_words(inputs: usize) -> usize {
    9 + 3 * inputs + 9 + 18 + 3
}

/// The memory, in bytes, the per-track filter of `tracks` live tracks holds under `inputs`
/// inputs, with `history_entries` copies of the per-track covariance kept for late images
/// (a stream estimator's history): [`track_words`] per track plus [`TRACK_BLOCK`] per track
/// and entry. A tool checks it against its memory limit before a run.
pub fn tracks_memory_bytes(tracks: usize, inputs: usize, history_entries: usize) -> u64 {
    let words = (tracks as u128)
        * (track_words(inputs) as u128 + TRACK_BLOCK as u128 * (1 + history_entries as u128));
    u64::try_from(8 * words).unwrap_or(u64::MAX)
}

/// The linearization of one prediction of a cloud of point tracks, accumulated after every
/// sub-step of the mean ([`SubStepObserver`]), then applied to each track's covariance block.
///
/// At each sub-step's midpoint, for every track `i`, with `A_i` its `3 × 3` block of the
/// rate Jacobian and `G_i = L_i(ψ) J(q)` its `3 × m` rows of the input gain:
///
/// ```text
/// Φ_i ← E_i Φ_i,   Γ_i ← E_i Γ_i + h (I + h A_i/2) G_i,   E_i = I + h A_i + h² A_i²/2 + h³ A_i³/6,
/// P_i ← Φ_i P_i Φ_iᵀ + Γ_i Σ_u Γ_iᵀ   (at the period's end),
/// ```
///
/// the recursions of [`Ekf`](crate::Ekf) restricted to the diagonal blocks. For points these
/// are exactly the dense filter's diagonal blocks after a prediction: `Φ` is block-diagonal,
/// and the input term `Γ Σ_u Γᵀ` is the only coupling, which this filter drops between tracks
/// (the approximation: a common odometry error seen through one track's image no longer
/// corrects another's prediction). The prediction does not need inverse coordinates: the
/// congruences by `T = diag(dw/dψ)` at both ends cancel to first order.
pub struct TrackLinearization {
    input_dim: usize,
    tracks: usize,
    /// Every track's `Φ_i` (9 per track).
    transition: Vec<f64>,
    /// Every track's `Γ_i` (`3 m` per track).
    input_transition: Vec<f64>,
    /// The rate Jacobian's blocks at a midpoint (9 per track).
    jacobian: Vec<f64>,
    /// The interaction matrix `L(ψ)` at a midpoint (`3 × 6` per track).
    interaction: Vec<f64>,
    /// The robot's Jacobian `J(q)` at a midpoint (`6 × m`).
    robot_jacobian: Vec<f64>,
    /// The state at a midpoint (3 per track).
    midpoint: Vec<f64>,
    /// The configuration advanced to a midpoint.
    sub_configuration: Vec<f64>,
    /// One track's input gain `G_i` (`3 × m`).
    gain: Vec<f64>,
}

impl TrackLinearization {
    /// The linearization of tracks seen by a camera on a robot of `input_dim` inputs and a
    /// configuration of `configuration_dim` entries, with buffers for `capacity` tracks (a
    /// larger cloud grows them once).
    pub fn new(input_dim: usize, configuration_dim: usize, capacity: usize) -> Self {
        let mut linearization = TrackLinearization {
            input_dim,
            tracks: 0,
            transition: Vec::new(),
            input_transition: Vec::new(),
            jacobian: Vec::new(),
            interaction: Vec::new(),
            robot_jacobian: vec![0.0; 6 * input_dim],
            midpoint: Vec::new(),
            sub_configuration: vec![0.0; configuration_dim],
            gain: vec![0.0; 3 * input_dim],
        };
        linearization.reserve(capacity);
        linearization
    }

    fn reserve(&mut self, tracks: usize) {
        let m = self.input_dim;
        for (buffer, per) in [
            (&mut self.transition, 9),
            (&mut self.input_transition, 3 * m),
            (&mut self.jacobian, 9),
            (&mut self.interaction, 18),
            (&mut self.midpoint, 3),
        ] {
            buffer.reserve((per * tracks).saturating_sub(buffer.len()));
        }
    }

    /// Starts a period of `tracks` tracks: every `Φ_i = I`, `Γ_i = 0`.
    pub fn begin(&mut self, tracks: usize) {
        self.tracks = tracks;
        let m = self.input_dim;
        self.transition.clear();
        for _ in 0..tracks {
            self.transition
                .extend_from_slice(&[1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]);
        }
        self.input_transition.clear();
        self.input_transition.resize(3 * m * tracks, 0.0);
        self.jacobian.resize(9 * tracks, 0.0);
        self.interaction.resize(18 * tracks, 0.0);
        self.midpoint.resize(3 * tracks, 0.0);
    }

    /// `covariance` (one [`TRACK_BLOCK`] per track, the state's units) predicted over the
    /// period linearized since [`begin`](Self::begin), under the held `inputs` of noise
    /// `σ_i = inputs_rel |q_dot_i| + input_floor`; each block symmetrized.
    ///
    /// # Errors
    /// A length that does not match the tracks, or a predicted block that is not finite
    /// ([`CoreError::NonFinite`], e.g. under absurd inputs); then `covariance` is unchanged
    /// up to the failing track, whose block is left as it was.
    pub fn predict(
        &self,
        covariance: &mut [f64],
        inputs: &[f64],
        noise: &NoiseModel,
        config: &EkfConfig,
    ) -> Result<(), CoreError> {
        let m = self.input_dim;
        CoreError::check_len("track covariance", TRACK_BLOCK * self.tracks, covariance)?;
        CoreError::check_len("inputs", m, inputs)?;
        let variance = |k: usize| {
            let sigma = noise.inputs_rel * inputs[k].abs() + config.input_floor;
            sigma * sigma
        };
        for (i, p) in covariance.chunks_exact_mut(TRACK_BLOCK).enumerate() {
            let phi = &self.transition[9 * i..9 * i + 9];
            let gamma = &self.input_transition[3 * m * i..3 * m * (i + 1)];
            // t = Φ P.
            let mut t = [0.0; 9];
            for r in 0..3 {
                for c in 0..3 {
                    t[3 * r + c] = (0..3).map(|l| phi[3 * r + l] * p[3 * l + c]).sum();
                }
            }
            let mut next = [0.0; 9];
            for r in 0..3 {
                for c in r..3 {
                    let propagated: f64 = (0..3).map(|l| t[3 * r + l] * phi[3 * c + l]).sum();
                    let input: f64 = (0..m)
                        .map(|k| gamma[r * m + k] * variance(k) * gamma[c * m + k])
                        .sum();
                    next[3 * r + c] = propagated + input;
                }
            }
            for r in 0..3 {
                for c in 0..r {
                    next[3 * r + c] = next[3 * c + r];
                }
            }
            if let Some(index) = next.iter().position(|v| !v.is_finite()) {
                return Err(CoreError::NonFinite {
                    what: "predicted covariance",
                    index: TRACK_BLOCK * i + index,
                    value: next[index],
                });
            }
            p.copy_from_slice(&next);
        }
        Ok(())
    }
}

impl SubStepObserver for TrackLinearization {
    fn sub_step(&mut self, step: SubStep<'_>) -> Result<(), CoreError> {
        let (m, h) = (self.input_dim, step.h);
        let n = self.tracks;
        CoreError::check_len("sub-step state", 3 * n, step.after)?;
        for ((c, b), a) in self.midpoint.iter_mut().zip(step.before).zip(step.after) {
            *c = 0.5 * (b + a);
        }
        let t_mid = step.t + 0.5 * h;
        step.system
            .rate_jacobian(t_mid, &self.midpoint, &mut self.jacobian)?;
        step.kinematics.advance(
            step.configuration,
            step.inputs,
            t_mid - step.start,
            &mut self.sub_configuration,
        )?;
        step.kinematics
            .jacobian(&self.sub_configuration, &mut self.robot_jacobian)?;
        step.feature
            .interaction(&self.midpoint, &mut self.interaction)?;
        let gain = &mut self.gain;
        for i in 0..n {
            let a = &self.jacobian[9 * i..9 * i + 9];
            let (stepped, half) = sub_step_matrices(a, h);
            // G_i = L_i J (3 × m).
            for r in 0..3 {
                let l = &self.interaction[(3 * i + r) * 6..(3 * i + r + 1) * 6];
                for k in 0..m {
                    gain[r * m + k] = (0..6).map(|j| l[j] * self.robot_jacobian[j * m + k]).sum();
                }
            }
            let phi = &mut self.transition[9 * i..9 * i + 9];
            let old = <[f64; 9]>::try_from(&*phi).unwrap_or([0.0; 9]);
            for r in 0..3 {
                for c in 0..3 {
                    phi[3 * r + c] = (0..3).map(|l| stepped[3 * r + l] * old[3 * l + c]).sum();
                }
            }
            let gamma = &mut self.input_transition[3 * m * i..3 * m * (i + 1)];
            for k in 0..m {
                let column = [gamma[k], gamma[m + k], gamma[2 * m + k]];
                for r in 0..3 {
                    let propagated: f64 = (0..3).map(|l| stepped[3 * r + l] * column[l]).sum();
                    let driven: f64 = (0..3).map(|l| half[3 * r + l] * gain[l * m + k]).sum();
                    gamma[r * m + k] = propagated + h * driven;
                }
            }
        }
        if step.index + 1 == step.count {
            step.feature.check_state(step.after)?;
        }
        Ok(())
    }
}

/// `E = I + h A + h² A²/2 + h³ A³/6` and `I + h A/2` of a `3 × 3` block `a` (row-major).
fn sub_step_matrices(a: &[f64], h: f64) -> ([f64; 9], [f64; 9]) {
    let mul = |x: &[f64], y: &[f64]| -> [f64; 9] {
        std::array::from_fn(|k| (0..3).map(|l| x[3 * (k / 3) + l] * y[3 * l + k % 3]).sum())
    };
    let a2 = mul(a, a);
    let a3 = mul(&a2, a);
    let mut stepped = [0.0; 9];
    let mut half = [0.0; 9];
    for k in 0..9 {
        let id = if k % 4 == 0 { 1.0 } else { 0.0 };
        stepped[k] = id + h * a[k] + h * h / 2.0 * a2[k] + h * h * h / 6.0 * a3[k];
        half[k] = id + 0.5 * h * a[k];
    }
    (stepped, half)
}

/// What fusing one observation of a track did ([`update_track`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrackUpdate {
    /// The normalized innovation squared `d² = νᵀ S⁻¹ ν` (2 dof), NaN if it overflowed.
    pub nis: f64,
    /// Whether the observation was fused; `false`: flagged by the fault test (`d²` over the
    /// gate or not a number), or an update that would put the depth on or behind the camera
    /// (a linearization too far off). A flagged observation changes nothing.
    pub fused: bool,
}

/// Fuses the image point `(x, y)` (pixels) into one track: its state `(X, Y, z)` and its
/// covariance block (row-major, the state's units), the EKF update of [`Ekf`](crate::Ekf)
/// on one block: `S = P_XY + r I` (`r = features_px²`), the fault test `d² ≤ gate`, then
/// `K = P Hᵀ S⁻¹`, `w ← w + K ν` and the Joseph form `P ← (I − K H) P (I − K H)ᵀ + r K Kᵀ`,
/// in the filter's coordinates `w` (the depth inverted with
/// [`EkfConfig::inverse_depth`], mapped back to first order).
///
/// # Errors
/// A non-finite observation, wrong lengths, or a singular innovation covariance
/// ([`FilterError::SingularInnovation`], e.g. zero noise on a zero variance). On error nothing
/// changes.
pub fn update_track(
    state: &mut [f64],
    covariance: &mut [f64],
    (x, y): (f64, f64),
    noise: &NoiseModel,
    config: &EkfConfig,
) -> Result<TrackUpdate, FilterError> {
    CoreError::check_len("track state", 3, state)?;
    CoreError::check_len("track covariance", TRACK_BLOCK, covariance)?;
    CoreError::check_finite("measurement", &[x, y])?;
    let inverse = config.inverse_depth;
    let z = state[2];
    if inverse && !(z.is_finite() && z > 0.0) {
        return Err(CoreError::NonPositiveDepth { index: 0, depth: z }.into());
    }
    let scale = [1.0, 1.0, if inverse { -1.0 / (z * z) } else { 1.0 }];
    let p: [f64; 9] = std::array::from_fn(|k| scale[k / 3] * covariance[k] * scale[k % 3]);
    let r = noise.features_px * noise.features_px;
    let (a, b, d) = (p[0] + r, p[1], p[4] + r);
    let det = a * d - b * b;
    if !(a > 0.0 && det > 0.0 && det.is_finite()) {
        let (component, pivot) = if a > 0.0 { (1, det / a) } else { (0, a) };
        return Err(FilterError::SingularInnovation { component, pivot });
    }
    let inverse_s = [d / det, -b / det, -b / det, a / det];
    let nu = [x - state[0], y - state[1]];
    let solved = [
        inverse_s[0] * nu[0] + inverse_s[1] * nu[1],
        inverse_s[2] * nu[0] + inverse_s[3] * nu[1],
    ];
    let nis = nu[0] * solved[0] + nu[1] * solved[1];
    if !crate::within_gate(nis, config.gate) {
        return Ok(TrackUpdate { nis, fused: false });
    }
    // K = P Hᵀ S⁻¹ (3 × 2).
    let gain: [[f64; 2]; 3] = std::array::from_fn(|row| {
        let (p0, p1) = (p[3 * row], p[3 * row + 1]);
        [
            p0 * inverse_s[0] + p1 * inverse_s[2],
            p0 * inverse_s[1] + p1 * inverse_s[3],
        ]
    });
    let w = [state[0], state[1], if inverse { 1.0 / z } else { z }];
    let moved: [f64; 3] = std::array::from_fn(|k| w[k] + gain[k][0] * nu[0] + gain[k][1] * nu[1]);
    let z_new = if inverse { 1.0 / moved[2] } else { moved[2] };
    if !(z_new.is_finite() && z_new > 0.0 && moved[0].is_finite() && moved[1].is_finite()) {
        return Ok(TrackUpdate { nis, fused: false });
    }
    // M = I − K H, the Joseph form M P Mᵀ + r K Kᵀ.
    let mat: [f64; 9] = std::array::from_fn(|k| {
        let (row, col) = (k / 3, k % 3);
        let id = if row == col { 1.0 } else { 0.0 };
        id - if col < 2 { gain[row][col] } else { 0.0 }
    });
    let mp: [f64; 9] = std::array::from_fn(|k| {
        (0..3)
            .map(|l| mat[3 * (k / 3) + l] * p[3 * l + k % 3])
            .sum()
    });
    let back = [1.0, 1.0, if inverse { -z_new * z_new } else { 1.0 }];
    let mut next = [0.0; 9];
    for row in 0..3 {
        for col in row..3 {
            let joseph: f64 = (0..3).map(|l| mp[3 * row + l] * mat[3 * col + l]).sum();
            let kk = gain[row][0] * gain[col][0] + gain[row][1] * gain[col][1];
            let v = (joseph + r * kk) * back[row] * back[col];
            next[3 * row + col] = v;
            next[3 * col + row] = v;
        }
    }
    if next.iter().any(|v| !v.is_finite()) {
        return Ok(TrackUpdate { nis, fused: false });
    }
    state.copy_from_slice(&[moved[0], moved[1], z_new]);
    covariance.copy_from_slice(&next);
    Ok(TrackUpdate { nis, fused: true })
}

/// A newborn track's covariance block: `diag(σ², σ², σ_z²)`, `σ = features_px`,
/// `σ_z = depth_rel · z` (zero without `depth_rel`), uncorrelated with every other track.
pub fn birth_block(noise: &NoiseModel, z: f64) -> [f64; TRACK_BLOCK] {
    let pixel = noise.features_px * noise.features_px;
    let depth = noise.depth_rel.unwrap_or(0.0) * z;
    [pixel, 0.0, 0.0, 0.0, pixel, 0.0, 0.0, 0.0, depth * depth]
}
