//! Fuzzing the readers, in the test command (proptest-driven, fixed seed, bounded input
//! sizes; no cargo-fuzz, which needs a nightly compiler): the scenario TOML reader
//! (`Scenario::from_toml`), the replay setup reader (`ReplaySetup::from_toml_str`, its
//! `[noise]` table included) and the streaming replay (`replay::replay`) over an in-memory
//! LOG.csv, with the plain schemes and with the Kalman filter (`ekf`: its extra columns are
//! checked too).
//!
//! Inputs: random bytes (raw, and from the files' own alphabet), mutations of the bundled
//! valid files (bit flips, byte insertions and deletions, truncations, swapped, duplicated
//! and deleted lines — a duplicated line is a duplicated key or column —, numbers replaced
//! by huge, NaN, negative or malformed ones, emptied cells, very long lines) and structured
//! near-valid logs (rows built point by point, headers with a stray column).
//!
//! Properties: no panic; bounded work, counted, not timed (every input is at most
//! `MAX_INPUT` bytes; a reader's allocations and the bytes they ask for are bounded by the
//! input's size; a replay's evaluations of `φ` are bounded by its rows and sub-steps,
//! `period_evaluations`, for the rows it accepted, also when it then refused a row); every
//! error names its file (and, where the reader promises it, a line and column that exist in
//! the input), and an accepted replay writes well-formed CSV of finite numbers. Each target prints its number of cases (`-- --nocapture`); a deeper run:
//! `VISLINK_FUZZ_CASES=15000 cargo test --test integration fuzz -- --nocapture` (passes,
//! 120 000 cases in about a minute in debug). What the fuzzer found is kept, minimized, in
//! `tests/fuzz_regressions.rs`.

use crate::support::alloc_counter::measure_allocations;
use crate::support::{self, case, counted};
use proptest::prelude::*;
use proptest::sample::{Index, select};
use vislink_replay::{self as replay, LogProblem, ReplayError, ReplayOverrides, ReplaySetup};
use vislink_sim::SimError;
use vislink_sim::scenario::{BUNDLED, Scenario};

/// The bundled replay example (a Super-Scout, 6 points).
pub(crate) const SETUP: &str = include_str!("../scenarios/replay-example/setup.toml");
pub(crate) const LOG: &str = include_str!("../scenarios/replay-example/log.csv");

/// A free-camera setup and log (2 points), the other robot kind.
pub(crate) const CAMERA_SETUP: &str = "[robot]\nkind = \"camera\"\n\n[camera]\nf = 800.0\n\
    principal_point = [320.0, 240.0]\n\n[estimator]\nscheme = \"bdf4\"\nsubsteps = 1\n";
pub(crate) const CAMERA_LOG: &str = "t,vx,vy,vz,wx,wy,wz,X1,Y1,Z1,X2,Y2,Z2\n\
    0,0.1,0,0.5,0,0.1,0,10,-20,2,-40,30,3\n\
    0.25,0.1,0,0.5,0,0.1,0,,,,,,\n\
    0.5,0,0.2,0.4,0.1,0,0,,,,-35,28,\n\
    0.75,0,0.2,0.4,0.1,0,0,,,,,,2.6\n\
    1,0,0,0,0,0,0,,,,,,\n";

/// A free-camera setup with the Kalman filter and every replay key of `[noise]`, and a log
/// it accepts (no depth after the first row: the filter fuses none).
pub(crate) const NOISY_CAMERA_SETUP: &str = "[robot]\nkind = \"camera\"\n\n[camera]\nf = 800.0\n\n\
    [estimator]\nscheme = \"ekf:rk4\"\nsubsteps = 2\n\n[noise]\nfeatures_px = 1.0\n\
    inputs_rel = 0.05\ndepth_rel = 0.3\nfalse_alarm = 1e-6\n";
pub(crate) const NOISY_CAMERA_LOG: &str = "t,vx,vy,vz,wx,wy,wz,X1,Y1,Z1,X2,Y2,Z2\n\
    0,0.1,0,0.5,0,0.1,0,10,-20,2,-40,30,3\n\
    0.25,0.1,0,0.5,0,0.1,0,,,,,,\n\
    0.5,0,0.2,0.4,0.1,0,0,,,,-35,28,\n\
    0.75,0,0.2,0.4,0.1,0,0,20,-30,,-30,25,\n\
    1,0,0,0,0,0,0,,,,,,\n";

/// No input is longer than this (the mutations add at most 4 lines of 20 000 bytes to files
/// of a few kB; random inputs have 512 bytes at most).
const MAX_INPUT: usize = 100_000;

