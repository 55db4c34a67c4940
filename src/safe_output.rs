//! Outputs that cannot destroy anything: the one write-then-rename path shared by
//! the report writer (`validate`) and the `estimate` / `weigh` writers.
//!
//! - [`check_target`] refuses an output that is the same file as an input (same
//!   device and inode, or the same canonical path) and an output path that holds
//!   anything but a regular file (a symlink, a FIFO, a device, a folder).
//! - [`PendingFile`] is a temporary file next to the output, named
//!   `.<name>.linkgen-<pid>-<random>.tmp[.<ext>]` so that it is recognisable. It is
//!   renamed over the output only by [`PendingFile::commit`]; dropped, it is removed.
//! - [`install_signal_cleanup`] removes every live temporary file on SIGINT, SIGTERM
//!   or SIGHUP and exits with 128 + the signal number.
//! - A temporary file left by a killed run (SIGKILL, power loss) is found by the next
//!   run on the same output, reported and removed ([`PendingFile::create`]).
//! - An existing file is replaced only if linkgen wrote it and nobody has changed it
//!   since, or with `--overwrite` ([`allow_overwrite`]). Each committed output is
//!   stamped (length, modification time, device, inode) in the folder's
//!   `.linkgen_outputs` ledger; a file whose stamp is not there is the user's (another
//!   log, a result edited by hand) and is refused, not replaced.

use std::fs::File;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Mutex, Once};

/// The `-` that names stdin (`--input -`) or stdout (`--output -`).
pub const STDIO: &str = "-";

/// Whether `path` is the `-` that names stdin or stdout.
pub fn is_stdio(path: &Path) -> bool {
    path.as_os_str() == STDIO
}

