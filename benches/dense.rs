//! Dense point sets (n = 1k, 10k, 100k and 307,200 = a VGA depth image): one control period
//! (N = 10, varying twist) for RK4, ABM4, BDF4 and the exact solver (every sub-step, and
//! end of period only), next to `ode_solvers`' RK4 on the identical system. Throughput is
//! per point per sub-step.
//!
//! `cargo bench -p vislink-benches --bench dense`

mod common;

use common::{Case, Layout, OdeSystem};
use criterion::{Criterion, SamplingMode, Throughput, criterion_group, criterion_main};
use std::hint::black_box;
use std::time::{Duration, Instant};
use vislink_sim::convergence;

const SIZES: [usize; 4] = [1_000, 10_000, 100_000, 307_200];

fn dense(c: &mut Criterion) {
    for n in SIZES {
        let m = convergence::dense_plane_motion(n).expect("dense motion");
        let mut group = c.benchmark_group(format!("dense, n = {n}, N = 10"));
        group.throughput(Throughput::Elements(10 * n as u64));
        group.sampling_mode(SamplingMode::Flat);
        if n >= 100_000 {
            group.sample_size(10);
            group.warm_up_time(Duration::from_millis(500));
            group.measurement_time(Duration::from_secs(3));
        }
        let cases = [
            ("rk4", Layout::Cloud, 10),
            ("rk4", Layout::InverseCloud, 10),
            ("rk4", Layout::Points, 10),
            ("rk4-2t", Layout::InverseCloud, 10),
            ("abm4-2t", Layout::InverseCloud, 10),
            ("abm4", Layout::Cloud, 10),
            ("abm4", Layout::InverseCloud, 10),
            ("bdf4", Layout::Points, 10),
            ("exact", Layout::Cloud, 10),
            ("exact", Layout::InverseCloud, 10),
            ("exact", Layout::Cloud, 1),
        ];
        for (name, layout, substeps) in cases {
            let mut case = Case::new(&m, name, layout, substeps);
            let label = if substeps == 1 {
                format!("{name}-end-of-period/{}", layout.name())
            } else {
                format!("{name}/{}", layout.name())
            };
            group.bench_function(label, |b| {
                b.iter_custom(|iters| (0..iters).map(|_| case.time_period()).sum())
            });
        }
        let case = Case::new(&m, "rk4", Layout::Points, 10);
        let feature = Layout::Points.feature(&m);
        group.bench_function("ode_solvers-rk4/dvector", |b| {
            b.iter_custom(|iters| {
                let t0 = Instant::now();
                for _ in 0..iters {
                    let sys = OdeSystem {
                        feature: feature.as_ref(),
                        robot: m.kinematics.as_ref(),
                        configuration: &case.configuration,
                        inputs: &case.inputs,
                    };
                    black_box(common::ode_rk4_dvector(sys, &case.start, m.period, 10));
                }
                t0.elapsed()
            })
        });
        group.finish();
    }
}

criterion_group!(benches, dense);
criterion_main!(benches);
