//! The live front end: [`Tracker`] takes the camera's inputs and its images (with depth) at
//! their instants, tracks features with Lucas–Kanade searches started from the
//! reconstruction's predictions, reconstructs every track through a blackout, and gives the
//! tracks lost in it their labels back by appearance.

use crate::appearance::{self, Candidate};
use crate::config::{Guess, TrackerConfig};
use crate::consensus::{CommonMotion, DepthPair, ImageMotion, Pair, PoseCorrection};
use crate::depth::{depth_at, grey_std, mean_abs_difference};
use crate::lens::RawCamera;
use crate::source::{DepthImage, FrameDepth, InputSample};
use crate::{VisionError, motion::camera_motion};
use image::GrayImage;
use nalgebra::Isometry3;
use optical_flow_lk::{DetectorContext, Grid, TrackParams, TrackStatus, TrackerContext};
use std::sync::Arc;
use vislink_replay::{ReplayOverrides, ReplaySetup};
use vislink_stream::{Observation, StreamEstimator};

/// Where a row of the tracks comes from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RowSource {
    /// Measured by Lucas–Kanade from the previous frame.
    Tracked,
    /// Reconstructed: the frame is missing, blank or frozen, or the track is unmatched.
    Predicted,
    /// Found again by appearance after a blackout.
    Reacquired,
}

impl RowSource {
    /// The name written in TRACKS.csv's `source` column.
    pub fn name(self) -> &'static str {
        match self {
            RowSource::Tracked => "tracked",
            RowSource::Predicted => "predicted",
            RowSource::Reacquired => "reacquired",
        }
    }
}

/// One track at one frame: TRACKS.csv's row `t,id,u,v,z,source`.
#[derive(Debug, Clone, PartialEq)]
pub struct TrackRow {
    /// The frame's time, s.
    pub t: f64,
    /// The track's label.
    pub id: Arc<str>,
    /// Raw pixel.
    pub u: f64,
    /// Raw pixel.
    pub v: f64,
    /// The reconstruction's depth, m.
    pub z: f64,
    /// Where it comes from.
    pub source: RowSource,
    /// With the filter, the 1-sigma of the prediction, px (`σ_X`, `σ_Y`); `None` otherwise.
    pub sigma: Option<(f64, f64)>,
}

/// Counts over a run.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct TrackerCounters {
    /// Frames given (blackout frames included).
    pub frames: u64,
    /// Frames of a blackout: dropped, blank, frozen.
    pub blackout_frames: u64,
    /// Blank frames detected.
    pub blank: u64,
    /// Frozen frames detected.
    pub frozen: u64,
    /// Gaps in the timestamps longer than `max_gap_s`.
    pub gaps: u64,
    /// Tracks born.
    pub births: u64,
    /// Observations tracked frame to frame.
    pub tracked: u64,
    /// Tracks whose Lucas–Kanade search failed while their prediction was in view.
    pub lost_in_view: u64,
    /// Tracks given their label back by appearance.
    pub reacquired: u64,
    /// Re-acquisitions refused as ambiguous: a rival candidate nearby looks as alike.
    pub ambiguous: u64,
    /// Tracks retired unmatched, or lost.
    pub retired: u64,
    /// The sum over ended tracks of the frames each was tracked in (for the mean life).
    pub life_frames: u64,
    /// Tracks ended (lost, retired, out of view).
    pub ended: u64,
}

impl TrackerCounters {
    /// The mean number of frames a track was observed in, over the tracks that ended.
    pub fn mean_life(&self) -> f64 {
        if self.ended == 0 {
            0.0
        } else {
            self.life_frames as f64 / self.ended as f64
        }
    }
}

/// A track's last sight: where, how deep, in which image.
#[derive(Debug, Clone)]
struct Sight {
    t: f64,
    uv: (f64, f64),
    z: f64,
    image: Arc<GrayImage>,
}

#[derive(Debug, Clone)]
struct Track {
    id: Arc<str>,
    uv: (f64, f64),
    /// Frames since the last sight (0: seen in the last good frame).
    missed: usize,
    /// Frames observed.
    life: u64,
    sight: Sight,
    /// How it was found in the last good frame, `None` if it was not.
    found: Option<RowSource>,
}

