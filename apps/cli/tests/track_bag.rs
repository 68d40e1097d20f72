//! `vislink track --bag` against `vislink track --tum`: the committed TUM excerpt written as a
//! ROS 2 bag by the Python `rosbags` package (`engines/bag/scripts/make_bag.py`: mono8
//! images, 32FC1 depth in metres, the calibration, the motion-capture poses on `/tf`, a
//! TwistStamped twist) gives the same TRACKS.csv as the TUM directory, byte for byte, with a
//! blackout dropped. Skipped, saying so, where `python3` or `rosbags` is missing.

use std::ffi::OsStr;
use std::path::{Path, PathBuf};
use std::process::Command;

fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

/// Whether `python3` imports `rosbags`; prints why the test is skipped when not.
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

/// The excerpt as a bag in `out`, written by make_bag.py with `args`.
fn make_bag(out: &Path, args: &[&str]) {
    let o = Command::new("python3")
        .arg(repo().join("engines/bag/scripts/make_bag.py"))
        .arg(repo().join("data/tum-fr1-rpy"))
        .arg(out)
        .args(args)
        .output()
        .expect("run python3");
    assert!(
        o.status.success(),
        "make_bag.py failed:\n{}",
        String::from_utf8_lossy(&o.stderr)
    );
}

/// The setup of both runs: the excerpt's calibration, the TUM depth unit, and the bag's
/// topics with the motion from the `/tf` poses.
const SETUP: &str = r#"[robot]
kind = "camera"
[camera]
calibration = "camera_info.yaml"
[estimator]
scheme = "exact"
[tracker]
depth_scale = 5000.0
[bag]
image = "/camera/rgb/image_raw"
depth = "/camera/depth_registered/image_raw"
camera_info = "/camera/rgb/camera_info"
motion = "/tf"
fixed_frame = "world"
camera_frame = "camera_rgb_optical_frame"
"#;

/// `vislink track` with the source arguments `source`, a blackout of 0.2 s dropped; the
/// summary printed.
fn track(dir: &Path, source: &[&OsStr], out: &Path) -> String {
    let setup = dir.join("setup.toml");
    let os = |s: &'static str| OsStr::new(s);
    let mut args: Vec<&OsStr> = vec![os("track"), os("--setup"), setup.as_os_str()];
    args.extend_from_slice(source);
    args.extend([os("--drop"), os("+0.5:+0.7"), os("--out"), out.as_os_str()]);
    let mut printed = Vec::new();
    vislink_cli::run(args, &mut printed).unwrap_or_else(|e| panic!("{e}"));
    String::from_utf8(printed).unwrap()
}

#[test]
fn a_bag_tracks_as_its_tum_directory_bit_for_bit() {
    if !rosbags() {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    std::fs::write(d.join("setup.toml"), SETUP).unwrap();
    std::fs::copy(
        repo().join("data/tum-fr1-rpy/camera_info.yaml"),
        d.join("camera_info.yaml"),
    )
    .unwrap();
    let bag = d.join("tum-bag");
    make_bag(&bag, &["--depth", "32FC1", "--tf", "direct"]);

    let tum_dir = repo().join("data/tum-fr1-rpy");
    let from_tum = track(
        d,
        &[OsStr::new("--tum"), tum_dir.as_os_str()],
        &d.join("tum.csv"),
    );
    let from_bag = track(
        d,
        &[OsStr::new("--bag"), bag.as_os_str()],
        &d.join("bag.csv"),
    );
    println!("TUM directory:\n{from_tum}bag:\n{from_bag}");
    let a = std::fs::read(d.join("tum.csv")).unwrap();
    let b = std::fs::read(d.join("bag.csv")).unwrap();
    let text = String::from_utf8_lossy(&a);
    // Something to compare: tracks through the blackout and back.
    let count = |source: &str| text.lines().filter(|l| l.ends_with(source)).count();
    assert!(text.lines().count() > 2000, "{} rows", text.lines().count());
    assert!(
        count(",predicted") > 100 && count(",reacquired") > 20,
        "{} predicted, {} re-acquired",
        count(",predicted"),
        count(",reacquired")
    );
    assert!(
        from_bag.contains("dropped 6"),
        "six frames dropped: {from_bag}"
    );
    assert_eq!(
        from_tum.replace("tum.csv", "OUT"),
        from_bag.replace("bag.csv", "OUT")
    );
    assert!(
        a == b,
        "TRACKS.csv differs between the TUM directory and the bag"
    );

    // A setup without [bag] names what is missing.
    std::fs::write(d.join("setup.toml"), SETUP.split("[bag]").next().unwrap()).unwrap();
    let setup = d.join("setup.toml");
    let out = d.join("none.csv");
    let e = vislink_cli::run(
        [
            OsStr::new("track"),
            OsStr::new("--setup"),
            setup.as_os_str(),
            OsStr::new("--bag"),
            bag.as_os_str(),
            OsStr::new("--out"),
            out.as_os_str(),
        ],
        &mut Vec::new(),
    )
    .unwrap_err()
    .to_string();
    assert!(e.contains("[bag]") && e.contains("setup.toml"), "{e}");
    assert!(!out.exists(), "nothing written");
}
