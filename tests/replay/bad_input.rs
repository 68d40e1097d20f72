//! Bad replay input: every message names the file, the line and the column (log) or key
//! (setup); the replay fails, and leaves no output, not even a temporary file, and an
//! existing output untouched.

use super::TempDir;
use vislink_replay::{self as replay, LogProblem, ReplayError, ReplayOverrides};

const SETUP: &str = "[robot]
kind = \"superscout\"
dx = 0.1
cx = 0.05
cy = 0.0

[camera]
f = 800.0

[estimator]
scheme = \"rk4\"
substeps = 4
";

const CAMERA_SETUP: &str = "[robot]
kind = \"camera\"

[camera]
f = 800.0

[estimator]
scheme = \"rk4\"
substeps = 4
";

/// Two points; the image is lost on line 3 and partly back on line 4 (point 1 only).
const LOG: &str = "t,v,omega,varpi,pan,X1,Y1,Z1,X2,Y2,Z2
0,0.2,0.1,0,0,10,-5,2,-30,12,3
0.1,0.2,0.1,0,0.0,,,,,,
0.2,0.2,0.1,0,0.0,11,-5,,,,
";

/// Replaces line `line` (1-based) of `text` by `new`.
fn with_line(text: &str, line: usize, new: &str) -> String {
    let mut lines: Vec<&str> = text.lines().collect();
    lines[line - 1] = new;
    lines.join("\n") + "\n"
}

struct Failure {
    error: ReplayError,
    message: String,
    setup: String,
    log: String,
}

/// Runs a replay that must fail, and checks that it left nothing behind.
fn fails_with(setup: &str, log: &str, overrides: &ReplayOverrides) -> Failure {
    let dir = TempDir::new("bad");
    let (s, l, o) = (
        dir.path("setup.toml"),
        dir.path("log.csv"),
        dir.path("est.csv"),
    );
    std::fs::write(&s, setup).unwrap();
    std::fs::write(&l, log).unwrap();
    std::fs::write(&o, "old\n").unwrap();
    let error =
        replay::replay_files(&vislink::Registry::builtin(), &s, &l, &o, overrides).unwrap_err();
    let message = error.to_string();
    println!("{message}");
    assert_eq!(std::fs::read_to_string(&o).unwrap(), "old\n", "{message}");
    assert_eq!(
        dir.files(),
        ["est.csv", "log.csv", "setup.toml"],
        "{message}"
    );
    Failure {
        error,
        message,
        setup: s.display().to_string(),
        log: l.display().to_string(),
    }
}

fn fails(setup: &str, log: &str) -> Failure {
    fails_with(setup, log, &ReplayOverrides::default())
}

/// A log error: names the log file and `line, column J `NAME``.
fn assert_log_error(f: &Failure, line: u64, column: Option<(usize, &str)>, problem: &str) {
    let at = match column {
        Some((j, name)) => format!("{}: line {line}, column {j} `{name}`: ", f.log),
        None => format!("{}: line {line}: ", f.log),
    };
    assert!(
        f.message.starts_with(&at),
        "`{}` does not start with `{at}`",
        f.message
    );
    assert!(
        f.message.contains(problem),
        "`{}` lacks `{problem}`",
        f.message
    );
    match &f.error {
        ReplayError::Log {
            line: l, column: c, ..
        } => {
            assert_eq!(*l, line);
            assert_eq!(c.as_ref().map(|c| (c.index, c.name.as_str())), column);
        }
        other => panic!("not a log error: {other:?}"),
    }
}

/// A setup error: names the setup file, `line:column`, and the key.
fn assert_setup_error(f: &Failure, line: usize, column: usize, key: &str, problem: &str) {
    let at = format!("{}:{line}:{column}: key `{key}`: ", f.setup);
    assert!(
        f.message.starts_with(&at),
        "`{}` does not start with `{at}`",
        f.message
    );
    assert!(
        f.message.contains(problem),
        "`{}` lacks `{problem}`",
        f.message
    );
}

