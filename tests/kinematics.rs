//! Kinematics checks the generator cannot pass by construction.
//!
//! Every expectation here comes from the spec's geometry (read with
//! `linkgen::spec`), from plain trigonometry or from finite differences of the
//! generated positions, never from the generated code's own intermediate
//! values:
//! - loop closure over both strokes: every spec point mapped through every
//!   pose of a body that carries it, rigid distances, cylinder pin distances;
//! - generated rates and accelerations against central differences;
//! - Phi_k2 against an independent Newton solve of the loop equations;
//! - the bucket-tip pose against hand geometry, its Jacobian against
//!   differences, and drive <-> joint round trips;
//! - errors instead of NaN outside the assembling range.
//!
//! Run with `--nocapture` to see the measured residuals.

use std::collections::BTreeMap;
use std::f64::consts::PI;
use std::path::Path;
use std::sync::OnceLock;

use linkgen::generated::reverse_six_bar as g;
use linkgen::runtime::{DriveMotion, EvalError, JointMotion, Pose};
use linkgen::spec::Spec;
use nalgebra::{Matrix3, Vector2, Vector3};

// ------------------------------------------------------------------ spec data

struct Geo {
    /// Reference coordinates of every point, by spec name.
    pts: BTreeMap<String, Vector2<f64>>,
    /// (body, the points it carries), in spec order.
    bodies: Vec<(String, Vec<String>)>,
    /// Revolute points and the two bodies they join.
    revolutes: Vec<(String, String, String)>,
    /// (name, from, to, stroke) of the drive cylinders, drive order.
    cyls: Vec<(String, String, String, [f64; 2])>,
    /// Reference joint angles theta2, theta3 (their definition in the spec).
    theta_ref: [f64; 2],
}

fn geo() -> &'static Geo {
    static G: OnceLock<Geo> = OnceLock::new();
    G.get_or_init(|| {
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("model/reverse_six_bar.toml");
        let spec = Spec::from_path(&path).unwrap();
        let pts: BTreeMap<String, Vector2<f64>> = spec
            .points
            .iter()
            .map(|p| (p.name.clone(), Vector2::new(p.at[0], p.at[1])))
            .collect();
        let bodies = spec
            .bodies
            .iter()
            .map(|b| {
                let on: Vec<String> = spec
                    .points
                    .iter()
                    .filter(|p| spec.bodies_of_point(&p.name).contains(&b.name.as_str()))
                    .map(|p| p.name.clone())
                    .collect();
                (b.name.clone(), on)
            })
            .collect();
        let revolutes = spec
            .joints
            .iter()
            .filter(|j| j.kind == linkgen::spec::JointKind::Revolute)
            .map(|j| (j.at.clone().unwrap(), j.bodies[0].clone(), j.bodies[1].clone()))
            .collect();
        let cyls = spec
            .drive_cylinders()
            .iter()
            .map(|c| (c.name.clone(), c.from.clone(), c.to.clone(), c.stroke))
            .collect();
        // theta2: absolute angle of O2->O3; theta3: angle of O3->tip relative to theta2.
        let ang = |a: &str, b: &str| {
            let d = pts[b] - pts[a];
            d.y.atan2(d.x)
        };
        let t2 = ang("O2", "O3");
        let t3 = ang("O3", "tip") - t2;
        Geo {
            pts,
            bodies,
            revolutes,
            cyls,
            theta_ref: [t2, t3],
        }
    })
}

fn p0(name: &str) -> Vector2<f64> {
    geo().pts[name]
}

fn stroke(i: usize) -> [f64; 2] {
    geo().cyls[i].3
}

fn linspace(a: f64, b: f64, n: usize) -> impl Iterator<Item = f64> {
    (0..n).map(move |k| a + (b - a) * k as f64 / (n - 1) as f64)
}

const SV: [f64; 3] = [-2.5, 0.0, 3.7];

/// 15 x 15 lift x tilt positions covering both strokes end to end, for each s_v.
fn stroke_grid() -> Vec<Vector3<f64>> {
    let mut v = Vec::new();
    for &s in &SV {
        for l in linspace(stroke(0)[0], stroke(0)[1], 15) {
            for t in linspace(stroke(1)[0], stroke(1)[1], 15) {
                v.push(Vector3::new(s, l, t));
            }
        }
    }
    v
}

fn dm(q: Vector3<f64>, qd: Vector3<f64>, qdd: Vector3<f64>) -> DriveMotion {
    DriveMotion { q, qd, qdd }
}

fn jm(q: Vector3<f64>, qd: Vector3<f64>, qdd: Vector3<f64>) -> JointMotion {
    JointMotion { q, qd, qdd }
}

fn rot(a: f64) -> nalgebra::Matrix2<f64> {
    nalgebra::Matrix2::new(a.cos(), -a.sin(), a.sin(), a.cos())
}

fn wrap(a: f64) -> f64 {
    let mut x = a % (2.0 * PI);
    if x > PI {
        x -= 2.0 * PI;
    }
    if x <= -PI {
        x += 2.0 * PI;
    }
    x
}

/// Largest residual of a named check, printed at the end of a test.
#[derive(Default)]
struct Worst(BTreeMap<&'static str, f64>);

impl Worst {
    fn add(&mut self, what: &'static str, r: f64) {
        assert!(r.is_finite(), "{what}: residual is not finite");
        let e = self.0.entry(what).or_insert(0.0);
        *e = e.max(r);
    }
    fn report(&self, title: &str) {
        eprintln!("{title}:");
        for (k, v) in &self.0 {
            eprintln!("  {k:<58} {v:.3e}");
        }
    }
    fn assert_below(&self, what: &'static str, tol: f64) {
        let r = self.0[what];
        assert!(r <= tol, "{what}: worst residual {r:.3e} exceeds {tol:.1e}");
    }
}

// ------------------------------------------------------------------ loop closure

/// Checks one configuration: every point of every body mapped through the
/// body's pose lands on the point's solved position (so a revolute point
/// lands at the same place from both bodies), poses are rotations, rigid
/// distances keep their reference values, and cylinder pin distances equal
/// the drive lengths (when given).
fn check_configuration(
    w: &mut Worst,
    pose: &dyn Fn(&str) -> Pose,
    point: &dyn Fn(&str) -> Vector2<f64>,
    lengths: Option<[f64; 2]>,
    tag: &'static [&'static str; 5],
) {
    let geo = geo();
    for (body, pts) in &geo.bodies {
        let ps = pose(body);
        w.add(tag[0], (ps.c * ps.c + ps.s * ps.s - 1.0).abs());
        for p in pts {
            w.add(tag[1], (ps.apply(&p0(p)) - point(p)).norm());
        }
        for (i, a) in pts.iter().enumerate() {
            for b in &pts[i + 1..] {
                let d = (point(a) - point(b)).norm();
                w.add(tag[2], (d - (p0(a) - p0(b)).norm()).abs());
            }
        }
    }
    for (p, a, b) in &geo.revolutes {
        w.add(tag[3], (pose(a).apply(&p0(p)) - pose(b).apply(&p0(p))).norm());
    }
    if let Some(l) = lengths {
        for (i, (_, from, to, _)) in geo.cyls.iter().enumerate() {
            w.add(tag[4], ((point(to) - point(from)).norm() - l[i]).abs());
        }
    }
}

