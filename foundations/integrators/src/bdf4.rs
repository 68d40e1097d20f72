//! The fourth-order backward differentiation formula, solved by Newton iterations.

#[allow(unused_imports)]
use crate::prelude::*;

use crate::linear::{FaerLu, solve_block_diagonal};
use crate::multistep::{HistoryPolicy, StepGrid};
use crate::rk4::Rk4;
use vislink_core::{Boundary, CoreError, History, Integrator, System};

/// BDF4's `β = 12/25`.
const BETA: f64 = 12.0 / 25.0;
/// Newton stops when `|Δ_i| ≤ TOLERANCE (1 + |y_i|)` for every component (math §7.2).
const TOLERANCE: f64 = 1e-12;
/// At most this many Newton iterations per step.
const MAX_ITERATIONS: usize = 20;
/// The RK4 starter is sub-stepped so that `h_sub ρ ≤ RK4_STABLE`, `ρ` a bound of the
/// spectral radius of `∂φ/∂ψ` (RK4's stability region holds the left half-disc of radius
/// ~2.6; 2 keeps a margin).
const RK4_STABLE: f64 = 2.0;
/// Upper bound on the starter's sub-steps per step (beyond, the step is refused with
/// [`CoreError::TooStiff`]: `h ρ` over 8192).
const MAX_STARTER_SUBSTEPS: usize = 1 << 12;
/// Blocks up to this size fit in the storage reserved by `prepare`.
const RESERVED_BLOCK: usize = 64;
const CONTEXT: &str = "BDF4 Newton matrix I - (12/25) h dphi/dpsi";

/// BDF4 (`bdf4`, order 4; `bdf4-cont` with [`HistoryPolicy::CarryAcrossPeriods`]),
/// implicit (math §7.2):
///
/// ```text
/// ψ_{n+1} = (48 ψ_n − 36 ψ_{n−1} + 16 ψ_{n−2} − 3 ψ_{n−3})/25 + (12/25) h φ(ψ_{n+1}, t_{n+1})
/// ```
///
/// solved for `y = ψ_{n+1}` by Newton's method on `G(y) = y − r − β h φ(y, t_{n+1})`:
/// start from the cubic extrapolation `y⁰ = 4ψ_n − 6ψ_{n−1} + 4ψ_{n−2} − ψ_{n−3}`, solve
/// `(I − β h ∂φ/∂ψ(yᵐ)) Δ = −G(yᵐ)`, stop when `|Δ_i| ≤ 1e-12 (1 + |y_i|)` for every
/// component; after 20 iterations without that, [`CoreError::NewtonDidNotConverge`].
/// Each iteration costs one evaluation of `φ` and one Jacobian.
///
/// The Jacobian is the system's ([`System::rate_jacobian`]: analytic for points, central
/// differences of the feature's rate by default for user features), in its block-diagonal
/// [`BlockLayout`](vislink_core::BlockLayout). A system without one (it answers
/// [`CoreError::Unsupported`], e.g. an [`FnSystem`](vislink_core::FnSystem)) gets central
/// differences of [`System::rate`] in its `jacobian_layout`, one perturbed column of every
/// block at a time (`2 b_max` evaluations); the scheme remembers that until the next
/// [`Integrator::prepare`]. Each block of the Newton matrix is solved by LU with partial
/// pivoting ([`crate::linear`]) on storage allocated in `prepare` (room for any layout whose
/// blocks have at most 64 components, or any layout if the dimension is at most 64; a larger
/// dense block grows the storage once, at its first step): the points' 3 × 3 blocks by
/// nalgebra's fixed-size LU, every other block by faer's blocked LU
/// ([`FaerLu`](crate::linear::FaerLu)). A singular block is [`CoreError::Singular`].
///
/// History (states `ψ_n .. ψ_{n−3}`, a fixed-capacity [`History`]): after a (re)start the
/// first 3 sub-steps are RK4 steps ([`Rk4::step_on`]). So that a stiff system cannot blow up
/// in the starter, each starter step is split into `m = ⌈h ρ / 2⌉` RK4 sub-steps, `ρ` the
/// largest `min(‖B‖∞, ‖B‖₁)` over the diagonally balanced blocks `B` of the Jacobian at the
/// restart (a bound of the spectral radius, independent of the components' units); on the
/// vision systems here `ρ` is below 1 s⁻¹, so `m = 1`: plain RK4. The restart's Jacobian
/// costs no evaluation of `φ` when it is analytic.
///
/// The constant-step assumption is checked, never assumed: a step whose `h` differs from the
/// last one, or that does not start where the last one ended (`t ≠ t_last + h_last`), or from
/// another state than the last result **restarts** the history (it is not rescaled), as do
/// [`Integrator::restart`] and, unless the policy carries it across,
/// [`Integrator::begin_period`] on [`Boundary::InputsChanged`].
///
/// ```
/// use vislink_core::{FnSystem, Integrator};
/// use vislink_integrators::Bdf4;
///
/// // y' = −y from y(0) = 1 over [0, 1] in 20 steps.
/// let mut bdf = Bdf4::new();
/// bdf.prepare(1);
/// let mut sys = FnSystem::new(1, |_t, y: &[f64], out: &mut [f64]| { out[0] = -y[0]; Ok(()) });
/// let mut y = [1.0];
/// for n in 0..20 {
///     bdf.step(&mut sys, n as f64 * 0.05, 0.05, &mut y)?;
/// }
/// assert!((y[0] - (-1.0f64).exp()).abs() < 1e-6);
/// assert!(bdf.last_iterations() <= 3);
/// # Ok::<(), vislink_core::CoreError>(())
/// ```
#[derive(Debug, Clone)]
pub struct Bdf4 {
    policy: HistoryPolicy,
    rk4: Rk4,
    states: History,
    grid: Option<StepGrid>,
    starter_substeps: usize,
    dim: usize,
    y: Vec<f64>,
    r: Vec<f64>,
    rate: Vec<f64>,
    delta: Vec<f64>,
    jacobian: Vec<f64>,
    /// faer's LU of the Newton matrix's blocks other than 3 × 3 (reserved in `prepare`).
    lu: FaerLu,
    blocks: Vec<usize>,
    probe: Vec<f64>,
    plus: Vec<f64>,
    minus: Vec<f64>,
    no_analytic_jacobian: bool,
    last_iterations: usize,
    total_iterations: u64,
    starts: u64,
    starter_steps: u64,
    multistep_steps: u64,
}

