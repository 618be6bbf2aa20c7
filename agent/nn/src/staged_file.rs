//! A file written under a temporary name and put in place by a rename, so
//! that a failed write (a full disk, a read-only folder, a crash) never
//! leaves a half-written file under the final name: the previous file, if
//! any, stays as it was, and the temporary file is removed.

use std::ffi::OsString;
use std::io::Write;
use std::path::{Path, PathBuf};

use crate::error::{AgentError, Result};

/// A file written to `<path>.tmp`, waiting for [`StagedFile::commit`] to
/// rename it to `<path>`. Dropped without a commit, its temporary file is
/// removed.
#[derive(Debug)]
pub struct StagedFile {
    tmp: PathBuf,
    path: PathBuf,
    committed: bool,
}

/// The temporary name of `path`: `<path>.tmp`.
pub fn staging_path(path: &Path) -> PathBuf {
    let mut name = OsString::from(path.as_os_str());
    name.push(".tmp");
    PathBuf::from(name)
}

fn write_error(path: &Path, tmp: &Path, e: impl std::fmt::Display) -> AgentError {
    AgentError::file(
        path,
        format!(
            "cannot write {} ({e}); {} is left as it was",
            tmp.display(),
            path.display()
        ),
    )
}

impl StagedFile {
    /// Writes `bytes` to `<path>.tmp` and syncs it to the disk, so that a
    /// full disk is an error here and not after the rename.
    pub fn bytes(path: &Path, bytes: &[u8]) -> Result<Self> {
        let staged = Self {
            tmp: staging_path(path),
            path: path.to_path_buf(),
            committed: false,
        };
        let tmp = &staged.tmp;
        let mut f = std::fs::File::create(tmp).map_err(|e| write_error(path, tmp, e))?;
        f.write_all(bytes)
            .and_then(|()| f.sync_all())
            .map_err(|e| write_error(path, tmp, e))?;
        Ok(staged)
    }

    /// Renames the temporary file to the final path.
    pub fn commit(mut self) -> Result<()> {
        std::fs::rename(&self.tmp, &self.path).map_err(|e| {
            AgentError::file(
                &self.path,
                format!("cannot rename from {}: {e}", self.tmp.display()),
            )
        })?;
        self.committed = true;
        Ok(())
    }
}

impl Drop for StagedFile {
    fn drop(&mut self) {
        if !self.committed {
            let _ = std::fs::remove_file(&self.tmp);
        }
    }
}

/// `bytes` written to `path` through its temporary file (see the module docs).
pub fn write_bytes(path: &Path, bytes: &[u8]) -> Result<()> {
    StagedFile::bytes(path, bytes)?.commit()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tmp_dir(name: &str) -> PathBuf {
        let dir = std::env::temp_dir().join(format!("aifnav-staged-{name}-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        dir
    }

    #[test]
    fn a_committed_file_replaces_the_old_one_and_leaves_no_temporary() {
        let dir = tmp_dir("commit");
        let path = dir.join("a.json");
        write_bytes(&path, b"old").unwrap();
        write_bytes(&path, b"new").unwrap();
        assert_eq!(std::fs::read(&path).unwrap(), b"new");
        assert!(!staging_path(&path).exists());
        // Dropped uncommitted: the old file stays, the temporary goes.
        drop(StagedFile::bytes(&path, b"never").unwrap());
        assert_eq!(std::fs::read(&path).unwrap(), b"new");
        assert!(!staging_path(&path).exists());
        std::fs::remove_dir_all(&dir).unwrap();
    }

    /// A full disk, as Linux's `/dev/full` gives it (every write fails with
    /// ENOSPC): the temporary name is made a link to it.
    #[cfg(target_os = "linux")]
    #[test]
    fn a_full_disk_is_an_error_naming_the_cause_and_keeps_the_old_file() {
        let dir = tmp_dir("full");
        let path = dir.join("a.json");
        write_bytes(&path, b"old").unwrap();
        std::os::unix::fs::symlink("/dev/full", staging_path(&path)).unwrap();
        let err = write_bytes(&path, b"new").unwrap_err().to_string();
        assert!(err.contains("No space left on device"), "{err}");
        assert!(err.contains("is left as it was"), "{err}");
        assert_eq!(std::fs::read(&path).unwrap(), b"old");
        assert!(!staging_path(&path).exists());
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
