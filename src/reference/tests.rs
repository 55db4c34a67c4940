//! Independent checks of the reference simulator on the default spec:
//! assembly residuals over the strokes, kinematics against finite
//! differences, the power balance, hand-solved statics, per-body
//! Newton–Euler balance of the reported forces, and bad input.

use std::f64::consts::PI;
use std::path::Path;

use linkgen_spec::Spec;
use nalgebra::Vector2;

use super::*;

fn default_spec() -> Spec {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("model/reverse_six_bar.toml");
    Spec::from_path(&path).expect("default spec parses")
}

fn default_model() -> ReferenceModel {
    ReferenceModel::new(&default_spec()).expect("default spec builds")
}

fn linspace(a: f64, b: f64, n: usize) -> Vec<f64> {
    (0..n).map(|k| a + (b - a) * k as f64 / (n - 1) as f64).collect()
}

fn pt(spec: &Spec, name: &str) -> Vector2<f64> {
    Vector2::from(spec.point(name).expect("point in spec").at)
}

fn com_ref(spec: &Spec, body: &str) -> Vector2<f64> {
    Vector2::from(spec.body(body).expect("body in spec").com)
}

fn cross(a: Vector2<f64>, b: Vector2<f64>) -> f64 {
    a.x * b.y - a.y * b.x
}

fn reaction<'a>(s: &'a ReferenceSample, joint: &str) -> &'a JointReaction {
    s.reactions
        .iter()
        .find(|r| r.joint == joint)
        .expect("joint reaction reported")
}

/// A smooth motion through the interior of both strokes: (q, q̇, q̈) at t.
fn smooth_drive(t: f64) -> DriveSample {
    // s_v = 0.8 sin(0.9 t) + 0.3 t; l1 = 1.60 + 0.30 sin(1.1 t + 0.3); l2 = 2.02 + 0.18 sin(1.7 t + 1).
    let (a0, w0) = (0.8, 0.9);
    let (a1, w1, p1) = (0.30, 1.1, 0.3);
    let (a2, w2, p2) = (0.18, 1.7, 1.0);
    DriveSample {
        q: [
            a0 * (w0 * t).sin() + 0.3 * t,
            1.60 + a1 * (w1 * t + p1).sin(),
            2.02 + a2 * (w2 * t + p2).sin(),
        ],
        qd: [
            a0 * w0 * (w0 * t).cos() + 0.3,
            a1 * w1 * (w1 * t + p1).cos(),
            a2 * w2 * (w2 * t + p2).cos(),
        ],
        qdd: [
            -a0 * w0 * w0 * (w0 * t).sin(),
            -a1 * w1 * w1 * (w1 * t + p1).sin(),
            -a2 * w2 * w2 * (w2 * t + p2).sin(),
        ],
    }
}

/// The spec's bucket load (ξ sin(πt) along φ_R = 4π/3) at the spec's load marker.
fn bucket_load(model: &ReferenceModel, spec: &Spec, t: f64) -> AppliedLoad {
    let phi_r = 4.0 * PI / 3.0;
    let f = 50_000.0 * (PI * t).sin();
    let marker = spec.markers.load.as_deref().expect("default spec has a load marker");
    model
        .load_at(marker, Vector2::new(phi_r.cos(), phi_r.sin()) * f)
        .expect("load marker resolves")
}

fn flat(c: &[BodyCoords]) -> Vec<f64> {
    c.iter().flat_map(|b| [b.x, b.y, b.theta]).collect()
}

// ---------------------------------------------------------------- 1. assembly

