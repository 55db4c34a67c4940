//! Build script: placeholder until the generator is wired in.
fn main() {
    println!("cargo:rerun-if-changed=build.rs");
}
