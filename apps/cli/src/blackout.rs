//! `vislink blackout [SCENARIO.toml] [--lengths 1,2,5,...] [--out DIR]`: the reconstruction
//! error of every scheme against the length of the image loss
//! ([`vislink_sim::blackout`]), as a Markdown table; with `--out`, `blackout.csv` and
//! `blackout.svg` (error against blackout length, log-log, one line per scheme).

use crate::plots::{Result2, colour, plot_error, root};
use crate::{CliError, write_error};
use plotters::prelude::*;
use std::io::Write;
use std::path::{Path, PathBuf};
use vislink_core::text::{ShortNumber, quote};
use vislink_io::Input;
use vislink_registry::memory;
use vislink_sim::blackout::{self, BlackoutStudy, DEFAULT_LENGTHS, THRESHOLD_PX};
use vislink_sim::scenario::Scenario;

/// The most blackout lengths one study may measure.
pub(crate) const MAX_LENGTHS: usize = 1000;

#[derive(clap::Args, Debug)]
pub(crate) struct BlackoutArgs {
    /// The scenario file (TOML); its failure instant starts the blackout. Default: the
    /// bundled paper scenario.
    scenario: Option<PathBuf>,
    /// A bundled scenario by name instead of a file.
    #[arg(long, conflicts_with = "scenario", value_name = "NAME")]
    bundled: Option<String>,
    /// Blackout lengths in seconds, comma-separated (at most 1000).
    #[arg(long, value_delimiter = ',', value_name = "SECONDS", default_values_t = DEFAULT_LENGTHS)]
    lengths: Vec<f64>,
    /// Writes blackout.csv and blackout.svg into this directory.
    #[arg(long, value_name = "DIR")]
    out: Option<PathBuf>,
}

/// Runs the study and prints its table (and writes its files).
pub(crate) fn command(
    args: &BlackoutArgs,
    out: &mut dyn Write,
    context: &crate::Context<'_>,
) -> Result<(), CliError> {
    let limit = context.limit;
    if args.lengths.len() > MAX_LENGTHS {
        return Err(CliError::Arguments(format!(
            "error: --lengths gives {} blackout lengths; at most {MAX_LENGTHS}\n",
            args.lengths.len()
        )));
    }
    let scenario = crate::load_scenario(
        args.scenario.as_deref(),
        args.bundled.as_deref(),
        "paper",
        context.registry,
    )?;
    // The table schemes, then the scenario's own plain schemes (a plug-in's).
    let mut names: Vec<&str> = context.registry.default_schemes();
    for name in &scenario.schemes {
        if vislink_registry::noise::predictor(name).is_none() && !names.contains(&name.as_str()) {
            names.push(name);
        }
    }
    let longest = args.lengths.iter().copied().fold(0.0, f64::max);
    memory::check(
        || {
            format!(
                "the blackout study of scenario `{}` up to {} s",
                quote(&scenario.name),
                ShortNumber(longest)
            )
        },
        vislink_sim::memory::blackout(&scenario, longest, names.len()),
        limit,
    )?;
    let inputs: Vec<Input<'_>> = args
        .scenario
        .iter()
        .map(|p| Input::new(p, "scenario"))
        .collect();
    // Both files opened (and so checked) before the study, committed together after it.
    let files = match &args.out {
        Some(dir) => Some(crate::files::FolderOutputs::open(
            dir,
            &["blackout.csv".into(), "blackout.svg".into()],
            &inputs,
        )?),
        None => None,
    };
    let started = std::time::Instant::now();
    let bar = crate::progress::Bar::start(&vislink_io::Progress::new(), "schemes");
    let study = blackout::study_counted(&scenario, &args.lengths, &names, Some(bar.count()));
    drop(bar);
    let study = study?;
    let elapsed = started.elapsed();
    let io = |e: std::io::Error| write_error(Path::new("standard output"), e);
    write_table(&scenario, &study, out).map_err(io)?;
    writeln!(
        out,
        "\n{} schemes over {} s of blackout in {:.2} s.",
        study.schemes.len(),
        study.measured_until,
        elapsed.as_secs_f64()
    )
    .map_err(io)?;
    if let (Some(dir), Some(files)) = (&args.out, files) {
        write_files(&study, dir, files, out)?;
    }
    Ok(())
}

