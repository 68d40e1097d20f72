//! ABM4 and BDF4 (math §7.2–7.5): orders against the exact world with the per-period
//! restart and with the history carried across the input jumps, cost in evaluations of `φ`,
//! Newton iterations, stiffness, allocation, and the constant-step checks.

use crate::support::alloc_counter::count_allocations;
use vislink::core::{BlockLayout, FeatureSystem, FnSystem, SystemScratch};
use vislink::integrators::{Abm4, Bdf4};
use vislink::registry::schemes;
use vislink::{
    Boundary, CoreError, Estimator, EstimatorConfig, Integrator, Points, Reconstructor, System,
    TwistMode,
};
use vislink_sim::convergence::{self, Motion, OrderRow};

const SUBSTEPS: [usize; 5] = [5, 10, 20, 40, 80];

fn motion() -> Motion {
    convergence::strong_superscout_motion().unwrap()
}

fn orders(name: &str) -> Vec<OrderRow> {
    let rows = convergence::study(
        &motion(),
        &|| schemes::by_name(name),
        &SUBSTEPS,
        TwistMode::Varying,
    )
    .unwrap();
    for r in &rows {
        println!(
            "{name:>10} N = {:3}: max |s - s~| = {:.3e} px, max |z - z~| = {:.3e} m, orders s {} z {}",
            r.substeps,
            r.error.features_px,
            r.error.depth_m,
            r.order_features.map_or("-".into(), |o| format!("{o:.2}")),
            r.order_depth.map_or("-".into(), |o| format!("{o:.2}")),
        );
    }
    rows
}

/// With the history restarted at every period, ABM4 and BDF4 are fourth order; they approach
/// 4 from below because 3 of the N sub-steps of every period are RK4 steps with a much
/// smaller error constant (math §7.5: the error behaves like (N − 3)/N⁵, which predicts
/// 3.19, 3.72, 3.88, 3.94).
#[test]
fn abm4_and_bdf4_are_fourth_order_with_the_per_period_restart() {
    for (name, low, high) in [("abm4", 2.9, 3.6), ("bdf4", 2.5, 3.4)] {
        let rows = orders(name);
        let first = rows[1].order_features.unwrap();
        assert!(
            (low..=high).contains(&first),
            "{name}: order {first:.3} at N = 5 → 10 is not in [{low}, {high}]"
        );
        for r in &rows[2..] {
            let o = r.order_features.unwrap();
            assert!(
                o > first - 0.05 && o < 4.15,
                "{name}: order {o:.3} at N = {} does not approach 4 from below",
                r.substeps
            );
        }
        let last = &rows[4];
        for o in [last.order_features.unwrap(), last.order_depth.unwrap()] {
            assert!(
                (o - 4.0).abs() <= 0.15,
                "{name}: order {o:.3} at N = 40 → 80 is not 4 ± 0.15"
            );
        }
    }
}

/// The seed-like variants carry the history across the jumps of the inputs: first order.
#[test]
fn carried_histories_drop_to_first_order() {
    for name in schemes::VARIANTS {
        let rows = orders(name);
        for r in &rows[2..] {
            for o in [r.order_features.unwrap(), r.order_depth.unwrap()] {
                assert!(
                    (o - 1.0).abs() <= 0.25,
                    "{name}: order {o:.3} at N = {} is not ~1",
                    r.substeps
                );
            }
        }
        // And at equal N they are far worse than the restarted schemes.
        let restarted = orders(&name.replace("-cont", ""));
        assert!(rows[4].error.features_px > 1e3 * restarted[4].error.features_px);
    }
}

/// A [`System`] wrapper that counts calls of `rate`, and optionally hides the inner system's
/// analytic Jacobian (so that BDF4 falls back to finite differences of `rate`).
struct Counting<'a> {
    inner: &'a mut dyn System,
    rates: u64,
    jacobians: u64,
    hide_jacobian: bool,
}

