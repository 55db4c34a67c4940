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

use std::f64::consts::PI;
use std::fmt;
use std::str::FromStr;

use serde::{Deserialize, Serialize};
use thiserror::Error;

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

/// Parameters of the planned tip path and attitude (Eq. 44). Angles in rad, lengths in m,
/// time in s, all in the ground frame O0x0y0.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct TrajectoryParams {
    /// ζ, the cardioid's characteristic coefficient (m). The paper sets 1.
    pub zeta: f64,
    /// t_max, the duration of one cycle (s). The paper sets 10.
    pub t_max: f64,
    /// θ_tip1, the attitude reached at t_max/2 (rad). The paper sets 0.6.
    pub attitude_peak: f64,
    /// θ_tip0, the attitude at t = 0 and t = t_max (rad); 0 means bucket bottom flat.
    pub attitude_start: f64,
    /// (x0, y0), the start point P_tip0: the lowest point of the cardioid (m).
    pub start: [f64; 2],
}

impl Default for TrajectoryParams {
    /// The values of Section 5.1: ζ = 1 m, t_max = 10 s, θ_tip1 = 0.6 rad, θ_tip0 = 0.
    /// The paper gives no (x0, y0) (it depends on the prototype's initial pose); the
    /// default is the origin and callers are expected to set it.
    fn default() -> Self {
        Self {
            zeta: 1.0,
            t_max: 10.0,
            attitude_peak: 0.6,
            attitude_start: 0.0,
            start: [0.0, 0.0],
        }
    }
}

impl TrajectoryParams {
    /// Checks that ζ and t_max are finite and positive and the rest finite, so that
    /// [`tip_target`] returns finite values for every finite t.
    pub fn validate(&self) -> Result<(), TrajectoryError> {
        positive("zeta", self.zeta)?;
        positive("t_max", self.t_max)?;
        finite("attitude_peak", self.attitude_peak)?;
        finite("attitude_start", self.attitude_start)?;
        finite("start[0]", self.start[0])?;
        finite("start[1]", self.start[1])
    }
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

/// The planned state of the bucket tip at time t (Eq. 44) and its exact time derivatives.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct TipTarget {
    /// Time (s).
    pub t: f64,
    /// (x, y) of P_tip in O0x0y0 (m).
    pub pos: [f64; 2],
    /// d/dt of `pos` (m/s).
    pub vel: [f64; 2],
    /// d²/dt² of `pos` (m/s²).
    pub acc: [f64; 2],
    /// θ_tip, the bucket attitude (rad).
    pub attitude: f64,
    /// dθ_tip/dt (rad/s).
    pub attitude_rate: f64,
    /// d²θ_tip/dt² (rad/s²).
    pub attitude_acc: f64,
}

/// The planned tip state at time t (Eq. 44), with analytic derivatives.
///
/// The polar angle θ is linear in t (θ̇ = −2π/t_max, θ̈ = 0), so by the chain rule
/// ṗ = θ̇ dp/dθ and p̈ = θ̇² d²p/dθ². Call [`TrajectoryParams::validate`] first: with
/// t_max ≤ 0 the result is not finite (but nothing panics). t outside [0, t_max] simply
/// continues the periodic path and the attitude parabola.
pub fn tip_target(p: &TrajectoryParams, t: f64) -> TipTarget {
    let theta = polar_angle(p.t_max, t);
    let w = polar_rate(p.t_max);
    let rel = cardioid(p.zeta, theta);
    let d1 = cardioid_d1(p.zeta, theta);
    let d2 = cardioid_d2(p.zeta, theta);
    TipTarget {
        t,
        pos: [rel[0] + p.start[0], rel[1] + p.start[1]],
        vel: [w * d1[0], w * d1[1]],
        acc: [w * w * d2[0], w * w * d2[1]],
        attitude: attitude(p, t),
        attitude_rate: attitude_rate(p, t),
        attitude_acc: attitude_acc(p),
    }
}

/// θ(t) = 3π/2 − 2πt/t_max (Eq. 44, third line).
pub fn polar_angle(t_max: f64, t: f64) -> f64 {
    1.5 * PI - 2.0 * PI * t / t_max
}

/// θ̇ = −2π/t_max: negative, i.e. the tip runs clockwise.
fn polar_rate(t_max: f64) -> f64 {
    -2.0 * PI / t_max
}

