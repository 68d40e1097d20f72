//! Writing a rosbag2 bag with MCAP storage: a directory with one `.mcap` file (profile
//! `ros2`, `ros2msg` schemas, `cdr` messages, uncompressed chunks with CRCs, a summary with
//! the chunk indexes and statistics) and the `metadata.yaml` rosbag2 writes beside it
//! (version 8). The bag is written in a temporary directory beside the target and renamed
//! to it when complete: an error leaves nothing behind.

use crate::BagError;
use crate::msgs::Time;
use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};

/// A topic of the bag being written.
struct Topic {
    name: String,
    type_name: String,
    channel: u16,
    count: u64,
}

/// A rosbag2 bag being written ([`BagWriter::create`], then [`BagWriter::finish`]).
pub struct BagWriter {
    target: PathBuf,
    dir: tempfile::TempDir,
    file_name: String,
    mcap: mcap::Writer<BufWriter<File>>,
    topics: Vec<Topic>,
    span: Option<(u64, u64)>,
    sequence: u32,
}

impl BagWriter {
    /// Starts the bag `target` (a directory that must not exist yet; its parent must).
    ///
    /// # Errors
    /// A target that exists, a parent that is missing or not writable.
    pub fn create(target: &Path) -> Result<BagWriter, BagError> {
        let name = target.display().to_string();
        if target.exists() {
            return Err(BagError::NotABag {
                path: name,
                message: "the output bag exists already: give a new directory (rosbag2 \
                          refuses to write into an existing one as well)"
                    .into(),
            });
        }
        let parent = match target.parent() {
            Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
            _ => PathBuf::from("."),
        };
        let stem = target
            .file_name()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_else(|| "bag".into());
        let dir = tempfile::Builder::new()
            .prefix(&format!(".{stem}.partial-"))
            .tempdir_in(&parent)
            .map_err(|source| BagError::Io {
                path: parent.display().to_string(),
                action: "create the output bag in",
                source,
            })?;
        let file_name = format!("{stem}_0.mcap");
        let path = dir.path().join(&file_name);
        let file = File::create(&path).map_err(|source| BagError::Io {
            path: path.display().to_string(),
            action: "create",
            source,
        })?;
        let options = mcap::WriteOptions::new()
            .profile("ros2")
            .library(concat!("vislink-bag-", env!("CARGO_PKG_VERSION")))
            .compression(None);
        let mcap = options
            .create(BufWriter::new(file))
            .map_err(|e| mcap_error(&name, e))?;
        Ok(BagWriter {
            target: target.to_path_buf(),
            dir,
            file_name,
            mcap,
            topics: Vec::new(),
            span: None,
            sequence: 0,
        })
    }

    /// Adds a topic of type `type_name` with its `ros2msg` definition `schema`; returns its
    /// channel.
    ///
    /// # Errors
    /// The MCAP writer's.
    pub fn add_topic(
        &mut self,
        topic: &str,
        type_name: &str,
        schema: &[u8],
    ) -> Result<u16, BagError> {
        let name = self.target.display().to_string();
        let schema_id = self
            .mcap
            .add_schema(type_name, "ros2msg", schema)
            .map_err(|e| mcap_error(&name, e))?;
        let metadata = BTreeMap::from([("offered_qos_profiles".to_string(), String::new())]);
        let channel = self
            .mcap
            .add_channel(schema_id, topic, "cdr", &metadata)
            .map_err(|e| mcap_error(&name, e))?;
        self.topics.push(Topic {
            name: topic.into(),
            type_name: type_name.into(),
            channel,
            count: 0,
        });
        Ok(channel)
    }

    /// Writes a CDR message on `channel` at log time `at` (also its publish time).
    ///
    /// # Errors
    /// The MCAP writer's (a full disk).
    pub fn write(&mut self, channel: u16, at: Time, data: &[u8]) -> Result<(), BagError> {
        let ns = u64::try_from(at.nanoseconds()).unwrap_or(0);
        let header = mcap::records::MessageHeader {
            channel_id: channel,
            sequence: self.sequence,
            log_time: ns,
            publish_time: ns,
        };
        self.sequence = self.sequence.wrapping_add(1);
        self.mcap
            .write_to_known_channel(&header, data)
            .map_err(|e| mcap_error(&self.target.display().to_string(), e))?;
        if let Some(t) = self.topics.iter_mut().find(|t| t.channel == channel) {
            t.count += 1;
        }
        self.span = Some(match self.span {
            None => (ns, ns),
            Some((a, b)) => (a.min(ns), b.max(ns)),
        });
        Ok(())
    }

    /// Closes the MCAP file, writes `metadata.yaml` and renames the bag to its target.
    ///
    /// # Errors
    /// A failed write or rename (nothing is left behind).
    pub fn finish(mut self) -> Result<(), BagError> {
        let name = self.target.display().to_string();
        self.mcap.finish().map_err(|e| mcap_error(&name, e))?;
        let meta = self.metadata();
        let meta_path = self.dir.path().join("metadata.yaml");
        std::fs::write(&meta_path, meta).map_err(|source| BagError::Io {
            path: meta_path.display().to_string(),
            action: "write",
            source,
        })?;
        let dir = self.dir.keep();
        std::fs::rename(&dir, &self.target).map_err(|source| {
            let _ = std::fs::remove_dir_all(&dir);
            BagError::Io {
                path: name,
                action: "rename the finished bag to",
                source,
            }
        })
    }

