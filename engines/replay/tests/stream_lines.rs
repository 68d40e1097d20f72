//! A stream replay's refusals cite the offending row's own file and line: a repeated label at
//! its second row, a bad depth at its row, inputs that no integration survives at their
//! INPUTS.csv row (not at the image that first integrated them).

use vislink_replay::{
    ReplayError, ReplayOverrides, ReplaySetup, StreamOptions, StreamSummary, replay_streams_with,
};

const SETUP: &str =
    "[robot]\nkind = \"camera\"\n[camera]\nf = 800.0\n[estimator]\nscheme = \"rk4\"\n";
const INPUTS: &str = "t,vx,vy,vz,wx,wy,wz\n0,0,0,0.1,0,0,0\n0.1,0,0,0.1,0,0,0\n0.2,0,0,0.1,0,0,0\n0.3,0,0,0.1,0,0,0\n";

fn run(inputs: &str, tracks: &str, strict: bool) -> Result<StreamSummary, ReplayError> {
    let setup = ReplaySetup::from_toml_str(SETUP, "setup.toml").unwrap();
    let mut out = Vec::new();
    replay_streams_with(
        &setup,
        &ReplayOverrides::default(),
        StreamOptions { strict },
        (inputs.as_bytes(), "inputs.csv"),
        (tracks.as_bytes(), "tracks.csv"),
        (&mut out, "est.csv"),
        None,
    )
}

fn replay(inputs: &str, tracks: &str) -> String {
    run(inputs, tracks, true).unwrap_err().to_string()
}

/// TRACKS.csv of one image at 0.05 s with `n` labelled rows (lines 2..n+1), row `k` (from 0)
/// replaced by `odd`.
fn tracks(n: usize, k: usize, odd: &str) -> String {
    let mut text = String::from("t,id,X,Y,Z\n");
    for i in 0..n {
        if i == k {
            text.push_str(odd);
        } else {
            text.push_str(&format!("0.05,p{i},{},{},2", i % 50, i / 50));
        }
        text.push('\n');
    }
    text
}

#[test]
fn a_repeated_label_is_cited_at_its_own_row() {
    let m = replay(INPUTS, &tracks(600, 500, "0.05,p3,1,1,2"));
    assert!(
        m.contains("tracks.csv: line 502") && m.contains("twice"),
        "{m}"
    );
}

#[test]
fn a_birth_without_depth_waits_and_strict_cites_its_own_row() {
    let text = tracks(40, 30, "0.05,p30,1,1,") + "0.15,p30,1,1,\n0.25,p30,1,1,2\n";
    let m = replay(INPUTS, &text);
    assert!(
        m.contains("tracks.csv: line 32") && m.contains("without a depth"),
        "{m}"
    );
    let s = run(INPUTS, &text, false).unwrap();
    assert_eq!(
        (s.waiting, s.first_waiting_line, s.births),
        (2, Some(32), 40)
    );
}

#[test]
fn inputs_no_integration_survives_are_cited_at_their_row() {
    let inputs = INPUTS.replace("0.1,0,0,0.1,0,0,0", "0.1,0,0,0.1,1e300,0,0");
    let text = "t,id,X,Y,Z\n0.05,a,1,1,2\n0.15,a,1,1,2\n";
    let m = replay(&inputs, text);
    assert!(
        m.contains("inputs.csv: line 3") && m.contains("integrating"),
        "{m}"
    );
}

#[test]
fn an_image_position_beyond_any_image_is_refused_at_its_cell() {
    // f = 800 px: beyond 10^6 focal lengths (8e8 px) no camera sees a point.
    for (odd, column) in [
        ("0.05,p500,1e300,1,2", "column 3 `X`"),
        ("0.05,p500,1,-1e300,2", "column 4 `Y`"),
        ("0.05,p500,8.1e8,1,2", "column 3 `X`"),
    ] {
        let m = replay(INPUTS, &tracks(600, 500, odd));
        assert!(
            m.contains("tracks.csv: line 502")
                && m.contains(column)
                && m.contains("beyond any image"),
            "{m}"
        );
        assert!(!m.contains("000000000"), "{m}");
    }
    // Raw pixels of the ideal camera: u = 1e300 is refused at its own cell too.
    let raw = "t,id,u,v,z\n0.05,a,1,1,2\n0.05,b,1e300,1,2\n";
    let m = replay(INPUTS, raw);
    assert!(
        m.contains("tracks.csv: line 3") && m.contains("column 3 `u`") && m.contains("beyond"),
        "{m}"
    );
    // Within the bound, a far point is a point (accepted, not refused).
    assert!(run(INPUTS, &tracks(3, 1, "0.05,p1,7.9e8,1,2"), false).is_ok());
}