/// The tip relative to (x0, y0) (Eq. 44, first two lines):
/// (ζ(1 − sin θ) cos θ, ζ(1 − sin θ) sin θ + 2ζ).
fn cardioid(zeta: f64, theta: f64) -> [f64; 2] {
    let (s, c) = theta.sin_cos();
    let rho = zeta * (1.0 - s); // Eq. 43
    [rho * c, rho * s + 2.0 * zeta]
}

/// d/dθ of [`cardioid`]:
/// x' = −ζ(cos²θ + sin θ − sin²θ) = −ζ(cos 2θ + sin θ),
/// y' = ζ(cos θ − 2 sin θ cos θ) = ζ(cos θ − sin 2θ).
fn cardioid_d1(zeta: f64, theta: f64) -> [f64; 2] {
    let (s, c) = theta.sin_cos();
    let (s2, c2) = (2.0 * theta).sin_cos();
    [-zeta * (c2 + s), zeta * (c - s2)]
}

/// d²/dθ² of [`cardioid`]: x'' = ζ(2 sin 2θ − cos θ), y'' = −ζ(sin θ + 2 cos 2θ).
fn cardioid_d2(zeta: f64, theta: f64) -> [f64; 2] {
    let (s, c) = theta.sin_cos();
    let (s2, c2) = (2.0 * theta).sin_cos();
    [zeta * (2.0 * s2 - c), -zeta * (s + 2.0 * c2)]
}

/// u = 2t/t_max − 1, running from −1 to 1 over the cycle.
fn attitude_phase(t_max: f64, t: f64) -> f64 {
    2.0 * t / t_max - 1.0
}

/// θ_tip(t) = (θ_tip0 − θ_tip1)u² + θ_tip1 (Eq. 44, last line, as read in the module doc).
pub fn attitude(p: &TrajectoryParams, t: f64) -> f64 {
    let u = attitude_phase(p.t_max, t);
    (p.attitude_start - p.attitude_peak) * u * u + p.attitude_peak
}

/// dθ_tip/dt = 2(θ_tip0 − θ_tip1)u · du/dt with du/dt = 2/t_max.
fn attitude_rate(p: &TrajectoryParams, t: f64) -> f64 {
    let u = attitude_phase(p.t_max, t);
    4.0 * (p.attitude_start - p.attitude_peak) * u / p.t_max
}

/// d²θ_tip/dt² = 8(θ_tip0 − θ_tip1)/t_max², constant.
fn attitude_acc(p: &TrajectoryParams) -> f64 {
    8.0 * (p.attitude_start - p.attitude_peak) / (p.t_max * p.t_max)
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

/// The time law of the added bucket force's magnitude (Section 5.2).
///
/// paper-notes §10: the printed law "ξ sin(πt)" swings between ±ξ with a 2 s
/// period (five periods in t_max = 10 s), while the text also says the force "changes
/// sinusoidally from 0 kN to 50 kN", which fits ξ sin(πt/t_max) (0 → ξ at t_max/2 → 0).
/// Both are offered; the report must say which one it used.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub enum LoadProfile {
    /// F = ξ sin(πt), as printed in Section 5.2 ("sin_pi_t").
    #[default]
    #[serde(rename = "sin_pi_t")]
    SinPiT,
    /// F = ξ sin(πt/t_max), the "from 0 kN to 50 kN" reading ("sin_pi_t_over_tmax").
    #[serde(rename = "sin_pi_t_over_tmax")]
    SinPiTOverTmax,
    /// F = ξ, a constant load, for tests and statics checks ("constant").
    #[serde(rename = "constant")]
    Constant,
}

impl LoadProfile {
    /// The accepted names, in the order of the variants.
    pub const NAMES: [&'static str; 3] = ["sin_pi_t", "sin_pi_t_over_tmax", "constant"];

    /// The name that [`FromStr`] accepts for this profile.
    pub fn name(self) -> &'static str {
        match self {
            LoadProfile::SinPiT => Self::NAMES[0],
            LoadProfile::SinPiTOverTmax => Self::NAMES[1],
            LoadProfile::Constant => Self::NAMES[2],
        }
    }

    /// The law as a formula, for report text.
    pub fn formula(self) -> &'static str {
        match self {
            LoadProfile::SinPiT => "F = ξ sin(πt)",
            LoadProfile::SinPiTOverTmax => "F = ξ sin(πt/t_max)",
            LoadProfile::Constant => "F = ξ",
        }
    }
}

