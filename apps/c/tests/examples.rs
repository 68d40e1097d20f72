//! The C and C++ examples build against `include/vislink.h` and the libraries cargo built
//! for this test (the C one against the shared library, the C++ one against the static
//! one), run, and say what they should: the C example's EST.csv is the command line's, its
//! blackout reconstruction is exact; the C++ servoing loop reaches its goal through the
//! camera failure; where ViSP is installed (`pkg-config visp`, Debian's libvisp-dev), the
//! ViSP client's vpServo brings ViSP's simulated Pioneer-with-pan to its goal through a
//! camera failure on vislink's reconstructed features. Skipped, saying so, where gcc, g++ or
//! ViSP is missing.

use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::Command;

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..")
}

/// The directory holding `libvislink_c.so` and `libvislink_c.a`: this test's executable is
/// in `<target>/<profile>/deps`, where cargo builds the libraries for the test (it copies
/// them one level up only for `cargo build`, so the copy there may be stale: it is the
/// fallback).
fn library_dir() -> PathBuf {
    let exe = std::env::current_exe().unwrap();
    let deps = exe.parent().unwrap();
    [deps, deps.parent().unwrap()]
        .into_iter()
        .find(|d| d.join("libvislink_c.a").exists())
        .unwrap_or_else(|| {
            panic!(
                "libvislink_c.a is neither in {} nor above it",
                deps.display()
            )
        })
        .to_path_buf()
}

/// Whether `compiler` runs; if not, says that the test is skipped.
fn available(compiler: &str) -> bool {
    let ok = Command::new(compiler)
        .arg("--version")
        .output()
        .is_ok_and(|o| o.status.success());
    if !ok {
        eprintln!("skipped: `{compiler}` is not installed, the example is not built");
    }
    ok
}

/// Runs `command`, failing the test with its output unless it succeeds; its stdout.
fn run(command: &mut Command, what: &str) -> String {
    let output = command.output().unwrap_or_else(|e| panic!("{what}: {e}"));
    let stdout = String::from_utf8_lossy(&output.stdout).into_owned();
    assert!(
        output.status.success(),
        "{what} failed ({}):\n{stdout}\n{}",
        output.status,
        String::from_utf8_lossy(&output.stderr)
    );
    stdout
}

fn path(p: &Path) -> &str {
    p.to_str().unwrap()
}

#[test]
fn the_c_example_builds_replays_like_the_command_line_and_bridges_a_blackout() {
    if !available("gcc") {
        return;
    }
    let (root, libs) = (root(), library_dir());
    let dir = tempfile::tempdir().unwrap();
    let exe = dir.path().join("vislink_example");
    run(
        Command::new("gcc")
            .args([
                "-std=c11",
                "-O2",
                "-Wall",
                "-Wextra",
                "-Werror",
                "-pedantic",
                "-I",
            ])
            .arg(root.join("include"))
            .arg(root.join("examples/c/main.c"))
            .arg("-o")
            .arg(&exe)
            .arg(format!("-L{}", path(&libs)))
            .arg("-lvislink_c")
            .arg(format!("-Wl,-rpath,{}", path(&libs)))
            .arg("-lm"),
        "gcc examples/c/main.c",
    );
    let (setup, log) = (
        root.join("scenarios/replay-example/setup.toml"),
        root.join("scenarios/replay-example/log.csv"),
    );
    let (c_est, cli_est) = (dir.path().join("c.csv"), dir.path().join("cli.csv"));
    let stdout = run(
        Command::new(&exe)
            .arg(&setup)
            .arg(&log)
            .arg(&c_est)
            .arg(root.join("examples/c/free-camera.toml")),
        "the C example",
    );
    assert!(stdout.contains("max reconstruction error"), "{stdout}");
    assert!(stdout.ends_with("ok\n"), "{stdout}");
    vislink_cli::run(
        [
            "replay",
            "--setup",
            path(&setup),
            "--log",
            path(&log),
            "--out",
            path(&cli_est),
        ],
        &mut Vec::new(),
    )
    .unwrap();
    assert!(
        std::fs::read(&c_est).unwrap() == std::fs::read(&cli_est).unwrap(),
        "the C example's EST.csv differs from `vislink replay`'s"
    );
}

/// Whether ViSP is installed for pkg-config (Debian's libvisp-dev).
fn have_visp() -> bool {
    Command::new("pkg-config")
        .args(["--exists", "visp"])
        .status()
        .is_ok_and(|s| s.success())
}

