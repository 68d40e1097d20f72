//! The one error type of vislink-registry.

use thiserror::Error;
use vislink_core::CoreError;
use vislink_core::text::quote;
use vislink_filter::FilterError;

/// What can go wrong looking up or building a plug-in: an unknown or taken name, a
/// plug-in's table that is invalid (placed at its file, line, column and key), a run that
/// would not fit its memory limit, a filter without its noise table.
#[derive(Debug, Clone, PartialEq, Error)]
#[non_exhaustive]
pub enum RegistryError {
    /// No plug-in of that name is registered.
    #[error("unknown {what} `{}`; known {what}s: {known}", quote(.name))]
    UnknownName {
        /// What was looked up: `scheme`, `robot kind`, `feature`.
        what: &'static str,
        /// The name asked for.
        name: String,
        /// The registered names, comma-separated.
        known: String,
    },
    /// A name that is taken, or that cannot be a name.
    #[error("cannot register {what} `{}`: {reason}", quote(.name))]
    BadName {
        /// What was registered: `scheme`, `robot kind`, `feature`.
        what: &'static str,
        /// The name.
        name: String,
        /// Why not: taken, empty, reserved, with a character names cannot hold.
        reason: String,
    },
    /// A value of a tools file (a plug-in's table, a key the tools read) is invalid: names
    /// the file, the line and column where known, and the key.
    #[error("{}", located(file, *line, *column, key.as_deref(), message))]
    Located {
        /// The file (its path, or `<bundled NAME>`).
        file: String,
        /// 1-based line, if known.
        line: Option<usize>,
        /// 1-based column (characters), if known.
        column: Option<usize>,
        /// The key, dotted from the document's root (`robot.dx`), if known.
        key: Option<String>,
        /// What is wrong.
        message: String,
    },
    /// An output of a tool could not be written.
    #[error("{path}: could not write it: {message}")]
    Write {
        /// The output's name.
        path: String,
        /// The system's message.
        message: String,
    },
    /// A run would need more memory than its limit allows; refused before it starts.
    #[error(
        "{what} needs about {} of memory, above the limit of {} (raise it with --max-memory \
         if the machine has the memory)",
        crate::memory::format_bytes(*.needed),
        crate::memory::format_bytes(*.limit)
    )]
    TooMuchMemory {
        /// What would need it.
        what: String,
        /// The estimate, bytes.
        needed: u64,
        /// The limit, bytes.
        limit: u64,
    },
    /// A filter scheme (`ekf`, `ekf:<scheme>`) named without a `[noise]` table.
    #[error(
        "scheme `{}` is a filter and needs a [noise] table (at least `features_px`, the image \
         noise in px)",
        quote(.name)
    )]
    FilterNeedsNoise {
        /// The scheme's name.
        name: String,
    },
    /// A plug-in that has no single-precision version was asked for in `f32`.
    #[error(
        "{what} `{}` has no f32 version (precision = \"f32\" takes the built-in points, the \
         robots superscout and camera, and the plain schemes euler, rk4, abm4, abm4-cont, \
         held-twist and exact)",
        quote(.name)
    )]
    NoSinglePrecision {
        /// What: `scheme`, `robot kind`, `feature`.
        what: &'static str,
        /// Its name.
        name: String,
    },
    /// An error of the filter while it was built.
    #[error(transparent)]
    Filter(#[from] FilterError),
    /// An error of the core while a plug-in was built.
    #[error(transparent)]
    Core(#[from] CoreError),
}

/// `file:line:column: key `k`: message`, with what is known: the one form of every located
/// message of the tools (scenario and setup files, plug-in parameters).
pub fn located(
    file: &str,
    line: Option<usize>,
    column: Option<usize>,
    key: Option<&str>,
    message: &str,
) -> String {
    let mut out = file.to_string();
    if let Some(line) = line {
        out.push_str(&format!(":{line}"));
        if let Some(column) = column {
            out.push_str(&format!(":{column}"));
        }
    }
    out.push_str(": ");
    if let Some(key) = key {
        out.push_str(&format!("key `{}`: ", quote(key)));
    }
    out.push_str(message);
    out
}
