//! Empirical orders against the exact world (math §7.5), with the reusable harness of
//! `vislink_sim::convergence`, and the cost of holding the twist for the whole period.

use vislink::Reconstructor;
use vislink::TwistMode;
use vislink::registry::schemes;
use vislink_sim::convergence::{self, Motion, OrderRow};

fn motion() -> Motion {
    convergence::strong_superscout_motion().unwrap()
}

fn orders(name: &str, substeps: &[usize], mode: TwistMode) -> Vec<OrderRow> {
    let rows = convergence::study(&motion(), &|| schemes::by_name(name), substeps, mode).unwrap();
    for r in &rows {
        println!(
            "{name:>10} {mode:?} N = {:3}: max |s - s~| = {:.3e} px, max |z - z~| = {:.3e} m, orders {:?} {:?}",
            r.substeps, r.error.features_px, r.error.depth_m, r.order_features, r.order_depth
        );
    }
    rows
}

fn assert_orders(rows: &[OrderRow], expected: f64, tolerance: f64) {
    for r in &rows[1..] {
        for order in [r.order_features.unwrap(), r.order_depth.unwrap()] {
            assert!(
                (order - expected).abs() <= tolerance,
                "order {order:.3} at N = {} is not {expected} ± {tolerance}",
                r.substeps
            );
        }
    }
}

#[test]
fn euler_is_first_order() {
    assert_orders(
        &orders("euler", &[5, 10, 20, 40], TwistMode::Varying),
        1.0,
        0.2,
    );
}

#[test]
fn rk4_is_fourth_order() {
    assert_orders(
        &orders("rk4", &[5, 10, 20, 40], TwistMode::Varying),
        4.0,
        0.2,
    );
}

#[test]
fn held_twist_is_first_order_when_the_twist_varies() {
    let rows = orders("held-twist", &[10, 20, 40, 80], TwistMode::Varying);
    assert_orders(&rows, 1.0, 0.2);
}

#[test]
fn exact_solver_is_exact_at_every_sub_step_count() {
    for r in orders("exact", &[1, 10], TwistMode::Varying) {
        assert!(r.error.features_px < 1e-9, "{:e} px", r.error.features_px);
        assert!(r.error.depth_m < 1e-12, "{:e} m", r.error.depth_m);
    }
}

/// With the twist held for the whole period (the paper's Algorithm 4, case 1), RK4 converges
/// to the solution of the held-twist ODE, whose exact flow is the SE(3) exponential of
/// `Ts v_c(t_k)`, and not to the true motion: refining the sub-step cannot remove a
/// modelling error of order Ts.
#[test]
fn held_twist_period_is_a_modelling_error_that_rk4_converges_to() {
    let m = motion();
    let run = |name: &str, n: usize, mode: TwistMode| {
        convergence::run(&m, schemes::by_name(name).unwrap(), n, mode).unwrap()
    };
    let truth_rk4 = run("rk4", 40, TwistMode::Varying);
    let held_rk4 = run("rk4", 40, TwistMode::Constant);
    // The exact solution of the held-twist model: one SE(3) exponential per period.
    let held_exact = run("held-twist", 1, TwistMode::Constant);
    println!(
        "varying-twist RK4: {:.3e} px; held-twist RK4: {:.3e} px; held-twist exact flow: {:.3e} px",
        truth_rk4.features_px, held_rk4.features_px, held_exact.features_px
    );
    assert!(truth_rk4.features_px < 1e-7);
    assert!(
        held_rk4.features_px > 1.0,
        "holding the twist should cost pixels"
    );
    // RK4 under the held twist converges to the held-twist model's exact flow.
    assert!((held_rk4.features_px - held_exact.features_px).abs() < 1e-6);
    let gap = |n: usize| {
        let truth = convergence::truth(&m).unwrap();
        let mut est = vislink::Estimator::new(
            Box::new(vislink::Points::new(
                m.world.camera,
                m.world.landmarks.len(),
            )),
            Box::new(m.kinematics.clone()),
            schemes::by_name("rk4").unwrap(),
            vislink::EstimatorConfig {
                substeps: n,
                twist_mode: TwistMode::Constant,
            },
        )
        .unwrap();
        let mut held = vislink::Estimator::new(
            Box::new(vislink::Points::new(
                m.world.camera,
                m.world.landmarks.len(),
            )),
            Box::new(m.kinematics.clone()),
            schemes::by_name("held-twist").unwrap(),
            vislink::EstimatorConfig {
                substeps: 1,
                twist_mode: TwistMode::Constant,
            },
        )
        .unwrap();
        est.initialize(0.0, &truth[0], &m.start).unwrap();
        held.initialize(0.0, &truth[0], &m.start).unwrap();
        let mut worst: f64 = 0.0;
        for u in &m.inputs {
            est.predict(u, m.period).unwrap();
            held.predict(u, m.period).unwrap();
            worst = worst.max(convergence::state_error(held.state(), est.state()).features_px);
        }
        worst
    };
    let (g5, g10) = (gap(5), gap(10));
    println!("RK4 (held twist) to the held-twist flow: N = 5: {g5:.3e} px, N = 10: {g10:.3e} px");
    assert!(
        g10 < g5 / 10.0,
        "RK4 converges to the held-twist flow at order ~4"
    );
    assert!(g10 < 1e-5);
}
