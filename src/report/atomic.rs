//! Write-then-rename helpers: a file appears under its final name only when complete.

use std::ffi::OsString;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};

use super::ReportError;

/// Distinguishes temporary files of concurrent writers within one process.
static COUNTER: AtomicU64 = AtomicU64::new(0);

/// A unique hidden sibling of `path` that keeps its extension
/// (`dir/.name.<pid>-<n>.tmp.ext`), since the PNG encoder picks its format from it.
pub(crate) fn temp_sibling(path: &Path) -> PathBuf {
    let n = COUNTER.fetch_add(1, Ordering::Relaxed);
    let stem = path.file_stem().unwrap_or_default().to_string_lossy();
    let mut name = OsString::from(format!(".{stem}.{}-{n}.tmp", std::process::id()));
    if let Some(ext) = path.extension() {
        name.push(".");
        name.push(ext);
    }
    path.with_file_name(name)
}

/// Creates the parent folder of `path` if it is missing.
pub(crate) fn ensure_parent(path: &Path) -> Result<(), ReportError> {
    match path.parent() {
        Some(dir) if !dir.as_os_str().is_empty() => std::fs::create_dir_all(dir).map_err(|source| ReportError::Io {
            action: "creating folder",
            path: dir.to_path_buf(),
            source,
        }),
        _ => Ok(()),
    }
}

/// Runs `write` on a temporary sibling of `path`, then renames it to `path`. On any
/// error the temporary file is removed and `path` is left as it was.
pub(crate) fn write_atomically<F>(path: &Path, write: F) -> Result<(), ReportError>
where
    F: FnOnce(&Path) -> Result<(), ReportError>,
{
    ensure_parent(path)?;
    let tmp = temp_sibling(path);
    let result = write(&tmp).and_then(|()| {
        std::fs::rename(&tmp, path).map_err(|source| ReportError::Io {
            action: "renaming into",
            path: path.to_path_buf(),
            source,
        })
    });
    if result.is_err() {
        // Best effort: the file may never have been created.
        let _ = std::fs::remove_file(&tmp);
    }
    result
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn temp_sibling_keeps_folder_and_extension() {
        let a = temp_sibling(Path::new("/x/y/fig9.png"));
        let b = temp_sibling(Path::new("/x/y/fig9.png"));
        assert_ne!(a, b);
        assert_eq!(a.parent(), Some(Path::new("/x/y")));
        assert_eq!(a.extension().and_then(|e| e.to_str()), Some("png"));
    }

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
}
