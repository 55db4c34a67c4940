//! Structural and physical properties of the generated dynamics of
//! `reverse_six_bar`, checked against quantities computed in this file.
//!
//! * 1D of Model N and Model F: symmetric and positive definite over a stroke
//!   grid. Models 1, 2, 3 zero out inertia columns (Section 5.2), so their 1D
//!   is not symmetric; for them the test checks the structure instead: the kept
//!   columns equal those of the variant with the same kinetic energy (Model N
//!   for Models 2 and 3), the dropped columns are zero, and Model 1's kept
//!   (theta2, theta3) block is symmetric positive definite.
//! * Kinetic energy = 1/2 q'^T 1D q' (Models N, F), and the potential's gradient
//!   = 4D (m_i g) (all variants; gravity is complete in every model).
//! * Power balance (Models F and N, both genuine Lagrangian models): Q.q' =
//!   d(E_k + E_p)/dt along a smooth joint-space motion with exact q', q'', phi0
//!   != 0; dE/dt by Richardson-extrapolated central differences.
//! * A static hold solved by hand (moment balances with the spec geometry, our
//!   own forward kinematics), fed to Model F's phi_d2.
//! * phi_d1 (drive space) = phi_d1_joint at phi_k2 of the same motion.
//! * Error contract: a load parallel to the boom line is Err(Singular), an
//!   out-of-reach drive length is Err(NoAssembly{triangle}), never NaN.

mod common;
use common::{pt, spec};
use linkgen::generated::reverse_six_bar as zbar;
use linkgen::runtime::{DriveMotion, EvalError, JointMotion};
use linkgen::spec::Spec;
use nalgebra::{Matrix2, Matrix3, SMatrix, Vector2, Vector3};
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use std::f64::consts::PI;

type V2 = Vector2<f64>;

fn com(spec: &Spec, body: &str) -> V2 {
    let b = spec.body(body).unwrap_or_else(|| panic!("body {body} in spec"));
    V2::new(b.com[0], b.com[1])
}

fn cross(a: V2, b: V2) -> f64 {
    a.x * b.y - a.y * b.x
}

fn rot(v: V2, a: f64) -> V2 {
    let (s, c) = a.sin_cos();
    V2::new(c * v.x - s * v.y, s * v.x + c * v.y)
}

const P: zbar::Params = zbar::Params::DEFAULT;

fn stroke(spec: &Spec, name: &str) -> [f64; 2] {
    spec.cylinder(name).unwrap_or_else(|| panic!("cylinder {name}")).stroke
}

/// Joint positions over an n x n grid of the lift and tilt strokes (endpoints
/// included), via phi_k2.
fn stroke_grid(spec: &Spec, n: usize) -> Vec<Vector3<f64>> {
    let (lift, tilt) = (stroke(spec, "lift"), stroke(spec, "tilt"));
    let mut out = Vec::new();
    for i in 0..n {
        for k in 0..n {
            let l = lift[0] + (lift[1] - lift[0]) * i as f64 / (n - 1) as f64;
            let t = tilt[0] + (tilt[1] - tilt[0]) * k as f64 / (n - 1) as f64;
            let s_v = 1.7 * (i as f64 - k as f64) / n as f64;
            let m = DriveMotion {
                q: Vector3::new(s_v, l, t),
                ..Default::default()
            };
            out.push(
                zbar::phi_k2(&m)
                    .unwrap_or_else(|e| panic!("phi_k2 at lift {l}, tilt {t}: {e}"))
                    .q,
            );
        }
    }
    out
}

