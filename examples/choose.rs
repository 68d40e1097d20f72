//! The comparative table of the book's "Choosing a method" chapter (the paper's Table 5,
//! redone from vislink's own measurements): accuracy, measured order, cost and what each
//! scheme needs, for every scheme.
//!
//! `cargo run --release --example choose`

use std::time::Instant;
use vislink::registry::schemes;
use vislink::{Estimator, EstimatorConfig, Points, Reconstructor, TwistMode};
use vislink_sim::convergence;
use vislink_sim::scenario::Scenario;
use vislink_sim::simulate::{self, Method};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let paper = Scenario::bundled("paper")?;
    let strong = convergence::strong_superscout_motion()?;
    let truth = convergence::truth(&strong)?;
    println!(
        "| scheme | paper: max ‖s − s̃‖ (px) | strong motion, N = 10 (px) | measured order | φ evaluations per period (N = 10) | time per period, 6 points (µs) | needs |"
    );
    println!("|---|---|---|---|---|---|---|");
    for name in schemes::NAMES {
        let on_paper = simulate::run(&paper, &Method::Scheme(name.into()))?;
        let rows = convergence::study(
            &strong,
            &|| schemes::by_name(name),
            &[10, 20, 40],
            TwistMode::Varying,
        )?;
        let order = match schemes::by_name(name)?.order() {
            None => "exact".to_string(),
            Some(_) => format!("{:.2}", rows[2].order_features.unwrap_or(f64::NAN)),
        };
        let mut estimator = Estimator::new(
            Box::new(Points::new(
                strong.world.camera,
                strong.world.landmarks.len(),
            )),
            Box::new(strong.kinematics.clone()),
            schemes::by_name(name)?,
            EstimatorConfig {
                substeps: 10,
                twist_mode: TwistMode::Varying,
            },
        )?;
        estimator.initialize(0.0, &truth[0], &strong.start)?;
        estimator.predict(&strong.inputs[0], strong.period)?;
        let evaluations = estimator.evaluations();
        let repetitions = 20_000;
        let started = Instant::now();
        for _ in 0..repetitions {
            estimator.initialize(0.0, &truth[0], &strong.start)?;
            estimator.predict(&strong.inputs[0], strong.period)?;
        }
        let micros = started.elapsed().as_secs_f64() * 1e6 / repetitions as f64;
        let needs = match name {
            "held-twist" => "rigid features (`RigidFeature`: made of points); any robot",
            "exact" => "rigid features; robots with `ExactKinematics`",
            "bdf4" => "any feature (Jacobian analytic or by differences); any robot; stiff-stable",
            _ => "any feature; any robot",
        };
        println!(
            "| {name} | {:.3e} | {:.3e} | {order} | {evaluations} | {micros:.2} | {needs} |",
            on_paper.metrics.s_max_px, rows[0].error.features_px
        );
    }
    Ok(())
}
