//! Criterion benchmarks: ns per evaluation of every generated function that
//! an estimator calls, for every variant of every linkage (kinematics included).
//!
//! Run with `cargo bench --bench estimators`; the per-function operation
//! counts are in each generated file's header. `drive_kinematics`,
//! `*/phi_d2_kin`, `*/phi_d2_jacobian_kin`, `drive_kinematics+*` and
//! `all_variants/*` time the shared kinematics pass, beside the single calls.

use criterion::{black_box, criterion_group, criterion_main, Criterion};
use linkgen::generated::LINKAGES;
use linkgen::runtime::DriveMotion;
use nalgebra::{Vector2, Vector3};

// The batch call's owned columns, shared with the tests (its checks unused here).
#[allow(dead_code)]
#[path = "../tests/common/batch_check.rs"]
mod batch_check;
use batch_check::{LoadColumns, MotionColumns};

/// The drive motion at the dig pose (the spec's reference lengths, inside the
/// strokes by validation) with some rates: a fair sample.
fn sample(l: &dyn linkgen::runtime::Linkage) -> DriveMotion {
    let q = reference_drive(l).expect("the spec of a compiled linkage reads");
    DriveMotion {
        q,
        qd: Vector3::new(0.4, 0.05, -0.03),
        qdd: Vector3::new(0.3, 0.02, 0.01),
    }
}

fn reference_drive(l: &dyn linkgen::runtime::Linkage) -> Option<Vector3<f64>> {
    let spec_path = format!("{}/model/{}.toml", env!("CARGO_MANIFEST_DIR"), l.name());
    let spec = linkgen::spec::Spec::from_path(std::path::Path::new(&spec_path)).ok()?;
    let mut d = Vector3::zeros();
    for (i, c) in spec.drive_cylinders().iter().enumerate() {
        let a = spec.point(&c.from)?.at;
        let b = spec.point(&c.to)?.at;
        d[i + 1] = ((b[0] - a[0]).powi(2) + (b[1] - a[1]).powi(2)).sqrt();
    }
    Some(d)
}

fn bench(c: &mut Criterion) {
    for l in LINKAGES.iter() {
        let m = sample(*l);
        let j = l.phi_k2(&m).expect("the sample assembles");
        c.bench_function(&format!("{}/phi_k2", l.name()), |b| b.iter(|| l.phi_k2(black_box(&m))));
        c.bench_function(&format!("{}/tip", l.name()), |b| b.iter(|| l.tip(black_box(&j))));
        let f = Vector2::new(2.0e5, 4.0e4);
        let phi_r = 4.0 * std::f64::consts::PI / 3.0;
        // The shared kinematics pass alone, and every variant on one row: one
        // pass and each `_kin` estimator, against each variant's own call.
        c.bench_function(&format!("{}/drive_kinematics", l.name()), |b| {
            b.iter(|| {
                l.with_drive_kinematics(black_box(&m), &mut |k| {
                    let _ = black_box(k.is_ok());
                })
            })
        });
        let vs = l.variants();
        c.bench_function(&format!("{}/all_variants/phi_d2_single", l.name()), |b| {
            b.iter(|| {
                for v in vs {
                    let _ = black_box(v.phi_d2(black_box(&m), black_box(&f), black_box(phi_r), black_box(0.0)));
                }
            })
        });
        c.bench_function(&format!("{}/all_variants/phi_d2_shared", l.name()), |b| {
            b.iter(|| {
                l.with_drive_kinematics(black_box(&m), &mut |k| {
                    let k = k.expect("the sample assembles");
                    for v in vs {
                        let _ = black_box(v.phi_d2_shared(k, &m, black_box(&f), black_box(phi_r), black_box(0.0)));
                    }
                })
            })
        });
        for v in l.variants() {
            c.bench_function(&format!("{}/{}/phi_d2", l.name(), v.name()), |b| {
                b.iter(|| v.phi_d2(black_box(&m), black_box(&f), black_box(phi_r), black_box(0.0)))
            });
            // Kinematics pass + `_kin`, and `_kin` alone on a pass computed once.
            c.bench_function(&format!("{}/{}/drive_kinematics+phi_d2_kin", l.name(), v.name()), |b| {
                b.iter(|| {
                    l.with_drive_kinematics(black_box(&m), &mut |k| {
                        let k = k.expect("the sample assembles");
                        let _ = black_box(v.phi_d2_shared(k, &m, black_box(&f), black_box(phi_r), black_box(0.0)));
                    })
                })
            });
            l.with_drive_kinematics(&m, &mut |k| {
                let k = k.expect("the sample assembles");
                c.bench_function(&format!("{}/{}/phi_d2_kin", l.name(), v.name()), |b| {
                    b.iter(|| v.phi_d2_shared(black_box(k), &m, black_box(&f), black_box(phi_r), black_box(0.0)))
                });
            });
            // The batch path on 4096 copies of the sample: ns per call / 4096 is per sample.
            let n = 4096;
            let motion = MotionColumns::repeated(&m, n);
            let (f0, f1, pr, p0) = (vec![f.x; n], vec![f.y; n], vec![phi_r; n], vec![0.0; n]);
            let mut loads = LoadColumns::filled(n, 0.0, 0);
            c.bench_function(&format!("{}/{}/phi_d2_batch_4096", l.name(), v.name()), |b| {
                b.iter(|| v.phi_d2_batch(black_box(&motion.view()), [&f0, &f1], &pr, &p0, &mut loads.view()))
            });
            c.bench_function(&format!("{}/{}/phi_d2_jacobian", l.name(), v.name()), |b| {
                b.iter(|| v.phi_d2_jacobian(black_box(&m), black_box(&f), black_box(phi_r), black_box(0.0)))
            });
            // The Jacobian on the pass (pass + `_kin`, and `_kin` alone), and Phi_d1
            // both ways: the single calls against the calls built on the pass.
            c.bench_function(&format!("{}/{}/drive_kinematics+phi_d2_jacobian_kin", l.name(), v.name()), |b| {
                b.iter(|| {
                    l.with_drive_kinematics(black_box(&m), &mut |k| {
                        let k = k.expect("the sample assembles");
                        let _ = black_box(v.phi_d2_jacobian_shared(k, &m, black_box(&f), black_box(phi_r), black_box(0.0)));
                    })
                })
            });
            l.with_drive_kinematics(&m, &mut |k| {
                let k = k.expect("the sample assembles");
                c.bench_function(&format!("{}/{}/phi_d2_jacobian_kin", l.name(), v.name()), |b| {
                    b.iter(|| v.phi_d2_jacobian_shared(black_box(k), &m, black_box(&f), black_box(phi_r), black_box(0.0)))
                });
            });
            c.bench_function(&format!("{}/{}/phi_d1", l.name(), v.name()), |b| {
                b.iter(|| v.phi_d1(black_box(&m), black_box(0.0)))
            });
            c.bench_function(&format!("{}/{}/drive_kinematics+phi_d1_kin", l.name(), v.name()), |b| {
                b.iter(|| {
                    l.with_drive_kinematics(black_box(&m), &mut |k| {
                        let k = k.expect("the sample assembles");
                        let _ = black_box(v.phi_d1_shared(k, &m, black_box(0.0)));
                    })
                })
            });
        }
    }
}

criterion_group!(benches, bench);
criterion_main!(benches);
