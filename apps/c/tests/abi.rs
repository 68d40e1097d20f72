//! The C ABI called as C calls it: the replay's file equals the command line's byte for
//! byte, the live estimator driven row by row over the bundled log gives the replay's
//! numbers, and bad arguments come back as error codes with a message.

// Calling the C ABI from Rust takes `unsafe`, as it does from C.
#![allow(unsafe_code)]

use std::ffi::{CString, c_char};
use std::path::{Path, PathBuf};
use vislink_c::*;

fn example(file: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../../scenarios/replay-example")
        .join(file)
}

fn c_path(path: &Path) -> CString {
    CString::new(path.to_str().unwrap()).unwrap()
}

fn last_error() -> String {
    let mut buffer = vec![0 as c_char; 4096];
    // SAFETY: the buffer holds 4096 bytes.
    let n = unsafe { vislink_last_error_message(buffer.as_mut_ptr(), buffer.len()) };
    let bytes: Vec<u8> = buffer[..n.min(4095)].iter().map(|&c| c as u8).collect();
    String::from_utf8(bytes).unwrap()
}

/// The CLI's EST.csv and the binding's, for the same arguments.
fn both(setup: &str, log: &str, scheme: Option<&str>, substeps: usize) -> (Vec<u8>, Vec<u8>) {
    let dir = tempfile::tempdir().unwrap();
    let (cli_out, c_out) = (dir.path().join("cli.csv"), dir.path().join("c.csv"));
    let mut args: Vec<String> = vec![
        "replay".into(),
        "--setup".into(),
        example(setup).display().to_string(),
        "--log".into(),
        example(log).display().to_string(),
        "--out".into(),
        cli_out.display().to_string(),
    ];
    if let Some(s) = scheme {
        args.extend(["--scheme".to_string(), s.to_string()]);
    }
    if substeps > 0 {
        args.extend(["--substeps".to_string(), substeps.to_string()]);
    }
    vislink_cli::run(args, &mut Vec::new()).unwrap();
    let scheme = scheme.map(|s| CString::new(s).unwrap());
    let scheme_ptr = scheme.as_ref().map_or(std::ptr::null(), |s| s.as_ptr());
    // SAFETY: every pointer is a NUL-terminated string or null.
    let status = unsafe {
        vislink_replay(
            c_path(&example(setup)).as_ptr(),
            c_path(&example(log)).as_ptr(),
            c_path(&c_out).as_ptr(),
            scheme_ptr,
            substeps,
        )
    };
    assert_eq!(status, VislinkStatus::Ok, "{}", last_error());
    (
        std::fs::read(cli_out).unwrap(),
        std::fs::read(c_out).unwrap(),
    )
}

#[test]
fn the_replay_writes_the_command_lines_file_byte_for_byte() {
    for (setup, log, scheme, substeps) in [
        ("setup.toml", "log.csv", None, 0),
        ("setup.toml", "log.csv", Some("euler"), 3),
        ("setup.toml", "log.csv", Some("exact"), 0),
        ("noisy-setup.toml", "noisy-log.csv", None, 0),
    ] {
        let (cli, c) = both(setup, log, scheme, substeps);
        assert!(!cli.is_empty());
        assert!(
            cli == c,
            "{setup} {log} {scheme:?} {substeps}: the files differ"
        );
    }
}

#[test]
fn a_failed_replay_returns_its_code_and_the_command_lines_message() {
    let dir = tempfile::tempdir().unwrap();
    let missing = dir.path().join("missing.toml");
    let out = dir.path().join("est.csv");
    // SAFETY: NUL-terminated strings.
    let status = unsafe {
        vislink_replay(
            c_path(&missing).as_ptr(),
            c_path(&example("log.csv")).as_ptr(),
            c_path(&out).as_ptr(),
            std::ptr::null(),
            0,
        )
    };
    assert_eq!(status, VislinkStatus::Replay);
    assert!(last_error().contains("missing.toml"), "{}", last_error());
    assert!(!out.exists());
    // SAFETY: null pointers are refused before anything is read.
    let status = unsafe {
        vislink_replay(
            std::ptr::null(),
            std::ptr::null(),
            std::ptr::null(),
            std::ptr::null(),
            0,
        )
    };
    assert_eq!(status, VislinkStatus::NullPointer);
    assert!(last_error().contains("setup_path"), "{}", last_error());
}

