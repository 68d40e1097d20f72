//! Replay (architecture, "Replay format"): a simulated log replayed gives exactly the
//! reconstruction of the library's own `Estimator` fed the same inputs; the example in
//! `scenarios/replay-example/` is up to date; a very long log replays with flat memory; bad
//! input is refused with the file, line and column.

mod bad_input;
mod calibrated;
mod ekf;

use crate::support::alloc_counter::count_allocations;
use nalgebra::Point3;
use std::io::Read;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicUsize, Ordering};
use vislink::registry::schemes;
use vislink::{Camera, Estimator, EstimatorConfig, FreeCamera, Kinematics, Points, Reconstructor};
use vislink_replay::{self as replay, LogWriter, ReplayOverrides, ReplaySetup};
use vislink_sim::convergence;
use vislink_sim::world::World;

/// A fresh, empty folder under the system's temporary folder, removed on drop.
pub(crate) struct TempDir(PathBuf);

impl TempDir {
    pub(crate) fn new(tag: &str) -> Self {
        static COUNTER: AtomicUsize = AtomicUsize::new(0);
        let n = COUNTER.fetch_add(1, Ordering::Relaxed);
        let dir =
            std::env::temp_dir().join(format!("vislink-replay-{tag}-{}-{n}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        TempDir(dir)
    }

    pub(crate) fn path(&self, name: &str) -> PathBuf {
        self.0.join(name)
    }

    /// Names of the files in the folder, sorted.
    pub(crate) fn files(&self) -> Vec<String> {
        let mut names: Vec<String> = std::fs::read_dir(&self.0)
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        names.sort();
        names
    }
}

impl Drop for TempDir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

/// A simulated recording: the exact state at every row, the inputs held after it, the
/// row's period, and which cells the log shows.
struct Recording {
    kinematics: Arc<dyn Kinematics>,
    camera: Camera,
    /// `t_r`.
    times: Vec<f64>,
    /// Inputs held from `t_r` to `t_{r+1}` (the last row's are not used).
    inputs: Vec<Vec<f64>>,
    /// The robot's exact configuration at `t_r`.
    configurations: Vec<Vec<f64>>,
    /// The exact `(X, Y, z)` of every landmark at `t_r`.
    truth: Vec<Vec<f64>>,
}

/// Moves the robot exactly under held inputs over uneven periods and reprojects the
/// landmarks at every row (the world of `vislink_sim::world`).
fn record(
    kinematics: Arc<dyn Kinematics>,
    world: &World,
    start: &[f64],
    steps: &[(Vec<f64>, f64)],
) -> Recording {
    let mut times = vec![0.0];
    let mut configurations = vec![start.to_vec()];
    for (u, dt) in steps {
        let q = configurations.last().unwrap();
        let mut next = vec![0.0; q.len()];
        kinematics.advance(q, u, *dt, &mut next).unwrap();
        configurations.push(next);
        times.push(times.last().unwrap() + dt);
    }
    let truth = configurations
        .iter()
        .zip(&times)
        .map(|(q, &t)| {
            let mut s = vec![0.0; 3 * world.landmarks.len()];
            world.observe(kinematics.as_ref(), q, t, &mut s).unwrap();
            s
        })
        .collect();
    let mut inputs: Vec<Vec<f64>> = steps.iter().map(|(u, _)| u.clone()).collect();
    inputs.push(vec![0.0; kinematics.input_dim()]);
    Recording {
        kinematics,
        camera: world.camera,
        times,
        inputs,
        configurations,
        truth,
    }
}

/// Which cells a row shows: `(X and Y of point i, Z of point i)`.
type Shown = dyn Fn(usize, usize) -> (bool, bool);

/// The log's cells at row `r`: the truth where `shown`, empty elsewhere.
fn cells(rec: &Recording, r: usize, shown: &Shown) -> Vec<Option<f64>> {
    let mut out = Vec::new();
    for (i, s) in rec.truth[r].chunks_exact(3).enumerate() {
        let (xy, z) = shown(r, i);
        out.extend([xy.then_some(s[0]), xy.then_some(s[1]), z.then_some(s[2])]);
    }
    out
}

/// Writes the recording as a LOG.csv for `setup`'s robot.
fn write_log(rec: &Recording, setup: &ReplaySetup, shown: &Shown, logged: &[usize]) -> String {
    let mut w = LogWriter::new(Vec::new(), "log", &setup.robot, rec.truth[0].len() / 3).unwrap();
    for r in 0..rec.times.len() {
        let q: Vec<f64> = logged.iter().map(|&i| rec.configurations[r][i]).collect();
        w.write_row(rec.times[r], &rec.inputs[r], &q, &cells(rec, r, shown))
            .unwrap();
    }
    String::from_utf8(w.finish().unwrap()).unwrap()
}

/// The library's own path, without the replay: an `Estimator` started from row 0, fed each
/// row's inputs over its own period, its logged configuration entries, and each row's
/// measurements (`measure` for a full image, `reanchor` with a mask otherwise). Returns the
/// state after every row and whether the row was a full image. With `reset`, the
/// configuration entries that are not logged are reset to `start` at every row instead of
/// being dead-reckoned.
fn reference(
    rec: &Recording,
    scheme: &str,
    config: EstimatorConfig,
    shown: &Shown,
    logged: &[usize],
    start: &[f64],
    reset: bool,
) -> Vec<(Vec<f64>, bool)> {
    let n = rec.truth[0].len() / 3;
    let mut e = Estimator::new(
        Box::new(Points::new(rec.camera, n)),
        Box::new(rec.kinematics.clone()),
        schemes::by_name(scheme).unwrap(),
        config,
    )
    .unwrap();
    let mut q = start.to_vec();
    for &i in logged {
        q[i] = rec.configurations[0][i];
    }
    e.initialize(rec.times[0], &rec.truth[0], &q).unwrap();
    let mut out = vec![(e.state().to_vec(), true)];
    for r in 1..rec.times.len() {
        e.predict(&rec.inputs[r - 1], rec.times[r] - rec.times[r - 1])
            .unwrap();
        let mut q = if reset {
            start.to_vec()
        } else {
            e.configuration().to_vec()
        };
        for &i in logged {
            q[i] = rec.configurations[r][i];
        }
        e.set_configuration(&q).unwrap();
        let mask: Vec<bool> = (0..3 * n)
            .map(|k| {
                let (xy, z) = shown(r, k / 3);
                if k % 3 == 2 { z } else { xy }
            })
            .collect();
        let full = (0..n).all(|i| shown(r, i).0);
        if full && (0..n).all(|i| !shown(r, i).1) {
            e.measure(&rec.truth[r]).unwrap();
        } else if mask.contains(&true) {
            e.reanchor(&rec.truth[r], &mask).unwrap();
        }
        out.push((e.state().to_vec(), full));
    }
    out
}

/// EST.csv as `(t, state, measured)` rows, checking its header.
fn read_estimates(text: &str, points: usize) -> Vec<(f64, Vec<f64>, bool)> {
    let mut lines = text.lines();
    let mut header = vec!["t".to_string()];
    for i in 1..=points {
        header.extend([format!("X{i}"), format!("Y{i}"), format!("Z{i}")]);
    }
    header.push("measured".into());
    // With an image size, the count of points reconstructed outside the image follows.
    let first = lines.next().unwrap();
    let out_of_view = first.contains(",out_of_view,");
    if out_of_view {
        header.push("out_of_view".into());
    }
    // Then one `measured<i>` per point.
    header.extend((1..=points).map(|i| format!("measured{i}")));
    assert_eq!(first, header.join(","));
    lines
        .map(|l| {
            let mut cells: Vec<&str> = l.split(',').collect();
            assert_eq!(
                cells.len(),
                3 * points + 2 + usize::from(out_of_view) + points,
                "{l}"
            );
            let each = cells.split_off(cells.len() - points);
            assert!(each.iter().all(|c| *c == "0" || *c == "1"), "{l}");
            let all = each.iter().all(|c| *c == "1");
            if out_of_view {
                let count: usize = cells.pop().unwrap().parse().unwrap();
                assert!(count <= points, "{l}");
            }
            let values: Vec<f64> = cells[..cells.len() - 1]
                .iter()
                .map(|c| c.parse().unwrap())
                .collect();
            let measured = match cells[cells.len() - 1] {
                "1" => true,
                "0" => false,
                other => panic!("measured = {other}"),
            };
            // The row is measured exactly when each of its points is.
            assert_eq!(measured, all, "{l}");
            (values[0], values[1..].to_vec(), measured)
        })
        .collect()
}

fn superscout_setup(twist: &str) -> String {
    format!(
        "[robot]\nkind = \"superscout\"\ndx = 0.1\ncx = 0.05\ncy = 0.02\nheight = 0.5\n\n\
         [camera]\nf = 800.0\nprincipal_point = [320.0, 240.0]\nimage_size = [640.0, 480.0]\n\n\
         [estimator]\nscheme = \"rk4\"\nsubsteps = 10\ntwist = \"{twist}\"\n"
    )
}

/// The strong Super-Scout motion of the convergence study, over uneven periods.
fn superscout_recording() -> Recording {
    let m = convergence::strong_superscout_motion().unwrap();
    let periods = [0.5, 0.3, 0.45, 0.2, 0.5, 0.35, 0.5, 0.25];
    let steps: Vec<(Vec<f64>, f64)> = m.inputs.iter().cloned().zip(periods).collect();
    record(m.kinematics.clone(), &m.world, &m.start, &steps)
}

/// Full images on rows 0, 1, 7, 8; lost on rows 2..=5 (the window); row 6 sees only the
/// first three points. Depths on row 0, and point 2's depth again on row 4 (a depth sensor
/// during the blackout).
fn superscout_shown(r: usize, i: usize) -> (bool, bool) {
    let xy = match r {
        2..=5 => false,
        6 => i < 3,
        _ => true,
    };
    (xy, r == 0 || (r == 4 && i == 1))
}

/// Replays `log` with `setup` for every table scheme (each must build) through files, and
/// compares the estimates with the library's own path.
fn round_trip(
    rec: &Recording,
    setup_text: &str,
    shown: &Shown,
    logged: &[usize],
    start: &[f64],
    bound: &dyn Fn(&str) -> (f64, f64),
) -> usize {
    let dir = TempDir::new("round-trip");
    let (setup_path, log_path, out_path) = (
        dir.path("setup.toml"),
        dir.path("log.csv"),
        dir.path("est.csv"),
    );
    std::fs::write(&setup_path, setup_text).unwrap();
    let setup = ReplaySetup::from_file(&setup_path).unwrap();
    std::fs::write(&log_path, write_log(rec, &setup, shown, logged)).unwrap();
    let points = rec.truth[0].len() / 3;
    let mut built = 0;
    for name in schemes::NAMES {
        // Every table scheme builds.
        drop(schemes::by_name(name).unwrap());
        built += 1;
        let overrides = ReplayOverrides {
            scheme: Some(name.into()),
            substeps: Some(8),
            ..Default::default()
        };
        let summary = replay::replay_files(
            &vislink::Registry::builtin(),
            &setup_path,
            &log_path,
            &out_path,
            &overrides,
        )
        .unwrap();
        assert_eq!(summary.rows as usize, rec.times.len());
        assert_eq!(summary.scheme, name);
        assert_eq!(summary.substeps, 8);
        let estimates = read_estimates(&std::fs::read_to_string(&out_path).unwrap(), points);
        let config = EstimatorConfig {
            substeps: 8,
            twist_mode: setup.twist_mode,
        };
        let expected = reference(rec, name, config, shown, logged, start, false);
        // The unlogged configuration (the Super-Scout's x, y, θ; the camera's pose) does not
        // enter the features: resetting it at every row changes nothing for a scheme that
        // keeps no history (a multistep one would only restart its history).
        if ["euler", "rk4", "held-twist", "exact"].contains(&name) {
            let reset = reference(rec, name, config, shown, logged, start, true);
            for (r, (a, b)) in reset.iter().zip(&expected).enumerate() {
                crate::support::assert_close(
                    &format!("{name}: reset, row {r}"),
                    &a.0,
                    &b.0,
                    1e-12,
                    1.0,
                );
            }
        }
        assert_eq!(estimates.len(), expected.len());
        for (r, ((t, state, measured), (exact_state, full))) in
            estimates.iter().zip(&expected).enumerate()
        {
            assert_eq!(*t, rec.times[r], "{name}: t of row {r}");
            assert_eq!(measured, full, "{name}: measured flag of row {r}");
            crate::support::assert_close(
                &format!("{name}: row {r}"),
                state,
                exact_state,
                1e-12,
                1.0,
            );
            // Measured cells come back exactly as logged.
            for (k, (&got, &logged_value)) in state.iter().zip(&rec.truth[r]).enumerate() {
                let (xy, z) = shown(r, k / 3);
                if (k % 3 == 2 && z) || (k % 3 != 2 && xy) {
                    assert_eq!(got, logged_value, "{name}: row {r} cell {k}");
                }
            }
        }
        // The reconstruction is the truth's, to the scheme's accuracy: a loose bound, so
        // that a wrong period or input is caught.
        let (max_px, max_m) = bound(name);
        let worst = estimates
            .iter()
            .enumerate()
            .fold((0.0f64, 0.0f64), |w, (r, (_, s, _))| {
                let e = convergence::state_error(&rec.truth[r], s);
                (w.0.max(e.features_px), w.1.max(e.depth_m))
            });
        println!("{name}: worst {:.3e} px, {:.3e} m", worst.0, worst.1);
        assert!(
            worst.0 < max_px && worst.1 < max_m,
            "{name}: {} px, {} m from the truth",
            worst.0,
            worst.1
        );
        assert_eq!(dir.files(), ["est.csv", "log.csv", "setup.toml"]);
    }
    built
}

#[test]
fn superscout_replay_is_the_estimator_fed_the_same_inputs() {
    let rec = superscout_recording();
    for twist in ["varying", "constant"] {
        let built = round_trip(
            &rec,
            &superscout_setup(twist),
            &superscout_shown,
            &[3],
            &[0.0; 4],
            &|name| match (twist, name) {
                // Holding the twist over a whole row is a modelling error of order Ts.
                ("constant", _) => (40.0, 0.1),
                // First order in the sub-step (8 per row) on this strong motion.
                (_, "euler" | "held-twist") => (5.0, 0.1),
                _ => (1e-3, 1e-5),
            },
        );
        assert_eq!(built, schemes::NAMES.len(), "every scheme replayed");
    }
}

#[test]
fn camera_replay_is_the_estimator_fed_the_same_inputs() {
    let camera = Camera::new(600.0).unwrap();
    let world = World {
        camera,
        calibrated: None,
        landmarks: vec![
            Point3::new(0.3, -0.2, 4.0),
            Point3::new(-0.5, 0.4, 5.0),
            Point3::new(0.1, 0.6, 3.5),
            Point3::new(-0.2, -0.3, 4.5),
        ],
    };
    let steps: Vec<(Vec<f64>, f64)> = [
        ([0.10, 0.05, 0.30, 0.02, -0.05, 0.03], 0.4),
        ([-0.05, 0.10, 0.20, -0.03, 0.04, 0.10], 0.25),
        ([0.20, -0.10, 0.40, 0.05, 0.02, -0.08], 0.5),
        ([0.00, 0.00, 0.10, 0.00, 0.10, 0.00], 0.3),
        ([0.15, 0.05, -0.10, -0.04, -0.02, 0.05], 0.45),
        ([0.05, -0.05, 0.25, 0.02, 0.03, -0.02], 0.35),
    ]
    .iter()
    .map(|(u, dt)| (u.to_vec(), *dt))
    .collect();
    let start = FreeCamera::configuration(&nalgebra::Isometry3::identity()).to_vec();
    let rec = record(Arc::new(FreeCamera), &world, &start, &steps);
    let shown = |r: usize, i: usize| -> (bool, bool) {
        let xy = match r {
            2..=4 => false,
            5 => i.is_multiple_of(2),
            _ => true,
        };
        (xy, r == 0 || (r == 3 && i == 2))
    };
    let setup = "[robot]\nkind = \"camera\"\n\n[camera]\nf = 600.0\n\n\
                 [estimator]\nscheme = \"euler\"\nsubsteps = 3\n";
    let built = round_trip(&rec, setup, &shown, &[], &start, &|name| match name {
        "euler" => (2.0, 5e-3),
        // Restarted every row: 3 RK4 starter steps, then the 4th-order multistep formula.
        "abm4" | "bdf4" => (1e-4, 1e-7),
        _ => (1e-6, 1e-9),
    });
    assert_eq!(built, schemes::NAMES.len(), "every scheme replayed");
}

/// The example of `scenarios/replay-example/`: the strong Super-Scout motion with uneven
/// periods and an image lost over rows 2..=5. Regenerate with
/// `VISLINK_BLESS=1 cargo test --test integration replay::example`.
fn example_files() -> (String, String) {
    let setup_text = format!(
        "# A Super-Scout II replay (generated by tests/replay.rs; see README.md).\n{}",
        superscout_setup("varying")
    );
    let setup = ReplaySetup::from_toml_str(&setup_text, "setup.toml").unwrap();
    let log = write_log(&superscout_recording(), &setup, &superscout_shown, &[3]);
    (setup_text, log)
}

fn example_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios/replay-example")
}

#[test]
fn example_is_up_to_date_and_replays() {
    let (setup, log) = example_files();
    let dir = example_dir();
    if std::env::var_os("VISLINK_BLESS").is_some() {
        std::fs::write(dir.join("setup.toml"), &setup).unwrap();
        std::fs::write(dir.join("log.csv"), &log).unwrap();
    }
    let stale = |name: &str| {
        format!("scenarios/replay-example/{name} is stale: rerun with VISLINK_BLESS=1")
    };
    let committed = std::fs::read_to_string(dir.join("setup.toml")).unwrap();
    assert_eq!(committed, setup, "{}", stale("setup.toml"));
    // The log's numbers come from sines and cosines: compare them to 1e-12, not to the bit.
    let committed = std::fs::read_to_string(dir.join("log.csv")).unwrap();
    assert_eq!(
        committed.lines().count(),
        log.lines().count(),
        "{}",
        stale("log.csv")
    );
    for (a, b) in committed.lines().zip(log.lines()) {
        let (a, b): (Vec<&str>, Vec<&str>) = (a.split(',').collect(), b.split(',').collect());
        assert_eq!(a.len(), b.len(), "{}", stale("log.csv"));
        for (x, y) in a.iter().zip(&b) {
            match (x.parse::<f64>(), y.parse::<f64>()) {
                (Ok(x), Ok(y)) => assert!(
                    (x - y).abs() <= 1e-12 * (1.0 + y.abs()),
                    "{}",
                    stale("log.csv")
                ),
                _ => assert_eq!(x, y, "{}", stale("log.csv")),
            }
        }
    }
    let out = TempDir::new("example");
    let summary = replay::replay_files(
        &vislink::Registry::builtin(),
        &dir.join("setup.toml"),
        &dir.join("log.csv"),
        &out.path("est.csv"),
        &ReplayOverrides::default(),
    )
    .unwrap();
    assert_eq!(
        (summary.rows, summary.measured_rows, summary.points),
        (9, 4, 6)
    );
}

/// A LOG.csv generated on the fly, row by row: nothing is stored. A free camera turning
/// about its optical axis (so the point stays in front of it for ever) and drifting
/// sideways, one point; the image is measured on every tenth row, with its depth (on the
/// first row only with `depths = false`: the filter fuses no depth).
struct GeneratedLog {
    rows: u64,
    next: u64,
    line: Vec<u8>,
    pos: usize,
    depths: bool,
}

impl GeneratedLog {
    fn new(rows: u64, depths: bool) -> Self {
        GeneratedLog {
            rows,
            next: 0,
            line: b"t,vx,vy,vz,wx,wy,wz,X1,Y1,Z1\n".to_vec(),
            pos: 0,
            depths,
        }
    }
}

impl Read for GeneratedLog {
    fn read(&mut self, buf: &mut [u8]) -> std::io::Result<usize> {
        use std::io::Write;
        if self.pos == self.line.len() {
            if self.next == self.rows {
                return Ok(0);
            }
            let r = self.next;
            self.next += 1;
            self.line.clear();
            self.pos = 0;
            let t = r as f64 * 0.01;
            let vx = 0.01 * ((r % 7) as f64 - 3.0);
            write!(self.line, "{t},{vx},0,0,0,0,0.1,")?;
            if r.is_multiple_of(10) {
                let a = 0.001 * r as f64;
                write!(self.line, "{},{},", 50.0 * a.cos(), 50.0 * a.sin())?;
                if r == 0 || self.depths {
                    write!(self.line, "2")?;
                }
            } else {
                write!(self.line, ",,")?;
            }
            self.line.push(b'\n');
        }
        let n = buf.len().min(self.line.len() - self.pos);
        buf[..n].copy_from_slice(&self.line[self.pos..self.pos + n]);
        self.pos += n;
        Ok(n)
    }
}

/// Peak resident set size of this process, KiB (`VmHWM` of /proc/self/status).
fn peak_rss_kib() -> Option<u64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = status.lines().find(|l| l.starts_with("VmHWM:"))?;
    line.split_whitespace().nth(1)?.parse().ok()
}

