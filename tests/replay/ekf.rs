//! Replay with the Kalman filter (`--scheme ekf`, issue 11): noisy logs generated from the
//! exact truth of a bundled scenario (the simulator's reference run of `blackout`: exact
//! robot motion under held inputs, landmarks reprojected exactly), with 0.5 px of Gaussian
//! noise on every X, Y, 2 % on the inputs, and the image blanked over a window.
//!
//! Judged by geometry and statistics: the filter's reconstruction over the window is closer
//! to the truth than the plain RK4 replay's on the same log; its 1-sigma columns grow through
//! the window and shrink when the image is back; a swapped pair of points is flagged and
//! nothing else is, on that log and on clean ones; the replay's output is the filter of
//! `vislink_filter` driven directly with the same rows.

use super::TempDir;
use std::ops::Range;
use std::sync::OnceLock;
use vislink::filter::{Ekf, EkfConfig, NoiseModel, chi_square_2dof};
use vislink::registry::schemes;
use vislink::{Points, TwistMode};
use vislink_replay::{self as replay, LogWriter, ReplayOverrides, ReplaySetup};
use vislink_sim::noise::Rng;
use vislink_sim::scenario::Scenario;
use vislink_sim::simulate;

/// Rows of the log (6 s of the blackout scenario's 20 ms... 50 ms periods).
const ROWS: usize = 120;
/// The blanked rows (2 s without image).
const WINDOW: Range<usize> = 30..70;
/// Image noise, px, and relative odometry noise.
const FEATURES_PX: f64 = 0.5;
const INPUTS_REL: f64 = 0.02;

/// The exact truth of the first [`ROWS`] rows of the blackout scenario's reference run.
struct Truth {
    scenario: Scenario,
    t: Vec<f64>,
    /// Inputs `v, omega, varpi` held from row `r` to row `r + 1`.
    inputs: Vec<[f64; 3]>,
    pan: Vec<f64>,
    /// `(X_i, Y_i, Z_i)` of every point.
    states: Vec<Vec<f64>>,
}

fn truth() -> &'static Truth {
    static TRUTH: OnceLock<Truth> = OnceLock::new();
    TRUTH.get_or_init(|| {
        let scenario = Scenario::bundled("blackout").unwrap();
        let trace = simulate::reference(&scenario).unwrap().trace;
        let n = scenario.world.landmarks.len();
        let col = |c: &str| trace.column(c).unwrap();
        let rows: Vec<&[f64]> = trace.rows().take(ROWS).collect();
        assert_eq!(rows.len(), ROWS);
        let states = rows
            .iter()
            .map(|row| {
                (1..=n)
                    .flat_map(|i| ["X", "Y", "Z"].map(|a| row[col(&format!("{a}{i}"))]))
                    .collect()
            })
            .collect();
        Truth {
            t: rows.iter().map(|r| r[col("t")]).collect(),
            inputs: rows
                .iter()
                .map(|r| [r[col("v")], r[col("omega")], r[col("varpi")]])
                .collect(),
            pan: rows.iter().map(|r| r[col("pan")]).collect(),
            states,
            scenario,
        }
    })
}

/// The setup of the scenario's robot and camera, with a `[noise]` table if `noise`.
fn setup_text(noise: Option<&str>) -> String {
    let s = &truth().scenario;
    let twist = match s.twist_mode {
        TwistMode::Varying => "varying",
        TwistMode::Constant => "constant",
    };
    let mut text = format!(
        "[robot]\nkind = \"superscout\"\ndx = {}\ncx = {}\ncy = {}\nheight = {}\n\n\
         [camera]\nf = {}\n\n[estimator]\nscheme = \"ekf\"\nsubsteps = {}\ntwist = \"{twist}\"\n",
        crate::support::bundled_robot_key("blackout", "dx"),
        crate::support::bundled_robot_key("blackout", "cx"),
        crate::support::bundled_robot_key("blackout", "cy"),
        crate::support::bundled_robot_key("blackout", "height"),
        s.world.camera.focal_px(),
        s.substeps
    );
    if let Some(noise) = noise {
        text += &format!("\n[noise]\n{noise}\n");
    }
    text
}

