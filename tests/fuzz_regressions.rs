//! Inputs the fuzzer (`tests/fuzz.rs`) found that crashed, hung or misreported, minimized,
//! each named after what it guards.

use vislink_replay::{self as replay, LogProblem, ReplayError, ReplayOverrides, ReplaySetup};

const SETUP: &str = "[robot]\nkind = \"camera\"\n[camera]\nf = 800.0\n[estimator]\nscheme = \"rk4\"\nsubsteps = 4\n";

fn replay_log(
    setup: &ReplaySetup,
    log: &str,
    overrides: &ReplayOverrides,
) -> Result<String, ReplayError> {
    let mut out = Vec::new();
    replay::replay(
        setup,
        overrides,
        log.as_bytes(),
        "log.csv",
        &mut out,
        "est.csv",
    )?;
    Ok(String::from_utf8(out).unwrap())
}

/// A point column with a huge index (`X99999999999999`) used to size a buffer by the index
/// and abort the process (a 2.4 PB allocation); it is now the first missing point column.
#[test]
fn a_huge_point_index_in_the_header_is_a_missing_column() {
    let setup = ReplaySetup::from_toml_str(SETUP, "setup.toml").unwrap();
    // The points are counted from the columns there are (no buffer per point index): the
    // huge index is a column the log's points do not have.
    let log = "t,vx,vy,vz,wx,wy,wz,X1,Y1,Z1,X99999999999999\n0,0,0,0,0,0,0,1,1,1,1\n";
    let e = replay_log(&setup, log, &ReplayOverrides::default()).unwrap_err();
    match &e {
        ReplayError::Log {
            file,
            line: 1,
            column: Some(c),
            problem,
        } => {
            assert_eq!((file.as_str(), c.index), ("log.csv", 11));
            assert!(matches!(**problem, LogProblem::UnknownColumn { .. }), "{e}");
        }
        other => panic!("{other}"),
    }
    // The same within the usual range still names the first gap.
    let log = "t,vx,vy,vz,wx,wy,wz,X1,Y1,Z1,X3,Y3,Z3\n0,0,0,0,0,0,0,1,1,1,1,1,1\n";
    let e = replay_log(&setup, log, &ReplayOverrides::default()).unwrap_err();
    assert_eq!(e.to_string(), "log.csv: line 1: missing column `X2`");
}

/// A huge `substeps` (accepted as a `usize`) made every log row take ~4e9 sub-steps: the
/// replay never finished. The setup and `--substeps` now stop at 10000, like a scenario.
#[test]
fn a_huge_substep_count_is_refused_not_run() {
    let text = SETUP.replace("substeps = 4", "substeps = 4294967296");
    let e = ReplaySetup::from_toml_str(&text, "setup.toml").unwrap_err();
    assert_eq!(
        e.to_string(),
        "setup.toml:7:12: key `estimator.substeps`: 4294967296 is out of range: the number of sub-steps must be in 1..=10000"
    );
    let text = SETUP.replace("substeps = 4", "substeps = 10000");
    assert_eq!(
        ReplaySetup::from_toml_str(&text, "setup.toml")
            .unwrap()
            .substeps,
        10_000
    );
    let setup = ReplaySetup::from_toml_str(SETUP, "setup.toml").unwrap();
    let overrides = ReplayOverrides {
        scheme: None,
        substeps: Some(10_001),
        ..Default::default()
    };
    let e = replay_log(
        &setup,
        "t,vx,vy,vz,wx,wy,wz,X1,Y1,Z1\n0,0,0,0,0,0,0,1,1,1\n",
        &overrides,
    )
    .unwrap_err();
    assert_eq!(
        e.to_string(),
        "--substeps: must be at most 10000, got 10001"
    );
}

/// A setup line without a key (`= 1`) was reported as key `` (an empty name); it now
/// names the enclosing table, or the top level.
#[test]
fn a_line_without_a_key_is_not_an_empty_key() {
    let e = ReplaySetup::from_toml_str("= 1\n", "setup.toml").unwrap_err();
    let message = e.to_string();
    assert!(
        message.starts_with("setup.toml:1:1: key `(top level)`: "),
        "{message}"
    );
    let e = ReplaySetup::from_toml_str("[camera]\n= 800.0\n", "setup.toml").unwrap_err();
    let message = e.to_string();
    assert!(
        message.starts_with("setup.toml:2:1: key `camera`: "),
        "{message}"
    );
    // Below a header without a name (found by a deeper run, VISLINK_FUZZ_CASES=15000).
    let e = ReplaySetup::from_toml_str("[robot]\n[\n==\n", "setup.toml").unwrap_err();
    let message = e.to_string();
    assert!(!message.contains("key ``"), "{message}");
}