/// The table of the scenario's registered `[reconstruct]` feature, if it has one: its
/// largest error per scheme and length.
fn write_feature_table(
    study: &BlackoutStudy,
    header: &[String],
    out: &mut dyn Write,
) -> std::io::Result<()> {
    let Some(feature) = &study.feature else {
        return Ok(());
    };
    writeln!(
        out,
        "\nThe feature `{}` reconstructed alongside ([reconstruct]), max error of its measured \
         components against blackout length:\n",
        quote(feature)
    )?;
    writeln!(out, "| scheme | {} |", header.join(" | "))?;
    writeln!(out, "{}|", "|---".repeat(header.len() + 1))?;
    for s in &study.schemes {
        let cells: Vec<String> = s.feature_max.iter().map(|v| number(*v)).collect();
        writeln!(out, "| {} | {} |", s.scheme, cells.join(" | "))?;
    }
    Ok(())
}

/// Writes `blackout.csv` and `blackout.svg` of `study` into `files` (opened in `dir`),
/// commits both together and says so on `out`.
fn write_files(
    study: &BlackoutStudy,
    dir: &Path,
    mut files: crate::files::FolderOutputs,
    out: &mut dyn Write,
) -> Result<(), CliError> {
    files.write("blackout.csv", study.to_csv().as_bytes())?;
    let mut svg = String::new();
    plot(study, &mut svg).map_err(|e| plot_error(&files.path("blackout.svg"), e))?;
    files.write("blackout.svg", svg.as_bytes())?;
    files.commit()?;
    writeln!(
        out,
        "Wrote blackout.csv and blackout.svg to {}.",
        dir.display()
    )
    .map_err(|e| write_error(Path::new("standard output"), e))
}

/// A number in the table: 3 significant digits, `—` where not measured.
fn number(x: f64) -> String {
    if x.is_nan() {
        "—".into()
    } else {
        format!("{x:.2e}")
    }
}

/// A duration in seconds, rounded to the microsecond (`17.55`, not `17.550000000000001`).
fn seconds(x: f64) -> String {
    format!("{}", (x * 1e6).round() / 1e6)
}

/// Writes the study's Markdown tables: `max ‖s − s̃‖` per scheme and length with how long
/// each scheme stays under 1 px, then `max ‖z − z̃‖`.
fn write_table(
    scenario: &Scenario,
    study: &BlackoutStudy,
    out: &mut dyn Write,
) -> std::io::Result<()> {
    writeln!(
        out,
        "Blackout study, scenario `{}` ({}): {} points, Ts = {} s, N = {} sub-steps.\n\
         Open loop from the last image at t = {} s on the inputs of the full-image reference run \
         ({} s of them), then the persistent sway of vislink_sim::blackout; max over the blackout.",
        study.scenario,
        scenario.source,
        scenario.world.landmarks.len(),
        study.period,
        scenario.substeps,
        study.start_s,
        study.recorded_s,
    )?;
    match &study.out_of_view {
        None => writeln!(out, "Every landmark stays in the image throughout.")?,
        Some(o) => writeln!(
            out,
            "Warning: a landmark leaves the image {} s into the blackout ({}); longer blackouts \
             are measured on points outside the image.",
            o.after_s, o.error
        )?,
    }
    if study.measured_until < study.lengths[study.lengths.len() - 1] {
        writeln!(
            out,
            "Warning: a landmark went behind the camera; errors measured up to {} s only.",
            study.measured_until
        )?;
    }
    let header: Vec<String> = study
        .lengths
        .iter()
        .map(|l| format!("{} s", seconds(*l)))
        .collect();
    let rule = "|---".repeat(header.len() + 2);
    writeln!(out, "\nmax ‖s − s̃‖ (px) against blackout length:\n")?;
    writeln!(
        out,
        "| scheme | {} | under {THRESHOLD_PX} px for |",
        header.join(" | ")
    )?;
    writeln!(out, "{rule}|")?;
    for s in &study.schemes {
        let cells: Vec<String> = s.s_max_px.iter().map(|v| number(*v)).collect();
        let under = match (&s.failed, s.never_reached) {
            (Some((after, _)), true) => format!("until it failed, {} s", seconds(*after)),
            (_, true) => format!("≥ {} s", seconds(s.under_threshold_s)),
            (_, false) => format!("{} s", seconds(s.under_threshold_s)),
        };
        writeln!(out, "| {} | {} | {under} |", s.scheme, cells.join(" | "))?;
    }
    write_feature_table(study, &header, out)?;
    let rule = "|---".repeat(header.len() + 1);
    writeln!(out, "\nmax ‖z − z̃‖ (mm) against blackout length:\n")?;
    writeln!(out, "| scheme | {} |", header.join(" | "))?;
    writeln!(out, "{rule}|")?;
    for s in &study.schemes {
        let cells: Vec<String> = s.z_max_mm.iter().map(|v| number(*v)).collect();
        writeln!(out, "| {} | {} |", s.scheme, cells.join(" | "))?;
    }
    for s in &study.schemes {
        if let Some((after, e)) = &s.failed {
            writeln!(
                out,
                "\n{}: the estimator failed {} s into the blackout: {e}",
                s.scheme, after
            )?;
        }
    }
    Ok(())
}

