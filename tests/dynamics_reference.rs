//! Every variant's estimate against the independent reference simulator.
//!
//! The reference (src/reference) solves the Newton-Euler equations of all
//! bodies numerically from the spec alone; Model F, the exact generated model,
//! must recover the applied bucket force and the vehicle force to rounding.

use linkgen::generated::reverse_six_bar as zbar;
use linkgen::reference::{DriveSample, ReferenceModel};
use linkgen::runtime::{DriveMotion, Variant};
use nalgebra::{Vector2, Vector3};

fn spec() -> linkgen::spec::Spec {
    linkgen::spec::Spec::from_path(std::path::Path::new(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/model/reverse_six_bar.toml"
    )))
    .unwrap()
}

/// A smooth drive motion over the strokes, with exact derivatives.
fn motion(t: f64) -> DriveSample {
    let w = [0.7, 1.1, 1.7];
    let (c, a) = ([0.3, 1.6, 2.0], [0.4, 0.3, 0.18]);
    let mut d = DriveSample::default();
    for i in 0..3 {
        d.q[i] = c[i] + a[i] * (w[i] * t).sin();
        d.qd[i] = a[i] * w[i] * (w[i] * t).cos();
        d.qdd[i] = -a[i] * w[i] * w[i] * (w[i] * t).sin();
    }
    d
}

#[test]
fn model_f_recovers_the_reference_loads() {
    let spec = spec();
    let rm = ReferenceModel::new(&spec).unwrap();
    let phi_r = 4.0 * std::f64::consts::PI / 3.0;
    let phi0 = 0.08;
    let mut worst = [0.0f64; 3];
    let mut peak = 0.0f64;
    let mut guess = None;
    for k in 0..200 {
        let t = k as f64 * 0.05;
        let fmag = 50e3 * (std::f64::consts::PI * t).sin();
        let force = Vector2::new(fmag * phi_r.cos(), fmag * phi_r.sin());
        let load = rm.load_at("R", force).unwrap();
        let d = motion(t);
        let s = rm.solve(t, &d, &load, phi0, guess.as_ref()).unwrap();
        guess = Some(s.config.clone());
        let m = DriveMotion {
            q: Vector3::from(d.q),
            qd: Vector3::from(d.qd),
            qdd: Vector3::from(d.qdd),
        };
        let est = zbar::model_f::MODEL
            .phi_d2(&m, &Vector2::new(s.f_cyl[0], s.f_cyl[1]), phi_r, phi0)
            .unwrap();
        let e = [
            est.f_vehicle - s.f_vehicle,
            est.f_buck_x0 - force.x,
            est.f_buck_y0 - force.y,
        ];
        for i in 0..3 {
            worst[i] = worst[i].max(e[i].abs());
        }
        peak = peak.max(s.f_vehicle.abs()).max(fmag.abs());
    }
    eprintln!("model F worst errors {worst:?} N, peak {peak:.1} N");
    for w in worst {
        assert!(w <= 1e-6 * peak, "error {w} N exceeds 1e-6 x peak {peak} N");
    }
}
