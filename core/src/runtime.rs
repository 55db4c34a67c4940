//! Runtime types shared by every generated linkage, and the traits to iterate over them.
//!
//! Generated modules (see `generated/`) speak only these types, so the CLI,
//! tests and benchmarks handle every variant of every linkage alike. Nothing
//! here allocates; the two trait methods that return owned values
//! ([`Linkage::default_param_values`], [`Linkage::variant_with_params`]) exist
//! only with the `std` feature.

use nalgebra::{Matrix3, SMatrix, Vector2, Vector3};

/// Drive-space motion (Eq. 1): q = (s_v, l_lift, l_tilt) with first and
/// second time derivatives. Lengths are pin to pin, in m; s_v in m along x0.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct DriveMotion {
    pub q: Vector3<f64>,
    pub qd: Vector3<f64>,
    pub qdd: Vector3<f64>,
}

/// Joint-space motion (Section 3.1): q = (s_v, theta2, theta3) with rates.
/// theta2 is the absolute angle of the boom line O2->O3, theta3 the bucket's
/// angle relative to it (paper-notes §2), in rad, positive about +z.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct JointMotion {
    pub q: Vector3<f64>,
    pub qd: Vector3<f64>,
    pub qdd: Vector3<f64>,
}

/// A body's pose: a point X0 (ground coordinates at the reference
/// configuration) of the body is at R(c, s) X0 + t (Eq. 2 with e = z).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pose {
    pub c: f64,
    pub s: f64,
    pub t: Vector2<f64>,
}

impl Pose {
    /// Where the body's reference point `x0` is now.
    pub fn apply(&self, x0: &Vector2<f64>) -> Vector2<f64> {
        Vector2::new(self.c * x0.x - self.s * x0.y, self.s * x0.x + self.c * x0.y) + self.t
    }
}

/// A body's pose, rotation from the reference configuration (rad), angular
/// velocity omega and acceleration alpha (Eqs. 4-5), about +z.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BodyState {
    pub pose: Pose,
    pub angle: f64,
    pub omega: f64,
    pub alpha: f64,
}

/// A point's position, velocity and acceleration in the ground frame O0 (Eqs. 6-7).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PointState {
    pub pos: Vector2<f64>,
    pub vel: Vector2<f64>,
    pub acc: Vector2<f64>,
}

/// The bucket tip's pose (x, y, attitude) with rates, and the Jacobian
/// d(pose)/d(s_v, theta2, theta3) with the bias term: acc = J q'' + bias.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TipState {
    pub pose: Vector3<f64>,
    pub vel: Vector3<f64>,
    pub acc: Vector3<f64>,
    pub jacobian: Matrix3<f64>,
    pub bias: Vector3<f64>,
}

/// The matrices of Eq. 28: Q = 1D q'' + 2D (s'^2, th2'^2, th3'^2)
/// + 3D (s' th2', s' th3', th2' th3') + 4D (m_1 g, ..., m_NB g).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DMatrices<const NB: usize> {
    pub d1: Matrix3<f64>,
    pub d2: Matrix3<f64>,
    pub d3: Matrix3<f64>,
    pub d4: SMatrix<f64, 3, NB>,
}

/// The estimate Phi_d2 (Eq. 42): vehicle driving force and bucket force in
/// O0 (N), and the bucket moment 3M_buck about the bucket pin O3 (N m). The
/// load's line of action passes at distance m_buck3 / |F_buck| from O3.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Estimate {
    pub f_vehicle: f64,
    pub f_buck_x0: f64,
    pub f_buck_y0: f64,
    pub m_buck3: f64,
}

/// Phi_d2 with its Jacobian: rows (F_vehicle, F_buck,x0, F_buck,y0,
/// 3M_buck), columns (s_v, l_lift, l_tilt, their three rates, their three
/// accelerations, F_lift, F_tilt, phi0), for first-order uncertainty propagation.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EstimateJacobian {
    pub estimate: Estimate,
    pub jacobian: SMatrix<f64, 4, 12>,
}

/// A variant's kinetic (Eq. 23) and potential (Eq. 24) energy, J.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Energy {
    pub kinetic: f64,
    pub potential: f64,
}

