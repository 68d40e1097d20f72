//! The README's figures and tables are the program's own output: `docs/figures/*.svg` must
//! equal what `vislink --out DIR` writes for the bundled paper scenario (regenerate them with
//! `VISLINK_BLESS=1 cargo test --test integration readme`), and the accuracy tables (the
//! paper's experiment, the ellipse and the moments) and the figures the text quotes from
//! them must be what `vislink` and `vislink simulate scenarios/{ellipse,moments}.toml`
//! print now (paste the command's tables).

use std::path::PathBuf;
use std::sync::OnceLock;

/// What `vislink --out DIR` prints (its tables), and the figures it writes, read back:
/// run once for the figures' and the tables' tests.
fn paper_output() -> &'static (String, Vec<(String, String)>) {
    static OUTPUT: OnceLock<(String, Vec<(String, String)>)> = OnceLock::new();
    OUTPUT.get_or_init(|| {
        let dir = std::env::temp_dir().join(format!("vislink-readme-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        let args = vec!["--out".to_string(), dir.display().to_string()];
        let mut table = Vec::new();
        vislink_cli::run(&args, &mut table).expect("the paper scenario runs");
        let figures = FIGURES
            .iter()
            .map(|(written, _)| {
                let text = std::fs::read_to_string(dir.join(written)).unwrap();
                (written.to_string(), text)
            })
            .collect();
        let _ = std::fs::remove_dir_all(&dir);
        (String::from_utf8(table).unwrap(), figures)
    })
}

/// What `vislink ARGS` prints.
fn printed(args: &[&str]) -> String {
    let args: Vec<String> = args.iter().map(|a| a.to_string()).collect();
    let mut out = Vec::new();
    vislink_cli::run(&args, &mut out).unwrap_or_else(|e| panic!("vislink {args:?}: {e}"));
    String::from_utf8(out).unwrap()
}

/// What `vislink simulate scenarios/ellipse.toml` prints, run once for two tests.
fn ellipse_output() -> &'static str {
    static OUTPUT: OnceLock<String> = OnceLock::new();
    OUTPUT.get_or_init(|| printed(&["simulate", &scenario_file("ellipse")]))
}

/// A bundled scenario file, as the README's commands name it.
fn scenario_file(name: &str) -> String {
    format!("{}/scenarios/{name}.toml", env!("CARGO_MANIFEST_DIR"))
}

/// The Markdown tables of `text`: the runs of consecutive lines that start with `| ` or
/// `|-` (not a line of text that opens with `|E_i − Ẽ_i|`).
fn tables(text: &str) -> Vec<Vec<&str>> {
    let mut out: Vec<Vec<&str>> = Vec::new();
    let mut previous_was_row = false;
    for line in text.lines() {
        let row = line.starts_with("| ") || line.starts_with("|-");
        if row && !previous_was_row {
            out.push(Vec::new());
        }
        if row {
            out.last_mut().unwrap().push(line);
        }
        previous_was_row = row;
    }
    out
}

fn readme() -> String {
    std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/README.md")).unwrap()
}

/// The README's text under the heading `heading` (a whole heading line), up to the next
/// heading of any level.
fn section<'a>(readme: &'a str, heading: &str) -> &'a str {
    let start = readme
        .find(&format!("\n{heading}\n"))
        .unwrap_or_else(|| panic!("README.md has no heading `{heading}`"))
        + heading.len()
        + 2;
    let end = readme[start..]
        .find("\n#")
        .map_or(readme.len(), |i| start + i);
    &readme[start..end]
}

/// Asserts that `kept` (a README table) is `fresh` (the program's), row for row, naming
/// every row that differs.
fn assert_table(what: &str, kept: &[&str], fresh: &[&str], command: &str) {
    let differ: Vec<String> = (0..kept.len().max(fresh.len()))
        .filter(|&i| kept.get(i) != fresh.get(i))
        .map(|i| {
            format!(
                "row {i}:\n  README:  {}\n  program: {}",
                kept.get(i).unwrap_or(&"(none)"),
                fresh.get(i).unwrap_or(&"(none)")
            )
        })
        .collect();
    assert!(
        differ.is_empty(),
        "README.md's {what} table is not what `{command}` prints now (paste the command's \
         table):\n{}",
        differ.join("\n")
    );
}

/// The number in column `column` (0 = the row's name) of the row named `name` of `table`.
fn cell(table: &[&str], name: &str, column: usize) -> f64 {
    let row = table
        .iter()
        .find(|r| r.split('|').nth(1).map(str::trim) == Some(name))
        .unwrap_or_else(|| panic!("no row `{name}` in {table:?}"));
    let text = row.split('|').nth(column + 1).unwrap().trim();
    text.parse()
        .unwrap_or_else(|_| panic!("`{text}` in row `{name}` is not a number"))
}

/// The README's main table ("A result") is `vislink`'s, exactly.
#[test]
fn readme_result_table_is_the_programs_output() {
    let (printed, _) = paper_output();
    let fresh = tables(printed);
    assert_eq!(fresh.len(), 1, "{printed}");
    let readme = readme();
    let kept = tables(section(&readme, "## A result"));
    assert_eq!(kept.len(), 1, "one table under \"A result\"");
    assert_table("result", &kept[0], &fresh[0], "vislink");
}

/// The calibrated-camera table ("Through a real lens") is what
/// `vislink simulate --bundled paper-distorted` prints, exactly.
#[test]
fn readme_calibrated_camera_table_is_the_programs_output() {
    let text = printed(&["simulate", "--bundled", "paper-distorted"]);
    let fresh = tables(&text);
    assert_eq!(fresh.len(), 1, "{text}");
    let readme = readme();
    let kept = tables(section(&readme, "### Through a real lens"));
    assert_eq!(kept.len(), 1, "one table under \"Through a real lens\"");
    assert_table(
        "calibrated camera",
        &kept[0],
        &fresh[0],
        "vislink simulate --bundled paper-distorted",
    );
}

