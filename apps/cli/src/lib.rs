//! # vislink-cli
//!
//! The `vislink` command line (architecture, "Command line"), as a library: [`main`] runs
//! it with vislink's built-in schemes, robots and features, and [`main_with`] with a
//! [`Registry`] of a user's own, so that a binary of a few lines gets the whole command line
//! with its plug-ins:
//!
//! ```no_run
//! fn main() -> std::process::ExitCode {
//!     let registry = vislink_registry::Registry::builtin();
//!     // registry.add_scheme("ralston3", || Box::new(Ralston3::default()))?; ...
//!     vislink_cli::main_with(registry)
//! }
//! ```
//!
//! The help, the usage lines and every message name the binary as it was started (its file
//! name, from the process's first argument), so a user's binary speaks of itself;
//! [`main_as`] names it explicitly.
//!
//! The commands:
//!
//! - `vislink` with no arguments runs `vislink simulate` on the bundled default scenario
//!   (the paper's experiment, `scenarios/paper.toml`, embedded in the binary) and prints the
//!   accuracy table of every scheme and baseline;
//! - `vislink simulate [SCENARIO.toml] [--out DIR] [--baseline NAME]...` runs a scenario
//!   file; with `--out` it writes `summary.json`, one CSV trace per scheme and SVG plots;
//! - `vislink replay --setup SETUP.toml --log LOG.csv --out EST.csv [--scheme NAME]
//!   [--substeps N]` reconstructs the features over a recorded robot log, streaming
//!   (architecture, "Replay format"; [`vislink_replay`]);
//! - `vislink blackout [SCENARIO.toml] [--lengths 1,2,5,...] [--out DIR]` measures every
//!   scheme's reconstruction error against the blackout length ([`vislink_sim::blackout`]);
//! - `vislink inputs --poses POSES.txt --out INPUTS.csv` writes a free camera's inputs
//!   from a trajectory of poses ([`vislink_registry::poses`]);
//! - `vislink noise [SCENARIO.toml] [--seeds 100]` runs a noisy scenario over many noise
//!   seeds: the plain reconstruction against the filter's ([`vislink_sim::noise_study`]).
//!
//! A progress line is drawn on stderr while the runs go, only when stderr is a terminal.

mod bag;
mod blackout;
mod convergence;
mod files;
mod inputs;
mod noise;
mod plots;
mod progress;
mod reacquire;
mod replay;
mod replay_plot;
mod simulate;
mod track;

use clap::{CommandFactory, FromArgMatches};
use clap::{Parser, Subcommand};
use std::ffi::OsString;
use std::io::{IsTerminal, Write};
use std::path::Path;
use std::process::ExitCode;
use thiserror::Error;
use vislink_core::text::{ShortNumber, quote};
use vislink_io::{FileError, Input, Output};
use vislink_registry::Registry;
use vislink_registry::memory;
use vislink_replay::ReplayError;
use vislink_sim::SimError;
use vislink_sim::metrics::MomentErrors;
use vislink_sim::reconstruct::{FeatureKind, Reconstruct};
use vislink_sim::scenario::Scenario;
use vislink_sim::simulate::{Method, Run};

