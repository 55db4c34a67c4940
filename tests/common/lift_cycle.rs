//! Smooth test motions of a loading cycle: a move with C1 ramps, and the lift
//! cycle (hold, lift with the payload, hold, lower empty) built from it.

use std::f64::consts::PI;

/// A smooth move of `dist` in `dur` s with C1 ramps of `tr` s at both ends
/// (the ramp speed is v·(u − sin 2πu / 2π), so the acceleration is zero at both
/// ends of a ramp): displacement, rate and acceleration at `t` (0 before, `dist` after).
pub fn smooth_move(dist: f64, dur: f64, tr: f64, t: f64) -> [f64; 3] {
    let v = dist / (dur - tr);
    let ramp = |u: f64| -> [f64; 3] {
        let x = v * tr * (u * u / 2.0 + ((2.0 * PI * u).cos() - 1.0) / (4.0 * PI * PI));
        let s = v * (u - (2.0 * PI * u).sin() / (2.0 * PI));
        let a = v / tr * (1.0 - (2.0 * PI * u).cos());
        [x, s, a]
    };
    let x_ramp = v * tr / 2.0;
    if t <= 0.0 {
        [0.0; 3]
    } else if t < tr {
        ramp(t / tr)
    } else if t < dur - tr {
        [x_ramp + v * (t - tr), v, 0.0]
    } else if t < dur {
        let [x, s, a] = ramp((dur - t) / tr);
        [dist - x, s, -a]
    } else {
        [dist, 0.0, 0.0]
    }
}

/// A loading cycle of the lift cylinder: hold `t_hold`, ramp `t_ramp` up to `rate`,
/// steady lift `t_lift`, ramp down, hold; then the same way back down. The payload
/// is in the bucket on the way up and half the top hold.
pub struct CycleShape {
    pub t_hold: f64,
    pub t_ramp: f64,
    pub t_lift: f64,
    /// Lift length at the bottom (m).
    pub l0: f64,
    /// Steady lift rate (m/s).
    pub rate: f64,
}

impl CycleShape {
    pub fn duration(&self) -> f64 {
        2.0 * (2.0 * self.t_hold + 2.0 * self.t_ramp + self.t_lift)
    }

    /// The lift length's travel from bottom to top.
    pub fn stroke(&self) -> f64 {
        self.rate * (self.t_lift + self.t_ramp)
    }

    /// Lift length and its two derivatives at time τ into the cycle.
    pub fn lift(&self, tau: f64) -> [f64; 3] {
        let half = self.duration() / 2.0;
        let (sgn, tt, base) = if tau < half {
            (1.0, tau, self.l0)
        } else {
            (-1.0, tau - half, self.l0 + self.stroke())
        };
        let [x, v, a] = self.profile(tt);
        [base + sgn * x, sgn * v, sgn * a]
    }

    /// Displacement, rate and acceleration of hold - ramp up - steady - ramp down - hold.
    fn profile(&self, t: f64) -> [f64; 3] {
        let move_time = 2.0 * self.t_ramp + self.t_lift;
        smooth_move(self.stroke(), move_time, self.t_ramp, t - self.t_hold)
    }

    /// Whether the payload is in the bucket at τ.
    pub fn loaded(&self, tau: f64) -> bool {
        tau < self.duration() / 2.0 + self.t_hold * 0.5
    }
}