/// The ellipse and moments tables (the paper's Tables 2 and 3) are what
/// `vislink simulate scenarios/{ellipse,moments}.toml` prints, exactly; both print the
/// points' table of the main result first (the same task).
#[test]
fn readme_ellipse_and_moments_tables_are_the_programs_output() {
    let readme = readme();
    let main = &tables(section(&readme, "## A result"))[0];
    let kept = tables(section(
        &readme,
        "### Ellipses and moments (the paper's Tables 2 and 3)",
    ));
    assert_eq!(kept.len(), 2, "the ellipse and the moments tables");
    for (name, kept) in [("ellipse", &kept[0]), ("moments", &kept[1])] {
        let file = scenario_file(name);
        let command = format!("vislink simulate scenarios/{name}.toml");
        let text = match name {
            "ellipse" => ellipse_output().to_string(),
            _ => printed(&["simulate", &file]),
        };
        let fresh = tables(&text);
        assert_eq!(fresh.len(), 2, "{text}");
        assert_table(&format!("{name}'s points"), main, &fresh[0], &command);
        assert_table(name, kept, &fresh[1], &command);
    }
}

/// The figures the text quotes from the tables (and from `vislink --bundled slow-camera`,
/// whose table the README does not show) are the program's, at the precision quoted.
#[test]
fn readme_quoted_figures_are_the_programs_output() {
    let readme = readme();
    let mut quoted = Vec::new();
    // The main result: the exact solver's run against the run with an image at every step.
    let (paper, _) = paper_output();
    let paper = &tables(paper)[0];
    quoted.push(format!(
        "camera never failed ({:.1e}\npx)",
        cell(paper, "exact", 6)
    ));
    // The ellipse: max E5, re-fit against Algorithm 1.
    let ellipse = &tables(ellipse_output())[1];
    // Column `column` of the row of `scheme` and `route` (1 = std E1, 2 = max E1, ...).
    let at = |scheme: &str, route: &str, column: usize| {
        let row = ellipse
            .iter()
            .find(|r| r.starts_with(&format!("| {scheme} | {route} |")))
            .unwrap_or_else(|| panic!("no row {scheme}, {route}"));
        let text = row.split('|').nth(column + 2).unwrap().trim();
        text.parse::<f64>().unwrap()
    };
    let max_e5 = |scheme: &str, route: &str| at(scheme, route, 10);
    quoted.push(format!(
        "(Euler {:.0} against {:.0} px², RK4 {:.1e}\nagainst {:.1e}, ABM4 {:.1e} against {:.1e}, BDF4 {:.1e} against {:.1e}), and on E1 for\n\
         Euler ({:.1e} against {:.1e})",
        max_e5("euler", "re-fit"),
        max_e5("euler", "Algorithm 1"),
        max_e5("rk4", "re-fit"),
        max_e5("rk4", "Algorithm 1"),
        max_e5("abm4", "re-fit"),
        max_e5("abm4", "Algorithm 1"),
        max_e5("bdf4", "re-fit"),
        max_e5("bdf4", "Algorithm 1"),
        at("euler", "re-fit", 2),
        at("euler", "Algorithm 1", 2),
    ));
    quoted.push(format!(
        "ε_El falls from {:.1} to {:.0e} px² for\nEuler",
        at("euler", "Algorithm 1", 12),
        at("euler", "re-fit", 12),
    ));
    // The slow camera: RK4 refreshed every period against the held frame.
    let slow = printed(&["--bundled", "slow-camera"]);
    let slow = &tables(&slow)[0];
    let hold = "hold (no reconstruction)";
    quoted.push(format!(
        "the features the controller uses within {:.1e} px of the truth and the task on the\n\
         full-rate trajectory (max ‖s − s_ref‖ = {:.1e} px); holding the last frame is up to\n\
         {:.1} px off and strays {:.1} px from that trajectory.",
        cell(slow, "rk4", 2),
        cell(slow, "rk4", 6),
        cell(slow, hold, 2),
        cell(slow, hold, 6),
    ));
    quoted.push(format!(
        "error is even slightly smaller, {:.2} px against {:.2} px,",
        cell(slow, hold, 5),
        cell(slow, "rk4", 5),
    ));
    let missing: Vec<String> = quoted
        .into_iter()
        .filter(|text| !readme.contains(text.as_str()))
        .collect();
    assert!(
        missing.is_empty(),
        "README.md does not quote the program's figures; expected:\n{}",
        missing.join("\n")
    );
}

/// (file written by `--out`, file committed under docs/figures/)
const FIGURES: [(&str, &str); 2] = [
    ("path.svg", "paper-path.svg"),
    ("reconstruction-error.svg", "paper-reconstruction-error.svg"),
];

#[test]
fn readme_figures_are_the_programs_output() {
    let (_, written_figures) = paper_output();
    let figures = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("docs/figures");
    let bless = std::env::var_os("VISLINK_BLESS").is_some();
    for ((written, committed), (name, fresh)) in FIGURES.iter().zip(written_figures) {
        assert_eq!(written, name);
        let path = figures.join(committed);
        if bless {
            std::fs::write(&path, fresh).unwrap();
        }
        let kept = std::fs::read_to_string(&path).unwrap_or_default();
        assert!(
            kept == *fresh,
            "{} is not what `vislink --out` writes now; regenerate with \
             `VISLINK_BLESS=1 cargo test --test integration readme`",
            path.display()
        );
    }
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
