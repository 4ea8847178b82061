//! The exclusive lock a coordinator holds on its run directory for as long as it works on it,
//! so that a second coordinator started on the same directory (a `--resume` of a run that is
//! still going, or the same `--out`) is refused instead of interleaving its writes.
//!
//! It is an advisory `flock` on the directory itself (no lock file is written), taken with
//! [`File::try_lock`]; the kernel releases it when the process ends, however it ends, so a
//! crashed coordinator never leaves a stale lock behind.

use std::fs::{File, TryLockError};
use std::io;
use std::path::{Path, PathBuf};
use std::sync::Arc;

/// Why the lock could not be taken.
#[derive(Debug, thiserror::Error)]
pub enum LockError {
    /// Another process holds it.
    #[error(
        "{0}: another coordinator is working on this run directory (it holds its lock); wait for it to end or choose another directory"
    )]
    Held(PathBuf),
    /// The directory could not be opened or locked.
    #[error("{path}: cannot lock the run directory: {source}")]
    Io {
        /// The directory.
        path: PathBuf,
        /// The error.
        source: io::Error,
    },
}

/// The held lock of a run directory; released when the last clone drops.
#[derive(Debug, Clone)]
pub struct RunLock {
    _dir: Arc<File>,
}

impl RunLock {
    /// Lock `dir` (an existing directory) or fail at once if another process holds it.
    pub fn acquire(dir: &Path) -> Result<Self, LockError> {
        let io = |source| LockError::Io {
            path: dir.to_path_buf(),
            source,
        };
        let file = File::open(dir).map_err(io)?;
        match file.try_lock() {
            Ok(()) => Ok(RunLock {
                _dir: Arc::new(file),
            }),
            Err(TryLockError::WouldBlock) => Err(LockError::Held(dir.to_path_buf())),
            Err(TryLockError::Error(e)) => Err(io(e)),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn one_holder_at_a_time() {
        let tmp = tempfile::tempdir().unwrap();
        let lock = RunLock::acquire(tmp.path()).unwrap();
        // A second open of the directory is a second holder, as another process would be.
        let err = RunLock::acquire(tmp.path()).unwrap_err();
        assert!(matches!(err, LockError::Held(_)), "{err}");
        assert!(err.to_string().contains("another coordinator"), "{err}");
        let clone = lock.clone();
        drop(lock);
        assert!(
            RunLock::acquire(tmp.path()).is_err(),
            "a clone still holds it"
        );
        drop(clone);
        RunLock::acquire(tmp.path()).unwrap();
        let missing = RunLock::acquire(&tmp.path().join("nope")).unwrap_err();
        assert!(matches!(missing, LockError::Io { .. }), "{missing}");
    }
}
