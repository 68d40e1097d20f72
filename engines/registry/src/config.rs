//! The one configuration layer of vislink's TOML files (scenarios, replay setups, the
//! plug-ins' tables, `[tracker]`, `[bag]`): each table is a typed serde struct (with
//! `deny_unknown_fields`), read by `toml`, and every error is placed at `file:line:column`
//! with the dotted key it is about.
//!
//! The places come from `toml`'s own spans: the parser's tree ([`DeTable`], every key and
//! value with its byte span, also for a document with a syntax error, which `toml` parses
//! as far as it can) gives the key written at a byte and the byte of a key, so that a
//! serde error (which has a span and a message) and a value that fails a range check
//! (read as [`Spanned`]) are named alike. No line of the text is scanned by hand.

use crate::RegistryError;
use std::ops::Range;
use toml::Spanned;
use toml::de::{DeTable, DeValue};
use vislink_core::text::{ShortNumber, quote_at_most};

/// The most characters of a toml parser's message a tool's error shows (the parser may quote
/// a value of the file).
pub const MESSAGE_CHARS: usize = 400;

/// The text of a configuration file and its name in messages.
#[derive(Debug, Clone, Copy)]
pub struct Source<'a> {
    /// The file's whole text.
    pub text: &'a str,
    /// Its name in messages (a path, or `<bundled NAME>`).
    pub file: &'a str,
}

impl<'a> Source<'a> {
    /// The source `text`, named `file` in messages.
    pub fn new(text: &'a str, file: &'a str) -> Self {
        Source { text, file }
    }

    /// A problem `message` at byte `offset` of the text, about `key` (dotted) if known.
    pub fn error_at(&self, offset: usize, key: Option<String>, message: &str) -> RegistryError {
        let (line, column) = line_column(self.text, offset);
        RegistryError::Located {
            file: self.file.to_string(),
            line: Some(line),
            column: Some(column),
            key,
            message: quote_at_most(message, MESSAGE_CHARS),
        }
    }

    /// A problem with the value `value` of the dotted key `key`, placed at the value.
    pub fn error_at_value<T>(&self, key: &str, value: &Spanned<T>, message: &str) -> RegistryError {
        self.error_at(value.span().start, Some(key.to_string()), message)
    }

    /// A toml parser's or serde's error, placed at its span, with the key it is about.
    pub fn toml_error(&self, error: &toml::de::Error) -> RegistryError {
        self.problem(error.span(), error.message())
    }

    /// A problem `message` about the bytes `span` (toml's span of a key, a value or a
    /// table), named by the key it is about ([`Source::key_for`]).
    pub fn problem(&self, span: Option<Range<usize>>, message: &str) -> RegistryError {
        let message = message.trim_end();
        match span {
            Some(span) => {
                let key = self.key_for(span.clone(), message);
                self.error_at(span.start, key, message)
            }
            None => RegistryError::Located {
                file: self.file.to_string(),
                line: None,
                column: None,
                key: None,
                message: quote_at_most(message, MESSAGE_CHARS),
            },
        }
    }

    /// A problem about the dotted key `key` (`robot.dx`, `fault[1].step`): placed at the
    /// key where it is written, else at its table's header (a missing key), else with no
    /// place.
    pub fn error_at_key(&self, key: &str, message: &str) -> RegistryError {
        let (line, column) = match self.position_of(key) {
            Some(offset) => {
                let (line, column) = line_column(self.text, offset);
                (Some(line), Some(column))
            }
            None => (None, None),
        };
        RegistryError::Located {
            file: self.file.to_string(),
            line,
            column,
            key: Some(key.to_string()),
            message: quote_at_most(message, MESSAGE_CHARS),
        }
    }

    /// The byte where the dotted key `key` is written, or where its table's header is when
    /// the key is absent.
    pub fn position_of(&self, key: &str) -> Option<usize> {
        let entries = entries(self.text);
        let find = |path: &str| entries.iter().find(|e| e.path == path);
        if let Some(entry) = find(key) {
            return Some(entry.key.start);
        }
        let parent = &key[..key.rfind('.')?];
        find(parent).map(|e| e.value.start)
    }

    /// The dotted key a problem about the bytes `span` concerns: for serde's "missing field
    /// `X`" (whose span is its table's header, or the document's start for the root table)
    /// `table.X`; otherwise the key (or table) written at the span's start, if any.
    pub fn key_for(&self, span: Range<usize>, message: &str) -> Option<String> {
        let whole_document =
            span.start == 0 && (span.end == 0 || span.end >= self.text.trim_end().len());
        let entries = entries(self.text);
        if let Some(field) = missing_field(message) {
            let table = entries
                .iter()
                .rev()
                .find(|e| e.table && e.value == span && !whole_document);
            return Some(match table {
                Some(t) => format!("{}.{field}", t.path),
                None => field.to_string(),
            });
        }
        if whole_document {
            return None;
        }
        key_at(self.text, &entries, span)
    }
}

