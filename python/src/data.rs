//! `vislink.data_path`: the bundled examples (the repository's `scenarios/replay-example` and
//! `scenarios/calibrated-example`), embedded in the extension so that the book's snippets run
//! from any directory, wherever the package is installed.

use crate::fail;
use pyo3::prelude::*;
use std::path::PathBuf;

/// The bundled examples: (directory, file, contents).
const BUNDLED: &[(&str, &str, &str)] = &[
    (
        "replay-example",
        "setup.toml",
        include_str!("../../scenarios/replay-example/setup.toml"),
    ),
    (
        "replay-example",
        "log.csv",
        include_str!("../../scenarios/replay-example/log.csv"),
    ),
    (
        "replay-example",
        "noisy-setup.toml",
        include_str!("../../scenarios/replay-example/noisy-setup.toml"),
    ),
    (
        "replay-example",
        "noisy-log.csv",
        include_str!("../../scenarios/replay-example/noisy-log.csv"),
    ),
    (
        "calibrated-example",
        "setup.toml",
        include_str!("../../scenarios/calibrated-example/setup.toml"),
    ),
    (
        "calibrated-example",
        "log.csv",
        include_str!("../../scenarios/calibrated-example/log.csv"),
    ),
    (
        "calibrated-example",
        "camera.yaml",
        include_str!("../../scenarios/calibrated-example/camera.yaml"),
    ),
];

/// The directory of the bundled example `example` (`"replay-example"`: the Super-Scout
/// log, its setup and the noisy pair for the filter; `"calibrated-example"`: a free camera
/// logged in raw pixels with its `camera.yaml`). The files are written on the first call
/// into the user's cache folder (`$XDG_CACHE_HOME` or `~/.cache`, else the temporary
/// folder), under `vislink-<version>/`, and rewritten if changed.
#[pyfunction]
#[pyo3(signature = (example="replay-example"))]
pub(crate) fn data_path(example: &str) -> PyResult<PathBuf> {
    if !BUNDLED.iter().any(|(d, _, _)| *d == example) {
        return Err(fail(format!(
            "`example` is \"replay-example\" or \"calibrated-example\", not {example:?}"
        )));
    }
    let cache = std::env::var_os("XDG_CACHE_HOME")
        .map(PathBuf::from)
        .or_else(|| std::env::var_os("HOME").map(|h| PathBuf::from(h).join(".cache")))
        .unwrap_or_else(std::env::temp_dir);
    let dir = cache
        .join(format!("vislink-{}", env!("CARGO_PKG_VERSION")))
        .join(example);
    let failed = |e: std::io::Error| fail(format!("{}: {e}", dir.display()));
    std::fs::create_dir_all(&dir).map_err(failed)?;
    for (_, file, text) in BUNDLED.iter().filter(|(d, _, _)| *d == example) {
        let path = dir.join(file);
        if std::fs::read_to_string(&path).ok().as_deref() != Some(*text) {
            std::fs::write(&path, text).map_err(failed)?;
        }
    }
    Ok(dir)
}
