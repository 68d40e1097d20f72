//! `vislink replay --setup SETUP.toml --log LOG.csv --out EST.csv [--scheme NAME]
//! [--substeps N]`: the features reconstructed over a recorded robot log, streaming
//! ([`vislink_replay`]); or `--inputs INPUTS.csv --tracks TRACKS.csv` instead of `--log`:
//! the stream replay of the robot's inputs and the tracker's observations as two files.

use crate::{CliError, Context, write_error};
use std::io::Write;
use std::path::{Path, PathBuf};
use vislink_core::text::{Short, echo};
use vislink_replay::{self as replay, ReplayOverrides};

// `vislink replay`'s arguments; a plain comment, since a doc comment would become clap's
// help text.
#[derive(clap::Args, Debug)]
pub(crate) struct ReplayArgs {
    /// The setup: robot, camera, estimator (TOML; architecture, "Replay format").
    #[arg(long, value_name = "SETUP.toml")]
    setup: PathBuf,
    /// The recorded log (CSV with a header row): one table of inputs and features.
    #[arg(long, value_name = "LOG.csv", required_unless_present = "inputs", conflicts_with_all = ["inputs", "tracks"])]
    log: Option<PathBuf>,
    /// The robot's inputs as a stream (t, the inputs, logged configuration columns, at any
    /// rate), with --tracks instead of --log.
    #[arg(long, value_name = "INPUTS.csv", requires = "tracks")]
    inputs: Option<PathBuf>,
    /// The tracker's observations, one row each: t,id,X,Y[,Z] or t,id,u,v[,z] (raw pixels of
    /// a calibrated camera), optional arrival (s, when it reached the controller).
    #[arg(long, value_name = "TRACKS.csv", requires = "inputs")]
    tracks: Option<PathBuf>,
    /// With --tracks: also writes how every unlabelled detection (a TRACKS.csv row with an
    /// empty id) was associated: its line, time, the track it was given (empty: none), its
    /// distance and the common image motion corrected there.
    #[arg(long, value_name = "A.csv", requires = "tracks")]
    associations: Option<PathBuf>,
    /// Where to write the estimates (written to a temporary file beside it, then renamed).
    #[arg(long, value_name = "EST.csv")]
    out: PathBuf,
    /// A scheme name replacing the setup's `[estimator] scheme`: a plain scheme (rk4, ...),
    /// or the Kalman filter `ekf` / `ekf:<scheme>` (needs the setup's [noise] table; adds
    /// sigma, fault, nis and flagged columns to EST.csv).
    #[arg(long, value_name = "NAME")]
    scheme: Option<String>,
    /// Sub-steps per row replacing the setup's `[estimator] substeps`.
    #[arg(long, value_name = "N")]
    substeps: Option<usize>,
    /// Also draws the estimates into this SVG: every point track over the image plane
    /// (measured dots, reconstructed stretches dashed), and with the filter its 1-sigma
    /// over time.
    #[arg(long, value_name = "FILE.svg")]
    plot: Option<PathBuf>,
    /// With --tracks: refuse, at its TRACKS.csv line, the first track born without a depth
    /// (plain schemes) or label seen again after its track ended; without it the birth waits
    /// for a depth, the label is born again, and both are counted in the summary.
    #[arg(long, requires = "tracks")]
    strict: bool,
}

/// Runs `vislink replay`: the replay of the log through the setup, its summary on `out`
/// and a warning on stderr when the feature left the image.
pub(crate) fn command(
    args: &ReplayArgs,
    out: &mut dyn Write,
    context: &Context<'_>,
) -> Result<(), CliError> {
    let bar = crate::progress::Bar::start(&vislink_io::Progress::new(), "rows");
    let overrides = ReplayOverrides {
        scheme: args.scheme.clone(),
        substeps: args.substeps,
        memory_limit: Some(context.limit),
        progress: Some(bar.count().clone()),
    };
    let log = match (&args.log, &args.inputs, &args.tracks) {
        (Some(log), _, _) => log,
        (None, Some(inputs), Some(tracks)) => {
            return streams(args, (inputs, tracks), &overrides, bar, out, context);
        }
        _ => {
            return Err(CliError::Arguments(
                "give --log LOG.csv, or --inputs INPUTS.csv with --tracks TRACKS.csv".into(),
            ));
        }
    };
    let summary = replay::replay_files(context.registry, &args.setup, log, &args.out, &overrides);
    // The bar (shared through `overrides`) is cleared before the summary is printed.
    drop(bar);
    let summary = summary?;
    plot(args, &[log])?;
    writeln!(
        out,
        "replayed {} rows ({} measured), {} points, robot `{}`, scheme `{}`{}, {} sub-steps per \
         row, t = {} .. {} s; estimates written to {}",
        summary.rows,
        summary.measured_rows,
        summary.points,
        summary.robot,
        summary.scheme,
        match summary.precision {
            vislink_tools::precision::Precision::F64 => "",
            vislink_tools::precision::Precision::F32 => " in f32",
        },
        summary.substeps,
        summary.t_first,
        summary.t_last,
        args.out.display()
    )
    .map_err(|e| write_error(Path::new("standard output"), e))?;
    if let Some(o) = &summary.first_out_of_view {
        eprintln!(
            "vislink: warning: the reconstructed {} = {} left the image at t = {} s (line {} of \
             the log); {} rows have the feature outside it (column out_of_view of the \
             estimates): there the reconstruction follows what the camera could not see",
            echo(&o.column),
            Short(o.value),
            Short(o.t),
            o.line,
            summary.out_of_view_rows
        );
    }
    if vislink_tools::noise::predictor(&summary.scheme).is_some() {
        writeln!(
            out,
            "the filter flagged a fault on {} of {} rows",
            summary.fault_rows, summary.rows
        )
        .map_err(|e| write_error(Path::new("standard output"), e))?;
    }
    Ok(())
}