/// The image front end over a [`StreamEstimator`] (see the module documentation).
pub struct Tracker {
    config: TrackerConfig,
    camera: RawCamera,
    stream: StreamEstimator,
    filtered: bool,
    /// `[camera] time_offset`, s: a frame stamped `t` is at `t + time_offset` on the inputs'
    /// clock.
    time_offset: f64,
    /// `[camera] readout`, s: a rolling shutter's rows are read top to bottom over it.
    readout: f64,
    start: Vec<f64>,
    klt: TrackerContext,
    detector: DetectorContext,
    tracks: Vec<Track>,
    next_id: u64,
    inputs: Vec<InputSample>,
    last_good: Option<(f64, Arc<GrayImage>)>,
    /// The images kept as last sights, reused once no track and no frame holds them (a
    /// frame copies into one instead of allocating).
    sights: Vec<Arc<GrayImage>>,
    /// A blackout happened since the last good frame.
    in_blackout: bool,
    /// How far out of the image, px, an unfound track's prediction may be at a good frame
    /// before the track ends (the setup's `[tracks] margin_px`).
    view_margin_px: f64,
    /// Good frames since the last detection.
    since_detection: usize,
    started: bool,
    size: Option<(u32, u32)>,
    counters: TrackerCounters,
    rows: Vec<TrackRow>,
}

impl std::fmt::Debug for Tracker {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Tracker")
            .field("config", &self.config)
            .field("tracks", &self.tracks.len())
            .field("counters", &self.counters)
            .finish()
    }
}

/// What the tracker does with a frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Kind {
    Good,
    Blank,
    Frozen,
}

impl Tracker {
    /// A tracker of the camera of `setup` (its calibration, its robot, its scheme: a plain
    /// scheme, or the filter with the setup's `[noise]`), with `config`.
    ///
    /// # Errors
    /// The estimator's setting errors (a filter without `[noise]`, an unknown scheme).
    pub fn new(setup: &ReplaySetup, config: TrackerConfig) -> Result<Self, VisionError> {
        // A point the reconstruction carries out of the image during a blackout may come
        // back before the image does: the estimator lets no track die of leaving the view,
        // and the tracker ends the unfound tracks out of view at the good frames itself.
        let view_margin_px = setup.tracks.margin_px;
        let mut carried = setup.clone();
        carried.tracks.margin_px = f64::MAX;
        let (stream, _, _) =
            vislink_replay::stream_estimator(&carried, &ReplayOverrides::default())?;
        let filtered = stream.covariance().is_some();
        Ok(Tracker {
            config,
            camera: RawCamera::new(&setup.camera, setup.calibrated.as_ref()),
            stream,
            filtered,
            time_offset: setup.time_offset,
            readout: setup.readout,
            start: setup.robot.start.clone(),
            klt: TrackerContext::new(),
            detector: DetectorContext::new(),
            tracks: Vec::new(),
            next_id: 0,
            inputs: Vec::new(),
            last_good: None,
            sights: Vec::new(),
            in_blackout: false,
            view_margin_px,
            since_detection: 0,
            started: false,
            size: None,
            counters: TrackerCounters::default(),
            rows: Vec::new(),
        })
    }

    /// The settings.
    pub fn config(&self) -> &TrackerConfig {
        &self.config
    }

    /// The estimator underneath.
    pub fn stream(&self) -> &StreamEstimator {
        &self.stream
    }

    /// The counts so far.
    pub fn counters(&self) -> TrackerCounters {
        self.counters
    }

    /// The raw camera.
    pub fn camera(&self) -> &RawCamera {
        &self.camera
    }

    /// The instant, on the inputs' clock, at which the frame stamped `t` is whole:
    /// `t + time_offset + readout/2` (`[camera] time_offset` and `readout`; the stamp is the
    /// middle row's exposure). Give the inputs up to it before the frame.
    pub fn image_instant(&self, t: f64) -> f64 {
        t + self.time_offset + self.readout / 2.0
    }

    /// The instant, on the inputs' clock, at which row `v` (raw pixels) of the frame stamped
    /// `t` of `height` rows was exposed: `t + time_offset + (v/height − 1/2) · readout`, the
    /// row clamped to the image.
    fn row_instant(&self, t: f64, v: f64, height: u32) -> f64 {
        let row = (v / f64::from(height.max(1))).clamp(0.0, 1.0) - 0.5;
        t + self.time_offset + row * self.readout
    }

    fn stream_error(t: f64) -> impl Fn(vislink_stream::StreamError) -> VisionError {
        move |source| VisionError::Stream { t, source }
    }

    fn ensure_started(&mut self, t: f64) -> Result<(), VisionError> {
        if !self.started {
            self.stream
                .start(t, &self.start)
                .map_err(Self::stream_error(t))?;
            self.started = true;
        }
        Ok(())
    }

    /// The camera's body twist `[vx, vy, vz, wx, wy, wz]` from `t` on (its optical frame).
    ///
    /// # Errors
    /// A time before the present, a twist that is not finite.
    pub fn input(&mut self, t: f64, twist: [f64; 6]) -> Result<(), VisionError> {
        self.ensure_started(t)?;
        self.stream
            .input(t, &twist, &[])
            .map_err(Self::stream_error(t))?;
        self.inputs.push(InputSample { t, twist });
        Ok(())
    }