/// The most allocations a reader may make on an input of `len` bytes, and the most bytes
/// they may ask for: in proportion to the input, whatever the numbers written in it (a
/// point column `X99999999999999` once sized a buffer by its index). Measured on the
/// targets: about 2 allocations per byte of a TOML file and up to ~540 bytes asked for per
/// byte (a file of `=` signs: the `toml` parser recovers from an error at every byte, and the
/// tree with its spans is parsed again to place the first error at its key: 12,407
/// allocations and 2.4 MB on 4,382 bytes); the bounds leave about twice that.
fn allocation_bounds(len: usize) -> (u64, u64) {
    (1_000 + 4 * len as u64, (1 << 20) + 1024 * len as u64)
}

/// The most evaluations of `φ` one log row (a control period of `substeps` sub-steps) may
/// cost with `scheme` (the filter `ekf:<scheme>` costs its scheme's; `ekf` predicts with
/// RK4), from the schemes' documented costs: Euler 1 per sub-step; RK4 4; ABM4 at most 4
/// (its RK4 starter steps, then 2); held-twist and exact none; BDF4 at most 20 Newton
/// iterations per sub-step plus, for each of its (at most 3) RK4 starter sub-steps after a
/// restart, at most 4096 RK4 steps (a stiffer period is refused with
/// `CoreError::TooStiff`); plus 4 for a restart. A reader that sub-steps in proportion to a
/// number written in the input (a huge `dt`, a stiff point re-anchored 4e9 px off-centre:
/// BDF4's starter once took 2^16 RK4 steps per sub-step, ~4 s per row in debug) exceeds it.
pub(crate) fn period_evaluations(scheme: &str, substeps: u64) -> u64 {
    let scheme = match scheme.strip_prefix("ekf") {
        Some("") => "rk4",
        Some(rest) => rest.strip_prefix(':').unwrap_or(rest),
        None => scheme,
    };
    let per_substep = match scheme {
        "euler" => 1,
        "rk4" | "abm4" | "abm4-cont" => 4,
        "held-twist" | "exact" => 0,
        "bdf4" | "bdf4-cont" => 20,
        other => panic!("no evaluation bound for the scheme `{other}`"),
    };
    let starter = match scheme {
        "bdf4" | "bdf4-cont" => substeps.min(3) * 4 * 4096,
        _ => 0,
    };
    per_substep * substeps + starter + 4
}

/// Asserts that `input` is within [`MAX_INPUT`] and that reading it allocated within
/// [`allocation_bounds`].
fn check_work(
    what: &str,
    input: &[u8],
    allocated: crate::support::alloc_counter::Allocated,
) -> Result<(), TestCaseError> {
    prop_assert!(
        input.len() <= MAX_INPUT,
        "{}: {} bytes of input",
        what,
        input.len()
    );
    let (count, bytes) = allocation_bounds(input.len());
    prop_assert!(
        allocated.count <= count && allocated.bytes <= bytes,
        "{}: {:?} on {} bytes of input (bounds {} allocations, {} bytes)",
        what,
        allocated,
        input.len(),
        count,
        bytes
    );
    Ok(())
}

/// What replaces a number or a cell: huge, tiny, non-finite, negative, malformed, empty.
const HOSTILE: [&str; 28] = [
    "nan",
    "NaN",
    "inf",
    "-inf",
    "+inf",
    "1e308",
    "-1e308",
    "1e309",
    "1e-320",
    "0",
    "-0",
    "-1",
    "-0.5",
    "99999999999999999999",
    "9223372036854775807",
    "-9223372036854775808",
    "4294967296",
    "",
    " ",
    "0x10",
    "1_000",
    "\"1\"",
    "1.0.0",
    "e5",
    "-",
    "[]",
    "[1e308, nan]",
    "true",
];

