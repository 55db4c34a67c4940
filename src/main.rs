//! The linkgen command line.
fn main() {}