    /// The predicted raw pixel, depth and (with the filter) 1-sigma of live track `id`.
    fn predict(&self, id: &str) -> Option<Prediction> {
        let [x, y, z] = self.stream.track(id)?;
        let uv = self.camera.state_to_raw(x, y)?;
        let sigma = self.stream.track_sigma(id).map(|s| (s[0], s[1]));
        Some((uv, z, sigma))
    }

    fn in_view(&self, uv: (f64, f64), margin: f64) -> bool {
        in_view(self.size, uv, margin)
    }

    /// A frame that does not come (dropped, or lost in transmission) at `t`: every live
    /// track reconstructed there (rows of source `predicted`).
    ///
    /// # Errors
    /// The estimator's refusal (a time before the present).
    pub fn missing_frame(&mut self, t: f64) -> Result<&[TrackRow], VisionError> {
        self.ensure_started(t + self.time_offset)?;
        self.counters.frames += 1;
        self.counters.blackout_frames += 1;
        self.blackout_rows(t)
    }

    /// Every live track predicted at the frame stamped `t`: at its middle row's instant.
    fn blackout_rows(&mut self, t: f64) -> Result<&[TrackRow], VisionError> {
        let at = t + self.time_offset;
        if at > self.stream.time() {
            self.stream.advance(at).map_err(Self::stream_error(at))?;
        }
        self.in_blackout = true;
        self.sync_deaths();
        self.rows.clear();
        for i in 0..self.tracks.len() {
            if let Some((uv, z, sigma)) = self.predict(&self.tracks[i].id) {
                self.tracks[i].uv = uv;
                let id = Arc::clone(&self.tracks[i].id);
                self.rows.push(TrackRow {
                    t,
                    id,
                    u: uv.0,
                    v: uv.1,
                    z,
                    source: RowSource::Predicted,
                    sigma,
                });
            }
        }
        Ok(&self.rows)
    }

    /// Drops the tracks the estimator no longer has (their point left the image).
    fn sync_deaths(&mut self) {
        let before = self.tracks.len();
        let stream = &self.stream;
        let mut ended = 0;
        let mut life = 0;
        self.tracks.retain(|tr| {
            let live = stream.track(&tr.id).is_some();
            if !live {
                ended += 1;
                life += tr.life;
            }
            live
        });
        debug_assert!(self.tracks.len() + ended == before);
        self.counters.ended += ended as u64;
        self.counters.life_frames += life;
    }

    /// The image `gray` taken at `t`, with its registered `depth` if any: tracks, re-acquires
    /// after a blackout, detects new features where the image has few, fuses, and returns
    /// every live track's row at `t`. A blank or frozen image is a blackout frame.
    ///
    /// # Errors
    /// An image of another size than the first; the estimator's refusal.
    pub fn frame(
        &mut self,
        t: f64,
        gray: &GrayImage,
        depth: Option<&DepthImage>,
    ) -> Result<&[TrackRow], VisionError> {
        self.frame_with(t, gray, DepthRef::Given(depth))
    }

    /// [`frame`](Tracker::frame) with a depth decoded only if the frame needs one (a birth,
    /// a re-acquisition, a tracked observation of a plain scheme), at most once.
    ///
    /// # Errors
    /// As [`frame`](Tracker::frame), and the depth's decoding error (naming its file).
    pub fn frame_lazy(
        &mut self,
        t: f64,
        gray: &GrayImage,
        depth: &FrameDepth,
    ) -> Result<&[TrackRow], VisionError> {
        self.frame_with(t, gray, DepthRef::Lazy(depth))
    }

    fn frame_with(
        &mut self,
        t: f64,
        gray: &GrayImage,
        depth: DepthRef<'_>,
    ) -> Result<&[TrackRow], VisionError> {
        self.ensure_started(self.image_instant(t))?;
        self.counters.frames += 1;
        match self.size {
            Some(s) if s != gray.dimensions() => {
                return Err(VisionError::Image {
                    path: format!("the image at t = {t} s"),
                    message: format!(
                        "{}x{}, but the first image was {}x{}",
                        gray.width(),
                        gray.height(),
                        s.0,
                        s.1
                    ),
                });
            }
            _ => self.size = Some(gray.dimensions()),
        }
        match self.classify(gray) {
            Kind::Blank => {
                self.counters.blank += 1;
                self.counters.blackout_frames += 1;
                return self.blackout_rows(t);
            }
            Kind::Frozen => {
                self.counters.frozen += 1;
                self.counters.blackout_frames += 1;
                return self.blackout_rows(t);
            }
            Kind::Good => {}
        }
        if let Some((t_last, _)) = &self.last_good
            && t - t_last > self.config.max_gap_s
        {
            self.counters.gaps += 1;
            self.in_blackout = true;
        }
        let whole = self.image_instant(t);
        if whole > self.stream.time() {
            self.stream
                .advance(whole)
                .map_err(Self::stream_error(whole))?;
        }
        self.sync_deaths();
        self.klt.advance(gray, self.config.levels);
        let mut sources = vec![None; self.tracks.len()];
        if !self.in_blackout {
            self.track_klt(&mut sources);
        }
        self.reacquire(t, gray, &mut sources);
        self.fuse(t, gray, depth, &sources)
    }

