//! The known load of each log (`--payload-mass`): a payload of known mass in the
//! bucket, modelled as the spec's `[payload]` rigid body (its nominal centre of
//! mass and radius of gyration, in the frame of the body carrying it).
//!
//! Such a payload adds m_p y_p(motion, φ0) to the cylinder forces, y_p from the
//! generated regressor's columns of the carrying body
//! ([`crate::estimate::payload_column`], the same columns `weigh --method body`
//! fits). `identify` subtracts it from the logged forces before the least
//! squares, so what is left is the machine's own (F_lift, F_tilt) = Y_b π_b.
//! The declared mass and centre of mass are taken as exact: an error δm in the
//! mass or δc in the centre of mass shows up in the identified bucket terms
//! (δm y_p, m_p δc through Y_body u_x, u_y), and not in the 1σ.

use std::path::{Path, PathBuf};

use super::IdentifyError;
use crate::estimate::payload_column::PayloadColumns;
use crate::runtime::Linkage;

/// The payload declared for each log, and the columns that turn it into forces.
#[derive(Debug, Clone)]
pub struct KnownLoads {
    /// kg per input log, in `--input` order (all 0 without `--payload-mass`).
    masses: Vec<f64>,
    /// The carrying body's columns; None when no log declares a payload.
    columns: Option<PayloadColumns>,
}

impl KnownLoads {
    /// Checks `--payload-mass` against the inputs and the spec: one finite,
    /// non-negative mass per log, and a `[payload]` in the spec (with the body
    /// that carries it) when any mass is positive.
    pub fn new(
        masses: &[f64],
        inputs: &[PathBuf],
        linkage: &dyn Linkage,
        payload: Option<(&linkgen_spec::PayloadSpec, &str)>,
        spec_path: &Path,
    ) -> Result<Self, IdentifyError> {
        let masses = per_log_masses(masses, inputs)?;
        let columns = match (masses.iter().any(|&m| m > 0.0), payload) {
            (false, _) => None,
            (true, Some((p, body))) => Some(
                PayloadColumns::new(linkage, body, p)
                    .map_err(|e| IdentifyError::KnownLoad(format!("`{}`: {e}", spec_path.display())))?,
            ),
            (true, None) => {
                return Err(IdentifyError::KnownLoad(format!(
                    "`{}` has no [payload] entry: a known payload in the bucket needs its nominal centre of mass \
                     and radius of gyration (docs/spec-schema.md)",
                    spec_path.display()
                )))
            }
        };
        Ok(KnownLoads { masses, columns })
    }

    /// The payload declared for log `k`, kg (0: an empty bucket).
    pub fn mass(&self, k: usize) -> f64 {
        self.masses[k]
    }

    /// The declared payloads, kg, per log.
    pub fn masses(&self) -> &[f64] {
        &self.masses
    }

    /// Log `k`'s payload mass and columns, when it carries one.
    pub fn of_log(&self, k: usize) -> Option<(f64, &PayloadColumns)> {
        let m = self.masses[k];
        self.columns.as_ref().filter(|_| m > 0.0).map(|c| (m, c))
    }
}

/// One mass per input log, each finite and ≥ 0; no `--payload-mass` means every
/// bucket is empty.
fn per_log_masses(masses: &[f64], inputs: &[PathBuf]) -> Result<Vec<f64>, IdentifyError> {
    if masses.is_empty() {
        return Ok(vec![0.0; inputs.len()]);
    }
    if masses.len() != inputs.len() {
        return Err(IdentifyError::KnownLoad(format!(
            "--payload-mass gives {} value(s) for {} --input log(s): give one per log, in the same order \
             (0 for an empty bucket)",
            masses.len(),
            inputs.len()
        )));
    }
    for (m, p) in masses.iter().zip(inputs) {
        if !(m.is_finite() && *m >= 0.0) {
            return Err(IdentifyError::KnownLoad(format!(
                "--payload-mass {m} for `{}` is not a mass (a finite number of kg, ≥ 0)",
                p.display()
            )));
        }
    }
    Ok(masses.to_vec())
}

/// The cylinder forces without the known payload: f − m_p y_p.
pub fn without_payload(f: [f64; 2], mass: f64, y_p: [f64; 2]) -> [f64; 2] {
    [f[0] - mass * y_p[0], f[1] - mass * y_p[1]]
}

