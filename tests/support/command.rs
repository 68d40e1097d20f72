//! The `vislink` command line run in this process, as its binary runs it: the same
//! arguments, exit code and the standard output and error it would print. The binary itself
//! is run as a process by the command line's own tests (`apps/cli/tests`), the package
//! that has it.

use std::ffi::{OsStr, OsString};
use std::os::unix::process::ExitStatusExt;
use std::process::{ExitStatus, Output};

/// A `vislink` invocation built like a [`std::process::Command`].
#[derive(Default)]
pub struct Vislink {
    args: Vec<OsString>,
}

impl Vislink {
    /// No arguments yet.
    pub fn new() -> Self {
        Self::default()
    }

    /// One more argument.
    pub fn arg(&mut self, arg: impl AsRef<OsStr>) -> &mut Self {
        self.args.push(arg.as_ref().to_owned());
        self
    }

    /// More arguments.
    pub fn args<I, S>(&mut self, args: I) -> &mut Self
    where
        I: IntoIterator<Item = S>,
        S: AsRef<OsStr>,
    {
        self.args
            .extend(args.into_iter().map(|a| a.as_ref().to_owned()));
        self
    }

    /// Runs the command line as `vislink_cli::main` does: the table on standard output, the
    /// help on standard output with code 0, an error message on standard error with code 1
    /// (a failed run) or 2 (bad arguments).
    pub fn output(&mut self) -> std::io::Result<Output> {
        let mut stdout = Vec::new();
        let (code, message) = vislink_cli::exit(vislink_cli::run(self.args.clone(), &mut stdout));
        let mut stderr = Vec::new();
        match code {
            0 => stdout.extend_from_slice(message.as_bytes()),
            _ => stderr.extend_from_slice(message.as_bytes()),
        }
        Ok(Output {
            status: ExitStatus::from_raw(i32::from(code) << 8),
            stdout,
            stderr,
        })
    }
}