/// Why a generated function has no value. Never a NaN instead.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum EvalError {
    /// The triangle (its three points, P-J-K) cannot close at these inputs.
    #[error("the linkage cannot assemble: triangle {triangle} does not close")]
    NoAssembly { triangle: &'static str },
    /// An input is NaN or infinite.
    #[error("input {input} is not finite")]
    NonFinite { input: &'static str },
    /// The estimate is singular here.
    #[error("singular: {condition}")]
    Singular { condition: &'static str },
}

/// One model variant of one linkage (Section 5.2), with its parameters.
pub trait Variant: Sync {
    fn linkage(&self) -> &'static str;
    fn name(&self) -> &'static str;
    /// Phi_d1 (Eq. 33): Q = (F1, tau2, tau3) from the drive-space motion on pitch phi0.
    fn phi_d1(&self, m: &DriveMotion, phi0: f64) -> Result<Vector3<f64>, EvalError>;
    /// Q from the joint-space motion (Eq. 28).
    fn phi_d1_joint(&self, j: &JointMotion, phi0: f64) -> Result<Vector3<f64>, EvalError>;
    /// Phi_d2 (Eq. 42) from the motion, the cylinder forces f = (F_lift, F_tilt)
    /// (N, positive extends), the load direction phi_R and the pitch phi0.
    fn phi_d2(&self, m: &DriveMotion, f: &Vector2<f64>, phi_r: f64, phi0: f64) -> Result<Estimate, EvalError>;
    /// Phi_d2 and its Jacobian w.r.t. the 12 measured inputs (see [`EstimateJacobian`]).
    fn phi_d2_jacobian(
        &self,
        m: &DriveMotion,
        f: &Vector2<f64>,
        phi_r: f64,
        phi0: f64,
    ) -> Result<EstimateJacobian, EvalError>;
    /// Phi_d2 over a batch in structure-of-arrays form, lane i being the
    /// scalar call on sample i, bit for bit: the motion, the cylinder forces
    /// (F_lift, F_tilt), phi_R and phi0 per lane, into `out` (values and a status
    /// per lane, see [`EstimateBatch`]). Branch-free inside the lane loop (every
    /// check a per-lane mask), no allocation, runtime CPU dispatch (AVX-512, AVX2
    /// or baseline; [`batch_isa`]).
    ///
    /// # Errors
    /// [`BatchLenError`] when an input or output slice is not as long as `out.status`.
    fn phi_d2_batch(
        &self,
        kin: &DriveBatch<'_>,
        forces: [&[f64]; 2],
        phi_r: &[f64],
        phi0: &[f64],
        out: &mut EstimateBatch<'_>,
    ) -> Result<(), BatchLenError>;
    /// What each nonzero lane status of [`Variant::phi_d2_batch`] means (status k is entry k − 1).
    fn phi_d2_batch_errors(&self) -> &'static [EvalError];
    /// Phi_d1 (Eq. 33) on the linkage's shared kinematics pass `kin` for the
    /// motion `m` (from [`Linkage::with_drive_kinematics`]): the drive chain is
    /// solved once per sample for every variant. A `kin` this variant does not
    /// know (another linkage's, or the default pass) falls back to
    /// [`Variant::phi_d1`] on `m`, which is also the default.
    fn phi_d1_shared(&self, kin: &dyn core::any::Any, m: &DriveMotion, phi0: f64) -> Result<Vector3<f64>, EvalError> {
        let _ = kin;
        self.phi_d1(m, phi0)
    }
    /// Phi_d2 (Eq. 42) on the shared kinematics pass `kin` for the motion `m`
    /// (see [`Variant::phi_d1_shared`]); the same value as [`Variant::phi_d2`]
    /// to rounding.
    fn phi_d2_shared(
        &self,
        kin: &dyn core::any::Any,
        m: &DriveMotion,
        f: &Vector2<f64>,
        phi_r: f64,
        phi0: f64,
    ) -> Result<Estimate, EvalError> {
        let _ = kin;
        self.phi_d2(m, f, phi_r, phi0)
    }
    /// Phi_d2 (Eq. 42) and its Jacobian on the shared kinematics pass `kin`
    /// for the motion `m` (see [`Variant::phi_d1_shared`]): the drive chain's
    /// values come from the pass, the Jacobian's own partials of the
    /// kinematics from `m`, which must be the pass's motion. The same value as
    /// [`Variant::phi_d2_jacobian`] to rounding; the default is that call.
    fn phi_d2_jacobian_shared(
        &self,
        kin: &dyn core::any::Any,
        m: &DriveMotion,
        f: &Vector2<f64>,
        phi_r: f64,
        phi0: f64,
    ) -> Result<EstimateJacobian, EvalError> {
        let _ = kin;
        self.phi_d2_jacobian(m, f, phi_r, phi0)
    }
    /// The variant's energies (Eqs. 23-24).
    fn energy(&self, j: &JointMotion, phi0: f64) -> Result<Energy, EvalError>;
    /// 1D of Eq. 28 at joint position q.
    fn d1(&self, q: &Vector3<f64>, phi0: f64) -> Result<Matrix3<f64>, EvalError>;
}

/// A linkage's shared kinematics (Sections 3.1-3.2) and its variants.
pub trait Linkage: Sync {
    fn name(&self) -> &'static str;
    /// The input hash the generated module came from.
    fn input_hash(&self) -> &'static str;
    /// The hash of the spec file the module was generated from (`linkgen_spec::spec_hash`).
    fn spec_hash(&self) -> &'static str;
    fn body_names(&self) -> &'static [&'static str];
    fn point_names(&self) -> &'static [&'static str];
    /// Every triangle an [`EvalError::NoAssembly`] of this linkage can name, in
    /// a fixed order (an index into it is the C interface's triangle code).
    fn triangles(&self) -> &'static [&'static str];
    fn variants(&self) -> &'static [&'static dyn Variant];
    /// Phi_k2 (Eq. 14): joint motion from drive motion.
    fn phi_k2(&self, m: &DriveMotion) -> Result<JointMotion, EvalError>;
    /// The bucket tip's pose, rates and Jacobian.
    fn tip(&self, j: &JointMotion) -> Result<TipState, EvalError>;
    /// Drive motion (cylinder lengths and rates) from joint motion.
    fn drive_from_joint(&self, j: &JointMotion) -> Result<DriveMotion, EvalError>;
    /// A named point's position at a drive position, None for an unknown name.
    fn point(&self, drive: &Vector3<f64>, name: &str) -> Result<Option<Vector2<f64>>, EvalError>;
    /// A body's pose at a drive position.
    fn pose(&self, drive: &Vector3<f64>, body: &str) -> Result<Option<Pose>, EvalError>;
    /// A body's state from the drive motion.
    fn body_state(&self, m: &DriveMotion, body: &str) -> Result<Option<BodyState>, EvalError>;
    /// A point's state from the joint motion (Eqs. 6-7).
    fn point_state(&self, j: &JointMotion, name: &str) -> Result<Option<PointState>, EvalError>;
    /// One kinematics pass over the drive motion `m` (the generated
    /// `drive_kinematics`, the role of Pinocchio's `Data`), handed to `visit` by
    /// reference for the variants' `phi_d1_shared`/`phi_d2_shared`; or the
    /// error naming the triangle that cannot close. No allocation. The default
    /// hands an empty pass, on which every variant evaluates from `m` alone.
    fn with_drive_kinematics(&self, m: &DriveMotion, visit: &mut dyn FnMut(Result<&dyn core::any::Any, EvalError>)) {
        let _ = m;
        visit(Ok(&()));
    }
    /// The run-time parameters' names (the generated `Params` fields), in order.
    fn param_names(&self) -> &'static [&'static str];
    /// The spec's parameter values, in [`Linkage::param_names`] order.
    #[cfg(feature = "std")]
    fn default_param_values(&self) -> std::vec::Vec<f64>;
    /// A variant with other parameter values (in [`Linkage::param_names`]
    /// order); None for an unknown variant or a wrong count.
    #[cfg(feature = "std")]
    fn variant_with_params(&self, variant: &str, values: &[f64]) -> Option<std::boxed::Box<dyn Variant>>;
    /// The standard inertial parameters pi, the regressor's columns: per body
    /// m, m c_x, m c_y, izz_o in the body frame (the ground frame at the
    /// reference configuration, carried by the body; izz_o about its origin).
    fn standard_names(&self) -> &'static [&'static str];
    /// The base parameters of the cylinder forces, found at build time.
    fn base_names(&self) -> &'static [&'static str];
    /// pi_b = base_map pi, row-major (base x standard).
    fn base_map(&self) -> &'static [f64];
    /// Standard parameters no cylinder force depends on.
    fn unidentifiable(&self) -> &'static [&'static str];
    /// The regressor Y, row-major 3 x standard: (F_vehicle, F_lift, F_tilt) =
    /// Y pi with no external load, at the spec's gravity. Fills as much of
    /// `out` as it holds (3 * standard_names().len() entries).
    fn regressor_into(&self, m: &DriveMotion, phi0: f64, out: &mut [f64]) -> Result<(), EvalError>;
    /// The base regressor, row-major 2 x base: (F_lift, F_tilt) = Y_b pi_b.
    fn base_regressor_into(&self, m: &DriveMotion, phi0: f64, out: &mut [f64]) -> Result<(), EvalError>;
}

