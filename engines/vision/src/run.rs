//! Driving a [`FrameSource`] through a [`Tracker`] to TRACKS.csv: the inputs fed up to each
//! frame's instant, the frames of the `--drop` windows removed (blackouts).

use crate::{FrameSource, TrackRow, Tracker, VisionError};
use std::io::Write;
use std::path::Path;

/// A window of frames removed, `a <= t < b` (seconds; relative to the first frame when
/// written `+A:+B`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DropWindow {
    /// Start, s.
    pub a: f64,
    /// End (excluded), s.
    pub b: f64,
    /// Both times relative to the first frame's.
    pub relative: bool,
}

impl std::str::FromStr for DropWindow {
    type Err = String;

    /// `A:B` or `+A:+B`.
    fn from_str(text: &str) -> Result<Self, String> {
        let (a, b) = text
            .split_once(':')
            .ok_or_else(|| format!("`{text}`: expected A:B or +A:+B (seconds)"))?;
        let (ra, rb) = (a.trim().starts_with('+'), b.trim().starts_with('+'));
        if ra != rb {
            return Err(format!("`{text}`: both ends relative (+A:+B) or neither"));
        }
        let num = |s: &str| -> Result<f64, String> {
            let s = s.trim().trim_start_matches('+');
            match s.parse::<f64>() {
                Ok(v) if v.is_finite() => Ok(v),
                _ => Err(format!("`{text}`: `{s}` is not a finite number of seconds")),
            }
        };
        let (a, b) = (num(a)?, num(b)?);
        if b <= a {
            return Err(format!("`{text}`: the end must be after the start"));
        }
        Ok(DropWindow { a, b, relative: ra })
    }
}

impl DropWindow {
    /// Whether the frame at `t` is dropped, the first frame being at `t0`.
    pub fn drops(&self, t: f64, t0: f64) -> bool {
        let t = if self.relative { t - t0 } else { t };
        self.a <= t && t < self.b
    }
}

/// What a run did.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct RunSummary {
    /// The tracker's counts.
    pub counters: crate::TrackerCounters,
    /// Rows written.
    pub rows: u64,
    /// Frames dropped by `--drop`.
    pub dropped: u64,
    /// The first and the last frame's time, s.
    pub t_first: f64,
    /// The last frame's time, s.
    pub t_last: f64,
}

/// Something that sees every frame's rows (an overlay writer, a study).
pub trait FrameObserver {
    /// The rows at a frame (`image` is `None` for a dropped frame).
    ///
    /// # Errors
    /// The observer's own (a file it cannot write).
    fn frame(
        &mut self,
        t: f64,
        image: Option<&image::GrayImage>,
        rows: &[TrackRow],
    ) -> Result<(), VisionError>;
}

/// Runs `source` through `tracker`, writing TRACKS.csv (`t,id,u,v,z,source`) to `out`
/// (named `out_name` in messages) and telling `observer` every frame.
///
/// # Errors
/// The source's (an image that cannot be read), the tracker's, a failed write.
pub fn run(
    source: &mut dyn FrameSource,
    tracker: &mut Tracker,
    drops: &[DropWindow],
    (out, out_name): (&mut dyn Write, &str),
    mut observer: Option<&mut dyn FrameObserver>,
) -> Result<RunSummary, VisionError> {
    let write_error = |e: std::io::Error| VisionError::Write {
        path: out_name.to_string(),
        message: e.to_string(),
    };
    writeln!(out, "t,id,u,v,z,source").map_err(write_error)?;
    let inputs = source.inputs().to_vec();
    let mut next_input = 0;
    let mut summary = RunSummary::default();
    let mut t0 = None;
    while let Some(frame) = source.next_frame()? {
        let t = frame.t;
        let first = *t0.get_or_insert(t);
        if summary.counters.frames == 0 {
            summary.t_first = t;
        }
        let instant = tracker.image_instant(t);
        while next_input < inputs.len() && inputs[next_input].t <= instant {
            let s = inputs[next_input];
            tracker.input(s.t, s.twist)?;
            next_input += 1;
        }
        let dropped = drops.iter().any(|d| d.drops(t, first));
        let rows = if dropped {
            summary.dropped += 1;
            tracker.missing_frame(t)?
        } else {
            tracker.frame_lazy(t, &frame.gray, &frame.depth)?
        };
        for r in rows {
            writeln!(
                out,
                "{},{},{:.4},{:.4},{:.5},{}",
                r.t,
                r.id,
                r.u,
                r.v,
                r.z,
                r.source.name()
            )
            .map_err(write_error)?;
        }
        summary.rows += rows.len() as u64;
        if let Some(o) = observer.as_deref_mut() {
            o.frame(t, (!dropped).then_some(&frame.gray), rows)?;
        }
        summary.counters = tracker.counters();
        summary.t_last = t;
        source.recycle(frame);
    }
    Ok(summary)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn drop_windows_parse_and_apply() {
        let d: DropWindow = "+0.5:+1.5".parse().unwrap();
        assert!(d.relative && d.drops(100.6, 100.0) && !d.drops(101.5, 100.0));
        let d: DropWindow = "3:4".parse().unwrap();
        assert!(d.drops(3.0, 0.0) && !d.drops(4.0, 0.0));
        assert!("+1:2".parse::<DropWindow>().is_err());
        assert!("2:1".parse::<DropWindow>().is_err());
        assert!("a:1".parse::<DropWindow>().is_err());
    }
}

