//! Each log against the others: a log that carries a load nobody declared.
//!
//! A payload that stays in the bucket for a whole log is, to that log alone,
//! a heavier bucket: its forces m_p y_p are a change of the bucket's standard
//! parameters, so the log's own fit absorbs them and its residuals stay at the
//! noise. What gives it away is that the other logs ask for other parameters. So
//! each log is predicted with the parameters the other logs give (least squares,
//! each equation weighted by its channel's robust σ⁻², H_k and b_k of the log
//! taken out of the sums): a log whose residual RMS there is more than
//! [`DISAGREEMENT`]× the others' own is reported. With a single log, or when the
//! others alone do not excite every base parameter, there is nothing to compare.

use std::ops::Range;

use super::solve::{normal_of, rms, solve, Stack};

/// A log's residual RMS under the others' parameters, over theirs, above which it is reported.
pub const DISAGREEMENT: f64 = 3.0;

/// One log against the others: its residual RMS (lift and tilt combined, N)
/// under the parameters the others give, and theirs.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LeftOut {
    pub rms_log: f64,
    pub rms_others: f64,
}

impl LeftOut {
    /// The ratio, with the others' residual floored at `floor` (rounding noise
    /// of a noise-free fit is no standard to hold a log to).
    pub fn ratio(&self, floor: f64) -> f64 {
        self.rms_log / self.rms_others.max(floor)
    }
}

/// Per log (rows of the stack): itself against the others; None with fewer
/// than two logs, or when the others do not determine the parameters.
pub fn leave_one_out(stack: &Stack, logs: &[Range<usize>], scale: [f64; 2]) -> Vec<Option<LeftOut>> {
    if logs.len() < 2 {
        return vec![None; logs.len()];
    }
    let w: Vec<f64> = (0..stack.y.len())
        .map(|e| 1.0 / (scale[e % 2] * scale[e % 2]))
        .collect();
    let (h, b) = normal_of(stack, &w, 0..stack.rows());
    logs.iter()
        .map(|rows| {
            let (hk, bk) = normal_of(stack, &w, rows.clone());
            let pi = solve(&(&h - hk), &(&b - bk))?;
            let res = stack.residuals(pi.as_slice());
            let (own, others) = split_residuals(&res, rows);
            Some(LeftOut {
                rms_log: combined(&own),
                rms_others: combined(&others),
            })
        })
        .collect()
}

/// The residuals of `rows` and of every other row.
fn split_residuals(res: &[f64], rows: &Range<usize>) -> (Vec<f64>, Vec<f64>) {
    let (a, b) = (2 * rows.start, 2 * rows.end);
    let others = res[..a].iter().chain(&res[b..]).copied().collect();
    (res[a..b].to_vec(), others)
}

/// √(RMS_lift² + RMS_tilt²).
fn combined(res: &[f64]) -> f64 {
    let r = rms(res);
    (r[0] * r[0] + r[1] * r[1]).sqrt()
}
