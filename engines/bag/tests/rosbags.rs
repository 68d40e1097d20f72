//! vislink-bag against an independent implementation: bags written by the Python `rosbags`
//! package (`scripts/make_bag.py`, from the committed TUM excerpt `data/tum-fr1-rpy`) read
//! here and compared field by field with the files they were made from; vislink's output bag
//! read back by `rosbags` (`scripts/read_out_bag.py`) with every message checked. Each test
//! is skipped, saying so, where `python3` or `rosbags` is missing.

use nalgebra::{Isometry3, Quaternion, Translation3, UnitQuaternion};
use std::path::{Path, PathBuf};
use std::process::Command;
use vislink_bag::{Bag, DepthValues, FrameStream, MotionSample, MotionSource, MotionStream};
use vislink_core::{se3_exp, twist_between};

fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

fn tum() -> PathBuf {
    repo().join("data/tum-fr1-rpy")
}

fn script(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("scripts")
        .join(name)
}

/// Whether `python3` imports `rosbags`; prints why a test is skipped when not.
fn rosbags() -> bool {
    let ok = Command::new("python3")
        .args(["-c", "import rosbags, numpy, PIL"])
        .status()
        .map(|s| s.success())
        .unwrap_or(false);
    if !ok {
        eprintln!("skipped: python3 with the rosbags, numpy and pillow packages is not available");
    }
    ok
}

/// Runs a Python script; panics with its output if it fails.
fn python(args: &[&std::ffi::OsStr]) -> String {
    let o = Command::new("python3")
        .args(args)
        .output()
        .expect("run python3");
    assert!(
        o.status.success(),
        "python3 {:?} failed:\n{}",
        args,
        String::from_utf8_lossy(&o.stderr)
    );
    String::from_utf8(o.stdout).expect("utf-8")
}

/// The TUM excerpt as a bag written by rosbags, in `dir`.
fn tum_bag(dir: &Path) -> PathBuf {
    let out = dir.join("tum");
    python(&[
        script("make_bag.py").as_os_str(),
        tum().as_os_str(),
        out.as_os_str(),
    ]);
    out
}

/// The ground truth: `(t, T_world_optical)`, quaternions normalized.
fn groundtruth() -> Vec<(f64, Isometry3<f64>)> {
    let text = std::fs::read_to_string(tum().join("groundtruth.txt")).expect("groundtruth");
    text.lines()
        .filter(|l| !l.starts_with('#') && !l.trim().is_empty())
        .map(|l| {
            let f: Vec<f64> = l.split_whitespace().map(|x| x.parse().unwrap()).collect();
            let q = UnitQuaternion::from_quaternion(Quaternion::new(f[7], f[4], f[5], f[6]));
            (
                f[0],
                Isometry3::from_parts(Translation3::new(f[1], f[2], f[3]), q),
            )
        })
        .collect()
}

/// The associations: `(t_grey, grey file, t_depth, depth file)`.
fn associations() -> Vec<(f64, String, f64, String)> {
    let text = std::fs::read_to_string(tum().join("associations.txt")).expect("associations");
    text.lines()
        .filter(|l| !l.starts_with('#') && !l.trim().is_empty())
        .map(|l| {
            let f: Vec<&str> = l.split_whitespace().collect();
            (
                f[0].parse().unwrap(),
                f[1].to_string(),
                f[2].parse().unwrap(),
                f[3].to_string(),
            )
        })
        .collect()
}