#[test]
fn the_last_error_message_is_truncated_like_snprintf() {
    // SAFETY: a null setup path is refused.
    let status = unsafe {
        vislink_estimator_new(
            std::ptr::null(),
            1,
            std::ptr::null(),
            0,
            std::ptr::null_mut(),
        )
    };
    assert_eq!(status, VislinkStatus::NullPointer);
    let full = last_error();
    assert!(full.contains("`out`"), "{full}");
    let mut small = [1 as c_char; 8];
    // SAFETY: 8 writable bytes.
    let n = unsafe { vislink_last_error_message(small.as_mut_ptr(), small.len()) };
    assert_eq!(n, full.len());
    assert_eq!(small[7], 0);
    assert_eq!(small[0] as u8, full.as_bytes()[0]);
    // SAFETY: a null buffer of length 0 is allowed.
    assert_eq!(
        unsafe { vislink_last_error_message(std::ptr::null_mut(), 0) },
        full.len()
    );
}

/// A live estimator from the example's setup.
fn estimator(points: usize, scheme: Option<&str>) -> Result<*mut VislinkEstimator, VislinkStatus> {
    let setup = c_path(&example("setup.toml"));
    let scheme = scheme.map(|s| CString::new(s).unwrap());
    let mut handle = std::ptr::null_mut();
    // SAFETY: NUL-terminated strings and a writable handle pointer.
    let status = unsafe {
        vislink_estimator_new(
            setup.as_ptr(),
            points,
            scheme.as_ref().map_or(std::ptr::null(), |s| s.as_ptr()),
            0,
            &mut handle,
        )
    };
    match status {
        VislinkStatus::Ok => Ok(handle),
        e => {
            assert!(handle.is_null());
            Err(e)
        }
    }
}

/// The cells of a CSV file (no quotes in these files).
fn table(path: &Path) -> (Vec<String>, Vec<Vec<String>>) {
    let text = std::fs::read_to_string(path).unwrap();
    let mut lines = text.lines();
    let header = lines.next().unwrap().split(',').map(String::from).collect();
    let rows = lines
        .map(|l| l.split(',').map(String::from).collect())
        .collect();
    (header, rows)
}

fn cell(header: &[String], row: &[String], name: &str) -> Option<f64> {
    let i = header.iter().position(|h| h == name).unwrap();
    row[i].parse().ok()
}

