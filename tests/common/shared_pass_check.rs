//! Every variant of a linkage on one shared kinematics pass per state
//! (`Linkage::with_drive_kinematics`, `Variant::phi_d2_shared`/`phi_d1_shared`)
//! against its own single calls: shared by tests/drive_kinematics.rs and the
//! fixtures crate (both include this file by path).

use linkgen::runtime::{EvalError, Linkage, Variant};
use nalgebra::Vector2;

/// One instant: motion, cylinder forces, phi_R, phi0 (batch_check's `State`).
pub type State = (linkgen::runtime::DriveMotion, [f64; 2], f64, f64);

/// Largest |a − b| over the values, relative to the sample's largest |b| (at
/// least 1: forces in N, moments in N m). A component that cancels to nearly
/// zero (no load) keeps the rounding of the terms it cancelled, so its own
/// magnitude is not the scale.
fn rel(a: &[f64], b: &[f64]) -> f64 {
    let scale = b.iter().fold(1.0f64, |m, y| m.max(y.abs()));
    a.iter().zip(b).map(|(x, y)| (x - y).abs() / scale).fold(0.0, f64::max)
}

/// Every variant of `l` on one shared pass per state against its own single
/// calls (Phi_d2 and Phi_d1); returns (ok samples, failed samples, worst rel).
pub fn shared_against_single(l: &dyn Linkage, variants: &[&dyn Variant], st: &[State]) -> (usize, usize, f64) {
    let (mut ok, mut failed, mut worst) = (0, 0, 0.0f64);
    for (i, (m, f, phi_r, phi0)) in st.iter().enumerate() {
        let f = Vector2::new(f[0], f[1]);
        l.with_drive_kinematics(m, &mut |kin| {
            for v in variants {
                let single = v.phi_d2(m, &f, *phi_r, *phi0);
                let single_d1 = v.phi_d1(m, *phi0);
                let (shared, shared_d1) = match kin {
                    Ok(k) => (v.phi_d2_shared(k, m, &f, *phi_r, *phi0), v.phi_d1_shared(k, m, *phi0)),
                    // The pass names the first failing check of the union of the
                    // variants' kinematics; every variant's own call must fail too.
                    Err(e) => {
                        assert!(single.is_err() || !matches!(e, EvalError::NoAssembly { .. }), "{i}: {e:?}");
                        (single, single_d1)
                    }
                };
                match (single, shared) {
                    (Ok(x), Ok(y)) => {
                        ok += 1;
                        let a = [y.f_vehicle, y.f_buck_x0, y.f_buck_y0, y.m_buck3];
                        let b = [x.f_vehicle, x.f_buck_x0, x.f_buck_y0, x.m_buck3];
                        let r = rel(&a, &b);
                        // Not bit for bit: CSE groups the pass and the dynamics apart,
                        // so the sums round differently, by 1e-13 of the sample's scale.
                        assert!(r <= 1e-13, "{}/{} state {i}: shared {a:?} vs single {b:?}", l.name(), v.name());
                        worst = worst.max(r);
                        let (p, q) = (shared_d1.unwrap(), single_d1.unwrap());
                        let r = rel(p.as_slice(), q.as_slice());
                        assert!(r <= 1e-13, "{}/{} state {i}: phi_d1 shared {p:?} vs {q:?}", l.name(), v.name());
                        worst = worst.max(r);
                    }
                    (Err(x), Err(y)) => {
                        failed += 1;
                        assert_eq!(x, y, "{}/{} state {i}: errors differ", l.name(), v.name());
                    }
                    (x, y) => panic!("{}/{} state {i}: single {x:?}, shared {y:?}", l.name(), v.name()),
                }
            }
        });
    }
    (ok, failed, worst)
}

