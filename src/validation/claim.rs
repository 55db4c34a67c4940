//! The claim check: one variant's errors as fractions of others', against the limits
//! the spec's `[comparison]` claims give. Nothing here knows which models a paper
//! compares; the spec names them.

use linkgen_spec::Claim;

use super::DynamicRun;
use crate::report::TABLE1_FORCES;

/// One comparison: `variant`'s error in one force over `against`'s.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct ClaimRow {
    /// Which claim of the spec (0-based) the row belongs to.
    pub claim: usize,
    pub force: &'static str,
    /// Labels of the two variants.
    pub variant: String,
    pub against: String,
    pub ratio_avg: f64,
    pub ratio_max: f64,
    pub limit: f64,
    /// False when the force component is identically zero in this run (e.g. F_buck,x0
    /// for φ_R = 3π/2): every model then gets it right to rounding and the ratio is noise.
    pub meaningful: bool,
}

impl ClaimRow {
    /// Both ratios within the limit (NaN fails).
    pub fn met(&self) -> bool {
        self.ratio_avg <= self.limit && self.ratio_max <= self.limit
    }
}

/// One claim's verdict on one run.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct ClaimVerdict {
    /// `Model N ≤ 20 % of Model 1, Model 2, Model 3 in F_vehicle`.
    pub statement: String,
    /// Every meaningful row of the claim is met.
    pub met: bool,
}

/// Every claim of the spec on one run: the rows and one verdict per claim.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct ClaimCheck {
    pub rows: Vec<ClaimRow>,
    pub verdicts: Vec<ClaimVerdict>,
}

impl ClaimCheck {
    /// Every claim holds.
    pub fn all_met(&self) -> bool {
        self.verdicts.iter().all(|v| v.met)
    }
}

/// The claims on `run`, or why they cannot be checked (no claim in the spec, or a
/// variant a claim names is not in the run).
pub fn check_claims(run: &DynamicRun, claims: &[Claim]) -> Result<ClaimCheck, String> {
    if claims.is_empty() {
        return Err("has no claims in the spec's [comparison]".into());
    }
    let named = claims
        .iter()
        .flat_map(|c| std::iter::once(&c.variant).chain(&c.against));
    let mut missing: Vec<&str> = named.map(String::as_str).filter(|n| run.variant(n).is_none()).collect();
    missing.sort_unstable();
    missing.dedup();
    if !missing.is_empty() {
        return Err(format!("needs variants {missing:?}, which are not in this run"));
    }
    let mut check = ClaimCheck {
        rows: Vec::new(),
        verdicts: Vec::new(),
    };
    for (i, claim) in claims.iter().enumerate() {
        let rows = claim_rows(run, i, claim);
        check.verdicts.push(ClaimVerdict {
            statement: statement(run, claim),
            met: rows.iter().filter(|r| r.meaningful).all(ClaimRow::met),
        });
        check.rows.extend(rows);
    }
    Ok(check)
}

/// A force is meaningful unless its truth is identically zero in this run; F_vehicle's
/// truth (the reference's) always counts.
fn meaningful(run: &DynamicRun, k: usize) -> bool {
    k == 0 || run.applied.iter().map(|a| a[k].abs()).fold(0.0, f64::max) > 1e-9 * run.peak_force
}

fn claim_rows(run: &DynamicRun, claim_index: usize, claim: &Claim) -> Vec<ClaimRow> {
    let v = run.variant(&claim.variant).expect("checked by check_claims");
    let mut rows = Vec::new();
    for force in &claim.forces {
        let k = force.index();
        for other in &claim.against {
            let o = run.variant(other).expect("checked by check_claims");
            rows.push(ClaimRow {
                claim: claim_index,
                force: TABLE1_FORCES[k],
                variant: v.label.clone(),
                against: o.label.clone(),
                ratio_avg: v.stats[k].avg / o.stats[k].avg,
                ratio_max: v.stats[k].max / o.stats[k].max,
                limit: claim.limit,
                meaningful: meaningful(run, k),
            });
        }
    }
    rows
}

/// The claim in words, with the run's labels.
fn statement(run: &DynamicRun, claim: &Claim) -> String {
    let label = |n: &str| run.variant(n).map_or(n.to_string(), |v| v.label.clone());
    let against: Vec<String> = claim.against.iter().map(|a| label(a)).collect();
    let forces: Vec<&str> = claim.forces.iter().map(|f| TABLE1_FORCES[f.index()]).collect();
    format!(
        "{} ≤ {:.0} % of {} in {}",
        label(&claim.variant),
        100.0 * claim.limit,
        against.join(", "),
        forces.join(" and ")
    )
}