/// Where the frames come from on the command line.
#[derive(Debug, Clone, Copy)]
pub enum SourcePaths<'a> {
    /// `--tum DIR`.
    Tum(&'a Path),
    /// `--images DIR --timestamps T.csv --inputs INPUTS.csv`.
    Images {
        /// The image folder.
        dir: &'a Path,
        /// `t,image[,depth]`.
        timestamps: &'a Path,
        /// `t,vx,vy,vz,wx,wy,wz`.
        inputs: &'a Path,
    },
}

/// The files of `vislink track`.
#[derive(Debug, Clone, Copy)]
pub struct TrackFiles<'a> {
    /// SETUP.toml.
    pub setup: &'a Path,
    /// The frames.
    pub source: SourcePaths<'a>,
    /// TRACKS.csv.
    pub out: &'a Path,
    /// EST.csv: every frame's rows with the filter's 1-sigma (`sigma_u, sigma_v`, empty
    /// for the plain schemes).
    pub est: Option<&'a Path>,
    /// The overlay folder.
    pub overlay: Option<&'a Path>,
}

/// EST.csv's writer.
struct Estimates<W: Write> {
    out: W,
    name: String,
}

impl<W: Write> FrameObserver for Estimates<W> {
    fn frame(
        &mut self,
        _t: f64,
        _: Option<&image::GrayImage>,
        rows: &[TrackRow],
    ) -> Result<(), VisionError> {
        let e = |e: std::io::Error| VisionError::Write {
            path: self.name.clone(),
            message: e.to_string(),
        };
        for r in rows {
            let (su, sv) = r.sigma.map_or((String::new(), String::new()), |(a, b)| {
                (format!("{a:.4}"), format!("{b:.4}"))
            });
            writeln!(
                self.out,
                "{},{},{:.4},{:.4},{:.5},{},{su},{sv}",
                r.t,
                r.id,
                r.u,
                r.v,
                r.z,
                r.source.name()
            )
            .map_err(e)?;
        }
        Ok(())
    }
}

/// Both observers of a run.
struct Observers<'a> {
    est: Option<&'a mut dyn FrameObserver>,
    overlay: Option<&'a mut crate::overlay::Overlay>,
}

impl FrameObserver for Observers<'_> {
    fn frame(
        &mut self,
        t: f64,
        image: Option<&image::GrayImage>,
        rows: &[TrackRow],
    ) -> Result<(), VisionError> {
        if let Some(e) = self.est.as_deref_mut() {
            e.frame(t, image, rows)?;
        }
        if let Some(o) = self.overlay.as_deref_mut() {
            o.frame(t, image, rows)?;
        }
        Ok(())
    }
}

/// The outputs of `vislink track`.
#[derive(Debug, Clone, Copy)]
pub struct TrackOutputs<'a> {
    /// TRACKS.csv.
    pub out: &'a Path,
    /// EST.csv, if asked.
    pub est: Option<&'a Path>,
    /// The overlay folder, if asked.
    pub overlay: Option<&'a Path>,
}