/// 1,000,000 rows in release; 20,000 in debug (unoptimised, about 7,000 rows/s).
#[cfg(not(debug_assertions))]
const LONG_LOG_ROWS: u64 = 1_000_000;
#[cfg(debug_assertions)]
const LONG_LOG_ROWS: u64 = 20_000;

/// Peak RSS (VmHWM) belongs to the whole process, and the other tests of this binary run in
/// parallel threads beside this one: so the measurement runs in a child process, this same
/// test binary running only this test (selected by name and an environment variable).
#[test]
fn a_long_log_replays_with_flat_memory() {
    const CHILD: &str = "VISLINK_LONG_LOG_CHILD";
    if std::env::var_os(CHILD).is_some() {
        long_log_body();
        return;
    }
    let exe = std::env::current_exe().expect("the test binary");
    let output = std::process::Command::new(exe)
        .args([
            "replay::a_long_log_replays_with_flat_memory",
            "--exact",
            "--nocapture",
            "--test-threads=1",
        ])
        .env(CHILD, "1")
        .output()
        .expect("the child test process runs");
    let stdout = String::from_utf8_lossy(&output.stdout);
    println!("{stdout}");
    assert!(
        output.status.success() && stdout.contains("rows/s"),
        "the long-log child failed:\n{stdout}\n{}",
        String::from_utf8_lossy(&output.stderr)
    );
}

