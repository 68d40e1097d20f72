//! Noisy images and odometry in the closed loop: the `ekf` scheme against the plain
//! reconstruction over 100 seeds, depth from motion, injected faults, the `[noise]` and
//! `[[fault]]` tables' errors, the 1-σ ellipses. The truth is the exact world of the
//! simulator (landmarks reprojected exactly under the exact motion).

use vislink_sim::SimError;
use vislink_sim::noise::{self, sigma_ellipse};
use vislink_sim::noise_study::{self, Spread};
use vislink_sim::scenario::Scenario;
use vislink_sim::simulate::{self, Method, Run};

const NOISY: &str = include_str!("../scenarios/noisy.toml");
const SEEDS: usize = 100;

fn method(name: &str) -> Method {
    Method::Scheme(name.into())
}

fn seeded(scenario: &Scenario, seed: u64) -> Scenario {
    let mut s = scenario.clone();
    s.noise.as_mut().unwrap().seed = seed;
    s
}

fn row<'a>(study: &'a noise_study::NoiseStudy, name: &str) -> &'a noise_study::MethodNoise {
    study.methods.iter().find(|m| m.method == name).unwrap()
}

/// What must show on noise: 0.5 px on the features, 2 % on the velocities, the
/// filter's reconstruction error over the blackout is smaller than the plain scheme's
/// (re-anchored to every noisy image, so started at the blackout from a single noisy frame)
/// in mean and in the 95th percentile over 100 seeds; after the blackout the features the
/// controller runs on are better too; and no clean run raises a false alarm. The same study
/// is README.md's noise table, row for row.
#[test]
fn over_100_seeds_the_filter_beats_the_plain_reconstruction_during_and_after_the_blackout() {
    let scenario = Scenario::bundled("noisy").unwrap();
    let n = scenario.noise.unwrap().model;
    assert_eq!(
        (n.features_px, n.inputs_rel, n.depth_rel),
        (0.5, 0.02, None)
    );
    let study = noise_study::study(&scenario, SEEDS).unwrap();
    print!("{}", study.to_markdown());
    let (rk4, ekf) = (row(&study, "rk4"), row(&study, "ekf"));
    assert_eq!((rk4.completed, ekf.completed), (SEEDS, SEEDS));
    assert_eq!((rk4.converged, ekf.converged), (SEEDS, SEEDS));
    assert!(ekf.during.mean < 0.5 * rk4.during.mean, "{ekf:?} {rk4:?}");
    assert!(ekf.during.p95 < 0.5 * rk4.during.p95, "{ekf:?} {rk4:?}");
    assert!(ekf.after.mean < 0.25 * rk4.after.mean, "{ekf:?} {rk4:?}");
    assert!(ekf.after.p95 < rk4.after.p95);
    // The plain scheme runs on the noisy image after the blackout: its error is the image
    // noise itself, RMS over a point's X, Y: 0.5 √2 = 0.707 px.
    assert!((rk4.after.mean - 0.5 * 2f64.sqrt()).abs() < 0.02, "{rk4:?}");
    assert_eq!(ekf.runs_flagged, 0, "false alarms on clean runs");
    // Without reconstruction the target leaves the image in every seed.
    let hold = row(&study, "hold (no reconstruction)");
    assert_eq!(hold.completed, 0);
    // `vislink noise` prints this study's table (checked below): README.md shows it.
    let readme =
        std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/README.md")).unwrap();
    let markdown = study.to_markdown();
    let rows: Vec<&str> = markdown.lines().filter(|l| l.starts_with('|')).collect();
    assert_eq!(rows.len(), 5);
    for row in rows {
        assert!(
            readme.contains(row),
            "README.md lacks the row `{row}` of `vislink noise`; paste the command's table"
        );
    }
}