impl Default for Bdf4 {
    fn default() -> Self {
        Self::with_policy(HistoryPolicy::RestartEachPeriod)
    }
}

impl Bdf4 {
    /// BDF4 with the canonical policy, `bdf4` (call [`Integrator::prepare`] before stepping).
    pub fn new() -> Self {
        Self::default()
    }

    /// The seed-like variant `bdf4-cont`: history carried across period boundaries (order 1
    /// on inputs that change, math §7.3).
    pub fn carried() -> Self {
        Self::with_policy(HistoryPolicy::CarryAcrossPeriods)
    }

    /// BDF4 with the given history policy.
    pub fn with_policy(policy: HistoryPolicy) -> Self {
        Bdf4 {
            policy,
            rk4: Rk4::new(),
            states: History::new(4, 0),
            grid: None,
            starter_substeps: 1,
            dim: 0,
            y: Vec::new(),
            r: Vec::new(),
            rate: Vec::new(),
            delta: Vec::new(),
            jacobian: Vec::new(),
            lu: FaerLu::new(),
            blocks: Vec::new(),
            probe: Vec::new(),
            plus: Vec::new(),
            minus: Vec::new(),
            no_analytic_jacobian: false,
            last_iterations: 0,
            total_iterations: 0,
            starts: 0,
            starter_steps: 0,
            multistep_steps: 0,
        }
    }

    /// The history policy.
    pub fn policy(&self) -> HistoryPolicy {
        self.policy
    }

    /// Newton iterations of the last step (0 after an RK4 starter step).
    pub fn last_iterations(&self) -> usize {
        self.last_iterations
    }

    /// Newton iterations of every BDF4 step so far.
    pub fn total_iterations(&self) -> u64 {
        self.total_iterations
    }

    /// Number of times the history was started afresh (each begins with 3 RK4 steps).
    pub fn starts(&self) -> u64 {
        self.starts
    }

    /// Number of RK4 starter steps taken (each of one or more RK4 sub-steps).
    pub fn starter_steps(&self) -> u64 {
        self.starter_steps
    }

    /// RK4 sub-steps per starter step chosen at the last restart (1 unless stiff).
    pub fn starter_substeps(&self) -> usize {
        self.starter_substeps
    }

    /// Number of BDF4 (Newton) steps taken.
    pub fn multistep_steps(&self) -> u64 {
        self.multistep_steps
    }

