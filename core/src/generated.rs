//! The generated linkages: one module per spec in `model/`, compiled from OUT_DIR.
//!
//! The code comes from `build.rs` (committed copies in `generated/`); it is
//! never edited by hand. [`LINKAGES`] lists them for iteration.

include!(concat!(env!("OUT_DIR"), "/linkages.rs"));

/// The linkage generated from `model/<name>.toml`.
pub fn linkage(name: &str) -> Option<&'static dyn crate::runtime::Linkage> {
    LINKAGES.iter().copied().find(|l| l.name() == name)
}

include!(concat!(env!("OUT_DIR"), "/default_linkage.rs"));