/// `vislink noise` prints the noise study of the bundled `noisy` scenario, row for row (on
/// 3 seeds here; the 100 seeds of its default are README.md's table, checked above).
#[test]
fn vislink_noise_prints_the_study_of_the_noisy_scenario() {
    let mut out = Vec::new();
    vislink_cli::run(["noise", "--seeds", "3"], &mut out).unwrap();
    let printed = String::from_utf8(out).unwrap();
    let study = noise_study::study(&Scenario::bundled("noisy").unwrap(), 3).unwrap();
    let markdown = study.to_markdown();
    let expected: Vec<&str> = markdown.lines().filter(|l| l.starts_with('|')).collect();
    let rows: Vec<&str> = printed.lines().filter(|l| l.starts_with('|')).collect();
    assert_eq!(rows, expected);
}

/// The filter's covariance is consistent with its errors over the blackout: the normalized
/// estimation error squared of a point's `(X, Y)` (2 dof, expected value 2), averaged over
/// the points and 100 seeds at the blackout's last step, where the covariance has grown
/// from the odometry noise alone.
#[test]
fn the_filters_covariance_matches_its_errors_at_the_end_of_the_blackout() {
    let scenario = Scenario::bundled("noisy").unwrap();
    let reference = simulate::reference(&scenario).unwrap();
    let (start, end) = (60, 119);
    let (mut nees_end, mut nees_start, mut grew) = (0.0, 0.0, 0);
    for seed in 0..SEEDS as u64 {
        let run =
            simulate::run_with_reference(&seeded(&scenario, seed), &method("ekf"), &reference)
                .unwrap();
        nees_start += nees(&run, start) / SEEDS as f64;
        nees_end += nees(&run, end) / SEEDS as f64;
        let s = |k: usize| column(&run, "sigmaX1")[k];
        // It grows through the blackout and falls back with the first image.
        grew += usize::from(s(end) > 3.0 * s(start - 1) && s(end + 1) < 0.5 * s(end));
    }
    println!(
        "mean point NEES (2 dof): {nees_start:.2} at step {start}, {nees_end:.2} at step {end}"
    );
    assert!((1.2..3.0).contains(&nees_end), "{nees_end}");
    assert!((1.2..3.0).contains(&nees_start), "{nees_start}");
    assert_eq!(grew, SEEDS);
}

fn column(run: &Run, name: &str) -> Vec<f64> {
    run.trace.series(name).unwrap()
}

/// Mean over the points of `eᵀ Σ⁻¹ e` at step `k`, `e` the error of the estimate's `(X, Y)`.
fn nees(run: &Run, k: usize) -> f64 {
    let points = 10;
    (1..=points)
        .map(|i| {
            let get = |name: String| column(run, &name)[k];
            let ex = get(format!("X{i}")) - get(format!("X{i}_est"));
            let ey = get(format!("Y{i}")) - get(format!("Y{i}_est"));
            let (sx, sy) = (get(format!("sigmaX{i}")), get(format!("sigmaY{i}")));
            let (a, c, b) = (sx * sx, get(format!("covXY{i}")), sy * sy);
            (b * ex * ex - 2.0 * c * ex * ey + a * ey * ey) / (a * b - c * c)
        })
        .sum::<f64>()
        / points as f64
}

