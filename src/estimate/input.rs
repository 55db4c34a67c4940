//! The input log's columns (see docs/estimate.md) and the parsing of one row.

use csv::ByteRecord;

pub const T: &str = "t";
pub const S_V: &str = "s_v";
pub const V_VEHICLE: &str = "v_vehicle";
pub const L_LIFT: &str = "l_lift";
pub const L_TILT: &str = "l_tilt";
pub const F_LIFT: &str = "f_lift";
pub const F_TILT: &str = "f_tilt";
pub const P_LIFT_HEAD: &str = "p_lift_head";
pub const P_LIFT_ROD: &str = "p_lift_rod";
pub const P_TILT_HEAD: &str = "p_tilt_head";
pub const P_TILT_ROD: &str = "p_tilt_rod";
pub const PHI0: &str = "phi0";
pub const PHI_R: &str = "phi_r";
/// (first, second) derivative column names per drive channel (s_v, l_lift, l_tilt).
pub const DERIVATIVES: [[&str; 2]; 3] = [
    ["s_v_dot", "s_v_ddot"],
    ["l_lift_dot", "l_lift_ddot"],
    ["l_tilt_dot", "l_tilt_ddot"],
];
const PRESSURES: [[&str; 2]; 2] = [[P_LIFT_HEAD, P_LIFT_ROD], [P_TILT_HEAD, P_TILT_ROD]];

/// The first non-empty header name that appears twice: (name, first and second
/// 1-based column numbers). An ambiguous column is refused, not guessed.
pub fn duplicate_column<S: AsRef<str>>(h: &[S]) -> Option<(String, usize, usize)> {
    let names: Vec<&str> = h.iter().map(|n| n.as_ref().trim()).collect();
    names.iter().enumerate().skip(1).find_map(|(j, n)| {
        let i = names[..j].iter().position(|m| m == n)?;
        (!n.is_empty()).then(|| (n.to_string(), i + 1, j + 1))
    })
}

/// How the vehicle's travel is logged.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Travel {
    /// `s_v`, m.
    Position(usize),
    /// `v_vehicle`, m/s: s_v is its trapezoidal integral from 0 at the first row.
    Velocity(usize),
}

/// How the cylinder forces are logged.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Forces {
    /// `f_lift`, `f_tilt`, N, positive extends.
    Direct([usize; 2]),
    /// [cylinder][head, rod] pressure columns, Pa (or bar).
    Pressures([[usize; 2]; 2]),
}

/// Where each quantity is in the log.
#[derive(Debug, Clone)]
pub struct Layout {
    pub t: usize,
    pub travel: Travel,
    pub lengths: [usize; 2],
    /// Derivative columns per channel, when both are present.
    pub given: [Option<[usize; 2]>; 3],
    pub forces: Forces,
    pub phi0: Option<usize>,
    pub phi_r: Option<usize>,
    pub headers: Vec<String>,
    /// Columns that were present but not used, and why.
    pub notes: Vec<String>,
}

/// The header lacks required columns.
#[derive(Debug, Clone, PartialEq)]
pub struct LayoutError {
    pub missing: Vec<String>,
    pub present: Vec<String>,
    pub detail: Option<String>,
}

/// What a header scan found missing, and its notes.
#[derive(Default)]
struct Found {
    missing: Vec<String>,
    notes: Vec<String>,
    detail: Option<String>,
}

impl Found {
    fn lacks(&mut self, name: &str) -> Option<usize> {
        self.missing.push(name.into());
        None
    }
}

/// `s_v`, else `v_vehicle`.
fn travel(find: &impl Fn(&str) -> Option<usize>, f: &mut Found) -> Option<Travel> {
    match (find(S_V), find(V_VEHICLE)) {
        (Some(i), v) => {
            if v.is_some() {
                f.notes.push(format!("`{V_VEHICLE}` ignored: `{S_V}` is logged"));
            }
            Some(Travel::Position(i))
        }
        (None, Some(i)) => Some(Travel::Velocity(i)),
        (None, None) => f.lacks(&format!("{S_V} (or {V_VEHICLE})")).map(Travel::Position),
    }
}

/// `f_lift` and `f_tilt`, else the four pressures; a partial set names what it lacks.
fn forces(find: &impl Fn(&str) -> Option<usize>, f: &mut Found) -> Option<Forces> {
    let fl = [find(F_LIFT), find(F_TILT)];
    let pr: Vec<Option<usize>> = PRESSURES.iter().flatten().map(|n| find(n)).collect();
    let have_p = pr.iter().any(|p| p.is_some());
    if let [Some(a), Some(b)] = fl {
        if have_p {
            f.notes.push("pressure columns ignored: `f_lift`, `f_tilt` are logged".into());
        }
        return Some(Forces::Direct([a, b]));
    }
    if let [Some(a), Some(b), Some(c), Some(d)] = pr[..] {
        if fl.iter().any(|x| x.is_some()) {
            f.notes.push("a lone force column ignored: using the pressure columns".into());
        }
        return Some(Forces::Pressures([[a, b], [c, d]]));
    }
    if have_p {
        for (n, _) in PRESSURES.iter().flatten().zip(&pr).filter(|(_, p)| p.is_none()) {
            f.lacks(n);
        }
    } else {
        let four = PRESSURES.iter().flatten().copied().collect::<Vec<_>>().join(", ");
        for (n, _) in [F_LIFT, F_TILT].iter().zip(fl).filter(|(_, x)| x.is_none()) {
            f.lacks(&format!("{n} (or the four pressures {four})"));
        }
    }
    None
}

