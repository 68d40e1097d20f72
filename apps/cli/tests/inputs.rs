//! `vislink inputs --poses`: the written twists, integrated by the camera robot's exact
//! motion, give the poses back; bad files fail at their line.

use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use vislink_core::Kinematics;
use vislink_robots::FreeCamera;

/// A trajectory of `T_wc(t)` with uneven time steps, rotating up to 2.5 rad in one step.
fn trajectory() -> Vec<(f64, Isometry3<f64>)> {
    let mut t = 1.3e9;
    let mut out = Vec::new();
    for k in 0..200 {
        let s = f64::from(k) * 0.02;
        let translation = Translation3::new(0.3 * s.sin(), 0.2 * (1.3 * s).cos(), 0.1 * s);
        let mut axis = Vector3::new(0.5 * (0.7 * s).sin(), 0.3 * s, -0.4 * s.cos());
        if k >= 150 {
            // Fast turns: 2.5 rad between the poses of one step.
            axis += Vector3::new(0.0, 0.0, 2.5 * f64::from(k - 149));
        }
        let rotation = UnitQuaternion::from_scaled_axis(axis);
        out.push((t, Isometry3::from_parts(translation, rotation)));
        t += if k % 7 == 3 { 0.033 } else { 0.01 };
    }
    out
}

/// The poses as a TUM file: `t tx ty tz qx qy qz qw`, every other quaternion negated and
/// scaled (the same rotation), with comments and blank lines.
fn tum(poses: &[(f64, Isometry3<f64>)]) -> String {
    let mut text = String::from("# ground truth trajectory\n# timestamp tx ty tz qx qy qz qw\n");
    for (k, (t, pose)) in poses.iter().enumerate() {
        let p = pose.translation.vector;
        let q = pose.rotation.quaternion();
        let s = if k % 2 == 0 { 1.0 } else { -2.0 };
        text += &format!(
            "{t} {} {} {} {} {} {} {}\n",
            p.x,
            p.y,
            p.z,
            s * q.i,
            s * q.j,
            s * q.k,
            s * q.w
        );
        if k == 10 {
            text += "\n";
        }
    }
    text
}

fn run(args: &[&std::ffi::OsStr]) -> Result<String, String> {
    let mut out = Vec::new();
    vislink_cli::run(args.iter().copied(), &mut out)
        .map(|()| String::from_utf8_lossy(&out).into_owned())
        .map_err(|e| e.to_string())
}

#[test]
fn the_written_twists_integrate_back_to_the_poses() {
    let dir = tempfile::tempdir().unwrap();
    let (poses_path, inputs_path) = (dir.path().join("poses.txt"), dir.path().join("in.csv"));
    let poses = trajectory();
    std::fs::write(&poses_path, tum(&poses)).unwrap();
    let summary = run(&[
        "inputs".as_ref(),
        "--poses".as_ref(),
        poses_path.as_os_str(),
        "--out".as_ref(),
        inputs_path.as_os_str(),
    ])
    .unwrap();
    assert!(summary.starts_with("200 poses"), "{summary}");
    let text = std::fs::read_to_string(&inputs_path).unwrap();
    let mut lines = text.lines();
    assert_eq!(lines.next(), Some("t,vx,vy,vz,wx,wy,wz"));
    let rows: Vec<Vec<f64>> = lines
        .map(|l| l.split(',').map(|c| c.parse().unwrap()).collect())
        .collect();
    assert_eq!(rows.len(), poses.len());
    // The camera robot's exact motion, from the first pose, under each row's held twist.
    let mut q = FreeCamera::configuration(&poses[0].1).to_vec();
    let (mut worst_t, mut worst_r) = (0.0f64, 0.0f64);
    for k in 0..poses.len() - 1 {
        assert_eq!(rows[k][0], poses[k].0);
        let mut next = vec![0.0; 7];
        FreeCamera
            .advance(&q, &rows[k][1..], poses[k + 1].0 - poses[k].0, &mut next)
            .unwrap();
        q = next;
        let reached = FreeCamera.camera_pose(&q).unwrap();
        let truth = poses[k + 1].1;
        worst_t = worst_t.max((reached.translation.vector - truth.translation.vector).norm());
        worst_r = worst_r.max(reached.rotation.angle_to(&truth.rotation));
    }
    println!("worst over 199 steps: {worst_t:e} m, {worst_r:e} rad");
    assert!(
        worst_t < 1e-9 && worst_r < 1e-9,
        "{worst_t:e} m, {worst_r:e} rad"
    );
    // The twist of a step is its displacement over its time: a fast step is fast.
    let fast = &rows[160];
    let w = Vector3::new(fast[4], fast[5], fast[6]).norm();
    assert!(w > 50.0, "{w} rad/s");
}

#[test]
fn bad_poses_fail_at_their_line_and_write_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let (poses_path, inputs_path) = (dir.path().join("poses.txt"), dir.path().join("in.csv"));
    std::fs::write(&inputs_path, "old\n").unwrap();
    let good = "1 0 0 0 0 0 0 1\n2 0.1 0 0 0 0 0 1\n";
    for (text, at) in [
        (format!("{good}3 0 0 0 0 0 0\n"), "poses.txt:3: 7 values"),
        (
            format!("{good}3 0 0 nan 0 0 0 1\n"),
            "poses.txt:3:7: nan is not finite",
        ),
        (
            format!("{good}1.5 0 0 0 0 0 0 1\n"),
            "poses.txt:3:1: t = 1.5 s does not increase",
        ),
        (
            format!("{good}3 0 0 0 0 0 0 0\n"),
            "poses.txt:3:9: the quaternion",
        ),
        (
            format!("{good}3 0 0 0 0 0 0 1 0\n"),
            "poses.txt:3:17: more than 8",
        ),
        (format!("{good}3 1e300 0 0 0 0 0 1\n"), "poses.txt:3"),
    ] {
        std::fs::write(&poses_path, &text).unwrap();
        let result = run(&[
            "inputs".as_ref(),
            "--poses".as_ref(),
            poses_path.as_os_str(),
            "--out".as_ref(),
            inputs_path.as_os_str(),
        ]);
        if at == "poses.txt:3" {
            // A huge translation is a pose like any other: its twist is finite.
            let out = result.unwrap();
            assert!(out.starts_with("3 poses"), "{out}");
            std::fs::write(&inputs_path, "old\n").unwrap();
            continue;
        }
        let e = result.unwrap_err();
        assert!(e.contains(at), "{text}: {e}");
        assert_eq!(std::fs::read_to_string(&inputs_path).unwrap(), "old\n");
    }
    // The output may not be the poses.
    std::fs::write(&poses_path, good).unwrap();
    let e = run(&[
        "inputs".as_ref(),
        "--poses".as_ref(),
        poses_path.as_os_str(),
        "--out".as_ref(),
        poses_path.as_os_str(),
    ])
    .unwrap_err();
    assert!(e.contains("over the poses"), "{e}");
    assert_eq!(std::fs::read_to_string(&poses_path).unwrap(), good);
}
