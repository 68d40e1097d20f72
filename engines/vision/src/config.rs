//! The front end's settings: the `[tracker]` table of SETUP.toml, every key with a default.

use crate::VisionError;
use crate::consensus::CommonMotion;
use serde::Deserialize;
use toml::Spanned;
use vislink_registry::config::{Quoted, checked};
use vislink_registry::{RegistryError, Source};

/// Where each track's Lucas–Kanade search starts in a new frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Guess {
    /// At the raw pixel the reconstruction predicts for the frame's instant.
    Prediction,
    /// At the track's last position (plain KLT).
    Last,
}

/// The front end's settings (`[tracker]`):
///
/// ```toml
/// [tracker]
/// window = 21            # Lucas–Kanade window side, px (odd, 5..=63)
/// levels = 3             # pyramid levels, full resolution included (OpenCV maxLevel + 1)
/// iterations = 30        # most iterations per level
/// fb_px = 1.0            # forward-backward round trip allowed, px
/// max_tracks = 150       # most live tracks
/// grid = [8, 6]          # detection cells (columns, rows): new corners where few are
/// min_distance_px = 10   # spacing of corners, px
/// quality = 0.01         # Shi-Tomasi quality, a fraction of the strongest corner
/// detect_every = 1       # detect (and give births) every this many good frames
/// depth_scale = 5000.0   # depth image units per metre (TUM: 5000, mm: 1000)
/// depth_window = 5       # side of the window the birth depth is the median of, px
/// guess = "prediction"   # or "last": where each search starts
/// max_gap_s = 0.1        # a longer gap between frames is a blackout
/// blank_std = 2.0        # an image whose grey levels vary less is blank
/// frozen_diff = 0.25     # an image this close to the last one (mean |difference|) is frozen
/// search_px = 12.0       # re-acquisition window radius at least, px
/// search_px_per_s = 80.0 # and growing by this per second unseen (plain schemes)
/// search_sigmas = 3.0    # with the filter: this many 1-sigma of the prediction
/// ncc_min = 0.7          # the least normalized cross-correlation of a re-acquisition
/// ncc_margin = 0.02      # a rival candidate nearby this close in NCC leaves the track unmatched
/// template = 21          # side of the appearance template, px (odd)
/// common_motion = "image" # or "pose": the predictions' common correction at a re-acquisition
/// retire_frames = 30     # a track unmatched this many frames after a blackout is retired
/// ```
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrackerConfig {
    /// Lucas–Kanade window side, px.
    pub window: usize,
    /// Pyramid levels (full resolution included).
    pub levels: usize,
    /// Most iterations per level.
    pub iterations: usize,
    /// Forward-backward threshold, px.
    pub fb_px: f64,
    /// Most live tracks.
    pub max_tracks: usize,
    /// Detection grid (columns, rows).
    pub grid: (u32, u32),
    /// Corner spacing, px.
    pub min_distance_px: u32,
    /// Shi-Tomasi quality level.
    pub quality: f64,
    /// Good frames from one detection to the next (1: every frame); a tracker with no
    /// track detects at once.
    pub detect_every: usize,
    /// Depth units per metre.
    pub depth_scale: f64,
    /// Median window side for a birth's depth, px.
    pub depth_window: usize,
    /// Where the search starts.
    pub guess: Guess,
    /// Longest gap between frames that is not a blackout, s.
    pub max_gap_s: f64,
    /// Standard deviation of grey levels below which an image is blank.
    pub blank_std: f64,
    /// Mean absolute difference to the last image below which an image is frozen.
    pub frozen_diff: f64,
    /// Least re-acquisition search radius, px.
    pub search_px: f64,
    /// Growth of the search radius per second unseen, px/s (plain schemes).
    pub search_px_per_s: f64,
    /// Search radius in 1-sigma of the prediction (filter).
    pub search_sigmas: f64,
    /// Least NCC score of a re-acquisition.
    pub ncc_min: f64,
    /// How far above every rival candidate near it (a distinct NCC peak within twice the
    /// assignment's gate) a re-acquisition's NCC must be; otherwise the track stays
    /// unmatched (the ratio test of appearance matching, as a difference of scores).
    pub ncc_margin: f64,
    /// Appearance template side, px.
    pub template: usize,
    /// The common motion the predictions are corrected by at a re-acquisition.
    pub common_motion: CommonMotion,
    /// Frames after which an unmatched track is retired.
    pub retire_frames: usize,
}

