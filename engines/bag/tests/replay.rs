//! `vislink replay --bag` on the TUM excerpt written by `rosbags`, against the exact world:
//! six 3D points fixed in the mocap world (2 m in front of the camera at the 13th image), projected through the calibrated lens from the
//! camera's exact poses at the image stamps (the ground-truth poses carried between samples
//! by the held twists the bag records), give TRACKS.csv with a blackout of 6 images; the
//! replay's reconstruction during the blackout is compared with the exact projections, and
//! the output bag is read back by `rosbags` (`scripts/read_out_bag.py`) with every message
//! checked against EST.csv.

use nalgebra::{Isometry3, Point3, Quaternion, Translation3, UnitQuaternion};
use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::process::Command;
use vislink_bag::Bag;
use vislink_bag::replay::{BagReplayPaths, replay_bag};
use vislink_core::{se3_exp, twist_between};

fn tum() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../data/tum-fr1-rpy")
}

fn script(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("scripts")
        .join(name)
}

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

fn python(args: &[&std::ffi::OsStr]) -> String {
    let o = Command::new("python3")
        .args(args)
        .output()
        .expect("run python3");
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    String::from_utf8(o.stdout).unwrap()
}

fn groundtruth() -> Vec<(f64, Isometry3<f64>)> {
    let text = std::fs::read_to_string(tum().join("groundtruth.txt")).unwrap();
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

/// The camera's exact pose at `t`: the ground-truth pose before it carried by the held twist.
fn pose_at(gt: &[(f64, Isometry3<f64>)], t: f64) -> Isometry3<f64> {
    let k = gt
        .iter()
        .rposition(|(tk, _)| *tk <= t)
        .expect("after the first pose");
    let k = k.min(gt.len() - 2);
    let xi = twist_between(&gt[k].1, &gt[k + 1].1, gt[k + 1].0 - gt[k].0);
    gt[k].1 * se3_exp(&xi, t - gt[k].0)
}

const SETUP: &str = r#"[robot]
kind = "camera"

[camera]
calibration = "camera.yaml"

[estimator]
scheme = "rk4"
substeps = 10

[bag]
image = "/camera/rgb/image_raw"
camera_info = "/camera/rgb/camera_info"
motion = "/camera/twist"
camera_frame = "camera_rgb_optical_frame"
"#;

#[test]
fn a_bag_replay_bridges_the_blackout_and_its_output_bag_reads_back() {
    if !rosbags() {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let bag_path = d.join("tum");
    python(&[
        script("make_bag.py").as_os_str(),
        tum().as_os_str(),
        bag_path.as_os_str(),
    ]);
    std::fs::copy(tum().join("camera_info.yaml"), d.join("camera.yaml")).unwrap();
    std::fs::write(d.join("setup.toml"), SETUP).unwrap();

    // The image stamps as the bag gives them.
    let bag = Bag::open(&bag_path).unwrap();
    let mut m = bag.messages(&["/camera/rgb/image_raw"]).unwrap();
    let mut stamps = Vec::new();
    while let Some(raw) = m.next_message().unwrap() {
        let img: vislink_bag::msgs::Image<'_> = vislink_bag::msgs::decode(raw.data).unwrap();
        stamps.push(img.header.stamp.seconds());
    }
    drop(m);
    let gt = groundtruth();
    let camera = vislink_camera::CameraInfo::from_file(tum().join("camera_info.yaml"))
        .unwrap()
        .camera::<f64>()
        .unwrap();
    let first = pose_at(&gt, stamps[12]);
    let world: Vec<Point3<f64>> = [
        (-0.4, -0.3),
        (0.0, -0.3),
        (0.4, -0.3),
        (-0.4, 0.3),
        (0.0, 0.3),
        (0.4, 0.3),
    ]
    .iter()
    .map(|&(x, y)| first * Point3::new(x, y, 2.0))
    .collect();
    let exact = |t: f64, i: usize| -> Option<(f64, f64, f64)> {
        let p = pose_at(&gt, t).inverse() * world[i];
        let (u, v) = camera.project(&p).ok()?;
        (u >= 0.0 && v >= 0.0 && u < 640.0 && v < 480.0).then_some((u, v, p.z))
    };
    let (b0, b1) = (stamps[9], stamps[15]);
    let mut tracks = String::from("t,id,u,v,z\n");
    let mut images = 0;
    for &t in &stamps {
        if (b0..b1).contains(&t) {
            continue;
        }
        let before = tracks.len();
        for i in 0..world.len() {
            if let Some((u, v, z)) = exact(t, i) {
                tracks.push_str(&format!("{t},p{i},{u},{v},{z}\n"));
            }
        }
        images += usize::from(tracks.len() > before);
    }
    eprintln!("{images} images see a point");
    std::fs::write(d.join("tracks.csv"), tracks).unwrap();

    let paths = BagReplayPaths {
        setup: &d.join("setup.toml"),
        bag: &bag_path,
        tracks: &d.join("tracks.csv"),
        out: &d.join("est.csv"),
        out_bag: Some((&d.join("out"), true)),
    };
    let s = replay_bag(
        &vislink_registry::Registry::builtin(),
        paths,
        &Default::default(),
    )
    .unwrap();
    assert_eq!(s.annotated_images, stamps.len() as u64);
    assert_eq!(s.stream.images, images as u64);

    // EST.csv against the exact world, at every image stamp.
    let est = std::fs::read_to_string(d.join("est.csv")).unwrap();
    let mut lines = est.lines();
    assert_eq!(lines.next().unwrap(), "t,id,u,v,z,measured,associated");
    let mut at: HashMap<(u64, String), (f64, f64, f64, bool)> = HashMap::new();
    let (mut worst, mut predicted) = (0.0f64, 0);
    for l in lines {
        let f: Vec<&str> = l.split(',').collect();
        let t: f64 = f[0].parse().unwrap();
        let (u, v, z): (f64, f64, f64) = (
            f[2].parse().unwrap(),
            f[3].parse().unwrap(),
            f[4].parse().unwrap(),
        );
        let measured = f[5] == "1";
        let Some(k) = stamps.iter().position(|s| (s - t).abs() < 1e-6) else {
            continue;
        };
        let i: usize = f[1][1..].parse().unwrap();
        if let Some((eu, ev, ez)) = exact(t, i) {
            let e = ((u - eu).powi(2) + (v - ev).powi(2)).sqrt();
            assert!(
                (z - ez).abs() < 1e-3,
                "depth of {} at {t}: {z} vs {ez}",
                f[1]
            );
            if !measured {
                worst = worst.max(e);
                predicted += 1;
            } else {
                assert!(e < 1e-6, "a measured point comes back as measured: {e}");
            }
        }
        at.insert((k as u64, f[1].to_string()), (u, v, z, measured));
    }
    assert!(
        predicted >= 20,
        "{predicted} predicted estimates in the blackout"
    );
    eprintln!("the blackout of 6 images bridged: {predicted} predictions, worst {worst:.2e} px");
    assert!(worst < 0.01, "worst prediction error {worst} px");

    // The output bag, read by rosbags.
    let out = python(&[
        script("read_out_bag.py").as_os_str(),
        d.join("out").as_os_str(),
    ]);
    let mut counts: HashMap<String, usize> = HashMap::new();
    let mut image_index: HashMap<String, usize> = HashMap::new();
    for line in out.lines() {
        let j: serde_json::Value = serde_json::from_str(line).unwrap();
        let topic = j["topic"].as_str().unwrap().to_string();
        let n = counts.entry(topic.clone()).or_default();
        let k = *n;
        *n += 1;
        image_index.insert(topic.clone(), k);
        match topic.as_str() {
            "/camera/rgb/image_raw" => {
                assert_eq!(
                    j["image"],
                    serde_json::json!([480, 640, "mono8", 640, 307200])
                );
            }
            "/vislink/annotations" => check_annotations(&j["message"], k, &stamps, &at, (b0, b1)),
            "/vislink/points" => {
                let sec = j["header"]["stamp"]["sec"].as_f64().unwrap();
                let ns = j["header"]["stamp"]["nanosec"].as_f64().unwrap();
                assert!((sec + ns * 1e-9 - stamps[k]).abs() < 1e-6);
                assert_eq!(j["header"]["frame_id"], "camera_rgb_optical_frame");
                assert_eq!(j["fields"], serde_json::json!(["x", "y", "z"]));
                let points = j["points"].as_array().unwrap();
                let live = at.keys().filter(|(kk, _)| *kk == k as u64).count();
                assert_eq!(points.len(), live);
                for p in points {
                    let p: Vec<f64> = p
                        .as_array()
                        .unwrap()
                        .iter()
                        .map(|v| v.as_f64().unwrap())
                        .collect();
                    // Each point is one of the world's points seen from the exact pose.
                    let c = pose_at(&gt, stamps[k]).inverse();
                    let near = world
                        .iter()
                        .map(|w| (c * w - Point3::new(p[0], p[1], p[2])).norm())
                        .fold(f64::INFINITY, f64::min);
                    assert!(near < 1e-4, "a cloud point {near} m from the world's");
                }
            }
            other => panic!("unexpected topic {other}"),
        }
    }
    for t in [
        "/camera/rgb/image_raw",
        "/vislink/annotations",
        "/vislink/points",
    ] {
        assert_eq!(counts.get(t), Some(&stamps.len()), "{t}");
    }
}

/// One ImageAnnotations message against the estimates at its image.
fn check_annotations(
    m: &serde_json::Value,
    k: usize,
    stamps: &[f64],
    at: &HashMap<(u64, String), (f64, f64, f64, bool)>,
    (b0, b1): (f64, f64),
) {
    let groups = m["points"].as_array().unwrap();
    assert_eq!(groups.len(), 3);
    let t = stamps[k];
    let texts = m["texts"].as_array().unwrap();
    let mut seen = 0;
    for (g, group) in groups.iter().enumerate() {
        let ts = &group["timestamp"];
        let stamp = ts["sec"].as_f64().unwrap() + ts["nanosec"].as_f64().unwrap() * 1e-9;
        assert!((stamp - t).abs() < 1e-6);
        assert_eq!(group["type"], 1);
        for p in group["points"].as_array().unwrap() {
            let (x, y) = (p["x"].as_f64().unwrap(), p["y"].as_f64().unwrap());
            // The point is one of the estimates at this image, drawn at (u + 1/2, v + 1/2).
            let found = at.iter().find(|((kk, _), (u, v, _, _))| {
                *kk == k as u64 && (u + 0.5 - x).abs() < 1e-9 && (v + 0.5 - y).abs() < 1e-9
            });
            let ((_, _id), (_, _, _, measured)) = found.expect("an annotation at an estimate");
            let in_blackout = (b0..b1).contains(&t);
            match g {
                0 => assert!(*measured && !in_blackout, "tracked at {t}"),
                1 => assert!(!*measured, "predicted at {t}"),
                _ => panic!("nothing is re-acquired here"),
            }
            seen += 1;
        }
    }
    let live = at.keys().filter(|(kk, _)| *kk == k as u64).count();
    assert_eq!(seen, live, "every estimate drawn at image {k}");
    let mut labels: Vec<&str> = texts.iter().map(|t| t["text"].as_str().unwrap()).collect();
    let mut ids: Vec<&str> = at
        .keys()
        .filter(|(kk, _)| *kk == k as u64)
        .map(|(_, id)| id.as_str())
        .collect();
    labels.sort_unstable();
    ids.sort_unstable();
    assert_eq!(labels, ids, "a label per estimate at image {k}");
    // No filter: no 1-sigma circles.
    assert!(m["circles"].as_array().unwrap().is_empty());
}