/// The stream replay of `inputs` and `tracks`, its summary on `out`.
fn streams(
    args: &ReplayArgs,
    (inputs, tracks): (&Path, &Path),
    overrides: &ReplayOverrides,
    bar: crate::progress::Bar,
    out: &mut dyn Write,
    context: &Context<'_>,
) -> Result<(), CliError> {
    let s = replay::replay_stream_files_with(
        context.registry,
        &args.setup,
        inputs,
        tracks,
        (&args.out, args.associations.as_deref()),
        overrides,
        replay::StreamOptions {
            strict: args.strict,
        },
    );
    // The bar (shared through `overrides`) is cleared before the summary is printed.
    drop(bar);
    let s = s?;
    plot(args, &[inputs, tracks])?;
    let skipped = [
        (s.too_old_images, "images older than the history skipped"),
        (s.after_end, "images after the last input row not fused"),
        (
            s.flagged,
            "observations flagged by the filter's fault test, not fused",
        ),
    ]
    .iter()
    .filter(|(n, _)| *n > 0)
    .map(|(n, what)| format!("; {n} {what}"))
    .collect::<String>();
    writeln!(
        out,
        "replayed {} input rows and {} images ({} observations, {} late images fused at their \
         exposure time), scheme `{}`, {} sub-steps per stretch, t = {} .. {} s: {} tracks born, \
         {} died, at most {} live{skipped}; {} estimates written to {}",
        s.input_rows,
        s.images,
        s.observations,
        s.late_images,
        s.scheme,
        s.substeps,
        s.t_first,
        s.t_last,
        s.births,
        s.deaths,
        s.max_live,
        s.estimate_rows,
        args.out.display()
    )
    .map_err(|e| write_error(Path::new("standard output"), e))?;
    let at = |line: Option<u64>| {
        line.map(|l| format!(" (first at {} line {l})", tracks.display()))
            .unwrap_or_default()
    };
    if s.waiting + s.reborn + s.retired > 0 {
        writeln!(
            out,
            "track lifecycle: {} observations of tracks waiting for a depth{}, {} tracks born \
             again after theirs ended{}, {} retired after their misses",
            s.waiting,
            at(s.first_waiting_line),
            s.reborn,
            at(s.first_reborn_line),
            s.retired
        )
        .map_err(|e| write_error(Path::new("standard output"), e))?;
    }
    if s.unlabelled > 0 {
        writeln!(
            out,
            "re-acquisition: {} unlabelled detections, {} given to a track, {} left unassigned; \
             the largest common image motion corrected: {} px",
            s.unlabelled,
            s.associated,
            s.unassigned,
            Short(s.largest_correction_px)
        )
        .map_err(|e| write_error(Path::new("standard output"), e))?;
    }
    Ok(())
}

/// With `--plot`, draws the estimates just written (never over an input or the estimates).
fn plot(args: &ReplayArgs, logs: &[&Path]) -> Result<(), CliError> {
    let Some(path) = &args.plot else {
        return Ok(());
    };
    let setup = replay::ReplaySetup::from_file(&args.setup)?;
    let image = match &setup.calibrated {
        Some(camera) => camera.image_size(),
        None => setup.camera.image_size(),
    };
    let mut inputs = vec![
        vislink_io::Input::new(&args.setup, "setup"),
        vislink_io::Input::new(&args.out, "estimates"),
    ];
    inputs.extend(logs.iter().map(|l| vislink_io::Input::new(l, "log")));
    crate::replay_plot::write(&args.out, path, &inputs, image)
}
