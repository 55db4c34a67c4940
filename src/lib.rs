//! linkgen: generated dynamics of wheel-loader working mechanisms.
//!
//! After Liang et al., *Machines* 2023, 11, 9. The runtime library: the
//! generated kinematics and estimators ([`generated`], through the traits of
//! [`runtime`]), the independent reference simulator ([`reference`]), the
//! paper's validation run ([`trajectory`], [`validation`]) and its [`report`].
//! The generated code and its types live in the no_std crate [`linkgen_core`].

pub use linkgen_core;
pub use linkgen_spec as spec;

pub mod estimate;
pub mod generated;
pub mod identify;
pub mod paper;
pub mod reference;
pub mod report;
pub mod runtime;
pub mod safe_output;
pub mod trajectory;
pub mod validation;
