//! The models' file helpers, returning [`ModelError`]: atomic writes and JSON files
//! through [`tactalign_data::files`] (what is on disk is either the old file or the
//! whole new one), bounded reads of regular files, directories.

use std::path::{Component, Path, PathBuf};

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

/// `path` (relative to the current directory, or absolute) as seen from the
/// directory `from`, through `..` where it lies outside: what a run records, so that
/// a run directory moved or shared together with what it names still finds it.
/// Lexical: `.` is dropped and `..` folded, links are not followed.
pub fn relative_to(path: &Path, from: &Path) -> PathBuf {
    let (Ok(path), Ok(from)) = (std::path::absolute(path), std::path::absolute(from)) else {
        return path.to_path_buf();
    };
    let (path, from) = (lexical(&path), lexical(&from));
    let common = path.components().zip(from.components()).take_while(|(a, b)| a == b).count();
    let mut out: PathBuf = from.components().skip(common).map(|_| Component::ParentDir).collect();
    out.extend(path.components().skip(common));
    if out.as_os_str().is_empty() { PathBuf::from(".") } else { out }
}

/// Where a path that a run recorded with [`relative_to`] lies now, seen from the
/// current directory: `run` joined with it, or the path itself where an earlier
/// build recorded it as given and it exists there.
pub fn resolve_recorded(recorded: &Path, run: &Path) -> PathBuf {
    let moved = run.join(recorded);
    if moved.exists() || !recorded.exists() { moved } else { recorded.to_path_buf() }
}

/// `path` with `.` dropped and `..` folded into its parent.
fn lexical(path: &Path) -> PathBuf {
    let mut out = PathBuf::new();
    for part in path.components() {
        match part {
            Component::CurDir => {}
            Component::ParentDir => {
                out.pop();
            }
            other => out.push(other),
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn paths_are_recorded_as_seen_from_the_run() {
        let run = Path::new("/data/runs/bench/policy_pivoting_full");
        assert_eq!(relative_to(Path::new("/data/runs/bench/encoder_robot"), run), Path::new("../encoder_robot"));
        assert_eq!(relative_to(Path::new("/data/runs/bench/policy_pivoting_full/x"), run), Path::new("x"));
        assert_eq!(relative_to(Path::new("/elsewhere/./enc/../enc2"), run), Path::new("../../../../elsewhere/enc2"));
        assert_eq!(relative_to(run, run), Path::new("."));
        // Relative paths are taken from the current directory, on both sides.
        assert_eq!(relative_to(Path::new("runs/enc"), Path::new("runs/policy")), Path::new("../enc"));
    }
}