fn long_log_body() {
    // The plain scheme, then the filter (which fuses no later depth).
    for (scheme, depths) in [("rk4", true), ("ekf", false)] {
        long_log(scheme, depths);
    }
}

fn long_log(scheme: &str, depths: bool) {
    let setup = ReplaySetup::from_toml_str(
        &format!(
            "[robot]\nkind = \"camera\"\n[camera]\nf = 800.0\n[estimator]\nscheme = \"{scheme}\"\n\
             substeps = 2\n[noise]\nfeatures_px = 2.0\ninputs_rel = 0.05\n"
        ),
        "generated.toml",
    )
    .unwrap();
    let run = |rows: u64| {
        count_allocations(|| {
            replay::replay(
                &setup,
                &ReplayOverrides::default(),
                GeneratedLog::new(rows, depths),
                "generated.csv",
                std::io::sink(),
                "sink",
            )
        })
    };
    let (small_allocations, small) = run(1_000);
    assert_eq!(small.unwrap().rows, 1_000);
    let before = peak_rss_kib();
    let start = std::time::Instant::now();
    let (allocations, summary) = run(LONG_LOG_ROWS);
    let seconds = start.elapsed().as_secs_f64();
    let after = peak_rss_kib();
    let summary = summary.unwrap();
    assert_eq!(summary.rows, LONG_LOG_ROWS);
    assert_eq!(summary.measured_rows, LONG_LOG_ROWS / 10);
    println!(
        "{scheme}: {LONG_LOG_ROWS} rows in {seconds:.2} s ({:.0} rows/s); peak RSS {before:?} -> {after:?} KiB; \
         {allocations} allocations ({small_allocations} for 1,000 rows)",
        LONG_LOG_ROWS as f64 / seconds
    );
    // No allocation per row: the long log allocates no more than a short one.
    assert!(
        allocations <= small_allocations + 8,
        "{allocations} allocations for {LONG_LOG_ROWS} rows, {small_allocations} for 1,000"
    );
    // The peak RSS comes from /proc (Linux): there it must be read, not skipped.
    #[cfg(target_os = "linux")]
    assert!(
        before.is_some() && after.is_some(),
        "no VmHWM in /proc/self/status"
    );
    if let (Some(before), Some(after)) = (before, after) {
        assert!(
            after.saturating_sub(before) < 8 * 1024,
            "peak RSS grew by {} KiB over {LONG_LOG_ROWS} rows",
            after.saturating_sub(before)
        );
    }
}

