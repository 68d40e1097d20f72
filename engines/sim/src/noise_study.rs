//! The noise study: a scenario with a `[noise]` table run over many noise
//! seeds, the plain reconstruction against the filter's, during the blackout and after it.
//!
//! Seed `s` runs the scenario with `[noise] seed = seed + s` ([`study`]); every method of the
//! scenario sees the same noise in a given seed (its images and odometry are drawn in the
//! same order). Per run it takes the [`NoiseMetrics`](crate::metrics::NoiseMetrics):
//! `during_rms_px` (the reconstruction's RMS image error over the instants without image),
//! `after_rms_px` (the error of the features the controller runs on, over the instants with
//! an image after the first loss) and the final task error; over the seeds it gives the mean
//! and the 95th percentile (nearest rank). A run that stops early (a landmark leaving the
//! image, an estimator failure) is counted as such and left out of the statistics.

use crate::SimError;
use crate::scenario::Scenario;
use crate::simulate::{self, Method};

/// Mean and 95th percentile (nearest rank: the smallest value with at least 95 % of the
/// sample at or below it) of a sample; NaN for an empty one.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Spread {
    /// Arithmetic mean.
    pub mean: f64,
    /// 95th percentile, nearest rank.
    pub p95: f64,
}

impl Spread {
    /// The spread of `values` (NaNs left out).
    ///
    /// ```
    /// use vislink_sim::noise_study::Spread;
    /// let s = Spread::of((1..=100).map(f64::from));
    /// assert_eq!((s.mean, s.p95), (50.5, 95.0));
    /// ```
    pub fn of(values: impl IntoIterator<Item = f64>) -> Spread {
        let mut v: Vec<f64> = values.into_iter().filter(|x| !x.is_nan()).collect();
        if v.is_empty() {
            return Spread {
                mean: f64::NAN,
                p95: f64::NAN,
            };
        }
        v.sort_by(f64::total_cmp);
        let rank = (0.95 * v.len() as f64).ceil() as usize;
        Spread {
            mean: v.iter().sum::<f64>() / v.len() as f64,
            p95: v[rank.clamp(1, v.len()) - 1],
        }
    }
}

/// One method's row of the study.
#[derive(Debug, Clone, PartialEq)]
pub struct MethodNoise {
    /// The method's name (scheme or baseline).
    pub method: String,
    /// Runs that went to the end.
    pub completed: usize,
    /// Runs that converged (final task error within the tolerance).
    pub converged: usize,
    /// Over the completed runs: the reconstruction's RMS image error during the blackout,
    /// pixels.
    pub during: Spread,
    /// Over the completed runs: the RMS image error of the controller's features after the
    /// first loss, pixels.
    pub after: Spread,
    /// Over the completed runs: the final task error `‖s − s*‖`, pixels.
    pub final_error: Spread,
    /// Runs in which the innovation test flagged a fault at least once.
    pub runs_flagged: usize,
    /// Over the completed runs: the scenario's registered `[reconstruct]` feature's largest
    /// component error over the steps without image (its components' units; pixels for
    /// image positions), the feature re-anchored to noisy images; NaN without such a
    /// feature.
    pub feature_max: Spread,
}

/// The study's result: one row per method, in the scenario's order.
#[derive(Debug, Clone, PartialEq)]
pub struct NoiseStudy {
    /// The scenario's name.
    pub scenario: String,
    /// Number of seeds.
    pub seeds: usize,
    /// The first seed.
    pub first_seed: u64,
    /// The registered `[reconstruct]` feature measured alongside
    /// ([`MethodNoise::feature_max`]), if the scenario has one.
    pub feature: Option<String>,
    /// The rows.
    pub methods: Vec<MethodNoise>,
}

/// Runs every method of `scenario` over `seeds` noise seeds, from its `[noise] seed` on.
///
/// # Errors
/// [`SimError::InvalidNoiseStudy`] for a scenario without `[noise]` table or zero seeds; an
/// error that prevents a run from starting (an unknown scheme).
pub fn study(scenario: &Scenario, seeds: usize) -> Result<NoiseStudy, SimError> {
    study_counted(scenario, seeds, None)
}

