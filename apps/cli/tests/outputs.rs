//! The outputs of one command: each a different file, all checked before the run writes
//! anything, all committed together at its end, nothing left behind on an error.

use std::path::{Path, PathBuf};

const SETUP: &str = "[robot]\nkind = \"camera\"\n[camera]\nf = 800.0\n[estimator]\nscheme = \"rk4\"\n\
                     [noise]\nfeatures_px = 0.5\ninputs_rel = 0.02\ndepth_rel = 0.5\n";

/// Runs the command line in the process with `args`; the error's message on failure.
fn run(args: &[&std::ffi::OsStr]) -> Result<String, String> {
    let mut out = Vec::new();
    vislink_cli::run(args.iter().copied(), &mut out)
        .map(|()| String::from_utf8_lossy(&out).into_owned())
        .map_err(|e| e.to_string())
}

/// A folder with a camera setup, its inputs and tracks (two points seen with their
/// depth, then an unlabelled detection), and the one-table log of the same camera.
struct Files {
    dir: tempfile::TempDir,
}

impl Files {
    fn new() -> Self {
        let dir = tempfile::tempdir().unwrap();
        let mut inputs = String::from("t,vx,vy,vz,wx,wy,wz\n");
        for k in 0..=20 {
            inputs += &format!("{},0.01,0,0.02,0,0.01,0\n", f64::from(k) * 0.01);
        }
        let tracks = "t,id,X,Y,Z\n0.005,a,10,20,2\n0.005,b,-30,40,3\n0.105,a,10.1,20,\n\
                      0.105,,-29.9,40,\n";
        let log = "t,vx,vy,vz,wx,wy,wz,X1,Y1,Z1\n0,0,0,0.1,0,0,0,10,20,2\n\
                   0.1,0,0,0.1,0,0,0,,,\n0.2,0,0,0.1,0,0,0,,,\n";
        for (name, text) in [
            ("setup.toml", SETUP),
            ("inputs.csv", inputs.as_str()),
            ("tracks.csv", tracks),
            ("log.csv", log),
        ] {
            std::fs::write(dir.path().join(name), text).unwrap();
        }
        Files { dir }
    }

    fn path(&self, name: &str) -> PathBuf {
        self.dir.path().join(name)
    }

    /// The files in the folder other than the inputs, sorted (temporary files included).
    fn outputs(&self) -> Vec<String> {
        let inputs = ["setup.toml", "inputs.csv", "tracks.csv", "log.csv"];
        let mut names: Vec<String> = std::fs::read_dir(self.dir.path())
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .filter(|n| !inputs.contains(&n.as_str()))
            .collect();
        names.sort();
        names
    }

    /// `vislink replay` of the streams with `extra` arguments.
    fn streams(&self, extra: &[&std::ffi::OsStr]) -> Result<String, String> {
        let (s, i, t) = (
            self.path("setup.toml"),
            self.path("inputs.csv"),
            self.path("tracks.csv"),
        );
        let mut args: Vec<&std::ffi::OsStr> = vec![
            "replay".as_ref(),
            "--setup".as_ref(),
            s.as_os_str(),
            "--inputs".as_ref(),
            i.as_os_str(),
            "--tracks".as_ref(),
            t.as_os_str(),
        ];
        args.extend_from_slice(extra);
        run(&args)
    }

    /// `vislink replay` of the one-table log with `extra` arguments.
    fn table(&self, extra: &[&std::ffi::OsStr]) -> Result<String, String> {
        let (s, l) = (self.path("setup.toml"), self.path("log.csv"));
        let mut args: Vec<&std::ffi::OsStr> = vec![
            "replay".as_ref(),
            "--setup".as_ref(),
            s.as_os_str(),
            "--log".as_ref(),
            l.as_os_str(),
        ];
        args.extend_from_slice(extra);
        run(&args)
    }
}

fn os(p: &Path) -> &std::ffi::OsStr {
    p.as_os_str()
}

#[test]
fn the_estimates_and_the_associations_are_never_one_file() {
    let f = Files::new();
    let x = f.path("x.csv");
    let spellings = [
        x.clone(),
        f.dir.path().join(".").join("x.csv"),
        f.dir.path().join("sub").join("..").join("x.csv"),
    ];
    std::fs::create_dir(f.path("sub")).unwrap();
    for other in &spellings {
        let e = f
            .streams(&[
                "--out".as_ref(),
                os(&x),
                "--associations".as_ref(),
                os(other),
            ])
            .unwrap_err();
        assert!(
            e.contains("same file as the estimates") && e.contains("associations"),
            "{e}"
        );
        assert_eq!(f.outputs(), ["sub"], "nothing written, nothing left");
    }
    // Distinct files: both written, the association of the unlabelled detection in its own.
    let a = f.path("a.csv");
    let summary = f
        .streams(&["--out".as_ref(), os(&x), "--associations".as_ref(), os(&a)])
        .unwrap();
    assert!(summary.contains("estimates written to"), "{summary}");
    let est = std::fs::read_to_string(&x).unwrap();
    assert!(est.starts_with("t,id,X,Y,Z,measured"), "{est}");
    let audit = std::fs::read_to_string(&a).unwrap();
    assert!(audit.starts_with("line,t,track"), "{audit}");
    assert_eq!(audit.lines().count(), 2, "{audit}");
}

