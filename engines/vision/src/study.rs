//! The measurements of the book's "Front end" chapter, as functions that the tests and the
//! `front_end` example run: tracks lost in view with frames dropped, prediction-aided
//! against plain KLT.

use crate::{FrameSource, Guess, Tracker, TrackerConfig, TrackerCounters, TumSource, VisionError};
use std::path::Path;
use vislink_replay::ReplaySetup;

/// The minimal setup of a TUM folder: a free camera, the folder's `camera_info.yaml`, the
/// exact scheme.
///
/// # Errors
/// A folder without a calibration, an invalid one.
pub fn tum_setup(dir: &Path) -> Result<ReplaySetup, VisionError> {
    let dir = dir.canonicalize().map_err(|e| VisionError::Io {
        path: dir.display().to_string(),
        action: "open",
        message: e.to_string(),
    })?;
    let text = format!(
        "[robot]\nkind = \"camera\"\n[camera]\ncalibration = {:?}\n[estimator]\nscheme = \"exact\"\n",
        dir.join("camera_info.yaml").display().to_string()
    );
    Ok(ReplaySetup::from_toml_str(&text, "(front-end study)")?)
}

/// Runs the TUM folder `dir` keeping 1 frame in `keep_every` (the others are never given:
/// a lower frame rate, not a blackout), every search started as `guess` says; the counts.
///
/// # Errors
/// The folder's, the tracker's.
pub fn lost_tracks(
    dir: &Path,
    keep_every: usize,
    guess: Guess,
) -> Result<TrackerCounters, VisionError> {
    let setup = tum_setup(dir)?;
    let config = TrackerConfig {
        guess,
        max_gap_s: 1.0,
        ..TrackerConfig::default()
    };
    let mut tracker = Tracker::new(&setup, config)?;
    let mut source = TumSource::open(dir)?;
    let inputs = source.inputs().to_vec();
    let mut next = 0;
    let mut k = 0;
    while let Some(frame) = source.next_frame()? {
        k += 1;
        if (k - 1) % keep_every != 0 {
            source.recycle(frame);
            continue;
        }
        while next < inputs.len() && inputs[next].t <= frame.t {
            tracker.input(inputs[next].t, inputs[next].twist)?;
            next += 1;
        }
        tracker.frame_lazy(frame.t, &frame.gray, &frame.depth)?;
        source.recycle(frame);
    }
    Ok(tracker.counters())
}