#[test]
fn assemble_residuals_below_1e12_over_both_strokes() {
    let model = default_model();
    let lifts = linspace(1.225, 1.994, 14);
    let tilts = linspace(1.80, 2.25, 11);
    let mut guess: Option<Configuration> = None;
    let mut worst_res: f64 = 0.0;
    let mut worst_drive: f64 = 0.0;
    let mut count = 0;
    for s_v in [0.0, 1.7, -2.3] {
        for (i, &l1) in lifts.iter().enumerate() {
            // Serpentine through the grid so each step warm-starts from a neighbour.
            let row: Vec<f64> = if i % 2 == 0 {
                tilts.clone()
            } else {
                tilts.iter().rev().copied().collect()
            };
            for l2 in row {
                let drive = [s_v, l1, l2];
                let c = model.assemble(drive, guess.as_ref()).unwrap_or_else(|e| panic!("{e}"));
                worst_res = worst_res.max(model.constraint_residual(&c, drive));
                let got = model.drive_of(&c);
                worst_drive = worst_drive.max((0..3).map(|k| (got[k] - drive[k]).abs()).fold(0.0, f64::max));
                guess = Some(c);
                count += 1;
            }
        }
    }
    eprintln!("stroke grid: {count} poses, max |Phi| = {worst_res:.2e}, max drive error = {worst_drive:.2e}");
    assert_eq!(count, 3 * 14 * 11);
    assert!(worst_res <= 1e-12, "max constraint residual {worst_res:e}");
    assert!(worst_drive <= 1e-12, "max drive error {worst_drive:e}");
}

#[test]
fn cold_start_reaches_the_same_assembly_mode_as_continuation() {
    // From the reference configuration straight to the stroke corners: the
    // continuation fallback and the det Φ_q guard must land on the pose the
    // warm-started walk reaches.
    let model = default_model();
    let mut walk = model.reference_configuration();
    let mut worst: f64 = 0.0;
    for drive in [
        [0.0, 1.994, 2.25],
        [0.0, 1.994, 1.80],
        [0.0, 1.225, 1.80],
        [3.0, 1.225, 2.25],
    ] {
        let start = model.drive_of(&walk);
        for k in 1..=200 {
            let f = k as f64 / 200.0;
            let d: [f64; 3] = std::array::from_fn(|i| start[i] + (drive[i] - start[i]) * f);
            walk = model.assemble(d, Some(&walk)).unwrap_or_else(|e| panic!("{e}"));
        }
        let cold = model.assemble(drive, None).unwrap_or_else(|e| panic!("{e}"));
        let d = flat(&cold.bodies)
            .iter()
            .zip(flat(&walk.bodies))
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max);
        worst = worst.max(d);
    }
    eprintln!("cold start vs walk: max coordinate difference {worst:.2e}");
    assert!(worst <= 1e-10, "cold start landed elsewhere: {worst:e}");
}

#[test]
fn reference_drive_assembles_to_reference_configuration() {
    let model = default_model();
    let spec = default_spec();
    let drive = model.reference_drive();
    // The reference lengths from the spec's pin coordinates, by hand.
    let lift = spec.cylinder("lift").expect("lift");
    let tilt = spec.cylinder("tilt").expect("tilt");
    let l1 = (pt(&spec, &lift.to) - pt(&spec, &lift.from)).norm();
    let l2 = (pt(&spec, &tilt.to) - pt(&spec, &tilt.from)).norm();
    assert!((drive[0]).abs() <= 1e-15 && (drive[1] - l1).abs() <= 1e-15 && (drive[2] - l2).abs() <= 1e-15);
    let c = model.assemble(drive, None).expect("reference assembles");
    let r = model.reference_configuration();
    for (a, b) in c.bodies.iter().zip(&r.bodies) {
        assert!((a.x - b.x).abs() <= 1e-12 && (a.y - b.y).abs() <= 1e-12 && a.theta.abs() <= 1e-12);
    }
    let tip = model.point_position(&c, "tip").expect("tip");
    assert!((tip - pt(&spec, "tip")).norm() <= 1e-12);
    assert_eq!(model.body_names(), vec!["vehicle", "boom", "bucket", "rocker", "link"]);
}

// ---------------------------------------------------------------- 2. kinematics