#[test]
fn the_live_estimator_driven_row_by_row_gives_the_replays_estimates() {
    let dir = tempfile::tempdir().unwrap();
    let est = dir.path().join("est.csv");
    // SAFETY: NUL-terminated strings.
    let status = unsafe {
        vislink_replay(
            c_path(&example("setup.toml")).as_ptr(),
            c_path(&example("log.csv")).as_ptr(),
            c_path(&est).as_ptr(),
            std::ptr::null(),
            0,
        )
    };
    assert_eq!(status, VislinkStatus::Ok, "{}", last_error());
    let (log_header, log) = table(&example("log.csv"));
    let (est_header, est) = table(&est);
    let n = 6;
    let handle = estimator(n, None).unwrap();
    let mut info = VislinkEstimatorInfo {
        points: 0,
        inputs: 0,
        configuration: 0,
        substeps: 0,
    };
    // SAFETY: a live handle and a writable struct.
    assert_eq!(
        unsafe { vislink_estimator_info(handle, &mut info) },
        VislinkStatus::Ok
    );
    assert_eq!(
        (info.points, info.inputs, info.configuration, info.substeps),
        (n, 3, 4, 10)
    );
    let features = |row: &[String]| -> Option<Vec<f64>> {
        (1..=n)
            .flat_map(|i| [format!("X{i}"), format!("Y{i}")])
            .map(|name| cell(&log_header, row, &name))
            .collect()
    };
    // A row's image: every point's X, Y (0 where unseen) and whether it was seen.
    let image = |row: &[String]| -> (Vec<f64>, Vec<u8>) {
        let mut f = vec![0.0; 2 * n];
        let mut seen = vec![0u8; n];
        for i in 0..n {
            let x = cell(&log_header, row, &format!("X{}", i + 1));
            let y = cell(&log_header, row, &format!("Y{}", i + 1));
            if let (Some(x), Some(y)) = (x, y) {
                (f[2 * i], f[2 * i + 1], seen[i]) = (x, y, 1);
            }
        }
        (f, seen)
    };
    let depths = |row: &[String]| -> (Vec<f64>, Vec<u8>) {
        let z: Vec<Option<f64>> = (1..=n)
            .map(|i| cell(&log_header, row, &format!("Z{i}")))
            .collect();
        (
            z.iter().map(|z| z.unwrap_or(0.0)).collect(),
            z.iter().map(|z| u8::from(z.is_some())).collect(),
        )
    };
    let inputs = |row: &[String]| -> Vec<f64> {
        ["v", "omega", "varpi"]
            .iter()
            .map(|c| cell(&log_header, row, c).unwrap())
            .collect()
    };
    let mut state = vec![0.0; 3 * n];
    let mut measured_rows = 0;
    for (r, row) in log.iter().enumerate() {
        let t = cell(&log_header, row, "t").unwrap();
        let pan = cell(&log_header, row, "pan").unwrap();
        // SAFETY: a live handle; every buffer has the length passed with it.
        unsafe {
            if r == 0 {
                let depths: Vec<f64> = (1..=n)
                    .map(|i| cell(&log_header, row, &format!("Z{i}")).unwrap())
                    .collect();
                let f = features(row).unwrap();
                let q = [0.0, 0.0, 0.0, pan];
                let s = vislink_estimator_initialize(
                    handle,
                    t,
                    f.as_ptr(),
                    f.len(),
                    depths.as_ptr(),
                    n,
                    q.as_ptr(),
                    4,
                );
                assert_eq!(s, VislinkStatus::Ok, "{}", last_error());
            } else {
                let t0 = cell(&log_header, &log[r - 1], "t").unwrap();
                let u = inputs(&log[r - 1]);
                let s = vislink_estimator_predict(handle, u.as_ptr(), u.len(), t - t0);
                assert_eq!(s, VislinkStatus::Ok, "{}", last_error());
                let mut q = [0.0; 4];
                assert_eq!(
                    vislink_estimator_configuration(handle, q.as_mut_ptr(), 4),
                    VislinkStatus::Ok
                );
                q[3] = pan;
                assert_eq!(
                    vislink_estimator_set_configuration(handle, q.as_ptr(), 4),
                    VislinkStatus::Ok
                );
                // The points seen in this row's image, then the depths measured there.
                let (f, seen) = image(row);
                if seen.iter().all(|&s| s == 1) {
                    measured_rows += 1;
                }
                let s = vislink_estimator_measure(handle, f.as_ptr(), f.len(), seen.as_ptr(), n);
                assert_eq!(s, VislinkStatus::Ok, "{}", last_error());
                let (z, known) = depths(row);
                let s = vislink_estimator_measure_depths(handle, z.as_ptr(), n, known.as_ptr(), n);
                assert_eq!(s, VislinkStatus::Ok, "{}", last_error());
            }
            assert_eq!(
                vislink_estimator_state(handle, state.as_mut_ptr(), state.len()),
                VislinkStatus::Ok
            );
        }
        for (c, value) in state.iter().enumerate() {
            let name = format!("{}{}", ["X", "Y", "Z"][c % 3], c / 3 + 1);
            let expected = cell(&est_header, &est[r], &name).unwrap();
            assert!(
                *value == expected,
                "row {r}, {name}: {value}, not the replay's {expected} (bit for bit)"
            );
        }
    }
    assert!(
        measured_rows > 0 && measured_rows < log.len() - 1,
        "the log has a blackout"
    );
    // SAFETY: the handle is freed once.
    unsafe { vislink_estimator_free(handle) };
}