impl Default for TrackerConfig {
    fn default() -> Self {
        TrackerConfig {
            window: 21,
            levels: 3,
            iterations: 30,
            fb_px: 1.0,
            max_tracks: 150,
            grid: (8, 6),
            min_distance_px: 10,
            quality: 0.01,
            detect_every: 1,
            depth_scale: 5000.0,
            depth_window: 5,
            guess: Guess::Prediction,
            max_gap_s: 0.1,
            blank_std: 2.0,
            frozen_diff: 0.25,
            search_px: 12.0,
            search_px_per_s: 80.0,
            search_sigmas: 3.0,
            ncc_min: 0.7,
            ncc_margin: 0.02,
            template: 21,
            common_motion: CommonMotion::Image,
            retire_frames: 30,
        }
    }
}

#[derive(Deserialize)]
struct File {
    tracker: Option<Section>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct Section {
    window: Option<Spanned<i64>>,
    levels: Option<Spanned<i64>>,
    iterations: Option<Spanned<i64>>,
    fb_px: Option<Spanned<f64>>,
    max_tracks: Option<Spanned<i64>>,
    grid: Option<Spanned<[i64; 2]>>,
    min_distance_px: Option<Spanned<i64>>,
    quality: Option<Spanned<f64>>,
    detect_every: Option<Spanned<i64>>,
    depth_scale: Option<Spanned<f64>>,
    depth_window: Option<Spanned<i64>>,
    guess: Option<Spanned<String>>,
    max_gap_s: Option<Spanned<f64>>,
    blank_std: Option<Spanned<f64>>,
    frozen_diff: Option<Spanned<f64>>,
    search_px: Option<Spanned<f64>>,
    search_px_per_s: Option<Spanned<f64>>,
    search_sigmas: Option<Spanned<f64>>,
    ncc_min: Option<Spanned<f64>>,
    ncc_margin: Option<Spanned<f64>>,
    template: Option<Spanned<i64>>,
    common_motion: Option<Spanned<String>>,
    retire_frames: Option<Spanned<i64>>,
}

/// A problem of the setup as a setting's error: `file:line:column: tracker.key` and what is
/// wrong.
fn setting(e: RegistryError) -> VisionError {
    match e {
        RegistryError::Located {
            file,
            line,
            column,
            key,
            message,
        } => {
            let place = match (line, column) {
                (Some(l), Some(c)) => format!("{file}:{l}:{c}"),
                _ => file,
            };
            let key = key.unwrap_or_else(|| "[tracker]".into());
            VisionError::setting(format!("{place}: {key}"), message)
        }
        other => VisionError::setting("[tracker]", other.to_string()),
    }
}

/// Reads one key of `[tracker]` ([`checked`]): `Ok(None)` if absent, the value if `ok`
/// accepts it, else an error at its place naming the requirement.
fn key<T: Quoted>(
    source: &Source<'_>,
    name: &str,
    v: &Option<Spanned<T>>,
    ok: impl Fn(T) -> bool,
    requirement: &str,
) -> Result<Option<T>, VisionError> {
    checked(source, &format!("tracker.{name}"), v, ok, requirement).map_err(setting)
}

impl TrackerConfig {
    /// The `[tracker]` table of the setup `text` (named `file` in messages), over `defaults`.
    ///
    /// # Errors
    /// An unknown key, a value of the wrong type or out of range, with its line and column.
    pub fn from_setup(text: &str, file: &str, defaults: Self) -> Result<Self, VisionError> {
        let source = Source::new(text, file);
        let parsed: File = toml::from_str(text).map_err(|e| setting(source.toml_error(&e)))?;
        let Some(s) = parsed.tracker else {
            return Ok(defaults);
        };
        let c = Self::tracking(&source, &s, defaults)?;
        Self::rest(&source, &s, c)
    }

