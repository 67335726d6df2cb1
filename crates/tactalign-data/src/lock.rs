//! One writer per output: [`OutputLock`] holds an exclusive advisory lock on a hidden
//! sibling of an output (`.NAME.lock` beside `NAME`) while a process writes it, so a
//! second `tactalign` writing the same output is refused with the holder's pid. The
//! operating system releases the lock when the holder exits, killed or not, so a
//! stale lock file never blocks; the file itself stays (removing it could let two
//! writers hold locks on two files of one name). [`remove_leftovers`] clears what
//! a killed write left beside its output.

use std::fs::{File, OpenOptions, TryLockError};
use std::io::{Read, Seek, Write};
use std::path::{Path, PathBuf};

use crate::error::{DataError, Location, Result, io_err};

/// An exclusive lock on writing one output, held until dropped.
#[derive(Debug)]
pub struct OutputLock {
    _file: File,
    path: PathBuf,
}

impl OutputLock {
    /// Locks writing `output` (a file or directory, which need not exist yet),
    /// or says which process holds it.
    pub fn acquire(output: &Path) -> Result<Self> {
        Self::acquire_as(output, "lock")
    }

    /// [`Self::acquire`] under another lock name (`.NAME.KIND`), for a process that
    /// writes inside an output whose own writers lock it too (the pipeline's run
    /// directory holds the benchmark `synth` writes).
    pub fn acquire_as(output: &Path, kind: &str) -> Result<Self> {
        let name = output.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_else(|| "output".into());
        let parent = output.parent().filter(|p| !p.as_os_str().is_empty()).unwrap_or(Path::new("."));
        std::fs::create_dir_all(parent).map_err(io_err("creating directory", parent))?;
        let path = parent.join(format!(".{name}.{kind}"));
        let mut file = OpenOptions::new()
            .read(true)
            .write(true)
            .create(true)
            .truncate(false)
            .open(&path)
            .map_err(io_err("opening the lock file", &path))?;
        match file.try_lock() {
            Ok(()) => {}
            Err(TryLockError::WouldBlock) => {
                let mut holder = String::new();
                let _ = file.read_to_string(&mut holder);
                let holder = holder.trim();
                let pid = if holder.is_empty() { "unknown".to_string() } else { holder.chars().take(20).collect() };
                return Err(DataError::Invalid {
                    field: "output".into(),
                    reason: format!(
                        "another tactalign process (pid {pid}) is writing {}; wait for it to end or choose another output",
                        output.display()
                    ),
                    at: Location::default(),
                    path,
                });
            }
            Err(TryLockError::Error(e)) => return Err(io_err("locking", &path)(e)),
        }
        file.set_len(0).map_err(io_err("writing", &path))?;
        file.rewind().map_err(io_err("writing", &path))?;
        writeln!(file, "{}", std::process::id()).map_err(io_err("writing", &path))?;
        Ok(Self { _file: file, path })
    }

    /// The lock file.
    pub fn path(&self) -> &Path {
        &self.path
    }
}

/// Removes what writes to `output` killed part-way left beside it: the hidden
/// staging copies `.NAME.tmp-PID` and set-aside copies `.NAME.old-PID` of a process
/// that no longer runs (`/proc/PID` is gone); a set-aside copy whose output is
/// missing (killed between the two renames) is restored instead. Those of a live
/// process, and any on a system without `/proc`, are left alone. Returns what was
/// removed.
pub fn remove_leftovers(output: &Path) -> Result<Vec<PathBuf>> {
    let name = output.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
    let parent = output.parent().filter(|p| !p.as_os_str().is_empty()).unwrap_or(Path::new("."));
    let (Ok(entries), true) = (std::fs::read_dir(parent), Path::new("/proc/self").exists()) else {
        return Ok(Vec::new());
    };
    let mut removed = Vec::new();
    for entry in entries.flatten() {
        let file = entry.file_name().to_string_lossy().into_owned();
        let pid = [".tmp-", ".old-"].iter().find_map(|kind| file.strip_prefix(&format!(".{name}{kind}")));
        let Some(pid) = pid.filter(|p| !p.is_empty() && p.bytes().all(|b| b.is_ascii_digit())) else {
            continue;
        };
        if pid == std::process::id().to_string() || Path::new("/proc").join(pid).exists() {
            continue;
        }
        let path = entry.path();
        // Killed between setting the old copy aside and moving the new one in: the
        // old one, whole, goes back.
        if file.contains(".old-") && !output.exists() {
            std::fs::rename(&path, output).map_err(io_err("restoring what a killed write set aside", output))?;
            continue;
        }
        let gone = if path.is_dir() { std::fs::remove_dir_all(&path) } else { std::fs::remove_file(&path) };
        gone.map_err(io_err("removing what a killed write left", &path))?;
        removed.push(path);
    }
    Ok(removed)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_second_writer_is_refused_until_the_first_lets_go() {
        let dir = tempfile::tempdir().unwrap();
        let out = dir.path().join("bench");
        let first = OutputLock::acquire(&out).unwrap();
        assert_eq!(first.path(), dir.path().join(".bench.lock"));
        let err = OutputLock::acquire(&out).unwrap_err().to_string();
        let pid = std::process::id().to_string();
        assert!(err.contains(&format!("(pid {pid}) is writing")) && err.contains(".bench.lock"), "{err}");
        // Another kind of lock on the same output is independent.
        let pipeline = OutputLock::acquire_as(&out, "pipeline").unwrap();
        drop(first);
        let again = OutputLock::acquire(&out).unwrap();
        drop((again, pipeline));
    }

    #[test]
    fn leftovers_of_dead_writers_are_removed_and_live_ones_kept() {
        let dir = tempfile::tempdir().unwrap();
        let out = dir.path().join("ds");
        // No process has pid 4,000,000,000 (above any pid_max); this one runs.
        let dead = [".ds.tmp-4000000000", ".ds.old-4000000000"];
        let live = format!(".ds.tmp-{}", std::process::id());
        for name in dead.iter().copied().chain([live.as_str(), ".ds.tmp-x", ".other.tmp-4000000000"]) {
            std::fs::create_dir(dir.path().join(name)).unwrap();
        }
        // The output is missing: the set-aside copy is the old output, whole.
        std::fs::write(dir.path().join(dead[1]).join("kept"), "old").unwrap();
        let removed = remove_leftovers(&out).unwrap();
        assert_eq!(removed, vec![dir.path().join(dead[0])]);
        assert_eq!(std::fs::read_to_string(out.join("kept")).unwrap(), "old");
        for name in dead {
            assert!(!dir.path().join(name).exists());
        }
        for name in [live.as_str(), ".ds.tmp-x", ".other.tmp-4000000000"] {
            assert!(dir.path().join(name).exists(), "{name}");
        }
    }
}
