//! `vislink replay --setup SETUP.toml --log LOG.csv --out EST.csv [--scheme NAME]
//! [--substeps N]`: the features reconstructed over a recorded robot log, streaming
//! ([`vislink_replay`]); or `--inputs INPUTS.csv --tracks TRACKS.csv` instead of `--log`:
//! the stream replay of the robot's inputs and the tracker's observations as two files.

use crate::{CliError, Context, write_error};
use std::io::Write;
use std::path::{Path, PathBuf};
use vislink_core::text::{ShortNumber, quote};
use vislink_replay::{self as replay, ReplayOverrides};

// `vislink replay`'s arguments; a plain comment, since a doc comment would become clap's
// help text.
#[derive(clap::Args, Debug)]
pub(crate) struct ReplayArgs {
    /// The setup: robot, camera, estimator (TOML; architecture, "Replay format").
    #[arg(long, value_name = "SETUP.toml")]
    setup: PathBuf,
    /// The recorded log (CSV with a header row): one table of inputs and features.
    #[arg(long, value_name = "LOG.csv", required_unless_present_any = ["inputs", "bag"], conflicts_with_all = ["inputs", "tracks", "bag"])]
    log: Option<PathBuf>,
    /// The robot's inputs as a stream (t, the inputs, logged configuration columns, at any
    /// rate), with --tracks instead of --log.
    #[arg(
        long,
        value_name = "INPUTS.csv",
        requires = "tracks",
        conflicts_with = "bag"
    )]
    inputs: Option<PathBuf>,
    /// A ROS 2 bag (rosbag2 directory or .mcap file) whose motion topic, named by the
    /// setup's [bag] table, gives the inputs, with --tracks.
    #[arg(long, value_name = "BAG", requires = "tracks")]
    bag: Option<PathBuf>,
    /// With --bag: also writes the estimates as a bag (rosbag2/MCAP) at the image stamps:
    /// foxglove_msgs/msg/ImageAnnotations and sensor_msgs/msg/PointCloud2.
    #[arg(long, value_name = "OUT", requires = "bag")]
    out_bag: Option<PathBuf>,
    /// With --out-bag: copies the input images into the output bag.
    #[arg(long, requires = "out_bag")]
    copy_images: bool,
    /// The tracker's observations, one row each: t,id,X,Y[,Z] or t,id,u,v[,z] (raw pixels of
    /// a calibrated camera), optional arrival (s, when it reached the controller).
    #[arg(long, value_name = "TRACKS.csv")]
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

/// The outputs of a replay, opened together before it runs: the estimates, with `--tracks`
/// the associations, the plot; each a different file and none an input.
struct ReplayOutputs {
    set: vislink_io::Outputs,
    est: usize,
    associations: Option<usize>,
    plot: Option<usize>,
}