/// The tracker's settings of the setup file `setup` (its `[tracker]` table over
/// `defaults`), with the setup's text.
///
/// # Errors
/// A file that cannot be read; an invalid `[tracker]` table.
pub fn tracker_config(
    setup: &Path,
    defaults: crate::TrackerConfig,
) -> Result<crate::TrackerConfig, VisionError> {
    let text = std::fs::read_to_string(setup).map_err(|e| VisionError::Io {
        path: setup.display().to_string(),
        action: "read",
        message: e.to_string(),
    })?;
    crate::TrackerConfig::from_setup(&text, &setup.display().to_string(), defaults)
}

/// `vislink track`: reads the setup (its `[tracker]` table over the defaults, the depth
/// unit 1/5000 m for a TUM folder and 1/1000 m otherwise), opens the source and runs it
/// ([`track_source`]).
///
/// # Errors
/// The setup's, the source's, the tracker's, an output's.
pub fn track_files(
    registry: &vislink_registry::Registry,
    files: TrackFiles<'_>,
    drops: &[DropWindow],
) -> Result<RunSummary, VisionError> {
    let setup = vislink_replay::ReplaySetup::from_file_with(files.setup, registry)?;
    let mut defaults = crate::TrackerConfig::default();
    let mut source: Box<dyn FrameSource> = match files.source {
        SourcePaths::Tum(dir) => Box::new(crate::TumSource::open(dir)?),
        SourcePaths::Images {
            dir,
            timestamps,
            inputs,
        } => {
            defaults.depth_scale = 1000.0;
            Box::new(crate::ImageDirSource::open(dir, timestamps, inputs)?)
        }
    };
    let config = tracker_config(files.setup, defaults)?;
    let outputs = TrackOutputs {
        out: files.out,
        est: files.est,
        overlay: files.overlay,
    };
    let guarded = [vislink_io::Input::new(files.setup, "setup")];
    track_source(&setup, config, source.as_mut(), outputs, &guarded, drops)
}

/// Runs `source` through a [`Tracker`] of `setup` and `config` and writes TRACKS.csv (and
/// EST.csv, the overlays). The outputs appear only complete (written aside and renamed),
/// and none of them may be one of `guarded`.
///
/// # Errors
/// The source's, the tracker's, an output's.
pub fn track_source(
    setup: &vislink_replay::ReplaySetup,
    config: crate::TrackerConfig,
    source: &mut dyn FrameSource,
    files: TrackOutputs<'_>,
    guarded: &[vislink_io::Input<'_>],
    drops: &[DropWindow],
) -> Result<RunSummary, VisionError> {
    use vislink_io::Output;
    let mut tracker = Tracker::new(setup, config)?;
    let file_error = |e: vislink_io::FileError| VisionError::Write {
        path: String::new(),
        message: e.to_string(),
    };
    let mut out = Output::create(files.out, guarded).map_err(file_error)?;
    let mut est = match files.est {
        Some(p) => {
            let mut o = Output::create(p, guarded).map_err(file_error)?;
            writeln!(o, "t,id,u,v,z,source,sigma_u,sigma_v").map_err(|e| VisionError::Write {
                path: p.display().to_string(),
                message: e.to_string(),
            })?;
            Some(Estimates {
                out: o,
                name: p.display().to_string(),
            })
        }
        None => None,
    };
    let mut overlay = files
        .overlay
        .map(crate::overlay::Overlay::new)
        .transpose()?;
    let mut observers = Observers {
        est: est.as_mut().map(|e| e as &mut dyn FrameObserver),
        overlay: overlay.as_mut(),
    };
    let name = files.out.display().to_string();
    let summary = run(
        source,
        &mut tracker,
        drops,
        (&mut out, &name),
        Some(&mut observers),
    )?;
    if let Some(o) = overlay.as_mut() {
        o.finish()?;
    }
    out.commit().map_err(file_error)?;
    if let Some(e) = est {
        e.out.commit().map_err(file_error)?;
    }
    Ok(summary)
}
