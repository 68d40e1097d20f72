//! `vislink simulate [SCENARIO.toml] [--out DIR] [--baseline NAME]...`: every scheme and
//! baseline of a scenario run in closed loop, the accuracy table; with `--out`,
//! `summary.json`, one CSV trace per run and SVG plots.

use crate::files::FolderOutputs;
use crate::{CliError, Context, file_part, plots, write_error, write_table};
use std::io::Write;
use std::path::PathBuf;
use vislink_core::text::quote;
use vislink_io::Input;
use vislink_registry::memory;
use vislink_sim::SimError;
use vislink_sim::scenario::{Baseline, Scenario};
use vislink_sim::simulate::{self, Method, Outcome, Run};

// `vislink simulate`'s arguments (and `vislink`'s without a command); a plain comment,
// since a doc comment would become clap's help text.
#[derive(clap::Args, Debug, Default)]
pub(crate) struct SimulateArgs {
    /// The scenario file (TOML, schema in scenarios/README.md). Default: the bundled paper
    /// scenario.
    scenario: Option<PathBuf>,
    /// A bundled scenario by name instead of a file: paper, four-points, blackout,
    /// slow-camera, ellipse, moments, noisy, faults, unknown-depth, paper-distorted.
    #[arg(long, conflicts_with = "scenario", value_name = "NAME")]
    bundled: Option<String>,
    /// Writes summary.json, one CSV trace per scheme and SVG plots into this directory.
    #[arg(long, value_name = "DIR")]
    out: Option<PathBuf>,
    /// Runs without reconstruction reported alongside, replacing the scenario's list:
    /// `hold` (keep the last features), `stop` (stop the robot) or `none`. Repeatable.
    #[arg(long, value_name = "NAME")]
    baseline: Vec<String>,
}

impl SimulateArgs {
    /// Whether any of `simulate`'s arguments was given.
    pub(crate) fn any(&self) -> bool {
        self.scenario.is_some()
            || self.bundled.is_some()
            || self.out.is_some()
            || !self.baseline.is_empty()
    }
}

/// Runs `vislink simulate`: every method of the scenario, the table on `out`, with `--out`
/// the files; a progress bar on stderr if `progress`.
pub(crate) fn command(
    args: &SimulateArgs,
    out: &mut dyn Write,
    progress: bool,
    context: &Context<'_>,
) -> Result<(), CliError> {
    let mut scenario = crate::load_scenario(
        args.scenario.as_deref(),
        args.bundled.as_deref(),
        "paper",
        context.registry,
    )?;
    if !args.baseline.is_empty() {
        scenario.baselines = baselines_by_name(&args.baseline)?;
    }
    check_memory(&scenario, context.limit)?;
    let inputs: Vec<Input<'_>> = args
        .scenario
        .iter()
        .map(|p| Input::new(p, "scenario"))
        .collect();
    // Every file opened (and so checked) before the runs, committed together after them.
    let mut files = match &args.out {
        Some(dir) => Some(FolderOutputs::open(dir, &file_names(&scenario), &inputs)?),
        None => None,
    };
    let started = std::time::Instant::now();
    let runs = simulate::run_all(&scenario, &mut progress_bar(progress, started));
    let elapsed = started.elapsed();
    let io = |e: std::io::Error| CliError::Write {
        path: "standard output".into(),
        message: e.to_string(),
    };
    write_table(&scenario, &runs, out).map_err(io)?;
    writeln!(
        out,
        "\n{} runs in {:.2} s.",
        runs.len(),
        elapsed.as_secs_f64()
    )
    .map_err(io)?;
    if let (Some(dir), Some(mut files)) = (&args.out, files.take()) {
        write_outputs(&scenario, &runs, &mut files)?;
        files.commit()?;
        writeln!(
            out,
            "Wrote summary.json, traces and plots to {}.",
            dir.display()
        )
        .map_err(io)?;
    }
    runs_outcome(&runs)
}

/// The baselines named by `--baseline` (`hold`, `stop`; `none` adds none), replacing the
/// scenario's list.
fn baselines_by_name(names: &[String]) -> Result<Vec<Baseline>, CliError> {
    let mut baselines = Vec::new();
    for name in names {
        match (name.as_str(), Baseline::by_name(name)) {
            ("none", _) => {}
            (_, Some(b)) => baselines.push(b),
            (_, None) => {
                return Err(CliError::Arguments(format!(
                    "error: unknown baseline `{name}` for --baseline (known: hold, stop, none)\n"
                )));
            }
        }
    }
    Ok(baselines)
}

