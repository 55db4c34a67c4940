//! The generated linkages (one module per spec in `model/`, [`LINKAGES`],
//! [`linkage`], [`DEFAULT_LINKAGE`]): linkgen-core's, re-exported so that
//! `linkgen::generated::…` paths stay as they were.

pub use linkgen_core::generated::*;
