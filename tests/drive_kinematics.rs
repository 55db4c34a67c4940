//! The shared kinematics pass: the generated `drive_kinematics` (one pass of
//! Phi_k2 per sample, `DriveKinematics`) and every variant's `phi_d1_kin` /
//! `phi_d2_kin` / `phi_d2_jacobian_kin` on it, through the runtime traits
//! (`with_drive_kinematics`, `phi_d1_shared`, `phi_d2_shared`,
//! `phi_d2_jacobian_shared`).
//!
//! - the shared path against each variant's own single call, on every sample
//!   of the validation run and on a grid beyond the strokes (with non-finite
//!   inputs), for every variant of every linkage, and the shared Jacobian
//!   against Richardson-corrected central differences of `phi_d2`;
//! - the pass's poses and point accelerations against the numeric reference
//!   simulator (`linkgen::reference`), which solves the loop equations by
//!   Newton's method and shares no code with the generator;
//! - every rate, acceleration and joint-space Jacobian field against central
//!   differences of the generated positions (`poses`, `points`, `phi_k2`);
//! - a motion that cannot assemble is the error naming the triangle.
//!
//! Run with `--nocapture` to see the measured differences.

use std::collections::BTreeSet;

use linkgen::generated::{reverse_six_bar as r6, LINKAGES};
use linkgen::runtime::{DriveMotion, EvalError, JointMotion, Linkage, Variant};
use linkgen::validation::{self, Setup, ValidationConfig};
use nalgebra::{Vector2, Vector3};

mod common;
#[allow(dead_code)] // its `states` only
#[path = "common/batch_check.rs"]
mod batch_check;
use batch_check::{states, State};
#[path = "common/shared_pass_check.rs"]
mod shared_pass_check;
use shared_pass_check::{shared_against_single, shared_jacobian_against_differences, shared_jacobian_against_single};

#[test]
fn shared_pass_equals_single_calls_on_the_validation_run() {
    let s = Setup::load(&common::spec_path()).unwrap();
    let c = ValidationConfig::from_spec(&s.spec).unwrap();
    let v = validation::compute(&s, &c, &mut |_| {}).unwrap();
    let variants: Vec<&dyn Variant> = s.linkage.variants().to_vec();
    for run in &v.runs {
        let st: Vec<State> = v
            .motion
            .iter()
            .zip(&run.reference)
            .map(|(m, r)| (m.drive, [r[1], r[2]], run.phi_r, c.phi0))
            .collect();
        let (ok, failed, worst) = shared_against_single(s.linkage, &variants, &st);
        eprintln!("validation phi_r {:.3}: {ok} ok, {failed} failed, worst rel {worst:.2e}", run.phi_r);
        assert_eq!((ok, failed), (st.len() * variants.len(), 0));
        let (ok, failed, worst) = shared_jacobian_against_single(s.linkage, &variants, &st);
        eprintln!("validation phi_r {:.3}: Jacobian {ok} ok, {failed} failed, worst rel {worst:.2e}", run.phi_r);
        assert_eq!((ok, failed), (st.len() * variants.len(), 0));
        // Differences cost 96 Phi_d2 calls per state and variant: every 16th state.
        let sparse: Vec<State> = st.iter().step_by(16).copied().collect();
        let (checked, unconverged, worst) = shared_jacobian_against_differences(s.linkage, &variants, &sparse);
        eprintln!(
            "validation phi_r {:.3}: Jacobian vs differences, {checked} columns, {unconverged} not converged, worst rel {worst:.2e}",
            run.phi_r
        );
        // Every column is either compared or shown unconverged, nearly all compared.
        assert_eq!(checked + unconverged, sparse.len() * variants.len() * 12);
        assert!(checked > 10 * unconverged, "{checked} compared, {unconverged} not converged");
    }
}

