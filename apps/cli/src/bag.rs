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
            "{}: warning: the calibration changed in {} messages of the bag; the first one \
             was used throughout",
            context.program, s.calibration_changes
        );
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use vislink_bag::msgs::{self, Header, Image, Time, TwistStamped};

    /// A bag of 3 mono8 images and 10 twists, written by vislink-bag.
    fn small_bag(path: &std::path::Path) {
        let mut w = vislink_bag::BagWriter::create(path).unwrap();
        let image = w
            .add_topic("/cam/image", "sensor_msgs/msg/Image", b"")
            .unwrap();
        let twist = w
            .add_topic("/cam/twist", "geometry_msgs/msg/TwistStamped", b"")
            .unwrap();
        let pixels = [7u8; 12];
        for k in 0..10i64 {
            let stamp = Time::from_nanoseconds(5_000_000_000 + k * 10_000_000).unwrap();
            let m = TwistStamped {
                header: Header {
                    stamp,
                    frame_id: "cam".into(),
                },
                twist: Default::default(),
            };
            w.write(twist, stamp, &msgs::encode(&m).unwrap()).unwrap();
            if k % 4 == 0 {
                let m = Image {
                    header: Header {
                        stamp,
                        frame_id: "cam_optical".into(),
                    },
                    height: 3,
                    width: 4,
                    encoding: "mono8".into(),
                    is_bigendian: 0,
                    step: 4,
                    data: &pixels,
                };
                w.write(image, stamp, &msgs::encode(&m).unwrap()).unwrap();
            }
        }
        w.finish().unwrap();
    }

    #[test]
    fn bag_info_lists_the_topics_and_suggests_the_table() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("small");
        small_bag(&path);
        let mut out = Vec::new();
        crate::run(["bag", "info", path.to_str().unwrap()], &mut out).unwrap();
        let text = String::from_utf8(out).unwrap();
        assert!(text.contains("Messages:       13"), "{text}");
        assert!(
            text.contains(
                "/cam/image  sensor_msgs/msg/Image  3 msgs  25.00 Hz (mono8, frame cam_optical)"
            ),
            "{text}"
        );
        assert!(text.contains("/cam/twist  geometry_msgs/msg/TwistStamped  10 msgs  100.00 Hz"));
        assert!(text.contains(
            "[bag]\nimage = \"/cam/image\"\nmotion = \"/cam/twist\"\ncamera_frame = \"cam_optical\"\n"
        ), "{text}");
        let e = crate::run(["bag", "info", "/nonexistent/bag"], &mut Vec::new()).unwrap_err();
        assert!(e.to_string().contains("/nonexistent/bag"), "{e}");
    }

    #[test]
    fn out_bag_needs_bag() {
        let e = crate::run(
            [
                "replay",
                "--setup",
                "s.toml",
                "--inputs",
                "i.csv",
                "--tracks",
                "t.csv",
                "--out",
                "e.csv",
                "--out-bag",
                "o",
            ],
            &mut Vec::new(),
        )
        .unwrap_err();
        assert!(matches!(e, crate::CliError::Arguments(_)), "{e}");
    }
}
