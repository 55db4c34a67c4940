//! The batch evaluation of many instants without σ: the checks of
//! [`eval::evaluate`] per lane, Phi_d2 (Eq. 42) through the variant's batch path
//! (structure-of-arrays buffers owned here, allocated once), and the
//! conditioning figure κ from a second batch at φ_R + π/2. Every lane's
//! [`Evaluation`] is the one `eval::evaluate` gives for the same instant with no
//! covariance, value for value (the batch lanes are bit for bit the scalar calls).

use nalgebra::Vector2;

use crate::runtime::{DriveBatch, DriveMotion, Estimate, EstimateBatch, Variant};

use super::eval::{self, Conditioning, Evaluation, Status, Strokes};

/// One instant's inputs.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Instant {
    pub motion: DriveMotion,
    pub f: [f64; 2],
    pub phi_r: f64,
    pub phi0: f64,
}

/// A batch's outputs, one column per field of [`Estimate`] and the lane statuses.
struct Outputs {
    v: [Vec<f64>; 4],
    status: Vec<u32>,
}

impl Outputs {
    fn new(cap: usize) -> Self {
        Outputs {
            v: std::array::from_fn(|_| vec![0.0; cap]),
            status: vec![0; cap],
        }
    }

    fn batch(&mut self, n: usize) -> EstimateBatch<'_> {
        let [a, b, c, d] = &mut self.v;
        EstimateBatch {
            f_vehicle: &mut a[..n],
            f_buck_x0: &mut b[..n],
            f_buck_y0: &mut c[..n],
            m_buck3: &mut d[..n],
            status: &mut self.status[..n],
        }
    }

    fn lane(&self, i: usize) -> Estimate {
        Estimate {
            f_vehicle: self.v[0][i],
            f_buck_x0: self.v[1][i],
            f_buck_y0: self.v[2][i],
            m_buck3: self.v[3][i],
        }
    }
}

/// Structure-of-arrays buffers for up to `cap` instants.
pub struct Lanes {
    cap: usize,
    /// q, q̇, q̈ per drive coordinate: index 3·order + coordinate.
    motion: [Vec<f64>; 9],
    f: [Vec<f64>; 2],
    phi_r: Vec<f64>,
    quarter: Vec<f64>,
    phi0: Vec<f64>,
    main: Outputs,
    turned: Outputs,
}

impl Lanes {
    pub fn new(cap: usize) -> Self {
        let col = || vec![0.0; cap];
        Lanes {
            cap,
            motion: std::array::from_fn(|_| col()),
            f: [col(), col()],
            phi_r: col(),
            quarter: col(),
            phi0: col(),
            main: Outputs::new(cap),
            turned: Outputs::new(cap),
        }
    }

    pub fn capacity(&self) -> usize {
        self.cap
    }

    fn load(&mut self, inputs: &[Instant]) {
        for (i, x) in inputs.iter().enumerate() {
            for c in 0..3 {
                self.motion[c][i] = x.motion.q[c];
                self.motion[3 + c][i] = x.motion.qd[c];
                self.motion[6 + c][i] = x.motion.qdd[c];
            }
            self.f[0][i] = x.f[0];
            self.f[1][i] = x.f[1];
            self.phi_r[i] = x.phi_r;
            // The same sum as the scalar conditioning figure's.
            self.quarter[i] = x.phi_r + std::f64::consts::FRAC_PI_2;
            self.phi0[i] = x.phi0;
        }
    }

    /// Runs both batches over the first `n` loaded lanes.
    fn run(&mut self, variant: &dyn Variant, n: usize) {
        let m = &self.motion;
        let kin = DriveBatch {
            q: [&m[0][..n], &m[1][..n], &m[2][..n]],
            qd: [&m[3][..n], &m[4][..n], &m[5][..n]],
            qdd: [&m[6][..n], &m[7][..n], &m[8][..n]],
        };
        let f = [&self.f[0][..n], &self.f[1][..n]];
        let phi0 = &self.phi0[..n];
        // Every slice is n long, so neither call can fail; a failure would leave
        // nonzero statuses (set below) rather than stale values.
        if variant.phi_d2_batch(&kin, f, &self.phi_r[..n], phi0, &mut self.main.batch(n)).is_err() {
            self.main.status[..n].fill(u32::MAX);
        }
        if variant.phi_d2_batch(&kin, f, &self.quarter[..n], phi0, &mut self.turned.batch(n)).is_err() {
            self.turned.status[..n].fill(u32::MAX);
        }
    }