/// The arm kind (a UR5-like arm with an eye-in-hand camera): joint velocities as inputs,
/// joint encoders re-anchoring the configuration at every row, uneven rows, a blackout.
#[test]
fn arm_replay_is_the_estimator_fed_the_same_inputs() {
    let motion = crate::arm::arm_motion();
    let steps: Vec<(Vec<f64>, f64)> = motion
        .inputs
        .iter()
        .zip([0.3, 0.2, 0.4, 0.25, 0.35, 0.3, 0.2, 0.3])
        .map(|(u, dt)| (u.clone(), dt))
        .collect();
    let rec = record(
        motion.kinematics.clone(),
        &motion.world,
        &motion.start,
        &steps,
    );
    let shown = |r: usize, _i: usize| -> (bool, bool) { (!(2..=5).contains(&r), r == 0) };
    let setup = format!(
        "[robot]\nkind = \"arm\"\nmodel = \"ur5-like\"\n\n[camera]\nf = {}\n\n\
         [estimator]\nscheme = \"rk4\"\nsubsteps = 4\n",
        motion.world.camera.focal_px()
    );
    let joints: Vec<usize> = (0..motion.start.len()).collect();
    let built = round_trip(
        &rec,
        &setup,
        &shown,
        &joints,
        &motion.start,
        &|name| match name {
            "euler" | "held-twist" => (20.0, 0.05),
            "abm4" | "bdf4" => (1e-3, 1e-5),
            _ => (1e-4, 1e-6),
        },
    );
    assert_eq!(built, schemes::NAMES.len(), "every scheme replayed");
}

