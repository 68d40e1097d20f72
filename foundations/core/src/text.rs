//! Numbers and echoed input in messages: short, bounded and printable.
//!
//! Error messages quote what they refuse: a cell of a log, a header name, a value of a
//! setup. Rust's `{}` prints an `f64` without exponent (`1e-300` is 302 characters) and a
//! `String` as it is (a 200 MB header name, a NUL byte). [`ShortNumber`] prints a number in the
//! shorter of the plain and the exponent form; [`quote`] bounds and escapes a quoted text.

#[allow(unused_imports)]
use crate::prelude::*;

use core::fmt;

/// How many characters of an echoed text a message shows ([`quote`]).
pub const QUOTE_CHARS: usize = 80;

/// An `f64` printed briefly: the shortest decimal that reads back to the same value, in plain
/// form for `1e-4 <= |x| < 1e16` (`0.05`, `-1200`) and in exponent form outside it
/// (`1e-300`, `2.5e20`); `0`, `NaN`, `inf` and `-inf` as such.
///
/// ```
/// use vislink_core::text::ShortNumber;
/// assert_eq!(ShortNumber(0.05).to_string(), "0.05");
/// assert_eq!(ShortNumber(1e-300).to_string(), "1e-300");
/// assert_eq!(ShortNumber(-2.5e20).to_string(), "-2.5e20");
/// assert_eq!(ShortNumber(f64::NAN).to_string(), "NaN");
/// ```
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ShortNumber(pub f64);

impl fmt::Display for ShortNumber {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let x = self.0;
        let magnitude = x.abs();
        if x == 0.0 || !x.is_finite() || (1e-4..1e16).contains(&magnitude) {
            write!(f, "{x}")
        } else {
            write!(f, "{x:e}")
        }
    }
}

/// `text` as a message quotes it: control characters escaped (`\0`, `\n`, `\u{1b}`), and at
/// most [`QUOTE_CHARS`] characters, followed by `…` and the text's length in bytes when it is
/// longer.
///
/// ```
/// use vislink_core::text::quote;
/// assert_eq!(quote("1.5x"), "1.5x");
/// assert_eq!(quote("a\0b"), "a\\0b");
/// let long = "9".repeat(1000);
/// assert_eq!(quote(&long), format!("{}… (1000 bytes)", "9".repeat(80)));
/// ```
pub fn quote(text: &str) -> String {
    quote_at_most(text, QUOTE_CHARS)
}

/// `text` with its control characters escaped and at most `chars` characters kept (the rest
/// replaced by `…` and the length of `text` in bytes). Line ends are escaped too: the result
/// is one line.
pub fn quote_at_most(text: &str, chars: usize) -> String {
    let mut out = String::with_capacity(text.len().min(4 * chars + 32));
    for (shown, c) in text.chars().enumerate() {
        if shown == chars {
            out.push_str(&format!("… ({} bytes)", text.len()));
            return out;
        }
        if c.is_control() {
            match c {
                '\0' => out.push_str("\\0"),
                _ => out.extend(c.escape_default()),
            }
        } else {
            out.push(c);
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn short_numbers_read_back_exactly() {
        for x in [
            0.1 + 0.2,
            1e-300,
            5e-324,
            f64::MAX,
            f64::MIN_POSITIVE,
            123456.789,
            -0.0001,
            9.999999999999998e15,
            1e16,
        ] {
            let s = ShortNumber(x).to_string();
            assert!(s.len() <= 24, "{s}");
            assert_eq!(s.parse::<f64>().unwrap(), x, "{s}");
        }
    }

    #[test]
    fn bounded_counts_characters_not_bytes() {
        assert_eq!(quote_at_most("ééé", 2), "éé… (6 bytes)");
        assert_eq!(quote_at_most("ab", 2), "ab");
        assert_eq!(quote_at_most("\u{1b}[31m", 10), "\\u{1b}[31m");
        assert_eq!(quote_at_most("a\nb\r", 10), "a\\nb\\r");
    }
}