#[test]
fn the_live_estimator_refuses_bad_calls_with_their_codes() {
    assert_eq!(
        estimator(6, Some("ekf")).unwrap_err(),
        VislinkStatus::Unsupported
    );
    assert_eq!(
        estimator(6, Some("rk5")).unwrap_err(),
        VislinkStatus::InvalidArgument
    );
    assert!(last_error().contains("rk5"), "{}", last_error());
    assert_eq!(
        estimator(0, None).unwrap_err(),
        VislinkStatus::InvalidArgument
    );
    let handle = estimator(2, None).unwrap();
    let u = [0.1, 0.0, 0.0];
    let f = [10.0, 20.0, -30.0, 5.0];
    let z = [2.0, 3.0];
    let mut status = VislinkEstimateStatus {
        health: VislinkHealth::Invalid,
        point: 9,
        since: 0.0,
    };
    // SAFETY: a live handle; the buffers have the lengths passed with them, or are null.
    unsafe {
        assert_eq!(
            vislink_estimator_predict(handle, u.as_ptr(), 3, 0.1),
            VislinkStatus::NotInitialized
        );
        assert_eq!(
            vislink_estimator_predict(handle, std::ptr::null(), 3, 0.1),
            VislinkStatus::NullPointer
        );
        let s = vislink_estimator_initialize(
            handle,
            0.0,
            f.as_ptr(),
            3,
            z.as_ptr(),
            2,
            std::ptr::null(),
            0,
        );
        assert_eq!(s, VislinkStatus::InvalidArgument);
        assert!(last_error().contains("features_length"), "{}", last_error());
        let behind = [2.0, -1.0];
        let s = vislink_estimator_initialize(
            handle,
            0.0,
            f.as_ptr(),
            4,
            behind.as_ptr(),
            2,
            std::ptr::null(),
            0,
        );
        assert_eq!(s, VislinkStatus::Estimator);
        assert!(last_error().contains("point 2"), "{}", last_error());
        let s = vislink_estimator_initialize(
            handle,
            0.0,
            f.as_ptr(),
            4,
            z.as_ptr(),
            2,
            std::ptr::null(),
            0,
        );
        assert_eq!(s, VislinkStatus::Ok, "{}", last_error());
        assert_eq!(
            vislink_estimator_predict(handle, u.as_ptr(), 2, 0.1),
            VislinkStatus::InvalidArgument
        );
        assert_eq!(
            vislink_estimator_predict(handle, u.as_ptr(), 3, f64::NAN),
            VislinkStatus::Estimator
        );
        assert_eq!(
            vislink_estimator_status(handle, &mut status),
            VislinkStatus::Ok
        );
        assert_eq!(status.health, VislinkHealth::Valid);
        // Turning the base fast takes the points out of the 640-pixel-wide image.
        let turn = [0.0, 1.0, 0.0];
        for _ in 0..10 {
            assert_eq!(
                vislink_estimator_predict(handle, turn.as_ptr(), 3, 0.1),
                VislinkStatus::Ok
            );
        }
        assert_eq!(
            vislink_estimator_status(handle, &mut status),
            VislinkStatus::Ok
        );
        assert_eq!(status.health, VislinkHealth::OutOfView);
        assert!(
            status.since > 0.0 && status.since <= 1.0,
            "{}",
            status.since
        );
        let mut t = 0.0;
        assert_eq!(vislink_estimator_time(handle, &mut t), VislinkStatus::Ok);
        assert!((t - 1.0).abs() < 1e-12);
        // A partial image re-anchors the points seen, and only those.
        let seen = [0u8, 1];
        let mut before = [0.0; 4];
        assert_eq!(
            vislink_estimator_features(handle, before.as_mut_ptr(), 4),
            VislinkStatus::Ok
        );
        assert_eq!(
            vislink_estimator_measure(handle, f.as_ptr(), 4, seen.as_ptr(), 2),
            VislinkStatus::Ok
        );
        let mut after = [0.0; 4];
        assert_eq!(
            vislink_estimator_features(handle, after.as_mut_ptr(), 4),
            VislinkStatus::Ok
        );
        assert_eq!(after, [before[0], before[1], f[2], f[3]]);
        let mut depths = [0.0; 1];
        assert_eq!(
            vislink_estimator_depths(handle, depths.as_mut_ptr(), 1),
            VislinkStatus::InvalidArgument
        );
        assert_eq!(vislink_estimator_free(handle), VislinkStatus::Ok);
        assert_eq!(
            vislink_estimator_status(std::ptr::null(), &mut status),
            VislinkStatus::NullPointer
        );
        assert_eq!(
            vislink_estimator_free(std::ptr::null_mut()),
            VislinkStatus::Ok
        );
    }
}

