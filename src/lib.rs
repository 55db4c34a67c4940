//! linkgen: generated dynamics of wheel-loader working mechanisms.
//!
//! The runtime library: generated estimators, the reference simulator, the validation.

pub use linkgen_spec as spec;
