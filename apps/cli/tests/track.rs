//! `vislink track` on the committed recording (TUM RGB-D fr1/rpy, 40 frames): a blackout
//! dropped, the overlays written, TRACKS.csv's columns and sources, `vislink replay`
//! reading it as it is, and clear errors for bad arguments and paths.

use std::collections::HashMap;
use std::ffi::OsStr;
use std::path::{Path, PathBuf};

/// Runs the command line in the process with `args`; the error's message on failure.
fn run(args: &[&OsStr]) -> Result<String, String> {
    let mut out = Vec::new();
    vislink_cli::run(args.iter().copied(), &mut out)
        .map(|()| String::from_utf8_lossy(&out).into_owned())
        .map_err(|e| e.to_string())
}

fn recording() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../../data/tum-fr1-rpy")
        .canonicalize()
        .unwrap()
}

/// A folder with the minimal setup of the recording's camera.
fn setup_dir() -> tempfile::TempDir {
    let dir = tempfile::tempdir().unwrap();
    let setup = format!(
        "[robot]\nkind = \"camera\"\n[camera]\ncalibration = {:?}\n[estimator]\nscheme = \"exact\"\n",
        recording().join("camera_info.yaml").display().to_string()
    );
    std::fs::write(dir.path().join("setup.toml"), setup).unwrap();
    dir
}

fn os(p: &Path) -> &OsStr {
    p.as_os_str()
}

/// TRACKS.csv's header and rows, each row's fields.
fn read_tracks(path: &Path) -> (String, Vec<Vec<String>>) {
    let text = std::fs::read_to_string(path).unwrap();
    let mut lines = text.lines();
    let header = lines.next().unwrap().to_string();
    let rows = lines
        .map(|l| l.split(',').map(str::to_string).collect())
        .collect();
    (header, rows)
}

#[test]
fn track_drops_a_blackout_writes_overlays_and_feeds_replay() {
    let dir = setup_dir();
    let (setup, out, overlay) = (
        dir.path().join("setup.toml"),
        dir.path().join("tracks.csv"),
        dir.path().join("overlay"),
    );
    let data = recording();
    let args: Vec<&OsStr> = vec![
        "track".as_ref(),
        "--setup".as_ref(),
        os(&setup),
        "--tum".as_ref(),
        os(&data),
        "--out".as_ref(),
        os(&out),
        "--drop".as_ref(),
        "+0.4:+0.9".as_ref(),
        "--overlay".as_ref(),
        os(&overlay),
    ];
    let summary = run(&args).unwrap();
    assert!(summary.contains("tracked 40 frames"), "{summary}");
    let (header, rows) = read_tracks(&out);
    assert_eq!(header, "t,id,u,v,z,source");
    let mut by_source: HashMap<&str, usize> = HashMap::new();
    let t0: f64 = rows[0][0].parse().unwrap();
    for r in &rows {
        assert_eq!(r.len(), 6, "{r:?}");
        let t: f64 = r[0].parse().unwrap();
        let (u, v, z): (f64, f64, f64) = (
            r[2].parse().unwrap(),
            r[3].parse().unwrap(),
            r[4].parse().unwrap(),
        );
        assert!(u.is_finite() && v.is_finite() && z > 0.0, "{r:?}");
        let dropped = (0.4..0.9).contains(&(t - t0));
        // In the blackout every row is a reconstruction; outside, none is re-acquired
        // before the blackout.
        if dropped {
            assert_eq!(r[5], "predicted", "{r:?}");
        }
        if t - t0 < 0.4 {
            assert_ne!(r[5], "reacquired", "{r:?}");
        }
        *by_source
            .entry(match r[5].as_str() {
                "tracked" => "tracked",
                "predicted" => "predicted",
                "reacquired" => "reacquired",
                other => panic!("unknown source {other}"),
            })
            .or_default() += 1;
    }
    for s in ["tracked", "predicted", "reacquired"] {
        assert!(by_source.get(s).copied().unwrap_or(0) > 0, "{by_source:?}");
    }
    // The overlays: one image per frame and the blackout's contact sheet.
    let names: Vec<String> = std::fs::read_dir(&overlay)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    assert!(
        names.iter().any(|n| n.starts_with("blackout-")),
        "{names:?}"
    );
    assert!(names.iter().filter(|n| n.ends_with(".png")).count() > 40);

    // `vislink replay` reads TRACKS.csv as it is, with the recording's inputs.
    let inputs = dir.path().join("inputs.csv");
    let source = vislink_vision::TumSource::open(&data).unwrap();
    let mut text = String::from("t,vx,vy,vz,wx,wy,wz\n");
    for s in vislink_vision::FrameSource::inputs(&source) {
        let w = s.twist;
        text += &format!(
            "{},{},{},{},{},{},{}\n",
            s.t, w[0], w[1], w[2], w[3], w[4], w[5]
        );
    }
    std::fs::write(&inputs, text).unwrap();
    let est = dir.path().join("est.csv");
    let replay: Vec<&OsStr> = vec![
        "replay".as_ref(),
        "--setup".as_ref(),
        os(&setup),
        "--inputs".as_ref(),
        os(&inputs),
        "--tracks".as_ref(),
        os(&out),
        "--out".as_ref(),
        os(&est),
    ];
    let said = run(&replay).unwrap();
    assert!(said.contains("tracks born"), "{said}");
    assert!(std::fs::metadata(&est).unwrap().len() > 100);
}

