//! Python bindings (PyO3): the generated linkages over numpy arrays.
//!
//! Owns the boundary only: it checks shapes, reads contiguous float64 buffers in
//! place (no copy), releases the GIL for the loop over samples, and returns
//! columns. The estimators are the same generated functions the CLI calls, so a
//! sample that cannot be evaluated gets the CLI's status string, never a bare
//! NaN. The pure-Python layer (`linkgen/__init__.py`) turns status codes into
//! strings and accepts pandas/polars frames.

use linkgen::runtime::{DriveMotion, EvalError};
use nalgebra::{Vector2, Vector3};
use numpy::{PyArray1, PyReadonlyArray1};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::PyDict;

/// The interned status strings of one call: code 0 is `ok`, the others are
/// added in order of first appearance (a handful per linkage: one per triangle).
struct StatusTable {
    names: Vec<String>,
}

impl StatusTable {
    fn new() -> Self {
        StatusTable { names: vec!["ok".to_string()] }
    }

    fn code(&mut self, e: &EvalError) -> u8 {
        let text = status_text(e);
        match self.names.iter().position(|n| *n == text) {
            Some(i) => i as u8,
            None if self.names.len() < u8::MAX as usize => {
                self.names.push(text);
                (self.names.len() - 1) as u8
            }
            // Unreachable for generated code (a few triangles per linkage); keep a code anyway.
            None => (self.names.len() - 1) as u8,
        }
    }
}

/// The CLI's status string for an evaluation error (see `linkgen::estimate::Status`).
fn status_text(e: &EvalError) -> String {
    match e {
        EvalError::NoAssembly { triangle } => format!("no_assembly:{triangle}"),
        EvalError::NonFinite { .. } => "bad_input:non_finite".to_string(),
        EvalError::Singular { .. } => "singular".to_string(),
    }
}

/// Borrows `N` named 1-D float64 arrays of one common length as slices.
fn slices<'a, const N: usize>(
    names: [&str; N],
    arrays: &'a [PyReadonlyArray1<'_, f64>],
) -> PyResult<([&'a [f64]; N], usize)> {
    if arrays.len() != N {
        return Err(PyValueError::new_err(format!(
            "expected {N} arrays ({}), got {}",
            names.join(", "),
            arrays.len()
        )));
    }
    let mut out: [&[f64]; N] = [&[]; N];
    for (i, a) in arrays.iter().enumerate() {
        out[i] = a.as_slice().map_err(|_| {
            PyValueError::new_err(format!("`{}`: the array is not contiguous; pass numpy.ascontiguousarray(...)", names[i]))
        })?;
    }
    let n = out[0].len();
    if let Some(i) = out.iter().position(|s| s.len() != n) {
        return Err(PyValueError::new_err(format!(
            "`{}` has {} samples, but `{}` has {n}: every argument must have the same length",
            names[i],
            out[i].len(),
            names[0]
        )));
    }
    Ok((out, n))
}

/// Evaluates `f` on each of `n` samples into `K` value columns and the status
/// codes: a sample whose evaluation fails keeps NaN values and gets its status.
fn per_sample<const K: usize>(
    n: usize,
    f: impl Fn(usize) -> Result<[f64; K], EvalError>,
) -> (Vec<Vec<f64>>, Vec<u8>, StatusTable) {
    let mut values = vec![vec![f64::NAN; n]; K];
    let mut status = vec![0u8; n];
    let mut table = StatusTable::new();
    for i in 0..n {
        match f(i) {
            Ok(out) => {
                for (column, y) in values.iter_mut().zip(out) {
                    column[i] = y;
                }
            }
            Err(e) => status[i] = table.code(&e),
        }
    }
    (values, status, table)
}

fn unknown(kind: &str, name: &str, known: &[&str]) -> PyErr {
    PyValueError::new_err(format!("unknown {kind} `{name}`; known: {}", known.join(", ")))
}

fn columns<'py>(
    py: Python<'py>,
    names: &[&str],
    values: Vec<Vec<f64>>,
    status: Vec<u8>,
    table: StatusTable,
) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    for (name, v) in names.iter().zip(values) {
        d.set_item(*name, PyArray1::from_vec(py, v))?;
    }
    d.set_item("status_code", PyArray1::from_vec(py, status))?;
    d.set_item("status_names", table.names)?;
    Ok(d)
}

/// Names of the linkages compiled into this module (one per spec in `model/`).
#[pyfunction]
fn linkages() -> Vec<&'static str> {
    linkgen::generated::LINKAGES.iter().map(|l| l.name()).collect()
}

/// The linkage the CLI runs when given no spec.
#[pyfunction]
fn default_linkage() -> &'static str {
    linkgen::generated::DEFAULT_LINKAGE
}

