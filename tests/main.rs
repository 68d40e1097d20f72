//! vislink's cross-crate tests, in one binary (compiled once): geometry checks of every
//! interaction matrix and Jacobian, convergence orders, bad input, allocation counts.

mod support;

mod allocation;
mod arm;
mod bad_input;
mod batch;
mod blackout;
mod book_links;
mod closed_form;
mod control_loop;
mod convergence;
mod features_convergence;
mod features_ellipse;
mod features_line;
mod features_moments;
mod features_plane;
mod features_point3d;
mod filter;
mod fuzz;
mod fuzz_cli;
mod fuzz_regressions;
mod geometry;
mod inverse_depth;
mod kernels;
mod math_references;
mod multistep;
mod noise;
mod period_fusion;
mod plugins;
mod precision;
mod properties;
mod public_face;
mod readme;
mod replay;
mod scenario_errors;
mod simd;
mod simulate;
mod simulate_features;
mod streams;
mod twist_check;
mod user_crate;
