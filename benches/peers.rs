//! Criterion benchmark against a peer in the same run: the default loader's
//! Model F Phi_d2 (Eq. 42) as linkgen emits it, and the same derivation printed
//! as C by SymPy (`sympy.cse` + `ccode`, see `benches/peer/sympy_c.py`),
//! compiled at `-O3 -march=native` with the `cc` crate's compiler and loaded
//! with `libloading`.
//!
//! Both are timed on the same few thousand valid states spread over the stroke
//! box (not one repeated state, so that branch prediction flatters nobody). The
//! bench first checks that both agree on every state, then prints the ratio
//! measured in this run, because absolute times on a shared machine drift by
//! several times between days. Needs Python with SymPy (a bench dependency
//! only): `LINKGEN_PYTHON`, else `python3`.
//!
//! `cargo bench --bench peers` gives `peers/linkgen_scalar/model_f`,
//! `peers/linkgen_batch/model_f` (the structure-of-arrays batch with runtime CPU
//! dispatch, all states in one call) and `peers/sympy_c/model_f` (ns per state,
//! criterion's throughput line), and `peers/reference/model_f`: the numeric
//! reference simulator on the same states.

use std::path::{Path, PathBuf};
use std::time::Instant;

use criterion::{black_box, criterion_group, criterion_main, Criterion, Throughput};
use linkgen::runtime::{batch_isa, DriveMotion, Linkage, Variant};
use nalgebra::{Vector2, Vector3};
use rand::{Rng, SeedableRng};

// The batch call's owned columns, shared with the tests (its checks unused here).
#[allow(dead_code)]
#[path = "../tests/common/batch_check.rs"]
mod batch_check;
use batch_check::{LoadColumns, MotionColumns};

const LINKAGE: &str = "reverse_six_bar";
const VARIANT: &str = "model_f";
const STATES: usize = 4096;

type PeerFn = unsafe extern "C" fn(*const f64, *const f64, *mut f64) -> i32;

/// One valid input state: the drive motion, the cylinder forces, φ_R and φ0.
#[derive(Clone, Copy)]
struct State {
    motion: DriveMotion,
    forces: Vector2<f64>,
    phi_r: f64,
    phi0: f64,
}

impl State {
    /// The peer's `in` array, in the bind order `sympy_c.py --layout` prints.
    fn peer_inputs(&self, layout: &[serde_json::Value]) -> Vec<f64> {
        layout
            .iter()
            .map(|path| {
                let p: Vec<&serde_json::Value> = path.as_array().expect("a bind path").iter().collect();
                let idx = |k: usize| p[k].as_u64().expect("an index") as usize;
                match p[0].as_str().expect("a bind root") {
                    "motion" => {
                        let v = match p[1].as_str().expect("a motion field") {
                            "q" => &self.motion.q,
                            "qd" => &self.motion.qd,
                            _ => &self.motion.qdd,
                        };
                        v[idx(2)]
                    }
                    "forces" => self.forces[idx(1)],
                    "phi_r" => self.phi_r,
                    "phi0" => self.phi0,
                    other => panic!("unknown bind root {other}"),
                }
            })
            .collect()
    }
}

/// The states in structure-of-arrays form, with the batch's output buffers.
struct Columns {
    motion: MotionColumns,
    forces: [Vec<f64>; 2],
    phi_r: Vec<f64>,
    phi0: Vec<f64>,
    out: LoadColumns,
}

impl Columns {
    fn new(states: &[State]) -> Self {
        let col = |f: &dyn Fn(&State) -> f64| states.iter().map(f).collect::<Vec<f64>>();
        Columns {
            motion: MotionColumns(std::array::from_fn(|k| {
                col(&|s: &State| [&s.motion.q, &s.motion.qd, &s.motion.qdd][k / 3][k % 3])
            })),
            forces: std::array::from_fn(|k| col(&|s: &State| s.forces[k])),
            phi_r: col(&|s: &State| s.phi_r),
            phi0: col(&|s: &State| s.phi0),
            out: LoadColumns::filled(states.len(), 0.0, 0),
        }
    }

