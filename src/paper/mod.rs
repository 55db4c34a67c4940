//! What belongs to the paper alone (Liang et al., Machines 2023, 11, 9): the numbers
//! it prints, for comparison beside ours. Which variants its claims compare, and with
//! which limits, is spec data (`[comparison]`); the runtime never names a model of
//! the paper outside this module.

use std::f64::consts::PI;

use crate::report::ErrorStats;
use crate::trajectory::LoadProfile;

/// The paper's Table 1 (N): per model, [F_vehicle, F_buck,x0, F_buck,y0] as
/// (error_avg, error_max). Liang et al. 2023, Section 5.2, Table 1 "Absolute error
/// comparison for each model"; the same numbers are quoted in the text below it.
pub const TABLE1: [(&str, [ErrorStats; 3]); 4] = [
    (
        "Model 1",
        [
            ErrorStats::new(11018.17, 29347.76),
            ErrorStats::new(1271.63, 4372.93),
            ErrorStats::new(2202.52, 7574.14),
        ],
    ),
    (
        "Model 2",
        [
            ErrorStats::new(11314.74, 27032.53),
            ErrorStats::new(322.52, 946.42),
            ErrorStats::new(558.62, 1639.25),
        ],
    ),
    (
        "Model 3",
        [
            ErrorStats::new(328.40, 748.03),
            ErrorStats::new(467.70, 1074.77),
            ErrorStats::new(810.08, 1861.56),
        ],
    ),
    (
        "Model N",
        [
            ErrorStats::new(55.72, 117.95),
            ErrorStats::new(23.26, 63.96),
            ErrorStats::new(40.30, 110.79),
        ],
    ),
];

/// The load direction printed in Section 5.2 (straight down), always run as well.
pub const PRINTED_PHI_R: f64 = 1.5 * PI;

/// Section 5.1's tip-path errors against ADAMS (m): x avg, x max, y avg, y max.
pub const KINEMATIC_ERRORS: [f64; 4] = [1.38e-4, 2.48e-4, 5.22e-5, 1.14e-4];

/// Why the main run's φ_R is not the printed one (docs/paper-notes.md §9).
pub const LOAD_DIRECTION_NOTE: &str = "Load direction: the paper prints φ_R = 3π/2 (straight down), which makes \
     F_buck,x0 ≡ 0 in every model, yet its Table 1 lists non-zero x0 errors whose ratio to the y0 errors is \
     tan 30° in all eight pairs; so its simulation applied the force at 60° from x0. The main run uses the \
     spec's φ_R (4π/3 by default, down and backward like digging resistance; docs/paper-notes.md §9); the \
     printed 3π/2 is run as well.";

/// Which reading of the printed load law the run used (docs/paper-notes.md §10).
pub fn load_law_note(profile: LoadProfile) -> &'static str {
    match profile {
        LoadProfile::SinPiT => {
            "The load law is ξ sin(πt) as printed in Section 5.2: it swings between +ξ and −ξ with a \
             2 s period (five periods in t_max = 10 s). The text also says the force \"changes \
             sinusoidally from 0 kN to 50 kN\", which would rather fit ξ sin(πt/t_max) \
             (`--profile sin_pi_t_over_tmax`); see docs/paper-notes.md §10."
        }
        LoadProfile::SinPiTOverTmax => {
            "The load law is ξ sin(πt/t_max), the reading of the text's \"from 0 kN to 50 kN\"; the \
             formula printed in Section 5.2 is ξ sin(πt) (`--profile sin_pi_t`); see docs/paper-notes.md §10."
        }
        LoadProfile::Constant => {
            "The load law is a constant ξ (not the paper's; a check case). The paper prints ξ sin(πt)."
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The printed x0/y0 errors are in the ratio tan 30° in all eight pairs, to the
    /// printed two decimals: the evidence for φ_R = 4π/3 (docs/paper-notes.md §9).
    #[test]
    fn printed_table1_x_over_y_is_tan_30() {
        for (_, s) in TABLE1 {
            for r in [s[1].avg / s[2].avg, s[1].max / s[2].max] {
                assert!((r - 0.5773).abs() < 2e-4, "{r}");
            }
        }
    }
}
