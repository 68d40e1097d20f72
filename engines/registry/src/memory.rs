//! Memory limits of the tools' runs: a run estimates what it will hold before it starts
//! and is refused above its limit ([`check`]), naming both figures; sizes read and printed
//! in binary units.

use crate::RegistryError;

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
                vislink_core::text::quote(text)
            ));
        }
    };
    let n: u64 = number.parse().map_err(|_| {
        format!(
            "`{}` is not a size: write a whole number of bytes, optionally followed by K, M, G or T",
            vislink_core::text::quote(text)
        )
    })?;
    n.checked_mul(1u64 << shift)
        .ok_or_else(|| format!("`{}` is too large a size", vislink_core::text::quote(text)))
}

/// Refuses a run whose estimate `needed` exceeds `limit`, naming `what` and both figures.
///
/// # Errors
/// [`RegistryError::TooMuchMemory`].
pub fn check(what: impl FnOnce() -> String, needed: u64, limit: u64) -> Result<(), RegistryError> {
    if needed <= limit {
        Ok(())
    } else {
        Err(RegistryError::TooMuchMemory {
            what: what(),
            needed,
            limit,
        })
    }
}

/// Bytes a stream replay holds whatever its tracks: the program, its libraries, the readers'
/// and writers' buffers (a replay refused at its first image stays near 13 MiB resident).
pub const STREAM_BASE_BYTES: u64 = 16 << 20;

/// The stream estimator's own estimate of its heap: `(live tracks, input rate in Hz, image
/// rate in Hz) -> bytes` (the replay passes `vislink_stream::StreamEstimator::memory_bytes`
/// with its robot's sizes, history and scheme).
pub type StreamEstimate = Box<dyn Fn(usize, f64, f64) -> u64 + Send + Sync>;

/// What a stream replay holds as tracks come and go, checked against its limit before each
/// image is fused: [`STREAM_BASE_BYTES`] plus the stream estimator's own estimate
/// ([`StreamEstimate`]) at the tracks live after the image (those live now and every label
/// of the image not live yet), and the rates of the input rows and images seen within the
/// last `history` seconds (the history's entries are what the rates fill it with).
pub struct StreamBudget {
    limit: u64,
    history: f64,
    estimate: StreamEstimate,
    /// The instants of the input rows and of the images within the history, oldest first.
    inputs: std::collections::VecDeque<f64>,
    images: std::collections::VecDeque<f64>,
}

impl std::fmt::Debug for StreamBudget {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("StreamBudget")
            .field("limit", &self.limit)
            .field("history", &self.history)
            .field("inputs", &self.inputs.len())
            .field("images", &self.images.len())
            .finish_non_exhaustive()
    }
}

/// Forgets the instants of `events` older than `history` before `t`, then notes `t`.
fn note(events: &mut std::collections::VecDeque<f64>, history: f64, t: f64) {
    while events.front().is_some_and(|&old| old < t - history) {
        events.pop_front();
    }
    events.push_back(t);
}

impl StreamBudget {
    /// The budget of a replay under `limit` bytes keeping `history` seconds of events, the
    /// estimator's heap given by `estimate`.
    pub fn new(limit: u64, history: f64, estimate: StreamEstimate) -> Self {
        StreamBudget {
            limit,
            history,
            estimate,
            inputs: std::collections::VecDeque::new(),
            images: std::collections::VecDeque::new(),
        }
    }

    /// Notes an input row at `t`, forgetting the events older than the history.
    pub fn input(&mut self, t: f64) {
        note(&mut self.inputs, self.history, t);
    }

    /// The rate of `count` events within the history, Hz (none without a history).
    fn rate(&self, count: usize) -> f64 {
        if self.history > 0.0 {
            count as f64 / self.history
        } else {
            0.0
        }
    }

    /// The estimate at `tracks` live tracks and the rates seen so far, bytes.
    pub fn bytes(&self, tracks: usize) -> u64 {
        let input_hz = self.rate(self.inputs.len());
        let image_hz = self.rate(self.images.len());
        STREAM_BASE_BYTES.saturating_add((self.estimate)(tracks, input_hz, image_hz))
    }

    /// Notes the image at `t` and refuses it if the replay would then hold more than the
    /// limit ([`bytes`](Self::bytes)) with `tracks` live tracks.
    ///
    /// # Errors
    /// [`RegistryError::TooMuchMemory`], naming the tracks and the history's events.
    pub fn check_image(&mut self, t: f64, tracks: usize) -> Result<(), RegistryError> {
        note(&mut self.images, self.history, t);
        let needed = self.bytes(tracks);
        check(
            || {
                format!(
                    "the stream replay at this image ({tracks} live tracks, {} input rows and \
                     {} images within the history of {} s)",
                    self.inputs.len(),
                    self.images.len(),
                    vislink_core::text::ShortNumber(self.history)
                )
            },
            needed,
            self.limit,
        )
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

    #[test]
    fn the_stream_budget_follows_the_estimate_at_the_rates_seen() {
        // An estimate that shows its arguments: 1000 bytes a track, 10 a hertz of inputs,
        // 100 a hertz of images.
        let estimate: StreamEstimate = Box::new(|n, inputs, images| {
            (1000.0 * n as f64 + 10.0 * inputs + 100.0 * images) as u64
        });
        let mut b = StreamBudget::new(STREAM_BASE_BYTES + 1_000_000, 1.0, estimate);
        for k in 0..1000 {
            b.input(f64::from(k) * 0.01);
        }
        // Events older than the history are forgotten: 101 inputs within the last second.
        assert_eq!(b.inputs.len(), 101);
        assert!(b.check_image(9.99, 10).is_ok());
        assert_eq!(b.bytes(10), STREAM_BASE_BYTES + 10_000 + 1010 + 100);
        let e = b.check_image(9.995, 999).unwrap_err().to_string();
        assert!(
            e.contains("999 live tracks") && e.contains("2 images"),
            "{e}"
        );
        // Without a history the rates are zero.
        let plain = StreamBudget::new(0, 0.0, Box::new(|n, a, b| (n as f64 + a + b) as u64));
        assert_eq!(plain.bytes(7), STREAM_BASE_BYTES + 7);
    }
}
