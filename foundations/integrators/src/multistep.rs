//! What the multistep schemes share: the history policy across control periods and the
//! constant-step check (math §7.3).

#[allow(unused_imports)]
use crate::prelude::*;
use vislink_core::Boundary;

/// How a multistep scheme treats its history at a control-period boundary where the inputs
/// changed (math §7.3).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum HistoryPolicy {
    /// The canonical policy (`abm4`, `bdf4`): restart the history at every boundary where the
    /// inputs changed ([`Boundary::InputsChanged`](vislink_core::Boundary)), so that it never
    /// straddles the jump of `φ` in `t`; the first 3 sub-steps of each such period are RK4
    /// steps. Order 4.
    #[default]
    RestartEachPeriod,
    /// The seed-like variant (`abm4-cont`, `bdf4-cont`): bootstrap once, then carry the
    /// history across every boundary. ABM4 replaces only `φ_n` by `φ(ψ_n, t_k)` evaluated
    /// with the new input (its newest rate is evaluated at the start of each step, on the
    /// system of the new period); BDF4 keeps its past states. A history straddling the jump
    /// drops both schemes to **order 1**; provided to show that loss, not for use.
    CarryAcrossPeriods,
}

impl HistoryPolicy {
    /// The name of the multistep scheme `base` (`abm4`, `bdf4`) under this policy: `base`,
    /// or `base-cont` for the carried history.
    pub(crate) fn scheme_name(self, base: &str) -> String {
        match self {
            HistoryPolicy::RestartEachPeriod => base.into(),
            HistoryPolicy::CarryAcrossPeriods => format!("{base}-cont"),
        }
    }

    /// The order of a scheme of order `order` under this policy: `order`, or 1 for the
    /// carried history (it straddles the inputs' jumps).
    pub(crate) fn order(self, order: u32) -> u32 {
        match self {
            HistoryPolicy::RestartEachPeriod => order,
            HistoryPolicy::CarryAcrossPeriods => 1,
        }
    }

    /// Whether the history restarts at `boundary`: where the inputs changed, under
    /// [`HistoryPolicy::RestartEachPeriod`].
    pub(crate) fn restarts_at(self, boundary: Boundary) -> bool {
        boundary == Boundary::InputsChanged && self == HistoryPolicy::RestartEachPeriod
    }
}

/// The constant-step grid of the stored history: the history is reused only by a step that
/// starts where the last one ended, with the same `h`.
///
/// Tolerances: `|h − h_last| ≤ 1e-9 h_last` (a relative change below 1e-9 costs nothing in
/// accuracy, and absorbs the rounding of `Ts` computed from logged times), and
/// `|t − (t_last + h_last)| ≤ 1e-9 h + 8 ε |t|` (rounding of accumulated times).
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct StepGrid {
    pub next_t: f64,
    pub h: f64,
}

impl StepGrid {
    /// Whether a step `(t, h)` continues this grid.
    pub fn continues(&self, t: f64, h: f64) -> bool {
        (h - self.h).abs() <= 1e-9 * self.h.abs()
            && (t - self.next_t).abs() <= 1e-9 * h.abs() + 8.0 * f64::EPSILON * t.abs()
    }
}
