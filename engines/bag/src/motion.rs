//! The camera's motion from a bag: twists (`geometry_msgs/msg/TwistStamped`,
//! `nav_msgs/msg/Odometry`, `sensor_msgs/msg/Imu`), poses (`tf2_msgs/msg/TFMessage` on `/tf`)
//! and joint velocities (`sensor_msgs/msg/JointState`), every twist brought into the
//! camera's optical frame through the static transforms of `/tf_static`.
//!
//! # The frames
//! A twist is the **body twist** of the frame it is given in (for `TwistStamped` its
//! `header.frame_id`, for `Odometry` its `child_frame_id`, for `Imu` its `header.frame_id`):
//! the velocity of that frame's origin and its angular velocity, both in that frame, as ROS's
//! REP 105 reads an odometry twist. With `T_SC = (R, p)` the pose of the camera frame `C` in
//! the source frame `S` (from `/tf_static`), the camera is rigidly carried by `S`, `T_WC(t) =
//! T_WS(t) T_SC`, and its body twist is the adjoint of `T_SC⁻¹` applied to the source's
//! (math §3.5):
//!
//! `ω_C = Rᵀ ω_S`,  `v_C = Rᵀ (v_S + ω_S × p)`.
//!
//! An `Imu` gives the angular velocity only (`v_S = 0`, a rotating camera): the camera's
//! linear velocity is then `Rᵀ (ω_S × p)`, the motion of a lever arm.
//!
//! On `/tf` the camera's pose in the fixed frame, `T_FC`, is composed along the chain from
//! `camera_frame` up to `fixed_frame` (each link the latest transform received for it, static
//! or not) at every `/tf` message that changes a link of the chain; the twist held between two
//! consecutive poses is [`twist_between`] (the SE(3) logarithm of `T_FC(t_k)⁻¹ T_FC(t_k+1)`
//! over `t_k+1 − t_k`, the stamps taken as seconds, the time base in which the twist is
//! held: each held twist reproduces the next pose exactly under the exponential).
//!
//! # Times
//! Every sample is stamped with its header stamp (for `/tf`, the stamp of the transform that
//! changed the chain). A sample's twist is held from its stamp to the next sample's: for
//! `/tf` the twist between poses `k` and `k + 1` is stamped `t_k`, and the last pose gets
//! the twist before it. A stamp that goes back is refused with the topic and log time.

use crate::msgs::{self, Header, TfMessage, Time, TransformStamped};
use crate::reader::{Bag, Messages};
use crate::{BagError, error::seconds};
use nalgebra::{Isometry3, Quaternion, Translation3, UnitQuaternion, Vector3};
use std::collections::HashMap;
use vislink_core::{Twist, twist_between};

/// The motion message types read, with the kind each is.
pub(crate) const MOTION_TYPES: [&str; 5] = [
    "geometry_msgs/msg/TwistStamped",
    "nav_msgs/msg/Odometry",
    "sensor_msgs/msg/Imu",
    "sensor_msgs/msg/JointState",
    "tf2_msgs/msg/TFMessage",
];

/// The camera's twist over a stretch of time.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TwistSample {
    /// When the twist starts to hold (the header stamp).
    pub stamp: Time,
    /// The camera's body twist in its optical frame (`V` m/s, `Ω` rad/s).
    pub twist: Twist,
}

/// An arm's joint velocities at a stamp (`JointState`), in the message's joint order.
#[derive(Debug, Clone, PartialEq)]
pub struct JointSample {
    /// The header stamp.
    pub stamp: Time,
    /// The joints' names.
    pub names: Vec<String>,
    /// Their positions (may be empty).
    pub positions: Vec<f64>,
    /// Their velocities.
    pub velocities: Vec<f64>,
}

/// One motion sample.
#[derive(Debug, Clone, PartialEq)]
pub enum MotionSample {
    /// A camera twist.
    Twist(TwistSample),
    /// Joint velocities.
    Joints(JointSample),
}

impl MotionSample {
    /// The sample's stamp.
    pub fn stamp(&self) -> Time {
        match self {
            MotionSample::Twist(s) => s.stamp,
            MotionSample::Joints(s) => s.stamp,
        }
    }
}

/// A rigid transform from a ROS message: the child's pose in the parent.
pub fn isometry(t: &msgs::Transform) -> Isometry3<f64> {
    let q = UnitQuaternion::from_quaternion(Quaternion::new(
        t.rotation.w,
        t.rotation.x,
        t.rotation.y,
        t.rotation.z,
    ));
    Isometry3::from_parts(
        Translation3::new(t.translation.x, t.translation.y, t.translation.z),
        q,
    )
}

