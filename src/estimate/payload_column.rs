//! The payload's columns of the drive forces, from the generated regressor.
//!
//! A rigid payload of mass m_p whose centre of mass is at c (in the frame of the
//! body carrying it) with radius of gyration k adds m_p (1, c_x, c_y, |c|² + k²) to
//! that body's standard parameters (m, m c_x, m c_y, izz_o). The cylinder forces
//! therefore gain m_p y_p, y_p = Y_body u_m, with Y_body the body's four columns of
//! the generated regressor Y and u_m = (1, c_x, c_y, |c|² + k²) at the nominal c;
//! a shift δc of the centre of mass adds m_p δc_x Y_body u_x + m_p δc_y Y_body u_y to
//! first order, u_x = (0, 1, 0, 2 c_x), u_y = (0, 0, 1, 2 c_y).
//!
//! `weigh --method body` fits m_p (and δc) on these columns; `identify` subtracts a
//! known m_p y_p from the logged forces. Both read the same generated Y: the
//! payload is never derived a second time.

use crate::runtime::Linkage;

/// The payload's columns of one compiled linkage: which columns of Y belong to the
/// carrying body, and the nominal payload's u_m, u_x, u_y.
#[derive(Debug, Clone)]
pub struct PayloadColumns {
    n_std: usize,
    /// Columns of (m, m c_x, m c_y, izz_o) of the carrying body in Y.
    body: [usize; 4],
    /// u_m, u_x, u_y (see the module doc).
    u: [[f64; 4]; 3],
}

impl PayloadColumns {
    /// From a compiled linkage, the body carrying the payload and the spec's `[payload]`.
    pub fn new(linkage: &dyn Linkage, body: &str, payload: &linkgen_spec::PayloadSpec) -> Result<Self, String> {
        let names = linkage.standard_names();
        let col = |p: &str| -> Result<usize, String> {
            let want = format!("{p}_{body}");
            names
                .iter()
                .position(|n| *n == want)
                .ok_or_else(|| format!("the regressor has no column `{want}`"))
        };
        let [cx, cy] = payload.com;
        let k = payload.gyration;
        Ok(PayloadColumns {
            n_std: names.len(),
            body: [col("m")?, col("mx")?, col("my")?, col("izz_o")?],
            u: [
                [1.0, cx, cy, cx * cx + cy * cy + k * k],
                [0.0, 1.0, 0.0, 2.0 * cx],
                [0.0, 0.0, 1.0, 2.0 * cy],
            ],
        })
    }

    /// The number of standard parameters, the width of Y.
    pub fn n_std(&self) -> usize {
        self.n_std
    }

    /// From a row-major 3 × n_std Y (rows F_vehicle, F_lift, F_tilt): per cylinder
    /// equation (F_lift, F_tilt) the columns Y_body u_m (= y_p), Y_body u_x, Y_body u_y.
    pub fn of(&self, y: &[f64]) -> [[f64; 3]; 2] {
        let n = self.n_std;
        std::array::from_fn(|i| {
            let row = &y[(1 + i) * n..(2 + i) * n];
            std::array::from_fn(|p| (0..4).map(|l| row[self.body[l]] * self.u[p][l]).sum())
        })
    }

    /// y_p: the cylinder forces (F_lift, F_tilt) per kg of payload at its nominal
    /// centre of mass, from a row-major 3 × n_std Y.
    pub fn y_p(&self, y: &[f64]) -> [f64; 2] {
        let a = self.of(y);
        [a[0][0], a[1][0]]
    }
}
