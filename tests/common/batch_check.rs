//! The batch Phi_d2 against the scalar one, lane by lane, and the owned columns
//! a batch call reads and writes: shared by the root crate's tests/batch.rs, the
//! fixtures crate and benches/estimators.rs (both include this file by path).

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
    let motion = MotionColumns(std::array::from_fn(|k| col(&|s: &State| [s.0.q, s.0.qd, s.0.qdd][k / 3][k % 3])));
    let f: Vec<Vec<f64>> = (0..2).map(|c| col(&|s: &State| s.1[c])).collect();
    let (phi_r, phi0) = (col(&|s: &State| s.2), col(&|s: &State| s.3));
    let kin = motion.view();
    // NaN-filled outputs: a lane the batch did not write would show.
    let mut loads = LoadColumns::filled(n, f64::NAN, u32::MAX);
    let mut out = loads.view();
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

/// The nine drive-motion columns of a batch, in `q`, `qd`, `qdd` order, each
/// channel's three coordinates in turn.
pub struct MotionColumns(pub [Vec<f64>; 9]);

impl MotionColumns {
    /// `n` copies of one drive motion.
    #[allow(dead_code)] // benches/estimators.rs's; the tests build theirs from states
    pub fn repeated(m: &DriveMotion, n: usize) -> Self {
        MotionColumns(std::array::from_fn(|k| vec![[m.q, m.qd, m.qdd][k / 3][k % 3]; n]))
    }

    /// The columns as the batch call's input.
    pub fn view(&self) -> DriveBatch<'_> {
        let c = &self.0;
        DriveBatch {
            q: [&c[0], &c[1], &c[2]],
            qd: [&c[3], &c[4], &c[5]],
            qdd: [&c[6], &c[7], &c[8]],
        }
    }
}

/// The batch call's output columns: the four loads of [`EstimateBatch`] and a
/// status per lane.
pub struct LoadColumns {
    /// F_vehicle, F_buck,x0, F_buck,y0, 3M_buck, in [`EstimateBatch`]'s order.
    pub loads: [Vec<f64>; 4],
    pub status: Vec<u32>,
}

impl LoadColumns {
    /// `n` lanes holding `value` and `status` until the call writes them.
    pub fn filled(n: usize, value: f64, status: u32) -> Self {
        LoadColumns {
            loads: std::array::from_fn(|_| vec![value; n]),
            status: vec![status; n],
        }
    }

    /// The columns as the batch call's output.
    pub fn view(&mut self) -> EstimateBatch<'_> {
        let [f_vehicle, f_buck_x0, f_buck_y0, m_buck3] = &mut self.loads;
        EstimateBatch {
            f_vehicle,
            f_buck_x0,
            f_buck_y0,
            m_buck3,
            status: &mut self.status,
        }
    }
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