#[test]
fn velocities_and_accelerations_match_central_differences() {
    // Central differences of assembled positions at t ± h, t ± 2h, Richardson-
    // extrapolated to O(h⁴): D = (4 D_h − D_2h) / 3.
    let model = default_model();
    let h = 2e-3;
    let mut worst_v: f64 = 0.0;
    let mut worst_a: f64 = 0.0;
    let mut scale_v: f64 = 0.0;
    let mut scale_a: f64 = 0.0;
    let mut guess: Option<Configuration> = None;
    for &t in &[0.4, 1.3, 2.9, 4.1, 6.6] {
        let s = model
            .solve(t, &smooth_drive(t), &model.no_load(), 0.0, guess.as_ref())
            .unwrap_or_else(|e| panic!("{e}"));
        let at = |dt: f64| {
            model
                .assemble(smooth_drive(t + dt).q, Some(&s.config))
                .unwrap_or_else(|e| panic!("{e}"))
        };
        let configs = [at(-2.0 * h), at(-h), s.config.clone(), at(h), at(2.0 * h)];
        let richardson_v = |x: [f64; 5]| (4.0 * (x[3] - x[1]) / (2.0 * h) - (x[4] - x[0]) / (4.0 * h)) / 3.0;
        let richardson_a = |x: [f64; 5]| {
            (4.0 * (x[3] - 2.0 * x[2] + x[1]) / (h * h) - (x[4] - 2.0 * x[2] + x[0]) / (4.0 * h * h)) / 3.0
        };
        let qs: Vec<Vec<f64>> = configs.iter().map(|c| flat(&c.bodies)).collect();
        let (v, a) = (flat(&s.velocities), flat(&s.accelerations));
        for k in 0..v.len() {
            let x: [f64; 5] = std::array::from_fn(|i| qs[i][k]);
            worst_v = worst_v.max((v[k] - richardson_v(x)).abs());
            worst_a = worst_a.max((a[k] - richardson_a(x)).abs());
            scale_v = scale_v.max(v[k].abs());
            scale_a = scale_a.max(a[k].abs());
        }
        // A named point: the bucket tip.
        let tips: Vec<Vector2<f64>> = configs
            .iter()
            .map(|c| model.point_position(c, "tip").expect("tip"))
            .collect();
        let vt = model.point_velocity(&s, "tip").expect("tip");
        let at_ = model.point_acceleration(&s, "tip").expect("tip");
        for k in 0..2 {
            let x: [f64; 5] = std::array::from_fn(|i| tips[i][k]);
            worst_v = worst_v.max((vt[k] - richardson_v(x)).abs());
            worst_a = worst_a.max((at_[k] - richardson_a(x)).abs());
        }
        guess = Some(s.config);
    }
    eprintln!("FD check: |v - fd| = {worst_v:.2e} (|v| up to {scale_v:.2}), |a - fd| = {worst_a:.2e} (|a| up to {scale_a:.2})");
    assert!(
        scale_v > 0.1 && scale_a > 0.1,
        "the motion must actually move the mechanism"
    );
    assert!(worst_v <= 1e-8, "velocity vs central difference: {worst_v:e}");
    assert!(worst_a <= 1e-6, "acceleration vs second difference: {worst_a:e}");
}

// ---------------------------------------------------------------- 3. power balance

#[test]
fn drive_power_equals_energy_rate_minus_load_power_on_a_slope() {
    let spec = default_spec();
    let model = default_model();
    let phi0: f64 = 0.12;
    let g = spec.gravity();
    let times: Vec<f64> = (0..=60).map(|k| 0.1 * k as f64 + 0.05).collect();
    let run = model
        .simulate(
            times
                .iter()
                .map(|&t| (t, smooth_drive(t), bucket_load(&model, &spec, t))),
            phi0,
        )
        .unwrap_or_else(|e| panic!("{e}"));
    let mut worst: f64 = 0.0;
    let mut max_power: f64 = 0.0;
    for s in &run {
        // dE/dt from the exact velocities: Σ m v·a + izz ω α + Σ m g (ẋ sin φ0 + ẏ cos φ0).
        let de_dt: f64 = spec
            .bodies
            .iter()
            .zip(s.velocities.iter().zip(&s.accelerations))
            .map(|(b, (v, a))| {
                b.mass * (v.x * a.x + v.y * a.y)
                    + b.izz * v.theta * a.theta
                    + b.mass * g * (v.x * phi0.sin() + v.y * phi0.cos())
            })
            .sum();
        let scale = s.drive_power.abs().max(de_dt.abs()).max(s.load_power.abs()).max(1.0);
        worst = worst.max((s.drive_power - (de_dt - s.load_power)).abs() / scale);
        max_power = max_power.max(s.drive_power.abs()).max(s.load_power.abs());
    }
    eprintln!("power balance: max relative error {worst:.2e} (powers up to {max_power:.3e} W)");
    assert!(max_power > 1e3, "the test must exercise non-trivial powers");
    assert!(worst <= 1e-9, "power balance relative error {worst:e}");
}

