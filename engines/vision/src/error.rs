//! The errors of the front end.

use thiserror::Error;

/// What can go wrong in the front end: a file, a line of a list, a setting, the estimator.
#[derive(Debug, Error)]
#[non_exhaustive]
pub enum VisionError {
    /// A file could not be read.
    #[error("cannot {action} {path}: {message}")]
    Io {
        /// The file.
        path: String,
        /// What was being done.
        action: &'static str,
        /// The operating system's or the decoder's message.
        message: String,
    },
    /// A line of a list (rgb.txt, associations.txt, groundtruth.txt, a CSV) is invalid.
    #[error("{file}:{line}:{column}: {message}")]
    Line {
        /// The file.
        file: String,
        /// 1-based line.
        line: usize,
        /// 1-based column (field) of the problem.
        column: usize,
        /// What is wrong.
        message: String,
    },
    /// A `[tracker]` setting or a command-line argument is invalid.
    #[error("{origin}: {message}")]
    Setting {
        /// The key (`tracker.window`) or argument (`--drop`), with its place if known.
        origin: String,
        /// What is wrong.
        message: String,
    },
    /// An image that does not fit the camera (its size) or another frame.
    #[error("{path}: {message}")]
    Image {
        /// The image file, or the instant of a live image.
        path: String,
        /// What is wrong.
        message: String,
    },
    /// The setup (SETUP.toml) is invalid, or the estimator could not be built from it.
    #[error(transparent)]
    Setup(#[from] vislink_replay::ReplayError),
    /// The estimator refused an event.
    #[error("at t = {t} s: {source}")]
    Stream {
        /// The event's time, s.
        t: f64,
        /// The estimator's error.
        source: vislink_stream::StreamError,
    },
    /// An output could not be written.
    #[error("cannot write {path}: {message}")]
    Write {
        /// The file.
        path: String,
        /// The message.
        message: String,
    },
}

impl VisionError {
    /// A problem at `file:line:column`.
    pub(crate) fn line(file: &str, line: usize, column: usize, message: impl Into<String>) -> Self {
        VisionError::Line {
            file: file.to_string(),
            line,
            column,
            message: message.into(),
        }
    }

    /// A setting's problem.
    pub(crate) fn setting(origin: impl Into<String>, message: impl Into<String>) -> Self {
        VisionError::Setting {
            origin: origin.into(),
            message: message.into(),
        }
    }
}
