//! The attacks of an adversarial review of the `vislink` binary, each replayed against the
//! binary itself: outputs redirected by planted links, `--out` onto an input or a special
//! file, arguments that panicked, sizes that aborted, messages that echoed their input
//! without bound, and the smaller findings. Every test is named after what it guards.

use std::ffi::OsString;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};

const SETUP: &str = include_str!("../../../scenarios/replay-example/setup.toml");
const LOG: &str = include_str!("../../../scenarios/replay-example/log.csv");

/// Every failing command must stay under this on standard error.
const STDERR_BOUND: usize = 10 * 1024;

fn vislink() -> Command {
    Command::new(env!("CARGO_BIN_EXE_vislink"))
}

/// A fresh folder with the bundled replay example in it.
fn example() -> (tempfile::TempDir, PathBuf, PathBuf) {
    let dir = tempfile::tempdir().unwrap();
    let setup = dir.path().join("setup.toml");
    let log = dir.path().join("log.csv");
    std::fs::write(&setup, SETUP).unwrap();
    std::fs::write(&log, LOG).unwrap();
    (dir, setup, log)
}

fn replay(setup: &Path, log: &Path, out: impl Into<OsString>) -> Command {
    let mut c = vislink();
    c.arg("replay")
        .arg("--setup")
        .arg(setup)
        .arg("--log")
        .arg(log)
        .arg("--out")
        .arg(out.into());
    c
}

/// Runs `command`; asserts it ended with `code`, never panicked, and kept stderr bounded.
fn ends_with(command: &mut Command, code: i32) -> Output {
    let out = command.stdin(Stdio::null()).output().unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(code), "stderr: {stderr}");
    assert!(!stderr.contains("panicked"), "{stderr}");
    assert!(
        out.stderr.len() < STDERR_BOUND,
        "{} bytes of stderr",
        out.stderr.len()
    );
    out
}

fn stderr(out: &Output) -> String {
    String::from_utf8_lossy(&out.stderr).into_owned()
}

/// The names in `dir` that are not `keep`: temporary files, stray outputs.
fn others(dir: &Path, keep: &[&str]) -> Vec<String> {
    let mut names: Vec<String> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|n| !keep.contains(&n.as_str()))
        .collect();
    names.sort();
    names
}

#[cfg(unix)]
#[test]
fn planted_symlinks_for_the_next_pids_do_not_redirect_the_output() {
    let (dir, setup, log) = example();
    let victim = dir.path().join("victim.txt");
    std::fs::write(&victim, "precious\n").unwrap();
    // The old temporary name was `.est.csv.tmp-<pid>`: plant links for every PID the child
    // may get (and names of other shapes besides).
    let next = std::process::id();
    for pid in next.saturating_sub(50)..next + 3000 {
        let link = dir.path().join(format!(".est.csv.tmp-{pid}"));
        std::os::unix::fs::symlink(&victim, link).unwrap();
    }
    std::os::unix::fs::symlink(&victim, dir.path().join(".est.csv.tmp")).unwrap();
    let est = dir.path().join("est.csv");
    ends_with(&mut replay(&setup, &log, &est), 0);
    assert_eq!(std::fs::read_to_string(&victim).unwrap(), "precious\n");
    let meta = std::fs::symlink_metadata(&est).unwrap();
    assert!(meta.file_type().is_file(), "est.csv is not a regular file");
    assert!(
        std::fs::read_to_string(&est)
            .unwrap()
            .starts_with("t,X1,Y1,Z1")
    );
    // Only the planted links remain besides the inputs and the output: no temporary file.
    let left = others(
        dir.path(),
        &["setup.toml", "log.csv", "est.csv", "victim.txt"],
    );
    assert!(
        left.iter().all(|n| n.starts_with(".est.csv.tmp")),
        "{left:?}"
    );
    assert_eq!(left.len(), 3050 + 1);
}

#[test]
fn out_equal_to_the_setup_is_refused_and_the_setup_kept() {
    let (dir, setup, log) = example();
    // The same file by its name, by another spelling and by a hard link.
    std::fs::create_dir(dir.path().join("sub")).unwrap();
    let hard = dir.path().join("hard.toml");
    std::fs::hard_link(&setup, &hard).unwrap();
    for out in [
        setup.clone(),
        dir.path().join("sub/../setup.toml"),
        hard.clone(),
        log.clone(),
    ] {
        let o = ends_with(&mut replay(&setup, &log, &out), 1);
        let message = stderr(&o);
        assert!(
            message.contains("refusing to write the output over the"),
            "{message}"
        );
        assert_eq!(std::fs::read_to_string(&setup).unwrap(), SETUP);
        assert_eq!(std::fs::read_to_string(&log).unwrap(), LOG);
    }
    assert_eq!(
        others(dir.path(), &["setup.toml", "log.csv", "hard.toml", "sub"]),
        Vec::<String>::new()
    );
}