fn noise_table() -> String {
    format!("features_px = {FEATURES_PX}\ninputs_rel = {INPUTS_REL}")
}

/// What to do to a log besides the noise.
#[derive(Clone)]
struct Spec {
    seed: u64,
    /// Rows without image.
    window: Range<usize>,
    /// A row where points 1 and 2 swap their X, Y (an image-processing fault).
    swap: Option<usize>,
    /// A row where only the even points are seen.
    partial: Option<usize>,
    /// The first row's depths as a multiple of the true ones.
    depth_scale: f64,
}

impl Spec {
    fn clean(seed: u64) -> Spec {
        Spec {
            seed,
            window: WINDOW,
            swap: None,
            partial: None,
            depth_scale: 1.0,
        }
    }
}

/// One logged row: `t`, the (noisy) inputs, the pan encoder, the cells.
struct LogRow {
    t: f64,
    inputs: [f64; 3],
    pan: f64,
    cells: Vec<Option<f64>>,
}

/// The noisy log of `spec` (rows and text). Depths only on the first row.
fn noisy_log(spec: &Spec, setup: &ReplaySetup) -> (Vec<LogRow>, String) {
    let truth = truth();
    let mut rng = Rng::new(spec.seed);
    let n = truth.states[0].len() / 3;
    let rows: Vec<LogRow> = (0..ROWS)
        .map(|r| {
            let inputs = truth.inputs[r].map(|u| u * (1.0 + INPUTS_REL * rng.normal()));
            let mut cells = Vec::with_capacity(3 * n);
            for (i, p) in truth.states[r].chunks_exact(3).enumerate() {
                let (x, y) = (
                    p[0] + FEATURES_PX * rng.normal(),
                    p[1] + FEATURES_PX * rng.normal(),
                );
                let seen = !spec.window.contains(&r) && (spec.partial != Some(r) || i % 2 == 0);
                cells.extend([
                    seen.then_some(x),
                    seen.then_some(y),
                    (r == 0).then_some(p[2] * spec.depth_scale),
                ]);
            }
            if spec.swap == Some(r) {
                cells.swap(0, 3);
                cells.swap(1, 4);
            }
            LogRow {
                t: truth.t[r],
                inputs,
                pan: truth.pan[r],
                cells,
            }
        })
        .collect();
    let mut w = LogWriter::new(Vec::new(), "log", &setup.robot, n).unwrap();
    for row in &rows {
        w.write_row(row.t, &row.inputs, &[row.pan], &row.cells)
            .unwrap();
    }
    let text = String::from_utf8(w.finish().unwrap()).unwrap();
    (rows, text)
}

/// One row of EST.csv with the filter's columns (plain columns only when `filter` is false).
#[derive(Debug)]
struct Estimate {
    t: f64,
    state: Vec<f64>,
    measured: bool,
    sigma: Vec<f64>,
    fault: bool,
    nis: Option<f64>,
    flagged: usize,
}

fn read_estimates(text: &str, n: usize, filter: bool) -> Vec<Estimate> {
    let mut lines = text.lines();
    let mut header = vec!["t".to_string()];
    for i in 1..=n {
        header.extend([format!("X{i}"), format!("Y{i}"), format!("Z{i}")]);
    }
    header.push("measured".into());
    if filter {
        for i in 1..=n {
            header.extend([
                format!("sigmaX{i}"),
                format!("sigmaY{i}"),
                format!("sigmaZ{i}"),
            ]);
        }
        header.extend(["fault", "nis", "flagged"].map(String::from));
    }
    // With an image size, the count of points reconstructed outside the image follows.
    let first = lines.next().unwrap();
    let out_of_view = first.contains(",out_of_view,");
    if out_of_view {
        header.push("out_of_view".into());
    }
    // Then one `measured<i>` per point.
    header.extend((1..=n).map(|i| format!("measured{i}")));
    assert_eq!(first, header.join(","));
    lines
        .map(|l| {
            let c: Vec<&str> = l.split(',').collect();
            assert_eq!(c.len(), header.len(), "{l}");
            let num = |s: &str| s.parse::<f64>().unwrap();
            let flag = |s: &str| match s {
                "0" => false,
                "1" => true,
                other => panic!("flag {other}"),
            };
            let m = 3 * n + 1;
            Estimate {
                t: num(c[0]),
                state: c[1..m].iter().map(|s| num(s)).collect(),
                measured: flag(c[m]),
                sigma: if filter {
                    c[m + 1..m + 1 + 3 * n].iter().map(|s| num(s)).collect()
                } else {
                    Vec::new()
                },
                fault: filter && flag(c[m + 1 + 3 * n]),
                nis: (filter && !c[m + 2 + 3 * n].is_empty()).then(|| num(c[m + 2 + 3 * n])),
                flagged: if filter {
                    c[m + 3 + 3 * n].parse().unwrap()
                } else {
                    0
                },
            }
        })
        .collect()
}