/// What must show on faults: every injected fault (two swaps, a 6 px jump) is
/// flagged in the image it corrupts, in each of 100 seeds, and nothing else is flagged.
#[test]
fn injected_faults_are_flagged_in_their_own_image_and_nothing_else_is() {
    let scenario = Scenario::bundled("faults").unwrap();
    let steps: Vec<usize> = scenario.faults.iter().map(|f| f.step()).collect();
    assert_eq!(steps, [30, 45, 140]);
    let reference = simulate::reference(&scenario).unwrap();
    for seed in 0..SEEDS as u64 {
        let run =
            simulate::run_with_reference(&seeded(&scenario, seed), &method("ekf"), &reference)
                .unwrap();
        let flagged = &run.metrics.noise.as_ref().unwrap().flagged_steps;
        assert_eq!(flagged, &steps, "seed {seed}");
        let count = column(&run, "flagged");
        assert_eq!(
            (count[30], count[45], count[140]),
            (2.0, 1.0, 2.0),
            "seed {seed}"
        );
        assert!(run.metrics.converged);
    }
    // The plain scheme re-anchors to the faulty images: at the swap its image error is the
    // swap's own size, the filter's stays at the noise level.
    let plain = simulate::run_with_reference(&scenario, &method("rk4"), &reference).unwrap();
    let ekf = simulate::run_with_reference(&scenario, &method("ekf"), &reference).unwrap();
    assert!(
        plain
            .metrics
            .noise
            .as_ref()
            .unwrap()
            .flagged_steps
            .is_empty()
    );
    let (p, e) = (
        plain.metrics.noise.unwrap().before_rms_px,
        ekf.metrics.noise.unwrap().before_rms_px,
    );
    assert!(
        e < 0.5 * p,
        "before the blackout: plain {p} px, filter {e} px"
    );
}

/// The issue's "must show" on depth: from depths guessed 50 % too far, the filter's depth
/// estimate converges to within 2 % (RMS over the points) before the blackout (step 60) in
/// at least 18 of 20 seeds, and every point's error is within 4 of the filter's own
/// standard deviation `sigmaZ` in each of them; the plain schemes, integrating the wrong
/// depths, lose the target. (Each depth keeps a standard
/// deviation of 1 to 2 % there, so an RMS of ten of them above 2 % is a tail the seeds may
/// draw; a bound for every seed would hold for some sequences of draws only.) Prints how fast the estimate converges and how often every
/// single point is within 2 % (the image noise of 0.5 px leaves each depth a standard
/// deviation of 1 to 2 % at that point of the motion: the filter's own `sigmaZ`); with
/// 0.25 px every point is within 2 % in every seed.
#[test]
fn from_a_depth_guess_50_percent_off_the_filter_converges_within_2_percent_before_the_blackout() {
    let scenario = Scenario::bundled("unknown-depth").unwrap();
    let noise = scenario.noise.unwrap();
    assert_eq!(
        (noise.model.depth_rel, noise.depth_guess),
        (Some(0.5), Some(1.5))
    );
    let reference = simulate::reference(&scenario).unwrap();
    let seeds = 20;
    let (mut settle_steps, mut all_within, mut rms_within) = (Vec::new(), 0, 0);
    let mut worst_sigma = 0.0f64;
    for seed in 0..seeds {
        let run =
            simulate::run_with_reference(&seeded(&scenario, seed), &method("ekf"), &reference)
                .unwrap();
        assert!(run.outcome.completed(), "seed {seed}: {:?}", run.outcome);
        // Per step up to the blackout: the relative depth errors of the 10 points.
        let errors: Vec<Vec<f64>> = (0..=60)
            .map(|k| {
                (1..=10)
                    .map(|i| {
                        let z = column(&run, &format!("Z{i}"))[k];
                        ((column(&run, &format!("Z{i}_est"))[k] - z) / z).abs()
                    })
                    .collect()
            })
            .collect();
        let rms = |e: &[f64]| (e.iter().map(|x| x * x).sum::<f64>() / e.len() as f64).sqrt();
        let max = |e: &[f64]| e.iter().copied().fold(0.0, f64::max);
        assert!(
            (max(&errors[0]) - 0.5).abs() < 1e-9,
            "the start is the 1.5 x guess"
        );
        let at_loss = &errors[60];
        let m = run.metrics.noise.as_ref().unwrap();
        assert!((m.depth_rel_error_at_loss - max(at_loss)).abs() < 1e-12);
        rms_within += usize::from(rms(at_loss) < 0.02);
        let normalized = (1..=10)
            .map(|i| {
                let z = column(&run, &format!("Z{i}"))[60];
                let sigma = column(&run, &format!("sigmaZ{i}"))[60];
                ((column(&run, &format!("Z{i}_est"))[60] - z) / sigma).abs()
            })
            .fold(0.0, f64::max);
        println!(
            "seed {seed}: RMS {:.4}, largest {:.4} ({normalized:.2} sigma) at the blackout",
            rms(at_loss),
            max(at_loss)
        );
        // A point the motion leaves poorly determined keeps a large `sigmaZ`: its error is
        // bounded by the filter's own deviation (4 sigma: one chance in 16,000 per point).
        assert!(normalized < 4.0, "seed {seed}: {normalized} sigma");
        worst_sigma = worst_sigma.max(normalized);
        all_within += usize::from(max(at_loss) < 0.02);
        // The first step from which the RMS depth error stays below 2 %.
        let settled = errors
            .iter()
            .rposition(|e| rms(e) >= 0.02)
            .map_or(0, |k| k + 1);
        settle_steps.push(settled);
    }
    settle_steps.sort_unstable();
    let (median, latest) = (
        settle_steps[seeds as usize / 2],
        settle_steps[seeds as usize - 1],
    );
    println!(
        "RMS depth error within 2 % from step {median} (t = {} s) in the median seed, step \
         {latest} (t = {} s) at the latest over {seeds} seeds; RMS within 2 % at the blackout \
         in {rms_within} of {seeds}, every point within 2 % in {all_within} of {seeds}; the \
         largest point error {worst_sigma:.2} of the filter's sigma",
        median as f64 * scenario.period,
        latest as f64 * scenario.period
    );
    assert!(median < 60);
    assert!(
        rms_within >= 18,
        "RMS within 2 % in {rms_within} of {seeds} seeds"
    );
    // With half the image noise (0.25 px) every single depth is within 2 % at the blackout.
    let mut finer = scenario.clone();
    finer.noise.as_mut().unwrap().model.features_px = 0.25;
    let mut worst = 0.0f64;
    for seed in 0..seeds {
        let run = simulate::run_with_reference(&seeded(&finer, seed), &method("ekf"), &reference)
            .unwrap();
        let at_loss = run.metrics.noise.as_ref().unwrap().depth_rel_error_at_loss;
        assert!(at_loss < 0.02, "0.25 px, seed {seed}: {at_loss}");
        worst = worst.max(at_loss);
    }
    println!("at 0.25 px: the largest depth error at the blackout over {seeds} seeds: {worst:.4}");
    let plain = simulate::run_with_reference(&scenario, &method("rk4"), &reference).unwrap();
    assert!(!plain.outcome.completed(), "{:?}", plain.outcome);
}