    /// `metadata.yaml` as rosbag2 writes it (version 8).
    fn metadata(&self) -> String {
        let (start, end) = self.span.unwrap_or((0, 0));
        let duration = end - start;
        let total: u64 = self.topics.iter().map(|t| t.count).sum();
        let mut out = String::from("rosbag2_bagfile_information:\n  version: 8\n");
        out.push_str("  storage_identifier: mcap\n");
        let _ = writeln!(out, "  duration:\n    nanoseconds: {duration}");
        let _ = writeln!(
            out,
            "  starting_time:\n    nanoseconds_since_epoch: {start}"
        );
        let _ = writeln!(out, "  message_count: {total}");
        out.push_str("  topics_with_message_count:\n");
        for t in &self.topics {
            let _ = write!(
                out,
                "    - topic_metadata:\n        name: {}\n        type: {}\n        \
                 serialization_format: cdr\n        offered_qos_profiles: \"\"\n        \
                 type_description_hash: \"\"\n      message_count: {}\n",
                t.name, t.type_name, t.count
            );
        }
        out.push_str("  compression_format: \"\"\n  compression_mode: \"\"\n");
        let _ = writeln!(out, "  relative_file_paths:\n    - {}", self.file_name);
        let _ = write!(
            out,
            "  files:\n    - path: {}\n      starting_time:\n        nanoseconds_since_epoch: \
             {start}\n      duration:\n        nanoseconds: {duration}\n      message_count: \
             {total}\n",
            self.file_name
        );
        out.push_str("  custom_data: ~\n  ros_distro: \"\"\n");
        out
    }
}

/// A writer error of the bag `name`.
fn mcap_error(name: &str, e: mcap::McapError) -> BagError {
    BagError::Mcap {
        path: name.to_string(),
        topic: None,
        log_time: None,
        message: format!("cannot write: {e}"),
    }
}

/// The `ros2msg` definitions written with vislink's output messages: the type's own
/// definition, then each type it uses after a line of 80 `=` and `MSG: <type>`, as rosbag2
/// stores them.
pub mod schemas {
    const SEPARATOR: &str =
        "================================================================================\n";

    fn join(parts: &[(&str, &str)]) -> String {
        let mut out = String::from(parts[0].1);
        for (name, text) in &parts[1..] {
            out.push_str(SEPARATOR);
            out.push_str("MSG: ");
            out.push_str(name);
            out.push('\n');
            out.push_str(text);
        }
        out
    }

    const TIME: (&str, &str) = ("builtin_interfaces/Time", "int32 sec\nuint32 nanosec\n");
    const HEADER: (&str, &str) = (
        "std_msgs/Header",
        "builtin_interfaces/Time stamp\nstring frame_id\n",
    );
    const POINT2: (&str, &str) = ("foxglove_msgs/Point2", "float64 x\nfloat64 y\n");
    const COLOR: (&str, &str) = (
        "foxglove_msgs/Color",
        "float64 r\nfloat64 g\nfloat64 b\nfloat64 a\n",
    );
    const CIRCLE: (&str, &str) = (
        "foxglove_msgs/CircleAnnotation",
        "builtin_interfaces/Time timestamp\nfoxglove_msgs/Point2 position\nfloat64 diameter\n\
         float64 thickness\nfoxglove_msgs/Color fill_color\nfoxglove_msgs/Color outline_color\n",
    );
    const POINTS: (&str, &str) = (
        "foxglove_msgs/PointsAnnotation",
        "uint8 UNKNOWN=0\nuint8 POINTS=1\nuint8 LINE_LOOP=2\nuint8 LINE_STRIP=3\n\
         uint8 LINE_LIST=4\nbuiltin_interfaces/Time timestamp\nuint8 type\n\
         foxglove_msgs/Point2[] points\nfoxglove_msgs/Color outline_color\n\
         foxglove_msgs/Color[] outline_colors\nfoxglove_msgs/Color fill_color\n\
         float64 thickness\n",
    );
    const TEXT: (&str, &str) = (
        "foxglove_msgs/TextAnnotation",
        "builtin_interfaces/Time timestamp\nfoxglove_msgs/Point2 position\nstring text\n\
         float64 font_size\nfoxglove_msgs/Color text_color\n\
         foxglove_msgs/Color background_color\n",
    );
    const POINT_FIELD: (&str, &str) = (
        "sensor_msgs/PointField",
        "uint8 INT8=1\nuint8 UINT8=2\nuint8 INT16=3\nuint8 UINT16=4\nuint8 INT32=5\n\
         uint8 UINT32=6\nuint8 FLOAT32=7\nuint8 FLOAT64=8\nstring name\nuint32 offset\n\
         uint8 datatype\nuint32 count\n",
    );

    /// `foxglove_msgs/msg/ImageAnnotations`.
    pub(crate) fn image_annotations() -> String {
        join(&[
            (
                "",
                "foxglove_msgs/CircleAnnotation[] circles\nfoxglove_msgs/PointsAnnotation[] \
                 points\nfoxglove_msgs/TextAnnotation[] texts\n",
            ),
            CIRCLE,
            TIME,
            POINT2,
            COLOR,
            POINTS,
            TEXT,
        ])
    }

    /// `sensor_msgs/msg/PointCloud2`.
    pub(crate) fn point_cloud2() -> String {
        join(&[
            (
                "",
                "std_msgs/Header header\nuint32 height\nuint32 width\n\
                 sensor_msgs/PointField[] fields\nbool is_bigendian\nuint32 point_step\n\
                 uint32 row_step\nuint8[] data\nbool is_dense\n",
            ),
            HEADER,
            TIME,
            POINT_FIELD,
        ])
    }
}
