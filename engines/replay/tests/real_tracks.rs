//! Real tracker output replayed raw: OpenCV KLT tracks on TUM RGB-D fr1/rpy (the fixture
//! `tests/data/tum-fr1-rpy-klt`, made by `python/examples/klt_tracks.py`), births without a
//! depth where the depth image has holes, tracks the tracker drops. Every plain scheme and
//! the filter run to the end; the summary's counts are checked against counts made from the
//! file itself; with `--strict` the first birth without a depth is an error at its line.

use std::collections::{HashMap, HashSet};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};
use vislink_replay::{ReplayOverrides, StreamOptions, StreamSummary, replay_stream_files_with};

fn fixture(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/data/tum-fr1-rpy-klt")
        .join(name)
}

/// TRACKS.csv's rows: (line, t, id, has a depth).
fn rows(text: &str) -> Vec<(u64, f64, String, bool)> {
    text.lines()
        .skip(1)
        .enumerate()
        .map(|(k, line)| {
            let cells: Vec<&str> = line.split(',').collect();
            let t = cells[0].parse().unwrap();
            (k as u64 + 2, t, cells[1].to_string(), !cells[4].is_empty())
        })
        .collect()
}

/// What the file alone says a plain scheme must do when no track it lists ends: each label
/// is born at its first row with a depth, its rows before that wait.
fn expected(rows: &[(u64, f64, String, bool)]) -> (u64, u64, Option<u64>) {
    let mut born = HashSet::new();
    let (mut waits, mut first) = (0, None);
    for (line, _, id, depth) in rows {
        if born.contains(id) {
            continue;
        }
        if *depth {
            born.insert(id.clone());
        } else {
            waits += 1;
            first.get_or_insert(*line);
        }
    }
    (born.len() as u64, waits, first)
}

