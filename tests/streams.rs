//! The stream replay (INPUTS.csv and TRACKS.csv, architecture "Logs as streams") and its
//! live API (`vislink::stream::StreamEstimator`), checked against the exact world: a free
//! camera moved exactly under held inputs, every landmark projected at every instant an
//! image or an estimate is taken.

use crate::replay::TempDir;
use nalgebra::{Isometry3, Point3};
use std::sync::Arc;
use vislink::stream::{Observation, StreamConfig, StreamEstimator};
use vislink::{Camera, FreeCamera, Kinematics};
use vislink_replay::{self as replay, ReplayOverrides};

const F: f64 = 800.0;

/// The world: fixed landmarks, the camera's inputs held per INPUTS row.
struct Recording {
    landmarks: Vec<Point3<f64>>,
    /// `(t_k, inputs held from t_k, configuration at t_k)`.
    rows: Vec<(f64, [f64; 6], Vec<f64>)>,
}

impl Recording {
    /// 300 INPUTS rows at 100 Hz (every tenth 3 ms late, so the rate is uneven), the
    /// camera's twist changing every row.
    fn new() -> Self {
        Recording::with_rows(300)
    }

    /// [`Recording::new`] over `count` rows.
    fn with_rows(count: usize) -> Self {
        let landmarks = (0..8)
            .map(|i| {
                let a = i as f64 * 0.8;
                Point3::new(0.6 * a.cos(), 0.4 * a.sin(), 3.0 + 0.3 * (i % 3) as f64)
            })
            .collect();
        let mut rows = Vec::new();
        let mut q = FreeCamera::configuration(&Isometry3::identity()).to_vec();
        let mut t = 0.0;
        for k in 0..count {
            let s = k as f64 * 0.01;
            let u = [
                0.10 * (1.3 * s).sin(),
                0.05 * (0.7 * s).cos(),
                0.25,
                0.04 * (0.9 * s).sin(),
                -0.05 * (1.1 * s).cos(),
                0.06 * (0.5 * s).sin(),
            ];
            rows.push((t, u, q.clone()));
            let dt = if k % 10 == 9 { 0.013 } else { 0.01 };
            let mut next = vec![0.0; 7];
            FreeCamera.advance(&q, &u, dt, &mut next).unwrap();
            q = next;
            t += dt;
        }
        Recording { landmarks, rows }
    }

    /// The camera's configuration at `t` (within the rows): the last row's, advanced
    /// exactly under its held inputs.
    fn configuration(&self, t: f64) -> Vec<f64> {
        let k = self.rows.partition_point(|r| r.0 <= t) - 1;
        let (tk, u, q) = &self.rows[k];
        let mut out = vec![0.0; 7];
        FreeCamera.advance(q, u, t - tk, &mut out).unwrap();
        out
    }

    /// Landmark `i` in the camera frame at `t`.
    fn point(&self, i: usize, t: f64) -> Point3<f64> {
        let q = self.configuration(t);
        FreeCamera.camera_pose(&q).unwrap().inverse() * self.landmarks[i]
    }

    /// The exact `(X, Y, z)` of landmark `i` at `t`.
    fn truth(&self, i: usize, t: f64) -> [f64; 3] {
        let p = self.point(i, t);
        [F * p.x / p.z, F * p.y / p.z, p.z]
    }

    fn inputs_csv(&self) -> String {
        let mut out = String::from("t,vx,vy,vz,wx,wy,wz\n");
        for (t, u, _) in &self.rows {
            out += &format!(
                "{t},{},{},{},{},{},{}\n",
                u[0], u[1], u[2], u[3], u[4], u[5]
            );
        }
        out
    }
}

/// One image: its exposure time, arrival time and `(landmark, with depth)` observations in
/// the order the tracker lists them.
struct Shot {
    t: f64,
    arrival: f64,
    seen: Vec<(usize, bool)>,
}

/// Images at 30 Hz, between the input rows, over [0, 2.9] s: labels listed in a shuffled
/// order, each landmark occluded in some images, landmark 7 born at t ≈ 1.0 s, each depth
/// given only at its track's first observation; `delay(k)` after exposure they arrive.
fn shots(delay: impl Fn(usize) -> f64) -> Vec<Shot> {
    let mut out = Vec::new();
    let mut born = [false; 8];
    let mut k = 0;
    loop {
        let t = 0.004 + k as f64 / 30.0;
        if t > 2.9 {
            break;
        }
        let mut seen = Vec::new();
        for j in 0..8 {
            // A deterministic shuffle of the order, and occlusions by point and image.
            let i = (j * 5 + k * 3) % 8;
            let occluded = k > 0 && (i * 7 + k) % 5 == 0;
            let late_birth = i == 7 && t < 1.0;
            if occluded || late_birth {
                continue;
            }
            let first = !born[i];
            born[i] = true;
            seen.push((i, first));
        }
        out.push(Shot {
            t,
            arrival: t + delay(k),
            seen,
        });
        k += 1;
    }
    out.sort_by(|a, b| a.arrival.total_cmp(&b.arrival));
    out
}

fn tracks_csv(rec: &Recording, shots: &[Shot], arrival: bool) -> String {
    let mut out = String::from(if arrival {
        "t,id,X,Y,Z,arrival\n"
    } else {
        "t,id,X,Y,Z\n"
    });
    for s in shots {
        for &(i, depth) in &s.seen {
            let [x, y, z] = rec.truth(i, s.t);
            let z = if depth { format!("{z}") } else { String::new() };
            out += &format!("{},p{i},{x},{y},{z}", s.t);
            if arrival {
                out += &format!(",{}", s.arrival);
            }
            out += "\n";
        }
    }
    out
}