#[test]
fn the_good_log_replays() {
    let dir = TempDir::new("good");
    let (s, l, o) = (
        dir.path("setup.toml"),
        dir.path("log.csv"),
        dir.path("est.csv"),
    );
    std::fs::write(&s, SETUP).unwrap();
    std::fs::write(&l, LOG).unwrap();
    let summary = replay::replay_files(
        &vislink::Registry::builtin(),
        &s,
        &l,
        &o,
        &ReplayOverrides::default(),
    )
    .unwrap();
    assert_eq!((summary.rows, summary.measured_rows), (3, 1));
    let est = std::fs::read_to_string(&o).unwrap();
    let lines: Vec<&str> = est.lines().collect();
    assert_eq!(lines[0], "t,X1,Y1,Z1,X2,Y2,Z2,measured,measured1,measured2");
    assert_eq!(lines[1], "0,10,-5,2,-30,12,3,1,1,1");
    // The last row measures point 1 only: not a full image, point 1 measured.
    assert!(
        lines[2].ends_with(",0,0,0") && lines[3].ends_with(",0,1,0"),
        "{est}"
    );
    assert!(lines[3].starts_with("0.2,11,-5,"), "{est}");
}

#[test]
fn a_missing_column_is_named() {
    let log: String = LOG
        .lines()
        .map(|l| {
            let mut cells: Vec<&str> = l.split(',').collect();
            cells.remove(2);
            cells.join(",") + "\n"
        })
        .collect();
    let f = fails(SETUP, &log);
    assert_log_error(&f, 1, None, "missing column `omega`");
    let log = LOG.replace("X2,Y2,Z2", "X2,Y2,Z3");
    assert_log_error(&fails(SETUP, &log), 1, None, "missing column `Z2`");
}

#[test]
fn an_unknown_column_is_named() {
    let log: String = LOG.lines().map(|l| format!("{l},1\n")).collect();
    let log = log.replacen(",1\n", ",foo\n", 1);
    let f = fails(SETUP, &log);
    assert_log_error(&f, 1, Some((12, "foo")), "unknown column");
    let f = fails(SETUP, &LOG.replace("Z2", "Z02"));
    assert_log_error(&f, 1, Some((11, "Z02")), "unknown column");
    let f = fails(SETUP, &LOG.replace("X2", "X1"));
    assert_log_error(&f, 1, Some((9, "X1")), "given twice (first as column 6)");
}

#[test]
fn a_non_numeric_cell_is_named() {
    let f = fails(SETUP, &with_line(LOG, 3, "0.1,fast,0.1,0,0.0,,,,,,"));
    assert_log_error(&f, 3, Some((2, "v")), "`fast` is not a number");
    let f = fails(SETUP, &with_line(LOG, 3, "0.1,,0.1,0,0.0,,,,,,"));
    assert_log_error(&f, 3, Some((2, "v")), "empty cell");
}

#[test]
fn a_non_finite_cell_is_named() {
    let f = fails(SETUP, &with_line(LOG, 2, "0,0.2,0.1,0,0,NaN,-5,2,-30,12,3"));
    assert_log_error(&f, 2, Some((6, "X1")), "NaN is not finite");
    let f = fails(SETUP, &with_line(LOG, 4, "0.2,0.2,inf,0,0.0,11,-5,,,,"));
    assert_log_error(&f, 4, Some((3, "omega")), "inf is not finite");
    let f = fails(SETUP, &with_line(LOG, 4, "0.2,0.2,0.1,0,1e999,11,-5,,,,"));
    assert_log_error(&f, 4, Some((5, "pan")), "inf is not finite");
}

#[test]
fn time_must_increase_strictly() {
    for t in ["0.1", "0.05"] {
        let f = fails(
            SETUP,
            &with_line(LOG, 4, &format!("{t},0.2,0.1,0,0.0,11,-5,,,,")),
        );
        assert_log_error(&f, 4, Some((1, "t")), "does not increase strictly");
    }
}

#[test]
fn the_start_needs_every_depth_and_feature() {
    let f = fails(SETUP, &with_line(LOG, 2, "0,0.2,0.1,0,0,10,-5,2,-30,12,"));
    assert_log_error(
        &f,
        2,
        Some((11, "Z2")),
        "no depth where the estimator starts",
    );
    let f = fails(SETUP, &with_line(LOG, 2, "0,0.2,0.1,0,0,10,-5,2,,,3"));
    assert_log_error(
        &f,
        2,
        Some((9, "X2")),
        "no image where the estimator starts",
    );
}

