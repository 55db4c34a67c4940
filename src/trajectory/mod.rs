//! The validation run's inputs (Section 5 of Liang et al. 2023): the planned bucket-tip
//! path and attitude of Eqs. 43–44 with their exact first and second time derivatives,
//! and the "added force" on the bucket of Section 5.2.
//!
//! Everything here is a closed-form function of time; nothing depends on the mechanism.
//! The inverse kinematics that turns a [`TipTarget`] into s_v, l_lift, l_tilt lives
//! elsewhere.
//!
//! # The path (Eq. 43 and the first three lines of Eq. 44)
//!
//! The "Cartesian curve" is the cardioid ρ = ζ(1 − sin θ) in polar form, and
//!
//! ```text
//! x = ζ(1 − sin θ) cos θ + x0
//! y = ζ(1 − sin θ) sin θ + 2ζ + y0
//! θ(t) = 3π/2 − 2π t / t_max
//! ```
//!
//! At t = 0, θ = 3π/2, sin θ = −1, cos θ = 0, so ρ = 2ζ and
//! (x, y) = (2ζ·0 + x0, 2ζ·(−1) + 2ζ + y0) = (x0, y0): the start point is (x0, y0). It is the curve's lowest
//! point: y − y0 − 2ζ = ζ s(1 − s) with s = sin θ ∈ [−1, 1] is a concave parabola in s,
//! so its minimum over [−1, 1] is at an end, and f(−1) = −2ζ < f(1) = 0. The "+ 2ζ"
//! offset of Eq. 44 exists exactly to put that lowest point at (x0, y0).
//! θ decreases by 2π over [0, t_max], so the tip runs the curve once clockwise and
//! returns to the start (θ(t_max) = −π/2 ≡ 3π/2). At t_max/2, θ = π/2 and ρ = 0: the
//! cusp at (x0, y0 + 2ζ), the "centre point P_tip1" of the text.
//!
//! # The attitude (last line of Eq. 44, paper-notes §8)
//!
//! The flattened text reads "θ_Ptip = θ_Ptip1 θ_Ptip0 2t/t_max 1 2 + θ_Ptip1"; with the
//! lost minus signs restored that is
//!
//! ```text
//! θ_tip(t) = (θ_tip0 − θ_tip1)(2t/t_max − 1)² + θ_tip1
//! ```
//!
//! which starts at θ_tip0 (bucket bottom flat), reaches θ_tip1 at t_max/2 (where the
//! tip is at the centre point, as the text says) and returns to θ_tip0 at t_max. The
//! other sign, (θ_tip1 − θ_tip0)(…)², would start at 2θ_tip1 − θ_tip0 and contradict the
//! text's "rotates from the initial angle θ_tip0".
//!
//! # The added bucket force (Section 5.2, paper-notes §9 and §10)
//!
//! F_buck = ξ sin(πt) along φ_R. See [`LoadProfile`] and [`LoadParams::phi_r`] for the
//! two readings that had to be made.

mod load;
mod tip_path;

use thiserror::Error;

pub use load::{load_force, load_magnitude, LoadParams, LoadProfile};
pub use tip_path::{attitude, polar_angle, tip_target, TipTarget, TrajectoryParams};

/// Errors from invalid trajectory or load parameters.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum TrajectoryError {
    /// A load-profile name that is none of [`LoadProfile::NAMES`].
    #[error("unknown load profile `{given}`; valid names are: {}", LoadProfile::NAMES.join(", "))]
    UnknownLoadProfile { given: String },
    /// A parameter that must be finite and strictly positive is not.
    #[error("{name} must be finite and > 0, got {value}")]
    NotPositive { name: &'static str, value: f64 },
    /// A parameter that must be finite is not.
    #[error("{name} must be finite, got {value}")]
    NotFinite { name: &'static str, value: f64 },
}

fn positive(name: &'static str, value: f64) -> Result<(), TrajectoryError> {
    if value.is_finite() && value > 0.0 {
        Ok(())
    } else {
        Err(TrajectoryError::NotPositive { name, value })
    }
}

fn finite(name: &'static str, value: f64) -> Result<(), TrajectoryError> {
    if value.is_finite() {
        Ok(())
    } else {
        Err(TrajectoryError::NotFinite { name, value })
    }
}

/// `n` evenly spaced times on [0, t_max], both ends included (the last one is exactly
/// t_max). n = 0 gives an empty vector and n = 1 gives `[0.0]`.
pub fn sample_times(t_max: f64, n: usize) -> Vec<f64> {
    match n {
        0 => Vec::new(),
        1 => vec![0.0],
        _ => {
            let last = (n - 1) as f64;
            (0..n)
                .map(|i| if i == n - 1 { t_max } else { t_max * i as f64 / last })
                .collect()
        }
    }
}

/// Parses an angle given on a command line or in a spec: rad (`4.18879`), multiples of pi (`4pi/3`, `-pi/2`) or degrees (`240deg`).
pub fn parse_angle(s: &str) -> Result<f64, String> {
    let t = s.trim().to_ascii_lowercase().replace(' ', "");
    let bad = || format!("`{s}` is not an angle (examples: 4.18879, 4pi/3, 3*pi/2, 240deg)");
    let v = if let Some(deg) = t.strip_suffix("deg") {
        deg.parse::<f64>().map_err(|_| bad())?.to_radians()
    } else if let Some(i) = t.find("pi") {
        let (k, rest) = t.split_at(i);
        let k = k.strip_suffix('*').unwrap_or(k);
        let k = match k {
            "" | "+" => 1.0,
            "-" => -1.0,
            k => k.parse::<f64>().map_err(|_| bad())?,
        };
        let d = match &rest[2..] {
            "" => 1.0,
            r => r.strip_prefix('/').ok_or_else(bad)?.parse::<f64>().map_err(|_| bad())?,
        };
        k * std::f64::consts::PI / d
    } else {
        t.parse::<f64>().map_err(|_| bad())?
    };
    v.is_finite().then_some(v).ok_or_else(bad)
}

#[cfg(test)]
mod tests;