/// The output of `pkg-config ARGS visp`, split into arguments.
fn pkg_config_visp(args: &[&str]) -> Vec<String> {
    let output = Command::new("pkg-config")
        .args(args)
        .arg("visp")
        .output()
        .expect("pkg-config runs");
    assert!(output.status.success(), "pkg-config {args:?} visp failed");
    String::from_utf8(output.stdout)
        .unwrap()
        .split_whitespace()
        .map(String::from)
        .collect()
}

#[test]
fn the_cpp_servoing_example_builds_and_reaches_its_goal_through_the_camera_failure() {
    if !available("g++") {
        return;
    }
    let (root, libs) = (root(), library_dir());
    let dir = tempfile::tempdir().unwrap();
    let exe = dir.path().join("vislink_ibvs");
    let visp = have_visp();
    let mut compile = Command::new("g++");
    compile.args([
        "-std=c++17",
        "-O2",
        "-Wall",
        "-Wextra",
        "-Werror",
        "-pedantic",
        "-I",
    ]);
    compile.arg(root.join("include"));
    if visp {
        compile.arg("-DVISLINK_HAVE_VISP");
    }
    compile
        .arg(root.join("examples/cpp/main.cpp"))
        .arg("-o")
        .arg(&exe)
        .arg(libs.join("libvislink_c.a"))
        .args(["-lpthread", "-ldl", "-lm"]);
    run(&mut compile, "g++ examples/cpp/main.cpp");
    let stdout = run(
        Command::new(&exe).arg(root.join("examples/cpp/camera.toml")),
        "the C++ example",
    );
    let banner = match visp {
        true => "ViSP (libvisp-dev) found",
        false => "ViSP (libvisp-dev) not found: running the self-contained simulator",
    };
    assert!(stdout.starts_with(banner), "{stdout}");
    assert!(stdout.contains("camera failure"), "{stdout}");
    assert!(stdout.ends_with("reached the goal\n"), "{stdout}");
}

#[test]
fn the_visp_client_servos_the_pioneer_through_the_camera_failure_on_reconstructed_features() {
    if !have_visp() {
        // Written to the terminal, not to the test's captured output, so that a passing run
        // says what it did not check.
        let _ = writeln!(
            std::io::stderr(),
            "skipped: ViSP (libvisp-dev, `pkg-config visp`) is not installed: the ViSP client \
             examples/cpp/visp_pioneer.cpp is neither built nor run"
        );
        return;
    }
    if !available("g++") {
        return;
    }
    let (root, libs) = (root(), library_dir());
    let dir = tempfile::tempdir().unwrap();
    let exe = dir.path().join("vislink_visp_pioneer");
    let mut compile = Command::new("g++");
    compile.args([
        "-std=c++17",
        "-O2",
        "-Wall",
        "-Wextra",
        "-Werror",
        "-pedantic",
    ]);
    // ViSP's include directories as system ones: -Werror applies to the example only.
    for flag in pkg_config_visp(&["--cflags"]) {
        match flag.strip_prefix("-I") {
            Some(dir) => compile.args(["-isystem", dir]),
            None => compile.arg(flag),
        };
    }
    compile
        .arg("-I")
        .arg(root.join("include"))
        .arg(root.join("examples/cpp/visp_pioneer.cpp"))
        .arg("-o")
        .arg(&exe)
        .args(pkg_config_visp(&["--libs"]))
        .arg(libs.join("libvislink_c.a"))
        .args(["-lpthread", "-ldl", "-lm"]);
    run(&mut compile, "g++ examples/cpp/visp_pioneer.cpp");
    let stdout = run(
        Command::new(&exe).arg(root.join("examples/cpp/pioneer-pan.toml")),
        "the ViSP client",
    );
    assert!(stdout.starts_with("ViSP 3."), "{stdout}");
    assert!(stdout.contains("camera failure"), "{stdout}");
    // The reconstruction follows ViSP's simulator to rounding through the 38 s blackout.
    let reconstruction = stdout
        .lines()
        .find_map(|l| l.strip_prefix("reconstruction error at the end of the 38.0 s blackout: "))
        .and_then(|rest| rest.split(' ').next())
        .and_then(|px| px.parse::<f64>().ok())
        .unwrap_or_else(|| panic!("no reconstruction error:\n{stdout}"));
    assert!(reconstruction < 1e-6, "{reconstruction} px:\n{stdout}");
    assert!(
        stdout.ends_with("vpServo reached the goal on reconstructed features\n"),
        "{stdout}"
    );
}
