//! The one error type of vislink-io.

use thiserror::Error;

/// What can go wrong reading an input or writing an output. Every message starts with the
/// path as the user gave it.
#[derive(Debug, Error)]
#[non_exhaustive]
pub enum FileError {
    /// The output is one of the run's inputs (the same file, whatever the path says).
    #[error(
        "{path}: refusing to write the output over the {role} of this run (it is the same file as {input})"
    )]
    IsInput {
        /// The output's path.
        path: String,
        /// The input's role (`setup`, `log`, `scenario`).
        role: String,
        /// The input's path.
        input: String,
    },
    /// Two outputs of one run are the same file (whatever the paths say): the second would
    /// replace the first.
    #[error(
        "{path}: refusing to write the {role} there: it is the same file as the {other_role} ({other}); give each output its own file"
    )]
    SameOutput {
        /// The second output's path.
        path: String,
        /// Its role (`associations`, `plot`).
        role: String,
        /// The first output's path.
        other: String,
        /// Its role (`estimates`).
        other_role: String,
    },
    /// The output exists and is not something an output may replace or stream into.
    #[error("{path}: refusing to write the output there: it is {kind}")]
    NotWritable {
        /// The output's path.
        path: String,
        /// What it is: `a directory`, `a device`, `read-only`, `a symbolic link to a missing file`.
        kind: &'static str,
    },
    /// The folder the output should go to does not exist (or is not a folder).
    #[error("{path}: cannot write the output: the folder {folder} {problem}")]
    NoFolder {
        /// The output's path.
        path: String,
        /// The folder.
        folder: String,
        /// `does not exist` or `is not a folder`.
        problem: &'static str,
    },
    /// An input is larger than the bound a reader sets.
    #[error("{path}: the {what} is larger than {limit} bytes; refusing to read it")]
    TooLarge {
        /// The input's path.
        path: String,
        /// What it is (`setup file`, `scenario file`).
        what: &'static str,
        /// The bound, bytes.
        limit: u64,
    },
    /// An input could not be opened or read.
    #[error("{path}: could not read the {what}: {source}")]
    Read {
        /// The input's path.
        path: String,
        /// What it is (`setup file`, `scenario file`).
        what: &'static str,
        /// The system's error.
        #[source]
        source: std::io::Error,
    },
    /// An input is not UTF-8 text.
    #[error("{path}: the {what} is not UTF-8 text (invalid byte at offset {offset})")]
    NotText {
        /// The input's path.
        path: String,
        /// What it is.
        what: &'static str,
        /// Offset of the first invalid byte.
        offset: usize,
    },
    /// The operating system refused an operation.
    #[error("{path}: could not {action}: {source}")]
    Io {
        /// The path.
        path: String,
        /// What was being done (`open the log`, `write the output`).
        action: &'static str,
        /// The system's error.
        #[source]
        source: std::io::Error,
    },
}
