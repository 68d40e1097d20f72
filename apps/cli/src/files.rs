//! The files a command writes into its `--out` folder, opened together before the command
//! runs and committed together at its end ([`vislink_io::Outputs`]).

use crate::{CliError, write_error};
use std::io::Write;
use std::path::{Path, PathBuf};
use vislink_io::{Input, Output, Outputs};

/// The named files of an output folder: every name the command may write is opened (and so
/// checked: a different file from every other and from every input, a writable place)
/// before the command runs; a file the run did not produce is left out of the commit.
pub(crate) struct FolderOutputs {
    dir: PathBuf,
    set: Outputs,
    /// `(file name, index in the set, written)`.
    files: Vec<(String, usize, bool)>,
}

impl FolderOutputs {
    /// Creates `dir` if needed and opens `names` in it, none over one of `inputs`.
    pub(crate) fn open(
        dir: &Path,
        names: &[String],
        inputs: &[Input<'_>],
    ) -> Result<Self, CliError> {
        crate::create_folder(dir)?;
        let mut set = Outputs::new();
        let mut files = Vec::with_capacity(names.len());
        for name in names {
            let index = set.add(&dir.join(name), name, inputs)?;
            files.push((name.clone(), index, false));
        }
        Ok(FolderOutputs {
            dir: dir.to_path_buf(),
            set,
            files,
        })
    }

    /// The path of file `name` in the folder, for messages.
    pub(crate) fn path(&self, name: &str) -> PathBuf {
        self.dir.join(name)
    }

    /// The output of file `name`, marked as written.
    ///
    /// # Panics
    /// If `name` was not given to [`open`](FolderOutputs::open) (a programming error).
    pub(crate) fn output(&mut self, name: &str) -> &mut Output {
        let entry = self
            .files
            .iter_mut()
            .find(|(n, _, _)| n == name)
            .unwrap_or_else(|| panic!("{name} is one of the folder's planned files"));
        entry.2 = true;
        self.set.get(entry.1)
    }

    /// Writes `bytes` as file `name`.
    pub(crate) fn write(&mut self, name: &str, bytes: &[u8]) -> Result<(), CliError> {
        let path = self.path(name);
        self.output(name)
            .write_all(bytes)
            .map_err(|e| write_error(&path, e))
    }

    /// Commits every file written, together; the others are left as they were.
    pub(crate) fn commit(mut self) -> Result<(), CliError> {
        for (_, index, written) in &self.files {
            if !written {
                self.set.discard(*index);
            }
        }
        self.set.commit()?;
        Ok(())
    }
}
