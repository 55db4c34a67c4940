//! Drive lengths on a grid over the stroke box, shared by the regressor tests of
//! the root crate and of the fixtures crate (which includes this file by path).

use linkgen::spec::Spec;

/// (l_lift, l_tilt) on an n × n grid from 2 % to 98 % of each drive cylinder's
/// stroke, lift index first.
pub fn stroke_grid(spec: &Spec, n: usize) -> Vec<[f64; 2]> {
    let cyl = spec.drive_cylinders();
    let l = |c: usize, k: usize| {
        let s = cyl[c].stroke;
        s[0] + (s[1] - s[0]) * (0.02 + 0.96 * k as f64 / (n - 1) as f64)
    };
    let l = &l;
    (0..n).flat_map(|i| (0..n).map(move |j| [l(0, i), l(1, j)])).collect()
}
