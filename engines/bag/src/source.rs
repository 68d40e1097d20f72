//! A bag as the image front end's frame source ([`vislink_vision::FrameSource`]), and
//! `vislink track --bag`.
//!
//! The frames are the image topic's, each with the depth image nearest in stamp
//! ([`FrameStream`]); the inputs are the motion topic's twists in the camera's optical
//! frame ([`MotionStream`]), read through once when the source is opened (a few hundred
//! bytes per sample: the images are not kept). Frames before the first motion sample or
//! after the last are skipped (no motion is known there), as the TUM reader skips the
//! frames outside its ground truth.
//!
//! # Depth
//! The front end takes a 16-bit depth image of `depth_scale` units per metre (the setup's
//! `[tracker] depth_scale`; 1000 for a bag, ROS's millimetres, unless the setup says
//! otherwise). A `16UC1` image in mm is passed through at 1000 units per metre and rescaled
//! (rounded) otherwise; a `32FC1` image in metres is rounded to the nearest unit. Depths
//! beyond the 16-bit range (65.5 m in mm) and the non-finite ones are no depth (0). A depth
//! that was itself written from whole units (a TUM image's 1/5000 m, written as `f32`
//! metres) comes back exactly: `f32` keeps 24 bits, so `|m · scale − raw| ≤ 65535 · 2⁻²⁴
//! < 0.004` unit before rounding.

use crate::frames::{DepthFrame, DepthValues};
use crate::motion::{MotionSample, MotionStream};
use crate::reader::Bag;
use crate::replay::bag_setup;
use crate::stream::FrameStream;
use crate::{BagError, BagTable};
use std::path::Path;
use vislink_vision::run::{DropWindow, RunSummary, TrackOutputs, track_source};
use vislink_vision::{DepthImage, Frame, FrameSource, InputSample, VisionError};

/// A bag's image, depth and motion topics as a [`FrameSource`].
pub struct BagSource {
    name: String,
    frames: FrameStream,
    inputs: Vec<InputSample>,
    depth_scale: f64,
    /// Frames skipped outside the motion's time span.
    skipped: u64,
}

impl BagSource {
    /// The frames of `table`'s image (and depth) topic in `bag`, the inputs of its motion
    /// topic, the depth given in `depth_scale` units per metre.
    ///
    /// # Errors
    /// A topic missing or of another type; a motion that is not a camera twist (joint
    /// velocities); no motion sample; a message that does not decode; a damaged bag.
    pub fn open(bag: &Bag, table: &BagTable, depth_scale: f64) -> Result<BagSource, BagError> {
        let frames = FrameStream::open(bag, &table.image, table.depth.as_deref())?;
        let image_frame = crate::replay::first_image_frame(bag, &table.image)?;
        let mut motion = MotionStream::open(bag, &table.motion_source(image_frame.as_deref()))?;
        let mut inputs: Vec<InputSample> = Vec::new();
        while let Some(sample) = motion.next_sample()? {
            let MotionSample::Twist(s) = sample else {
                return Err(BagError::Topic {
                    path: bag.path().display().to_string(),
                    message: format!(
                        "topic {} holds joint velocities: the front end takes the camera's \
                         twist (TwistStamped, Odometry, Imu or /tf)",
                        table.motion
                    ),
                });
            };
            let (v, w) = (s.twist.linear, s.twist.angular);
            inputs.push(InputSample {
                t: s.stamp.seconds(),
                twist: [v.x, v.y, v.z, w.x, w.y, w.z],
            });
        }
        if inputs.is_empty() {
            return Err(BagError::Topic {
                path: bag.path().display().to_string(),
                message: format!("topic {} gives no motion sample", table.motion),
            });
        }
        Ok(BagSource {
            name: bag.path().display().to_string(),
            frames,
            inputs,
            depth_scale,
            skipped: 0,
        })
    }

    /// The frames skipped so far because they are outside the motion's time span.
    pub fn skipped(&self) -> u64 {
        self.skipped
    }

    /// A bag error as the front end's, its message without the bag's name twice.
    fn vision_error(&self, e: BagError) -> VisionError {
        let text = e.to_string();
        let message = text
            .strip_prefix(&format!("{}: ", self.name))
            .unwrap_or(&text)
            .to_string();
        VisionError::Io {
            path: self.name.clone(),
            action: "read the bag",
            message,
        }
    }
}

/// A depth image as 16-bit units of `1 / scale` metres (see the module's notes); `None` if
/// it holds fewer values than its size. Integer depths in the same unit pass through;
/// in another unit they become `round(v · scale / per_metre)` (exact for mm to 1/5000 m:
/// `v · 5000` and its quotient by 1000 are integers).
pub fn depth_image(d: &DepthFrame, scale: f64) -> Option<DepthImage> {
    let unit = |scaled: f64| -> u16 {
        let u = scaled.round();
        if u.is_finite() && u > 0.0 && u <= f64::from(u16::MAX) {
            u as u16
        } else {
            0
        }
    };
    let values: Vec<u16> = match &d.values {
        DepthValues::Integer { values, per_metre } if *per_metre == scale => values.clone(),
        DepthValues::Integer { values, per_metre } => values
            .iter()
            .map(|&v| {
                if v == 0 {
                    0
                } else {
                    unit(f64::from(v) * scale / per_metre)
                }
            })
            .collect(),
        DepthValues::Metres(values) => values.iter().map(|&m| unit(f64::from(m) * scale)).collect(),
    };
    DepthImage::from_raw(d.width, d.height, values)
}