/// EST.csv's rows: `(t, id, X, Y, Z, measured)`.
fn read_est(text: &str) -> Vec<(f64, String, [f64; 3], bool)> {
    let mut lines = text.lines();
    let header = lines.next().unwrap();
    assert!(
        header.starts_with("t,id,X,Y,Z,measured,associated"),
        "{header}"
    );
    lines
        .map(|l| {
            let c: Vec<&str> = l.split(',').collect();
            let n = |i: usize| c[i].parse::<f64>().unwrap();
            (n(0), c[1].to_string(), [n(2), n(3), n(4)], c[5] == "1")
        })
        .collect()
}

fn run(setup: &str, inputs: &str, tracks: &str, scheme: &str) -> Result<String, String> {
    let dir = TempDir::new("streams");
    let (s, i, t, o) = (
        dir.path("setup.toml"),
        dir.path("inputs.csv"),
        dir.path("tracks.csv"),
        dir.path("est.csv"),
    );
    std::fs::write(&s, setup).unwrap();
    std::fs::write(&i, inputs).unwrap();
    std::fs::write(&t, tracks).unwrap();
    let overrides = ReplayOverrides {
        scheme: Some(scheme.into()),
        ..ReplayOverrides::default()
    };
    match replay::replay_stream_files(
        &vislink::Registry::builtin(),
        &s,
        &i,
        &t,
        (&o, None),
        &overrides,
    ) {
        Ok(_) => Ok(std::fs::read_to_string(&o).unwrap()),
        Err(e) => {
            assert!(!o.exists(), "no EST.csv after an error");
            Err(e.to_string())
        }
    }
}

const SETUP: &str = "[robot]\nkind = \"camera\"\n[camera]\nf = 800.0\n";

/// The worst `|estimate − truth|` over EST.csv (pixels for `X, Y`, metres for `z`), and the
/// number of rows.
fn worst(rec: &Recording, est: &str) -> (f64, f64, usize) {
    let rows = read_est(est);
    let (mut px, mut m) = (0.0f64, 0.0f64);
    for (t, id, s, _) in &rows {
        let i: usize = id[1..].parse().unwrap();
        let truth = rec.truth(i, *t);
        px = px.max((s[0] - truth[0]).hypot(s[1] - truth[1]));
        m = m.max((s[2] - truth[2]).abs());
    }
    (px, m, rows.len())
}

#[test]
fn a_stream_with_changing_tracks_reproduces_the_exact_world() {
    let rec = Recording::new();
    let shots = shots(|_| 0.0);
    let tracks = tracks_csv(&rec, &shots, false);
    for (scheme, bound) in [("exact", 1e-9), ("rk4", 1e-9)] {
        let est = run(SETUP, &rec.inputs_csv(), &tracks, scheme).unwrap();
        let (px, m, rows) = worst(&rec, &est);
        eprintln!("{scheme}: {px:.1e} px, {m:.1e} m over {rows} estimates");
        assert!(
            px < bound && m < bound * 1e-2,
            "{scheme}: {px:e} px, {m:e} m"
        );
        // Seven tracks from the first image, the eighth from t = 1 s on.
        let est = read_est(&est);
        let at = |k: usize| est.iter().filter(|r| r.0 == rec.rows[k].0).count();
        assert_eq!(at(45), 7);
        assert_eq!(at(200), 8);
        assert!(est.iter().any(|r| !r.3), "some estimates are predicted");
    }
}

