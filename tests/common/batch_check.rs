//! The batch Phi_d2 against the scalar one, lane by lane: shared by the root
//! crate's tests/batch.rs and the fixtures crate (which includes this file by path).

use linkgen::runtime::{DriveBatch, DriveMotion, EstimateBatch, Variant};
use linkgen::spec::Spec;
use nalgebra::{Vector2, Vector3};

/// One instant: motion, cylinder forces, phi_R, phi0.
pub type State = (DriveMotion, [f64; 2], f64, f64);

/// What a comparison saw (its asserts have already run).
#[derive(Debug, Default, Clone, Copy)]
pub struct Compared {
    pub ok: usize,
    pub failed: usize,
    /// Largest |batch − scalar| / max(|scalar|, 1 N) over the ok lanes' values.
    pub worst_rel: f64,
}

/// Runs `states` through the batch and the scalar path and asserts that every lane
/// has the scalar call's status (the same `EvalError`) and its values to 1e-12
/// relative, and that a failed lane holds zeros, never a NaN.
pub fn compare(v: &dyn Variant, states: &[State]) -> Compared {
    let n = states.len();
    let col = |f: &dyn Fn(&State) -> f64| states.iter().map(f).collect::<Vec<f64>>();
    let q: Vec<Vec<f64>> = (0..3).map(|c| col(&|s: &State| s.0.q[c])).collect();
    let qd: Vec<Vec<f64>> = (0..3).map(|c| col(&|s: &State| s.0.qd[c])).collect();
    let qdd: Vec<Vec<f64>> = (0..3).map(|c| col(&|s: &State| s.0.qdd[c])).collect();
    let f: Vec<Vec<f64>> = (0..2).map(|c| col(&|s: &State| s.1[c])).collect();
    let (phi_r, phi0) = (col(&|s: &State| s.2), col(&|s: &State| s.3));
    let kin = DriveBatch {
        q: [&q[0], &q[1], &q[2]],
        qd: [&qd[0], &qd[1], &qd[2]],
        qdd: [&qdd[0], &qdd[1], &qdd[2]],
    };
    // NaN-filled outputs: a lane the batch did not write would show.
    let mut o: Vec<Vec<f64>> = (0..4).map(|_| vec![f64::NAN; n]).collect();
    let mut status = vec![u32::MAX; n];
    let [a, b, c, d] = &mut o[..] else { unreachable!() };
    let mut out = EstimateBatch {
        f_vehicle: a,
        f_buck_x0: b,
        f_buck_y0: c,
        m_buck3: d,
        status: &mut status,
    };
    v.phi_d2_batch(&kin, [&f[0], &f[1]], &phi_r, &phi0, &mut out).expect("equal lengths");
    let errors = v.phi_d2_batch_errors();
    let mut seen = Compared::default();
    for (i, s) in states.iter().enumerate() {
        let scalar = v.phi_d2(&s.0, &Vector2::new(s.1[0], s.1[1]), s.2, s.3);
        let lane = out.lane(i, errors).expect("lane in range");
        match (scalar, lane) {
            (Ok(x), Ok(y)) => {
                seen.ok += 1;
                for (p, q) in [
                    (x.f_vehicle, y.f_vehicle),
                    (x.f_buck_x0, y.f_buck_x0),
                    (x.f_buck_y0, y.f_buck_y0),
                    (x.m_buck3, y.m_buck3),
                ] {
                    let rel = (p - q).abs() / p.abs().max(1.0);
                    assert!(rel <= 1e-12, "{}/{} lane {i}: batch {q} vs scalar {p}", v.linkage(), v.name());
                    seen.worst_rel = seen.worst_rel.max(rel);
                }
            }
            (Err(x), Err(y)) => {
                seen.failed += 1;
                assert_eq!(x, y, "{}/{} lane {i}: statuses differ", v.linkage(), v.name());
                let vals = [out.f_vehicle[i], out.f_buck_x0[i], out.f_buck_y0[i], out.m_buck3[i]];
                assert_eq!(vals, [0.0; 4], "{}/{} lane {i}: a failed lane holds zeros", v.linkage(), v.name());
            }
            (x, y) => panic!("{}/{} lane {i}: scalar {x:?}, batch {y:?}", v.linkage(), v.name()),
        }
    }
    seen
}

/// States over the stroke box and 30 % beyond each end (so that some cannot
/// assemble), with varied rates, forces, pitch and load direction, and every
/// tenth state carrying one non-finite input; an odd count, so the last chunk is short.
pub fn states(spec: &Spec, n: usize) -> Vec<State> {
    let cyl = spec.drive_cylinders();
    let l = |c: usize, k: usize| {
        let s = cyl[c].stroke;
        s[0] + (s[1] - s[0]) * (-0.3 + 1.6 * k as f64 / (n - 1) as f64)
    };
    let mut out = Vec::new();
    for i in 0..n {
        for j in 0..n {
            let x = out.len() as f64;
            let mut m = DriveMotion {
                q: Vector3::new(0.3 * x.sin(), l(0, i), l(1, j)),
                qd: Vector3::new(0.2 * (1.3 * x).cos(), 0.1 * (0.7 * x).sin(), 0.15 * (1.1 * x).cos()),
                qdd: Vector3::new(0.4 * (0.9 * x).sin(), 0.3 * (1.7 * x).cos(), 0.2 * (2.3 * x).sin()),
            };
            let mut f = [2e5 + 1e5 * (0.37 * x).sin(), 5e4 * (0.53 * x).cos()];
            let (mut phi_r, mut phi0) = (4.0 + 1.5 * (0.29 * x).sin(), 0.1 * (0.5 * x).sin());
            let k = out.len();
            if k % 10 == 7 {
                let bad = [f64::NAN, f64::INFINITY, f64::NEG_INFINITY][(k / 10) % 3];
                match (k / 10) % 6 {
                    0 => m.qd[0] = bad,
                    1 => m.q[1] = bad,
                    2 => m.qdd[2] = bad,
                    3 => f[1] = bad,
                    4 => phi_r = bad,
                    _ => phi0 = bad,
                }
            }
            out.push((m, f, phi_r, phi0));
        }
    }
    if out.len() % 2 == 0 {
        out.pop();
    }
    out
}