#[test]
fn the_version_is_the_crates() {
    // SAFETY: a static NUL-terminated string.
    let version = unsafe { std::ffi::CStr::from_ptr(vislink_version()) };
    assert_eq!(version.to_str().unwrap(), env!("CARGO_PKG_VERSION"));
}

/// A live estimator of the C example's free camera (inputs `vx, vy, vz, wx, wy, wz`).
fn free_camera(points: usize) -> *mut VislinkEstimator {
    let setup = c_path(
        &PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../examples/c/free-camera.toml"),
    );
    let mut handle = std::ptr::null_mut();
    // SAFETY: a NUL-terminated string and a writable handle pointer.
    let status =
        unsafe { vislink_estimator_new(setup.as_ptr(), points, std::ptr::null(), 0, &mut handle) };
    assert_eq!(status, VislinkStatus::Ok, "{}", last_error());
    handle
}

const FEATURES: [f64; 4] = [10.0, 20.0, -30.0, 5.0];
const DEPTHS: [f64; 2] = [2.0, 3.0];

/// Initializes `handle` (two points) at `t`.
fn initialize(handle: *mut VislinkEstimator, t: f64) -> VislinkStatus {
    // SAFETY: a live handle and buffers of the lengths passed.
    unsafe {
        vislink_estimator_initialize(
            handle,
            t,
            FEATURES.as_ptr(),
            4,
            DEPTHS.as_ptr(),
            2,
            std::ptr::null(),
            0,
        )
    }
}

/// Every getter of a handle, with buffers of the right lengths for two points.
fn getters(handle: *mut VislinkEstimator) -> Vec<(&'static str, VislinkStatus)> {
    let (mut xy, mut z, mut state, mut q, mut t) = ([0.0; 4], [0.0; 2], [0.0; 6], [0.0; 7], 0.0);
    let mut status = VislinkEstimateStatus {
        health: VislinkHealth::Valid,
        point: 0,
        since: 0.0,
    };
    // SAFETY: a handle (live or not: it is looked up, never dereferenced) and buffers of the
    // lengths passed.
    unsafe {
        vec![
            (
                "features",
                vislink_estimator_features(handle, xy.as_mut_ptr(), 4),
            ),
            (
                "depths",
                vislink_estimator_depths(handle, z.as_mut_ptr(), 2),
            ),
            (
                "state",
                vislink_estimator_state(handle, state.as_mut_ptr(), 6),
            ),
            (
                "configuration",
                vislink_estimator_configuration(handle, q.as_mut_ptr(), 7),
            ),
            ("time", vislink_estimator_time(handle, &mut t)),
            ("status", vislink_estimator_status(handle, &mut status)),
        ]
    }
}

