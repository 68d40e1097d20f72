//! The architecture chapter's "public face" of every crate names exactly what the crate's root
//! makes public: its public modules and the items it defines or re-exports there.

use std::collections::BTreeSet;
use std::path::Path;

/// The crates whose root the chapter lists, by package name and folder.
const CRATES: &[(&str, &str)] = &[
    ("vislink-core", "foundations/core"),
    ("vislink-integrators", "foundations/integrators"),
    ("vislink-camera", "foundations/camera"),
    ("vislink-io", "foundations/io"),
    ("vislink-features", "plugins/features"),
    ("vislink-robots", "plugins/robots"),
    ("vislink-arm", "plugins/arm"),
    ("vislink-closed-form", "plugins/closed-form"),
    ("vislink-filter", "plugins/filter"),
    ("vislink-registry", "engines/registry"),
    ("vislink-stream", "engines/stream"),
    ("vislink-replay", "engines/replay"),
    ("vislink-sim", "engines/sim"),
    ("vislink-vision", "engines/vision"),
    ("vislink-bag", "engines/bag"),
    ("vislink-cli", "apps/cli"),
    ("vislink", "."),
];

/// `text` without its comments (`//` to the end of the line, doc comments included).
fn code(text: &str) -> String {
    text.lines()
        .map(|l| l.find("//").map_or(l, |k| &l[..k]))
        .collect::<Vec<_>>()
        .join("\n")
}

/// The names a `pub use` tree exports: the last segment of each leaf, or its `as` name;
/// a glob exports `path::*`.
fn use_names(tree: &str, out: &mut BTreeSet<String>) {
    let flat: String = tree.split_whitespace().collect::<Vec<_>>().join(" ");
    // Leaves are split at commas outside braces; a brace group is expanded in place.
    let mut depth = 0;
    let mut start = 0;
    let mut leaves = Vec::new();
    for (k, c) in flat.char_indices() {
        match c {
            '{' => depth += 1,
            '}' => depth -= 1,
            ',' if depth == 0 => {
                leaves.push(&flat[start..k]);
                start = k + 1;
            }
            _ => {}
        }
    }
    leaves.push(&flat[start..]);
    for leaf in leaves {
        let leaf = leaf.trim();
        if leaf.is_empty() {
            continue;
        }
        if let Some(open) = leaf.find('{') {
            let close = leaf.rfind('}').expect("a closed brace group");
            let prefix = leaf[..open].trim_end_matches("::");
            let mut inner = BTreeSet::new();
            use_names(&leaf[open + 1..close], &mut inner);
            for name in inner {
                if name == "self" {
                    out.insert(prefix.rsplit("::").next().unwrap().to_string());
                } else if name == "*" {
                    out.insert(format!("{prefix}::*"));
                } else {
                    out.insert(name);
                }
            }
        } else if let Some((_, alias)) = leaf.split_once(" as ") {
            out.insert(alias.trim().to_string());
        } else if leaf.ends_with("::*") {
            out.insert(leaf.to_string());
        } else {
            out.insert(leaf.rsplit("::").next().unwrap().to_string());
        }
    }
}

/// What the crate root at `lib` makes public: `pub mod` names and the names of its items
/// and `pub use` re-exports.
fn root_face(lib: &str) -> BTreeSet<String> {
    let text = code(lib);
    let mut names = BTreeSet::new();
    let mut rest = text.as_str();
    while let Some(k) = rest.find("pub use ") {
        let tail = &rest[k + 8..];
        let end = tail.find(';').expect("a `pub use` ends with `;`");
        use_names(&tail[..end], &mut names);
        rest = &tail[end..];
    }
    for line in text.lines() {
        // Items at the root's top level only (not methods, nor a module's inline items).
        let words: Vec<&str> = line.split_whitespace().collect();
        if line.starts_with("pub ")
            && words.len() >= 3
            && words[0] == "pub"
            && [
                "mod", "fn", "struct", "enum", "trait", "type", "const", "static",
            ]
            .contains(&words[1])
        {
            let name: String = words[2]
                .chars()
                .take_while(|c| c.is_alphanumeric() || *c == '_')
                .collect();
            names.insert(name);
        }
    }
    names
}

/// The names the chapter lists for `package`: the backquoted words of its line in the
/// section "Each crate's public face" (`` - `package`: `A`, `B`, ... ``).
fn listed(chapter: &str, package: &str) -> Option<BTreeSet<String>> {
    let section = &chapter[chapter.find("## Each crate's public face")?..];
    let marker = format!("- `{package}`:");
    let line = section.lines().find(|l| l.starts_with(&marker))?;
    Some(
        line[marker.len()..]
            .split('`')
            .skip(1)
            .step_by(2)
            .map(str::to_string)
            .collect(),
    )
}

#[test]
fn the_architecture_chapter_lists_every_crates_public_face() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let chapter = std::fs::read_to_string(root.join("book/src/architecture.md")).unwrap();
    let mut wrong = Vec::new();
    for (package, folder) in CRATES {
        let lib = std::fs::read_to_string(root.join(folder).join("src/lib.rs")).unwrap();
        let face = root_face(&lib);
        let expected = format!(
            "- `{package}`: {}",
            face.iter()
                .map(|n| format!("`{n}`"))
                .collect::<Vec<_>>()
                .join(", ")
        );
        if listed(&chapter, package).as_ref() != Some(&face) {
            wrong.push(expected);
        }
    }
    assert!(
        wrong.is_empty(),
        "book/src/architecture.md, section \"Each crate's public face\": these lines differ \
         from the crates' roots:\n{}",
        wrong.join("\n")
    );
}
