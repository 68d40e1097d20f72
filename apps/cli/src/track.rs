//! `vislink track --setup SETUP.toml --tum DIR | --images DIR --timestamps T.csv --inputs
//! INPUTS.csv | --bag BAG --out TRACKS.csv [--est EST.csv] [--drop A:B]... [--overlay DIR]`: the image
//! front end ([`vislink_vision`]): tracks from images, carried through blackouts by the
//! reconstruction, in the stream replay's format.

use crate::{CliError, Context};
use std::io::Write;
use std::path::PathBuf;
use vislink_vision::run::{
    DropWindow, RunSummary, SourcePaths, TrackFiles, TrackOutputs, track_files,
};

// `vislink track`'s arguments; a plain comment, since a doc comment would become clap's
// help text.
#[derive(clap::Args, Debug)]
pub(crate) struct TrackArgs {
    /// The setup: `[robot] kind = "camera"`, `[camera]` (a calibration), `[estimator]`, and
    /// the front end's `[tracker]` settings.
    #[arg(long, value_name = "SETUP.toml")]
    setup: PathBuf,
    /// A recording in the TUM RGB-D layout (rgb.txt, depth.txt or associations.txt,
    /// groundtruth.txt).
    #[arg(
        long,
        value_name = "DIR",
        required_unless_present_any = ["images", "bag"],
        conflicts_with_all = ["images", "bag"]
    )]
    tum: Option<PathBuf>,
    /// A ROS 2 bag (its directory with metadata.yaml, or the .mcap file), its topics named
    /// by the setup's [bag] table.
    #[arg(long, value_name = "BAG", conflicts_with = "images")]
    bag: Option<PathBuf>,
    /// A folder of images, with --timestamps and --inputs.
    #[arg(long, value_name = "DIR", requires_all = ["timestamps", "inputs"])]
    images: Option<PathBuf>,
    /// The images' times and files: t,image[,depth] (relative to --images).
    #[arg(long, value_name = "T.csv")]
    timestamps: Option<PathBuf>,
    /// The camera's body twist: t,vx,vy,vz,wx,wy,wz (optical frame, held from each row).
    #[arg(long, value_name = "INPUTS.csv")]
    inputs: Option<PathBuf>,
    /// Where to write the tracks: t,id,u,v,z,source (tracked, predicted, reacquired).
    #[arg(long, value_name = "TRACKS.csv")]
    out: PathBuf,
    /// Also writes every frame's rows with the filter's 1-sigma.
    #[arg(long, value_name = "EST.csv")]
    est: Option<PathBuf>,
    /// Removes the frames with A <= t < B (s, the source's time base; +A:+B relative to the
    /// first frame): a blackout. Repeatable.
    #[arg(long = "drop", value_name = "A:B", allow_hyphen_values = true)]
    drops: Vec<DropWindow>,
    /// Writes every frame with its tracks drawn, and a contact sheet of each blackout.
    #[arg(long, value_name = "DIR")]
    overlay: Option<PathBuf>,
}

/// Runs `vislink track` and prints its summary.
pub(crate) fn command(
    args: &TrackArgs,
    out: &mut dyn Write,
    context: &Context<'_>,
) -> Result<(), CliError> {
    if let Some(bag) = &args.bag {
        return track_bag(args, bag, out, context);
    }
    let source = match (&args.tum, &args.images, &args.timestamps, &args.inputs) {
        (Some(dir), _, _, _) => SourcePaths::Tum(dir),
        (None, Some(dir), Some(timestamps), Some(inputs)) => SourcePaths::Images {
            dir,
            timestamps,
            inputs,
        },
        _ => {
            return Err(CliError::Arguments(
                "give --tum DIR, --bag BAG, or --images DIR with --timestamps T.csv and \
                 --inputs INPUTS.csv"
                    .into(),
            ));
        }
    };
    let files = TrackFiles {
        setup: &args.setup,
        source,
        out: &args.out,
        est: args.est.as_deref(),
        overlay: args.overlay.as_deref(),
    };
    let s = track_files(context.registry, files, &args.drops)?;
    summary(args, &s, out)
}

/// `vislink track --bag BAG`.
fn track_bag(
    args: &TrackArgs,
    bag: &std::path::Path,
    out: &mut dyn Write,
    context: &Context<'_>,
) -> Result<(), CliError> {
    let files = vislink_bag::source::BagTrackFiles {
        setup: &args.setup,
        bag,
        outputs: TrackOutputs {
            out: &args.out,
            est: args.est.as_deref(),
            overlay: args.overlay.as_deref(),
        },
    };
    let s = vislink_bag::source::track_bag(context.registry, files, &args.drops)?;
    if s.skipped > 0 {
        eprintln!(
            "vislink: {} frames outside the motion's time span were skipped",
            s.skipped
        );
    }
    if s.calibration_changes > 0 {
        eprintln!(
            "vislink: warning: the calibration changed in {} messages of the bag; the first one \
             was used throughout",
            s.calibration_changes
        );
    }
    summary(args, &s.run, out)
}

/// Prints a run's summary.
fn summary(args: &TrackArgs, s: &RunSummary, out: &mut dyn Write) -> Result<(), CliError> {
    let c = s.counters;
    let text = format!(
        "tracked {} frames ({:.3} s to {:.3} s): {} rows to {}\n\
         blackout frames {} (dropped {}, blank {}, frozen {}; gaps {})\n\
         births {}, tracked {}, lost in view {}, re-acquired {} (refused as ambiguous {}), retired {}; mean track life {:.1} frames\n",
        c.frames,
        s.t_first,
        s.t_last,
        s.rows,
        args.out.display(),
        c.blackout_frames,
        s.dropped,
        c.blank,
        c.frozen,
        c.gaps,
        c.births,
        c.tracked,
        c.lost_in_view,
        c.reacquired,
        c.ambiguous,
        c.retired,
        c.mean_life(),
    );
    out.write_all(text.as_bytes()).map_err(|e| CliError::Write {
        path: "standard output".into(),
        message: e.to_string(),
    })
}
