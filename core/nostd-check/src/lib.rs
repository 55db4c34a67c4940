//! The no_std guard of linkgen-core (see Cargo.toml): a `#![no_std]` crate with
//! its own panic handler that evaluates every generated variant's Phi_d2, so the
//! generated code and its libm math are compiled here too.

#![no_std]

use linkgen_core::generated::LINKAGES;
use linkgen_core::runtime::{DriveMotion, Estimate, EvalError};
use nalgebra::Vector2;

/// Only here so that the crate graph has exactly one `panic_impl`: std's would
/// be a second one.
#[panic_handler]
fn panic(_: &core::panic::PanicInfo) -> ! {
    loop {}
}

/// Phi_d2 of variant `v` of linkage `l` (for the compiler: every path is used).
pub fn phi_d2(l: usize, v: usize, m: &DriveMotion, f: [f64; 2], phi_r: f64, phi0: f64) -> Option<Result<Estimate, EvalError>> {
    let variant = LINKAGES.get(l)?.variants().get(v)?;
    Some(variant.phi_d2(m, &Vector2::new(f[0], f[1]), phi_r, phi0))
}
