//! Atomic file writes and JSON files: what is on disk is either the old file or the
//! whole new one, never half of either.

use std::io::Write;
use std::path::Path;

use serde::Serialize;
use serde::de::DeserializeOwned;

use crate::error::{ModelError, Result};

/// Writes `bytes` to `path` through a hidden sibling that is synced and renamed
/// over it.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<()> {
    tactalign_data::lock::remove_leftovers(path)?;
    let name = path.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
    let tmp = path.with_file_name(format!(".{name}.tmp-{}", std::process::id()));
    let mut file = std::fs::File::create(&tmp).map_err(ModelError::io("creating file", &tmp))?;
    file.write_all(bytes).map_err(ModelError::io("writing", &tmp))?;
    file.sync_all().map_err(ModelError::io("syncing", &tmp))?;
    drop(file);
    std::fs::rename(&tmp, path).map_err(ModelError::io("renaming", path))
}

/// Writes `value` as pretty JSON to `path`, atomically.
pub fn write_json(path: &Path, value: &impl Serialize) -> Result<()> {
    let mut text =
        serde_json::to_string_pretty(value).map_err(|source| ModelError::Json { source, path: path.into() })?;
    text.push('\n');
    write_atomic(path, text.as_bytes())
}

/// The largest JSON file read (configs, statistics, reports), bytes.
pub const MAX_JSON_BYTES: u64 = 64 << 20;

/// The largest tensor file read (weights, latents, pairs), bytes.
pub const MAX_TENSOR_FILE_BYTES: u64 = 16 << 30;

/// Reads a regular file of at most `max_bytes` bytes (after following links), so
/// that a FIFO, a device or an oversized file is refused instead of read without end.
pub fn read_file(path: &Path, max_bytes: u64) -> Result<Vec<u8>> {
    Ok(tactalign_data::files::read_regular(path, max_bytes)?)
}

/// Reads a JSON file into `T`.
pub fn read_json<T: DeserializeOwned>(path: &Path) -> Result<T> {
    let bytes = read_file(path, MAX_JSON_BYTES)?;
    serde_json::from_slice(&bytes).map_err(|source| ModelError::Json { source, path: path.into() })
}

/// Creates `dir` and its parents.
pub fn create_dir(dir: &Path) -> Result<()> {
    std::fs::create_dir_all(dir).map_err(ModelError::io("creating directory", dir))
}
