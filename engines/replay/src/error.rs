//! The replay's error type: every message names the file and the line, and the column or
//! key where there is one.

use thiserror::Error;
use vislink_core::CoreError;
use vislink_core::text::{ShortNumber, quote};
use vislink_registry::RegistryError;

/// A column of the log: its 1-based index and its header name.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Column {
    /// 1-based index in the row.
    pub index: usize,
    /// Header name (`t`, `v`, `X3`, ...).
    pub name: String,
}

impl std::fmt::Display for Column {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "column {} `{}`", self.index, quote(&self.name))
    }
}

/// What is wrong with a log cell, row or header.
#[derive(Debug, Clone, PartialEq, Error)]
#[non_exhaustive]
pub enum LogProblem {
    /// The log has no header row.
    #[error("the log is empty (it needs a header row and at least one row)")]
    NoHeader,
    /// The log has a header but no row.
    #[error("the log has a header but no row")]
    NoRows,
    /// A column the robot or the points need is not in the header.
    #[error("missing column `{0}`")]
    MissingColumn(String),
    /// A header name that is not a column of this robot kind nor of the feature.
    #[error("unknown column (expected `t`, {expected})")]
    UnknownColumn {
        /// The robot's and the feature's columns, for the message.
        expected: String,
    },
    /// The log's columns are those of another robot kind.
    #[error(
        "this column belongs to a `{found}` robot, but the setup's robot kind is `{expected}` \
         (expected columns: {columns})"
    )]
    WrongRobotKind {
        /// The setup's kind.
        expected: String,
        /// The kind the column belongs to.
        found: String,
        /// The setup's kind's columns.
        columns: String,
    },
    /// A header name given twice.
    #[error("column given twice (first as column {first})")]
    DuplicateColumn {
        /// 1-based index of its first occurrence.
        first: usize,
    },
    /// No column of the feature (for `points`: no `X1, Y1, Z1`).
    #[error(
        "no column of the feature `{feature}` (for points, the log needs X1, Y1, Z1 and so on \
         for more points)"
    )]
    NoFeatureColumns {
        /// The feature's kind.
        feature: String,
    },
    /// The header names more state components than a log may carry.
    #[error("the log's feature has {components} components; a log carries at most {limit}")]
    TooManyComponents {
        /// The feature's state dimension.
        components: usize,
        /// The most a log may carry.
        limit: usize,
    },
    /// A cell that must hold a number is empty.
    #[error("empty cell: a value is required here")]
    EmptyCell,
    /// A cell that is not a number.
    #[error("`{}` is not a number", quote(.0))]
    NotANumber(String),
    /// A cell that is NaN or infinite.
    #[error("{} is not finite", ShortNumber(*.0))]
    NonFinite(f64),
    /// An image position farther from the principal point than any camera sees: `|X|` or
    /// `|Y|` over [`MAX_FOCAL_LENGTHS`](crate::MAX_FOCAL_LENGTHS) focal lengths (a ray within
    /// a microradian of the image plane), where the feature's rates would overflow.
    #[error(
        "{what} = {} px is beyond any image: |{what}| must be at most {} px ({} focal lengths)",
        ShortNumber(*.value),
        ShortNumber(*.limit),
        ShortNumber(crate::MAX_FOCAL_LENGTHS)
    )]
    BeyondAnyImage {
        /// Which coordinate (`X`, `Y`).
        what: &'static str,
        /// Its value, pixels (after undistortion, for a raw pixel).
        value: f64,
        /// The largest accepted, pixels.
        limit: f64,
    },
    /// `t` does not increase strictly.
    #[error(
        "t = {} s does not increase strictly (previous row: t = {} s)",
        ShortNumber(*.t),
        ShortNumber(*.previous)
    )]
    TimeNotIncreasing {
        /// This row's t.
        t: f64,
        /// The previous row's t.
        previous: f64,
    },
    /// The first row lacks a hidden component (a point's depth `Z<i>`, a line's plane).
    #[error(
        "no depth where the estimator starts: the first row needs every hidden column (every \
         Z<i> of points)"
    )]
    NoStartDepth,
    /// The first row lacks a measured component (a point's `X<i>`, `Y<i>`).
    #[error(
        "no image where the estimator starts: the first row needs every measured column \
         (every X<i> and Y<i> of points)"
    )]
    NoStartFeature,
    /// A log gives points both in raw pixels (`u<i>, v<i>`) and as feature states (`X<i>,
    /// Y<i>`).
    #[error(
        "the log mixes raw pixels (`{raw}`) and feature states (`{state}`): give every point \
         as `u<i>, v<i>` (raw pixels) or every point as `X<i>, Y<i>`, never both"
    )]
    MixedPixelColumns {
        /// The first raw-pixel column.
        raw: String,
        /// The first state column.
        state: String,
    },
    /// A raw pixel the camera's lens cannot undistort (outside its invertible region).
    #[error(
        "the raw pixel ({}, {}) cannot be undistorted: {message}",
        ShortNumber(*.u),
        ShortNumber(*.v)
    )]
    NotInvertible {
        /// Raw `u`, pixels.
        u: f64,
        /// Raw `v`, pixels.
        v: f64,
        /// The camera's error.
        message: String,
    },
    /// A point whose raw row the camera's lens does not give, needed for its instant
    /// within a rolling shutter's readout.
    #[error(
        "the point (X, Y) = ({}, {}) has no raw pixel through the camera's lens: its row's \
         exposure instant within the readout ([camera] readout) is unknown",
        ShortNumber(*.x),
        ShortNumber(*.y)
    )]
    NoRawRow {
        /// `X`, pixels.
        x: f64,
        /// `Y`, pixels.
        y: f64,
    },
    /// Some of a group's measured columns (a point's `X<i>`, `Y<i>`) are given, not all.
    #[error("{} must be both given or both empty", and_list(columns))]
    HalfMeasured {
        /// The group's measured columns.
        columns: Vec<String>,
    },
    /// A row (or the header) longer than the bound a log's rows may have.
    #[error("the row is longer than {limit} bytes: refused before it is read whole")]
    RowTooLong {
        /// The bound, bytes.
        limit: u64,
    },
    /// A row with more cells than the header, or a header with more cells than a log may
    /// have.
    #[error("{}", if *header {
        format!("the header has more than {limit} cells (at most {} points)", super::log::MAX_POINTS)
    } else {
        format!("the row has more cells than the header's {limit}")
    })]
    TooManyCells {
        /// The most cells allowed.
        limit: u64,
        /// Whether the row is the header.
        header: bool,
    },
    /// A quoted cell that is never closed: the rest of the log would be read into it.
    #[error("cell {cell} opens a quote (`\"`) that is never closed")]
    UnterminatedQuote {
        /// The 1-based cell (of the row at the error's line) where the quote opens.
        cell: u64,
    },
    /// An observation's time goes back (TRACKS.csv: `t` non-decreasing, or `arrival`
    /// non-decreasing when the file has that column).
    #[error(
        "{what} = {} s goes back (previous row: {what} = {} s): TRACKS.csv is in the order the \
         observations came ({what} non-decreasing)",
        ShortNumber(*.t),
        ShortNumber(*.previous)
    )]
    TimeBackwards {
        /// The column (`t` or `arrival`).
        what: &'static str,
        /// This row's value.
        t: f64,
        /// The previous row's.
        previous: f64,
    },
    /// An observation that arrived before it was taken.
    #[error("arrival = {} s is before the exposure t = {} s", ShortNumber(*.arrival), ShortNumber(*.t))]
    ArrivalBeforeExposure {
        /// The arrival time.
        arrival: f64,
        /// The exposure time.
        t: f64,
    },
    /// Two rows of one image (equal `t`, consecutive) with different arrival times.
    #[error(
        "the rows of the image at t = {} s arrive at different times ({} and {} s): an \
         image arrives whole",
        ShortNumber(*.t),
        ShortNumber(*.first),
        ShortNumber(*.arrival)
    )]
    ImageArrivalDiffers {
        /// The image's time.
        t: f64,
        /// Its first row's arrival.
        first: f64,
        /// This row's.
        arrival: f64,
    },
    /// The stream estimator refused an input or an image (a track born without depth, a
    /// label twice in one image, too many tracks, a failed integration).
    #[error("{0}")]
    Stream(vislink_stream::StreamError),
    /// The CSV itself is malformed (e.g. a row with the wrong number of cells).
    #[error("{0}")]
    Csv(String),
    /// The measurements of a row cannot be taken (e.g. a state the feature refuses).
    #[error("the row's measurements were refused: {message}")]
    Refused {
        /// The core's error.
        error: CoreError,
        /// Its message in the log's terms ([`CoreError::describe`]: columns by name,
        /// points from 1).
        message: String,
    },
    /// A hidden component (a depth `Z<i>`) on a row after the first, replayed with a filter
    /// scheme: the filter's update fuses image measurements only (a depth measurement is not
    /// in its measurement model), and the value is refused rather than dropped silently.
    #[error(
        "a depth after the first row is not fused by the filter scheme `{scheme}` (its update \
         takes the image X<i>, Y<i> only): leave Z<i> empty after the first row, or replay \
         with a plain scheme, which re-anchors it"
    )]
    DepthNotFused {
        /// The filter's scheme name.
        scheme: String,
    },
}