/// An arm setup must name a model or give a DH table; both, neither, or an unknown model
/// are refused with the key.
#[test]
fn arm_setups_are_validated() {
    let parse = |robot: &str| {
        ReplaySetup::from_toml_str(
            &format!(
                "[robot]\nkind = \"arm\"\n{robot}\n[camera]\nf = 800.0\n[estimator]\nscheme = \"rk4\"\n"
            ),
            "arm.toml",
        )
    };
    assert!(parse("model = \"ur5-like\"").is_ok());
    assert!(parse("dh = [[0.0, 0.1, 0.3, 0.0], [0.0, 0.0, 0.25, 1.5707963]]\njoints = [\"revolute\", \"prismatic\"]").is_ok());
    let unknown = parse("model = \"puma\"").unwrap_err().to_string();
    assert!(
        unknown.contains("robot.model") && unknown.contains("puma"),
        "{unknown}"
    );
    let neither = parse("").unwrap_err().to_string();
    assert!(neither.contains("dh"), "{neither}");
    let both = parse("model = \"ur5-like\"\ndh = [[0.0, 0.1, 0.3, 0.0]]")
        .unwrap_err()
        .to_string();
    assert!(both.contains("not both"), "{both}");
    let kind = parse("dh = [[0.0, 0.1, 0.3, 0.0]]\njoints = [\"spherical\"]")
        .unwrap_err()
        .to_string();
    assert!(
        kind.contains("robot.joints") && kind.contains("spherical"),
        "{kind}"
    );
}