/// The camera's body twist from the body twist `(v, ω)` of a frame `S` that carries it, with
/// `s_c` the camera's pose in `S`: `ω_C = Rᵀ ω`, `v_C = Rᵀ (v + ω × p)` (the adjoint of
/// `T_SC⁻¹`).
pub(crate) fn twist_in_camera(s_c: &Isometry3<f64>, v: Vector3<f64>, w: Vector3<f64>) -> Twist {
    let rt = s_c.rotation.inverse();
    let p = s_c.translation.vector;
    Twist::new(rt * (v + w.cross(&p)), rt * w)
}

/// The transforms received, one per child frame: the latest of each.
#[derive(Debug, Clone, Default)]
pub(crate) struct TfTree {
    links: HashMap<String, (String, Isometry3<f64>, bool)>,
}

/// The most links walked from a frame to the root (a deeper chain is a loop).
const MAX_DEPTH: usize = 256;

impl TfTree {
    /// Records the transforms of a message (`is_static` for `/tf_static`).
    pub fn add(&mut self, m: &TfMessage, is_static: bool) {
        for t in &m.transforms {
            self.links.insert(
                t.child_frame_id.clone(),
                (t.header.frame_id.clone(), isometry(&t.transform), is_static),
            );
        }
    }

    /// The pose of `frame` in the root of its tree, and the root, through the links
    /// (static ones only if `static_only`: the walk then stops below the first dynamic link,
    /// at the root of the static part); `None` through a loop.
    fn to_root(&self, frame: &str, static_only: bool) -> Option<(String, Isometry3<f64>)> {
        let mut pose = Isometry3::identity();
        let mut cur = frame.to_string();
        for _ in 0..MAX_DEPTH {
            match self.links.get(&cur) {
                None => return Some((cur, pose)),
                Some((parent, x, is_static)) => {
                    if static_only && !is_static {
                        return Some((cur, pose));
                    }
                    pose = x * pose;
                    cur = parent.clone();
                }
            }
        }
        None
    }

    /// The pose of `child` in `parent`, `T_parent_child`, through the links (static ones
    /// only if `static_only`); `None` if they are not connected.
    pub fn pose(&self, parent: &str, child: &str, static_only: bool) -> Option<Isometry3<f64>> {
        if parent == child {
            return Some(Isometry3::identity());
        }
        let (root_c, c) = self.to_root(child, static_only)?;
        let (root_p, p) = self.to_root(parent, static_only)?;
        (root_c == root_p).then(|| p.inverse() * c)
    }

    /// The root of `frame`'s tree (the frame itself if it has no parent); `None` through a
    /// loop.
    pub fn root(&self, frame: &str) -> Option<String> {
        self.to_root(frame, false).map(|(root, _)| root)
    }

    /// Whether `frame` is on the chain from `child` up to its root.
    fn on_chain(&self, child: &str, frame: &str) -> bool {
        let mut cur = child;
        for _ in 0..MAX_DEPTH {
            if cur == frame {
                return true;
            }
            match self.links.get(cur) {
                None => return false,
                Some((parent, _, _)) => cur = parent,
            }
        }
        false
    }
}

/// The static transforms of the bag's `/tf_static` (none if it has no such topic).
///
/// # Errors
/// A damaged bag; a message that does not decode.
pub(crate) fn static_transforms(bag: &Bag) -> Result<TfTree, BagError> {
    let mut tree = TfTree::default();
    if !bag.topics().iter().any(|t| t.name == "/tf_static") {
        return Ok(tree);
    }
    bag.topic("/tf_static", &["tf2_msgs/msg/TFMessage"])?;
    let mut m = bag.messages(&["/tf_static"])?;
    while let Some(raw) = m.next_message()? {
        let tf: TfMessage = msgs::decode(raw.data).map_err(|message| BagError::Message {
            path: bag.path().display().to_string(),
            topic: raw.topic.to_string(),
            log_time: raw.log_time,
            message,
        })?;
        tree.add(&tf, true);
    }
    Ok(tree)
}

