//! What the performance benchmarks share: the scenarios as estimators, one timed control
//! period, and the identical point system for `ode_solvers`.

#![allow(dead_code)]

use std::time::{Duration, Instant};
use vislink::core::Kinematics;
use vislink::features::{InverseDepthCloud, PointCloud};
use vislink::registry::schemes;
use vislink::{Estimator, EstimatorConfig, Feature, Points, Reconstructor, Twist, TwistMode};
use vislink_sim::convergence::Motion;

/// Which feature carries the points.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Layout {
    /// `Points`: `(X, Y, z)` per point, 3×3 Jacobian blocks.
    Points,
    /// `PointCloud`: blocks of 8 points interleaved by component.
    Cloud,
    /// `PointCloud::with_pool` on a pool of 2 threads.
    CloudParallel,
    /// `InverseDepthCloud`: `PointCloud`'s blocks with `ρ = 1/z` (no division in the rate).
    InverseCloud,
}

/// The benchmarks' pool of 2 threads (the machine's 2 cores).
pub fn pool() -> std::sync::Arc<rayon::ThreadPool> {
    static POOL: std::sync::OnceLock<std::sync::Arc<rayon::ThreadPool>> =
        std::sync::OnceLock::new();
    POOL.get_or_init(|| {
        std::sync::Arc::new(
            rayon::ThreadPoolBuilder::new()
                .num_threads(2)
                .build()
                .expect("thread pool"),
        )
    })
    .clone()
}

impl Layout {
    pub fn name(self) -> &'static str {
        match self {
            Layout::Points => "points",
            Layout::Cloud => "cloud",
            Layout::CloudParallel => "cloud-2t",
            Layout::InverseCloud => "cloud-rho",
        }
    }

    pub fn feature(self, motion: &Motion) -> Box<dyn Feature> {
        let n = motion.world.landmarks.len();
        match self {
            Layout::Points => Box::new(Points::new(motion.world.camera, n)),
            Layout::Cloud => Box::new(PointCloud::new(motion.world.camera, n)),
            Layout::CloudParallel => {
                Box::new(PointCloud::with_pool(motion.world.camera, n, pool()))
            }
            Layout::InverseCloud => Box::new(InverseDepthCloud::new(motion.world.camera, n)),
        }
    }
}

/// The exact points-with-depth states at `t_0` and `t_1` in `layout`'s order.
pub fn exact_states(motion: &Motion, layout: Layout) -> (Vec<f64>, Vec<f64>) {
    let n = motion.world.landmarks.len();
    let robot = motion.kinematics.as_ref();
    let mut q1 = vec![0.0; robot.configuration_dim()];
    robot
        .advance(&motion.start, &motion.inputs[0], motion.period, &mut q1)
        .expect("advance");
    let mut states = [vec![0.0; 3 * n], vec![0.0; 3 * n]];
    for (k, (q, s)) in [&motion.start, &q1]
        .into_iter()
        .zip(&mut states)
        .enumerate()
    {
        motion
            .world
            .observe(robot, q, k as f64 * motion.period, s)
            .expect("observe");
    }
    let [s0, s1] = states;
    match layout {
        Layout::Points => (s0, s1),
        Layout::Cloud | Layout::CloudParallel => {
            let cloud = PointCloud::new(motion.world.camera, n);
            let (mut c0, mut c1) = (vec![0.0; 3 * n], vec![0.0; 3 * n]);
            cloud.from_interleaved(&s0, &mut c0).expect("reorder");
            cloud.from_interleaved(&s1, &mut c1).expect("reorder");
            (c0, c1)
        }
        Layout::InverseCloud => {
            let cloud = InverseDepthCloud::new(motion.world.camera, n);
            let (mut c0, mut c1) = (vec![0.0; 3 * n], vec![0.0; 3 * n]);
            cloud.from_interleaved(&s0, &mut c0).expect("reorder");
            cloud.from_interleaved(&s1, &mut c1).expect("reorder");
            (c0, c1)
        }
    }
}

/// A built-in scheme by name, or `rk4-2t` / `abm4-2t`: RK4 / ABM4 on the benchmarks' pool
/// of 2 threads (`Rk4::with_pool`, `Abm4::with_pool`).
pub fn scheme_by_name(name: &str) -> Box<dyn vislink::Integrator> {
    match name {
        "rk4-2t" => Box::new(vislink::Rk4::with_pool(pool())),
        "abm4-2t" => Box::new(vislink::Abm4::with_pool(
            vislink::integrators::HistoryPolicy::RestartEachPeriod,
            pool(),
        )),
        name => schemes::by_name(name).expect("scheme"),
    }
}