/// Why an output was refused or could not be written.
#[derive(Debug, thiserror::Error)]
pub enum OutputError {
    #[error("refusing to write `{}`: it is the same file as the input `{}`; choose another output path", output.display(), input.display())]
    SameAsInput { output: PathBuf, input: PathBuf },
    #[error("refusing to replace `{}`: it is a {kind}, not a regular file; write to a regular file path, or use `-` for stdout", path.display())]
    NotRegular { path: PathBuf, kind: &'static str },
    #[error("refusing to replace `{}`: it exists and linkgen did not write it (or it was changed since); choose another output path, remove the file, or pass --overwrite", path.display())]
    Foreign { path: PathBuf },
    #[error(transparent)]
    Io(#[from] IoError),
}

/// A filesystem operation on one path failed: what was being done, on which path,
/// and the system's reason (`creating folder `out`: permission denied`). Every error
/// type that touches files (`OutputError`, the report's, `validate`'s, `estimate`'s)
/// carries this one type, so the message has one format.
#[derive(Debug, thiserror::Error)]
#[error("{action} `{}`: {source}", path.display())]
pub struct IoError {
    pub action: &'static str,
    pub path: PathBuf,
    #[source]
    pub source: std::io::Error,
}

impl IoError {
    pub fn new(action: &'static str, path: impl Into<PathBuf>, source: std::io::Error) -> Self {
        IoError {
            action,
            path: path.into(),
            source,
        }
    }

    /// The `map_err` form: `.map_err(IoError::on("reading", path))?`.
    pub fn on<'a>(action: &'static str, path: &'a Path) -> impl FnOnce(std::io::Error) -> IoError + 'a {
        move |source| IoError::new(action, path, source)
    }
}

fn io_err<'a>(action: &'static str, path: &'a Path) -> impl FnOnce(std::io::Error) -> OutputError + 'a {
    move |source| IoError::new(action, path, source).into()
}

/// The kind of a non-regular file, for messages.
fn kind_of(ft: std::fs::FileType) -> &'static str {
    #[cfg(unix)]
    {
        use std::os::unix::fs::FileTypeExt;
        if ft.is_fifo() {
            return "FIFO (named pipe)";
        }
        if ft.is_char_device() || ft.is_block_device() {
            return "device";
        }
        if ft.is_socket() {
            return "socket";
        }
    }
    if ft.is_symlink() {
        "symbolic link"
    } else if ft.is_dir() {
        "folder"
    } else {
        "special file"
    }
}

/// Fails unless `path` is absent or a regular file (a symlink is refused, not followed).
fn ensure_replaceable(path: &Path) -> Result<(), OutputError> {
    match std::fs::symlink_metadata(path) {
        Ok(m) if m.file_type().is_file() => Ok(()),
        Ok(m) => Err(OutputError::NotRegular {
            path: path.to_path_buf(),
            kind: kind_of(m.file_type()),
        }),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(()),
        Err(e) => Err(io_err("inspecting", path)(e)),
    }
}

/// (device, inode) of an open file or a path, where the platform has them.
#[cfg(unix)]
fn identity(m: &std::fs::Metadata) -> Option<(u64, u64)> {
    use std::os::unix::fs::MetadataExt;
    Some((m.dev(), m.ino()))
}
#[cfg(not(unix))]
fn identity(_: &std::fs::Metadata) -> Option<(u64, u64)> {
    None
}

/// The metadata of stdin's file, when stdin is redirected from one.
#[cfg(unix)]
fn stdin_metadata() -> Option<std::fs::Metadata> {
    use std::os::fd::AsFd;
    let fd = std::io::stdin().as_fd().try_clone_to_owned().ok()?;
    File::from(fd).metadata().ok()
}
#[cfg(not(unix))]
fn stdin_metadata() -> Option<std::fs::Metadata> {
    None
}

/// Whether the existing `output` is the file `input` (`-`: stdin's file).
fn same_file(output: &Path, out_meta: &std::fs::Metadata, input: &Path) -> bool {
    let in_meta = if is_stdio(input) {
        stdin_metadata()
    } else {
        std::fs::metadata(input).ok()
    };
    if let (Some(a), Some(b)) = (identity(out_meta), in_meta.as_ref().and_then(identity)) {
        return a == b;
    }
    match (std::fs::canonicalize(output), std::fs::canonicalize(input)) {
        (Ok(a), Ok(b)) => a == b,
        _ => false,
    }
}

/// Whether an existing output that linkgen did not write may be replaced (`--overwrite`).
static OVERWRITE: AtomicBool = AtomicBool::new(false);

/// Lets every later output replace an existing regular file, whoever wrote it
/// (the CLI's `--overwrite`). Off by default.
pub fn allow_overwrite(yes: bool) {
    OVERWRITE.store(yes, Ordering::Relaxed);
}

/// The ledger of committed outputs, one per folder.
pub const LEDGER: &str = ".linkgen_outputs";

/// The folder a target lives in (`.` for a bare name).
fn folder(target: &Path) -> &Path {
    match target.parent() {
        Some(d) if !d.as_os_str().is_empty() => d,
        _ => Path::new("."),
    }
}

/// A file's stamp: length, modification time (ns), device and inode. Any write, a
/// `touch` or a replacement by another program changes it.
fn stamp(m: &std::fs::Metadata) -> Option<String> {
    let t = m.modified().ok()?.duration_since(std::time::UNIX_EPOCH).ok()?.as_nanos();
    let (dev, ino) = identity(m).unwrap_or((0, 0));
    Some(format!("{}:{t}:{dev}:{ino}", m.len()))
}

/// The ledger's lines as (stamp, file name); an absent or unreadable ledger is empty.
fn ledger_entries(dir: &Path) -> Vec<(String, String)> {
    let text = std::fs::read_to_string(dir.join(LEDGER)).unwrap_or_default();
    text.lines()
        .filter_map(|l| l.split_once('\t'))
        .map(|(s, n)| (s.to_string(), n.to_string()))
        .collect()
}

/// Whether the existing regular file `target` is one linkgen committed, unchanged.
fn is_ours(target: &Path, meta: &std::fs::Metadata) -> bool {
    let (Some(name), Some(st)) = (target.file_name().and_then(|n| n.to_str()), stamp(meta)) else {
        return false;
    };
    ledger_entries(folder(target)).iter().any(|(s, n)| *s == st && n == name)
}

/// Fails if `target` is an existing regular file that linkgen did not write (unless
/// [`allow_overwrite`]).
fn ensure_not_foreign(target: &Path) -> Result<(), OutputError> {
    match std::fs::symlink_metadata(target) {
        Ok(m) if m.file_type().is_file() && !OVERWRITE.load(Ordering::Relaxed) && !is_ours(target, &m) => {
            Err(OutputError::Foreign {
                path: target.to_path_buf(),
            })
        }
        _ => Ok(()),
    }
}

/// Stamps the just-committed `target` in its folder's ledger (written by rename, so
/// a crash leaves the old ledger). A name the line format cannot hold is not stamped:
/// the file is then treated as the user's next time, which refuses, never destroys.
/// The ledger's temporary file follows the outputs' naming, so a run killed during
/// this write leaves a temporary that the next run's sweep removes.
fn record(target: &Path) -> Result<(), OutputError> {
    let dir = folder(target);
    let Some(name) = target.file_name().and_then(|n| n.to_str()).filter(|n| !n.contains(['\t', '\n', '\r'])) else {
        return Ok(());
    };
    let Some(st) = std::fs::metadata(target).ok().as_ref().and_then(stamp) else {
        return Ok(());
    };
    let mut text = String::new();
    for (s, n) in ledger_entries(dir) {
        // Keep the other files' stamps while those files still exist.
        if n != name && dir.join(&n).is_file() {
            text.push_str(&format!("{s}\t{n}\n"));
        }
    }
    text.push_str(&format!("{st}\t{name}\n"));
    let ledger = dir.join(LEDGER);
    remove_stale(&ledger);
    let mut tmp = {
        let mut files = live();
        let tmp = new_temp(&ledger, dir)?;
        files.push(tmp.path().to_path_buf());
        tmp
    };
    let path = tmp.path().to_path_buf();
    let written = std::io::Write::write_all(&mut tmp, text.as_bytes()).map_err(io_err("writing", &ledger));
    // Under the lock, so the signal handler never removes a file being renamed; a
    // failed rename drops (removes) the temporary.
    let mut files = live();
    let res = written.and_then(|()| {
        tmp.persist(&ledger).map(drop).map_err(|e| IoError::new("renaming into", &ledger, e.error).into())
    });
    files.retain(|p| p != &path);
    res
}

/// A new temporary file for `target` in `dir`, named `.<name>.linkgen-<pid>-XXXXXX.tmp[.ext]`
/// so that [`remove_stale`] recognises it once its writer is gone.
fn new_temp(target: &Path, dir: &Path) -> Result<tempfile::NamedTempFile, OutputError> {
    let prefix = format!("{}{}-", temp_prefix(target), std::process::id());
    tempfile::Builder::new()
        .prefix(&prefix)
        .suffix(&temp_suffix(target))
        .rand_bytes(6)
        .tempfile_in(dir)
        .map_err(io_err("creating a temporary file next to", target))
}

/// Refuses `output` when it is one of `inputs` (by inode, so hard links and other
/// relative paths count), when it exists and is not a regular file, and when it is
/// a regular file linkgen did not write (see [`allow_overwrite`]). `-` (stdout) is
/// always accepted.
pub fn check_target(output: &Path, inputs: &[&Path]) -> Result<(), OutputError> {
    if is_stdio(output) {
        return Ok(());
    }
    ensure_replaceable(output)?;
    // Follows nothing: a symlink was refused above.
    let Ok(out_meta) = std::fs::metadata(output) else {
        return Ok(()); // absent: it cannot be an input
    };
    for input in inputs {
        if same_file(output, &out_meta, input) {
            return Err(OutputError::SameAsInput {
                output: output.to_path_buf(),
                input: input.to_path_buf(),
            });
        }
    }
    ensure_not_foreign(output)
}

/// Temporary files being written, removed by the signal handler.
static LIVE: Mutex<Vec<PathBuf>> = Mutex::new(Vec::new());

fn live() -> std::sync::MutexGuard<'static, Vec<PathBuf>> {
    // A panic while holding the lock leaves a still-valid list.
    LIVE.lock().unwrap_or_else(|e| e.into_inner())
}

