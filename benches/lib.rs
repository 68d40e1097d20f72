//! vislink's benchmarks, a package of their own so that their peers (criterion, `ode_solvers`,
//! diffsol) are compiled only by `cargo bench -p vislink-benches --bench NAME`, never by the
//! test build. The benches are `period`, `dense`, `table`, `filter`, `streams`, `klt` and
//! `association`; the book's performance and front-end chapters give their figures.