/// Drive-space motion of many samples in structure-of-arrays form, for the batch
/// Phi_d2: lane i of every slice is sample i (the fields of [`DriveMotion`]).
#[derive(Debug, Clone, Copy)]
pub struct DriveBatch<'a> {
    pub q: [&'a [f64]; 3],
    pub qd: [&'a [f64]; 3],
    pub qdd: [&'a [f64]; 3],
}

/// The caller's output buffers of the batch Phi_d2, one lane per sample: the
/// fields of [`Estimate`] and a status per lane. Status 0 is a value; status k > 0
/// is the lane's [`EvalError`], entry k − 1 of [`Variant::phi_d2_batch_errors`],
/// and its values are 0 (never a NaN).
#[derive(Debug)]
pub struct EstimateBatch<'a> {
    pub f_vehicle: &'a mut [f64],
    pub f_buck_x0: &'a mut [f64],
    pub f_buck_y0: &'a mut [f64],
    pub m_buck3: &'a mut [f64],
    pub status: &'a mut [u32],
}

impl EstimateBatch<'_> {
    /// Lane `i` as the scalar path's result (None past the batch's end).
    pub fn lane(&self, i: usize, errors: &[EvalError]) -> Option<Result<Estimate, EvalError>> {
        let code = *self.status.get(i)?;
        if code == 0 {
            return Some(Ok(Estimate {
                f_vehicle: self.f_vehicle[i],
                f_buck_x0: self.f_buck_x0[i],
                f_buck_y0: self.f_buck_y0[i],
                m_buck3: self.m_buck3[i],
            }));
        }
        // An unknown code cannot come from generated code; it reads as singular, not as a value.
        let unknown = EvalError::Singular { condition: "unknown batch status" };
        Some(Err(errors.get(code as usize - 1).copied().unwrap_or(unknown)))
    }
}