/// Installs (once) a handler that removes every live temporary file on SIGINT,
/// SIGTERM or SIGHUP and exits with 128 + the signal number (130 for Ctrl-C).
pub fn install_signal_cleanup() {
    static ONCE: Once = Once::new();
    ONCE.call_once(|| {
        use signal_hook::consts::{SIGHUP, SIGINT, SIGTERM};
        let Ok(mut signals) = signal_hook::iterator::Signals::new([SIGINT, SIGTERM, SIGHUP]) else {
            eprintln!("warning: no signal handler: an interrupted run may leave a temporary file");
            return;
        };
        std::thread::spawn(move || {
            if let Some(sig) = signals.forever().next() {
                // Held until exit, so no rename can race the removal.
                let files = live();
                for p in files.iter() {
                    let _ = std::fs::remove_file(p);
                }
                eprintln!(
                    "interrupted (signal {sig}): {} temporary file(s) removed, no output written",
                    files.len()
                );
                std::process::exit(128 + sig);
            }
        });
    });
}

/// The recognisable prefix of `target`'s temporary files: `.<name>.linkgen-`.
fn temp_prefix(target: &Path) -> String {
    let name = target
        .file_name()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_else(|| "out".into());
    format!(".{name}.linkgen-")
}

/// `.tmp`, plus the target's extension (the PNG encoder picks its format from it).
fn temp_suffix(target: &Path) -> String {
    match target.extension() {
        Some(ext) => format!(".tmp.{}", ext.to_string_lossy()),
        None => ".tmp".into(),
    }
}