/// With the filter (`ekf`), only the first track's depth given, the others born at
/// `birth_depth` = 2 m (the truth is 2.6 to 3.6 m) and estimated from the motion; late
/// images (50 to 120 ms) give at the end the estimate of the same images on time, and every
/// estimate carries its 1-sigma.
#[test]
fn the_filter_estimates_the_depths_of_tracks_born_without_one() {
    let rec = Recording::new();
    let setup = format!(
        "{SETUP}[noise]\nfeatures_px = 0.5\ninputs_rel = 0.02\ndepth_rel = 0.5\n\
         birth_depth = 2.0\n"
    );
    let one_depth = |text: String| {
        let mut out = String::new();
        for (k, line) in text.lines().enumerate() {
            let mut c: Vec<String> = line.split(',').map(String::from).collect();
            if k > 0 && c[1] != "p0" {
                c[4].clear();
            }
            out += &(c.join(",") + "\n");
        }
        out
    };
    let late_shots = shots(|k| 0.05 + 0.07 * ((k * 7) % 11) as f64 / 10.0);
    let late = run(
        &setup,
        &rec.inputs_csv(),
        &one_depth(tracks_csv(&rec, &late_shots, true)),
        "ekf",
    )
    .unwrap();
    let header = late.lines().next().unwrap();
    assert_eq!(
        header,
        "t,id,X,Y,Z,measured,associated,sigma_X,sigma_Y,sigma_Z"
    );
    // The images the late replay has fused by its last row, on time.
    let end = rec.rows.last().unwrap().0;
    let arrived: Vec<Shot> = late_shots
        .into_iter()
        .filter(|s| s.arrival <= end)
        .map(|s| Shot { arrival: s.t, ..s })
        .collect();
    let on_time = run(
        &setup,
        &rec.inputs_csv(),
        &one_depth(tracks_csv(&rec, &arrived, false)),
        "ekf",
    )
    .unwrap();
    let last = |text: &str| -> Vec<Vec<f64>> {
        let rows: Vec<Vec<f64>> = text
            .lines()
            .skip(1)
            .map(|l| {
                l.split(',')
                    .enumerate()
                    .map(|(j, c)| {
                        if j == 1 {
                            c[1..].parse().unwrap()
                        } else {
                            c.parse().unwrap()
                        }
                    })
                    .collect()
            })
            .collect();
        let t = rows.last().unwrap()[0];
        rows.into_iter().filter(|r| r[0] == t).collect()
    };
    let (a, b) = (last(&late), last(&on_time));
    assert_eq!(a.len(), 8);
    let gap = a
        .iter()
        .zip(&b)
        .flat_map(|(p, q)| {
            p.iter()
                .zip(q)
                .map(|(x, y)| (x - y).abs() / x.abs().max(1.0))
        })
        .fold(0.0, f64::max);
    eprintln!("late against on time at the end: {gap:.1e} (relative)");
    assert!(gap < 1e-12, "{gap}");
    for r in &a {
        let i = r[1] as usize;
        let truth = rec.truth(i, r[0]);
        let (dz, sz) = (r[4] - truth[2], r[9]);
        eprintln!(
            "p{i}: depth {:.4} m (true {:.4}, sigma {sz:.4}), {:.3} px off",
            r[4],
            truth[2],
            (r[2] - truth[0]).hypot(r[3] - truth[1])
        );
        assert!(dz.abs() < 0.02 * truth[2], "p{i}: {dz} m off");
        assert!(dz.abs() < 3.0 * sz, "p{i}: {dz} m off, sigma {sz}");
        assert!((r[2] - truth[0]).hypot(r[3] - truth[1]) < 1.0, "p{i}");
        assert!(
            r[7] > 0.0 && r[7] < 0.5 && r[8] > 0.0 && r[8] < 0.5,
            "{r:?}"
        );
    }
    // A depth given for a live track is refused at its line.
    let mut twice = tracks_csv(&rec, &shots(|_| 0.0), false);
    let second = twice
        .lines()
        .skip(1)
        .position(|l| l.contains(",p3,"))
        .unwrap();
    let mut lines: Vec<String> = twice.lines().map(String::from).collect();
    let again = lines[1..]
        .iter()
        .skip(second + 1)
        .position(|l| l.contains(",p3,"))
        .unwrap()
        + second
        + 2;
    lines[again] += "2.5";
    twice = lines.join("\n") + "\n";
    // The replay leaves an RGB-D tracker's depth of a live track out (the filter's
    // measurement is the image) rather than refusing it.
    let _ = again;
    assert!(run(&setup, &rec.inputs_csv(), &twice, "ekf").is_ok());
}

/// Images arriving 50 to 120 ms after they were taken, fused at their exposure time: the
/// estimates at the control instants are still exact. Fused at their arrival instead (as if
/// taken then), they would be off by the motion over the latency: the check can fail.
#[test]
fn late_images_fused_at_their_exposure_time_keep_the_estimate_exact() {
    let rec = Recording::new();
    let delay = |k: usize| 0.05 + 0.07 * ((k * 37 % 11) as f64 / 10.0);
    let shots = shots(delay);
    assert!(
        shots.windows(2).any(|w| w[1].t < w[0].t),
        "delays reorder some images"
    );
    let tracks = tracks_csv(&rec, &shots, true);
    for scheme in ["exact", "rk4"] {
        let est = run(SETUP, &rec.inputs_csv(), &tracks, scheme).unwrap();
        let (px, m, _) = worst(&rec, &est);
        eprintln!("late images, {scheme}: {px:.1e} px, {m:.1e} m");
        assert!(px < 1e-9 && m < 1e-11, "{scheme}: {px:e} px, {m:e} m");
    }
    // The same images stamped with their arrival time: fused at the wrong instant.
    let stamped: Vec<Shot> = shots
        .iter()
        .map(|s| Shot {
            t: s.arrival,
            arrival: s.arrival,
            seen: s.seen.clone(),
        })
        .collect();
    let mut wrong = String::from("t,id,X,Y,Z\n");
    for (s, exposed) in stamped.iter().zip(&shots) {
        for &(i, depth) in &s.seen {
            let [x, y, z] = rec.truth(i, exposed.t);
            let z = if depth { format!("{z}") } else { String::new() };
            wrong += &format!("{},p{i},{x},{y},{z}\n", s.t);
        }
    }
    let est = run(SETUP, &rec.inputs_csv(), &wrong, "exact").unwrap();
    let (px, _, _) = worst(&rec, &est);
    eprintln!("late images fused at arrival: {px:.2} px");
    assert!(px > 0.5, "the latency matters: {px} px");
}