#[cfg(unix)]
#[test]
fn out_on_a_device_node_is_refused_and_the_node_kept() {
    use std::os::unix::fs::FileTypeExt;
    let (dir, setup, log) = example();
    for device in ["/dev/null", "/dev/zero", "/dev/full"] {
        if !Path::new(device).exists() {
            continue;
        }
        let o = ends_with(&mut replay(&setup, &log, device), 1);
        assert!(stderr(&o).contains("it is a device"), "{}", stderr(&o));
        let meta = std::fs::metadata(device).unwrap();
        assert!(meta.file_type().is_char_device(), "{device} was replaced");
    }
    // A directory, and a read-only file.
    let o = ends_with(&mut replay(&setup, &log, dir.path()), 1);
    assert!(stderr(&o).contains("it is a directory"), "{}", stderr(&o));
    let ro = dir.path().join("ro.csv");
    std::fs::write(&ro, "keep\n").unwrap();
    let mut p = std::fs::metadata(&ro).unwrap().permissions();
    p.set_readonly(true);
    std::fs::set_permissions(&ro, p).unwrap();
    let o = ends_with(&mut replay(&setup, &log, &ro), 1);
    assert!(stderr(&o).contains("read-only"), "{}", stderr(&o));
    assert_eq!(std::fs::read_to_string(&ro).unwrap(), "keep\n");
    assert_eq!(
        others(dir.path(), &["setup.toml", "log.csv", "ro.csv"]),
        Vec::<String>::new()
    );
}

#[cfg(target_os = "linux")]
#[test]
fn out_on_a_pipe_streams_into_it_and_replaces_nothing() {
    let (dir, setup, log) = example();
    // `/proc/self/fd/1` of the child is the pipe this test reads.
    let o = ends_with(&mut replay(&setup, &log, "/proc/self/fd/1"), 0);
    let text = String::from_utf8(o.stdout).unwrap();
    assert!(text.starts_with("t,X1,Y1,Z1,"), "{text}");
    assert!(
        text.contains("estimates written to /proc/self/fd/1"),
        "{text}"
    );
    // A FIFO: written into while a reader drains it, and still a FIFO afterwards.
    let fifo = dir.path().join("est.fifo");
    let made = Command::new("mkfifo").arg(&fifo).status();
    if made.is_ok_and(|s| s.success()) {
        let reader = {
            let fifo = fifo.clone();
            std::thread::spawn(move || std::fs::read_to_string(fifo).unwrap())
        };
        ends_with(&mut replay(&setup, &log, &fifo), 0);
        assert!(reader.join().unwrap().starts_with("t,X1,Y1,Z1,"));
        use std::os::unix::fs::FileTypeExt;
        assert!(std::fs::metadata(&fifo).unwrap().file_type().is_fifo());
    }
    assert_eq!(
        others(dir.path(), &["setup.toml", "log.csv", "est.fifo"]),
        Vec::<String>::new()
    );
}

#[cfg(unix)]
#[test]
fn non_utf8_arguments_do_not_panic() {
    use std::os::unix::ffi::OsStringExt;
    let bad = || OsString::from_vec(b"x\xffy".to_vec());
    let (dir, setup, log) = example();
    let commands: Vec<Vec<OsString>> = vec![
        vec![bad()],
        vec!["simulate".into(), bad()],
        vec!["simulate".into(), "--bundled".into(), bad()],
        vec!["simulate".into(), "--baseline".into(), bad()],
        vec!["replay".into(), "--setup".into(), bad()],
        vec!["replay".into(), "--scheme".into(), bad()],
        vec!["blackout".into(), "--lengths".into(), bad()],
        vec!["noise".into(), "--seeds".into(), bad()],
        vec!["noise".into(), bad()],
        vec!["--max-memory".into(), bad()],
    ];
    for args in commands {
        let out = vislink().args(&args).stdin(Stdio::null()).output().unwrap();
        let message = stderr(&out);
        assert!(
            matches!(out.status.code(), Some(1 | 2)),
            "{args:?}: {message}"
        );
        assert!(!message.contains("panicked"), "{args:?}: {message}");
        assert!(out.stderr.len() < STDERR_BOUND);
    }
    // A non-UTF-8 output path is a path like any other.
    let mut name = dir.path().as_os_str().to_owned();
    name.push("/est-");
    name.push(bad());
    name.push(".csv");
    ends_with(&mut replay(&setup, &log, name.clone()), 0);
    assert!(
        std::fs::read_to_string(PathBuf::from(name))
            .unwrap()
            .starts_with("t,")
    );
}