#[test]
fn reported_energies_differentiate_to_the_exact_energy_rate() {
    // The reported kinetic and potential energies, differenced in time, match
    // Σ m v·a + izz ω α + gravity power from the exact rates.
    let spec = default_spec();
    let model = default_model();
    let (phi0, h): (f64, f64) = (-0.2, 1e-4);
    let g = spec.gravity();
    let mut worst: f64 = 0.0;
    for &t in &[0.7, 2.2, 3.9] {
        let none = model.no_load();
        let s0 = model
            .solve(t, &smooth_drive(t), &none, phi0, None)
            .unwrap_or_else(|e| panic!("{e}"));
        let sm = model
            .solve(t - h, &smooth_drive(t - h), &none, phi0, Some(&s0.config))
            .expect("t-h");
        let sp = model
            .solve(t + h, &smooth_drive(t + h), &none, phi0, Some(&s0.config))
            .expect("t+h");
        let e = |s: &ReferenceSample| s.kinetic_energy + s.potential_energy;
        let fd = (e(&sp) - e(&sm)) / (2.0 * h);
        let exact: f64 = spec
            .bodies
            .iter()
            .zip(s0.velocities.iter().zip(&s0.accelerations))
            .map(|(b, (v, a))| {
                b.mass * (v.x * a.x + v.y * a.y)
                    + b.izz * v.theta * a.theta
                    + b.mass * g * (v.x * phi0.sin() + v.y * phi0.cos())
            })
            .sum();
        worst = worst.max((fd - exact).abs() / exact.abs().max(1.0));
    }
    eprintln!("energy rate: max relative FD error {worst:.2e}");
    assert!(worst <= 1e-6, "energy rate vs FD of reported energies: {worst:e}");
}

// ---------------------------------------------------------------- 4. statics by hand

/// The hand statics of the reference pose with a massless rocker and link (a two-force
/// member along O5O6) and the load `f_load` at R, φ0 = 0.
struct HandStatics {
    /// The link line O5 → O6; `n_link` > 0 pushes the bucket along +u at O6.
    u: Vector2<f64>,
    n_link: f64,
    f_tilt: f64,
    f_lift: f64,
    /// Force on the boom (and everything it carries) at O2 from the vehicle.
    f_o2_on_boom: Vector2<f64>,
    f_o3_on_bucket: Vector2<f64>,
}

/// Moments about O3 (bucket) give the link force, about O4 (rocker) the tilt force,
/// about O2 (boom + rocker + link + bucket) the lift force.
fn hand_statics(spec: &Spec, f_load: Vector2<f64>) -> HandStatics {
    let gv = Vector2::new(0.0, -spec.gravity());
    let (o2, o3, o4, o5, o6) = (
        pt(spec, "O2"),
        pt(spec, "O3"),
        pt(spec, "O4"),
        pt(spec, "O5"),
        pt(spec, "O6"),
    );
    let (a0, a1, b0, b1, r) = (
        pt(spec, "A0"),
        pt(spec, "A1"),
        pt(spec, "B0"),
        pt(spec, "B1"),
        pt(spec, "R"),
    );
    let (m2, m3) = (
        spec.body("boom").expect("boom").mass,
        spec.body("bucket").expect("bucket").mass,
    );
    let (c2, c3) = (com_ref(spec, "boom"), com_ref(spec, "bucket"));
    let u = (o6 - o5).normalize(); // link line; n_link > 0 pushes the bucket along +u at O6
    let e_tilt = (b1 - b0).normalize();
    let e_lift = (a1 - a0).normalize();
    // Bucket about O3.
    let n_link = -(cross(c3 - o3, gv * m3) + cross(r - o3, f_load)) / cross(o6 - o3, u);
    // Rocker about O4: link pushes the rocker with −n u at O5, tilt cylinder with f_tilt e_tilt at B1.
    let f_tilt = cross(o5 - o4, u * n_link) / cross(b1 - o4, e_tilt);
    // Boom + rocker + link + bucket about O2.
    let f_lift =
        -(cross(b1 - o2, e_tilt * f_tilt) + cross(c2 - o2, gv * m2) + cross(c3 - o2, gv * m3) + cross(r - o2, f_load))
            / cross(a1 - o2, e_lift);
    // Force on the boom (+ everything it carries) at O2 from the vehicle.
    let f_o2_on_boom = -(e_lift * f_lift + e_tilt * f_tilt + gv * (m2 + m3) + f_load);
    let f_o3_on_bucket = -(u * n_link + gv * m3 + f_load);
    HandStatics {
        u,
        n_link,
        f_tilt,
        f_lift,
        f_o2_on_boom,
        f_o3_on_bucket,
    }
}