/// The CSV reader skips empty lines but reports a record at the line where it started
/// looking for it: a log starting with empty lines had its header's problems reported at
/// line 1, and a row after empty lines at the first empty one (minimized input: `"\n."`).
/// Rows are now reported at their own line, with LF or CRLF line endings (lines are
/// counted by `\n`, as the CSV reader does).
#[test]
fn rows_after_empty_lines_are_reported_at_their_own_line() {
    let setup = ReplaySetup::from_toml_str(SETUP, "setup.toml").unwrap();
    let fails = |log: &str| {
        replay_log(&setup, log, &ReplayOverrides::default())
            .unwrap_err()
            .to_string()
    };
    let e = fails("\n.");
    assert!(
        e.starts_with("log.csv: line 2, column 1 `.`: unknown column"),
        "{e}"
    );
    let e = fails("\n\nt,vx,vy,vz,wx,wy,wz,X1,Y1\n");
    assert_eq!(e, "log.csv: line 3: missing column `Z1`");
    let e = fails("\nt,vx,vy,vz,wx,wy,wz,X1,Y1,Z1\n");
    assert_eq!(e, "log.csv: line 3: the log has a header but no row");
    let header = "t,vx,vy,vz,wx,wy,wz,X1,Y1,Z1";
    let good = "0,0,0,0.1,0,0,0,1,1,1";
    let bad = "0.5,0,0,0.1,0,0,0,x,1,1";
    let not_a_number = "column 8 `X1`: `x` is not a number";
    for (log, line) in [
        (format!("{header}\n{good}\n\n\n{bad}\n"), 5),
        (format!("{header}\r\n{good}\r\n\r\n{bad}\r\n"), 4),
        // Classic Mac line ends (CR only), with and without a last one.
        (format!("{header}\r{good}\r\r{bad}\r"), 4),
        (format!("{header}\r{good}\r\r\r{bad}"), 5),
        (format!("\r{header}\r\n{good}\r{bad}\n"), 4),
        (format!("{header}\n{good}\n{bad}"), 3),
        (format!("\n\n{header}\n{good}\n{bad}\n\n"), 5),
    ] {
        assert_eq!(
            fails(&log),
            format!("log.csv: line {line}, {not_a_number}"),
            "{log:?}"
        );
    }
    // A row with the wrong number of cells, after an empty line.
    let e = fails(&format!("{header}\n{good}\n\n0.5,0\n"));
    assert!(e.starts_with("log.csv: line 4: the row has 2 cells"), "{e}");
    // A quoted cell holding a newline: the row is reported at the line where it starts.
    let e = fails(&format!(
        "{header}\n{good}\n0.5,0,0,0.1,0,0,0,\"x\ny\",1,1\n"
    ));
    assert!(e.starts_with("log.csv: line 3, column 8 `X1`"), "{e}");
}

/// The camera setup with the filter.
const NOISY_SETUP: &str = "[robot]\nkind = \"camera\"\n[camera]\nf = 800.0\n[estimator]\nscheme = \"ekf\"\nsubsteps = 2\n[noise]\nfeatures_px = 1.0\ninputs_rel = 0.05\n";

/// A measurement 1e308 px off overflowed its normalized innovation squared: the filter now
/// flags a statistic that is not a number, and EST.csv writes the row's `nis` as `inf`.
#[test]
fn a_wild_measurement_is_flagged_with_an_infinite_statistic() {
    let setup = ReplaySetup::from_toml_str(NOISY_SETUP, "setup.toml").unwrap();
    let log =
        "t,vx,vy,vz,wx,wy,wz,X1,Y1,Z1\n0,0,0,0.1,0,0,0,10,-20,2\n0.25,0,0,0.1,0,0,0,1e308,-20,\n";
    let est = replay_log(&setup, log, &ReplayOverrides::default()).unwrap();
    let last = est.lines().last().unwrap();
    // fault, nis, flagged, then the point's own `measured1`.
    assert!(last.ends_with(",1,inf,1,1"), "{est}");
}

