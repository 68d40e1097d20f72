//! `vislink replay --bag BAG --tracks TRACKS.csv`: the stream replay of
//! [`vislink_replay::replay_streams`] fed with the bag's motion as its INPUTS stream, and
//! `--out-bag`: the estimates written back as a bag at the image stamps.
//!
//! # The INPUTS stream of a bag
//! The motion samples become INPUTS rows, produced as the replay reads them (no file, no
//! buffer of the bag): one row per sample at its stamp with its twist (`vx..wz` for the
//! free camera, `kind = "camera"`) or its joint velocities (`qd1..` for an arm, with the
//! logged positions `q<i>`), and one more row at every image stamp between two samples,
//! holding the same inputs. An input is held from its row to the next, so the extra rows
//! change nothing in the motion; they put an EST.csv row at every image stamp, where the
//! output bag draws the estimates. Images before the first sample or after the last are not
//! given rows.

use crate::motion::{MotionSample, MotionStream};
use crate::msgs::{self, Time};
use crate::reader::{Bag, Messages};
use crate::stream::IMAGE_TYPES;
use crate::writer::BagWriter;
use crate::{BagError, BagTable};
use std::cell::RefCell;
use std::fmt::Write as _;
use std::io::Read;
use std::path::Path;
use std::rc::Rc;
use std::sync::Arc;
use vislink_replay::{ReplayOverrides, ReplaySetup, StreamSummary};

/// The header stamp and frame of an image message (its pixels are not decoded).
fn image_header(type_name: &str, data: &[u8]) -> Result<msgs::Header, String> {
    if type_name == "sensor_msgs/msg/CompressedImage" {
        msgs::decode::<msgs::CompressedImage<'_>>(data).map(|m| m.header)
    } else {
        msgs::decode::<msgs::Image<'_>>(data).map(|m| m.header)
    }
}

/// How the motion samples map to the robot's input and logged columns.
#[derive(Debug, Clone)]
enum Columns {
    /// The free camera's `vx, vy, vz, wx, wy, wz`, in the robot's input order.
    Twist(Vec<usize>),
    /// An arm's joint velocities and the logged joint positions (configuration indices).
    Joints { inputs: usize, logged: Vec<usize> },
}

/// The INPUTS.csv text of a bag's motion, produced row by row as it is read.
pub(crate) struct InputsReader {
    motion: MotionStream,
    images: Messages,
    image_topic: String,
    columns: Columns,
    current: Option<MotionSample>,
    next: Option<MotionSample>,
    image: Option<Time>,
    images_done: bool,
    started: bool,
    buffer: Vec<u8>,
    at: usize,
    /// The error that stopped the stream, for the caller (the replay sees an I/O error).
    failure: Rc<RefCell<Option<BagError>>>,
}

impl InputsReader {
    /// The INPUTS stream of `motion` with rows at the stamps of `image_topic` too, for the
    /// robot of `setup`.
    ///
    /// # Errors
    /// A robot whose inputs are not those of the motion kind (a twist for `camera`, joint
    /// velocities for an arm); a damaged bag.
    pub fn new(
        bag: &Bag,
        motion: MotionStream,
        image_topic: &str,
        setup: &ReplaySetup,
        joints: bool,
    ) -> Result<Self, BagError> {
        let k = setup.robot.kinematics.as_ref();
        let names: Vec<String> = (0..k.input_dim()).map(|i| k.input_name(i)).collect();
        let mut header = String::from("t");
        let columns = if joints {
            for n in &names {
                let _ = write!(header, ",{n}");
            }
            for &i in &setup.robot.logged {
                let _ = write!(header, ",{}", k.configuration_name(i));
            }
            Columns::Joints {
                inputs: names.len(),
                logged: setup.robot.logged.clone(),
            }
        } else {
            let twist = ["vx", "vy", "vz", "wx", "wy", "wz"];
            let order: Option<Vec<usize>> = names
                .iter()
                .map(|n| twist.iter().position(|t| t == n))
                .collect();
            match order {
                Some(o) if names.len() == 6 => {
                    header.push_str(",vx,vy,vz,wx,wy,wz");
                    Columns::Twist(o)
                }
                _ => {
                    return Err(BagError::Topic {
                        path: bag.path().display().to_string(),
                        message: format!(
                            "the motion topic gives the camera's twist, but the robot `{}` \
                             takes the inputs {}: use [robot] kind = \"camera\"",
                            setup.robot_kind,
                            names.join(", ")
                        ),
                    });
                }
            }
        };
        header.push('\n');
        Ok(InputsReader {
            motion,
            images: bag.messages(&[image_topic])?,
            image_topic: image_topic.to_string(),
            columns,
            current: None,
            next: None,
            image: None,
            images_done: false,
            started: false,
            buffer: header.into_bytes(),
            at: 0,
            failure: Rc::new(RefCell::new(None)),
        })
    }

    /// Where the error that stops the stream is left.
    pub fn failure(&self) -> Rc<RefCell<Option<BagError>>> {
        self.failure.clone()
    }

