//! The floating-point functions generated code calls as methods (`x.sqrt()`,
//! `y.atan2(x)`, …), for builds without std.
//!
//! Generated modules import [`Real`]. With std linked, `f64`'s inherent methods
//! take precedence over a trait's in method resolution, so the generated code
//! compiles to exactly what it did before (std's intrinsics); without std there
//! are no inherent `sqrt`/trig methods, and the calls resolve to this trait,
//! which forwards to `libm` (sqrt correctly rounded like the hardware's; the
//! trig functions within an ulp or so of the platform libm's).

/// The math methods of `f64` that generated code uses.
pub trait Real: Copy {
    fn sqrt(self) -> Self;
    fn sin(self) -> Self;
    fn cos(self) -> Self;
    fn sin_cos(self) -> (Self, Self);
    fn asin(self) -> Self;
    fn acos(self) -> Self;
    fn atan2(self, x: Self) -> Self;
    fn abs(self) -> Self;
    fn powi(self, n: i32) -> Self;
}

impl Real for f64 {
    #[inline]
    fn sqrt(self) -> f64 {
        libm::sqrt(self)
    }
    #[inline]
    fn sin(self) -> f64 {
        libm::sin(self)
    }
    #[inline]
    fn cos(self) -> f64 {
        libm::cos(self)
    }
    #[inline]
    fn sin_cos(self) -> (f64, f64) {
        libm::sincos(self)
    }
    #[inline]
    fn asin(self) -> f64 {
        libm::asin(self)
    }
    #[inline]
    fn acos(self) -> f64 {
        libm::acos(self)
    }
    #[inline]
    fn atan2(self, x: f64) -> f64 {
        libm::atan2(self, x)
    }
    #[inline]
    fn abs(self) -> f64 {
        libm::fabs(self)
    }
    #[inline]
    fn powi(self, n: i32) -> f64 {
        // The emitter prints powi only for integer exponents 2..=16 (expr.rs);
        // repeated products keep it exact for small |n| like std's intrinsic.
        let mut r = 1.0;
        for _ in 0..n.unsigned_abs() {
            r *= self;
        }
        if n < 0 {
            1.0 / r
        } else {
            r
        }
    }
}

#[cfg(all(test, feature = "std"))]
mod tests {
    use super::Real;

    #[test]
    fn the_trait_agrees_with_std() {
        // Called through the trait explicitly: with std linked, `x.sqrt()`
        // would pick the inherent method and test nothing.
        for &x in &[0.0, 0.3, 1.0, 2.5, 10.0, 123.456] {
            assert_eq!(Real::sqrt(x), f64::sqrt(x));
            assert_eq!(Real::abs(-x), x);
            assert_eq!(Real::powi(x, 3), x * x * x);
            for (a, b) in [
                (Real::sin(x), f64::sin(x)),
                (Real::cos(x), f64::cos(x)),
                (Real::sin_cos(x).0, f64::sin(x)),
                (Real::sin_cos(x).1, f64::cos(x)),
                (Real::atan2(x, 1.5), f64::atan2(x, 1.5)),
                (Real::asin(x / 200.0), f64::asin(x / 200.0)),
                (Real::acos(x / 200.0), f64::acos(x / 200.0)),
            ] {
                assert!((a - b).abs() <= 2.0 * f64::EPSILON * b.abs().max(1.0), "{a} vs {b}");
            }
        }
    }
}