/// Replays `log` in memory with `scheme`.
fn run(setup: &ReplaySetup, log: &str, scheme: &str) -> (replay::ReplaySummary, String) {
    let mut out = Vec::new();
    let summary = replay::replay(
        setup,
        &ReplayOverrides {
            scheme: Some(scheme.into()),
            substeps: None,
            ..Default::default()
        },
        log.as_bytes(),
        "log.csv",
        &mut out,
        "est.csv",
    )
    .unwrap();
    (summary, String::from_utf8(out).unwrap())
}

/// Root mean square over the points of the image error `|(X, Y) − (X, Y)_true|`, px.
fn image_rms(estimate: &[f64], truth: &[f64]) -> f64 {
    let (sum, n) = estimate
        .chunks_exact(3)
        .zip(truth.chunks_exact(3))
        .fold((0.0, 0), |(s, n), (e, t)| {
            (s + (e[0] - t[0]).powi(2) + (e[1] - t[1]).powi(2), n + 1)
        });
    (sum / n as f64).sqrt()
}

/// Seeds of the statistical tests: 12 in debug builds, 40 in release, or
/// `VISLINK_REPLAY_SEEDS` (e.g. 100 for the figure).
fn seeds() -> u64 {
    std::env::var("VISLINK_REPLAY_SEEDS")
        .ok()
        .and_then(|n| n.parse().ok())
        .unwrap_or(if cfg!(debug_assertions) { 12 } else { 40 })
}

