//! The generated regressor against Model F's own inverse dynamics, and the
//! base parameters against the full regressor.
//!
//! - Y_q π_spec = Phi_d1 (Eq. 33, joint space) of Model F;
//! - Y π_spec, the drive forces without load, fed to Model F's Phi_d2 (Eq. 42)
//!   gives no bucket force or moment and the same F_vehicle;
//! - for random π, the base regressor times BASE_MAP π equals the cylinder
//!   rows of Y π (the dropped parameters really are combinations), and the
//!   stacked base regressor has full column rank (none is redundant);
//!
//! Each on a grid over the stroke box with seeded random rates, accelerations
//! and pitch, to 1e-10 relative (1e-9 for the base map's 10 printed digits).

use linkgen::generated::{reverse_six_bar, tp_linkage, LINKAGES};
// The standard parameters (m, m c, Izz + m |c|²) from the parameter values, and
// K π: the runtime's own conversions (plain arithmetic, not generated code).
use linkgen::identify::physical::base_of;
use linkgen::identify::standard_of;
use linkgen::runtime::{DriveMotion, Linkage};
use linkgen::spec::Spec;
use nalgebra::{DMatrix, Vector2, Vector3};
use rand::{Rng, SeedableRng};

mod common;
use common::stroke_grid::stroke_grid;

fn spec_of(l: &dyn Linkage) -> Spec {
    Spec::from_path(std::path::Path::new(&format!(
        "{}/model/{}.toml",
        env!("CARGO_MANIFEST_DIR"),
        l.name()
    )))
    .unwrap()
}

/// Drive motions on a 6 x 6 grid of the stroke box, with random rates and accelerations.
fn grid(spec: &Spec, seed: u64) -> Vec<(DriveMotion, f64)> {
    let mut rng = rand::rngs::StdRng::seed_from_u64(seed);
    stroke_grid(spec, 6)
        .into_iter()
        .map(|[lift, tilt]| {
            let m = DriveMotion {
                q: Vector3::new(rng.gen_range(-1.0..1.0), lift, tilt),
                qd: Vector3::from_fn(|_, _| rng.gen_range(-0.3..0.3)),
                qdd: Vector3::from_fn(|_, _| rng.gen_range(-0.5..0.5)),
            };
            (m, rng.gen_range(-0.15..0.15))
        })
        .collect()
}

fn exact_variant(l: &dyn Linkage) -> &'static dyn linkgen::runtime::Variant {
    l.variants().iter().copied().find(|v| v.name() == "model_f").unwrap()
}

fn y_times(l: &dyn Linkage, m: &DriveMotion, phi0: f64, pi: &[f64]) -> Option<Vector3<f64>> {
    let p = l.standard_names().len();
    let mut y = vec![0.0; 3 * p];
    l.regressor_into(m, phi0, &mut y).ok()?;
    Some(Vector3::from_fn(|r, _| (0..p).map(|k| y[r * p + k] * pi[k]).sum()))
}

#[test]
fn joint_regressor_times_spec_parameters_is_model_f_phi_d1() {
    macro_rules! check {
        ($m:ident) => {{
            let l: &dyn Linkage = &$m::LINKAGE_IMPL;
            let pi = $m::standard_parameters(&$m::Params::DEFAULT);
            let mut n = 0;
            for (m, phi0) in grid(&spec_of(l), 7) {
                let Ok(j) = $m::phi_k2(&m) else { continue };
                let q = $m::model_f::phi_d1_joint(&$m::Params::DEFAULT, &j, phi0).unwrap();
                let yq = $m::regressor_joint(&j, phi0).unwrap() * pi;
                let err = (yq - q).norm() / q.norm();
                assert!(
                    err <= 1e-10,
                    "{}: |Y_q pi - Phi_d1| / |Phi_d1| = {err:.2e} at {:?}",
                    l.name(),
                    m.q
                );
                n += 1;
            }
            assert!(n >= 25, "{}: only {n} grid points assemble", l.name());
        }};
    }
    check!(reverse_six_bar);
    check!(tp_linkage);
}

