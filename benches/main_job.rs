//! Criterion benchmarks of the main job: the paper's validation run (Section 5) on the
//! default linkage at the default 1001 samples, with both load directions (the spec's
//! φ_R and the printed 3π/2) and every variant.
//!
//! - `main_job/compute`: inverse kinematics, kinematic validation (reference driven
//!   without load), both dynamic runs (reference + every variant's Φ_d2), statistics;
//!   nothing written.
//! - `main_job/full_run`: the same plus every output (CSV, summary.json, report.md
//!   and the 11 figures as PNG + SVG) into a temporary folder.
//! - `main_job/setup`: reading the spec and building the reference model.
//!
//! Run with `cargo bench --bench main_job`.

use criterion::{black_box, criterion_group, criterion_main, Criterion};
use linkgen::validation::{self, default_spec_path, OutputOptions, Setup, ValidationConfig};

fn bench(c: &mut Criterion) {
    let path = default_spec_path();
    let setup = Setup::load(&path).expect("the default spec loads");
    let config = ValidationConfig::from_spec(&setup.spec).expect("the default spec's [trajectory]/[load] read");
    assert_eq!(config.samples, validation::DEFAULT_SAMPLES);
    assert_eq!(config.phi_r.len(), 2);
    let out = tempfile::tempdir().expect("a temporary folder");

    let mut g = c.benchmark_group("main_job");
    g.sample_size(10);
    g.measurement_time(std::time::Duration::from_secs(10));
    g.bench_function("setup", |b| b.iter(|| Setup::load(black_box(&path)).unwrap()));
    g.bench_function("compute", |b| {
        b.iter(|| validation::compute(black_box(&setup), black_box(&config), &mut |_| {}).unwrap())
    });
    g.bench_function("full_run", |b| {
        b.iter(|| {
            let v = validation::compute(&setup, &config, &mut |_| {}).unwrap();
            validation::write_outputs(&v, out.path(), OutputOptions::default(), &mut |_| {}).unwrap()
        })
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