/// The derivative column pairs that are logged (a lone one of a pair is missing its mate).
fn given(find: &impl Fn(&str) -> Option<usize>, travel: Option<Travel>, f: &mut Found) -> [Option<[usize; 2]>; 3] {
    let mut given = [None; 3];
    for (c, [d1, d2]) in DERIVATIVES.iter().enumerate() {
        match (find(d1), find(d2)) {
            (Some(_), Some(_)) if c == 0 && matches!(travel, Some(Travel::Velocity(_))) => {
                f.notes.push(format!("`{d1}`, `{d2}` ignored: the travel is `{V_VEHICLE}`"));
            }
            (Some(a), Some(b)) => given[c] = Some([a, b]),
            (None, None) => {}
            (a, _) => {
                let (has, lacks) = if a.is_some() { (d1, d2) } else { (d2, d1) };
                f.lacks(lacks);
                f.detail = Some(format!(
                    "derivative columns come in pairs: `{has}` is present, so `{lacks}` is needed (or drop both to estimate them)"
                ));
            }
        }
    }
    given
}

impl Layout {
    /// The layout of a header (CSV) or of a table's column names (Parquet, Python).
    pub fn from_headers<S: AsRef<str>>(h: &[S]) -> Result<Layout, LayoutError> {
        let headers: Vec<String> = h.iter().map(|s| s.as_ref().trim().to_string()).collect();
        let find = |name: &str| headers.iter().position(|x| x == name);
        let mut found = Found::default();
        let t = find(T).or_else(|| found.lacks(T));
        let travel = travel(&find, &mut found);
        let lengths = [L_LIFT, L_TILT].map(|name| find(name).or_else(|| found.lacks(name)).unwrap_or(0));
        let forces = forces(&find, &mut found);
        let given = given(&find, travel, &mut found);
        let Found { missing, notes, detail } = found;
        if !missing.is_empty() {
            return Err(LayoutError {
                missing,
                present: headers,
                detail,
            });
        }
        Ok(Layout {
            t: t.unwrap_or(0),
            travel: travel.unwrap_or(Travel::Position(0)),
            lengths,
            given,
            forces: forces.unwrap_or(Forces::Direct([0, 0])),
            phi0: find(PHI0),
            phi_r: find(PHI_R),
            headers,
            notes,
        })
    }

    /// The column indices the rows are read from (a columnar source decodes only these).
    pub fn used_columns(&self) -> Vec<usize> {
        let mut u = vec![self.t, self.lengths[0], self.lengths[1]];
        u.push(match self.travel {
            Travel::Position(i) | Travel::Velocity(i) => i,
        });
        match self.forces {
            Forces::Direct(f) => u.extend(f),
            Forces::Pressures(p) => u.extend(p.into_iter().flatten()),
        }
        u.extend(self.given.iter().flatten().flatten());
        u.extend(self.phi0.iter().chain(self.phi_r.iter()));
        u.sort_unstable();
        u.dedup();
        u
    }

    /// Whether any drive channel's derivatives must be estimated.
    pub fn needs_filter(&self) -> bool {
        self.given.iter().any(|g| g.is_none())
    }
}

/// The cylinder areas that turn pressures into forces.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Areas {
    /// [cylinder][head, rod] total areas of all `count` cylinders, m².
    pub a: [[f64; 2]; 2],
}

impl Areas {
    pub fn from_spec(spec: &linkgen_spec::Spec) -> Option<Self> {
        let c = spec.drive_cylinders();
        (c.len() == 2).then(|| Areas {
            a: [[c[0].head_area(), c[0].rod_area()], [c[1].head_area(), c[1].rod_area()]],
        })
    }

    /// F = p_head A_head − p_rod A_rod, N (pressures in Pa).
    pub fn force(&self, cyl: usize, p_head: f64, p_rod: f64) -> f64 {
        p_head * self.a[cyl][0] - p_rod * self.a[cyl][1]
    }

    /// The force's σ for independent pressure noise σ_p (Pa) on both chambers.
    pub fn force_sd(&self, cyl: usize, sigma_p: f64) -> f64 {
        sigma_p * self.a[cyl][0].hypot(self.a[cyl][1])
    }
}

/// A cell that does not hold a finite number.
#[derive(Debug, Clone, PartialEq)]
pub struct CellError {
    pub column: &'static str,
    pub value: String,
}