/// Errors of the command line: bad arguments, a bad scenario, a failed run, a failed write.
#[derive(Debug, Error)]
#[non_exhaustive]
pub enum CliError {
    /// The arguments could not be parsed (the message is clap's, with usage).
    #[error("{0}")]
    Arguments(String),
    /// `--help` or `--version` was asked for: the text to print on standard output.
    #[error("{0}")]
    Help(String),
    /// A scenario or simulation error.
    #[error(transparent)]
    Sim(#[from] SimError),
    /// An error of the tools' shared layer (a memory limit, an unknown plug-in).
    #[error(transparent)]
    Tools(#[from] vislink_registry::RegistryError),
    /// A replay error: the setup, the log (file, line, column), the estimator, the output.
    #[error(transparent)]
    Replay(#[from] ReplayError),
    /// An output refused or not written ([`vislink_io::Output`]: it is an input of the run,
    /// a directory, a device, read-only; its folder is missing; the disk is full).
    #[error(transparent)]
    File(#[from] FileError),
    /// A ROS 2 bag error: the bag (topic, log time), its `[bag]` table, the output bag.
    #[error(transparent)]
    Bag(#[from] vislink_bag::BagError),
    /// The image front end's error (`vislink track`).
    #[error(transparent)]
    Vision(#[from] vislink_vision::VisionError),
    /// Writing an output failed.
    #[error("cannot write {path}: {message}")]
    Write {
        /// The file or directory.
        path: String,
        /// The operating system's message.
        message: String,
    },
    /// A reconstruction scheme's run stopped before the end (a landmark left the image,
    /// the controller or the estimator failed): the scenario does not do what it should.
    #[error("{count} reconstruction run(s) stopped early: {details}")]
    RunsStopped {
        /// How many.
        count: usize,
        /// Which and why.
        details: String,
    },
}

#[derive(Parser, Debug)]
#[command(
    name = "vislink",
    version,
    about = "Keeps a vision-based robot task running when the camera image is lost.",
    long_about = "Keeps a vision-based robot task running when the camera image is lost.\n\
                  Without a command, runs `vislink simulate` on the bundled paper scenario."
)]
#[command(subcommand_precedence_over_arg = true)]
struct Cli {
    #[command(subcommand)]
    command: Option<Command>,
    /// Without a command: the arguments of `simulate`.
    #[command(flatten)]
    simulate: simulate::SimulateArgs,
    /// The most memory a run may hold (bytes, or with K, M, G, T: `16G`); a run whose
    /// estimate is larger is refused before it starts.
    #[arg(long, global = true, value_name = "SIZE", value_parser = parse_size, default_value = "4G")]
    max_memory: u64,
}

/// `--max-memory`'s value.
fn parse_size(text: &str) -> Result<u64, String> {
    memory::parse_bytes(text)
}

#[derive(Subcommand, Debug)]
enum Command {
    /// Runs a closed-loop scenario for every scheme and baseline it lists and prints the
    /// accuracy table (the paper's Table 1).
    Simulate(simulate::SimulateArgs),
    /// Reconstructs the features over a recorded robot log (odometry, encoder, features with
    /// dropouts) and writes the estimates, row by row.
    Replay(replay::ReplayArgs),
    /// Measures the reconstruction error of every scheme against the length of the image
    /// loss (1 s to 60 s by default) on the scenario's motion; prints the table.
    Blackout(blackout::BlackoutArgs),
    /// Runs a noisy scenario (a `[noise]` table) over many noise seeds and prints the plain
    /// reconstruction against the filter's (`ekf`), during and after the blackout: mean and
    /// 95th percentile.
    Noise(noise::NoiseArgs),
    /// Measures re-acquisition after blackouts of growing length on biased odometry, with
    /// clutter: the detections given their right label and the clutter rejected, per scheme.
    Reacquire(reacquire::ReacquireArgs),
    /// Writes a free camera's INPUTS.csv from a trajectory of its poses (TUM format): the
    /// body twist between consecutive poses, by the SE(3) logarithm.
    Inputs(inputs::InputsArgs),
    /// ROS 2 bags: `bag info BAG` lists the topics and suggests the setup's [bag]
    /// table.
    Bag(bag::BagArgs),
    /// Measures the empirical order of every scheme on any registered feature (`--feature
    /// NAME`) through a blackout of the strong Super-Scout motion; prints the table.
    Convergence(convergence::ConvergenceArgs),
    /// Tracks features in images (a TUM RGB-D folder, or images with timestamps and
    /// inputs), each search started from the reconstruction's prediction, carried through
    /// blackouts and re-acquired by appearance; writes TRACKS.csv for `replay`.
    Track(track::TrackArgs),
}

/// The most bytes of an error message printed on standard error: a message quotes parts of
/// its input, and each quote is bounded, but the whole is bounded too.
const MESSAGE_BYTES: usize = 8 * 1024;

/// Runs the command line with the process arguments (any bytes: paths need not be UTF-8);
/// returns the exit code: 0, 1 for a failed run, 2 for bad arguments. `SIGINT`, `SIGTERM`
/// and `SIGHUP` remove the temporary file of an output being written before the process
/// ends by the signal.
pub fn main() -> ExitCode {
    main_with(Registry::builtin())
}

/// Runs the command line with the process arguments and the schemes, robots and features of
/// `registry` (a user's plug-ins next to the built-ins); returns the exit code, as [`main`].
/// The help and the messages name the binary by the file name it was started as (`vislink`
/// if the process gives none).
pub fn main_with(registry: Registry) -> ExitCode {
    let program = std::env::args_os()
        .next()
        .and_then(|arg0| {
            Path::new(&arg0)
                .file_stem()
                .map(|s| s.to_string_lossy().into_owned())
        })
        .filter(|name| !name.is_empty())
        .unwrap_or_else(|| "vislink".into());
    main_as(registry, &program)
}

/// [`main_with`], the help and the messages naming the binary `program`.
pub fn main_as(registry: Registry, program: &str) -> ExitCode {
    remove_outputs_on_signals();
    let args: Vec<OsString> = std::env::args_os().skip(1).collect();
    let mut stdout = std::io::stdout().lock();
    let progress = std::io::stderr().is_terminal();
    let result = run_with(&args, &mut stdout, progress, &registry, program);
    let (code, message) = exit_as(result, program);
    match code {
        0 => print!("{message}"),
        _ => eprint!("{message}"),
    }
    ExitCode::from(code)
}

/// How a run of the command line ends: its exit code (0; 1 for a failed run; 2 for bad
/// arguments) and the text to print (the help on standard output for code 0, the message on
/// standard error otherwise: its control characters other than line ends and tabs
/// escaped, at most 8 KiB), for the binary `vislink`.
pub fn exit(result: Result<(), CliError>) -> (u8, String) {
    exit_as(result, "vislink")
}

/// [`exit`] for the binary `program`: a failed run's message starts with its name.
pub fn exit_as(result: Result<(), CliError>, program: &str) -> (u8, String) {
    match result {
        Ok(()) => (0, String::new()),
        Err(CliError::Help(text)) => (0, text),
        Err(CliError::Arguments(message)) => (2, printable(&message)),
        Err(e) => (1, format!("{program}: {}\n", printable(&e.to_string()))),
    }
}

/// `message` as it may be printed: control characters other than line ends and tabs
/// escaped, and at most [`MESSAGE_BYTES`] bytes.
fn printable(message: &str) -> String {
    let mut out = String::with_capacity(message.len().min(MESSAGE_BYTES + 64));
    for c in message.chars() {
        if out.len() >= MESSAGE_BYTES {
            out.push_str(&format!(
                "… (message cut: {} bytes in all)\n",
                message.len()
            ));
            return out;
        }
        match c {
            '\n' | '\t' => out.push(c),
            '\0' => out.push_str("\\0"),
            c if c.is_control() => out.extend(c.escape_default()),
            c => out.push(c),
        }
    }
    out
}

/// A thread that waits for `SIGINT`, `SIGTERM` and `SIGHUP`, removes the temporary files of
/// the outputs being written, and ends the process as the signal would have.
fn remove_outputs_on_signals() {
    use signal_hook::consts::{SIGHUP, SIGINT, SIGTERM};
    let Ok(mut signals) = signal_hook::iterator::Signals::new([SIGINT, SIGTERM, SIGHUP]) else {
        return;
    };
    std::thread::spawn(move || {
        if let Some(signal) = signals.forever().next() {
            vislink_io::remove_pending_then(|| {
                let _ = signal_hook::low_level::emulate_default_handler(signal);
                std::process::exit(128 + signal)
            });
        }
    });
}

/// Runs the command line with `args` (without the program name), writing the table to
/// `out`, without a progress line.
///
/// # Errors
/// Bad arguments, a bad scenario, an output that cannot be written, or a reconstruction
/// run that stopped early ([`CliError::RunsStopped`], after the table is printed).
pub fn run<I, T>(args: I, out: &mut dyn Write) -> Result<(), CliError>
where
    I: IntoIterator<Item = T>,
    T: Into<OsString> + Clone,
{
    run_registered(args, out, &Registry::builtin())
}

/// [`run`] with the schemes, robots and features of `registry`.
///
/// # Errors
/// As [`run`].
pub fn run_registered<I, T>(
    args: I,
    out: &mut dyn Write,
    registry: &Registry,
) -> Result<(), CliError>
where
    I: IntoIterator<Item = T>,
    T: Into<OsString> + Clone,
{
    let args: Vec<OsString> = args.into_iter().map(Into::into).collect();
    run_with(&args, out, false, registry, "vislink")
}

/// [`run_registered`] for the binary `program`: the help, the usage lines and the warnings
/// name it.
///
/// # Errors
/// As [`run`].
pub fn run_as<I, T>(
    args: I,
    out: &mut dyn Write,
    registry: &Registry,
    program: &str,
) -> Result<(), CliError>
where
    I: IntoIterator<Item = T>,
    T: Into<OsString> + Clone,
{
    let args: Vec<OsString> = args.into_iter().map(Into::into).collect();
    run_with(&args, out, false, registry, program)
}

/// The arguments parsed by clap, the help and usage naming the binary `program`.
fn parse(args: &[OsString], program: &str) -> Result<Cli, CliError> {
    let command = Cli::command()
        .bin_name(program.to_owned())
        .display_name(program.to_owned())
        .long_about(format!(
            "Keeps a vision-based robot task running when the camera image is lost.\n\
             Without a command, runs `{program} simulate` on the bundled paper scenario."
        ));
    let all = std::iter::once(OsString::from(program)).chain(args.iter().cloned());
    command
        .try_get_matches_from(all)
        .and_then(|matches| Cli::from_arg_matches(&matches))
        .map_err(|e| {
            let text = e.render().to_string();
            match e.kind() {
                clap::error::ErrorKind::DisplayHelp | clap::error::ErrorKind::DisplayVersion => {
                    CliError::Help(text)
                }
                _ => CliError::Arguments(text),
            }
        })
}

fn run_with(
    args: &[OsString],
    out: &mut dyn Write,
    progress: bool,
    registry: &Registry,
    program: &str,
) -> Result<(), CliError> {
    let cli = parse(args, program)?;
    if cli.command.is_some() && cli.simulate.any() {
        return Err(CliError::Arguments(format!(
            "error: a scenario, --bundled, --out or --baseline before a command belongs to \
             `{program} simulate`: write them after the command\n"
        )));
    }
    let context = Context {
        registry,
        limit: cli.max_memory,
        program,
    };
    match cli.command {
        Some(Command::Simulate(a)) => simulate::command(&a, out, progress, &context),
        Some(Command::Replay(a)) => replay::command(&a, out, &context),
        Some(Command::Blackout(a)) => blackout::command(&a, out, &context),
        Some(Command::Noise(a)) => noise::command(&a, out, &context),
        Some(Command::Reacquire(a)) => reacquire::command(&a, out, &context),
        Some(Command::Inputs(a)) => inputs::command(&a, out),
        Some(Command::Bag(a)) => bag::command(&a, out),
        Some(Command::Track(a)) => track::command(&a, out, &context),
        Some(Command::Convergence(a)) => convergence::command(&a, out, &context),
        None => simulate::command(&cli.simulate, out, progress, &context),
    }
}

/// What every command runs with: the registry, the memory limit and the binary's name (for
/// its warnings).
pub(crate) struct Context<'a> {
    pub(crate) registry: &'a Registry,
    pub(crate) limit: u64,
    pub(crate) program: &'a str,
}

/// Creates the output folder `dir` (and its parents) if it is not there.
pub(crate) fn create_folder(dir: &Path) -> Result<(), CliError> {
    if dir.exists() && !dir.is_dir() {
        return Err(CliError::Write {
            path: dir.display().to_string(),
            message: "it is not a folder (--out names the folder the outputs go to)".into(),
        });
    }
    std::fs::create_dir_all(dir).map_err(|e| write_error(dir, e))
}

/// Writes `bytes` to `path` completely or not at all, refusing a path that is one of
/// `inputs` ([`vislink_io::Output`]).
pub(crate) fn write_file(path: &Path, inputs: &[Input<'_>], bytes: &[u8]) -> Result<(), CliError> {
    let mut output = Output::create(path, inputs)?;
    output.write_all(bytes).map_err(|e| write_error(path, e))?;
    output.commit()?;
    Ok(())
}

/// The scenario of a command: the file if given, else the bundled one named by `--bundled`,
/// else the bundled `default`.
pub(crate) fn load_scenario(
    file: Option<&Path>,
    bundled: Option<&str>,
    default: &str,
    registry: &Registry,
) -> Result<Scenario, SimError> {
    match (file, bundled) {
        (Some(path), _) => Scenario::from_file_with(path, registry),
        (None, Some(name)) => Scenario::bundled_with(name, registry),
        (None, None) => Scenario::bundled_with(default, registry),
    }
}

fn write_error(path: &Path, e: impl std::fmt::Display) -> CliError {
    CliError::Write {
        path: path.display().to_string(),
        message: e.to_string(),
    }
}

/// A number in the table's scientific format (`1.234e-3`), `—` for NaN.
fn sci(x: f64) -> String {
    if x.is_nan() {
        "—".into()
    } else {
        format!("{x:.3e}")
    }
}

/// The label of a method in the table.
fn label(method: &Method) -> String {
    match method {
        Method::Scheme(name) => name.clone(),
        Method::Baseline(b) => format!("{} (no reconstruction)", b.name()),
    }
}

/// Writes the Markdown table of the runs (the paper's Table 1, one row per scheme, then
/// the baselines), then, for a scenario with `[reconstruct]`, the table of the feature
/// reconstructed alongside (the paper's Table 2 for an ellipse, one row per scheme and
/// route; its Table 3 for moments, one row per scheme).
///
/// # Errors
/// Any error of `out`.
pub fn write_table(
    scenario: &Scenario,
    runs: &[(Method, Result<Run, SimError>)],
    out: &mut dyn Write,
) -> std::io::Result<()> {
    writeln!(
        out,
        "Scenario `{}` ({}): {} points, {} periods of Ts = {} s, N = {} sub-steps{}, {}.",
        scenario.name,
        scenario.source,
        scenario.world.landmarks.len(),
        scenario.steps,
        ShortNumber(scenario.period),
        scenario.substeps,
        match scenario.precision {
            vislink_registry::precision::Precision::F64 => "",
            vislink_registry::precision::Precision::F32 => ", estimators in f32",
        },
        scenario.failure.describe()
    )?;
    writeln!(
        out,
        "Reconstruction errors over the steps without image; task error ‖s − s*‖ at t = {} s (tolerance {} px);\n\
         s_ref: the true features of the same task with an image at every step.\n",
        ShortNumber(scenario.duration()),
        ShortNumber(scenario.tolerance_px)
    )?;
    writeln!(
        out,
        "| scheme | std ‖s − s̃‖ (px) | max ‖s − s̃‖ (px) | std ‖z − z̃‖ (mm) | max ‖z − z̃‖ (mm) | final ‖s − s*‖ (px) | max ‖s − s_ref‖ (px) | task |"
    )?;
    writeln!(out, "|---|---|---|---|---|---|---|---|")?;
    for (method, result) in runs {
        match result {
            Ok(run) => {
                let m = &run.metrics;
                writeln!(
                    out,
                    "| {} | {} | {} | {} | {} | {} | {} | {} |",
                    label(method),
                    sci(m.s_std_px),
                    sci(m.s_max_px),
                    sci(m.z_std_mm),
                    sci(m.z_max_mm),
                    sci(m.final_error_px),
                    sci(m.deviation_px),
                    m.outcome
                )?;
            }
            Err(e) => writeln!(out, "| {} | error: {e} | | | | | | |", label(method))?,
        }
    }
    if let Some(noise) = &scenario.noise {
        writeln!(out)?;
        write_noise_table(noise, runs, out)?;
    }
    if let Some(reconstruct) = &scenario.reconstruct {
        writeln!(out)?;
        match reconstruct.kind {
            FeatureKind::Ellipse => write_ellipse_table(reconstruct, runs, out)?,
            FeatureKind::Moments => write_moment_table(reconstruct, runs, out)?,
            FeatureKind::Registered(_) => write_feature_table(reconstruct, runs, out)?,
        }
    }
    Ok(())
}

/// The noise table of a scenario with `[noise]`: per run, the RMS image errors before the
/// first loss, during the blackout and after it, the depth error when the image is lost and
/// the steps the innovation test flagged.
fn write_noise_table(
    noise: &vislink_registry::noise::Noise,
    runs: &[(Method, Result<Run, SimError>)],
    out: &mut dyn Write,
) -> std::io::Result<()> {
    writeln!(
        out,
        "Noise: {} px on every X, Y, {} % on every input{} (seed {}). RMS over the points of \
         ‖(X, Y) − (X̃, Ỹ)‖: before the first loss and after it, of the features the controller \
         runs on (the noisy image, or the filter's estimate); during the blackout, of the \
         reconstruction.\n",
        noise.model.features_px,
        100.0 * noise.model.inputs_rel,
        match (noise.model.depth_rel, noise.depth_guess) {
            (Some(d), Some(g)) => format!(
                ", depths unknown: guessed {g} × the truth, uncertainty {} %",
                100.0 * d
            ),
            _ => ", depths known".into(),
        },
        noise.seed
    )?;
    writeln!(
        out,
        "| method | before (px) | during (px) | after (px) | max |z − z̃|/z at the loss | steps flagged |"
    )?;
    writeln!(out, "|---|---|---|---|---|---|")?;
    for (method, result) in runs {
        if let Ok(run) = result
            && let Some(n) = &run.metrics.noise
        {
            let flagged = if n.flagged_steps.is_empty() {
                "—".to_string()
            } else {
                n.flagged_steps
                    .iter()
                    .map(usize::to_string)
                    .collect::<Vec<_>>()
                    .join(", ")
            };
            writeln!(
                out,
                "| {} | {} | {} | {} | {} | {flagged} |",
                label(method),
                sci(n.before_rms_px),
                sci(n.during_rms_px),
                sci(n.after_rms_px),
                sci(n.depth_rel_error_at_loss),
            )?;
        }
    }
    Ok(())
}

/// A method's name as a file-name part: `ekf:exact` becomes `ekf-exact` (a colon is not
/// allowed in file names everywhere).
pub(crate) fn file_part(method: &Method) -> String {
    method.name().replace(':', "-")
}

/// The scheme runs that carry a reconstructed feature.
fn feature_runs(runs: &[(Method, Result<Run, SimError>)]) -> impl Iterator<Item = &Run> {
    runs.iter().filter_map(|(m, r)| match (m, r) {
        (Method::Scheme(_), Ok(run)) => Some(run),
        _ => None,
    })
}

/// The paper's Table 2: one row per scheme and route (Algorithm 1's integrated ellipse, the
/// ellipse re-fitted through the same scheme's propagated points).
fn write_ellipse_table(
    reconstruct: &Reconstruct,
    runs: &[(Method, Result<Run, SimError>)],
    out: &mut dyn Write,
) -> std::io::Result<()> {
    writeln!(
        out,
        "Ellipse (the paper's Table 2): {} points on the target, errors over the steps without image.\n\
         |E_i − Ẽ_i| against the exact image conic of the 3D ellipse (E1, E2 no unit; E3, E4 px; E5 px²);\n\
         ε_El = max_i |X̃_i² + Ẽ1 Ỹ_i² + Ẽ2 X̃_i Ỹ_i + Ẽ3 X̃_i + 2 Ẽ4 Ỹ_i + Ẽ5| (px²) over the estimated points.\n\
         Algorithm 1: Ẽ integrated with its rates; re-fit: the conic fitted through the same run's propagated points.\n",
        reconstruct.world.landmarks.len()
    )?;
    writeln!(
        out,
        "| scheme | ellipse | std E1 | max E1 | std E2 | max E2 | std E3 | max E3 | std E4 | max E4 | std E5 | max E5 | std ε_El | max ε_El |"
    )?;
    writeln!(
        out,
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"
    )?;
    let mut notes = Notes::default();
    for run in feature_runs(runs) {
        let Some(m) = &run.metrics.ellipse else {
            continue;
        };
        for (route, e) in [("Algorithm 1", &m.integrated), ("re-fit", &m.refit)] {
            write!(out, "| {} | {route} |", run.method.name())?;
            for i in 0..5 {
                write!(out, " {} | {} |", sci(e.e_std[i]), sci(e.e_max[i]))?;
            }
            writeln!(out, " {} | {} |", sci(e.eps_std), sci(e.eps_max))?;
        }
        notes.note(run, "the ellipse's estimator stopped", &m.failed);
        notes.note(run, "the re-fit was refused", &m.refit_failed);
    }
    notes.write(out)
}

/// The notes printed under a table: one per run whose estimator stopped or was refused.
#[derive(Default)]
struct Notes(Vec<String>);

impl Notes {
    /// Notes `"<scheme>: <what>: <failure>"` if there is a failure.
    fn note(&mut self, run: &Run, what: &str, failure: &Option<impl std::fmt::Display>) {
        if let Some(f) = failure {
            self.0.push(format!("{}: {what}: {f}", run.method.name()));
        }
    }

    /// Each note as its own paragraph.
    fn write(self, out: &mut dyn Write) -> std::io::Result<()> {
        for note in self.0 {
            writeln!(out, "\n{note}")?;
        }
        Ok(())
    }
}

/// A registered feature reconstructed alongside: one row per scheme and component, the
/// standard deviation and the maximum of `|ψ_i − ψ̃_i|` over the steps without image.
fn write_feature_table(
    reconstruct: &Reconstruct,
    runs: &[(Method, Result<Run, SimError>)],
    out: &mut dyn Write,
) -> std::io::Result<()> {
    writeln!(
        out,
        "Feature `{}` reconstructed alongside, seen from {} target point(s): \
         |ψ_i − ψ̃_i| per component over the steps without image (the component's units).\n",
        quote(reconstruct.kind.name()),
        reconstruct.world.landmarks.len()
    )?;
    writeln!(out, "| scheme | component | std | max |")?;
    writeln!(out, "|---|---|---|---|")?;
    let mut notes = Notes::default();
    for run in feature_runs(runs) {
        let Some(m) = &run.metrics.feature else {
            continue;
        };
        for (i, name) in m.components.iter().enumerate() {
            writeln!(
                out,
                "| {} | {} | {} | {} |",
                run.method.name(),
                quote(name),
                sci(m.std[i]),
                sci(m.max[i])
            )?;
        }
        notes.note(run, "the feature's estimator stopped", &m.failed);
    }
    notes.write(out)
}

/// The paper's Table 3: one row per scheme (Algorithm 2), then the polygon of the true
/// points against the true ellipse (on the `exact` run's path, else the first run's).
fn write_moment_table(
    reconstruct: &Reconstruct,
    runs: &[(Method, Result<Run, SimError>)],
    out: &mut dyn Write,
) -> std::io::Result<()> {
    writeln!(
        out,
        "Moments (the paper's Table 3): area m00 (px²) and centre Xg, Yg (px) of the polygon of {} contour points,\n\
         errors over the steps without image against the polygon of the true points (Algorithm 2);\n\
         last row: the polygon of the true points against the true image ellipse (on the path of the `exact` run,\n\
         or of the first run without it: the paths differ slightly as the controller runs on each reconstruction).\n",
        reconstruct.world.landmarks.len()
    )?;
    writeln!(
        out,
        "| scheme | std m00 (px²) | max m00 (px²) | std Xg (px) | max Xg (px) | std Yg (px) | max Yg (px) |"
    )?;
    writeln!(out, "|---|---|---|---|---|---|---|")?;
    let row = |out: &mut dyn Write, name: &str, e: &MomentErrors| {
        writeln!(
            out,
            "| {name} | {} | {} | {} | {} | {} | {} |",
            sci(e.m00_std),
            sci(e.m00_max),
            sci(e.xg_std),
            sci(e.xg_max),
            sci(e.yg_std),
            sci(e.yg_max)
        )
    };
    let mut polygon = None;
    let mut notes = Notes::default();
    for run in feature_runs(runs) {
        let Some(m) = &run.metrics.moments else {
            continue;
        };
        row(out, run.method.name(), &m.reconstruction)?;
        if polygon.is_none() || run.method.name() == "exact" {
            polygon = Some(m.polygon_vs_ellipse);
        }
        notes.note(run, "the moments' estimator stopped", &m.failed);
    }
    if let Some(p) = polygon {
        row(out, "polygon (true points) vs ellipse", &p)?;
    }
    notes.write(out)
}
