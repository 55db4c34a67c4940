//! Motions and payloads shared by the weighing and calibration tests: a smooth
//! move with C1 ramps, the hold–lift–hold–lower cycle built from it, and a
//! payload merged into the bucket of a spec as one rigid body (what the
//! reference simulator then simulates).

use std::f64::consts::PI;

use linkgen::spec::Spec;

/// A smooth move of `dist` in `dur` s with C1 ramps of `tr` s at both ends
/// (the ramp speed is v·(u − sin 2πu / 2π)): displacement, rate, acceleration at t.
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

/// A loading cycle of the lift cylinder: hold, a smooth ramp to a steady lift
/// rate, steady lift, ramp down, hold; then the same way down. The payload is
/// in the bucket on the way up ([`CycleShape::loaded`]).
pub struct CycleShape {
    pub t_hold: f64,
    pub t_ramp: f64,
    pub t_lift: f64,
    pub l0: f64,
    pub rate: f64,
}

impl CycleShape {
    pub fn duration(&self) -> f64 {
        2.0 * (2.0 * self.t_hold + 2.0 * self.t_ramp + self.t_lift)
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

    pub fn stroke(&self) -> f64 {
        self.rate * (self.t_lift + self.t_ramp)
    }

    /// Displacement, rate and acceleration of hold - ramp up - steady - ramp down - hold.
    fn profile(&self, t: f64) -> [f64; 3] {
        let dur = self.t_lift + 2.0 * self.t_ramp;
        smooth_move(self.stroke(), dur, self.t_ramp, t - self.t_hold)
    }

    pub fn loaded(&self, tau: f64) -> bool {
        tau < self.duration() / 2.0 + self.t_hold * 0.5
    }
}

/// The spec with a payload (mass m, centre of mass c in the frame of `body`,
/// radius of gyration k) merged into `body` as one rigid body.
pub fn with_payload(base: &Spec, body: &str, m: f64, c: [f64; 2], k: f64) -> Spec {
    let mut s = base.clone();
    let b = s
        .bodies
        .iter_mut()
        .find(|b| b.name == body)
        .unwrap_or_else(|| panic!("body {body} in spec"));
    let mt = b.mass + m;
    let com = [(b.mass * b.com[0] + m * c[0]) / mt, (b.mass * b.com[1] + m * c[1]) / mt];
    let d2 = |p: [f64; 2]| (p[0] - com[0]).powi(2) + (p[1] - com[1]).powi(2);
    // Parallel axis theorem for both parts about the composite centre of mass.
    b.izz = b.izz + b.mass * d2(b.com) + m * (k * k + d2(c));
    b.inertia = None;
    b.mass = mt;
    b.com = com;
    s
}
