//! vislink in a running control loop (book: "In the control loop"): the paper's Super-Scout
//! servoing on ten points at 50 Hz, its camera's images reaching the controller 100 ms after
//! their exposure, a blackout of three seconds. Three loops, the controller on the features
//! of vislink's stream estimator fed every image at its exposure time, of the same estimator
//! fed every image as if taken when it arrived, and of the last image held. Prints the error
//! of the features each controller used against the exact world, and what a late image
//! costs; `--out DIR` writes the figure `control-loop.svg`.
//!
//! ```sh
//! cargo run --release --example control_loop -- --out docs/figures
//! ```

mod simulation;

use simulation::{Handling, Settings};
use std::path::PathBuf;
use std::time::Duration;

/// The mean and the largest of `times`, microseconds.
fn mean_max_us(times: &[Duration]) -> (f64, f64) {
    let us: Vec<f64> = times.iter().map(|d| d.as_secs_f64() * 1e6).collect();
    let mean = us.iter().sum::<f64>() / us.len().max(1) as f64;
    (mean, us.iter().copied().fold(0.0, f64::max))
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut args = std::env::args().skip(1);
    let mut out: Option<PathBuf> = None;
    while let Some(arg) = args.next() {
        match arg.as_str() {
            "--out" => out = Some(args.next().ok_or("--out needs a directory")?.into()),
            _ => return Err(format!("unknown argument `{arg}` (usage: [--out DIR])").into()),
        }
    }
    let settings = Settings::default();
    let runs = Handling::ALL
        .iter()
        .map(|&h| simulation::run(&settings, h))
        .collect::<Result<Vec<_>, _>>()?;
    print!("{}", simulation::table(&settings, &runs));
    // The cost of the delay handling, measured on this machine (not part of the figure).
    let exposure = &runs[0];
    let (late_mean, late_max) = mean_max_us(&exposure.late_image_times);
    let (tick_mean, _) = mean_max_us(&exposure.tick_times);
    println!(
        "\n{} late images fused at their exposure time: {late_mean:.0} µs each on average \
         (largest {late_max:.0} µs); a control instant without image (advance and inputs): \
         {tick_mean:.0} µs",
        exposure.late_image_times.len(),
    );
    if let Some(dir) = out {
        std::fs::create_dir_all(&dir)?;
        let path = dir.join("control-loop.svg");
        std::fs::write(&path, simulation::figure(&settings, &runs)?)?;
        println!("wrote {}", path.display());
    }
    Ok(())
}
