//! Number and angle formatting shared by the report and the claim table.

use std::f64::consts::PI;

// ------------------------------------------------------------------ formatting

/// An angle in rad with degrees, and as a multiple of π/6 when it is one.
pub(super) fn fmt_angle(a: f64) -> String {
    let k = a / (PI / 6.0);
    let frac = if (k - k.round()).abs() < 1e-9 && k.round() != 0.0 {
        let (mut num, mut den) = (k.round() as i64, 6_i64);
        let g = gcd(num.unsigned_abs(), den as u64) as i64;
        num /= g;
        den /= g;
        let n = match num {
            1 => String::new(),
            -1 => "-".into(),
            n => n.to_string(),
        };
        if den == 1 {
            format!(" = {n}π")
        } else {
            format!(" = {n}π/{den}")
        }
    } else {
        String::new()
    };
    format!("{a:.6} rad ({:.2}°{frac})", a.to_degrees())
}

pub(super) fn gcd(a: u64, b: u64) -> u64 {
    if b == 0 {
        a.max(1)
    } else {
        gcd(b, a % b)
    }
}

/// A value in N with two decimals (scientific when tiny), like Table 1.
pub(super) fn fmt_n(v: f64) -> String {
    if v.is_finite() && v != 0.0 && v.abs() < 0.01 {
        format!("{v:.2e}")
    } else {
        format!("{v:.2}")
    }
}

pub(super) fn fmt_ratio(r: f64) -> String {
    if r.is_finite() {
        format!("{:.2} %", 100.0 * r)
    } else {
        format!("{r}")
    }
}

pub(super) fn verdict(met: bool) -> &'static str {
    if met {
        "met"
    } else {
        "**not met**"
    }
}