/// A batch whose slices are not all as long as its status slice.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
#[error("batch slice {field} has {found} lanes, the status slice {expected}")]
pub struct BatchLenError {
    pub field: &'static str,
    pub expected: usize,
    pub found: usize,
}

/// Whether this CPU runs the generated batch functions' AVX-512 clone: AVX-512
/// F, DQ and VL with AVX2 and FMA (a Skylake-SP Xeon or later). The detection
/// is std's, cached after the first call.
#[cfg(all(feature = "std", target_arch = "x86_64"))]
#[inline]
pub fn batch_has_avx512() -> bool {
    std::is_x86_feature_detected!("avx512f")
        && std::is_x86_feature_detected!("avx512dq")
        && std::is_x86_feature_detected!("avx512vl")
        && std::is_x86_feature_detected!("avx2")
        && std::is_x86_feature_detected!("avx")
        && std::is_x86_feature_detected!("fma")
}

/// The instruction set the batch Phi_d2's runtime dispatch picks on this CPU:
/// `avx512`, `avx2` or `baseline` (the same targets as the generated batch functions).
pub fn batch_isa() -> &'static str {
    #[cfg(all(feature = "std", target_arch = "x86_64"))]
    if batch_has_avx512() {
        return "avx512";
    }
    #[multiversion::multiversion(targets("x86_64+avx2+avx+fma"))]
    fn isa() -> &'static str {
        multiversion::target::match_target! {
            "x86_64+avx2" => "avx2",
            _ => "baseline",
        }
    }
    isa()
}