/// The writer's pid recorded in a temporary file's name, if `name` is one of `target`'s.
fn temp_owner(target: &Path, name: &str) -> Option<u32> {
    let rest = name.strip_prefix(&temp_prefix(target))?;
    if !rest.ends_with(&temp_suffix(target)) {
        return None;
    }
    rest.split('-').next()?.parse().ok()
}

/// Whether process `pid` is still running (a temporary file it owns is not stale).
fn alive(pid: u32) -> bool {
    if pid == std::process::id() {
        return true;
    }
    let proc = Path::new("/proc");
    if proc.join("self").exists() {
        proc.join(pid.to_string()).exists()
    } else {
        // Without /proc the owner cannot be checked: assume it may be running.
        true
    }
}

/// Removes `target`'s temporary siblings whose writer is no longer running, and
/// returns them.
pub fn remove_stale(target: &Path) -> Vec<PathBuf> {
    let dir = match target.parent() {
        Some(d) if !d.as_os_str().is_empty() => d,
        _ => Path::new("."),
    };
    let Ok(entries) = std::fs::read_dir(dir) else {
        return Vec::new();
    };
    let mut removed = Vec::new();
    for e in entries.flatten() {
        let name = e.file_name().to_string_lossy().into_owned();
        let Some(pid) = temp_owner(target, &name) else { continue };
        let is_file = e.file_type().map(|t| t.is_file()).unwrap_or(false);
        if is_file && !alive(pid) && std::fs::remove_file(e.path()).is_ok() {
            removed.push(e.path());
        }
    }
    removed.sort();
    removed
}

/// A temporary file next to `target`, renamed over it by [`commit`](Self::commit)
/// and removed when dropped uncommitted (or on a signal, see [`install_signal_cleanup`]).
pub struct PendingFile {
    tmp: Option<tempfile::NamedTempFile>,
    path: PathBuf,
    target: PathBuf,
    stale: Vec<PathBuf>,
}

impl PendingFile {
    /// Creates the target's folder if needed, removes stale temporary files of the
    /// same target (see [`stale_removed`](Self::stale_removed)) and creates a new one.
    /// Fails if the target exists and is not a regular file, or is a file linkgen did
    /// not write (see [`allow_overwrite`]).
    pub fn create(target: &Path) -> Result<Self, OutputError> {
        ensure_replaceable(target)?;
        ensure_not_foreign(target)?;
        let dir = match target.parent() {
            Some(d) if !d.as_os_str().is_empty() => {
                std::fs::create_dir_all(d).map_err(io_err("creating folder", d))?;
                d
            }
            _ => Path::new("."),
        };
        let stale = remove_stale(target);
        let mut files = live();
        let tmp = new_temp(target, dir)?;
        let path = tmp.path().to_path_buf();
        files.push(path.clone());
        Ok(PendingFile {
            tmp: Some(tmp),
            path,
            target: target.to_path_buf(),
            stale,
        })
    }