/// One generated linkage: its kinematics and its variants.
#[pyclass(frozen, module = "linkgen._core")]
struct Linkage {
    inner: &'static dyn linkgen::runtime::Linkage,
}

#[pymethods]
impl Linkage {
    #[new]
    fn new(name: &str) -> PyResult<Self> {
        match linkgen::generated::linkage(name) {
            Some(inner) => Ok(Linkage { inner }),
            None => Err(unknown("linkage", name, &linkages())),
        }
    }

    #[getter]
    fn name(&self) -> &'static str {
        self.inner.name()
    }

    /// The hash of the spec file this module was generated from.
    #[getter]
    fn spec_hash(&self) -> &'static str {
        self.inner.spec_hash()
    }

    /// The variants' names, in the spec's order.
    fn variants(&self) -> Vec<&'static str> {
        self.inner.variants().iter().map(|v| v.name()).collect()
    }

    fn variant(&self, name: &str) -> PyResult<Variant> {
        match self.inner.variants().iter().find(|v| v.name() == name) {
            Some(v) => Ok(Variant { inner: *v }),
            None => Err(unknown("variant", name, &self.variants())),
        }
    }

    fn __repr__(&self) -> String {
        format!("Linkage({:?})", self.inner.name())
    }

    /// Phi_k2 (Eq. 14): joint-space motion (s_v, theta2, theta3 with rates) per
    /// sample from the drive-space motion, given as the nine arrays of
    /// `MOTION_NAMES` in order. Returns a dict of arrays and status codes.
    fn phi_k2<'py>(&self, py: Python<'py>, arrays: Vec<PyReadonlyArray1<'py, f64>>) -> PyResult<Bound<'py, PyDict>> {
        let (x, n) = slices(MOTION_NAMES, &arrays)?;
        let lk = self.inner;
        let (values, status, table) = py.detach(|| {
            per_sample::<9>(n, |i| {
                let j = lk.phi_k2(&motion(&x, i))?;
                Ok([j.q[0], j.q[1], j.q[2], j.qd[0], j.qd[1], j.qd[2], j.qdd[0], j.qdd[1], j.qdd[2]])
            })
        });
        columns(py, &JOINT_NAMES, values, status, table)
    }
}

/// The drive-space columns, in `DriveMotion` order (q, q̇, q̈ of s_v, l_lift, l_tilt).
const MOTION_NAMES: [&str; 9] =
    ["s_v", "l_lift", "l_tilt", "s_v_dot", "l_lift_dot", "l_tilt_dot", "s_v_ddot", "l_lift_ddot", "l_tilt_ddot"];
const JOINT_NAMES: [&str; 9] =
    ["s_v", "theta2", "theta3", "s_v_dot", "theta2_dot", "theta3_dot", "s_v_ddot", "theta2_ddot", "theta3_ddot"];
/// Phi_d2's inputs: the motion, the cylinder forces, phi_r and phi0.
const ESTIMATE_INPUTS: [&str; 13] = [
    "s_v",
    "l_lift",
    "l_tilt",
    "s_v_dot",
    "l_lift_dot",
    "l_tilt_dot",
    "s_v_ddot",
    "l_lift_ddot",
    "l_tilt_ddot",
    "f_lift",
    "f_tilt",
    "phi_r",
    "phi0",
];
const ESTIMATE_NAMES: [&str; 4] = ["f_vehicle", "f_buck_x0", "f_buck_y0", "m_buck3"];

fn motion(x: &[&[f64]], i: usize) -> DriveMotion {
    DriveMotion {
        q: Vector3::new(x[0][i], x[1][i], x[2][i]),
        qd: Vector3::new(x[3][i], x[4][i], x[5][i]),
        qdd: Vector3::new(x[6][i], x[7][i], x[8][i]),
    }
}

/// One model variant of one linkage (Section 5.2).
#[pyclass(frozen, module = "linkgen._core")]
struct Variant {
    inner: &'static dyn linkgen::runtime::Variant,
}

