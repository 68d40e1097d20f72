//! # vislink-replay
//!
//! Replay: reconstructs the features over a recorded robot log (architecture, "Replay
//! format"; the `vislink replay` command), with any robot, feature and scheme of a
//! [`Registry`](vislink_registry::Registry): the built-ins or a user's plug-ins.
//!
//! [`replay_files`] reads a SETUP.toml ([`ReplaySetup`]) and streams a LOG.csv into an
//! EST.csv; [`replay`] is the same core on any [`Read`] and [`Write`]. Memory does not grow
//! with the log: one row buffer is reused, and nothing per row is kept. The reconstruction
//! is a [`Reconstructor`]: the plain estimator of a scheme, or the filter.
//!
//! # LOG.csv
//! A header row, then one row per control instant `t_r` (lines end with `\n`, `\r\n` or a
//! lone `\r`, and messages count lines alike). Columns (any order):
//! - `t` (s, strictly increasing; rows need not be evenly spaced);
//! - the robot's inputs, held from this row's `t` to the next row's: for `superscout`
//!   `v` (m/s), `omega` (rad/s), `varpi` (rad/s); for `camera` `vx, vy, vz` (m/s) and
//!   `wx, wy, wz` (rad/s), the camera's twist in the camera frame. The last row's inputs
//!   are checked but not used (no period follows);
//! - the robot's logged configuration: for `superscout` `pan` (rad), the encoder reading at
//!   this row's `t`; none for `camera`;
//! - the feature's components, named as the feature names them
//!   ([`vislink_core::Feature::component_name`]): for the default
//!   `points`, for every point `i = 1..n`, `X<i>`, `Y<i>` (pixels **relative to the
//!   principal point**, `X = f x / z`, `Y = f y / z` in the camera frame x right, y down, z
//!   forward: math §0.1, §1.1; raw image coordinates are `X + u0`, `Y + v0`) and `Z<i>`
//!   (depth, m); for `lines`, `rho<i>, theta<i>` (measured) and `a<i>, b<i>, c<i>` (the
//!   plane of the 3D line, hidden; math §11.1); a plug-in's own names. The setup's
//!   `[feature]` table names the feature (`kind`) and its parameters; the feature may size
//!   itself from the header (the built-ins count their numbered columns).
//!
//! # What a row does
//! The first row starts the reconstructor: it needs every component (every `X<i>`, `Y<i>`
//! and `Z<i>` of points). Each later row `r`:
//! 1. predicts over its own period `dt = t_r − t_{r−1}` under the previous row's inputs
//!    ([`Reconstructor::predict`]; a multistep scheme restarts its history itself when `dt`
//!    changes);
//! 2. re-anchors the configuration entries the log carries (the `pan` encoder) through
//!    [`Reconstructor::set_configuration`]. The Super-Scout's `x, y, θ` are not logged: they
//!    start at 0 and are dead-reckoned by the estimator, which is harmless since neither
//!    `J` (a function of the pan angle alone, math §2.2) nor the camera's motion over a
//!    period relative to its pose at the period's start depends on them. (Resetting them to
//!    0 at every row would do as well for the features, but would restart a multistep
//!    scheme's history at every row.) The free camera's pose is not logged either: it
//!    starts at the identity and is dead-reckoned; `J = I` does not depend on it;
//! 3. re-anchors whatever the row measured ([`Reconstructor::apply_measurement`] with a
//!    mask): a point whose `X<i>`, `Y<i>` are given gets them (all or none of a group's
//!    measured components: an image point, a line's `rho, theta`), a `Z<i>` that is given
//!    re-anchors that depth (a depth sensor, a pose estimate); everything else keeps its
//!    reconstructed value. A row where only some points are measured (a partial image)
//!    re-anchors those points only. An empty `X<i>`/`Y<i>` means not measured at that row
//!    (image lost).
//!
//! # With the filter (`ekf`, `ekf:<scheme>`)
//! `--scheme ekf` (or `[estimator] scheme = "ekf"`; `ekf:<scheme>` names the scheme that
//! predicts the mean, `rk4` by default) runs the extended Kalman filter of
//! [`vislink_filter`] instead, with the setup's `[noise]` table (required; see
//! [`ReplaySetup`]): `features_px` is the noise of every logged `X<i>`, `Y<i>`,
//! `inputs_rel` that of the logged inputs, `depth_rel` the uncertainty of the first row's
//! depths, `false_alarm` the fault gate's false-alarm probability per point and image.
//! 1. The first row starts the filter ([`Reconstructor::initialize`]) at its `X<i>`, `Y<i>`, `Z<i>`
//!    (all needed, as above) with the covariance `features_px²` on every `X`, `Y` and
//!    `(depth_rel · Z<i>)²` on every depth (zero without `depth_rel`: the depths are known).
//! 2. Each later row predicts over its own `dt` under the previous row's inputs
//!    ([`Reconstructor::predict`]: the mean by the scheme, the covariance by the linearized link and
//!    the input noise), then re-anchors the logged configuration entries as above
//!    ([`Reconstructor::set_configuration`]: the configuration is taken as exact, the state and its
//!    covariance do not change).
//! 3. The measured `X<i>`, `Y<i>` of the row are **fused** ([`Reconstructor::apply_measurement`] with the row's
//!    mask: a partial image fuses its points only) after each point's normalized innovation
//!    squared `d² = νᵀ S⁻¹ ν` is tested against the gate `−2 ln(false_alarm)`; a point over
//!    it is flagged as a fault and not fused. The estimates are the filter's posterior
//!    means, so measured values do not come back as logged.
//! 4. A `Z<i>` on a row after the first is **refused** ([`LogProblem::DepthNotFused`], at
//!    its line and column): a depth measurement is not in the filter's measurement model,
//!    and dropping it silently would hide data. Leave `Z<i>` empty after the first row, or
//!    replay with a plain scheme (which re-anchors it).
//!
//! The plain schemes accept a `[noise]` table and ignore it.
//!
//! # Robots, features and schemes
//! `[robot] kind`, `[feature] kind` and the scheme name are looked up in the setup's
//! [`Registry`](vislink_registry::Registry): the built-ins (`superscout` with `dx`, `cx`,
//! `cy`, optional `height`; `camera`, a free-flying camera, no parameter; `arm`; the
//! features `points`, `lines`, `inverse-depth-points`; every built-in scheme) and a user's
//! plug-ins, each reading its own table's keys (the tools take out `kind`) through a serde
//! struct of its own, its errors placed at `file:line:column` and key. The input columns are
//! the robot's [`Kinematics::input_name`](vislink_core::Kinematics::input_name)s, its
//! logged configuration the [`Robot::logged`](vislink_registry::Robot::logged) entries' names.
//!
//! # EST.csv
//! `t`, the estimated `X<i>, Y<i>, Z<i>` after the row's re-anchoring (so measured values
//! come back as they were), and `measured`: 1 when every point's `X`, `Y` was measured in
//! that row (a full image), 0 otherwise. With a filter scheme the columns continue (plain
//! schemes' EST.csv is as above):
//! - `sigmaX<i>`, `sigmaY<i>`, `sigmaZ<i>` for every point: the 1-sigma of the estimate,
//!   `sqrt(P_kk)` of the posterior covariance after the row (px, px, m; the depth's is the
//!   first-order image of the filter's inverse-depth covariance, [`Reconstructor::covariance`]);
//! - `fault`: 1 on a row where some point was flagged (its innovation over the gate, not
//!   fused), else 0;
//! - `nis`: the largest per-point normalized innovation squared of the row's measured
//!   points, flagged ones included (dimensionless, 2 dof per point: a consistent value
//!   exceeds `−2 ln p` with probability `p`); empty on the first row and on rows where
//!   nothing was measured; `inf` for a measurement so far off that its statistic overflows;
//! - `flagged`: the number of points flagged on the row.
//!
//! With `[camera] image_size`, a column `out_of_view` is 1 on a row where the feature,
//! reconstructed where the row did not measure it, lies outside the image
//! ([`Feature::out_of_view`]: for points, `(X + u0, Y + v0)` outside
//! `[0, width) × [0, height)`), else 0:
//! the estimate then follows a point the camera could not have seen (the summary names the
//! first, [`ReplaySummary::first_out_of_view`], and the command line warns).
//!
//! The last columns are `measured1 … measuredn`, one per element of the feature (a point, a
//! line): 1 when the row measured all of that element's measured components (a point's `X`,
//! `Y`), else 0; `measured` is 1 exactly when all of them are.
//!
//! # Bounds
//! A row longer than [`MAX_ROW_BYTES`], a row with more cells than the header, a header of
//! more than [`MAX_POINTS`] points and a quote left open are refused as the log streams in,
//! before the CSV reader buffers them; a filter whose covariance algebra would exceed the
//! memory limit ([`ReplayOverrides::memory_limit`]) is refused before it is built. Quoted
//! input in messages is bounded ([`vislink_core::text::quote`]).
//!
//! The output is written to a temporary file with an unpredictable name, created
//! exclusively beside it, and renamed on success; on error it is removed, so no half-written
//! output is ever left ([`vislink_io::Output`]: an `--out` that is the setup or the log, a
//! directory, a device or a read-only file is refused; a pipe or a terminal is written into).
//!
//! ```
//! use vislink_replay::{ReplayOverrides, ReplaySetup, replay};
//!
//! let setup = ReplaySetup::from_toml_str(
//!     "[robot]\nkind = \"camera\"\n[camera]\nf = 800.0\n[estimator]\nscheme = \"rk4\"\nsubsteps = 4\n",
//!     "setup.toml",
//! )?;
//! // One point 2 m ahead on the optical axis; the camera moves forward at 0.5 m/s; the
//! // image is lost at t = 1 (4 sub-steps of 0.25 s: exact in binary).
//! let log = "t,vx,vy,vz,wx,wy,wz,X1,Y1,Z1\n\
//!            0,0,0,0.5,0,0,0,0,0,2\n\
//!            1,0,0,0.5,0,0,0,,,\n";
//! let mut out = Vec::new();
//! let summary = replay(&setup, &ReplayOverrides::default(), log.as_bytes(), "log.csv", &mut out, "est.csv")?;
//! assert_eq!(summary.rows, 2);
//! assert_eq!(String::from_utf8(out).unwrap(), "t,X1,Y1,Z1,measured,measured1\n0,0,0,2,1,1\n1,0,0,1.5,0,0\n");
//! # Ok::<(), vislink_replay::ReplayError>(())
//! ```