#[test]
fn loops_close_over_both_strokes() {
    let mut w = Worst::default();
    for d in stroke_grid() {
        let pts = g::points(&d).unwrap_or_else(|e| panic!("points({d:?}) inside the strokes: {e}"));
        let poses = g::poses(&d).unwrap_or_else(|e| panic!("poses({d:?}) inside the strokes: {e}"));
        let veh = poses.vehicle;
        w.add(
            "vehicle pose = (1, 0, (s_v, 0))",
            (veh.c - 1.0).abs() + veh.s.abs() + (veh.t - Vector2::new(d.x, 0.0)).norm(),
        );
        check_configuration(
            &mut w,
            &|b| poses.get(b).unwrap(),
            &|p| pts.get(p).unwrap(),
            Some([d.y, d.z]),
            &[
                "drive: c^2 + s^2 - 1",
                "drive: |R X0 + t - point| (every body, every point), m",
                "drive: rigid distance - reference distance, m",
                "drive: revolute point from its two bodies, m",
                "drive: cylinder pin distance - drive length, m",
            ],
        );
        // The joint-space kinematics (a different solution order: theta3
        // places the bucket, the O4-O5-O6 triangle the rocker) must close too
        // and land on the same configuration.
        let j = g::phi_k2(&dm(d, Vector3::zeros(), Vector3::zeros())).unwrap();
        let k = g::joint_kinematics(&j).unwrap();
        check_configuration(
            &mut w,
            &|b| k.bodies.get(b).unwrap().pose,
            &|p| k.points.get(p).unwrap().pos,
            Some([d.y, d.z]),
            &[
                "joint: c^2 + s^2 - 1",
                "joint: |R X0 + t - point| (every body, every point), m",
                "joint: rigid distance - reference distance, m",
                "joint: revolute point from its two bodies, m",
                "joint: cylinder pin distance - drive length, m",
            ],
        );
        for p in geo().pts.keys() {
            w.add(
                "joint_kinematics(phi_k2(d)) point - points(d), m",
                (k.points.get(p).unwrap().pos - pts.get(p).unwrap()).norm(),
            );
        }
    }
    w.report("loop closure over 3 x 15 x 15 drive positions");
    for k in w.0.keys().copied().collect::<Vec<_>>() {
        w.assert_below(k, 1e-12);
    }
}

#[test]
fn reference_configuration_is_the_spec() {
    // At the reference pin distances and s_v = 0 every point is where the spec puts it.
    let l: Vec<f64> = geo().cyls.iter().map(|(_, a, b, _)| (p0(b) - p0(a)).norm()).collect();
    let d = Vector3::new(0.0, l[0], l[1]);
    let pts = g::points(&d).unwrap();
    let mut worst = 0.0f64;
    for (n, x0) in &geo().pts {
        worst = worst.max((pts.get(n).unwrap() - x0).norm());
    }
    let j = g::phi_k2(&dm(d, Vector3::zeros(), Vector3::zeros())).unwrap();
    let dt = ((j.q[1] - geo().theta_ref[0]).abs()).max((j.q[2] - geo().theta_ref[1]).abs());
    let tip = g::tip(&j).unwrap();
    eprintln!(
        "reference configuration: worst point {worst:.3e} m, theta {dt:.3e} rad, attitude {:.3e}",
        tip.pose[2]
    );
    assert!(worst <= 1e-12);
    assert!(dt <= 1e-12);
    assert!(tip.pose[2].abs() <= 1e-12, "attitude is 0 at the reference");
}

// ------------------------------------------------------------------ finite differences
//
// Central differences on motions whose frequencies are <= 1.7 rad/s and
// whose positions are <= ~6 m (eps = 2.2e-16):
// - first difference, step H = 2e-5 s: truncation H^2/6 |x'''| = 6.7e-11 |x'''|,
//   rounding ~eps |x| / H = 1.1e-11 |x|;
// - second difference of positions, step H2 = 3e-4 s: truncation
//   H2^2/12 |x''''| = 7.5e-9 |x''''|, rounding ~4 eps |x| / H2^2 = 1e-8 |x|.
// Compared relative to 1 + |value|, the tolerances TOL_D1 = 1e-7 and TOL_D2 =
// 1e-5 allow |x'''| and |x''''| up to ~1e3 (the motions below stay far under
// that: |q''| <= 5; measured errors 2e-9 and 3e-7, a margin >= 30) while any
// wrong or missing term (>= 1e-3 relative here) fails.
const H: f64 = 2e-5;
const H2: f64 = 3e-4;
const TOL_D1: f64 = 1e-7;
const TOL_D2: f64 = 1e-5;

/// A smooth drive motion over most of both strokes, exact derivatives.
fn drive_motion(t: f64) -> DriveMotion {
    let (l, tl) = (stroke(0), stroke(1));
    let c = [0.0, 0.5 * (l[0] + l[1]), 0.5 * (tl[0] + tl[1])];
    let a = [1.2, 0.45 * (l[1] - l[0]), 0.45 * (tl[1] - tl[0])];
    let w = [0.6, 1.1, 1.7];
    let ph = [0.0, 0.3, 1.1];
    let mut m = DriveMotion::default();
    for i in 0..3 {
        let x = w[i] * t + ph[i];
        m.q[i] = c[i] + a[i] * x.sin();
        m.qd[i] = a[i] * w[i] * x.cos();
        m.qdd[i] = -a[i] * w[i] * w[i] * x.sin();
    }
    m.q[0] += 0.8 * t; // the vehicle also drives on
    m.qd[0] += 0.8;
    m
}

/// A smooth joint motion about the middle of the strokes, exact derivatives.
fn joint_motion(t: f64) -> JointMotion {
    let (l, tl) = (stroke(0), stroke(1));
    let mid = g::phi_k2(&dm(
        Vector3::new(0.0, 0.5 * (l[0] + l[1]), 0.5 * (tl[0] + tl[1])),
        Vector3::zeros(),
        Vector3::zeros(),
    ))
    .unwrap()
    .q;
    let a = [1.0, 0.25, 0.35];
    let w = [0.7, 1.3, 1.6];
    let ph = [0.2, 0.0, 0.9];
    let mut j = JointMotion::default();
    for i in 0..3 {
        let x = w[i] * t + ph[i];
        j.q[i] = mid[i] + a[i] * x.sin();
        j.qd[i] = a[i] * w[i] * x.cos();
        j.qdd[i] = -a[i] * w[i] * w[i] * x.sin();
    }
    j
}

fn times() -> impl Iterator<Item = f64> {
    linspace(0.0, 6.0, 61)
}

fn rel(err: f64, value: f64) -> f64 {
    err / (1.0 + value.abs())
}

fn d1<T: Copy + std::ops::Sub<Output = T> + std::ops::Div<f64, Output = T>>(f: &dyn Fn(f64) -> T, t: f64, h: f64) -> T {
    (f(t + h) - f(t - h)) / (2.0 * h)
}