    /// The Lucas–Kanade, detection and depth keys.
    fn tracking(at: &Source<'_>, s: &Section, mut c: Self) -> Result<Self, VisionError> {
        let odd = |lo: i64, hi: i64| move |v: i64| v % 2 == 1 && (lo..=hi).contains(&v);
        let pos = |v: f64| v.is_finite() && v > 0.0;
        if let Some(v) = key(at, "window", &s.window, odd(5, 63), "odd, 5 to 63 px")? {
            c.window = v as usize;
        }
        if let Some(v) = key(at, "levels", &s.levels, |v| (1..=8).contains(&v), "1 to 8")? {
            c.levels = v as usize;
        }
        let iterations = |v| (1..=1000).contains(&v);
        if let Some(v) = key(at, "iterations", &s.iterations, iterations, "1 to 1000")? {
            c.iterations = v as usize;
        }
        if let Some(v) = key(at, "fb_px", &s.fb_px, pos, "a distance > 0 px")? {
            c.fb_px = v;
        }
        let tracks = |v| (1..=100_000).contains(&v);
        if let Some(v) = key(at, "max_tracks", &s.max_tracks, tracks, "1 to 100000")? {
            c.max_tracks = v as usize;
        }
        if let Some(g) = &s.grid {
            let [a, b] = *g.get_ref();
            if !((1..=256).contains(&a) && (1..=256).contains(&b)) {
                let message = format!("[{a}, {b}] is out of range: 1 to 256 cells each way");
                return Err(setting(at.error_at_value("tracker.grid", g, &message)));
            }
            c.grid = (a as u32, b as u32);
        }
        let spacing = |v| (0..=1000).contains(&v);
        let distance = &s.min_distance_px;
        if let Some(v) = key(at, "min_distance_px", distance, spacing, "0 to 1000")? {
            c.min_distance_px = v as u32;
        }
        let fraction = |v: f64| v > 0.0 && v < 1.0;
        if let Some(v) = key(at, "quality", &s.quality, fraction, "in (0, 1)")? {
            c.quality = v;
        }
        let every = &s.detect_every;
        if let Some(v) = key(
            at,
            "detect_every",
            every,
            |v| (1..=1000).contains(&v),
            "1 to 1000",
        )? {
            c.detect_every = v as usize;
        }
        let what = "units per metre > 0";
        if let Some(v) = key(at, "depth_scale", &s.depth_scale, pos, what)? {
            c.depth_scale = v;
        }
        let what = "odd, 1 to 31";
        if let Some(v) = key(at, "depth_window", &s.depth_window, odd(1, 31), what)? {
            c.depth_window = v as usize;
        }
        if let Some(g) = &s.guess {
            c.guess = match g.get_ref().as_str() {
                "prediction" => Guess::Prediction,
                "last" => Guess::Last,
                other => {
                    let message = format!(
                        "`{}`: expected \"prediction\" or \"last\"",
                        vislink_core::text::quote(other)
                    );
                    return Err(setting(at.error_at_value("tracker.guess", g, &message)));
                }
            };
        }
        Ok(c)
    }