impl fmt::Display for LoadProfile {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for LoadProfile {
    type Err = TrajectoryError;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s.trim() {
            "sin_pi_t" => Ok(LoadProfile::SinPiT),
            "sin_pi_t_over_tmax" => Ok(LoadProfile::SinPiTOverTmax),
            "constant" => Ok(LoadProfile::Constant),
            other => Err(TrajectoryError::UnknownLoadProfile {
                given: other.to_string(),
            }),
        }
    }
}

/// The added bucket force of Section 5.2: magnitude law and direction.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct LoadParams {
    /// ξ, the characteristic coefficient (N). The paper sets 50 kN.
    pub xi: f64,
    /// The magnitude's time law.
    pub profile: LoadProfile,
    /// φ_R, the force's direction from the +x0 axis (rad, counter-clockwise).
    ///
    /// paper-notes §9: the text prints φ_R = 3π/2 (straight down), which makes
    /// F_buck,x0 identically zero, yet Table 1 lists non-zero x errors whose ratio to the
    /// y errors is tan 30° in all eight pairs. So the paper's simulation applied the force
    /// at 60° from the x0 axis; the default is 4π/3 (down and backward, like digging
    /// resistance). 5π/3 would fit Table 1 equally well.
    pub phi_r: f64,
}

impl Default for LoadParams {
    fn default() -> Self {
        Self {
            xi: 50e3,
            profile: LoadProfile::SinPiT,
            phi_r: 4.0 * PI / 3.0,
        }
    }
}

impl LoadParams {
    /// Checks that ξ and φ_R are finite.
    pub fn validate(&self) -> Result<(), TrajectoryError> {
        finite("xi", self.xi)?;
        finite("phi_r", self.phi_r)
    }
}

/// The signed magnitude F(t) of the added force under `p.profile` (N).
pub fn load_magnitude(p: &LoadParams, t: f64, t_max: f64) -> f64 {
    match p.profile {
        LoadProfile::SinPiT => p.xi * (PI * t).sin(),
        LoadProfile::SinPiTOverTmax => p.xi * (PI * t / t_max).sin(),
        LoadProfile::Constant => p.xi,
    }
}