#[test]
fn shared_pass_equals_single_calls_beyond_the_strokes() {
    for l in LINKAGES.iter().copied() {
        let spec = linkgen::spec::Spec::from_path(&common::model_spec_path(l.name())).unwrap();
        let st = states(&spec, 23);
        let (ok, failed, worst) = shared_against_single(l, l.variants(), &st);
        eprintln!("{}: {ok} ok, {failed} failed, worst rel {worst:.2e}", l.name());
        // Both kinds of sample, or the comparison proved little.
        let n = st.len() * l.variants().len();
        assert!(ok > n / 4 && failed > n / 10, "{ok} ok, {failed} failed of {n}");
        let (ok, failed, worst) = shared_jacobian_against_single(l, l.variants(), &st);
        eprintln!("{}: Jacobian {ok} ok, {failed} failed, worst rel {worst:.2e}", l.name());
        assert!(ok > n / 4 && failed > n / 10, "Jacobian: {ok} ok, {failed} failed of {n}");
        let sparse: Vec<State> = st.iter().step_by(5).copied().collect();
        let (checked, unconverged, worst) = shared_jacobian_against_differences(l, l.variants(), &sparse);
        eprintln!("{}: Jacobian vs differences, {checked} columns, {unconverged} not converged, worst rel {worst:.2e}", l.name());
        assert!(checked > 10 * unconverged && checked > sparse.len() * l.variants().len(), "{checked} checked");
    }
}

#[test]
fn an_unassemblable_motion_is_the_triangle_error() {
    let spec = common::spec();
    let cyl = spec.drive_cylinders();
    let mut m = DriveMotion::default();
    // Far beyond the lift stroke: the lift triangle cannot close.
    m.q = Vector3::new(0.0, cyl[0].stroke[1] * 3.0, 0.5 * (cyl[1].stroke[0] + cyl[1].stroke[1]));
    let e = r6::drive_kinematics(&m).unwrap_err();
    assert!(matches!(e, EvalError::NoAssembly { .. }), "{e:?}");
    for v in r6::VARIANTS {
        assert_eq!(v.phi_d2(&m, &Vector2::new(1e5, 1e4), 4.0, 0.0).unwrap_err(), e, "{}", v.name());
        assert_eq!(v.phi_d2_jacobian(&m, &Vector2::new(1e5, 1e4), 4.0, 0.0).unwrap_err(), e, "{}", v.name());
    }
    let mut seen = None;
    r6::LINKAGE_IMPL.with_drive_kinematics(&m, &mut |k| seen = Some(k.err()));
    assert_eq!(seen, Some(Some(e)));
}

// ------------------------------------------------------------ field checks

/// The field names, from the committed IR (the struct's own description).
fn field_names() -> Vec<String> {
    let path = common::root().join("generated/reverse_six_bar.ir.json");
    let ir: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap();
    let s = ir["structs"].as_array().unwrap().iter().find(|s| s["name"] == "DriveKinematics").unwrap();
    s["fields"].as_array().unwrap().iter().map(|f| f["name"].as_str().unwrap().to_string()).collect()
}

/// A field name split into its derivative prefixes (outside in: "dt", "dq1",
/// "jw1") and the quantity (a second staging's `_2` dropped).
fn split(name: &str) -> (Vec<String>, String) {
    let mut pre = Vec::new();
    let mut rest = name;
    loop {
        let (head, tail) = match rest.split_once('_') {
            Some(x) => x,
            None => break,
        };
        let is_dir = head == "dt"
            || (head.len() == 3 && (head.starts_with("dq") || head.starts_with("jw")) && head[2..].parse::<u8>().is_ok());
        if !is_dir {
            break;
        }
        pre.push(head.to_string());
        rest = tail;
    }
    let q = rest.strip_suffix("_2").unwrap_or(rest).to_string();
    (pre, q)
}

/// A position-level quantity at drive position `q`, from the generated
/// `poses` and `points` (separate functions, checked against the spec's
/// geometry by tests/kinematics.rs): `c_B`, `s_B`, `tx_B`, `ty_B`, `angle_B`
/// (atan2 of the pose), and `tx_B`, `P_x` without the travel (the vehicle
/// frame, as staged), `P_y`, a cylinder length `len_C`.
fn quantity(q: &Vector3<f64>, name: &str) -> Option<f64> {
    let poses = r6::poses(q).ok()?;
    let points = r6::points(q).ok()?;
    for (pre, k) in [("c_", 0), ("s_", 1), ("tx_", 2), ("ty_", 3), ("angle_", 4)] {
        if let Some(b) = name.strip_prefix(pre) {
            if let Some(p) = poses.get(b) {
                return Some([p.c, p.s, p.t.x - q[0], p.t.y, p.s.atan2(p.c)][k]);
            }
        }
    }
    if let Some(c) = name.strip_prefix("len_") {
        return Some(match c {
            "lift" => q[1],
            "tilt" => q[2],
            _ => return None,
        });
    }
    let (p, axis) = name.rsplit_once('_')?;
    let v = points.get(&p.to_uppercase())?;
    Some(match axis {
        "x" => v.x - q[0],
        "y" => v.y,
        _ => return None,
    })
}

