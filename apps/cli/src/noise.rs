//! `vislink noise [SCENARIO.toml] [--seeds 100]`: a noisy scenario (one with a `[noise]`
//! table) over many noise seeds, the plain reconstruction against the filter's, during and
//! after the blackout ([`vislink_sim::noise_study`]), as a Markdown table.

use crate::{CliError, write_error};
use std::io::Write;
use std::path::{Path, PathBuf};
use vislink_core::text::quote;
use vislink_registry::memory;
use vislink_sim::noise_study;

/// The default number of seeds.
pub(crate) const DEFAULT_SEEDS: u64 = 100;

/// The most seeds a study may run: each seed runs every method of the scenario once.
pub(crate) const MAX_SEEDS: u64 = 100_000;

#[derive(clap::Args, Debug)]
pub(crate) struct NoiseArgs {
    /// The scenario file (TOML, with a `[noise]` table). Default: the bundled `noisy`
    /// scenario.
    scenario: Option<PathBuf>,
    /// A bundled scenario by name instead of a file (`noisy`, `faults`, `unknown-depth`).
    #[arg(long, conflicts_with = "scenario", value_name = "NAME")]
    bundled: Option<String>,
    /// Number of noise seeds, from the scenario's `[noise] seed` on (1 to 100000).
    #[arg(long, value_name = "N", default_value_t = DEFAULT_SEEDS,
          value_parser = clap::value_parser!(u64).range(1..=MAX_SEEDS))]
    seeds: u64,
}

/// Runs the study and prints its table.
pub(crate) fn command(
    args: &NoiseArgs,
    out: &mut dyn Write,
    context: &crate::Context<'_>,
) -> Result<(), CliError> {
    let limit = context.limit;
    let scenario = crate::load_scenario(
        args.scenario.as_deref(),
        args.bundled.as_deref(),
        "noisy",
        context.registry,
    )?;
    memory::check(
        || {
            format!(
                "the noise study of scenario `{}` over {} seeds",
                quote(&scenario.name),
                args.seeds
            )
        },
        vislink_sim::memory::noise_study(&scenario, args.seeds),
        limit,
    )?;
    let seeds = usize::try_from(args.seeds).map_err(|_| {
        CliError::Arguments(format!("error: --seeds {} is too many here\n", args.seeds))
    })?;
    let started = std::time::Instant::now();
    let bar = crate::progress::Bar::start(&vislink_io::Progress::new(), "seeds");
    let study = noise_study::study_counted(&scenario, seeds, Some(bar.count()));
    drop(bar);
    let study = study?;
    let elapsed = started.elapsed();
    let io = |e: std::io::Error| write_error(Path::new("standard output"), e);
    let noise = scenario
        .noise
        .unwrap_or_else(|| unreachable!("the study checked it"));
    writeln!(
        out,
        "Scenario `{}` ({}): {}, {} seeds from {}: {} px image noise, {} % odometry noise{}.\n\
         RMS over the points of ‖(X, Y) − (X̃, Ỹ)‖ (px), per run averaged over the instants \
         without image (during) and with an image after the first loss (after: the features \
         the controller runs on); mean and 95th percentile over the runs that went to the end.\n",
        scenario.name,
        scenario.source,
        scenario.failure.describe(),
        study.seeds,
        study.first_seed,
        noise.model.features_px,
        100.0 * noise.model.inputs_rel,
        match noise.depth_guess {
            Some(g) => format!(", depths guessed {g} × the truth"),
            None => ", depths known".into(),
        }
    )
    .map_err(io)?;
    write!(out, "{}", study.to_markdown()).map_err(io)?;
    writeln!(
        out,
        "\n{} methods × {} seeds in {:.2} s.",
        study.methods.len(),
        study.seeds,
        elapsed.as_secs_f64()
    )
    .map_err(io)
}
