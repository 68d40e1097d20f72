//! The tutorials compile in a user's own crate, outside the workspace, with the
//! `[dependencies]` lines of the getting-started chapter: the library code of the custom
//! feature, robot and integrator chapters, and the worked plug-in example, are written into
//! a fresh crate that depends on `vislink` by path, and built.

use std::path::Path;
use std::process::Command;

/// The Rust blocks of a chapter that define items (those ending in `# fn main() {}`), with
/// their hidden lines shown, as a user would paste them.
fn library_blocks(chapter: &str) -> Vec<String> {
    let mut blocks = Vec::new();
    let mut current: Option<Vec<String>> = None;
    for line in chapter.lines() {
        match (&mut current, line.trim_end()) {
            (None, "```rust") => current = Some(Vec::new()),
            (Some(block), "```") => {
                if block.iter().any(|l| l == "fn main() {}") {
                    let body: Vec<String> =
                        block.drain(..).filter(|l| l != "fn main() {}").collect();
                    blocks.push(body.join("\n"));
                }
                current = None;
            }
            (Some(block), text) => {
                let shown = text
                    .strip_prefix("# ")
                    .or_else(|| (text == "#").then_some(""))
                    .unwrap_or(text);
                block.push(shown.to_string());
            }
            (None, _) => {}
        }
    }
    blocks
}

#[test]
fn the_tutorials_build_in_a_crate_of_their_own() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let exe = std::env::current_exe().unwrap();
    let profile_dir = exe.parent().and_then(|deps| deps.parent()).unwrap();
    let target_dir = profile_dir.parent().unwrap();
    let release = profile_dir.ends_with("release");
    let krate = target_dir.join("user-crate");
    std::fs::create_dir_all(krate.join("src")).unwrap();

    let mut lib = String::from("//! The book's tutorials, pasted into a user's crate.\n");
    for (module, chapter) in [
        ("custom_feature", "custom-feature.md"),
        ("adding_a_robot", "adding-a-robot.md"),
        ("swapping_integrators", "swapping-integrators.md"),
    ] {
        let text = std::fs::read_to_string(root.join("book/src").join(chapter)).unwrap();
        let blocks = library_blocks(&text);
        assert_eq!(blocks.len(), 1, "{chapter}: one library block expected");
        lib += &format!(
            "\n#[allow(missing_docs, dead_code, clippy::all)]\npub mod {module} {{\n{}\n}}\n",
            blocks[0]
        );
    }
    lib += "\n#[allow(missing_docs, dead_code, clippy::all)]\n#[path = \"plugins.rs\"]\npub mod plugins;\n";
    std::fs::write(krate.join("src/lib.rs"), lib).unwrap();
    std::fs::copy(
        root.join("examples/custom_tools/plugins.rs"),
        krate.join("src/plugins.rs"),
    )
    .unwrap();
    // The getting-started chapter's lines, with the path of this clone; an empty
    // `[workspace]` keeps the crate out of any enclosing workspace.
    let manifest = format!(
        "[package]\nname = \"user-crate\"\nversion = \"0.1.0\"\nedition = \"2024\"\n\n\
         [dependencies]\nvislink = {{ path = {:?} }}\n\
         serde = {{ version = \"1\", features = [\"derive\"] }}\n\n[workspace]\n",
        root.display().to_string()
    );
    // The crate resolves its own features, as a user's does (only the facade's normal
    // dependencies, none of the workspace's dev-dependencies), so it shares few compiled
    // dependencies with the tests' build (faer, nalgebra and vislink's crates are built
    // again): matching the workspace's features would hide the very gap this test looks
    // for. It only has to build, so its profile is the quickest: no optimization, no debug
    // information.
    let manifest = format!("{manifest}\n[profile.dev]\ndebug = false\n");
    std::fs::write(krate.join("Cargo.toml"), manifest).unwrap();
    // The workspace's lock file, so that the same versions are resolved without reaching a
    // registry.
    std::fs::copy(root.join("Cargo.lock"), krate.join("Cargo.lock")).unwrap();
    let mut build = Command::new(env!("CARGO"));
    build
        .args(["build", "--offline", "--lib"])
        .current_dir(&krate)
        .env("CARGO_TARGET_DIR", target_dir);
    if release {
        build.arg("--release");
    }
    let output = build.output().unwrap();
    assert!(
        output.status.success(),
        "the user's crate does not build:\n{}",
        String::from_utf8_lossy(&output.stderr)
    );
}
