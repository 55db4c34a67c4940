//! Loud failure: the per-reason tally of failed rows that every summary prints,
//! and the documented exit codes of `estimate` and `weigh`.
//!
//! | code | meaning |
//! |---|---|
//! | 0 | success |
//! | 1 | an error: bad input, bad arguments, a refused output, an I/O failure |
//! | 2 | a command-line usage error (clap) |
//! | 3 | nothing to report: no row has an estimate (`weigh`: no cycle was weighed) |
//! | 4 | more than `--max-failed-share` of the rows have no estimate |
//! | 128 + n | stopped by signal n (130 Ctrl-C, 143 SIGTERM); temporary files removed |
//!
//! With codes 3 and 4 the output is still complete and written: every row with its
//! status, so that the reasons can be read.

use std::fmt;

use super::eval::Status;
use super::pipeline::{Item, Sink};
use super::EstimateError;

/// Exit code: nothing to report.
pub const EXIT_NOTHING: u8 = 3;
/// Exit code: too many rows failed.
pub const EXIT_TOO_MANY_FAILED: u8 = 4;

/// Rows without an estimate, by reason (status), with the first line of each.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct FailureTally {
    pub rows: u64,
    pub failed: u64,
    /// (status, rows, first line), in order of first appearance; a handful of
    /// distinct statuses, so a linear search.
    pub reasons: Vec<(Status, u64, u64)>,
}

impl FailureTally {
    pub fn add(&mut self, status: Status, line: u64) {
        self.rows += 1;
        if status.is_ok() {
            return;
        }
        self.failed += 1;
        match self.reasons.iter_mut().find(|(s, _, _)| *s == status) {
            Some(r) => r.1 += 1,
            None => self.reasons.push((status, 1, line)),
        }
    }

    /// The failed share of the rows, 0 for no rows.
    pub fn failed_share(&self) -> f64 {
        if self.rows == 0 {
            0.0
        } else {
            self.failed as f64 / self.rows as f64
        }
    }
}

impl fmt::Display for FailureTally {
    /// `12 of 1000 rows (1.2 %) have no estimate: out_of_stroke:lift 10 (first on line 5), ...`
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "{} of {} rows ({:.1} %) have no estimate",
            self.failed,
            self.rows,
            100.0 * self.failed_share()
        )?;
        for (i, (s, n, line)) in self.reasons.iter().enumerate() {
            write!(f, "{} {s} {n} (first on line {line})", if i == 0 { ":" } else { "," })?;
        }
        Ok(())
    }
}

/// Counts every row's status, then passes the row on.
pub(crate) struct TallySink<'a> {
    pub inner: &'a mut dyn Sink,
    pub tally: FailureTally,
}

impl Sink for TallySink<'_> {
    fn item(&mut self, item: Item<'_>) -> Result<(), EstimateError> {
        match &item {
            Item::Good(e) => self.tally.add(e.eval.status, e.row.line),
            Item::Bad { line, status, .. } => self.tally.add(*status, *line),
        }
        self.inner.item(item)
    }
}

/// Why a finished run exits non-zero.
#[derive(Debug, Clone, PartialEq)]
pub enum Shortfall {
    /// No row has an estimate (estimate), or no cycle was weighed (weigh).
    Nothing(String),
    /// The failed share exceeds --max-failed-share.
    TooManyFailed { share: f64, limit: f64 },
}

impl Shortfall {
    pub fn exit_code(&self) -> u8 {
        match self {
            Shortfall::Nothing(_) => EXIT_NOTHING,
            Shortfall::TooManyFailed { .. } => EXIT_TOO_MANY_FAILED,
        }
    }
}

impl fmt::Display for Shortfall {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Shortfall::Nothing(why) => write!(f, "{why} (exit code {EXIT_NOTHING})"),
            Shortfall::TooManyFailed { share, limit } => write!(
                f,
                "{:.1} % of the rows have no estimate, more than --max-failed-share {:.1} % (exit code {EXIT_TOO_MANY_FAILED})",
                100.0 * share,
                100.0 * limit
            ),
        }
    }
}

/// The verdict on a tally: no estimate at all, or too large a failed share.
pub fn judge(tally: &FailureTally, max_failed_share: f64) -> Option<Shortfall> {
    if tally.rows > 0 && tally.failed == tally.rows {
        return Some(Shortfall::Nothing(format!("no row has an estimate: {tally}")));
    }
    let share = tally.failed_share();
    (share > max_failed_share).then_some(Shortfall::TooManyFailed {
        share,
        limit: max_failed_share,
    })
}

/// Parses `--max-failed-share`: a fraction in [0, 1] or a percentage (`5%`).
pub fn parse_share(s: &str) -> Result<f64, String> {
    let t = s.trim();
    let (num, scale) = match t.strip_suffix('%') {
        Some(p) => (p.trim(), 0.01),
        None => (t, 1.0),
    };
    match num.parse::<f64>() {
        Ok(v) if v.is_finite() && (0.0..=1.0).contains(&(v * scale)) => Ok(v * scale),
        _ => Err(format!("`{s}` is not a share in [0, 1] (or 0%..100%)")),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tally_counts_reasons_and_first_lines() {
        let mut t = FailureTally::default();
        t.add(Status::Ok, 2);
        t.add(Status::OutOfStroke("lift"), 3);
        t.add(Status::BadInput("f_lift"), 4);
        t.add(Status::OutOfStroke("lift"), 5);
        assert_eq!((t.rows, t.failed), (4, 3));
        assert_eq!(
            t.to_string(),
            "3 of 4 rows (75.0 %) have no estimate: out_of_stroke:lift 2 (first on line 3), bad_input:f_lift 1 (first on line 4)"
        );
        assert_eq!(judge(&t, 1.0), None);
        assert_eq!(judge(&t, 0.5).map(|s| s.exit_code()), Some(EXIT_TOO_MANY_FAILED));
        t.add(Status::Singular, 6);
        let mut all_bad = FailureTally::default();
        all_bad.add(Status::Singular, 2);
        assert_eq!(judge(&all_bad, 1.0).map(|s| s.exit_code()), Some(EXIT_NOTHING));
    }

    #[test]
    fn share_accepts_fractions_and_percentages() {
        assert_eq!(parse_share("0.25"), Ok(0.25));
        assert_eq!(parse_share("5%"), Ok(0.05));
        assert_eq!(parse_share("100%"), Ok(1.0));
        assert!(parse_share("-0.1").is_err());
        assert!(parse_share("150%").is_err());
        assert!(parse_share("nan").is_err());
    }
}
