//! The stream replay of real tracker output: OpenCV KLT tracks on the TUM RGB-D fr1/rpy
//! excerpt (the test fixture `tests/data/tum-fr1-rpy-klt`: 40 images over 1.3 s, 2400
//! observations, 184 tracks born, births without a depth, tracks the tracker drops), read,
//! replayed and written, with the filter (`ekf`, the fixture's noise settings) and with a
//! plain scheme (`rk4`) beside it. Real time is 1.3 s.
//!
//! `cargo bench -p vislink-replay --bench real_tracks`

use criterion::{Criterion, criterion_group, criterion_main};
use std::path::{Path, PathBuf};
use vislink_replay::{ReplayOverrides, StreamOptions, replay_stream_files_with};

fn fixture(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/data/tum-fr1-rpy-klt")
        .join(name)
}

fn real_tracks(c: &mut Criterion) {
    let registry = vislink_registry::Registry::builtin();
    let out = std::env::temp_dir().join(format!("vislink-bench-real-{}", std::process::id()));
    std::fs::create_dir_all(&out).expect("scratch folder");
    let est = out.join("est.csv");
    let mut group = c.benchmark_group("replay");
    group.sample_size(10);
    for scheme in ["ekf", "rk4"] {
        let overrides = ReplayOverrides {
            scheme: Some(scheme.into()),
            ..ReplayOverrides::default()
        };
        let run = || {
            replay_stream_files_with(
                &registry,
                &fixture("setup.toml"),
                &fixture("INPUTS.csv"),
                &fixture("TRACKS.csv"),
                (&est, None),
                &overrides,
                StreamOptions { strict: false },
            )
            .expect("replay")
        };
        println!("{scheme}: {:?}", run());
        group.bench_function(format!("tum-fr1-rpy-klt/{scheme}"), |b| b.iter(run));
    }
    group.finish();
    let _ = std::fs::remove_dir_all(&out);
}

criterion_group!(benches, real_tracks);
criterion_main!(benches);
