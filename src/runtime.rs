//! Runtime types shared by every generated linkage, and the traits to iterate
//! over them: linkgen-core's, re-exported so that `linkgen::runtime::…` paths
//! stay as they were.

pub use linkgen_core::runtime::*;
