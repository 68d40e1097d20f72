//! Where things are in a TOML text: the line and column of a byte, the dotted key written
//! at a position, the position of a key. One locator for every TOML file of the tools
//! (scenarios and replay setups), so that both place their errors alike.

/// Where a key sits in the document: its table (and index, for an array of tables) and
/// its name.
pub struct KeyPath<'a> {
    /// The table and, for an array of tables, its index; `None` for the root table.
    pub table: Option<(&'a str, Option<usize>)>,
    /// The key.
    pub key: &'a str,
}

impl KeyPath<'_> {
    /// `key`, `table.key` or `table[i].key`.
    pub fn dotted(&self) -> String {
        match self.table {
            None => self.key.to_string(),
            Some((t, None)) => format!("{t}.{}", self.key),
            Some((t, Some(i))) => format!("{t}[{i}].{}", self.key),
        }
    }
}

/// A key of the document's root table.
pub const fn top(key: &str) -> KeyPath<'_> {
    KeyPath { table: None, key }
}

/// A key of table `[table]`.
pub const fn in_table<'a>(table: &'a str, key: &'a str) -> KeyPath<'a> {
    KeyPath {
        table: Some((table, None)),
        key,
    }
}

/// `X` from serde's "missing field `X`".
pub fn missing_field(message: &str) -> Option<&str> {
    let rest = message.strip_prefix("missing field `")?;
    rest.split('`').next()
}

/// The table name of the header line holding byte `offset`, if that line is a header.
pub fn table_at(text: &str, offset: usize) -> Option<String> {
    let offset = floor_boundary(text, offset);
    let line_start = text[..offset].rfind('\n').map_or(0, |i| i + 1);
    let line = text[line_start..].lines().next().unwrap_or("").trim();
    header_name(line).map(String::from)
}

/// Line and column (1-based; the column counts characters) of byte `offset` in `text`.
pub fn line_column(text: &str, offset: usize) -> (usize, usize) {
    let offset = floor_boundary(text, offset);
    let before = &text[..offset];
    let line = before.matches('\n').count() + 1;
    let line_start = before.rfind('\n').map_or(0, |i| i + 1);
    (line, before[line_start..].chars().count() + 1)
}

/// The dotted key of the line holding byte `offset`: the `key = value` on that line,
/// prefixed with the enclosing table header (`camera.f`, `fault[1].step`), or the header
/// itself when the line is one (`[camera]`).
pub fn key_at(text: &str, offset: usize) -> Option<String> {
    let offset = floor_boundary(text, offset);
    let line_start = text[..offset].rfind('\n').map_or(0, |i| i + 1);
    let line = text[line_start..].lines().next().unwrap_or("").trim();
    if let Some(header) = header_name(line) {
        return Some(if line.starts_with("[[") {
            format!("[[{header}]]")
        } else {
            format!("[{header}]")
        });
    }
    if !line.contains('=') {
        return None;
    }
    let key = line.split('=').next()?.trim().trim_matches('"');
    let before = &text[..line_start];
    let table = before
        .lines()
        .rev()
        .map(str::trim)
        .find(|l| header_name(l).is_some())
        .map(|header| {
            let name = header_name(header).unwrap_or_default();
            if header.starts_with("[[") {
                // Index within the array of tables of that name.
                let index = before
                    .lines()
                    .filter(|l| l.trim().starts_with("[[") && header_name(l.trim()) == Some(name))
                    .count()
                    - 1;
                format!("{name}[{index}]")
            } else {
                name.to_string()
            }
        });
    match (table, key.is_empty()) {
        // `= 1`: no key is written on the line; name its table, if any.
        (table, true) => table,
        (Some(table), false) => Some(format!("{table}.{key}")),
        (None, false) => Some(key.to_string()),
    }
}

/// `foo` for a line `[foo]` or `[[foo]]`.
pub fn header_name(line: &str) -> Option<&str> {
    let line = line.split('#').next()?.trim();
    let inner = line.strip_prefix("[[").and_then(|l| l.strip_suffix("]]"));
    let inner = inner.or_else(|| line.strip_prefix('[').and_then(|l| l.strip_suffix(']')));
    inner.map(str::trim)
}