#[test]
fn a_point_behind_the_camera_is_refused() {
    let f = fails(SETUP, &with_line(LOG, 3, "0.1,0.2,0.1,0,0.0,,,-1,,,"));
    assert_log_error(
        &f,
        3,
        Some((8, "Z1")),
        "point 1: depth z = -1 m is not positive",
    );
    let f = fails(SETUP, &with_line(LOG, 2, "0,0.2,0.1,0,0,10,-5,0,-30,12,3"));
    assert_log_error(
        &f,
        2,
        Some((8, "Z1")),
        "point 1: depth z = 0 m is not positive",
    );
}

#[test]
fn a_log_of_another_robot_kind_is_named() {
    let camera_log = "t,vx,vy,vz,wx,wy,wz,X1,Y1,Z1\n0,0,0,0.5,0,0,0,0,0,2\n";
    let f = fails(SETUP, camera_log);
    assert_log_error(
        &f,
        1,
        Some((2, "vx")),
        "belongs to a `camera` robot, but the setup's robot kind is `superscout`",
    );
    let f = fails(CAMERA_SETUP, LOG);
    assert_log_error(
        &f,
        1,
        Some((2, "v")),
        "belongs to a `superscout` robot, but the setup's robot kind is `camera`",
    );
}

#[test]
fn an_estimator_failure_names_the_row() {
    // The camera drives through the point: z = 1 − t crosses 0 between the rows at 0.5 s
    // and 1.5 s, while the image is lost.
    let log = "t,vx,vy,vz,wx,wy,wz,X1,Y1,Z1
0,0,0,1,0,0,0,0,0,1
0.5,0,0,1,0,0,0,,,
1.5,0,0,1,0,0,0,,,
";
    let f = fails(CAMERA_SETUP, log);
    assert!(
        f.message.starts_with(&format!(
            "{}: line 4: the estimator failed over t = 0.5 .. 1.5 s (inputs of line 3): ",
            f.log
        )),
        "{}",
        f.message
    );
    assert!(matches!(f.error, ReplayError::Estimator { line: 4, .. }));
}

#[test]
fn half_a_measured_point_is_refused() {
    let f = fails(SETUP, &with_line(LOG, 3, "0.1,0.2,0.1,0,0.0,11,,,,,"));
    assert_log_error(
        &f,
        3,
        Some((7, "Y1")),
        "X1 and Y1 must be both given or both empty",
    );
}

#[test]
fn a_row_of_the_wrong_length_is_refused() {
    let f = fails(SETUP, &with_line(LOG, 3, "0.1,0.2,0.1,0,0.0,,,,,,,"));
    assert_log_error(&f, 3, None, "the row has 12 cells, but the header has 11");
}

#[test]
fn an_empty_log_is_refused() {
    let f = fails(SETUP, "");
    assert_log_error(&f, 1, None, "the log is empty");
    let f = fails(SETUP, LOG.lines().next().unwrap());
    assert_log_error(&f, 2, None, "no row");
    assert!(matches!(
        f.error,
        ReplayError::Log { ref problem, .. } if **problem == LogProblem::NoRows
    ));
}

