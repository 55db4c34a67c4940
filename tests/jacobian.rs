//! The generated Jacobian of Phi_d2 against central finite differences of Phi_d2.

use linkgen::generated::LINKAGES;
use linkgen::runtime::{DriveMotion, Estimate};
use nalgebra::{Vector2, Vector3};

fn outputs(e: &Estimate) -> [f64; 4] {
    [e.f_vehicle, e.f_buck_x0, e.f_buck_y0, e.m_buck3]
}

// Input k of the Jacobian's column order moved by h: the one helper of the shared-pass
// checks (the rest of that file is theirs).
#[path = "common/shared_pass_check.rs"]
#[allow(dead_code)]
mod shared_pass_check;
use shared_pass_check::perturb;

#[test]
fn estimate_jacobian_matches_central_differences() {
    let phi_r = 4.0 * std::f64::consts::PI / 3.0;
    for l in LINKAGES.iter() {
        let spec = linkgen::spec::Spec::from_path(std::path::Path::new(&format!(
            "{}/model/{}.toml",
            env!("CARGO_MANIFEST_DIR"),
            l.name()
        )))
        .unwrap();
        let cyl = spec.drive_cylinders();
        let mid = |i: usize| 0.4 * cyl[i].stroke[0] + 0.6 * cyl[i].stroke[1];
        let m = DriveMotion {
            q: Vector3::new(0.3, mid(0), mid(1)),
            qd: Vector3::new(0.8, 0.05, -0.04),
            qdd: Vector3::new(0.5, 0.03, 0.02),
        };
        let f = Vector2::new(2.5e5, 6.0e4);
        let phi0 = 0.07;
        for v in l.variants() {
            let jac = v.phi_d2_jacobian(&m, &f, phi_r, phi0).unwrap();
            // Same value as phi_d2 (CSE differs, so to rounding, not bitwise).
            let plain = outputs(&v.phi_d2(&m, &f, phi_r, phi0).unwrap());
            for (a, b) in outputs(&jac.estimate).iter().zip(plain) {
                assert!((a - b).abs() <= 1e-9 * b.abs().max(1.0), "{a} vs {b}");
            }
            for k in 0..12 {
                // Step sizes scaled to each input's magnitude.
                let h = match k {
                    9 | 10 => 1.0,
                    _ => 1e-5,
                };
                let st = (m, [f.x, f.y], phi_r, phi0);
                let (mp, fp, _, pp) = perturb(&st, k, h);
                let (mm, fm, _, pm) = perturb(&st, k, -h);
                let ep = outputs(&v.phi_d2(&mp, &Vector2::from(fp), phi_r, pp).unwrap());
                let em = outputs(&v.phi_d2(&mm, &Vector2::from(fm), phi_r, pm).unwrap());
                for r in 0..4 {
                    let fd = (ep[r] - em[r]) / (2.0 * h);
                    let an = jac.jacobian[(r, k)];
                    let scale = jac.jacobian.row(r).amax().max(1.0);
                    assert!(
                        (fd - an).abs() <= 1e-6 * scale,
                        "{}/{}: d out{r}/d in{k}: generated {an}, finite difference {fd}",
                        l.name(),
                        v.name()
                    );
                }
            }
        }
    }
}
