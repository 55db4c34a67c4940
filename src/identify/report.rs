//! What `identify` says about a fit: the warnings (poor excitation, a physical
//! projection, residuals that are not sensor noise, a log that disagrees with the
//! others: a load nobody declared), the
//! params file's comment header, and the printed summary.

use std::fmt;
use std::ops::Range;
use std::path::PathBuf;

use super::consistency::{LeftOut, DISAGREEMENT};
use super::{solve, IdentifySummary, OUTLIER_FRACTION};

/// Poor excitation: the condition number and the weakly excited base parameters.
pub fn excitation_warning(fit: &solve::Fit, names: &[&str]) -> Option<String> {
    if fit.condition <= solve::POOR_CONDITION {
        return None;
    }
    let mut who: Vec<&str> = fit.weak.iter().flat_map(|(_, w)| w.iter().map(|&i| names[i])).collect();
    who.sort();
    who.dedup();
    Some(format!(
        "poor excitation: condition number {:.2e} (> {:.0e}); weakly excited: {}",
        fit.condition,
        solve::POOR_CONDITION,
        who.join(", ")
    ))
}

/// The physical projection happened: which base parameters it moved by more than 1σ.
pub fn projection_warning(fit: &solve::Fit, base_out: &[f64], names: &[&str]) -> String {
    let moved: Vec<String> = base_out
        .iter()
        .enumerate()
        .filter(|(i, v)| (*v - fit.pi[*i]).abs() > fit.sd[*i])
        .map(|(i, v)| format!("{} by {:+.2}σ", names[i], (v - fit.pi[i]) / fit.sd[i]))
        .collect();
    format!(
        "the least-squares parameters are not physically possible (a mass or an inertia about the centre of mass \
         not positive); projected back by a constrained solve (closest consistent set in the metric of the fit's \
         information matrix); moved by more than 1σ: {}",
        if moved.is_empty() {
            "none".to_string()
        } else {
            moved.join(", ")
        }
    )
}

/// Too many equations beyond 3 robust σ for sensor noise. An exact fit's
/// residuals are rounding noise: no outlier question then.
pub fn outlier_warning(fit: &solve::Fit, stack: &solve::Stack) -> Option<String> {
    let exact = (0..2).all(|c| fit.scale[c] < 1e-9 * solve::rms(&stack.y)[c]);
    (fit.outliers > OUTLIER_FRACTION && !exact).then(|| {
        format!(
            "{:.1} % of the equations are beyond 3 robust σ (0.3 % for Gaussian noise): a load on the bucket, a bad \
             sensor or an unmodelled force?",
            100.0 * fit.outliers
        )
    })
}

/// The logs that disagree with the others ([`consistency`]): probably a load
/// other than the one declared for them (`payload_kg`, 0 for none).
pub fn per_log_warnings(
    logs: &[(PathBuf, Range<usize>)],
    payload_kg: &[f64],
    left_out: &[Option<LeftOut>],
    floor: f64,
) -> Vec<String> {
    let declared = |m: f64| {
        if m > 0.0 {
            format!("other than the declared {m} kg payload")
        } else {
            "where none was declared".to_string()
        }
    };
    logs.iter()
        .zip(payload_kg)
        .zip(left_out)
        .filter_map(|(((p, _), m), lo)| {
            let lo = lo.filter(|lo| lo.ratio(floor) > DISAGREEMENT)?;
            Some(format!(
                "`{}`: residual RMS {:.1} N with the parameters the other logs give, {:.1}× theirs ({:.1} N): a load \
                 on the bucket {} (in this log, or in the others)?",
                p.display(),
                lo.rms_log,
                lo.ratio(floor),
                lo.rms_others,
                declared(*m)
            ))
        })
        .collect()
}

/// The params file's comment header: where it came from, what it cannot know,
/// the base parameters and the warnings.
pub fn params_comments(s: &IdentifySummary, unidentifiable: &[&str]) -> Vec<String> {
    let logs: Vec<String> = s.inputs.iter().map(|p| p.display().to_string()).collect();
    let mut comments = vec![format!(
        "Identified by `linkgen identify` from {} rows of {}.",
        s.rows,
        logs.join(", ")
    )];
    if s.payload_kg.iter().any(|&m| m > 0.0) {
        let loads: Vec<String> = logs
            .iter()
            .zip(&s.payload_kg)
            .map(|(p, m)| format!("{p}: {m} kg"))
            .collect();
        comments.push(format!(
            "Known payloads (the spec's [payload] body), subtracted before the fit: {}.",
            loads.join(", ")
        ));
    }
    comments.extend([
        "Apply with --params on top of the spec's defaults. Not identifiable from the cylinder forces (kept at the spec's values):".into(),
        format!("  {}", unidentifiable.join(", ")),
        "Base parameters (name: identified ± 1σ):".into(),
    ]);
    comments.extend(
        s.base
            .iter()
            .map(|b| format!("  {}: {:.6e} ± {:.2e}", b.name, b.written, b.sd)),
    );
    comments.extend(s.warnings.iter().map(|w| format!("warning: {w}")));
    comments
}

impl fmt::Display for IdentifySummary {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        writeln!(
            f,
            "linkgen identify: {} from {} rows ({} skipped) of {} log(s) in {:.2} s; {} IRLS iterations; condition number {:.3e}",
            self.linkage,
            self.rows,
            self.skipped,
            self.inputs.len(),
            self.seconds,
            self.iterations,
            self.condition
        )?;
        if self.payload_kg.iter().any(|&m| m > 0.0) {
            let loads: Vec<String> = self
                .inputs
                .iter()
                .zip(&self.payload_kg)
                .map(|(p, m)| format!("{} {m} kg", p.display()))
                .collect();
            writeln!(f, "known payloads: {}", loads.join(", "))?;
        }
        writeln!(f, "\n| base parameter | spec | identified | 1σ | change |")?;
        writeln!(f, "|---|---:|---:|---:|---:|")?;
        for b in &self.base {
            let change = if b.spec != 0.0 {
                format!("{:+.2} %", 100.0 * (b.written - b.spec) / b.spec.abs())
            } else {
                "-".into()
            };
            writeln!(
                f,
                "| {} | {:.6e} | {:.6e} | {:.2e} | {change} |",
                b.name, b.spec, b.written, b.sd
            )?;
        }
        writeln!(f, "\n| residual RMS (N) | spec's parameters | identified | ratio |")?;
        writeln!(f, "|---|---:|---:|---:|")?;
        for (i, n) in ["F_lift", "F_tilt"].iter().enumerate() {
            let ratio = if self.rms_after[i] > 0.0 {
                format!("{:.1}×", self.rms_before[i] / self.rms_after[i])
            } else {
                "∞".into()
            };
            writeln!(
                f,
                "| {n} | {:.3} | {:.3} | {ratio} |",
                self.rms_before[i], self.rms_after[i]
            )?;
        }
        for w in &self.warnings {
            writeln!(f, "\nwarning: {w}")?;
        }
        write!(f, "\nWrote {}", self.output.display())
    }
}
