//! Replay: reconstructs the features over a recorded robot log (architecture, "Replay format";
//! the `vislink replay` command).
//!
//! [`replay_files`] reads a SETUP.toml ([`ReplaySetup`]) and streams a LOG.csv into an
//! EST.csv; [`replay`] is the same core on any [`Read`] and [`Write`]. Memory does not grow
//! with the log: one row buffer is reused, and nothing per row is kept.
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
//! - for every point `i = 1..n`: `X<i>`, `Y<i>` (pixels **relative to the principal point**,
//!   `X = f x / z`, `Y = f y / z` in the camera frame x right, y down, z forward: math
//!   §0.1, §1.1; raw image coordinates are `X + u0`, `Y + v0`) and `Z<i>` (depth, m).
//!
//! # What a row does
//! The first row starts the estimator: it needs every `X<i>`, `Y<i>` and `Z<i>`. Each later
//! row `r`:
//! 1. predicts over its own period `dt = t_r − t_{r−1}` under the previous row's inputs
//!    ([`Estimator::predict`]; a multistep scheme restarts its history itself when `dt`
//!    changes);
//! 2. re-anchors the configuration entries the log carries (the `pan` encoder) through
//!    [`Estimator::set_configuration`]. The Super-Scout's `x, y, θ` are not logged: they
//!    start at 0 and are dead-reckoned by the estimator, which is harmless since neither
//!    `J` (a function of the pan angle alone, math §2.2) nor the camera's motion over a
//!    period relative to its pose at the period's start depends on them. (Resetting them to
//!    0 at every row would do as well for the features, but would restart a multistep
//!    scheme's history at every row.) The free camera's pose is not logged either: it
//!    starts at the identity and is dead-reckoned; `J = I` does not depend on it;
//! 3. re-anchors whatever the row measured ([`Estimator::reanchor`] with a mask): a point
//!    whose `X<i>`, `Y<i>` are given gets them (both or neither: an image point), a `Z<i>`
//!    that is given re-anchors that depth (a depth sensor, a pose estimate); everything else
//!    keeps its reconstructed value. A row where only some points are measured (a partial
//!    image) re-anchors those points only. An empty `X<i>`/`Y<i>` means not measured at
//!    that row (image lost).
//!
//! # With the filter (`ekf`, `ekf:<scheme>`)
//! `--scheme ekf` (or `[estimator] scheme = "ekf"`; `ekf:<scheme>` names the scheme that
//! predicts the mean, `rk4` by default) runs the extended Kalman filter of
//! [`vislink_filter`] instead, with the setup's `[noise]` table (required; see
//! [`ReplaySetup`]): `features_px` is the noise of every logged `X<i>`, `Y<i>`,
//! `inputs_rel` that of the logged inputs, `depth_rel` the uncertainty of the first row's
//! depths, `false_alarm` the fault gate's false-alarm probability per point and image.
//! 1. The first row starts the filter ([`Ekf::initialize`]) at its `X<i>`, `Y<i>`, `Z<i>`
//!    (all needed, as above) with the covariance `features_px²` on every `X`, `Y` and
//!    `(depth_rel · Z<i>)²` on every depth (zero without `depth_rel`: the depths are known).
//! 2. Each later row predicts over its own `dt` under the previous row's inputs
//!    ([`Ekf::predict`]: the mean by the scheme, the covariance by the linearized link and
//!    the input noise), then re-anchors the logged configuration entries as above
//!    ([`Ekf::set_configuration`]: the configuration is taken as exact, the state and its
//!    covariance do not change).
//! 3. The measured `X<i>`, `Y<i>` of the row are **fused** ([`Ekf::update`] with the row's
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
//! # Robot kinds
//! `[robot] kind` names one entry of a dispatch table (`replay/robot.rs`): `superscout`
//! ([`SuperScout`](vislink_superscout::SuperScout): `dx`, `cx`, `cy`, optional `height`)
//! and `camera` ([`FreeCamera`](vislink_superscout::FreeCamera): no parameter). Each entry
//! is a name, the log columns only that kind has (so that a log of another kind is named as
//! such), and a function reading the kind's own `[robot]` table through a serde struct with
//! `deny_unknown_fields` into a [`ReplayRobot`] (its [`Kinematics`](vislink_core::Kinematics),
//! start configuration and logged configuration columns). The input columns are the
//! robot's [`Kinematics::input_name`](vislink_core::Kinematics::input_name)s. Adding a
//! kind is adding one entry.
//!
//! # EST.csv
//! `t`, the estimated `X<i>, Y<i>, Z<i>` after the row's re-anchoring (so measured values
//! come back as they were), and `measured`: 1 when every point's `X`, `Y` was measured in
//! that row (a full image), 0 otherwise. With a filter scheme the columns continue (plain
//! schemes' EST.csv is as above):
//! - `sigmaX<i>`, `sigmaY<i>`, `sigmaZ<i>` for every point: the 1-sigma of the estimate,
//!   `sqrt(P_kk)` of the posterior covariance after the row (px, px, m; the depth's is the
//!   first-order image of the filter's inverse-depth covariance, [`Ekf::covariance`]);
//! - `fault`: 1 on a row where some point was flagged (its innovation over the gate, not
//!   fused), else 0;
//! - `nis`: the largest per-point normalized innovation squared of the row's measured
//!   points, flagged ones included (dimensionless, 2 dof per point: a consistent value
//!   exceeds `−2 ln p` with probability `p`); empty on the first row and on rows where
//!   nothing was measured; `inf` for a measurement so far off that its statistic overflows;
//! - `flagged`: the number of points flagged on the row.
//!
//! With `[camera] image_size`, a last column `out_of_view` counts the points not measured in
//! the row whose reconstruction `(X + u0, Y + v0)` lies outside `[0, width) × [0, height)`:
//! the estimate then follows a point the camera could not have seen (the summary names the
//! first, [`ReplaySummary::first_out_of_view`], and the command line warns).
//!
//! # Bounds
//! A row longer than [`MAX_ROW_BYTES`], a row with more cells than the header, a header of
//! more than [`MAX_POINTS`] points and a quote left open are refused as the log streams in,
//! before the CSV reader buffers them; a filter whose covariance algebra would exceed the
//! memory limit ([`ReplayOverrides::memory_limit`]) is refused before it is built. Quoted
//! input in messages is bounded ([`vislink_core::text::echo`]).
//!
//! The output is written to a temporary file with an unpredictable name, created
//! exclusively beside it, and renamed on success; on error it is removed, so no half-written
//! output is ever left ([`vislink_io::Output`]: an `--out` that is the setup or the log, a
//! directory, a device or a read-only file is refused; a pipe or a terminal is written into).
//!
//! ```
//! use vislink_sim::replay::{ReplayOverrides, ReplaySetup, replay};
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
//! assert_eq!(String::from_utf8(out).unwrap(), "t,X1,Y1,Z1,measured\n0,0,0,2,1\n1,0,0,1.5,0\n");
//! # Ok::<(), vislink_sim::replay::ReplayError>(())
//! ```

