//! `vislink bag info BAG`: a ROS 2 bag's topics, types, counts, rates and time span, and the
//! `[bag]` setup table vislink would use ([`vislink_bag::info`]); and the `--bag` run of
//! `vislink replay` ([`vislink_bag::replay::replay_bag`]).

use crate::{CliError, Context, write_error};
use std::io::Write;
use std::path::{Path, PathBuf};
use vislink_replay::ReplayOverrides;

// `vislink bag`'s arguments; a plain comment, since a doc comment would become clap's help.
#[derive(clap::Args, Debug)]
pub(crate) struct BagArgs {
    #[command(subcommand)]
    command: BagCommand,
}

#[derive(clap::Subcommand, Debug)]
enum BagCommand {
    /// Lists the bag's topics (type, messages, rate), its time span, and suggests the setup's
    /// [bag] table.
    Info {
        /// The rosbag2 directory (with metadata.yaml) or its .mcap file.
        #[arg(value_name = "BAG")]
        bag: PathBuf,
    },
}

/// Runs `vislink bag`.
pub(crate) fn command(args: &BagArgs, out: &mut dyn Write) -> Result<(), CliError> {
    match &args.command {
        BagCommand::Info { bag } => {
            let opened = vislink_bag::Bag::open(bag)?;
            let info = vislink_bag::info(&opened)?;
            out.write_all(info.report().as_bytes())
                .map_err(|e| write_error(Path::new("standard output"), e))
        }
    }
}

/// `vislink replay --bag BAG --tracks TRACKS.csv`: the bag's motion beside the tracks, the
/// summary on `out`.
pub(crate) fn replay(
    (setup, bag, tracks, est): (&Path, &Path, &Path, &Path),
    out_bag: Option<(&Path, bool)>,
    overrides: &ReplayOverrides,
    out: &mut dyn Write,
    context: &Context<'_>,
) -> Result<(), CliError> {
    let paths = vislink_bag::replay::BagReplayPaths {
        setup,
        bag,
        tracks,
        out: est,
        out_bag,
    };
    let s = vislink_bag::replay::replay_bag(context.registry, paths, overrides)?;
    let st = &s.stream;
    writeln!(
        out,
        "replayed the bag's motion ({} input rows) and {} images ({} observations), scheme \
         `{}`, t = {} .. {} s: {} tracks born, {} died; {} estimates written to {}",
        st.input_rows,
        st.images,
        st.observations,
        st.scheme,
        st.t_first,
        st.t_last,
        st.births,
        st.deaths,
        st.estimate_rows,
        est.display()
    )
    .map_err(|e| write_error(Path::new("standard output"), e))?;
    if let Some((path, _)) = out_bag {
        writeln!(
            out,
            "output bag {}: annotations and points of {} images",
            path.display(),
            s.annotated_images
        )
        .map_err(|e| write_error(Path::new("standard output"), e))?;
    }
    if s.calibration_changes > 0 {
        eprintln!(
            "vislink: warning: the calibration changed in {} messages of the bag; the first one \
             was used throughout",
            s.calibration_changes
        );
    }
    Ok(())
}