#[test]
fn the_tum_bag_reads_back_field_by_field() {
    if !rosbags() {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let path = tum_bag(dir.path());
    let bag = Bag::open(&path).unwrap();
    let counts: Vec<(&str, u64)> = bag
        .topics()
        .iter()
        .map(|t| (t.name.as_str(), t.count))
        .collect();
    let gt = groundtruth();
    let n = associations().len() as u64;
    assert_eq!(
        counts,
        vec![
            ("/camera/depth_registered/image_raw", n),
            ("/camera/rgb/camera_info", n),
            ("/camera/rgb/image_raw", n),
            ("/camera/twist", gt.len() as u64 - 1),
            ("/tf", gt.len() as u64),
            ("/tf_static", 1),
        ]
    );
    let mut frames = FrameStream::open(
        &bag,
        "/camera/rgb/image_raw",
        Some("/camera/depth_registered/image_raw"),
    )
    .unwrap();
    for (t_grey, grey_file, t_depth, depth_file) in associations() {
        let f = frames
            .next_frame()
            .unwrap()
            .expect("a frame per association");
        assert!(
            (f.grey.t() - t_grey).abs() < 1e-6,
            "{} vs {t_grey}",
            f.grey.t()
        );
        assert_eq!(f.grey.frame_id, "camera_rgb_optical_frame");
        let png = image::open(tum().join(&grey_file)).unwrap().into_luma8();
        assert_eq!((f.grey.width, f.grey.height), png.dimensions());
        assert_eq!(f.grey.pixels, png.into_raw(), "{grey_file}");
        let d = f.depth.expect("a depth image paired");
        assert!((d.t() - t_depth).abs() < 1e-6);
        let png = image::open(tum().join(&depth_file)).unwrap().into_luma16();
        let DepthValues::Integer { values, per_metre } = &d.values else {
            panic!("16UC1 is integer depth");
        };
        assert_eq!(*per_metre, 1000.0);
        let mm: Vec<u16> = png
            .into_raw()
            .iter()
            .map(|v| (f64::from(*v) / 5.0).round() as u16)
            .collect();
        assert_eq!(*values, mm, "{depth_file}");
    }
    assert!(frames.next_frame().unwrap().is_none());
    let (info, changes) = vislink_bag::camera_info(&bag, "/camera/rgb/camera_info", false).unwrap();
    assert_eq!(changes, 0);
    let file = vislink_camera::CameraInfo::from_file(tum().join("camera_info.yaml")).unwrap();
    assert_eq!(info, file);
}

/// The camera's twists from `/tf` and from the TwistStamped in camera_link (brought into
/// the optical frame through /tf_static) are the SE(3) logarithms of the ground truth's
/// consecutive poses.
#[test]
fn tf_poses_and_twists_give_the_ground_truth_motion() {
    if !rosbags() {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let bag = Bag::open(tum_bag(dir.path())).unwrap();
    let gt = groundtruth();
    // Both the twists of make_bag.py and those of /tf hold over the f64 time steps between
    // the stamps in seconds, the time base in which the front end and the replay hold them.
    let expected: Vec<_> = gt
        .windows(2)
        .map(|w| twist_between(&w[0].1, &w[1].1, w[1].0 - w[0].0))
        .collect();
    let optical = Some("camera_rgb_optical_frame".to_string());
    for (topic, fixed) in [("/tf", Some("world".to_string())), ("/camera/twist", None)] {
        let source = MotionSource {
            topic: topic.into(),
            camera_frame: optical.clone(),
            fixed_frame: fixed,
        };
        let mut m = MotionStream::open(&bag, &source).unwrap();
        let mut k = 0;
        while let Some(s) = m.next_sample().unwrap() {
            let MotionSample::Twist(s) = s else {
                panic!("a twist")
            };
            assert!((s.stamp.seconds() - gt[k].0).abs() < 1e-6);
            if k < expected.len() {
                let e = &expected[k];
                let dv = (s.twist.linear - e.linear).norm();
                let dw = (s.twist.angular - e.angular).norm();
                assert!(dv < 1e-9 && dw < 1e-9, "{topic} sample {k}: {dv:e} {dw:e}");
            }
            k += 1;
        }
        // /tf gives the last pose too (holding the twist before it).
        let n = if topic == "/tf" {
            gt.len()
        } else {
            gt.len() - 1
        };
        assert_eq!(k, n, "{topic}");
    }
    // The held twists reproduce the poses: the exponential of the first carries pose 0 to 1.
    let moved = gt[0].1 * se3_exp(&expected[0], gt[1].0 - gt[0].0);
    assert!((moved.translation.vector - gt[1].1.translation.vector).norm() < 1e-12);
}

/// A cut bag, a missing topic, a topic that is not a motion: refused, naming them. (rosbags
/// writes no chunk CRC; the CRC check is tested on vislink's own bags in `errors.rs`.)
#[test]
fn damaged_bags_are_refused_with_the_topic_and_the_log_time() {
    if !rosbags() {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let path = tum_bag(dir.path());
    let mcap = path.join("tum.mcap");
    let bytes = std::fs::read(mcap).unwrap();

    // Truncated: the footer and summary are gone.
    let cut = dir.path().join("cut.mcap");
    std::fs::write(&cut, &bytes[..bytes.len() / 2]).unwrap();
    let e = Bag::open(&cut).unwrap_err().to_string();
    assert!(e.contains("cut.mcap") && e.contains("truncated"), "{e}");

    // A missing topic names what the bag has.
    let bag = Bag::open(&path).unwrap();
    let e = bag.topic("/camera/nothing", &[]).unwrap_err().to_string();
    assert!(
        e.contains("/camera/nothing") && e.contains("/camera/rgb/image_raw"),
        "{e}"
    );
    // A type that is not a motion.
    let source = MotionSource {
        topic: "/camera/rgb/camera_info".into(),
        camera_frame: None,
        fixed_frame: None,
    };
    let e = MotionStream::open(&bag, &source).err().unwrap().to_string();
    assert!(
        e.contains("sensor_msgs/msg/CameraInfo") && e.contains("does not read"),
        "{e}"
    );
}

const ODD_BAG: &str = r#"
import sys
import numpy as np
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import Stores, get_typestore
ts = get_typestore(Stores.ROS2_HUMBLE)
T = ts.types
H, Time, Image = T["std_msgs/msg/Header"], T["builtin_interfaces/msg/Time"], T["sensor_msgs/msg/Image"]
C = T["sensor_msgs/msg/CompressedImage"]
TS, Tw, V = T["geometry_msgs/msg/TwistStamped"], T["geometry_msgs/msg/Twist"], T["geometry_msgs/msg/Vector3"]
w_, h_ = 5, 3
x, y = np.meshgrid(np.arange(w_), np.arange(h_))
def hdr(k):
    return H(stamp=Time(sec=100 + k, nanosec=0), frame_id="cam")
def image(k, enc, big, values, bpp, dtype):
    pad = 3
    step = w_ * bpp + pad
    rows = []
    for r in range(h_):
        row = values[r].astype(np.dtype(dtype).newbyteorder(">" if big else "<")).tobytes()
        rows.append(row + b"\x07" * pad)
    return Image(header=hdr(k), height=h_, width=w_, encoding=enc, is_bigendian=int(big), step=step,
                 data=np.frombuffer(b"".join(rows), dtype=np.uint8))
rgb = np.stack([(x * 40) % 256, (y * 90) % 256, (x * y * 17) % 256], axis=-1)
msgs = [
    image(0, "rgb8", False, rgb.reshape(h_, -1), 3, np.uint8),
    image(1, "bgr8", False, rgb[..., ::-1].reshape(h_, -1), 3, np.uint8),
    image(2, "mono16", True, (x * 1000 + y * 7).astype(np.uint16), 2, np.uint16),
    image(3, "32FC1", True, (x * 0.5 + y * 0.25 + 0.125).astype(np.float32), 4, np.float32),
    image(4, "16UC1", True, (x * 1000 + y * 7).astype(np.uint16), 2, np.uint16),
]
unknown = image(5, "yuv422", False, rgb.reshape(h_, -1), 3, np.uint8)
out = sys.argv[1]
with Writer(out, version=8, storage_plugin=StoragePlugin.MCAP) as w:
    c = w.add_connection("/odd", Image.__msgtype__, typestore=ts)
    for k, m in enumerate(msgs):
        w.write(c, 100_000_000_000 + k, ts.serialize_cdr(m, Image.__msgtype__))
    c = w.add_connection("/unknown", Image.__msgtype__, typestore=ts)
    w.write(c, 150_000_000_000, ts.serialize_cdr(unknown, Image.__msgtype__))
    c = w.add_connection("/back", TS.__msgtype__, typestore=ts)
    for k, s in enumerate([3, 4, 2]):
        m = TS(header=H(stamp=Time(sec=s, nanosec=0), frame_id="cam"),
               twist=Tw(linear=V(x=1.0, y=0.0, z=0.0), angular=V(x=0.0, y=0.0, z=0.0)))
        w.write(c, 200_000_000_000 + k, ts.serialize_cdr(m, TS.__msgtype__))
"#;

/// Every encoding with padded rows and big-endian pixels decodes to the values written;
/// an unknown encoding and a stamp that goes back are refused with the topic and log time.
#[test]
fn encodings_padding_byte_order_and_refusals() {
    if !rosbags() {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("odd");
    python(&[
        std::ffi::OsStr::new("-c"),
        std::ffi::OsStr::new(ODD_BAG),
        path.as_os_str(),
    ]);
    let bag = Bag::open(&path).unwrap();
    let mut m = bag.messages(&["/odd"]).unwrap();
    let (w, h) = (5usize, 3usize);
    let rgb = |x: usize, y: usize| {
        [
            (x * 40 % 256) as u8,
            (y * 90 % 256) as u8,
            (x * y * 17 % 256) as u8,
        ]
    };
    for k in 0..5 {
        let raw = m.next_message().unwrap().unwrap();
        let img: vislink_bag::msgs::Image<'_> = vislink_bag::msgs::decode(raw.data).unwrap();
        let decoded = vislink_bag::frames::decode_image(&img);
        match k {
            0 | 1 => {
                let vislink_bag::Decoded::Grey(g) = decoded.unwrap() else {
                    panic!()
                };
                for y in 0..h {
                    for x in 0..w {
                        let [r, gg, b] = rgb(x, y);
                        assert_eq!(g.pixels[y * w + x], vislink_bag::frames::luma(r, gg, b));
                    }
                }
            }
            2 => {
                let vislink_bag::Decoded::Grey(g) = decoded.unwrap() else {
                    panic!()
                };
                for y in 0..h {
                    for x in 0..w {
                        assert_eq!(g.pixels[y * w + x], ((x * 1000 + y * 7) >> 8) as u8);
                    }
                }
            }
            3 | 4 => {
                let vislink_bag::Decoded::Depth(d) = decoded.unwrap() else {
                    panic!()
                };
                for y in 0..h {
                    for x in 0..w {
                        let expected = if k == 3 {
                            x as f64 * 0.5 + y as f64 * 0.25 + 0.125
                        } else {
                            (x * 1000 + y * 7) as f64 * 0.001
                        };
                        let got = d.metres(x as u32, y as u32);
                        if expected == 0.0 {
                            assert_eq!(got, None);
                        } else {
                            assert!((got.unwrap() - expected).abs() < 1e-12, "{k} {x} {y}");
                        }
                    }
                }
            }
            _ => unreachable!(),
        }
    }
    assert!(m.next_message().unwrap().is_none());
    // The frame stream names the topic and the log time of the unknown encoding.
    let mut frames = FrameStream::open(&bag, "/unknown", None).unwrap();
    let e = loop {
        match frames.next_frame() {
            Ok(Some(_)) => {}
            Ok(None) => panic!("the unknown encoding went unnoticed"),
            Err(e) => break e.to_string(),
        }
    };
    assert!(
        e.contains("/unknown")
            && e.contains("150.000000000 s")
            && e.contains("image encoding `yuv422`"),
        "{e}"
    );
    // A depth image on the image topic is refused too, with its topic and log time.
    let mut frames = FrameStream::open(&bag, "/odd", None).unwrap();
    let e = loop {
        match frames.next_frame() {
            Ok(Some(_)) => {}
            Ok(None) => panic!("the depth image went unnoticed"),
            Err(e) => break e.to_string(),
        }
    };
    assert!(
        e.contains("/odd") && e.contains("100.000000003 s") && e.contains("depth"),
        "{e}"
    );
    let source = MotionSource {
        topic: "/back".into(),
        camera_frame: None,
        fixed_frame: None,
    };
    let mut motion = MotionStream::open(&bag, &source).unwrap();
    assert!(motion.next_sample().unwrap().is_some());
    assert!(motion.next_sample().unwrap().is_some());
    let e = motion.next_sample().unwrap_err().to_string();
    assert!(
        e.contains("/back") && e.contains("time goes back") && e.contains("200.000000002 s"),
        "{e}"
    );
}

/// The held-out layout: the camera's pose on `/tf` as world -> camera_link with the static
/// camera_link -> optical frame on `/tf_static` gives the motion of the direct chain world ->
/// optical frame (the ground truth's numbers as written), sample for sample, to 1e-9.
#[test]
fn a_static_link_in_the_tf_chain_gives_the_direct_chains_motion() {
    if !rosbags() {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let chain = tum_bag(dir.path());
    let direct = dir.path().join("direct");
    python(&[
        script("make_bag.py").as_os_str(),
        tum().as_os_str(),
        direct.as_os_str(),
        "--tf".as_ref(),
        "direct".as_ref(),
    ]);
    let source = MotionSource {
        topic: "/tf".into(),
        camera_frame: Some("camera_rgb_optical_frame".into()),
        fixed_frame: Some("world".into()),
    };
    let samples = |path: &Path| {
        let bag = Bag::open(path).unwrap();
        let mut m = MotionStream::open(&bag, &source).unwrap();
        let mut out = Vec::new();
        while let Some(MotionSample::Twist(s)) = m.next_sample().unwrap() {
            out.push(s);
        }
        out
    };
    let (a, b) = (samples(&chain), samples(&direct));
    assert_eq!(a.len(), groundtruth().len());
    assert_eq!(a.len(), b.len());
    let mut worst: f64 = 0.0;
    for (x, y) in a.iter().zip(&b) {
        assert_eq!(x.stamp, y.stamp);
        let d =
            (x.twist.linear - y.twist.linear).norm() + (x.twist.angular - y.twist.angular).norm();
        worst = worst.max(d);
    }
    println!("largest twist difference, chain against direct: {worst:e}");
    assert!(worst < 1e-9, "{worst:e}");
    // The chain is not the direct pose under another name: camera_link is 2.5 cm aside and
    // rotated, so its own motion differs.
    let link = MotionSource {
        camera_frame: Some("camera_link".into()),
        ..source.clone()
    };
    let bag = Bag::open(&chain).unwrap();
    let mut m = MotionStream::open(&bag, &link).unwrap();
    let Some(MotionSample::Twist(first)) = m.next_sample().unwrap() else {
        panic!("a twist")
    };
    assert!((first.twist.angular - a[0].twist.angular).norm() > 0.1);
}
