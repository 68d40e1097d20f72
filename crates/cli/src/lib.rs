//! # vislink-cli
//!
//! The `vislink` command line. Until the simulator lands (the paper's experiment, scenario
//! files, plots), bare `vislink` runs a built-in example: every built scheme reconstructs six
//! landmarks through an 8-period blackout of a Super-Scout driven by strong inputs, and the
//! errors against the exact world are printed as a Markdown table.

use std::io::Write;
use vislink_core::TwistMode;
use vislink_sim::{SimError, convergence, schemes};

/// Runs the command line with the process arguments; returns the exit code.
pub fn main() -> i32 {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let mut stdout = std::io::stdout().lock();
    match run(&args, &mut stdout) {
        Ok(()) => 0,
        Err(e) => {
            eprintln!("vislink: {e}");
            1
        }
    }
}

/// Runs the command line with `args` (without the program name), writing to `out`.
///
/// # Errors
/// Unknown arguments, or a failure of a run.
pub fn run(args: &[String], out: &mut dyn Write) -> Result<(), Box<dyn std::error::Error>> {
    if let Some(a) = args.first() {
        return Err(format!("unknown argument `{a}` (the built-in example takes none)").into());
    }
    let motion = convergence::strong_superscout_motion()?;
    writeln!(
        out,
        "Built-in example: {} landmarks, {} periods of Ts = {} s without image, N = 10 sub-steps, twist re-evaluated per sub-step.\n",
        motion.world.landmarks.len(),
        motion.inputs.len(),
        motion.period
    )?;
    writeln!(out, "| scheme | max ‖s − s̃‖ (px) | max ‖z − z̃‖ (mm) |")?;
    writeln!(out, "|---|---|---|")?;
    for name in schemes::NAMES {
        match schemes::by_name(name) {
            Ok(scheme) => {
                let e = convergence::run(&motion, scheme, 10, TwistMode::Varying)?;
                writeln!(
                    out,
                    "| {name} | {:.3e} | {:.3e} |",
                    e.features_px,
                    e.depth_m * 1e3
                )?;
            }
            Err(SimError::SchemeNotBuilt { .. }) => {
                writeln!(out, "| {name} | not built yet | not built yet |")?;
            }
            Err(e) => return Err(e.into()),
        }
    }
    Ok(())
}