    /// The next image stamp after `after`, if any.
    fn next_image(&mut self, after: Time) -> Result<Option<Time>, BagError> {
        loop {
            if let Some(t) = self.image
                && t.nanoseconds() > after.nanoseconds()
            {
                return Ok(Some(t));
            }
            self.image = None;
            if self.images_done {
                return Ok(None);
            }
            match self.images.next_message()? {
                None => self.images_done = true,
                Some(raw) => {
                    let h = image_header(raw.type_name, raw.data).map_err(|message| {
                        BagError::Message {
                            path: String::new(),
                            topic: self.image_topic.clone(),
                            log_time: raw.log_time,
                            message,
                        }
                    })?;
                    self.image = Some(h.stamp);
                }
            }
        }
    }

    /// The next row's stamp and the sample whose inputs it holds.
    fn next_row(&mut self) -> Result<Option<(Time, MotionSample)>, BagError> {
        if !self.started {
            self.started = true;
            self.current = self.motion.next_sample()?;
            return Ok(self.current.clone().map(|s| (s.stamp(), s)));
        }
        let Some(current) = self.current.clone() else {
            return Ok(None);
        };
        if self.next.is_none() {
            self.next = self.motion.next_sample()?;
        }
        let Some(next) = self.next.clone() else {
            return Ok(None);
        };
        let row_after = current.stamp();
        if let Some(t) = self.next_image(row_after)?
            && t.nanoseconds() < next.stamp().nanoseconds()
        {
            self.image = None;
            // The image's row holds the current sample; the stream moves on from it.
            let mut held = current.clone();
            set_stamp(&mut held, t);
            self.current = Some(held.clone());
            return Ok(Some((t, held)));
        }
        self.current = self.next.take();
        Ok(Some((next.stamp(), next)))
    }

    /// Formats a row into the buffer.
    fn format(&mut self, t: Time, s: &MotionSample) -> Result<(), BagError> {
        let mut line = format!("{}", t.seconds());
        match (&self.columns, s) {
            (Columns::Twist(order), MotionSample::Twist(tw)) => {
                let v = [
                    tw.twist.linear.x,
                    tw.twist.linear.y,
                    tw.twist.linear.z,
                    tw.twist.angular.x,
                    tw.twist.angular.y,
                    tw.twist.angular.z,
                ];
                for &i in order {
                    let _ = write!(line, ",{}", v[i]);
                }
            }
            (Columns::Joints { inputs, logged }, MotionSample::Joints(j)) => {
                let short =
                    j.velocities.len() < *inputs || logged.iter().any(|&i| i >= j.positions.len());
                if short {
                    return Err(BagError::Topic {
                        path: String::new(),
                        message: format!(
                            "a JointState at {} s has {} velocities and {} positions: the arm \
                             takes {inputs} joint velocities and logs {} positions",
                            t.seconds(),
                            j.velocities.len(),
                            j.positions.len(),
                            logged.len()
                        ),
                    });
                }
                for v in &j.velocities[..*inputs] {
                    let _ = write!(line, ",{v}");
                }
                for &i in logged {
                    let _ = write!(line, ",{}", j.positions[i]);
                }
            }
            _ => unreachable!("the columns follow the motion kind"),
        }
        line.push('\n');
        self.buffer.clear();
        self.at = 0;
        self.buffer.extend_from_slice(line.as_bytes());
        Ok(())
    }
}

/// A sample moved to the stamp `t` (the row of an image between two samples).
fn set_stamp(s: &mut MotionSample, t: Time) {
    match s {
        MotionSample::Twist(x) => x.stamp = t,
        MotionSample::Joints(x) => x.stamp = t,
    }
}

impl Read for InputsReader {
    fn read(&mut self, out: &mut [u8]) -> std::io::Result<usize> {
        if self.at >= self.buffer.len() {
            let row = self.next_row().and_then(|r| match r {
                Some((t, s)) => self.format(t, &s).map(|_| true),
                None => Ok(false),
            });
            match row {
                Ok(true) => {}
                Ok(false) => return Ok(0),
                Err(e) => {
                    let text = e.to_string();
                    *self.failure.borrow_mut() = Some(e);
                    return Err(std::io::Error::other(text));
                }
            }
        }
        let n = out.len().min(self.buffer.len() - self.at);
        out[..n].copy_from_slice(&self.buffer[self.at..self.at + n]);
        self.at += n;
        Ok(n)
    }
}

/// What `vislink replay --bag` did.
#[derive(Debug, Clone, PartialEq)]
pub struct BagReplaySummary {
    /// The stream replay's summary.
    pub stream: StreamSummary,
    /// Calibration messages that differed from the first (with `calibration_may_change`).
    pub calibration_changes: u64,
    /// Images written to the output bag.
    pub annotated_images: u64,
}