/// 1-based line and column of `path`'s key in `text` (or of its table header when the key
/// itself is absent), by a line scan of the document.
pub fn find_key(text: &str, path: &KeyPath<'_>) -> Option<(usize, usize)> {
    let mut current: Option<(&str, usize)> = None; // (table, index within same-name arrays)
    let mut counts: Vec<(&str, usize)> = Vec::new();
    let mut header_line = None;
    for (number, raw) in text.lines().enumerate() {
        let line = raw.trim_start();
        if let Some(name) = header_name(line) {
            let count = match counts.iter_mut().find(|(n, _)| *n == name) {
                Some((_, c)) => {
                    *c += 1;
                    *c
                }
                None => {
                    counts.push((name, 0));
                    0
                }
            };
            current = Some((name, count));
            if let Some((t, index)) = path.table
                && t == name
                && index.unwrap_or(0) == count
            {
                header_line = Some((number + 1, raw.len() - line.len() + 1));
            }
            continue;
        }
        let in_place = match (path.table, current) {
            (None, None) => true,
            (Some((t, index)), Some((c, count))) => t == c && index.unwrap_or(0) == count,
            _ => false,
        };
        if in_place
            && let Some(rest) = line.strip_prefix(path.key)
            && rest.trim_start().starts_with('=')
        {
            return Some((number + 1, raw.len() - line.len() + 1));
        }
    }
    header_line
}

/// The largest char boundary of `text` at or below `offset`.
fn floor_boundary(text: &str, offset: usize) -> usize {
    let mut offset = offset.min(text.len());
    while !text.is_char_boundary(offset) {
        offset -= 1;
    }
    offset
}

/// The most characters of a toml parser's message a tool's error shows (the parser may quote
/// a value of the file).
pub const MESSAGE_CHARS: usize = 400;

/// The key a toml error is about ([`key_for`] of its span and message).
pub fn error_key(text: &str, error: &toml::de::Error) -> Option<String> {
    key_for(text, error.span()?, error.message())
}

/// The key a problem spanning `span` of `text` is about: for a missing key (serde's
/// "missing field `X`", whose span is its table's: the header, or the whole document for the
/// root table), `table.X` or `X`; otherwise the key written where the span starts.
pub fn key_for(text: &str, span: std::ops::Range<usize>, message: &str) -> Option<String> {
    // The root table's span is empty at 0 (or the whole document); another table's starts
    // at its header.
    let whole_document = span.start == 0 && (span.end == 0 || span.end >= text.trim_end().len());
    match missing_field(message) {
        Some(field) if whole_document => Some(field.to_string()),
        Some(field) => Some(match table_at(text, span.start) {
            Some(table) => format!("{table}.{field}"),
            None => field.to_string(),
        }),
        None if whole_document => None,
        None => key_at(text, span.start),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const DOC: &str =
        "period = 0.05\n[camera] # the lens\nf = 800\n[[fault]]\nstep = 1\n[[fault]]\nstep = 2\n";

    #[test]
    fn keys_are_found_where_they_are_written() {
        let at = |needle: &str| DOC.find(needle).unwrap();
        assert_eq!(key_at(DOC, at("0.05")).as_deref(), Some("period"));
        assert_eq!(key_at(DOC, at("800")).as_deref(), Some("camera.f"));
        assert_eq!(key_at(DOC, at("# the")).as_deref(), Some("[camera]"));
        assert_eq!(
            key_at(DOC, at("step = 2")).as_deref(),
            Some("fault[1].step")
        );
        let path = KeyPath {
            table: Some(("fault", Some(1))),
            key: "step",
        };
        assert_eq!(find_key(DOC, &path), Some((7, 1)));
        assert_eq!(line_column("é\nxé", 4), (2, 2));
        assert_eq!(line_column("é", 1), (1, 1));
    }
}
