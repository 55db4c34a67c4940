//! The printable outcome of `linkgen estimate`: status counts, the time spans
//! of ill-conditioned rows, the filter's description and the [`Summary`].

use std::fmt;
use std::path::PathBuf;

use super::compare::{self, Difference};
use super::eval::Status;
use super::outcome::{self, FailureTally, Shortfall};
use super::pipeline::Bandwidth;
use super::ReadStats;

/// Counts of output statuses.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct StatusCounts {
    pub ok: u64,
    pub out_of_stroke: u64,
    pub no_assembly: u64,
    pub singular: u64,
    pub ill_conditioned: u64,
    pub bad_input: u64,
}

impl StatusCounts {
    pub fn add(&mut self, s: &Status) {
        match s {
            Status::Ok => self.ok += 1,
            Status::OutOfStroke(_) => self.out_of_stroke += 1,
            Status::NoAssembly(_) => self.no_assembly += 1,
            Status::Singular => self.singular += 1,
            Status::IllConditioned => self.ill_conditioned += 1,
            Status::BadInput(_) => self.bad_input += 1,
        }
    }
    pub fn total(&self) -> u64 {
        self.ok + self.out_of_stroke + self.no_assembly + self.singular + self.ill_conditioned + self.bad_input
    }
}

/// The time spans of consecutive `ill_conditioned` rows, (first t, last t).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Spans {
    pub spans: Vec<(f64, f64)>,
    open: bool,
}

impl Spans {
    pub fn add(&mut self, t: f64, flagged: bool) {
        match (flagged, self.open) {
            (true, true) => {
                if let Some(s) = self.spans.last_mut() {
                    s.1 = t;
                }
            }
            (true, false) => self.spans.push((t, t)),
            _ => {}
        }
        self.open = flagged;
    }
}

impl fmt::Display for Spans {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        const SHOWN: usize = 8;
        let list: Vec<String> = self
            .spans
            .iter()
            .take(SHOWN)
            .map(|(a, b)| format!("{a}–{b} s"))
            .collect();
        write!(f, "{}", list.join(", "))?;
        if self.spans.len() > SHOWN {
            write!(f, " and {} more", self.spans.len() - SHOWN)?;
        }
        Ok(())
    }
}

/// The summary line of the derivative filter.
pub(crate) fn describe_filter(f: &mut fmt::Formatter<'_>, read: &ReadStats, bandwidth: &Bandwidth) -> fmt::Result {
    if read.filtered.is_empty() {
        return writeln!(f, "  derivatives: all logged");
    }
    let st = &read.filter;
    match bandwidth {
        Bandwidth::Fixed { window, order } => writeln!(
            f,
            "  derivatives of {}: Savitzky–Golay, fixed window {window}, order {order} (central; one-sided in the first/last {} rows of a segment)",
            read.filtered.join(", "),
            window / 2
        )?,
        Bandwidth::Auto => {
            writeln!(
                f,
                "  derivatives of {}: Savitzky–Golay, window and order chosen per channel and row (window/order {})",
                read.filtered.join(", "),
                st.ladder.rungs().map(|(n, p)| format!("{n}/{p}")).join(", ")
            )?;
            for (c, name) in ["s_v", "l_lift", "l_tilt"].iter().enumerate() {
                let n: u64 = st.window_counts[c].iter().sum();
                if n > 0 {
                    let share: Vec<String> = st.window_counts[c]
                        .iter()
                        .zip(st.ladder.rungs())
                        .filter(|(k, _)| **k > 0)
                        .map(|(k, (w, p))| format!("{w}/{p}: {:.1} %", 100.0 * *k as f64 / n as f64))
                        .collect();
                    writeln!(f, "    {name}: {}", share.join(", "))?;
                }
            }
        }
    }
    super::kalman::describe(f, st)?;
    if st.smoothed_forces > 0 {
        writeln!(
            f,
            "  forces smoothed (data-chosen window) in {} rows, raw in the others",
            st.smoothed_forces
        )?;
    }
    if let Some(n) = st.noise {
        let names = ["s_v", "l_lift", "l_tilt", "f_lift", "f_tilt"];
        let list: Vec<String> = names
            .iter()
            .zip(n)
            .zip(st.estimated)
            .map(|((name, v), e)| format!("{name} {v:.3e}{}", if e { " (estimated)" } else { "" }))
            .collect();
        writeln!(f, "  noise 1σ: {}", list.join(", "))?;
    }
    if st.uneven_windows > 0 {
        writeln!(
            f,
            "  {} fits in actual times (uneven sampling, gaps or a short log)",
            st.uneven_windows
        )?;
    }
    if st.segments > 1 {
        writeln!(
            f,
            "  {} segments: gaps longer than half the widest window split the log",
            st.segments
        )?;
    }
    Ok(())
}

/// The outcome of `linkgen estimate` (printable).
#[derive(Debug, Clone)]
pub struct Summary {
    pub input: PathBuf,
    pub output: PathBuf,
    pub rejects: Option<PathBuf>,
    pub linkage: String,
    pub variant: String,
    pub read: ReadStats,
    pub rows_written: u64,
    pub status: StatusCounts,
    pub with_sd: bool,
    pub bandwidth: Bandwidth,
    /// Time spans of the `ill_conditioned` rows.
    pub ill_conditioned: Spans,
    pub seconds: f64,
    /// Rows without an estimate, by reason.
    pub failures: FailureTally,
    pub max_failed_share: f64,
    /// Per `--compare` variant, its difference from the primary over the `ok` rows.
    pub compared: Vec<Difference>,
}

impl Summary {
    /// Why the run should exit non-zero (outcome.rs), if it should.
    pub fn shortfall(&self) -> Option<Shortfall> {
        outcome::judge(&self.failures, self.max_failed_share)
    }
}

impl fmt::Display for Summary {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        writeln!(
            f,
            "estimate: {} / {} on `{}`",
            self.linkage,
            self.variant,
            self.input.display()
        )?;
        writeln!(
            f,
            "  {} lines read, {} rows written to `{}`{}",
            self.read.lines,
            self.rows_written,
            self.output.display(),
            if self.with_sd { " (with 1σ columns)" } else { "" }
        )?;
        let s = &self.status;
        writeln!(
            f,
            "  status: ok {}, ill_conditioned {}, out_of_stroke {}, no_assembly {}, singular {}, bad_input {}",
            s.ok, s.ill_conditioned, s.out_of_stroke, s.no_assembly, s.singular, s.bad_input
        )?;
        writeln!(f, "  {}", self.failures)?;
        if s.ill_conditioned > 0 {
            writeln!(
                f,
                "  ill_conditioned (values written, not to be trusted): {} rows over {}",
                s.ill_conditioned, self.ill_conditioned
            )?;
        }
        compare::describe(f, &self.variant, &self.compared)?;
        describe_filter(f, &self.read, &self.bandwidth)?;
        if let Some(r) = &self.rejects {
            writeln!(
                f,
                "  {} lines rejected, listed in `{}`",
                self.read.rejected,
                r.display()
            )?;
        }
        for n in &self.read.notes {
            writeln!(f, "  note: {n}")?;
        }
        let rate = if self.seconds > 0.0 {
            self.read.lines as f64 / self.seconds
        } else {
            0.0
        };
        write!(f, "  {:.2} s ({:.0} rows/s)", self.seconds, rate)
    }
}
