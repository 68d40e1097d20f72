//! Hostile image sizes: a repeated label found at its own observation, the capacity refused
//! before any work, the counts of a timeline re-applied by late images not counted twice.

use std::sync::Arc;
use vislink_core::Camera;
use vislink_integrators::Rk4;
use vislink_robots::FreeCamera;
use vislink_stream::{Observation, StreamConfig, StreamError, StreamEstimator};

const START: [f64; 7] = [0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0];
const V: [f64; 6] = [0.1, 0.0, 0.3, 0.0, 0.0, 0.0];

fn estimator(capacity: usize) -> StreamEstimator {
    let mut s = StreamEstimator::new(
        Camera::new(800.0).unwrap(),
        None,
        Arc::new(FreeCamera),
        Box::new(Rk4::new()),
        StreamConfig {
            capacity,
            ..StreamConfig::default()
        },
    )
    .unwrap();
    s.start(0.0, &START).unwrap();
    s.input(0.0, &V, &[]).unwrap();
    s
}

fn labels(k: usize) -> Vec<String> {
    (0..k).map(|i| format!("track-{i}")).collect()
}

fn observations(ids: &[String]) -> Vec<Observation<'_>> {
    ids.iter()
        .enumerate()
        .map(|(i, id)| Observation {
            id,
            x: (i % 1000) as f64 * 0.5,
            y: (i / 1000) as f64 * 0.5,
            z: Some(2.0),
        })
        .collect()
}

#[test]
fn a_repeated_label_is_reported_at_its_own_observation() {
    let mut ids = labels(20_000);
    ids[15_001] = ids[3].clone();
    ids[17_000] = ids[2].clone();
    let mut s = estimator(100_000);
    let e = s.image(0.1, &observations(&ids)).unwrap_err();
    match &e {
        StreamError::DuplicateTrack {
            id, first, index, ..
        } => {
            assert_eq!((id.as_str(), *first, *index), ("track-3", 3, 15_001), "{e}");
        }
        other => panic!("{other}"),
    }
    assert_eq!(e.observation(), Some(15_001));
    assert!(e.to_string().contains("observations 4 and 15002"), "{e}");
    assert_eq!(s.counters().images, 0);
}

#[test]
fn more_labels_than_the_capacity_are_refused_at_the_first_one_over_it() {
    let ids = labels(50_000);
    let mut obs = observations(&ids);
    // Unlabelled detections add no track: the 1001st label is the one over the capacity.
    for o in obs.iter_mut().step_by(2) {
        o.id = "";
    }
    let mut s = estimator(1000);
    let e = s.image(0.1, &obs).unwrap_err();
    assert!(
        matches!(e, StreamError::Capacity { capacity: 1000, .. }),
        "{e}"
    );
    assert_eq!(e.observation(), Some(2001));
    // Within the capacity with tracks already live: the first birth over it.
    let mut s = estimator(10);
    s.image(0.1, &observations(&ids[..8])).unwrap();
    let e = s.image(0.2, &observations(&ids[..12])).unwrap_err();
    assert_eq!(e.observation(), Some(10), "{e}");
    assert_eq!(s.tracks().len(), 8);
}

#[test]
fn late_images_do_not_count_the_births_they_re_apply() {
    let ids = labels(2);
    let mut s = estimator(10);
    s.image(0.1, &observations(&ids[..1])).unwrap();
    s.input(0.2, &V, &[]).unwrap();
    s.image(0.3, &observations(&ids)).unwrap();
    s.input(0.4, &V, &[]).unwrap();
    // Each late image re-applies the birth of the second track at 0.3 s.
    for t in [0.15, 0.25, 0.35, 0.2] {
        let report = s.image(t, &observations(&ids[..1])).unwrap();
        assert!(report.late);
    }
    let c = s.counters();
    assert_eq!((c.images, c.late_images, c.births), (6, 4, 2), "{c:?}");
    // A late image that gives the second track an earlier birth: still two births.
    s.image(0.28, &observations(&ids)).unwrap();
    assert_eq!(s.counters().births, 2);
    assert_eq!(s.tracks()[1].born(), 0.28);
}

#[test]
fn an_integration_failure_is_told_as_one() {
    let mut s = estimator(10);
    s.image(0.1, &observations(&labels(1))).unwrap();
    // An angular rate the robot accepts but that no integration survives.
    s.input(0.2, &[0.0, 0.0, 0.0, 1e300, 0.0, 0.0], &[])
        .unwrap();
    let e = s.image(0.3, &observations(&labels(1))).unwrap_err();
    assert!(
        matches!(
            e,
            StreamError::Integration {
                from: 0.2,
                to: 0.3,
                ..
            }
        ),
        "{e}"
    );
    assert!(e.to_string().contains("inputs held since t = 0.2 s"), "{e}");
    assert_eq!(s.time(), 0.2);
}