impl<'a> Counting<'a> {
    fn new(inner: &'a mut dyn System, hide_jacobian: bool) -> Self {
        Counting {
            inner,
            rates: 0,
            jacobians: 0,
            hide_jacobian,
        }
    }
}

impl System for Counting<'_> {
    fn dim(&self) -> usize {
        self.inner.dim()
    }
    fn rate(&mut self, t: f64, psi: &[f64], out: &mut [f64]) -> Result<(), CoreError> {
        self.rates += 1;
        self.inner.rate(t, psi, out)
    }
    fn jacobian_layout(&self) -> BlockLayout<'_> {
        self.inner.jacobian_layout()
    }
    fn rate_jacobian(&mut self, t: f64, psi: &[f64], out: &mut [f64]) -> Result<(), CoreError> {
        if self.hide_jacobian {
            return Err(CoreError::Unsupported {
                what: "analytic rate Jacobian",
                by: "the counting wrapper".into(),
            });
        }
        self.jacobians += 1;
        self.inner.rate_jacobian(t, psi, out)
    }
}

/// Runs `f(system, t0, h, psi)` on the first period of the strong Super-Scout motion, from
/// the exact state.
fn on_first_period<R>(f: impl FnOnce(&mut dyn System, f64, &mut [f64]) -> R) -> R {
    let m = motion();
    let truth = convergence::truth(&m).unwrap();
    let points = Points::new(m.world.camera, m.world.landmarks.len());
    let mut scratch = SystemScratch::new(&points, m.kinematics.as_ref());
    let mut system = FeatureSystem::new(
        &points,
        m.kinematics.as_ref(),
        0.0,
        &m.start,
        &m.inputs[0],
        TwistMode::Varying,
        &mut scratch,
    )
    .unwrap();
    let mut psi = truth[0].clone();
    f(&mut system, m.period, &mut psi)
}

#[test]
fn abm4_costs_two_evaluations_per_step() {
    // Step by step: RK4 starter steps cost 4, every PECE step exactly 2.
    on_first_period(|system, period, psi| {
        let n = 20;
        let h = period / n as f64;
        let mut counting = Counting::new(system, false);
        let mut abm = Abm4::new();
        abm.prepare(psi.len());
        let mut costs = Vec::new();
        let mut estimates = Vec::new();
        for i in 0..n {
            let before = counting.rates;
            abm.step(&mut counting, i as f64 * h, h, psi).unwrap();
            costs.push(counting.rates - before);
            estimates.push(abm.local_error_estimate());
        }
        println!("abm4 evaluations per sub-step: {costs:?}");
        assert_eq!(&costs[..3], &[4, 4, 4]);
        assert!(costs[3..].iter().all(|&c| c == 2));
        assert_eq!(counting.rates, 3 * 4 + (n as u64 - 3) * 2);
        assert_eq!((abm.starter_steps(), abm.multistep_steps()), (3, 17));
        // Milne's estimate exists after each PECE step, and is of the size of h⁵ effects.
        assert!(estimates[..3].iter().all(Option::is_none));
        let e: Vec<f64> = estimates[3..].iter().map(|e| e.unwrap()).collect();
        println!(
            "abm4 Milne estimates (px or m): {:.2e} .. {:.2e}",
            e[0],
            e[e.len() - 1]
        );
        assert!(e.iter().all(|&x| x > 0.0 && x < 1e-6));
    });
    // Through the estimator, over the 8 periods (every input changes: 8 restarts).
    let m = motion();
    let truth = convergence::truth(&m).unwrap();
    for (name, n) in [("abm4", 4), ("abm4", 10), ("abm4", 20), ("abm4-cont", 10)] {
        let mut e = Estimator::new(
            Box::new(Points::new(m.world.camera, m.world.landmarks.len())),
            Box::new(m.kinematics.clone()),
            schemes::by_name(name).unwrap(),
            EstimatorConfig {
                substeps: n,
                twist_mode: TwistMode::Varying,
            },
        )
        .unwrap();
        e.initialize(0.0, &truth[0], &m.start).unwrap();
        for u in &m.inputs {
            e.predict(u, m.period).unwrap();
        }
        let periods = m.inputs.len() as u64;
        let n = n as u64;
        let expected = if name == "abm4" {
            periods * (3 * 4 + (n - 3) * 2)
        } else {
            // Bootstrapped once; every later step is a PECE step.
            3 * 4 + (periods * n - 3) * 2
        };
        println!(
            "{name} N = {n}: {} evaluations over {periods} periods",
            e.evaluations()
        );
        assert_eq!(e.evaluations(), expected, "{name} N = {n}");
    }
}