    /// The temporary file's path (write it, then [`commit`](Self::commit)).
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// The final path.
    pub fn target(&self) -> &Path {
        &self.target
    }

    /// Temporary files of killed earlier runs on the same target, removed by `create`.
    pub fn stale_removed(&self) -> &[PathBuf] {
        &self.stale
    }

    /// Syncs the temporary file and renames it over the target, unless the target
    /// has meanwhile become something other than a regular file.
    pub fn commit(mut self) -> Result<(), OutputError> {
        let Some(tmp) = self.tmp.take() else {
            return Ok(());
        };
        tmp.as_file().sync_all().map_err(io_err("syncing", &self.path))?;
        ensure_replaceable(&self.target)?;
        let mut files = live();
        let res: Result<(), OutputError> = tmp
            .persist(&self.target)
            .map(drop)
            .map_err(|e| IoError::new("renaming into", &self.target, e.error).into());
        files.retain(|p| p != &self.path);
        drop(files);
        res?;
        // The output is complete: a ledger that cannot be written only means the file
        // counts as the user's next time (refused, never destroyed), so it is a warning.
        if let Err(e) = record(&self.target) {
            eprintln!(
                "warning: {} is written, but not stamped as linkgen's ({e}); a later run will refuse to replace it without --overwrite",
                self.target.display()
            );
        }
        Ok(())
    }
}

