//! Every variant of a linkage on one shared kinematics pass per state
//! (`Linkage::with_drive_kinematics`, `Variant::phi_d2_shared`/`phi_d1_shared`)
//! against its own single calls: shared by tests/drive_kinematics.rs and the
//! fixtures crate (both include this file by path; tests/jacobian.rs takes its
//! [`perturb`]).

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


/// Every variant's `phi_d2_jacobian_shared` on one pass per state against its
/// own `phi_d2_jacobian`: the estimate relative to the sample's largest load,
/// each Jacobian row relative to its own largest entry; the same error when
/// either fails. Returns (ok samples, failed samples, worst rel).
pub fn shared_jacobian_against_single(l: &dyn Linkage, variants: &[&dyn Variant], st: &[State]) -> (usize, usize, f64) {
    let (mut ok, mut failed, mut worst) = (0, 0, 0.0f64);
    for (i, (m, f, phi_r, phi0)) in st.iter().enumerate() {
        let f = Vector2::new(f[0], f[1]);
        l.with_drive_kinematics(m, &mut |kin| {
            for v in variants {
                let single = v.phi_d2_jacobian(m, &f, *phi_r, *phi0);
                let shared = match kin {
                    Ok(k) => v.phi_d2_jacobian_shared(k, m, &f, *phi_r, *phi0),
                    // The pass failed: a variant's own call fails too when the
                    // motion cannot assemble (checked as above); nothing to compare.
                    Err(e) => {
                        assert!(single.is_err() || !matches!(e, EvalError::NoAssembly { .. }), "{i}: {e:?}");
                        failed += usize::from(single.is_err());
                        continue;
                    }
                };
                match (single, shared) {
                    (Ok(x), Ok(y)) => {
                        ok += 1;
                        let a = [y.estimate.f_vehicle, y.estimate.f_buck_x0, y.estimate.f_buck_y0, y.estimate.m_buck3];
                        let b = [x.estimate.f_vehicle, x.estimate.f_buck_x0, x.estimate.f_buck_y0, x.estimate.m_buck3];
                        let mut r = rel(&a, &b);
                        for row in 0..4 {
                            let p: Vec<f64> = y.jacobian.row(row).iter().copied().collect();
                            let q: Vec<f64> = x.jacobian.row(row).iter().copied().collect();
                            r = r.max(rel(&p, &q));
                        }
                        // CSE groups the pass and the rest apart (see above).
                        assert!(r <= 1e-13, "{}/{} state {i}: shared Jacobian off by {r:.2e}", l.name(), v.name());
                        worst = worst.max(r);
                    }
                    (Err(x), Err(y)) => {
                        failed += 1;
                        assert_eq!(x, y, "{}/{} state {i}: errors differ", l.name(), v.name());
                    }
                    (x, y) => panic!("{}/{} state {i}: single {:?}, shared {:?}", l.name(), v.name(), x.err(), y.err()),
                }
            }
        });
    }
    (ok, failed, worst)
}

/// Input k of the Jacobian's column order (q, qd, qdd, F_lift, F_tilt, phi0) moved by h.
pub fn perturb(s: &State, k: usize, h: f64) -> State {
    let (mut m, mut f, phi_r, mut phi0) = *s;
    match k {
        0..=2 => m.q[k] += h,
        3..=5 => m.qd[k - 3] += h,
        6..=8 => m.qdd[k - 6] += h,
        9 | 10 => f[k - 9] += h,
        _ => phi0 += h,
    }
    (m, f, phi_r, phi0)
}

/// Column k of Phi_d2's Jacobian by Richardson-corrected central differences,
/// (4 D(h/2) − D(h)) / 3 with D the central quotient (truncation O(h⁴)), at h
/// and at h/2: where the two agree, the differences have converged. None
/// when a perturbed state does not assemble.
fn richardson_column(v: &dyn Variant, s: &State, k: usize, h: f64) -> Option<([f64; 4], [f64; 4])> {
    let eval = |d: f64| -> Option<[f64; 4]> {
        let (m, f, phi_r, phi0) = perturb(s, k, d);
        let e = v.phi_d2(&m, &Vector2::new(f[0], f[1]), phi_r, phi0).ok()?;
        Some([e.f_vehicle, e.f_buck_x0, e.f_buck_y0, e.m_buck3])
    };
    let central = |d: f64| -> Option<[f64; 4]> {
        let (p, m) = (eval(d)?, eval(-d)?);
        Some(core::array::from_fn(|r| (p[r] - m[r]) / (2.0 * d)))
    };
    let (d1, d2, d4) = (central(h)?, central(h / 2.0)?, central(h / 4.0)?);
    let coarse = core::array::from_fn(|r| (4.0 * d2[r] - d1[r]) / 3.0);
    let fine = core::array::from_fn(|r| (4.0 * d4[r] - d2[r]) / 3.0);
    Some((coarse, fine))
}

/// Every variant's `phi_d2_jacobian_shared` against Richardson-corrected
/// central differences of its `phi_d2`, per row relative to the row's largest
/// entry (at least 1). A column is compared where the differences have
/// converged (their two step sizes agree to 1e-9 of the row's scale: near a
/// triangle that barely closes the higher derivatives explode and no step
/// size converges); states whose shared call fails are skipped. Returns
/// (columns compared, columns not converged, worst rel).
pub fn shared_jacobian_against_differences(l: &dyn Linkage, variants: &[&dyn Variant], st: &[State]) -> (usize, usize, f64) {
    let (mut checked, mut unconverged, mut worst) = (0, 0, 0.0f64);
    for s in st {
        let (m, f, phi_r, phi0) = s;
        l.with_drive_kinematics(m, &mut |kin| {
            let Ok(k) = kin else { return };
            for v in variants {
                let Ok(jac) = v.phi_d2_jacobian_shared(k, m, &Vector2::new(f[0], f[1]), *phi_r, *phi0) else {
                    continue;
                };
                for col in 0..12 {
                    // Steps scaled to each input: m, m/s, m/s², N, rad.
                    let h = if col == 9 || col == 10 { 10.0 } else { 1e-5 };
                    let Some((coarse, fine)) = richardson_column(*v, s, col, h) else { continue };
                    let scale = |row: usize| jac.jacobian.row(row).amax().max(1.0);
                    if (0..4).any(|row| (coarse[row] - fine[row]).abs() > 1e-9 * scale(row)) {
                        unconverged += 1;
                        continue;
                    }
                    checked += 1;
                    for (row, d) in fine.iter().enumerate() {
                        let r = (jac.jacobian[(row, col)] - d).abs() / scale(row);
                        assert!(r <= 1e-8, "{}/{}: d out{row}/d in{col}: {} vs differences {d} ({r:.2e})",
                            l.name(), v.name(), jac.jacobian[(row, col)]);
                        worst = worst.max(r);
                    }
                }
            }
        });
    }
    (checked, unconverged, worst)
}