#[test]
fn phi_k2_rates_match_finite_differences() {
    let mut w = Worst::default();
    let pos = |t: f64| {
        g::phi_k2(&dm(drive_motion(t).q, Vector3::zeros(), Vector3::zeros()))
            .unwrap()
            .q
    };
    let rate = |t: f64| g::phi_k2(&drive_motion(t)).unwrap().qd;
    for t in times() {
        let j = g::phi_k2(&drive_motion(t)).unwrap();
        assert_eq!(j.q, pos(t), "positions must not depend on the rates");
        let fd_v = d1(&pos, t, H);
        let fd_a = d1(&rate, t, H);
        let fd_a2 = (pos(t + H2) - 2.0 * pos(t) + pos(t - H2)) / (H2 * H2);
        for i in 0..3 {
            w.add("phi_k2 qd vs FD of q (rel)", rel((j.qd[i] - fd_v[i]).abs(), j.qd[i]));
            w.add(
                "phi_k2 qdd vs FD of qd (rel)",
                rel((j.qdd[i] - fd_a[i]).abs(), j.qdd[i]),
            );
            w.add(
                "phi_k2 qdd vs 2nd difference of q (rel)",
                rel((j.qdd[i] - fd_a2[i]).abs(), j.qdd[i]),
            );
            w.add("phi_k2 |qd| (scale)", j.qd[i].abs());
            w.add("phi_k2 |qdd| (scale)", j.qdd[i].abs());
        }
    }
    w.report("phi_k2 along a drive motion over the strokes");
    w.assert_below("phi_k2 qd vs FD of q (rel)", TOL_D1);
    w.assert_below("phi_k2 qdd vs FD of qd (rel)", TOL_D1);
    w.assert_below("phi_k2 qdd vs 2nd difference of q (rel)", TOL_D2);
}

#[test]
fn body_rates_match_finite_differences() {
    let mut w = Worst::default();
    let names: Vec<String> = geo().bodies.iter().map(|b| b.0.clone()).collect();
    for t in times() {
        for b in &names {
            drive_side_body_rates(&mut w, t, b);
            joint_side_body_rates(&mut w, t, b);
        }
        joint_angles_are_body_rotations(&mut w, t);
    }
    w.report("body rates (drive side along a drive motion, joint side along a joint motion)");
    for k in [
        "phi_k2_bodies omega vs FD of angle (rel)",
        "phi_k2_bodies alpha vs FD of omega (rel)",
        "joint_kinematics omega vs FD of angle (rel)",
        "joint_kinematics alpha vs FD of omega (rel)",
    ] {
        w.assert_below(k, TOL_D1);
    }
    w.assert_below("phi_k2_bodies alpha vs 2nd difference of angle (rel)", TOL_D2);
    for k in [
        "angle = atan2(s, c) of the pose",
        "phi_k2_bodies pose = poses(q), m",
        "theta2, theta3 vs body rotations",
        "theta rates vs body omega",
        "theta accelerations vs body alpha",
    ] {
        w.assert_below(k, 1e-12);
    }
}

/// Drive side (phi_k2_bodies along a drive motion) for body `b` at `t`: the angle is the
/// pose's rotation, the pose is that of `poses(q)`, and ω, α match finite differences.
fn drive_side_body_rates(w: &mut Worst, t: f64, b: &str) {
    let angle = |t: f64| g::phi_k2_bodies(&drive_motion(t)).unwrap().get(b).unwrap().angle;
    let omega = |t: f64| g::phi_k2_bodies(&drive_motion(t)).unwrap().get(b).unwrap().omega;
    let bs = g::phi_k2_bodies(&drive_motion(t)).unwrap();
    let s = bs.get(b).unwrap();
    w.add(
        "angle = atan2(s, c) of the pose",
        wrap(s.angle - s.pose.s.atan2(s.pose.c)).abs(),
    );
    let poses = g::poses(&drive_motion(t).q).unwrap();
    let pp = poses.get(b).unwrap();
    w.add(
        "phi_k2_bodies pose = poses(q), m",
        (pp.c - s.pose.c).abs() + (pp.s - s.pose.s).abs() + (pp.t - s.pose.t).norm(),
    );
    let fd_w = wrap(angle(t + H) - angle(t - H)) / (2.0 * H);
    let fd_a = (omega(t + H) - omega(t - H)) / (2.0 * H);
    let fd_a2 = wrap(angle(t + H2) - 2.0 * angle(t) + angle(t - H2)) / (H2 * H2);
    w.add(
        "phi_k2_bodies omega vs FD of angle (rel)",
        rel((s.omega - fd_w).abs(), s.omega),
    );
    w.add(
        "phi_k2_bodies alpha vs FD of omega (rel)",
        rel((s.alpha - fd_a).abs(), s.alpha),
    );
    w.add(
        "phi_k2_bodies alpha vs 2nd difference of angle (rel)",
        rel((s.alpha - fd_a2).abs(), s.alpha),
    );
    w.add("body |omega| + |alpha| (scale)", s.omega.abs() + s.alpha.abs());
}

/// Joint side (joint_kinematics along a joint motion) for body `b` at `t`: ω and α
/// match finite differences of the angle and of ω.
fn joint_side_body_rates(w: &mut Worst, t: f64, b: &str) {
    let body = |t: f64| g::joint_kinematics(&joint_motion(t)).unwrap().bodies.get(b).unwrap();
    let k = body(t);
    let fd_w = wrap(body(t + H).angle - body(t - H).angle) / (2.0 * H);
    let fd_a = (body(t + H).omega - body(t - H).omega) / (2.0 * H);
    w.add(
        "joint_kinematics omega vs FD of angle (rel)",
        rel((k.omega - fd_w).abs(), k.omega),
    );
    w.add(
        "joint_kinematics alpha vs FD of omega (rel)",
        rel((k.alpha - fd_a).abs(), k.alpha),
    );
    w.add("body |omega| + |alpha| (scale)", k.omega.abs() + k.alpha.abs());
}

/// The joint-space angles at `t` are the body rotations plus their reference angles,
/// and so are their rates and accelerations.
fn joint_angles_are_body_rotations(w: &mut Worst, t: f64) {
    let bs = g::phi_k2_bodies(&drive_motion(t)).unwrap();
    let j = g::phi_k2(&drive_motion(t)).unwrap();
    let th2 = geo().theta_ref[0] + bs.boom.angle;
    let th23 = geo().theta_ref[0] + geo().theta_ref[1] + bs.bucket.angle;
    w.add(
        "theta2, theta3 vs body rotations",
        wrap(j.q[1] - th2).abs().max(wrap(j.q[1] + j.q[2] - th23).abs()),
    );
    w.add(
        "theta rates vs body omega",
        (j.qd[1] - bs.boom.omega)
            .abs()
            .max((j.qd[1] + j.qd[2] - bs.bucket.omega).abs()),
    );
    w.add(
        "theta accelerations vs body alpha",
        (j.qdd[1] - bs.boom.alpha)
            .abs()
            .max((j.qdd[1] + j.qdd[2] - bs.bucket.alpha).abs()),
    );
}