    /// One batch call over every state; the sum of F_buck,y0 over the ok lanes.
    fn run(&mut self, variant: &dyn Variant) -> f64 {
        let forces = [&self.forces[0][..], &self.forces[1][..]];
        variant
            .phi_d2_batch(&self.motion.view(), forces, &self.phi_r, &self.phi0, &mut self.out.view())
            .expect("equal lengths");
        self.out.loads[2].iter().zip(&self.out.status).filter(|(_, s)| **s == 0).map(|(v, _)| v).sum()
    }
}

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn python() -> String {
    std::env::var("LINKGEN_PYTHON").unwrap_or_else(|_| "python3".into())
}

/// Prints the peer's C with SymPy and compiles it into a shared library.
fn build_peer(dir: &Path) -> (PathBuf, serde_json::Value) {
    let ir = root().join(format!("generated/{LINKAGE}.ir.json"));
    let script = root().join("benches/peer/sympy_c.py");
    let c_file = dir.join("peer.c");
    let run = |extra: &str| {
        let out = std::process::Command::new(python())
            .arg(&script)
            .arg(&ir)
            .arg(VARIANT)
            .arg(extra)
            .output()
            .expect("the bench needs Python with SymPy (LINKGEN_PYTHON or python3)");
        assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
        out.stdout
    };
    let layout: serde_json::Value = serde_json::from_slice(&run("--layout")).expect("layout JSON");
    run(c_file.to_str().expect("a UTF-8 temp path"));
    let target = format!("{}-unknown-linux-gnu", std::env::consts::ARCH);
    let compiler = cc::Build::new()
        .opt_level(3)
        .flag("-march=native")
        .flag("-fPIC")
        .target(&target)
        .host(&target)
        .cargo_metadata(false)
        .cargo_warnings(false)
        .out_dir(dir)
        .get_compiler();
    let lib = dir.join("libpeer.so");
    let status = compiler
        .to_command()
        .arg("-shared")
        .arg("-o")
        .arg(&lib)
        .arg(&c_file)
        .arg("-lm")
        .status()
        .expect("a C compiler");
    assert!(status.success(), "compiling the SymPy C peer failed");
    (lib, layout)
}

/// The IR's parameter defaults, in the peer's `params` order.
fn peer_params(layout: &serde_json::Value) -> Vec<f64> {
    let ir: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(root().join(format!("generated/{LINKAGE}.ir.json"))).expect("the committed IR"),
    )
    .expect("IR JSON");
    let params = ir["params"].as_array().expect("IR params");
    layout["params"]
        .as_array()
        .expect("layout params")
        .iter()
        .map(|name| {
            let p = params.iter().find(|p| p["name"] == *name).expect("a known parameter");
            literal(&p["value"])
        })
        .collect()
}

/// An IR number: `{"num": "1.5"}` or `{"neg": {"num": "1.5"}}`.
fn literal(v: &serde_json::Value) -> f64 {
    if let Some(t) = v["num"].as_str() {
        t.parse().expect("an IR literal")
    } else if !v["neg"].is_null() {
        -literal(&v["neg"])
    } else {
        panic!("a parameter default is a literal, not {v}")
    }
}

fn spec() -> linkgen::spec::Spec {
    linkgen::spec::Spec::from_path(&root().join(format!("model/{LINKAGE}.toml"))).expect("the spec")
}

/// Valid states spread uniformly over the stroke box, with rates, accelerations
/// and forces of the size a loader sees; a state that does not assemble is drawn again.
fn states(variant: &dyn Variant) -> Vec<State> {
    let spec = spec();
    let strokes: Vec<[f64; 2]> = spec.drive_cylinders().iter().map(|c| c.stroke).collect();
    let mut rng = rand::rngs::StdRng::seed_from_u64(20261216);
    let mut out = Vec::with_capacity(STATES);
    while out.len() < STATES {
        let mut q = Vector3::zeros();
        for (i, s) in strokes.iter().enumerate() {
            q[i + 1] = rng.gen_range(s[0]..s[1]);
        }
        let s = State {
            motion: DriveMotion {
                q,
                qd: Vector3::new(
                    rng.gen_range(-2.0..2.0),
                    rng.gen_range(-0.2..0.2),
                    rng.gen_range(-0.2..0.2),
                ),
                qdd: Vector3::new(
                    rng.gen_range(-1.5..1.5),
                    rng.gen_range(-0.5..0.5),
                    rng.gen_range(-0.5..0.5),
                ),
            },
            forces: Vector2::new(rng.gen_range(5.0e4..3.0e5), rng.gen_range(-1.0e5..1.0e5)),
            phi_r: rng.gen_range(3.5..4.5),
            phi0: rng.gen_range(-0.1..0.1),
        };
        if variant.phi_d2(&s.motion, &s.forces, s.phi_r, s.phi0).is_ok() {
            out.push(s);
        }
    }
    out
}