/// (F_buck,x0, F_buck,y0) = F(t)(cos φ_R, sin φ_R) in the ground frame (N).
pub fn load_force(p: &LoadParams, t: f64, t_max: f64) -> [f64; 2] {
    let f = load_magnitude(p, t, t_max);
    let (s, c) = p.phi_r.sin_cos();
    [f * c, f * s]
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
mod tests {

    #[test]
    fn angles_parse() {
        use std::f64::consts::PI;
        assert_eq!(parse_angle("0.6").unwrap(), 0.6);
        assert!((parse_angle("4pi/3").unwrap() - 4.0 * PI / 3.0).abs() < 1e-15);
        assert!((parse_angle("3*pi/2").unwrap() - 1.5 * PI).abs() < 1e-15);
        assert!((parse_angle("-pi/2").unwrap() + 0.5 * PI).abs() < 1e-15);
        assert!((parse_angle("pi").unwrap() - PI).abs() < 1e-15);
        assert!((parse_angle("240deg").unwrap() - 4.0 * PI / 3.0).abs() < 1e-12);
        assert!(parse_angle("four").is_err());
        assert!(parse_angle("pi/x").is_err());
        assert!(parse_angle("inf").is_err());
    }
    use super::*;

    fn params() -> TrajectoryParams {
        TrajectoryParams {
            start: [3.2, -0.4],
            ..TrajectoryParams::default()
        }
    }

    fn close(a: f64, b: f64, tol: f64) -> bool {
        (a - b).abs() <= tol
    }

    /// Times spread over the cycle, including both ends and the cusp at t_max/2.
    fn probe_times(t_max: f64) -> Vec<f64> {
        let mut ts = sample_times(t_max, 41);
        ts.extend([0.123, 4.999, 5.0, 7.77]);
        ts
    }

    /// Velocity and attitude rate against central differences of position/attitude.
    ///
    /// Central difference error is h²/6·|f'''| (truncation) + ε|f|/h (rounding). Here
    /// |d³p/dθ³| ≤ 5ζ (e.g. x''' = ζ(4 cos 2θ + sin θ)) and |θ̇| = 2π/10, so
    /// |d³p/dt³| ≤ 5·0.25 ≈ 1.3 and with h = 1e-4 s truncation ≤ 2.1e-9; rounding is
    /// ≈ 2.2e-16·5/1e-4 ≈ 1e-11 (|p| ≤ 5 m). The attitude is quadratic, so exact but for
    /// rounding. A 1e-7 bound is safe and far below a wrong-sign or wrong-factor error
    /// (≥ 1e-2).
    #[test]
    fn velocity_matches_central_difference() {
        let p = params();
        let h = 1e-4;
        for t in probe_times(p.t_max) {
            let a = tip_target(&p, t);
            let plus = tip_target(&p, t + h);
            let minus = tip_target(&p, t - h);
            for k in 0..2 {
                let fd = (plus.pos[k] - minus.pos[k]) / (2.0 * h);
                assert!(close(a.vel[k], fd, 1e-7), "t={t} k={k}: {} vs {fd}", a.vel[k]);
            }
            let fd = (plus.attitude - minus.attitude) / (2.0 * h);
            assert!(close(a.attitude_rate, fd, 1e-7), "t={t}: attitude rate");
        }
    }

    /// Accelerations against the second central difference of position.
    ///
    /// Error h²/12·|f''''| + 4ε|f|/h². |d⁴p/dθ⁴| ≤ 9ζ, so |d⁴p/dt⁴| ≤ 9·θ̇⁴ ≈ 1.4 and
    /// h = 1e-3 s gives truncation ≈ 1.2e-7; rounding ≈ 4·2.2e-16·5/1e-6 ≈ 4.4e-9:
    /// bound 1e-6.
    #[test]
    fn acceleration_matches_second_difference() {
        let p = params();
        let h = 1e-3;
        for t in probe_times(p.t_max) {
            let a = tip_target(&p, t);
            let plus = tip_target(&p, t + h);
            let minus = tip_target(&p, t - h);
            for k in 0..2 {
                let fd = (plus.pos[k] - 2.0 * a.pos[k] + minus.pos[k]) / (h * h);
                assert!(close(a.acc[k], fd, 1e-6), "t={t} k={k}: {} vs {fd}", a.acc[k]);
            }
            let fd = (plus.attitude - 2.0 * a.attitude + minus.attitude) / (h * h);
            assert!(close(a.attitude_acc, fd, 1e-6), "t={t}: attitude acc");
        }
    }

    /// Acceleration against the central difference of the analytic velocity (h = 1e-4,
    /// same error budget as the velocity test).
    #[test]
    fn acceleration_matches_difference_of_velocity() {
        let p = params();
        let h = 1e-4;
        for t in probe_times(p.t_max) {
            let a = tip_target(&p, t);
            let plus = tip_target(&p, t + h);
            let minus = tip_target(&p, t - h);
            for k in 0..2 {
                let fd = (plus.vel[k] - minus.vel[k]) / (2.0 * h);
                assert!(close(a.acc[k], fd, 1e-7), "t={t} k={k}");
            }
            let fd = (plus.attitude_rate - minus.attitude_rate) / (2.0 * h);
            assert!(close(a.attitude_acc, fd, 1e-7), "t={t}: attitude acc");
        }
    }

    #[test]
    fn starts_at_start_point() {
        let p = params();
        let a = tip_target(&p, 0.0);
        assert!(close(a.pos[0], p.start[0], 1e-12) && close(a.pos[1], p.start[1], 1e-12));
        assert_eq!(a.attitude, p.attitude_start);
    }

    #[test]
    fn returns_to_start_at_t_max() {
        let p = params();
        let a = tip_target(&p, p.t_max);
        assert!(close(a.pos[0], p.start[0], 1e-12) && close(a.pos[1], p.start[1], 1e-12));
        assert!(close(a.attitude, p.attitude_start, 1e-15));
    }

    /// The start is the lowest point of the curve, and the cusp (x0, y0 + 2ζ) is reached
    /// at t_max/2.
    #[test]
    fn start_is_lowest_point_and_cusp_at_half_cycle() {
        let p = params();
        for t in sample_times(p.t_max, 1001) {
            assert!(tip_target(&p, t).pos[1] >= p.start[1] - 1e-12, "t={t}");
        }
        let mid = tip_target(&p, p.t_max / 2.0);
        assert!(close(mid.pos[0], p.start[0], 1e-12));
        assert!(close(mid.pos[1], p.start[1] + 2.0 * p.zeta, 1e-12));
    }

    /// Clockwise: the shoelace signed area of the closed sampled path is negative, and
    /// its magnitude is the cardioid's area 3πζ²/2.
    #[test]
    fn runs_clockwise_once() {
        let p = params();
        let pts: Vec<[f64; 2]> = sample_times(p.t_max, 4001)
            .into_iter()
            .map(|t| tip_target(&p, t).pos)
            .collect();
        let area: f64 = pts
            .windows(2)
            .map(|w| w[0][0] * w[1][1] - w[1][0] * w[0][1])
            .sum::<f64>()
            / 2.0;
        let expected = -1.5 * PI * p.zeta * p.zeta;
        assert!(close(area, expected, 1e-5), "area {area} vs {expected}");
    }

    #[test]
    fn attitude_peaks_at_half_cycle() {
        let p = params();
        let mid = tip_target(&p, p.t_max / 2.0);
        assert_eq!(mid.attitude, p.attitude_peak);
        assert_eq!(mid.attitude_rate, 0.0);
        for t in sample_times(p.t_max, 101) {
            assert!(attitude(&p, t) <= p.attitude_peak + 1e-15);
        }
    }

    #[test]
    fn sample_times_cover_both_ends() {
        assert!(sample_times(10.0, 0).is_empty());
        assert_eq!(sample_times(10.0, 1), vec![0.0]);
        let ts = sample_times(10.0, 1001);
        assert_eq!(ts.len(), 1001);
        assert_eq!(ts[0], 0.0);
        assert_eq!(ts[1000], 10.0);
        assert!(close(ts[500], 5.0, 1e-12));
        assert!(ts.windows(2).all(|w| w[1] > w[0]));
    }

    #[test]
    fn validate_rejects_bad_params() {
        assert!(TrajectoryParams::default().validate().is_ok());
        let bad = TrajectoryParams {
            t_max: 0.0,
            ..TrajectoryParams::default()
        };
        assert!(matches!(
            bad.validate(),
            Err(TrajectoryError::NotPositive { name: "t_max", .. })
        ));
        let bad = TrajectoryParams {
            start: [f64::NAN, 0.0],
            ..TrajectoryParams::default()
        };
        assert!(bad.validate().is_err());
        assert!(LoadParams::default().validate().is_ok());
    }

    #[test]
    fn load_straight_down_has_no_x_component() {
        let p = LoadParams {
            phi_r: 1.5 * PI,
            ..LoadParams::default()
        };
        for t in sample_times(10.0, 201) {
            let f = load_force(&p, t, 10.0);
            assert!(f[0].abs() <= 1e-9 * p.xi, "t={t}: {}", f[0]);
        }
        let f = load_force(&p, 0.5, 10.0);
        assert!(close(f[1], -p.xi, 1e-9 * p.xi));
    }

    /// The default 4π/3 direction: x/y = cot(4π/3) = 1/√3 = tan 30° (paper-notes §9).
    #[test]
    fn default_load_direction_ratio_is_tan_30() {
        let p = LoadParams::default();
        let f = load_force(&p, 0.5, 10.0);
        assert!(f[0] < 0.0 && f[1] < 0.0);
        assert!(close(f[0] / f[1], (PI / 6.0).tan(), 1e-12));
    }

    #[test]
    fn load_profiles() {
        let mut p = LoadParams {
            phi_r: 0.0,
            ..LoadParams::default()
        };
        assert!(close(load_magnitude(&p, 0.5, 10.0), 50e3, 1e-9));
        assert!(close(load_magnitude(&p, 1.5, 10.0), -50e3, 1e-9));
        p.profile = LoadProfile::SinPiTOverTmax;
        assert!(close(load_magnitude(&p, 5.0, 10.0), 50e3, 1e-9));
        assert!(load_magnitude(&p, 7.0, 10.0) > 0.0);
        assert!(close(load_magnitude(&p, 10.0, 10.0), 0.0, 1e-9));
        p.profile = LoadProfile::Constant;
        assert_eq!(load_force(&p, 3.3, 10.0), [50e3, 0.0]);
    }

    #[test]
    fn load_profile_parses_names_and_lists_them_on_error() {
        for name in LoadProfile::NAMES {
            let prof: LoadProfile = name.parse().unwrap();
            assert_eq!(prof.name(), name);
            assert_eq!(prof.to_string(), name);
        }
        let err = "sin".parse::<LoadProfile>().unwrap_err().to_string();
        assert!(err.contains("`sin`"), "{err}");
        for name in LoadProfile::NAMES {
            assert!(err.contains(name), "{err}");
        }
    }

    #[test]
    fn load_profile_serde_names_match_from_str() {
        for name in LoadProfile::NAMES {
            let prof: LoadProfile = serde_json::from_str(&format!("\"{name}\"")).unwrap();
            assert_eq!(prof.name(), name);
        }
    }
}
