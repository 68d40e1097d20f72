//! The per-control-period path allocates nothing after setup (counting allocator): every
//! scheme by name (table schemes and variants), both twist modes, both point layouts, on a
//! small set and on a set large enough for chunked steps.

use crate::support::{self, alloc_counter::count_allocations};
use vislink::features::PointCloud;
use vislink::registry::schemes;
use vislink::{Estimator, EstimatorConfig, Feature, Points, Reconstructor, TwistMode};
use vislink_sim::convergence;

/// Counts the allocations of at most `periods` control periods (predict, and measure the
/// truth every other period) after setup, for `scheme` on `motion` with `Points` or, if
/// `cloud`, a `PointCloud`.
fn allocations(
    motion: &convergence::Motion,
    truth: &[Vec<f64>],
    scheme: &str,
    twist_mode: TwistMode,
    cloud: bool,
    periods: usize,
) -> u64 {
    let n = motion.world.landmarks.len();
    let layout = PointCloud::new(motion.world.camera, n);
    let feature: Box<dyn Feature> = if cloud {
        Box::new(layout.clone())
    } else {
        Box::new(Points::new(motion.world.camera, n))
    };
    let states: Vec<Vec<f64>> = truth
        .iter()
        .map(|s| {
            if cloud {
                let mut out = vec![0.0; s.len()];
                layout.from_interleaved(s, &mut out).unwrap();
                out
            } else {
                s.clone()
            }
        })
        .collect();
    let mut e = Estimator::new(
        feature,
        Box::new(motion.kinematics.clone()),
        schemes::by_name(scheme).unwrap(),
        EstimatorConfig {
            substeps: 10,
            twist_mode,
        },
    )
    .unwrap();
    e.initialize(0.0, &states[0], &motion.start).unwrap();
    let (count, result) = count_allocations(|| {
        for (k, (u, image)) in motion.inputs.iter().zip(&states[1..]).enumerate() {
            if k == periods {
                break;
            }
            e.predict(u, motion.period)?;
            // Measure every other period: the blackout periods in between keep histories.
            if k % 2 == 1 {
                e.measure(image)?;
            }
        }
        Ok::<(), vislink::CoreError>(())
    });
    result.unwrap();
    count
}

#[test]
fn a_control_period_allocates_nothing() {
    let m = convergence::strong_superscout_motion().unwrap();
    let truth = convergence::truth(&m).unwrap();
    for name in schemes::NAMES.iter().chain(&schemes::VARIANTS) {
        for twist_mode in [TwistMode::Varying, TwistMode::Constant] {
            for cloud in [false, true] {
                let count = allocations(&m, &truth, name, twist_mode, cloud, usize::MAX);
                assert_eq!(
                    count, 0,
                    "{name} ({twist_mode:?}, cloud: {cloud}) allocated {count} times"
                );
            }
        }
    }
}

/// 400 points: RK4, ABM4 (and BDF4's starter) take their chunked steps.
#[test]
fn chunked_control_periods_allocate_nothing() {
    let m = convergence::dense_plane_motion(400).unwrap();
    let truth = convergence::truth(&m).unwrap();
    for name in schemes::NAMES.iter().chain(&schemes::VARIANTS) {
        for cloud in [false, true] {
            let count = allocations(&m, &truth, name, TwistMode::Varying, cloud, 4);
            assert_eq!(count, 0, "{name} (cloud: {cloud}) allocated {count} times");
        }
    }
}

/// The parallel cloud's rigid transforms (a caller-provided pool, 20 000 points moved 10
/// times a period: above the parallel thresholds) allocate nothing on the calling thread
/// after the first period.
#[test]
fn parallel_exact_periods_allocate_nothing() {
    let pool = support::pool_of_two();
    let m = convergence::dense_plane_motion(20_000).unwrap();
    let n = m.world.landmarks.len();
    let cloud = PointCloud::with_pool(m.world.camera, n, pool);
    let exact = support::exact_start(&m);
    let mut start = vec![0.0; 3 * n];
    cloud.from_interleaved(&exact, &mut start).unwrap();
    let mut e = Estimator::new(
        Box::new(cloud),
        Box::new(m.kinematics.clone()),
        schemes::by_name("exact").unwrap(),
        EstimatorConfig {
            substeps: 10,
            twist_mode: TwistMode::Varying,
        },
    )
    .unwrap();
    e.initialize(0.0, &start, &m.start).unwrap();
    // The first use of the pool from this thread sets up its latch.
    e.predict(&m.inputs[0], m.period).unwrap();
    let (count, result) = count_allocations(|| {
        for u in &m.inputs[1..6] {
            e.predict(u, m.period)?;
        }
        Ok::<(), vislink::CoreError>(())
    });
    result.unwrap();
    assert_eq!(count, 0, "parallel exact allocated {count} times");
}

