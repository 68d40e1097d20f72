//! `vislink inputs --poses POSES.txt --out INPUTS.csv`: a free camera's INPUTS.csv from a
//! trajectory of poses (TUM RGB-D format), the body twist between consecutive poses by the
//! SE(3) logarithm ([`vislink_registry::poses`]).

use crate::{CliError, write_error};
use std::io::Write;
use std::path::{Path, PathBuf};
use vislink_core::text::ShortNumber;

// `vislink inputs`'s arguments; a plain comment, since a doc comment would become clap's
// help text.
#[derive(clap::Args, Debug)]
pub(crate) struct InputsArgs {
    /// The camera's poses, one a line: `t tx ty tz qx qy qz qw` (TUM RGB-D format: the
    /// optical frame in a world frame, `#` comments).
    #[arg(long, value_name = "POSES.txt")]
    poses: PathBuf,
    /// Where to write the inputs of `[robot] kind = "camera"` (t,vx,vy,vz,wx,wy,wz).
    #[arg(long, value_name = "INPUTS.csv")]
    out: PathBuf,
}

/// Runs `vislink inputs`: the inputs written, a line of summary on `out`.
pub(crate) fn command(args: &InputsArgs, out: &mut dyn Write) -> Result<(), CliError> {
    let guarded = [vislink_io::Input::new(&args.poses, "poses")];
    let mut outputs = vislink_io::Outputs::new();
    let index = outputs.add(&args.out, "inputs", &guarded)?;
    let file = std::fs::File::open(&args.poses).map_err(|source| vislink_io::FileError::Read {
        path: args.poses.display().to_string(),
        what: "poses file",
        source,
    })?;
    let mut reader = std::io::BufReader::new(file);
    let summary = vislink_registry::poses::write_inputs(
        &mut reader,
        &args.poses.display().to_string(),
        (outputs.get(index), &args.out.display().to_string()),
    )?;
    outputs.commit()?;
    writeln!(
        out,
        "{} poses, t = {} .. {} s: the camera's twists written to {}",
        summary.poses,
        ShortNumber(summary.t_first),
        ShortNumber(summary.t_last),
        args.out.display()
    )
    .map_err(|e| write_error(Path::new("standard output"), e))
}