mod error;
mod estimates;
mod live;
mod log;
mod log_writer;
mod pixels;
mod setup;
mod streams;
mod tables;

pub use error::{Column, LogProblem, ReplayError};
pub use live::{
    LiveArgument, LivePoints, check_live_feature, check_live_points, check_live_substeps,
    live_points, point_columns,
};
pub use log::{MAX_COMPONENTS, MAX_POINTS, MAX_ROW_BYTES};

/// The farthest an observed image position may be from the principal point, in focal
/// lengths: `10⁶` (a ray a microradian from the image plane). Beyond it no camera sees a
/// point, and the feature's rates (`X²/f`, `XY/f`) approach overflow; a TRACKS.csv row
/// beyond it is refused at its cell.
pub const MAX_FOCAL_LENGTHS: f64 = 1e6;
pub use log_writer::LogWriter;
pub use setup::{
    DEFAULT_MARGIN_PX, DEFAULT_MAX_MISSED, DEFAULT_MAX_MISSED_S, ReplaySetup, TrackLifecycle,
};
pub use streams::{
    STREAM_CAPACITY, StreamOptions, StreamSummary, TracksTable, capacity_under, read_tracks,
    replay_stream_files, replay_stream_files_with, replay_streams, replay_streams_with,
    stream_estimator, write_tracks,
};
pub use tables::{LogTable, read_log, write_log};

