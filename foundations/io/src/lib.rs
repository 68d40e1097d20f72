//! # vislink-io
//!
//! How vislink's tools read their text inputs and write their outputs, so that a run can
//! neither be made to write somewhere else nor destroy what it was given:
//!
//! - [`Output`]: a file written completely or not at all. It goes to a temporary file with an
//!   unpredictable name, created exclusively beside its target (never through a link planted
//!   in its place), and is renamed onto the target when it is complete; an output that is
//!   one of the run's [`Input`]s (compared as files, not as names), a directory, a device or
//!   a read-only file is refused; a pipe or a terminal is written into, never replaced. A
//!   run that fails, and a process stopped by a signal (through
//!   [`remove_pending_then`]), leave no temporary file behind.
//! - [`Outputs`]: the outputs of one run, each a different file (compared after resolving
//!   their folders, so that a file not created yet compares too), all opened before the run
//!   writes anything and committed together at its end.
//! - [`read_text`]: a text input read whole, with a bound on its size checked before it is
//!   buffered.
//!
//! ```
//! use std::io::Write;
//! use vislink_io::{Input, Output};
//!
//! let folder = tempfile::tempdir()?;
//! let setup = folder.path().join("setup.toml");
//! std::fs::write(&setup, "[robot]\n")?;
//! let inputs = [Input::new(&setup, "setup")];
//! // An output onto the setup is refused, and the setup is untouched.
//! assert!(Output::create(&setup, &inputs).is_err());
//! let est = folder.path().join("est.csv");
//! let mut out = Output::create(&est, &inputs)?;
//! writeln!(out, "t,X1")?;
//! out.commit()?;
//! assert_eq!(std::fs::read_to_string(&est)?, "t,X1\n");
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

mod error;
mod input;
mod output;
mod outputs;
mod progress;

pub use error::FileError;
pub use input::read_text;
pub use output::{Input, Output, remove_pending_then};
pub use outputs::Outputs;
pub use progress::Progress;