/// A joint-space position's drive position (Phi_k1's inverse map, generated).
fn drive_at(j: &Vector3<f64>) -> Vector3<f64> {
    let jm = JointMotion { q: *j, ..Default::default() };
    r6::drive_from_joint(&jm).unwrap().q
}

/// Finite motions inside both strokes (beyond them, near a triangle's limit,
/// the differences' truncation error is no longer small).
fn motion_states() -> Vec<DriveMotion> {
    let spec = common::spec();
    let cyl = spec.drive_cylinders();
    let inside = |m: &DriveMotion| (0..2).all(|c| (cyl[c].stroke[0]..=cyl[c].stroke[1]).contains(&m.q[c + 1]));
    states(&spec, 9)
        .into_iter()
        .map(|s| s.0)
        .filter(|m| m.q.iter().chain(&m.qd).chain(&m.qdd).all(|x| x.is_finite()))
        .filter(inside)
        .filter(|m| r6::drive_kinematics(m).is_ok() && r6::drive_kinematics(&shift(m, 0.01)).is_ok())
        .collect()
}

/// The motion t seconds later along q + qd t + qdd t²/2 (qdd held).
fn shift(m: &DriveMotion, t: f64) -> DriveMotion {
    DriveMotion { q: m.q + m.qd * t + m.qdd * (t * t / 2.0), qd: m.qd + m.qdd * t, qdd: m.qdd }
}

#[test]
fn fields_against_finite_differences() {
    let names = field_names();
    assert!(names.len() > 20, "{names:?}");
    let ms = motion_states();
    assert!(ms.len() >= 10, "{} assembling states", ms.len());
    let mut checked = BTreeSet::new();
    let mut worst = 0.0f64;
    for m in &ms {
        let k = r6::drive_kinematics(m).unwrap();
        let jm = r6::phi_k2(m).unwrap();
        for n in &names {
            let got = k.get(n).unwrap();
            let (pre, q) = split(n);
            let dts = pre.iter().filter(|p| *p == "dt").count();
            let dqs: Vec<usize> = pre.iter().filter(|p| p.starts_with("dq")).map(|p| p[2..].parse().unwrap()).collect();
            let jws: Vec<usize> = pre.iter().filter(|p| p.starts_with("jw")).map(|p| p[2..].parse().unwrap()).collect();
            // The quantity (a rotation Jacobian's is the body's angle) and its
            // joint-space partials: the joint directions outermost.
            let (base, joint_dirs): (String, Vec<usize>) = if let Some(b) = q.strip_prefix("omega_") {
                (format!("angle_{b}"), dqs.clone())
            } else if !jws.is_empty() {
                (format!("angle_{q}"), dqs.iter().chain(&jws).copied().collect())
            } else {
                (q.clone(), dqs.clone())
            };
            let dts = dts + usize::from(q.starts_with("omega_"));
            // Joint rates and accelerations and the travel's acceleration: Phi_k2.
            let expect = if let Some(c) = q.strip_suffix("_dd").filter(|_| pre.is_empty()) {
                let i = ["s_v", "theta2", "theta3"].iter().position(|x| *x == c).unwrap();
                if i == 0 { m.qdd[0] } else { central2(&|t| r6::phi_k2(&shift(m, t)).unwrap().q[i], 1e-3) }
            } else if let Some(c) = q.strip_suffix("_d").filter(|_| pre.is_empty()) {
                let i = ["s_v", "theta2", "theta3"].iter().position(|x| *x == c).unwrap();
                assert!((jm.qd[i] - got).abs() <= 1e-12 * got.abs().max(1.0), "{n}: phi_k2 {}", jm.qd[i]);
                central(&|t| r6::phi_k2(&shift(m, t)).unwrap().q[i], 1e-4)
            } else if dts > 0 && joint_dirs.is_empty() {
                let f = |t: f64| quantity(&shift(m, t).q, &base).unwrap();
                if dts == 1 { central(&f, 1e-4) } else { central2(&f, 1e-3) }
            } else if dts == 0 && !joint_dirs.is_empty() {
                let j0 = jm.q;
                let f = |j: Vector3<f64>| quantity(&drive_at(&j), &base).unwrap();
                let h = 1e-3;
                match joint_dirs.as_slice() {
                    [a] => central(&|t| f(j0 + Vector3::ith(*a, t)), h),
                    [a, b] => {
                        let h = 1e-3;
                        let (ea, eb) = (Vector3::ith(*a, h), Vector3::ith(*b, h));
                        (f(j0 + ea + eb) - f(j0 + ea - eb) - f(j0 - ea + eb) + f(j0 - ea - eb)) / (4.0 * h * h)
                    }
                    _ => panic!("{n}: {joint_dirs:?}"),
                }
            } else if dts == 0 && joint_dirs.is_empty() {
                quantity(&m.q, &base).unwrap_or_else(|| panic!("{n}: no quantity {base}"))
            } else {
                panic!("{n}: mixed time and joint derivatives are not staged here")
            };
            let scale = expect.abs().max(1.0);
            let err = (got - expect).abs() / scale;
            assert!(err <= 2e-5, "{n}: pass {got}, finite differences {expect}");
            worst = worst.max(err);
            checked.insert(n.clone());
        }
    }
    eprintln!("{} fields on {} states, worst |pass - FD| / max(|FD|, 1) {worst:.2e}", checked.len(), ms.len());
    assert_eq!(checked.len(), names.len());
}