use estimates::EstimateWriter;
use log::{Layout, LogRecords, Recent, Row, record_line};
use setup::Origin;
use std::fs::File;
use std::io::{Read, Write};
use std::path::Path;
use vislink_core::{CoreError, EstimatorConfig, Feature, Reconstructor};
use vislink_io::{Input, Output};
use vislink_registry::precision::{self, Precision};
use vislink_registry::{memory, noise};

/// The command line's overrides of the setup: `--scheme NAME` and `--substeps N`.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct ReplayOverrides {
    /// A registered scheme's name (or a filter, `ekf`, `ekf:<scheme>`) replacing
    /// `[estimator] scheme`.
    pub scheme: Option<String>,
    /// Sub-steps per row replacing `[estimator] substeps` (1..=10000).
    pub substeps: Option<usize>,
    /// The most memory the replay may hold, bytes (default [`memory::DEFAULT_LIMIT`]): a
    /// filter's dense covariance algebra grows with the square of the point count, and a log
    /// whose header asks for more is refused before anything is allocated.
    pub memory_limit: Option<u64>,
    /// Where to count the rows replayed as they go (INPUTS.csv rows for a stream replay),
    /// for a progress display.
    pub progress: Option<vislink_io::Progress>,
}

/// What a replay did.
#[derive(Debug, Clone, PartialEq)]
pub struct ReplaySummary {
    /// Rows of the log (= rows of the estimates).
    pub rows: u64,
    /// Rows where every point's `X`, `Y` was measured.
    pub measured_rows: u64,
    /// Number of the feature's elements: its groups of components (for points, the points;
    /// for lines, the lines).
    pub points: usize,
    /// What the feature calls its elements ([`Feature::part_noun`]): the summary's
    /// `3 points`, `1 segment`.
    pub part_noun: vislink_core::PartNoun,
    /// The robot kind.
    pub robot: String,
    /// The scheme's name.
    pub scheme: String,
    /// Sub-steps per row.
    pub substeps: usize,
    /// The estimator's precision (`[estimator] precision`).
    pub precision: Precision,
    /// `t` of the first row, seconds.
    pub t_first: f64,
    /// `t` of the last row, seconds.
    pub t_last: f64,
    /// Evaluations of `φ` by the scheme (a cost counter).
    pub evaluations: u64,
    /// Rows where the filter flagged some point as a fault (`fault = 1`); 0 for a plain
    /// scheme.
    pub fault_rows: u64,
    /// Rows where the feature, reconstructed where the row did not measure it, was outside
    /// the image (`out_of_view = 1`; only with `[camera] image_size`).
    pub out_of_view_rows: u64,
    /// The first such row: where, when and which component.
    pub first_out_of_view: Option<OutOfView>,
}

