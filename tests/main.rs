//! vislink's cross-crate tests, in one binary (compiled once): geometry checks of every
//! interaction matrix and Jacobian, convergence orders, bad input, allocation counts.

mod support;

mod allocation;
mod bad_input;
mod convergence;
mod geometry;
mod scenario_errors;
mod simulate;
