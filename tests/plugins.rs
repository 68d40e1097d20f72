//! A user's plug-ins in every tool: the worked example `examples/custom_tools/` registers
//! the book's Ralston RK3 (`ralston3`), pan-tilt base (`pan-tilt`) and inverse-depth point
//! (`inverse-depth-point`) and runs the command line with them. Its replay of a Super-Scout
//! log is third order against the exact world; a scenario naming the three plug-ins runs;
//! the built-ins give the same numbers as the `vislink` binary; unknown names list the
//! registered ones; a plug-in's parameter error is placed at its file, line, column and key.

#[allow(dead_code)]
#[path = "../examples/custom_tools/plugins.rs"]
pub(crate) mod custom_tools;

use vislink::Registry;
use vislink_replay::{self as replay, LogWriter, ReplayOverrides, ReplaySetup};
use vislink_sim::convergence;

fn registry() -> Registry {
    custom_tools::registry().expect("the example's plug-ins register")
}

/// Runs the command line with the example's registry; `(result, standard output)`.
fn cli(args: &[&str]) -> (Result<(), vislink_cli::CliError>, String) {
    let mut out = Vec::new();
    let result = vislink_cli::run_registered(args, &mut out, &registry());
    (result, String::from_utf8(out).unwrap())
}

#[test]
fn the_example_lists_the_usual_commands() {
    let (result, _) = cli(&["--help"]);
    let Err(vislink_cli::CliError::Help(text)) = result else {
        panic!("--help: {result:?}");
    };
    for command in ["simulate", "replay", "blackout", "noise"] {
        assert!(text.contains(command), "{text}");
    }
}

/// The strong Super-Scout motion (8 periods of 0.5 s) as a log: a full image on the first
/// row, none after; and the exact state at every row.
fn strong_log(setup: &ReplaySetup) -> (String, Vec<Vec<f64>>) {
    let m = convergence::strong_superscout_motion().unwrap();
    let truth = convergence::truth(&m).unwrap();
    let configurations =
        vislink_sim::world::configurations(&m.kinematics, &m.start, &m.inputs, m.period).unwrap();
    let n = m.world.landmarks.len();
    let mut w = LogWriter::new(Vec::new(), "log", &setup.robot, n).unwrap();
    for (r, (q, exact)) in configurations.iter().zip(&truth).enumerate() {
        let u = m.inputs.get(r).cloned().unwrap_or(vec![0.0; 3]);
        let cells: Vec<Option<f64>> = exact.iter().map(|v| (r == 0).then_some(*v)).collect();
        w.write_row(r as f64 * m.period, &u, &[q[3]], &cells)
            .unwrap();
    }
    (String::from_utf8(w.finish().unwrap()).unwrap(), truth)
}

/// The largest `‖s − s̃‖` (px) of a replay's estimates against the truth.
fn largest_error(estimates: &str, truth: &[Vec<f64>]) -> f64 {
    estimates
        .lines()
        .skip(1)
        .zip(truth)
        .map(|(row, exact)| {
            let cells: Vec<f64> = row.split(',').map(|c| c.parse().unwrap()).collect();
            let state = &cells[1..1 + exact.len()];
            state
                .chunks_exact(3)
                .zip(exact.chunks_exact(3))
                .map(|(a, b)| (a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2))
                .sum::<f64>()
                .sqrt()
        })
        .fold(0.0, f64::max)
}