/// A feature reconstructed outside the image ([`ReplaySummary::first_out_of_view`]).
#[derive(Debug, Clone, PartialEq)]
pub struct OutOfView {
    /// 1-based line of the log's row.
    pub line: u64,
    /// The row's `t`, seconds.
    pub t: f64,
    /// The part of the feature out of the image, in the feature's words
    /// ([`PartNoun::nth`](vislink_core::PartNoun::nth)): `point 3`, `segment 1`.
    pub part: String,
    /// The component that tells it (e.g. `X3`: the feature's name for it, the log's column).
    pub column: String,
    /// Its reconstructed value (pixels relative to the principal point, for a point).
    pub value: f64,
}

/// Replays the log at `log` with the setup at `setup_path` and writes the estimates to `out`
/// through a [`vislink_io::Output`]: a temporary file beside it, renamed on success,
/// removed on error; an `out` that is the setup or the log, a directory, a device or a
/// read-only file is refused, and a pipe or terminal is written into. The setup's robot
/// kind, feature and schemes are looked up in `registry`.
///
/// # Errors
/// Any [`ReplayError`]: an unreadable file, an invalid setup (file, key, line, column), an
/// invalid log (file, line, column), an estimator failure (file, line), a failed write.
pub fn replay_files(
    registry: &vislink_registry::Registry,
    setup_path: &Path,
    log: &Path,
    out: &Path,
    overrides: &ReplayOverrides,
) -> Result<ReplaySummary, ReplayError> {
    let setup = ReplaySetup::from_file_with(setup_path, registry)?;
    let log_name = log.display().to_string();
    let out_name = out.display().to_string();
    let input = File::open(log).map_err(|source| ReplayError::Io {
        path: log_name.clone(),
        action: "open the log",
        source,
    })?;
    let inputs = [Input::new(setup_path, "setup"), Input::new(log, "log")];
    let mut output = Output::create(out, &inputs)?;
    let summary = replay(&setup, overrides, input, &log_name, &mut output, &out_name)?;
    output.commit()?;
    Ok(summary)
}