/// (a) Over the blanked window, the filter's reconstruction error is smaller than the plain
/// RK4 replay's on the same noisy log (mean over seeds), and its 1-sigma columns grow
/// through the window and shrink when the image is back.
#[test]
fn the_filter_beats_the_plain_replay_over_the_window_and_its_sigmas_breathe() {
    let truth = truth();
    let setup = ReplaySetup::from_toml_str(&setup_text(Some(&noise_table())), "setup").unwrap();
    let n = truth.states[0].len() / 3;
    let (mut ekf_errors, mut rk4_errors) = (Vec::new(), Vec::new());
    let mut nees = Vec::new();
    for seed in 0..seeds() {
        let (_, log) = noisy_log(&Spec::clean(seed), &setup);
        let (summary, ekf) = run(&setup, &log, "ekf");
        assert_eq!(summary.fault_rows, 0, "seed {seed}");
        let (_, rk4) = run(&setup, &log, "rk4");
        let ekf = read_estimates(&ekf, n, true);
        let rk4 = read_estimates(&rk4, n, false);
        let over_window = |est: &[Estimate]| {
            WINDOW
                .map(|r| image_rms(&est[r].state, &truth.states[r]))
                .sum::<f64>()
                / WINDOW.len() as f64
        };
        ekf_errors.push(over_window(&ekf));
        rk4_errors.push(over_window(&rk4));
        // The filter's errors against its own sigmas over the window (X, Y of every point).
        for r in WINDOW {
            for k in (0..3 * n).filter(|k| k % 3 != 2) {
                let e = ekf[r].state[k] - truth.states[r][k];
                nees.push((e / ekf[r].sigma[k]).powi(2));
            }
        }
        if seed == 0 {
            // Through the window every point's 1-sigma grows, row by row, in X, Y and Z.
            let before = WINDOW.start - 1;
            for r in WINDOW {
                for k in 0..3 * n {
                    let (prev, now) = (ekf[r - 1].sigma[k], ekf[r].sigma[k]);
                    assert!(now > prev, "row {r}, component {k}: sigma {prev} -> {now}");
                }
            }
            let last = WINDOW.end - 1;
            for k in 0..3 * n {
                let (a, b, c) = (
                    ekf[before].sigma[k],
                    ekf[last].sigma[k],
                    ekf[WINDOW.end].sigma[k],
                );
                println!("component {k}: sigma {a:.4} before, {b:.4} at the end, {c:.4} after");
                // Grown over the window; the image back: X, Y shrink to below the image
                // noise (one image fused), the depth does not grow.
                assert!(b > a, "{k}: {a} {b} {c}");
                if k % 3 != 2 {
                    assert!(c < b && c < FEATURES_PX, "{k}: {a} {b} {c}");
                } else {
                    assert!(c <= b, "{k}: {a} {b} {c}");
                }
            }
            assert!(!ekf[WINDOW.start].measured && ekf[WINDOW.end].measured);
        }
    }
    let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len() as f64;
    let (e, p) = (mean(&ekf_errors), mean(&rk4_errors));
    let wins = ekf_errors
        .iter()
        .zip(&rk4_errors)
        .filter(|(a, b)| a < b)
        .count();
    let nees = mean(&nees);
    let p95 = |v: &[f64]| {
        let mut v = v.to_vec();
        v.sort_by(f64::total_cmp);
        v[((0.95 * v.len() as f64).ceil() as usize).clamp(1, v.len()) - 1]
    };
    println!(
        "over the window, {} seeds: ekf {e:.3} px (95th percentile {:.3}), rk4 {p:.3} px \
         ({:.3}); ekf better on {wins}; normalized squared error of the ekf {nees:.2} (1 if \
         its sigmas are right)",
        seeds(),
        p95(&ekf_errors),
        p95(&rk4_errors)
    );
    assert!(e < p, "ekf {e} px, rk4 {p} px");
    // The sigmas describe the errors (a consistent filter gives 1).
    assert!(
        (0.3..3.0).contains(&nees),
        "normalized squared error {nees}"
    );
}

/// (b) Points 1 and 2 swapped on one row: that row, and only that one, has fault = 1 and
/// flagged = 2; clean logs are never flagged at the default false-alarm rate.
#[test]
fn a_swapped_pair_is_flagged_and_clean_logs_are_not() {
    let truth = truth();
    let setup = ReplaySetup::from_toml_str(&setup_text(Some(&noise_table())), "setup").unwrap();
    let n = truth.states[0].len() / 3;
    let swapped = 90;
    let gap = {
        let s = &truth.states[swapped];
        ((s[0] - s[3]).powi(2) + (s[1] - s[4]).powi(2)).sqrt()
    };
    let mut largest_clean_nis: f64 = 0.0;
    for seed in 0..seeds() {
        let spec = Spec {
            swap: Some(swapped),
            ..Spec::clean(seed)
        };
        let (_, log) = noisy_log(&spec, &setup);
        let (summary, text) = run(&setup, &log, "ekf");
        let est = read_estimates(&text, n, true);
        assert_eq!(summary.fault_rows, 1, "seed {seed}");
        for (r, e) in est.iter().enumerate() {
            if r == swapped {
                assert!(e.fault && e.flagged == 2, "seed {seed}: {e:?}");
                assert!(e.nis.unwrap() > chi_square_2dof(1e-6));
            } else {
                assert!(!e.fault && e.flagged == 0, "seed {seed}, row {r}: {e:?}");
            }
        }
        let (_, text) = run(&setup, &noisy_log(&Spec::clean(seed), &setup).1, "ekf");
        for (r, e) in read_estimates(&text, n, true).iter().enumerate() {
            assert!(
                !e.fault && e.flagged == 0,
                "clean seed {seed}, row {r}: {e:?}"
            );
            // No statistic where nothing was measured (the first row starts the filter).
            assert_eq!(e.nis.is_none(), r == 0 || WINDOW.contains(&r), "row {r}");
            largest_clean_nis = largest_clean_nis.max(e.nis.unwrap_or(0.0));
        }
    }
    println!(
        "points 1, 2 are {gap:.1} px apart at row {swapped}: flagged on {} seeds; clean \
         logs: largest per-point NIS {largest_clean_nis:.1} (gate {:.1})",
        seeds(),
        chi_square_2dof(1e-6)
    );
}