#[test]
fn huge_seed_and_length_counts_are_refused_not_allocated() {
    for seeds in ["18446744073709551615", "10000000000", "0", "-1"] {
        let o = ends_with(vislink().args(["noise", "--seeds", seeds]), 2);
        assert!(stderr(&o).contains(seeds), "{}", stderr(&o));
    }
    let many = vec!["1"; 1001].join(",");
    let o = ends_with(vislink().args(["blackout", "--lengths", many.as_str()]), 2);
    assert!(stderr(&o).contains("at most 1000"), "{}", stderr(&o));
    let o = ends_with(
        vislink().args([
            "replay",
            "--setup",
            "s",
            "--log",
            "l",
            "--out",
            "o",
            "--substeps",
            "99999999999999999999",
        ]),
        2,
    );
    assert!(stderr(&o).contains("--substeps"), "{}", stderr(&o));
}

/// A log of `points` points, two rows: the first complete, the second without image.
fn log_of(points: usize) -> String {
    let mut log = String::from("t,vx,vy,vz,wx,wy,wz");
    for i in 1..=points {
        log.push_str(&format!(",X{i},Y{i},Z{i}"));
    }
    log.push_str("\n0,0,0,0.1,0,0,0");
    for i in 0..points {
        log.push_str(&format!(
            ",{},{},2",
            (i % 600) as f64 - 300.0,
            (i / 600) as f64 - 200.0
        ));
    }
    log.push_str("\n0.1,0,0,0,0,0,0");
    log.push_str(&",".repeat(3 * points));
    log.push('\n');
    log
}

const NOISY_CAMERA_SETUP: &str = "[robot]\nkind = \"camera\"\n\n[camera]\nf = 800.0\n\n\
    [estimator]\nscheme = \"ekf\"\nsubsteps = 2\n\n[noise]\nfeatures_px = 1.0\n";

#[test]
fn a_filter_over_10000_points_is_refused_before_it_allocates() {
    let dir = tempfile::tempdir().unwrap();
    let setup = dir.path().join("setup.toml");
    let log = dir.path().join("log.csv");
    std::fs::write(&setup, NOISY_CAMERA_SETUP).unwrap();
    std::fs::write(&log, log_of(10_000)).unwrap();
    let est = dir.path().join("est.csv");
    let o = ends_with(&mut replay(&setup, &log, &est), 1);
    let message = stderr(&o);
    assert!(
        message.contains(
            "the filter `ekf` over 30000 state components needs about 33.5 GiB of memory"
        ),
        "{message}"
    );
    assert!(message.contains("limit of 4.00 GiB"), "{message}");
    assert_eq!(
        others(dir.path(), &["setup.toml", "log.csv"]),
        Vec::<String>::new()
    );
    // The same log is refused under a lower limit at 100 points, and runs above it.
    std::fs::write(&log, log_of(100)).unwrap();
    let mut c = replay(&setup, &log, &est);
    let o = ends_with(c.args(["--max-memory", "1M"]), 1);
    assert!(stderr(&o).contains("limit of 1.00 MiB"), "{}", stderr(&o));
    ends_with(&mut replay(&setup, &log, &est), 0);
}

#[test]
fn a_scenario_inside_every_range_states_its_memory_before_it_starts() {
    let dir = tempfile::tempdir().unwrap();
    let scenario = dir.path().join("huge.toml");
    let paper = include_str!("../../../scenarios/paper.toml");
    // 1e6 periods of 1000 points: every key within its documented range.
    let text = paper
        .replace("duration = 20.0", "duration = 50000.0")
        .replace("points = 10", "points = 1000");
    assert_ne!(text, paper, "the paper scenario's keys moved");
    std::fs::write(&scenario, &text).unwrap();
    let o = ends_with(vislink().arg("simulate").arg(&scenario), 1);
    let message = stderr(&o);
    assert!(
        message.contains("of memory, above the limit of 4.00 GiB"),
        "{message}"
    );
    assert!(message.contains("1000000 steps × 1000 points"), "{message}");
}