/// A failed read of the log: the record [`Recent`] refused as it streamed by (its own line),
/// else the csv error placed at the line of the faulty row.
pub(crate) fn read_failed<R: Read>(
    reader: &csv::Reader<Recent<R>>,
    e: &csv::Error,
    file: &str,
    header: Option<&csv::StringRecord>,
) -> ReplayError {
    match reader.get_ref().problem() {
        Some((line, problem)) => {
            // A quote opened in a known column is placed there.
            let column = match (problem, header) {
                (LogProblem::UnterminatedQuote { cell }, Some(names)) => {
                    let index = usize::try_from(*cell).unwrap_or(usize::MAX);
                    names.get(index.wrapping_sub(1)).map(|name| Column {
                        index,
                        name: name.trim().to_string(),
                    })
                }
                _ => None,
            };
            ReplayError::Log {
                file: file.into(),
                line: *line,
                column,
                problem: Box::new(problem.clone()),
            }
        }
        None => csv_error(file, e, record_line(reader, 0)),
    }
}

/// Places a csv error in the log, at `line` (where the faulty row ends).
fn csv_error(file: &str, e: &csv::Error, line: u64) -> ReplayError {
    let problem = match e.kind() {
        csv::ErrorKind::UnequalLengths {
            expected_len, len, ..
        } => LogProblem::Csv(format!(
            "the row has {len} cells, but the header has {expected_len}"
        )),
        csv::ErrorKind::Utf8 { err, .. } => {
            LogProblem::Csv(format!("cell {} is not valid UTF-8", err.field() + 1))
        }
        _ => LogProblem::Csv(e.to_string()),
    };
    ReplayError::Log {
        file: file.into(),
        line,
        column: None,
        problem: Box::new(problem),
    }
}

/// The scheme of a replay (`--scheme`, else the setup's) and where its name came from, for
/// messages.
pub(crate) fn scheme_of(
    setup: &ReplaySetup,
    overrides: &ReplayOverrides,
) -> Result<(String, String), ReplayError> {
    match (&overrides.scheme, &setup.scheme) {
        (Some(s), _) => Ok((s.clone(), "--scheme".to_string())),
        (None, Some(s)) => Ok((
            s.clone(),
            match setup.scheme_origin {
                Origin::Setup { line, column } => {
                    format!("{}:{line}:{column}: key `estimator.scheme`", setup.file)
                }
                Origin::Default => setup.file.clone(),
            },
        )),
        (None, None) => Err(ReplayError::Setup {
            file: setup.file.clone(),
            line: 1,
            column: 1,
            key: "estimator.scheme".into(),
            message: "no scheme: give `scheme` in [estimator] or --scheme NAME".into(),
        }),
    }
}

/// The sub-steps per row (`--substeps`, else the setup's).
pub(crate) fn substeps_of(
    setup: &ReplaySetup,
    overrides: &ReplayOverrides,
) -> Result<usize, ReplayError> {
    match overrides.substeps {
        Some(0) => Err(ReplayError::Flag {
            flag: "--substeps",
            message: "must be at least 1, got 0".into(),
        }),
        Some(n) if n > vislink_registry::ranges::MAX_SUBSTEPS => Err(ReplayError::Flag {
            flag: "--substeps",
            message: format!(
                "must be at most {}, got {n}",
                vislink_registry::ranges::MAX_SUBSTEPS
            ),
        }),
        Some(n) => Ok(n),
        None => Ok(setup.substeps),
    }
}

/// A replay under way: the log's layout, the reconstructor, the row buffers and what the
/// summary counts.
struct Run<'s> {
    setup: &'s ReplaySetup,
    log_name: &'s str,
    layout: Layout,
    reconstructor: Box<dyn Reconstructor>,
    filter: bool,
    row: Row,
    previous_inputs: Vec<f64>,
    configuration: Vec<f64>,
    previous_line: u64,
    summary: ReplaySummary,
}

/// What the filter reported of a row's image.
#[derive(Default)]
struct Fusion {
    flagged: usize,
    nis: Option<f64>,
}