#[test]
fn ralston3_replays_a_superscout_log_at_third_order() {
    let text = "[robot]\nkind = \"superscout\"\ndx = 0.1\ncx = 0.05\ncy = 0.02\nheight = 0.5\n\n\
        [camera]\nf = 800.0\n\n[estimator]\nscheme = \"ralston3\"\n";
    let setup = ReplaySetup::from_toml_str_with(text, "setup.toml", &registry()).unwrap();
    let (log, truth) = strong_log(&setup);
    let errors: Vec<f64> = [5, 10, 20, 40]
        .iter()
        .map(|&n| {
            let mut out = Vec::new();
            let overrides = ReplayOverrides {
                substeps: Some(n),
                ..Default::default()
            };
            let summary = replay::replay(
                &setup,
                &overrides,
                log.as_bytes(),
                "log.csv",
                &mut out,
                "est.csv",
            )
            .unwrap();
            assert_eq!(summary.scheme, "ralston3");
            largest_error(&String::from_utf8(out).unwrap(), &truth)
        })
        .collect();
    for pair in errors.windows(2) {
        let order = (pair[0] / pair[1]).log2();
        assert!((order - 3.0).abs() < 0.25, "order {order} from {errors:?}");
    }
    // RK4 on the same log and setup is fourth order: the plug-in is not a built-in in
    // disguise.
    let setup = ReplaySetup::from_toml_str_with(
        &text.replace("ralston3", "rk4"),
        "setup.toml",
        &registry(),
    )
    .unwrap();
    let mut out = Vec::new();
    let overrides = ReplayOverrides {
        substeps: Some(20),
        ..Default::default()
    };
    replay::replay(
        &setup,
        &overrides,
        log.as_bytes(),
        "log.csv",
        &mut out,
        "est.csv",
    )
    .unwrap();
    assert!(largest_error(&String::from_utf8(out).unwrap(), &truth) < errors[2] / 100.0);
}

#[test]
fn the_builtins_replay_as_the_vislink_binary_does() {
    let dir = tempfile::tempdir().unwrap();
    let (ours, theirs) = (dir.path().join("ours.csv"), dir.path().join("theirs.csv"));
    let args = |out: &std::path::Path, scheme: &str| {
        [
            "replay",
            "--setup",
            "scenarios/replay-example/setup.toml",
            "--log",
            "scenarios/replay-example/log.csv",
            "--scheme",
            scheme,
            "--out",
        ]
        .iter()
        .map(|s| s.to_string())
        .chain([out.display().to_string()])
        .collect::<Vec<String>>()
    };
    for scheme in ["rk4", "exact", "abm4"] {
        let mut sink = Vec::new();
        vislink_cli::run_registered(args(&ours, scheme), &mut sink, &registry()).unwrap();
        vislink_cli::run(args(&theirs, scheme), &mut sink).unwrap();
        assert_eq!(
            std::fs::read(&ours).unwrap(),
            std::fs::read(&theirs).unwrap(),
            "{scheme}"
        );
    }
    // And ralston3 through the same command, on the bundled example.
    let mut sink = Vec::new();
    vislink_cli::run_registered(args(&ours, "ralston3"), &mut sink, &registry()).unwrap();
    let out = String::from_utf8(sink).unwrap();
    assert!(out.contains("scheme `ralston3`"), "{out}");
}

#[test]
fn a_scenario_naming_the_three_plug_ins_runs() {
    let (result, out) = cli(&["simulate", "scenarios/custom-tools.toml"]);
    // The `hold` baseline loses the target: a run that stops, reported after the table.
    match result {
        Err(vislink_cli::CliError::RunsStopped { .. }) | Ok(()) => {}
        Err(e) => panic!("{e}\n{out}"),
    }
    let row = |scheme: &str| {
        out.lines()
            .find(|l| l.starts_with(&format!("| {scheme} |")))
            .unwrap_or_else(|| panic!("no row {scheme}:\n{out}"))
            .to_string()
    };
    for scheme in ["ralston3", "rk4", "exact"] {
        let r = row(scheme);
        assert!(r.ends_with("| converged |"), "{r}");
        let max: f64 = r.split('|').nth(3).unwrap().trim().parse().unwrap();
        let bound = if scheme == "ralston3" { 1e-6 } else { 1e-8 };
        assert!(max < bound, "{scheme}: max ‖s − s̃‖ = {max}");
    }
    assert!(
        out.contains("Feature `inverse-depth-point` reconstructed alongside"),
        "{out}"
    );
    assert!(out.contains("| ralston3 | rho |"), "{out}");
}