#[test]
fn bdf4_newton_iterations_are_few_and_counted() {
    on_first_period(|system, period, psi| {
        let n = 20;
        let h = period / n as f64;
        let start = psi.to_vec();
        let mut counting = Counting::new(system, false);
        let mut bdf = Bdf4::new();
        bdf.prepare(psi.len());
        let mut iterations = Vec::new();
        let mut total_rates = 0;
        for i in 0..n {
            let before = counting.rates;
            bdf.step(&mut counting, i as f64 * h, h, psi).unwrap();
            iterations.push(bdf.last_iterations());
            let cost = counting.rates - before;
            total_rates += cost;
            if i < 3 {
                assert_eq!(cost, 4, "RK4 starter step {i}");
            } else {
                // One evaluation of φ per Newton iteration; the Jacobian is analytic.
                assert_eq!(cost, bdf.last_iterations() as u64, "BDF4 step {i}");
            }
        }
        println!(
            "bdf4 Newton iterations per sub-step: {iterations:?} (total {}, {} evaluations of phi, {} analytic Jacobians)",
            bdf.total_iterations(),
            total_rates,
            counting.jacobians
        );
        assert_eq!(bdf.starter_substeps(), 1, "the vision system is not stiff");
        // Not even with a single sub-step of a whole period (h = 0.5 s).
        let mut single = Bdf4::new();
        single.prepare(psi.len());
        let mut probe = start.clone();
        single
            .step(counting.inner, 0.0, period, &mut probe)
            .unwrap();
        assert_eq!(single.starter_substeps(), 1, "h = Ts");
        assert!(iterations[3..].iter().all(|&k| (1..=4).contains(&k)));
        assert_eq!(
            bdf.total_iterations(),
            iterations.iter().map(|&k| k as u64).sum::<u64>()
        );
        // One Jacobian at the restart (the starter's stiffness check), one per iteration.
        assert_eq!(counting.jacobians, 1 + bdf.total_iterations());
        let analytic = psi.to_vec();

        // The same steps on a plain system without analytic Jacobian: finite differences of
        // `rate` inside BDF4 (2 × 3 evaluations per Jacobian for 3×3 blocks).
        psi.copy_from_slice(&start);
        let mut plain = Counting::new(counting.inner, true);
        let mut bdf = Bdf4::new();
        bdf.prepare(psi.len());
        for i in 0..n {
            bdf.step(&mut plain, i as f64 * h, h, psi).unwrap();
        }
        let fd_iterations = bdf.total_iterations();
        println!(
            "bdf4 with finite-difference Jacobians: {fd_iterations} iterations, {} evaluations of phi",
            plain.rates
        );
        assert_eq!(
            plain.rates,
            3 * 4 + 6 + fd_iterations * (1 + 6),
            "starter + restart Jacobian + (rate + Jacobian) per iteration"
        );
        crate::support::assert_close("finite-difference BDF4", psi, &analytic, 1e-12, 1.0);
    });
}