impl<'s> Run<'s> {
    /// A replay of the log `log_name` laid out as `layout` by `reconstructor` (the filter,
    /// if `filter`), nothing read yet.
    fn new(
        setup: &'s ReplaySetup,
        log_name: &'s str,
        layout: Layout,
        reconstructor: Box<dyn Reconstructor>,
        filter: bool,
        mut summary: ReplaySummary,
    ) -> Self {
        let row = Row::new(&layout);
        summary.points = layout.groups().len();
        Run {
            setup,
            log_name,
            previous_inputs: vec![0.0; row.inputs.len()],
            configuration: setup.robot.start.clone(),
            row,
            layout,
            reconstructor,
            filter,
            previous_line: 0,
            summary,
        }
    }

    /// Replays the row just read at `line` (the first starts the reconstructor) and
    /// writes its estimates.
    fn replay_row<W: Write>(
        &mut self,
        line: u64,
        writer: &mut EstimateWriter<W>,
    ) -> Result<(), ReplayError> {
        let fusion = if self.summary.rows == 0 {
            self.start(line)?;
            Fusion::default()
        } else {
            self.advance(line)?
        };
        let measured = self.row.fully_measured(&self.layout);
        let summary = &mut self.summary;
        summary.rows += 1;
        summary.measured_rows += u64::from(measured);
        summary.t_last = self.row.t;
        summary.fault_rows += u64::from(fusion.flagged > 0);
        self.previous_line = line;
        std::mem::swap(&mut self.previous_inputs, &mut self.row.inputs);
        writer.write_row(self, line, measured, &fusion)
    }

    /// A problem of the log at `line`.
    fn log_error(&self, line: u64, problem: (Option<Column>, LogProblem)) -> ReplayError {
        log_error(self.log_name, line, problem)
    }

    /// The row's values refused by the reconstructor (a state it cannot take), in the log's
    /// terms, placed at the given cell that holds the refused value if there is one.
    fn refused(&self, line: u64, error: CoreError) -> ReplayError {
        let feature = self.reconstructor.feature();
        let column = self
            .refused_cell(&error)
            .map(|c| self.layout.component_column(c));
        let message = error.describe(feature);
        self.log_error(line, (column, LogProblem::Refused { error, message }))
    }

    /// The component given in this row whose value `error` refuses: a non-finite one by its
    /// index, a depth by its value within its point's group.
    fn refused_cell(&self, error: &CoreError) -> Option<usize> {
        let row = &self.row;
        let given = |c: usize| c < row.mask.len() && row.mask[c];
        match *error {
            CoreError::NonFinite {
                what: "state",
                index,
                ..
            } if given(index) => Some(index),
            CoreError::NonPositiveDepth { index, depth } => {
                let (offset, size) = self.layout.groups().get(index).copied()?;
                (offset..offset + size).find(|&c| {
                    given(c)
                        && !self.layout.is_measured(c)
                        && (row.values[c] == depth || (row.values[c].is_nan() && depth.is_nan()))
                })
            }
            _ => None,
        }
    }

    /// The first row: every component given, the reconstructor started there.
    fn start(&mut self, line: u64) -> Result<(), ReplayError> {
        if let Some(problem) = self.layout.missing_at_start(&self.row) {
            return Err(self.log_error(line, problem));
        }
        for (v, &index) in self.row.configuration.iter().zip(&self.setup.robot.logged) {
            self.configuration[index] = *v;
        }
        let (t, values) = (self.row.t, &self.row.values);
        if let Err(e) = self
            .reconstructor
            .initialize(t, values, &self.configuration)
        {
            return Err(self.refused(line, e));
        }
        self.summary.t_first = t;
        Ok(())
    }

