//! The outputs of one run as a set: distinct files, all opened (and so validated) before the
//! run writes anything, all committed together at its end.

use crate::output::same_file;
use crate::{FileError, Input, Output};
use std::path::{Path, PathBuf};

/// One output of a [`Outputs`] set: the output, what identifies its file, its role.
struct Member {
    output: Output,
    /// The target's folder made absolute with its links resolved, joined with the file name
    /// (the target itself resolved when it exists): two spellings of one file (`X.csv`,
    /// `./X.csv`, `dir/../X.csv`, a link) give the same key, a file not yet created too.
    key: PathBuf,
    role: String,
    /// Left out of the commit ([`Outputs::discard`]).
    discarded: bool,
}

/// Every output of one run, each an [`Output`]: they are opened together before the run
/// starts (so a bad one is refused before any is written), each must be a different file
/// from every other and from every input, and they are committed together at the end
/// ([`Outputs::commit`]); dropped without a commit (a failed run), they leave every target
/// as it was and no temporary file behind.
///
/// ```
/// use std::io::Write;
/// use vislink_io::Outputs;
///
/// let folder = tempfile::tempdir()?;
/// let est = folder.path().join("est.csv");
/// let mut outputs = Outputs::new();
/// let e = outputs.add(&est, "estimates", &[])?;
/// // The same new file under another spelling is refused.
/// let again = folder.path().join(".").join("est.csv");
/// assert!(outputs.add(&again, "associations", &[]).is_err());
/// writeln!(outputs.get(e), "t,X1")?;
/// assert!(!est.exists());
/// outputs.commit()?;
/// assert_eq!(std::fs::read_to_string(&est)?, "t,X1\n");
/// # Ok::<(), Box<dyn std::error::Error>>(())
/// ```
#[derive(Default)]
pub struct Outputs {
    members: Vec<Member>,
}

/// What identifies the file `path` names: the file resolved if it exists, else its folder
/// resolved joined with its name; the path as given where neither resolves (the output's
/// own checks then refuse it).
fn key(path: &Path) -> PathBuf {
    if let Ok(resolved) = std::fs::canonicalize(path) {
        return resolved;
    }
    let folder = match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p,
        _ => Path::new("."),
    };
    match (std::fs::canonicalize(folder), path.file_name()) {
        (Ok(f), Some(name)) => f.join(name),
        _ => path.to_path_buf(),
    }
}

impl Outputs {
    /// An empty set.
    pub fn new() -> Self {
        Outputs::default()
    }