    /// Writes `∂φ/∂ψ (y, t)` into `self.jacobian` in the system's block layout (recorded in
    /// `self.blocks`): the system's own, or central differences of its rate.
    fn jacobian_at(&mut self, system: &mut dyn System, t: f64, y: &[f64]) -> Result<(), CoreError> {
        let layout = system.jacobian_layout();
        layout.check(self.dim)?;
        self.blocks.clear();
        let mut largest = 0;
        // `blocks` has capacity `dim`, and there are at most `dim` non-empty blocks.
        layout.for_each_block(self.dim, |_, b| {
            if b > 0 {
                largest = largest.max(b);
                self.blocks.push(b);
            }
        });
        let needed = layout.storage_len(self.dim);
        if self.jacobian.len() < needed {
            self.jacobian.resize(needed, 0.0);
        }
        if !self.no_analytic_jacobian {
            match system.rate_jacobian(t, y, &mut self.jacobian[..needed]) {
                Ok(()) => return Ok(()),
                Err(CoreError::Unsupported { .. }) => self.no_analytic_jacobian = true,
                Err(e) => return Err(e),
            }
        }
        // Central differences, column `c` of every block at once (the blocks are decoupled).
        let scale = f64::EPSILON.cbrt();
        self.probe.copy_from_slice(y);
        for c in 0..largest {
            let mut offset = 0;
            for &b in &self.blocks {
                if c < b {
                    let j = offset + c;
                    self.probe[j] = y[j] + scale * y[j].abs().max(1.0);
                }
                offset += b;
            }
            system.rate(t, &self.probe, &mut self.plus)?;
            let mut offset = 0;
            for &b in &self.blocks {
                if c < b {
                    let j = offset + c;
                    self.probe[j] = y[j] - scale * y[j].abs().max(1.0);
                }
                offset += b;
            }
            system.rate(t, &self.probe, &mut self.minus)?;
            let (mut offset, mut start) = (0, 0);
            for &b in &self.blocks {
                if c < b {
                    let j = offset + c;
                    let step = scale * y[j].abs().max(1.0);
                    self.probe[j] = y[j];
                    for row in 0..b {
                        let i = offset + row;
                        self.jacobian[start + row * b + c] =
                            (self.plus[i] - self.minus[i]) / (2.0 * step);
                    }
                }
                offset += b;
                start += b * b;
            }
        }
        Ok(())
    }

    /// Chooses the starter's RK4 sub-steps from the Jacobian at the restart.
    fn choose_starter(
        &mut self,
        system: &mut dyn System,
        t: f64,
        h: f64,
        psi: &[f64],
    ) -> Result<(), CoreError> {
        self.jacobian_at(system, t, psi)?;
        let mut rho = 0.0f64;
        let mut start = 0;
        for &b in &self.blocks {
            rho = rho.max(spectral_bound(&mut self.jacobian[start..start + b * b], b));
            start += b * b;
        }
        let stiffness = h.abs() * rho;
        let m = (stiffness / RK4_STABLE).ceil();
        if !stiffness.is_nan() && m > MAX_STARTER_SUBSTEPS as f64 {
            return Err(CoreError::TooStiff {
                scheme: "bdf4",
                stiffness,
                needed: m,
                limit: MAX_STARTER_SUBSTEPS,
            });
        }
        self.starter_substeps = if m >= 1.0 { m as usize } else { 1 };
        Ok(())
    }

    /// One BDF4 step's Newton iterations on `y = r + β h φ(y, t + h)`, from the extrapolated
    /// history (the result in `self.y`).
    fn newton(&mut self, system: &mut dyn System, t: f64, h: f64) -> Result<(), CoreError> {
        self.start_newton();
        let (t1, bh) = (t + h, BETA * h);
        let mut correction = f64::NAN;
        for iteration in 1..=MAX_ITERATIONS {
            system.rate(t1, &self.y, &mut self.rate)?;
            for i in 0..self.dim {
                self.delta[i] = -(self.y[i] - self.r[i] - bh * self.rate[i]);
            }
            let y = core::mem::take(&mut self.y);
            let jacobian = self.jacobian_at(system, t1, &y);
            self.y = y;
            jacobian?;
            let reference = self.newton_matrix(bh);
            solve_block_diagonal(
                &self.blocks,
                &self.jacobian,
                &mut self.lu,
                &mut self.delta,
                reference,
                CONTEXT,
            )?;
            correction = self.apply_correction();
            if correction.is_nan() {
                return Err(CoreError::NewtonDidNotConverge {
                    iterations: iteration,
                    t: t1,
                    correction,
                    tolerance: TOLERANCE,
                });
            }
            if correction <= TOLERANCE {
                self.last_iterations = iteration;
                self.total_iterations += iteration as u64;
                return Ok(());
            }
        }
        Err(CoreError::NewtonDidNotConverge {
            iterations: MAX_ITERATIONS,
            t: t1,
            correction,
            tolerance: TOLERANCE,
        })
    }