/// Everything that can go wrong in a replay. Every message names the file and, where there is
/// one, the line and the column (log) or key (setup).
#[derive(Debug, Error)]
#[non_exhaustive]
pub enum ReplayError {
    /// A file could not be read, written or renamed.
    #[error("{path}: could not {action}: {source}")]
    Io {
        /// The file.
        path: String,
        /// What was being done.
        action: &'static str,
        /// The system's error.
        #[source]
        source: std::io::Error,
    },
    /// A scheme, robot kind or feature that is not registered, a plug-in's parameter error
    /// not placed at a key, a memory limit.
    #[error(transparent)]
    Tools(#[from] RegistryError),
    /// An input could not be read or the output could not be written safely (it is an input
    /// of the run, a directory, a device, read-only; its folder is missing).
    #[error(transparent)]
    File(#[from] vislink_io::FileError),
    /// SETUP.toml is invalid.
    #[error("{file}:{line}:{column}: key `{}`: {message}", quote(.key))]
    Setup {
        /// The setup's file name.
        file: String,
        /// 1-based line.
        line: usize,
        /// 1-based column (characters).
        column: usize,
        /// The key (dotted, e.g. `camera.f`) or table (`[robot]`).
        key: String,
        /// What is wrong.
        message: String,
    },
    /// A setting given on the command line is invalid.
    #[error("{flag}: {message}")]
    Flag {
        /// The flag (`--scheme`, `--substeps`).
        flag: &'static str,
        /// What is wrong.
        message: String,
    },
    /// The scheme is unknown or cannot be built here (a filter without `[noise]`).
    #[error("{origin}: {source}")]
    Scheme {
        /// Where the name came from: `FILE:LINE:COLUMN: key `estimator.scheme``, or the flag.
        origin: String,
        /// The lookup's error (boxed: errors travel by value).
        #[source]
        source: Box<RegistryError>,
    },
    /// A setting the stream replay cannot run (a filter scheme), named where it came from.
    #[error("{origin}: {message}")]
    StreamSetting {
        /// Where the setting came from (`FILE:LINE:COLUMN: key ...`, or the flag).
        origin: String,
        /// What is wrong.
        message: String,
    },
    /// LOG.csv is invalid at a line (and column, if known).
    #[error("{file}: line {line}{}: {problem}", column.as_ref().map(|c| format!(", {c}")).unwrap_or_default())]
    Log {
        /// The log's file name.
        file: String,
        /// 1-based line of the file.
        line: u64,
        /// The column, if the problem is in one cell.
        column: Option<Column>,
        /// What is wrong.
        problem: Box<LogProblem>,
    },
    /// The estimator failed over the period ending at a row (e.g. a reconstructed point
    /// crossed `z = 0` while the image was lost).
    #[error(
        "{file}: line {line}: the estimator failed over t = {t_start} .. {t_end} s \
         (inputs of line {inputs_line}): {message}",
        t_start = ShortNumber(*.t_start),
        t_end = ShortNumber(*.t_end)
    )]
    Estimator {
        /// The log's file name.
        file: String,
        /// 1-based line of the row at the period's end.
        line: u64,
        /// 1-based line of the row whose inputs were held.
        inputs_line: u64,
        /// Start of the period, seconds.
        t_start: f64,
        /// End of the period, seconds.
        t_end: f64,
        /// The error in the log's terms ([`CoreError::describe`]: columns by name, points
        /// from 1).
        message: String,
        /// The estimator's error (boxed: errors travel by value).
        #[source]
        source: Box<CoreError>,
    },
    /// The filter (scheme `ekf`, `ekf:<scheme>`) failed at a row for a reason of its own (an
    /// innovation covariance that is not positive definite); the core's errors (a bad state,
    /// a failing scheme) are reported as [`ReplayError::Estimator`] or
    /// [`LogProblem::Refused`], as for the plain schemes.
    #[error("{file}: line {line}: the filter failed to {stage}: {source}")]
    Filter {
        /// The log's file name.
        file: String,
        /// 1-based line of the row.
        line: u64,
        /// What the filter was doing: `start`, `predict`, `fuse the image`.
        stage: &'static str,
        /// The filter's error (boxed: errors travel by value).
        #[source]
        source: Box<CoreError>,
    },
    /// The estimator could not be built from the setup.
    #[error("{file}: the estimator could not be built: {source}")]
    Build {
        /// The setup's file name.
        file: String,
        /// The core's error.
        #[source]
        source: CoreError,
    },
    /// The log's header asks for a run that needs more memory than the limit allows.
    #[error("{file}: line {line}: {source}")]
    Memory {
        /// The log's file name.
        file: String,
        /// 1-based line of the header.
        line: u64,
        /// The estimate and the limit ([`RegistryError::TooMuchMemory`]).
        #[source]
        source: Box<RegistryError>,
    },
    /// The estimates could not be written.
    #[error("{file}: could not write the estimates: {message}")]
    Output {
        /// The output's name.
        file: String,
        /// The writer's error.
        message: String,
    },
    /// A live estimator's constructor argument is invalid ([`crate::live_points`]): the
    /// binding names the argument in its own terms.
    #[error("{message}")]
    LiveArgument {
        /// Which argument.
        argument: crate::LiveArgument,
        /// What is wrong with it.
        message: String,
    },
    /// The setup asks for what a live estimator does not do (a feature other than points,
    /// a filter scheme).
    #[error("{0}")]
    LiveUnsupported(String),
}

/// `A and B`, `A, B and C`.
fn and_list(names: &[String]) -> String {
    match names {
        [] => String::new(),
        [one] => quote(one),
        [rest @ .., last] => format!(
            "{} and {}",
            rest.iter().map(|n| quote(n)).collect::<Vec<_>>().join(", "),
            quote(last)
        ),
    }
}
