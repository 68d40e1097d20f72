//! `vislink bag info`: what a bag holds (topics, types, counts, rates, time span, like `ros2
//! bag info`) and the `[bag]` table vislink would use.

use crate::motion::TfTree;
use crate::msgs::{self, TfMessage};
use crate::reader::Bag;
use crate::{BagError, error::seconds};
use std::collections::HashMap;
use std::fmt::Write as _;

/// One topic's statistics.
#[derive(Debug, Clone, PartialEq)]
pub struct TopicStats {
    /// The topic.
    pub name: String,
    /// Its type.
    pub type_name: String,
    /// Messages.
    pub count: u64,
    /// The first and last log times, ns.
    pub first: u64,
    /// The last log time, ns.
    pub last: u64,
    /// The image encoding or the frame of the first message, where it has one.
    pub detail: Option<String>,
}

impl TopicStats {
    /// Messages per second over the topic's span (`(count − 1)/(last − first)`); `None` for
    /// fewer than two messages.
    pub fn rate(&self) -> Option<f64> {
        (self.count > 1 && self.last > self.first)
            .then(|| (self.count - 1) as f64 / ((self.last - self.first) as f64 * 1e-9))
    }
}

/// What `vislink bag info` reports.
#[derive(Debug, Clone, PartialEq)]
pub struct BagInfo {
    /// The bag's path.
    pub path: String,
    /// Every topic.
    pub topics: Vec<TopicStats>,
    /// The first and last log times, ns.
    pub span: Option<(u64, u64)>,
    /// The suggested `[bag]` table (TOML), if the bag has images and a motion.
    pub suggestion: Option<String>,
}

/// What the first message of a topic tells, for the suggestion.
#[derive(Default)]
struct First {
    encoding: Option<String>,
    frame: Option<String>,
}

/// Reads the whole bag once (no message kept) and gathers its statistics.
///
/// # Errors
/// A damaged bag.
pub fn info(bag: &Bag) -> Result<BagInfo, BagError> {
    let mut stats: HashMap<String, TopicStats> = HashMap::new();
    let mut firsts: HashMap<String, First> = HashMap::new();
    let mut tree = TfTree::default();
    let mut messages = bag.messages(&[])?;
    while let Some(m) = messages.next_message()? {
        let s = stats
            .entry(m.topic.to_string())
            .or_insert_with(|| TopicStats {
                name: m.topic.to_string(),
                type_name: m.type_name.to_string(),
                count: 0,
                first: m.log_time,
                last: m.log_time,
                detail: None,
            });
        s.count += 1;
        s.last = s.last.max(m.log_time);
        s.first = s.first.min(m.log_time);
        if m.type_name == "tf2_msgs/msg/TFMessage" {
            if let Ok(tf) = msgs::decode::<TfMessage>(m.data) {
                tree.add(&tf, m.topic == "/tf_static");
            }
            continue;
        }
        if !firsts.contains_key(m.topic) {
            firsts.insert(m.topic.to_string(), first_of(m.type_name, m.data));
        }
    }
    let mut topics: Vec<TopicStats> = stats.into_values().collect();
    topics.sort_by(|a, b| a.name.cmp(&b.name));
    for t in &mut topics {
        t.detail = firsts
            .get(&t.name)
            .and_then(|f| match (&f.encoding, &f.frame) {
                (Some(e), Some(fr)) => Some(format!("{e}, frame {fr}")),
                (None, Some(fr)) => Some(format!("frame {fr}")),
                _ => None,
            });
    }
    let suggestion = suggest(&topics, &firsts, &tree);
    let span = bag.span().or_else(|| {
        let first = topics.iter().map(|t| t.first).min()?;
        let last = topics.iter().map(|t| t.last).max()?;
        Some((first, last))
    });
    Ok(BagInfo {
        path: bag.path().display().to_string(),
        topics,
        span,
        suggestion,
    })
}

/// The encoding and frame of a topic's first message.
fn first_of(type_name: &str, data: &[u8]) -> First {
    match type_name {
        "sensor_msgs/msg/Image" => msgs::decode::<msgs::Image<'_>>(data)
            .map(|m| First {
                encoding: Some(m.encoding),
                frame: Some(m.header.frame_id),
            })
            .unwrap_or_default(),
        "sensor_msgs/msg/CompressedImage" => msgs::decode::<msgs::CompressedImage<'_>>(data)
            .map(|m| First {
                encoding: Some(m.format),
                frame: Some(m.header.frame_id),
            })
            .unwrap_or_default(),
        "sensor_msgs/msg/CameraInfo" => msgs::decode::<msgs::CameraInfo>(data)
            .map(|m| First {
                encoding: None,
                frame: Some(m.header.frame_id),
            })
            .unwrap_or_default(),
        "geometry_msgs/msg/TwistStamped" => msgs::decode::<msgs::TwistStamped>(data)
            .map(|m| First {
                encoding: None,
                frame: Some(m.header.frame_id),
            })
            .unwrap_or_default(),
        "nav_msgs/msg/Odometry" => msgs::decode::<msgs::Odometry>(data)
            .map(|m| First {
                encoding: None,
                frame: Some(m.child_frame_id),
            })
            .unwrap_or_default(),
        _ => First::default(),
    }
}