    /// A later row: the period from the previous row predicted under its inputs, the logged
    /// configuration re-anchored, the row's measurements taken in.
    fn advance(&mut self, line: u64) -> Result<Fusion, ReplayError> {
        let t = self.row.t;
        if t <= self.summary.t_last {
            let column = self.layout.column(self.layout.time_column());
            return Err(self.log_error(
                line,
                (
                    Some(column),
                    LogProblem::TimeNotIncreasing {
                        t,
                        previous: self.summary.t_last,
                    },
                ),
            ));
        }
        if self.filter
            && let Some(c) =
                (0..self.layout.dim()).find(|&c| self.row.mask[c] && !self.layout.is_measured(c))
        {
            // A hidden component is not in the filter's measurement model: refused rather
            // than dropped.
            return Err(self.log_error(
                line,
                (
                    Some(self.layout.component_column(c)),
                    LogProblem::DepthNotFused {
                        scheme: self.summary.scheme.clone(),
                    },
                ),
            ));
        }
        let dt = t - self.summary.t_last;
        if let Err(source) = self.reconstructor.predict(&self.previous_inputs, dt) {
            return Err(match source {
                CoreError::Reconstruction { .. } => self.filter_failed(line, "predict", source),
                source => ReplayError::Estimator {
                    file: self.log_name.into(),
                    line,
                    inputs_line: self.previous_line,
                    t_start: self.summary.t_last,
                    t_end: t,
                    message: source.describe(self.reconstructor.feature()),
                    source: Box::new(source),
                },
            });
        }
        if !self.setup.robot.logged.is_empty() {
            self.configuration
                .copy_from_slice(self.reconstructor.configuration());
            for (v, &index) in self.row.configuration.iter().zip(&self.setup.robot.logged) {
                self.configuration[index] = *v;
            }
            if let Err(e) = self.reconstructor.set_configuration(&self.configuration) {
                return Err(self.refused(line, e));
            }
        }
        if !self.row.mask.contains(&true) {
            return Ok(Fusion::default());
        }
        match self
            .reconstructor
            .apply_measurement(&self.row.values, &self.row.mask)
        {
            Ok(report) => Ok(Fusion {
                flagged: report.flagged,
                nis: report.largest_nis,
            }),
            Err(e @ CoreError::Reconstruction { .. }) => {
                Err(self.filter_failed(line, "fuse the image", e))
            }
            Err(e) => Err(self.refused(line, e)),
        }
    }

    /// The filter's own failure at `line`.
    fn filter_failed(&self, line: u64, stage: &'static str, source: CoreError) -> ReplayError {
        ReplayError::Filter {
            file: self.log_name.into(),
            line,
            stage,
            source: Box::new(source),
        }
    }
}

/// A problem of the log `file` at `line`, in the given column if one.
fn log_error(
    file: &str,
    line: u64,
    (column, problem): (Option<Column>, LogProblem),
) -> ReplayError {
    ReplayError::Log {
        file: file.into(),
        line,
        column,
        problem: Box::new(problem),
    }
}

/// Refuses, at the header's line, a filter scheme whose working memory over `feature`
/// exceeds the overrides' limit.
fn check_filter_memory(
    setup: &ReplaySetup,
    overrides: &ReplayOverrides,
    scheme_name: &str,
    feature: &dyn Feature,
    (log_name, header_line): (&str, u64),
) -> Result<(), ReplayError> {
    let needed = vislink_filter::Ekf::memory_bytes(feature, setup.robot.kinematics.input_dim());
    memory::check(
        || {
            format!(
                "the filter `{scheme_name}` over {} state components",
                feature.dim()
            )
        },
        needed,
        overrides.memory_limit.unwrap_or(memory::DEFAULT_LIMIT),
    )
    .map_err(|source| ReplayError::Memory {
        file: log_name.into(),
        line: header_line,
        source: Box::new(source),
    })
}

impl ReplaySummary {
    /// Nothing replayed yet: `setup`'s robot and precision, the scheme and its sub-steps.
    fn empty(
        setup: &ReplaySetup,
        scheme: String,
        substeps: usize,
        part_noun: vislink_core::PartNoun,
    ) -> Self {
        ReplaySummary {
            rows: 0,
            measured_rows: 0,
            points: 0,
            part_noun,
            robot: setup.robot_kind.clone(),
            scheme,
            substeps,
            precision: setup.precision,
            t_first: 0.0,
            t_last: 0.0,
            evaluations: 0,
            fault_rows: 0,
            out_of_view_rows: 0,
            first_out_of_view: None,
        }
    }
}

