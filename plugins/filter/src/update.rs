//! The update with an image: the per-group fault test, then the fusion of the groups not
//! flagged (Joseph form).

use crate::{Ekf, FilterError, UpdateReport, linalg};
use vislink_core::CoreError;

impl Ekf {
    /// Fuses an image: `measurement` has the state's length, its measured components (kind
    /// [`ComponentKind::Measured`](vislink_core::ComponentKind::Measured), pixels) are used
    /// and its hidden entries ignored; `mask` (state length), if given, restricts the update
    /// to the measured components where it is true (a partial image). Every group is tested first; flagged groups are not fused (see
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
        self.scratch.selected.clear();
        for g in 0..self.groups.len() {
            let (start, len) = self.groups[g];
            let first = self.scratch.selected.len();
            for &i in &self.measured[start..start + len] {
                if used(i) {
                    self.scratch.selected.push(i);
                }
            }
            let nis = self.nis_of(first, measurement, r)?;
            self.group_nis[g] = nis;
            // A NaN statistic (an overflowing innovation) is flagged too.
            let flagged = nis.is_nan() || nis > self.config.gate;
            self.group_flagged[g] = flagged;
            if flagged {
                self.scratch.selected.truncate(first);
                report.flagged += 1;
                report.first_flagged.get_or_insert(g);
            }
        }
        report.fault = report.flagged > 0;
        report.dof = self.scratch.selected.len();
        if self.scratch.selected.is_empty() {
            return Ok(report);
        }
        report.nis = self.nis_of(0, measurement, r)?;
        // Kᵀ = S⁻¹ H P (S factored by nis_of), m × n.
        let (m, sel) = (self.scratch.selected.len(), &self.scratch.selected);
        for (a, &i) in sel.iter().enumerate() {
            self.scratch.gain_transposed[a * n..(a + 1) * n]
                .copy_from_slice(&self.filter_covariance[i * n..(i + 1) * n]);
        }
        linalg::cholesky_solve(
            &self.scratch.innovation_covariance[..m * m],
            &mut self.scratch.gain_transposed[..m * n],
            m,
            n,
        );
        // Mean.
        // In the filter's coordinates (w = ψ, or 1/ψ for an inverted hidden component).
        let inverse = self.config.inverse_depth;
        for ((w, &x), &h) in self
            .scratch
            .updated_state
            .iter_mut()
            .zip(self.mean.state())
            .zip(&self.hidden)
        {
            *w = if inverse && h { 1.0 / x } else { x };
        }
        for a in 0..m {
            let nu = self.scratch.innovation[a];
            for (w, k) in self
                .scratch
                .updated_state
                .iter_mut()
                .zip(&self.scratch.gain_transposed[a * n..(a + 1) * n])
            {
                *w += k * nu;
            }
        }
        for (w, &h) in self.scratch.updated_state.iter_mut().zip(&self.hidden) {
            if inverse && h {
                *w = 1.0 / *w;
            }
        }
        self.mean
            .feature()
            .check_state(&self.scratch.updated_state)?;
        // Joseph form: M = I − K H; P ← M P Mᵀ + r K Kᵀ.
        let (p, tmp, kt) = (
            &self.filter_covariance,
            &mut self.scratch.next_covariance,
            &self.scratch.gain_transposed,
        );
        for i in 0..n {
            for j in 0..n {
                let kh: f64 = (0..m).map(|a| kt[a * n + i] * p[sel[a] * n + j]).sum();
                tmp[i * n + j] = p[i * n + j] - kh;
            }
        }
        for i in 0..n {
            // Row i of (M P) Mᵀ = row_i − Σ_a (M P)[i, sel_a] Kᵀ[a, :].
            for a in 0..m {
                self.scratch.solved[a] = tmp[i * n + sel[a]];
            }
            for j in 0..n {
                let c: f64 = (0..m).map(|a| self.scratch.solved[a] * kt[a * n + j]).sum();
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
        Self::check_covariance("updated covariance", &self.scratch.next_covariance)?;
        // The mean takes the updated state (and restarts its scheme's history).
        self.mean
            .reanchor(&self.scratch.updated_state, &self.scratch.all_components)?;
        std::mem::swap(
            &mut self.filter_covariance,
            &mut self.scratch.next_covariance,
        );
        self.refresh_state_covariance();
        Ok(report)
    }

    /// NIS of the selected components `selected[first..]`: forms `S` (factored in place in
    /// `innovation_covariance`) and the innovation `ν` (in `innovation`).
    fn nis_of(&mut self, first: usize, measurement: &[f64], r: f64) -> Result<f64, FilterError> {
        let n = self.dim;
        let sel = &self.scratch.selected[first..];
        let m = sel.len();
        if m == 0 {
            return Ok(0.0);
        }
        for (a, &i) in sel.iter().enumerate() {
            for (b, &j) in sel.iter().enumerate() {
                self.scratch.innovation_covariance[a * m + b] =
                    self.filter_covariance[i * n + j] + if a == b { r } else { 0.0 };
            }
            self.scratch.innovation[a] = measurement[i] - self.mean.state()[i];
        }
        if let Err((a, pivot)) =
            linalg::cholesky(&mut self.scratch.innovation_covariance[..m * m], m)
        {
            return Err(FilterError::SingularInnovation {
                component: sel[a],
                pivot,
            });
        }
        self.scratch.solved[..m].copy_from_slice(&self.scratch.innovation[..m]);
        linalg::cholesky_solve(
            &self.scratch.innovation_covariance[..m * m],
            &mut self.scratch.solved[..m],
            m,
            1,
        );
        Ok((0..m)
            .map(|a| self.scratch.innovation[a] * self.scratch.solved[a])
            .sum::<f64>())
    }
}