#[test]
fn every_getter_before_initialize_is_not_initialized() {
    let handle = free_camera(2);
    for (getter, status) in getters(handle) {
        assert_eq!(status, VislinkStatus::NotInitialized, "{getter}");
        assert!(
            last_error().contains("initialize"),
            "{getter}: {}",
            last_error()
        );
    }
    // The sizes are known from the creation on.
    let mut info = VislinkEstimatorInfo {
        points: 0,
        inputs: 0,
        configuration: 0,
        substeps: 0,
    };
    // SAFETY: a live handle and a writable info.
    assert_eq!(
        unsafe { vislink_estimator_info(handle, &mut info) },
        VislinkStatus::Ok
    );
    assert_eq!((info.points, info.inputs, info.configuration), (2, 6, 7));
    assert_eq!(initialize(handle, 0.0), VislinkStatus::Ok);
    for (getter, status) in getters(handle) {
        assert_eq!(status, VislinkStatus::Ok, "{getter}: {}", last_error());
    }
    // SAFETY: a live handle.
    assert_eq!(unsafe { vislink_estimator_free(handle) }, VislinkStatus::Ok);
}

#[test]
fn a_prediction_to_a_state_the_link_cannot_go_on_from_is_refused_at_that_call() {
    let handle = free_camera(2);
    assert_eq!(initialize(handle, 0.0), VislinkStatus::Ok);
    let mut before = [0.0; 6];
    let mut after = [0.0; 6];
    let mut status = VislinkEstimateStatus {
        health: VislinkHealth::Valid,
        point: 0,
        since: 0.0,
    };
    let fast = [1e300, 0.0, 0.0, 0.0, 0.0, 0.0];
    let turn = [0.1, 0.0, 0.0, 0.0, 0.2, 0.0];
    // SAFETY: a live handle and buffers of the lengths passed.
    unsafe {
        assert_eq!(
            vislink_estimator_state(handle, before.as_mut_ptr(), 6),
            VislinkStatus::Ok
        );
        // vx = 1e300 m/s would push X1 to about -4e301 px, whose square overflows: refused
        // now, not at the next period.
        assert_eq!(
            vislink_estimator_predict(handle, fast.as_ptr(), 6, 0.1),
            VislinkStatus::Estimator
        );
        let message = last_error();
        assert!(message.contains("cannot be evaluated"), "{message}");
        assert!(message.contains("interaction matrix"), "{message}");
        // Nothing changed but the health: the state is the one before, the estimate invalid
        // since the period's start.
        assert_eq!(
            vislink_estimator_state(handle, after.as_mut_ptr(), 6),
            VislinkStatus::Ok
        );
        assert_eq!(before, after);
        assert!(after.iter().all(|v| v.is_finite()));
        let mut t = f64::NAN;
        assert_eq!(vislink_estimator_time(handle, &mut t), VislinkStatus::Ok);
        assert_eq!(t, 0.0);
        assert_eq!(
            vislink_estimator_status(handle, &mut status),
            VislinkStatus::Ok
        );
        assert_eq!(status.health, VislinkHealth::Invalid);
        assert_eq!(status.since, 0.0);
        // Until the next initialization, predictions and measurements are refused.
        assert_eq!(
            vislink_estimator_predict(handle, turn.as_ptr(), 6, 0.1),
            VislinkStatus::Estimator
        );
        assert!(
            last_error().contains("invalid since t = 0 s"),
            "{}",
            last_error()
        );
        assert_eq!(
            vislink_estimator_measure(handle, FEATURES.as_ptr(), 4, std::ptr::null(), 0),
            VislinkStatus::Estimator
        );
        assert_eq!(initialize(handle, 0.5), VislinkStatus::Ok);
        assert_eq!(
            vislink_estimator_predict(handle, turn.as_ptr(), 6, 0.1),
            VislinkStatus::Ok,
            "{}",
            last_error()
        );
        assert_eq!(
            vislink_estimator_status(handle, &mut status),
            VislinkStatus::Ok
        );
        assert_eq!(status.health, VislinkHealth::Valid);
        assert_eq!(vislink_estimator_free(handle), VislinkStatus::Ok);
    }
}

