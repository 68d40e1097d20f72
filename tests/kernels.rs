//! The fused kernels are fast paths, not a second contract: a feature that offers none (only
//! the contract methods of `Feature`) must give every scheme the same periods as the
//! built-in feature with its kernels, bit for bit: the states, the statuses, the evaluation
//! counts, the errors of a failing period.

use crate::period_fusion::layout;
use crate::support::ContractOnly;
use vislink::features::PointCloud;
use vislink::registry::schemes;
use vislink::{Estimator, EstimatorConfig, Feature, Kinematics, Points, Reconstructor, TwistMode};
use vislink_sim::convergence;

fn feature(m: &convergence::Motion, cloud: bool, bounded: bool) -> Box<dyn Feature> {
    let n = m.world.landmarks.len();
    let mut camera = m.world.camera;
    if bounded {
        // A VGA image: the status names the first point outside it.
        camera = camera
            .with_principal_point(320.0, 240.0)
            .unwrap()
            .with_image_size(640.0, 480.0)
            .unwrap();
    }
    if cloud {
        Box::new(PointCloud::new(camera, n))
    } else {
        Box::new(Points::new(camera, n))
    }
}

fn estimator(
    feature: Box<dyn Feature>,
    m: &convergence::Motion,
    scheme: &str,
    n: usize,
) -> Estimator {
    Estimator::new(
        feature,
        Box::new(m.kinematics.clone()),
        schemes::by_name(scheme).unwrap(),
        EstimatorConfig {
            substeps: n,
            twist_mode: TwistMode::Varying,
        },
    )
    .unwrap()
}

fn bits(state: &[f64]) -> Vec<u64> {
    state.iter().map(|x| x.to_bits()).collect()
}

/// Every scheme, both layouts, 403 points (chunked periods) and 10, 1 and 10 sub-steps, with
/// and without image bounds, over periods whose inputs change, repeat and follow a
/// measurement: the feature with kernels and the same feature without agree bit for bit.
#[test]
fn a_feature_without_kernels_gives_the_same_periods() {
    for n in [403, 10] {
        let m = convergence::dense_plane_motion(n).unwrap();
        let truth = convergence::truth(&m).unwrap();
        let u = &m.inputs;
        let plan = [
            (&u[0], false),
            (&u[1], false),
            (&u[1], true),
            (&u[2], false),
        ];
        for name in schemes::NAMES.iter().chain(&schemes::VARIANTS) {
            for (cloud, bounded) in [(false, false), (true, false), (false, true), (true, true)] {
                for substeps in [1, 10] {
                    let what = format!(
                        "n = {n}, {name}, cloud {cloud}, bounded {bounded}, N = {substeps}"
                    );
                    let with = feature(&m, cloud, bounded);
                    assert!(
                        with.kernels().is_some(),
                        "{what}: the built-in offers kernels"
                    );
                    let without = ContractOnly(feature(&m, cloud, bounded));
                    assert!(without.kernels().is_none());
                    let mut fast = estimator(with, &m, name, substeps);
                    let mut plain = estimator(Box::new(without), &m, name, substeps);
                    let start = layout(&m, cloud, &truth[0]);
                    fast.initialize(0.0, &start, &m.start).unwrap();
                    plain.initialize(0.0, &start, &m.start).unwrap();
                    for (k, (inputs, measure)) in plan.iter().enumerate() {
                        let a = fast.predict(inputs, m.period);
                        let b = plain.predict(inputs, m.period);
                        assert_eq!(a, b, "{what}, period {k}");
                        assert_eq!(
                            bits(fast.state()),
                            bits(plain.state()),
                            "{what}, period {k}"
                        );
                        assert_eq!(fast.status(), plain.status(), "{what}, period {k}");
                        assert_eq!(
                            fast.evaluations(),
                            plain.evaluations(),
                            "{what}, period {k}"
                        );
                        if *measure {
                            let image = layout(&m, cloud, &truth[k + 1]);
                            fast.measure(&image).unwrap();
                            plain.measure(&image).unwrap();
                        }
                    }
                }
            }
        }
    }
}

/// A period in which points cross `z = 0`: the same error with and without kernels, and
/// the state unchanged in both.
#[test]
fn a_failing_period_fails_the_same_without_kernels() {
    let m = convergence::dense_plane_motion(403).unwrap();
    let truth = convergence::truth(&m).unwrap();
    let inputs = [0.8, 0.0, 0.0];
    let vz = m.kinematics.twist(&m.start, &inputs).unwrap().to_array()[2];
    let h = m.period / 10.0;
    let mut state = truth[0].clone();
    state[3 * 200 + 2] = 2.5 * vz * h;
    state[3 * 10 + 2] = 7.5 * vz * h;
    for name in schemes::NAMES.iter().chain(&schemes::VARIANTS) {
        for cloud in [false, true] {
            let start = layout(&m, cloud, &state);
            let mut fast = estimator(feature(&m, cloud, false), &m, name, 10);
            let mut plain = estimator(
                Box::new(ContractOnly(feature(&m, cloud, false))),
                &m,
                name,
                10,
            );
            fast.initialize(0.0, &start, &m.start).unwrap();
            plain.initialize(0.0, &start, &m.start).unwrap();
            let a = fast.predict(&inputs, m.period).unwrap_err();
            let b = plain.predict(&inputs, m.period).unwrap_err();
            assert_eq!(a, b, "{name}, cloud {cloud}");
            assert_eq!(fast.state(), &start[..], "{name}: state unchanged");
            assert_eq!(plain.state(), &start[..], "{name}: state unchanged");
        }
    }
}
