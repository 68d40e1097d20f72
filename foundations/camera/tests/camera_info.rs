//! The camera_info reader: the sample files, and every refusal naming its file, line and key.

use crate::support::*;
use nalgebra::Point3;
use std::path::PathBuf;
use vislink_camera::{CameraError, CameraInfo, LensModel, MAX_CAMERA_INFO_BYTES};

fn data(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("tests/data")
        .join(name)
}

/// The sample file with `from` replaced by `to` (which must occur in it).
fn edited(from: &str, to: &str) -> String {
    let text = std::fs::read_to_string(data("camera.yaml")).unwrap();
    assert!(text.contains(from), "{from}");
    text.replacen(from, to, 1)
}

/// Parses `text` and checks the error names the file, the line and the key.
fn refused(text: &str, line: usize, key: &str, says: &str) {
    let error = CameraInfo::parse(text, "calib/head.yaml").unwrap_err();
    let message = error.to_string();
    println!("{message}");
    match &error {
        CameraError::Calibration {
            line: got_line,
            key: got_key,
            ..
        } => {
            assert_eq!((*got_line, got_key.as_str()), (line, key), "{message}");
        }
        other => panic!("expected a Calibration error, got {other:?}"),
    }
    assert!(message.starts_with("calib/head.yaml: "), "{message}");
    assert!(message.contains(&format!("line {line}")), "{message}");
    assert!(message.contains(&format!("`{key}`")), "{message}");
    assert!(message.contains(says), "{message}");
}

#[test]
fn the_sample_files_give_their_calibrations() {
    let info = CameraInfo::from_file(data("camera.yaml")).unwrap();
    assert_eq!(info.image_size, (640, 480));
    assert_eq!(info.intrinsics.fx(), 812.4);
    assert_eq!(info.intrinsics.fy(), 809.1);
    assert_eq!(info.intrinsics.principal_point(), (331.7, 244.2));
    assert_eq!(info.lens, LensModel::PlumbBob(PLUMB_BOB_K));
    // The camera it makes is the design example's.
    let camera = info.camera::<f64>().unwrap();
    let reference = plumb_bob_camera();
    let p = Point3::new(0.2, -0.1, 1.5);
    assert_eq!(camera.project(&p).unwrap(), reference.project(&p).unwrap());
    assert_eq!(camera.region(), reference.region());
    // And in f32.
    let camera = info.camera::<f32>().unwrap();
    let (u, v) = camera.project(&Point3::new(0.2, -0.1, 1.5)).unwrap();
    let (ru, rv) = reference.project(&p).unwrap();
    assert!((f64::from(u) - ru).abs() < 1e-3 && (f64::from(v) - rv).abs() < 1e-3);

    let info = CameraInfo::from_file(data("fisheye.yaml")).unwrap();
    assert_eq!(info.image_size, (848, 800));
    assert_eq!(info.lens, LensModel::Equidistant(FISHEYE_K));
    let camera = info.camera::<f64>().unwrap();
    let p = Point3::new(0.5, 0.3, 0.8);
    assert_eq!(
        camera.project(&p).unwrap(),
        fisheye_camera().project(&p).unwrap()
    );
}

#[test]
fn a_missing_key_is_named_with_the_first_line_of_its_mapping() {
    refused(
        &edited("distortion_model: plumb_bob\n", ""),
        3,
        "distortion_model",
        "missing key",
    );
    refused(
        &edited("  cols: 3\n  data: [812.4", "  data: [812.4"),
        7,
        "camera_matrix.cols",
        "missing key",
    );
    refused(
        &edited("image_width: 640\n", ""),
        3,
        "image_width",
        "missing key",
    );
}

#[test]
fn a_matrix_of_the_wrong_size_is_refused() {
    refused(
        &edited(
            "  rows: 3\n  cols: 3\n  data: [812.4",
            "  rows: 2\n  cols: 3\n  data: [812.4",
        ),
        7,
        "camera_matrix.rows",
        "expected 3, got 2",
    );
    refused(
        &edited("0., 0., 1.]\ndistortion_model", "0., 0.]\ndistortion_model"),
        9,
        "camera_matrix.data",
        "8 values for a 3x3 matrix (expected 9)",
    );
    refused(
        &edited("  rows: 1\n  cols: 5", "  rows: 1\n  cols: 4"),
        14,
        "distortion_coefficients.data",
        "5 values for a 1x4 matrix (expected 4)",
    );
}