#[test]
fn freed_and_made_up_handles_are_refused_with_an_error_code() {
    let handle = free_camera(2);
    assert_eq!(initialize(handle, 0.0), VislinkStatus::Ok);
    // SAFETY: handles are looked up in the registry, never dereferenced.
    unsafe {
        assert_eq!(vislink_estimator_free(handle), VislinkStatus::Ok);
        // A double free.
        assert_eq!(vislink_estimator_free(handle), VislinkStatus::InvalidHandle);
        assert!(last_error().contains("was freed"), "{}", last_error());
        // Another handle made meanwhile does not take the freed one's place.
        let other = free_camera(2);
        assert_ne!(other, handle);
        assert_eq!(initialize(other, 0.0), VislinkStatus::Ok);
        // A use after free, by every call.
        for (getter, status) in getters(handle) {
            assert_eq!(status, VislinkStatus::InvalidHandle, "{getter}");
            assert!(
                last_error().contains("was freed"),
                "{getter}: {}",
                last_error()
            );
        }
        let inputs = [0.0; 6];
        assert_eq!(
            vislink_estimator_predict(handle, inputs.as_ptr(), 6, 0.1),
            VislinkStatus::InvalidHandle
        );
        assert_eq!(initialize(handle, 0.0), VislinkStatus::InvalidHandle);
        // Pointers that were never handles: a local's address, a small integer.
        let mut local = [0u64; 64];
        for fake in [
            local.as_mut_ptr().cast::<VislinkEstimator>(),
            std::ptr::without_provenance_mut(0x1000),
        ] {
            assert_eq!(initialize(fake, 0.0), VislinkStatus::InvalidHandle);
            assert!(last_error().contains("is not a handle"), "{}", last_error());
            assert_eq!(vislink_estimator_free(fake), VislinkStatus::InvalidHandle);
        }
        assert_eq!(local, [0; 64]);
        // The other handle is untouched by all of it.
        for (getter, status) in getters(other) {
            assert_eq!(status, VislinkStatus::Ok, "{getter}: {}", last_error());
        }
        assert_eq!(vislink_estimator_free(other), VislinkStatus::Ok);
    }
}

/// Raw handles are plain tokens: sending one to another thread is what a C caller does.
#[derive(Clone, Copy)]
struct Shared(*mut VislinkEstimator);
// SAFETY: the handle is a token looked up in the binding's registry, whose estimators are
// behind their own locks.
unsafe impl Send for Shared {}

#[test]
fn calls_on_one_handle_from_two_threads_are_serialized() {
    let handle = Shared(free_camera(2));
    assert_eq!(initialize(handle.0, 0.0), VislinkStatus::Ok);
    let inputs = [0.01, 0.0, 0.0, 0.0, 0.01, 0.0];
    std::thread::scope(|scope| {
        for _ in 0..2 {
            scope.spawn(move || {
                let handle = handle;
                for _ in 0..50 {
                    // SAFETY: a live handle and an input buffer of 6 doubles.
                    let status =
                        unsafe { vislink_estimator_predict(handle.0, inputs.as_ptr(), 6, 0.01) };
                    assert_eq!(status, VislinkStatus::Ok, "{}", last_error());
                }
            });
        }
    });
    let mut t = 0.0;
    // SAFETY: a live handle and a writable double.
    unsafe {
        assert_eq!(vislink_estimator_time(handle.0, &mut t), VislinkStatus::Ok);
        assert!((t - 1.0).abs() < 1e-9, "{t}");
        assert_eq!(vislink_estimator_free(handle.0), VislinkStatus::Ok);
    }
}
