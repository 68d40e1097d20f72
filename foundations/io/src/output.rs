//! Outputs written completely or not at all, never over an input, never through a link.

use crate::FileError;
use std::fs::{File, Metadata};
use std::io::{BufWriter, IsTerminal, Write};
use std::path::{Path, PathBuf};
use std::sync::{Mutex, PoisonError};
use tempfile::NamedTempFile;

/// The temporary files of the outputs being written, so that a signal handler can remove
/// them before the process ends ([`remove_pending_then`]). A process-wide list because a
/// signal is process-wide; it holds paths only while an [`Output`] is open.
static PENDING: Mutex<Vec<PathBuf>> = Mutex::new(Vec::new());

fn pending() -> std::sync::MutexGuard<'static, Vec<PathBuf>> {
    PENDING.lock().unwrap_or_else(PoisonError::into_inner)
}

/// Removes the temporary files of every [`Output`] still open, then calls `then` while no
/// output can be renamed into place or register a new temporary file: a signal handler
/// calls it with the function that ends the process, so that a run stopped by `SIGINT` or
/// `SIGTERM` leaves neither a temporary file nor a half-written output.
pub fn remove_pending_then<R>(then: impl FnOnce() -> R) -> R {
    let mut paths = pending();
    for path in paths.drain(..) {
        let _ = std::fs::remove_file(path);
    }
    then()
}

/// An input of a run, which no output of the run may replace: its path and its role in
/// messages (`setup`, `log`).
#[derive(Debug, Clone, Copy)]
pub struct Input<'a> {
    path: &'a Path,
    role: &'a str,
}

impl<'a> Input<'a> {
    /// The input at `path`, called `role` in messages.
    pub fn new(path: &'a Path, role: &'a str) -> Self {
        Input { path, role }
    }
}

enum Sink {
    /// A temporary file beside `target`, renamed onto it by [`Output::commit`].
    Replace {
        file: Option<BufWriter<NamedTempFile>>,
        temporary: PathBuf,
        target: PathBuf,
    },
    /// A pipe or a terminal, written into as it is.
    Stream(BufWriter<File>),
}

/// A file output written completely or not at all ([`Output::create`], then
/// [`Output::commit`]); dropped without a commit, it leaves the target as it was.
pub struct Output {
    sink: Sink,
    name: String,
}

/// Whether `a` and `b` are the same file.
#[cfg(unix)]
pub(crate) fn same_file(a: &Metadata, b: &Metadata) -> bool {
    use std::os::unix::fs::MetadataExt;
    a.dev() == b.dev() && a.ino() == b.ino()
}

#[cfg(not(unix))]
pub(crate) fn same_file(_: &Metadata, _: &Metadata) -> bool {
    false
}

/// Whether an existing non-regular file is a pipe (an output may stream into it).
#[cfg(unix)]
fn is_fifo(meta: &Metadata) -> bool {
    use std::os::unix::fs::FileTypeExt;
    meta.file_type().is_fifo()
}

#[cfg(not(unix))]
fn is_fifo(_: &Metadata) -> bool {
    false
}

#[cfg(unix)]
fn is_char_device(meta: &Metadata) -> bool {
    use std::os::unix::fs::FileTypeExt;
    meta.file_type().is_char_device()
}

#[cfg(not(unix))]
fn is_char_device(_: &Metadata) -> bool {
    false
}

/// The permissions of a new output: read and write for all, less the process's umask (the
/// mode `open(2)` applies it to), as any program creating a file; elsewhere the platform's
/// default.
#[cfg(unix)]
fn new_file_permissions() -> Option<std::fs::Permissions> {
    use std::os::unix::fs::PermissionsExt;
    Some(std::fs::Permissions::from_mode(0o666))
}

#[cfg(not(unix))]
fn new_file_permissions() -> Option<std::fs::Permissions> {
    None
}