/// Runs `vislink track` with the setup and `extra`; the error's message.
fn track_error(dir: &Path, extra: &[&OsStr]) -> String {
    let setup = dir.join("setup.toml");
    let out = dir.join("tracks.csv");
    let mut args: Vec<&OsStr> = vec![
        "track".as_ref(),
        "--setup".as_ref(),
        os(&setup),
        "--out".as_ref(),
        os(&out),
    ];
    args.extend_from_slice(extra);
    let e = run(&args).expect_err("the command must refuse");
    assert!(!out.exists(), "no TRACKS.csv on an error");
    e
}

#[test]
fn bad_arguments_and_paths_give_clear_errors() {
    let dir = setup_dir();
    let data = recording();
    let e = track_error(
        dir.path(),
        &[
            "--tum".as_ref(),
            os(&data),
            "--drop".as_ref(),
            "1:".as_ref(),
        ],
    );
    assert!(
        e.contains("--drop") && e.contains("not a finite number"),
        "{e}"
    );
    let e = track_error(
        dir.path(),
        &[
            "--tum".as_ref(),
            os(&data),
            "--drop".as_ref(),
            "+1:2".as_ref(),
        ],
    );
    assert!(e.contains("both ends relative"), "{e}");
    let e = track_error(
        dir.path(),
        &[
            "--tum".as_ref(),
            os(&data),
            "--drop".as_ref(),
            "2:1".as_ref(),
        ],
    );
    assert!(e.contains("the end must be after the start"), "{e}");
    // Neither a TUM folder nor an image folder.
    let e = track_error(dir.path(), &[]);
    assert!(e.contains("--tum") || e.contains("--images"), "{e}");
    // An image folder without its timestamps.
    let e = track_error(dir.path(), &["--images".as_ref(), os(&data)]);
    assert!(e.contains("--timestamps"), "{e}");
    // A folder that is not there.
    let missing = dir.path().join("no-such-recording");
    let e = track_error(dir.path(), &["--tum".as_ref(), os(&missing)]);
    assert!(e.contains("no-such-recording"), "{e}");
    // A TUM folder without its lists.
    let empty = dir.path().join("empty");
    std::fs::create_dir(&empty).unwrap();
    let e = track_error(dir.path(), &["--tum".as_ref(), os(&empty)]);
    assert!(e.contains("empty"), "{e}");
    // A timestamps file with a bad number, cited at its line and column.
    let (ts, inputs) = (dir.path().join("t.csv"), dir.path().join("inputs.csv"));
    std::fs::write(&ts, "t,image\n0.0,gray/a.png\nx,gray/b.png\n").unwrap();
    std::fs::write(&inputs, "t,vx,vy,vz,wx,wy,wz\n0,0,0,0,0,0,0\n").unwrap();
    let e = track_error(
        dir.path(),
        &[
            "--images".as_ref(),
            os(&data),
            "--timestamps".as_ref(),
            os(&ts),
            "--inputs".as_ref(),
            os(&inputs),
        ],
    );
    assert!(e.contains("t.csv") && e.contains(":3:"), "{e}");
    // An image the timestamps name but the folder does not have.
    std::fs::write(&ts, "t,image\n0.0,gray/none.png\n").unwrap();
    let e = track_error(
        dir.path(),
        &[
            "--images".as_ref(),
            os(&data),
            "--timestamps".as_ref(),
            os(&ts),
            "--inputs".as_ref(),
            os(&inputs),
        ],
    );
    assert!(e.contains("none.png"), "{e}");
    // A setup that is not there.
    std::fs::remove_file(dir.path().join("setup.toml")).unwrap();
    let e = track_error(dir.path(), &["--tum".as_ref(), os(&data)]);
    assert!(e.contains("setup.toml"), "{e}");
}