/// Feeds `bytes` to the child's standard input from a thread (so that a child which stops
/// reading early does not block the test) and waits for it.
fn with_stdin(command: &mut Command, bytes: impl Fn(&mut dyn Write) + Send + 'static) -> Output {
    let mut child = command
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let mut stdin = child.stdin.take().unwrap();
    let writer = std::thread::spawn(move || bytes(&mut stdin));
    let out = child.wait_with_output().unwrap();
    let _ = writer.join();
    out
}

#[cfg(target_os = "linux")]
#[test]
fn a_200_mb_line_of_commas_is_refused_before_it_is_buffered() {
    let (dir, setup, _) = example();
    let est = dir.path().join("est.csv");
    // Under a 1 GiB address-space limit: buffering the line (8 bytes per cell) would not fit.
    let mut c = Command::new("sh");
    c.arg("-c")
        .arg("ulimit -v 1048576 && exec \"$0\" \"$@\"")
        .arg(env!("CARGO_BIN_EXE_vislink"))
        .args(["replay", "--log", "/dev/stdin", "--setup"])
        .arg(&setup)
        .arg("--out")
        .arg(&est);
    let out = with_stdin(&mut c, |w| {
        let chunk = vec![b','; 1 << 20];
        for _ in 0..200 {
            if w.write_all(&chunk).is_err() {
                return;
            }
        }
    });
    let message = stderr(&out);
    assert_eq!(out.status.code(), Some(1), "{message}");
    assert!(
        message.contains("line 1: the header has more than 301024 cells"),
        "{message}"
    );
    assert!(out.stderr.len() < STDERR_BOUND);
    // A 20 MB row of digits after a valid header: refused at the row bound.
    let out = with_stdin(
        replay(&setup, Path::new("/dev/stdin"), &est).stdin(Stdio::piped()),
        |w| {
            let _ = w.write_all(LOG.lines().next().unwrap().as_bytes());
            let _ = w.write_all(b"\n");
            let chunk = vec![b'7'; 1 << 20];
            for _ in 0..20 {
                if w.write_all(&chunk).is_err() {
                    return;
                }
            }
        },
    );
    let message = stderr(&out);
    assert_eq!(out.status.code(), Some(1), "{message}");
    assert!(
        message.contains("line 2: the row is longer than 16777216 bytes"),
        "{message}"
    );
    assert_eq!(
        others(dir.path(), &["setup.toml", "log.csv"]),
        Vec::<String>::new()
    );
}

#[test]
fn messages_quote_their_input_within_bounds() {
    let (dir, setup, log) = example();
    let est = dir.path().join("est.csv");
    // A 10 MB bad cell, a header name of 1 MB, NUL and escape bytes, a tiny focal length.
    let mut rows: Vec<String> = LOG.lines().map(String::from).collect();
    let mut cells: Vec<String> = rows[2].split(',').map(String::from).collect();
    cells[6] = "9".repeat(10 << 20) + "x";
    rows[2] = cells.join(",");
    std::fs::write(&log, rows.join("\n")).unwrap();
    let o = ends_with(&mut replay(&setup, &log, &est), 1);
    let message = stderr(&o);
    assert!(message.contains("line 3, column 7 `Y1`"), "{message}");
    assert!(
        message.contains("… (10485761 bytes)` is not a number"),
        "{message}"
    );

    let header =
        LOG.lines()
            .next()
            .unwrap()
            .replacen("v,", &format!("{},", "v".repeat(1 << 20)), 1);
    std::fs::write(&log, LOG.replacen(LOG.lines().next().unwrap(), &header, 1)).unwrap();
    let o = ends_with(&mut replay(&setup, &log, &est), 1);
    assert!(stderr(&o).contains("(1048576 bytes)"), "{}", stderr(&o));

    std::fs::write(&log, LOG.replacen("t,v,", "t,v\0\u{1b}[31m,", 1)).unwrap();
    let o = ends_with(&mut replay(&setup, &log, &est), 1);
    assert!(
        !o.stderr.contains(&0) && !o.stderr.contains(&0x1b),
        "{}",
        stderr(&o)
    );
    assert!(stderr(&o).contains("v\\0\\u{1b}[31m"), "{}", stderr(&o));

    std::fs::write(&log, LOG).unwrap();
    std::fs::write(&setup, SETUP.replace("f = 800.0", "f = 1e-300")).unwrap();
    let o = ends_with(&mut replay(&setup, &log, &est), 1);
    assert!(
        stderr(&o).contains("key `camera.f`: 1e-300 is out of range"),
        "{}",
        stderr(&o)
    );
    assert!(o.stderr.len() < 300, "{}", stderr(&o));
}

