//! Machine logs made by the reference simulator (src/reference): a drive motion under
//! a load at R, solved row by row, then written as a machine logs it (positions and
//! chamber pressures in bar, with seeded white noise). Shared by the hard-motion and
//! the glitch tests of `estimate`.

use std::f64::consts::PI;
use std::fmt::Write as _;
use std::path::Path;

use linkgen::estimate::Areas;
use linkgen::reference::{DriveSample, ReferenceModel};
use nalgebra::Vector2;
use rand::{Rng, SeedableRng};

/// One row of the truth: time, drive positions, cylinder forces, and the loads
/// (F_vehicle, F_buck,x0, F_buck,y0).
pub struct Truth {
    pub t: f64,
    pub q: [f64; 3],
    pub f_cyl: [f64; 2],
    pub loads: [f64; 3],
}

/// y = a sin(ωt + φ) with its two derivatives.
pub fn sine(a: f64, w: f64, ph: f64, t: f64) -> [f64; 3] {
    let (s, c) = (w * t + ph).sin_cos();
    [a * s, a * w * c, -a * w * w * s]
}

/// The load of every log: 40 kN + 10 kN·sin(πt) at R along φ_R.
pub fn load_at_r(t: f64, phi_r: f64) -> Vector2<f64> {
    (40e3 + 10e3 * (PI * t).sin()) * Vector2::new(phi_r.cos(), phi_r.sin())
}

/// `n` rows at `rate` Hz of the motion `drive(t)` on linkage `linkage` (a model/ spec)
/// under [`load_at_r`], φ0 = 0, each solved from the previous row's configuration.
pub fn simulate(linkage: &str, n: usize, rate: f64, phi_r: f64, drive: impl Fn(f64) -> DriveSample) -> Vec<Truth> {
    let spec = linkgen::spec::Spec::from_path(&super::model_spec_path(linkage)).unwrap();
    let rm = ReferenceModel::new(&spec).unwrap();
    let mut guess = None;
    (0..n)
        .map(|k| {
            let t = k as f64 / rate;
            let d = drive(t);
            let force = load_at_r(t, phi_r);
            let s = rm
                .solve(t, &d, &rm.load_at("R", force).unwrap(), 0.0, guess.as_ref())
                .unwrap();
            guess = Some(s.config.clone());
            Truth {
                t,
                q: d.q,
                f_cyl: s.f_cyl,
                loads: [s.f_vehicle, force.x, force.y],
            }
        })
        .collect()
}

/// A standard normal draw (Box–Muller).
pub fn normal(rng: &mut impl Rng) -> f64 {
    let u1: f64 = rng.gen_range(f64::EPSILON..1.0);
    (-2.0 * u1.ln()).sqrt() * (2.0 * PI * rng.gen::<f64>()).cos()
}

/// Writes the log as a machine would: t, s_v, lengths and chamber pressures in bar
/// (8 bar of back pressure on the side that does not push: the rod side of a pushing
/// cylinder, the head side of a pulling one, so that no chamber is below vacuum), with
/// white noise of `sigma_l` m and `sigma_bar` bar (seeded). `edit(k, cells)` may change
/// row k's cells (t, s_v, l_lift, l_tilt, then the four pressures) after the noise.
pub fn write_log(
    path: &Path,
    rows: &[Truth],
    areas: &Areas,
    (sigma_l, sigma_bar): (f64, f64),
    seed: u64,
    edit: impl Fn(usize, &mut [f64]),
) {
    let mut rng = rand::rngs::StdRng::seed_from_u64(seed);
    let mut s = String::from("t,s_v,l_lift,l_tilt,p_lift_head,p_lift_rod,p_tilt_head,p_tilt_rod\n");
    for (k, x) in rows.iter().enumerate() {
        let mut cells = vec![
            x.t,
            x.q[0],
            x.q[1] + sigma_l * normal(&mut rng),
            x.q[2] + sigma_l * normal(&mut rng),
        ];
        for (c, f) in x.f_cyl.iter().enumerate() {
            // F = p_head·A_head − p_rod·A_rod.
            let [a_head, a_rod] = areas.a[c];
            let back = 8e5;
            let (p_head, p_rod) = if f + back * a_rod >= back * a_head {
                ((f + back * a_rod) / a_head, back)
            } else {
                (back, (back * a_head - f) / a_rod)
            };
            cells.push(p_head / 1e5 + sigma_bar * normal(&mut rng));
            cells.push(p_rod / 1e5 + sigma_bar * normal(&mut rng));
        }
        edit(k, &mut cells);
        let line: Vec<String> = cells.iter().map(|x| x.to_string()).collect();
        writeln!(s, "{}", line.join(",")).unwrap();
    }
    std::fs::write(path, s).unwrap();
}

/// A row of a log written by [`write_log`] (t, s_v, lengths, pressures in bar) as
/// the real-time estimator's sample, at load direction `phi_r` and φ0 = 0.
pub fn sample_of_row(cells: &[f64], areas: &Areas, phi_r: f64) -> linkgen::estimate::Sample {
    linkgen::estimate::Sample {
        t: cells[0],
        s_v: cells[1],
        l_lift: cells[2],
        l_tilt: cells[3],
        f_lift: areas.force(0, cells[4] * 1e5, cells[5] * 1e5),
        f_tilt: areas.force(1, cells[6] * 1e5, cells[7] * 1e5),
        phi0: 0.0,
        phi_r,
    }
}