#[test]
fn setup_errors_name_the_file_the_key_and_the_position() {
    let f = fails(&SETUP.replace("f = 800.0", "g = 800.0"), LOG);
    assert_setup_error(&f, 8, 1, "camera.g", "unknown field `g`");
    let f = fails(&SETUP.replace("f = 800.0", "fx = 800.0"), LOG);
    assert_setup_error(&f, 7, 1, "camera.fy", "missing field `fy`");
    let f = fails(&SETUP.replace("f = 800.0", "f = \"800\""), LOG);
    assert_setup_error(&f, 8, 5, "camera.f", "invalid type: string");
    let f = fails(&SETUP.replace("f = 800.0", "f = -800.0"), LOG);
    assert_setup_error(&f, 8, 5, "camera.f", "must be positive");
    let f = fails(&SETUP.replace("f = 800.0", "f = nan"), LOG);
    assert_setup_error(&f, 8, 5, "camera.f", "not finite");
    let f = fails(&SETUP.replace("\"superscout\"", "\"tank\""), LOG);
    assert_setup_error(
        &f,
        2,
        8,
        "robot.kind",
        "unknown robot kind `tank`; known robot kinds: superscout, camera, arm",
    );
    let f = fails(&SETUP.replace("dx = 0.1", "dz = 0.1"), LOG);
    assert_setup_error(&f, 3, 1, "robot.dz", "unknown field `dz`");
    let f = fails(&SETUP.replace("dx = 0.1\n", ""), LOG);
    assert!(
        f.message.starts_with(&format!("{}:1:1: ", f.setup)),
        "{}",
        f.message
    );
    assert!(f.message.contains("missing field `dx`"), "{}", f.message);
    let f = fails(
        &CAMERA_SETUP.replace("kind = \"camera\"", "kind = \"camera\"\ndx = 0.1"),
        LOG,
    );
    assert_setup_error(&f, 3, 1, "robot.dx", "unknown field `dx`");
    let f = fails(&SETUP.replace("substeps = 4", "substeps = 0"), LOG);
    assert_setup_error(&f, 12, 12, "estimator.substeps", "must be in 1..=10000");
    let f = fails(&SETUP.replace("substeps = 4", "substeps = -3"), LOG);
    assert_setup_error(&f, 12, 12, "estimator.substeps", "-3 is out of range");
    let f = fails(&SETUP.replace("substeps = 4", "twist = \"sometimes\""), LOG);
    assert_setup_error(&f, 12, 9, "estimator.twist", "unknown variant `sometimes`");
    let f = fails(&SETUP.replace("[camera]", "[camera"), LOG);
    assert!(
        f.message.starts_with(&format!("{}:7:", f.setup)),
        "{}",
        f.message
    );
    let f = fails(&SETUP.replace("\"rk4\"", "\"rk5\""), LOG);
    assert!(
        f.message.starts_with(&format!(
            "{}:11:10: key `estimator.scheme`: unknown scheme `rk5`",
            f.setup
        )),
        "{}",
        f.message
    );
}

#[test]
fn flags_are_checked() {
    let f = fails_with(
        SETUP,
        LOG,
        &ReplayOverrides {
            scheme: Some("rk5".into()),
            substeps: None,
            ..Default::default()
        },
    );
    assert!(
        f.message.starts_with("--scheme: unknown scheme `rk5`"),
        "{}",
        f.message
    );
    let f = fails_with(
        SETUP,
        LOG,
        &ReplayOverrides {
            scheme: None,
            substeps: Some(0),
            ..Default::default()
        },
    );
    assert!(
        f.message.starts_with("--substeps: must be at least 1"),
        "{}",
        f.message
    );
    let f = fails(&SETUP.replace("scheme = \"rk4\"\n", ""), LOG);
    assert_setup_error(&f, 1, 1, "estimator.scheme", "no scheme");
}

#[test]
fn a_missing_file_is_named() {
    let dir = TempDir::new("missing");
    std::fs::write(dir.path("setup.toml"), SETUP).unwrap();
    let log = dir.path("nope.csv");
    let error = replay::replay_files(
        &vislink::Registry::builtin(),
        &dir.path("setup.toml"),
        &log,
        &dir.path("est.csv"),
        &ReplayOverrides::default(),
    )
    .unwrap_err();
    assert!(
        error
            .to_string()
            .starts_with(&format!("{}: could not open the log", log.display())),
        "{error}"
    );
    assert_eq!(dir.files(), ["setup.toml"]);
}

#[test]
fn a_missing_table_is_named() {
    let f = fails(&SETUP.replace("[camera]\nf = 800.0\n", ""), LOG);
    assert_setup_error(&f, 1, 1, "camera", "missing field `camera`");
    let f = fails(&SETUP.replace("f = 800.0\n", ""), LOG);
    assert_setup_error(&f, 7, 1, "camera.f", "missing field `f`");
    let f = fails(
        &SETUP.replace("[estimator]", "[extra]\nx = 1\n[estimator]"),
        LOG,
    );
    assert_setup_error(&f, 10, 2, "[extra]", "unknown field `extra`");
}