    fn classify(&self, gray: &GrayImage) -> Kind {
        if grey_std(gray) < self.config.blank_std {
            return Kind::Blank;
        }
        match &self.last_good {
            Some((_, last)) if mean_abs_difference(gray, last) < self.config.frozen_diff => {
                Kind::Frozen
            }
            _ => Kind::Good,
        }
    }

    fn params(&self) -> TrackParams {
        TrackParams {
            window_size: self.config.window,
            max_iterations: self.config.iterations,
            min_eigen_threshold: optical_flow_lk::DEFAULT_MIN_EIGEN_THRESHOLD,
        }
    }

    /// Lucas–Kanade from the last good frame for the tracks seen there, each started at its
    /// prediction (or its last position), with the forward-backward check; a track that
    /// fails is ended (counted lost in view if its prediction is in view).
    fn track_klt(&mut self, sources: &mut Vec<Located>) {
        let seen: Vec<usize> = (0..self.tracks.len())
            .filter(|&i| self.tracks[i].missed == 0)
            .collect();
        if seen.is_empty() {
            return;
        }
        let prev: Vec<(f32, f32)> = seen
            .iter()
            .map(|&i| {
                let (u, v) = self.tracks[i].uv;
                (u as f32, v as f32)
            })
            .collect();
        let predicted: Vec<Option<(f64, f64)>> = seen
            .iter()
            .map(|&i| self.predict(&self.tracks[i].id).map(|p| p.0))
            .collect();
        let guesses: Vec<(f32, f32)> = predicted
            .iter()
            .zip(&prev)
            .map(|(p, &last)| p.map_or(last, |(u, v)| (u as f32, v as f32)))
            .collect();
        let guess = match self.config.guess {
            Guess::Prediction => Some(&guesses[..]),
            Guess::Last => None,
        };
        let params = self.params();
        let fb = self.config.fb_px as f32;
        let results = self.klt.track_fb(&prev, guess, params, fb).to_vec();
        let margin = (self.config.window / 2) as f64;
        let mut lost = Vec::new();
        for (k, &i) in seen.iter().enumerate() {
            let r = results[k];
            let uv = (f64::from(r.pos.0), f64::from(r.pos.1));
            if r.status == TrackStatus::Tracked && self.in_view(uv, 0.0) {
                sources[i] = Some((uv, RowSource::Tracked));
            } else {
                if predicted[k].is_some_and(|p| self.in_view(p, margin)) {
                    self.counters.lost_in_view += 1;
                }
                lost.push(i);
            }
        }
        self.end_tracks(&lost, sources);
    }

    /// Ends the tracks at `indices` (sorted), keeping `sources` aligned.
    fn end_tracks(&mut self, indices: &[usize], sources: &mut Vec<Located>) {
        for &i in indices.iter().rev() {
            let tr = self.tracks.remove(i);
            sources.remove(i);
            self.counters.ended += 1;
            self.counters.retired += 1;
            self.counters.life_frames += tr.life;
        }
    }
}

/// A frame's depth as the tracker reads it: given (decoded or absent), or decoded when
/// first needed.
#[derive(Debug, Clone, Copy)]
enum DepthRef<'a> {
    Given(Option<&'a DepthImage>),
    Lazy(&'a FrameDepth),
}

impl<'a> DepthRef<'a> {
    fn get(self) -> Result<Option<&'a DepthImage>, VisionError> {
        match self {
            DepthRef::Given(d) => Ok(d),
            DepthRef::Lazy(d) => d.get(),
        }
    }
}

/// The depth image's robust value at a raw pixel (metres), `None` where it has none; the
/// error of a depth that cannot be decoded.
type DepthAt<'a> = dyn Fn((f64, f64)) -> Result<Option<f64>, VisionError> + 'a;

/// A new corner: its raw pixel and its depth (m), if the depth image has one there.
type Birth = ((f64, f64), Option<f64>);

/// Whether the raw pixel `(u, v)` is at least `margin` px inside an image of `size`.
fn in_view(size: Option<(u32, u32)>, (u, v): (f64, f64), margin: f64) -> bool {
    let Some((w, h)) = size else {
        return false;
    };
    u >= margin && v >= margin && u < f64::from(w) - 1.0 - margin && v < f64::from(h) - 1.0 - margin
}

/// A track's predicted raw pixel, depth (m) and, with the filter, 1-sigma (px).
type Prediction = ((f64, f64), f64, Option<(f64, f64)>);