impl Drop for PendingFile {
    fn drop(&mut self) {
        let mut files = live();
        // NamedTempFile removes the file on drop; done under the lock.
        self.tmp.take();
        files.retain(|p| p != &self.path);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn temp_name_is_recognisable_and_keeps_the_extension() {
        let dir = tempfile::tempdir().unwrap();
        let target = dir.path().join("fig9.png");
        let p = PendingFile::create(&target).unwrap();
        let name = p.path().file_name().unwrap().to_string_lossy().into_owned();
        assert!(name.starts_with(".fig9.png.linkgen-"), "{name}");
        assert!(name.ends_with(".tmp.png"), "{name}");
        assert_eq!(temp_owner(&target, &name), Some(std::process::id()));
        assert!(live().contains(&p.path().to_path_buf()));
        let path = p.path().to_path_buf();
        drop(p);
        assert!(!path.exists());
        assert!(!live().contains(&path));
    }

    #[test]
    fn commit_renames_and_unregisters() {
        let dir = tempfile::tempdir().unwrap();
        let target = dir.path().join("out.csv");
        let write = |text: &str| -> Result<PathBuf, OutputError> {
            let p = PendingFile::create(&target)?;
            std::fs::write(p.path(), text).unwrap();
            let path = p.path().to_path_buf();
            p.commit().map(|()| path)
        };
        write("old").unwrap();
        let path = write("new").unwrap();
        assert_eq!(std::fs::read_to_string(&target).unwrap(), "new");
        assert!(!live().contains(&path));
        let mut names: Vec<_> = std::fs::read_dir(dir.path()).unwrap().map(|e| e.unwrap().file_name()).collect();
        names.sort();
        assert_eq!(names, [LEDGER, "out.csv"]);
        // Changed by someone else: refused, and kept as it is.
        std::fs::write(&target, "edited by hand").unwrap();
        assert!(matches!(write("newer"), Err(OutputError::Foreign { .. })));
        assert_eq!(std::fs::read_to_string(&target).unwrap(), "edited by hand");
        // A file linkgen never wrote: refused by check_target too.
        let other = dir.path().join("log.csv");
        std::fs::write(&other, "t,s_v").unwrap();
        assert!(matches!(check_target(&other, &[]), Err(OutputError::Foreign { .. })));
    }

    #[test]
    fn a_ledger_temporary_left_by_a_killed_run_is_swept_by_the_next_commit() {
        let dir = tempfile::tempdir().unwrap();
        let target = dir.path().join("loads.csv");
        // As a SIGKILL during the ledger's rename leaves it (pid above pid_max: dead).
        let dead = dir.path().join(format!(".{LEDGER}.linkgen-4194304-abcdef.tmp"));
        std::fs::write(&dead, "partial").unwrap();
        let p = PendingFile::create(&target).unwrap();
        std::fs::write(p.path(), "t\n").unwrap();
        p.commit().unwrap();
        let mut names: Vec<_> = std::fs::read_dir(dir.path()).unwrap().map(|e| e.unwrap().file_name()).collect();
        names.sort();
        assert_eq!(names, [LEDGER, "loads.csv"]);
        assert!(is_ours(&target, &std::fs::metadata(&target).unwrap()));
    }

    #[test]
    fn a_ledger_that_cannot_be_written_leaves_the_output_committed() {
        let dir = tempfile::tempdir().unwrap();
        let target = dir.path().join("loads.csv");
        // A folder in the ledger's place: the ledger's rename fails, the output stands.
        std::fs::create_dir(dir.path().join(LEDGER)).unwrap();
        let p = PendingFile::create(&target).unwrap();
        std::fs::write(p.path(), "t\n").unwrap();
        p.commit().unwrap();
        assert_eq!(std::fs::read_to_string(&target).unwrap(), "t\n");
        let mut names: Vec<_> = std::fs::read_dir(dir.path()).unwrap().map(|e| e.unwrap().file_name()).collect();
        names.sort();
        assert_eq!(names, [LEDGER, "loads.csv"], "no temporary left behind");
        // Not stamped, so it counts as the user's: refused next time, never destroyed.
        assert!(matches!(PendingFile::create(&target), Err(OutputError::Foreign { .. })));
    }

    #[test]
    fn stale_file_of_a_dead_writer_is_removed_and_a_live_ones_kept() {
        let dir = tempfile::tempdir().unwrap();
        let target = dir.path().join("loads.csv");
        // pid 4194304 is above Linux's pid_max (2^22): never running.
        let dead = dir.path().join(".loads.csv.linkgen-4194304-abcdef.tmp.csv");
        let mine = dir
            .path()
            .join(format!(".loads.csv.linkgen-{}-abcdef.tmp.csv", std::process::id()));
        let other = dir.path().join(".other.csv.linkgen-4194304-abcdef.tmp.csv");
        for f in [&dead, &mine, &other] {
            std::fs::write(f, "partial").unwrap();
        }
        let p = PendingFile::create(&target).unwrap();
        assert_eq!(p.stale_removed(), std::slice::from_ref(&dead));
        assert!(!dead.exists() && mine.exists() && other.exists());
    }

    #[cfg(unix)]
    #[test]
    fn refuses_symlinks_fifos_and_the_input_itself() {
        let dir = tempfile::tempdir().unwrap();
        let input = dir.path().join("log.csv");
        std::fs::write(&input, "t\n").unwrap();
        let link = dir.path().join("link.csv");
        std::os::unix::fs::symlink(&input, &link).unwrap();
        let e = check_target(&link, &[&input]).unwrap_err();
        assert!(
            matches!(
                e,
                OutputError::NotRegular {
                    kind: "symbolic link",
                    ..
                }
            ),
            "{e}"
        );
        let hard = dir.path().join("hard.csv");
        std::fs::hard_link(&input, &hard).unwrap();
        let e = check_target(&hard, &[&input]).unwrap_err();
        assert!(matches!(e, OutputError::SameAsInput { .. }), "{e}");
        let dotted = dir.path().join(".").join("log.csv");
        assert!(matches!(
            check_target(&dotted, &[&input]),
            Err(OutputError::SameAsInput { .. })
        ));
        let e = check_target(Path::new("/dev/null"), &[&input]).unwrap_err();
        assert!(matches!(e, OutputError::NotRegular { kind: "device", .. }), "{e}");
        assert!(check_target(&dir.path().join("new.csv"), &[&input]).is_ok());
        assert!(check_target(Path::new("-"), &[&input]).is_ok());
    }
}