    /// The step's constant part `r = (48 ψ_n − 36 ψ_{n−1} + 16 ψ_{n−2} − 3 ψ_{n−3})/25` and
    /// Newton's starting guess, the cubic extrapolation
    /// `y = 4 ψ_n − 6 ψ_{n−1} + 4 ψ_{n−2} − ψ_{n−3}`.
    fn start_newton(&mut self) {
        let (p0, p1, p2, p3) = match (
            self.states.get(0),
            self.states.get(1),
            self.states.get(2),
            self.states.get(3),
        ) {
            (Some(a), Some(b), Some(c), Some(d)) => (a, b, c, d),
            _ => unreachable!("four states are stored after three starter steps"),
        };
        for i in 0..self.dim {
            self.r[i] = (48.0 * p0[i] - 36.0 * p1[i] + 16.0 * p2[i] - 3.0 * p3[i]) / 25.0;
            self.y[i] = 4.0 * p0[i] - 6.0 * p1[i] + 4.0 * p2[i] - p3[i];
        }
    }

    /// Overwrites the Jacobian's blocks by the Newton matrix `I − β h J` (`bh = β h`) and
    /// returns the magnitude its entries were formed from, `max(1, 1 + |β h J_ij|)`, for the
    /// singularity test.
    fn newton_matrix(&mut self, bh: f64) -> f64 {
        let mut reference = 1.0f64;
        let mut start = 0;
        for &b in &self.blocks {
            for (index, v) in self.jacobian[start..start + b * b].iter_mut().enumerate() {
                reference = reference.max(1.0 + (bh * *v).abs());
                *v = if index / b == index % b { 1.0 } else { 0.0 } - bh * *v;
            }
            start += b * b;
        }
        reference
    }

    /// `y ← y + Δ`; returns the largest scaled correction `|Δ_i| / (1 + |y_i|)` (NaN if any is
    /// not a number).
    fn apply_correction(&mut self) -> f64 {
        let mut correction = 0.0f64;
        for i in 0..self.dim {
            self.y[i] += self.delta[i];
            let scaled = self.delta[i].abs() / (1.0 + self.y[i].abs());
            correction = if scaled.is_nan() {
                f64::NAN
            } else {
                correction.max(scaled)
            };
        }
        correction
    }
}

/// An upper bound of the spectral radius of the `b × b` block `a` (row-major): the smaller of
/// its `∞`- and `1`-norms after a few sweeps of Osborne's diagonal balancing, which
/// overwrites `a` by a similar matrix. Balancing makes the bound independent of the units of
/// the state's components (pixels against metres for a point: the raw norms would be
/// dominated by `∂Ẋ/∂z`, two orders of magnitude above the eigenvalues).
fn spectral_bound(a: &mut [f64], b: usize) -> f64 {
    for _ in 0..8 {
        for i in 0..b {
            let (mut row, mut col) = (0.0, 0.0);
            for j in (0..b).filter(|&j| j != i) {
                row += a[i * b + j].abs();
                col += a[j * b + i].abs();
            }
            if row > 0.0 && col > 0.0 && row.is_finite() && col.is_finite() {
                let f = (row / col).sqrt();
                for j in 0..b {
                    a[i * b + j] /= f;
                    a[j * b + i] *= f;
                }
            }
        }
    }
    let inf = (0..b)
        .map(|i| a[i * b..(i + 1) * b].iter().map(|v| v.abs()).sum::<f64>())
        .fold(0.0, f64::max);
    let one = (0..b)
        .map(|j| (0..b).map(|i| a[i * b + j].abs()).sum::<f64>())
        .fold(0.0, f64::max);
    inf.min(one)
}

impl Integrator for Bdf4 {
    fn name(&self) -> String {
        self.policy.scheme_name("bdf4")
    }

    fn order(&self) -> Option<u32> {
        Some(self.policy.order(4))
    }

    fn prepare(&mut self, dim: usize) {
        self.rk4.prepare(dim);
        if self.states.dim() != dim {
            self.states = History::new(4, dim);
        }
        self.dim = dim;
        for b in [
            &mut self.y,
            &mut self.r,
            &mut self.rate,
            &mut self.delta,
            &mut self.probe,
            &mut self.plus,
            &mut self.minus,
        ] {
            b.resize(dim, 0.0);
        }
        let reserved = dim.min(RESERVED_BLOCK);
        self.jacobian.resize(dim * reserved, 0.0);
        self.lu.reserve(reserved);
        self.blocks = Vec::with_capacity(dim);
        self.no_analytic_jacobian = false;
        self.restart();
    }

    fn restart(&mut self) {
        self.states.clear();
        self.grid = None;
    }