/// One scheme on one scenario: an estimator, its start and the exact end of period 1.
pub struct Case {
    pub estimator: Estimator,
    pub start: Vec<f64>,
    pub exact_end: Vec<f64>,
    pub configuration: Vec<f64>,
    pub inputs: Vec<f64>,
    pub period: f64,
    /// For [`Case::error`]: inverse depths are compared as depths.
    pub inverse: Option<InverseDepthCloud>,
}

impl Case {
    pub fn new(motion: &Motion, scheme: &str, layout: Layout, substeps: usize) -> Case {
        let (start, exact_end) = exact_states(motion, layout);
        let estimator = Estimator::new(
            layout.feature(motion),
            Box::new(motion.kinematics.clone()),
            scheme_by_name(scheme),
            EstimatorConfig {
                substeps,
                twist_mode: TwistMode::Varying,
            },
        )
        .expect("estimator");
        Case {
            estimator,
            start,
            exact_end,
            configuration: motion.start.clone(),
            inputs: motion.inputs[0].clone(),
            period: motion.period,
            inverse: (layout == Layout::InverseCloud)
                .then(|| InverseDepthCloud::new(motion.world.camera, motion.world.landmarks.len())),
        }
    }

    /// Re-initializes at `t_0` (not timed) and times one control period.
    pub fn time_period(&mut self) -> Duration {
        self.estimator
            .initialize(0.0, &self.start, &self.configuration)
            .expect("initialize");
        let t0 = Instant::now();
        self.estimator
            .predict(std::hint::black_box(&self.inputs), self.period)
            .expect("predict");
        let elapsed = t0.elapsed();
        std::hint::black_box(self.estimator.state()[0]);
        elapsed
    }

    /// Re-initializes at `t_0`, runs one period (neither timed), then times the next: the
    /// state is then where the period's own threads left it, as in a running control loop
    /// (after a re-initialization on the calling thread, a state that fits in one core's
    /// cache sits in that core's cache, and a pool's other thread fetches it from there).
    /// Returns the wall time and the process's CPU time over the period (every thread's,
    /// the pool's included).
    pub fn time_steady_period(&mut self) -> (Duration, Duration) {
        self.estimator
            .initialize(0.0, &self.start, &self.configuration)
            .expect("initialize");
        self.estimator
            .predict(&self.inputs, self.period)
            .expect("predict");
        let (c0, t0) = (process_cpu_time(), Instant::now());
        self.estimator
            .predict(std::hint::black_box(&self.inputs), self.period)
            .expect("predict");
        let (elapsed, c1) = (t0.elapsed(), process_cpu_time());
        std::hint::black_box(self.estimator.state()[0]);
        (elapsed, c1.saturating_sub(c0))
    }

    /// Like [`time_period`](Case::time_period), also returning the thread's CPU time over
    /// the period (`clock_gettime(CLOCK_THREAD_CPUTIME_ID)`): on a
    /// shared machine, wall time includes the time the thread waited for a core.
    pub fn time_period_cpu(&mut self) -> (Duration, Duration) {
        self.estimator
            .initialize(0.0, &self.start, &self.configuration)
            .expect("initialize");
        let (c0, t0) = (cpu_time(), Instant::now());
        self.estimator
            .predict(std::hint::black_box(&self.inputs), self.period)
            .expect("predict");
        let (elapsed, c1) = (t0.elapsed(), cpu_time());
        std::hint::black_box(self.estimator.state()[0]);
        (elapsed, c1.saturating_sub(c0))
    }

    /// Max-norm error of the state after one period against the exact state (pixels and
    /// metres: an inverse-depth state is compared in `(X, Y, z)`).
    pub fn error(&mut self) -> f64 {
        self.time_period();
        match &self.inverse {
            None => max_error(self.estimator.state(), &self.exact_end),
            Some(cloud) => {
                let n = self.exact_end.len();
                let (mut a, mut b) = (vec![0.0; n], vec![0.0; n]);
                cloud
                    .to_interleaved(self.estimator.state(), &mut a)
                    .expect("reorder");
                cloud
                    .to_interleaved(&self.exact_end, &mut b)
                    .expect("reorder");
                max_error(&a, &b)
            }
        }
    }
}

