//! The batch Phi_d2 (structure-of-arrays lanes, runtime CPU dispatch) agrees with
//! the scalar Phi_d2 on every sample of the validation run and on states that
//! cannot assemble, for every variant of every linkage in `model/`; the fixtures
//! crate runs the same check on its linkages.

use linkgen::generated::LINKAGES;
use linkgen::runtime::{batch_isa, DriveBatch, Linkage};
use linkgen::validation::{self, Setup, ValidationConfig};

mod common;
#[path = "common/batch_check.rs"]
mod batch_check;
use batch_check::{compare, states, State};

fn spec_of(l: &dyn Linkage) -> linkgen::spec::Spec {
    linkgen::spec::Spec::from_path(&common::model_spec_path(l.name())).unwrap()
}

#[test]
fn batch_equals_scalar_on_every_sample_of_the_validation_run() {
    let s = Setup::load(&common::spec_path()).unwrap();
    let c = ValidationConfig::from_spec(&s.spec).unwrap();
    let v = validation::compute(&s, &c, &mut |_| {}).unwrap();
    eprintln!("batch dispatch: {}", batch_isa());
    for run in &v.runs {
        let states: Vec<State> = v
            .motion
            .iter()
            .zip(&run.reference)
            .map(|(m, r)| (m.drive, [r[1], r[2]], run.phi_r, c.phi0))
            .collect();
        assert!(states.len() >= 100, "{} samples", states.len());
        for var in s.linkage.variants() {
            let seen = compare(*var, &states);
            eprintln!("{} phi_r {:.3}: {seen:?}", var.name(), run.phi_r);
            assert_eq!(seen.ok, states.len(), "{}: every validation sample has an estimate", var.name());
        }
    }
}

#[test]
fn batch_statuses_match_scalar_errors_beyond_the_strokes() {
    for l in LINKAGES.iter().copied() {
        let st = states(&spec_of(l), 23);
        for var in l.variants() {
            let seen = compare(*var, &st);
            eprintln!("{}/{}: {seen:?}", l.name(), var.name());
            // Both kinds of lane must be present, or the check above proved little.
            assert!(seen.ok > st.len() / 4 && seen.failed > st.len() / 10, "{seen:?}");
        }
    }
}

#[test]
fn a_short_slice_is_a_located_error_not_a_panic() {
    let v = LINKAGES[0].variants()[0];
    let (a, short) = (vec![1.0; 5], vec![1.0; 4]);
    let kin = DriveBatch {
        q: [&a, &a, &a],
        qd: [&a, &a, &a],
        qdd: [&a, &short, &a],
    };
    let mut loads = batch_check::LoadColumns::filled(5, 0.0, 0);
    let mut out = loads.view();
    let e = v.phi_d2_batch(&kin, [&a, &a], &a, &a, &mut out).unwrap_err();
    assert_eq!((e.field, e.expected, e.found), ("motion.qdd[1]", 5, 4), "{e}");
}