/// One key of the parsed document: its dotted path, the spans of the key and of its value
/// (a table's is its header), and whether it is a table.
struct Entry {
    path: String,
    key: Range<usize>,
    value: Range<usize>,
    table: bool,
}

/// Every key of `text` (as far as it parses), in document-tree order.
fn entries(text: &str) -> Vec<Entry> {
    let (root, _) = DeTable::parse_recoverable(text);
    let mut out = Vec::new();
    collect(root.get_ref(), "", &mut out);
    out
}

/// The keys of `table` under `prefix`, recursively: sub-tables and arrays of tables
/// (`fault[1].step`); an array of plain values is one key.
fn collect(table: &DeTable<'_>, prefix: &str, out: &mut Vec<Entry>) {
    // A key the parser could not read (`= 1`, a header `[`) names nothing.
    for (key, value) in table.iter().filter(|(k, _)| !k.get_ref().is_empty()) {
        let path = match prefix {
            "" => key.get_ref().to_string(),
            _ => format!("{prefix}.{}", key.get_ref()),
        };
        let entry = |path: String, key: Range<usize>, value: Range<usize>, table| Entry {
            path,
            key,
            value,
            table,
        };
        match value.get_ref() {
            DeValue::Table(t) => {
                out.push(entry(path.clone(), key.span(), value.span(), true));
                collect(t, &path, out);
            }
            DeValue::Array(a) if !a.is_empty() && a.iter().all(|e| e.get_ref().is_table()) => {
                out.push(entry(path.clone(), key.span(), value.span(), false));
                for (i, element) in a.iter().enumerate() {
                    let path = format!("{path}[{i}]");
                    out.push(entry(path.clone(), element.span(), element.span(), true));
                    if let DeValue::Table(t) = element.get_ref() {
                        collect(t, &path, out);
                    }
                }
            }
            _ => out.push(entry(path, key.span(), value.span(), false)),
        }
    }
}

/// The dotted key a problem at `span` is about: the narrowest key or value holding its
/// start (a table's header as `[name]`, an array of tables' as `[[name]]`), else the last key
/// written before it on its line (a value the parser could not read), else the key the span
/// covers (a duplicate, which the tree holds once) or the table enclosing it.
fn key_at(text: &str, entries: &[Entry], span: Range<usize>) -> Option<String> {
    let offset = span.start;
    let holds = |r: &Range<usize>| r.start == offset || r.contains(&offset);
    let narrowest = entries
        .iter()
        .flat_map(|e| {
            let in_header = e.table && e.value.contains(&e.key.start);
            [(e, &e.value, e.table), (e, &e.key, in_header)]
        })
        .filter(|(_, r, _)| holds(r))
        .min_by_key(|(_, r, _)| r.len());
    if let Some((entry, _, header)) = narrowest {
        return Some(match (header, entry.path.strip_suffix(']')) {
            (false, _) => entry.path.clone(),
            (true, Some(element)) => format!("[[{}]]", &element[..element.rfind('[')?]),
            (true, None) => format!("[{}]", entry.path),
        });
    }
    let on_line = |start: usize| start <= offset && !text[start..offset].contains('\n');
    if let Some(e) = entries
        .iter()
        .filter(|e| on_line(e.key.start))
        .max_by_key(|e| e.key.start)
    {
        return Some(e.path.clone());
    }
    let table = entries
        .iter()
        .filter(|e| e.table && e.value.start <= offset)
        .max_by_key(|e| e.value.start)
        .map(|e| e.path.as_str());
    let written = text.get(span).unwrap_or("");
    let bare = !written.is_empty()
        && written
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-');
    match (table, bare) {
        (Some(table), true) => Some(format!("{table}.{written}")),
        (None, true) => Some(written.to_string()),
        (table, false) => table.map(String::from),
    }
}

/// `X` from serde's "missing field `X`".
pub fn missing_field(message: &str) -> Option<&str> {
    let rest = message.strip_prefix("missing field `")?;
    rest.split('`').next()
}

/// Line and column (1-based; the column counts characters) of byte `offset` in `text`.
pub fn line_column(text: &str, offset: usize) -> (usize, usize) {
    let mut offset = offset.min(text.len());
    while !text.is_char_boundary(offset) {
        offset -= 1;
    }
    let before = &text[..offset];
    let line = before.matches('\n').count() + 1;
    let line_start = before.rfind('\n').map_or(0, |i| i + 1);
    (line, before[line_start..].chars().count() + 1)
}

/// A value as a range message quotes it (a number in its short form, [`ShortNumber`]).
pub trait Quoted: Copy {
    /// The value as a message shows it.
    fn quoted(self) -> String;
}

impl Quoted for f64 {
    fn quoted(self) -> String {
        ShortNumber(self).to_string()
    }
}