/// RK4 and ABM4 on a pool (`with_pool`, 2 threads, 20 000 points in both batch layouts and
/// as `Points`, changing and repeated inputs) allocate nothing on the calling thread after
/// the first period.
#[test]
fn parallel_rk4_and_abm4_periods_allocate_nothing() {
    let pool = support::pool_of_two();
    let m = convergence::dense_plane_motion(20_000).unwrap();
    let n = m.world.landmarks.len();
    let exact = support::exact_start(&m);
    for (kind, name) in (0..3).flat_map(|k| [(k, "rk4"), (k, "abm4")]) {
        let mut start = vec![0.0; 3 * n];
        let feature: Box<dyn Feature> = match kind {
            0 => {
                start.copy_from_slice(&exact);
                Box::new(Points::new(m.world.camera, n))
            }
            1 => {
                let cloud = PointCloud::new(m.world.camera, n);
                cloud.from_interleaved(&exact, &mut start).unwrap();
                Box::new(cloud)
            }
            _ => {
                let cloud = vislink::InverseDepthCloud::new(m.world.camera, n);
                cloud.from_interleaved(&exact, &mut start).unwrap();
                Box::new(cloud)
            }
        };
        let mut e = Estimator::new(
            feature,
            Box::new(m.kinematics.clone()),
            if name == "rk4" {
                Box::new(vislink::Rk4::with_pool(pool.clone()))
            } else {
                Box::new(vislink::Abm4::with_pool(
                    vislink::integrators::HistoryPolicy::RestartEachPeriod,
                    pool.clone(),
                ))
            },
            EstimatorConfig {
                substeps: 10,
                twist_mode: TwistMode::Varying,
            },
        )
        .unwrap();
        e.initialize(0.0, &start, &m.start).unwrap();
        // The first use of the pool from this thread sets up its latch.
        e.predict(&m.inputs[0], m.period).unwrap();
        let (count, result) = count_allocations(|| {
            for u in m.inputs[1..4].iter().chain([&m.inputs[4]; 3]) {
                e.predict(u, m.period)?;
            }
            Ok::<(), vislink::CoreError>(())
        });
        result.unwrap();
        assert_eq!(
            count, 0,
            "parallel {name} (layout {kind}) allocated {count} times"
        );
    }
}

/// Periods at once (`predict`) on 400 points whose inputs repeat: RK4, ABM4 continuing its
/// history chunk by chunk, and the exact solvers' sequences of moves allocate nothing.
#[test]
fn periods_at_once_with_repeated_inputs_allocate_nothing() {
    let m = convergence::dense_plane_motion(400).unwrap();
    let truth = convergence::truth(&m).unwrap();
    let n = m.world.landmarks.len();
    for name in ["rk4", "abm4", "abm4-cont", "exact", "held-twist"] {
        for cloud in [false, true] {
            let feature: Box<dyn Feature> = if cloud {
                Box::new(PointCloud::new(m.world.camera, n))
            } else {
                Box::new(Points::new(m.world.camera, n))
            };
            let start = if cloud {
                let mut out = vec![0.0; 3 * n];
                PointCloud::new(m.world.camera, n)
                    .from_interleaved(&truth[0], &mut out)
                    .unwrap();
                out
            } else {
                truth[0].clone()
            };
            let mut e = Estimator::new(
                feature,
                Box::new(m.kinematics.clone()),
                schemes::by_name(name).unwrap(),
                EstimatorConfig {
                    substeps: 10,
                    twist_mode: TwistMode::Varying,
                },
            )
            .unwrap();
            e.initialize(0.0, &start, &m.start).unwrap();
            let (count, result) = count_allocations(|| {
                for u in [&m.inputs[0], &m.inputs[0], &m.inputs[1], &m.inputs[1]] {
                    e.predict(u, m.period)?;
                }
                Ok::<(), vislink::CoreError>(())
            });
            result.unwrap();
            assert_eq!(count, 0, "{name} (cloud: {cloud}) allocated {count} times");
        }
    }
}

/// The filter's fast algebra (from 64 states: the structured prediction, faer's update)
/// allocates nothing per period either, with and without inverse depth, once its first
/// period has run (faer's kernels set up their per-thread buffers at their first call).
#[test]
fn a_large_filters_periods_allocate_nothing() {
    use vislink::filter::{Ekf, EkfConfig, FilterError, NoiseModel};
    let points = 40;
    let m = convergence::dense_plane_motion(points).expect("dense plane");
    let truth = convergence::truth(&m).expect("truth");
    for inverse_depth in [true, false] {
        let mut ekf = Ekf::new(
            Box::new(Points::new(m.world.camera, points)),
            Box::new(m.kinematics.clone()),
            schemes::by_name("rk4").expect("scheme"),
            EkfConfig {
                substeps: 10,
                twist_mode: TwistMode::Varying,
                inverse_depth,
                ..EkfConfig::default()
            },
            NoiseModel {
                features_px: 0.5,
                inputs_rel: 0.02,
                depth_rel: Some(0.5),
            },
        )
        .expect("filter");
        ekf.initialize(0.0, &truth[0], &m.start)
            .expect("initialize");
        ekf.predict(&m.inputs[0], m.period).expect("predict");
        ekf.update(&truth[1], None).expect("update");
        let mask: Vec<bool> = (0..3 * points).map(|i| i % 6 < 3).collect();
        let (count, result) = count_allocations(|| {
            for k in 1..5 {
                ekf.predict(&m.inputs[k], m.period)?;
                let mask = (k % 2 == 0).then_some(&mask[..]);
                ekf.update(&truth[k + 1], mask)?;
            }
            Ok::<(), FilterError>(())
        });
        result.expect("periods");
        assert_eq!(
            count, 0,
            "{count} allocations in 4 periods (inverse depth {inverse_depth})"
        );
    }
}