#[test]
fn static_reference_pose_matches_hand_moment_balances() {
    // Rocker and link made massless, so the link is a two-force member along
    // O5O6. At the reference pose (geometry = spec points), φ0 = 0, a vertical
    // load F at R: moments about O3 (bucket) give the link force, about O4
    // (rocker) the tilt force, about O2 (boom + rocker + link + bucket) the
    // lift force; the vehicle needs no drive force.
    let mut spec = default_spec();
    for b in spec
        .bodies
        .iter_mut()
        .filter(|b| b.name == "rocker" || b.name == "link")
    {
        b.mass = 0.0;
        b.izz = 0.0;
    }
    let model = ReferenceModel::new(&spec).expect("massless rocker/link spec builds");
    let g = spec.gravity();
    let f_load = Vector2::new(0.0, -30_000.0);
    let r = pt(&spec, "R");
    let HandStatics {
        u,
        n_link,
        f_tilt,
        f_lift,
        f_o2_on_boom,
        f_o3_on_bucket,
    } = hand_statics(&spec, f_load);
    let weight = model.total_mass() * g;

    let load = AppliedLoad {
        body: "bucket".into(),
        point_ref: r,
        force: f_load,
    };
    let s = model
        .solve(0.0, &DriveSample::still(model.reference_drive()), &load, 0.0, None)
        .expect("static solve");
    let rel = |a: f64, b: f64| (a - b).abs() / b.abs().max(1.0);
    eprintln!(
        "hand statics: F_lift = {f_lift:.3} N, F_tilt = {f_tilt:.3} N, link {n_link:.3} N; solver {:?}",
        s.f_cyl
    );
    assert!(
        f_lift > 0.0,
        "holding the boom up pushes the lift cylinder's pins apart"
    );
    assert!(rel(s.f_cyl[0], f_lift) <= 1e-9, "lift {} vs hand {f_lift}", s.f_cyl[0]);
    assert!(rel(s.f_cyl[1], f_tilt) <= 1e-9, "tilt {} vs hand {f_tilt}", s.f_cyl[1]);
    assert!(
        s.f_vehicle.abs() <= 1e-9 * weight,
        "F_vehicle {} with no horizontal force",
        s.f_vehicle
    );
    // Link reaction at O6 (bodies [link, bucket]): force on the link by the bucket = −n u.
    let o6r = reaction(&s, "O6");
    assert_eq!((o6r.body.as_str(), o6r.other.as_deref()), ("link", Some("bucket")));
    assert!((o6r.force + u * n_link).amax() <= 1e-9 * weight);
    // O3 (bodies [boom, bucket]): force on the boom by the bucket = −(force on the bucket).
    assert!((reaction(&s, "O3").force + f_o3_on_bucket).amax() <= 1e-9 * weight);
    // O2 (bodies [vehicle, boom]): force on the vehicle by the boom.
    assert!((reaction(&s, "O2").force + f_o2_on_boom).amax() <= 1e-9 * weight);
    // The ground carries the whole weight plus the load.
    let travel = reaction(&s, "travel");
    assert_eq!(travel.kind, ReactionKind::Prismatic);
    assert!(rel(travel.force.y, weight - f_load.y) <= 1e-9 && travel.force.x.abs() <= 1e-9 * weight);
    assert!(s.kinetic_energy == 0.0 && s.drive_power == 0.0 && s.load_power == 0.0);
}

