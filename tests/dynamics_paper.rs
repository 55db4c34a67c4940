//! The paper's closed-form dynamics entries (Liang et al., Machines 2023, 11, 9,
//! Eqs. 29-32 and the Model 1/2/3 entries of Section 5.2), transcribed by hand,
//! against the generated matrices of `reverse_six_bar`.
//!
//! Independence: everything on the "paper" side is computed here from the spec
//! file (`linkgen::spec::Spec`) -- the lengths l_i, d_i, the angles phi_i, the
//! primed angle theta2' of chain 2, the rocker and link angles theta4, theta5
//! (our own circle-intersection solve of the four-bar O4-O5-O6-O3 on the boom)
//! and their derivatives d(theta4)/d(theta3), d(theta5)/d(theta3) (our own
//! velocity analysis, cross-checked by central differences of the solve). The
//! only generated function used on the input side is `phi_k2`, to turn random
//! drive lengths into joint positions (theta2, theta3), as the brief prescribes.
//!
//! # Notation and conventions (CCW positive about +z, ground frame O0)
//! * theta2 = absolute angle of O2->O3 (l2 = |O2O3|);
//!   theta3 = angle of O3->tip relative to theta2 (paper-notes §2).
//! * d_i = |O_i M_i|, phi_i = angle of d_i measured from l_i:
//!   body 2: from O2->O3; body 3: from O3->tip; body 4: l4 = O4->O5;
//!   body 5: l5 = O5->O6.
//! * Chain 2 (O2-O4-O5-O6): l2' = |O2O4| and theta2' = theta2 + gamma, gamma
//!   the signed angle from O2->O3 to O2->O4 (paper-notes §3). theta4 is
//!   the angle of O4->O5 relative to O2->O4 and theta5 that of O5->O6 relative
//!   to O4->O5, so theta2'+theta4 and theta2'+theta4+theta5 are the absolute
//!   angles of the rocker and link lines. With theta3 fixed the four-bar is
//!   rigid on the boom, so theta4, theta5 depend on theta3 only.
//! * Gravity: phi0 is the ground pitch (Eq. 22); the height in the Earth frame
//!   of a ground-frame point (x, y) is x sin(phi0) + y cos(phi0), so a vector of
//!   length d at ground angle a contributes d sin(a + phi0) (Eq. 27).
//! * Eq. 28 column conventions: 2D multiplies (s'^2, th2'^2, th3'^2), 3D
//!   multiplies (s' th2', s' th3', th2' th3'), 4D multiplies (m1 g .. m5 g).
//!
//! # Readings of the garbled text (see also docs/paper-notes.md)
//! * Every leading minus sign was lost in the extraction. Re-derived from the
//!   kinetic energy (x_M = s_v + ... + d cos(.) gives dx/dtheta = -d sin(.)):
//!   1D12, 1D13 (and 1D21, 1D31) and 2D12, 2D13 are negative sums.
//! * Printed "2D23 = 2D32 = m3 l2 d3 s(3+3)": cannot be. From
//!   Euler-Lagrange, 2D23 = dM23/dtheta3 = -m3 l2 d3 sin(theta3+phi3) (th3'^2 in
//!   the theta2 row) and 2D32 = -1/2 dM22/dtheta3 = +m3 l2 d3 sin(theta3+phi3)
//!   (th2'^2 in the theta3 row) (paper-notes §1). Same for Models 1, 2.
//! * 3D13 = -2 m3 d3 cos(theta2+theta3+phi3), 3D23 = -2 m3 l2 d3
//!   sin(theta3+phi3) (minus lost, paper-notes §1). Both sit in the
//!   th2' th3' column (column 3); all other 3D entries vanish for Model N.
//! * "m4 l2 s2", "m4 l2^2", "m4 l2 c2" (1D12, 1D22, 2D12, and in Models 2 and 3):
//!   read as the rocker as a point mass at O4, i.e. l2 -> l2' = |O2O4| and
//!   theta2 -> theta2' (primes lost; paper-notes §3, §4).
//! * "1D11 = sum m_i": bodies 1-4 (body 5 has no kinetic energy; paper-notes §5).
//! * 4D24, 4D25, 4D34, 4D35: the "l2 c(2+0)" in chain 2 is l2' cos(theta2'+phi0)
//!   and "c 2 4 + 04" is cos(theta2'+theta4+phi0+phi4). Printed 4D35 has lost
//!   its parentheses; read as
//!   [l4 c(2'4+0) + d5 c(2'45+05)] dtheta4/dtheta3 + d5 c(2'45+05) dtheta5/dtheta3,
//!   which is d/dtheta3 of E_pD55 (Eq. 27).
//! * The e_i = (0,0,-1) of bodies 2, 4 in Section 3.1 are ignored: all angles
//!   are CCW positive, as in the spec (paper-notes §1).
//! * Model 1 (Section 5.2 (1)) replaces Eqs. 29, 30 (and 35, 36) but NOT Eq. 31.
//!   Read: 3D stays as in Eq. 31 -- its two entries involve only the bucket and
//!   only the th2' th3' column, so they survive both the two-bar reduction and
//!   the dropping of the s_v columns. The 4D of Eq. 32 stays complete in every
//!   model (paper-notes §6). The s_v ROW of Model 1 keeps 1D12, 1D13,
//!   2D12, 2D13, 3D13 (the text lists them), only the s_v COLUMNS are zero.
//! * Model 2 lists 1D12, 1D22, 1D32 and 2D12, 2D32 (column theta2 only), 3D = 0.
//!   Its 1D32 = m3 (d3^2 + l2 d3 c(3+3) + I3/m3) is 1D23 of Eq. 29, and its
//!   2D32 gets the + sign of the re-derived Eq. 30.
//! * Model 3 lists 1D11 = sum m_i (bodies 1-4), 1D21 (= 1D12 of Eq. 29, with
//!   the m4 term) and 1D31 (= 1D13), 2D = 3D = 0.
//!
//! # Normalisation
//! For each matrix kind (1D, 2D, 3D, 4D) separately: max |generated - paper|
//! over the entries, divided by max |paper| over the entries of the same
//! variant's matrix at the same state; where the paper matrix of that variant
//! is identically zero (3D of Models 2, 3; 2D of Model 3), the divisor is the
//! max entry of the Model N paper matrix of the same kind at the same state.
//! Tolerance 1e-9.

