//! The repository carries its own references: every citation of the math reference in a
//! tracked text file (the word `math`, then `§N` or `§N.M`, possibly chained with `, §`,
//! `; §`, ` and §` or a range `–`, possibly across a line break of a comment; or `eq. N.M`,
//! `eq. (N.M)`) names a numbered heading or an equation label of `book/src/math.md`; every
//! citation of the architecture chapter (the word `architecture`, a comma, then a heading in
//! double quotes) names a heading of `book/src/architecture.md`; and no tracked file points
//! at the team's private notes outside the repository.
//!
//! Conventions of `book/src/math.md` that this test relies on:
//! - a section is a heading whose first word is its number: `## 7. Numerical schemes`,
//!   `### 7.4 Orders`;
//! - an equation label is `(N.M)` ending a line inside a fenced code block.
//!
//! The paper's own sections ("the paper's §3.3.1", "its §2") are not citations of the math
//! reference: only a `§` introduced by the word `math` counts.

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};
use std::process::Command;

/// The word that introduces a citation of the math reference. Kept out of this file's
/// literal text next to a `§`, so that the examples below are not scanned as citations.
const WORD: &str = "math";

/// What no tracked file may contain: the names of the team's private working notes and the
/// folder they live in, outside the repository. Built with `concat!` so that this file does
/// not contain them either.
const FORBIDDEN: [&str; 3] = [
    concat!("MATH", ".md"),
    concat!("DESIGN", ".md"),
    concat!("..", "/shared"),
];

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// The repository's text files (path relative to the root, contents): the files git tracks
/// plus the untracked ones it does not ignore (a file being added is checked before it is
/// committed); without git, every file under the root but `target/` and `.git/`. Files that
/// are not UTF-8 (binary) are skipped.
fn text_files() -> Vec<(String, String)> {
    let root = root();
    let listed = Command::new("git")
        .arg("-C")
        .arg(&root)
        .args([
            "ls-files",
            "-z",
            "--cached",
            "--others",
            "--exclude-standard",
        ])
        .output()
        .ok()
        .filter(|o| o.status.success())
        .map(|o| {
            String::from_utf8_lossy(&o.stdout)
                .split('\0')
                .filter(|p| !p.is_empty())
                .map(String::from)
                .collect::<Vec<_>>()
        });
    let paths = listed.unwrap_or_else(|| {
        let mut paths = Vec::new();
        walk(&root, &root, &mut paths);
        paths
    });
    let mut files: Vec<(String, String)> = paths
        .into_iter()
        .filter_map(|path| {
            let bytes = std::fs::read(root.join(&path)).ok()?;
            String::from_utf8(bytes).ok().map(|text| (path, text))
        })
        .collect();
    files.sort();
    files.dedup_by(|a, b| a.0 == b.0);
    files
}

fn walk(root: &Path, dir: &Path, out: &mut Vec<String>) {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return;
    };
    for entry in entries.flatten() {
        let path = entry.path();
        let name = entry.file_name();
        if path.is_dir() {
            if name != "target" && name != ".git" {
                walk(root, &path, out);
            }
        } else if let Ok(relative) = path.strip_prefix(root) {
            out.push(relative.to_string_lossy().into_owned());
        }
    }
}

/// A file's lines joined into one text, each line without its indentation, its comment
/// prefix (`//!`, `///`, `//`, `#`) and a string continuation `\` at its end, so that a
/// citation broken across lines of a doc comment reads as one; with the byte offset where
/// each line starts, for line numbers.
struct Joined {
    text: String,
    starts: Vec<usize>,
}

impl Joined {
    fn new(contents: &str) -> Joined {
        let mut text = String::with_capacity(contents.len());
        let mut starts = Vec::new();
        for line in contents.lines() {
            starts.push(text.len());
            let mut l = line.trim_start();
            for prefix in ["//!", "///", "//"] {
                if let Some(rest) = l.strip_prefix(prefix) {
                    l = rest;
                    break;
                }
            }
            let l = l.trim_start_matches('#').trim();
            let l = l.strip_suffix('\\').unwrap_or(l).trim_end();
            text.push_str(l);
            text.push(' ');
        }
        Joined { text, starts }
    }