pub fn max_error(a: &[f64], b: &[f64]) -> f64 {
    a.iter()
        .zip(b)
        .fold(0.0f64, |m, (x, y)| m.max((x - y).abs()))
}

/// The point system of a [`Case`] for `ode_solvers`: the same feature's `rate` and the same
/// robot's `twist_after`, evaluated exactly as vislink's `FeatureSystem` does.
pub struct OdeSystem<'a> {
    pub feature: &'a dyn Feature,
    pub robot: &'a dyn Kinematics,
    pub configuration: &'a [f64],
    pub inputs: &'a [f64],
}

impl OdeSystem<'_> {
    /// The twist at `t` after the period start, as `FeatureSystem` computes it.
    pub fn twist(&self, t: f64) -> Twist {
        let mut scratch = [0.0; 8];
        let q = self.robot.configuration_dim();
        self.robot
            .twist_after(self.configuration, self.inputs, t, &mut scratch[..q])
            .expect("twist")
    }
}

impl ode_solvers::System<f64, ode_solvers::DVector<f64>> for OdeSystem<'_> {
    fn system(&self, t: f64, y: &ode_solvers::DVector<f64>, dy: &mut ode_solvers::DVector<f64>) {
        let twist = self.twist(t);
        self.feature
            .rate(y.as_slice(), &twist, dy.as_mut_slice())
            .expect("rate");
    }
}

impl ode_solvers::System<f64, ode_solvers::SVector<f64, 30>> for OdeSystem<'_> {
    fn system(
        &self,
        t: f64,
        y: &ode_solvers::SVector<f64, 30>,
        dy: &mut ode_solvers::SVector<f64, 30>,
    ) {
        let twist = self.twist(t);
        self.feature
            .rate(y.as_slice(), &twist, dy.as_mut_slice())
            .expect("rate");
    }
}

/// One control period by `ode_solvers`' `Rk4` with the step `h = Ts / substeps`, as a user
/// of that crate would run it (a solver per period); returns the end state.
pub fn ode_rk4_dvector(sys: OdeSystem<'_>, y0: &[f64], period: f64, substeps: usize) -> Vec<f64> {
    let y = ode_solvers::DVector::from_column_slice(y0);
    let mut solver = ode_solvers::Rk4::new(sys, 0.0, y, period, period / substeps as f64);
    solver.integrate().expect("ode_solvers rk4");
    solver.y_out().last().expect("output").as_slice().to_vec()
}

/// The same with a stack state of 30 numbers (10 points), `ode_solvers`' fastest form.
pub fn ode_rk4_svector(sys: OdeSystem<'_>, y0: &[f64], period: f64, substeps: usize) -> f64 {
    let y = ode_solvers::SVector::<f64, 30>::from_column_slice(y0);
    let mut solver = ode_solvers::Rk4::new(sys, 0.0, y, period, period / substeps as f64);
    solver.integrate().expect("ode_solvers rk4");
    solver.y_out().last().expect("output")[0]
}

/// One control period by `ode_solvers`' adaptive `Dopri5` at tolerance `tol` (relative and
/// absolute); returns the end state.
pub fn ode_dopri5_svector(sys: OdeSystem<'_>, y0: &[f64], period: f64, tol: f64) -> Vec<f64> {
    let y = ode_solvers::SVector::<f64, 30>::from_column_slice(y0);
    let mut solver = ode_solvers::Dopri5::new(sys, 0.0, period, period, y, tol, tol);
    solver.integrate().expect("ode_solvers dopri5");
    solver.y_out().last().expect("output").as_slice().to_vec()
}

/// Median of `samples` timings of `f`.
pub fn median(samples: usize, mut f: impl FnMut() -> Duration) -> Duration {
    let mut t: Vec<Duration> = (0..samples).map(|_| f()).collect();
    t.sort();
    t[t.len() / 2]
}

