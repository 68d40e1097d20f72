//! The streaming API a front end wraps: decoded frames (a grey image and the depth image
//! nearest in time) and the camera's calibration, from a bag's topics.

use crate::frames::{Decoded, DepthFrame, GreyFrame, decode_compressed, decode_image};
use crate::msgs::{self, Time};
use crate::reader::{Bag, Messages};
use crate::{BagError, error::seconds};
use vislink_camera::{CameraInfo, Intrinsics, LensModel};

/// The image types read.
pub(crate) const IMAGE_TYPES: [&str; 2] =
    ["sensor_msgs/msg/Image", "sensor_msgs/msg/CompressedImage"];

/// The largest stamp difference, seconds, at which a depth image is paired with an intensity
/// image (the TUM benchmark's `associate.py` default, 20 ms).
pub const PAIRING_TOLERANCE: f64 = 0.02;

/// An intensity image and the depth image taken with it, if any.
#[derive(Debug, Clone, PartialEq)]
pub struct Frame {
    /// The grey image.
    pub grey: GreyFrame,
    /// The depth image nearest in stamp within [`PAIRING_TOLERANCE`], if a depth topic is
    /// read.
    pub depth: Option<DepthFrame>,
}

/// Decodes one image message of `type_name`.
fn decode_any(type_name: &str, data: &[u8]) -> Result<Decoded, String> {
    if type_name == "sensor_msgs/msg/CompressedImage" {
        decode_compressed(&msgs::decode::<msgs::CompressedImage<'_>>(data)?)
    } else {
        decode_image(&msgs::decode::<msgs::Image<'_>>(data)?)
    }
}

/// The frames of a bag in stamp order: every message of the image topic decoded to grey,
/// paired with the depth image nearest in stamp (the depth topic read alongside, in one
/// log-time stream). Memory holds the current image, the depth images around it and at
/// most [`MAX_PENDING`] images waiting for a later depth.
pub struct FrameStream {
    bag: Bag,
    messages: Messages,
    image: String,
    depth: Option<String>,
    pending: std::collections::VecDeque<GreyFrame>,
    before: Option<DepthFrame>,
    last_image: Option<(Time, u64)>,
    last_depth: Option<(Time, u64)>,
    ended: bool,
}

/// The most images held while waiting for a depth image after them.
pub const MAX_PENDING: usize = 16;

impl FrameStream {
    /// The frames of `image` (an `Image` or `CompressedImage` topic) with the depth of
    /// `depth`.
    ///
    /// # Errors
    /// A topic missing or of another type; a damaged bag.
    pub fn open(bag: &Bag, image: &str, depth: Option<&str>) -> Result<Self, BagError> {
        bag.topic(image, &IMAGE_TYPES)?;
        if let Some(d) = depth {
            bag.topic(d, &IMAGE_TYPES)?;
        }
        let mut topics = vec![image];
        topics.extend(depth);
        Ok(FrameStream {
            bag: bag.clone(),
            messages: bag.messages(&topics)?,
            image: image.to_string(),
            depth: depth.map(String::from),
            pending: Default::default(),
            before: None,
            last_image: None,
            last_depth: None,
            ended: false,
        })
    }

    fn error(&self, topic: &str, log_time: u64, message: String) -> BagError {
        BagError::Message {
            path: self.bag.path().display().to_string(),
            topic: topic.to_string(),
            log_time,
            message,
        }
    }

    /// The next frame, or `None` after the last.
    ///
    /// # Errors
    /// An image that does not decode; an intensity encoding on the depth topic or the
    /// reverse; a stamp that goes back on either topic; a damaged bag.
    pub fn next_frame(&mut self) -> Result<Option<Frame>, BagError> {
        loop {
            if self.depth.is_none() || self.ended || self.pending.len() > MAX_PENDING {
                if let Some(grey) = self.pending.pop_front() {
                    let depth = self.pair(&grey, None);
                    return Ok(Some(Frame { grey, depth }));
                }
                if self.ended {
                    return Ok(None);
                }
            }
            let Some(raw) = self.messages.next_message()? else {
                self.ended = true;
                continue;
            };
            let (topic, log_time) = (raw.topic.to_string(), raw.log_time);
            let decoded =
                decode_any(raw.type_name, raw.data).map_err(|e| self.error(&topic, log_time, e))?;
            let is_image = topic == self.image;
            match (decoded, is_image) {
                (Decoded::Grey(g), true) => {
                    check_forward(&mut self.last_image, g.stamp, log_time)
                        .map_err(|e| self.error(&topic, log_time, e))?;
                    self.pending.push_back(g);
                }
                (Decoded::Depth(d), false) => {
                    check_forward(&mut self.last_depth, d.stamp, log_time)
                        .map_err(|e| self.error(&topic, log_time, e))?;
                    if let Some(frame) = self.depth_arrived(d) {
                        return Ok(Some(frame));
                    }
                }
                (Decoded::Depth(_), true) => {
                    return Err(self.error(
                        &topic,
                        log_time,
                        "the image topic holds a depth encoding (16UC1, 32FC1): name it \
                         `depth` in [bag]"
                            .into(),
                    ));
                }
                (Decoded::Grey(_), false) => {
                    return Err(self.error(
                        &topic,
                        log_time,
                        "the depth topic holds an intensity encoding: depth is 16UC1 (mm) or \
                         32FC1 (m)"
                            .into(),
                    ));
                }
            }
        }
    }

    /// A depth image arrived: the first pending image, if this depth is after it, is paired
    /// with the nearer of this and the one before.
    fn depth_arrived(&mut self, d: DepthFrame) -> Option<Frame> {
        let ready = self
            .pending
            .front()
            .is_some_and(|g| d.stamp.nanoseconds() >= g.stamp.nanoseconds());
        if !ready {
            self.before = Some(d);
            return None;
        }
        let grey = self.pending.pop_front()?;
        let depth = self.pair(&grey, Some(&d));
        // The images still pending are after this one: this depth is the one before them.
        self.before = Some(d);
        Some(Frame { grey, depth })
    }

    /// The nearer of the depth before and `after` to `grey`, within the tolerance.
    fn pair(&self, grey: &GreyFrame, after: Option<&DepthFrame>) -> Option<DepthFrame> {
        let t = grey.t();
        [self.before.as_ref(), after]
            .into_iter()
            .flatten()
            .map(|d| ((d.t() - t).abs(), d))
            .filter(|(gap, _)| *gap <= PAIRING_TOLERANCE)
            .min_by(|a, b| a.0.total_cmp(&b.0))
            .map(|(_, d)| d.clone())
    }
}

/// Refuses a stamp that does not come after `last`, then records it.
fn check_forward(last: &mut Option<(Time, u64)>, stamp: Time, log_time: u64) -> Result<(), String> {
    if let Some((before, before_log)) = *last
        && stamp.nanoseconds() <= before.nanoseconds()
    {
        return Err(format!(
            "time goes back: header stamp {} s is not after the previous message's {} s (log \
             time {})",
            stamp.seconds(),
            before.seconds(),
            seconds(before_log)
        ));
    }
    *last = Some((stamp, log_time));
    Ok(())
}

/// The calibration of a `sensor_msgs/msg/CameraInfo` message, as vislink-camera's
/// [`CameraInfo`]: `fx, fy, cx, cy` from `k`, the image size, the lens from
/// `distortion_model` and `d` (`plumb_bob` with 5 coefficients, fewer padded with zeros;
/// `equidistant` with 4; `rational_polynomial` whose last three are zero read as
/// `plumb_bob`; an empty model or all-zero coefficients as no distortion).
///
/// # Errors
/// A camera matrix with skew or a non-positive focal length; a model not read; a wrong
/// number of coefficients.
pub fn calibration(m: &msgs::CameraInfo) -> Result<CameraInfo, String> {
    let k = m.k.0;
    if k[1] != 0.0 || k[3] != 0.0 || k[6] != 0.0 || k[7] != 0.0 || k[8] != 1.0 {
        return Err(format!(
            "the camera matrix k = {k:?} is not [fx 0 cx; 0 fy cy; 0 0 1] (skew is not read)"
        ));
    }
    let intrinsics = Intrinsics::new(k[0], k[4], k[2], k[5]).map_err(|e| e.to_string())?;
    let d = &m.d;
    let zero = d.iter().all(|v| *v == 0.0);
    let lens = match m.distortion_model.as_str() {
        _ if zero => LensModel::None,
        "plumb_bob" if d.len() <= 5 => {
            let mut c = [0.0; 5];
            c[..d.len()].copy_from_slice(d);
            LensModel::PlumbBob(c)
        }
        "rational_polynomial" if d.len() >= 5 && d[5..].iter().all(|v| *v == 0.0) => {
            LensModel::PlumbBob([d[0], d[1], d[2], d[3], d[4]])
        }
        "equidistant" if d.len() == 4 => LensModel::Equidistant([d[0], d[1], d[2], d[3]]),
        other => {
            return Err(format!(
                "distortion_model `{other}` with {} coefficients is not read (plumb_bob with at \
                 most 5, equidistant with 4)",
                d.len()
            ));
        }
    };
    Ok(CameraInfo {
        intrinsics,
        image_size: (m.width, m.height),
        lens,
    })
}

/// The calibration a bag's `topic` gives: its first message's, the later ones checked to
/// be the same unless `may_change`; with the count of messages that differ from the first.
///
/// # Errors
/// A missing topic or one without messages; a message that does not decode or whose
/// calibration is not read; a calibration that changes (topic and log time) when not
/// allowed.
pub fn camera_info(
    bag: &Bag,
    topic: &str,
    may_change: bool,
) -> Result<(CameraInfo, u64), BagError> {
    bag.topic(topic, &["sensor_msgs/msg/CameraInfo"])?;
    let mut m = bag.messages(&[topic])?;
    let mut first: Option<CameraInfo> = None;
    let mut changes = 0;
    let error = |log_time, message| BagError::Message {
        path: bag.path().display().to_string(),
        topic: topic.to_string(),
        log_time,
        message,
    };
    while let Some(raw) = m.next_message()? {
        let msg: msgs::CameraInfo = msgs::decode(raw.data).map_err(|e| error(raw.log_time, e))?;
        let c = calibration(&msg).map_err(|e| error(raw.log_time, e))?;
        match &first {
            None => first = Some(c),
            Some(f) if *f == c => {}
            Some(_) if may_change => changes += 1,
            Some(f) => {
                return Err(error(
                    raw.log_time,
                    format!(
                        "the calibration changes (from {:?} to {:?}); set [bag] \
                         calibration_may_change = true to take the first one and go on",
                        f, c
                    ),
                ));
            }
        }
    }
    let first = first.ok_or_else(|| BagError::Topic {
        path: bag.path().display().to_string(),
        message: format!("topic {topic} has no message"),
    })?;
    Ok((first, changes))
}