// `!(x <= tol)` on purpose: a NaN must fail the comparison.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

mod common;
use common::{pt, spec};
use linkgen::generated::reverse_six_bar as zbar;
use linkgen::runtime::DriveMotion;
use linkgen::spec::Spec;
use nalgebra::{Matrix3, SMatrix, Vector2, Vector3};
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};

type V2 = Vector2<f64>;
type M35 = SMatrix<f64, 3, 5>;

const TOL: f64 = 1e-9;
const BODIES: [&str; 5] = ["vehicle", "boom", "bucket", "rocker", "link"];

fn ang(v: V2) -> f64 {
    v.y.atan2(v.x)
}

fn cross(a: V2, b: V2) -> f64 {
    a.x * b.y - a.y * b.x
}

fn rot(v: V2, a: f64) -> V2 {
    let (s, c) = a.sin_cos();
    V2::new(c * v.x - s * v.y, s * v.x + c * v.y)
}

/// Mass properties of the five bodies (spec order = paper bodies 1..5).
#[derive(Clone, Copy, Debug)]
struct Bodies {
    m: [f64; 5],
    izz: [f64; 5],
    com: [V2; 5],
    g: f64,
}

impl Bodies {
    fn from_spec(spec: &Spec) -> Bodies {
        let mut b = Bodies {
            m: [0.0; 5],
            izz: [0.0; 5],
            com: [V2::zeros(); 5],
            g: spec.gravity(),
        };
        for (i, n) in BODIES.iter().enumerate() {
            let body = spec.body(n).unwrap_or_else(|| panic!("body {n} in spec"));
            b.m[i] = body.mass;
            b.izz[i] = body.izz;
            b.com[i] = V2::new(body.com[0], body.com[1]);
        }
        b
    }