/// `blackout.svg`: `max ‖s − s̃‖` against the blackout length, log-log, one line per scheme,
/// the 1 px threshold dashed. Errors below 1e-14 px (rounding) are drawn at 1e-14.
fn plot(study: &BlackoutStudy, svg: &mut String) -> Result2<()> {
    const FLOOR: f64 = 1e-14;
    let area = root(svg);
    area.fill(&WHITE)?;
    let values = study
        .schemes
        .iter()
        .flat_map(|s| s.s_max_px.iter().copied())
        .filter(|v| v.is_finite());
    let hi = values.fold(THRESHOLD_PX, f64::max) * 3.0;
    // Room below the data for the legend.
    let lo = FLOOR / 1e3;
    let (l0, l1) = (study.lengths[0], study.lengths[study.lengths.len() - 1]);
    let (x0, x1) = if l1 > l0 {
        (l0 / 1.2, l1 * 1.2)
    } else {
        (l0 / 2.0, l0 * 2.0)
    };
    let mut chart = ChartBuilder::on(&area)
        .caption(
            format!(
                "Reconstruction error against blackout length: {}",
                study.scenario
            ),
            ("sans-serif", 18),
        )
        .margin(15)
        .x_label_area_size(40)
        .y_label_area_size(70)
        .build_cartesian_2d((x0..x1).log_scale(), (lo..hi).log_scale())?;
    chart
        .configure_mesh()
        .x_desc("blackout length (s)")
        .x_labels(8)
        .max_light_lines(2)
        .x_label_formatter(&|v| format!("{v:.0}"))
        .y_desc("max ‖s − s̃‖ (px)")
        .y_label_formatter(&|v| format!("{v:.0e}"))
        .draw()?;
    chart
        .draw_series(DashedLineSeries::new(
            [(x0, THRESHOLD_PX), (x1, THRESHOLD_PX)],
            6,
            4,
            BLACK.stroke_width(1),
        ))?
        .label(format!("{THRESHOLD_PX} px"))
        .legend(|(a, b)| PathElement::new(vec![(a, b), (a + 20, b)], BLACK));
    for (i, s) in study.schemes.iter().enumerate() {
        let c = colour(i);
        let points: Vec<(f64, f64)> = study
            .lengths
            .iter()
            .zip(&s.s_max_px)
            .filter(|(_, v)| v.is_finite())
            .map(|(l, v)| (*l, v.max(FLOOR)))
            .collect();
        chart.draw_series(points.iter().map(|&p| Circle::new(p, 3, c.filled())))?;
        chart
            .draw_series(LineSeries::new(points, c.stroke_width(2)))?
            .label(s.scheme.clone())
            .legend(move |(a, b)| PathElement::new(vec![(a, b), (a + 20, b)], c.stroke_width(2)));
    }
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::LowerRight)
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .draw()?;
    area.present()?;
    Ok(())
}