/// Inputs of 1e150 m/s overflowed the predicted covariance, and the next row showed a
/// sigma of 0 (`sqrt(max(NaN, 0))`): the prediction is now refused, naming the row.
#[test]
fn an_overflowing_covariance_is_an_estimator_error() {
    let setup = ReplaySetup::from_toml_str(NOISY_SETUP, "setup.toml").unwrap();
    let log = "t,vx,vy,vz,wx,wy,wz,X1,Y1,Z1\n0,1e150,0,0,0,0,0,10,-20,2\n0.25,0,0,0,0,0,0,,,\n";
    let e = replay_log(&setup, log, &ReplayOverrides::default()).unwrap_err();
    assert!(
        matches!(e, ReplayError::Estimator { line: 3, .. })
            && e.to_string().contains("predicted covariance"),
        "{e}"
    );
}

/// A quoted cell left open runs to the end of the input; its last `\n` was taken for the
/// row's terminator, and the error was reported one line too early.
#[test]
fn an_open_quote_at_the_end_is_reported_at_its_row() {
    let setup = ReplaySetup::from_toml_str(SETUP, "setup.toml").unwrap();
    let log = "t,vx,vy,vz,wx,wy,wz,X1,Y1,Z1\n0,0,0,0,0,0,0,10,-20,2\n0.25,0,0,0,0,0,0,,,\"\n1,2\n";
    let e = replay_log(&setup, log, &ReplayOverrides::default()).unwrap_err();
    assert!(
        e.to_string().starts_with("log.csv: line 3, column 10 `Z1`"),
        "{e}"
    );
}

/// BDF4 restarting on a point re-anchored far off-centre, where `∂φ/∂ψ` is huge, sub-stepped
/// its RK4 starter up to 2^16 times per step (~4 s per row in debug: the fuzzer's time limit
/// caught it). Its work is counted now, not timed, against the fuzzer's bound
/// (`period_evaluations`): re-anchored 4e7 px off-centre the starter takes 1251 RK4 steps
/// and the replay is accepted within the bound; from 4e8 px on the period is refused with
/// `CoreError::TooStiff` (it would need more than 4096), and the rows before it are
/// accepted, cheaply.
#[test]
fn a_stiff_restart_costs_bounded_work_or_is_refused() {
    use crate::fuzz::period_evaluations;
    let text = SETUP
        .replace("\"rk4\"", "\"bdf4\"")
        .replace("substeps = 4", "substeps = 1");
    let setup = ReplaySetup::from_toml_str(&text, "setup.toml").unwrap();
    let log = |x: &str| {
        format!(
            "t,vx,vy,vz,wx,wy,wz,X1,Y1,Z1\n0,0,0,0.1,0,0.1,0,10,-20,2\n\
             0.25,0,0,0.1,0,0.1,0,{x},-20,\n0.5,0,0,0,0,0,0,,,\n"
        )
    };
    let run = |log: &str| {
        let mut out = Vec::new();
        replay::replay(
            &setup,
            &ReplayOverrides::default(),
            log.as_bytes(),
            "log.csv",
            &mut out,
            "est.csv",
        )
    };
    let bound = |rows: u64| rows * period_evaluations("bdf4", 1);
    // Not stiff: plain BDF4 (RK4 starter steps of 4 evaluations).
    let plain = run(&log("10")).unwrap();
    assert!(plain.evaluations <= 3 * 4 + 4, "{plain:?}");
    // Stiff: the starter sub-steps, within the bound.
    let stiff = run(&log("4e7")).unwrap();
    assert_eq!(stiff.rows, 3);
    assert!(
        stiff.evaluations > 4 * 1000 && stiff.evaluations <= bound(3),
        "{} evaluations (bound {})",
        stiff.evaluations,
        bound(3)
    );
    // Too stiff: refused at the period's end row, before any sub-step.
    for x in ["4e8", "4e9"] {
        match run(&log(x)) {
            Err(ReplayError::Estimator {
                line: 4,
                inputs_line: 3,
                source,
                ..
            }) if matches!(*source, vislink::CoreError::TooStiff { limit: 4096, .. }) => {}
            other => panic!("{x}: {other:?}"),
        }
    }
    let before = log("4e9");
    let before = &before[..before.rfind("0.5,").unwrap()];
    let accepted = run(before).unwrap();
    assert_eq!(accepted.rows, 2);
    assert!(accepted.evaluations <= bound(2), "{accepted:?}");
}
