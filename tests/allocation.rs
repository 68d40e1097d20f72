//! The per-control-period path allocates nothing after setup (counting allocator).

use crate::support::alloc_counter::count_allocations;
use vislink::sim::{convergence, schemes};
use vislink::{Estimator, EstimatorConfig, Points, TwistMode};

#[test]
fn a_control_period_allocates_nothing() {
    let m = convergence::strong_superscout_motion().unwrap();
    let truth = convergence::truth(&m).unwrap();
    for name in [
        "euler",
        "rk4",
        "abm4",
        "bdf4",
        "abm4-cont",
        "bdf4-cont",
        "held-twist",
        "exact",
    ] {
        for twist_mode in [TwistMode::Varying, TwistMode::Constant] {
            let mut e = Estimator::new(
                Box::new(Points::new(m.world.camera, m.world.landmarks.len())),
                Box::new(m.kinematics.clone()),
                schemes::by_name(name).unwrap(),
                EstimatorConfig {
                    substeps: 10,
                    twist_mode,
                },
            )
            .unwrap();
            e.initialize(0.0, &truth[0], &m.start).unwrap();
            let (count, result) = count_allocations(|| {
                for (u, image) in m.inputs.iter().zip(&truth[1..]) {
                    e.predict(u, m.period)?;
                    e.measure(image)?;
                }
                Ok::<(), vislink::CoreError>(())
            });
            result.unwrap();
            assert_eq!(count, 0, "{name} ({twist_mode:?}) allocated {count} times");
        }
    }
}
