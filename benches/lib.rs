//! vislink's benchmarks, a package of their own so that their peers (criterion, `ode_solvers`,
//! diffsol) are compiled only by `cargo bench -p vislink-benches --bench NAME`, never by the
//! test build. The benches are `period`, `dense`, `table`, `filter`, `streams` and
//! `association`; the book's performance chapter gives each one's figures.