/// (c) The replay's filter is `vislink_filter::Ekf` driven directly with the same rows: a
/// wrong initial depth, a partial image, a swapped pair, the blanked window; `ekf` and
/// `ekf:exact`.
#[test]
fn the_replay_is_the_filter_driven_directly() {
    let truth = truth();
    let s = &truth.scenario;
    let table = format!("{}\ndepth_rel = 0.3\nfalse_alarm = 1e-4", noise_table());
    let setup = ReplaySetup::from_toml_str(&setup_text(Some(&table)), "setup").unwrap();
    let n = truth.states[0].len() / 3;
    let spec = Spec {
        seed: 5,
        window: 40..60,
        swap: Some(80),
        partial: Some(20),
        depth_scale: 1.2,
    };
    let (rows, log) = noisy_log(&spec, &setup);
    for (name, predictor) in [("ekf", "rk4"), ("ekf:exact", "exact")] {
        let (summary, text) = run(&setup, &log, name);
        let est = read_estimates(&text, n, true);
        let mut ekf = Ekf::new(
            Box::new(Points::new(s.world.camera, n)),
            Box::new(s.robot.kinematics.clone()),
            schemes::by_name(predictor).unwrap(),
            EkfConfig {
                substeps: s.substeps,
                twist_mode: s.twist_mode,
                gate: chi_square_2dof(1e-4),
                ..EkfConfig::default()
            },
            NoiseModel {
                features_px: FEATURES_PX,
                inputs_rel: INPUTS_REL,
                depth_rel: Some(0.3),
            },
        )
        .unwrap();
        let values = |row: &LogRow| -> (Vec<f64>, Vec<bool>) {
            (
                row.cells.iter().map(|c| c.unwrap_or(0.0)).collect(),
                row.cells.iter().map(Option::is_some).collect(),
            )
        };
        let (v0, _) = values(&rows[0]);
        ekf.initialize(rows[0].t, &v0, &[0.0, 0.0, 0.0, rows[0].pan])
            .unwrap();
        let mut faults = 0;
        for (r, row) in rows.iter().enumerate() {
            let mut report = None;
            if r > 0 {
                ekf.predict(&rows[r - 1].inputs, row.t - rows[r - 1].t)
                    .unwrap();
                let mut q = ekf.configuration().to_vec();
                q[3] = row.pan;
                ekf.set_configuration(&q).unwrap();
                let (v, mask) = values(row);
                if mask.contains(&true) {
                    report = Some(ekf.update(&v, Some(&mask)).unwrap());
                }
            }
            let e = &est[r];
            let what = format!("{name}, row {r}");
            assert_eq!(e.t, row.t, "{what}");
            crate::support::assert_close(&what, &e.state, ekf.state(), 1e-12, 1.0);
            let sigma: Vec<f64> = (0..3 * n).map(|k| ekf.std_dev(k).unwrap()).collect();
            crate::support::assert_close(&what, &e.sigma, &sigma, 1e-12, 1e-3);
            let fault = report.is_some_and(|r| r.fault);
            faults += usize::from(fault);
            assert_eq!(e.fault, fault, "{what}");
            assert_eq!(e.flagged, report.map_or(0, |r| r.flagged), "{what}");
            let nis = report.map(|_| {
                (0..n)
                    .filter(|&i| row.cells[3 * i].is_some())
                    .map(|i| ekf.group_nis()[i])
                    .fold(0.0, f64::max)
            });
            match (e.nis, nis) {
                (Some(a), Some(b)) => assert!((a - b).abs() <= 1e-12 * b.max(1.0), "{what}"),
                (a, b) => assert_eq!(a, b, "{what}"),
            }
        }
        assert_eq!(summary.fault_rows, faults as u64);
        assert!(est[80].fault, "{name}: the swapped row is flagged");
        assert_eq!(summary.evaluations, ekf.evaluations());
        // The depth guessed 20 % wrong is recovered from the motion before the window.
        let depth_error = |r: usize| {
            (0..n)
                .map(|i| {
                    ((est[r].state[3 * i + 2] - truth.states[r][3 * i + 2]).abs())
                        / truth.states[r][3 * i + 2]
                })
                .fold(0.0, f64::max)
        };
        println!(
            "{name}: depth error {:.3} at the start, {:.4} before the window",
            depth_error(0),
            depth_error(spec.window.start - 1)
        );
        assert!(depth_error(spec.window.start - 1) < 0.5 * depth_error(0));
    }
}