/// Where the motion comes from, as the `[bag]` table names it.
#[derive(Debug, Clone, PartialEq)]
pub struct MotionSource {
    /// The motion topic.
    pub topic: String,
    /// The camera's optical frame (required for `/tf`; otherwise the frame the twists are
    /// brought into, by default the image's `frame_id`).
    pub camera_frame: Option<String>,
    /// The fixed frame of `/tf` poses.
    pub fixed_frame: Option<String>,
}

/// The kind of a motion topic, from its type.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Kind {
    Twist,
    Odometry,
    Imu,
    Joints,
    Tf,
}

/// The camera's motion samples, streamed in stamp order from a bag.
pub struct MotionStream {
    bag: Bag,
    messages: Messages,
    kind: Kind,
    topic: String,
    camera_frame: Option<String>,
    fixed_frame: String,
    tree: TfTree,
    /// The camera's pose in a twist's frame, by frame (cached).
    carried: HashMap<String, Isometry3<f64>>,
    /// With `/tf`: the last pose and its stamp, and the twist before it.
    pose: Option<(Time, Isometry3<f64>)>,
    last_twist: Twist,
    /// The last stamp given, for the check that time goes forward.
    previous: Option<(Time, u64)>,
    done: bool,
}

impl MotionStream {
    /// The motion of `source` in `bag`, its twists brought into `camera_frame` (or, for a
    /// twist topic without one, left in the message's frame) through `/tf_static`.
    ///
    /// # Errors
    /// A missing topic, a type that is not a motion type, `/tf` without `fixed_frame` and
    /// `camera_frame`, a damaged bag.
    pub fn open(bag: &Bag, source: &MotionSource) -> Result<Self, BagError> {
        let info = bag.topic(&source.topic, &MOTION_TYPES)?;
        let kind = match info.type_name.as_str() {
            "geometry_msgs/msg/TwistStamped" => Kind::Twist,
            "nav_msgs/msg/Odometry" => Kind::Odometry,
            "sensor_msgs/msg/Imu" => Kind::Imu,
            "sensor_msgs/msg/JointState" => Kind::Joints,
            _ => Kind::Tf,
        };
        let tree = static_transforms(bag)?;
        let fixed_frame = match (kind, &source.fixed_frame, &source.camera_frame) {
            (Kind::Tf, Some(f), Some(_)) => f.clone(),
            (Kind::Tf, _, _) => {
                return Err(BagError::Topic {
                    path: bag.path().display().to_string(),
                    message: format!(
                        "motion = \"{}\" (poses of TFMessage) needs fixed_frame and \
                         camera_frame in [bag]: the chain from the fixed frame to the camera's \
                         optical frame",
                        source.topic
                    ),
                });
            }
            _ => String::new(),
        };
        Ok(MotionStream {
            bag: bag.clone(),
            messages: bag.messages(&[source.topic.as_str()])?,
            kind,
            topic: source.topic.clone(),
            camera_frame: source.camera_frame.clone(),
            fixed_frame,
            tree,
            carried: HashMap::new(),
            pose: None,
            last_twist: Twist::ZERO,
            previous: None,
            done: false,
        })
    }

    /// An error about the message of `log_time`.
    fn error(&self, log_time: u64, message: String) -> BagError {
        BagError::Message {
            path: self.bag.path().display().to_string(),
            topic: self.topic.clone(),
            log_time,
            message,
        }
    }

    /// The next sample, or `None` after the last.
    ///
    /// # Errors
    /// A message that does not decode; a stamp that goes back; a twist frame not connected
    /// to the camera frame by `/tf_static`; a damaged bag.
    pub fn next_sample(&mut self) -> Result<Option<MotionSample>, BagError> {
        loop {
            if self.done {
                return Ok(None);
            }
            let (data, log_time) = match self.messages.next_message()? {
                Some(raw) => (raw.data.to_vec(), raw.log_time),
                None => {
                    self.done = true;
                    // The last pose of /tf holds the twist before it.
                    return Ok(self.pose.take().map(|(stamp, _)| {
                        MotionSample::Twist(TwistSample {
                            stamp,
                            twist: self.last_twist,
                        })
                    }));
                }
            };
            if let Some(s) = self.sample(&data, log_time)? {
                return Ok(Some(s));
            }
        }
    }