/// The paths of a bag replay.
#[derive(Debug, Clone, Copy)]
pub struct BagReplayPaths<'a> {
    /// SETUP.toml with its `[bag]` table.
    pub setup: &'a Path,
    /// The bag.
    pub bag: &'a Path,
    /// TRACKS.csv.
    pub tracks: &'a Path,
    /// EST.csv, written.
    pub out: &'a Path,
    /// The output bag, if any, and whether the input images are copied into it.
    pub out_bag: Option<(&'a Path, bool)>,
}

/// The setup of a bag replay: the setup file read with `registry`, its `[bag]` table, and
/// the camera replaced by the bag's calibration if `camera_info` names a topic.
///
/// # Errors
/// The setup's and the `[bag]` table's; a calibration topic missing, invalid or changing.
pub(crate) fn bag_setup(
    registry: &vislink_registry::Registry,
    setup_path: &Path,
    bag: &Bag,
) -> Result<(ReplaySetup, BagTable, u64), BagError> {
    let mut setup = ReplaySetup::from_file_with(setup_path, registry)?;
    let text = std::fs::read_to_string(setup_path).map_err(|source| BagError::Io {
        path: setup_path.display().to_string(),
        action: "read",
        source,
    })?;
    let table = BagTable::from_setup(&text, &setup_path.display().to_string())?;
    let mut changes = 0;
    if let Some(topic) = &table.camera_info {
        let (info, c) = crate::stream::camera_info(bag, topic, table.calibration_may_change)?;
        changes = c;
        let bad = |e: vislink_camera::CameraError| BagError::Topic {
            path: bag.path().display().to_string(),
            message: format!("topic {topic}: the calibration is not usable: {e}"),
        };
        let camera = info.camera::<f64>().map_err(bad)?;
        setup.camera = camera.feature_camera().map_err(bad)?;
        setup.calibrated = Some(Arc::new(camera));
    }
    Ok((setup, table, changes))
}

/// The frame of the first image of `topic`, if it has one.
pub(crate) fn first_image_frame(bag: &Bag, topic: &str) -> Result<Option<String>, BagError> {
    let mut m = bag.messages(&[topic])?;
    Ok(match m.next_message()? {
        Some(raw) => image_header(raw.type_name, raw.data)
            .ok()
            .map(|h| h.frame_id),
        None => None,
    })
}

/// Replays a bag's motion beside TRACKS.csv into EST.csv (and with `out_bag` the output
/// bag). The outputs appear only complete: EST.csv is written aside and renamed, the bag
/// likewise, and EST.csv is removed again if the bag fails.
///
/// # Errors
/// The setup's, the bag's (a missing topic, a damaged file, a stamp that goes back, with the
/// topic and log time), the replay's.
pub fn replay_bag(
    registry: &vislink_registry::Registry,
    paths: BagReplayPaths<'_>,
    overrides: &ReplayOverrides,
) -> Result<BagReplaySummary, BagError> {
    let bag = Bag::open(paths.bag)?;
    let (setup, table, calibration_changes) = bag_setup(registry, paths.setup, &bag)?;
    bag.topic(&table.image, &IMAGE_TYPES)?;
    let frame = first_image_frame(&bag, &table.image)?;
    let source = table.motion_source(frame.as_deref());
    let motion = MotionStream::open(&bag, &source)?;
    let joints = bag
        .topic(&table.motion, &[])
        .is_ok_and(|t| t.type_name == "sensor_msgs/msg/JointState");
    let writer = match paths.out_bag {
        Some((p, _)) => Some(BagWriter::create(p)?),
        None => None,
    };
    let inputs = InputsReader::new(&bag, motion, &table.image, &setup, joints)?;
    let failure = inputs.failure();
    let tracks = std::fs::File::open(paths.tracks).map_err(|source| BagError::Io {
        path: paths.tracks.display().to_string(),
        action: "open the tracks",
        source,
    })?;
    let guarded = [
        vislink_io::Input::new(paths.setup, "setup"),
        vislink_io::Input::new(paths.tracks, "tracks"),
        vislink_io::Input::new(paths.bag, "bag"),
    ];
    let mut output = vislink_io::Output::create(paths.out, &guarded)?;
    let inputs_name = format!("{} (motion {})", paths.bag.display(), table.motion);
    let stream = vislink_replay::replay_streams(
        &setup,
        overrides,
        (inputs, &inputs_name),
        (tracks, &paths.tracks.display().to_string()),
        (&mut output, &paths.out.display().to_string()),
        None,
    );
    let stream = match stream {
        Ok(s) => s,
        Err(e) => return Err(failure.borrow_mut().take().unwrap_or(BagError::Replay(e))),
    };
    output.commit()?;
    let mut annotated_images = 0;
    if let (Some(writer), Some((_, copy))) = (writer, paths.out_bag) {
        let written = crate::replay::annotate::write(
            &bag,
            &table,
            &setup,
            (paths.out, paths.tracks),
            writer,
            copy,
        );
        match written {
            Ok(n) => annotated_images = n,
            Err(e) => {
                let _ = std::fs::remove_file(paths.out);
                return Err(e);
            }
        }
    }
    Ok(BagReplaySummary {
        stream,
        calibration_changes,
        annotated_images,
    })
}

pub mod annotate;