/// y' = −k (y − cos t), k = 1e4, h = 1e-2 (k h = 100, far beyond RK4's stability limit of
/// 2.79): its exact solution from y(0) = 0 is
/// `y = (k² cos t + k sin t)/(k² + 1) − k²/(k² + 1) e^(−k t)`.
#[test]
fn bdf4_is_stable_on_a_stiff_problem_where_rk4_and_abm4_blow_up() {
    let k = 1e4;
    let h = 1e-2;
    let steps = 1000;
    let exact = |t: f64| {
        (k * k * t.cos() + k * t.sin()) / (k * k + 1.0) - k * k / (k * k + 1.0) * (-k * t).exp()
    };
    let run = |scheme: &mut dyn Integrator| {
        let mut sys = FnSystem::new(1, |t: f64, y: &[f64], out: &mut [f64]| {
            out[0] = -k * (y[0] - t.cos());
            Ok(())
        });
        scheme.prepare(1);
        let mut y = [0.0];
        // Largest errors over the whole run and after the initial transient (t ≥ 0.5).
        let (mut worst, mut late) = (0.0f64, 0.0f64);
        for n in 0..steps {
            let t = n as f64 * h;
            if scheme.step(&mut sys, t, h, &mut y).is_err() {
                return (f64::INFINITY, f64::INFINITY);
            }
            let e = (y[0] - exact(t + h)).abs();
            let e = if e.is_finite() { e } else { f64::INFINITY };
            worst = worst.max(e);
            if t >= 0.5 {
                late = late.max(e);
            }
        }
        (worst, late)
    };
    let mut bdf = Bdf4::new();
    let (e_bdf, late_bdf) = run(&mut bdf);
    let (e_rk4, _) = run(&mut vislink::Rk4::new());
    let (e_abm, _) = run(&mut Abm4::new());
    println!(
        "stiff y' = -1e4 (y - cos t), y(0) = 0, h = 1e-2, t in [0, 10]: max error bdf4 \
         {e_bdf:.3e} ({late_bdf:.3e} for t >= 0.5; {} RK4 sub-steps per starter step, {} Newton \
         iterations in {} steps), rk4 {e_rk4:.3e}, abm4 {e_abm:.3e}",
        bdf.starter_substeps(),
        bdf.total_iterations(),
        bdf.multistep_steps()
    );
    // The first BDF4 steps still see the unresolved initial transient in their history
    // (ψ_0 = 0 is off the slow solution); BDF4 damps it, then follows the solution.
    assert!(e_bdf < 1e-2, "BDF4 error {e_bdf:e}");
    assert!(
        late_bdf < 1e-10,
        "BDF4 error after the transient {late_bdf:e}"
    );
    assert!(
        (50..=51).contains(&bdf.starter_substeps()),
        "about h k / 2 RK4 sub-steps per starter step, got {}",
        bdf.starter_substeps()
    );
    assert!(e_rk4 > 1e6, "RK4 should blow up, error {e_rk4:e}");
    assert!(e_abm > 1e6, "ABM4 should blow up, error {e_abm:e}");
}

#[test]
fn newton_failures_are_typed_errors() {
    // y' = λ y with λ = 1/(β h): the Newton matrix 1 − β h λ is singular (up to rounding).
    let h = 0.1;
    struct Resonant(f64);
    impl System for Resonant {
        fn dim(&self) -> usize {
            1
        }
        fn rate(&mut self, _t: f64, psi: &[f64], out: &mut [f64]) -> Result<(), CoreError> {
            out[0] = self.0 * psi[0];
            Ok(())
        }
        fn rate_jacobian(&mut self, _t: f64, _: &[f64], out: &mut [f64]) -> Result<(), CoreError> {
            out[0] = self.0;
            Ok(())
        }
    }
    let mut sys = Resonant(25.0 / (12.0 * h));
    let mut bdf = Bdf4::new();
    bdf.prepare(1);
    let mut y = [1.0];
    for n in 0..3 {
        bdf.step(&mut sys, n as f64 * h, h, &mut y).unwrap();
    }
    let err = bdf.step(&mut sys, 0.3, h, &mut y).unwrap_err();
    assert!(matches!(err, CoreError::Singular { size: 1, .. }), "{err}");

    // A system whose "analytic" Jacobian is wrong (zero): Newton degenerates into the
    // fixed-point iteration y ← r + β h φ(y), which diverges for β h k = 4.8 > 1.
    struct WrongJacobian;
    impl System for WrongJacobian {
        fn dim(&self) -> usize {
            1
        }
        fn rate(&mut self, _t: f64, psi: &[f64], out: &mut [f64]) -> Result<(), CoreError> {
            out[0] = -100.0 * psi[0];
            Ok(())
        }
        fn rate_jacobian(&mut self, _t: f64, _: &[f64], out: &mut [f64]) -> Result<(), CoreError> {
            out[0] = 0.0;
            Ok(())
        }
    }
    let mut bdf = Bdf4::new();
    bdf.prepare(1);
    let mut y = [1.0];
    let result = (0..4).try_for_each(|n| bdf.step(&mut WrongJacobian, n as f64 * h, h, &mut y));
    let err = result.unwrap_err();
    println!("{err}");
    assert!(
        matches!(err, CoreError::NewtonDidNotConverge { iterations: 20, .. }),
        "{err}"
    );
}