#[test]
fn estimator_errors_name_the_log_columns_and_count_points_from_1() {
    let (dir, setup, log) = example();
    let setup_text = "[robot]\nkind = \"camera\"\n\n[camera]\nf = 800.0\n\n\
        [estimator]\nscheme = \"rk4\"\nsubsteps = 4\n";
    std::fs::write(&setup, setup_text).unwrap();
    // Point 2 is 1 m ahead; the camera drives 2 m forward while the image is lost.
    std::fs::write(
        &log,
        "t,vx,vy,vz,wx,wy,wz,X1,Y1,Z1,X2,Y2,Z2\n0,0,0,2,0,0,0,10,20,5,30,-40,1\n1,0,0,0,0,0,0,,,,,,\n",
    )
    .unwrap();
    let o = ends_with(&mut replay(&setup, &log, dir.path().join("est.csv")), 1);
    let message = stderr(&o);
    assert!(
        message.contains("line 3: the estimator failed over t = 0 .. 1 s"),
        "{message}"
    );
    assert!(message.contains("point 2: depth z = "), "{message}");
    assert!(
        !message.contains("point 1:") && !message.contains("state["),
        "{message}"
    );
}

#[test]
fn an_unterminated_quote_is_named_as_such() {
    let (dir, setup, log) = example();
    let text = format!("{}\"\n", LOG.trim_end());
    std::fs::write(&log, text).unwrap();
    let o = ends_with(&mut replay(&setup, &log, dir.path().join("est.csv")), 1);
    let message = stderr(&o);
    assert!(
        message.contains("opens a quote (`\"`) that is never closed"),
        "{message}"
    );
    assert!(message.contains("line 10, column 23 `Z6`"), "{message}");
}

#[test]
fn a_missing_output_folder_is_named_not_a_temporary_file() {
    let (dir, setup, log) = example();
    let out = dir.path().join("nowhere").join("est.csv");
    let o = ends_with(&mut replay(&setup, &log, &out), 1);
    let message = stderr(&o);
    assert!(
        message.contains("est.csv: cannot write the output: the folder"),
        "{message}"
    );
    assert!(message.contains("nowhere does not exist"), "{message}");
    assert!(!message.contains(".est.csv."), "{message}");
}

#[test]
fn toml_errors_name_their_key_and_arrays_have_their_length() {
    let dir = tempfile::tempdir().unwrap();
    let paper = include_str!("../../../scenarios/paper.toml");
    let path = dir.path().join("s.toml");
    let cases = [
        (
            paper.replace("lambda = 0.4 ", "lambda = 0.4\nlambda = 0.4 "),
            "key `controller.lambda`",
            "duplicate key",
        ),
        (
            format!("{paper}\n[noise]\nfeatures_px = 1.0\nseed = 18446744073709551616\n"),
            "key `noise.seed`",
            "",
        ),
        (
            paper.replace("start = [", "start = [1.0, "),
            "key `robot.start`",
            "expected an array of exactly 4 values",
        ),
    ];
    for (text, key, what) in cases {
        std::fs::write(&path, text).unwrap();
        let o = ends_with(vislink().arg("simulate").arg(&path), 1);
        let message = stderr(&o);
        assert!(message.contains(key) && message.contains(what), "{message}");
    }
    let (dir, setup, log) = example();
    for (edit, key) in [
        (
            SETUP.replace(
                "principal_point = [320.0, 240.0]",
                "principal_point = [320, 240, \"junk\"]",
            ),
            "camera.principal_point",
        ),
        (SETUP.replace("dx = 0.1", "dx = 0"), "robot.dx"),
        (SETUP.replace("f = 800.0", "f = 1e-300"), "camera.f"),
    ] {
        std::fs::write(&setup, edit).unwrap();
        let o = ends_with(&mut replay(&setup, &log, dir.path().join("e.csv")), 1);
        assert!(
            stderr(&o).contains(&format!("key `{key}`")),
            "{}",
            stderr(&o)
        );
    }
}

