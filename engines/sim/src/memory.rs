//! What a simulation's run will hold in memory, estimated before it starts (and checked
//! against a limit by [`vislink_registry::memory::check`]): a scenario inside every documented
//! range (1e6 periods of 1,000 points) asks for tens of gigabytes, and is refused with the
//! figure instead of ending in an aborted allocation.
//!
//! The estimates count the large buffers (the traces of every run kept for the tables and
//! files, the truth of a blackout study, the filter's dense covariance algebra); they are
//! upper bounds of what those buffers take, to within the small per-run state.

use crate::scenario::Scenario;
use crate::simulate::{self, Method};
use vislink_core::Feature;
use vislink_registry::noise::predictor;

/// `a × b × c ...` in bytes of `f64`, saturating.
fn words(factors: &[u64]) -> u64 {
    factors.iter().fold(8u64, |acc, &f| acc.saturating_mul(f))
}

/// The trace of one closed-loop run of `scenario` by `method`: one row per control instant
/// of [`simulate::trace_width`] numbers.
fn trace_bytes(scenario: &Scenario, method: &Method) -> u64 {
    let points = scenario.world.landmarks.len();
    let filter = matches!(method, Method::Scheme(name) if predictor(name).is_some());
    let k = scenario.robot.kinematics.as_ref();
    words(&[
        scenario.steps as u64 + 1,
        simulate::trace_width(points, filter, k.configuration_dim(), k.input_dim()) as u64,
    ])
}

/// The filter's own buffers for a run of `method` (none for a plain scheme).
fn filter_bytes(scenario: &Scenario, method: &Method) -> u64 {
    match method {
        Method::Scheme(name) if predictor(name).is_some() => vislink_filter::Ekf::memory_bytes(
            &scenario.points() as &dyn Feature,
            scenario.robot.kinematics.input_dim(),
        ),
        _ => 0,
    }
}

/// `vislink simulate`: every run's trace is kept (the table, the plots, the files), with the
/// reference run's, and one filter at a time.
pub fn simulate(scenario: &Scenario) -> u64 {
    let methods = simulate::methods(scenario);
    let reference = trace_bytes(scenario, &Method::Baseline(crate::scenario::Baseline::Stop));
    let traces = methods
        .iter()
        .map(|m| trace_bytes(scenario, m))
        .fold(reference, u64::saturating_add);
    let filter = methods
        .iter()
        .map(|m| filter_bytes(scenario, m))
        .max()
        .unwrap_or(0);
    traces.saturating_add(filter)
}

/// `vislink blackout` over blackout lengths up to `longest` seconds: the reference run's
/// trace, the truth of every point at every period of the longest blackout, its inputs,
/// and per scheme its error series.
pub fn blackout(scenario: &Scenario, longest: f64, schemes: usize) -> u64 {
    let periods = if longest.is_finite() && longest > 0.0 {
        (longest / scenario.period).ceil().min(u64::MAX as f64) as u64
    } else {
        0
    };
    let dim = 3 * scenario.world.landmarks.len() as u64;
    let reference = trace_bytes(scenario, &Method::Baseline(crate::scenario::Baseline::Stop));
    reference
        .saturating_add(words(&[periods.saturating_add(1), dim]))
        .saturating_add(words(&[periods, 3]))
        .saturating_add(words(&[periods, 2, schemes as u64]))
}

/// `vislink noise` over `seeds` seeds: the reference run's trace and one run's at a time,
/// one filter at a time, and three figures per method and seed.
pub fn noise_study(scenario: &Scenario, seeds: u64) -> u64 {
    let methods = simulate::methods(scenario);
    let reference = trace_bytes(scenario, &Method::Baseline(crate::scenario::Baseline::Stop));
    let run = methods
        .iter()
        .map(|m| trace_bytes(scenario, m).saturating_add(filter_bytes(scenario, m)))
        .max()
        .unwrap_or(0);
    reference
        .saturating_add(run)
        .saturating_add(words(&[seeds, methods.len() as u64, 3]))
}