mod error;
mod log;
mod robot;
mod setup;

pub use error::{Column, LogProblem, ReplayError};
pub use log::{LogWriter, MAX_POINTS, MAX_ROW_BYTES};
pub use robot::ReplayRobot;
pub use setup::ReplaySetup;

use crate::{memory, noise, schemes};
use log::{Layout, Recent, Row, embedded_newlines, record_line, write_number};
use setup::Origin;
use std::fs::File;
use std::io::{Read, Write};
use std::path::Path;
use vislink_core::{Estimator, EstimatorConfig};
use vislink_features::Points;
use vislink_filter::{Ekf, FilterError};
use vislink_io::{Input, Output};

/// The command line's overrides of the setup: `--scheme NAME` and `--substeps N`.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct ReplayOverrides {
    /// A scheme name of [`schemes::NAMES`] (or a filter, `ekf`, `ekf:<scheme>`) replacing
    /// `[estimator] scheme`.
    pub scheme: Option<String>,
    /// Sub-steps per row replacing `[estimator] substeps` (1..=10000).
    pub substeps: Option<usize>,
    /// The most memory the replay may hold, bytes (default [`memory::DEFAULT_LIMIT`]): a
    /// filter's dense covariance algebra grows with the square of the point count, and a log
    /// whose header asks for more is refused before anything is allocated.
    pub memory_limit: Option<u64>,
}