/// A scratch directory of its own.
fn scratch(what: &str) -> PathBuf {
    static NEXT: AtomicUsize = AtomicUsize::new(0);
    let k = NEXT.fetch_add(1, Ordering::Relaxed);
    let dir = std::env::temp_dir().join(format!("vislink-{what}-{}-{k}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

fn replay(scheme: &str, tracks: &Path, strict: bool) -> Result<StreamSummary, String> {
    replay_with(&fixture("setup.toml"), scheme, tracks, strict).map(|(s, _)| s)
}

/// The replay of `tracks` with `setup` and `scheme`: its summary and EST.csv.
fn replay_with(
    setup: &Path,
    scheme: &str,
    tracks: &Path,
    strict: bool,
) -> Result<(StreamSummary, String), String> {
    let dir = scratch("real-tracks");
    let overrides = ReplayOverrides {
        scheme: Some(scheme.into()),
        ..ReplayOverrides::default()
    };
    let result = replay_stream_files_with(
        &vislink_registry::Registry::builtin(),
        setup,
        &fixture("INPUTS.csv"),
        tracks,
        (&dir.join("est.csv"), None),
        &overrides,
        StreamOptions { strict },
    )
    .map_err(|e| e.to_string())
    .map(|s| (s, std::fs::read_to_string(dir.join("est.csv")).unwrap()));
    let _ = std::fs::remove_dir_all(&dir);
    result
}

#[test]
fn real_klt_tracks_replay_with_a_rolling_shutter() {
    // The fixture's setup with the Kinect's rows read over 25 ms and a 2 ms clock offset.
    let dir = scratch("rolling-shutter");
    let calibration = fixture("camera_info.yaml");
    let text = std::fs::read_to_string(fixture("setup.toml")).unwrap();
    let timed = format!(
        "calibration = {:?}\nreadout = 0.025\ntime_offset = 0.002",
        calibration.to_str().unwrap()
    );
    let text = text.replace("calibration = \"camera_info.yaml\"", &timed);
    assert!(text.contains("readout"), "{text}");
    let setup = dir.join("setup.toml");
    std::fs::write(&setup, text).unwrap();
    let tracks = fixture("TRACKS.csv");
    for scheme in ["rk4", "exact", "ekf"] {
        let (plain, est) = replay_with(&fixture("setup.toml"), scheme, &tracks, false).unwrap();
        let (timed, timed_est) = replay_with(&setup, scheme, &tracks, false).unwrap();
        println!("{scheme}, readout 25 ms: {timed:?}");
        // The same observations, born and waiting alike; fused at other instants.
        assert_eq!(timed.observations, plain.observations, "{scheme}");
        assert_eq!(timed.after_end, 0, "{scheme}");
        if scheme != "ekf" {
            assert_eq!(
                (timed.births, timed.waiting, timed.first_waiting_line),
                (plain.births, plain.waiting, plain.first_waiting_line),
                "{scheme}"
            );
        }
        assert_ne!(est, timed_est, "{scheme}");
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn every_plain_scheme_replays_real_klt_tracks_to_the_end() {
    let text = std::fs::read_to_string(fixture("TRACKS.csv")).unwrap();
    let rows = rows(&text);
    let (births, waits, first_wait) = expected(&rows);
    assert!(waits > 100 && births > 100, "{waits} {births}");
    for scheme in ["euler", "rk4", "abm4", "bdf4", "held-twist", "exact"] {
        let s = replay(scheme, &fixture("TRACKS.csv"), false).unwrap();
        println!(
            "{scheme}: {} born, {} waiting, {} born again, {} retired, {} died, at most {} live",
            s.births, s.waiting, s.reborn, s.retired, s.deaths, s.max_live
        );
        // KLT never gives a lost label back, and a track an image lists is kept: no label
        // is born again, every label born once at its first depth.
        assert_eq!((s.births, s.reborn), (births, 0), "{scheme}: {s:?}");
        assert_eq!(
            (s.waiting, s.first_waiting_line),
            (waits, first_wait),
            "{scheme}"
        );
        assert_eq!(s.observations, rows.len() as u64);
        // The tracks KLT drops are retired (or die out of the image) soon after: the live
        // tracks stay near the tracker's 60 per image.
        assert!(
            s.retired > 0 && s.retired + s.deaths > 100,
            "{scheme}: {s:?}"
        );
        assert!(s.retired + s.deaths <= births, "{scheme}: {s:?}");
        assert!(s.max_live < 90, "{scheme}: {}", s.max_live);
        assert_eq!(s.after_end, 0);
    }
    let e = replay("rk4", &fixture("TRACKS.csv"), true).unwrap_err();
    let at = format!("TRACKS.csv: line {}:", first_wait.unwrap());
    assert!(e.contains(&at) && e.contains("without a depth"), "{e}");
}

#[test]
fn the_filter_replays_real_klt_tracks_to_the_end() {
    let text = std::fs::read_to_string(fixture("TRACKS.csv")).unwrap();
    let rows = rows(&text);
    let labels: HashMap<&str, ()> = rows.iter().map(|r| (r.2.as_str(), ())).collect();
    // With the filter a birth without a depth starts at the birth depth: every label born
    // at its first row, nothing waits.
    let s = replay("ekf", &fixture("TRACKS.csv"), false).unwrap();
    println!("ekf: {s:?}");
    assert_eq!(s.waiting, 0, "{s:?}");
    // The observations the fault test flags are not fused: a track KLT still lists can
    // drift out of the image and end, and is born again when seen next.
    assert!(s.reborn > 0 && s.flagged > 0, "{s:?}");
    assert_eq!(s.births, labels.len() as u64 + s.reborn, "{s:?}");
    assert!(s.retired + s.deaths > 100, "{s:?}");
    let e = replay("ekf", &fixture("TRACKS.csv"), true).unwrap_err();
    let at = format!("TRACKS.csv: line {}:", s.first_reborn_line.unwrap());
    assert!(e.contains(&at) && e.contains("ended earlier"), "{e}");
}

/// TRACKS.csv without the images of `from <= t < to` (a blackout), written in a scratch
/// directory; the summary of its rk4 replay, plain and strict.
fn blackout(from: f64, to: f64) -> (StreamSummary, String) {
    let text = std::fs::read_to_string(fixture("TRACKS.csv")).unwrap();
    let mut kept = String::new();
    for (k, line) in text.lines().enumerate() {
        let t: f64 = line.split(',').next().unwrap().parse().unwrap_or(0.0);
        if k == 0 || !(from..to).contains(&t) {
            kept.push_str(line);
            kept.push('\n');
        }
    }
    let dir = scratch("blackout");
    let path = dir.join("TRACKS.csv");
    std::fs::write(&path, &kept).unwrap();
    let s = replay("rk4", &path, false).unwrap();
    let strict = replay("rk4", &path, true).unwrap_err();
    let _ = std::fs::remove_dir_all(&dir);
    (s, strict)
}

#[test]
fn blackouts_in_real_tracks_run_to_the_end() {
    // The images of 0.4 to 0.8 s lost: no track is missed meanwhile, the predictions carry
    // them through; the run goes to the end and its first wait is still the first error.
    let (s, strict) = blackout(0.4, 0.8);
    assert_eq!(
        (s.images, s.after_end, s.t_last),
        (28, 0, 1.314352),
        "{s:?}"
    );
    let at = format!("TRACKS.csv: line {}:", s.first_waiting_line.unwrap());
    assert!(
        strict.contains(&at) && strict.contains("without a depth"),
        "{strict}"
    );
}
