//! The per-row cost of `weigh --method body` with σ, before and after the
//! body method stopped taking central differences of the regressor and stopped
//! evaluating Phi_d2's Jacobian (default loader, Model F).
//!
//! Per row the method evaluates, besides the filter:
//! - before: `phi_d2_jacobian` (the σ of Phi_d2, unused) and one `phi_d2` (the
//!   conditioning figure), and the regressor 1 + 18 times (central differences in
//!   the 9 motion inputs; 2 more with φ0 noise);
//! - after: two `phi_d2` (the row's status and its conditioning figure), and the
//!   regressor 1 + 9 times (one-sided steps; 1 more with φ0 noise).
//!
//! The two patterns are timed here as call sequences of the generated functions.
//! Run with `cargo bench --bench weigh_row`.

use criterion::{black_box, criterion_group, criterion_main, Criterion};
use linkgen::runtime::DriveMotion;
use nalgebra::{Vector2, Vector3};

fn bench(c: &mut Criterion) {
    let l = linkgen::generated::linkage("reverse_six_bar").expect("the default loader is compiled");
    let v = l.variants().iter().copied().find(|v| v.name() == "model_f").expect("model_f");
    let m = DriveMotion {
        q: Vector3::new(0.3, 1.6, 2.0),
        qd: Vector3::new(0.4, 0.05, -0.03),
        qdd: Vector3::new(0.3, 0.02, 0.01),
    };
    let f = Vector2::new(2.0e5, 4.0e4);
    let (phi_r, phi0) = (1.5 * std::f64::consts::PI, 0.02);
    let mut y = vec![0.0; 3 * l.standard_names().len()];
    c.bench_function("weigh_row/regressor", |b| {
        b.iter(|| l.regressor_into(black_box(&m), black_box(phi0), &mut y))
    });
    c.bench_function("weigh_row/before", |b| {
        b.iter(|| {
            let _ = black_box(v.phi_d2_jacobian(black_box(&m), &f, phi_r, phi0));
            let _ = black_box(v.phi_d2(black_box(&m), &f, phi_r + 1.57, phi0));
            for k in 0..19 {
                let mut mk = m;
                mk.q[k % 3] += 1e-9 * k as f64;
                let _ = l.regressor_into(black_box(&mk), phi0, &mut y);
            }
            black_box(y[0])
        })
    });
    c.bench_function("weigh_row/after", |b| {
        b.iter(|| {
            let _ = black_box(v.phi_d2(black_box(&m), &f, phi_r, phi0));
            let _ = black_box(v.phi_d2(black_box(&m), &f, phi_r + 1.57, phi0));
            for k in 0..10 {
                let mut mk = m;
                mk.q[k % 3] += 1e-9 * k as f64;
                let _ = l.regressor_into(black_box(&mk), phi0, &mut y);
            }
            black_box(y[0])
        })
    });
}

criterion_group!(benches, bench);
criterion_main!(benches);
