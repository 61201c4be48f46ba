//! `summary.json`: the run's summary, the step every file ends at, and what
//! stopped the writing if anything did; staged beside it and renamed into
//! place, so that it is always whole.

use super::WriteError;
use crate::report::Summary;
use serde::Serialize;
use std::path::{Path, PathBuf};

/// The file the next summary is staged in.
pub(crate) const STAGED: &str = ".summary.json.tmp";

/// What `summary.json` holds.
#[derive(Serialize)]
struct SummaryFile<'a> {
    #[serde(flatten)]
    summary: &'a Summary,
    /// The last step logged: every file of the run ends at it (none before
    /// step 0 is logged).
    last_step: Option<u64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    write_error: Option<&'a str>,
}

/// The text of `summary.json` for `summary` (and the write `error`).
pub(crate) fn text(
    dir: &Path,
    summary: &Summary,
    error: Option<&str>,
) -> Result<String, WriteError> {
    let file = SummaryFile {
        summary,
        last_step: summary.steps_logged.checked_sub(1),
        write_error: error,
    };
    serde_json::to_string_pretty(&file)
        .map(|t| t + "\n")
        .map_err(|e| WriteError {
            path: dir.join("summary.json"),
            source: std::io::Error::other(e),
        })
}

/// Writes `summary.json`'s next `text` into the staging file.
pub(crate) fn stage(dir: &Path, text: &str) -> Result<PathBuf, WriteError> {
    let tmp = dir.join(STAGED);
    std::fs::write(&tmp, text).map_err(|source| WriteError {
        path: tmp.clone(),
        source,
    })?;
    Ok(tmp)
}

/// Renames the staged summary into place.
pub(crate) fn publish(dir: &Path, tmp: &Path) -> Result<(), WriteError> {
    let path = dir.join("summary.json");
    std::fs::rename(tmp, &path).map_err(|source| WriteError { path, source })
}

/// Writes `summary.json` as `text` (staged, then renamed into place).
pub(crate) fn write(dir: &Path, text: &str) -> Result<(), WriteError> {
    publish(dir, &stage(dir, text)?)
}
