//! What a tool's run will hold in memory, estimated before it starts, and the limit it is
//! checked against: a scenario inside every documented range (1e6 periods of 1,000 points)
//! or a filter over 10,000 points asks for tens of gigabytes, and is refused with the figure
//! instead of ending in an aborted allocation.
//!
//! The estimates count the large buffers (the traces of every run kept for the tables and
//! files, the truth of a blackout study, the filter's dense covariance algebra); they are
//! upper bounds of what those buffers take, to within the small per-run state.

use crate::SimError;
use crate::scenario::Scenario;
use crate::simulate::{self, Method};
use vislink_core::Feature;

/// The default memory limit of a run, bytes: 4 GiB. The command line's `--max-memory`
/// raises (or lowers) it.
pub const DEFAULT_LIMIT: u64 = 4 << 30;

/// `bytes` in binary units, three significant digits: `512 B`, `1.50 KiB`, `44.7 GiB`.
pub fn format_bytes(bytes: u64) -> String {
    const UNITS: [&str; 7] = ["B", "KiB", "MiB", "GiB", "TiB", "PiB", "EiB"];
    let mut value = bytes as f64;
    let mut unit = 0;
    while value >= 1024.0 && unit + 1 < UNITS.len() {
        value /= 1024.0;
        unit += 1;
    }
    match unit {
        0 => format!("{bytes} B"),
        _ if value >= 100.0 => format!("{value:.0} {}", UNITS[unit]),
        _ if value >= 10.0 => format!("{value:.1} {}", UNITS[unit]),
        _ => format!("{value:.2} {}", UNITS[unit]),
    }
}

/// A size as a user writes it: a whole number of bytes, optionally followed by `K`, `M`,
/// `G` or `T` (binary multiples, with or without `iB`/`B`): `4G`, `512MiB`, `1000000`.
///
/// # Errors
/// A message naming what was wrong, for the caller to place.
pub fn parse_bytes(text: &str) -> Result<u64, String> {
    let t = text.trim();
    let digits = t.bytes().take_while(u8::is_ascii_digit).count();
    let (number, unit) = t.split_at(digits);
    let shift = match unit.trim().to_ascii_uppercase().as_str() {
        "" | "B" => 0,
        "K" | "KB" | "KIB" => 10,
        "M" | "MB" | "MIB" => 20,
        "G" | "GB" | "GIB" => 30,
        "T" | "TB" | "TIB" => 40,
        _ => {
            return Err(format!(
                "`{}` is not a size: write a whole number of bytes, optionally followed by K, M, G or T",
                vislink_core::text::echo(text)
            ));
        }
    };
    let n: u64 = number.parse().map_err(|_| {
        format!(
            "`{}` is not a size: write a whole number of bytes, optionally followed by K, M, G or T",
            vislink_core::text::echo(text)
        )
    })?;
    n.checked_mul(1u64 << shift)
        .ok_or_else(|| format!("`{}` is too large a size", vislink_core::text::echo(text)))
}

/// Refuses a run whose estimate `needed` exceeds `limit`, naming `what` and both figures.
///
/// # Errors
/// [`SimError::TooMuchMemory`].
pub fn check(what: impl FnOnce() -> String, needed: u64, limit: u64) -> Result<(), SimError> {
    if needed <= limit {
        Ok(())
    } else {
        Err(SimError::TooMuchMemory {
            what: what(),
            needed,
            limit,
        })
    }
}

/// `a × b × c ...` in bytes of `f64`, saturating.
fn words(factors: &[u64]) -> u64 {
    factors.iter().fold(8u64, |acc, &f| acc.saturating_mul(f))
}

/// The trace of one closed-loop run of `scenario` by `method`: one row per control instant
/// of [`simulate::trace_width`] numbers.
fn trace_bytes(scenario: &Scenario, method: &Method) -> u64 {
    let points = scenario.landmarks().len();
    let filter = matches!(method, Method::Scheme(name) if crate::noise::predictor(name).is_some());
    words(&[
        scenario.steps as u64 + 1,
        simulate::trace_width(points, filter) as u64,
    ])
}

/// The filter's own buffers for a run of `method` (none for a plain scheme).
fn filter_bytes(scenario: &Scenario, method: &Method) -> u64 {
    match method {
        Method::Scheme(name) if crate::noise::predictor(name).is_some() => {
            vislink_filter::Ekf::memory_bytes(&scenario.points() as &dyn Feature, 3)
        }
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
    let dim = 3 * scenario.landmarks().len() as u64;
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sizes_read_and_print() {
        assert_eq!(parse_bytes("4G"), Ok(4 << 30));
        assert_eq!(parse_bytes("512MiB"), Ok(512 << 20));
        assert_eq!(parse_bytes(" 1000 "), Ok(1000));
        assert!(parse_bytes("4.5G").is_err());
        assert!(parse_bytes("-1").is_err());
        assert!(parse_bytes("99999999999T").is_err());
        assert_eq!(format_bytes(512), "512 B");
        assert_eq!(format_bytes(1536), "1.50 KiB");
        assert_eq!(format_bytes(48_000_000_000), "44.7 GiB");
        assert_eq!(format_bytes(u64::MAX), "16.0 EiB");
    }
}