    /// The sample of one message, if it gives one.
    fn sample(&mut self, data: &[u8], log_time: u64) -> Result<Option<MotionSample>, BagError> {
        let decoded = |e: String| self.error(log_time, e);
        let (header, v, w): (Header, Vector3<f64>, Vector3<f64>) = match self.kind {
            Kind::Twist => {
                let m: msgs::TwistStamped = msgs::decode(data).map_err(decoded)?;
                (m.header, vector(&m.twist.linear), vector(&m.twist.angular))
            }
            Kind::Odometry => {
                let m: msgs::Odometry = msgs::decode(data).map_err(decoded)?;
                let header = Header {
                    stamp: m.header.stamp,
                    frame_id: m.child_frame_id,
                };
                let t = &m.twist.twist;
                (header, vector(&t.linear), vector(&t.angular))
            }
            Kind::Imu => {
                let m: msgs::Imu = msgs::decode(data).map_err(decoded)?;
                (m.header, Vector3::zeros(), vector(&m.angular_velocity))
            }
            Kind::Joints => {
                let m: msgs::JointState = msgs::decode(data).map_err(decoded)?;
                self.forward(m.header.stamp, log_time)?;
                return Ok(Some(MotionSample::Joints(JointSample {
                    stamp: m.header.stamp,
                    names: m.name,
                    positions: m.position,
                    velocities: m.velocity,
                })));
            }
            Kind::Tf => {
                let m: TfMessage = msgs::decode(data).map_err(decoded)?;
                return self.tf_sample(&m, log_time);
            }
        };
        self.forward(header.stamp, log_time)?;
        let twist = match self.camera_frame.clone() {
            None => Twist::new(v, w),
            Some(c) if c == header.frame_id => Twist::new(v, w),
            Some(c) => {
                let s_c = self.carried_pose(&header.frame_id, &c, log_time)?;
                twist_in_camera(&s_c, v, w)
            }
        };
        Ok(Some(MotionSample::Twist(TwistSample {
            stamp: header.stamp,
            twist,
        })))
    }

    /// The camera's pose in the twist's frame `frame`, from `/tf_static`.
    fn carried_pose(
        &mut self,
        frame: &str,
        camera: &str,
        log_time: u64,
    ) -> Result<Isometry3<f64>, BagError> {
        if let Some(p) = self.carried.get(frame) {
            return Ok(*p);
        }
        let Some(p) = self.tree.pose(frame, camera, true) else {
            return Err(self.error(
                log_time,
                format!(
                    "the twist's frame `{frame}` is not connected to the camera frame \
                     `{camera}` by the static transforms of /tf_static: its twist cannot be \
                     brought into the camera frame"
                ),
            ));
        };
        self.carried.insert(frame.to_string(), p);
        Ok(p)
    }

    /// Refuses a stamp that does not come after the previous one.
    fn forward(&mut self, stamp: Time, log_time: u64) -> Result<(), BagError> {
        if let Some((before, before_log)) = self.previous
            && stamp.nanoseconds() <= before.nanoseconds()
        {
            return Err(self.error(
                log_time,
                format!(
                    "time goes back: header stamp {} s is not after the previous message's {} \
                     s (log time {})",
                    stamp.seconds(),
                    before.seconds(),
                    seconds(before_log)
                ),
            ));
        }
        self.previous = Some((stamp, log_time));
        Ok(())
    }

    /// A `/tf` message: the twist from the last pose to the pose it gives, stamped at the
    /// last pose.
    fn tf_sample(
        &mut self,
        m: &TfMessage,
        log_time: u64,
    ) -> Result<Option<MotionSample>, BagError> {
        let camera = self.camera_frame.clone().unwrap_or_default();
        self.tree.add(m, false);
        let on_chain: Vec<&TransformStamped> = m
            .transforms
            .iter()
            .filter(|t| self.tree.on_chain(&camera, &t.child_frame_id))
            .collect();
        let Some(stamp) = on_chain
            .iter()
            .map(|t| t.header.stamp)
            .max_by_key(|s| s.nanoseconds())
        else {
            return Ok(None);
        };
        let Some(pose) = self.tree.pose(&self.fixed_frame, &camera, false) else {
            return Ok(None);
        };
        if let Some((t0, _)) = self.pose
            && stamp == t0
        {
            // Another link of the chain at the same stamp: the pose at that stamp.
            self.pose = Some((stamp, pose));
            return Ok(None);
        }
        self.forward(stamp, log_time)?;
        let Some((t0, p0)) = self.pose.replace((stamp, pose)) else {
            return Ok(None);
        };
        // The interval in the samples' own time base (the stamps as seconds), over which
        // the front end and the replay hold the twist: the held twist then carries the
        // pose exactly to the next one there.
        let tau = stamp.seconds() - t0.seconds();
        let twist = twist_between(&p0, &pose, tau);
        self.last_twist = twist;
        Ok(Some(MotionSample::Twist(TwistSample { stamp: t0, twist })))
    }
}