#[test]
fn unknown_plug_in_names_list_the_registered_ones() {
    let scenario = include_str!("../scenarios/custom-tools.toml");
    let registry = registry();
    for (from, to, what) in [
        (
            "\"ralston3\"",
            "\"ralston4\"",
            "unknown scheme `ralston4`; known schemes: euler",
        ),
        (
            "kind = \"pan-tilt\"",
            "kind = \"tilt-pan\"",
            "unknown robot kind `tilt-pan`; known robot kinds: superscout, camera, arm, pan-tilt",
        ),
        (
            "feature = \"inverse-depth-point\"",
            "feature = \"depth-point\"",
            "known features: ellipse, moments, points, lines, inverse-depth-points, inverse-depth-point",
        ),
    ] {
        let e = vislink_sim::scenario::Scenario::from_toml_with(
            &scenario.replace(from, to),
            "custom.toml",
            &registry,
        )
        .unwrap_err()
        .to_string();
        assert!(e.starts_with("custom.toml:"), "{e}");
        assert!(e.contains(what), "{e}");
        assert!(e.contains("ralston3") || !what.contains("scheme"), "{e}");
    }
    // The replay's too.
    let setup = include_str!("../scenarios/replay-example/setup.toml");
    let e = ReplaySetup::from_toml_str_with(
        &setup.replace("kind = \"superscout\"", "kind = \"tank\""),
        "setup.toml",
        &registry,
    )
    .unwrap_err()
    .to_string();
    assert!(
        e.contains("known robot kinds: superscout, camera, arm, pan-tilt"),
        "{e}"
    );
}

#[test]
fn a_plug_in_parameter_error_is_placed_at_its_file_line_column_and_key() {
    let scenario = include_str!("../scenarios/custom-tools.toml");
    let line_of =
        |text: &str, needle: &str| text.lines().position(|l| l.starts_with(needle)).unwrap() + 1;
    let registry = registry();
    for (from, to, key, what) in [
        (
            "h = 0.5 ",
            "h = \"high\" ",
            "robot.h",
            "invalid type: string \"high\"",
        ),
        (
            "d = 0.05 ",
            "d = -0.05 ",
            "robot.d",
            "the offset must be finite and non-negative",
        ),
        (
            "h = 0.5 ",
            "hh = 0.5 ",
            "robot.hh",
            "unknown field `hh`, expected `h` or `d`",
        ),
    ] {
        let text = scenario.replacen(from, to, 1);
        let at = line_of(&text, to.split('=').next().unwrap());
        let e = vislink_sim::scenario::Scenario::from_toml_with(&text, "custom.toml", &registry)
            .unwrap_err()
            .to_string();
        assert!(
            e.starts_with(&format!("custom.toml:{at}:")) && e.contains(&format!("key `{key}`")),
            "{e}"
        );
        assert!(e.contains(what), "{e}");
    }
    // A missing key of the plug-in's, at its table.
    let text = scenario.replacen("d = 0.05 ", "", 1);
    let e = vislink_sim::scenario::Scenario::from_toml_with(&text, "custom.toml", &registry)
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("key `robot.d`") && e.contains("missing field `d`"),
        "{e}"
    );
    // The feature's table refuses a key it does not take.
    let text = scenario.replacen("points = 1\n", "points = 1\nradius = 2.0\n", 1);
    let at = line_of(&text, "radius");
    let e = vislink_sim::scenario::Scenario::from_toml_with(&text, "custom.toml", &registry)
        .unwrap_err()
        .to_string();
    assert!(
        e.starts_with(&format!("custom.toml:{at}:1: key `reconstruct.radius`")),
        "{e}"
    );
}

/// The book's chapter shows the example's registration as the example writes it: the listing
/// in "Your plug-ins in every tool" is the tail of `plugins.rs`, character for character.
#[test]
fn the_book_shows_the_registration_the_example_compiles() {
    let root = env!("CARGO_MANIFEST_DIR");
    let chapter =
        std::fs::read_to_string(format!("{root}/book/src/plugins-in-the-tools.md")).unwrap();
    let source =
        std::fs::read_to_string(format!("{root}/examples/custom_tools/plugins.rs")).unwrap();
    let start = chapter.find("```rust,ignore\n").expect("the listing") + "```rust,ignore\n".len();
    let listing = &chapter[start..start + chapter[start..].find("```\n").unwrap()];
    assert!(listing.contains("pub fn registry()"), "{listing}");
    assert!(
        source.ends_with(listing),
        "the chapter's listing is not the end of plugins.rs"
    );
}