/// Checks that the peer computes what linkgen does on every state (its times
/// mean nothing otherwise), and prints the worst relative difference.
fn check_peer(variant: &dyn Variant, peer: PeerFn, params: &[f64], states: &[State], inputs: &[Vec<f64>]) {
    let mut worst = 0.0f64;
    for (s, inp) in states.iter().zip(inputs) {
        let e = variant
            .phi_d2(&s.motion, &s.forces, s.phi_r, s.phi0)
            .expect("valid by construction");
        let mut out = [0.0; 4];
        // SAFETY: params, inp and out have the lengths the C function reads and writes.
        let code = unsafe { peer(params.as_ptr(), inp.as_ptr(), out.as_mut_ptr()) };
        assert_eq!(code, 0, "the peer rejects a state linkgen accepts");
        let ours = [e.f_vehicle, e.f_buck_x0, e.f_buck_y0, e.m_buck3];
        let scale = ours.iter().fold(1.0f64, |m, v| m.max(v.abs()));
        for k in 0..4 {
            worst = worst.max((ours[k] - out[k]).abs() / scale);
        }
    }
    eprintln!(
        "peers: {} states; linkgen and SymPy-C agree to {worst:.1e} of the largest output",
        states.len()
    );
    assert!(worst < 1e-9, "linkgen and the SymPy C peer disagree: {worst:e}");
}

/// Checks that the batch call gives the scalar path's values on every state.
fn check_batch(variant: &dyn Variant, cols: &mut Columns, states: &[State]) {
    cols.run(variant);
    for (i, s) in states.iter().enumerate() {
        let e = variant.phi_d2(&s.motion, &s.forces, s.phi_r, s.phi0).expect("valid by construction");
        let lane = cols.out.loads.each_ref().map(|l| l[i]);
        assert_eq!(cols.out.status[i], 0, "the batch rejects a state the scalar path accepts");
        assert_eq!(lane, [e.f_vehicle, e.f_buck_x0, e.f_buck_y0, e.m_buck3], "batch and scalar differ");
    }
}

/// The states as the reference simulator's inputs: drive sample, the bucket load
/// (2·10⁴ N along the state's φ_R at the load marker) and φ0.
fn reference_inputs(
    model: &linkgen::reference::ReferenceModel,
    states: &[State],
) -> Vec<(linkgen::reference::DriveSample, linkgen::reference::AppliedLoad, f64)> {
    let marker = spec()
        .markers
        .load
        .clone()
        .expect("the default loader has a load marker");
    states
        .iter()
        .map(|s| {
            let d = linkgen::reference::DriveSample {
                q: s.motion.q.into(),
                qd: s.motion.qd.into(),
                qdd: s.motion.qdd.into(),
            };
            let load = model
                .load_at(&marker, Vector2::new(s.phi_r.cos(), s.phi_r.sin()) * 2.0e4)
                .expect("the load marker resolves");
            (d, load, s.phi0)
        })
        .collect()
}

/// The states the reference simulator is timed on (it is slow).
const REFERENCE_STATES: usize = 256;

/// Seconds per call of each timed path over interleaved rounds of this same run.
struct RoundTimes {
    ours: f64,
    theirs: f64,
    batch: f64,
}

fn interleaved(ours: impl Fn() -> f64, theirs: impl Fn() -> f64, batch: impl Fn() -> f64) -> RoundTimes {
    let mut t = RoundTimes {
        ours: 0.0,
        theirs: 0.0,
        batch: 0.0,
    };
    for _ in 0..20 {
        let t0 = Instant::now();
        black_box(batch());
        t.batch += t0.elapsed().as_secs_f64();
        let t0 = Instant::now();
        black_box(ours());
        t.ours += t0.elapsed().as_secs_f64();
        let t0 = Instant::now();
        black_box(theirs());
        t.theirs += t0.elapsed().as_secs_f64();
    }
    t
}