/// `vislink replay` end to end, as a user runs it: the bundled example replays, the
/// flags override the setup, and a bad log ends with a non-zero exit, a message naming
/// the file, line and column, and no output file.
#[test]
fn the_replay_command_runs_and_refuses_bad_logs() {
    let dir = TempDir::new("cli");
    let example = example_dir();
    let out = dir.path("est.csv");
    let vislink = |args: &[&std::ffi::OsStr]| {
        crate::support::command::Vislink::new()
            .args(args)
            .output()
            .expect("the vislink binary runs")
    };
    let (setup, log) = (example.join("setup.toml"), example.join("log.csv"));
    let ok = vislink(&[
        "replay".as_ref(),
        "--setup".as_ref(),
        setup.as_os_str(),
        "--log".as_ref(),
        log.as_os_str(),
        "--out".as_ref(),
        out.as_os_str(),
        "--scheme".as_ref(),
        "exact".as_ref(),
        "--substeps".as_ref(),
        "1".as_ref(),
    ]);
    let stdout = String::from_utf8_lossy(&ok.stdout);
    assert!(
        ok.status.success(),
        "{stdout}{}",
        String::from_utf8_lossy(&ok.stderr)
    );
    assert!(
        stdout.contains("scheme `exact`") && stdout.contains("1 sub-steps"),
        "{stdout}"
    );
    let estimates = std::fs::read_to_string(&out).unwrap();
    assert!(estimates.starts_with("t,X1,Y1,Z1"), "{estimates}");
    // A log whose third data row has a non-numeric cell.
    let text = std::fs::read_to_string(&log).unwrap();
    let mut lines: Vec<String> = text.lines().map(String::from).collect();
    let mut cells: Vec<String> = lines[3].split(',').map(String::from).collect();
    cells[1] = "fast".into();
    lines[3] = cells.join(",");
    let bad = dir.path("bad.csv");
    std::fs::write(&bad, lines.join("\n") + "\n").unwrap();
    let bad_out = dir.path("bad-est.csv");
    let refused = vislink(&[
        "replay".as_ref(),
        "--setup".as_ref(),
        setup.as_os_str(),
        "--log".as_ref(),
        bad.as_os_str(),
        "--out".as_ref(),
        bad_out.as_os_str(),
    ]);
    let stderr = String::from_utf8_lossy(&refused.stderr);
    assert_eq!(refused.status.code(), Some(1), "{stderr}");
    assert!(
        stderr.contains("bad.csv") && stderr.contains("line 4") && stderr.contains("fast"),
        "{stderr}"
    );
    assert!(!bad_out.exists(), "no half-written output");
    assert_eq!(
        dir.files(),
        vec!["bad.csv".to_string(), "est.csv".to_string()]
    );
}