/// A plain scheme ignores the `[noise]` table: its EST.csv is byte for byte the one without
/// the table.
#[test]
fn a_plain_scheme_ignores_the_noise_table() {
    let with = ReplaySetup::from_toml_str(&setup_text(Some(&noise_table())), "setup").unwrap();
    let without = ReplaySetup::from_toml_str(&setup_text(None), "setup").unwrap();
    let (_, log) = noisy_log(&Spec::clean(1), &with);
    let (summary, a) = run(&with, &log, "rk4");
    let (_, b) = run(&without, &log, "rk4");
    assert_eq!(a, b);
    assert_eq!(summary.fault_rows, 0);
    assert!(a.starts_with("t,X1,Y1,Z1,") && !a.contains("sigma"));
}

/// The same replay through files and the `vislink replay` command: the filter's columns and
/// the fault count are printed.
#[test]
fn the_replay_command_runs_the_filter() {
    let dir = TempDir::new("ekf-cli");
    let setup_path = dir.path("setup.toml");
    std::fs::write(&setup_path, setup_text(Some(&noise_table()))).unwrap();
    let setup = ReplaySetup::from_file(&setup_path).unwrap();
    let spec = Spec {
        swap: Some(90),
        ..Spec::clean(3)
    };
    let log_path = dir.path("log.csv");
    std::fs::write(&log_path, noisy_log(&spec, &setup).1).unwrap();
    let out = dir.path("est.csv");
    let output = crate::support::command::Vislink::new()
        .arg("replay")
        .arg("--setup")
        .arg(&setup_path)
        .arg("--log")
        .arg(&log_path)
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&output.stdout);
    assert!(output.status.success(), "{stdout}");
    assert!(
        stdout.contains("scheme `ekf`") && stdout.contains("flagged a fault on 1 of 120 rows"),
        "{stdout}"
    );
    let text = std::fs::read_to_string(&out).unwrap();
    let est = read_estimates(&text, truth().states[0].len() / 3, true);
    assert_eq!(est.len(), ROWS);
    assert!(est[90].fault && est[90].flagged == 2);
}

/// No allocation per row with the filter, on ten points with partial images, a blackout and
/// a flagged row: the whole log allocates as much as its first third.
#[test]
fn the_filter_allocates_nothing_per_row() {
    let setup = ReplaySetup::from_toml_str(&setup_text(Some(&noise_table())), "setup").unwrap();
    let spec = Spec {
        swap: Some(90),
        partial: Some(20),
        ..Spec::clean(2)
    };
    let (_, log) = noisy_log(&spec, &setup);
    let lines: Vec<&str> = log.lines().collect();
    let first_third = lines[..=ROWS / 3].join("\n") + "\n";
    let count = |log: &str| {
        let mut out = Vec::with_capacity(1 << 20);
        let (allocations, summary) = crate::support::alloc_counter::count_allocations(|| {
            replay::replay(
                &setup,
                &ReplayOverrides::default(),
                log.as_bytes(),
                "log.csv",
                &mut out,
                "est.csv",
            )
        });
        (allocations, summary.unwrap())
    };
    let (short, summary) = count(&first_third);
    assert_eq!(summary.rows as usize, ROWS / 3);
    let (long, summary) = count(&log);
    assert_eq!((summary.rows as usize, summary.fault_rows), (ROWS, 1));
    println!(
        "{short} allocations for {} rows, {long} for {ROWS}",
        ROWS / 3
    );
    assert_eq!(long, short, "allocations grow with the rows");
}

