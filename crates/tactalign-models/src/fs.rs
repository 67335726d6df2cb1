//! The models' file helpers, returning [`ModelError`]: atomic writes and JSON files
//! through [`tactalign_data::files`] (what is on disk is either the old file or the
//! whole new one), bounded reads of regular files, directories.

use std::path::Path;

use serde::Serialize;
use serde::de::DeserializeOwned;

use crate::error::{ModelError, Result};

/// Writes `bytes` to `path` atomically ([`tactalign_data::files::write_atomic`]).
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<()> {
    Ok(tactalign_data::files::write_atomic(path, bytes)?)
}

/// Writes `value` as pretty JSON to `path`, atomically ([`tactalign_data::files::write_json`]).
pub fn write_json(path: &Path, value: &impl Serialize) -> Result<()> {
    Ok(tactalign_data::files::write_json(path, value)?)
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
