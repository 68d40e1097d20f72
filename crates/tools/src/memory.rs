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

/// Bytes a live track of a stream replay holds besides its state: its record (label,
/// birth and last-seen times, flags) and its entry in the label index.
pub const TRACK_BYTES: u64 = 192;

/// Bytes a track's record takes in each history entry (the entry's copy of the live
/// tracks).
pub const TRACK_RECORD_BYTES: u64 = 64;

/// Bytes a stream replay holds whatever its tracks: the program, its libraries, the readers'
/// and writers' buffers (a replay refused at its first image stays near 13 MiB resident).
pub const STREAM_BASE_BYTES: u64 = 16 << 20;

/// What a stream replay holds as tracks come and go, checked against its limit before each
/// image is fused: an estimate from what the stream estimator shows of itself (its live
/// tracks, the length of its covariance) and the filter's own figure
/// ([`vislink_filter::Ekf::memory_bytes`] of the live tracks as points).
///
/// With `n` live tracks after the image (those live now and every label of the image not
/// live yet), `E` events (input rows and images) within the last `history` seconds, and
/// `c(n)` the covariance's length:
///
/// `bytes = BASE + n · TRACK_BYTES + 9/8 · (E + 3) · (8 · (3n + c(n)) + n · RECORD) + filter(n)`,
///
/// ([`STREAM_BASE_BYTES`], [`TRACK_BYTES`], [`TRACK_RECORD_BYTES`]) assuming every history
/// entry keeps a copy of the state, of the track records and of the covariance (an upper
/// bound where a history stores less), two spare entries beside the present one, and an
/// eighth more for the allocator's slack. `c(n)` follows the covariance's own growth: `c_0 ·
/// n / n_0` if the covariance now holds `c_0 < 9 n_0²` numbers for `n_0` tracks (per-track
/// blocks), the dense `9n²` otherwise, and before any track is live the growth of the
/// filter's figure between 100 and 200 points decides (quadratic: dense).
#[derive(Debug, Clone)]
pub struct StreamBudget {
    limit: u64,
    history: f64,
    /// With the filter: the robot's input count.
    filter_inputs: Option<usize>,
    /// The instants of the events within the history, oldest first.
    events: std::collections::VecDeque<f64>,
}

/// The filter's working memory at `tracks` live tracks, bytes.
fn filter_bytes(tracks: usize, inputs: usize) -> u64 {
    let Ok(camera) = vislink_core::Camera::new(1.0) else {
        return 0;
    };
    vislink_filter::Ekf::memory_bytes(&vislink_features::Points::new(camera, tracks), inputs)
}

impl StreamBudget {
    /// The budget of a replay under `limit` bytes keeping `history` seconds of events, with
    /// the filter on a robot of `filter_inputs` inputs (`None` for a plain scheme).
    pub fn new(limit: u64, history: f64, filter_inputs: Option<usize>) -> Self {
        StreamBudget {
            limit,
            history,
            filter_inputs,
            events: std::collections::VecDeque::new(),
        }
    }

    /// Notes an event (an input row, an image) at `t`, forgetting those older than the
    /// history.
    pub fn event(&mut self, t: f64) {
        while self
            .events
            .front()
            .is_some_and(|&old| old < t - self.history)
        {
            self.events.pop_front();
        }
        self.events.push_back(t);
    }

    /// The estimate at `tracks` live tracks, given the tracks live now and the covariance's
    /// length now (`None` for a plain scheme), bytes.
    pub fn bytes(&self, tracks: usize, (live, covariance): (usize, Option<usize>)) -> u64 {
        let n = tracks as u128;
        let c = match (covariance, self.filter_inputs) {
            (None, _) | (_, None) => 0,
            (Some(c0), Some(_)) if live > 0 && (c0 as u128) < 9 * (live as u128).pow(2) => {
                c0 as u128 * n / live as u128
            }
            (Some(_), Some(_)) if live > 0 => 9 * n * n,
            (Some(_), Some(inputs)) => {
                let (a, b) = (filter_bytes(100, inputs), filter_bytes(200, inputs));
                if b > 3 * a { 9 * n * n } else { 9 * n }
            }
        };
        let entries = self.events.len() as u128 + 3;
        let filter = self.filter_inputs.map_or(0, |u| filter_bytes(tracks, u));
        let history = entries * (8 * (3 * n + c) + n * u128::from(TRACK_RECORD_BYTES));
        let total = u128::from(STREAM_BASE_BYTES)
            + n * u128::from(TRACK_BYTES)
            + history * 9 / 8
            + u128::from(filter);
        u64::try_from(total).unwrap_or(u64::MAX)
    }

    /// Notes the image at `t` and refuses it if the replay would then hold more than the
    /// limit ([`bytes`](Self::bytes)).
    ///
    /// # Errors
    /// [`ToolsError::TooMuchMemory`], naming the tracks and the history entries.
    pub fn check_image(
        &mut self,
        t: f64,
        tracks: usize,
        now: (usize, Option<usize>),
    ) -> Result<(), ToolsError> {
        self.event(t);
        let needed = self.bytes(tracks, now);
        check(
            || {
                format!(
                    "the stream replay at this image ({tracks} live tracks{}, {} history \
                     entries within {} s)",
                    if self.filter_inputs.is_some() {
                        " with the filter's covariance"
                    } else {
                        ""
                    },
                    self.events.len(),
                    vislink_core::text::Short(self.history)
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
    fn the_stream_budget_grows_with_the_tracks_and_the_history() {
        let mut b = StreamBudget::new(64 << 20, 1.0, Some(6));
        // Before any track: the filter's figure says dense (quadratic).
        b.event(0.0);
        let dense = b.bytes(600, (0, Some(0)));
        // 600 tracks, a 1800 × 1800 covariance kept twice (now, one history entry) and the
        // filter's five dense matrices: well over 64 MiB.
        assert!(dense > 2 * 8 * 1800 * 1800 + 5 * 8 * 1800 * 1800, "{dense}");
        // Per-track blocks (9 numbers a track, 10 live) grow linearly: the two estimates
        // differ by the covariance's two copies exactly.
        let blocks = b.bytes(600, (10, Some(90)));
        assert_eq!(dense - blocks, 4 * 8 * (9 * 600 * 600 - 9 * 600) * 9 / 8);
        assert!(b.check_image(0.01, 600, (0, Some(0))).is_err());
        assert!(b.check_image(0.02, 10, (0, Some(0))).is_ok());
        // Events older than the history are forgotten.
        for k in 0..1000 {
            b.event(f64::from(k) * 0.01);
        }
        assert_eq!(b.events.len(), 101);
        let plain = StreamBudget::new(64 << 20, 1.0, None);
        let record = 8 * 30 + 10 * TRACK_RECORD_BYTES;
        assert_eq!(
            plain.bytes(10, (0, None)),
            STREAM_BASE_BYTES + 10 * TRACK_BYTES + 3 * record * 9 / 8
        );
    }
}
