//! The update with an image: the per-group fault test, then the fusion of the groups not
//! flagged (Joseph form): `S` factored by faer's Cholesky, the Joseph form by plain loops
//! or on faer's blocked kernels.

use crate::{Ekf, FilterError, UpdateReport, linalg};
use faer::dyn_stack::{MemStack, StackReq};
use faer::linalg::cholesky::llt;
use faer::linalg::matmul::matmul;
use faer::{Accum, MatMut, MatRef, Par};
use vislink_core::{CoreError, Reconstructor};

/// faer's workspace for the fast update of a `dim`-state filter: the Cholesky factorization
/// of an innovation covariance of up to `dim` components (the triangular solves need none).
pub(crate) fn faer_scratch(dim: usize) -> StackReq {
    llt::factor::cholesky_in_place_scratch::<f64>(dim, Par::Seq, Default::default())
}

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
        self.check_measurement(measurement, mask)?;
        let r = self.noise.features_px * self.noise.features_px;
        let mut report = self.test_groups(measurement, mask, r)?;
        if self.scratch.selected.is_empty() {
            return Ok(report);
        }
        report.nis = self.nis_of(0, measurement, r)?;
        self.gain();
        self.updated_state();
        self.mean
            .feature()
            .check_state(&self.scratch.updated_state)?;
        let fast = self.fast_algebra();
        if fast {
            self.joseph_fast(r);
        } else {
            self.joseph_hand_written(r);
        }
        Self::check_covariance("updated covariance", &self.scratch.next_covariance)?;
        // The mean takes the updated state (and restarts its scheme's history).
        self.mean
            .reanchor(&self.scratch.updated_state, &self.scratch.all_components)?;
        std::mem::swap(
            &mut self.filter_covariance,
            &mut self.scratch.next_covariance,
        );
        self.refresh_state_covariance_with(fast);
        Ok(report)
    }

    /// Checks an update's `measurement` and `mask` lengths and that every used measured
    /// component is finite.
    fn check_measurement(
        &self,
        measurement: &[f64],
        mask: Option<&[bool]>,
    ) -> Result<(), FilterError> {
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
        for &i in &self.measured {
            if mask.is_none_or(|m| m[i]) && !measurement[i].is_finite() {
                return Err(CoreError::NonFinite {
                    what: "measurement",
                    index: i,
                    value: measurement[i],
                }
                .into());
            }
        }
        Ok(())
    }

    /// The per-group fault tests: selects the used measured components of every group whose
    /// NIS passes the gate (a NaN statistic, an overflowing innovation, is flagged too), and
    /// reports the flagged ones (`nis` still 0).
    fn test_groups(
        &mut self,
        measurement: &[f64],
        mask: Option<&[bool]>,
        r: f64,
    ) -> Result<UpdateReport, FilterError> {
        let mut report = UpdateReport {
            nis: 0.0,
            dof: 0,
            fault: false,
            flagged: 0,
            first_flagged: None,
        };
        self.scratch.selected.clear();
        for g in 0..self.groups.len() {
            let (start, len) = self.groups[g];
            let first = self.scratch.selected.len();
            for &i in &self.measured[start..start + len] {
                if mask.is_none_or(|m| m[i]) {
                    self.scratch.selected.push(i);
                }
            }
            let nis = self.nis_of(first, measurement, r)?;
            self.group_nis[g] = nis;
            let flagged = !crate::within_gate(nis, self.config.gate);
            self.group_flagged[g] = flagged;
            if flagged {
                self.scratch.selected.truncate(first);
                report.flagged += 1;
                report.first_flagged.get_or_insert(g);
            }
        }
        report.fault = report.flagged > 0;
        report.dof = self.scratch.selected.len();
        Ok(report)
    }

    /// The transposed gain `Kᵀ = S⁻¹ H P` (`m × n`, in `gain_transposed`), `S` as factored by
    /// [`nis_of`](Self::nis_of) of every selected component.
    fn gain(&mut self) {
        let n = self.dim;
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
            MemStack::new(&mut self.scratch.stack),
        );
    }

    /// The updated mean `w + K ν` in the filter's coordinates (`w = ψ`, or `1/ψ` for an
    /// inverted hidden component), mapped back to the state (in `updated_state`).
    fn updated_state(&mut self) {
        let n = self.dim;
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
        for a in 0..self.scratch.selected.len() {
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
    }

    /// `next_covariance ← M P Mᵀ + r K Kᵀ`, `M = I − K H` (the Joseph form), by hand-written
    /// loops: `(M P)_ij = P_ij − Σ_a Kᵀ_ai P_{sel_a j}`, then each row of `(M P) Mᵀ`, then
    /// the symmetrized sum with `r K Kᵀ` (`O(n² k)` for `k` fused components).
    fn joseph_hand_written(&mut self, r: f64) {
        let n = self.dim;
        let (m, sel) = (self.scratch.selected.len(), &self.scratch.selected);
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
    }

    /// The Joseph form of [`joseph_hand_written`](Self::joseph_hand_written) as two matrix
    /// products on faer, `B = H P` (in `innovation_covariance`, whose factor of `S` is no
    /// longer needed), `K` (`n × k`, the column-major view
    /// of `Kᵀ`):
    ///
    /// ```text
    /// C = P − K B = M P,   E = r K − C Hᵀ,   M P Mᵀ + r K Kᵀ = C − C Hᵀ Kᵀ + r K Kᵀ = C + E Kᵀ,
    /// ```
    ///
    /// then symmetrized, `(X + Xᵀ)/2` (`4 n² k` flops in blocked kernels). `C` is kept in
    /// the column-major view of `next_covariance`, so that its columns `C Hᵀ` are contiguous.
    fn joseph_fast(&mut self, r: f64) {
        let n = self.dim;
        let (m, sel) = (self.scratch.selected.len(), &self.scratch.selected);
        let next = &mut self.scratch.next_covariance[..n * n];
        // P is symmetric: its row-major storage is its column-major view too.
        next.copy_from_slice(&self.filter_covariance);
        let k = MatRef::from_column_major_slice(&self.scratch.gain_transposed[..m * n], n, m);
        let e = &mut self.scratch.innovation_covariance[..m * n];
        for (a, &i) in sel.iter().enumerate() {
            e[a * n..(a + 1) * n].copy_from_slice(&self.filter_covariance[i * n..(i + 1) * n]);
        }
        {
            let b = MatRef::from_row_major_slice(&*e, m, n);
            let c = MatMut::from_column_major_slice_mut(&mut *next, n, n);
            matmul(c, Accum::Add, k, b, -1.0, Par::Seq);
        }
        for (a, &j) in sel.iter().enumerate() {
            let column = &next[j * n..(j + 1) * n];
            let gain = &self.scratch.gain_transposed[a * n..(a + 1) * n];
            for ((ev, cv), kv) in e[a * n..(a + 1) * n].iter_mut().zip(column).zip(gain) {
                *ev = r * kv - cv;
            }
        }
        let e = MatRef::from_column_major_slice(&*e, n, m);
        matmul(
            MatMut::from_column_major_slice_mut(&mut *next, n, n),
            Accum::Add,
            e,
            k.transpose(),
            1.0,
            Par::Seq,
        );
        for i in 0..n {
            for j in i + 1..n {
                let v = 0.5 * (next[i * n + j] + next[j * n + i]);
                next[i * n + j] = v;
                next[j * n + i] = v;
            }
        }
    }

    /// Forms `S = H P Hᵀ + R` of the selected components `selected[first..]` (row-major, in
    /// `innovation_covariance`) and their innovation `ν` (in `innovation`).
    fn innovation_covariance_of(&mut self, first: usize, measurement: &[f64], r: f64) {
        let n = self.dim;
        let sel = &self.scratch.selected[first..];
        let m = sel.len();
        for (a, &i) in sel.iter().enumerate() {
            for (b, &j) in sel.iter().enumerate() {
                self.scratch.innovation_covariance[a * m + b] =
                    self.filter_covariance[i * n + j] + if a == b { r } else { 0.0 };
            }
            self.scratch.innovation[a] = measurement[i] - self.mean.state()[i];
        }
    }

    /// NIS `νᵀ S⁻¹ ν` of the selected components `selected[first..]`: forms `S` (factored
    /// in place in `innovation_covariance`, [`linalg::cholesky`]) and the innovation `ν` (in
    /// `innovation`).
    ///
    /// # Errors
    /// [`FilterError::SingularInnovation`] naming the component whose pivot fails, and the
    /// pivot.
    fn nis_of(&mut self, first: usize, measurement: &[f64], r: f64) -> Result<f64, FilterError> {
        let m = self.scratch.selected.len() - first;
        if m == 0 {
            return Ok(0.0);
        }
        self.innovation_covariance_of(first, measurement, r);
        let s = &mut self.scratch.innovation_covariance[..m * m];
        if let Err(j) = linalg::cholesky(s, m, MemStack::new(&mut self.scratch.stack)) {
            self.innovation_covariance_of(first, measurement, r);
            let pivot = linalg::failed_pivot(
                &mut self.scratch.innovation_covariance[..m * m],
                m,
                j,
                &mut self.scratch.solved,
                MemStack::new(&mut self.scratch.stack),
            );
            return Err(FilterError::SingularInnovation {
                component: self.scratch.selected[first + j],
                pivot,
            });
        }
        self.scratch.solved[..m].copy_from_slice(&self.scratch.innovation[..m]);
        linalg::cholesky_solve(
            &self.scratch.innovation_covariance[..m * m],
            &mut self.scratch.solved[..m],
            m,
            1,
            MemStack::new(&mut self.scratch.stack),
        );
        Ok((0..m)
            .map(|a| self.scratch.innovation[a] * self.scratch.solved[a])
            .sum::<f64>())
    }
}