    /// The 1-based line of byte offset `at`.
    fn line(&self, at: usize) -> usize {
        self.starts.partition_point(|&s| s <= at)
    }
}

/// A section or equation number at the start of `s` (`7`, `7.4`, `3.3.1`: digits separated
/// by single dots, the dot always followed by a digit), and the rest of `s`.
fn number(s: &str) -> Option<(&str, &str)> {
    let bytes = s.as_bytes();
    let mut end = 0;
    loop {
        let start = end;
        while end < bytes.len() && bytes[end].is_ascii_digit() {
            end += 1;
        }
        if end == start {
            return None;
        }
        if end + 1 < bytes.len() && bytes[end] == b'.' && bytes[end + 1].is_ascii_digit() {
            end += 1;
        } else {
            return Some((&s[..end], &s[end..]));
        }
    }
}

/// What a citation refers to.
#[derive(Debug, Clone, PartialEq, Eq, PartialOrd, Ord)]
enum Target {
    /// A numbered heading of the math reference.
    Section(String),
    /// An equation label of the math reference.
    Equation(String),
    /// A heading of the architecture chapter.
    Architecture(String),
}

/// Every citation in `text` (already [`Joined`]), with the byte offset of the number or
/// heading it cites.
fn citations(text: &str) -> Vec<(usize, Target)> {
    let mut found = Vec::new();
    for (at, _) in text.match_indices(WORD) {
        let before = text[..at].chars().next_back();
        if before.is_some_and(|c| c.is_alphanumeric() || c == '_') {
            continue;
        }
        let after = &text[at + WORD.len()..];
        let rest = after.trim_start();
        if rest.len() == after.len() {
            continue; // not a separate word
        }
        if let Some(mut s) = rest.strip_prefix('§') {
            // A chain: §N, then `, §N`, `; §N`, ` and §N` or a range `–N` / `–§N`.
            while let Some((n, tail)) = number(s) {
                found.push((text.len() - s.len(), Target::Section(n.to_string())));
                let t = tail.trim_start();
                let next = if let Some(r) = t.strip_prefix(['–', '-']) {
                    let r = r.trim_start();
                    Some(r.strip_prefix('§').unwrap_or(r))
                } else {
                    t.strip_prefix([',', ';'])
                        .or_else(|| t.strip_prefix("and "))
                        .and_then(|r| r.trim_start().strip_prefix('§'))
                };
                match next {
                    Some(r) => s = r,
                    None => break,
                }
            }
        } else if let Some(r) = rest.strip_prefix("eq") {
            let r = r.strip_prefix('.').unwrap_or(r).trim_start();
            let r = r.strip_prefix('(').unwrap_or(r);
            if let Some((n, _)) = number(r) {
                found.push((text.len() - r.len(), Target::Equation(n.to_string())));
            }
        }
    }
    let needle = "architecture, \"";
    for (at, _) in text.match_indices(needle) {
        let rest = &text[at + needle.len()..];
        if let Some(end) = rest.find('"') {
            found.push((
                at + needle.len(),
                Target::Architecture(rest[..end].to_string()),
            ));
        }
    }
    found
}

/// The lines of `text` outside fenced code blocks, and those inside them.
fn split_fences(text: &str) -> (Vec<&str>, Vec<&str>) {
    let (mut prose, mut code) = (Vec::new(), Vec::new());
    let mut fenced = false;
    for line in text.lines() {
        if line.trim_start().starts_with("```") {
            fenced = !fenced;
        } else if fenced {
            code.push(line);
        } else {
            prose.push(line);
        }
    }
    (prose, code)
}

/// The headings of a Markdown text: `(level, text)`, code blocks skipped.
fn headings(text: &str) -> Vec<(usize, String)> {
    split_fences(text)
        .0
        .into_iter()
        .filter(|l| l.starts_with('#'))
        .map(|l| {
            let level = l.chars().take_while(|&c| c == '#').count();
            (level, l[level..].trim().to_string())
        })
        .collect()
}

