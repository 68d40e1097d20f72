//! vislink's cross-crate tests, in one binary (compiled once): geometry checks of every
//! interaction matrix and Jacobian, convergence orders, bad input, allocation counts.

mod support;

mod allocation;
mod arm;
mod bad_input;
mod batch;
mod closed_form;
mod convergence;
mod geometry;
mod multistep;
mod properties;