    /// A second, deliberately different parameter set: checks that the
    /// generated code reads every mass property from `Params`.
    fn perturbed(&self) -> Bodies {
        let mut b = *self;
        let fm = [1.07, 0.93, 1.21, 1.15, 0.8];
        let fi = [0.9, 1.3, 0.7, 1.6, 2.0];
        let dc = [[0.05, -0.02], [0.04, -0.06], [-0.07, 0.05], [0.03, 0.04], [-0.02, 0.03]];
        for i in 0..5 {
            b.m[i] *= fm[i];
            b.izz[i] *= fi[i];
            b.com[i] += V2::new(dc[i][0], dc[i][1]);
        }
        b.g = 9.80665;
        b
    }

    fn params(&self) -> zbar::Params {
        zbar::Params {
            m_vehicle: self.m[0],
            izz_vehicle: self.izz[0],
            com_vehicle_x: self.com[0].x,
            com_vehicle_y: self.com[0].y,
            m_boom: self.m[1],
            izz_boom: self.izz[1],
            com_boom_x: self.com[1].x,
            com_boom_y: self.com[1].y,
            m_bucket: self.m[2],
            izz_bucket: self.izz[2],
            com_bucket_x: self.com[2].x,
            com_bucket_y: self.com[2].y,
            m_rocker: self.m[3],
            izz_rocker: self.izz[3],
            com_rocker_x: self.com[3].x,
            com_rocker_y: self.com[3].y,
            m_link: self.m[4],
            izz_link: self.izz[4],
            com_link_x: self.com[4].x,
            com_link_y: self.com[4].y,
            g: self.g,
        }
    }
}

/// The paper's geometric constants (Figure 4) from the spec's reference
/// configuration, and the four-bar on the boom.
struct Geo {
    th2_ref: f64,
    th3_ref: f64,
    l2: f64,
    d2: f64,
    phi2: f64,
    d3: f64,
    phi3: f64,
    l2p: f64,
    gamma: f64,
    l4: f64,
    d4: f64,
    phi4: f64,
    l5: f64,
    d5: f64,
    phi5: f64,
    // reference positions (boom at its reference pose)
    o3: V2,
    o4: V2,
    o6: V2,
    branch: f64,
}

impl Geo {
    fn new(spec: &Spec, b: &Bodies) -> Geo {
        let (o2, o3, o4, o5, o6, tip) = (
            pt(spec, "O2"),
            pt(spec, "O3"),
            pt(spec, "O4"),
            pt(spec, "O5"),
            pt(spec, "O6"),
            pt(spec, "tip"),
        );
        let [_, m2, m3, m4, m5] = b.com;
        let th2_ref = ang(o3 - o2);
        let th3_ref = ang(tip - o3) - th2_ref;
        Geo {
            th2_ref,
            th3_ref,
            l2: (o3 - o2).norm(),
            d2: (m2 - o2).norm(),
            phi2: ang(m2 - o2) - ang(o3 - o2),
            d3: (m3 - o3).norm(),
            phi3: ang(m3 - o3) - ang(tip - o3),
            l2p: (o4 - o2).norm(),
            gamma: ang(o4 - o2) - ang(o3 - o2),
            l4: (o5 - o4).norm(),
            d4: (m4 - o4).norm(),
            phi4: ang(m4 - o4) - ang(o5 - o4),
            l5: (o6 - o5).norm(),
            d5: (m5 - o5).norm(),
            phi5: ang(m5 - o5) - ang(o6 - o5),
            o3,
            o4,
            o6,
            branch: cross(o6 - o4, o5 - o4).signum(),
        }
    }

