//! The README's figures are the program's own output: `docs/figures/*.svg` must equal what
//! `vislink --out DIR` writes for the bundled paper scenario. Regenerate them with
//! `VISLINK_BLESS=1 cargo test --test integration readme`.

use std::path::PathBuf;

/// (file written by `--out`, file committed under docs/figures/)
const FIGURES: [(&str, &str); 2] = [
    ("path.svg", "paper-path.svg"),
    ("reconstruction-error.svg", "paper-reconstruction-error.svg"),
];

#[test]
fn readme_figures_are_the_programs_output() {
    let dir = std::env::temp_dir().join(format!("vislink-readme-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let args = vec!["--out".to_string(), dir.display().to_string()];
    let mut table = Vec::new();
    vislink_cli::run(&args, &mut table).expect("the paper scenario runs");
    let figures = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("docs/figures");
    let bless = std::env::var_os("VISLINK_BLESS").is_some();
    for (written, committed) in FIGURES {
        let fresh = std::fs::read_to_string(dir.join(written)).unwrap();
        let path = figures.join(committed);
        if bless {
            std::fs::write(&path, &fresh).unwrap();
        }
        let kept = std::fs::read_to_string(&path).unwrap_or_default();
        assert!(
            kept == fresh,
            "{} is not what `vislink --out` writes now; regenerate with \
             `VISLINK_BLESS=1 cargo test --test integration readme`",
            path.display()
        );
    }
    let _ = std::fs::remove_dir_all(&dir);
}

/// The noise section's figure: the filter's reconstruction with its 1-σ ellipses, what
/// `vislink simulate --bundled noisy --out DIR` writes.
#[test]
fn readme_noise_figure_is_the_programs_output() {
    let dir = std::env::temp_dir().join(format!("vislink-readme-noise-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let args = ["simulate", "--bundled", "noisy", "--out"].map(String::from);
    let mut args = args.to_vec();
    args.push(dir.display().to_string());
    let mut table = Vec::new();
    vislink_cli::run(&args, &mut table).expect("the noisy scenario runs");
    let fresh = std::fs::read_to_string(dir.join("features-ekf.svg")).unwrap();
    let path =
        PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("docs/figures/noisy-features-ekf.svg");
    if std::env::var_os("VISLINK_BLESS").is_some() {
        std::fs::write(&path, &fresh).unwrap();
    }
    let kept = std::fs::read_to_string(&path).unwrap_or_default();
    assert!(
        kept == fresh,
        "{} is not what `vislink simulate --bundled noisy --out` writes now; regenerate with \
         `VISLINK_BLESS=1 cargo test --test integration readme`",
        path.display()
    );
    let _ = std::fs::remove_dir_all(&dir);
}