impl Output {
    /// Opens an output at `path`, refusing one that would destroy something:
    ///
    /// - `path` is one of `inputs` (the same file: a hard link, a symbolic link or another
    ///   spelling of the path are recognised);
    /// - `path` is a directory, a device (other than a terminal), a socket, a read-only file,
    ///   or a symbolic link to nothing;
    /// - its folder does not exist.
    ///
    /// A regular file (or a new one) is written to a temporary file `.NAME.XXXXXXXX.tmp`
    /// created exclusively in the target's folder (a file or link already there under that
    /// name is never opened), renamed onto the target by [`commit`](Output::commit). A
    /// symbolic link to a regular file is followed: its target is replaced and the link
    /// kept. An existing file's permissions are kept; a new one gets the usual `0666` less
    /// the umask. A pipe or a terminal (`/dev/stdout`, a FIFO) is written into directly.
    ///
    /// # Errors
    /// [`FileError::IsInput`], [`FileError::NotWritable`], [`FileError::NoFolder`], or
    /// [`FileError::Io`] if the temporary file cannot be created.
    pub fn create(path: &Path, inputs: &[Input<'_>]) -> Result<Output, FileError> {
        let name = path.display().to_string();
        if path.as_os_str().is_empty() {
            return Err(FileError::NoFolder {
                path: "''".into(),
                folder: "(none: the path is empty)".into(),
                problem: "does not exist",
            });
        }
        match std::fs::metadata(path) {
            Ok(meta) => Output::over_existing(path, name, &meta, inputs),
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => Output::new_file(path, name),
            Err(source) => Err(FileError::Io {
                path: name,
                action: "look at the output",
                source,
            }),
        }
    }

    /// [`create`](Output::create) where something exists at `path` (its metadata `meta`):
    /// refused if it is one of the `inputs`, a directory, a read-only file or neither a
    /// regular file, a pipe nor a terminal.
    fn over_existing(
        path: &Path,
        name: String,
        meta: &std::fs::Metadata,
        inputs: &[Input<'_>],
    ) -> Result<Output, FileError> {
        let not_writable = |kind| FileError::NotWritable {
            path: name.clone(),
            kind,
        };
        for input in inputs {
            if let Ok(m) = std::fs::metadata(input.path)
                && same_file(&m, meta)
            {
                return Err(FileError::IsInput {
                    path: name,
                    role: input.role.to_string(),
                    input: input.path.display().to_string(),
                });
            }
        }
        if meta.is_dir() {
            Err(not_writable("a directory"))
        } else if meta.is_file() {
            if meta.permissions().readonly() {
                return Err(not_writable("a read-only file"));
            }
            let target = if path.is_symlink() {
                std::fs::canonicalize(path).map_err(|source| FileError::Io {
                    path: name.clone(),
                    action: "follow the symbolic link",
                    source,
                })?
            } else {
                path.to_path_buf()
            };
            Output::replacing(target, name, Some(meta.permissions()))
        } else if is_fifo(meta) {
            Output::streaming(path, name)
        } else if is_char_device(meta) {
            let output = Output::streaming(path, name.clone())?;
            match &output.sink {
                Sink::Stream(w) if w.get_ref().is_terminal() => Ok(output),
                _ => Err(not_writable(
                    "a device, not a regular file, a pipe or a terminal",
                )),
            }
        } else {
            Err(not_writable(
                "not a regular file, a pipe or a terminal (a socket or a block device)",
            ))
        }
    }

    /// [`create`](Output::create) where nothing exists at `path`: its folder must exist and
    /// `path` must not be a dangling symbolic link.
    fn new_file(path: &Path, name: String) -> Result<Output, FileError> {
        if path.is_symlink() {
            return Err(FileError::NotWritable {
                path: name,
                kind: "a symbolic link to a missing file",
            });
        }
        let folder = match path.parent() {
            Some(p) if !p.as_os_str().is_empty() => p,
            _ => Path::new("."),
        };
        let problem = match std::fs::metadata(folder) {
            Ok(m) if m.is_dir() => None,
            Ok(_) => Some("is not a folder"),
            Err(_) => Some("does not exist"),
        };
        if let Some(problem) = problem {
            return Err(FileError::NoFolder {
                path: name,
                folder: folder.display().to_string(),
                problem,
            });
        }
        Output::replacing(path.to_path_buf(), name, new_file_permissions())
    }

    fn replacing(
        target: PathBuf,
        name: String,
        permissions: Option<std::fs::Permissions>,
    ) -> Result<Output, FileError> {
        let folder = match target.parent() {
            Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
            _ => PathBuf::from("."),
        };
        let base = target
            .file_name()
            .map_or_else(|| "output".into(), |n| n.to_string_lossy().into_owned());
        let mut paths = pending();
        let prefix = format!(".{base}.");
        let mut builder = tempfile::Builder::new();
        builder.prefix(&prefix).suffix(".tmp").rand_bytes(8);
        if let Some(p) = &permissions {
            builder.permissions(p.clone());
        }
        let file = builder
            .tempfile_in(&folder)
            .map_err(|source| FileError::Io {
                path: name.clone(),
                action: "create its temporary file",
                source,
            })?;
        // The mode given at creation is masked by the umask: an existing file's is restored
        // exactly.
        if let Some(p) = permissions {
            let _ = file.as_file().set_permissions(p);
        }
        let temporary = file.path().to_path_buf();
        paths.push(temporary.clone());
        drop(paths);
        Ok(Output {
            sink: Sink::Replace {
                file: Some(BufWriter::new(file)),
                temporary,
                target,
            },
            name,
        })
    }

    fn streaming(path: &Path, name: String) -> Result<Output, FileError> {
        let file = std::fs::OpenOptions::new()
            .write(true)
            .open(path)
            .map_err(|source| FileError::Io {
                path: name.clone(),
                action: "open it for writing",
                source,
            })?;
        Ok(Output {
            sink: Sink::Stream(BufWriter::new(file)),
            name,
        })
    }

    /// The output's path as it was given.
    pub fn name(&self) -> &str {
        &self.name
    }

    /// Whether the output streams into a pipe or a terminal (nothing is renamed).
    pub fn is_stream(&self) -> bool {
        matches!(self.sink, Sink::Stream(_))
    }

    /// Finishes the output: flushes it, makes it durable and renames it onto its target
    /// (for a pipe or a terminal, flushes it).
    ///
    /// # Errors
    /// [`FileError::Io`] if a write, the sync or the rename fails; the target is then as it
    /// was and the temporary file is removed.
    pub fn commit(mut self) -> Result<(), FileError> {
        self.prepare()?;
        self.persist()
    }

    /// The file that holds what was written so far, once [`flush`](Write::flush)ed: the
    /// temporary file beside the target (`None` for a pipe or a terminal). A run reads its
    /// own output back through it before the outputs are committed (a plot of the
    /// estimates).
    pub fn written(&self) -> Option<&Path> {
        match &self.sink {
            Sink::Replace { temporary, .. } => Some(temporary),
            Sink::Stream(_) => None,
        }
    }

    /// Flushes the output and makes its temporary file durable, without renaming it.
    pub(crate) fn prepare(&mut self) -> Result<(), FileError> {
        let name = &self.name;
        let io = |action, source| FileError::Io {
            path: name.clone(),
            action,
            source,
        };
        match &mut self.sink {
            Sink::Stream(w) => w.flush().map_err(|e| io("write the output", e)),
            Sink::Replace { file: None, .. } => Ok(()),
            Sink::Replace { file: Some(w), .. } => {
                let synced = w.flush().and_then(|()| w.get_ref().as_file().sync_all());
                synced.map_err(|e| io("write the output", e))
            }
        }
    }

    /// Renames the prepared temporary file onto its target.
    pub(crate) fn persist(mut self) -> Result<(), FileError> {
        let name = self.name.clone();
        let io = |action| {
            let name = name.clone();
            move |source| FileError::Io {
                path: name,
                action,
                source,
            }
        };
        match &mut self.sink {
            Sink::Stream(w) => w.flush().map_err(io("write the output")),
            Sink::Replace {
                file,
                temporary,
                target,
            } => {
                let Some(writer) = file.take() else {
                    return Ok(());
                };
                let temp = writer
                    .into_inner()
                    .map_err(|e| io("write the output")(e.into_error()))?;
                let mut paths = pending();
                // A signal handler that ran first removed the temporary file: the rename
                // then fails and the target is untouched.
                let result = temp.persist(&*target);
                paths.retain(|p| p != temporary);
                drop(paths);
                result
                    .map(drop)
                    .map_err(|e| io("rename the output into place")(e.error))
            }
        }
    }
}

impl Write for Output {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        match &mut self.sink {
            Sink::Stream(w) => w.write(buf),
            Sink::Replace { file: Some(w), .. } => w.write(buf),
            Sink::Replace { file: None, .. } => Err(std::io::Error::other("output committed")),
        }
    }

    fn write_all(&mut self, buf: &[u8]) -> std::io::Result<()> {
        match &mut self.sink {
            Sink::Stream(w) => w.write_all(buf),
            Sink::Replace { file: Some(w), .. } => w.write_all(buf),
            Sink::Replace { file: None, .. } => Err(std::io::Error::other("output committed")),
        }
    }

    fn flush(&mut self) -> std::io::Result<()> {
        match &mut self.sink {
            Sink::Stream(w) => w.flush(),
            Sink::Replace { file: Some(w), .. } => w.flush(),
            Sink::Replace { file: None, .. } => Ok(()),
        }
    }
}

impl Drop for Output {
    fn drop(&mut self) {
        if let Sink::Replace {
            file, temporary, ..
        } = &mut self.sink
            && let Some(writer) = file.take()
        {
            // Removed (by the temporary file's own drop) while the list is held, so that a
            // signal handler sees either the file listed or the file gone.
            let mut paths = pending();
            drop(writer);
            paths.retain(|p| p != temporary);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn leftovers(folder: &Path) -> Vec<String> {
        std::fs::read_dir(folder)
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .filter(|n| n.ends_with(".tmp"))
            .collect()
    }

    #[test]
    fn an_output_is_complete_or_absent() {
        let folder = tempfile::tempdir().unwrap();
        let est = folder.path().join("est.csv");
        std::fs::write(&est, "old\n").unwrap();
        let mut out = Output::create(&est, &[]).unwrap();
        out.write_all(b"new\n").unwrap();
        assert_eq!(std::fs::read_to_string(&est).unwrap(), "old\n");
        assert_eq!(leftovers(folder.path()).len(), 1);
        drop(out);
        assert_eq!(std::fs::read_to_string(&est).unwrap(), "old\n");
        assert!(leftovers(folder.path()).is_empty());
        let mut out = Output::create(&est, &[]).unwrap();
        out.write_all(b"new\n").unwrap();
        out.commit().unwrap();
        assert_eq!(std::fs::read_to_string(&est).unwrap(), "new\n");
        assert!(leftovers(folder.path()).is_empty());
        assert!(!pending().iter().any(|p| p.starts_with(folder.path())));
    }

    #[cfg(unix)]
    #[test]
    fn permissions_are_kept_or_the_usual_ones() {
        use std::os::unix::fs::PermissionsExt;
        let folder = tempfile::tempdir().unwrap();
        let est = folder.path().join("est.csv");
        std::fs::write(&est, "old\n").unwrap();
        std::fs::set_permissions(&est, std::fs::Permissions::from_mode(0o640)).unwrap();
        Output::create(&est, &[]).unwrap().commit().unwrap();
        let mode = std::fs::metadata(&est).unwrap().permissions().mode() & 0o777;
        assert_eq!(mode, 0o640);
        let new = folder.path().join("new.csv");
        Output::create(&new, &[]).unwrap().commit().unwrap();
        let mode = std::fs::metadata(&new).unwrap().permissions().mode() & 0o777;
        // 0666 less some umask: never the temporary file's private 0600 unless the umask
        // says so, and never executable.
        assert_eq!(mode & 0o111, 0);
        assert_eq!(mode & 0o600, 0o600);
    }
}
