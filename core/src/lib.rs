//! linkgen-core: the generated kinematics and estimators of every linkage in
//! `model/`, and the types they speak, for targets without std or an allocator.
//!
//! `#![no_std]` always; the `std` feature (default) links std so that `f64`'s
//! own `sqrt`/trig are used and the two owned-value trait methods exist. Without
//! it, [`math`] routes the same method calls to `libm`. The main `linkgen`
//! crate re-exports [`runtime`] and [`generated`] unchanged.

#![no_std]

#[cfg(feature = "std")]
extern crate std;

pub mod generated;
pub mod math;
pub mod runtime;