/// Without `[noise]` nothing changes: a scenario with the table at a negligible level runs
/// the plain schemes as before (the same task, within the noise), and every scheme accepts
/// the table.
#[test]
fn every_scheme_accepts_the_table_and_the_filter_needs_it() {
    let text = NOISY.replace(
        r#"schemes = ["rk4", "ekf"]"#,
        r#"schemes = ["euler", "rk4", "abm4", "bdf4", "held-twist", "exact", "ekf", "ekf:exact", "ekf:abm4"]"#,
    );
    let scenario = Scenario::from_toml(&text, "all.toml").unwrap();
    let runs = simulate::run_all(&scenario, &mut |_, _| {});
    for (m, run) in runs
        .into_iter()
        .filter(|(m, _)| matches!(m, Method::Scheme(_)))
    {
        let run = run.unwrap();
        assert!(run.outcome.completed(), "{}: {:?}", m.name(), run.outcome);
        assert!(run.metrics.noise.is_some());
    }
    let without = NOISY.split("[noise]").next().unwrap().replace(
        r#"schemes = ["rk4", "ekf"]"#,
        r#"schemes = ["rk4", "ekf:exact"]"#,
    );
    let err = Scenario::from_toml(&without, "f.toml")
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("f.toml") && err.contains("schemes") && err.contains("[noise]"),
        "{err}"
    );
}