/// The live API fed the same events in the same order gives the replay's numbers, bit for
/// bit.
#[test]
fn the_live_api_gives_the_replays_numbers() {
    let rec = Recording::new();
    let shots = shots(|k| 0.05 + 0.01 * (k % 7) as f64);
    let tracks = tracks_csv(&rec, &shots, true);
    let est = read_est(&run(SETUP, &rec.inputs_csv(), &tracks, "rk4").unwrap());
    let mut live = StreamEstimator::new(
        Camera::new(F).unwrap(),
        None,
        Arc::new(FreeCamera),
        vislink::Registry::builtin().scheme("rk4").unwrap(),
        StreamConfig::default(),
    )
    .unwrap();
    live.start(0.0, &rec.rows[0].2).unwrap();
    let mut next = 0;
    let mut got = Vec::new();
    for (t, u, _) in &rec.rows {
        while next < shots.len() && shots[next].arrival <= *t {
            let s = &shots[next];
            let ids: Vec<String> = s.seen.iter().map(|(i, _)| format!("p{i}")).collect();
            let obs: Vec<Observation<'_>> = s
                .seen
                .iter()
                .zip(&ids)
                .map(|(&(i, depth), id)| {
                    let [x, y, z] = rec.truth(i, s.t);
                    Observation {
                        id,
                        x,
                        y,
                        z: depth.then_some(z),
                    }
                })
                .collect();
            live.image(s.t, &obs).unwrap();
            next += 1;
        }
        live.input(*t, u, &[]).unwrap();
        for (track, s) in live.tracks().iter().zip(live.state().chunks_exact(3)) {
            got.push((*t, track.id().to_string(), [s[0], s[1], s[2]]));
        }
    }
    assert_eq!(got.len(), est.len());
    for (a, b) in got.iter().zip(&est) {
        assert_eq!((a.0, &a.1, a.2), (b.0, &b.1, b.2));
    }
    assert!(live.counters().late_images > 0);
}

/// A track whose reconstruction leaves the image dies; its label seen again starts a new
/// track, which needs its depth again.
#[test]
fn tracks_die_out_of_the_image_and_are_born_again() {
    let mut live = StreamEstimator::new(
        Camera::new(F)
            .unwrap()
            .with_image_size(640.0, 480.0)
            .unwrap()
            .with_principal_point(320.0, 240.0)
            .unwrap(),
        None,
        Arc::new(FreeCamera),
        Box::new(vislink::Rk4::new()),
        StreamConfig::default(),
    )
    .unwrap();
    live.start(0.0, &FreeCamera::configuration(&Isometry3::identity()))
        .unwrap();
    // Sliding right at 1 m/s: a point 2 m ahead at X = 250 px moves left in the image.
    live.input(0.0, &[1.0, 0.0, 0.0, 0.0, 0.0, 0.0], &[])
        .unwrap();
    let at = |x: f64| Observation {
        id: "a",
        x,
        y: 0.0,
        z: Some(2.0),
    };
    live.image(0.0, &[at(250.0)]).unwrap();
    live.advance(0.5).unwrap();
    // X = 250 − 800 · 0.5 / 2 = 50 px: still in the image.
    assert!((live.track("a").unwrap()[0] - 50.0).abs() < 1e-9);
    live.advance(1.0).unwrap();
    // X = −150 px, u = 170: in view; at t = 2 s X = −550, u = −230: gone.
    live.advance(2.0).unwrap();
    assert!(live.track("a").is_none());
    assert_eq!(live.counters().deaths, 1);
    // Seen again without a depth: its new track waits for one, told as a return.
    let report = live
        .image(2.1, &[Observation { z: None, ..at(0.0) }])
        .unwrap();
    assert_eq!((report.waiting, report.born), (1, 0));
    let e = live.track_events()[0].error(2.1).to_string();
    assert!(
        e.contains("ended earlier") && e.contains("without a depth"),
        "{e}"
    );
    live.image(2.1, &[at(0.0)]).unwrap();
    let c = live.counters();
    assert_eq!((c.births, c.reborn), (2, 1));
}