/// What a replay did.
#[derive(Debug, Clone, PartialEq)]
pub struct ReplaySummary {
    /// Rows of the log (= rows of the estimates).
    pub rows: u64,
    /// Rows where every point's `X`, `Y` was measured.
    pub measured_rows: u64,
    /// Number of points.
    pub points: usize,
    /// The robot kind.
    pub robot: String,
    /// The scheme's name.
    pub scheme: String,
    /// Sub-steps per row.
    pub substeps: usize,
    /// `t` of the first row, seconds.
    pub t_first: f64,
    /// `t` of the last row, seconds.
    pub t_last: f64,
    /// Evaluations of `φ` by the scheme (a cost counter).
    pub evaluations: u64,
    /// Rows where the filter flagged some point as a fault (`fault = 1`); 0 for a plain
    /// scheme.
    pub fault_rows: u64,
    /// Rows where some point not measured in the row was reconstructed outside the image
    /// (`out_of_view > 0`; only with `[camera] image_size`).
    pub out_of_view_rows: u64,
    /// The first such point: where, when and which.
    pub first_out_of_view: Option<OutOfView>,
}

/// A point reconstructed outside the image ([`ReplaySummary::first_out_of_view`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OutOfView {
    /// 1-based line of the log's row.
    pub line: u64,
    /// The row's `t`, seconds.
    pub t: f64,
    /// The point's 1-based number (its columns `X<point>`, `Y<point>`).
    pub point: usize,
    /// Its reconstructed raw pixel `(u, v) = (X + u0, Y + v0)`.
    pub pixel: (f64, f64),
}