/// One parsed data row (before the derivative filter).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Row {
    pub line: u64,
    pub t: f64,
    /// The filtered channels: s_v (or v_vehicle), l_lift, l_tilt.
    pub y: [f64; 3],
    /// Given (first, second) derivatives per channel (zeros when not logged).
    pub given: [[f64; 2]; 3],
    pub f: [f64; 2],
    pub phi0: f64,
    pub phi_r: f64,
    /// s_v: as logged, or integrated from v_vehicle.
    pub s: f64,
}

/// Column names by role, for messages (static, so statuses stay `Copy`).
fn column_name(layout: &Layout, idx: usize) -> &'static str {
    const ALL: [&str; 19] = [
        T,
        S_V,
        V_VEHICLE,
        L_LIFT,
        L_TILT,
        F_LIFT,
        F_TILT,
        P_LIFT_HEAD,
        P_LIFT_ROD,
        P_TILT_HEAD,
        P_TILT_ROD,
        PHI0,
        PHI_R,
        "s_v_dot",
        "s_v_ddot",
        "l_lift_dot",
        "l_lift_ddot",
        "l_tilt_dot",
        "l_tilt_ddot",
    ];
    let h = layout.headers.get(idx).map(String::as_str).unwrap_or("");
    ALL.iter().copied().find(|n| *n == h).unwrap_or("?")
}

/// How a position in a log is named in messages: CSV lines count the header
/// as line 1; a table (Parquet, Python columns) counts its rows from 1.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Locus {
    Line,
    Row,
}

impl std::fmt::Display for Locus {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Locus::Line => "line",
            Locus::Row => "row",
        })
    }
}

/// One row of a log, whatever its source: a CSV record, or a row of named
/// columns (Parquet, Python). The checks and the parsing only see this.
pub trait Cells {
    /// The cell's finite number, if it holds one.
    fn number(&self, idx: usize) -> Option<f64>;
    /// The cell as written (for messages): its text, `NaN`, `inf` or `null`.
    fn text(&self, idx: usize) -> String;
}

impl Cells for ByteRecord {
    #[inline]
    fn number(&self, idx: usize) -> Option<f64> {
        let b = self.get(idx)?;
        let s = std::str::from_utf8(b).ok()?;
        // A cell that starts and ends in a visible ASCII character has nothing to trim
        // (the common case: skips the Unicode whitespace test at both ends).
        let bare = |c: Option<&u8>| c.is_some_and(u8::is_ascii_graphic);
        let s = if bare(b.first()) && bare(b.last()) { s } else { s.trim() };
        let v: f64 = s.parse().ok()?;
        v.is_finite().then_some(v)
    }

    fn text(&self, idx: usize) -> String {
        self.get(idx)
            .map(|b| String::from_utf8_lossy(b).into_owned())
            .unwrap_or_default()
    }
}

/// Defaults for the optional columns.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RowDefaults {
    pub phi0: f64,
    pub phi_r: f64,
    /// Pa per logged pressure unit (1 or 1e5 for bar).
    pub pressure_scale: f64,
}

impl Layout {
    /// The time cell alone (so a row with another bad cell keeps its time).
    pub fn time(&self, rec: &impl Cells) -> Result<f64, CellError> {
        rec.number(self.t).ok_or_else(|| self.cell_error(rec, self.t))
    }

    fn cell_error(&self, rec: &impl Cells, idx: usize) -> CellError {
        CellError {
            column: column_name(self, idx),
            value: rec.text(idx),
        }
    }

    /// Every other cell of the row (`s` is left 0: the travel integral is the filter's).
    pub fn values(
        &self,
        rec: &impl Cells,
        t: f64,
        line: u64,
        areas: &Areas,
        d: &RowDefaults,
    ) -> Result<Row, CellError> {
        let get = |idx: usize| rec.number(idx).ok_or_else(|| self.cell_error(rec, idx));
        let mut r = Row {
            line,
            t,
            ..Row::default()
        };
        r.y[0] = match self.travel {
            Travel::Position(i) | Travel::Velocity(i) => get(i)?,
        };
        r.y[1] = get(self.lengths[0])?;
        r.y[2] = get(self.lengths[1])?;
        for c in 0..3 {
            if let Some([a, b]) = self.given[c] {
                r.given[c] = [get(a)?, get(b)?];
            }
        }
        r.f = match self.forces {
            Forces::Direct([a, b]) => [get(a)?, get(b)?],
            Forces::Pressures(p) => {
                let mut f = [0.0; 2];
                for (k, [h, rod]) in p.into_iter().enumerate() {
                    f[k] = areas.force(k, get(h)? * d.pressure_scale, get(rod)? * d.pressure_scale);
                }
                f
            }
        };
        r.phi0 = match self.phi0 {
            Some(i) => get(i)?,
            None => d.phi0,
        };
        r.phi_r = match self.phi_r {
            Some(i) => get(i)?,
            None => d.phi_r,
        };
        if let Travel::Position(_) = self.travel {
            r.s = r.y[0];
        }
        Ok(r)
    }
}