/// The streaming core of [`replay_files`]: reads the log from `log` (named `log_name` in
/// messages), writes the estimates to `out` (named `out_name`), one row at a time.
///
/// # Errors
/// As [`replay_files`]; the output may then be partial (the file version removes it).
pub fn replay<R: Read, W: Write>(
    setup: &ReplaySetup,
    overrides: &ReplayOverrides,
    log: R,
    log_name: &str,
    out: W,
    out_name: &str,
) -> Result<ReplaySummary, ReplayError> {
    let (scheme_name, origin) = scheme_of(setup, overrides)?;
    let substeps = substeps_of(setup, overrides)?;
    let mut records = LogRecords::open(log, log_name)?;
    let feature = setup.feature(&records.state_names())?;
    let layout = records.layout(setup, feature.as_ref())?;
    let filter = noise::predictor(&scheme_name).is_some();
    if filter {
        let at = (log_name, records.header_line());
        check_filter_memory(setup, overrides, &scheme_name, feature.as_ref(), at)?;
    }
    let reconstructor =
        build_reconstructor(setup, overrides, &scheme_name, origin, substeps, feature)?;
    let feature = reconstructor.feature();
    let mut writer = EstimateWriter::new(out, out_name, &layout, feature, filter, setup)?;
    let summary = ReplaySummary::empty(setup, scheme_name, substeps, feature.part_noun());
    let mut run = Run::new(setup, log_name, layout, reconstructor, filter, summary);
    while let Some(line) = records.next_record()? {
        run.row
            .read(records.record(), &run.layout)
            .map_err(|p| log_error(log_name, line, p))?;
        run.replay_row(line, &mut writer)?;
        if let Some(progress) = &overrides.progress {
            progress.add(1);
        }
    }
    if run.summary.rows == 0 {
        let line = records.header_line() + 1;
        return Err(log_error(log_name, line, (None, LogProblem::NoRows)));
    }
    writer.finish()?;
    run.summary.evaluations = run.reconstructor.evaluations();
    Ok(run.summary)
}

/// The reconstructor of `scheme_name` (a plain scheme's estimator, or the filter with the
/// setup's `[noise]`), its errors placed where the name came from.
fn build_reconstructor(
    setup: &ReplaySetup,
    overrides: &ReplayOverrides,
    scheme_name: &str,
    origin: String,
    substeps: usize,
    feature: Box<dyn Feature>,
) -> Result<Box<dyn Reconstructor>, ReplayError> {
    let config = EstimatorConfig {
        substeps,
        twist_mode: setup.twist_mode,
    };
    let kinematics = Box::new(setup.robot.kinematics.clone());
    let built = match setup.precision {
        Precision::F64 => noise::reconstructor(
            &setup.registry,
            scheme_name,
            feature,
            kinematics,
            config,
            setup.noise.as_ref(),
        ),
        Precision::F32 => single_precision(setup, scheme_name, feature, config),
    };
    built.map_err(|e| match e {
        vislink_registry::RegistryError::FilterNeedsNoise { .. } => {
            // Placed at the scheme's key if the setup names it, else at the file's start.
            let (line, column, from) = match setup.scheme_origin {
                Origin::Setup { line, column } if overrides.scheme.is_none() => {
                    (line, column, String::new())
                }
                _ => (1, 1, format!(" (from {origin})")),
            };
            ReplayError::Setup {
                file: setup.file.clone(),
                line,
                column,
                key: "[noise]".into(),
                message: format!(
                    "scheme `{}`{from} is a filter and needs a [noise] table (at least \
                     `features_px`, the image noise in px)",
                    vislink_core::text::quote(scheme_name)
                ),
            }
        }
        e @ vislink_registry::RegistryError::UnknownName { .. } => ReplayError::Scheme {
            origin,
            source: Box::new(e),
        },
        vislink_registry::RegistryError::Core(source) => ReplayError::Build {
            file: setup.file.clone(),
            source,
        },
        other => ReplayError::Scheme {
            origin,
            source: Box::new(other),
        },
    })
}

/// The `f32` reconstructor of a setup with `precision = "f32"`: the built-in points and
/// plain schemes on the robot's single-precision version.
fn single_precision(
    setup: &ReplaySetup,
    scheme_name: &str,
    feature: Box<dyn Feature>,
    config: EstimatorConfig,
) -> Result<Box<dyn Reconstructor>, vislink_registry::RegistryError> {
    vislink_registry::noise::check_scheme(&setup.registry, scheme_name)?;
    let view = setup.view();
    let single = precision::single_points(
        &setup.feature_kind,
        &setup.camera,
        view.as_ref(),
        feature.dim(),
    )?;
    precision::single_reconstructor(
        scheme_name,
        &setup.robot_kind,
        &setup.robot,
        feature,
        single,
        config,
    )
}