    /// Opens the output at `path` ([`Output::create`], refusing one of `inputs`), called
    /// `role` in messages, and returns its index for [`get`](Outputs::get).
    ///
    /// # Errors
    /// [`FileError::SameOutput`] if `path` is the same file as an output already in the set
    /// (compared by folder and name, so that a file not created yet compares too, and as
    /// files where both exist); else [`Output::create`]'s errors.
    pub fn add(
        &mut self,
        path: &Path,
        role: &str,
        inputs: &[Input<'_>],
    ) -> Result<usize, FileError> {
        let key = key(path);
        let meta = std::fs::metadata(path).ok();
        for m in &self.members {
            let same_existing = match (&meta, std::fs::metadata(&m.key).ok()) {
                (Some(a), Some(b)) => same_file(a, &b),
                _ => false,
            };
            if m.key == key || same_existing {
                return Err(FileError::SameOutput {
                    path: path.display().to_string(),
                    role: role.to_string(),
                    other: m.output.name().to_string(),
                    other_role: m.role.clone(),
                });
            }
        }
        let output = Output::create(path, inputs)?;
        self.members.push(Member {
            output,
            key,
            role: role.to_string(),
            discarded: false,
        });
        Ok(self.members.len() - 1)
    }

    /// The output of index `index` (from [`add`](Outputs::add)).
    ///
    /// # Panics
    /// If `index` was not returned by this set's `add` (a programming error).
    pub fn get(&mut self, index: usize) -> &mut Output {
        &mut self.members[index].output
    }

    /// The outputs of indices `a` and `b`, both at once (a run writing two streams).
    ///
    /// # Panics
    /// If `a == b` or either was not returned by this set's `add` (a programming error).
    pub fn pair(&mut self, a: usize, b: usize) -> (&mut Output, &mut Output) {
        assert_ne!(a, b, "two different outputs");
        let (low, high) = (a.min(b), a.max(b));
        let (head, tail) = self.members.split_at_mut(high);
        let (first, second) = (&mut head[low].output, &mut tail[0].output);
        if a < b {
            (first, second)
        } else {
            (second, first)
        }
    }

    /// Drops the output of index `index` from the set: its target is left as it was and its
    /// temporary file removed (a run that turned out not to produce it). Its file still may
    /// not be another output of the set.
    pub fn discard(&mut self, index: usize) {
        self.members[index].discarded = true;
    }

    /// Commits every output: first each is flushed and made durable in its temporary file
    /// (a full disk fails here, with every target as it was), then each is renamed onto its
    /// target, in the order they were added.
    ///
    /// # Errors
    /// [`FileError::Io`] naming the output whose write, sync or rename failed. Only a
    /// rename refused by the system after the others succeeded (they are in one folder
    /// each, renames that do not fail in practice) leaves the outputs before it in place.
    pub fn commit(mut self) -> Result<(), FileError> {
        self.members.retain(|m| !m.discarded);
        for m in &mut self.members {
            m.output.prepare()?;
        }
        for m in self.members {
            m.output.persist()?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::io::Write;

    fn leftovers(folder: &Path) -> Vec<String> {
        std::fs::read_dir(folder)
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .filter(|n| n.ends_with(".tmp"))
            .collect()
    }

    #[test]
    fn every_spelling_of_one_file_is_refused_as_a_second_output() {
        let folder = tempfile::tempdir().unwrap();
        let dir = folder.path();
        std::fs::create_dir(dir.join("sub")).unwrap();
        let x = dir.join("x.csv");
        let spellings = [
            dir.join("./x.csv"),
            dir.join("sub/../x.csv"),
            dir.join("sub").join("..").join("x.csv"),
        ];
        for (existing, other) in [(false, 0), (false, 1), (true, 2)] {
            if existing {
                std::fs::write(&x, "old\n").unwrap();
            }
            let mut outputs = Outputs::new();
            outputs.add(&x, "estimates", &[]).unwrap();
            let e = outputs.add(&spellings[other], "associations", &[]);
            let message = e.expect_err("refused").to_string();
            assert!(
                message.contains("estimates") && message.contains("associations"),
                "{message}"
            );
        }
        #[cfg(unix)]
        {
            let link = dir.join("link.csv");
            std::os::unix::fs::symlink(&x, &link).unwrap();
            let hard = dir.join("hard.csv");
            std::fs::hard_link(&x, &hard).unwrap();
            for other in [link, hard] {
                let mut outputs = Outputs::new();
                outputs.add(&x, "estimates", &[]).unwrap();
                assert!(outputs.add(&other, "plot", &[]).is_err(), "{other:?}");
            }
        }
        assert!(leftovers(dir).is_empty());
        assert_eq!(std::fs::read_to_string(&x).unwrap(), "old\n");
    }

    #[test]
    fn outputs_appear_together_or_not_at_all() {
        let folder = tempfile::tempdir().unwrap();
        let (a, b) = (folder.path().join("a.csv"), folder.path().join("b.svg"));
        std::fs::write(&a, "old a\n").unwrap();
        let mut outputs = Outputs::new();
        let i = outputs.add(&a, "estimates", &[]).unwrap();
        let j = outputs.add(&b, "plot", &[]).unwrap();
        writeln!(outputs.get(i), "new a").unwrap();
        outputs.get(i).flush().unwrap();
        let written = outputs.get(i).written().unwrap().to_path_buf();
        assert_eq!(std::fs::read_to_string(written).unwrap(), "new a\n");
        writeln!(outputs.get(j), "<svg/>").unwrap();
        // A failed run drops the set: nothing changed, nothing left.
        drop(outputs);
        assert_eq!(std::fs::read_to_string(&a).unwrap(), "old a\n");
        assert!(!b.exists());
        assert!(leftovers(folder.path()).is_empty());
        let mut outputs = Outputs::new();
        let i = outputs.add(&a, "estimates", &[]).unwrap();
        let j = outputs.add(&b, "plot", &[]).unwrap();
        writeln!(outputs.get(i), "new a").unwrap();
        writeln!(outputs.get(j), "<svg/>").unwrap();
        outputs.commit().unwrap();
        assert_eq!(std::fs::read_to_string(&a).unwrap(), "new a\n");
        assert_eq!(std::fs::read_to_string(&b).unwrap(), "<svg/>\n");
        assert!(leftovers(folder.path()).is_empty());
    }
}