    /// The blackout and re-acquisition keys.
    fn rest(at: &Source<'_>, s: &Section, mut c: Self) -> Result<Self, VisionError> {
        let pos = |v: f64| v.is_finite() && v > 0.0;
        let nonneg = |v: f64| v.is_finite() && v >= 0.0;
        if let Some(v) = key(at, "max_gap_s", &s.max_gap_s, pos, "a time > 0 s")? {
            c.max_gap_s = v;
        }
        if let Some(v) = key(at, "blank_std", &s.blank_std, nonneg, "grey levels >= 0")? {
            c.blank_std = v;
        }
        if let Some(v) = key(
            at,
            "frozen_diff",
            &s.frozen_diff,
            nonneg,
            "grey levels >= 0",
        )? {
            c.frozen_diff = v;
        }
        if let Some(v) = key(at, "search_px", &s.search_px, pos, "a radius > 0 px")? {
            c.search_px = v;
        }
        let rate = "a growth >= 0 px/s";
        if let Some(v) = key(at, "search_px_per_s", &s.search_px_per_s, nonneg, rate)? {
            c.search_px_per_s = v;
        }
        if let Some(v) = key(at, "search_sigmas", &s.search_sigmas, pos, "> 0")? {
            c.search_sigmas = v;
        }
        let ncc = |v: f64| v > -1.0 && v < 1.0;
        if let Some(v) = key(at, "ncc_min", &s.ncc_min, ncc, "in (-1, 1)")? {
            c.ncc_min = v;
        }
        let margin = |v: f64| (0.0..1.0).contains(&v);
        if let Some(v) = key(at, "ncc_margin", &s.ncc_margin, margin, "in [0, 1)")? {
            c.ncc_margin = v;
        }
        let odd = |v: i64| v % 2 == 1 && (5..=63).contains(&v);
        if let Some(v) = key(at, "template", &s.template, odd, "odd, 5 to 63 px")? {
            c.template = v as usize;
        }
        let frames = |v| (1..=100_000).contains(&v);
        if let Some(v) = key(at, "retire_frames", &s.retire_frames, frames, "1 to 100000")? {
            c.retire_frames = v as usize;
        }
        if let Some(g) = &s.common_motion {
            c.common_motion = match g.get_ref().as_str() {
                "image" => CommonMotion::Image,
                "pose" => CommonMotion::Pose,
                other => {
                    let message = format!(
                        "`{}`: expected \"image\" or \"pose\"",
                        vislink_core::text::quote(other)
                    );
                    return Err(setting(at.error_at_value(
                        "tracker.common_motion",
                        g,
                        &message,
                    )));
                }
            };
        }
        Ok(c)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_overridden_and_errors_placed() {
        let text = "[robot]\nkind = \"camera\"\n[tracker]\nwindow = 15\nguess = \"last\"\n";
        let c = TrackerConfig::from_setup(text, "s.toml", TrackerConfig::default()).unwrap();
        assert_eq!((c.window, c.guess, c.levels), (15, Guess::Last, 3));
        let bad = "[tracker]\nwindow = 14\n";
        let e = TrackerConfig::from_setup(bad, "s.toml", TrackerConfig::default()).unwrap_err();
        assert!(
            e.to_string().starts_with("s.toml:2:10: tracker.window"),
            "{e}"
        );
        let margin = "[tracker]\nncc_margin = 1.5\n";
        let e = TrackerConfig::from_setup(margin, "s.toml", TrackerConfig::default());
        let e = e.unwrap_err().to_string();
        assert!(
            e.contains("tracker.ncc_margin") && e.contains("[0, 1)"),
            "{e}"
        );
        let every = "[tracker]\ndetect_every = 0\n";
        let e = TrackerConfig::from_setup(every, "s.toml", TrackerConfig::default()).unwrap_err();
        assert!(e.to_string().contains("detect_every"), "{e}");
        let text = "[tracker]\ndetect_every = 3\n";
        let c = TrackerConfig::from_setup(text, "s.toml", TrackerConfig::default()).unwrap();
        assert_eq!(c.detect_every, 3);
        let unknown = "[tracker]\nwindw = 15\n";
        let e = TrackerConfig::from_setup(unknown, "s.toml", TrackerConfig::default());
        assert!(e.unwrap_err().to_string().contains("windw"));
    }

    #[test]
    fn the_common_motion_is_read_and_checked() {
        assert_eq!(TrackerConfig::default().common_motion, CommonMotion::Image);
        let text = "[tracker]\ncommon_motion = \"pose\"\n";
        let c = TrackerConfig::from_setup(text, "s.toml", TrackerConfig::default()).unwrap();
        assert_eq!(c.common_motion, CommonMotion::Pose);
        let bad = "[tracker]\ncommon_motion = \"affine\"\n";
        let e = TrackerConfig::from_setup(bad, "s.toml", TrackerConfig::default()).unwrap_err();
        let e = e.to_string();
        assert!(
            e.starts_with("s.toml:2:17: tracker.common_motion") && e.contains("\"pose\""),
            "{e}"
        );
    }
}
