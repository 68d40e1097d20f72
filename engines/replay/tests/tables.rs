//! The log formats as tables: every bundled LOG.csv read and written back bit for bit, the
//! bundled TRACKS.csv read and written back to the same numbers (its text has fixed
//! decimals, `0.000000`, which the writer's shortest form writes `0`; the second round trip
//! is then bit for bit), and a bad cell refused at its file, line and column, on reading and
//! on writing.

use std::path::{Path, PathBuf};
use vislink_replay::{LogTable, ReplaySetup, read_log, read_tracks, write_log, write_tracks};

fn repository(path: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../..")
        .join(path)
}

#[test]
fn every_bundled_log_round_trips_bit_for_bit() {
    for (setup, log) in [
        (
            "scenarios/replay-example/setup.toml",
            "scenarios/replay-example/log.csv",
        ),
        (
            "scenarios/replay-example/noisy-setup.toml",
            "scenarios/replay-example/noisy-log.csv",
        ),
        (
            "scenarios/calibrated-example/setup.toml",
            "scenarios/calibrated-example/log.csv",
        ),
    ] {
        let setup = ReplaySetup::from_file(&repository(setup)).unwrap();
        let text = std::fs::read(repository(log)).unwrap();
        let table = read_log(&setup, text.as_slice(), log).unwrap();
        assert!(table.rows() > 1 && table.columns[0] == "t", "{log}");
        let mut out = Vec::new();
        write_log(&setup, &table, &mut out, log).unwrap();
        assert!(out == text, "{log} differs after a round trip");
    }
}

#[test]
fn the_bundled_tracks_round_trip_to_the_same_numbers() {
    let dir = "engines/replay/tests/data/tum-fr1-rpy-klt";
    let setup = ReplaySetup::from_file(&repository(&format!("{dir}/setup.toml"))).unwrap();
    let text = std::fs::read(repository(&format!("{dir}/TRACKS.csv"))).unwrap();
    let table = read_tracks(&setup, text.as_slice(), "TRACKS.csv").unwrap();
    assert_eq!(table.columns, ["t", "id", "u", "v", "z"]);
    let rows = text
        .split(|&b| b == b'\n')
        .filter(|l| !l.is_empty())
        .count()
        - 1;
    assert_eq!(table.rows(), rows);
    let mut once = Vec::new();
    write_tracks(&setup, &table, &mut once, "TRACKS.csv").unwrap();
    let again = read_tracks(&setup, once.as_slice(), "TRACKS.csv").unwrap();
    // The same numbers bit for bit (NaN where a depth is missing), the same labels.
    let bits =
        |t: &vislink_replay::TracksTable| t.values.iter().map(|v| v.to_bits()).collect::<Vec<_>>();
    assert_eq!(bits(&again), bits(&table));
    assert_eq!(again.ids, table.ids);
    let mut twice = Vec::new();
    write_tracks(&setup, &again, &mut twice, "TRACKS.csv").unwrap();
    assert!(twice == once);
}

#[test]
fn bad_cells_are_refused_at_their_file_line_and_column() {
    let setup = ReplaySetup::from_toml_str(
        "[robot]\nkind = \"camera\"\n[camera]\nf = 800.0\n[estimator]\nscheme = \"rk4\"\n",
        "setup.toml",
    )
    .unwrap();
    let log = "t,vx,vy,vz,wx,wy,wz,X1,Y1,Z1\n0,0,0,0.5,0,0,0,0,0,2\n1,0,0,abc,0,0,0,,,\n";
    let e = read_log(&setup, log.as_bytes(), "log.csv")
        .unwrap_err()
        .to_string();
    assert!(e.starts_with("log.csv: line 3, column 4 `vz`"), "{e}");
    let tracks = "t,id,X,Y,Z\n0,a,1,2,3\n0.1,a,1e300,2,\n";
    let e = read_tracks(&setup, tracks.as_bytes(), "tracks.csv")
        .unwrap_err()
        .to_string();
    assert!(e.starts_with("tracks.csv: line 3, column 3 `X`"), "{e}");
    // Writing: a row whose time goes back is refused where it would be in the file, and
    // nothing is written.
    let good = "t,vx,vy,vz,wx,wy,wz,X1,Y1,Z1\n0,0,0,0.5,0,0,0,0,0,2\n1,0,0,0.5,0,0,0,,,\n";
    let mut table: LogTable = read_log(&setup, good.as_bytes(), "log.csv").unwrap();
    table.values[10] = -1.0;
    let mut out = Vec::new();
    let e = write_log(&setup, &table, &mut out, "out.csv")
        .unwrap_err()
        .to_string();
    assert!(
        e.starts_with("out.csv: line 3, column 1 `t`") && e.contains("increase"),
        "{e}"
    );
    assert!(out.is_empty());
}
