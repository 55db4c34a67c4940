//! `estimate --compare`: other variants of the linkage on the primary variant's
//! rows, and how far each is from the primary. A row's drive kinematics is solved
//! once ([`Linkage::with_drive_kinematics`]) and every compared variant's Phi_d2
//! (Eq. 42) reads that pass (`phi_d2_shared`); the differences over the `ok` rows
//! are summed as the paper's Table 1 compares its models against the exact one.

use std::fmt;
use std::path::Path;
use std::sync::OnceLock;

use nalgebra::Vector2;

use crate::runtime::{DriveMotion, Estimate, EvalError, Linkage, Variant};

use super::EstimateError;

/// One variant's loads at one instant: F_vehicle, F_buck,x0, F_buck,y0 (N) and
/// 3M_buck (N·m), in the order of the output's columns.
pub type Loads = [f64; 4];

/// The primary's load columns; a compared variant's columns are these with
/// `_<variant>` appended.
pub const LOAD_COLUMNS: [&str; 4] = ["f_vehicle", "f_buck_x0", "f_buck_y0", "m_buck3"];

/// The loads' names in the summary.
const LOAD_LABELS: [&str; 4] = ["F_vehicle", "F_buck,x0", "F_buck,y0", "3M_buck"];

/// `--compare all`: every variant of the linkage but the primary.
pub const ALL: &str = "all";

/// The compared variants of one run (none: no `--compare`).
#[derive(Clone, Default)]
pub struct Comparison {
    linkage: Option<&'static dyn Linkage>,
    variants: Vec<&'static dyn Variant>,
}

impl fmt::Debug for Comparison {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_list().entries(self.variants.iter().map(|v| v.name())).finish()
    }
}

impl Comparison {
    /// `variants` (of `linkage`) compared on every row.
    pub fn new(linkage: &'static dyn Linkage, variants: Vec<&'static dyn Variant>) -> Self {
        Comparison {
            linkage: Some(linkage),
            variants,
        }
    }

    /// The variants `--compare` names (see [`resolve`]), with the params file's values
    /// when one is given, as the primary's.
    pub(crate) fn from_flag(
        linkage: &'static dyn Linkage,
        names: &[String],
        primary: &str,
        params: Option<&Path>,
    ) -> Result<Self, EstimateError> {
        let chosen = resolve(linkage, names, primary)?;
        let variants = chosen
            .iter()
            .map(|n| super::session::select_variant(linkage, n, params))
            .collect::<Result<Vec<_>, _>>()?;
        Ok(Comparison::new(linkage, variants))
    }

    pub fn len(&self) -> usize {
        self.variants.len()
    }

    pub fn is_empty(&self) -> bool {
        self.variants.is_empty()
    }

    /// The compared variants' names, in column order.
    pub fn names(&self) -> Vec<&'static str> {
        self.variants.iter().map(|v| v.name()).collect()
    }

    /// The compared columns: per variant, [`LOAD_COLUMNS`] with `_<variant>` appended.
    pub fn column_names(&self) -> Vec<&'static str> {
        self.variants.iter().flat_map(|v| columns_of(v.name())).collect()
    }

    /// Every compared variant's loads at one instant into `out` (one slot per
    /// variant, in order): None where a variant has no finite value. One kinematics
    /// pass serves them all. When the pass fails, every slot is None and the error
    /// (the triangle that cannot close) is returned. No allocation, no panic.
    pub fn evaluate(
        &self,
        m: &DriveMotion,
        f: [f64; 2],
        phi_r: f64,
        phi0: f64,
        out: &mut [Option<Loads>],
    ) -> Result<(), EvalError> {
        out.iter_mut().for_each(|o| *o = None);
        let Some(linkage) = self.linkage else {
            return Ok(());
        };
        let fv = Vector2::new(f[0], f[1]);
        let mut result = Ok(());
        linkage.with_drive_kinematics(m, &mut |kin| match kin {
            Ok(kin) => {
                for (v, o) in self.variants.iter().zip(out.iter_mut()) {
                    *o = v.phi_d2_shared(kin, m, &fv, phi_r, phi0).ok().and_then(finite_loads);
                }
            }
            Err(e) => result = Err(e),
        });
        result
    }
}

/// An estimate's loads, if every one is finite (a row never holds a NaN).
fn finite_loads(e: Estimate) -> Option<Loads> {
    let l = [e.f_vehicle, e.f_buck_x0, e.f_buck_y0, e.m_buck3];
    l.iter().all(|x| x.is_finite()).then_some(l)
}

