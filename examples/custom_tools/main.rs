//! A user's own `vislink`: the whole command line (simulate, replay, blackout, noise) with
//! three plug-ins of the book registered next to the built-ins:
//!
//! - the scheme `ralston3`, Ralston's third-order Runge–Kutta (book: "Swapping integrators");
//! - the robot kind `pan-tilt`, a pan-tilt head on a holonomic base (book: "Adding a robot"),
//!   with its parameters `h` and `d` read from the `[robot]` table;
//! - the feature `inverse-depth-point`, one point in inverse-depth form `(X, Y, rho)` (book:
//!   "Implementing a custom feature").
//!
//! ```sh
//! cargo run --release --example custom_tools -- --help
//! cargo run --release --example custom_tools -- simulate scenarios/custom-tools.toml
//! cargo run --release --example custom_tools -- replay --setup scenarios/replay-example/setup.toml \
//!     --log scenarios/replay-example/log.csv --out est.csv --scheme ralston3
//! ```

mod plugins;

fn main() -> std::process::ExitCode {
    match plugins::registry() {
        Ok(registry) => vislink_cli::main_with(registry),
        Err(e) => {
            eprintln!("custom_tools: {e}");
            std::process::ExitCode::FAILURE
        }
    }
}
