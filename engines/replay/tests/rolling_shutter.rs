//! `[camera] readout` and `time_offset` against the exact world: a free camera moving with a
//! known body twist (changing at every INPUTS.csv row), fixed points projected exactly by a
//! rolling shutter (each observation's row at its own instant on the inputs' clock:
//! `v = v0 + Y(pose(t + time_offset + (v/h − 1/2) readout))`, solved by fixed-point iteration
//! to rounding), stamped on an image clock that is `time_offset` behind. Replayed with the
//! setup's readout and offset, every reconstruction after the last image equals the exact
//! projection to 1e-9 px; without them it is off by pixels.

use nalgebra::{Isometry3, Point3, Vector3};
use vislink_core::{Twist, se3_exp};
use vislink_replay::{ReplayOverrides, ReplaySetup, StreamOptions, replay_streams_with};

const F: f64 = 500.0;
const V0: f64 = 240.0;
const HEIGHT: f64 = 480.0;
const READOUT: f64 = 0.03;
const OFFSET: f64 = 0.02;
const DT: f64 = 0.01;
const ROWS: usize = 50;

fn twist(j: usize) -> Twist {
    let s = (j as f64 * 0.7).sin();
    Twist {
        linear: Vector3::new(0.2 + 0.1 * s, -0.05, 0.1 - 0.05 * s),
        angular: Vector3::new(0.1, 0.3 - 0.2 * s, 0.05 + 0.1 * s),
    }
}

fn pose(t: f64) -> Isometry3<f64> {
    let mut pose = Isometry3::identity();
    let mut j = 0;
    while (j + 1) as f64 * DT <= t {
        pose *= se3_exp(&twist(j), DT);
        j += 1;
    }
    pose * se3_exp(&twist(j), t - j as f64 * DT)
}

fn project(p: &Point3<f64>, t: f64) -> [f64; 3] {
    let c = pose(t).inverse_transform_point(p);
    [F * c.x / c.z, F * c.y / c.z, c.z]
}

fn points() -> Vec<Point3<f64>> {
    (0..9)
        .map(|i| {
            let (gx, gy) = ((i % 3) as f64 - 1.0, (i / 3) as f64 - 1.0);
            let z = 2.0 + 0.5 * (i % 4) as f64;
            Point3::new(0.4 * gx * z / 2.0, 0.3 * gy * z / 2.0, z)
        })
        .collect()
}

/// INPUTS.csv: the twist of every period, on the inputs' clock.
fn inputs() -> String {
    let mut text = String::from("t,vx,vy,vz,wx,wy,wz\n");
    for j in 0..=ROWS {
        let w = twist(j);
        let v = [w.linear, w.angular].map(|v| [v.x, v.y, v.z]).concat();
        let cells: Vec<String> = v.iter().map(|x| format!("{x:?}")).collect();
        text += &format!("{:?},{}\n", j as f64 * DT, cells.join(","));
    }
    text
}

/// TRACKS.csv: six rolling-shutter images stamped on the image clock; depths at birth.
fn tracks() -> String {
    let mut text = String::from("t,id,X,Y,Z\n");
    for k in 0..6 {
        let stamp = 0.05 + k as f64 / 30.0;
        for (i, p) in points().iter().enumerate() {
            let instant = |v: f64| stamp + OFFSET + (v / HEIGHT - 0.5) * READOUT;
            let mut v = V0 + project(p, stamp + OFFSET)[1];
            for _ in 0..100 {
                let next = V0 + project(p, instant(v))[1];
                if next == v {
                    break;
                }
                v = next;
            }
            let [x, y, z] = project(p, instant(v));
            let depth = if k == 0 {
                format!("{z:?}")
            } else {
                String::new()
            };
            text += &format!("{stamp:?},p{i},{x:?},{y:?},{depth}\n");
        }
    }
    text
}