/// The names `--compare` gives (comma-separated, or repeated flags), checked against
/// the linkage's variants: `all` is every variant but `primary` (unless a variant is
/// named `all`), in the spec's order; the primary itself may be named (its shared-pass
/// columns then check the batch path's). An unknown, empty or repeated name is an
/// error naming the flag and listing the valid names.
pub fn resolve(linkage: &dyn Linkage, names: &[String], primary: &str) -> Result<Vec<&'static str>, EstimateError> {
    let known: Vec<&'static str> = linkage.variants().iter().map(|v| v.name()).collect();
    let mut chosen: Vec<&'static str> = Vec::new();
    for raw in names {
        let name = raw.trim();
        let expanded: Vec<&'static str> = match known.iter().find(|k| **k == name) {
            Some(k) => vec![*k],
            None if name == ALL => known.iter().copied().filter(|k| *k != primary).collect(),
            None => {
                let what = if name.is_empty() {
                    "an empty variant name".to_string()
                } else {
                    format!("linkage `{}` has no variant `{name}`", linkage.name())
                };
                return Err(EstimateError::Args(format!(
                    "--compare: {what}; variants: {}, or `{ALL}` (every variant but the primary)",
                    known.join(", ")
                )));
            }
        };
        for k in expanded {
            if chosen.contains(&k) {
                return Err(EstimateError::Args(format!("--compare: variant `{k}` is named twice")));
            }
            chosen.push(k);
        }
    }
    if chosen.is_empty() && !names.is_empty() {
        return Err(EstimateError::Args(format!(
            "--compare {ALL}: linkage `{}` has no variant but the primary `{primary}`",
            linkage.name()
        )));
    }
    Ok(chosen)
}

/// A variant's four column names, built once per process for every compiled variant
/// (so the names are `&'static str` and a run allocates none).
fn columns_of(variant: &str) -> [&'static str; 4] {
    static TABLE: OnceLock<Vec<(&'static str, [&'static str; 4])>> = OnceLock::new();
    let leak =
        |v: &str| -> [&'static str; 4] { LOAD_COLUMNS.map(|c| &*Box::leak(format!("{c}_{v}").into_boxed_str())) };
    let table = TABLE.get_or_init(|| {
        crate::generated::LINKAGES
            .iter()
            .flat_map(|l| l.variants().iter().map(|v| v.name()))
            .map(|v| (v, leak(v)))
            .collect()
    });
    // Every variant is a compiled one, so the fallback never runs.
    table
        .iter()
        .find(|(v, _)| *v == variant)
        .map_or_else(|| leak(variant), |(_, c)| *c)
}

/// One compared variant against the primary over the rows whose status is `ok`:
/// per load, the RMS and the largest |compared − primary|, and the primary's peak
/// |value| they are measured against (|F_buck| for both of its components).
#[derive(Debug, Clone, PartialEq)]
pub struct Difference {
    pub variant: &'static str,
    /// `ok` rows where both have values.
    pub rows: u64,
    /// `ok` rows where this variant has no value.
    pub missing: u64,
    sum_sq: [f64; 4],
    /// Largest |compared − primary| per load (N, N·m).
    pub max: [f64; 4],
    /// The primary's peak over the `ok` rows: |F_vehicle|, |F_buck|, |F_buck|, |3M_buck|.
    pub peak: [f64; 4],
}

impl Difference {
    pub fn new(variant: &'static str) -> Self {
        Difference {
            variant,
            rows: 0,
            missing: 0,
            sum_sq: [0.0; 4],
            max: [0.0; 4],
            peak: [0.0; 4],
        }
    }

    /// Takes in one `ok` row: the primary's loads and this variant's, if any.
    pub fn add(&mut self, primary: &Loads, compared: Option<&Loads>) {
        let buck = primary[1].hypot(primary[2]);
        let size = [primary[0].abs(), buck, buck, primary[3].abs()];
        for i in 0..4 {
            self.peak[i] = self.peak[i].max(size[i]);
        }
        let Some(c) = compared else {
            self.missing += 1;
            return;
        };
        self.rows += 1;
        for i in 0..4 {
            let d = c[i] - primary[i];
            self.sum_sq[i] += d * d;
            self.max[i] = self.max[i].max(d.abs());
        }
    }

    /// RMS of compared − primary per load (N, N·m); 0 without rows.
    pub fn rms(&self) -> [f64; 4] {
        let n = self.rows.max(1) as f64;
        self.sum_sq.map(|s| (s / n).sqrt())
    }

    /// [`Difference::rms`] and [`Difference::max`] as shares of [`Difference::peak`]
    /// (0 for a load whose peak is 0).
    pub fn relative(&self) -> ([f64; 4], [f64; 4]) {
        let share = |v: [f64; 4]| std::array::from_fn(|i| if self.peak[i] > 0.0 { v[i] / self.peak[i] } else { 0.0 });
        (share(self.rms()), share(self.max))
    }
}

/// The summary's lines for the compared variants (nothing without `--compare`).
pub(crate) fn describe(f: &mut fmt::Formatter<'_>, primary: &str, diffs: &[Difference]) -> fmt::Result {
    let Some(first) = diffs.first() else {
        return Ok(());
    };
    let p = first.peak;
    writeln!(
        f,
        "  compared with {primary} on its ok rows (RMS / max |difference| as shares of {primary}'s peak \
         |F_vehicle| {:.0} N, |F_buck| {:.0} N, |3M_buck| {:.0} N·m, as Table 1 compares the models):",
        p[0], p[1], p[3]
    )?;
    for d in diffs {
        let (rms, max) = d.relative();
        let cells: Vec<String> = (0..4)
            .map(|i| format!("{} {:.2e} / {:.2e}", LOAD_LABELS[i], rms[i], max[i]))
            .collect();
        write!(f, "    {}: {} rows, {}", d.variant, d.rows, cells.join(", "))?;
        if d.missing > 0 {
            write!(f, "; no value on {} ok rows", d.missing)?;
        }
        writeln!(f)?;
    }
    Ok(())
}
