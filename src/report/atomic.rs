//! Write-then-rename for report files, through the shared [`crate::safe_output`]:
//! a file appears under its final name only when complete, and only over a
//! regular file.

use std::path::Path;

use super::ReportError;
use crate::safe_output::PendingFile;

/// Runs `write` on a temporary sibling of `path` (same extension), then renames it
/// to `path`. On any error the temporary file is removed and `path` is left as it was.
/// A temporary file left by a killed earlier run is removed and reported on stderr.
pub(crate) fn write_atomically<F>(path: &Path, write: F) -> Result<(), ReportError>
where
    F: FnOnce(&Path) -> Result<(), ReportError>,
{
    let pending = PendingFile::create(path)?;
    for stale in pending.stale_removed() {
        eprintln!("note: removed `{}`, left by an interrupted run", stale.display());
    }
    write(pending.path())?;
    pending.commit()?;
    Ok(())
}

/// Writes `text` to `path` through [`write_atomically`].
pub(crate) fn write_text(path: &Path, text: &str) -> Result<(), ReportError> {
    write_atomically(path, |tmp| {
        std::fs::write(tmp, text).map_err(|source| crate::safe_output::IoError::new("writing", tmp, source).into())
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn failed_write_leaves_nothing() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("out.txt");
        let res = write_atomically(&path, |tmp| {
            std::fs::write(tmp, "partial").unwrap();
            Err(ReportError::InvalidInput("boom".into()))
        });
        assert!(res.is_err());
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 0);
    }

    #[cfg(unix)]
    #[test]
    fn a_symlink_at_the_path_is_not_replaced() {
        let dir = tempfile::tempdir().unwrap();
        let target = dir.path().join("real.md");
        std::fs::write(&target, "keep").unwrap();
        let link = dir.path().join("report.md");
        std::os::unix::fs::symlink(&target, &link).unwrap();
        let res = write_atomically(&link, |tmp| {
            std::fs::write(tmp, "new").map_err(|source| crate::safe_output::IoError::new("writing", tmp, source).into())
        });
        assert!(res.unwrap_err().to_string().contains("symbolic link"));
        assert!(std::fs::symlink_metadata(&link).unwrap().file_type().is_symlink());
        assert_eq!(std::fs::read_to_string(&target).unwrap(), "keep");
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 2);
    }
}