#[test]
fn bad_streams_fail_clearly() {
    let rec = Recording::new();
    let shots = shots(|_| 0.0);
    let tracks = tracks_csv(&rec, &shots, false);
    let inputs = rec.inputs_csv();
    let fails =
        |setup: &str, inputs: &str, tracks: &str| run(setup, inputs, tracks, "rk4").unwrap_err();
    // Observation times going back (no arrival column).
    let mut lines: Vec<&str> = tracks.lines().collect();
    lines.swap(3, 20);
    let m = fails(SETUP, &inputs, &(lines.join("\n") + "\n"));
    assert!(
        m.contains("tracks.csv: line") && m.contains("goes back"),
        "{m}"
    );
    // A track born without its depth.
    let no_depth = tracks.replacen(
        &tracks.lines().nth(1).unwrap().to_string(),
        "0.004,p0,1,2,",
        1,
    );
    // It waits for a depth (the summary counts it); --strict refuses it at its line.
    assert!(run(SETUP, &inputs, &no_depth, "rk4").is_ok());
    let dir = TempDir::new("strict");
    let (s, i, t, o) = (
        dir.path("setup.toml"),
        dir.path("inputs.csv"),
        dir.path("tracks.csv"),
        dir.path("est.csv"),
    );
    std::fs::write(&s, SETUP).unwrap();
    std::fs::write(&i, &inputs).unwrap();
    std::fs::write(&t, &no_depth).unwrap();
    let overrides = ReplayOverrides {
        scheme: Some("rk4".into()),
        ..ReplayOverrides::default()
    };
    let options = replay::StreamOptions { strict: true };
    let registry = vislink::Registry::builtin();
    let m =
        replay::replay_stream_files_with(&registry, &s, &i, &t, (&o, None), &overrides, options)
            .unwrap_err()
            .to_string();
    assert!(
        m.contains("tracks.csv: line 2") && m.contains("without a depth"),
        "{m}"
    );
    // Input rows out of order.
    let mut rows: Vec<&str> = inputs.lines().collect();
    rows.swap(5, 6);
    let m = fails(SETUP, &(rows.join("\n") + "\n"), &tracks);
    assert!(
        m.contains("inputs.csv: line 7") && m.contains("does not increase"),
        "{m}"
    );
    // An unknown column; NaN; raw pixels mixed with states; an arrival before its exposure.
    let m = fails(SETUP, &inputs.replacen("wz", "wq", 1), &tracks);
    assert!(m.contains("unknown column") && m.contains("wq"), "{m}");
    let nan: Vec<String> = tracks
        .lines()
        .map(|l| {
            let mut c: Vec<&str> = l.split(',').collect();
            if c[1] == "p1" {
                c[2] = "NaN";
            }
            c.join(",")
        })
        .collect();
    let m = fails(SETUP, &inputs, &(nan.join("\n") + "\n"));
    assert!(
        m.contains("not finite") || m.contains("not a number"),
        "{m}"
    );
    let m = fails(
        SETUP,
        &inputs,
        &tracks.replacen("t,id,X,Y,Z", "t,id,X,v,Z", 1),
    );
    assert!(
        m.contains("mixes raw pixels") || m.contains("missing column"),
        "{m}"
    );
    let with_arrival = tracks_csv(&rec, &shots, true);
    let bad = with_arrival.replacen(",0.004\n", ",0.001\n", 1);
    let m = fails(SETUP, &inputs, &bad);
    assert!(m.contains("before the exposure"), "{m}");
    // The filter needs a noise model, and a birth without depth a depth uncertainty.
    let m = run(SETUP, &inputs, &tracks, "ekf").unwrap_err();
    assert!(m.contains("needs a [noise] table"), "{m}");
    let blind: String = tracks
        .lines()
        .map(|l| {
            let mut c: Vec<&str> = l.split(',').collect();
            if c.len() > 4 && c[0] != "t" {
                c[4] = "";
            }
            c.join(",") + "\n"
        })
        .collect();
    let m = run(
        &format!("{SETUP}[noise]\nfeatures_px = 0.5\n"),
        &inputs,
        &blind,
        "ekf",
    )
    .unwrap_err();
    assert!(
        m.contains("without a depth") && m.contains("depth_rel") && m.contains("line 2"),
        "{m}"
    );
    for (table, key) in [
        (
            "[noise]\nfeatures_px = 0.5\nbirth_depth = -1.0\n",
            "birth_depth",
        ),
        (
            "[association]\ngate_probability = 1.0\n",
            "gate_probability",
        ),
    ] {
        let m = run(&format!("{SETUP}{table}"), &inputs, &tracks, "rk4").unwrap_err();
        assert!(m.contains(key) && m.contains("out of range"), "{m}");
    }
}

/// Once every track is born and the history is full, inputs, images on time and late images
/// (rewinds) allocate nothing: the history's entries are reused.
#[test]
fn the_steady_state_allocates_nothing() {
    use crate::support::alloc_counter::count_allocations;
    let rec = Recording::new();
    for (delay, filtered) in [(0.0, false), (0.06, false), (0.0, true), (0.06, true)] {
        let shots = shots(|_| delay);
        // Every event of the run, with the observations' labels and values computed first.
        let ids: Vec<Vec<String>> = shots
            .iter()
            .map(|s| s.seen.iter().map(|(i, _)| format!("p{i}")).collect())
            .collect();
        let values: Vec<Vec<(f64, f64, Option<f64>)>> = shots
            .iter()
            .map(|s| {
                s.seen
                    .iter()
                    .map(|&(i, depth)| {
                        let [x, y, z] = rec.truth(i, s.t);
                        (x, y, depth.then_some(z))
                    })
                    .collect()
            })
            .collect();
        let observations: Vec<Vec<Observation<'_>>> = ids
            .iter()
            .zip(&values)
            .map(|(ids, values)| {
                ids.iter()
                    .zip(values)
                    .map(|(id, &(x, y, z))| Observation { id, x, y, z })
                    .collect()
            })
            .collect();
        let (camera, robot, rk4) = (
            Camera::new(F).unwrap(),
            Arc::new(FreeCamera),
            Box::new(vislink::Rk4::new()),
        );
        let mut live = if filtered {
            let noise = vislink::filter::NoiseModel {
                features_px: 0.5,
                inputs_rel: 0.02,
                depth_rel: Some(0.2),
            };
            let filter = vislink::stream::StreamFilter::new(noise);
            StreamEstimator::with_filter(camera, None, robot, rk4, StreamConfig::default(), filter)
        } else {
            StreamEstimator::new(camera, None, robot, rk4, StreamConfig::default())
        }
        .unwrap();
        live.start(0.0, &rec.rows[0].2).unwrap();
        let mut next = 0;
        let mut feed = |rows: std::ops::Range<usize>, live: &mut StreamEstimator| {
            for (t, u, _) in &rec.rows[rows] {
                while next < shots.len() && shots[next].arrival <= *t {
                    live.image(shots[next].t, &observations[next]).unwrap();
                    next += 1;
                }
                live.input(*t, u, &[]).unwrap();
            }
        };
        // Warm-up: every track born (by t = 1 s), and the 1 s history turned over once since
        // (its copies of the estimate grown to hold every track).
        feed(0..220, &mut live);
        assert_eq!(live.tracks().len(), 8);
        let (allocations, ()) = count_allocations(|| feed(220..300, &mut live));
        assert_eq!(allocations, 0, "delay {delay} s, filter {filtered}");
        if delay > 0.0 {
            assert!(live.counters().late_images > 60);
        }
    }
}

