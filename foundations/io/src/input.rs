//! Text inputs read whole, within a bound.

use crate::FileError;
use std::io::Read;
use std::path::Path;

/// Reads the text file at `path` (named `what` in messages: `setup file`, `scenario file`),
/// refusing it if it holds more than `limit` bytes: at most `limit + 1` bytes are ever
/// buffered, whatever the file's size (a pipe or a device included).
///
/// # Errors
/// [`FileError::Read`] if it cannot be opened or read, [`FileError::TooLarge`] above `limit`,
/// [`FileError::NotText`] if it is not UTF-8.
pub fn read_text(path: &Path, what: &'static str, limit: u64) -> Result<String, FileError> {
    let name = || path.display().to_string();
    let read_error = |source| FileError::Read {
        path: name(),
        what,
        source,
    };
    let file = std::fs::File::open(path).map_err(read_error)?;
    if file.metadata().is_ok_and(|m| m.is_dir()) {
        return Err(read_error(std::io::Error::other("it is a directory")));
    }
    let mut bytes = Vec::new();
    file.take(limit.saturating_add(1))
        .read_to_end(&mut bytes)
        .map_err(read_error)?;
    if bytes.len() as u64 > limit {
        return Err(FileError::TooLarge {
            path: name(),
            what,
            limit,
        });
    }
    String::from_utf8(bytes).map_err(|e| FileError::NotText {
        path: name(),
        what,
        offset: e.utf8_error().valid_up_to(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_file_over_the_bound_is_refused() {
        let folder = tempfile::tempdir().unwrap();
        let path = folder.path().join("big.toml");
        std::fs::write(&path, "x".repeat(101)).unwrap();
        assert!(matches!(
            read_text(&path, "scenario file", 100),
            Err(FileError::TooLarge { limit: 100, .. })
        ));
        assert_eq!(read_text(&path, "scenario file", 101).unwrap().len(), 101);
        std::fs::write(&path, b"ok\xff").unwrap();
        assert!(matches!(
            read_text(&path, "scenario file", 100),
            Err(FileError::NotText { offset: 2, .. })
        ));
        let err = read_text(folder.path(), "scenario file", 100).unwrap_err();
        assert!(err.to_string().contains("directory"), "{err}");
    }
}
