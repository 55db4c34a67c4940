//! linkgen-codegen: runs the derivation and emits Rust.
