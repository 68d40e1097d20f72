//! Bad scenario files end with a message naming the file, the key and (where the TOML
//! parser gives it, or the key can be found) the line and column; never a panic.

use vislink_sim::SimError;
use vislink_sim::scenario::Scenario;

const PAPER: &str = include_str!("../scenarios/paper.toml");
const FILE: &str = "bad.toml";

/// The paper scenario with the line starting with `prefix` replaced by `line`
/// (`line` empty: removed), and the 1-based number of that line.
fn edit(prefix: &str, line: &str) -> (String, usize) {
    let lines: Vec<&str> = PAPER.lines().collect();
    let at = lines
        .iter()
        .position(|l| l.starts_with(prefix))
        .unwrap_or_else(|| panic!("no line starts with {prefix}"));
    let mut out: Vec<&str> = lines.clone();
    if line.is_empty() {
        out.remove(at);
    } else {
        out[at] = line;
    }
    (out.join("\n") + "\n", at + 1)
}

fn error(text: &str) -> (SimError, String) {
    let err = Scenario::from_toml(text, FILE).unwrap_err();
    let message = err.to_string();
    println!("{message}");
    (err, message)
}

fn assert_names(message: &str, key: &str, line: Option<usize>) {
    assert!(message.starts_with(FILE), "names the file: {message}");
    assert!(
        message.contains(&format!("key `{key}`")),
        "names `{key}`: {message}"
    );
    if let Some(line) = line {
        assert!(
            message.starts_with(&format!("{FILE}:{line}:")),
            "line {line}: {message}"
        );
    }
}

#[test]
fn the_bundled_paper_scenario_is_valid() {
    let s = Scenario::from_toml(PAPER, FILE).unwrap();
    assert_eq!(
        (s.steps, s.substeps, s.world.landmarks.len()),
        (400, 10, 10)
    );
    assert_eq!(s.period, 0.05);
}

#[test]
fn unknown_keys_are_named_with_their_line() {
    let (text, line) = edit("lambda", "lamda = 0.4");
    let (err, message) = error(&text);
    assert!(matches!(err, SimError::Scenario { .. }));
    assert_names(&message, "controller.lamda", Some(line));
    assert!(message.contains("unknown field `lamda`") && message.contains("`lambda`"));

    let (text, line) = edit("period", "perod = 0.05");
    let (_, message) = error(&text);
    assert_names(&message, "perod", Some(line));

    let (text, line) = edit("semi_axes", "semi_axis = [0.25, 0.18]");
    let (_, message) = error(&text);
    assert_names(&message, "ellipse[0].semi_axis", Some(line));
}

#[test]
fn wrong_types_are_named_with_their_line() {
    let (text, line) = edit("lambda", "lambda = \"fast\"");
    let (_, message) = error(&text);
    assert_names(&message, "controller.lambda", Some(line));
    assert!(message.contains("invalid type"), "{message}");

    let (text, line) = edit("points", "points = 10.5");
    let (_, message) = error(&text);
    assert_names(&message, "ellipse[0].points", Some(line));

    let (text, line) = edit("start", "start = [0.0, 0.0, 0.0]");
    let (_, message) = error(&text);
    assert_names(&message, "robot.start", Some(line));
    assert!(message.contains("length"), "{message}");

    let (text, line) = edit("kind = \"from\"", "kind = \"sometimes\"");
    let (_, message) = error(&text);
    assert_names(&message, "failure.kind", Some(line));
    assert!(
        message.contains("slow-camera"),
        "lists the kinds: {message}"
    );
}

#[test]
fn out_of_range_values_are_named_with_their_line() {
    for (prefix, replacement, key) in [
        ("lambda", "lambda = -0.4", "controller.lambda"),
        ("period", "period = 0.0", "period"),
        ("substeps", "substeps = 0", "substeps"),
        ("f = ", "f = -800.0", "camera.f"),
        ("dx", "dx = 0.0", "robot.dx"),
        ("max_omega", "max_omega = 0.0", "controller.max_omega"),
        ("step = ", "step = 401", "failure.step"),
        (
            "semi_axes",
            "semi_axes = [0.25, -0.18]",
            "ellipse[0].semi_axes",
        ),
    ] {
        let (text, line) = edit(prefix, replacement);
        let (err, message) = error(&text);
        assert!(matches!(err, SimError::Scenario { .. }), "{message}");
        assert_names(&message, key, Some(line));
        assert!(message.contains("out of range"), "{message}");
    }
}

#[test]
fn inconsistent_values_are_named() {
    // A failure kind's key that it does not use.
    let (text, _) = edit("step = ", "step = 50\nevery = 3");
    let (_, message) = error(&text);
    assert_names(&message, "failure.every", None);
    // A failure kind without its key.
    let (text, _) = edit("step = ", "");
    let (_, message) = error(&text);
    assert_names(&message, "failure.step", None);
    assert!(message.contains("missing"), "{message}");
    // An unknown scheme.
    let (text, line) = edit("schemes", "schemes = [\"rk4\", \"rk5\"]");
    let (_, message) = error(&text);
    assert_names(&message, "schemes", Some(line));
    assert!(
        message.contains("rk5") && message.contains("euler"),
        "{message}"
    );
    // A scheme listed twice.
    let (text, line) = edit("schemes", "schemes = [\"rk4\", \"exact\", \"rk4\"]");
    let (_, message) = error(&text);
    assert_names(&message, "schemes", Some(line));
    assert!(message.contains("twice"), "{message}");
    // A start pose from which the landmarks are behind the camera.
    let (text, line) = edit("start", "start = [0.0, 0.0, 3.1, 0.0]");
    let (_, message) = error(&text);
    assert_names(&message, "robot.start", Some(line));
    assert!(message.contains("landmark 0"), "{message}");
    // A goal view whose landmarks leave the image bounds.
    let (text, line) = edit("goal", "goal = [4.2, 0.98, 0.0, 0.0]");
    let (_, message) = error(&text);
    assert_names(&message, "robot.goal", Some(line));
}

#[test]
fn syntax_errors_and_missing_keys_are_located() {
    let (text, line) = edit("duration", "duration == 20.0");
    let (_, message) = error(&text);
    assert!(message.starts_with(&format!("{FILE}:{line}:")), "{message}");
    let (text, line) = edit("[camera]", "[camera");
    let (_, message) = error(&text);
    assert!(message.starts_with(&format!("{FILE}:{line}:")), "{message}");
    let (text, _) = edit("duration", "");
    let (_, message) = error(&text);
    assert_names(&message, "duration", None);
    assert!(message.contains("missing field"), "{message}");
    let (text, _) = edit("max_v", "");
    let (_, message) = error(&text);
    assert_names(&message, "controller.max_v", None);
}

#[test]
fn an_unreadable_file_names_its_path() {
    let err = Scenario::from_file(std::path::Path::new("/no/such/scenario.toml")).unwrap_err();
    assert!(matches!(err, SimError::Io { .. }));
    assert!(err.to_string().contains("/no/such/scenario.toml"), "{err}");
}