#[test]
fn point_rates_match_finite_differences() {
    let mut w = Worst::default();
    let names: Vec<String> = geo().pts.keys().cloned().collect();
    for t in times() {
        for p in &names {
            point_rates(&mut w, t, p);
        }
        drive_from_joint_rates(&mut w, t);
        tip_rates(&mut w, t);
    }
    w.report("joint_kinematics points, drive_from_joint and tip along a joint motion");
    for k in [
        "point vel vs FD of pos (rel)",
        "point acc vs FD of vel (rel)",
        "drive_from_joint qd vs FD of q (rel)",
        "drive_from_joint qdd vs FD of qd (rel)",
        "tip vel vs FD of pose (rel)",
        "tip acc vs FD of vel (rel)",
    ] {
        w.assert_below(k, TOL_D1);
    }
    w.assert_below("point acc vs 2nd difference of pos (rel)", TOL_D2);
}

/// Point `p` of joint_kinematics at `t`: the position does not depend on the rates,
/// and the velocity and acceleration match finite differences.
fn point_rates(w: &mut Worst, t: f64, p: &str) {
    let pos = |t: f64| {
        let j = joint_motion(t);
        g::joint_kinematics(&jm(j.q, Vector3::zeros(), Vector3::zeros()))
            .unwrap()
            .points
            .get(p)
            .unwrap()
            .pos
    };
    let vel = |t: f64| {
        g::joint_kinematics(&joint_motion(t))
            .unwrap()
            .points
            .get(p)
            .unwrap()
            .vel
    };
    let k = g::joint_kinematics(&joint_motion(t)).unwrap();
    let s = k.points.get(p).unwrap();
    assert_eq!(s.pos, pos(t), "positions must not depend on the rates");
    let fd_v = (pos(t + H) - pos(t - H)) / (2.0 * H);
    let fd_a = (vel(t + H) - vel(t - H)) / (2.0 * H);
    let fd_a2 = (pos(t + H2) - 2.0 * pos(t) + pos(t - H2)) / (H2 * H2);
    w.add("point vel vs FD of pos (rel)", rel((s.vel - fd_v).norm(), s.vel.norm()));
    w.add("point acc vs FD of vel (rel)", rel((s.acc - fd_a).norm(), s.acc.norm()));
    w.add(
        "point acc vs 2nd difference of pos (rel)",
        rel((s.acc - fd_a2).norm(), s.acc.norm()),
    );
    w.add("point |vel| + |acc| (scale)", s.vel.norm() + s.acc.norm());
}

/// drive_from_joint at `t`: the cylinder rates match finite differences.
fn drive_from_joint_rates(w: &mut Worst, t: f64) {
    let dpos = |t: f64| drive_from_joint_q(&joint_motion(t));
    let drate = |t: f64| g::drive_from_joint(&joint_motion(t)).unwrap().qd;
    let dmo = g::drive_from_joint(&joint_motion(t)).unwrap();
    let fd_v = d1(&dpos, t, H);
    let fd_a = d1(&drate, t, H);
    for i in 0..3 {
        w.add(
            "drive_from_joint qd vs FD of q (rel)",
            rel((dmo.qd[i] - fd_v[i]).abs(), dmo.qd[i]),
        );
        w.add(
            "drive_from_joint qdd vs FD of qd (rel)",
            rel((dmo.qdd[i] - fd_a[i]).abs(), dmo.qdd[i]),
        );
    }
}

/// The tip at `t`: the pose rates along the motion match finite differences.
fn tip_rates(w: &mut Worst, t: f64) {
    let tpos = |t: f64| {
        let j = joint_motion(t);
        g::tip(&jm(j.q, Vector3::zeros(), Vector3::zeros())).unwrap().pose
    };
    let trate = |t: f64| g::tip(&joint_motion(t)).unwrap().vel;
    let ts = g::tip(&joint_motion(t)).unwrap();
    let fd_v = d1(&tpos, t, H);
    let fd_a = d1(&trate, t, H);
    for i in 0..3 {
        w.add(
            "tip vel vs FD of pose (rel)",
            rel((ts.vel[i] - fd_v[i]).abs(), ts.vel[i]),
        );
        w.add(
            "tip acc vs FD of vel (rel)",
            rel((ts.acc[i] - fd_a[i]).abs(), ts.acc[i]),
        );
    }
}

fn drive_from_joint_q(j: &JointMotion) -> Vector3<f64> {
    g::drive_from_joint(&jm(j.q, Vector3::zeros(), Vector3::zeros()))
        .unwrap()
        .q
}

// ------------------------------------------------------------------ independent Phi_k2

/// The spec points the loop equations use, looked up once.
struct LoopPts {
    o2: Vector2<f64>,
    o3: Vector2<f64>,
    o4: Vector2<f64>,
    o5: Vector2<f64>,
    o6: Vector2<f64>,
    a0: Vector2<f64>,
    a1: Vector2<f64>,
    b0: Vector2<f64>,
    b1: Vector2<f64>,
}

fn loop_pts() -> LoopPts {
    LoopPts {
        o2: p0("O2"),
        o3: p0("O3"),
        o4: p0("O4"),
        o5: p0("O5"),
        o6: p0("O6"),
        a0: p0("A0"),
        a1: p0("A1"),
        b0: p0("B0"),
        b1: p0("B1"),
    }
}

/// The Z-bar's loop equations in the rotations x = (boom, bucket, rocker,
/// link) from the reference configuration, from the spec's points alone:
/// the boom turns about O2 (on the vehicle), the bucket about O3 (on the
/// boom), the rocker about O4 (on the boom), the link about O5 (on the
/// rocker); the cylinders set |A0A1| and |B0B1|, and the link and the bucket
/// must meet at O6. (s_v shifts everything along x0 and drops out.)
fn loop_residual(p: &LoopPts, x: &[f64; 4], l_lift: f64, l_tilt: f64) -> [f64; 4] {
    let (r2, r3, r4, r5) = (rot(x[0]), rot(x[1]), rot(x[2]), rot(x[3]));
    let a1 = p.o2 + r2 * (p.a1 - p.o2);
    let o3 = p.o2 + r2 * (p.o3 - p.o2);
    let o4 = p.o2 + r2 * (p.o4 - p.o2);
    let b1 = o4 + r4 * (p.b1 - p.o4);
    let o5 = o4 + r4 * (p.o5 - p.o4);
    let o6_bucket = o3 + r3 * (p.o6 - p.o3);
    let o6_link = o5 + r5 * (p.o6 - p.o5);
    let d = o6_link - o6_bucket;
    [(a1 - p.a0).norm() - l_lift, (b1 - p.b0).norm() - l_tilt, d.x, d.y]
}