#[test]
fn multistep_steps_allocate_nothing() {
    // On a plain system (finite-difference Jacobian for BDF4), after the first step (where
    // BDF4 learns that the system has no analytic Jacobian).
    let mut sys = FnSystem::new(2, |t: f64, y: &[f64], out: &mut [f64]| {
        out[0] = y[1];
        out[1] = -y[0] + 0.1 * t.sin() * y[1];
        Ok(())
    });
    let mut schemes: [Box<dyn Integrator>; 4] = [
        Box::new(Abm4::new()),
        Box::new(Bdf4::new()),
        Box::new(Abm4::carried()),
        Box::new(Bdf4::carried()),
    ];
    for scheme in &mut schemes {
        scheme.prepare(2);
        let mut y = [1.0, 0.0];
        let h = 0.01;
        scheme.step(&mut sys, 0.0, h, &mut y).unwrap();
        let (count, result) = count_allocations(|| {
            for n in 1..200 {
                if n % 50 == 0 {
                    scheme.begin_period(Boundary::InputsChanged);
                }
                scheme.step(&mut sys, n as f64 * h, h, &mut y)?;
            }
            Ok::<(), CoreError>(())
        });
        result.unwrap();
        assert_eq!(count, 0, "{} allocated {count} times", scheme.name());
    }
}

/// A smooth nonlinear test ODE with time dependence.
fn smooth_rate(t: f64, y: &[f64], out: &mut [f64]) -> Result<(), CoreError> {
    out[0] = y[1] - 0.2 * y[0] * y[0];
    out[1] = -y[0] + 0.5 * t.cos();
    Ok(())
}

/// Steps `scheme` over `grid` (pairs `(t, h)`) from `y`, returning the states after each step.
fn run_grid(scheme: &mut dyn Integrator, y: [f64; 2], grid: &[(f64, f64)]) -> Vec<[f64; 2]> {
    let mut sys = FnSystem::new(2, smooth_rate);
    scheme.prepare(2);
    let mut y = y;
    grid.iter()
        .map(|&(t, h)| {
            scheme.step(&mut sys, t, h, &mut y).unwrap();
            y
        })
        .collect()
}