/// A track searched for by appearance.
#[derive(Debug)]
struct Pending {
    /// Its index among the tracks.
    i: usize,
    /// Its predicted raw pixel.
    p: (f64, f64),
    /// Its predicted depth, m.
    z: f64,
    /// Its last-sight template warped by that motion.
    tpl: appearance::Template,
    /// Its candidates, best first.
    cands: Vec<Candidate>,
}

/// Where a track was found in a frame, and how; `None`: not found.
type Located = Option<((f64, f64), RowSource)>;

/// The search radius of a track unseen for `dt` seconds.
fn radius(config: &TrackerConfig, dt: f64, sigma: Option<(f64, f64)>) -> f64 {
    let r = match sigma {
        Some((sx, sy)) => config.search_sigmas * sx.max(sy),
        None => config.search_px_per_s * dt,
    };
    r.max(config.search_px).min(80.0)
}

impl Tracker {
    /// Re-acquisition by appearance of every track not tracked in this frame: the warped
    /// template searched around the prediction; the common motion of the predictions
    /// (a map of the image, or with `common_motion = "pose"` a correction of the camera
    /// pose if it explains as many best candidates; see [`Common`]); a global assignment
    /// of the candidates consistent with it; a refusal of the ambiguous ones (a rival peak
    /// nearby as alike, see [`ambiguous`]); then a translational Lucas–Kanade.
    fn reacquire(&mut self, t: f64, gray: &GrayImage, sources: &mut [Located]) {
        let pending = self.search_lost(t, gray, sources);
        if pending.is_empty() {
            return;
        }
        let common = self.common_motion(&pending);
        let moved: Vec<(f64, f64)> = pending
            .iter()
            .map(|p| common.moved(&self.camera, p.p, p.z))
            .collect();
        let gate_px = (self.config.search_px / 2.0).max(4.0);
        let margin = self.config.ncc_margin as f32;
        let (columns, pairs) = candidate_pairs(&pending, &moved, gate_px, self.config.ncc_min);
        let assigned =
            vislink_stream::association::assign_pairs(pending.len(), columns.len(), &pairs, 1.0);
        for (k, a) in assigned.iter().enumerate() {
            let Some(j) = *a else { continue };
            let p = &pending[k];
            let start = columns[j];
            if ambiguous(&p.cands, start, 2.0 * gate_px, margin) {
                self.counters.ambiguous += 1;
                continue;
            }
            let uv = appearance::refine(gray, &p.tpl, start).unwrap_or(start);
            sources[p.i] = Some((uv, RowSource::Reacquired));
            self.counters.reacquired += 1;
        }
    }

    /// The common motion of the predictions to their best candidates: the map of the
    /// image ([`ImageMotion`]); with [`CommonMotion::Pose`], the robust fit of a camera
    /// pose correction ([`PoseCorrection`], started from the map's residuals) if it
    /// explains (within 2 px) at least as many as the map.
    fn common_motion(&self, pending: &[Pending]) -> Common {
        let cam = &self.camera;
        let mut raw: Vec<Pair> = Vec::new();
        let mut depth: Vec<DepthPair> = Vec::new();
        for p in pending {
            let c = p.cands[0].uv;
            if let (Some(np), Some(nc)) = (
                cam.raw_to_normalized(p.p.0, p.p.1),
                cam.raw_to_normalized(c.0, c.1),
            ) {
                raw.push((p.p, c));
                depth.push(DepthPair {
                    p: np,
                    z: p.z,
                    c: nc,
                });
            }
        }
        let image = Common::Image(ImageMotion::fit(&raw));
        if self.config.common_motion == CommonMotion::Image {
            return image;
        }
        let residual = |m: &Common, (p, c): (&Pair, &DepthPair)| {
            let q = m.moved(cam, p.0, c.z);
            (q.0 - p.1.0).hypot(q.1 - p.1.1)
        };
        let start: Vec<f64> = raw
            .iter()
            .zip(&depth)
            .map(|pc| residual(&image, pc))
            .collect();
        let Some(pose) = PoseCorrection::fit(&depth, &start, cam.focal()) else {
            return image;
        };
        let pose = Common::Pose(pose);
        let inliers = |m: &Common| {
            raw.iter()
                .zip(&depth)
                .filter(|&pc| residual(m, pc) < 2.0)
                .count()
        };
        if inliers(&pose) >= inliers(&image) {
            pose
        } else {
            image
        }
    }