    fn begin_period(&mut self, boundary: Boundary) {
        if self.policy.restarts_at(boundary) {
            self.restart();
        }
    }

    fn step(
        &mut self,
        system: &mut dyn System,
        t: f64,
        h: f64,
        psi: &mut [f64],
    ) -> Result<(), CoreError> {
        CoreError::check_len("state (BDF4 was prepared for another size)", self.dim, psi)?;
        let continues = self
            .grid
            .is_some_and(|g| g.continues(t, h) && self.states.get(0) == Some(&*psi));
        if !continues {
            self.restart();
            self.starts += 1;
            self.choose_starter(system, t, h, psi)?;
            self.states.push(psi);
        }
        // Any failure below leaves a history that must not be reused.
        self.grid = None;
        self.last_iterations = 0;
        if self.states.len() < 4 {
            let m = self.starter_substeps;
            let hs = h / m as f64;
            for s in 0..m {
                self.rk4.step_on(system, t + s as f64 * hs, hs, psi)?;
            }
            self.starter_steps += 1;
        } else {
            self.newton(system, t, h)?;
            psi.copy_from_slice(&self.y);
            self.multistep_steps += 1;
        }
        self.states.push(psi);
        self.grid = Some(StepGrid { next_t: t + h, h });
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::spectral_bound;
    use crate::Bdf4;
    use vislink_core::{BlockLayout, CoreError, Integrator, System};

    /// `y' = A y`, `A` two decoupled 50 × 50 blocks (damped, coupled within each block),
    /// declared either as one dense 100 × 100 block (solved by faer's LU) or as its two
    /// blocks (solved by the hand-written LU).
    struct Linear {
        dense: bool,
        a: Vec<f64>,
    }

    impl Linear {
        fn new(dense: bool) -> Self {
            let n = 100;
            let mut a = vec![0.0; n * n];
            for i in 0..n {
                for j in 0..n {
                    if i / 50 == j / 50 {
                        let x = ((i * 31 + j * 17) % 23) as f64 / 23.0 - 0.5;
                        a[i * n + j] = if i == j { -2.0 - x } else { 0.05 * x };
                    }
                }
            }
            Linear { dense, a }
        }
    }

    impl System for Linear {
        fn dim(&self) -> usize {
            100
        }
        fn rate(&mut self, _t: f64, y: &[f64], out: &mut [f64]) -> Result<(), CoreError> {
            for (o, row) in out.iter_mut().zip(self.a.chunks_exact(100)) {
                *o = row.iter().zip(y).map(|(a, y)| a * y).sum();
            }
            Ok(())
        }
        fn jacobian_layout(&self) -> BlockLayout<'_> {
            if self.dense {
                BlockLayout::Uniform(100)
            } else {
                BlockLayout::Uniform(50)
            }
        }
        fn rate_jacobian(&mut self, _t: f64, _y: &[f64], out: &mut [f64]) -> Result<(), CoreError> {
            if self.dense {
                out.copy_from_slice(&self.a);
            } else {
                for b in 0..2 {
                    for r in 0..50 {
                        for c in 0..50 {
                            out[b * 2500 + r * 50 + c] = self.a[(50 * b + r) * 100 + 50 * b + c];
                        }
                    }
                }
            }
            Ok(())
        }
    }

    #[test]
    fn faer_lu_of_a_large_dense_block_agrees_with_the_hand_written_blocks() {
        let mut results = Vec::new();
        for dense in [true, false] {
            let mut system = Linear::new(dense);
            let mut bdf = Bdf4::new();
            bdf.prepare(100);
            let mut y: Vec<f64> = (0..100).map(|i| 1.0 + 0.01 * i as f64).collect();
            for n in 0..20 {
                bdf.step(&mut system, n as f64 * 0.05, 0.05, &mut y)
                    .unwrap();
            }
            assert!(bdf.multistep_steps() > 10);
            results.push(y);
        }
        for (a, b) in results[0].iter().zip(&results[1]) {
            assert!((a - b).abs() <= 1e-13 * b.abs().max(1e-3), "{a} vs {b}");
        }
    }

    #[test]
    fn balancing_removes_the_units_from_the_spectral_bound() {
        // Eigenvalues ±i (|λ| = 1), raw norms 1000.
        let mut a = [0.0, 1e3, -1e-3, 0.0];
        let bound = spectral_bound(&mut a, 2);
        assert!((bound - 1.0).abs() < 1e-12, "{bound}");
        // Triangular: nothing to balance; the bound stays above |λ| = 2.
        let mut t = [1.0, 100.0, 0.0, 2.0];
        assert_eq!(spectral_bound(&mut t, 2), 101.0);
    }
}