impl Quoted for i64 {
    fn quoted(self) -> String {
        self.to_string()
    }
}

/// An optional key's value checked against `ok`: `Ok(None)` if absent, the value if `ok`
/// accepts it, else "`<value>` is out of range: `requirement`" placed at the value and
/// named `key` (dotted from the root).
///
/// # Errors
/// [`RegistryError::Located`] at the value.
pub fn checked<T: Quoted>(
    source: &Source<'_>,
    key: &str,
    value: &Option<Spanned<T>>,
    ok: impl Fn(T) -> bool,
    requirement: &str,
) -> Result<Option<T>, RegistryError> {
    let Some(spanned) = value else {
        return Ok(None);
    };
    let v = *spanned.get_ref();
    if ok(v) {
        return Ok(Some(v));
    }
    let message = format!("{} is out of range: {requirement}", v.quoted());
    Err(source.error_at_value(key, spanned, &message))
}

#[cfg(test)]
mod tests {
    use super::*;

    const DOC: &str = "period = 0.05\n[camera] # the lens\nf = 800\n[[fault]]\nstep = 1\n\
                       [[fault]]\nstep = 2\nlens = { d = [1, 2] }\n";

    fn key(text: &str, needle: &str) -> Option<String> {
        let at = text.find(needle).unwrap();
        Source::new(text, "f").key_for(at..at + 1, "")
    }

    #[test]
    fn keys_are_named_from_the_parsed_tree() {
        assert_eq!(key(DOC, "0.05").as_deref(), Some("period"));
        assert_eq!(key(DOC, "800").as_deref(), Some("camera.f"));
        assert_eq!(key(DOC, "[camera]").as_deref(), Some("[camera]"));
        assert_eq!(
            key(DOC, "[[fault]]\nstep = 2").as_deref(),
            Some("[[fault]]")
        );
        assert_eq!(key(DOC, "step = 2").as_deref(), Some("fault[1].step"));
        assert_eq!(key(DOC, "[1, 2]").as_deref(), Some("fault[1].lens.d"));
        let source = Source::new(DOC, "f");
        let at = |offset| line_column(DOC, offset);
        assert_eq!(source.position_of("fault[1].step").map(at), Some((7, 1)));
        // An absent key: its table's header.
        assert_eq!(source.position_of("camera.cx").map(at), Some((2, 1)));
        assert_eq!(source.position_of("nowhere"), None);
        assert_eq!(line_column("é\nxé", 4), (2, 2));
        assert_eq!(line_column("é", 1), (1, 1));
    }

    #[test]
    fn serde_errors_are_placed_at_their_key() {
        #[derive(serde::Deserialize, Debug)]
        #[serde(deny_unknown_fields)]
        #[allow(dead_code)]
        struct Camera {
            f: f64,
            g: f64,
        }
        #[derive(serde::Deserialize, Debug)]
        #[allow(dead_code)]
        struct Doc {
            period: f64,
            camera: Camera,
        }
        for (text, expected) in [
            (
                "period = 1\n[camera]\nf = 8\n",
                "f:2:1: key `camera.g`: missing field `g`",
            ),
            (
                "[camera]\nf = 8\ng = 1\n",
                "f:1:1: key `period`: missing field `period`",
            ),
            (
                "period = 1\n[camera]\nf = 8\ng = 1\nh = 2\n",
                "f:5:1: key `camera.h`: unknown field `h`, expected `f` or `g`",
            ),
            (
                "period = 1\n[camera]\nf = \"x\"\n",
                "f:3:5: key `camera.f`: invalid type: string \"x\", expected f64",
            ),
        ] {
            let e = toml::from_str::<Doc>(text).unwrap_err();
            assert_eq!(Source::new(text, "f").toml_error(&e).to_string(), expected);
        }
        // A syntax error: the key of its line, from the part of the tree that parses.
        let text = "period = 1\n[camera]\nf = \ng = 1\n";
        let e = toml::from_str::<Doc>(text).unwrap_err();
        let message = Source::new(text, "f").toml_error(&e).to_string();
        assert!(message.starts_with("f:3:5: key `camera.f`: "), "{message}");
    }

    #[test]
    fn a_checked_value_names_its_range() {
        let text = "[tracks]\nmargin_px = -1.5\n";
        #[derive(serde::Deserialize)]
        struct Tracks {
            margin_px: Option<Spanned<f64>>,
        }
        #[derive(serde::Deserialize)]
        struct Doc {
            tracks: Tracks,
        }
        let doc: Doc = toml::from_str(text).unwrap();
        let source = Source::new(text, "s.toml");
        let e = checked(
            &source,
            "tracks.margin_px",
            &doc.tracks.margin_px,
            |v| v >= 0.0,
            "0+",
        )
        .unwrap_err();
        assert_eq!(
            e.to_string(),
            "s.toml:2:13: key `tracks.margin_px`: -1.5 is out of range: 0+"
        );
    }
}