/// Replays the log at `log` with the setup at `setup_path` and writes the estimates to `out`
/// through a [`vislink_io::Output`]: a temporary file beside it, renamed on success,
/// removed on error; an `out` that is the setup or the log, a directory, a device or a
/// read-only file is refused, and a pipe or terminal is written into.
///
/// # Errors
/// Any [`ReplayError`]: an unreadable file, an invalid setup (file, key, line, column), an
/// invalid log (file, line, column), an estimator failure (file, line), a failed write.
pub fn replay_files(
    setup_path: &Path,
    log: &Path,
    out: &Path,
    overrides: &ReplayOverrides,
) -> Result<ReplaySummary, ReplayError> {
    let setup = ReplaySetup::from_file(setup_path)?;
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
fn read_failed<R: Read>(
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
    let (scheme_name, origin) = match (&overrides.scheme, &setup.scheme) {
        (Some(s), _) => (s.clone(), "--scheme".to_string()),
        (None, Some(s)) => (
            s.clone(),
            match setup.scheme_origin {
                Origin::Setup { line, column } => {
                    format!("{}:{line}:{column}: key `estimator.scheme`", setup.file)
                }
                Origin::Default => setup.file.clone(),
            },
        ),
        (None, None) => {
            return Err(ReplayError::Setup {
                file: setup.file.clone(),
                line: 1,
                column: 1,
                key: "estimator.scheme".into(),
                message: "no scheme: give `scheme` in [estimator] or --scheme NAME".into(),
            });
        }
    };
    let substeps = match overrides.substeps {
        Some(0) => {
            return Err(ReplayError::Flag {
                flag: "--substeps",
                message: "must be at least 1, got 0".into(),
            });
        }
        Some(n) if n > crate::rules::MAX_SUBSTEPS => {
            return Err(ReplayError::Flag {
                flag: "--substeps",
                message: format!("must be at most {}, got {n}", crate::rules::MAX_SUBSTEPS),
            });
        }
        Some(n) => n,
        None => setup.substeps,
    };

    let log_error = |line: u64, (column, problem): (Option<Column>, LogProblem)| ReplayError::Log {
        file: log_name.into(),
        line,
        column,
        problem: Box::new(problem),
    };
    let mut reader = csv::ReaderBuilder::new()
        .has_headers(true)
        .buffer_capacity(log::CSV_BUFFER)
        .from_reader(Recent::new(log));
    let header = reader
        .headers()
        .cloned()
        .map_err(|e| read_failed(&reader, &e, log_name, None))?;
    reader.get_mut().set_max_cells(header.len());
    // The header is the first non-empty line (empty lines before it are skipped).
    let header_line = record_line(&reader, embedded_newlines(&header));
    let layout = Layout::new(&header, &setup.robot).map_err(|p| log_error(header_line, p))?;
    let points = layout.points();

    let robot = &setup.robot;
    let feature = Box::new(Points::new(setup.camera, points));
    // The feature's component names are the log's point columns (`X1`, `Y1`, `Z1`, ...):
    // errors name components by them.
    let names = Points::new(setup.camera, points);
    if noise::predictor(&scheme_name).is_some() {
        let needed =
            vislink_filter::Ekf::memory_bytes(feature.as_ref(), robot.kinematics.input_dim());
        memory::check(
            || format!("the filter `{scheme_name}` over {points} points"),
            needed,
            overrides.memory_limit.unwrap_or(memory::DEFAULT_LIMIT),
        )
        .map_err(|source| ReplayError::Memory {
            file: log_name.into(),
            line: header_line,
            source: Box::new(source),
        })?;
    }
    let kinematics = Box::new(robot.kinematics.clone());
    let mut engine = if noise::predictor(&scheme_name).is_some() {
        noise::check_scheme(&scheme_name).map_err(|source| ReplayError::Scheme {
            origin: origin.clone(),
            source: Box::new(source),
        })?;
        let Some(model) = &setup.noise else {
            // Placed at the scheme's key if the setup names it, else at the file's start.
            let (line, column, from) = match setup.scheme_origin {
                Origin::Setup { line, column } if overrides.scheme.is_none() => {
                    (line, column, String::new())
                }
                _ => (1, 1, format!(" (from {origin})")),
            };
            return Err(ReplayError::Setup {
                file: setup.file.clone(),
                line,
                column,
                key: "[noise]".into(),
                message: format!(
                    "scheme `{scheme_name}`{from} is a filter and needs a [noise] table (at \
                     least `features_px`, the image noise in px)"
                ),
            });
        };
        let ekf = noise::filter(
            &scheme_name,
            feature,
            kinematics,
            substeps,
            setup.twist_mode,
            model,
        )
        .map_err(|source| ReplayError::Scheme {
            origin,
            source: Box::new(source),
        })?;
        Engine::Filter(Box::new(ekf))
    } else {
        let scheme = schemes::by_name(&scheme_name).map_err(|source| ReplayError::Scheme {
            origin,
            source: Box::new(source),
        })?;
        Engine::Plain(Box::new(
            Estimator::new(
                feature,
                kinematics,
                scheme,
                EstimatorConfig {
                    substeps,
                    twist_mode: setup.twist_mode,
                },
            )
            .map_err(|source| ReplayError::Build {
                file: setup.file.clone(),
                source,
            })?,
        ))
    };

    let output_error = |e: csv::Error| ReplayError::Output {
        file: out_name.into(),
        message: e.to_string(),
    };
    let mut writer = csv::Writer::from_writer(out);
    writer.write_field("t").map_err(output_error)?;
    for i in 1..=points {
        for axis in ["X", "Y", "Z"] {
            writer
                .write_field(format!("{axis}{i}"))
                .map_err(output_error)?;
        }
    }
    writer.write_field("measured").map_err(output_error)?;
    if let Engine::Filter(_) = engine {
        for i in 1..=points {
            for axis in ["X", "Y", "Z"] {
                writer
                    .write_field(format!("sigma{axis}{i}"))
                    .map_err(output_error)?;
            }
        }
        for name in ["fault", "nis", "flagged"] {
            writer.write_field(name).map_err(output_error)?;
        }
    }
    let image = setup.camera.image_size();
    if image.is_some() {
        writer.write_field("out_of_view").map_err(output_error)?;
    }
    writer
        .write_record(std::iter::empty::<&[u8]>())
        .map_err(output_error)?;

    let mut record = csv::StringRecord::new();
    let mut row = Row::new(&layout);
    let mut previous_inputs = vec![0.0; row.inputs.len()];
    let mut configuration = robot.start.clone();
    let mut text = String::new();
    let mut summary = ReplaySummary {
        rows: 0,
        measured_rows: 0,
        points,
        robot: robot.kind.into(),
        scheme: scheme_name,
        substeps,
        t_first: 0.0,
        t_last: 0.0,
        evaluations: 0,
        fault_rows: 0,
        out_of_view_rows: 0,
        first_out_of_view: None,
    };
    let mut previous_line = 0;
    while reader
        .read_record(&mut record)
        .map_err(|e| read_failed(&reader, &e, log_name, Some(&header)))?
    {
        let line = record_line(&reader, embedded_newlines(&record));
        row.read(&record, &layout).map_err(|p| log_error(line, p))?;
        // The filter's outcome of this row: no image fused yet.
        let (mut fault, mut flagged, mut nis) = (false, 0usize, None::<f64>);
        let refused = |e: vislink_core::CoreError| {
            let message = e.describe(&names);
            log_error(line, (None, LogProblem::Refused { error: e, message }))
        };
        if summary.rows == 0 {
            for i in 0..points {
                if !row.mask[3 * i] {
                    return Err(log_error(
                        line,
                        (Some(layout.point_column(i, 0)), LogProblem::NoStartFeature),
                    ));
                }
                if !row.mask[3 * i + 2] {
                    return Err(log_error(
                        line,
                        (Some(layout.point_column(i, 2)), LogProblem::NoStartDepth),
                    ));
                }
            }
            for (v, (_, index)) in row.configuration.iter().zip(&robot.configuration_columns) {
                configuration[*index] = *v;
            }
            match &mut engine {
                Engine::Plain(estimator) => estimator
                    .initialize(row.t, &row.values, &configuration)
                    .map_err(refused)?,
                Engine::Filter(ekf) => ekf
                    .initialize(row.t, &row.values, &configuration)
                    .map_err(|e| filter_failed(log_name, line, "start", e, &names))?,
            }
            summary.t_first = row.t;
        } else {
            if row.t <= summary.t_last {
                return Err(log_error(
                    line,
                    (
                        Some(layout.column(layout.time_column())),
                        LogProblem::TimeNotIncreasing {
                            t: row.t,
                            previous: summary.t_last,
                        },
                    ),
                ));
            }
            let failed = |source: vislink_core::CoreError| ReplayError::Estimator {
                file: log_name.into(),
                line,
                inputs_line: previous_line,
                t_start: summary.t_last,
                t_end: row.t,
                message: source.describe(&names),
                source: Box::new(source),
            };
            let dt = row.t - summary.t_last;
            match &mut engine {
                Engine::Plain(estimator) => {
                    estimator.predict(&previous_inputs, dt).map_err(failed)?;
                    if !robot.configuration_columns.is_empty() {
                        configuration.copy_from_slice(estimator.configuration());
                        for (v, (_, index)) in
                            row.configuration.iter().zip(&robot.configuration_columns)
                        {
                            configuration[*index] = *v;
                        }
                        estimator
                            .set_configuration(&configuration)
                            .map_err(refused)?;
                    }
                    if row.mask.contains(&true) {
                        estimator
                            .reanchor(&row.values, &row.mask)
                            .map_err(refused)?;
                    }
                }
                Engine::Filter(ekf) => {
                    // A depth is not in the filter's measurement model: refuse it rather
                    // than drop it.
                    if let Some(i) = (0..points).find(|&i| row.mask[3 * i + 2]) {
                        return Err(log_error(
                            line,
                            (
                                Some(layout.point_column(i, 2)),
                                LogProblem::DepthNotFused {
                                    scheme: summary.scheme.clone(),
                                },
                            ),
                        ));
                    }
                    ekf.predict(&previous_inputs, dt).map_err(|e| match e {
                        FilterError::Core(source) => failed(source),
                        other => filter_failed(log_name, line, "predict", other, &names),
                    })?;
                    if !robot.configuration_columns.is_empty() {
                        configuration.copy_from_slice(ekf.configuration());
                        for (v, (_, index)) in
                            row.configuration.iter().zip(&robot.configuration_columns)
                        {
                            configuration[*index] = *v;
                        }
                        ekf.set_configuration(&configuration).map_err(|e| {
                            filter_failed(log_name, line, "re-anchor the configuration", e, &names)
                        })?;
                    }
                    if row.mask.contains(&true) {
                        // Only X<i>, Y<i> are in the mask here (a later Z<i> was refused).
                        let report = ekf.update(&row.values, Some(&row.mask)).map_err(|e| {
                            filter_failed(log_name, line, "fuse the image", e, &names)
                        })?;
                        fault = report.fault;
                        flagged = report.flagged;
                        nis = (0..ekf.group_count())
                            .filter(|&g| {
                                ekf.group_components(g)
                                    .is_some_and(|c| c.iter().any(|&k| row.mask[k]))
                            })
                            // A statistic that is not a number overflowed: infinite.
                            .map(|g| match ekf.group_nis()[g] {
                                d if d.is_nan() => f64::INFINITY,
                                d => d,
                            })
                            .reduce(f64::max);
                    }
                }
            }
        }
        let measured = row.fully_measured();
        summary.rows += 1;
        summary.measured_rows += u64::from(measured);
        summary.t_last = row.t;
        previous_line = line;
        std::mem::swap(&mut previous_inputs, &mut row.inputs);

        write_number(&mut writer, &mut text, row.t).map_err(output_error)?;
        for &v in engine.state() {
            write_number(&mut writer, &mut text, v).map_err(output_error)?;
        }
        writer
            .write_field(if measured { "1" } else { "0" })
            .map_err(output_error)?;
        if let Engine::Filter(ekf) = &engine {
            for k in 0..3 * points {
                let sigma = ekf.std_dev(k).unwrap_or(f64::NAN);
                write_number(&mut writer, &mut text, sigma).map_err(output_error)?;
            }
            writer
                .write_field(if fault { "1" } else { "0" })
                .map_err(output_error)?;
            match nis {
                Some(v) => write_number(&mut writer, &mut text, v),
                None => writer.write_field(""),
            }
            .map_err(output_error)?;
            write_number(&mut writer, &mut text, flagged as f64).map_err(output_error)?;
            summary.fault_rows += u64::from(fault);
        }
        if let Some((width, height)) = image {
            let (u0, v0) = setup.camera.principal_point();
            let mut outside = 0u64;
            for (i, p) in engine.state().chunks_exact(3).enumerate() {
                let pixel = (p[0] + u0, p[1] + v0);
                let inside = (0.0..width).contains(&pixel.0) && (0.0..height).contains(&pixel.1);
                if !row.mask[3 * i] && !inside {
                    outside += 1;
                    summary.first_out_of_view.get_or_insert(OutOfView {
                        line,
                        t: row.t,
                        point: i + 1,
                        pixel,
                    });
                }
            }
            summary.out_of_view_rows += u64::from(outside > 0);
            write_number(&mut writer, &mut text, outside as f64).map_err(output_error)?;
        }
        writer
            .write_record(std::iter::empty::<&[u8]>())
            .map_err(output_error)?;
    }
    if summary.rows == 0 {
        return Err(log_error(header_line + 1, (None, LogProblem::NoRows)));
    }
    writer.flush().map_err(|e| ReplayError::Output {
        file: out_name.into(),
        message: e.to_string(),
    })?;
    summary.evaluations = match &engine {
        Engine::Plain(estimator) => estimator.evaluations(),
        Engine::Filter(ekf) => ekf.evaluations(),
    };
    Ok(summary)
}

/// The estimator of a replay: the plain one (Algorithm 4), or the filter.
enum Engine {
    Plain(Box<Estimator>),
    Filter(Box<Ekf>),
}

impl Engine {
    fn state(&self) -> &[f64] {
        match self {
            Engine::Plain(e) => e.state(),
            Engine::Filter(f) => f.state(),
        }
    }
}

/// A filter error at line `line` of the log: the core's as the plain path reports it
/// ([`LogProblem::Refused`]), the filter's own as [`ReplayError::Filter`].
fn filter_failed(
    log_name: &str,
    line: u64,
    stage: &'static str,
    e: FilterError,
    names: &dyn vislink_core::Feature,
) -> ReplayError {
    match e {
        FilterError::Core(error) => ReplayError::Log {
            file: log_name.into(),
            line,
            column: None,
            problem: Box::new(LogProblem::Refused {
                message: error.describe(names),
                error,
            }),
        },
        other => ReplayError::Filter {
            file: log_name.into(),
            line,
            stage,
            source: Box::new(other),
        },
    }
}