#[test]
fn drive_regressor_forces_leave_model_f_no_bucket_load() {
    for l in LINKAGES.iter().copied() {
        let spec = spec_of(l);
        let pi = standard_of(l, &l.default_param_values());
        let f = exact_variant(l);
        let phi_r = spec.load.as_ref().map(|x| x.phi_r).unwrap_or(4.0);
        let mut n = 0;
        for (m, phi0) in grid(&spec, 11) {
            let Some(fd) = y_times(l, &m, phi0, &pi) else { continue };
            let e = f.phi_d2(&m, &Vector2::new(fd[1], fd[2]), phi_r, phi0).unwrap();
            let scale = fd.norm();
            let worst = [e.f_buck_x0, e.f_buck_y0, e.m_buck3, e.f_vehicle - fd[0]]
                .iter()
                .fold(0.0f64, |a, x| a.max(x.abs()));
            assert!(
                worst <= 1e-10 * scale,
                "{}: residual load {worst:.2e} of {scale:.3e} N at {:?}",
                l.name(),
                m.q
            );
            n += 1;
        }
        assert!(n >= 25, "{}: only {n} grid points assemble", l.name());
    }
}

#[test]
fn base_regressor_reproduces_the_cylinder_forces_for_any_parameters() {
    let mut rng = rand::rngs::StdRng::seed_from_u64(3);
    for l in LINKAGES.iter().copied() {
        let spec = spec_of(l);
        let (p, r) = (l.standard_names().len(), l.base_names().len());
        assert!(r < p, "{}: some parameters must regroup", l.name());
        let k = l.base_map();
        let spec_pi = standard_of(l, &l.default_param_values());
        let mut stacked = Vec::new();
        for trial in 0..3 {
            // Random parameters, not only the spec's: the regrouping is structural.
            let pi: Vec<f64> = spec_pi
                .iter()
                .map(|x| x * rng.gen_range(0.5..1.5) + rng.gen_range(-50.0..50.0))
                .collect();
            let pib = base_of(k, r, &pi);
            for (m, phi0) in grid(&spec, 20 + trial) {
                let Some(fd) = y_times(l, &m, phi0, &pi) else { continue };
                let mut yb = vec![0.0; 2 * r];
                l.base_regressor_into(&m, phi0, &mut yb).unwrap();
                for c in 0..2 {
                    let fb: f64 = (0..r).map(|i| yb[c * r + i] * pib[i]).sum();
                    let scale = (0..r).map(|i| (yb[c * r + i] * pib[i]).abs()).sum::<f64>();
                    assert!(
                        (fb - fd[c + 1]).abs() <= 1e-9 * scale,
                        "{}: base {fb} vs full {} (scale {scale:.3e})",
                        l.name(),
                        fd[c + 1]
                    );
                }
                if trial == 0 {
                    stacked.push(yb);
                }
            }
        }
        // Full column rank: the normalised columns' smallest singular value is well away from 0.
        let a = DMatrix::from_fn(2 * stacked.len(), r, |i, j| stacked[i / 2][(i % 2) * r + j]);
        let norms: Vec<f64> = (0..r).map(|j| a.column(j).norm()).collect();
        let an = DMatrix::from_fn(a.nrows(), r, |i, j| a[(i, j)] / norms[j]);
        let sv = an.singular_values();
        let (mx, mn) = (sv.max(), sv.min());
        assert!(
            mn / mx > 1e-8,
            "{}: base regressor rank-deficient (σ_min/σ_max = {:.2e})",
            l.name(),
            mn / mx
        );
    }
}

#[test]
fn base_sets_differ_between_linkages_and_vehicle_parameters_are_not_identifiable() {
    // Different topologies regroup differently: the Z-bar's and the TP-linkage's
    // base sets keep different kinds of parameter (their body names differ, so
    // compare by kind and body position).
    let kinds = |names: &[&str], bodies: &[&str]| -> Vec<(String, usize)> {
        names
            .iter()
            .map(|n| {
                let b = bodies
                    .iter()
                    .position(|b| n.ends_with(&format!("_{}", b.to_lowercase())))
                    .unwrap();
                (n[..n.len() - bodies[b].len() - 1].to_string(), b)
            })
            .collect()
    };
    let a = kinds(&reverse_six_bar::BASE_NAMES, &reverse_six_bar::BODY_NAMES);
    let b = kinds(&tp_linkage::BASE_NAMES, &tp_linkage::BODY_NAMES);
    assert_ne!(a, b, "the two linkages' base sets should differ");
    // The travelling body (first in spec order) enters F_vehicle only.
    for l in LINKAGES.iter() {
        let v = l.body_names()[0].to_lowercase();
        for k in ["m", "mx", "my", "izz_o"] {
            let n = format!("{k}_{v}");
            assert!(
                l.unidentifiable().contains(&n.as_str()),
                "{}: {n} should not be identifiable",
                l.name()
            );
        }
    }
}