/// Newton's method with a central-difference Jacobian (its fixed point does
/// not depend on the Jacobian's accuracy, only the convergence rate).
/// Returns the final max |residual|.
fn newton(p: &LoopPts, x: &mut [f64; 4], l_lift: f64, l_tilt: f64, max_iter: usize) -> f64 {
    let norm = |f: [f64; 4]| f.iter().map(|v| v.abs()).fold(0.0, f64::max);
    for _ in 0..max_iter {
        let f = loop_residual(p, x, l_lift, l_tilt);
        let mut jac = nalgebra::Matrix4::<f64>::zeros();
        for k in 0..4 {
            let (mut xp, mut xm) = (*x, *x);
            xp[k] += 1e-7;
            xm[k] -= 1e-7;
            let (fp, fm) = (
                loop_residual(p, &xp, l_lift, l_tilt),
                loop_residual(p, &xm, l_lift, l_tilt),
            );
            for i in 0..4 {
                jac[(i, k)] = (fp[i] - fm[i]) / 2e-7;
            }
        }
        let dx = jac
            .lu()
            .solve(&nalgebra::Vector4::from(f))
            .expect("singular loop Jacobian");
        for k in 0..4 {
            x[k] -= dx[k];
        }
        if dx.amax() < 1e-14 {
            break;
        }
    }
    norm(loop_residual(p, x, l_lift, l_tilt))
}

/// theta2, theta3 from the lengths: Newton by continuation from the reference
/// configuration (so it stays on the assembly branch of the spec), then
/// polished at the target.
fn solve_theta(p: &LoopPts, l_lift: f64, l_tilt: f64) -> ([f64; 2], f64) {
    let l0 = [(p.a1 - p.a0).norm(), (p.b1 - p.b0).norm()];
    let mut x = [0.0; 4];
    let n = 8;
    for k in 1..n {
        let s = k as f64 / n as f64;
        newton(p, &mut x, l0[0] + s * (l_lift - l0[0]), l0[1] + s * (l_tilt - l0[1]), 4);
    }
    let res = newton(p, &mut x, l_lift, l_tilt, 30);
    let [t2r, t3r] = geo().theta_ref;
    ([t2r + x[0], t3r + x[1] - x[0]], res)
}

#[test]
fn phi_k2_matches_a_newton_solve_of_the_loop_equations() {
    let mut w = Worst::default();
    let p = loop_pts();
    for d in stroke_grid() {
        let j = g::phi_k2(&dm(d, Vector3::zeros(), Vector3::zeros())).unwrap();
        let (th, res) = solve_theta(&p, d.y, d.z);
        w.add("Newton residual of the loop equations, m", res);
        w.add("phi_k2 s_v - drive s_v", (j.q[0] - d.x).abs());
        w.add("|theta2 - Newton|, rad", (j.q[1] - th[0]).abs());
        w.add("|theta3 - Newton|, rad", (j.q[2] - th[1]).abs());
    }
    w.report("Phi_k2 vs Newton over 3 x 15 x 15 drive positions");
    w.assert_below("Newton residual of the loop equations, m", 1e-13);
    w.assert_below("phi_k2 s_v - drive s_v", 0.0);
    w.assert_below("|theta2 - Newton|, rad", 1e-10);
    w.assert_below("|theta3 - Newton|, rad", 1e-10);
}

// ------------------------------------------------------------------ the tip

/// Tip, heel and attitude by hand from (s_v, theta2, theta3).
fn tip_by_hand(q: &Vector3<f64>) -> (Vector3<f64>, Vector2<f64>) {
    let ang = |a: &str, b: &str| {
        let d = p0(b) - p0(a);
        d.y.atan2(d.x)
    };
    let e = |a: f64| Vector2::new(a.cos(), a.sin());
    let o2 = p0("O2") + Vector2::new(q[0], 0.0);
    let o3 = o2 + (p0("O3") - p0("O2")).norm() * e(q[1]);
    let a_tip = q[1] + q[2];
    let tip = o3 + (p0("tip") - p0("O3")).norm() * e(a_tip);
    let heel = o3 + (p0("heel") - p0("O3")).norm() * e(a_tip + ang("O3", "heel") - ang("O3", "tip"));
    let att = a_tip - ang("O3", "tip") + ang("heel", "tip");
    (Vector3::new(tip.x, tip.y, att), heel)
}

/// Joint positions over the strokes (from phi_k2) and a joint grid about them.
fn joint_grid() -> Vec<Vector3<f64>> {
    let mut v: Vec<Vector3<f64>> = stroke_grid()
        .iter()
        .map(|d| g::phi_k2(&dm(*d, Vector3::zeros(), Vector3::zeros())).unwrap().q)
        .collect();
    let [t2, t3] = geo().theta_ref;
    for &s in &SV {
        for a in linspace(t2 - 0.3, t2 + 1.2, 12) {
            for b in linspace(t3 - 0.6, t3 + 1.5, 12) {
                v.push(Vector3::new(s, a, b));
            }
        }
    }
    v
}

#[test]
fn tip_pose_matches_plain_geometry() {
    let mut w = Worst::default();
    for q in joint_grid() {
        let t = g::tip(&jm(q, Vector3::zeros(), Vector3::zeros())).unwrap();
        let (hand, heel) = tip_by_hand(&q);
        w.add("tip x, y vs hand geometry, m", (t.pose.xy() - hand.xy()).norm());
        w.add(
            "attitude vs theta2 + theta3 - psi(O3->tip) + psi(heel->tip), rad",
            (t.pose[2] - hand[2]).abs(),
        );
        // the attitude is the angle of heel->tip (0 at the reference configuration)
        if let Ok(k) = g::joint_kinematics(&jm(q, Vector3::zeros(), Vector3::zeros())) {
            w.add(
                "joint_kinematics tip = tip().pose, m",
                (k.points.tip.pos - t.pose.xy()).norm(),
            );
            w.add(
                "joint_kinematics heel vs hand geometry, m",
                (k.points.heel.pos - heel).norm(),
            );
            let ht = k.points.tip.pos - k.points.heel.pos;
            let psi0 = (p0("tip") - p0("heel")).y.atan2((p0("tip") - p0("heel")).x);
            w.add(
                "attitude = angle(heel->tip) - its reference angle, rad",
                wrap(t.pose[2] - (ht.y.atan2(ht.x) - psi0)).abs(),
            );
        }
    }
    w.report("tip pose over the joint grid");
    for k in w.0.keys().copied().collect::<Vec<_>>() {
        w.assert_below(k, 1e-12);
    }
}

#[test]
fn tip_jacobian_matches_finite_differences() {
    // Central differences in q with h = 1e-5 (rad or m): truncation
    // h^2/6 |f'''| = 1.7e-11 |f'''| (|f'''| <= ~6 m for a 4 m arm), rounding
    // ~eps 6 / h = 1.3e-10; tolerance 1e-8 (measured 1.6e-10).
    let h = 1e-5;
    let mut w = Worst::default();
    let pose = |q: Vector3<f64>| g::tip(&jm(q, Vector3::zeros(), Vector3::zeros())).unwrap().pose;
    let jac = |q: Vector3<f64>| g::tip(&jm(q, Vector3::zeros(), Vector3::zeros())).unwrap().jacobian;
    let qd = Vector3::new(0.4, -0.3, 0.7);
    let qdd = Vector3::new(-0.2, 0.5, -0.9);
    for q in joint_grid() {
        let t = g::tip(&jm(q, qd, qdd)).unwrap();
        let mut fd = Matrix3::zeros();
        for k in 0..3 {
            let mut e = Vector3::zeros();
            e[k] = h;
            fd.set_column(k, &((pose(q + e) - pose(q - e)) / (2.0 * h)));
        }
        w.add("tip Jacobian vs FD", (t.jacobian - fd).amax());
        w.add("tip vel = J qd", (t.vel - t.jacobian * qd).amax());
        w.add("tip acc = J qdd + bias", (t.acc - (t.jacobian * qdd + t.bias)).amax());
        // bias = (dJ/dt) qd: J differenced along qd
        let jd = (jac(q + h * qd) - jac(q - h * qd)) / (2.0 * h);
        w.add("tip bias vs FD of J along qd, times qd", (t.bias - jd * qd).amax());
        w.add("tip pose independent of rates", (t.pose - pose(q)).amax());
    }
    w.report("tip Jacobian over the joint grid");
    w.assert_below("tip Jacobian vs FD", 1e-8);
    w.assert_below("tip bias vs FD of J along qd, times qd", 1e-8);
    w.assert_below("tip vel = J qd", 1e-12);
    w.assert_below("tip acc = J qdd + bias", 1e-12);
    w.assert_below("tip pose independent of rates", 0.0);
}