impl FrameSource for BagSource {
    fn name(&self) -> String {
        self.name.clone()
    }

    fn inputs(&self) -> &[InputSample] {
        &self.inputs
    }

    fn next_frame(&mut self) -> Result<Option<Frame>, VisionError> {
        let (first, last) = match (self.inputs.first(), self.inputs.last()) {
            (Some(a), Some(b)) => (a.t, b.t),
            _ => return Ok(None),
        };
        loop {
            let next = self.frames.next_frame();
            let Some(f) = next.map_err(|e| self.vision_error(e))? else {
                return Ok(None);
            };
            let t = f.grey.t();
            if t < first || t > last {
                self.skipped += 1;
                continue;
            }
            let name = format!("{} at {t} s", self.name);
            let (w, h) = (f.grey.width, f.grey.height);
            let gray = image::GrayImage::from_raw(w, h, f.grey.pixels).ok_or_else(|| {
                VisionError::Image {
                    path: name.clone(),
                    message: format!("the image holds fewer than {w}x{h} pixels"),
                }
            })?;
            let depth = match &f.depth {
                Some(d) => {
                    let image = depth_image(d, self.depth_scale)
                        .filter(|image| image.dimensions() == (w, h));
                    Some(image.ok_or_else(|| VisionError::Image {
                        path: name.clone(),
                        message: format!(
                            "the depth image ({}x{}) does not match its image {w}x{h}",
                            d.width, d.height
                        ),
                    })?)
                }
                None => None,
            };
            return Ok(Some(Frame {
                t,
                gray,
                depth: depth.into(),
                name,
            }));
        }
    }
}

/// The files of `vislink track --bag`.
#[derive(Debug, Clone, Copy)]
pub struct BagTrackFiles<'a> {
    /// SETUP.toml with its `[bag]` table.
    pub setup: &'a Path,
    /// The bag.
    pub bag: &'a Path,
    /// TRACKS.csv, EST.csv and the overlays.
    pub outputs: TrackOutputs<'a>,
}

/// What `vislink track --bag` did.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BagTrackSummary {
    /// The run's.
    pub run: RunSummary,
    /// Frames skipped outside the motion's time span.
    pub skipped: u64,
    /// Calibration messages that differed from the first (with `calibration_may_change`).
    pub calibration_changes: u64,
}

/// `vislink track --bag`: the setup (its camera replaced by the bag's calibration when
/// `[bag] camera_info` names a topic, its `[tracker]` table over the defaults with the depth
/// unit 1/1000 m), the bag's frames and motion run through the tracker to TRACKS.csv
/// ([`track_source`]).
///
/// # Errors
/// The setup's, the bag's, the tracker's, an output's.
pub fn track_bag(
    registry: &vislink_registry::Registry,
    files: BagTrackFiles<'_>,
    drops: &[DropWindow],
) -> Result<BagTrackSummary, BagError> {
    let bag = Bag::open(files.bag)?;
    let (setup, table, calibration_changes) = bag_setup(registry, files.setup, &bag)?;
    let defaults = vislink_vision::TrackerConfig {
        depth_scale: 1000.0,
        ..Default::default()
    };
    let config = vislink_vision::run::tracker_config(files.setup, defaults)?;
    let mut source = BagSource::open(&bag, &table, config.depth_scale)?;
    let guarded = [
        vislink_io::Input::new(files.setup, "setup"),
        vislink_io::Input::new(files.bag, "bag"),
    ];
    let run = track_source(&setup, config, &mut source, files.outputs, &guarded, drops)?;
    Ok(BagTrackSummary {
        run,
        skipped: source.skipped(),
        calibration_changes,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::msgs::Time;

    fn frame(values: DepthValues) -> DepthFrame {
        DepthFrame {
            stamp: Time::default(),
            frame_id: String::new(),
            width: 3,
            height: 1,
            values,
        }
    }

    /// Every 16-bit TUM depth (1/5000 m) written as f32 metres comes back as itself; mm are
    /// passed through at 1000 units per metre and rescaled otherwise; what does not fit 16
    /// bits, and what is not a depth, is 0.
    #[test]
    fn depths_come_back_in_the_front_ends_unit() {
        for raw in 1..=u16::MAX {
            let m = (f64::from(raw) / 5000.0) as f32;
            let d = depth_image(&frame(DepthValues::Metres(vec![m, 0.0, f32::NAN])), 5000.0);
            assert_eq!(d.unwrap().into_raw(), vec![raw, 0, 0], "raw {raw}");
        }
        let mm = || DepthValues::Integer {
            values: vec![1234, 0, 65535],
            per_metre: 1000.0,
        };
        let same = depth_image(&frame(mm()), 1000.0).unwrap().into_raw();
        assert_eq!(same, vec![1234, 0, 65535]);
        let fine = depth_image(&frame(mm()), 5000.0).unwrap().into_raw();
        assert_eq!(
            fine,
            vec![6170, 0, 0],
            "65.535 m is beyond 16 bits of 0.2 mm"
        );
        let short = DepthFrame {
            width: 4,
            ..frame(mm())
        };
        assert!(depth_image(&short, 1000.0).is_none());
    }
}