impl ReplayOutputs {
    fn open(args: &ReplayArgs, inputs: &[vislink_io::Input<'_>]) -> Result<Self, CliError> {
        let mut set = vislink_io::Outputs::new();
        let est = set.add(&args.out, "estimates", inputs)?;
        let associations = match &args.associations {
            Some(path) => Some(set.add(path, "associations", inputs)?),
            None => None,
        };
        let plot = match &args.plot {
            Some(path) => Some(set.add(path, "plot", inputs)?),
            None => None,
        };
        if plot.is_some() && set.get(est).is_stream() {
            return Err(CliError::Arguments(format!(
                "error: --plot draws the estimates read back from --out, which is a pipe or a \
                 terminal ({}); give --out a file\n",
                args.out.display()
            )));
        }
        Ok(ReplayOutputs {
            set,
            est,
            associations,
            plot,
        })
    }

    /// Draws the plot (if asked) from the estimates written, then commits every output.
    fn finish(mut self, image: Option<(f64, f64)>) -> Result<(), CliError> {
        if let Some(plot) = self.plot {
            let est = self.set.get(self.est);
            est.flush()
                .map_err(|e| write_error(&PathBuf::from(est.name()), e))?;
            let written = est.written().map(Path::to_path_buf);
            if let Some(path) = written {
                crate::replay_plot::write(&path, self.set.get(plot), image)?;
            }
        }
        self.set.commit()?;
        Ok(())
    }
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
    if args.out_bag.is_some() && args.bag.is_none() {
        return Err(CliError::Arguments(
            "--out-bag writes the estimates at a bag's image stamps: it needs --bag BAG".into(),
        ));
    }
    if let (Some(bag), Some(tracks)) = (&args.bag, &args.tracks) {
        let paths = (
            args.setup.as_path(),
            bag.as_path(),
            tracks.as_path(),
            args.out.as_path(),
        );
        let out_bag = args.out_bag.as_deref().map(|p| (p, args.copy_images));
        let result = crate::bag::replay(paths, out_bag, &overrides, out, context);
        drop(bar);
        return result;
    }
    let log = match (&args.log, &args.inputs, &args.tracks) {
        (Some(log), _, _) => log,
        (None, Some(inputs), Some(tracks)) => {
            return streams(args, (inputs, tracks), &overrides, bar, out, context);
        }
        _ => {
            return Err(CliError::Arguments(
                "give --log LOG.csv, or --inputs INPUTS.csv (or --bag BAG) with --tracks \
                 TRACKS.csv"
                    .into(),
            ));
        }
    };
    log_replay(args, log, &overrides, bar, out, context)
}

/// The replay of the recorded log `log`, its summary on `out`.
fn log_replay(
    args: &ReplayArgs,
    log: &Path,
    overrides: &ReplayOverrides,
    bar: crate::progress::Bar,
    out: &mut dyn Write,
    context: &Context<'_>,
) -> Result<(), CliError> {
    let setup = replay::ReplaySetup::from_file_with(&args.setup, context.registry)?;
    let guarded = [
        vislink_io::Input::new(&args.setup, "setup"),
        vislink_io::Input::new(log, "log"),
    ];
    let mut outputs = ReplayOutputs::open(args, &guarded)?;
    let input = open(log, "open the log")?;
    let summary = replay::replay(
        &setup,
        overrides,
        input,
        &log.display().to_string(),
        outputs.set.get(outputs.est),
        &args.out.display().to_string(),
    );
    // The bar (shared through `overrides`) is cleared before the summary is printed.
    drop(bar);
    let summary = summary?;
    outputs.finish(image_size(&setup))?;
    print_log_summary(&summary, args, out, context.program)
}

/// The summary of a log's replay on `out`; a warning on stderr where the reconstructed
/// feature left the image.
fn print_log_summary(
    summary: &replay::ReplaySummary,
    args: &ReplayArgs,
    out: &mut dyn Write,
    program: &str,
) -> Result<(), CliError> {
    writeln!(
        out,
        "replayed {} rows ({} measured), {}, robot `{}`, scheme `{}`{}, {} sub-steps per \
         row, t = {} .. {} s; estimates written to {}",
        summary.rows,
        summary.measured_rows,
        summary.part_noun.count(summary.points),
        summary.robot,
        summary.scheme,
        match summary.precision {
            vislink_registry::precision::Precision::F64 => "",
            vislink_registry::precision::Precision::F32 => " in f32",
        },
        summary.substeps,
        ShortNumber(summary.t_first),
        ShortNumber(summary.t_last),
        args.out.display()
    )
    .map_err(|e| write_error(Path::new("standard output"), e))?;
    if let Some(o) = &summary.first_out_of_view {
        eprintln!(
            "{}: warning: the reconstructed {} left the image at t = {} s (line {} of the log, \
             {} = {}); {} rows have the feature outside it (column out_of_view of the \
             estimates): there the reconstruction follows what the camera could not see",
            program,
            o.part,
            ShortNumber(o.t),
            o.line,
            quote(&o.column),
            ShortNumber(o.value),
            summary.out_of_view_rows
        );
    }
    if vislink_registry::noise::predictor(&summary.scheme).is_some() {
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
    let setup = replay::ReplaySetup::from_file_with(&args.setup, context.registry)?;
    let guarded = [
        vislink_io::Input::new(&args.setup, "setup"),
        vislink_io::Input::new(inputs, "inputs"),
        vislink_io::Input::new(tracks, "tracks"),
    ];
    let mut outputs = ReplayOutputs::open(args, &guarded)?;
    let (inputs_file, tracks_file) = (
        open(inputs, "open the inputs")?,
        open(tracks, "open the tracks")?,
    );
    let (est_name, audit_name) = (
        args.out.display().to_string(),
        args.associations
            .as_ref()
            .map(|p| p.display().to_string())
            .unwrap_or_default(),
    );
    let (est, audit) = match outputs.associations {
        Some(a) => {
            let (est, audit) = outputs.set.pair(outputs.est, a);
            (est, Some((audit as &mut dyn Write, audit_name.as_str())))
        }
        None => (outputs.set.get(outputs.est), None),
    };
    let s = replay::replay_streams_with(
        &setup,
        overrides,
        replay::StreamOptions {
            strict: args.strict,
        },
        (inputs_file, &inputs.display().to_string()),
        (tracks_file, &tracks.display().to_string()),
        (est, &est_name),
        audit,
    );
    // The bar (shared through `overrides`) is cleared before the summary is printed.
    drop(bar);
    let s = s?;
    outputs.finish(image_size(&setup))?;
    print_stream_summary(&s, args, tracks, out)
}

/// The summary of a stream replay on `out`: the counts, the tracks' lifecycle and the
/// re-acquisition, each line where it has something to say.
fn print_stream_summary(
    s: &replay::StreamSummary,
    args: &ReplayArgs,
    tracks: &Path,
    out: &mut dyn Write,
) -> Result<(), CliError> {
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
        ShortNumber(s.t_first),
        ShortNumber(s.t_last),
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
            ShortNumber(s.largest_correction_px)
        )
        .map_err(|e| write_error(Path::new("standard output"), e))?;
    }
    Ok(())
}

/// The image of the setup's camera, width × height pixels, where it is known.
fn image_size(setup: &replay::ReplaySetup) -> Option<(f64, f64)> {
    match &setup.calibrated {
        Some(camera) => camera.image_size(),
        None => setup.camera.image_size(),
    }
}

/// Opens an input of the replay.
fn open(path: &Path, action: &'static str) -> Result<std::fs::File, CliError> {
    std::fs::File::open(path).map_err(|source| {
        CliError::Replay(replay::ReplayError::Io {
            path: path.display().to_string(),
            action,
            source,
        })
    })
}