#[test]
fn drive_and_joint_round_trips_are_the_identity() {
    let mut w = Worst::default();
    for (n, d) in stroke_grid().into_iter().enumerate() {
        let k = n as f64;
        let qd = Vector3::new(0.5 * (0.3 * k).sin(), 0.15 * (0.7 * k).cos(), -0.12 * (1.1 * k).sin());
        let qdd = Vector3::new(0.4 * (0.5 * k).cos(), -0.3 * (0.9 * k).sin(), 0.25 * (1.3 * k).cos());
        let m = dm(d, qd, qdd);
        let j = g::phi_k2(&m).unwrap();
        let back = g::drive_from_joint(&j).unwrap();
        w.add("drive_from_joint(phi_k2(m)).q - m.q, m", (back.q - m.q).amax());
        w.add("drive_from_joint(phi_k2(m)).qd - m.qd, m/s", (back.qd - m.qd).amax());
        w.add(
            "drive_from_joint(phi_k2(m)).qdd - m.qdd, m/s^2",
            (back.qdd - m.qdd).amax(),
        );
        let j2 = g::phi_k2(&back).unwrap();
        // The reverse composition amplifies the drive's rounding by dtheta/dl,
        // large near the stroke corners (|theta3''| reaches 62 rad/s^2 at lift
        // min / tilt max for these rates): compared relative to 1 + |value|.
        for i in 0..3 {
            w.add(
                "phi_k2(drive_from_joint(j)) - j, q (rel)",
                rel((j2.q[i] - j.q[i]).abs(), j.q[i]),
            );
            w.add(
                "phi_k2(drive_from_joint(j)) - j, qd (rel)",
                rel((j2.qd[i] - j.qd[i]).abs(), j.qd[i]),
            );
            w.add(
                "phi_k2(drive_from_joint(j)) - j, qdd (rel)",
                rel((j2.qdd[i] - j.qdd[i]).abs(), j.qdd[i]),
            );
        }
        w.add("joint |qd| + |qdd| (scale)", j.qd.amax() + j.qdd.amax());
    }
    w.report("round trips over 3 x 15 x 15 drive positions with rates");
    for k in [
        "drive_from_joint(phi_k2(m)).q - m.q, m",
        "drive_from_joint(phi_k2(m)).qd - m.qd, m/s",
        "drive_from_joint(phi_k2(m)).qdd - m.qdd, m/s^2",
        "phi_k2(drive_from_joint(j)) - j, q (rel)",
        "phi_k2(drive_from_joint(j)) - j, qd (rel)",
        "phi_k2(drive_from_joint(j)) - j, qdd (rel)",
    ] {
        w.assert_below(k, 1e-12);
    }
}

// ------------------------------------------------------------------ errors, never NaN

fn mid() -> Vector3<f64> {
    Vector3::new(
        0.4,
        0.5 * (stroke(0)[0] + stroke(0)[1]),
        0.5 * (stroke(1)[0] + stroke(1)[1]),
    )
}

fn no_assembly<T: std::fmt::Debug>(r: Result<T, EvalError>) -> &'static str {
    match r {
        Err(EvalError::NoAssembly { triangle }) => triangle,
        other => panic!("expected NoAssembly, got {other:?}"),
    }
}

/// The triangle every drive-position function reports at `d`.
fn drive_triangle(d: Vector3<f64>) -> &'static str {
    let m = dm(d, Vector3::new(0.1, 0.05, -0.04), Vector3::new(0.0, 0.02, 0.01));
    let t = no_assembly(g::phi_k2(&m));
    assert_eq!(no_assembly(g::phi_k2_bodies(&m)), t, "phi_k2_bodies at {d:?}");
    assert_eq!(no_assembly(g::points(&d)), t, "points at {d:?}");
    assert_eq!(no_assembly(g::poses(&d)), t, "poses at {d:?}");
    for v in g::VARIANTS.iter() {
        assert_eq!(no_assembly(v.phi_d1(&m, 0.05)), t, "{}::phi_d1 at {d:?}", v.name());
        assert_eq!(
            no_assembly(v.phi_d2(&m, &Vector2::new(2e5, 5e4), 4.19, 0.05)),
            t,
            "{}::phi_d2 at {d:?}",
            v.name()
        );
    }
    t
}

#[test]
fn drive_values_outside_the_assembling_range_name_the_triangle() {
    let m = mid();
    for lift in [0.5, 3.0, 0.0, 1e6] {
        assert_eq!(
            drive_triangle(Vector3::new(m.x, lift, m.z)),
            "O2-A1-A0",
            "lift = {lift}"
        );
    }
    for tilt in [0.2, 5.0, 0.0, 1e6] {
        assert_eq!(
            drive_triangle(Vector3::new(m.x, m.y, tilt)),
            "O4-B1-B0",
            "tilt = {tilt}"
        );
    }
    // both out: the first triangle of the solution order is named
    assert_eq!(drive_triangle(Vector3::new(m.x, 3.0, 5.0)), "O2-A1-A0");
}

#[test]
fn negative_cylinder_lengths_do_not_assemble() {
    // A pin-to-pin length is positive; -1.5 m is not the configuration of +1.5 m.
    let m = mid();
    let mut got = Vec::new();
    for (i, l) in [(1, -m.y), (2, -m.z), (1, -1.2), (2, -2.25)] {
        let mut d = m;
        d[i] = l;
        let r = g::phi_k2(&dm(d, Vector3::zeros(), Vector3::zeros()));
        if !matches!(r, Err(EvalError::NoAssembly { .. })) {
            got.push(format!("q[{i}] = {l}: {:?}", r.map(|j| j.q)));
        }
    }
    assert!(got.is_empty(), "negative lengths accepted:\n{}", got.join("\n"));
}