    /// The appearance search of every track not found in this frame whose prediction is in
    /// view: its last-sight template warped by the predicted motion, its NCC candidates.
    fn search_lost(&self, t: f64, gray: &GrayImage, sources: &[Located]) -> Vec<Pending> {
        let side = self.config.template;
        let margin = (side / 2 + 1) as f64;
        let mut pending: Vec<Pending> = Vec::new();
        let mut motions: Vec<(f64, Isometry3<f64>)> = Vec::new();
        for (i, found) in sources.iter().enumerate() {
            if found.is_some() {
                continue;
            }
            let Some((p, z, sigma)) = self.predict(&self.tracks[i].id) else {
                continue;
            };
            if !self.in_view(p, margin) {
                continue;
            }
            let s = &self.tracks[i].sight;
            // Tracks last seen in the same frame share the camera's motion since.
            let motion = match motions.iter().find(|m| m.0 == s.t) {
                Some(m) => m.1,
                None => {
                    let m = camera_motion(&self.inputs, s.t, t);
                    motions.push((s.t, m));
                    m
                }
            };
            let Some(tpl) =
                appearance::warp_template(&s.image, &self.camera, (s.uv, s.z), &motion, p, side)
            else {
                continue;
            };
            let r = radius(&self.config, t - s.t, sigma);
            // The best 8 peaks: the assignment's choices, and the rivals the choice is
            // checked against.
            let cands = appearance::search(gray, &tpl, r, self.config.ncc_min as f32, 8);
            if !cands.is_empty() {
                pending.push(Pending {
                    i,
                    p,
                    z,
                    tpl,
                    cands,
                });
            }
        }
        pending
    }
}

/// The common motion of a re-acquisition's predictions.
#[derive(Debug, Clone, Copy)]
enum Common {
    /// A map of the image (raw pixels).
    Image(ImageMotion),
    /// A correction of the camera pose (each point with its depth).
    Pose(PoseCorrection),
}

impl Common {
    /// Where the prediction `p` (raw pixel) of a point at depth `z` moves.
    fn moved(&self, camera: &RawCamera, p: (f64, f64), z: f64) -> (f64, f64) {
        match self {
            Common::Image(m) => m.apply(p),
            Common::Pose(c) => camera
                .raw_to_normalized(p.0, p.1)
                .and_then(|n| {
                    let q = c.apply(n, z);
                    camera.normalized_to_raw(q.0, q.1)
                })
                .unwrap_or(p),
        }
    }
}

/// Whether the candidate of a track at `chosen` has a rival: another of its candidates
/// (a distinct peak, more than 2 px away) within `radius` px whose NCC is at most `margin`
/// below the chosen one's. Along an edge, a blurred stripe or a repeated texture the
/// appearance cannot tell such peaks apart, and the common motion, whose error after a
/// blackout is a few pixels, cannot either: the track is better left unassigned.
fn ambiguous(cands: &[Candidate], chosen: (f64, f64), radius: f64, margin: f32) -> bool {
    let dist = |c: &Candidate| (c.uv.0 - chosen.0).hypot(c.uv.1 - chosen.1);
    let Some(own) = cands.iter().min_by(|a, b| dist(a).total_cmp(&dist(b))) else {
        return false;
    };
    cands.iter().any(|c| {
        let d = dist(c);
        d > 2.0 && d <= radius && c.score >= own.score - margin
    })
}

/// The distinct candidate positions, and the `(row, column, cost)` pairs.
type CandidatePairs = (Vec<(f64, f64)>, Vec<(usize, usize, f64)>);

/// The assignment problem of a re-acquisition: the distinct candidate positions (columns)
/// and, per pending track (row), its candidates within `gate_px` of its prediction moved by
/// the common motion (`moved`, one per pending track), each with its cost: half the NCC's
/// shortfall from 1 (scaled by `1 − ncc_min`), half the squared residual (scaled by the
/// gate).
fn candidate_pairs(
    pending: &[Pending],
    moved: &[(f64, f64)],
    gate_px: f64,
    ncc_min: f64,
) -> CandidatePairs {
    let mut columns: Vec<(f64, f64)> = Vec::new();
    let mut pairs = Vec::new();
    for (row, (p, moved)) in pending.iter().zip(moved).enumerate() {
        for c in &p.cands {
            let e = (c.uv.0 - moved.0).hypot(c.uv.1 - moved.1);
            if e > gate_px {
                continue;
            }
            let j = match columns
                .iter()
                .position(|q| (q.0 - c.uv.0).hypot(q.1 - c.uv.1) < 1.5)
            {
                Some(j) => j,
                None => {
                    columns.push(c.uv);
                    columns.len() - 1
                }
            };
            let cost =
                0.5 * (1.0 - f64::from(c.score)) / (1.0 - ncc_min) + 0.5 * (e / gate_px).powi(2);
            pairs.push((row, j, cost));
        }
    }
    (columns, pairs)
}