fn all_dm(q: &Vector3<f64>, phi0: f64) -> [(&'static str, zbar::DMatrices); 5] {
    let u =
        |r: Result<zbar::DMatrices, EvalError>, n: &str| r.unwrap_or_else(|e| panic!("{n} d_matrices at {q:?}: {e}"));
    [
        ("model_1", u(zbar::model_1::d_matrices(&P, q, phi0), "model_1")),
        ("model_2", u(zbar::model_2::d_matrices(&P, q, phi0), "model_2")),
        ("model_3", u(zbar::model_3::d_matrices(&P, q, phi0), "model_3")),
        ("model_n", u(zbar::model_n::d_matrices(&P, q, phi0), "model_n")),
        ("model_f", u(zbar::model_f::d_matrices(&P, q, phi0), "model_f")),
    ]
}

// ---------------------------------------------------------------- 1D properties

/// Model N and Model F: 1D symmetric (|D - D^T|max <= 1e-12 |D|max) and
/// positive definite (Cholesky succeeds, smallest eigenvalue > 0) over a 9 x 9
/// stroke grid at three pitches.
#[test]
fn d1_symmetric_positive_definite_model_n_and_f() {
    let spec = spec();
    let mut min_ratio = [f64::INFINITY; 2];
    let mut worst_asym = [0.0f64; 2];
    for q in stroke_grid(&spec, 9) {
        for phi0 in [-0.15, 0.0, 0.2] {
            let dms = all_dm(&q, phi0);
            for (k, (name, dm)) in [&dms[3], &dms[4]].iter().enumerate() {
                let d = dm.d1;
                let asym = (d - d.transpose()).amax() / d.amax();
                assert!(asym <= 1e-12, "{name}: 1D not symmetric at {q:?}: {asym:e}\n{d}");
                assert!(d.cholesky().is_some(), "{name}: 1D not positive definite at {q:?}\n{d}");
                let ev = d.symmetric_eigenvalues();
                let ratio = ev.min() / ev.max();
                assert!(ratio > 0.0, "{name}: eigenvalues {ev:?} at {q:?}");
                worst_asym[k] = worst_asym[k].max(asym);
                min_ratio[k] = min_ratio[k].min(ratio);
            }
        }
    }
    eprintln!(
        "1D: model_n asym {:.1e}, min eig/max eig {:.3e}; model_f asym {:.1e}, min eig/max eig {:.3e}",
        worst_asym[0], min_ratio[0], worst_asym[1], min_ratio[1]
    );
}

fn col(m: &Matrix3<f64>, j: usize) -> Vector3<f64> {
    m.column(j).into_owned()
}

/// Models 1, 2, 3 (Section 5.2): which inertia columns are kept.
/// * Model 1 (kinetic boom + bucket, inertia coordinates theta2, theta3):
///   1D, 2D s_v columns zero, 3D s_v columns (s' th2', s' th3') zero; the
///   (theta2, theta3) block of 1D symmetric positive definite.
/// * Model 2 (Model N's kinetic energy, theta2 only): 1D and 2D equal Model N's
///   in column theta2 and are zero elsewhere; 3D = 0.
/// * Model 3 (Model N's kinetic energy, s_v only): 1D equals Model N's in
///   column s_v, zero elsewhere; 2D = 3D = 0.
/// * 4D of every variant equals Model F's (gravity complete, paper-notes §6).
///
/// Relative tolerance 1e-12 against the Model N matrix's max entry.
#[test]
fn reduced_variants_keep_exactly_their_columns() {
    let spec = spec();
    for q in stroke_grid(&spec, 7) {
        for phi0 in [-0.1, 0.13] {
            let [(_, m1), (_, m2), (_, m3), (_, mn), (_, mf)] = all_dm(&q, phi0);
            let s1 = mn.d1.amax();
            let s2 = mn.d2.amax();
            let s3 = mn.d3.amax();
            let zero = |v: Vector3<f64>, s: f64, what: &str| {
                assert!(v.amax() <= 1e-12 * s, "{what} should be zero at {q:?}: {v:?}");
            };
            let same = |a: Vector3<f64>, b: Vector3<f64>, s: f64, what: &str| {
                assert!((a - b).amax() <= 1e-12 * s, "{what} at {q:?}: {a:?} vs {b:?}");
            };
            // Model 1
            zero(col(&m1.d1, 0), s1, "model_1 1D column s_v");
            zero(col(&m1.d2, 0), s2, "model_1 2D column s'^2");
            zero(col(&m1.d3, 0), s3, "model_1 3D column s'th2'");
            zero(col(&m1.d3, 1), s3, "model_1 3D column s'th3'");
            let b = Matrix2::new(m1.d1[(1, 1)], m1.d1[(1, 2)], m1.d1[(2, 1)], m1.d1[(2, 2)]);
            assert!(
                (b - b.transpose()).amax() <= 1e-12 * b.amax(),
                "model_1 block not symmetric {b}"
            );
            assert!(
                b.cholesky().is_some(),
                "model_1 (theta2, theta3) block not positive definite {b}"
            );
            // Model 2
            same(
                col(&m2.d1, 1),
                col(&mn.d1, 1),
                s1,
                "model_2 1D column theta2 vs model_n",
            );
            zero(col(&m2.d1, 0), s1, "model_2 1D column s_v");
            zero(col(&m2.d1, 2), s1, "model_2 1D column theta3");
            same(
                col(&m2.d2, 1),
                col(&mn.d2, 1),
                s2,
                "model_2 2D column th2'^2 vs model_n",
            );
            zero(col(&m2.d2, 0), s2, "model_2 2D column s'^2");
            zero(col(&m2.d2, 2), s2, "model_2 2D column th3'^2");
            assert!(m2.d3.amax() <= 1e-12 * s3, "model_2 3D should be zero: {}", m2.d3);
            // Model 3
            same(col(&m3.d1, 0), col(&mn.d1, 0), s1, "model_3 1D column s_v vs model_n");
            zero(col(&m3.d1, 1), s1, "model_3 1D column theta2");
            zero(col(&m3.d1, 2), s1, "model_3 1D column theta3");
            assert!(m3.d2.amax() <= 1e-12 * s2, "model_3 2D should be zero: {}", m3.d2);
            assert!(m3.d3.amax() <= 1e-12 * s3, "model_3 3D should be zero: {}", m3.d3);
            // gravity
            for (name, dm) in [("model_1", &m1), ("model_2", &m2), ("model_3", &m3), ("model_n", &mn)] {
                assert!(
                    (dm.d4 - mf.d4).amax() <= 1e-12 * mf.d4.amax(),
                    "{name} 4D differs from model_f at {q:?}:{}{}",
                    dm.d4,
                    mf.d4
                );
            }
        }
    }
}

// ---------------------------------------------------------------- energies

fn energy(name: &str, j: &JointMotion, phi0: f64) -> f64 {
    let e = match name {
        "model_1" => zbar::model_1::energy(&P, j, phi0),
        "model_2" => zbar::model_2::energy(&P, j, phi0),
        "model_3" => zbar::model_3::energy(&P, j, phi0),
        "model_n" => zbar::model_n::energy(&P, j, phi0),
        "model_f" => zbar::model_f::energy(&P, j, phi0),
        _ => unreachable!(),
    }
    .unwrap_or_else(|e| panic!("{name} energy at {j:?}: {e}"));
    e.kinetic + e.potential
}

fn potential(name: &str, q: &Vector3<f64>, phi0: f64) -> f64 {
    let j = JointMotion {
        q: *q,
        ..Default::default()
    };
    energy(name, &j, phi0) // kinetic is zero at rest
}

fn masses_g() -> SMatrix<f64, 5, 1> {
    SMatrix::<f64, 5, 1>::from_column_slice(&[P.m_vehicle, P.m_boom, P.m_bucket, P.m_rocker, P.m_link]) * P.g
}

/// Richardson-extrapolated central difference of f at x (two levels, O(h^6)).
fn richardson(f: &dyn Fn(f64) -> f64, x: f64, h: f64) -> f64 {
    let d = |h: f64| (f(x + h) - f(x - h)) / (2.0 * h);
    let (d1, d2, d3) = (d(h), d(h / 2.0), d(h / 4.0));
    let (r1, r2) = ((4.0 * d2 - d1) / 3.0, (4.0 * d3 - d2) / 3.0);
    (16.0 * r2 - r1) / 15.0
}

/// Model N and F: E_k = 1/2 q'^T 1D q' (1e-12 relative); every variant:
/// dE_p/dq = 4D (m_i g) (Richardson central differences of `energy` at rest,
/// 1e-9 relative to the largest |4D m g| component).
#[test]
fn energies_agree_with_d1_and_d4() {
    let spec = spec();
    let mut rng = StdRng::seed_from_u64(11);
    let mut worst = (0.0f64, 0.0f64);
    for q in stroke_grid(&spec, 6) {
        let phi0 = rng.gen_range(-0.2..0.2);
        let qd = Vector3::new(
            rng.gen_range(-1.5..1.5),
            rng.gen_range(-0.6..0.6),
            rng.gen_range(-0.9..0.9),
        );
        let j = JointMotion {
            q,
            qd,
            qdd: Vector3::zeros(),
        };
        let dms = all_dm(&q, phi0);
        for (name, dm) in &dms {
            if *name == "model_n" || *name == "model_f" {
                let e = match *name {
                    "model_n" => zbar::model_n::energy(&P, &j, phi0),
                    _ => zbar::model_f::energy(&P, &j, phi0),
                }
                .unwrap();
                let want = 0.5 * qd.dot(&(dm.d1 * qd));
                let r = (e.kinetic - want).abs() / want.abs();
                assert!(r <= 1e-12, "{name}: kinetic {} vs 1/2 q'^T 1D q' {want}", e.kinetic);
                worst.0 = worst.0.max(r);
            }
            let grav = dm.d4 * masses_g();
            let mut num = Vector3::zeros();
            for i in 0..3 {
                let f = |x: f64| {
                    let mut qq = q;
                    qq[i] = x;
                    potential(name, &qq, phi0)
                };
                num[i] = richardson(&f, q[i], 1e-3);
            }
            let r = (num - grav).amax() / grav.amax();
            assert!(r <= 1e-9, "{name}: dE_p/dq {num:?} vs 4D m g {grav:?} at {q:?}");
            worst.1 = worst.1.max(r);
        }
    }
    eprintln!(
        "energies: kinetic vs 1/2 q'1Dq' worst {:.2e}; dEp/dq vs 4D m g worst {:.2e}",
        worst.0, worst.1
    );
}

/// A smooth joint-space motion around a mid-stroke pose with exact q', q''.
fn joint_path(center: Vector3<f64>) -> impl Fn(f64) -> JointMotion {
    let a = [0.9, 0.12, 0.22];
    let w = [0.8, 1.3, 1.9];
    let p = [0.3, 1.1, -0.4];
    move |t: f64| {
        let mut j = JointMotion::default();
        for i in 0..3 {
            let x = w[i] * t + p[i];
            j.q[i] = center[i] + a[i] * x.sin();
            j.qd[i] = a[i] * w[i] * x.cos();
            j.qdd[i] = -a[i] * w[i] * w[i] * x.sin();
        }
        j
    }
}

/// Models F and N: Q.q' = d(E_k + E_p)/dt along the path, phi0 = 0.12 and
/// -0.07. Normalisation: sum_i |Q_i q'_i| (no cancellation can flatter the
/// relative error). Tolerance 1e-9.
#[test]
fn generalized_power_equals_energy_rate() {
    let centre = zbar::phi_k2(&DriveMotion {
        q: Vector3::new(0.4, 1.6, 2.02),
        ..Default::default()
    })
    .unwrap()
    .q;
    let path = joint_path(centre);
    for name in ["model_f", "model_n"] {
        let mut worst = 0.0f64;
        for phi0 in [0.12, -0.07] {
            for k in 0..40 {
                let t = 0.173 * k as f64;
                let j = path(t);
                let qf = match name {
                    "model_f" => zbar::model_f::phi_d1_joint(&P, &j, phi0),
                    _ => zbar::model_n::phi_d1_joint(&P, &j, phi0),
                }
                .unwrap_or_else(|e| panic!("{name} phi_d1_joint at {j:?}: {e}"));
                let power = qf.dot(&j.qd);
                let scale: f64 = (0..3).map(|i| (qf[i] * j.qd[i]).abs()).sum();
                let e_of_t = |s: f64| energy(name, &path(s), phi0);
                let rate = richardson(&e_of_t, t, 0.01);
                let r = (power - rate).abs() / scale;
                assert!(
                    r <= 1e-9,
                    "{name}, phi0 {phi0}, t {t}: Q.q' = {power} W, dE/dt = {rate} W (rel {r:e})"
                );
                worst = worst.max(r);
            }
        }
        eprintln!("{name}: |Q.q' - dE/dt| / sum|Q_i q'_i| worst {worst:.2e} (80 samples)");
    }
}

// ---------------------------------------------------------------- static hold by hand

/// The rotation delta about `c` that brings point `p` (reference position) to
/// distance `len` from `q`: |c + R(delta)(p - c) - q| = len. Of the two roots
/// the one nearest the reference (delta = 0) is taken (assembly branch).
fn rotate_to_length(c: V2, p: V2, q: V2, len: f64) -> f64 {
    let a = c - q;
    let r = p - c;
    let kr = V2::new(-r.y, r.x);
    let (ac, bs) = (a.dot(&r), a.dot(&kr)); // a.R(d)r = ac cos d + bs sin d
    let rhs = (len * len - a.norm_squared() - r.norm_squared()) / 2.0;
    let amp = ac.hypot(bs);
    assert!(rhs.abs() < amp, "cannot reach length {len}");
    let base = bs.atan2(ac);
    let dev = (rhs / amp).acos();
    let wrap = |x: f64| (x + PI).rem_euclid(2.0 * PI) - PI;
    let (d1, d2) = (wrap(base + dev), wrap(base - dev));
    if d1.abs() < d2.abs() {
        d1
    } else {
        d2
    }
}

/// Our own forward kinematics at drive lengths (s_v, lift, tilt): every point
/// and centre of mass in the ground frame (plain geometry from the spec).
struct Pose {
    o2: V2,
    o3: V2,
    o4: V2,
    o5: V2,
    o6: V2,
    a0: V2,
    a1: V2,
    b0: V2,
    b1: V2,
    r: V2,
    tip: V2,
    m: [V2; 5],
}

fn forward(spec: &Spec, s_v: f64, lift: f64, tilt: f64) -> Pose {
    let p = |n: &str| pt(spec, n);
    let (o2, o3r, o4r, o5r, o6r) = (p("O2"), p("O3"), p("O4"), p("O5"), p("O6"));
    let (a0, a1r, b0, b1r) = (p("A0"), p("A1"), p("B0"), p("B1"));
    // boom about O2 (vehicle frame, before the translation s_v)
    let d2 = rotate_to_length(o2, a1r, a0, lift);
    let on_boom = |x: V2| o2 + rot(x - o2, d2);
    let (o3, o4, a1) = (on_boom(o3r), on_boom(o4r), on_boom(a1r));
    // rocker about O4: its reference geometry carried by the boom, then rotated
    let rocker_at = |x: V2, d: f64| o4 + rot(rot(x - o4r, d2), d);
    let b1_carried = o4 + rot(b1r - o4r, d2);
    let d4 = rotate_to_length(o4, b1_carried, b0, tilt);
    let (b1, o5) = (rocker_at(b1r, d4), rocker_at(o5r, d4));
    // bucket about O3 so that |O6 - O5| = |O6 - O5|_ref
    let l56 = (o6r - o5r).norm();
    let o6_carried = o3 + rot(o6r - o3r, d2);
    let d3 = rotate_to_length(o3, o6_carried, o5, l56);
    let bucket_at = |x: V2| o3 + rot(rot(x - o3r, d2), d3);
    let o6 = bucket_at(o6r);
    // link: O5 -> O6 line rotated from its reference direction
    let d5 = (o6 - o5).y.atan2((o6 - o5).x) - (o6r - o5r).y.atan2((o6r - o5r).x);
    let link_at = |x: V2| o5 + rot(x - o5r, d5);
    let t = V2::new(s_v, 0.0);
    let m = [
        com(spec, "vehicle") + t,
        on_boom(com(spec, "boom")) + t,
        bucket_at(com(spec, "bucket")) + t,
        rocker_at(com(spec, "rocker"), d4) + t,
        link_at(com(spec, "link")) + t,
    ];
    Pose {
        o2: o2 + t,
        o3: o3 + t,
        o4: o4 + t,
        o5: o5 + t,
        o6: o6 + t,
        a0: a0 + t,
        a1: a1 + t,
        b0: b0 + t,
        b1: b1 + t,
        r: bucket_at(p("R")) + t,
        tip: bucket_at(p("tip")) + t,
        m,
    }
}

/// Cylinder forces (F_lift, F_tilt; positive extends) that hold the mechanism
/// at rest under gravity (pitch phi0) and a load `load` (ground frame) at R.
/// Moment balances:
/// * link O5-O6 (it has mass, so not a two-force member): the bucket's force
///   on the link at O6 is F6 = a e + b n (e = unit O5->O6, n = k x e); moments
///   about O5 give b = -cross(M5 - O5, W5) / l56; a stays unknown;
/// * bucket about O3: cross(O6 - O3, -F6) + cross(M3 - O3, W3) + cross(R - O3, load) = 0 -> a;
/// * rocker about O4: cross(O5 - O4, F6 + W5) + cross(M4 - O4, W4)
///   + F_tilt cross(B1 - O4, u_tilt) = 0 -> F_tilt;
/// * boom + bucket + rocker + link about O2: cross(A1 - O2, F_lift u_lift)
///   + cross(B1 - O2, F_tilt u_tilt) + sum_{i=2..5} cross(M_i - O2, W_i)
///   + cross(R - O2, load) = 0 -> F_lift.
fn hold_by_hand(spec: &Spec, x: &Pose, load: V2, phi0: f64) -> (f64, f64) {
    let g = spec.gravity();
    let gv = g * V2::new(-phi0.sin(), -phi0.cos());
    let w: Vec<V2> = ["vehicle", "boom", "bucket", "rocker", "link"]
        .iter()
        .map(|n| spec.body(n).unwrap().mass * gv)
        .collect();
    let l56 = (x.o6 - x.o5).norm();
    let e = (x.o6 - x.o5) / l56;
    let n = V2::new(-e.y, e.x);
    let b = -cross(x.m[4] - x.o5, w[4]) / l56;
    let rhs = -b * cross(x.o6 - x.o3, n) + cross(x.m[2] - x.o3, w[2]) + cross(x.r - x.o3, load);
    let a = rhs / cross(x.o6 - x.o3, e);
    let f6 = a * e + b * n;
    // check the bucket balance closes
    let bucket_m = cross(x.o6 - x.o3, -f6) + cross(x.m[2] - x.o3, w[2]) + cross(x.r - x.o3, load);
    assert!(bucket_m.abs() < 1e-9 * load.norm().max(1.0), "bucket moment {bucket_m}");
    let ut = (x.b1 - x.b0).normalize();
    let f_tilt = -(cross(x.o5 - x.o4, f6 + w[4]) + cross(x.m[3] - x.o4, w[3])) / cross(x.b1 - x.o4, ut);
    let ul = (x.a1 - x.a0).normalize();
    let mut m = cross(x.b1 - x.o2, f_tilt * ut) + cross(x.r - x.o2, load);
    for (mi, wi) in x.m.iter().zip(&w).skip(1) {
        m += cross(mi - x.o2, *wi);
    }
    let f_lift = -m / cross(x.a1 - x.o2, ul);
    (f_lift, f_tilt)
}

/// Model F's phi_d2 at rest with the hand-computed holding forces returns the
/// known load: F_buck,x0 = F cos(phi_R), F_buck,y0 = F sin(phi_R),
/// F_vehicle = (total weight) sin(phi0) - F_buck,x0, 3M_buck = cross(R - O3, F).
/// Loads: a truly vertical (Earth-frame) 30 kN payload, phi_R = 3pi/2 - phi0,
/// and the paper's 4pi/3 digging load (paper-notes §9). Tolerance 1e-6
/// relative to max(|F|, total weight |sin phi0|) for the forces and to
/// |F| |R - O3| for the moment.
#[test]
fn static_hold_solved_by_hand_model_f() {
    let spec = spec();
    let total_weight: f64 = spec.bodies.iter().map(|b| b.mass).sum::<f64>() * spec.gravity();
    let poses = [
        (0.0, 1.30, 2.10),
        (1.2, 1.60, 1.95),
        (-0.8, 1.90, 2.20),
        (0.3, 1.45, 1.85),
    ];
    let mut worst = [0.0f64; 4];
    for &(s_v, lift, tilt) in &poses {
        let x = forward(&spec, s_v, lift, tilt);
        // our geometry against the generated point positions (a diagnostic of
        // the hand model's input; the balance below uses only `x`)
        let pts = zbar::points(&Vector3::new(s_v, lift, tilt)).unwrap();
        for (name, mine) in [
            ("O3", x.o3),
            ("O4", x.o4),
            ("O5", x.o5),
            ("O6", x.o6),
            ("B1", x.b1),
            ("R", x.r),
            ("tip", x.tip),
        ] {
            let theirs = pts.get(name).unwrap();
            assert!(
                (mine - theirs).norm() < 1e-9,
                "{name}: hand FK {mine:?} vs generated {theirs:?}"
            );
        }
        assert!(((x.a1 - x.a0).norm() - lift).abs() < 1e-12 && ((x.b1 - x.b0).norm() - tilt).abs() < 1e-12);
        for phi0 in [0.0, 0.11, -0.09] {
            for (fmag, phi_r) in [(30e3, 1.5 * PI - phi0), (45e3, 4.0 * PI / 3.0)] {
                let load = fmag * V2::new(phi_r.cos(), phi_r.sin());
                let (f_lift, f_tilt) = hold_by_hand(&spec, &x, load, phi0);
                let m = DriveMotion {
                    q: Vector3::new(s_v, lift, tilt),
                    ..Default::default()
                };
                let est = zbar::model_f::phi_d2(&P, &m, &Vector2::new(f_lift, f_tilt), phi_r, phi0)
                    .unwrap_or_else(|e| panic!("phi_d2: {e}"));
                let want_vehicle = total_weight * phi0.sin() - load.x;
                let want_m3 = cross(x.r - x.o3, load);
                let sf = fmag.max(total_weight * phi0.sin().abs());
                let sm = fmag * (x.r - x.o3).norm();
                let e = [
                    (est.f_buck_x0 - load.x).abs() / sf,
                    (est.f_buck_y0 - load.y).abs() / sf,
                    (est.f_vehicle - want_vehicle).abs() / sf,
                    (est.m_buck3 - want_m3).abs() / sm,
                ];
                let ctx = format!(
                    "pose {:?}, phi0 {phi0}, phi_R {phi_r:.4}, F_lift {f_lift:.2} N, F_tilt {f_tilt:.2} N: got {est:?}, \
                     want F_x {:.3}, F_y {:.3}, F_vehicle {want_vehicle:.3}, M3 {want_m3:.3}",
                    (s_v, lift, tilt),
                    load.x,
                    load.y
                );
                for i in 0..4 {
                    assert!(e[i] <= 1e-6, "component {i} rel {:e}: {ctx}", e[i]);
                    worst[i] = worst[i].max(e[i]);
                }
            }
        }
    }
    eprintln!(
        "static hold: worst rel errors F_x {:.2e}, F_y {:.2e}, F_vehicle {:.2e}, M3 {:.2e}",
        worst[0], worst[1], worst[2], worst[3]
    );
}

// ---------------------------------------------------------------- drive space, errors

/// phi_d1 (drive space) = phi_d1_joint(phi_k2(m)) for every variant at random
/// drive motions over the strokes (1e-9 relative to max |Q_i|).
#[test]
fn drive_space_phi_d1_equals_joint_space_at_phi_k2() {
    let spec = spec();
    let (lift, tilt) = (stroke(&spec, "lift"), stroke(&spec, "tilt"));
    let mut rng = StdRng::seed_from_u64(23);
    let mut worst = 0.0f64;
    for _ in 0..60 {
        let m = DriveMotion {
            q: Vector3::new(
                rng.gen_range(-2.0..2.0),
                rng.gen_range(lift[0]..lift[1]),
                rng.gen_range(tilt[0]..tilt[1]),
            ),
            qd: Vector3::new(
                rng.gen_range(-2.0..2.0),
                rng.gen_range(-0.15..0.15),
                rng.gen_range(-0.15..0.15),
            ),
            qdd: Vector3::new(
                rng.gen_range(-2.0..2.0),
                rng.gen_range(-0.3..0.3),
                rng.gen_range(-0.3..0.3),
            ),
        };
        let phi0 = rng.gen_range(-0.2..0.2);
        let j = zbar::phi_k2(&m).unwrap();
        let pairs = [
            (
                "model_1",
                zbar::model_1::phi_d1(&P, &m, phi0),
                zbar::model_1::phi_d1_joint(&P, &j, phi0),
            ),
            (
                "model_2",
                zbar::model_2::phi_d1(&P, &m, phi0),
                zbar::model_2::phi_d1_joint(&P, &j, phi0),
            ),
            (
                "model_3",
                zbar::model_3::phi_d1(&P, &m, phi0),
                zbar::model_3::phi_d1_joint(&P, &j, phi0),
            ),
            (
                "model_n",
                zbar::model_n::phi_d1(&P, &m, phi0),
                zbar::model_n::phi_d1_joint(&P, &j, phi0),
            ),
            (
                "model_f",
                zbar::model_f::phi_d1(&P, &m, phi0),
                zbar::model_f::phi_d1_joint(&P, &j, phi0),
            ),
        ];
        for (name, a, b) in pairs {
            let (a, b) = (a.unwrap(), b.unwrap());
            let r = (a - b).amax() / b.amax();
            assert!(r <= 1e-9, "{name}: phi_d1 {a:?} vs phi_d1_joint(phi_k2) {b:?} at {m:?}");
            worst = worst.max(r);
        }
    }
    eprintln!("phi_d1 vs phi_d1_joint(phi_k2): worst {worst:.2e}");
}

/// A load parallel to the boom line O2->O3 (phi_R = theta2 or theta2 + pi)
/// makes Eq. 40 singular: every variant's phi_d2 must return
/// Err(EvalError::Singular{..}), never a value (finite or not).
#[test]
fn load_parallel_to_boom_is_singular() {
    let spec = spec();
    let mut failures = Vec::new();
    for drive in [
        Vector3::new(0.0, 1.6, 2.0),
        Vector3::new(0.5, 1.3, 1.9),
        Vector3::new(-1.0, 1.95, 2.2),
    ] {
        let m = DriveMotion {
            q: drive,
            ..Default::default()
        };
        // theta2 by our own geometry (angle of O2->O3), and phi_k2's value
        let x = forward(&spec, drive[0], drive[1], drive[2]);
        let th2 = (x.o3 - x.o2).y.atan2((x.o3 - x.o2).x);
        assert!((th2 - zbar::phi_k2(&m).unwrap().q[1]).abs() < 1e-12);
        for phi_r in [th2, th2 + PI] {
            let f = Vector2::new(2.0e5, -4.0e4);
            let results = [
                ("model_1", zbar::model_1::phi_d2(&P, &m, &f, phi_r, 0.05)),
                ("model_2", zbar::model_2::phi_d2(&P, &m, &f, phi_r, 0.05)),
                ("model_3", zbar::model_3::phi_d2(&P, &m, &f, phi_r, 0.05)),
                ("model_n", zbar::model_n::phi_d2(&P, &m, &f, phi_r, 0.05)),
                ("model_f", zbar::model_f::phi_d2(&P, &m, &f, phi_r, 0.05)),
            ];
            for (name, r) in results {
                match r {
                    // The condition names the line our own geometry found singular.
                    Err(EvalError::Singular { condition }) => {
                        assert!(condition.contains("parallel to the line O2-O3"), "{condition}")
                    }
                    other => failures.push(format!("{name} at drive {:?}, phi_R {phi_r:.6}: {other:?}", drive)),
                }
            }
        }
    }
    assert!(
        failures.is_empty(),
        "expected Err(Singular) for a load along O2->O3:\n{}",
        failures.join("\n")
    );
}

/// `r` is Err(NoAssembly{triangle}) naming a triangle of three spec points "P-J-K"
/// that contains both `pins`.
fn assert_no_assembly(spec: &Spec, r: Result<(), EvalError>, pins: [&str; 2], what: &str) {
    match r {
        Err(EvalError::NoAssembly { triangle }) => {
            let parts: Vec<&str> = triangle.split('-').collect();
            assert_eq!(parts.len(), 3, "{what}: triangle '{triangle}'");
            assert!(
                parts.iter().all(|p| spec.point(p).is_some()),
                "{what}: '{triangle}' names unknown points"
            );
            assert!(
                pins.iter().all(|p| parts.contains(p)),
                "{what}: '{triangle}' does not contain {pins:?}"
            );
        }
        other => panic!("{what}: expected Err(NoAssembly), got {other:?}"),
    }
}

/// Out-of-reach drive lengths: Err(NoAssembly{triangle}) naming a triangle that
/// contains the failing cylinder's two pins, from every function of the drive. Never NaN.
#[test]
fn out_of_reach_drive_is_no_assembly_naming_a_triangle() {
    let spec = spec();
    let check = |r, pins, what: &str| assert_no_assembly(&spec, r, pins, what);
    let f = Vector2::new(1e5, 1e4);
    for (drive, pins) in [
        (Vector3::new(0.0, 3.0, 2.0), ["A0", "A1"]),
        (Vector3::new(0.0, 0.3, 2.0), ["A0", "A1"]),
        (Vector3::new(0.0, 1.6, 4.5), ["B0", "B1"]),
        (Vector3::new(0.0, 1.6, 0.2), ["B0", "B1"]),
    ] {
        let m = DriveMotion {
            q: drive,
            qd: Vector3::new(0.1, 0.1, 0.1),
            qdd: Vector3::zeros(),
        };
        check(zbar::phi_k2(&m).map(|_| ()), pins, &format!("phi_k2 at {drive:?}"));
        check(
            zbar::model_f::phi_d1(&P, &m, 0.1).map(|_| ()),
            pins,
            &format!("model_f phi_d1 at {drive:?}"),
        );
        check(
            zbar::model_f::phi_d2(&P, &m, &f, 4.0, 0.1).map(|_| ()),
            pins,
            &format!("model_f phi_d2 at {drive:?}"),
        );
        check(
            zbar::model_n::phi_d2(&P, &m, &f, 4.0, 0.1).map(|_| ()),
            pins,
            &format!("model_n phi_d2 at {drive:?}"),
        );
        check(
            zbar::model_1::phi_d1(&P, &m, 0.1).map(|_| ()),
            pins,
            &format!("model_1 phi_d1 at {drive:?}"),
        );
    }
}

/// Joint space: the bucket turned by π from its reference angle relative to the boom;
/// the link O5-O6 cannot close (checked by our own distance bound on the four-bar
/// O4-O5-O6-O3 first), and every joint-space function names the O5-O6 triangle.
#[test]
fn unreachable_bucket_angle_is_no_assembly_of_the_four_bar() {
    let spec = spec();
    let check = |r, pins, what: &str| assert_no_assembly(&spec, r, pins, what);
    let (o2, o3, o4, o5, o6, tip) = (
        pt(&spec, "O2"),
        pt(&spec, "O3"),
        pt(&spec, "O4"),
        pt(&spec, "O5"),
        pt(&spec, "O6"),
        pt(&spec, "tip"),
    );
    let ang = |v: V2| v.y.atan2(v.x);
    let th3_ref = ang(tip - o3) - ang(o3 - o2);
    let mid = zbar::phi_k2(&DriveMotion {
        q: Vector3::new(0.0, 1.6, 2.0),
        ..Default::default()
    })
    .unwrap()
    .q;
    let q = Vector3::new(mid[0], mid[1], th3_ref + PI);
    let o6_rot = o3 + rot(o6 - o3, PI);
    let (l45, l56) = ((o5 - o4).norm(), (o6 - o5).norm());
    assert!(
        (o6_rot - o4).norm() > l45 + l56 || (o6_rot - o4).norm() < (l45 - l56).abs(),
        "four-bar closes at +pi"
    );
    let j = JointMotion {
        q,
        ..Default::default()
    };
    check(
        zbar::model_f::d_matrices(&P, &q, 0.0).map(|_| ()),
        ["O5", "O6"],
        "model_f d_matrices, bucket +pi",
    );
    check(
        zbar::model_n::d_matrices(&P, &q, 0.0).map(|_| ()),
        ["O5", "O6"],
        "model_n d_matrices, bucket +pi",
    );
    check(
        zbar::model_f::energy(&P, &j, 0.0).map(|_| ()),
        ["O5", "O6"],
        "model_f energy, bucket +pi",
    );
    check(
        zbar::model_f::phi_d1_joint(&P, &j, 0.0).map(|_| ()),
        ["O5", "O6"],
        "model_f phi_d1_joint, bucket +pi",
    );
}