#[test]
fn a_change_of_step_or_a_jump_in_time_restarts_the_history() {
    let y0 = [1.0, 0.5];
    for make in [
        || -> Box<dyn Integrator> { Box::new(Abm4::new()) },
        || -> Box<dyn Integrator> { Box::new(Bdf4::new()) },
    ] {
        let name = make().name().to_string();
        // 8 steps of h1, then 8 of h2 (a replayed log whose Ts changed).
        let (h1, h2) = (0.05, 0.037);
        let mut grid: Vec<(f64, f64)> = (0..8).map(|n| (n as f64 * h1, h1)).collect();
        let t_switch = 8.0 * h1;
        grid.extend((0..8).map(|n| (t_switch + n as f64 * h2, h2)));
        let whole = run_grid(make().as_mut(), y0, &grid);
        let fresh = run_grid(make().as_mut(), whole[7], &grid[8..]);
        assert_eq!(
            &whole[8..],
            &fresh[..],
            "{name}: h changed, history must restart"
        );

        // A step that does not start where the last one ended (t jumps by 0.3).
        let mut grid: Vec<(f64, f64)> = (0..8).map(|n| (n as f64 * h1, h1)).collect();
        grid.extend((0..8).map(|n| (t_switch + 0.3 + n as f64 * h1, h1)));
        let whole = run_grid(make().as_mut(), y0, &grid);
        let fresh = run_grid(make().as_mut(), whole[7], &grid[8..]);
        assert_eq!(
            &whole[8..],
            &fresh[..],
            "{name}: time jumped, history must restart"
        );

        // Control: on a continuing grid the history is reused, so a fresh start differs.
        let grid: Vec<(f64, f64)> = (0..16).map(|n| (n as f64 * h1, h1)).collect();
        let whole = run_grid(make().as_mut(), y0, &grid);
        let fresh = run_grid(make().as_mut(), whole[7], &grid[8..]);
        assert_ne!(
            &whole[8..],
            &fresh[..],
            "{name}: a continuing grid reuses the history"
        );
    }
}

#[test]
fn re_anchoring_restarts_the_history_and_unchanged_inputs_carry_it() {
    let m = motion();
    let truth = convergence::truth(&m).unwrap();
    let u = &m.inputs[0];
    let estimator = |name: &str, t: f64, state: &[f64], q: &[f64]| {
        let mut e = Estimator::new(
            Box::new(Points::new(m.world.camera, m.world.landmarks.len())),
            Box::new(m.kinematics.clone()),
            schemes::by_name(name).unwrap(),
            EstimatorConfig {
                substeps: 6,
                twist_mode: TwistMode::Varying,
            },
        )
        .unwrap();
        e.initialize(t, state, q).unwrap();
        e
    };
    for name in ["abm4", "bdf4"] {
        // Two periods under the same input: the history is carried across the boundary.
        let mut carried = estimator(name, 0.0, &truth[0], &m.start);
        carried.predict(u, m.period).unwrap();
        let (t1, s1, q1) = (
            carried.time(),
            carried.state().to_vec(),
            carried.configuration().to_vec(),
        );
        let mut fresh = estimator(name, t1, &s1, &q1);
        carried.predict(u, m.period).unwrap();
        fresh.predict(u, m.period).unwrap();
        assert_ne!(
            carried.state(),
            fresh.state(),
            "{name}: unchanged inputs carry the history"
        );
        // The carried history is the accurate one too (no jump to straddle): compare with
        // the exact motion under the same input for two periods.
        let m2 = Motion {
            inputs: vec![u.clone(), u.clone()],
            ..m.clone()
        };
        let exact = convergence::truth(&m2).unwrap();
        let e_carried = convergence::state_error(&exact[2], carried.state()).features_px;
        assert!(e_carried < 1e-4, "{name}: {e_carried:e} px");

        // Re-anchoring to an image: the next period equals a fresh start from that state.
        let mut anchored = estimator(name, 0.0, &truth[0], &m.start);
        anchored.predict(u, m.period).unwrap();
        let mut image = anchored.state().to_vec();
        image[0] += 0.5;
        image[1] -= 0.25;
        anchored.measure(&image).unwrap();
        let mut fresh = estimator(
            name,
            anchored.time(),
            anchored.state(),
            anchored.configuration(),
        );
        anchored.predict(u, m.period).unwrap();
        fresh.predict(u, m.period).unwrap();
        assert_eq!(
            anchored.state(),
            fresh.state(),
            "{name}: re-anchoring restarts the history"
        );
    }
}