/// The largest error of the EST.csv rows after the last image's readout against the exact
/// projection, px, for a setup with the `[camera]` keys `timing`.
fn worst_error(timing: &str) -> f64 {
    let setup = format!(
        "[robot]\nkind = \"camera\"\n[camera]\nf = {F}\nimage_size = [640.0, {HEIGHT}]\n\
         {timing}\n[estimator]\nscheme = \"exact\"\n"
    );
    let setup = ReplaySetup::from_toml_str(&setup, "setup.toml").unwrap();
    let (inputs, tracks) = (inputs(), tracks());
    let mut out = Vec::new();
    replay_streams_with(
        &setup,
        &ReplayOverrides::default(),
        StreamOptions { strict: true },
        (inputs.as_bytes(), "inputs.csv"),
        (tracks.as_bytes(), "tracks.csv"),
        (&mut out, "est.csv"),
        None,
    )
    .unwrap();
    let last = 0.05 + 5.0 / 30.0 + OFFSET + READOUT / 2.0;
    let world = points();
    let mut worst = 0.0_f64;
    let mut rows = 0;
    for line in String::from_utf8(out).unwrap().lines().skip(1) {
        let c: Vec<&str> = line.split(',').collect();
        let t: f64 = c[0].parse().unwrap();
        if t <= last {
            continue;
        }
        let i: usize = c[1][1..].parse().unwrap();
        let [x, y, _] = project(&world[i], t);
        let (ex, ey) = (c[2].parse::<f64>().unwrap(), c[3].parse::<f64>().unwrap());
        worst = worst.max((ex - x).hypot(ey - y));
        rows += 1;
    }
    assert!(
        rows >= 9 * 20,
        "every point on every row after the last image: {rows}"
    );
    worst
}

#[test]
fn readout_and_time_offset_replay_the_exact_rolling_shutter() {
    let exact = worst_error(&format!("readout = {READOUT}\ntime_offset = {OFFSET}"));
    let no_offset = worst_error(&format!("readout = {READOUT}"));
    let no_readout = worst_error(&format!("time_offset = {OFFSET}"));
    let neither = worst_error("");
    println!(
        "worst error after the last image: readout and offset {exact:.2e} px, readout only \
         {no_offset:.2} px, offset only {no_readout:.2} px, neither {neither:.2} px"
    );
    assert!(exact < 1e-9, "{exact} px");
    for off in [no_offset, no_readout, neither] {
        assert!(off > 0.5, "{off} px");
    }
}

#[test]
fn readout_needs_an_image_height_and_a_history_that_covers_it() {
    let setup = |camera: &str, estimator: &str| {
        let text = format!(
            "[robot]\nkind = \"camera\"\n[camera]\n{camera}\n[estimator]\nscheme = \"rk4\"\n\
             {estimator}\n"
        );
        ReplaySetup::from_toml_str(&text, "setup.toml").map(|s| (s.readout, s.time_offset))
    };
    let e = setup("f = 500\nreadout = 0.03", "")
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("setup.toml") && e.contains("readout") && e.contains("height"),
        "{e}"
    );
    for bad in ["-0.01", "2.0", "nan"] {
        let e = setup(
            &format!("f = 500\nimage_size = [640, 480]\nreadout = {bad}"),
            "",
        );
        let e = e.unwrap_err().to_string();
        assert!(e.contains("readout") && e.contains("setup.toml:6:"), "{e}");
    }
    let e = setup("f = 500\ntime_offset = 1e3", "")
        .unwrap_err()
        .to_string();
    assert!(e.contains("time_offset") && e.contains("60"), "{e}");
    let camera = "f = 500\nimage_size = [640, 480]\nreadout = 0.03";
    let e = setup(camera, "history = 0.01").unwrap_err().to_string();
    assert!(e.contains("history") && e.contains("readout"), "{e}");
    assert_eq!(setup(camera, "").unwrap(), (0.03, 0.0));
    assert_eq!(
        setup("f = 500\ntime_offset = -0.5", "").unwrap(),
        (0.0, -0.5)
    );
}