/// The numbered sections and the equation labels of the math reference.
struct MathReference {
    sections: BTreeSet<String>,
    labels: BTreeSet<String>,
    problems: Vec<String>,
}

impl MathReference {
    fn parse(text: &str) -> MathReference {
        let mut reference = MathReference {
            sections: BTreeSet::new(),
            labels: BTreeSet::new(),
            problems: Vec::new(),
        };
        for (level, heading) in headings(text) {
            let first = heading.split_whitespace().next().unwrap_or("");
            let first = first.strip_suffix('.').unwrap_or(first);
            let Some((n, "")) = number(first) else {
                continue;
            };
            let depth = n.split('.').count();
            if level != depth + 1 {
                reference.problems.push(format!(
                    "heading `{heading}`: section {n} should be a level-{} heading",
                    depth + 1
                ));
            }
            if let Some((parent, _)) = n.rsplit_once('.')
                && !reference.sections.contains(parent)
            {
                reference.problems.push(format!(
                    "section {n} comes before (or without) section {parent}"
                ));
            }
            if !reference.sections.insert(n.to_string()) {
                reference
                    .problems
                    .push(format!("section {n} appears twice"));
            }
        }
        for line in split_fences(text).1 {
            let line = line.trim_end();
            let Some(open) = line.rfind('(') else {
                continue;
            };
            let Some(inside) = line[open + 1..].strip_suffix(')') else {
                continue;
            };
            let spaced = line[..open].ends_with(char::is_whitespace) || open == 0;
            if let (true, Some((n, ""))) = (spaced, number(inside))
                && n.contains('.')
                && !reference.labels.insert(n.to_string())
            {
                reference
                    .problems
                    .push(format!("equation ({n}) is labelled twice"));
            }
        }
        reference
    }

    fn resolves(&self, target: &Target) -> bool {
        match target {
            Target::Section(n) => self.sections.contains(n),
            Target::Equation(n) => self.labels.contains(n),
            Target::Architecture(_) => false,
        }
    }
}

fn read(relative: &str) -> String {
    std::fs::read_to_string(root().join(relative))
        .unwrap_or_else(|e| panic!("cannot read {relative}: {e}"))
}

/// Every unresolved citation of `files`, as `path:line: message`, and the number found.
fn unresolved(
    files: &[(String, String)],
    math: &MathReference,
    architecture: &BTreeSet<String>,
) -> (Vec<String>, usize) {
    let mut problems = Vec::new();
    let mut count = 0;
    for (path, contents) in files {
        let joined = Joined::new(contents);
        for (at, target) in citations(&joined.text) {
            count += 1;
            let ok = match &target {
                Target::Architecture(name) => architecture.contains(name),
                other => math.resolves(other),
            };
            if !ok {
                let what = match &target {
                    Target::Section(n) => {
                        format!("{WORD} §{n}: no section {n} in book/src/math.md")
                    }
                    Target::Equation(n) => {
                        format!("{WORD} eq. {n}: no equation labelled ({n}) in book/src/math.md")
                    }
                    Target::Architecture(name) => format!(
                        "architecture, \"{name}\": no such heading in book/src/architecture.md"
                    ),
                };
                problems.push(format!("{path}:{}: {what}", joined.line(at)));
            }
        }
    }
    (problems, count)
}

#[test]
fn every_math_and_architecture_citation_resolves() {
    let math = MathReference::parse(&read("book/src/math.md"));
    assert!(
        math.problems.is_empty(),
        "book/src/math.md:\n{}",
        math.problems.join("\n")
    );
    let architecture: BTreeSet<String> = headings(&read("book/src/architecture.md"))
        .into_iter()
        .map(|(_, text)| text)
        .collect();
    let files = text_files();
    let (problems, count) = unresolved(&files, &math, &architecture);
    println!(
        "{count} citations in {} files; {} sections and {} equation labels in the math reference",
        files.len(),
        math.sections.len(),
        math.labels.len()
    );
    assert!(
        problems.is_empty(),
        "{} citation(s) do not resolve:\n{}",
        problems.len(),
        problems.join("\n")
    );
    // The sources cite the reference about 150 times: finding far fewer means the scan
    // missed the files, not that the citations went away.
    assert!(
        count >= 100,
        "only {count} citations found: is the file list empty?"
    );
}