#[test]
fn a_point_reconstructed_outside_the_image_is_flagged_and_warned_about() {
    let (dir, setup, log) = example();
    // A free camera turning right: the point at the image's right edge leaves it.
    let setup_text = "[robot]\nkind = \"camera\"\n\n[camera]\nf = 800.0\n\
        principal_point = [320.0, 240.0]\nimage_size = [640.0, 480.0]\n\n\
        [estimator]\nscheme = \"rk4\"\nsubsteps = 4\n";
    std::fs::write(&setup, setup_text).unwrap();
    std::fs::write(
        &log,
        "t,vx,vy,vz,wx,wy,wz,X1,Y1,Z1\n0,0,0,0,0,-0.5,0,300,0,2\n0.5,0,0,0,0,0,0,,,\n1,0,0,0,0,0,0,,,\n",
    )
    .unwrap();
    let est = dir.path().join("est.csv");
    let o = ends_with(&mut replay(&setup, &log, &est), 0);
    let message = stderr(&o);
    assert!(
        message.contains("warning: the reconstructed point 1 left the image at t = 0.5 s")
            && message.contains("(line 3 of the log, X1 = "),
        "{message}"
    );
    let text = std::fs::read_to_string(&est).unwrap();
    let rows: Vec<&str> = text.lines().collect();
    assert!(
        rows[0].ends_with(",measured,out_of_view,measured1"),
        "{}",
        rows[0]
    );
    assert!(
        rows[1].ends_with(",1,0,1") && rows[2].ends_with(",0,1,0") && rows[3].ends_with(",0,1,0"),
        "{text}"
    );
}

#[test]
fn simulate_writes_every_output_whole_and_never_over_its_scenario() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("out");
    let scenario = dir.path().join("four.toml");
    std::fs::write(
        &scenario,
        include_str!("../../../scenarios/four-points.toml"),
    )
    .unwrap();
    ends_with(
        vislink()
            .arg("simulate")
            .arg(&scenario)
            .arg("--out")
            .arg(&out),
        0,
    );
    let written = others(&out, &[]);
    assert!(
        written.contains(&"summary.json".to_string()) && written.contains(&"path.svg".to_string())
    );
    assert!(written.iter().all(|n| !n.ends_with(".tmp")), "{written:?}");
    // The scenario where a trace would go: refused, the scenario kept.
    std::fs::remove_file(out.join("trace-rk4.csv")).unwrap();
    std::fs::hard_link(&scenario, out.join("trace-rk4.csv")).unwrap();
    let o = ends_with(
        vislink()
            .arg("simulate")
            .arg(&scenario)
            .arg("--out")
            .arg(&out),
        1,
    );
    assert!(
        stderr(&o).contains("over the scenario of this run"),
        "{}",
        stderr(&o)
    );
    assert_eq!(
        std::fs::read_to_string(&scenario).unwrap(),
        include_str!("../../../scenarios/four-points.toml")
    );
    assert!(others(&out, &[]).iter().all(|n| !n.ends_with(".tmp")));
}

#[cfg(unix)]
#[test]
fn sigterm_and_sigint_leave_no_temporary_file_behind() {
    for signal in ["TERM", "INT"] {
        let (dir, setup, _) = example();
        let est = dir.path().join("est.csv");
        let mut child = replay(&setup, Path::new("/dev/stdin"), &est)
            .stdin(Stdio::piped())
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap();
        // Half the log, then wait until the temporary output exists.
        let mut stdin = child.stdin.take().unwrap();
        stdin.write_all(&LOG.as_bytes()[..LOG.len() / 2]).unwrap();
        stdin.flush().unwrap();
        let started = std::time::Instant::now();
        while others(dir.path(), &["setup.toml", "log.csv"]).is_empty() {
            assert!(
                started.elapsed().as_secs() < 60,
                "no temporary output appeared"
            );
            std::thread::sleep(std::time::Duration::from_millis(10));
        }
        let temporary = others(dir.path(), &["setup.toml", "log.csv"]);
        assert!(
            temporary[0].starts_with(".est.csv.") && temporary[0].ends_with(".tmp"),
            "{temporary:?}"
        );
        let status = Command::new("kill")
            .args([format!("-{signal}"), child.id().to_string()])
            .status()
            .unwrap();
        assert!(status.success());
        let status = child.wait().unwrap();
        drop(stdin);
        use std::os::unix::process::ExitStatusExt;
        let expected = if signal == "TERM" { 15 } else { 2 };
        assert!(
            status.signal() == Some(expected) || status.code() == Some(128 + expected),
            "{status:?}"
        );
        assert_eq!(
            others(dir.path(), &["setup.toml", "log.csv"]),
            Vec::<String>::new()
        );
    }
}