/// One edit of a file's bytes.
#[derive(Debug, Clone)]
enum Mutation {
    FlipBit(Index, u8),
    Insert(Index, u8),
    Delete(Index, usize),
    Truncate(Index),
    SwapLines(Index, Index),
    DuplicateLine(Index),
    DeleteLine(Index),
    /// Replaces a number-like token (`[0-9.eE+-]` with a digit).
    Number(Index, &'static str),
    /// Replaces a cell (text between `,` / newlines).
    Cell(Index, &'static str),
    /// Inserts a line of that many copies of a byte.
    LongLine(Index, usize, u8),
    /// Inserts a piece of text: multi-byte characters, controls, TOML and CSV syntax.
    Text(Index, &'static str),
}

/// What [`Mutation::Text`] inserts.
const TEXT: [&str; 16] = [
    "é", "€", "😀", "\u{feff}", "\0", "\r", "\t", "\r\n", "[[", "]]", "[", "=", "\"", "'''",
    "\"\"\"", ".",
];

fn mutation() -> impl Strategy<Value = Mutation> {
    let index = any::<Index>;
    prop_oneof![
        1 => (index(), 0..8u8).prop_map(|(i, b)| Mutation::FlipBit(i, b)),
        1 => (index(), any::<u8>()).prop_map(|(i, b)| Mutation::Insert(i, b)),
        1 => (index(), 1..16usize).prop_map(|(i, n)| Mutation::Delete(i, n)),
        1 => index().prop_map(Mutation::Truncate),
        1 => (index(), index()).prop_map(|(a, b)| Mutation::SwapLines(a, b)),
        1 => index().prop_map(Mutation::DuplicateLine),
        1 => index().prop_map(Mutation::DeleteLine),
        3 => (index(), select(&HOSTILE[..])).prop_map(|(i, s)| Mutation::Number(i, s)),
        2 => (index(), select(&HOSTILE[..])).prop_map(|(i, s)| Mutation::Cell(i, s)),
        1 => (index(), 1..20_000usize, select(&b"a1,=[\"# 9"[..]))
            .prop_map(|(i, n, b)| Mutation::LongLine(i, n, b)),
        2 => (index(), select(&TEXT[..])).prop_map(|(i, t)| Mutation::Text(i, t)),
    ]
}

/// Byte ranges of the maximal runs of bytes where `inside` holds (and `keep` accepts).
fn runs(
    bytes: &[u8],
    inside: impl Fn(u8) -> bool,
    keep: impl Fn(&[u8]) -> bool,
) -> Vec<(usize, usize)> {
    let mut out = Vec::new();
    let mut start = None;
    for (i, &b) in bytes.iter().chain(std::iter::once(&b'\n')).enumerate() {
        match (inside(b) && i < bytes.len(), start) {
            (true, None) => start = Some(i),
            (false, Some(s)) => {
                if keep(&bytes[s..i]) {
                    out.push((s, i));
                }
                start = None;
            }
            _ => {}
        }
    }
    out
}

/// Line ranges (without their newline).
fn lines(bytes: &[u8]) -> Vec<(usize, usize)> {
    let mut out = Vec::new();
    let mut start = 0;
    for (i, &b) in bytes.iter().enumerate() {
        if b == b'\n' {
            out.push((start, i));
            start = i + 1;
        }
    }
    out.push((start, bytes.len()));
    out
}

fn apply(bytes: &mut Vec<u8>, m: &Mutation) {
    let len = bytes.len();
    let at = |i: &Index, n: usize| if n == 0 { 0 } else { i.index(n) };
    let splice = |bytes: &mut Vec<u8>, (s, e): (usize, usize), with: &[u8]| {
        bytes.splice(s..e, with.iter().copied());
    };
    match m {
        Mutation::FlipBit(i, bit) if len > 0 => bytes[at(i, len)] ^= 1 << bit,
        Mutation::Insert(i, b) => bytes.insert(at(i, len + 1), *b),
        Mutation::Delete(i, n) if len > 0 => {
            let s = at(i, len);
            bytes.drain(s..(s + n).min(len));
        }
        Mutation::Truncate(i) => bytes.truncate(at(i, len + 1)),
        Mutation::SwapLines(a, b) => {
            let l = lines(bytes);
            let (a, b) = (l[at(a, l.len())], l[at(b, l.len())]);
            let (first, second) = if a.0 <= b.0 { (a, b) } else { (b, a) };
            if first.1 <= second.0 {
                let (x, y) = (
                    bytes[first.0..first.1].to_vec(),
                    bytes[second.0..second.1].to_vec(),
                );
                splice(bytes, second, &x);
                splice(bytes, first, &y);
            }
        }
        Mutation::DuplicateLine(i) => {
            let l = lines(bytes);
            let (s, e) = l[at(i, l.len())];
            let mut line = bytes[s..e].to_vec();
            line.push(b'\n');
            splice(bytes, (s, s), &line);
        }
        Mutation::DeleteLine(i) => {
            let l = lines(bytes);
            let (s, e) = l[at(i, l.len())];
            bytes.drain(s..(e + 1).min(len));
        }
        Mutation::Number(i, with) => {
            let numbers = runs(
                bytes,
                |b| b.is_ascii_digit() || b".eE+-".contains(&b),
                |r| r.iter().any(u8::is_ascii_digit),
            );
            if !numbers.is_empty() {
                splice(bytes, numbers[at(i, numbers.len())], with.as_bytes());
            }
        }
        Mutation::Cell(i, with) => {
            let cells = runs(bytes, |b| b != b',' && b != b'\n', |_| true);
            if !cells.is_empty() {
                splice(bytes, cells[at(i, cells.len())], with.as_bytes());
            }
        }
        Mutation::LongLine(i, n, b) => {
            let l = lines(bytes);
            let (s, _) = l[at(i, l.len())];
            let mut line = vec![*b; *n];
            line.push(b'\n');
            splice(bytes, (s, s), &line);
        }
        Mutation::Text(i, text) => {
            let at = at(i, len + 1);
            splice(bytes, (at, at), text.as_bytes());
        }
        _ => {}
    }
}

/// `base` edited by 1 to 4 mutations.
fn mutated(base: &'static [&'static str]) -> impl Strategy<Value = Vec<u8>> {
    (select(base), proptest::collection::vec(mutation(), 1..5)).prop_map(|(text, edits)| {
        let mut bytes = text.as_bytes().to_vec();
        for m in &edits {
            apply(&mut bytes, m);
        }
        bytes
    })
}

/// Random bytes: raw, or drawn from the alphabet of TOML and CSV files.
fn random_bytes() -> impl Strategy<Value = Vec<u8>> {
    prop_oneof![
        proptest::collection::vec(any::<u8>(), 0..512),
        proptest::collection::vec(
            select(&b"[]=\"\n ,.0123456789eE-+#_abcdfiklnoprstuvwxyXYZ"[..]),
            0..512
        ),
    ]
}

/// The 1-based line `line` of `text` exists and `column` (1-based, characters) is at most
/// one past its end.
fn position_exists(text: &str, line: usize, column: usize) -> bool {
    let Some(l) = text.split('\n').nth(line.wrapping_sub(1)) else {
        return false;
    };
    column >= 1 && column <= l.chars().count() + 1
}

/// The scenario reader on `text`: an accepted scenario is sane; a refused one names the
/// file, and its line and column exist.
fn check_scenario(text: &str) -> Result<(), TestCaseError> {
    let (allocated, result) = measure_allocations(|| Scenario::from_toml(text, "fuzz.toml"));
    check_work("scenario reader", text.as_bytes(), allocated)?;
    match result {
        Ok(s) => {
            prop_assert!(s.period.is_finite() && s.period > 0.0 && s.steps >= 1);
            prop_assert!(s.world.landmarks.len() >= 2);
            prop_assert!(
                s.world
                    .landmarks
                    .iter()
                    .all(|p| p.coords.iter().all(|c| c.is_finite()))
            );
        }
        Err(e) => {
            let message = e.to_string();
            prop_assert!(message.starts_with("fuzz.toml"), "{}", message);
            match e {
                SimError::Scenario {
                    file,
                    line,
                    column,
                    message: what,
                    ..
                } => {
                    prop_assert_eq!(file, "fuzz.toml");
                    prop_assert!(!what.trim().is_empty(), "empty message: {}", message);
                    if let Some(line) = line {
                        prop_assert!(
                            position_exists(text, line, column.unwrap_or(1)),
                            "no such position: {}",
                            message
                        );
                    }
                }
                other => prop_assert!(false, "not a scenario error: {:?}", other),
            }
        }
    }
    Ok(())
}

/// The setup reader on `text`: a refused setup names the file, a key, and a line and
/// column that exist; an accepted one is replayed over a log of its robot kind.
fn check_setup(text: &str) -> Result<(), TestCaseError> {
    let (allocated, result) =
        measure_allocations(|| ReplaySetup::from_toml_str(text, "setup.toml"));
    check_work("setup reader", text.as_bytes(), allocated)?;
    match result {
        Ok(setup) => {
            let log = match setup.robot_kind.as_str() {
                "superscout" => LOG,
                "camera" if is_filter(&setup) => NOISY_CAMERA_LOG,
                "camera" => CAMERA_LOG,
                _ => return Ok(()),
            };
            check_replay(&setup, log.as_bytes())?;
        }
        Err(e) => {
            let message = e.to_string();
            match e {
                ReplayError::Setup {
                    file,
                    line,
                    column,
                    key,
                    message: what,
                } => {
                    prop_assert_eq!(file, "setup.toml");
                    prop_assert!(!key.is_empty() && !what.trim().is_empty(), "{}", message);
                    prop_assert!(
                        position_exists(text, line, column),
                        "no such position: {}",
                        message
                    );
                }
                other => prop_assert!(false, "not a setup error: {:?}", other),
            }
        }
    }
    Ok(())
}

/// Whether the setup names a filter scheme (`ekf`, `ekf:<scheme>`).
fn is_filter(setup: &ReplaySetup) -> bool {
    setup
        .scheme
        .as_deref()
        .is_some_and(|s| vislink::registry::noise::predictor(s).is_some())
}

/// The streaming replay of `log` with `setup`: an accepted log gives one well-formed CSV
/// row of finite numbers per log row; a refused one names the file, a line that exists
/// and, for a cell, a column that exists.
fn check_replay(setup: &ReplaySetup, log: &[u8]) -> Result<(), TestCaseError> {
    let mut out = Vec::new();
    let (allocated, result) = measure_allocations(|| {
        replay::replay(
            setup,
            &ReplayOverrides::default(),
            log,
            "log.csv",
            &mut out,
            "est.csv",
        )
    });
    check_work("replay", log, allocated)?;
    // Lines end at `\n`, `\r\n` or a lone `\r` (the reader counts all three).
    let lone_cr = log
        .windows(2)
        .filter(|w| w[0] == b'\r' && w[1] != b'\n')
        .count()
        + usize::from(log.last() == Some(&b'\r'));
    let log_lines = (log.split(|&b| b == b'\n').count() + lone_cr) as u64;
    let max_cells = log
        .split(|&b| b == b'\n')
        .map(|l| l.split(|&b| b == b',').count())
        .max()
        .unwrap_or(1);
    match result {
        Ok(summary) => {
            check_evaluations(&summary, log)?;
            let text = String::from_utf8(out).map_err(|e| TestCaseError::fail(e.to_string()))?;
            let mut rows = text.lines();
            let header: Vec<&str> = rows.next().unwrap_or("").split(',').collect();
            let n = summary.points;
            // The filter adds 3n sigmas, fault, nis and flagged.
            let filter = is_filter(setup);
            // With an image size, the count of points reconstructed outside it follows; the
            // points' own `measured<i>` come last.
            let image = setup.camera.image_size().is_some();
            let width = if filter { 6 * n + 5 } else { 3 * n + 2 } + usize::from(image) + n;
            prop_assert_eq!(header.len(), width);
            if image {
                prop_assert_eq!(header[width - 1 - n], "out_of_view");
            }
            let each: Vec<String> = (1..=n).map(|i| format!("measured{i}")).collect();
            prop_assert_eq!(&header[width - n..], &each[..]);
            prop_assert_eq!(header[0], "t");
            prop_assert_eq!(header[3 * n + 1], "measured");
            if filter {
                prop_assert_eq!(
                    &header[6 * n + 2..6 * n + 5],
                    &["fault", "nis", "flagged"][..]
                );
            }
            let number = |cell: &str| -> Result<f64, TestCaseError> {
                let v: f64 = cell
                    .parse()
                    .map_err(|_| TestCaseError::fail(format!("cell {cell:?}")))?;
                prop_assert!(v.is_finite(), "cell {:?}", cell);
                Ok(v)
            };
            let mut count = 0;
            for row in rows {
                let cells: Vec<&str> = row.split(',').collect();
                prop_assert_eq!(cells.len(), width, "row {:?}", row);
                for cell in &cells[..3 * n + 1] {
                    number(cell)?;
                }
                prop_assert!(matches!(cells[3 * n + 1], "0" | "1"));
                if image {
                    let outside: usize = cells[width - 1]
                        .parse()
                        .map_err(|_| TestCaseError::fail(format!("out_of_view {row:?}")))?;
                    prop_assert!(outside <= n, "row {:?}", row);
                }
                if filter {
                    for cell in &cells[3 * n + 2..6 * n + 2] {
                        prop_assert!(number(cell)? >= 0.0, "sigma {:?}", cell);
                    }
                    let fault = cells[6 * n + 2];
                    prop_assert!(matches!(fault, "0" | "1"));
                    // The statistic: empty, non-negative, `inf` if it overflowed.
                    let nis = cells[6 * n + 3];
                    prop_assert!(
                        nis.is_empty() || nis == "inf" || number(nis)? >= 0.0,
                        "nis {:?}",
                        nis
                    );
                    let flagged: usize = cells[6 * n + 4]
                        .parse()
                        .map_err(|_| TestCaseError::fail(format!("flagged in {row:?}")))?;
                    prop_assert!(flagged <= n && (flagged > 0) == (fault == "1"), "{:?}", row);
                }
                count += 1;
            }
            prop_assert_eq!(count, summary.rows);
        }
        Err(e) => {
            let message = e.to_string();
            prop_assert!(
                message.contains("log.csv") || message.contains(&setup.file),
                "{}",
                message
            );
            match e {
                ReplayError::Log {
                    file,
                    line,
                    column,
                    problem,
                } => {
                    prop_assert_eq!(file, "log.csv");
                    prop_assert!(!problem.to_string().trim().is_empty(), "{}", message);
                    prop_assert!(line >= 1 && line <= log_lines + 1, "{}", message);
                    // A problem in one cell or header name names its column.
                    let in_a_cell = matches!(
                        *problem,
                        LogProblem::EmptyCell
                            | LogProblem::NotANumber(_)
                            | LogProblem::NonFinite(_)
                            | LogProblem::HalfMeasured { .. }
                            | LogProblem::DuplicateColumn { .. }
                            | LogProblem::UnknownColumn { .. }
                            | LogProblem::WrongRobotKind { .. }
                            | LogProblem::TimeNotIncreasing { .. }
                            | LogProblem::DepthNotFused { .. }
                    );
                    prop_assert!(!in_a_cell || column.is_some(), "no column: {}", message);
                    // The line reported holds the cell that is not a number, or opens the
                    // quoted cell (unquoted, trimmed of its newlines) that holds it.
                    if let LogProblem::NotANumber(cell) = &*problem
                        && !cell.contains(['\n', '"'])
                    {
                        // Lines as the reader counts them (`\r\n`, a lone `\r`, `\n`).
                        let text = String::from_utf8_lossy(log)
                            .replace("\r\n", "\n")
                            .replace('\r', "\n");
                        let held = text.split('\n').nth(line as usize - 1);
                        let rest = text
                            .split_inclusive('\n')
                            .skip(line as usize - 1)
                            .collect::<String>()
                            .replace('"', "");
                        prop_assert!(
                            held.is_some_and(|l| l.contains(cell.as_str())
                                || (l.contains('"') && rest.contains(cell.as_str()))),
                            "line {} is {:?}: {}",
                            line,
                            held,
                            message
                        );
                    }
                    if let Some(c) = column {
                        prop_assert!(c.index >= 1 && c.index <= max_cells, "{}", message);
                        // It is the header's name of that column (for an unquoted header).
                        let header = log
                            .split(|&b| b == b'\n')
                            .find(|l| !l.is_empty())
                            .unwrap_or_default();
                        if !header.contains(&b'"')
                            && !header.contains(&b'\r')
                            && let Ok(header) = std::str::from_utf8(header)
                            // (The CSV reader drops the file's byte-order mark.)
                            && let header = header.strip_prefix('\u{feff}').unwrap_or(header)
                            && let Some(name) = header.split(',').nth(c.index - 1)
                        {
                            prop_assert_eq!(name.trim(), c.name.as_str(), "{}", message);
                        }
                    }
                }
                ReplayError::Estimator {
                    line, inputs_line, ..
                } => {
                    prop_assert!(inputs_line < line && line <= log_lines, "{}", message);
                    // The rows before the refused one: accepted on their own, with their
                    // work within bounds (the refused period itself costs one period's
                    // bound at most).
                    let prefix = &log[..line_start(log, line)];
                    let mut sink = Vec::new();
                    let accepted = replay::replay(
                        setup,
                        &ReplayOverrides::default(),
                        prefix,
                        "log.csv",
                        &mut sink,
                        "est.csv",
                    );
                    match accepted {
                        Ok(summary) => check_evaluations(&summary, prefix)?,
                        Err(e) => prop_assert!(
                            false,
                            "the rows before line {} are refused on their own: {}",
                            line,
                            e
                        ),
                    }
                }
                ReplayError::Filter { line, .. } => {
                    prop_assert!(line >= 1 && line <= log_lines, "{}", message);
                }
                ReplayError::Scheme { .. } | ReplayError::Setup { .. } => {}
                other => prop_assert!(false, "unexpected error: {:?}", other),
            }
        }
    }
    Ok(())
}

/// Asserts that an accepted replay evaluated `φ` at most [`period_evaluations`] times per
/// row.
fn check_evaluations(summary: &replay::ReplaySummary, log: &[u8]) -> Result<(), TestCaseError> {
    let bound = summary.rows * period_evaluations(&summary.scheme, summary.substeps as u64);
    prop_assert!(
        summary.evaluations <= bound,
        "{} evaluations of phi for {} rows of {} x {} sub-steps (bound {}) on {:?}",
        summary.evaluations,
        summary.rows,
        summary.scheme,
        summary.substeps,
        bound,
        String::from_utf8_lossy(log)
    );
    Ok(())
}

/// The byte offset where the 1-based line `line` of `log` starts, lines ending at `\n`,
/// `\r\n` or a lone `\r` as the reader counts them (the end of `log` if it has fewer
/// lines).
fn line_start(log: &[u8], line: u64) -> usize {
    let mut current = 1;
    let mut i = 0;
    while current < line && i < log.len() {
        match log[i] {
            b'\n' => current += 1,
            b'\r' if log.get(i + 1) != Some(&b'\n') => current += 1,
            _ => {}
        }
        i += 1;
    }
    i
}

/// The bundled scenarios' texts.
fn scenarios() -> &'static [&'static str] {
    static TEXTS: std::sync::OnceLock<Vec<&'static str>> = std::sync::OnceLock::new();
    TEXTS.get_or_init(|| BUNDLED.iter().map(|(_, t)| *t).collect())
}

fn superscout_setup() -> ReplaySetup {
    ReplaySetup::from_toml_str(SETUP, "setup.toml").unwrap()
}

fn camera_setup() -> ReplaySetup {
    ReplaySetup::from_toml_str(CAMERA_SETUP, "setup.toml").unwrap()
}

fn noisy_camera_setup() -> ReplaySetup {
    ReplaySetup::from_toml_str(NOISY_CAMERA_SETUP, "setup.toml").unwrap()
}

/// A cell of a near-valid row: mostly a number in `valid`, sometimes empty or hostile.
fn cell(valid: std::ops::Range<f64>, weight: u32) -> impl Strategy<Value = String> {
    prop_oneof![
        weight => valid.prop_map(|v| v.to_string()),
        1 => Just(String::new()),
        1 => select(&HOSTILE[..]).prop_map(String::from),
    ]
}

/// What a row shows of one point: all of it, the image only, the depth only, nothing, or a
/// half-measured or hostile cell.
fn point_cells(first_row: bool) -> impl Strategy<Value = Vec<String>> {
    let valid = (-300.0..300.0f64, -220.0..220.0f64, 0.5..10.0f64)
        .prop_map(|(x, y, z)| vec![x.to_string(), y.to_string(), z.to_string()]);
    let w = if first_row { 40 } else { 3 };
    prop_oneof![
        w => valid.clone(),
        3 => valid.clone().prop_map(|mut c| { c[2].clear(); c }),
        1 => valid.clone().prop_map(|mut c| { c[0].clear(); c[1].clear(); c }),
        3 => Just(vec![String::new(); 3]),
        1 => (valid, 0..3usize, select(&HOSTILE[..])).prop_map(|(mut c, i, h)| { c[i] = h.into(); c }),
    ]
}

/// A near-valid Super-Scout log of 1 to 12 rows: `t` mostly increasing, inputs and pan in
/// range, points shown or not; sometimes a stray header column (a huge point index, a
/// leading zero, another robot's column, a duplicate), a short or long row.
fn near_valid_log() -> impl Strategy<Value = Vec<u8>> {
    const STRAY: [&str; 10] = [
        "X99999999999999",
        "Z18446744073709551617",
        "Y7",
        "X0",
        "X01",
        "x1",
        "pan",
        "vx",
        "",
        " t ",
    ];
    let row = |first: bool| {
        (
            prop_oneof![8 => 0.001..1.0f64, 1 => Just(0.0), 1 => -1.0..0.0f64, 1 => Just(1e300)],
            proptest::collection::vec(cell(-1.0..1.0, 20), 4),
            proptest::collection::vec(point_cells(first), 6),
            prop_oneof![20 => Just(0i8), 1 => Just(-1), 1 => Just(1)],
        )
    };
    (
        proptest::option::weighted(0.15, (select(&STRAY[..]), any::<Index>())),
        row(true),
        proptest::collection::vec(row(false), 0..12),
    )
        .prop_map(|(stray, first, rest)| {
            let mut header: Vec<String> = LOG
                .lines()
                .next()
                .unwrap()
                .split(',')
                .map(String::from)
                .collect();
            let extra = stray.map(|(name, at)| {
                let j = at.index(header.len() + 1);
                header.insert(j, name.to_string());
                j
            });
            let mut text = header.join(",");
            text.push('\n');
            let mut t = 0.0;
            for (r, (dt, inputs, points, ragged)) in std::iter::once(first).chain(rest).enumerate()
            {
                if r > 0 {
                    t += dt;
                }
                let mut cells = vec![t.to_string()];
                cells.extend(inputs);
                cells.extend(points.into_iter().flatten());
                if let Some(j) = extra {
                    cells.insert(j, "0.5".into());
                }
                match ragged {
                    -1 => {
                        cells.pop();
                    }
                    1 => cells.push("1".into()),
                    _ => {}
                }
                text.push_str(&cells.join(","));
                text.push('\n');
            }
            text.into_bytes()
        })
}

proptest! {
    #![proptest_config(support::config(cases(3000)))]

    fn scenario_random_bytes_cases(bytes in random_bytes()) {
        case();
        check_scenario(&String::from_utf8_lossy(&bytes))?;
    }

    fn scenario_mutations_cases(bytes in mutated(scenarios())) {
        case();
        check_scenario(&String::from_utf8_lossy(&bytes))?;
    }

    fn setup_mutations_cases(bytes in mutated(&[SETUP, CAMERA_SETUP, NOISY_CAMERA_SETUP])) {
        case();
        check_setup(&String::from_utf8_lossy(&bytes))?;
    }

    fn setup_random_bytes_cases(bytes in random_bytes()) {
        case();
        check_setup(&String::from_utf8_lossy(&bytes))?;
    }

    fn log_mutations_cases(bytes in mutated(&[LOG]), camera in any::<bool>()) {
        case();
        // The camera setup reads the Super-Scout log as a log of another kind.
        let setup = if camera { camera_setup() } else { superscout_setup() };
        check_replay(&setup, &bytes)?;
    }

    fn log_random_bytes_cases(bytes in random_bytes()) {
        case();
        check_replay(&superscout_setup(), &bytes)?;
    }

    fn near_valid_log_cases(bytes in near_valid_log()) {
        case();
        check_replay(&superscout_setup(), &bytes)?;
    }
}

proptest! {
    // The camera setup's BDF4 is the costliest scheme on hostile rows (see
    // `period_evaluations`).
    #![proptest_config(support::config(cases(1500)))]

    fn camera_log_mutations_cases(bytes in mutated(&[CAMERA_LOG])) {
        case();
        check_replay(&camera_setup(), &bytes)?;
    }

    fn noisy_log_mutations_cases(bytes in mutated(&[NOISY_CAMERA_LOG])) {
        case();
        check_replay(&noisy_camera_setup(), &bytes)?;
    }
}

/// Cases per target: fewer in debug builds (the whole module stays near 10 s there);
/// `VISLINK_FUZZ_CASES=N` runs `N` per target instead (a deeper run, e.g. with `--release`).
fn cases(release: u32) -> u32 {
    match std::env::var("VISLINK_FUZZ_CASES")
        .ok()
        .and_then(|n| n.parse().ok())
    {
        Some(n) => n,
        None if cfg!(debug_assertions) => release / 3,
        None => release,
    }
}

#[test]
fn scenario_reader_survives_random_bytes() {
    counted("fuzz scenario (random bytes)", scenario_random_bytes_cases);
}

#[test]
fn scenario_reader_survives_mutated_scenarios() {
    counted(
        "fuzz scenario (mutated bundled files)",
        scenario_mutations_cases,
    );
}

#[test]
fn setup_reader_survives_mutated_setups() {
    counted("fuzz replay setup (mutated files)", setup_mutations_cases);
}

#[test]
fn setup_reader_survives_random_bytes() {
    counted("fuzz replay setup (random bytes)", setup_random_bytes_cases);
}

#[test]
fn replay_survives_mutated_logs() {
    counted("fuzz replay log (mutated example log)", log_mutations_cases);
}

#[test]
fn replay_survives_mutated_camera_logs() {
    counted(
        "fuzz replay log (mutated camera log)",
        camera_log_mutations_cases,
    );
}

#[test]
fn replay_with_the_filter_survives_mutated_logs() {
    counted(
        "fuzz replay log (mutated log, ekf)",
        noisy_log_mutations_cases,
    );
}

#[test]
fn replay_survives_random_bytes() {
    counted("fuzz replay log (random bytes)", log_random_bytes_cases);
}

#[test]
fn replay_survives_near_valid_logs() {
    counted("fuzz replay log (near-valid rows)", near_valid_log_cases);
}

/// The fuzzer's inputs are what they claim: the unmutated files are accepted, and the
/// mutations change them.
#[test]
fn the_fuzzer_starts_from_valid_files() {
    for text in scenarios() {
        check_scenario(text).unwrap();
        assert!(Scenario::from_toml(text, "fuzz.toml").is_ok());
    }
    let mut out = Vec::new();
    for (setup, log) in [
        (superscout_setup(), LOG),
        (camera_setup(), CAMERA_LOG),
        (noisy_camera_setup(), NOISY_CAMERA_LOG),
    ] {
        let summary = replay::replay(
            &setup,
            &ReplayOverrides::default(),
            log.as_bytes(),
            "log.csv",
            &mut out,
            "est.csv",
        )
        .unwrap();
        assert_eq!(summary.rows as usize, log.lines().count() - 1);
    }
    let numbers = runs(
        LOG.as_bytes(),
        |b| b.is_ascii_digit() || b".eE+-".contains(&b),
        |r| r.iter().any(u8::is_ascii_digit),
    );
    assert_eq!(
        &LOG[numbers[0].0..numbers[0].1],
        "1",
        "the first number is in `X1`"
    );
    assert!(numbers.len() > 100, "{} numbers", numbers.len());
}