#[test]
fn nothing_points_at_the_private_notes() {
    let files = text_files();
    assert!(files.len() > 50, "only {} text files listed", files.len());
    let mut found = Vec::new();
    for (path, contents) in &files {
        for (i, line) in contents.lines().enumerate() {
            for needle in FORBIDDEN {
                if line.contains(needle) {
                    found.push(format!("{path}:{}: `{needle}`", i + 1));
                }
            }
        }
    }
    assert!(
        found.is_empty(),
        "the repository must carry its own references (book/src/math.md, \
         book/src/architecture.md), not point outside it:\n{}",
        found.join("\n")
    );
}

#[test]
fn the_book_lists_both_references() {
    let summary = read("book/src/SUMMARY.md");
    for chapter in ["(math.md)", "(architecture.md)"] {
        assert!(
            summary.contains(chapter),
            "book/src/SUMMARY.md lacks {chapter}"
        );
    }
}

/// The scanner on made-up text: chains, ranges, line breaks inside doc comments, both
/// equation forms, the paper's own sections ignored, and a citation that does not resolve
/// reported at its line.
#[test]
fn the_scanner_reads_chains_ranges_and_line_breaks() {
    let reference = "## 1. One\n### 1.1 A\n### 1.2 B\n## 2. Two\n### 2.1 C\n\n\
                     ```text\nx = y          (1.2)\n```\n\n# Not a section\n";
    let math = MathReference::parse(reference);
    assert!(math.problems.is_empty(), "{:?}", math.problems);
    assert_eq!(
        math.sections.iter().map(String::as_str).collect::<Vec<_>>(),
        ["1", "1.1", "1.2", "2", "2.1"]
    );
    assert_eq!(
        math.labels.iter().map(String::as_str).collect::<Vec<_>>(),
        ["1.2"]
    );
    let source = "/// the rows (CITE §1.1, §1.2 and §2; CITE §1.1–1.2, CITE §1–§2.1).\n\
                  /// Broken across lines (CITE\n\
                  /// §2.1, §2).\n\
                  //! CITE eq. 1.2 and CITE eq. (1.2); the paper's §3.3.1 and its §9 are not ours.\n\
                  \"a string continued (CITE \\\n     §1.2)\"\n\
                  # aftermath §7 is no citation\n\
                  // CITE §2.1, then CITE §9.9 does not exist\n"
        .replace("CITE", WORD);
    let joined = Joined::new(&source);
    let sections: Vec<String> = citations(&joined.text)
        .into_iter()
        .map(|(_, t)| match t {
            Target::Section(n) => n,
            Target::Equation(n) => format!("eq {n}"),
            Target::Architecture(n) => format!("arch {n}"),
        })
        .collect();
    assert_eq!(
        sections,
        [
            "1.1", "1.2", "2", "1.1", "1.2", "1", "2.1", "2.1", "2", "eq 1.2", "eq 1.2", "1.2",
            "2.1", "9.9"
        ]
    );
    let files = vec![("made-up.rs".to_string(), source)];
    let (problems, count) = unresolved(&files, &math, &BTreeSet::new());
    assert_eq!(count, 14);
    assert_eq!(
        problems,
        [format!(
            "made-up.rs:8: {WORD} §9.9: no section 9.9 in book/src/math.md"
        )]
    );
    // An architecture citation names a heading exactly.
    let text = Joined::new("/// (architecture, \"Command\n/// line\")").text;
    let architecture = BTreeSet::from(["Command line".to_string()]);
    let files = vec![("a.rs".to_string(), text)];
    assert_eq!(
        unresolved(&files, &math, &architecture).0,
        Vec::<String>::new()
    );
    assert_eq!(unresolved(&files, &math, &BTreeSet::new()).0.len(), 1);
}