#[test]
fn unknown_and_unimplemented_models_are_refused() {
    refused(
        &edited(
            "distortion_model: plumb_bob",
            "distortion_model: kannala_brandt",
        ),
        10,
        "distortion_model",
        "unknown model `kannala_brandt`",
    );
    refused(
        &edited(
            "distortion_model: plumb_bob",
            "distortion_model: rational_polynomial",
        ),
        10,
        "distortion_model",
        "rational_polynomial is not implemented",
    );
}

#[test]
fn the_wrong_number_of_coefficients_is_refused() {
    refused(
        &edited(
            "  cols: 5\n  data: [-0.28, 0.09, 0.001, -0.0005, -0.01]",
            "  cols: 4\n  data: [-0.28, 0.09, 0.001, -0.0005]",
        ),
        14,
        "distortion_coefficients.data",
        "plumb_bob needs 5 coefficients (k1 k2 p1 p2 k3), got 4",
    );
    refused(
        &edited(
            "distortion_model: plumb_bob",
            "distortion_model: equidistant",
        ),
        14,
        "distortion_coefficients.data",
        "equidistant needs 4 coefficients (k1 k2 k3 k4), got 5",
    );
}

#[test]
fn bad_camera_matrices_are_refused() {
    refused(
        &edited("data: [812.4, 0.,", "data: [-812.4, 0.,"),
        9,
        "camera_matrix.data",
        "focal length fx (px) = -812.4: must be finite and positive",
    );
    refused(
        &edited("data: [812.4, 0.,", "data: [812.4, 0.3,"),
        9,
        "camera_matrix.data",
        "entry 1 (row 0, column 1) is 0.3, expected 0",
    );
    refused(
        &edited("data: [812.4, 0.,", "data: [812.4, zero,"),
        9,
        "camera_matrix.data[1]",
        "expected a number",
    );
    refused(
        &edited("data: [812.4, 0.,", "data: [.nan, 0.,"),
        9,
        "camera_matrix.data[0]",
        "is not finite",
    );
    refused(
        &edited("image_height: 480", "image_height: -480"),
        4,
        "image_height",
        "positive integer",
    );
}

#[test]
fn unreadable_files_are_refused_with_their_path() {
    let error = CameraInfo::from_file(data("no-such-file.yaml")).unwrap_err();
    assert!(matches!(error, CameraError::Io { .. }), "{error}");
    assert!(error.to_string().contains("no-such-file.yaml"), "{error}");

    let error =
        CameraInfo::parse("image_width: [640\nimage_height: 480\n", "bad.yaml").unwrap_err();
    let message = error.to_string();
    assert!(matches!(error, CameraError::Syntax { .. }), "{message}");
    assert!(message.starts_with("bad.yaml: line "), "{message}");

    let error = CameraInfo::parse("", "empty.yaml").unwrap_err();
    assert!(error.to_string().contains("empty"), "{error}");
    let error = CameraInfo::parse("- 1\n- 2\n", "list.yaml").unwrap_err();
    assert!(error.to_string().contains("expected a mapping"), "{error}");

    let dir = std::env::temp_dir().join(format!("vislink-camera-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let big = dir.join("big.yaml");
    let mut text = std::fs::read_to_string(data("camera.yaml")).unwrap();
    while (text.len() as u64) <= MAX_CAMERA_INFO_BYTES {
        text.push_str("# padding padding padding padding padding padding padding padding\n");
    }
    std::fs::write(&big, &text).unwrap();
    let error = CameraInfo::from_file(&big).unwrap_err();
    assert!(matches!(error, CameraError::TooLarge { .. }), "{error}");
    assert!(error.to_string().contains("big.yaml"), "{error}");
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn deeply_nested_input_is_refused_without_overflowing_the_stack() {
    let depth = 200_000;
    let text = format!("image_width: {}{}\n", "[".repeat(depth), "]".repeat(depth));
    let error = CameraInfo::parse(&text, "nested.yaml").unwrap_err();
    println!("{error}");
    assert!(
        error.to_string().starts_with("nested.yaml: line 1"),
        "{error}"
    );
}
