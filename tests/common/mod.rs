//! Helpers shared by the dynamics test crates: the default spec and its points.

use linkgen::spec::Spec;
use nalgebra::Vector2;

/// The default linkage's spec, read from `model/`.
pub fn spec() -> Spec {
    Spec::from_path(std::path::Path::new(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/model/reverse_six_bar.toml"
    )))
    .expect("spec parses")
}

/// A named point's reference position (m, ground frame).
pub fn pt(spec: &Spec, name: &str) -> Vector2<f64> {
    let p = spec.point(name).unwrap_or_else(|| panic!("point {name} in spec"));
    Vector2::new(p.at[0], p.at[1])
}