/// A ROS vector as nalgebra's.
fn vector(v: &msgs::Vector3) -> Vector3<f64> {
    Vector3::new(v.x, v.y, v.z)
}

#[cfg(test)]
mod tests {
    use super::*;
    use vislink_core::se3_exp;

    /// A frame S moving with a constant body twist carries the camera at `T_SC`: the camera's
    /// exact poses, `T_WS(t) T_SC`, differ by the exponential of the twist `twist_in_camera`
    /// gives, for any rotation and lever arm.
    #[test]
    fn the_carried_twist_moves_the_camera_exactly() {
        let xi_s = Twist::new(Vector3::new(0.3, -0.2, 0.5), Vector3::new(0.7, 0.4, -1.1));
        let s_c = Isometry3::from_parts(
            Translation3::new(0.12, -0.05, 0.3),
            UnitQuaternion::from_euler_angles(0.4, -1.2, 2.0),
        );
        let tau = 0.37;
        let w_c0 = s_c;
        let w_c1 = se3_exp(&xi_s, tau) * s_c;
        let from_poses = twist_between(&w_c0, &w_c1, tau);
        let carried = twist_in_camera(&s_c, xi_s.linear, xi_s.angular);
        assert!((from_poses.linear - carried.linear).norm() < 1e-12);
        assert!((from_poses.angular - carried.angular).norm() < 1e-12);
        // A lever arm matters: without the translation the linear part is wrong.
        let rotated = twist_in_camera(
            &Isometry3::from_parts(Translation3::identity(), s_c.rotation),
            xi_s.linear,
            xi_s.angular,
        );
        assert!((rotated.linear - carried.linear).norm() > 0.05);
    }

    /// Poses compose along the tree, between any two connected frames, static links only
    /// when asked.
    #[test]
    fn the_tree_composes_poses_between_frames() {
        let link =
            |parent: &str, child: &str, t: [f64; 3], q: UnitQuaternion<f64>| TransformStamped {
                header: Header {
                    stamp: Time::default(),
                    frame_id: parent.into(),
                },
                child_frame_id: child.into(),
                transform: msgs::Transform {
                    translation: msgs::Vector3 {
                        x: t[0],
                        y: t[1],
                        z: t[2],
                    },
                    rotation: msgs::Quaternion {
                        x: q.i,
                        y: q.j,
                        z: q.k,
                        w: q.w,
                    },
                },
            };
        let qa = UnitQuaternion::from_euler_angles(0.1, 0.2, 0.3);
        let qb = UnitQuaternion::from_euler_angles(-0.5, 0.9, 0.0);
        let qc = UnitQuaternion::from_euler_angles(1.5, 0.0, -0.7);
        let mut tree = TfTree::default();
        tree.add(
            &TfMessage {
                transforms: vec![
                    link("base", "camera_link", [0.1, 0.0, 0.2], qa),
                    link("camera_link", "optical", [0.0, -0.02, 0.0], qb),
                    link("base", "imu", [-0.3, 0.1, 0.0], qc),
                ],
            },
            true,
        );
        tree.add(
            &TfMessage {
                transforms: vec![link("world", "base", [1.0, 2.0, 3.0], qc)],
            },
            false,
        );
        let iso = |t: [f64; 3], q| Isometry3::from_parts(Translation3::new(t[0], t[1], t[2]), q);
        let b_o = iso([0.1, 0.0, 0.2], qa) * iso([0.0, -0.02, 0.0], qb);
        let b_i = iso([-0.3, 0.1, 0.0], qc);
        let i_o = tree.pose("imu", "optical", true).unwrap();
        assert!((i_o.to_homogeneous() - (b_i.inverse() * b_o).to_homogeneous()).norm() < 1e-14);
        let w_o = tree.pose("world", "optical", false).unwrap();
        let expected = iso([1.0, 2.0, 3.0], qc) * b_o;
        assert!((w_o.to_homogeneous() - expected.to_homogeneous()).norm() < 1e-14);
        assert!(
            tree.pose("world", "optical", true).is_none(),
            "a dynamic link on the way"
        );
        assert_eq!(tree.root("optical").as_deref(), Some("world"));
        assert!(tree.pose("optical", "elsewhere", false).is_none());
    }
}
