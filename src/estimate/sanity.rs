//! Unit sanity of a log: per-row plausibility limits, and the log-wide evidence
//! that a whole column is off by a unit factor.
//!
//! Per row (a value beyond its limit makes the row `bad_input:<column>`, not estimated):
//! - a pressure, once converted to Pa, lies in [−1 bar, `--max-pressure`] (gauge
//!   pressure cannot be below vacuum; 700 bar is above any mobile hydraulics);
//! - a logged cylinder force F lies within what the cylinder can push or pull at
//!   those pressures: −(p_max·A_rod + 1 bar·A_head) ≤ F ≤ p_max·A_head + 1 bar·A_rod
//!   (F = p_head·A_head − p_rod·A_rod, the spec's bore, rod and count).
//!
//! Lengths outside the stroke are already `out_of_stroke:<cylinder>` rows.
//!
//! Over the whole log (the run fails, naming the likely cause):
//! - every pressure below 1 bar: the log is in bar (or kPa) read as Pa;
//! - with `--bar`, most rows above the limit but plausible as Pa: the log is in Pa;
//! - both cylinders' forces below what 1 bar on the head side gives: kN read as N;
//! - most rows out of stroke but inside it once divided by 1000 or 100: mm or cm.

use super::eval::Strokes;
use super::input::{Areas, Cells, Forces, Layout, Row, P_LIFT_HEAD, P_LIFT_ROD, P_TILT_HEAD, P_TILT_ROD};

/// 1 bar, Pa.
pub const BAR: f64 = 1e5;
/// The default `--max-pressure`, bar.
pub const DEFAULT_MAX_PRESSURE_BAR: f64 = 700.0;
/// Gauge pressure cannot be below vacuum.
const MIN_PRESSURE: f64 = -BAR;
const PRESSURE_NAMES: [[&str; 2]; 2] = [[P_LIFT_HEAD, P_LIFT_ROD], [P_TILT_HEAD, P_TILT_ROD]];
const FORCE_NAMES: [&str; 2] = [super::input::F_LIFT, super::input::F_TILT];
const LENGTH_NAMES: [&str; 2] = [super::input::L_LIFT, super::input::L_TILT];
/// Length units a log is likely in by mistake: (metres per unit, name).
const LENGTH_UNITS: [(f64, &str); 2] = [(1e-3, "mm"), (1e-2, "cm")];

/// One value beyond its plausibility limit.
#[derive(Debug, Clone, PartialEq)]
pub struct OutOfRange {
    pub column: &'static str,
    pub reason: String,
}

/// The per-row limits, from the spec's cylinders and `--max-pressure`.
#[derive(Debug, Clone)]
pub struct Limits {
    p_max: f64,
    /// [cylinder][min, max] force, N.
    force: [[f64; 2]; 2],
    strokes: [[f64; 2]; 2],
    pressure_scale: f64,
}

impl Limits {
    /// `max_pressure_bar`: the plausible pressure limit; `pressure_scale`: Pa per logged unit.
    pub fn new(areas: &Areas, strokes: &Strokes, max_pressure_bar: f64, pressure_scale: f64) -> Self {
        let p_max = max_pressure_bar * BAR;
        let force = std::array::from_fn(|k| {
            let [a_head, a_rod] = areas.a[k];
            [
                MIN_PRESSURE * a_head - p_max * a_rod,
                p_max * a_head - MIN_PRESSURE * a_rod,
            ]
        });
        Limits {
            p_max,
            force,
            strokes: strokes.range,
            pressure_scale,
        }
    }