    /// O5 and O6 in the boom frame (boom at its reference pose) for the bucket
    /// at relative angle theta3: circle(O4, l4) meets circle(O6, l5) on the
    /// reference branch. None if the four-bar cannot close.
    fn four_bar(&self, th3: f64) -> Option<(V2, V2)> {
        let o6 = self.o3 + rot(self.o6 - self.o3, th3 - self.th3_ref);
        let dv = o6 - self.o4;
        let d = dv.norm();
        let a = (self.l4 * self.l4 - self.l5 * self.l5 + d * d) / (2.0 * d);
        let h2 = self.l4 * self.l4 - a * a;
        if !(h2 > 0.0) {
            return None;
        }
        let u = dv / d;
        let n = V2::new(-u.y, u.x);
        Some((self.o4 + a * u + self.branch * h2.sqrt() * n, o6))
    }

    /// (theta4, theta5) at theta3 (paper chain-2 angles, see the header).
    fn th45(&self, th3: f64) -> (f64, f64) {
        let (o5, o6) = self.four_bar(th3).expect("four-bar closes");
        // absolute angle of O4->O5 at the reference boom pose, minus theta2'_ref
        let th2p_ref = self.th2_ref + self.gamma;
        let a4 = ang(o5 - self.o4);
        let a5 = ang(o6 - o5);
        (a4 - th2p_ref, a5 - a4)
    }