/// The calling thread's CPU time so far (`clock_gettime(CLOCK_THREAD_CPUTIME_ID)`); zero
/// if the clock is unavailable.
#[allow(unsafe_code)]
pub fn cpu_time() -> Duration {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: `clock_gettime` writes one `timespec` into `ts`, a valid exclusive borrow.
    let rc = unsafe { libc::clock_gettime(libc::CLOCK_THREAD_CPUTIME_ID, &mut ts) };
    if rc != 0 {
        return Duration::ZERO;
    }
    Duration::new(ts.tv_sec as u64, ts.tv_nsec as u32)
}

/// The process's CPU time so far, all its threads
/// (`clock_gettime(CLOCK_PROCESS_CPUTIME_ID)`); zero if the clock is unavailable.
#[allow(unsafe_code)]
pub fn process_cpu_time() -> Duration {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: `clock_gettime` writes one `timespec` into `ts`, a valid exclusive borrow.
    let rc = unsafe { libc::clock_gettime(libc::CLOCK_PROCESS_CPUTIME_ID, &mut ts) };
    if rc != 0 {
        return Duration::ZERO;
    }
    Duration::new(ts.tv_sec as u64, ts.tv_nsec as u32)
}

/// Medians of `samples` (wall, CPU) timings of `f`.
pub fn median_pair(
    samples: usize,
    mut f: impl FnMut() -> (Duration, Duration),
) -> (Duration, Duration) {
    let (mut wall, mut cpu): (Vec<Duration>, Vec<Duration>) = (0..samples).map(|_| f()).unzip();
    wall.sort();
    cpu.sort();
    (wall[wall.len() / 2], cpu[cpu.len() / 2])
}

/// One control period of diffsol's adaptive Tsit45 on a [`Case`]'s point system: the end
/// state, the number of accepted steps, and the wall and CPU time of the steps alone.
pub struct DiffsolPeriod {
    pub end: Vec<f64>,
    pub steps: usize,
    pub wall: Duration,
    pub cpu: Duration,
}

/// diffsol's dense matrix (and vector) backend.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum DiffsolBackend {
    /// `NalgebraMat<f64>`: nalgebra's `DVector` states.
    Nalgebra,
    /// `FaerMat<f64>`: faer's `Col` states.
    Faer,
}

impl DiffsolBackend {
    pub fn name(self) -> &'static str {
        match self {
            DiffsolBackend::Nalgebra => "nalgebra",
            DiffsolBackend::Faer => "faer",
        }
    }
}

/// One control period by diffsol's `Tsit45` on `backend` at relative and absolute
/// tolerance `tol`, driven its fastest way: the rate closure reads diffsol's state and
/// writes its output as slices (no copy), the twist comes from the same `twist_after` as
/// vislink's; the problem and the solver (its state vectors, the first rate and its
/// initial step size) are made before the clock starts, and the steps up to the stop
/// time `period` are timed.
pub fn diffsol_tsit45(
    backend: DiffsolBackend,
    sys: &OdeSystem<'_>,
    y0: &[f64],
    period: f64,
    tol: f64,
) -> DiffsolPeriod {
    macro_rules! run {
        ($matrix:ty) => {{
            use diffsol::{OdeBuilder, OdeSolverMethod, OdeSolverStopReason, Vector};
            let problem = OdeBuilder::<$matrix>::new()
                .rtol(tol)
                .atol([tol])
                .rhs(|x: &[f64], _p: &[f64], t: f64, y: &mut [f64]| {
                    let twist = sys.twist(t);
                    sys.feature.rate(x, &twist, y).expect("rate");
                })
                .init(
                    |_p: &[f64], _t: f64, y: &mut [f64]| y.copy_from_slice(y0),
                    y0.len(),
                )
                .build()
                .expect("diffsol problem");
            let mut solver = problem.tsit45().expect("diffsol tsit45");
            solver.set_stop_time(period).expect("stop time");
            let (c0, t0) = (cpu_time(), Instant::now());
            let mut steps = 0;
            loop {
                steps += 1;
                if let OdeSolverStopReason::TstopReached = solver.step().expect("diffsol step") {
                    break;
                }
            }
            let (wall, c1) = (t0.elapsed(), cpu_time());
            DiffsolPeriod {
                end: solver.state().y.clone_as_vec(),
                steps,
                wall,
                cpu: c1.saturating_sub(c0),
            }
        }};
    }
    match backend {
        DiffsolBackend::Nalgebra => run!(diffsol::NalgebraMat<f64>),
        DiffsolBackend::Faer => run!(diffsol::FaerMat<f64>),
    }
}
