//! Files in and out. Reading: regular files only (after following links), so that a
//! FIFO blocks nothing and a device is not read without end, and whole-file reads
//! bounded in size. Writing: atomic, so what is on disk is either the old file or the
//! whole new one, never half of either.

use std::fs::File;
use std::io::Write;
use std::path::Path;

use crate::error::{DataError, Location, Result, io_err};

/// Writes `bytes` to `path` through a hidden sibling (`.NAME.tmp-PID`, which
/// [`crate::lock::remove_leftovers`] clears after a crash) that is synced and renamed
/// over it. `path`'s directory must exist; a link at `path` is replaced, not followed.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<()> {
    crate::lock::remove_leftovers(path)?;
    let name = path.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
    let tmp = path.with_file_name(format!(".{name}.tmp-{}", std::process::id()));
    let written = (|| {
        let mut file = File::create(&tmp).map_err(io_err("creating", &tmp))?;
        file.write_all(bytes).map_err(io_err("writing", &tmp))?;
        file.sync_all().map_err(io_err("syncing", &tmp))?;
        drop(file);
        std::fs::rename(&tmp, path).map_err(io_err("renaming", path))
    })();
    if written.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    written
}

/// Writes `value` as pretty JSON, ending in a newline, to `path`, atomically.
pub fn write_json(path: &Path, value: &impl serde::Serialize) -> Result<()> {
    let mut text =
        serde_json::to_string_pretty(value).map_err(|source| DataError::Json { source, path: path.into() })?;
    text.push('\n');
    write_atomic(path, text.as_bytes())
}

/// Opens `path` for reading if it is a regular file.
pub fn open_regular(path: &Path) -> Result<File> {
    let meta = std::fs::metadata(path).map_err(io_err("opening", path))?;
    if !meta.is_file() {
        return Err(invalid("not a regular file".into(), path));
    }
    File::open(path).map_err(io_err("opening", path))
}

/// The bytes of the regular file `path`, refused if it holds more than `max_bytes`.
pub fn read_regular(path: &Path, max_bytes: u64) -> Result<Vec<u8>> {
    let len = std::fs::metadata(path).map_err(io_err("reading", path))?.len();
    let file = open_regular(path)?;
    if len > max_bytes {
        return Err(invalid(format!("{len} bytes, more than the {max_bytes} such a file may have"), path));
    }
    let mut bytes = Vec::with_capacity(len as usize);
    std::io::Read::read_to_end(&mut std::io::Read::take(file, max_bytes + 1), &mut bytes)
        .map_err(io_err("reading", path))?;
    if bytes.len() as u64 > max_bytes {
        return Err(invalid(format!("more than the {max_bytes} bytes such a file may have"), path));
    }
    Ok(bytes)
}

fn invalid(reason: String, path: &Path) -> DataError {
    DataError::Invalid { field: "file".into(), reason, at: Location::default(), path: path.into() }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn json_is_written_pretty_with_a_newline_and_no_leftover() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("a.json");
        let value = serde_json::json!({"b": [1, 2], "a": "x"});
        write_json(&path, &value).unwrap();
        write_json(&path, &value).unwrap();
        let text = std::fs::read_to_string(&path).unwrap();
        assert_eq!(text, serde_json::to_string_pretty(&value).unwrap() + "\n");
        let names: Vec<_> = std::fs::read_dir(dir.path()).unwrap().map(|e| e.unwrap().file_name()).collect();
        assert_eq!(names, ["a.json"]);
    }

    #[test]
    fn a_failed_write_leaves_no_hidden_file() {
        let dir = tempfile::tempdir().unwrap();
        // The target is a directory: the rename fails.
        let path = dir.path().join("taken");
        std::fs::create_dir_all(path.join("inside")).unwrap();
        assert!(write_atomic(&path, b"x").is_err());
        let names: Vec<_> = std::fs::read_dir(dir.path()).unwrap().map(|e| e.unwrap().file_name()).collect();
        assert_eq!(names, ["taken"]);
    }
}
