//! Where `estimate` and `weigh` write: a file through [`crate::safe_output`]
//! (checked against the inputs, written to a temporary sibling, renamed on
//! success) or stdout (`--output -`, streamed, no rename), with the
//! `--keep-going` rejects file beside a file output.

use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

use super::EstimateError;
use crate::safe_output::{check_target, is_stdio, PendingFile};

/// The open destination of the main output.
pub(crate) enum Dest {
    Stdout,
    File(PendingFile),
}

impl Dest {
    /// The path written to (the temporary file, or `-`), for messages.
    pub fn label(&self) -> &Path {
        match self {
            Dest::Stdout => Path::new("-"),
            Dest::File(p) => p.path(),
        }
    }

    /// Whether the output is Parquet: a file whose name ends in `.parquet`.
    pub fn is_parquet(&self) -> bool {
        match self {
            Dest::Stdout => false,
            Dest::File(p) => p
                .target()
                .extension()
                .is_some_and(|e| e.eq_ignore_ascii_case("parquet")),
        }
    }

    /// A writer on the destination for a CSV table; for a Parquet output, each
    /// flush turns all of that CSV into the Parquet file. A file is synced by the
    /// commit, not here.
    pub fn open(&self) -> Result<Box<dyn Write + Send>, EstimateError> {
        match self {
            #[cfg(feature = "parquet")]
            Dest::File(p) if self.is_parquet() => Ok(Box::new(super::parquet_out::CsvAsParquet::new(
                self.open_file(p)?,
            ))),
            #[cfg(not(feature = "parquet"))]
            Dest::File(_) if self.is_parquet() => Err(super::writer::no_parquet_output()),
            _ => self.open_raw(),
        }
    }

    /// A writer on the destination's bytes, whatever its format.
    pub fn open_raw(&self) -> Result<Box<dyn Write + Send>, EstimateError> {
        match self {
            Dest::Stdout => Ok(Box::new(std::io::stdout())),
            Dest::File(p) => Ok(Box::new(self.open_file(p)?)),
        }
    }

    fn open_file(&self, p: &PendingFile) -> Result<File, EstimateError> {
        std::fs::OpenOptions::new()
            .read(true)
            .write(true)
            .truncate(true)
            .open(p.path())
            .map_err(|source| EstimateError::from(crate::safe_output::IoError::new("opening", p.path(), source)))
    }
}

/// `<output>.rejects.csv`.
pub fn rejects_path(output: &Path) -> PathBuf {
    let mut s = output.as_os_str().to_owned();
    s.push(".rejects.csv");
    PathBuf::from(s)
}

/// Checks `output` (and its rejects file) against `inputs`, opens the destination and
/// runs `body` on it. A file output (with its rejects file, when `keep_going`) is
/// renamed into place only when `body` succeeds, else removed, so the output path
/// holds the previous file or the complete new one. Returns `body`'s value and notes
/// on temporary files of killed earlier runs that were removed.
pub(crate) fn with_outputs<T>(
    output: &Path,
    inputs: &[&Path],
    keep_going: bool,
    body: impl FnOnce(&Dest, Option<&mut Rejects>) -> Result<T, EstimateError>,
) -> Result<(T, Vec<String>), EstimateError> {
    let rpath = rejects_path(output);
    if is_stdio(output) && keep_going {
        return Err(EstimateError::Args(
            "--keep-going writes <output>.rejects.csv beside the output: give --output a file, not `-`".into(),
        ));
    }
    check_target(output, inputs)?;
    if keep_going {
        check_target(&rpath, inputs)?;
    }
    let dest = if is_stdio(output) {
        Dest::Stdout
    } else {
        Dest::File(PendingFile::create(output)?)
    };
    let rpending = keep_going.then(|| PendingFile::create(&rpath)).transpose()?;
    let mut notes: Vec<String> = [
        dest_stale(&dest),
        rpending.as_ref().map_or(&[][..], |p| p.stale_removed()),
    ]
    .concat()
    .iter()
    .map(|p| format!("removed `{}`, a temporary file left by an interrupted run", p.display()))
    .collect();
    notes.dedup();
    let mut rejects = rpending.as_ref().map(|p| Rejects::create(p.path())).transpose()?;
    let v = body(&dest, rejects.as_mut())?;
    if let (Some(r), Some(p)) = (rejects, rpending) {
        r.finish(p.path())?;
        p.commit()?;
    }
    if let Dest::File(p) = dest {
        p.commit()?;
    }
    Ok((v, notes))
}

fn dest_stale(d: &Dest) -> &[PathBuf] {
    match d {
        Dest::Stdout => &[],
        Dest::File(p) => p.stale_removed(),
    }
}

/// Rejected lines, streamed to `<output>.rejects.csv` (its temporary file).
pub(crate) struct Rejects {
    wtr: csv::Writer<BufWriter<File>>,
    pub count: u64,
}

impl Rejects {
    pub(crate) fn create(tmp: &Path) -> Result<Self, EstimateError> {
        let f = File::create(tmp).map_err(crate::safe_output::IoError::on("creating", tmp))?;
        let mut wtr = csv::Writer::from_writer(BufWriter::new(f));
        wtr.write_record(["line", "reason"])
            .map_err(|source| EstimateError::Csv {
                path: tmp.into(),
                source,
            })?;
        Ok(Rejects { wtr, count: 0 })
    }
    pub(crate) fn push(&mut self, line: u64, reason: &str) -> Result<(), csv::Error> {
        self.count += 1;
        self.wtr.write_record([line.to_string().as_str(), reason])
    }
    pub(crate) fn finish(self, tmp: &Path) -> Result<(), EstimateError> {
        let mut w = self
            .wtr
            .into_inner()
            .map_err(|e| crate::safe_output::IoError::new("writing", tmp, std::io::Error::other(e.to_string())))?;
        w.flush()
            .map_err(|source| crate::safe_output::IoError::new("writing", tmp, source).into())
    }
}