/// The example binary itself, built with this test's profile: `cargo test` builds the
/// examples with the tests, and a narrower run (`--test integration`) builds it here.
fn example_binary() -> std::path::PathBuf {
    let exe = std::env::current_exe().unwrap();
    let profile_dir = exe.parent().and_then(|deps| deps.parent()).unwrap();
    let binary = profile_dir
        .join("examples")
        .join(format!("custom_tools{}", std::env::consts::EXE_SUFFIX));
    if !binary.exists() {
        let mut build = std::process::Command::new(env!("CARGO"));
        build
            .args(["build", "--example", "custom_tools"])
            .current_dir(env!("CARGO_MANIFEST_DIR"));
        if profile_dir.ends_with("release") {
            build.arg("--release");
        }
        let status = build.status().unwrap();
        assert!(status.success(), "building the example: {status}");
    }
    binary
}

#[test]
fn the_example_binary_runs_every_command_with_its_plug_ins() {
    let binary = example_binary();
    let root = env!("CARGO_MANIFEST_DIR");
    let run = |args: &[&str]| {
        let out = std::process::Command::new(&binary)
            .args(args)
            .current_dir(root)
            .output()
            .unwrap();
        (
            out.status.code(),
            String::from_utf8(out.stdout).unwrap(),
            String::from_utf8(out.stderr).unwrap(),
        )
    };
    let (code, help, _) = run(&["--help"]);
    assert_eq!(code, Some(0));
    for command in ["simulate", "replay", "blackout", "noise", "convergence"] {
        assert!(help.contains(command), "{help}");
    }
    // The help and the messages name the user's binary, not `vislink`.
    assert!(help.contains("Usage: custom_tools"), "{help}");
    assert!(!help.contains("vislink"), "{help}");
    let (code, _, err) = run(&[
        "replay",
        "--setup",
        "missing.toml",
        "--log",
        "l",
        "--out",
        "o",
    ]);
    assert_eq!(code, Some(1), "{err}");
    assert!(err.starts_with("custom_tools: "), "{err}");
    let (code, table, err) = run(&["simulate", "scenarios/custom-tools.toml"]);
    assert_eq!(code, Some(0), "{err}");
    assert!(
        table.contains("| ralston3 |") && table.contains("inverse-depth"),
        "{table}"
    );
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("est.csv");
    let (code, _, err) = run(&[
        "replay",
        "--setup",
        "scenarios/replay-example/setup.toml",
        "--log",
        "scenarios/replay-example/log.csv",
        "--out",
        out.to_str().unwrap(),
        "--scheme",
        "ralston3",
    ]);
    assert_eq!(code, Some(0), "{err}");
    let estimates = std::fs::read_to_string(&out).unwrap();
    assert_eq!(estimates.lines().count(), 10, "{estimates}");
}

/// The orders of a `vislink convergence` table: `(scheme, N, order)` per row with an order.
fn orders(table: &str) -> Vec<(String, usize, f64)> {
    table
        .lines()
        .filter_map(|line| {
            let cells: Vec<&str> = line.split('|').map(str::trim).collect();
            let [_, scheme, n, _, order, _] = cells[..] else {
                return None;
            };
            Some((scheme.to_string(), n.parse().ok()?, order.parse().ok()?))
        })
        .collect()
}

/// `convergence --feature` measures the book's inverse-depth point (one landmark, the strong
/// Super-Scout motion, no image): RK4 is fourth order and the example's `ralston3` third,
/// against the feature's exact value seen from the landmark moved by the robot.
#[test]
fn convergence_measures_the_orders_of_a_plug_in_feature() {
    let (result, table) = cli(&[
        "convergence",
        "--feature",
        "inverse-depth-point",
        "--points",
        "1",
        "--schemes",
        "rk4,ralston3,euler",
        "--substeps",
        "4,8,16",
    ]);
    result.unwrap();
    println!("{table}");
    assert!(table.contains("`inverse-depth point` (1 point)"), "{table}");
    let orders = orders(&table);
    let order = |scheme: &str| {
        orders
            .iter()
            .rfind(|(s, ..)| s == scheme)
            .map(|o| o.2)
            .unwrap_or_else(|| panic!("no {scheme} row with an order: {table}"))
    };
    assert!((order("rk4") - 4.0).abs() < 0.1, "{table}");
    assert!((order("ralston3") - 3.0).abs() < 0.1, "{table}");
    assert!((order("euler") - 1.0).abs() < 0.1, "{table}");
}