#[test]
fn still_on_a_slope_vehicle_force_is_weight_times_sin_phi0() {
    let model = default_model();
    let spec = default_spec();
    let w = model.total_mass() * spec.gravity();
    for (phi0, drive) in [
        (0.2, [0.5, 1.7, 2.0]),
        (-0.15, [-1.0, 1.3, 2.2]),
        (0.05, [0.0, 1.9, 1.85]),
    ] {
        let s = model
            .solve(1.0, &DriveSample::still(drive), &model.no_load(), phi0, None)
            .expect("still");
        let want = w * f64::sin(phi0);
        assert!(
            (s.f_vehicle - want).abs() <= 1e-9 * w,
            "phi0 {phi0}: {} vs {want}",
            s.f_vehicle
        );
        // A load on the bucket adds −F_x to the drive force (the ground's normal reaction is along y).
        let f = Vector2::new(-12_000.0, -20_000.0);
        let loaded = model
            .solve(
                1.0,
                &DriveSample::still(drive),
                &model.load_at("R", f).expect("R"),
                phi0,
                None,
            )
            .expect("still");
        assert!((loaded.f_vehicle - (want - f.x)).abs() <= 1e-9 * w);
    }
    // Level ground, vertical load: no drive force.
    let s = model
        .solve(
            0.0,
            &DriveSample::still(model.reference_drive()),
            &model.load_at("R", Vector2::new(0.0, -4e4)).expect("R"),
            0.0,
            None,
        )
        .expect("still");
    assert!(s.f_vehicle.abs() <= 1e-9 * w, "F_vehicle = {}", s.f_vehicle);
}

#[test]
fn reported_forces_satisfy_newton_euler_for_every_body() {
    // Rebuild each body's force and moment sum from what the sample reports
    // (pin reactions with their action–reaction pairs, cylinder forces along
    // the pin line, the prismatic normal force, moment and drive force,
    // gravity and the load) and compare with m a and izz α.
    let spec = default_spec();
    let model = default_model();
    let phi0: f64 = 0.08;
    let gv = Vector2::new(-phi0.sin(), -phi0.cos()) * spec.gravity();
    let idx = |name: &str| model.body_index(name).expect("body");
    for &t in &[0.3, 1.7, 3.2] {
        let load = bucket_load(&model, &spec, t + 0.25);
        let s = model
            .solve(t, &smooth_drive(t), &load, phi0, None)
            .unwrap_or_else(|e| panic!("{e}"));
        let n = spec.bodies.len();
        let coms: Vec<Vector2<f64>> = s.config.bodies.iter().map(|b| Vector2::new(b.x, b.y)).collect();
        let mut force = vec![Vector2::zeros(); n];
        let mut moment = vec![0.0; n];
        let mut apply = |b: usize, f: Vector2<f64>, at: Vector2<f64>, m: f64| {
            force[b] += f;
            moment[b] += cross(at - coms[b], f) + m;
        };
        for r in &s.reactions {
            apply(idx(&r.body), r.force, r.at, r.moment);
            if let Some(o) = &r.other {
                apply(idx(o), -r.force, r.at, -r.moment);
            }
            if r.kind == ReactionKind::Prismatic {
                let axis = Vector2::from(spec.prismatic().and_then(|j| j.axis).expect("axis")).normalize();
                apply(idx(&r.body), axis * s.f_vehicle, r.at, 0.0);
            }
        }
        for (k, name) in spec.coordinates.drive[1..].iter().enumerate() {
            let c = spec.cylinder(name).expect("cylinder");
            let (pf, pt_) = (
                model.point_position(&s.config, &c.from).expect("from"),
                model.point_position(&s.config, &c.to).expect("to"),
            );
            let e = (pt_ - pf).normalize();
            apply(idx(spec.bodies_of_point(&c.to)[0]), e * s.f_cyl[k], pt_, 0.0);
            apply(idx(spec.bodies_of_point(&c.from)[0]), -e * s.f_cyl[k], pf, 0.0);
        }
        apply(idx(&load.body), load.force, s.load_point, 0.0);
        let mut worst: f64 = 0.0;
        let mut scale: f64 = 0.0;
        for (b, body) in spec.bodies.iter().enumerate() {
            let a = &s.accelerations[b];
            let f = force[b] + gv * body.mass;
            worst = worst
                .max((f - Vector2::new(a.x, a.y) * body.mass).amax())
                .max((moment[b] - body.izz * a.theta).abs());
            scale = scale.max(f.amax()).max(moment[b].abs());
        }
        assert!(scale > 1e3);
        assert!(
            worst <= 1e-9 * scale,
            "t {t}: Newton–Euler residual {worst:e} (scale {scale:e})"
        );
    }
}

// ---------------------------------------------------------------- 5. bad input