#[cfg(test)]
mod tests {
    use super::*;

    fn spec() -> (linkgen_spec::Spec, PathBuf) {
        let p = Path::new(env!("CARGO_MANIFEST_DIR")).join("model/reverse_six_bar.toml");
        (linkgen_spec::Spec::from_path(&p).unwrap(), p)
    }

    fn loads(masses: &[f64], with_payload: bool) -> Result<KnownLoads, IdentifyError> {
        let (s, path) = spec();
        let l = crate::generated::linkage("reverse_six_bar").unwrap();
        let inputs = [PathBuf::from("a.csv"), PathBuf::from("b.csv")];
        let payload = s.payload.as_ref().filter(|_| with_payload).map(|p| (p, "bucket"));
        KnownLoads::new(masses, &inputs, l, payload, &path)
    }

    #[test]
    fn masses_are_checked_per_log() {
        let ok = loads(&[0.0, 1500.0], true).unwrap();
        assert_eq!(ok.masses(), &[0.0, 1500.0]);
        assert!(ok.of_log(0).is_none() && ok.of_log(1).is_some_and(|(m, _)| m == 1500.0));
        assert_eq!(loads(&[], true).unwrap().masses(), &[0.0, 0.0]);
        let msg = |m: &[f64], p: bool| loads(m, p).unwrap_err().to_string();
        let e = msg(&[1500.0], true);
        assert!(e.contains("1 value(s) for 2 --input log(s)"), "{e}");
        let e = msg(&[0.0, -5.0], true);
        assert!(
            e.contains("-5") && e.contains("b.csv") && e.contains("not a mass"),
            "{e}"
        );
        let e = msg(&[f64::NAN, 0.0], true);
        assert!(e.contains("NaN") && e.contains("a.csv"), "{e}");
        let e = msg(&[0.0, 1500.0], false);
        assert!(e.contains("reverse_six_bar.toml") && e.contains("no [payload]"), "{e}");
        // Empty buckets need no payload model.
        assert!(loads(&[0.0, 0.0], false).is_ok());
    }

    /// y_p from the shared columns equals the difference of Y π with and without the
    /// payload merged into the bucket's standard parameters (an independent sum).
    #[test]
    fn payload_forces_are_the_merged_bucket_parameters_difference() {
        let (s, path) = spec();
        let l = crate::generated::linkage("reverse_six_bar").unwrap();
        let p = s.payload.as_ref().unwrap();
        let known = KnownLoads::new(&[2000.0], &[PathBuf::from("a.csv")], l, Some((p, "bucket")), &path).unwrap();
        let (m, cols) = known.of_log(0).unwrap();
        let names = l.standard_names();
        let mut pi = super::super::standard_of(l, &l.default_param_values());
        let base = pi.clone();
        let idx = |n: &str| names.iter().position(|x| *x == n).unwrap();
        let [cx, cy] = p.com;
        pi[idx("m_bucket")] += m;
        pi[idx("mx_bucket")] += m * cx;
        pi[idx("my_bucket")] += m * cy;
        pi[idx("izz_o_bucket")] += m * (cx * cx + cy * cy + p.gyration * p.gyration);
        let motion = crate::runtime::DriveMotion {
            q: nalgebra::Vector3::new(0.2, 1.6, 2.0),
            qd: nalgebra::Vector3::new(0.3, 0.05, -0.04),
            qdd: nalgebra::Vector3::new(0.5, 0.1, 0.2),
        };
        let mut y = vec![0.0; 3 * names.len()];
        l.regressor_into(&motion, 0.04, &mut y).unwrap();
        let f = |pi: &[f64], row: usize| -> f64 { (0..names.len()).map(|j| y[row * names.len() + j] * pi[j]).sum() };
        let loaded = [f(&pi, 1), f(&pi, 2)];
        let back = without_payload(loaded, m, cols.y_p(&y));
        for c in 0..2 {
            let empty = f(&base, c + 1);
            assert!(
                (back[c] - empty).abs() <= 1e-9 * loaded[c].abs(),
                "cylinder {c}: {} vs {empty}",
                back[c]
            );
            assert!((loaded[c] - empty).abs() > 1e3, "the payload should matter");
        }
    }
}