#[test]
fn the_variants_are_registered_by_name() {
    for name in schemes::NAMES.iter().chain(&schemes::VARIANTS) {
        assert_eq!(schemes::by_name(name).unwrap().name(), *name);
    }
    assert_eq!(schemes::by_name("abm4").unwrap().order(), Some(4));
    assert_eq!(schemes::by_name("bdf4-cont").unwrap().order(), Some(1));
    let err = schemes::by_name("abm5").err().unwrap().to_string();
    assert!(err.contains("abm4-cont"), "{err}");
}

/// Milne's device: on `y' = e^t` the stored rates are exact whatever the state, so the true
/// local error of a step is `(ψ_{n+1} − ψ_n) − (e^{t+h} − e^t)`; the estimate
/// `(19/270)|ψ_C − ψ_P|` must match its size.
#[test]
fn milne_estimate_matches_the_local_error() {
    let mut sys = FnSystem::new(1, |t: f64, _: &[f64], out: &mut [f64]| {
        out[0] = t.exp();
        Ok(())
    });
    let mut abm = Abm4::new();
    abm.prepare(1);
    let h = 0.02;
    let mut y = [1.0];
    for n in 0..10 {
        let t = n as f64 * h;
        let before = y[0];
        abm.step(&mut sys, t, h, &mut y).unwrap();
        if n >= 3 {
            let local = (y[0] - before) - ((t + h).exp() - t.exp());
            let estimate = abm.local_error_estimate().unwrap();
            let ratio = estimate / local.abs();
            assert!(
                (ratio - 1.0).abs() < 0.05,
                "step {n}: estimate {estimate:e}, local error {local:e}"
            );
        }
    }
}

/// Under inputs that never change there is no jump to straddle: both policies carry the
/// history across every boundary (bootstrapped once), give identical results, and are
/// fourth order.
#[test]
fn unchanged_inputs_carry_the_history_under_both_policies() {
    let m = motion();
    let held = Motion {
        inputs: vec![m.inputs[0].clone(); m.inputs.len()],
        ..m
    };
    for name in ["abm4", "bdf4"] {
        let study = |name: &str| {
            convergence::study(
                &held,
                &|| schemes::by_name(name),
                &[10, 20],
                TwistMode::Varying,
            )
            .unwrap()
        };
        let (restarted, carried) = (study(name), study(&format!("{name}-cont")));
        assert_eq!(restarted, carried, "{name}");
        let order = restarted[1].order_features.unwrap();
        println!(
            "{name}, inputs held over 8 periods: {:.3e} px at N = 10, order {order:.2}",
            restarted[0].error.features_px
        );
        assert!((order - 4.0).abs() < 0.2, "{name}: order {order}");
    }
}

/// BDF4's RK4 starter sub-steps itself up to `h ρ / 2 = 4096` sub-steps per step; a system
/// stiffer than that is refused with a typed error naming the stiffness (and the state is
/// left as it was), instead of a starter that would blow up or take seconds per step.
#[test]
fn bdf4_refuses_a_system_too_stiff_for_its_starter() {
    let run = |k: f64| {
        let mut sys = FnSystem::new(1, move |t: f64, y: &[f64], out: &mut [f64]| {
            out[0] = -k * (y[0] - t.cos());
            Ok(())
        });
        let mut bdf = Bdf4::new();
        bdf.prepare(1);
        let mut y = [0.25];
        let result = bdf.step(&mut sys, 0.0, 1.0, &mut y);
        (result, y[0], bdf.starter_substeps())
    };
    // h ρ = 8000: 4000 sub-steps, taken; the step stays bounded.
    let (result, y, m) = run(8000.0);
    assert!(result.is_ok(), "{result:?}");
    assert_eq!(m, 4000);
    assert!(y.is_finite() && y.abs() <= 1.0, "{y}");
    // h ρ = 1e6: refused.
    let (result, y, _) = run(1e6);
    let message = result.unwrap_err().to_string();
    assert!(
        message.contains("bdf4's starter would need 500000 sub-steps")
            && message.contains("h ρ = 1.00e6")
            && message.contains("at most 4096"),
        "{message}"
    );
    assert_eq!(y, 0.25, "a refused step leaves the state unchanged");
}
