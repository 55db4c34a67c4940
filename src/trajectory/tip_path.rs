//! The planned bucket-tip path and attitude (Eqs. 43–44) with their exact first and
//! second time derivatives.

use std::f64::consts::PI;

use serde::{Deserialize, Serialize};

use super::{finite, positive, TrajectoryError};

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