/// The noisy example of `scenarios/replay-example/` (`noisy-setup.toml`, `noisy-log.csv`):
/// the example's motion and rows (image lost on rows 2..=5, partial on row 6), with 0.5 px
/// of noise on every X, Y and 2 % on the inputs, the first row's depths guessed 10 % too
/// far (`depth_rel = 0.2`), no later depth, and points 1 and 2 swapped on the last row.
/// Regenerate with `VISLINK_BLESS=1 cargo test --test integration replay::ekf::noisy`.
fn noisy_example_files() -> (String, String) {
    let rec = super::superscout_recording();
    let setup_text = format!(
        "# A Super-Scout II replay with noise, for the Kalman filter (generated by\n\
         # tests/replay/ekf.rs; see README.md).\n{}\n[noise]\nfeatures_px = 0.5\n\
         inputs_rel = 0.02\ndepth_rel = 0.2\n",
        super::superscout_setup("varying").replace("\"rk4\"", "\"ekf\"")
    );
    let setup = ReplaySetup::from_toml_str(&setup_text, "noisy-setup.toml").unwrap();
    let n = rec.truth[0].len() / 3;
    let last = rec.times.len() - 1;
    let mut rng = Rng::new(11);
    let mut w = LogWriter::new(Vec::new(), "log", &setup.robot, n).unwrap();
    for r in 0..rec.times.len() {
        let inputs: Vec<f64> = rec.inputs[r]
            .iter()
            .map(|u| u * (1.0 + INPUTS_REL * rng.normal()))
            .collect();
        let mut cells = Vec::new();
        for (i, p) in rec.truth[r].chunks_exact(3).enumerate() {
            let (x, y) = (
                p[0] + FEATURES_PX * rng.normal(),
                p[1] + FEATURES_PX * rng.normal(),
            );
            let seen = match r {
                2..=5 => false,
                6 => i < 3,
                _ => true,
            };
            cells.extend([
                seen.then_some(x),
                seen.then_some(y),
                (r == 0).then_some(1.1 * p[2]),
            ]);
        }
        if r == last {
            cells.swap(0, 3);
            cells.swap(1, 4);
        }
        w.write_row(rec.times[r], &inputs, &[rec.configurations[r][3]], &cells)
            .unwrap();
    }
    (setup_text, String::from_utf8(w.finish().unwrap()).unwrap())
}

#[test]
fn noisy_example_is_up_to_date_and_replays() {
    let (setup, log) = noisy_example_files();
    let dir = super::example_dir();
    if std::env::var_os("VISLINK_BLESS").is_some() {
        std::fs::write(dir.join("noisy-setup.toml"), &setup).unwrap();
        std::fs::write(dir.join("noisy-log.csv"), &log).unwrap();
    }
    let stale = |name: &str| {
        format!("scenarios/replay-example/{name} is stale: rerun with VISLINK_BLESS=1")
    };
    let committed = std::fs::read_to_string(dir.join("noisy-setup.toml")).unwrap();
    assert_eq!(committed, setup, "{}", stale("noisy-setup.toml"));
    // Sines and cosines: compare to 1e-12, not to the bit.
    let committed = std::fs::read_to_string(dir.join("noisy-log.csv")).unwrap();
    assert_eq!(
        committed.lines().count(),
        log.lines().count(),
        "{}",
        stale("noisy-log.csv")
    );
    for (a, b) in committed.lines().zip(log.lines()) {
        for (x, y) in a.split(',').zip(b.split(',')) {
            match (x.parse::<f64>(), y.parse::<f64>()) {
                (Ok(x), Ok(y)) => assert!(
                    (x - y).abs() <= 1e-12 * (1.0 + y.abs()),
                    "{}",
                    stale("noisy-log.csv")
                ),
                _ => assert_eq!(x, y, "{}", stale("noisy-log.csv")),
            }
        }
    }
    let out = TempDir::new("noisy-example");
    let summary = replay::replay_files(
        &vislink::Registry::builtin(),
        &dir.join("noisy-setup.toml"),
        &dir.join("noisy-log.csv"),
        &out.path("est.csv"),
        &ReplayOverrides::default(),
    )
    .unwrap();
    assert_eq!(
        (summary.rows, summary.measured_rows, summary.points),
        (9, 4, 6)
    );
    let text = std::fs::read_to_string(out.path("est.csv")).unwrap();
    println!("{text}");
    let est = read_estimates(&text, 6, true);
    let rec = super::superscout_recording();
    // The swapped pair is flagged on the last row, and nothing else anywhere.
    for (r, e) in est.iter().enumerate() {
        assert_eq!(
            (e.fault, e.flagged),
            if r == 8 { (true, 2) } else { (false, 0) },
            "row {r}"
        );
        // Every estimate within 4 sigma of the truth (X, Y; depths within 4 sigma too).
        for k in 0..18 {
            let error = (e.state[k] - rec.truth[r][k]).abs();
            assert!(
                error < 4.0 * e.sigma[k],
                "row {r}, component {k}: {error} vs {}",
                e.sigma[k]
            );
        }
    }
    assert_eq!(summary.fault_rows, 1);
}