#[test]
fn joint_values_outside_the_assembling_range_name_the_triangle() {
    // The bucket turned about half a turn from the reference (it assembles
    // for theta3 - theta3_ref in about [-2.47, 2.80] rad): the link cannot
    // reach from the rocker (triangle O4-O5-O6 of the joint-space solution order).
    let [t2, t3] = geo().theta_ref;
    for dt3 in [PI, 2.95, -2.7, -3.0] {
        let j = jm(
            Vector3::new(0.0, t2, t3 + dt3),
            Vector3::new(0.1, 0.2, 0.3),
            Vector3::zeros(),
        );
        assert_eq!(no_assembly(g::joint_kinematics(&j)), "O4-O5-O6", "theta3 = ref + {dt3}");
        assert_eq!(no_assembly(g::drive_from_joint(&j)), "O4-O5-O6", "theta3 = ref + {dt3}");
        for v in g::VARIANTS.iter() {
            assert_eq!(no_assembly(v.phi_d1_joint(&j, 0.0)), "O4-O5-O6", "{}", v.name());
        }
    }
}

fn all_finite(xs: &[f64]) -> bool {
    xs.iter().all(|x| x.is_finite())
}

fn v3(v: &Vector3<f64>) -> Vec<f64> {
    v.iter().copied().collect()
}

fn pose_vals(p: &Pose) -> Vec<f64> {
    vec![p.c, p.s, p.t.x, p.t.y]
}

type Outputs = Vec<(String, Result<Vec<f64>, EvalError>)>;

fn push<T>(out: &mut Outputs, name: &str, r: Result<T, EvalError>, f: impl FnOnce(T) -> Vec<f64>) {
    out.push((name.to_string(), r.map(f)));
}

fn body_state_vals(b: &dyn Fn(&str) -> linkgen::runtime::BodyState) -> Vec<f64> {
    let mut v = Vec::new();
    for n in g::BODY_NAMES {
        let s = b(n);
        v.extend(pose_vals(&s.pose));
        v.extend([s.angle, s.omega, s.alpha]);
    }
    v
}

/// Every number every drive-motion function returns at `m`, per function.
fn drive_outputs(m: &DriveMotion) -> Outputs {
    let mut out = Outputs::new();
    push(&mut out, "phi_k2", g::phi_k2(m), |j| {
        [v3(&j.q), v3(&j.qd), v3(&j.qdd)].concat()
    });
    push(&mut out, "phi_k2_bodies", g::phi_k2_bodies(m), |b| {
        body_state_vals(&|n| b.get(n).unwrap())
    });
    push(&mut out, "points", g::points(&m.q), |p| {
        g::POINT_NAMES
            .iter()
            .flat_map(|n| p.get(n).unwrap().iter().copied().collect::<Vec<_>>())
            .collect()
    });
    push(&mut out, "poses", g::poses(&m.q), |p| {
        g::BODY_NAMES
            .iter()
            .flat_map(|n| pose_vals(&p.get(n).unwrap()))
            .collect()
    });
    for v in g::VARIANTS.iter() {
        push(&mut out, &format!("{}::phi_d1", v.name()), v.phi_d1(m, 0.07), |q| {
            v3(&q)
        });
        push(
            &mut out,
            &format!("{}::phi_d2", v.name()),
            v.phi_d2(m, &Vector2::new(1.5e5, -4e4), 4.19, 0.07),
            |e| vec![e.f_vehicle, e.f_buck_x0, e.f_buck_y0, e.m_buck3],
        );
    }
    out
}

/// Every number every joint-motion function returns at `j`, per function.
fn joint_outputs(j: &JointMotion) -> Outputs {
    let mut out = Outputs::new();
    push(&mut out, "joint_kinematics", g::joint_kinematics(j), |k| {
        let mut v = body_state_vals(&|n| k.bodies.get(n).unwrap());
        for n in g::POINT_NAMES {
            let s = k.points.get(n).unwrap();
            v.extend(s.pos.iter().chain(s.vel.iter()).chain(s.acc.iter()).copied());
        }
        v
    });
    push(&mut out, "tip", g::tip(j), |t| {
        [
            v3(&t.pose),
            v3(&t.vel),
            v3(&t.acc),
            v3(&t.bias),
            t.jacobian.iter().copied().collect(),
        ]
        .concat()
    });
    push(&mut out, "drive_from_joint", g::drive_from_joint(j), |d| {
        [v3(&d.q), v3(&d.qd), v3(&d.qdd)].concat()
    });
    for v in g::VARIANTS.iter() {
        push(
            &mut out,
            &format!("{}::phi_d1_joint", v.name()),
            v.phi_d1_joint(j, -0.04),
            |q| v3(&q),
        );
        push(&mut out, &format!("{}::energy", v.name()), v.energy(j, -0.04), |e| {
            vec![e.kinetic, e.potential]
        });
        push(&mut out, &format!("{}::d1", v.name()), v.d1(&j.q, -0.04), |d| {
            d.iter().copied().collect()
        });
    }
    out
}

/// Functions that returned Ok with a non-finite number.
fn non_finite(out: &Outputs) -> Vec<String> {
    out.iter()
        .filter(|(_, r)| r.as_ref().is_ok_and(|v| !all_finite(v)))
        .map(|(n, _)| n.clone())
        .collect()
}

/// Whether the functions that share the assembly conditions all erred
/// (with the same error) or all succeeded; `skip` names functions exempt
/// (Singular estimates, functions with no assembly condition).
fn assembles(out: &Outputs, skip: &[&str], at: &dyn std::fmt::Debug) -> bool {
    let shared: Vec<&(String, Result<Vec<f64>, EvalError>)> = out
        .iter()
        .filter(|(n, _)| !skip.iter().any(|s| n.ends_with(s)))
        .collect();
    let errs: Vec<EvalError> = shared.iter().filter_map(|(_, r)| r.as_ref().err().copied()).collect();
    assert!(
        errs.is_empty() || (errs.len() == shared.len() && errs.iter().all(|e| *e == errs[0])),
        "some functions err and others do not at {at:?}: {:?}",
        shared.iter().map(|(n, r)| (n, r.as_ref().err())).collect::<Vec<_>>()
    );
    errs.is_empty()
}

#[test]
fn every_ok_output_is_finite_over_a_wide_grid() {
    // Drive grid far beyond the strokes (both triangles open and close inside it).
    let (mut ok, mut err) = (0, 0);
    for (n, lift) in linspace(0.2, 3.6, 69).enumerate() {
        for (k, tilt) in linspace(0.2, 4.6, 89).enumerate() {
            let c = (n * 89 + k) as f64;
            let m = dm(
                Vector3::new(-1.0 + 0.01 * c % 3.0, lift, tilt),
                Vector3::new(0.3 * (0.1 * c).sin(), 0.1 * (0.37 * c).cos(), 0.08 * (0.53 * c).sin()),
                Vector3::new(
                    0.2 * (0.21 * c).cos(),
                    -0.05 * (0.41 * c).sin(),
                    0.04 * (0.61 * c).cos(),
                ),
            );
            let out = drive_outputs(&m);
            if assembles(&out, &["phi_d2"], &m) {
                ok += 1;
            } else {
                err += 1;
            }
            let bad = non_finite(&out);
            assert!(bad.is_empty(), "non-finite Ok output of {bad:?} at {m:?}");
        }
    }
    eprintln!("drive grid: {ok} assemble, {err} do not");
    assert!(ok > 500 && err > 500, "the grid must straddle the assembly boundary");
    // Joint grid over every orientation.
    let (mut ok, mut err) = (0, 0);
    for (n, t2) in linspace(-PI, PI, 61).enumerate() {
        for (k, t3) in linspace(-PI, PI, 61).enumerate() {
            let c = (n * 61 + k) as f64;
            let j = jm(
                Vector3::new(0.5 * (0.3 * c).sin(), t2, t3),
                Vector3::new(0.2, 0.3 * (0.17 * c).cos(), -0.4 * (0.23 * c).sin()),
                Vector3::new(-0.1, 0.2 * (0.29 * c).sin(), 0.5 * (0.31 * c).cos()),
            );
            let out = joint_outputs(&j);
            // tip and 1D have no assembly condition (open chain in joint space)
            if assembles(&out, &["tip", "d1"], &j) {
                ok += 1;
            } else {
                err += 1;
            }
            let bad = non_finite(&out);
            assert!(bad.is_empty(), "non-finite Ok output of {bad:?} at {j:?}");
        }
    }
    eprintln!("joint grid: {ok} assemble, {err} do not");
    assert!(ok > 300 && err > 300, "the grid must straddle the assembly boundary");
}