/// The round trip of issue 7, literally: simulate a scenario (the closed loop of
/// `vislink simulate`), write its log with the features blanked where the camera failed,
/// replay it, and get the simulator's own reconstruction, for every scheme.
#[test]
fn a_simulated_run_replays_to_the_simulators_own_reconstruction() {
    use vislink_sim::scenario::Scenario;
    use vislink_sim::simulate::{self, Method};
    let scenario = Scenario::bundled("blackout").unwrap();
    let dir = TempDir::new("simulated");
    let twist = match scenario.twist_mode {
        vislink::TwistMode::Varying => "varying",
        vislink::TwistMode::Constant => "constant",
    };
    let robot_key = |k| crate::support::bundled_robot_key("blackout", k);
    let setup = format!(
        "[robot]\nkind = \"superscout\"\ndx = {}\ncx = {}\ncy = {}\n\n[camera]\nf = {}\n\n\
         [estimator]\nscheme = \"rk4\"\nsubsteps = {}\ntwist = \"{twist}\"\n",
        robot_key("dx"),
        robot_key("cx"),
        robot_key("cy"),
        scenario.world.camera.focal_px(),
        scenario.substeps
    );
    let setup_path = dir.path("setup.toml");
    std::fs::write(&setup_path, setup).unwrap();
    let n = scenario.world.landmarks.len();
    let mut compared = 0;
    for name in schemes::NAMES {
        let run = simulate::run(&scenario, &Method::Scheme(name.into())).unwrap();
        let trace = &run.trace;
        let col = |c: &str| trace.column(c).unwrap();
        let (t, image, pan) = (col("t"), col("image"), col("pan"));
        let inputs = [col("v"), col("omega"), col("varpi")];
        let mut log = String::from("t,v,omega,varpi,pan");
        for i in 1..=n {
            log += &format!(",X{i},Y{i},Z{i}");
        }
        log.push('\n');
        let rows: Vec<&[f64]> = trace.rows().collect();
        for (r, row) in rows.iter().enumerate() {
            let held = if r + 1 < rows.len() {
                inputs.map(|c| row[c])
            } else {
                [0.0; 3]
            };
            log += &format!(
                "{:?},{:?},{:?},{:?},{:?}",
                row[t], held[0], held[1], held[2], row[pan]
            );
            for i in 1..=n {
                let seen = row[image] == 1.0;
                for axis in ["X", "Y", "Z"] {
                    let v = row[col(&format!("{axis}{i}"))];
                    log += &if seen { format!(",{v:?}") } else { ",".into() };
                }
            }
            log.push('\n');
        }
        let (log_path, out_path) = (dir.path("log.csv"), dir.path("est.csv"));
        std::fs::write(&log_path, log).unwrap();
        let overrides = ReplayOverrides {
            scheme: Some(name.into()),
            substeps: None,
            ..Default::default()
        };
        replay::replay_files(
            &vislink::Registry::builtin(),
            &setup_path,
            &log_path,
            &out_path,
            &overrides,
        )
        .unwrap();
        let estimates = read_estimates(&std::fs::read_to_string(&out_path).unwrap(), n);
        assert_eq!(estimates.len(), rows.len());
        let mut worst: f64 = 0.0;
        for (row, (te, state, measured)) in rows.iter().zip(&estimates) {
            assert_eq!(*te, row[t]);
            assert_eq!(*measured, row[image] == 1.0);
            if row[image] == 0.0 {
                // Without image, the replay's estimate is the simulator's reconstruction.
                for i in 1..=n {
                    for (k, axis) in ["X", "Y", "Z"].iter().enumerate() {
                        let sim = row[col(&format!("{axis}{i}_est"))];
                        let rel = (state[3 * (i - 1) + k] - sim).abs() / sim.abs().max(1.0);
                        worst = worst.max(rel);
                    }
                }
            }
        }
        println!("{name}: replay vs simulator, worst relative difference {worst:e}");
        assert!(worst < 1e-12, "{name}: {worst:e}");
        compared += 1;
    }
    assert_eq!(compared, schemes::NAMES.len());
}