/// `Ekf::set_configuration` (the replay's re-anchoring of the pan encoder): a filter moved
/// to the logged configuration predicts exactly as one started there, and the pan matters
/// (a filter left at the old one predicts elsewhere); the state and covariance are kept.
#[test]
fn set_configuration_is_starting_from_the_logged_configuration() {
    let truth = truth();
    let s = &truth.scenario;
    let n = truth.states[0].len() / 3;
    let build = || {
        Ekf::new(
            Box::new(Points::new(s.world.camera, n)),
            Box::new(s.robot.kinematics.clone()),
            schemes::by_name("abm4").unwrap(),
            EkfConfig {
                substeps: s.substeps,
                twist_mode: s.twist_mode,
                ..EkfConfig::default()
            },
            NoiseModel {
                features_px: FEATURES_PX,
                inputs_rel: INPUTS_REL,
                depth_rel: Some(0.3),
            },
        )
        .unwrap()
    };
    let (r, dt) = (10, truth.t[11] - truth.t[10]);
    let q = [0.0, 0.0, 0.0, truth.pan[r]];
    let wrong = [0.0, 0.0, 0.0, truth.pan[r] + 0.3];
    let (mut moved, mut started, mut stale) = (build(), build(), build());
    for f in [&mut moved, &mut stale] {
        f.initialize(truth.t[r], &truth.states[r], &wrong).unwrap();
    }
    started
        .initialize(truth.t[r], &truth.states[r], &q)
        .unwrap();
    let (state, covariance) = (moved.state().to_vec(), moved.covariance().to_vec());
    moved.set_configuration(&q).unwrap();
    assert_eq!(moved.configuration(), &q[..]);
    assert_eq!(moved.state(), &state[..]);
    assert_eq!(moved.covariance(), &covariance[..]);
    for f in [&mut moved, &mut started, &mut stale] {
        f.predict(&truth.inputs[r], dt).unwrap();
    }
    assert_eq!(moved.state(), started.state());
    assert_eq!(moved.covariance(), started.covariance());
    let gap = image_rms(stale.state(), started.state());
    assert!(gap > 0.1, "the pan makes no difference: {gap} px");
    // The started one is the exact motion's image (exact inputs), to the scheme's accuracy.
    let error = image_rms(started.state(), &truth.states[r + 1]);
    println!("pan 0.3 rad off: {gap:.2} px; from the true pan: {error:.2e} px from the truth");
    assert!(
        error < 1e-3 && gap > 100.0 * error,
        "{error} px from the truth"
    );
    // A configuration of the wrong length is refused, and nothing changes.
    let kept = moved.configuration().to_vec();
    assert!(moved.set_configuration(&[0.0; 3]).is_err());
    assert_eq!(moved.configuration(), &kept[..]);
}
