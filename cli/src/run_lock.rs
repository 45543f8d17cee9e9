//! The run folder's lock: one process writes into a run folder at a time.
//!
//! `RUN/.lock` is locked exclusively (std's `File::try_lock`, `flock` on
//! Linux) for as long as a command writes into the folder: `maple train`,
//! `--resume`, `maple reuse`, each experiment cell. The kernel releases the
//! lock when the process ends, however it ends (`kill -9` included), so a
//! stale file never blocks a later run. The holder writes its pid into the
//! file, so a refused process can say who holds it; when the holder ends
//! normally it empties the file, so a finished run's folder does not depend
//! on which process ran it last.
//!
//! The file is never deleted: deleting a lock file lets a process that
//! opened it before the delete and one that creates it afresh both "hold" it.

use anyhow::Context;
use std::fs::{File, TryLockError};
use std::io::{Read, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};

/// The lock file's name inside a run folder.
pub(crate) const LOCK_FILE: &str = ".lock";

/// An exclusive lock on a run folder, released on drop (or by the kernel if
/// the process dies).
#[derive(Debug)]
pub(crate) struct RunLock {
    file: File,
    path: PathBuf,
}

impl RunLock {
    /// Lock the existing folder `dir`, or say which process holds it.
    pub fn acquire(dir: &Path) -> anyhow::Result<Self> {
        let path = dir.join(LOCK_FILE);
        let mut file = File::options()
            .read(true)
            .write(true)
            .create(true)
            .truncate(false)
            .open(&path)
            .with_context(|| format!("cannot open the lock file {}", path.display()))?;
        match file.try_lock() {
            Ok(()) => {}
            Err(TryLockError::WouldBlock) => {
                let mut text = String::new();
                let _ = file.read_to_string(&mut text);
                let holder = match text.trim().parse::<u32>() {
                    Ok(pid) => format!("process {pid}"),
                    // The holder locks first and writes its pid just after.
                    Err(_) => "another process (its pid is not written yet)".to_string(),
                };
                anyhow::bail!(
                    "run folder {} is in use by {holder} (lock file {}); wait until it ends, \
                     or use another folder",
                    dir.display(),
                    path.display()
                );
            }
            Err(TryLockError::Error(e)) => {
                return Err(e).with_context(|| format!("cannot lock {}", path.display()));
            }
        }
        file.set_len(0)
            .and_then(|()| file.seek(SeekFrom::Start(0)).map(drop))
            .and_then(|()| writeln!(file, "{}", std::process::id()))
            .and_then(|()| file.flush())
            .with_context(|| format!("cannot write the lock file {}", path.display()))?;
        Ok(Self { file, path })
    }
}

impl Drop for RunLock {
    fn drop(&mut self) {
        // Empty the file, then unlock (closing the file would unlock too).
        if self.file.set_len(0).is_err() {
            eprintln!(
                "warning: cannot empty the lock file {}",
                self.path.display()
            );
        }
        let _ = self.file.unlock();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn issue_10_a_second_lock_is_refused_with_the_holders_pid_and_freed_on_drop() {
        let dir = tempfile::tempdir().unwrap();
        let first = RunLock::acquire(dir.path()).unwrap();
        let pid = std::process::id().to_string();
        let text = std::fs::read_to_string(dir.path().join(LOCK_FILE)).unwrap();
        assert_eq!(text.trim(), pid);
        // A second open file description conflicts, as another process would.
        let e = RunLock::acquire(dir.path()).unwrap_err().to_string();
        assert!(e.contains(&format!("in use by process {pid}")), "{e}");
        drop(first);
        assert_eq!(
            std::fs::read_to_string(dir.path().join(LOCK_FILE)).unwrap(),
            ""
        );
        let _again = RunLock::acquire(dir.path()).expect("free after drop");
    }
}
