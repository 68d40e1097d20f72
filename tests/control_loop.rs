//! The book's chapter "In the control loop" shows the program's own output: its table is
//! what `cargo run --example control_loop` prints, `docs/figures/control-loop.svg` is what
//! it writes (regenerate it with `VISLINK_BLESS=1 cargo test --test integration
//! control_loop`), and its code listings are the example's lines. The loop itself is checked
//! too: images fused at their exposure time keep the features at the exact world's, fused at
//! their arrival they are off by the motion over the latency.

#[allow(dead_code)]
#[path = "../examples/control_loop/simulation.rs"]
mod simulation;

use simulation::{Handling, Run, Settings};
use std::path::PathBuf;
use std::sync::OnceLock;

/// The three loops of the chapter, run once for every test.
fn runs() -> &'static [Run] {
    static RUNS: OnceLock<Vec<Run>> = OnceLock::new();
    RUNS.get_or_init(|| {
        Handling::ALL
            .iter()
            .map(|&h| simulation::run(&Settings::default(), h).expect("the loop runs"))
            .collect()
    })
}

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn chapter() -> String {
    std::fs::read_to_string(root().join("book/src/control-loop.md")).unwrap()
}

#[test]
fn late_images_at_their_exposure_time_keep_the_loop_on_the_exact_world() {
    let runs = runs();
    let worst = |run: &Run| {
        run.error
            .iter()
            .copied()
            .filter(|e| e.is_finite())
            .fold(0.0, f64::max)
    };
    let (exposure, arrival, hold) = (worst(&runs[0]), worst(&runs[1]), worst(&runs[2]));
    assert!(exposure < 1e-6, "at the exposure time: {exposure:e} px");
    assert!(arrival > 1.0, "at the arrival time: {arrival} px");
    assert!(hold > arrival, "held: {hold} px against {arrival} px");
    assert!(
        runs[0].late_image_times.len() > 300,
        "every image arrives late"
    );
    let last = runs[0].task_error.last().unwrap();
    assert!(
        *last < simulation::TOLERANCE_PX,
        "the task converges: {last} px"
    );
}

#[test]
fn the_chapters_table_is_the_programs_output() {
    let fresh = simulation::table(&Settings::default(), runs());
    let chapter = chapter();
    // The chapter's table: the run of table lines from its header on.
    let kept: Vec<&str> = chapter
        .lines()
        .skip_while(|l| !l.starts_with("| features from |"))
        .take_while(|l| l.starts_with('|'))
        .collect();
    let fresh: Vec<&str> = fresh.lines().collect();
    assert_eq!(
        kept, fresh,
        "book/src/control-loop.md's table is not what `cargo run --example control_loop` \
         prints now (paste its table)"
    );
}

#[test]
fn the_committed_figure_is_the_programs_output() {
    let fresh = simulation::figure(&Settings::default(), runs()).unwrap();
    let path = root().join("docs/figures/control-loop.svg");
    if std::env::var_os("VISLINK_BLESS").is_some() {
        std::fs::write(&path, &fresh).unwrap();
    }
    let kept = std::fs::read_to_string(&path).unwrap_or_default();
    assert!(
        kept == fresh,
        "{} is not what `cargo run --example control_loop -- --out docs/figures` writes now; \
         regenerate with `VISLINK_BLESS=1 cargo test --test integration control_loop`",
        path.display()
    );
}

/// The lines of `text` with their indentation removed.
fn trimmed(text: &str) -> Vec<&str> {
    text.lines().map(str::trim).collect()
}

/// Every `rust,ignore` listing of the chapter is a run of consecutive lines of the example
/// (indentation aside): the chapter cannot show code the example does not compile.
#[test]
fn the_chapters_listings_are_the_examples_lines() {
    let chapter = chapter();
    let mut source = String::new();
    for file in ["main.rs", "simulation.rs"] {
        source +=
            &std::fs::read_to_string(root().join("examples/control_loop").join(file)).unwrap();
    }
    let source = trimmed(&source);
    let mut listings = 0;
    let mut rest = chapter.as_str();
    while let Some(at) = rest.find("```rust,ignore\n") {
        let body = &rest[at + "```rust,ignore\n".len()..];
        let end = body.find("```\n").expect("a closed listing");
        let listing = trimmed(&body[..end]);
        assert!(
            source
                .windows(listing.len())
                .any(|w| w == listing.as_slice()),
            "a listing of book/src/control-loop.md is not in examples/control_loop/:\n{}",
            listing.join("\n")
        );
        listings += 1;
        rest = &body[end..];
    }
    assert!(listings >= 3, "{listings} listings");
}
