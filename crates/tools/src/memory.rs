//! Memory limits of the tools' runs: a run estimates what it will hold before it starts
//! and is refused above its limit ([`check`]), naming both figures; sizes read and printed
//! in binary units.

use crate::ToolsError;

/// The default memory limit of a run, bytes: 4 GiB. The command line's `--max-memory`
/// raises (or lowers) it.
pub const DEFAULT_LIMIT: u64 = 4 << 30;

/// `bytes` in binary units, three significant digits: `512 B`, `1.50 KiB`, `44.7 GiB`.
pub fn format_bytes(bytes: u64) -> String {
    const UNITS: [&str; 7] = ["B", "KiB", "MiB", "GiB", "TiB", "PiB", "EiB"];
    let mut value = bytes as f64;
    let mut unit = 0;
    while value >= 1024.0 && unit + 1 < UNITS.len() {
        value /= 1024.0;
        unit += 1;
    }
    match unit {
        0 => format!("{bytes} B"),
        _ if value >= 100.0 => format!("{value:.0} {}", UNITS[unit]),
        _ if value >= 10.0 => format!("{value:.1} {}", UNITS[unit]),
        _ => format!("{value:.2} {}", UNITS[unit]),
    }
}

/// A size as a user writes it: a whole number of bytes, optionally followed by `K`, `M`,
/// `G` or `T` (binary multiples, with or without `iB`/`B`): `4G`, `512MiB`, `1000000`.
///
/// # Errors
/// A message naming what was wrong, for the caller to place.
pub fn parse_bytes(text: &str) -> Result<u64, String> {
    let t = text.trim();
    let digits = t.bytes().take_while(u8::is_ascii_digit).count();
    let (number, unit) = t.split_at(digits);
    let shift = match unit.trim().to_ascii_uppercase().as_str() {
        "" | "B" => 0,
        "K" | "KB" | "KIB" => 10,
        "M" | "MB" | "MIB" => 20,
        "G" | "GB" | "GIB" => 30,
        "T" | "TB" | "TIB" => 40,
        _ => {
            return Err(format!(
                "`{}` is not a size: write a whole number of bytes, optionally followed by K, M, G or T",
                vislink_core::text::echo(text)
            ));
        }
    };
    let n: u64 = number.parse().map_err(|_| {
        format!(
            "`{}` is not a size: write a whole number of bytes, optionally followed by K, M, G or T",
            vislink_core::text::echo(text)
        )
    })?;
    n.checked_mul(1u64 << shift)
        .ok_or_else(|| format!("`{}` is too large a size", vislink_core::text::echo(text)))
}

/// Refuses a run whose estimate `needed` exceeds `limit`, naming `what` and both figures.
///
/// # Errors
/// [`ToolsError::TooMuchMemory`].
pub fn check(what: impl FnOnce() -> String, needed: u64, limit: u64) -> Result<(), ToolsError> {
    if needed <= limit {
        Ok(())
    } else {
        Err(ToolsError::TooMuchMemory {
            what: what(),
            needed,
            limit,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sizes_read_and_print() {
        assert_eq!(parse_bytes("4G"), Ok(4 << 30));
        assert_eq!(parse_bytes("512MiB"), Ok(512 << 20));
        assert_eq!(parse_bytes(" 1000 "), Ok(1000));
        assert!(parse_bytes("4.5G").is_err());
        assert!(parse_bytes("-1").is_err());
        assert!(parse_bytes("99999999999T").is_err());
        assert_eq!(format_bytes(512), "512 B");
        assert_eq!(format_bytes(1536), "1.50 KiB");
        assert_eq!(format_bytes(48_000_000_000), "44.7 GiB");
        assert_eq!(format_bytes(u64::MAX), "16.0 EiB");
    }
}
