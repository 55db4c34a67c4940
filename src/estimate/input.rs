//! The input log's columns (see docs/estimate.md) and the parsing of one row.

use csv::{ByteRecord, StringRecord};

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
pub fn duplicate_column(h: &StringRecord) -> Option<(String, usize, usize)> {
    let names: Vec<&str> = h.iter().map(str::trim).collect();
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

impl Layout {
    pub fn from_headers(h: &StringRecord) -> Result<Layout, LayoutError> {
        let headers: Vec<String> = h.iter().map(|s| s.trim().to_string()).collect();
        let find = |name: &str| headers.iter().position(|x| x == name);
        let mut missing: Vec<String> = Vec::new();
        let mut notes = Vec::new();
        let mut detail = None;
        let t = find(T);
        if t.is_none() {
            missing.push(T.into());
        }
        let travel = match (find(S_V), find(V_VEHICLE)) {
            (Some(i), v) => {
                if v.is_some() {
                    notes.push(format!("`{V_VEHICLE}` ignored: `{S_V}` is logged"));
                }
                Some(Travel::Position(i))
            }
            (None, Some(i)) => Some(Travel::Velocity(i)),
            (None, None) => {
                missing.push(format!("{S_V} (or {V_VEHICLE})"));
                None
            }
        };
        let mut lengths = [0; 2];
        for (k, name) in [L_LIFT, L_TILT].into_iter().enumerate() {
            match find(name) {
                Some(i) => lengths[k] = i,
                None => missing.push(name.into()),
            }
        }
        let fl = [find(F_LIFT), find(F_TILT)];
        let pr: Vec<Option<usize>> = PRESSURES.iter().flatten().map(|n| find(n)).collect();
        let forces = if let [Some(a), Some(b)] = fl {
            if pr.iter().any(|p| p.is_some()) {
                notes.push("pressure columns ignored: `f_lift`, `f_tilt` are logged".into());
            }
            Some(Forces::Direct([a, b]))
        } else if pr.iter().all(|p| p.is_some()) {
            if fl.iter().any(|f| f.is_some()) {
                notes.push("a lone force column ignored: using the pressure columns".into());
            }
            let p: Vec<usize> = pr.iter().map(|p| p.unwrap_or(0)).collect();
            Some(Forces::Pressures([[p[0], p[1]], [p[2], p[3]]]))
        } else {
            let have_p = pr.iter().any(|p| p.is_some());
            if have_p {
                for (n, p) in PRESSURES.iter().flatten().zip(&pr) {
                    if p.is_none() {
                        missing.push((*n).into());
                    }
                }
            } else {
                for (n, f) in [F_LIFT, F_TILT].iter().zip(fl) {
                    if f.is_none() {
                        missing.push(format!(
                            "{n} (or the four pressures {})",
                            PRESSURES.iter().flatten().copied().collect::<Vec<_>>().join(", ")
                        ));
                    }
                }
            }
            None
        };
        let mut given = [None; 3];
        for (c, [d1, d2]) in DERIVATIVES.iter().enumerate() {
            match (find(d1), find(d2)) {
                (Some(a), Some(b)) => {
                    if c == 0 && matches!(travel, Some(Travel::Velocity(_))) {
                        notes.push(format!("`{d1}`, `{d2}` ignored: the travel is `{V_VEHICLE}`"));
                    } else {
                        given[c] = Some([a, b]);
                    }
                }
                (None, None) => {}
                (a, _) => {
                    let (has, lacks) = if a.is_some() { (d1, d2) } else { (d2, d1) };
                    missing.push((*lacks).into());
                    detail = Some(format!(
                        "derivative columns come in pairs: `{has}` is present, so `{lacks}` is needed (or drop both to estimate them)"
                    ));
                }
            }
        }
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

#[inline]
fn cell(rec: &ByteRecord, idx: usize) -> Option<f64> {
    let b = rec.get(idx)?;
    let s = std::str::from_utf8(b).ok()?.trim();
    let v: f64 = s.parse().ok()?;
    v.is_finite().then_some(v)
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
    pub fn time(&self, rec: &ByteRecord) -> Result<f64, CellError> {
        cell(rec, self.t).ok_or_else(|| self.cell_error(rec, self.t))
    }

    fn cell_error(&self, rec: &ByteRecord, idx: usize) -> CellError {
        let value = rec
            .get(idx)
            .map(|b| String::from_utf8_lossy(b).into_owned())
            .unwrap_or_default();
        CellError {
            column: column_name(self, idx),
            value,
        }
    }

    /// Every other cell of the row (`s` is left 0: the travel integral is the filter's).
    pub fn values(
        &self,
        rec: &ByteRecord,
        t: f64,
        line: u64,
        areas: &Areas,
        d: &RowDefaults,
    ) -> Result<Row, CellError> {
        let get = |idx: usize| cell(rec, idx).ok_or_else(|| self.cell_error(rec, idx));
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
