//! The image bounds of a replay: a setup with `image_size` and no `principal_point` has its
//! principal point at the image's centre (the example log's blackout, all inside the image,
//! gives no out-of-view row), and a plug-in feature leaves the image by its image points,
//! named by its own noun.

use std::collections::HashMap;
use std::path::Path;
use vislink_core::{ComponentKind, CoreError, Feature, PartNoun};
use vislink_registry::{FeatureContext, Registry};
use vislink_replay::{ReplayOverrides, ReplaySetup, ReplaySummary, replay};

fn example(name: &str) -> String {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../scenarios/replay-example");
    std::fs::read_to_string(dir.join(name)).unwrap()
}

/// `log` replayed through `setup`: the summary and the estimates.
fn run(setup: &ReplaySetup, log: &str) -> (ReplaySummary, String) {
    let mut out = Vec::new();
    let summary = replay(
        setup,
        &ReplayOverrides::default(),
        log.as_bytes(),
        "log.csv",
        &mut out,
        "est.csv",
    )
    .unwrap();
    (summary, String::from_utf8(out).unwrap())
}

/// A still free camera and a point left of and above the image's centre, `(X, Y) = (-100,
/// -50)` px, through a blackout of two rows.
const STILL: &str = "t,vx,vy,vz,wx,wy,wz,X1,Y1,Z1\n0,0,0,0,0,0,0,-100,-50,2\n\
                     0.5,0,0,0,0,0,0,,,\n1,0,0,0,0,0,0,,,\n";

/// A free camera's setup with `camera` as its `[camera]` table.
fn still_setup(camera: &str) -> ReplaySetup {
    let text = format!(
        "[robot]\nkind = \"camera\"\n[camera]\nf = 800.0\n{camera}[estimator]\nscheme = \"rk4\"\n"
    );
    ReplaySetup::from_toml_str(&text, "setup.toml").unwrap()
}

#[test]
fn an_image_size_without_principal_point_centres_it() {
    let centred = still_setup("image_size = [640.0, 480.0]\n");
    assert_eq!(centred.camera.principal_point(), (320.0, 240.0));
    let (summary, _) = run(&centred, STILL);
    assert_eq!((summary.rows, summary.measured_rows), (3, 1));
    assert_eq!(
        summary.out_of_view_rows, 0,
        "{:?}",
        summary.first_out_of_view
    );
    // The check does fire: with the principal point at the corner, the point is outside.
    let corner = still_setup("principal_point = [0.0, 0.0]\nimage_size = [640.0, 480.0]\n");
    assert_eq!(run(&corner, STILL).0.out_of_view_rows, 2);
    // The example's setup without its principal point replays as with it written out.
    let example_setup = |line: &str| {
        let text = example("setup.toml").replace("principal_point = [320.0, 240.0]\n", line);
        assert!(text.contains("image_size = [640.0, 480.0]"));
        ReplaySetup::from_toml_str(&text, "setup.toml").unwrap()
    };
    let log = example("log.csv");
    let (implied, estimates) = run(&example_setup(""), &log);
    let (written, explicit) = run(&example_setup("principal_point = [320.0, 240.0]\n"), &log);
    assert_eq!(estimates, explicit);
    assert_eq!(implied.out_of_view_rows, written.out_of_view_rows);
}

/// A plug-in point of its own ("a dot"): it writes `interaction` and its noun only, no
/// `out_of_view`; state `(X, Y, z)` in centred pixels and metres.
struct Dot {
    f: f64,
}

impl Feature for Dot {
    fn name(&self) -> String {
        "dot".into()
    }
    fn dim(&self) -> usize {
        3
    }
    fn component_kind(&self, i: usize) -> ComponentKind {
        [
            ComponentKind::Measured,
            ComponentKind::Measured,
            ComponentKind::Hidden,
        ][i]
    }
    fn component_name(&self, i: usize) -> String {
        ["Xd", "Yd", "Zd"][i].into()
    }
    fn check_state(&self, s: &[f64]) -> Result<(), CoreError> {
        CoreError::check_len("state", 3, s)?;
        CoreError::check_finite("state", s)
    }
    fn part_noun(&self) -> PartNoun {
        PartNoun::new("dot", "dots")
    }
    // The point's image motion (math §1.2).
    fn interaction(&self, s: &[f64], out: &mut [f64]) -> Result<(), CoreError> {
        let (f, x, y, z) = (self.f, s[0], s[1], s[2]);
        out.copy_from_slice(&[
            -f / z,
            0.0,
            x / z,
            x * y / f,
            -(f + x * x / f),
            y,
            0.0,
            -f / z,
            y / z,
            f + y * y / f,
            -x * y / f,
            -x,
            0.0,
            0.0,
            -1.0,
            -y * z / f,
            x * z / f,
            0.0,
        ]);
        Ok(())
    }
}

/// A free camera turning right over a blackout: the dot, at the image's right edge, leaves
/// the image through its default image points (`(X, Y)`); the summary and the first
/// out-of-view row speak of it as the feature does.
#[test]
fn a_plug_in_feature_leaves_the_image_by_its_image_points_and_its_own_noun() {
    let mut registry = Registry::builtin();
    registry
        .add_feature("dot", |_: HashMap<String, f64>, c: &FeatureContext<'_>| {
            Ok(Box::new(Dot {
                f: c.camera.focal_px(),
            }))
        })
        .unwrap();
    let text = "[robot]\nkind = \"camera\"\n[camera]\nf = 800.0\nimage_size = [640.0, 480.0]\n\
                [feature]\nkind = \"dot\"\n[estimator]\nscheme = \"rk4\"\nsubsteps = 4\n";
    let setup = ReplaySetup::from_toml_str_with(text, "setup.toml", &registry).unwrap();
    let log = "t,vx,vy,vz,wx,wy,wz,Xd,Yd,Zd\n0,0,0,0,0,-0.5,0,300,0,2\n0.5,0,0,0,0,0,0,,,\n\
               1,0,0,0,0,0,0,,,\n";
    let mut out = Vec::new();
    let summary = replay(
        &setup,
        &ReplayOverrides::default(),
        log.as_bytes(),
        "log.csv",
        &mut out,
        "est.csv",
    )
    .unwrap();
    assert_eq!(summary.part_noun.count(summary.points), "1 dot");
    assert_eq!(summary.out_of_view_rows, 2, "{summary:?}");
    let first = summary.first_out_of_view.unwrap();
    assert_eq!((first.part.as_str(), first.line), ("dot 1", 3));
    // Turning right by 0.25 rad moves the dot right by more than the 20 px left to the edge.
    assert!(first.value > 320.0, "{first:?}");
}
