//! `vislink track --bag` against `vislink track --tum`: the committed TUM excerpt written as a
//! ROS 2 bag by the Python `rosbags` package (`engines/bag/scripts/make_bag.py`: mono8
//! images, the depth, the calibration, the motion-capture poses on `/tf`, a TwistStamped
//! twist) gives the same TRACKS.csv as the same data given as a TUM directory, byte for
//! byte, with a blackout dropped: with the depth as 32FC1 metres beside the excerpt itself,
//! and as 16UC1 millimetres beside a copy of the excerpt whose depths are rounded to whole
//! millimetres. Skipped, saying so, where `python3` or `rosbags` is missing.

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

/// The TUM directory `tum` as a bag in `out`, written by make_bag.py with `args`.
fn make_bag(tum: &Path, out: &Path, args: &[&str]) {
    let o = Command::new("python3")
        .arg(repo().join("engines/bag/scripts/make_bag.py"))
        .arg(tum)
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

/// The setup of both runs: the excerpt's calibration and the bag's topics with the motion
/// from the `/tf` poses; `tracker` is the `[tracker]` table's body.
fn setup(tracker: &str) -> String {
    format!(
        r#"[robot]
kind = "camera"
[camera]
calibration = "camera_info.yaml"
[estimator]
scheme = "exact"
[tracker]
{tracker}
[bag]
image = "/camera/rgb/image_raw"
depth = "/camera/depth_registered/image_raw"
camera_info = "/camera/rgb/camera_info"
motion = "/tf"
fixed_frame = "world"
camera_frame = "camera_rgb_optical_frame"
"#
    )
}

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

/// A directory `d` with `setup` (its calibration beside it).
fn workspace(d: &Path, setup: &str) {
    std::fs::write(d.join("setup.toml"), setup).unwrap();
    std::fs::copy(
        repo().join("data/tum-fr1-rpy/camera_info.yaml"),
        d.join("camera_info.yaml"),
    )
    .unwrap();
}

/// Tracks the TUM directory `tum_dir` and the bag `bag` with the setup in `d`; asserts that
/// both give the same summary and the same TRACKS.csv, byte for byte, and that it has
/// something to compare (tracks through the blackout and back).
fn same_tracks(d: &Path, tum_dir: &Path, bag: &Path) {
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
}

#[test]
fn a_bag_tracks_as_its_tum_directory_bit_for_bit() {
    if !rosbags() {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    // Both in the TUM unit: 32FC1 metres hold every 1/5000 m exactly enough to round back.
    workspace(d, &setup("depth_scale = 5000.0"));
    let bag = d.join("tum-bag");
    make_bag(
        &repo().join("data/tum-fr1-rpy"),
        &bag,
        &["--depth", "32FC1", "--tf", "direct"],
    );
    same_tracks(d, &repo().join("data/tum-fr1-rpy"), &bag);

    // A setup without [bag] names what is missing.
    let without = setup("depth_scale = 5000.0");
    workspace(d, without.split("[bag]").next().unwrap());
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

/// A copy of the excerpt in `out` whose depth PNGs hold whole millimetres: each value `v`
/// (1/5000 m) becomes `5 · round(v / 5)` (never a tie: `v / 5` has a fraction of a fifth).
/// Returns the number of values changed.
fn tum_in_whole_mm(out: &Path) -> usize {
    let src = repo().join("data/tum-fr1-rpy");
    let mut changed = 0;
    for sub in ["", "gray", "depth"] {
        std::fs::create_dir_all(out.join(sub)).unwrap();
        for entry in std::fs::read_dir(src.join(sub)).unwrap() {
            let path = entry.unwrap().path();
            if path.is_dir() {
                continue;
            }
            let to = out.join(sub).join(path.file_name().unwrap());
            if sub != "depth" {
                std::fs::copy(&path, &to).unwrap();
                continue;
            }
            let mut depth = image::open(&path).unwrap().into_luma16();
            for p in depth.pixels_mut() {
                let mm = (f64::from(p.0[0]) / 5.0).round() as u16;
                changed += usize::from(5 * mm != p.0[0]);
                p.0[0] = 5 * mm;
            }
            depth.save(&to).unwrap();
        }
    }
    changed
}

/// The Done-when case: depth as `16UC1` millimetres. The bag is written from a TUM
/// directory whose depths are whole millimetres, so that both hold the same data; the TUM
/// run reads `5k` units of 1/5000 m as `5k / 5000`, the bag run `k` mm as `k / 1000` (each
/// run's default unit), the same correctly rounded `f64`.
#[test]
fn a_16uc1_bag_tracks_as_its_tum_directory_bit_for_bit() {
    if !rosbags() {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    workspace(d, &setup(""));
    let tum = d.join("tum-mm");
    let changed = tum_in_whole_mm(&tum);
    assert!(changed > 1_000_000, "{changed} depths rounded to whole mm");
    let bag = d.join("mm-bag");
    make_bag(&tum, &bag, &["--depth", "16UC1", "--tf", "direct"]);
    same_tracks(d, &tum, &bag);
}