    /// The first value of `row` beyond its limit; feeds `ev` with the row's magnitudes.
    pub fn check(&self, layout: &Layout, rec: &impl Cells, row: &Row, ev: &mut Evidence) -> Option<OutOfRange> {
        let mut first = None;
        match layout.forces {
            Forces::Pressures(p) => {
                let mut any_high = false;
                for (k, pair) in p.iter().enumerate() {
                    for (j, &idx) in pair.iter().enumerate() {
                        let v = rec.number(idx).unwrap_or(0.0) * self.pressure_scale;
                        ev.max_pressure = ev.max_pressure.max(v.abs());
                        any_high |= v > self.p_max;
                        if first.is_none() && !(MIN_PRESSURE..=self.p_max).contains(&v) {
                            first = Some(OutOfRange {
                                column: PRESSURE_NAMES[k][j],
                                reason: format!(
                                    "{v:e} Pa ({:.4} bar) is outside the plausible [-1, {}] bar",
                                    v / BAR,
                                    self.p_max / BAR
                                ),
                            });
                        }
                    }
                }
                ev.pressure_rows += 1;
                ev.high_pressure_rows += u64::from(any_high);
            }
            Forces::Direct(_) => {
                for k in 0..2 {
                    let f = row.f[k];
                    ev.max_force[k] = ev.max_force[k].max(f.abs());
                    let [lo, hi] = self.force[k];
                    if first.is_none() && !(lo..=hi).contains(&f) {
                        first = Some(OutOfRange {
                            column: FORCE_NAMES[k],
                            reason: format!(
                                "{f:e} N is beyond what the cylinder gives at {} bar: [{lo:.0}, {hi:.0}] N",
                                self.p_max / BAR
                            ),
                        });
                    }
                }
                ev.force_rows += 1;
            }
        }
        let l = [row.y[1], row.y[2]];
        let inside = |scale: f64| (0..2).all(|k| (self.strokes[k][0]..=self.strokes[k][1]).contains(&(l[k] * scale)));
        ev.rows += 1;
        ev.in_stroke_rows += u64::from(inside(1.0));
        for (u, (scale, _)) in LENGTH_UNITS.iter().enumerate() {
            ev.in_stroke_scaled[u] += u64::from(inside(*scale));
        }
        first
    }
}

/// Log-wide magnitudes, accumulated row by row by [`Limits::check`].
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Evidence {
    rows: u64,
    pressure_rows: u64,
    high_pressure_rows: u64,
    /// Largest |p| seen, Pa.
    max_pressure: f64,
    force_rows: u64,
    max_force: [f64; 2],
    in_stroke_rows: u64,
    in_stroke_scaled: [u64; 2],
}

impl Evidence {
    /// The likely unit mistake behind the whole log, if the evidence is overwhelming.
    pub fn diagnose(&self, limits: &Limits, areas: &Areas, bar: bool) -> Option<String> {
        let most = |n: u64, of: u64| of > 0 && 10 * n >= 9 * of;
        if self.pressure_rows > 0 && !bar && self.max_pressure > 0.0 && self.max_pressure < BAR {
            let unit = if self.max_pressure < 1e3 { "bar" } else { "kPa" };
            return Some(format!(
                "pressures look like {unit}: read as Pa, the largest is {:e} Pa = {:.5} bar, below any working \
                 hydraulics (a log entirely below 1 bar); pass --bar if they are in bar, or convert to Pa",
                self.max_pressure,
                self.max_pressure / BAR
            ));
        }
        // Pa read as bar is 1e5 too large: far beyond the limit, yet plausible once divided.
        let pa_as_bar = self.max_pressure > 1e3 * limits.p_max && self.max_pressure / BAR <= limits.p_max;
        if bar && most(self.high_pressure_rows, self.pressure_rows) && pa_as_bar {
            return Some(format!(
                "pressures look like Pa, not bar: with --bar {} of {} rows exceed {} bar; drop --bar",
                self.high_pressure_rows,
                self.pressure_rows,
                limits.p_max / BAR
            ));
        }
        if self.force_rows > 0 && (0..2).all(|k| self.max_force[k] < BAR * areas.a[k][0]) && self.max_force != [0.0; 2]
        {
            return Some(format!(
                "forces look like kN: the largest |{}| is {:.4e} N and |{}| {:.4e} N, less than 1 bar on the head \
                 sides gives ({:.0} N, {:.0} N); give the forces in N",
                FORCE_NAMES[0],
                self.max_force[0],
                FORCE_NAMES[1],
                self.max_force[1],
                BAR * areas.a[0][0],
                BAR * areas.a[1][0]
            ));
        }
        if most(self.rows - self.in_stroke_rows, self.rows) {
            for (u, (_, name)) in LENGTH_UNITS.iter().enumerate() {
                if most(self.in_stroke_scaled[u], self.rows) {
                    return Some(format!(
                        "lengths look like {name}: {} of {} rows have {} or {} outside the stroke, and {} are inside \
                         it in {name}; give the lengths in m",
                        self.rows - self.in_stroke_rows,
                        self.rows,
                        LENGTH_NAMES[0],
                        LENGTH_NAMES[1],
                        self.in_stroke_scaled[u]
                    ));
                }
            }
        }
        None
    }
}