/// A log of image lines `(ρ, θ)` with the planes of their 3D lines replays through the
/// registry's `lines` feature against exact geometry: the lines are moved by the robot's
/// exact motion and reprojected at every row ([`vislink::PlanarLine::state`]), the image is
/// lost after the first row, and the exact solver reproduces the truth at rounding, RK4 to
/// its accuracy on the strong motion.
#[test]
fn a_log_of_lines_replays_against_exact_geometry() {
    use vislink::nalgebra::{Point3, Vector3};
    use vislink::{PlanarLine, Plane};
    let m = convergence::strong_superscout_motion().unwrap();
    let configurations =
        vislink_sim::world::configurations(&m.kinematics, &m.start, &m.inputs, m.period).unwrap();
    // Three 3D lines ahead of the robot (world frame, z up), each on a plane that does not
    // hold the optical centre: a vertical edge, a horizontal one, a slanted one.
    let lines = [
        (Point3::new(5.0, 0.6, 0.2), Vector3::new(0.0, 0.0, 1.0)),
        (Point3::new(6.0, -0.4, 1.1), Vector3::new(0.0, 1.0, 0.0)),
        (Point3::new(5.5, 0.1, 0.4), Vector3::new(0.2, 0.7, 0.5)),
    ];
    let camera = m.world.camera;
    let feature = PlanarLine::new(camera);
    let mut thetas = [0.0; 3];
    let truth: Vec<Vec<f64>> = configurations
        .iter()
        .map(|q| {
            let pose = m.kinematics.camera_pose(q).unwrap();
            let mut state = Vec::new();
            for (k, (p, d)) in lines.iter().enumerate() {
                let (point, direction) = (pose.inverse() * p, pose.inverse() * d);
                // The plane holding the line and the world point 1 m below the line's point
                // shifted sideways: n · x = n · point, written as (a, b, c) · x = 1.
                let off = pose.inverse() * (p + Vector3::new(0.3, -0.5, -1.0));
                let n = direction.cross(&(off - point));
                let plane = n / n.dot(&point.coords);
                let plane = Plane::new(plane.x, plane.y, plane.z);
                let s = feature
                    .state(&point, &direction, &plane, thetas[k])
                    .unwrap();
                thetas[k] = s[1];
                state.extend(s);
            }
            state
        })
        .collect();
    let setup_text = "[robot]\nkind = \"superscout\"\ndx = 0.1\ncx = 0.05\ncy = 0.02\nheight = 0.5\n\n\
        [camera]\nf = 800.0\n\n[feature]\nkind = \"lines\"\n\n[estimator]\nscheme = \"exact\"\nsubsteps = 4\n";
    let setup = ReplaySetup::from_toml_str(setup_text, "setup.toml").unwrap();
    let names: Vec<String> = (1..=3)
        .flat_map(|i| ["rho", "theta", "a", "b", "c"].map(|c| format!("{c}{i}")))
        .collect();
    let lines_feature = setup.feature(&names).unwrap();
    let mut w =
        LogWriter::for_feature(Vec::new(), "log", &setup.robot, lines_feature.as_ref()).unwrap();
    for (r, (q, exact)) in configurations.iter().zip(&truth).enumerate() {
        let u = m.inputs.get(r).cloned().unwrap_or(vec![0.0; 3]);
        let cells: Vec<Option<f64>> = exact.iter().map(|v| (r == 0).then_some(*v)).collect();
        w.write_row(r as f64 * m.period, &u, &[q[3]], &cells)
            .unwrap();
    }
    let log = String::from_utf8(w.finish().unwrap()).unwrap();
    assert!(
        log.starts_with("t,v,omega,varpi,pan,rho1,theta1,a1,b1,c1,rho2"),
        "{log}"
    );
    let largest = |scheme: &str| {
        let overrides = ReplayOverrides {
            scheme: Some(scheme.into()),
            ..Default::default()
        };
        let mut out = Vec::new();
        let summary = replay::replay(
            &setup,
            &overrides,
            log.as_bytes(),
            "log.csv",
            &mut out,
            "est.csv",
        )
        .unwrap();
        assert_eq!(
            (summary.rows, summary.points),
            (configurations.len() as u64, 3)
        );
        let text = String::from_utf8(out).unwrap();
        assert!(text.starts_with("t,rho1,theta1,a1,b1,c1,"), "{text}");
        let mut worst = [0.0f64; 2];
        for (row, exact) in text.lines().skip(1).zip(&truth) {
            let cells: Vec<f64> = row.split(',').map(|c| c.parse().unwrap()).collect();
            for (k, (e, x)) in cells[1..16].iter().zip(exact).enumerate() {
                // ρ in px, θ in rad (a px-equivalent: its error times the image size).
                let scale = if k % 5 == 0 { 1.0 } else { 640.0 };
                if k % 5 < 2 {
                    worst[k % 5] = worst[k % 5].max((e - x).abs() * scale);
                }
            }
        }
        worst
    };
    let exact = largest("exact");
    assert!(
        exact[0] < 1e-9 && exact[1] < 1e-9,
        "exact: ρ {} px, θ {} px",
        exact[0],
        exact[1]
    );
    let rk4 = largest("rk4");
    assert!(
        rk4[0] < 1e-3 && rk4[1] < 1e-3,
        "rk4: ρ {} px, θ {} px",
        rk4[0],
        rk4[1]
    );
    assert!(
        rk4[0] > exact[0],
        "RK4 is not at rounding on the strong motion"
    );
}