#[test]
fn the_plot_is_never_another_output_or_an_input() {
    let f = Files::new();
    let (est, a) = (f.path("est.csv"), f.path("a.csv"));
    let setup = f.path("setup.toml");
    for (plot, why) in [
        (&a, "same file as the associations"),
        (&est, "same file as the estimates"),
        (&setup, "over the setup"),
    ] {
        let e = f
            .streams(&[
                "--out".as_ref(),
                os(&est),
                "--associations".as_ref(),
                os(&a),
                "--plot".as_ref(),
                os(plot),
            ])
            .unwrap_err();
        assert!(e.contains(why), "{e}");
        assert!(f.outputs().is_empty(), "{:?}", f.outputs());
    }
    assert_eq!(std::fs::read_to_string(&setup).unwrap(), SETUP);
    // The one-table replay checks the same.
    let e = f
        .table(&["--out".as_ref(), os(&est), "--plot".as_ref(), os(&est)])
        .unwrap_err();
    assert!(e.contains("same file as the estimates"), "{e}");
    assert!(f.outputs().is_empty(), "{:?}", f.outputs());
}

#[test]
fn a_bad_plot_fails_before_the_estimates_are_replaced() {
    let f = Files::new();
    let est = f.path("est.csv");
    std::fs::write(&est, "the previous estimates\n").unwrap();
    let missing = f.path("no-such-folder").join("plot.svg");
    let folder = f.path("plot-is-a-folder.svg");
    std::fs::create_dir(&folder).unwrap();
    for (plot, why) in [(&missing, "does not exist"), (&folder, "a directory")] {
        for result in [
            f.table(&["--out".as_ref(), os(&est), "--plot".as_ref(), os(plot)]),
            f.streams(&["--out".as_ref(), os(&est), "--plot".as_ref(), os(plot)]),
        ] {
            let e = result.unwrap_err();
            assert!(e.contains(why), "{e}");
            assert_eq!(
                std::fs::read_to_string(&est).unwrap(),
                "the previous estimates\n"
            );
            assert_eq!(f.outputs(), ["est.csv", "plot-is-a-folder.svg"]);
        }
    }
    // A good plot: the estimates and the plot, drawn from the estimates just written.
    let plot = f.path("plot.svg");
    f.streams(&["--out".as_ref(), os(&est), "--plot".as_ref(), os(&plot)])
        .unwrap();
    assert!(std::fs::read_to_string(&est).unwrap().starts_with("t,id,"));
    assert!(std::fs::read_to_string(&plot).unwrap().contains("<svg"));
    f.table(&["--out".as_ref(), os(&est), "--plot".as_ref(), os(&plot)])
        .unwrap();
    assert!(std::fs::read_to_string(&est).unwrap().starts_with("t,"));
    assert_eq!(
        f.outputs(),
        ["est.csv", "plot-is-a-folder.svg", "plot.svg"],
        "no temporary file left"
    );
}

#[test]
fn a_failed_replay_leaves_every_output_as_it_was() {
    let f = Files::new();
    let (est, a, plot) = (f.path("est.csv"), f.path("a.csv"), f.path("p.svg"));
    for p in [&est, &a, &plot] {
        std::fs::write(p, "old\n").unwrap();
    }
    // Time goes back in the inputs after a few rows: the replay fails midway.
    let inputs = std::fs::read_to_string(f.path("inputs.csv")).unwrap() + "0.05,0,0,0,0,0,0\n";
    std::fs::write(f.path("inputs.csv"), inputs).unwrap();
    let e = f
        .streams(&[
            "--out".as_ref(),
            os(&est),
            "--associations".as_ref(),
            os(&a),
            "--plot".as_ref(),
            os(&plot),
        ])
        .unwrap_err();
    assert!(e.contains("inputs.csv: line 23"), "{e}");
    for p in [&est, &a, &plot] {
        assert_eq!(std::fs::read_to_string(p).unwrap(), "old\n");
    }
    assert_eq!(f.outputs(), ["a.csv", "est.csv", "p.svg"]);
}