/// Whether an image topic holds depth (its first encoding, else its name).
fn is_depth(t: &TopicStats, firsts: &HashMap<String, First>) -> bool {
    match firsts.get(&t.name).and_then(|f| f.encoding.as_deref()) {
        Some(e) => {
            let e = e.to_ascii_lowercase();
            e == "16uc1" || e == "32fc1" || e.contains("compresseddepth")
        }
        None => t.name.contains("depth"),
    }
}

/// The `[bag]` table for the bag's topics: the first intensity image topic, a depth
/// topic, the calibration beside the image (the same namespace first), and the motion
/// (TwistStamped, then Odometry, then `/tf`, then Imu, then JointState).
fn suggest(
    topics: &[TopicStats],
    firsts: &HashMap<String, First>,
    tree: &TfTree,
) -> Option<String> {
    let images: Vec<&TopicStats> = topics
        .iter()
        .filter(|t| {
            t.type_name == "sensor_msgs/msg/Image"
                || t.type_name == "sensor_msgs/msg/CompressedImage"
        })
        .collect();
    let image = images.iter().find(|t| !is_depth(t, firsts))?;
    let depth = images.iter().find(|t| is_depth(t, firsts));
    let namespace = |name: &str| name.rsplit_once('/').map_or("", |(a, _)| a).to_string();
    let infos: Vec<&TopicStats> = topics
        .iter()
        .filter(|t| t.type_name == "sensor_msgs/msg/CameraInfo")
        .collect();
    let camera_info = infos
        .iter()
        .find(|t| namespace(&t.name) == namespace(&image.name))
        .or(infos.first());
    let of = |ty: &str| {
        topics
            .iter()
            .find(|t| t.type_name == ty && t.name != "/tf_static")
    };
    let image_frame = firsts.get(&image.name).and_then(|f| f.frame.clone());
    let mut out = String::from("[bag]\n");
    let _ = writeln!(out, "image = \"{}\"", image.name);
    if let Some(d) = depth {
        let _ = writeln!(out, "depth = \"{}\"", d.name);
    }
    if let Some(c) = camera_info {
        let _ = writeln!(out, "camera_info = \"{}\"", c.name);
    }
    let motion = of("geometry_msgs/msg/TwistStamped")
        .or_else(|| of("nav_msgs/msg/Odometry"))
        .map(|t| t.name.clone());
    if let Some(m) = motion {
        let _ = writeln!(out, "motion = \"{m}\"");
    } else if topics.iter().any(|t| t.name == "/tf") {
        let _ = writeln!(out, "motion = \"/tf\"");
        if let Some(root) = image_frame.as_deref().and_then(|f| tree.root(f)) {
            let _ = writeln!(out, "fixed_frame = \"{root}\"");
        }
    } else if let Some(t) = of("sensor_msgs/msg/Imu").or_else(|| of("sensor_msgs/msg/JointState")) {
        let _ = writeln!(out, "motion = \"{}\"", t.name);
    } else {
        return None;
    }
    if let Some(frame) = image_frame {
        let _ = writeln!(out, "camera_frame = \"{frame}\"");
    }
    Some(out)
}

impl BagInfo {
    /// The report as `vislink bag info` prints it.
    pub fn report(&self) -> String {
        let mut out = String::new();
        let _ = writeln!(out, "Bag:            {}", self.path);
        let total: u64 = self.topics.iter().map(|t| t.count).sum();
        if let Some((a, b)) = self.span {
            let _ = writeln!(out, "Duration:       {:.3} s", (b - a) as f64 * 1e-9);
            let _ = writeln!(out, "Start:          {}", seconds(a));
            let _ = writeln!(out, "End:            {}", seconds(b));
        }
        let _ = writeln!(out, "Messages:       {total}");
        let _ = writeln!(out, "Topics:");
        let width = self.topics.iter().map(|t| t.name.len()).max().unwrap_or(0);
        for t in &self.topics {
            let rate = t.rate().map_or("-".to_string(), |r| format!("{r:.2} Hz"));
            let detail = t
                .detail
                .as_ref()
                .map_or(String::new(), |d| format!(" ({d})"));
            let _ = writeln!(
                out,
                "  {:<width$}  {}  {} msgs  {}{}",
                t.name, t.type_name, t.count, rate, detail
            );
        }
        match &self.suggestion {
            Some(s) => {
                let _ = writeln!(out, "\nSuggested setup table:\n{s}");
            }
            None => {
                let _ = writeln!(
                    out,
                    "\nNo [bag] table suggested: the bag needs an image topic and a motion \
                     (TwistStamped, Odometry, /tf, Imu or JointState)."
                );
            }
        }
        out
    }
}
