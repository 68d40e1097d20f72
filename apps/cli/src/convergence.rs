//! `vislink convergence [--feature NAME] [--points N] [--schemes a,b] [--substeps 4,8,...]`:
//! the empirical order of every scheme on any registered feature
//! ([`vislink_sim::feature_convergence`]) through the strong Super-Scout motion without
//! image ([`vislink_sim::convergence::strong_superscout_motion`]), as a Markdown table.

use crate::{CliError, Context, write_error};
use std::io::Write;
use std::path::Path;
use vislink_core::text::{ShortNumber, quote};
use vislink_core::{Feature, TwistMode, capability};
use vislink_registry::{FeatureContext, Source, Table};
use vislink_sim::SimError;
use vislink_sim::convergence::{Motion, strong_superscout_motion};
use vislink_sim::feature_convergence::{self, FeatureOrderRow};

/// The most sub-step counts one study may run.
const MAX_SUBSTEPS: usize = 16;

// `vislink convergence`'s arguments; a plain comment, since a doc comment would become clap's
// help.
#[derive(clap::Args, Debug)]
pub(crate) struct ConvergenceArgs {
    /// The feature, by its registered name (`points`, `inverse-depth-points`, a plug-in's).
    #[arg(long, value_name = "NAME", default_value = "points")]
    feature: String,
    /// How many of the motion's 6 landmarks the feature is seen from (its target's points).
    #[arg(long, value_name = "N", default_value_t = 6)]
    points: usize,
    /// The schemes, comma-separated. Default: every registered scheme but the filter.
    #[arg(long, value_delimiter = ',', value_name = "NAMES")]
    schemes: Vec<String>,
    /// Sub-steps per control period, comma-separated (each row's order is against the
    /// previous row).
    #[arg(long, value_delimiter = ',', value_name = "N", default_values_t = [4, 8, 16, 32])]
    substeps: Vec<usize>,
}

/// Runs the study of every scheme and prints the table: a scheme that refuses the feature
/// gets a row saying why.
pub(crate) fn command(
    args: &ConvergenceArgs,
    out: &mut dyn Write,
    context: &Context<'_>,
) -> Result<(), CliError> {
    if args.substeps.len() > MAX_SUBSTEPS {
        return Err(CliError::Arguments(format!(
            "error: --substeps gives {} counts; at most {MAX_SUBSTEPS}\n",
            args.substeps.len()
        )));
    }
    let registry = context.registry;
    let names: Vec<String> = if args.schemes.is_empty() {
        let plain = registry.scheme_names().into_iter();
        plain
            .filter(|n| vislink_registry::noise::predictor(n).is_none())
            .map(String::from)
            .collect()
    } else {
        args.schemes.clone()
    };
    let motion = strong_superscout_motion()?;
    let build = || feature(&motion, &args.feature, args.points, context);
    let built = build()?;
    // Its truth is observed from the motion's landmarks: refused before any run without it.
    capability::observable(built.as_ref(), "`vislink convergence` (its truth)")
        .map_err(SimError::from)?;
    let (name, noun) = (built.name(), built.part_noun());
    let mut text = format!(
        "Convergence of `{}` ({}) through {} periods of Ts = {} s without image (the strong \
         Super-Scout motion):\n\n| scheme | N | max error | order |\n|---|---|---|---|\n",
        quote(&name),
        noun.count(args.points),
        motion.inputs.len(),
        ShortNumber(motion.period),
    );
    for scheme in &names {
        let make = || registry.scheme(scheme);
        let study = feature_convergence::study(
            &motion,
            &build,
            args.points,
            &make,
            &args.substeps,
            TwistMode::Varying,
        );
        text.push_str(&rows(scheme, study));
    }
    out.write_all(text.as_bytes())
        .map_err(|e| write_error(Path::new("standard output"), e))
}

/// The feature `name` of the registry, seen from `points` landmarks, with no table keys.
fn feature(
    motion: &Motion,
    name: &str,
    points: usize,
    context: &Context<'_>,
) -> Result<Box<dyn Feature>, SimError> {
    let source = Source::new("", "--feature");
    let table = Table::empty(source, "feature");
    let feature_context = FeatureContext {
        camera: motion.world.camera,
        columns: None,
        points: Some(points),
        view: None,
    };
    Ok(context.registry.feature(name, &table, &feature_context)?)
}

/// The table rows of one scheme's study: one per sub-step count, or one with its error.
fn rows(scheme: &str, study: Result<Vec<FeatureOrderRow>, SimError>) -> String {
    match study {
        Ok(rows) => rows
            .iter()
            .map(|r| {
                let order = r.order.map_or("—".into(), |o| format!("{o:.2}"));
                format!(
                    "| {scheme} | {} | {:.3e} | {order} |\n",
                    r.substeps, r.error
                )
            })
            .collect(),
        Err(e) => format!(
            "| {scheme} | — | refused: {} | — |\n",
            quote(&e.to_string())
        ),
    }
}

#[cfg(test)]
mod tests {
    /// The orders of the table's rows of `scheme`.
    fn orders(table: &str, scheme: &str) -> Vec<f64> {
        table
            .lines()
            .filter(|l| l.starts_with(&format!("| {scheme} |")))
            .filter_map(|l| l.split('|').nth(4)?.trim().parse().ok())
            .collect()
    }

    #[test]
    fn the_orders_of_the_built_in_points_are_the_schemes_orders() {
        let mut out = Vec::new();
        let args = [
            "convergence",
            "--points",
            "2",
            "--schemes",
            "rk4,euler,exact",
        ];
        crate::run(args.iter().chain(&["--substeps", "4,8,16"]), &mut out).unwrap();
        let table = String::from_utf8(out).unwrap();
        println!("{table}");
        assert!(table.contains("(2 points)"), "{table}");
        let rk4 = orders(&table, "rk4");
        assert_eq!(rk4.len(), 2, "{table}");
        assert!(rk4.iter().all(|o| (o - 4.0).abs() < 0.1), "{table}");
        assert!(
            orders(&table, "euler")
                .iter()
                .all(|o| (o - 1.0).abs() < 0.1),
            "{table}"
        );
        // The exact solver is at rounding: its error is below 1e-9 px at every N.
        let exact: Vec<f64> = table
            .lines()
            .filter(|l| l.starts_with("| exact |"))
            .filter_map(|l| l.split('|').nth(3)?.trim().parse().ok())
            .collect();
        assert!(
            exact.len() == 3 && exact.iter().all(|e| *e < 1e-9),
            "{table}"
        );
    }

    #[test]
    fn an_unknown_feature_is_refused_with_the_registered_names() {
        let mut out = Vec::new();
        let error = crate::run(["convergence", "--feature", "segment"], &mut out).unwrap_err();
        let message = error.to_string();
        assert!(
            message.contains("segment") && message.contains("points"),
            "{message}"
        );
    }
}
