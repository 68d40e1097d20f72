//! The blackout study (`vislink blackout`): errors grow with the blackout's length, the
//! exact solver stays at rounding over a minute, the first-order scheme halves its error
//! when its sub-step halves (the error is the scheme's, not the harness's), bad studies are
//! refused, and the command prints the table and writes its files.

use vislink::registry::schemes;
use vislink_sim::SimError;
use vislink_sim::blackout::{self, THRESHOLD_PX};
use vislink_sim::failure::FailureSchedule;
use vislink_sim::scenario::Scenario;

const LENGTHS: [f64; 4] = [1.0, 2.0, 5.0, 20.0];

#[test]
fn errors_grow_with_the_blackout_and_the_exact_solver_stays_at_rounding() {
    let paper = Scenario::bundled("paper").unwrap();
    let study = blackout::study(&paper, &LENGTHS, &schemes::NAMES).unwrap();
    assert_eq!(study.lengths, LENGTHS);
    // The last image is the step before the failure (step 50 of Ts = 0.05 s).
    assert!((study.start_s - 2.45).abs() < 1e-12, "{}", study.start_s);
    assert!(study.out_of_view.is_none(), "{:?}", study.out_of_view);
    assert_eq!(study.measured_until, 20.0);
    for s in &study.schemes {
        assert!(s.failed.is_none(), "{}: {:?}", s.scheme, s.failed);
        for w in s.s_max_px.windows(2).chain(s.z_max_mm.windows(2)) {
            assert!(
                w[1] >= w[0],
                "{}: {:?} {:?}",
                s.scheme,
                s.s_max_px,
                s.z_max_mm
            );
        }
        if s.scheme == "exact" {
            assert!(s.s_max_px.iter().all(|e| *e < 1e-6), "{:?}", s.s_max_px);
            assert!(s.never_reached);
        } else {
            // It grows: the longest blackout's error is well above the shortest's.
            assert!(
                s.s_max_px[3] > 1.5 * s.s_max_px[0],
                "{}: {:?}",
                s.scheme,
                s.s_max_px
            );
        }
    }
    // Euler is the least accurate scheme at every length but the held twist.
    let euler = &study.schemes[0];
    let rk4 = &study.schemes[1];
    assert_eq!(
        (euler.scheme.as_str(), rk4.scheme.as_str()),
        ("euler", "rk4")
    );
    for (e, r) in euler.s_max_px.iter().zip(&rk4.s_max_px) {
        assert!(r < &(e * 1e-6), "rk4 {r:e} vs euler {e:e}");
    }

    // First order: halving the sub-step halves Euler's error (within 10 %).
    let mut fine = paper.clone();
    fine.substeps *= 2;
    let fine = blackout::study(&fine, &LENGTHS, &["euler"]).unwrap();
    for (coarse, fine) in euler.s_max_px.iter().zip(&fine.schemes[0].s_max_px) {
        let ratio = coarse / fine;
        assert!(
            (ratio - 2.0).abs() < 0.2,
            "ratio {ratio}: {coarse:e} / {fine:e}"
        );
    }
}

#[test]
fn over_a_minute_the_landmarks_stay_in_view_and_the_exact_solver_under_1e_6_px() {
    let paper = Scenario::bundled("paper").unwrap();
    let study = blackout::study(&paper, &blackout::DEFAULT_LENGTHS, &["exact"]).unwrap();
    assert!(study.out_of_view.is_none(), "{:?}", study.out_of_view);
    assert_eq!(study.measured_until, 60.0);
    // The recorded inputs run to the end of the reference run (t = 20 s), the sway after.
    assert!(
        (study.recorded_s - 17.55).abs() < 1e-9,
        "{}",
        study.recorded_s
    );
    let exact = &study.schemes[0];
    assert!(
        exact.s_max_px.iter().all(|e| *e < 1e-6),
        "{:?}",
        exact.s_max_px
    );
    assert!(
        exact.z_max_mm.iter().all(|e| *e < 1e-6),
        "{:?}",
        exact.z_max_mm
    );
    assert_eq!(exact.under_threshold_s, 60.0);
}

#[test]
fn a_study_without_lengths_or_failure_is_refused() {
    let paper = Scenario::bundled("paper").unwrap();
    for lengths in [&[][..], &[-1.0], &[f64::NAN], &[0.01]] {
        match blackout::study(&paper, lengths, &["rk4"]) {
            Err(SimError::InvalidBlackout(m)) => assert!(!m.is_empty()),
            other => panic!("{lengths:?}: {other:?}"),
        }
    }
    let mut never = paper.clone();
    never.failure = FailureSchedule::Never;
    match blackout::study(&never, &[1.0], &["rk4"]) {
        Err(SimError::InvalidBlackout(m)) => assert!(m.contains("never fails"), "{m}"),
        other => panic!("{other:?}"),
    }
    assert!(matches!(
        blackout::study(&paper, &[1.0], &["rk5"]),
        Err(SimError::Tools(
            vislink::registry::RegistryError::UnknownName { .. }
        ))
    ));
}

#[test]
fn the_command_prints_the_table_and_writes_the_csv_and_the_plot() {
    let dir = std::env::temp_dir().join(format!("vislink-blackout-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let args: Vec<String> = ["blackout", "--lengths", "1,2", "--out"]
        .iter()
        .map(|s| s.to_string())
        .chain([dir.display().to_string()])
        .collect();
    let mut out = Vec::new();
    vislink_cli::run(&args, &mut out).unwrap();
    let table = String::from_utf8(out).unwrap();
    println!("{table}");
    assert!(table.contains(&format!(
        "| scheme | 1 s | 2 s | under {THRESHOLD_PX} px for |"
    )));
    for name in schemes::NAMES {
        assert!(table.contains(&format!("| {name} |")), "row {name}");
    }
    assert!(
        table.contains("| exact |") && table.contains("≥ 2 s |"),
        "{table}"
    );
    let csv = std::fs::read_to_string(dir.join("blackout.csv")).unwrap();
    let mut lines = csv.lines();
    assert_eq!(lines.next(), Some("scheme,length_s,s_max_px,z_max_mm"));
    assert_eq!(lines.clone().count(), 2 * schemes::NAMES.len());
    for line in lines {
        let cells: Vec<&str> = line.split(',').collect();
        assert_eq!(cells.len(), 4, "{line}");
        assert!(
            cells[1..]
                .iter()
                .all(|c| c.parse::<f64>().is_ok_and(f64::is_finite)),
            "{line}"
        );
    }
    let svg = std::fs::read_to_string(dir.join("blackout.svg")).unwrap();
    assert!(svg.contains("<svg") && svg.contains("blackout length (s)"));
    let _ = std::fs::remove_dir_all(&dir);
}

/// README.md's "How long a blackout can last" tables are the command's output on the
/// default lengths.
#[test]
fn the_readme_blackout_tables_are_the_commands_output() {
    let mut out = Vec::new();
    vislink_cli::run(&["blackout".to_string()], &mut out).unwrap();
    let printed = String::from_utf8(out).unwrap();
    let readme =
        std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/README.md")).unwrap();
    let rows: Vec<&str> = printed.lines().filter(|l| l.starts_with('|')).collect();
    assert_eq!(rows.len(), 2 * (2 + schemes::NAMES.len()));
    for row in rows {
        assert!(
            readme.contains(row),
            "README.md lacks the row `{row}` of `vislink blackout`; paste the command's tables"
        );
    }
}