#[test]
fn columns_may_come_in_any_order_with_blanks() {
    let replay_text = |log: &str| {
        let dir = TempDir::new("order");
        let (s, l, o) = (
            dir.path("setup.toml"),
            dir.path("log.csv"),
            dir.path("est.csv"),
        );
        std::fs::write(&s, SETUP).unwrap();
        std::fs::write(&l, log).unwrap();
        replay::replay_files(
            &vislink::Registry::builtin(),
            &s,
            &l,
            &o,
            &ReplayOverrides::default(),
        )
        .unwrap();
        std::fs::read_to_string(&o).unwrap()
    };
    let reversed: String = LOG
        .lines()
        .map(|l| {
            let cells: Vec<String> = l.split(',').rev().map(|c| format!(" {c} ")).collect();
            cells.join(",") + "\r\n"
        })
        .collect();
    assert_eq!(replay_text(&reversed), replay_text(LOG));
}

/// [`SETUP`] with the filter and a `[noise]` table (lines 14 to 16).
fn noisy_setup() -> String {
    SETUP.replace("\"rk4\"", "\"ekf\"") + "\n[noise]\nfeatures_px = 0.5\ninputs_rel = 0.02\n"
}

#[test]
fn the_noisy_setup_replays_with_the_filter() {
    let dir = TempDir::new("noisy-good");
    let (s, l, o) = (
        dir.path("setup.toml"),
        dir.path("log.csv"),
        dir.path("est.csv"),
    );
    std::fs::write(&s, noisy_setup()).unwrap();
    std::fs::write(&l, LOG).unwrap();
    let summary = replay::replay_files(
        &vislink::Registry::builtin(),
        &s,
        &l,
        &o,
        &ReplayOverrides::default(),
    )
    .unwrap();
    assert_eq!((summary.rows, summary.scheme.as_str()), (3, "ekf"));
    let est = std::fs::read_to_string(&o).unwrap();
    assert!(
        est.starts_with(
            "t,X1,Y1,Z1,X2,Y2,Z2,measured,sigmaX1,sigmaY1,sigmaZ1,sigmaX2,sigmaY2,sigmaZ2,\
             fault,nis,flagged,measured1,measured2\n"
        ),
        "{est}"
    );
}

#[test]
fn noise_features_px_out_of_range_is_named() {
    let f = fails(
        &noisy_setup().replace("features_px = 0.5", "features_px = -1.0"),
        LOG,
    );
    assert_setup_error(&f, 15, 15, "noise.features_px", "-1 is out of range");
}

#[test]
fn noise_features_px_zero_is_named() {
    let f = fails(
        &noisy_setup().replace("features_px = 0.5", "features_px = 0"),
        LOG,
    );
    assert_setup_error(&f, 15, 15, "noise.features_px", "must be in [1e-6, 1e4] px");
}

#[test]
fn noise_features_px_not_finite_is_named() {
    let f = fails(
        &noisy_setup().replace("features_px = 0.5", "features_px = nan"),
        LOG,
    );
    assert_setup_error(&f, 15, 15, "noise.features_px", "NaN is out of range");
}

#[test]
fn noise_features_px_of_the_wrong_type_is_named() {
    let f = fails(
        &noisy_setup().replace("features_px = 0.5", "features_px = \"half\""),
        LOG,
    );
    assert_setup_error(&f, 15, 15, "noise.features_px", "invalid type: string");
}

#[test]
fn noise_features_px_missing_is_named() {
    let f = fails(&noisy_setup().replace("features_px = 0.5\n", ""), LOG);
    assert_setup_error(
        &f,
        14,
        1,
        "noise.features_px",
        "missing field `features_px`",
    );
}

#[test]
fn noise_inputs_rel_out_of_range_is_named() {
    let f = fails(
        &noisy_setup().replace("inputs_rel = 0.02", "inputs_rel = -0.1"),
        LOG,
    );
    assert_setup_error(&f, 16, 14, "noise.inputs_rel", "-0.1 is out of range");
}