impl Tracker {
    /// Fuses the frame: the tracks found (those re-acquired with the depth image's depth
    /// for the plain schemes, those tracked with their reconstructed one), the births of
    /// new corners where the image has few (with a depth, or for the filter without), the
    /// estimator's image event; then the rows, the last sights, the retirements. The
    /// frame's depth is read only if a re-acquisition or a birth needs it.
    fn fuse(
        &mut self,
        t: f64,
        gray: &GrayImage,
        depth: DepthRef<'_>,
        sources: &[Located],
    ) -> Result<&[TrackRow], VisionError> {
        let c = self.config;
        let measured = |uv: (f64, f64)| -> Result<Option<f64>, VisionError> {
            Ok(depth
                .get()?
                .and_then(|d| depth_at(d, uv, c.depth_window, c.depth_scale)))
        };
        let mut obs_ids: Vec<Arc<str>> = Vec::new();
        let mut obs: Vec<(f64, f64, Option<f64>)> = Vec::new();
        let mut rows: Vec<f64> = Vec::new();
        for (i, s) in sources.iter().enumerate() {
            if let Some((uv, how)) = s
                && let Some((x, y)) = self.camera.raw_to_state(uv.0, uv.1)
            {
                obs_ids.push(Arc::clone(&self.tracks[i].id));
                // A track followed frame to frame keeps its reconstructed depth; one found
                // again after a blackout takes the depth image's (plain schemes).
                let remeasure = !self.filtered && *how == RowSource::Reacquired;
                let z = if remeasure { measured(*uv)? } else { None };
                obs.push((x, y, z));
                rows.push(uv.1);
            }
        }
        let born = self.births(gray, sources, &measured)?;
        let first_new = self.next_id;
        let mut born_ids = Vec::with_capacity(born.len());
        for ((u, v), z) in &born {
            if let Some((x, y)) = self.camera.raw_to_state(*u, *v) {
                let id: Arc<str> = Arc::from(format!("f{}", self.next_id));
                self.next_id += 1;
                obs_ids.push(Arc::clone(&id));
                obs.push((x, y, *z));
                rows.push(*v);
                born_ids.push((id, (*u, *v)));
            }
        }
        let observations: Vec<Observation<'_>> = obs_ids
            .iter()
            .zip(&obs)
            .map(|(id, &(x, y, z))| Observation { id, x, y, z })
            .collect();
        self.fuse_at(t, gray.height(), &observations, &rows)?;
        let image = self.sight_image(gray);
        self.update_tracks(t, sources, &image);
        debug_assert!(self.next_id >= first_new);
        for (id, uv) in born_ids {
            self.counters.births += 1;
            let z = self.stream.track(&id).map_or(0.0, |s| s[2]);
            self.tracks.push(Track {
                id,
                uv,
                missed: 0,
                life: 1,
                sight: Sight {
                    t,
                    uv,
                    z,
                    image: Arc::clone(&image),
                },
                found: Some(RowSource::Tracked),
            });
        }
        self.sync_deaths();
        self.last_good = Some((t, image));
        self.in_blackout = false;
        self.write_rows(t);
        Ok(&self.rows)
    }