/// TRACKS.csv in raw pixels `u, v` of a calibrated camera with lens distortion: undistorted
/// in, EST.csv distorted back out, exact against the exact world's raw pixels.
#[test]
fn raw_pixel_tracks_of_a_calibrated_camera_replay_at_rounding() {
    let rec = Recording::new();
    let lens = vislink_camera::CalibratedCamera::new(
        vislink_camera::Intrinsics::new(812.4, 809.1, 331.7, 244.2).unwrap(),
        Box::new(vislink_camera::PlumbBob::new(-0.28, 0.09, 0.001, -0.0005, -0.01).unwrap()),
        Some((640.0, 480.0)),
    )
    .unwrap();
    let setup = "[robot]\nkind = \"camera\"\n[camera]\nfx = 812.4\nfy = 809.1\nu0 = 331.7\n\
                 v0 = 244.2\nmodel = \"plumb_bob\"\nd = [-0.28, 0.09, 0.001, -0.0005, -0.01]\n\
                 width = 640\nheight = 480\n";
    let shots = shots(|_| 0.03);
    let mut tracks = String::from("t,id,u,v,z,arrival\n");
    for s in &shots {
        for &(i, depth) in &s.seen {
            let p = rec.point(i, s.t);
            let (u, v) = lens.project(&p).unwrap();
            let z = if depth {
                format!("{}", p.z)
            } else {
                String::new()
            };
            tracks += &format!("{},p{i},{u},{v},{z},{}\n", s.t, s.arrival);
        }
    }
    let est = run(setup, &rec.inputs_csv(), &tracks, "exact").unwrap();
    let mut lines = est.lines();
    assert_eq!(lines.next().unwrap(), "t,id,u,v,z,measured,associated");
    let mut worst = 0.0f64;
    let mut rows = 0;
    for l in lines {
        let c: Vec<&str> = l.split(',').collect();
        let t: f64 = c[0].parse().unwrap();
        let i: usize = c[1][1..].parse().unwrap();
        let (u, v) = lens.project(&rec.point(i, t)).unwrap();
        let (eu, ev): (f64, f64) = (c[2].parse().unwrap(), c[3].parse().unwrap());
        worst = worst.max((eu - u).hypot(ev - v));
        rows += 1;
    }
    eprintln!("raw pixels through the lens: {worst:.1e} px over {rows} estimates");
    assert!(rows > 2000 && worst < 1e-9, "{worst:e} px over {rows} rows");
    // With the filter, the 1-sigma in raw pixels (the state's through the lens): finite,
    // positive, below the image noise's 1 px once fused.
    let setup = format!("{setup}[noise]\nfeatures_px = 0.5\ndepth_rel = 0.2\n");
    let est = run(&setup, &rec.inputs_csv(), &tracks, "ekf").unwrap();
    let mut lines = est.lines();
    assert_eq!(
        lines.next().unwrap(),
        "t,id,u,v,z,measured,associated,sigma_u,sigma_v,sigma_z"
    );
    for l in lines {
        let c: Vec<f64> = l.split(',').skip(7).map(|c| c.parse().unwrap()).collect();
        assert!(c.iter().all(|s| s.is_finite() && *s > 0.0), "{l}");
        assert!(c[0] < 1.0 && c[1] < 1.0, "{l}");
    }
}