    /// The evaluations of `inputs` (at most [`Lanes::capacity`]) into `out`
    /// (as long as `inputs`), as `eval::evaluate` without a covariance.
    pub fn evaluate(
        &mut self,
        variant: &dyn Variant,
        strokes: &Strokes,
        cond: &Conditioning,
        inputs: &[Instant],
        out: &mut [Evaluation],
    ) {
        for (chunk, outs) in inputs.chunks(self.cap).zip(out.chunks_mut(self.cap)) {
            let n = chunk.len();
            self.load(chunk);
            self.run(variant, n);
            let errors = variant.phi_d2_batch_errors();
            for (i, (x, o)) in chunk.iter().zip(outs.iter_mut()).enumerate() {
                *o = self.lane(variant, strokes, cond, errors, x, i);
            }
        }
    }

    fn lane(
        &self,
        variant: &dyn Variant,
        strokes: &Strokes,
        cond: &Conditioning,
        errors: &[crate::runtime::EvalError],
        x: &Instant,
        i: usize,
    ) -> Evaluation {
        if let Some(s) = precheck(strokes, x) {
            return Evaluation::failed(s);
        }
        let e = match lane_result(&self.main, errors, i) {
            Err(e) => return Evaluation::failed(eval::eval_error(e)),
            Ok(e) if !eval::finite_estimate(&e) => return Evaluation::failed(Status::Singular),
            Ok(e) => e,
        };
        let turned = lane_result(&self.turned, errors, i).ok();
        let k = conditioning(variant, x, &e, turned.as_ref());
        Evaluation {
            status: eval::status_of(k, None, cond),
            estimate: Some(e),
            jacobian: None,
            sd: None,
            cond: k,
        }
    }
}

fn lane_result(o: &Outputs, errors: &[crate::runtime::EvalError], i: usize) -> Result<Estimate, crate::runtime::EvalError> {
    match o.status[i] {
        0 => Ok(o.lane(i)),
        k => Err(errors
            .get(k as usize - 1)
            .copied()
            .unwrap_or(crate::runtime::EvalError::Singular { condition: "batch" })),
    }
}

/// The checks before Phi_d2: finite inputs, then the strokes (as `eval::evaluate`).
fn precheck(strokes: &Strokes, x: &Instant) -> Option<Status> {
    let m = &x.motion;
    let finite_in = m.q.iter().chain(m.qd.iter()).chain(m.qdd.iter()).all(|v| v.is_finite())
        && x.f.iter().all(|v| v.is_finite())
        && x.phi_r.is_finite()
        && x.phi0.is_finite();
    if !finite_in {
        return Some(Status::BadInput("non_finite"));
    }
    strokes.check([m.q[1], m.q[2]]).err()
}

/// κ from the batch at φ_R + π/2 when it decides it; otherwise the scalar
/// [`eval::conditioning`], which then takes the same first step and goes on to
/// its zero-force fallback.
fn conditioning(variant: &dyn Variant, x: &Instant, e: &Estimate, turned: Option<&Estimate>) -> f64 {
    let mag = |e: &Estimate| e.f_buck_x0.hypot(e.f_buck_y0);
    let (a, b) = (mag(e), turned.map(mag).unwrap_or(f64::NAN));
    if b > 0.0 && a.is_finite() && b.is_finite() {
        return (1.0 + (a / b).powi(2)).sqrt();
    }
    let fv = Vector2::new(x.f[0], x.f[1]);
    eval::conditioning(variant, &x.motion, &fv, x.phi_r, x.phi0, e)
}
