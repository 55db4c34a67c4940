//! The claim check: one variant's errors as fractions of others', against limits.

/// One comparison of the paper's claim: Model N's error over another model's.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct ClaimRow {
    pub force: &'static str,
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

/// The paper's claim on one run: rows for F_vehicle (≤ 20 %) and F_buck,x0/y0 (≤ 10 %)
/// against each of Models 1–3.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct ClaimCheck {
    pub rows: Vec<ClaimRow>,
}

impl ClaimCheck {
    /// The F_vehicle claim holds against every model.
    pub fn vehicle_met(&self) -> bool {
        self.rows.iter().filter(|r| r.force == "F_vehicle").all(ClaimRow::met)
    }
    /// The bucket-force claim holds against every model, over the meaningful components.
    pub fn bucket_met(&self) -> bool {
        self.rows
            .iter()
            .filter(|r| r.force != "F_vehicle" && r.meaningful)
            .all(ClaimRow::met)
    }
}
