//! The added bucket force of Section 5.2: its time law and direction φ_R.

use std::f64::consts::PI;
use std::fmt;
use std::str::FromStr;

use serde::{Deserialize, Serialize};

use super::{finite, TrajectoryError};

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