/// [`study`], counting the seeds run in `progress` (its total set to `seeds`).
///
/// # Errors
/// As [`study`].
pub fn study_counted(
    scenario: &Scenario,
    seeds: usize,
    progress: Option<&vislink_io::Progress>,
) -> Result<NoiseStudy, SimError> {
    let Some(noise) = scenario.noise else {
        return Err(SimError::InvalidNoiseStudy(format!(
            "scenario `{}` has no [noise] table: nothing to vary over seeds",
            scenario.name
        )));
    };
    if seeds == 0 {
        return Err(SimError::InvalidNoiseStudy("zero seeds".into()));
    }
    let methods = simulate::methods(scenario);
    let reference = simulate::reference(scenario)?;
    if let Some(p) = progress {
        p.set_total(seeds as u64);
    }
    // Per method, per completed run: (during, after, final error, the feature's largest).
    let mut samples: Vec<Vec<[f64; 4]>> = vec![Vec::with_capacity(seeds); methods.len()];
    let mut converged = vec![0; methods.len()];
    let mut flagged = vec![0; methods.len()];
    for s in 0..seeds {
        let mut seeded = scenario.clone();
        if let Some(n) = seeded.noise.as_mut() {
            n.seed = noise.seed.wrapping_add(s as u64);
        }
        for (i, method) in methods.iter().enumerate() {
            let run = simulate::run_with_reference(&seeded, method, &reference)?;
            let m = &run.metrics;
            if let Some(n) = &m.noise {
                flagged[i] += usize::from(!n.flagged_steps.is_empty());
                if run.outcome.completed() {
                    let feature = m
                        .feature
                        .as_ref()
                        .map_or(f64::NAN, |f| f.max.iter().fold(0.0, |a: f64, e| a.max(*e)));
                    samples[i].push([n.during_rms_px, n.after_rms_px, m.final_error_px, feature]);
                    converged[i] += usize::from(m.converged);
                }
            }
        }
        if let Some(p) = progress {
            p.add(1);
        }
    }
    let rows = methods
        .iter()
        .zip(samples)
        .zip(converged.into_iter().zip(flagged))
        .map(|((method, runs), (converged, runs_flagged))| MethodNoise {
            method: method_name(method),
            completed: runs.len(),
            converged,
            during: Spread::of(runs.iter().map(|r| r[0])),
            after: Spread::of(runs.iter().map(|r| r[1])),
            final_error: Spread::of(runs.iter().map(|r| r[2])),
            runs_flagged,
            feature_max: Spread::of(runs.iter().map(|r| r[3]).filter(|e| !e.is_nan())),
        })
        .collect();
    Ok(NoiseStudy {
        scenario: scenario.name.clone(),
        seeds,
        first_seed: noise.seed,
        feature: registered_feature(scenario),
        methods: rows,
    })
}

/// The name of the scenario's registered `[reconstruct]` feature, if it has one.
fn registered_feature(scenario: &Scenario) -> Option<String> {
    let reconstruct = scenario.reconstruct.as_ref()?;
    reconstruct.feature.as_ref().map(|f| f.name().to_string())
}

fn method_name(method: &Method) -> String {
    match method {
        Method::Scheme(name) => name.clone(),
        Method::Baseline(b) => format!("{} (no reconstruction)", b.name()),
    }
}

impl NoiseStudy {
    /// The study as a Markdown table (what `vislink noise` prints).
    pub fn to_markdown(&self) -> String {
        let fmt = |x: f64| {
            if x.is_nan() {
                "—".to_string()
            } else {
                format!("{x:.3}")
            }
        };
        let mut out = String::from(
            "| method | runs completed | converged | during the blackout: mean (px) | p95 (px) \
             | after it: mean (px) | p95 (px) | final ‖s − s*‖: mean (px) | runs with a fault flagged |\n\
             |---|---|---|---|---|---|---|---|---|\n",
        );
        for m in &self.methods {
            out.push_str(&format!(
                "| {} | {}/{} | {} | {} | {} | {} | {} | {} | {} |\n",
                m.method,
                m.completed,
                self.seeds,
                m.converged,
                fmt(m.during.mean),
                fmt(m.during.p95),
                fmt(m.after.mean),
                fmt(m.after.p95),
                fmt(m.final_error.mean),
                m.runs_flagged,
            ));
        }
        if let Some(feature) = &self.feature {
            out.push_str(&format!(
                "\n| method | {feature}: largest error without image, mean | p95 |\n|---|---|---|\n"
            ));
            for m in &self.methods {
                out.push_str(&format!(
                    "| {} | {} | {} |\n",
                    m.method,
                    fmt(m.feature_max.mean),
                    fmt(m.feature_max.p95)
                ));
            }
        }
        out
    }
}