/// Refuses a scenario whose runs and kept traces would need more than `limit` bytes.
fn check_memory(scenario: &Scenario, limit: u64) -> Result<(), CliError> {
    memory::check(
        || {
            format!(
                "scenario `{}` ({} runs of {} steps × {} points, their traces kept)",
                quote(&scenario.name),
                simulate::methods(scenario).len() + 1,
                scenario.steps,
                scenario.world.landmarks.len()
            )
        },
        vislink_sim::memory::simulate(scenario),
        limit,
    )?;
    Ok(())
}

/// The progress bar of the runs on stderr: drawn only if `progress` (a terminal) and only for
/// runs long enough to be watched (0.2 s after `started`).
fn progress_bar(progress: bool, started: std::time::Instant) -> impl FnMut(usize, usize) {
    move |done: usize, total: usize| {
        if progress && started.elapsed().as_secs_f64() > 0.2 {
            let width = 30;
            let filled = done * width / total.max(1);
            eprint!(
                "\r[{}{}] {done}/{total} runs",
                "#".repeat(filled),
                " ".repeat(width - filled)
            );
            if done == total {
                eprint!("\r{}\r", " ".repeat(width + 20));
            }
        }
    }
}

/// The command's end after its table: an error naming the schemes whose runs stopped early
/// (a lost target, a diverged estimate), or the first scheme whose run failed.
fn runs_outcome(runs: &[(Method, Result<Run, SimError>)]) -> Result<(), CliError> {
    let stopped: Vec<String> = runs
        .iter()
        .filter_map(|(m, r)| match (m, r) {
            (Method::Scheme(name), Ok(run)) => match &run.outcome {
                Outcome::Converged | Outcome::NotConverged => None,
                other => Some(format!("{name}: {}", other.describe())),
            },
            _ => None,
        })
        .collect();
    if !stopped.is_empty() {
        return Err(CliError::RunsStopped {
            count: stopped.len(),
            details: stopped.join("; "),
        });
    }
    for (m, r) in runs {
        if let (Method::Scheme(_), Err(e)) = (m, r) {
            return Err(CliError::Sim(e.clone()));
        }
    }
    Ok(())
}

/// Every file `vislink simulate --out` may write for `scenario`: one trace per method,
/// `summary.json` and the plots.
fn file_names(scenario: &Scenario) -> Vec<String> {
    let methods = simulate::methods(scenario);
    let mut names: Vec<String> = methods
        .iter()
        .map(|m| format!("trace-{}.csv", file_part(m)))
        .collect();
    names.push("summary.json".into());
    names.extend(plots::names(&methods));
    names
}

/// Writes `summary.json`, one CSV trace per run and the plots into the folder's files.
fn write_outputs(
    scenario: &Scenario,
    runs: &[(Method, Result<Run, SimError>)],
    files: &mut FolderOutputs,
) -> Result<(), CliError> {
    let mut objects = Vec::new();
    for (method, result) in runs {
        let trace = format!("trace-{}.csv", file_part(method));
        let value = match result {
            Ok(run) => {
                let path = files.path(&trace);
                run.trace
                    .write_csv(files.output(&trace))
                    .map_err(|e| write_error(&path, e))?;
                let mut v =
                    serde_json::to_value(&run.metrics).map_err(|e| write_error(&path, e))?;
                v["scenario"] = serde_json::Value::String(scenario.name.clone());
                v["baseline"] = serde_json::Value::Bool(matches!(method, Method::Baseline(_)));
                v["trace"] = serde_json::Value::String(trace);
                v
            }
            Err(e) => serde_json::json!({
                "scheme": method.name(),
                "scenario": scenario.name,
                "baseline": matches!(method, Method::Baseline(_)),
                "error": e.to_string(),
            }),
        };
        objects.push(value);
    }
    let path = files.path("summary.json");
    let text = serde_json::to_string_pretty(&objects).map_err(|e| write_error(&path, e))?;
    files.write("summary.json", (text + "\n").as_bytes())?;
    plots::write_all(scenario, runs, files)
}