/// Central differences with one Richardson step (error O(h^4)).
fn central(f: &dyn Fn(f64) -> f64, h: f64) -> f64 {
    let d = |h: f64| (f(h) - f(-h)) / (2.0 * h);
    (4.0 * d(h / 2.0) - d(h)) / 3.0
}

fn central2(f: &dyn Fn(f64) -> f64, h: f64) -> f64 {
    let d = |h: f64| (f(h) - 2.0 * f(0.0) + f(-h)) / (h * h);
    (4.0 * d(h / 2.0) - d(h)) / 3.0
}

#[test]
fn poses_and_point_accelerations_against_the_reference_simulator() {
    let s = Setup::load(&common::spec_path()).unwrap();
    let rm = &s.reference;
    let names = field_names();
    let mut guess = None;
    let (mut n, mut worst) = (0, 0.0f64);
    for m in motion_states() {
        let k = r6::drive_kinematics(&m).unwrap();
        let sample = linkgen::reference::DriveSample { q: m.q.into(), qd: m.qd.into(), qdd: m.qdd.into() };
        let r = rm.solve(0.0, &sample, &rm.no_load(), 0.0, guess.as_ref()).unwrap();
        for field in &names {
            let (pre, q) = split(field);
            let dts = pre.len();
            if pre.iter().any(|p| p != "dt") {
                continue;
            }
            // Body rotations: the reference's body angle is the rotation from
            // the reference configuration (its body frames are the ground frame there).
            let by_body = |b: &str| rm.body_index(b).map(|i| (r.config.bodies[i], r.velocities[i], r.accelerations[i]));
            let expect = if let Some((b, kind)) = q.strip_prefix("c_").map(|b| (b, 0)).or(q.strip_prefix("s_").map(|b| (b, 1))) {
                let Some((p, v, a)) = by_body(b) else { continue };
                let (c, sn) = (p.theta.cos(), p.theta.sin());
                let (w, al) = (v.theta, a.theta);
                match (kind, dts) {
                    (0, 0) => c,
                    (1, 0) => sn,
                    (0, 2) => -sn * al - c * w * w,
                    (1, 2) => c * al - sn * w * w,
                    _ => continue,
                }
            } else if let Some(b) = q.strip_prefix("omega_") {
                let Some((_, v, a)) = by_body(b) else { continue };
                [v.theta, a.theta][dts.min(1)]
            } else if let Some((p, axis)) = q.rsplit_once('_').filter(|(_, a)| *a == "x" || *a == "y") {
                if dts != 2 {
                    continue;
                }
                let Some(acc) = rm.point_acceleration(&r, &p.to_uppercase()) else { continue };
                // The staged points ride the vehicle frame: add the travel's acceleration.
                if axis == "x" { acc.x - m.qdd[0] } else { acc.y }
            } else {
                continue;
            };
            let got = k.get(field).unwrap();
            let err = (got - expect).abs() / expect.abs().max(1.0);
            assert!(err <= 1e-8, "{field}: pass {got}, reference {expect}");
            worst = worst.max(err);
            n += 1;
        }
        guess = Some(r.config);
    }
    eprintln!("{n} values against the reference, worst rel {worst:.2e}");
    assert!(n > 50, "{n} values checked");
}