#[test]
fn out_of_reach_drive_returns_no_assembly_naming_the_time() {
    let model = default_model();
    let err = model
        .solve(3.25, &DriveSample::still([0.0, 5.0, 2.0]), &model.no_load(), 0.0, None)
        .expect_err("5 m lift is out of reach");
    match &err {
        ReferenceError::NoAssembly { t, residual, drive } => {
            assert_eq!(*t, 3.25);
            assert!(residual.is_finite() && *residual > 1e-6, "residual {residual}");
            assert_eq!(drive[1], 5.0);
        }
        other => panic!("expected NoAssembly, got {other:?}"),
    }
    assert!(err.to_string().contains("t = 3.25 s"), "{err}");
    eprintln!("out of reach: {err}");
}

#[test]
fn simulate_stops_at_the_first_unreachable_step() {
    // Lift ramps 1.6 → 3.6 m at 0.1 m per step. The triangle inequality bounds
    // the lift reach by |A0 O2| + |O2 A1|; the stroke end 1.994 m assembles.
    let spec = default_spec();
    let model = default_model();
    let reach = (pt(&spec, "O2") - pt(&spec, "A0")).norm() + (pt(&spec, "A1") - pt(&spec, "O2")).norm();
    let steps = (0..=20).map(|k| {
        let t = 0.5 * k as f64;
        (t, DriveSample::still([0.0, 1.6 + 0.1 * k as f64, 2.0]), model.no_load())
    });
    let err = model.simulate(steps, 0.0).expect_err("the ramp leaves the reach");
    eprintln!("ramp: {err}");
    let t = match err {
        ReferenceError::NoAssembly { t, .. } | ReferenceError::AssemblyMode { t, .. } => t,
        other => panic!("expected an assembly failure, got {other:?}"),
    };
    let l_fail = 1.6 + 0.1 * (t / 0.5);
    assert_eq!((t / 0.5).fract(), 0.0, "error time {t} must be a sample time");
    assert!(
        l_fail > 1.994 && l_fail <= reach + 0.1,
        "failed at l = {l_fail}, reach bound {reach}"
    );
}

#[test]
fn bad_inputs_are_errors_not_panics() {
    let model = default_model();
    let still = DriveSample::still(model.reference_drive());
    let bad_load = AppliedLoad {
        body: "nope".into(),
        point_ref: Vector2::zeros(),
        force: Vector2::zeros(),
    };
    assert_eq!(
        model.solve(0.0, &still, &bad_load, 0.0, None),
        Err(ReferenceError::UnknownBody("nope".into()))
    );
    let nan = DriveSample::still([0.0, f64::NAN, 2.0]);
    assert!(
        matches!(model.solve(2.0, &nan, &model.no_load(), 0.0, None), Err(ReferenceError::NonFinite { t, .. }) if t == 2.0)
    );
    let short = Configuration {
        bodies: vec![BodyCoords::default(); 2],
    };
    assert!(matches!(
        model.assemble(still.q, Some(&short)),
        Err(ReferenceError::ConfigurationSize { expected: 5, got: 2 })
    ));
    assert!(model.point_position(&short, "tip").is_none());
    assert!(model
        .point_position(&model.reference_configuration(), "no-such-point")
        .is_none());
}

#[test]
fn bad_specs_are_rejected_with_the_entry() {
    let mut spec = default_spec();
    spec.joints.retain(|j| j.name != "O5");
    match ReferenceModel::new(&spec) {
        Err(ReferenceError::BadSpec { reason, .. }) => {
            assert!(reason.contains("13 constraint equations"), "{reason}")
        }
        other => panic!("expected BadSpec, got {other:?}"),
    }
    let mut spec = default_spec();
    if let Some(j) = spec.joints.iter_mut().find(|j| j.name == "O3") {
        j.bodies[1] = "bukcet".into();
    }
    match ReferenceModel::new(&spec) {
        Err(ReferenceError::BadSpec { entry, reason }) => {
            assert!(entry == "joint.O3" && reason.contains("bukcet"))
        }
        other => panic!("expected BadSpec, got {other:?}"),
    }
    let mut spec = default_spec();
    spec.coordinates.drive.swap(0, 1);
    assert!(matches!(
        ReferenceModel::new(&spec),
        Err(ReferenceError::BadSpec { .. })
    ));
}
