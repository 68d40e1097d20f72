//! Every relative link of the book, the README and the scenario schema leads somewhere: to a
//! file of the repository and, with a `#fragment`, to a heading of that file (GitHub's and
//! mdBook's anchor of the heading: lower case, punctuation dropped, spaces as hyphens).

use std::path::{Path, PathBuf};

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// The documents checked: the book's chapters and the top-level guides.
fn documents() -> Vec<PathBuf> {
    let mut files: Vec<PathBuf> = std::fs::read_dir(root().join("book/src"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "md"))
        .collect();
    for extra in [
        "README.md",
        "scenarios/README.md",
        "scenarios/replay-example/README.md",
    ] {
        files.push(root().join(extra));
    }
    files.sort();
    files
}

/// The text outside fenced code blocks.
fn prose(text: &str) -> String {
    let mut out = String::new();
    let mut fenced = false;
    for line in text.lines() {
        if line.trim_start().starts_with("```") {
            fenced = !fenced;
            continue;
        }
        if !fenced {
            out.push_str(line);
            out.push('\n');
        }
    }
    out
}

/// The targets of the inline links `[text](target)` of `text`.
fn links(text: &str) -> Vec<String> {
    let mut out = Vec::new();
    let mut rest = text;
    while let Some(at) = rest.find("](") {
        let after = &rest[at + 2..];
        match after.find(')') {
            Some(end) => {
                out.push(after[..end].to_string());
                rest = &after[end..];
            }
            None => break,
        }
    }
    out
}

/// The anchors of a Markdown file's headings.
fn anchors(text: &str) -> Vec<String> {
    prose(text)
        .lines()
        .filter_map(|l| l.strip_prefix('#'))
        .map(|h| {
            h.trim_start_matches('#')
                .trim()
                .to_lowercase()
                .chars()
                .filter_map(|c| match c {
                    ' ' => Some('-'),
                    c if c.is_alphanumeric() || c == '-' || c == '_' => Some(c),
                    _ => None,
                })
                .collect()
        })
        .collect()
}

fn broken(document: &Path) -> Vec<String> {
    let text = std::fs::read_to_string(document).unwrap();
    let dir = document.parent().unwrap();
    let mut problems = Vec::new();
    for target in links(&prose(&text)) {
        if target.starts_with("http://") || target.starts_with("https://") {
            continue;
        }
        let (path, fragment) = match target.split_once('#') {
            Some((p, f)) => (p, Some(f)),
            None => (target.as_str(), None),
        };
        let file = if path.is_empty() {
            document.to_path_buf()
        } else {
            dir.join(path)
        };
        if !file.exists() {
            problems.push(format!("{}: `{target}`: no such file", document.display()));
            continue;
        }
        if let Some(fragment) = fragment {
            let heads = anchors(&std::fs::read_to_string(&file).unwrap_or_default());
            if !heads.iter().any(|a| a == fragment) {
                problems.push(format!(
                    "{}: `{target}`: no such heading",
                    document.display()
                ));
            }
        }
    }
    problems
}

#[test]
fn every_relative_link_of_the_docs_resolves() {
    let problems: Vec<String> = documents().iter().flat_map(|d| broken(d)).collect();
    assert!(
        problems.is_empty(),
        "broken links:\n{}",
        problems.join("\n")
    );
}

#[test]
fn the_checker_finds_a_broken_link_and_a_missing_heading() {
    let dir = tempfile::tempdir().unwrap();
    let page = dir.path().join("page.md");
    std::fs::write(
        &page,
        "# Title here\n\n[ok](#title-here) [file](page.md) [gone](nowhere.md) [bad](#nope)\n\
         ```\n[in code](ignored.md)\n```\n",
    )
    .unwrap();
    let problems = broken(&page);
    assert_eq!(problems.len(), 2, "{problems:?}");
    assert!(problems[0].contains("nowhere.md") && problems[1].contains("#nope"));
}