#[pymethods]
impl Variant {
    #[getter]
    fn name(&self) -> &'static str {
        self.inner.name()
    }

    #[getter]
    fn linkage(&self) -> &'static str {
        self.inner.linkage()
    }

    fn __repr__(&self) -> String {
        format!("Variant({:?}, {:?})", self.inner.linkage(), self.inner.name())
    }

    /// Phi_d2 (Eq. 42) per sample: F_vehicle, F_buck in O0 and 3M_buck from the
    /// drive-space motion, the cylinder forces (N, positive extends), the load
    /// direction phi_r and the pitch phi0 (rad), as the arrays of `ESTIMATE_INPUTS`
    /// in order. Returns a dict of arrays and status codes; a sample that cannot
    /// be evaluated has NaN values and a status.
    fn phi_d2<'py>(&self, py: Python<'py>, arrays: Vec<PyReadonlyArray1<'py, f64>>) -> PyResult<Bound<'py, PyDict>> {
        let (x, n) = slices(ESTIMATE_INPUTS, &arrays)?;
        let v = self.inner;
        let (values, status, table) = py.detach(|| {
            per_sample::<4>(n, |i| {
                let f = Vector2::new(x[9][i], x[10][i]);
                let e = v.phi_d2(&motion(&x, i), &f, x[11][i], x[12][i])?;
                let out = [e.f_vehicle, e.f_buck_x0, e.f_buck_y0, e.m_buck3];
                // A non-finite output (overflowing finite inputs) is `singular`, as in the CLI.
                if out.iter().all(|y| y.is_finite()) {
                    Ok(out)
                } else {
                    Err(EvalError::Singular { condition: "non-finite result" })
                }
            })
        });
        columns(py, &ESTIMATE_NAMES, values, status, table)
    }
}

include!(concat!(env!("OUT_DIR"), "/specs.rs"));

/// The spec to run: a linkage compiled in (its embedded spec, named like
/// `model/<name>.toml`), or else a spec file path, read as the CLI reads it.
fn spec_of(name: Option<&str>) -> Result<Option<(linkgen_spec::Spec, std::path::PathBuf)>, String> {
    let name = name.unwrap_or(linkgen::generated::DEFAULT_LINKAGE);
    match SPECS.iter().find(|(n, _)| *n == name) {
        Some((n, text)) => {
            let path = std::path::PathBuf::from(format!("model/{n}.toml"));
            linkgen_spec::Spec::parse(text, &path).map(|s| Some((s, path))).map_err(|e| e.to_string())
        }
        None => Ok(None),
    }
}

/// `linkgen estimate` on columns (the CLI's reader checks, filter, conditioning,
/// σ and statuses): `names[i]` is a float64 array `arrays[i]`, or a column of a
/// type named by `kinds[i]` that is not numeric (an error only if it is used).
/// `flags` are the CLI's flags as words; `label` names the table in messages.
/// Returns the CLI's output columns (NaN where its CSV cell is empty) and the
/// status codes and names.
#[pyfunction]
#[pyo3(signature = (names, arrays, kinds, spec, flags, label))]
fn estimate<'py>(
    py: Python<'py>,
    names: Vec<String>,
    arrays: Vec<Option<PyReadonlyArray1<'py, f64>>>,
    kinds: Vec<String>,
    spec: Option<String>,
    flags: Vec<String>,
    label: String,
) -> PyResult<Bound<'py, PyDict>> {
    use linkgen::estimate::columns::{MemColumn, MemTable};
    let args = linkgen::estimate::EstimateArgs::from_flags(&label, &flags).map_err(PyValueError::new_err)?;
    let mut log = args.log;
    log.phi_r = args.phi_r;
    let parsed = spec_of(spec.as_deref()).map_err(PyValueError::new_err)?;
    if parsed.is_none() {
        log.spec = spec.map(std::path::PathBuf::from);
    }
    if names.len() != arrays.len() || names.len() != kinds.len() {
        return Err(PyValueError::new_err("names, arrays and kinds must have the same length"));
    }
    let mut cols = Vec::with_capacity(names.len());
    for ((name, a), kind) in names.iter().zip(&arrays).zip(&kinds) {
        let c = match a {
            Some(a) => MemColumn::Values(a.as_slice().map_err(|_| {
                PyValueError::new_err(format!("column `{name}`: the array is not contiguous"))
            })?),
            None => MemColumn::NotNumeric(kind.as_str()),
        };
        cols.push((name.clone(), c));
    }
    let (out, _read) = py
        .detach(|| {
            let mut table = MemTable::new(&label, cols)?;
            linkgen::estimate::estimate_table(&log, &mut table, parsed.as_ref().map(|(s, p)| (s, p.as_path())))
        })
        .map_err(|e| PyValueError::new_err(e.to_string()))?;
    let d = PyDict::new(py);
    for (name, v) in out.columns {
        d.set_item(name, PyArray1::from_vec(py, v))?;
    }
    d.set_item("status_code", PyArray1::from_vec(py, out.status_code))?;
    d.set_item("status_names", out.status_names)?;
    Ok(d)
}

/// The extension module `linkgen._core`.
#[pymodule]
fn _core(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(linkages, m)?)?;
    m.add_function(wrap_pyfunction!(default_linkage, m)?)?;
    m.add_function(wrap_pyfunction!(estimate, m)?)?;
    m.add_class::<Linkage>()?;
    m.add_class::<Variant>()?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    m.add("MOTION", MOTION_NAMES.to_vec())?;
    m.add("ESTIMATE_INPUTS", ESTIMATE_INPUTS.to_vec())?;
    Ok(())
}