#[test]
fn noise_depth_rel_out_of_range_is_named() {
    let f = fails(&(noisy_setup() + "depth_rel = 0.0\n"), LOG);
    assert_setup_error(&f, 17, 13, "noise.depth_rel", "0 is out of range");
}

#[test]
fn noise_false_alarm_out_of_range_is_named() {
    let f = fails(&(noisy_setup() + "false_alarm = 1.5\n"), LOG);
    assert_setup_error(&f, 17, 15, "noise.false_alarm", "1.5 is out of range");
}

/// `seed` seeds a simulation's noise; a replay adds none: refused, not ignored.
#[test]
fn noise_seed_is_refused_in_a_replay() {
    let f = fails(&(noisy_setup() + "seed = 7\n"), LOG);
    assert_setup_error(&f, 17, 8, "noise.seed", "`seed` means nothing in a replay");
}

#[test]
fn noise_unknown_key_is_named() {
    let f = fails(&(noisy_setup() + "sigma = 1.0\n"), LOG);
    assert_setup_error(&f, 17, 1, "noise.sigma", "unknown field `sigma`");
}

#[test]
fn the_filter_without_a_noise_table_is_refused() {
    let f = fails(&SETUP.replace("\"rk4\"", "\"ekf\""), LOG);
    assert_setup_error(
        &f,
        11,
        10,
        "[noise]",
        "scheme `ekf` is a filter and needs a [noise]",
    );
    let f = fails_with(
        SETUP,
        LOG,
        &ReplayOverrides {
            scheme: Some("ekf:abm4".into()),
            substeps: None,
            ..Default::default()
        },
    );
    assert_setup_error(
        &f,
        1,
        1,
        "[noise]",
        "scheme `ekf:abm4` (from --scheme) is a filter and needs a [noise] table",
    );
}

#[test]
fn an_unknown_filter_predictor_is_named() {
    let f = fails(&noisy_setup().replace("\"ekf\"", "\"ekf:nope\""), LOG);
    assert!(
        f.message.starts_with(&format!(
            "{}:11:10: key `estimator.scheme`: unknown scheme `ekf:nope`",
            f.setup
        )),
        "{}",
        f.message
    );
    assert!(f.message.contains("ekf:<scheme>"), "{}", f.message);
    let f = fails_with(
        &noisy_setup(),
        LOG,
        &ReplayOverrides {
            scheme: Some("ekf:nope".into()),
            substeps: None,
            ..Default::default()
        },
    );
    assert!(
        f.message.starts_with("--scheme: unknown scheme `ekf:nope`"),
        "{}",
        f.message
    );
}

/// A filter cannot predict a filter.
#[test]
fn a_filter_of_a_filter_is_refused() {
    let f = fails(&noisy_setup().replace("\"ekf\"", "\"ekf:ekf\""), LOG);
    assert!(
        f.message.starts_with(&format!(
            "{}:11:10: key `estimator.scheme`: unknown scheme `ekf:ekf`",
            f.setup
        )),
        "{}",
        f.message
    );
}

/// A depth after the first row is not in the filter's measurement model: refused at its
/// cell, not dropped.
#[test]
fn a_later_depth_is_refused_by_the_filter() {
    let log = with_line(LOG, 4, "0.2,0.2,0.1,0,0.0,11,-5,2.1,,,");
    let f = fails(&noisy_setup(), &log);
    assert_log_error(
        &f,
        4,
        Some((8, "Z1")),
        "not fused by the filter scheme `ekf`",
    );
    // The plain scheme re-anchors it.
    let dir = TempDir::new("later-depth");
    let (s, l, o) = (
        dir.path("setup.toml"),
        dir.path("log.csv"),
        dir.path("est.csv"),
    );
    std::fs::write(&s, SETUP).unwrap();
    std::fs::write(&l, &log).unwrap();
    replay::replay_files(
        &vislink::Registry::builtin(),
        &s,
        &l,
        &o,
        &ReplayOverrides::default(),
    )
    .unwrap();
}