fn scenario_error(text: &str) -> String {
    let e = Scenario::from_toml(text, "n.toml").unwrap_err();
    assert!(matches!(e, SimError::Scenario { .. }));
    let m = e.to_string();
    println!("{m}");
    m
}

/// Every bad `[noise]` or `[[fault]]` value is refused with the file, the line and the key.
#[test]
fn bad_noise_and_fault_tables_name_the_file_line_and_key() {
    let line_of = |text: &str, key: &str| {
        1 + text
            .lines()
            .position(|l| l.starts_with(key))
            .unwrap_or_else(|| panic!("{key}"))
    };
    let cases = [
        (
            "features_px = 0.5",
            "features_px = 0.0",
            "noise.features_px",
        ),
        (
            "features_px = 0.5",
            "features_px = nan",
            "noise.features_px",
        ),
        ("inputs_rel = 0.02", "inputs_rel = -0.1", "noise.inputs_rel"),
        ("seed = 1", "seed = -3", "noise.seed"),
        ("seed = 1", "seed = 1\ndepth_rel = 0.0", "noise.depth_rel"),
        (
            "seed = 1",
            "seed = 1\ndepth_guess = 1.5",
            "noise.depth_guess",
        ),
        (
            "seed = 1",
            "seed = 1\ndepth_rel = 0.5\ndepth_guess = -1.0",
            "noise.depth_guess",
        ),
        (
            "seed = 1",
            "seed = 1\nfalse_alarm = 1.0",
            "noise.false_alarm",
        ),
        ("seed = 1", "seed = 1\ngain = 3.0", "noise.gain"),
        (
            "seed = 1",
            "seed = 1\n\n[[fault]]\nstep = 0\nswap = [0, 1]",
            "fault[0].step",
        ),
        (
            "seed = 1",
            "seed = 1\n\n[[fault]]\nstep = 5\nswap = [2, 2]",
            "fault[0].swap",
        ),
        (
            "seed = 1",
            "seed = 1\n\n[[fault]]\nstep = 5\nswap = [0, 10]",
            "fault[0].swap",
        ),
        (
            "seed = 1",
            "seed = 1\n\n[[fault]]\nstep = 5\npoint = 3",
            "fault[0].swap",
        ),
        (
            "seed = 1",
            "seed = 1\n\n[[fault]]\nstep = 5\npoint = -1\noffset = [1.0, 0.0]",
            "fault[0].point",
        ),
    ];
    for (prefix, replacement, key) in cases {
        let text = NOISY.replacen(prefix, replacement, 1);
        let m = scenario_error(&text);
        let last = key.rsplit('.').next().unwrap();
        let line = text
            .lines()
            .enumerate()
            .filter(|(_, l)| l.starts_with(last) || l.starts_with("[[fault]]"))
            .map(|(i, _)| i + 1)
            .collect::<Vec<_>>();
        assert!(m.contains("n.toml") && m.contains(key), "{key}: {m}");
        assert!(
            line.iter().any(|l| m.contains(&format!("n.toml:{l}:"))),
            "{key}: {m} (lines {line:?})"
        );
    }
    for (name, what) in [
        ("ekf:nope", "unknown scheme `ekf:nope`"),
        ("ekf:ekf", "unknown scheme `ekf:ekf`"),
        ("ekfx", "unknown scheme `ekfx`"),
    ] {
        let text = NOISY.replace(r#"["rk4", "ekf"]"#, &format!(r#"["{name}"]"#));
        let m = scenario_error(&text);
        assert!(m.contains(what) && m.contains("ekf:<scheme>"), "{m}");
        assert!(
            m.contains(&format!("n.toml:{}:", line_of(&text, "schemes"))),
            "{m}"
        );
    }
    assert_eq!(
        vislink::registry::noise::predictor("ekf:bdf4"),
        Some("bdf4")
    );
}

/// The 1-σ ellipse drawn in the image plots: every outline point `p` satisfies
/// `(p − c)ᵀ Σ⁻¹ (p − c) = m²` for random covariances, and the ellipse's area is
/// `π m² √det Σ` (shoelace formula over the outline, 32 sides: within 0.7 %).
#[test]
fn the_sigma_ellipse_is_the_covariance_level_set() {
    let mut rng = noise::Rng::new(11);
    for _ in 0..200 {
        let (a, b) = (0.1 + 5.0 * rng.uniform(), 0.1 + 5.0 * rng.uniform());
        let c = (2.0 * rng.uniform() - 1.0) * 0.95 * (a * b).sqrt();
        let centre = (100.0 * rng.uniform(), 100.0 * rng.uniform());
        let m = 1.0 + 9.0 * rng.uniform();
        let outline = sigma_ellipse(centre, [a, c, b], m);
        let det = a * b - c * c;
        for &(x, y) in &outline {
            let (ex, ey) = (x - centre.0, y - centre.1);
            let level = (b * ex * ex - 2.0 * c * ex * ey + a * ey * ey) / det;
            assert!((level - m * m).abs() < 1e-9 * m * m, "{level} vs {}", m * m);
        }
        let area: f64 = outline
            .windows(2)
            .map(|w| w[0].0 * w[1].1 - w[1].0 * w[0].1)
            .sum::<f64>()
            .abs()
            / 2.0;
        let exact = std::f64::consts::PI * m * m * det.sqrt();
        assert!((area / exact - 1.0).abs() < 0.007, "{area} vs {exact}");
    }
}

/// `--out` on the noisy scenario: the filter's trace has the covariance columns, its image
/// plot draws the ellipses, and file names carry no colon.
#[test]
fn the_filters_outputs_carry_its_covariance() {
    let dir = std::env::temp_dir().join(format!("vislink-noise-{}", std::process::id()));
    let text = NOISY.replace(r#"["rk4", "ekf"]"#, r#"["rk4", "ekf:exact"]"#);
    let path = dir.join("noisy.toml");
    std::fs::create_dir_all(&dir).unwrap();
    std::fs::write(&path, text).unwrap();
    let out_dir = dir.join("out");
    let mut out = Vec::new();
    vislink_cli::run(
        &[
            "simulate".into(),
            path.display().to_string(),
            "--out".into(),
            out_dir.display().to_string(),
        ],
        &mut out,
    )
    .unwrap();
    let printed = String::from_utf8(out).unwrap();
    assert!(
        printed.contains("| ekf:exact |") && printed.contains("steps flagged"),
        "{printed}"
    );
    let trace = std::fs::read_to_string(out_dir.join("trace-ekf-exact.csv")).unwrap();
    let header = trace.lines().next().unwrap();
    for c in [
        "fault", "flagged", "nis", "sigmaX1", "sigmaY10", "sigmaZ5", "covXY3",
    ] {
        assert!(header.split(',').any(|h| h == c), "{c}");
    }
    let plain = std::fs::read_to_string(out_dir.join("trace-rk4.csv")).unwrap();
    assert!(!plain.lines().next().unwrap().contains("sigmaX1"));
    let svg = std::fs::read_to_string(out_dir.join("features-ekf-exact.svg")).unwrap();
    assert!(svg.contains("1-σ ellipses ×"), "no ellipse caption");
    let plain_svg = std::fs::read_to_string(out_dir.join("features-rk4.svg")).unwrap();
    assert!(svg.matches("<polyline").count() > plain_svg.matches("<polyline").count() + 100);
    let summary = std::fs::read_to_string(out_dir.join("summary.json")).unwrap();
    assert!(summary.contains("\"during_rms_px\"") && summary.contains("\"flagged_steps\""));
    let _ = std::fs::remove_dir_all(&dir);
}

/// Spread: the nearest-rank percentile on small samples.
#[test]
fn spread_takes_the_nearest_rank_percentile() {
    let s = Spread::of([3.0, 1.0, 2.0]);
    assert_eq!((s.mean, s.p95), (2.0, 3.0));
    let s = Spread::of((1..=20).map(f64::from));
    assert_eq!(s.p95, 19.0);
    assert!(Spread::of([f64::NAN]).mean.is_nan());
}

/// The study refuses what it cannot run, by name.
#[test]
fn the_noise_study_refuses_zero_seeds_and_a_scenario_without_noise() {
    let noisy = Scenario::bundled("noisy").unwrap();
    let e = noise_study::study(&noisy, 0).unwrap_err();
    assert_eq!(e.to_string(), "invalid noise study: zero seeds");
    let paper = Scenario::bundled("paper").unwrap();
    let e = noise_study::study(&paper, 10).unwrap_err().to_string();
    assert!(e.contains("`paper` has no [noise] table"), "{e}");
    let mut out = Vec::new();
    // The command line refuses it before the study: seeds count from 1.
    let e = vislink_cli::run(["noise", "--seeds", "0"], &mut out).unwrap_err();
    assert!(matches!(e, vislink_cli::CliError::Arguments(_)), "{e}");
    assert!(e.to_string().contains("0 is not in 1..=100000"), "{e}");
}

/// A registered `[reconstruct]` feature alongside sees the noisy images too: each of its
/// points' images moved by a Gaussian σ per axis (the point moved in its own depth plane),
/// so after the last image its reconstruction starts from a feature σ off and the largest
/// error without image follows σ: in proportion to it, for a small σ, since the propagation
/// is smooth in its start. The study's table names the feature.
#[test]
fn a_registered_feature_alongside_is_re_anchored_to_the_noisy_images() {
    let text = include_str!("../scenarios/ellipse.toml")
        .replace(r#"feature = "ellipse""#, r#"feature = "points""#)
        .replace("points = 25 ", "points = 10 ")
        .replace(
            r#"schemes = ["euler", "rk4", "abm4", "bdf4", "held-twist", "exact"]"#,
            r#"schemes = ["rk4", "exact"]"#,
        );
    let study_at = |sigma: f64| {
        let noisy = format!("{text}\n[noise]\nseed = 7\nfeatures_px = {sigma}\ninputs_rel = 0.0\n");
        let scenario = Scenario::from_toml(&noisy, "ellipse-points.toml").unwrap();
        noise_study::study(&scenario, 8).unwrap()
    };
    let (small, large) = (study_at(0.25), study_at(1.0));
    print!("{}\n{}", small.to_markdown(), large.to_markdown());
    assert_eq!(small.feature.as_deref(), Some("points(10)"));
    assert!(
        small
            .to_markdown()
            .contains("| points(10): largest error without image")
    );
    for name in ["rk4", "exact"] {
        let (a, b) = (row(&small, name).feature_max, row(&large, name).feature_max);
        assert_eq!(
            (row(&small, name).completed, row(&large, name).completed),
            (8, 8)
        );
        // At least the noise of one image axis, and four times as large for σ four times.
        assert!(a.mean > 0.25 && b.mean > 1.0, "{name}: {a:?} {b:?}");
        let ratio = b.mean / a.mean;
        assert!(
            (3.0..5.0).contains(&ratio),
            "{name}: {ratio} ({a:?}, {b:?})"
        );
    }
    // Without noise, the same feature is exact up to the scheme's own error.
    let clean = Scenario::from_toml(&text, "ellipse-points.toml").unwrap();
    let run = simulate::run(&clean, &method("exact")).unwrap();
    let feature = run.metrics.feature.expect("the feature's metrics");
    assert!(feature.max.iter().all(|e| *e < 1e-6), "{:?}", feature.max);
}