/// Prints the ratios measured in this run: ns per state of each path.
fn print_ratios(t: &RoundTimes, states: usize, t_reference: f64, solved: usize) {
    let per = |t: f64| t / (20.0 * states as f64) * 1e9;
    eprintln!(
        "peers ratio (same run): linkgen scalar {:.0} ns, SymPy C (-O3 -march=native) {:.0} ns per state; \
         SymPy-C / linkgen = {:.2}; reference solver {:.0} ns per state ({solved}/{REFERENCE_STATES} solved), \
         reference / linkgen scalar = {:.0}",
        per(t.ours),
        per(t.theirs),
        t.theirs / t.ours,
        t_reference * 1e9,
        t_reference * 1e9 / per(t.ours)
    );
    eprintln!(
        "peers batch (same run, dispatch {}): linkgen batch {:.1} ns per state; scalar / batch = {:.2}; \
         SymPy-C / batch = {:.2}; reference / batch = {:.0}",
        batch_isa(),
        per(t.batch),
        t.ours / t.batch,
        t.theirs / t.batch,
        t_reference * 1e9 / per(t.batch)
    );
}

fn bench(c: &mut Criterion) {
    let linkage: &dyn Linkage = linkgen::generated::linkage(LINKAGE).expect("the default loader is compiled");
    let variant = *linkage
        .variants()
        .iter()
        .find(|v| v.name() == VARIANT)
        .expect("the exact variant");
    let dir = tempfile::tempdir().expect("a scratch folder");
    let (lib_path, layout) = build_peer(dir.path());
    // SAFETY: the library was just compiled from the C above; the symbol has the
    // signature `int f(const double *, const double *, double *)`.
    let lib = unsafe { libloading::Library::new(&lib_path) }.expect("loading the peer");
    let peer: PeerFn = *unsafe { lib.get::<PeerFn>(b"linkgen_peer_phi_d2") }.expect("the peer's symbol");
    let params = peer_params(&layout);
    let states = states(variant);
    let inputs: Vec<Vec<f64>> = states
        .iter()
        .map(|s| s.peer_inputs(layout["inputs"].as_array().expect("layout inputs")))
        .collect();
    check_peer(variant, peer, &params, &states, &inputs);
    let mut cols = Columns::new(&states);
    check_batch(variant, &mut cols, &states);

    let cols = std::cell::RefCell::new(cols);
    let batch = || cols.borrow_mut().run(black_box(variant));
    let ours = || {
        let mut acc = 0.0;
        for s in &states {
            if let Ok(e) = variant.phi_d2(black_box(&s.motion), black_box(&s.forces), s.phi_r, s.phi0) {
                acc += e.f_buck_y0;
            }
        }
        acc
    };
    let theirs = || {
        let mut acc = 0.0;
        let mut out = [0.0; 4];
        for inp in &inputs {
            // SAFETY: as above.
            if unsafe { peer(params.as_ptr(), black_box(inp.as_ptr()), out.as_mut_ptr()) } == 0 {
                acc += out[2];
            }
        }
        acc
    };

    let mut g = c.benchmark_group("peers");
    g.throughput(Throughput::Elements(states.len() as u64));
    g.bench_function(format!("linkgen_scalar/{VARIANT}"), |b| b.iter(|| black_box(ours())));
    g.bench_function(format!("linkgen_batch/{VARIANT}"), |b| b.iter(|| black_box(batch())));
    g.bench_function(format!("sympy_c/{VARIANT}"), |b| b.iter(|| black_box(theirs())));
    // The numeric reference simulator (src/reference/) on the same states, each
    // solved from scratch (no warm start: the states are not a time series).
    let model = linkgen::reference::ReferenceModel::new(&spec()).expect("the reference model builds");
    let drives = reference_inputs(&model, &states);
    let reference = |n: usize| {
        let mut ok = 0usize;
        for (d, load, phi0) in drives.iter().take(n) {
            ok += usize::from(model.solve(0.0, black_box(d), load, *phi0, None).is_ok());
        }
        ok
    };
    g.throughput(Throughput::Elements(REFERENCE_STATES as u64));
    g.bench_function(format!("reference/{VARIANT}"), |b| {
        b.iter(|| black_box(reference(REFERENCE_STATES)))
    });
    g.finish();

    let times = interleaved(ours, theirs, batch);
    let t = Instant::now();
    let solved = reference(REFERENCE_STATES);
    let t_reference = t.elapsed().as_secs_f64() / REFERENCE_STATES as f64;
    print_ratios(&times, states.len(), t_reference, solved);
}

criterion_group!(benches, bench);
criterion_main!(benches);
