//! The reference simulator's error type: bad spec entries, failed assembly,
//! singular Jacobians and non-finite results, each naming where it happened.

/// Why the reference simulator could not build a model or solve an instant.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ReferenceError {
    /// The spec cannot be turned into a determinate planar multibody model.
    #[error("spec: {entry}: {reason}")]
    BadSpec { entry: String, reason: String },
    /// Newton–Raphson did not reach the drive position (out of reach, or a
    /// jump to another assembly mode). `t` is 0 for a bare `assemble` call.
    #[error(
        "t = {t} s: the mechanism does not assemble at drive (s_v, l_1, l_2) = \
         ({:.6}, {:.6}, {:.6}) m: best constraint residual {residual:.3e} m",
        drive[0], drive[1], drive[2]
    )]
    NoAssembly { t: f64, residual: f64, drive: [f64; 3] },
    /// Newton converged only into another assembly mode than the spec's
    /// reference configuration (a flipped loop), even with fine continuation.
    #[error(
        "t = {t} s: at drive (s_v, l_1, l_2) = ({:.6}, {:.6}, {:.6}) m the solver reaches \
         only another assembly mode than the reference configuration's",
        drive[0], drive[1], drive[2]
    )]
    AssemblyMode { t: f64, drive: [f64; 3] },
    /// The constraint Jacobian Φ_q is singular (a kinematic singularity).
    #[error("t = {t} s: singular constraint Jacobian (kinematic singularity)")]
    Singular { t: f64 },
    /// An input or a result is not finite.
    #[error("t = {t} s: non-finite {what}")]
    NonFinite { t: f64, what: &'static str },
    /// A load or a query names a body the model does not have.
    #[error("unknown body '{0}'")]
    UnknownBody(String),
    /// A configuration given as a guess has the wrong number of bodies.
    #[error("configuration has {got} bodies, the model has {expected}")]
    ConfigurationSize { expected: usize, got: usize },
}

impl ReferenceError {
    /// Shorthand for a spec error.
    pub(crate) fn spec(entry: impl Into<String>, reason: impl Into<String>) -> Self {
        ReferenceError::BadSpec {
            entry: entry.into(),
            reason: reason.into(),
        }
    }
}