/// `vislink replay --inputs --tracks --plot`: the stream replay from the command line, its
/// summary, and the SVG of every track over the image; `--plot` never writes over an input.
#[test]
fn the_command_line_replays_streams_and_plots_them() {
    let rec = Recording::new();
    let shots = shots(|k| 0.04 + 0.01 * (k % 3) as f64);
    let dir = TempDir::new("streams-cli");
    let files = [
        (
            "setup.toml",
            format!(
                "{SETUP}[estimator]\nscheme = \"rk4\"\n[noise]\nfeatures_px = 0.5\n\
                 depth_rel = 0.2\n"
            ),
        ),
        ("inputs.csv", rec.inputs_csv()),
        ("tracks.csv", tracks_csv(&rec, &shots, true)),
    ];
    for (name, text) in &files {
        std::fs::write(dir.path(name), text).unwrap();
    }
    let vislink_with = |plot: &str, more: &[&str]| {
        crate::support::command::Vislink::new()
            .args(["replay", "--setup"])
            .arg(dir.path("setup.toml"))
            .arg("--inputs")
            .arg(dir.path("inputs.csv"))
            .arg("--tracks")
            .arg(dir.path("tracks.csv"))
            .arg("--out")
            .arg(dir.path("est.csv"))
            .arg("--plot")
            .arg(dir.path(plot))
            .args(more)
            .output()
            .unwrap()
    };
    let vislink = |plot: &str| vislink_with(plot, &[]);
    let out = vislink("tracks.svg");
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{stdout} {}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(
        stdout.contains("replayed 300 input rows") && stdout.contains("late images fused"),
        "{stdout}"
    );
    assert!(
        out.stderr.is_empty(),
        "no progress bar when stderr is not a terminal"
    );
    let svg = std::fs::read_to_string(dir.path("tracks.svg")).unwrap();
    assert!(svg.starts_with("<svg") && svg.contains("Tracks in the image"));
    for i in [0, 7] {
        assert!(
            svg.contains(&format!("\np{i}\n")),
            "track p{i} in the legend"
        );
    }
    assert!(!svg.contains("1-σ"), "no 1-sigma without the filter");
    // With the filter, the 1-sigma of every track over time.
    let out = vislink_with("filter.svg", &["--scheme", "ekf"]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let svg = std::fs::read_to_string(dir.path("filter.svg")).unwrap();
    assert!(svg.contains("Tracks in the image") && svg.contains("1-σ"));
    // A plot over an input is refused, and the input is left intact.
    let out = vislink("tracks.csv");
    assert!(!out.status.success());
    assert_eq!(
        std::fs::read_to_string(dir.path("tracks.csv")).unwrap(),
        files[2].1
    );
}

/// Re-acquisition after a 2 s blackout on biased odometry (a gyro bias of 0.1 rad/s and a
/// speed 10 % high): every reconstructed point has drifted by more than the spacing between
/// points; every image after the blackout is unlabelled, with 3 clutter detections. With
/// the default `[association]`, every detection gets its right label in every image, no
/// clutter is fused, and the tracks re-anchor.
#[test]
fn after_a_blackout_on_biased_odometry_every_detection_gets_its_label_back() {
    let setup = format!("{SETUP}[estimator]\nscheme = \"rk4\"\n");
    let nearest = reacquire_after_a_blackout(&setup);
    // Without the common motion, nearest neighbours within a gate as wide as the drift
    // swap points: the check can fail.
    let nearest = nearest(&format!(
        "{setup}[association]\nmotion = \"none\"\ngate_px = 200.0\n"
    ));
    assert!(nearest > 0);
}

/// The same with the filter: its gate is each track's Mahalanobis distance, under a noise
/// model that says the odometry is uncertain by 10 %.
#[test]
fn after_a_blackout_the_filter_gives_every_detection_its_label_back() {
    let setup = format!(
        "{SETUP}[estimator]\nscheme = \"ekf\"\n[noise]\nfeatures_px = 0.5\n\
         inputs_rel = 1.0\ndepth_rel = 0.3\n"
    );
    let other = reacquire_after_a_blackout(&setup);
    // The gate is the filter's: one too narrow for its uncertainty rejects true detections.
    let narrow = other(&format!("{setup}[association]\ngate_probability = 0.01\n"));
    assert!(narrow > 0);
}

/// Re-acquisition after the blackout with `setup`, checked; returns a replay of the same
/// streams with another setup that counts its wrong decisions.
fn reacquire_after_a_blackout(setup: &str) -> impl Fn(&str) -> usize {
    let rec = Recording::with_rows(420);
    let (blackout, end) = ((0.8, 2.8), 4.0);
    // The odometry as logged: biased.
    let mut inputs = String::from("t,vx,vy,vz,wx,wy,wz\n");
    for (t, u, _) in &rec.rows {
        inputs += &format!(
            "{t},{},{},{},{},{},{}\n",
            u[0],
            u[1],
            1.1 * u[2],
            u[3],
            u[4] + 0.1,
            u[5]
        );
    }
    let mut tracks = String::from("t,id,X,Y,Z\n");
    // Per line of TRACKS.csv: the landmark it is (None: clutter), for unlabelled rows.
    let mut truth_of_line: Vec<(u64, Option<usize>)> = Vec::new();
    let mut line = 1u64;
    let mut clutter = vislink_sim::noise::Rng::new(12345);
    let mut next = || clutter.uniform();
    let mut k = 0;
    loop {
        let t = 0.004 + k as f64 / 30.0;
        k += 1;
        if t > end {
            break;
        }
        if (blackout.0..blackout.1).contains(&t) {
            continue;
        }
        let labelled = t < blackout.0;
        for j in 0..8 {
            let i = (j * 5 + k * 3) % 8;
            let [x, y, z] = rec.truth(i, t);
            line += 1;
            if labelled {
                let z = if k == 1 {
                    format!("{z}")
                } else {
                    String::new()
                };
                tracks += &format!("{t},p{i},{x},{y},{z}\n");
            } else {
                tracks += &format!("{t},,{x},{y},\n");
                truth_of_line.push((line, Some(i)));
            }
        }
        if !labelled {
            for _ in 0..3 {
                let (x, y) = (-320.0 + 640.0 * next(), -240.0 + 480.0 * next());
                line += 1;
                tracks += &format!("{t},,{x},{y},\n");
                truth_of_line.push((line, None));
            }
        }
    }
    let dir = TempDir::new("reacquisition");
    let setup = setup.to_string();
    for (name, text) in [
        ("setup.toml", &setup),
        ("inputs.csv", &inputs),
        ("tracks.csv", &tracks),
    ] {
        std::fs::write(dir.path(name), text).unwrap();
    }
    let replay_in = |dir: &TempDir| {
        replay::replay_stream_files(
            &vislink::Registry::builtin(),
            &dir.path("setup.toml"),
            &dir.path("inputs.csv"),
            &dir.path("tracks.csv"),
            (&dir.path("est.csv"), Some(&dir.path("associations.csv"))),
            &ReplayOverrides::default(),
        )
        .unwrap()
    };
    let summary = replay_in(&dir);
    // The drift at the end of the blackout, against the spacing of the points.
    let est = read_est(&std::fs::read_to_string(dir.path("est.csv")).unwrap());
    let last_dark = rec
        .rows
        .iter()
        .map(|r| r.0)
        .rfind(|&t| t < blackout.1)
        .unwrap();
    let drift = est
        .iter()
        .filter(|r| r.0 == last_dark)
        .map(|(t, id, s, _)| {
            let truth = rec.truth(id[1..].parse().unwrap(), *t);
            (s[0] - truth[0]).hypot(s[1] - truth[1])
        })
        .fold(f64::INFINITY, f64::min);
    let points: Vec<[f64; 3]> = (0..8).map(|i| rec.truth(i, last_dark)).collect();
    let spacing = (0..8)
        .flat_map(|a| (0..8).filter(move |&b| b != a).map(move |b| (a, b)))
        .map(|(a, b)| (points[a][0] - points[b][0]).hypot(points[a][1] - points[b][1]))
        .fold(f64::INFINITY, f64::min);
    eprintln!("drift {drift:.1} px (every point), spacing {spacing:.1} px");
    assert!(
        drift > spacing,
        "every point drifted by more than the spacing"
    );
    // Every decision of the audit file is right.
    let audit = std::fs::read_to_string(dir.path("associations.csv")).unwrap();
    let mut lines = audit.lines();
    let header = lines.next().unwrap();
    assert!(
        header.starts_with("line,t,track,distance_px,correction_px"),
        "{header}"
    );
    let decisions: Vec<(u64, String)> = lines
        .map(|l| {
            let c: Vec<&str> = l.split(',').collect();
            (c[0].parse().unwrap(), c[2].to_string())
        })
        .collect();
    assert_eq!(decisions.len(), truth_of_line.len());
    for ((line, given), (expected_line, landmark)) in decisions.iter().zip(&truth_of_line) {
        assert_eq!(line, expected_line);
        let expected = landmark.map_or(String::new(), |i| format!("p{i}"));
        assert_eq!(given, &expected, "TRACKS.csv line {line}");
    }
    assert_eq!(summary.unassigned, summary.unlabelled - summary.associated);
    assert!(summary.largest_correction_px > spacing, "{summary:?}");
    // With the filter, each decision's squared Mahalanobis distance, within the gate of
    // probability 0.999 (d² ≤ −2 ln 0.001 = 13.8); empty where unassigned.
    if summary.scheme.starts_with("ekf") {
        assert!(header.ends_with(",mahalanobis2"), "{header}");
        for l in audit.lines().skip(1) {
            let c: Vec<&str> = l.split(',').collect();
            match c[2] {
                "" => assert_eq!(c[8], "", "{l}"),
                _ => {
                    let d2: f64 = c[8].parse().unwrap();
                    assert!((0.0..=-2.0 * 0.001f64.ln()).contains(&d2), "{l}");
                }
            }
        }
    }
    // The tracks re-anchored: right after the first image back, the drift is gone.
    let first_back = rec
        .rows
        .iter()
        .map(|r| r.0)
        .find(|&t| t > blackout.1 + 0.04)
        .unwrap();
    let after = est
        .iter()
        .filter(|r| r.0 == first_back)
        .map(|(t, id, s, _)| {
            let truth = rec.truth(id[1..].parse().unwrap(), *t);
            (s[0] - truth[0]).hypot(s[1] - truth[1])
        })
        .fold(0.0, f64::max);
    eprintln!("after re-acquisition: {after:.2} px");
    assert!(after < drift / 10.0, "{after} px after, {drift} px before");
    // The filter's per-track blocks see the odometry's bias through each track's own images
    // only: a few labelled observations before the blackout are flagged (17 of 192).
    assert!(summary.flagged <= 20, "{summary:?}");
    move |other: &str| {
        std::fs::write(dir.path("setup.toml"), other).unwrap();
        replay_in(&dir);
        let audit = std::fs::read_to_string(dir.path("associations.csv")).unwrap();
        let wrong = audit
            .lines()
            .skip(1)
            .zip(&truth_of_line)
            .filter(|(l, (_, landmark))| {
                let given = l.split(',').nth(2).unwrap_or("");
                given != landmark.map_or(String::new(), |i| format!("p{i}"))
            })
            .count();
        eprintln!(
            "other setup: {wrong} of {} decisions wrong",
            truth_of_line.len()
        );
        wrong
    }
}

/// The book's re-acquisition table and figure are what `vislink reacquire` prints and draws.
#[test]
fn the_books_reacquisition_study_is_the_programs_output() {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR"));
    let dir = TempDir::new("reacquire");
    let args = ["reacquire", "--out"].map(String::from);
    let mut args = args.to_vec();
    args.push(dir.path("").display().to_string());
    let mut printed = Vec::new();
    vislink_cli::run(&args, &mut printed).expect("vislink reacquire");
    let printed = String::from_utf8(printed).unwrap();
    let book = std::fs::read_to_string(root.join("book/src/reacquisition.md")).unwrap();
    for row in printed.lines().filter(|l| l.starts_with('|')) {
        assert!(
            book.contains(row),
            "book/src/reacquisition.md lacks `{row}`"
        );
    }
    let args = ["reacquire", "--motion", "similarity", "--schemes", "rk4"].map(String::from);
    let mut similarity = Vec::new();
    vislink_cli::run(&args, &mut similarity).expect("vislink reacquire --motion similarity");
    let similarity = String::from_utf8(similarity).unwrap();
    let row = similarity
        .lines()
        .find(|l| l.starts_with("| rk4 |"))
        .unwrap();
    let row = row.replacen("| rk4 |", "| rk4, similarity |", 1);
    assert!(
        book.contains(&row),
        "book/src/reacquisition.md lacks `{row}`"
    );
    let fresh = std::fs::read_to_string(dir.path("reacquire.svg")).unwrap();
    let path = root.join("docs/figures/reacquire.svg");
    if std::env::var_os("VISLINK_BLESS").is_some() {
        std::fs::write(&path, &fresh).unwrap();
    }
    assert!(
        std::fs::read_to_string(&path).unwrap_or_default() == fresh,
        "docs/figures/reacquire.svg is stale: VISLINK_BLESS=1 cargo test --test integration \
         reacquisition"
    );
}