    /// d(theta4)/d(theta3), d(theta5)/d(theta3) by velocity analysis of the
    /// four-bar (implicit differentiation of |O6 - O5| = l5 with O3, O4 fixed
    /// on the boom): bucket rate 1 about O3, v6 = k x (O6 - O3); rocker rate
    /// w4 from (O6 - O5).(v6 - w4 k x (O5 - O4)) = 0; link absolute rate
    /// w5 = cross(O6 - O5, v6 - v5) / l5^2; theta5 is relative to the rocker.
    fn dth45(&self, th3: f64) -> (f64, f64) {
        let (o5, o6) = self.four_bar(th3).expect("four-bar closes");
        let k = |r: V2| V2::new(-r.y, r.x);
        let v6 = k(o6 - self.o3);
        let w4 = cross(o6 - self.o3, o6 - o5) / cross(o5 - self.o4, o6 - o5);
        let v5 = w4 * k(o5 - self.o4);
        let w5 = cross(o6 - o5, v6 - v5) / (o6 - o5).norm_squared();
        (w4, w5 - w4)
    }
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Model {
    N,
    One,
    Two,
    Three,
}

struct Paper {
    d1: Matrix3<f64>,
    d2: Matrix3<f64>,
    d3: Matrix3<f64>,
    d4: M35,
}

/// Eq. 32, the gravity matrix 4D, the same in every model.
fn eq32_gravity(g: &Geo, th2: f64, th3: f64, phi0: f64) -> M35 {
    let (l2, d2, d3, l2p, l4, d4, d5) = (g.l2, g.d2, g.d3, g.l2p, g.l4, g.d4, g.d5);
    let (phi2, phi3, phi4, phi5) = (g.phi2, g.phi3, g.phi4, g.phi5);
    let th2p = th2 + g.gamma;
    let (th4, th5) = g.th45(th3);
    let (dth4, dth5) = g.dth45(th3);
    let c = f64::cos;
    let sp0 = phi0.sin();
    let d4_22 = d2 * c(th2 + phi0 + phi2);
    let d4_23 = l2 * c(th2 + phi0) + d3 * c(th2 + th3 + phi0 + phi3);
    let d4_24 = l2p * c(th2p + phi0) + d4 * c(th2p + th4 + phi0 + phi4);
    let d4_25 = l2p * c(th2p + phi0) + l4 * c(th2p + th4 + phi0) + d5 * c(th2p + th4 + th5 + phi0 + phi5);
    let d4_33 = d3 * c(th2 + th3 + phi0 + phi3);
    let d4_34 = d4 * c(th2p + th4 + phi0 + phi4) * dth4;
    let d4_35 = (l4 * c(th2p + th4 + phi0) + d5 * c(th2p + th4 + th5 + phi0 + phi5)) * dth4
        + d5 * c(th2p + th4 + th5 + phi0 + phi5) * dth5;
    #[rustfmt::skip]
    let d4m = M35::from_row_slice(&[
        sp0, sp0,   sp0,   sp0,   sp0,
        0.0, d4_22, d4_23, d4_24, d4_25,
        0.0, 0.0,   d4_33, d4_34, d4_35,
    ]);
    d4m
}

/// Eqs. 29-32 (Model N) and the Section 5.2 replacements (Models 1-3).
fn paper(model: Model, g: &Geo, b: &Bodies, th2: f64, th3: f64, phi0: f64) -> Paper {
    let [m1, m2, m3, m4, _m5] = b.m;
    let (i2, i3) = (b.izz[1], b.izz[2]);
    let (l2, d2, d3, l2p) = (g.l2, g.d2, g.d3, g.l2p);
    let (phi2, phi3) = (g.phi2, g.phi3);
    let th2p = th2 + g.gamma;
    let (s, c) = (f64::sin, f64::cos);

    // s2+2, s2, s23+3, s2', and the cosines; s3+3, c3+3
    let (s22, c22) = (s(th2 + phi2), c(th2 + phi2));
    let (s2, c2) = (s(th2), c(th2));
    let (s233, c233) = (s(th2 + th3 + phi3), c(th2 + th3 + phi3));
    let (s33, c33) = (s(th3 + phi3), c(th3 + phi3));
    let (s2p, c2p) = (s(th2p), c(th2p));

    // ---- Eq. 29 (Model N)
    let n11 = m1 + m2 + m3 + m4;
    let n12 = -(m2 * d2 * s22 + m3 * (l2 * s2 + d3 * s233) + m4 * l2p * s2p);
    let n13 = -(m3 * d3 * s233);
    let n22 = m2 * (d2 * d2 + i2 / m2) + m3 * (l2 * l2 + d3 * d3 + 2.0 * l2 * d3 * c33 + i3 / m3) + m4 * l2p * l2p;
    let n23 = m3 * (d3 * d3 + l2 * d3 * c33 + i3 / m3);
    let n33 = m3 * (d3 * d3 + i3 / m3);
    // ---- Eq. 30 (Model N), columns (s'^2, th2'^2, th3'^2)
    let e12 = -(m2 * d2 * c22 + m3 * (l2 * c2 + d3 * c233) + m4 * l2p * c2p);
    let e13 = -(m3 * d3 * c233);
    let e23 = -(m3 * l2 * d3 * s33); // re-derived sign: minus in row 2
    let e32 = m3 * l2 * d3 * s33; // and plus in row 3
                                  // ---- Eq. 31 (Model N), columns (s' th2', s' th3', th2' th3')
    let f13 = -2.0 * m3 * d3 * c233;
    let f23 = -2.0 * m3 * l2 * d3 * s33;
    // ---- Eq. 32: complete in every model
    let d4m = eq32_gravity(g, th2, th3, phi0);

    match model {
        Model::N => Paper {
            d1: Matrix3::new(n11, n12, n13, n12, n22, n23, n13, n23, n33),
            d2: Matrix3::new(0.0, e12, e13, 0.0, 0.0, e23, 0.0, e32, 0.0),
            d3: Matrix3::new(0.0, 0.0, f13, 0.0, 0.0, f23, 0.0, 0.0, 0.0),
            d4: d4m,
        },
        Model::One => {
            // Section 5.2 (1): two-bar (boom + bucket), 1D_i1 = 0, 2D_ii = 2D_i1 = 0.
            let a12 = -(m2 * d2 * s22 + m3 * (l2 * s2 + d3 * s233));
            let a13 = -(m3 * d3 * s233);
            let a22 = m2 * (d2 * d2 + i2 / m2) + m3 * (l2 * l2 + d3 * d3 + 2.0 * l2 * d3 * c33 + i3 / m3);
            let a33 = m3 * (d3 * d3 + i3 / m3);
            let a23 = m3 * (d3 * d3 + l2 * d3 * c33 + i3 / m3);
            let b12 = -(m2 * d2 * c22 + m3 * (l2 * c2 + d3 * c233));
            let b13 = -(m3 * d3 * c233);
            let b23 = -(m3 * l2 * d3 * s33);
            let b32 = m3 * l2 * d3 * s33;
            Paper {
                d1: Matrix3::new(0.0, a12, a13, 0.0, a22, a23, 0.0, a23, a33),
                d2: Matrix3::new(0.0, b12, b13, 0.0, 0.0, b23, 0.0, b32, 0.0),
                // Eq. 31 not replaced for Model 1 (see header)
                d3: Matrix3::new(0.0, 0.0, f13, 0.0, 0.0, f23, 0.0, 0.0, 0.0),
                d4: d4m,
            }
        }
        Model::Two => {
            // Section 5.2 (2): 1D12, 1D22, 1D32; 2D12, 2D32; 3D = 0.
            Paper {
                d1: Matrix3::new(0.0, n12, 0.0, 0.0, n22, 0.0, 0.0, n23, 0.0),
                d2: Matrix3::new(0.0, e12, 0.0, 0.0, 0.0, 0.0, 0.0, e32, 0.0),
                d3: Matrix3::zeros(),
                d4: d4m,
            }
        }
        Model::Three => {
            // Section 5.2 (3): 1D11, 1D21, 1D31; 2D = 3D = 0.
            Paper {
                d1: Matrix3::new(n11, 0.0, 0.0, n12, 0.0, 0.0, n13, 0.0, 0.0),
                d2: Matrix3::zeros(),
                d3: Matrix3::zeros(),
                d4: d4m,
            }
        }
    }
}

fn generated(model: Model, p: &zbar::Params, q: &Vector3<f64>, phi0: f64) -> zbar::DMatrices {
    let r = match model {
        Model::N => zbar::model_n::d_matrices(p, q, phi0),
        Model::One => zbar::model_1::d_matrices(p, q, phi0),
        Model::Two => zbar::model_2::d_matrices(p, q, phi0),
        Model::Three => zbar::model_3::d_matrices(p, q, phi0),
    };
    r.unwrap_or_else(|e| panic!("{model:?} d_matrices at {q:?}: {e}"))
}

/// `count` random joint states over the strokes (lift [1.225, 1.994], tilt
/// [1.80, 2.25], s_v in [-3, 3], phi0 in [-0.25, 0.25]), via phi_k2.
fn random_states(spec: &Spec, count: usize, seed: u64) -> Vec<(Vector3<f64>, f64)> {
    let lift = spec.cylinder("lift").unwrap().stroke;
    let tilt = spec.cylinder("tilt").unwrap().stroke;
    assert_eq!(lift, [1.225, 1.994]);
    assert_eq!(tilt, [1.80, 2.25]);
    let mut rng = StdRng::seed_from_u64(seed);
    (0..count)
        .map(|_| {
            let drive = Vector3::new(
                rng.gen_range(-3.0..3.0),
                rng.gen_range(lift[0]..=lift[1]),
                rng.gen_range(tilt[0]..=tilt[1]),
            );
            let m = DriveMotion {
                q: drive,
                ..Default::default()
            };
            let j = zbar::phi_k2(&m).unwrap_or_else(|e| panic!("phi_k2 at drive {drive:?}: {e}"));
            (j.q, rng.gen_range(-0.25..0.25))
        })
        .collect()
}

fn rel<const C: usize>(gen: &SMatrix<f64, 3, C>, want: &SMatrix<f64, 3, C>, scale: f64) -> f64 {
    (gen - want).amax() / scale
}

/// Runs one variant over the random states and both parameter sets; returns the
/// worst relative difference per matrix kind.
fn compare(model: Model) -> [f64; 4] {
    let spec = spec();
    let base = Bodies::from_spec(&spec);
    let mut worst = [0.0f64; 4];
    for (set, bodies) in [base, base.perturbed()].iter().enumerate() {
        let geo = Geo::new(&spec, bodies);
        let p = bodies.params();
        for (k, (q, phi0)) in random_states(&spec, 64, 0x5eed_0000 + set as u64).iter().enumerate() {
            let (th2, th3) = (q[1], q[2]);
            let want = paper(model, &geo, bodies, th2, th3, *phi0);
            let full = paper(Model::N, &geo, bodies, th2, th3, *phi0);
            let got = generated(model, &p, q, *phi0);
            let scale3 = |w: &Matrix3<f64>, n: &Matrix3<f64>| if w.amax() > 0.0 { w.amax() } else { n.amax() };
            let e = [
                rel(&got.d1, &want.d1, scale3(&want.d1, &full.d1)),
                rel(&got.d2, &want.d2, scale3(&want.d2, &full.d2)),
                rel(&got.d3, &want.d3, scale3(&want.d3, &full.d3)),
                rel(&got.d4, &want.d4, want.d4.amax()),
            ];
            for i in 0..4 {
                if !(e[i] <= TOL) {
                    let (g, w) = match i {
                        0 => (format!("{}", got.d1), format!("{}", want.d1)),
                        1 => (format!("{}", got.d2), format!("{}", want.d2)),
                        2 => (format!("{}", got.d3), format!("{}", want.d3)),
                        _ => (format!("{}", got.d4), format!("{}", want.d4)),
                    };
                    panic!(
                        "{model:?}, parameter set {set}, state {k} (q = {q:?}, phi0 = {phi0}): {}D differs by {:.3e} \
                         (relative to the max entry)\ngenerated:{g}paper:{w}",
                        i + 1,
                        e[i]
                    );
                }
                worst[i] = worst[i].max(e[i]);
            }
        }
    }
    eprintln!(
        "{model:?}: worst relative difference 1D {:.2e}, 2D {:.2e}, 3D {:.2e}, 4D {:.2e} (128 states, 2 parameter sets)",
        worst[0], worst[1], worst[2], worst[3]
    );
    worst
}

#[test]
fn model_n_matches_eqs_29_to_32() {
    compare(Model::N);
}

#[test]
fn model_1_matches_section_5_2_entries() {
    compare(Model::One);
}

#[test]
fn model_2_matches_section_5_2_entries() {
    compare(Model::Two);
}

#[test]
fn model_3_matches_section_5_2_entries() {
    compare(Model::Three);
}

/// Our own theta4, theta5 derivatives (velocity analysis) against central
/// differences of our own numeric four-bar solve, over the bucket's range on
/// the strokes. Guards the 4D34, 4D35 transcription input, not generated code.
#[test]
fn four_bar_derivatives_match_central_differences() {
    let spec = spec();
    let bodies = Bodies::from_spec(&spec);
    let geo = Geo::new(&spec, &bodies);
    // the reference configuration closes on the reference branch with theta4 = its spec value
    let (t4, _) = geo.th45(geo.th3_ref);
    let want4 = ang(pt(&spec, "O5") - pt(&spec, "O4")) - ang(pt(&spec, "O4") - pt(&spec, "O2"));
    assert!((t4 - want4).abs() < 1e-12, "theta4 at reference {t4} vs {want4}");
    let h = 1e-5;
    let mut worst = 0.0f64;
    for (q, _) in random_states(&spec, 64, 77) {
        let th3 = q[2];
        let (a4, a5) = geo.dth45(th3);
        let (p4, p5) = geo.th45(th3 + h);
        let (m4, m5) = geo.th45(th3 - h);
        let (f4, f5) = ((p4 - m4) / (2.0 * h), (p5 - m5) / (2.0 * h));
        let e = ((a4 - f4).abs()).max((a5 - f5).abs()) / a4.abs().max(a5.abs()).max(1.0);
        worst = worst.max(e);
    }
    eprintln!("four-bar: analytic vs central-difference dtheta4/dtheta3, dtheta5/dtheta3: worst {worst:.2e}");
    assert!(worst < 1e-8, "four-bar derivative mismatch {worst}");
}