#[test]
fn nan_cylinder_lengths_and_angles_are_errors() {
    // NaN where a triangle's closure depends on it: the assembly checks
    // (`!(disc > 0)`) reject it.
    let m = mid();
    for i in 1..3 {
        for bad in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
            let mut d = m;
            d[i] = bad;
            let mo = dm(d, Vector3::zeros(), Vector3::zeros());
            assert!(g::phi_k2(&mo).is_err(), "phi_k2 with q[{i}] = {bad}");
            assert!(g::phi_k2_bodies(&mo).is_err(), "phi_k2_bodies with q[{i}] = {bad}");
            assert!(g::points(&d).is_err(), "points with q[{i}] = {bad}");
            assert!(g::poses(&d).is_err(), "poses with q[{i}] = {bad}");
        }
    }
    let j0 = g::phi_k2(&dm(m, Vector3::zeros(), Vector3::zeros())).unwrap();
    for i in 1..3 {
        for bad in [f64::NAN, f64::INFINITY] {
            let mut j = j0;
            j.q[i] = bad;
            assert!(g::joint_kinematics(&j).is_err(), "joint_kinematics with q[{i}] = {bad}");
            assert!(g::drive_from_joint(&j).is_err(), "drive_from_joint with q[{i}] = {bad}");
        }
    }
}

/// Each input slot of each function set to NaN or +-inf in turn: the result is
/// an error, never a non-finite number.
fn non_finite_leaks() -> Vec<String> {
    let mut leaks = Vec::new();
    let m0 = dm(mid(), Vector3::new(0.2, 0.05, -0.03), Vector3::new(0.1, 0.01, 0.02));
    let j0 = g::phi_k2(&m0).unwrap();
    for slot in 0..9 {
        for bad in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
            let (which, i) = (slot / 3, slot % 3);
            let (mut m, mut j) = (m0, j0);
            [&mut m.q, &mut m.qd, &mut m.qdd][which][i] = bad;
            [&mut j.q, &mut j.qd, &mut j.qdd][which][i] = bad;
            let tag = format!("{}[{i}] = {bad}", ["q", "qd", "qdd"][which]);
            let d = non_finite(&drive_outputs(&m));
            if !d.is_empty() {
                leaks.push(format!("DriveMotion {tag}: Ok(non-finite) from {}", d.join(", ")));
            }
            let jn = non_finite(&joint_outputs(&j));
            if !jn.is_empty() {
                leaks.push(format!("JointMotion {tag}: Ok(non-finite) from {}", jn.join(", ")));
            }
        }
    }
    leaks
}

#[test]
fn non_finite_inputs_are_errors_never_nan_outputs() {
    let leaks = non_finite_leaks();
    assert!(
        leaks.is_empty(),
        "{} non-finite leaks:\n{}",
        leaks.len(),
        leaks.join("\n")
    );
}

/// Transfer angles (Eqs. 9-13) against the angle at P between P->K and P->J
/// measured on the generated points, and their rates against central differences.
#[test]
fn transfer_angles_match_the_triangles_and_their_rates() {
    use linkgen::generated::reverse_six_bar as zbar;
    let triangles = [("O2", "A1", "A0"), ("O4", "B1", "B0"), ("O3", "O6", "O5")];
    let motion = |t: f64| {
        let (a, b) = (1.6 + 0.3 * (0.8 * t).sin(), 2.02 + 0.15 * (1.3 * t).cos());
        let (ad, bd) = (0.24 * (0.8 * t).cos(), -0.195 * (1.3 * t).sin());
        let (add, bdd) = (-0.192 * (0.8 * t).sin(), -0.2535 * (1.3 * t).cos());
        DriveMotion {
            q: Vector3::new(0.2, a, b),
            qd: Vector3::new(0.0, ad, bd),
            qdd: Vector3::new(0.0, add, bdd),
        }
    };
    let angle = |m: &DriveMotion, (p, j, k): (&str, &str, &str)| {
        let pts = zbar::points(&m.q).unwrap();
        let (p, j, k) = (pts.get(p).unwrap(), pts.get(j).unwrap(), pts.get(k).unwrap());
        let (u, v) = (k - p, j - p);
        (u.x * v.y - u.y * v.x).atan2(u.dot(&v))
    };
    let h = 1e-5;
    let mut worst = [0.0f64; 3];
    for i in 0..40 {
        let t = i as f64 * 0.25;
        let m = motion(t);
        let g = zbar::transfer_angles(&m).unwrap();
        let gen = [g.gamma_o2_a1_a0, g.gamma_o4_b1_b0, g.gamma_o3_o6_o5];
        for (tri, gv) in triangles.iter().zip(gen) {
            let fd_rate = (angle(&motion(t + h), *tri) - angle(&motion(t - h), *tri)) / (2.0 * h);
            let g_plus = zbar::transfer_angles(&motion(t + h)).unwrap();
            let g_minus = zbar::transfer_angles(&motion(t - h)).unwrap();
            let pick = |g: &zbar::TransferAngles| match tri.0 {
                "O2" => g.gamma_o2_a1_a0,
                "O4" => g.gamma_o4_b1_b0,
                _ => g.gamma_o3_o6_o5,
            };
            let fd_acc = (pick(&g_plus)[1] - pick(&g_minus)[1]) / (2.0 * h);
            worst[0] = worst[0].max((gv[0] - angle(&m, *tri)).abs());
            worst[1] = worst[1].max((gv[1] - fd_rate).abs());
            worst[2] = worst[2].max((gv[2] - fd_acc).abs());
        }
    }
    eprintln!(
        "transfer angles: angle {:.2e} rad, rate {:.2e} rad/s, acc {:.2e} rad/s^2",
        worst[0], worst[1], worst[2]
    );
    // Central differences with h = 1e-5 s: truncation ~h^2 |g'''| ~ 1e-10, rounding ~ eps/h ~ 1e-11.
    assert!(worst[0] <= 1e-12 && worst[1] <= 1e-8 && worst[2] <= 1e-8, "{worst:?}");
}