#[test]
fn a_folders_files_are_checked_before_the_run_and_written_together() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("out");
    std::fs::create_dir(&out).unwrap();
    // summary.json is a folder: refused before any trace is written.
    std::fs::create_dir(out.join("summary.json")).unwrap();
    let e = run(&[
        "simulate".as_ref(),
        "--bundled".as_ref(),
        "four-points".as_ref(),
        "--out".as_ref(),
        os(&out),
    ])
    .unwrap_err();
    assert!(
        e.contains("summary.json") && e.contains("a directory"),
        "{e}"
    );
    let names = |d: &Path| {
        let mut n: Vec<String> = std::fs::read_dir(d)
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        n.sort();
        n
    };
    assert_eq!(names(&out), ["summary.json"]);
    std::fs::remove_dir(out.join("summary.json")).unwrap();
    run(&[
        "simulate".as_ref(),
        "--bundled".as_ref(),
        "four-points".as_ref(),
        "--out".as_ref(),
        os(&out),
    ])
    .unwrap();
    let written = names(&out);
    assert!(written.contains(&"summary.json".to_string()), "{written:?}");
    assert!(
        written.iter().any(|n| n.starts_with("trace-")),
        "{written:?}"
    );
    assert!(written.iter().all(|n| !n.ends_with(".tmp")), "{written:?}");
    // The blackout study: its plot a folder, its table not written either.
    let study = dir.path().join("study");
    std::fs::create_dir_all(study.join("blackout.svg")).unwrap();
    let e = run(&[
        "blackout".as_ref(),
        "--bundled".as_ref(),
        "four-points".as_ref(),
        "--lengths".as_ref(),
        "1".as_ref(),
        "--out".as_ref(),
        os(&study),
    ])
    .unwrap_err();
    assert!(e.contains("blackout.svg"), "{e}");
    assert_eq!(names(&study), ["blackout.svg"]);
}

#[test]
fn the_memory_limit_goes_before_or_after_the_command() {
    let f = Files::new();
    let est = f.path("est.csv");
    let (s, l) = (f.path("setup.toml"), f.path("log.csv"));
    for args in [
        vec!["--max-memory", "16M", "replay"],
        vec!["replay", "--max-memory", "16M"],
    ] {
        let mut a: Vec<&std::ffi::OsStr> = args.iter().map(|s| s.as_ref()).collect();
        a.extend([
            "--setup".as_ref(),
            os(&s),
            "--log".as_ref(),
            os(&l),
            "--out".as_ref(),
            os(&est),
            "--scheme".as_ref(),
            "ekf".as_ref(),
        ]);
        run(&a).unwrap();
        // And applied: a limit below what the run holds refuses it.
        a[if args[0] == "replay" { 2 } else { 1 }] = "1K".as_ref();
        let e = run(&a).unwrap_err();
        assert!(e.contains("limit of 1.00 KiB"), "{e}");
    }
    // A simulate argument before another command is refused, not ignored.
    let e = run(&[
        "--bundled".as_ref(),
        "four-points".as_ref(),
        "replay".as_ref(),
        "--setup".as_ref(),
        os(&s),
        "--log".as_ref(),
        os(&l),
        "--out".as_ref(),
        os(&est),
    ])
    .unwrap_err();
    assert!(e.contains("belongs to `vislink simulate`"), "{e}");
}

#[test]
fn a_stream_replay_of_600_filter_tracks_fits_64_mib_and_is_refused_under_16_mib() {
    let f = Files::new();
    let mut tracks = String::from("t,id,X,Y,Z\n");
    for k in 0..3 {
        for i in 0..600 {
            let depth = if k == 0 { "3" } else { "" };
            tracks += &format!(
                "{},p{i},{},{},{depth}\n",
                0.005 + f64::from(k) * 0.03,
                (i % 30) * 20 - 300,
                (i / 30) * 20 - 200
            );
        }
    }
    std::fs::write(f.path("tracks.csv"), tracks).unwrap();
    let est = f.path("est.csv");
    let e = f
        .streams(&[
            "--out".as_ref(),
            os(&est),
            "--scheme".as_ref(),
            "ekf".as_ref(),
            "--max-memory".as_ref(),
            "16M".as_ref(),
        ])
        .unwrap_err();
    assert!(
        e.contains("tracks.csv: line 2:")
            && e.contains("600 live tracks")
            && e.contains("limit of 16.0 MiB"),
        "{e}"
    );
    assert!(f.outputs().is_empty(), "{:?}", f.outputs());
    // Under 64 MiB the filter's per-track blocks fit (the replay's capacity follows the
    // limit), and so do the same tracks with a plain scheme.
    for scheme in ["ekf", "rk4"] {
        f.streams(&[
            "--out".as_ref(),
            os(&est),
            "--scheme".as_ref(),
            scheme.as_ref(),
            "--max-memory".as_ref(),
            "64M".as_ref(),
        ])
        .unwrap();
    }
}
