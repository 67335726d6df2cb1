//! Opening and reading input files safely: regular files only (after following
//! links), so that a FIFO blocks nothing and a device is not read without end, and
//! whole-file reads bounded in size.

use std::fs::File;
use std::path::Path;

use crate::error::{DataError, Location, Result, io_err};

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
