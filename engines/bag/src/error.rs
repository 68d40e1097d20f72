//! The crate's one error enum.

use thiserror::Error;

/// Errors of reading, decoding and writing ROS 2 bags. Every message names the bag and,
/// where it applies, the topic and the log time of the message at fault.
#[derive(Debug, Error)]
#[non_exhaustive]
pub enum BagError {
    /// A file or directory could not be read or written.
    #[error("cannot {action} {path}: {source}")]
    Io {
        /// The file or directory.
        path: String,
        /// What was being done ("open", "read", "write", ...).
        action: &'static str,
        /// The operating system's error.
        source: std::io::Error,
    },
    /// The bag is not a rosbag2 directory or MCAP file, or its `metadata.yaml` is invalid.
    #[error("{path}: {message}")]
    NotABag {
        /// The path given.
        path: String,
        /// What is wrong.
        message: String,
    },
    /// The MCAP container is broken: truncated, a CRC mismatch, a bad record.
    #[error("{path}: the MCAP file is damaged{}: {message}", at(topic, log_time))]
    Mcap {
        /// The MCAP file.
        path: String,
        /// The topic of the chunk or message being read, if known.
        topic: Option<String>,
        /// The log time (ns) of the last message read before the damage, if any.
        log_time: Option<u64>,
        /// The problem, with the `mcap` crate's message where it comes from there.
        message: String,
    },
    /// A message could not be decoded (bad CDR, an unknown encoding, a wrong size).
    #[error("{path}: topic {topic} at log time {}: {message}", seconds(*log_time))]
    Message {
        /// The bag.
        path: String,
        /// The topic.
        topic: String,
        /// The message's log time, ns.
        log_time: u64,
        /// The problem.
        message: String,
    },
    /// A topic named by the setup is not in the bag, or has a type vislink does not read.
    #[error("{path}: {message}")]
    Topic {
        /// The bag.
        path: String,
        /// The problem, naming the topic.
        message: String,
    },
    /// The setup's `[bag]` table is invalid.
    #[error("{file}: [bag] {key}: {message}")]
    Setup {
        /// The setup file.
        file: String,
        /// The key.
        key: String,
        /// The problem.
        message: String,
    },
    /// The replay of the bag failed.
    #[error(transparent)]
    Replay(#[from] vislink_replay::ReplayError),
    /// The image front end failed (`vislink track --bag`).
    #[error(transparent)]
    Vision(#[from] vislink_vision::VisionError),
    /// An output could not be created (it is an input, its folder is missing, ...).
    #[error(transparent)]
    File(#[from] vislink_io::FileError),
}

/// ` (topic T, after log time S s)` for a damaged file, as far as known.
fn at(topic: &Option<String>, log_time: &Option<u64>) -> String {
    match (topic, log_time) {
        (Some(t), Some(l)) => format!(" (topic {t}, after log time {})", seconds(*l)),
        (Some(t), None) => format!(" (topic {t})"),
        (None, Some(l)) => format!(" (after log time {})", seconds(*l)),
        (None, None) => String::new(),
    }
}

/// A log time in ns as seconds with nine decimals.
pub(crate) fn seconds(ns: u64) -> String {
    format!("{}.{:09} s", ns / 1_000_000_000, ns % 1_000_000_000)
}
