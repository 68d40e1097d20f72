//! Messages on hostile numbers: every number printed in a short form (no 300-digit
//! expansions of `1e300`), and a device given as a calibration file named as what it is.

use std::path::Path;

fn run(args: &[&std::ffi::OsStr]) -> Result<String, String> {
    let mut out = Vec::new();
    vislink_cli::run(args.iter().copied(), &mut out)
        .map(|()| String::from_utf8_lossy(&out).into_owned())
        .map_err(|e| e.to_string())
}

/// The longest run of digits in `text`.
fn longest_digits(text: &str) -> usize {
    text.split(|c: char| !c.is_ascii_digit())
        .map(str::len)
        .max()
        .unwrap_or(0)
}

const CAMERA: &str =
    "[robot]\nkind = \"camera\"\n[camera]\nf = 800.0\n[estimator]\nscheme = \"rk4\"\n";

/// A stream replay of `setup`, `inputs` and `tracks` in `dir`; its output or message.
fn streams(dir: &Path, setup: &str, inputs: &str, tracks: &str) -> Result<String, String> {
    let (s, i, t, e) = (
        dir.join("setup.toml"),
        dir.join("inputs.csv"),
        dir.join("tracks.csv"),
        dir.join("est.csv"),
    );
    std::fs::write(&s, setup).unwrap();
    std::fs::write(&i, inputs).unwrap();
    std::fs::write(&t, tracks).unwrap();
    run(&[
        "replay".as_ref(),
        "--setup".as_ref(),
        s.as_os_str(),
        "--inputs".as_ref(),
        i.as_os_str(),
        "--tracks".as_ref(),
        t.as_os_str(),
        "--out".as_ref(),
        e.as_os_str(),
    ])
}

#[test]
fn hostile_numbers_are_printed_short() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let inputs = "t,vx,vy,vz,wx,wy,wz\n0,0,0,0.1,0,0,0\n0.1,0,0,0.1,0,0,0\n0.2,0,0,0.1,0,0,0\n";
    let tracks = "t,id,X,Y,Z\n0.05,a,10,20,2\n";
    let huge = "1e300";
    let cases: Vec<(String, String, String)> = vec![
        (
            CAMERA.into(),
            inputs.replace("0.1,0,0,0.1,0,0,0", "0.1,0,0,0.1,1e300,0,0"),
            tracks.into(),
        ),
        (
            CAMERA.into(),
            inputs.into(),
            tracks.replace("10,20", &format!("{huge},20")),
        ),
        (
            CAMERA.into(),
            inputs.into(),
            tracks.replace("0.05,a", "1e300,a"),
        ),
        (CAMERA.into(), inputs.replace("\n0.2,", "\n1e-300,"), tracks.into()),
        (CAMERA.replace("800.0", huge), inputs.into(), tracks.into()),
        (
            CAMERA.replace("f = 800.0", "fx = 800.0\nfy = 800.0\nu0 = 320.0\nv0 = 240.0\nmodel = \"plumb_bob\"\nd = [1e300, 0, 0, 0, 0]"),
            inputs.into(),
            tracks.into(),
        ),
        // A raw pixel u = 1e300 through a calibrated camera: the lens's refusal.
        (
            CAMERA.replace("f = 800.0", "fx = 800.0\nfy = 800.0\nu0 = 320.0\nv0 = 240.0\nmodel = \"plumb_bob\"\nd = [-0.1, 0.01, 0, 0, 0]"),
            inputs.into(),
            "t,id,u,v,z\n0.05,a,1e300,20,2\n".into(),
        ),
        // The same pixel of the ideal camera: beyond any image.
        (
            CAMERA.into(),
            inputs.into(),
            "t,id,u,v,z\n0.05,a,1e300,20,2\n".into(),
        ),
        (
            format!("{CAMERA}history = 1e300\n"),
            inputs.into(),
            tracks.into(),
        ),
        (
            format!("{CAMERA}substeps = 3\n[noise]\nfeatures_px = 1e300\n"),
            inputs.into(),
            tracks.into(),
        ),
        (
            format!("{CAMERA}[association]\ngate_px = 1e300\n"),
            inputs.into(),
            tracks.into(),
        ),
        (
            format!("{CAMERA}[noise]\nfeatures_px = 0.5\nbirth_depth = 1e300\n"),
            inputs.into(),
            tracks.into(),
        ),
    ];
    let mut long = Vec::new();
    for (setup, inputs, tracks) in &cases {
        let message = match streams(d, setup, inputs, tracks) {
            Ok(out) | Err(out) => out,
        };
        println!("{message}");
        if longest_digits(&message) > 24 {
            long.push(message);
        }
    }
    assert!(long.is_empty(), "{long:#?}");
    // The raw pixel u = 1e300 is refused (not replayed), at its own cell.
    for setup in [&cases[6].0, &cases[7].0] {
        let e = streams(d, setup, inputs, "t,id,u,v,z\n0.05,a,1e300,20,2\n").unwrap_err();
        assert!(e.contains("line 2") && e.contains("`u`"), "{e}");
    }
}

#[cfg(unix)]
#[test]
fn a_device_as_a_calibration_file_is_named_as_a_device() {
    let dir = tempfile::tempdir().unwrap();
    let setup = "[robot]\nkind = \"camera\"\n[camera]\ncalibration = \"/dev/zero\"\n\
                 [estimator]\nscheme = \"rk4\"\n";
    let e = streams(
        dir.path(),
        setup,
        "t,vx,vy,vz,wx,wy,wz\n0,0,0,0,0,0,0\n",
        "t,id,u,v,z\n",
    )
    .unwrap_err();
    assert!(
        e.contains("not a regular file") && !e.contains(" 0 bytes"),
        "{e}"
    );
}