    /// The estimator's image event of the frame stamped `t`, `height` rows high, whose
    /// observation `k` is on raw row `rows[k]`: at the instant the frame is whole, each
    /// observation fused at its own row's instant with a rolling shutter.
    fn fuse_at(
        &mut self,
        t: f64,
        height: u32,
        observations: &[Observation<'_>],
        rows: &[f64],
    ) -> Result<(), VisionError> {
        let whole = self.image_instant(t);
        let fused = if self.readout > 0.0 {
            let exposures: Vec<f64> = rows
                .iter()
                .map(|&v| self.row_instant(t, v, height).min(whole))
                .collect();
            self.stream.image_exposed(whole, observations, &exposures)
        } else {
            self.stream.image(whole, observations)
        };
        fused.map(|_| ()).map_err(Self::stream_error(whole))
    }

    /// A shared copy of `gray` for the last sights: an image of the pool no one holds any
    /// more, overwritten, or a new one added to the pool.
    fn sight_image(&mut self, gray: &GrayImage) -> Arc<GrayImage> {
        // The previous frame's image is still held by `last_good` until it is replaced.
        self.last_good = None;
        for held in &mut self.sights {
            if held.dimensions() == gray.dimensions()
                && let Some(image) = Arc::get_mut(held)
            {
                image.copy_from_slice(gray.as_raw());
                return Arc::clone(held);
            }
        }
        let image = Arc::new(gray.clone());
        self.sights.push(Arc::clone(&image));
        image
    }

    /// New corners where the image has few tracks (every live track's position, tracked or
    /// predicted, holds its place), as many as there is room for, in view, each with its
    /// depth from `measured` (the plain schemes skip a corner without one).
    fn births(
        &mut self,
        gray: &GrayImage,
        sources: &[Located],
        measured: &DepthAt<'_>,
    ) -> Result<Vec<Birth>, VisionError> {
        let c = self.config;
        let room = c.max_tracks.saturating_sub(self.tracks.len());
        let mut born: Vec<Birth> = Vec::new();
        self.since_detection += 1;
        let due = self.since_detection >= c.detect_every || self.tracks.is_empty();
        if room == 0 || !due {
            return Ok(born);
        }
        self.since_detection = 0;
        let existing: Vec<(f32, f32)> = self
            .tracks
            .iter()
            .enumerate()
            .map(|(i, tr)| {
                let (u, v) = sources[i].map_or(tr.uv, |s| s.0);
                (u as f32, v as f32)
            })
            .collect();
        let cells = c.grid.0 * c.grid.1;
        let grid = Grid {
            cols: c.grid.0,
            rows: c.grid.1,
            max_per_cell: (c.max_tracks as u32).div_ceil(cells).max(1),
        };
        let margin = (c.window / 2) as f64;
        let corners =
            self.detector
                .detect_grid(gray, grid, c.quality as f32, c.min_distance_px, &existing);
        for corner in corners {
            if born.len() >= room {
                break;
            }
            let uv = (f64::from(corner.x), f64::from(corner.y));
            if !in_view(self.size, uv, margin) {
                continue;
            }
            let z = measured(uv)?;
            if z.is_none() && !self.filtered {
                continue;
            }
            born.push((uv, z));
        }
        Ok(born)
    }

    /// The tracks after the frame: found ones take their position and a new last sight,
    /// unfound ones their prediction and one more miss; those missed too long, or predicted
    /// more than the view margin out of the image, are retired.
    fn update_tracks(&mut self, t: f64, sources: &[Located], image: &Arc<GrayImage>) {
        let mut retire = Vec::new();
        let margin = -self.view_margin_px;
        let predicted_in_view: Vec<bool> = (0..self.tracks.len())
            .map(|i| {
                sources[i].is_some()
                    || self
                        .predict(&self.tracks[i].id)
                        .is_some_and(|p| self.in_view(p.0, margin))
            })
            .collect();
        for (i, s) in sources.iter().enumerate() {
            let z = self.stream.track(&self.tracks[i].id).map(|s| s[2]);
            let tr = &mut self.tracks[i];
            match s {
                Some((uv, source)) => {
                    tr.found = Some(*source);
                    tr.uv = *uv;
                    tr.missed = 0;
                    tr.life += 1;
                    tr.sight = Sight {
                        t,
                        uv: *uv,
                        z: z.unwrap_or(tr.sight.z),
                        image: Arc::clone(image),
                    };
                    if *source == RowSource::Tracked {
                        self.counters.tracked += 1;
                    }
                }
                None => {
                    tr.found = None;
                    tr.missed += 1;
                    let out = !predicted_in_view[i];
                    if out || tr.missed > self.config.retire_frames {
                        retire.push(i);
                    }
                }
            }
        }
        for &i in retire.iter().rev() {
            let tr = self.tracks.remove(i);
            self.counters.retired += 1;
            self.counters.ended += 1;
            self.counters.life_frames += tr.life;
        }
    }

    /// The rows of every live track at `t`: found ones as found, the others predicted.
    fn write_rows(&mut self, t: f64) {
        self.rows.clear();
        for tr in self.tracks.iter_mut() {
            let source = tr.found;
            let Some([x, y, z]) = self.stream.track(&tr.id) else {
                continue;
            };
            let sigma = self.stream.track_sigma(&tr.id).map(|s| (s[0], s[1]));
            let (uv, source) = match source {
                Some(s) => (tr.uv, s),
                None => {
                    if let Some(uv) = self.camera.state_to_raw(x, y) {
                        tr.uv = uv;
                    }
                    (tr.uv, RowSource::Predicted)
                }
            };
            self.rows.push(TrackRow {
                t,
                id: Arc::clone(&tr.id),
                u: uv.0,
                v: uv.1,
                z,
                source,
                sigma,
            });
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn at(u: f64, v: f64, score: f32) -> Candidate {
        Candidate { uv: (u, v), score }
    }

    /// A rival peak nearby as alike makes the choice ambiguous; a far one, a clearly
    /// weaker one or a neighbour of the same peak does not.
    #[test]
    fn a_rival_as_alike_nearby_makes_a_candidate_ambiguous() {
        let chosen = (100.0, 50.0);
        let own = at(100.2, 50.1, 0.95);
        let near_alike = [own, at(107.0, 50.0, 0.94)];
        assert!(ambiguous(&near_alike, chosen, 12.0, 0.02));
        // The chosen one need not be the best: a better rival nearby is ambiguous too.
        assert!(ambiguous(&[own, at(95.0, 52.0, 0.99)], chosen, 12.0, 0.02));
        let far_alike = [own, at(120.0, 50.0, 0.95)];
        assert!(!ambiguous(&far_alike, chosen, 12.0, 0.02));
        let near_weaker = [own, at(107.0, 50.0, 0.92)];
        assert!(!ambiguous(&near_weaker, chosen, 12.0, 0.02));
        let same_peak = [own, at(101.5, 50.5, 0.95)];
        assert!(!ambiguous(&same_peak, chosen, 12.0, 0.02));
        assert!(!ambiguous(&[], chosen, 12.0, 0.02));
    }
}
