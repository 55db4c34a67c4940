//! linkgen-capi: the C ABI of linkgen (header `include/linkgen.h`, made by cbindgen).
//!
//! Owns the boundary: integer status codes (the CLI's statuses, with a detail
//! code that names the triangle, cylinder or bad input), null-pointer checks,
//! and no panic crossing into C (every entry point runs under `catch_unwind`).
//! Two ways to reach a linkage and variant, with the same bodies behind them:
//! - by id (from their spec names, [`linkgen_linkage_id`], [`linkgen_variant_id`]):
//!   [`linkgen_phi_k2`], [`linkgen_phi_d2`], [`linkgen_streaming_new`];
//! - by symbol, one per linkage and variant (`linkgen_reverse_six_bar_phi_k2`,
//!   `linkgen_reverse_six_bar_model_f_phi_d2`, `…_model_f_streaming_new`,
//!   `…_model_f_streaming_push`), written by `build.rs` from the specs in `model/`
//!   into OUT_DIR and bound to the generated items by name, so a linkage or
//!   variant missing from the registry fails to compile. Nothing here names one.
//!
//! - phi_k2 and phi_d2 call the generated functions of `linkgen-core` (no
//!   allocation, no std needed by them).
//! - The streaming estimator ([`linkgen_streaming_push`]) is std-based: its
//!   handle is allocated once by [`linkgen_streaming_new`] and freed by
//!   [`linkgen_streaming_free`]; a push allocates nothing.

use std::ffi::{c_char, CStr};
use std::panic::{catch_unwind, AssertUnwindSafe};

use linkgen::estimate::{Sample, Status, StreamingConfig, StreamingEstimator, Strokes};
use linkgen_core::generated::LINKAGES;
use linkgen_core::runtime::{DriveMotion, Estimate, EvalError, JointMotion, Linkage, Variant};
use nalgebra::{Vector2, Vector3};

include!(concat!(env!("OUT_DIR"), "/strokes.rs"));
include!(concat!(env!("OUT_DIR"), "/per_linkage.rs"));

/// The evaluation succeeded.
pub const LINKGEN_OK: i32 = 0;
/// Values written, but the sample is past the conditioning threshold (streaming only).
pub const LINKGEN_ILL_CONDITIONED: i32 = 1;
/// A cylinder length outside its stroke; detail: the drive cylinder, 1 or 2 (streaming only).
pub const LINKGEN_OUT_OF_STROKE: i32 = 2;
/// The linkage cannot assemble; detail: the triangle, 1-based in the linkage's triangle list.
pub const LINKGEN_NO_ASSEMBLY: i32 = 3;
/// The estimate is singular here.
pub const LINKGEN_SINGULAR: i32 = 4;
/// An input is unusable; detail: one of `LINKGEN_BAD_INPUT_*`.
pub const LINKGEN_BAD_INPUT: i32 = 5;
/// The streaming estimator's window is not full yet: no output.
pub const LINKGEN_WARMUP: i32 = 6;
/// A required pointer argument is NULL.
pub const LINKGEN_NULL_POINTER: i32 = -1;
/// No linkage or variant with that name or id.
pub const LINKGEN_UNKNOWN: i32 = -2;
/// An argument is out of its range (e.g. a delay not below the window).
pub const LINKGEN_INVALID_ARGUMENT: i32 = -3;
/// An internal error was caught before it could cross into C (a bug: please report).
pub const LINKGEN_INTERNAL: i32 = -4;

/// Bad-input detail: a value is NaN or infinite.
pub const LINKGEN_BAD_INPUT_NON_FINITE: u32 = 1;
/// Bad-input detail: the sample's time is not after the previous one.
pub const LINKGEN_BAD_INPUT_T: u32 = 2;
/// Bad-input detail: no polynomial fit is possible on the window's times.
pub const LINKGEN_BAD_INPUT_TOO_FEW_ROWS: u32 = 3;

/// The CLI's names of the bad-input details, in code order (code = index + 1).
const BAD_INPUTS: [&str; 3] = ["non_finite", "t", "too_few_rows"];

/// The streaming estimator's ring: the widest data-chosen window (51 samples).
pub const LINKGEN_STREAMING_WINDOW: u32 = 51;
const WINDOW: usize = LINKGEN_STREAMING_WINDOW as usize;

/// A motion with rates and accelerations: q, q̇, q̈ (three coordinates each).
#[repr(C)]
#[derive(Debug, Clone, Copy, Default)]
pub struct LinkgenMotion {
    pub q: [f64; 3],
    pub qd: [f64; 3],
    pub qdd: [f64; 3],
}

/// Drive-space motion (Eq. 1): q = (s_v, l_lift, l_tilt) in m, with rates and accelerations.
pub type LinkgenDriveMotion = LinkgenMotion;

/// Joint-space motion: q = (s_v, theta2, theta3) in m and rad, with rates and accelerations.
pub type LinkgenJointMotion = LinkgenMotion;

/// Phi_d2 (Eq. 42): vehicle driving force, bucket force in O0 (N), bucket moment about O3 (N m).
#[repr(C)]
#[derive(Debug, Clone, Copy, Default)]
pub struct LinkgenEstimate {
    pub f_vehicle: f64,
    pub f_buck_x0: f64,
    pub f_buck_y0: f64,
    pub m_buck3: f64,
}

/// One output of the streaming estimator, for the sample `delay` steps back.
/// `estimate` and `cond` hold values only when `has_estimate` is 1 (else zeros,
/// never NaN); `sd` only when `has_sd` is 1.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default)]
pub struct LinkgenOutput {
    pub t: f64,
    pub has_estimate: i32,
    pub estimate: LinkgenEstimate,
    pub cond: f64,
    pub has_sd: i32,
    pub sd: [f64; 4],
    /// The filtered drive motion the loads come from.
    pub motion: LinkgenDriveMotion,
}

/// A streaming estimator of one variant (opaque; see [`linkgen_streaming_new`]).
pub struct LinkgenStreaming {
    linkage: &'static dyn Linkage,
    variant: &'static dyn Variant,
    estimator: StreamingEstimator<'static, WINDOW>,
}

/// Runs `f`, turning a panic into [`LINKGEN_INTERNAL`]: no unwind crosses into C.
fn guarded(f: impl FnOnce() -> i32) -> i32 {
    catch_unwind(AssertUnwindSafe(f)).unwrap_or(LINKGEN_INTERNAL)
}

fn linkage_of(id: u32) -> Option<&'static dyn Linkage> {
    LINKAGES.get(id as usize).copied()
}

/// A variant id is `linkage id * 256 + variant index`.
fn variant_of(id: u32) -> Option<(&'static dyn Linkage, &'static dyn Variant)> {
    let l = linkage_of(id >> 8)?;
    Some((l, *l.variants().get((id & 0xff) as usize)?))
}

fn index_code(list: &[&str], name: &str) -> u32 {
    list.iter().position(|n| *n == name).map_or(0, |i| i as u32 + 1)
}

/// The status code and detail of an evaluation error of `linkage`.
fn eval_status(linkage: &dyn Linkage, e: &EvalError) -> (i32, u32) {
    match e {
        EvalError::NoAssembly { triangle } => (LINKGEN_NO_ASSEMBLY, index_code(linkage.triangles(), triangle)),
        EvalError::Singular { .. } => (LINKGEN_SINGULAR, 0),
        // As the CLI: a non-finite input is `bad_input:non_finite`.
        EvalError::NonFinite { .. } => (LINKGEN_BAD_INPUT, LINKGEN_BAD_INPUT_NON_FINITE),
    }
}

/// The status code and detail of a streaming status.
fn stream_status(strokes: &[&str; 2], linkage: &dyn Linkage, s: &Status) -> (i32, u32) {
    match s {
        Status::Ok => (LINKGEN_OK, 0),
        Status::IllConditioned => (LINKGEN_ILL_CONDITIONED, 0),
        Status::OutOfStroke(c) => (LINKGEN_OUT_OF_STROKE, index_code(strokes, c)),
        Status::NoAssembly(t) => (LINKGEN_NO_ASSEMBLY, index_code(linkage.triangles(), t)),
        Status::Singular => (LINKGEN_SINGULAR, 0),
        Status::BadInput(w) => (LINKGEN_BAD_INPUT, index_code(&BAD_INPUTS, w)),
    }
}

fn set_detail(detail: *mut u32, d: u32) {
    if !detail.is_null() {
        // SAFETY: the caller passes NULL or a valid, writable uint32_t.
        unsafe { *detail = d };
    }
}

fn drive(m: &LinkgenDriveMotion) -> DriveMotion {
    DriveMotion {
        q: Vector3::from(m.q),
        qd: Vector3::from(m.qd),
        qdd: Vector3::from(m.qdd),
    }
}

fn c_name<'a>(p: *const c_char) -> Option<&'a str> {
    if p.is_null() {
        return None;
    }
    // SAFETY: the caller passes a NUL-terminated string.
    unsafe { CStr::from_ptr(p) }.to_str().ok()
}

/// The id of the linkage generated from `model/<linkage>.toml`, into `*id`.
///
/// # Safety
/// `linkage` is NULL or a NUL-terminated string; `id` is NULL or writable.
#[no_mangle]
pub unsafe extern "C" fn linkgen_linkage_id(linkage: *const c_char, id: *mut u32) -> i32 {
    guarded(|| {
        if id.is_null() {
            return LINKGEN_NULL_POINTER;
        }
        let Some(name) = c_name(linkage) else {
            return LINKGEN_NULL_POINTER;
        };
        match LINKAGES.iter().position(|l| l.name() == name) {
            Some(i) => {
                *id = i as u32;
                LINKGEN_OK
            }
            None => LINKGEN_UNKNOWN,
        }
    })
}

/// The id of variant `variant` (its spec name, e.g. "model_f") of linkage `linkage`, into `*id`.
///
/// # Safety
/// `variant` is NULL or a NUL-terminated string; `id` is NULL or writable.
#[no_mangle]
pub unsafe extern "C" fn linkgen_variant_id(linkage: u32, variant: *const c_char, id: *mut u32) -> i32 {
    guarded(|| {
        if id.is_null() {
            return LINKGEN_NULL_POINTER;
        }
        let Some(name) = c_name(variant) else {
            return LINKGEN_NULL_POINTER;
        };
        let Some(l) = linkage_of(linkage) else {
            return LINKGEN_UNKNOWN;
        };
        match l.variants().iter().position(|v| v.name() == name) {
            Some(i) if i < 256 => {
                *id = (linkage << 8) | i as u32;
                LINKGEN_OK
            }
            _ => LINKGEN_UNKNOWN,
        }
    })
}

/// Phi_k2 (Eq. 14): the joint motion of linkage `linkage` from the drive motion.
/// On an error, `*out` is untouched and `*detail` (if not NULL) names the cause.
///
/// # Safety
/// `motion` and `out` are NULL or valid; `detail` is NULL or writable.
#[no_mangle]
pub unsafe extern "C" fn linkgen_phi_k2(
    linkage: u32,
    motion: *const LinkgenDriveMotion,
    out: *mut LinkgenJointMotion,
    detail: *mut u32,
) -> i32 {
    match linkage_of(linkage) {
        Some(l) => phi_k2_of(l, motion, out, detail),
        None => unknown(detail),
    }
}

/// Phi_d2 (Eq. 42) of variant `variant`: the loads from the drive motion, the
/// cylinder forces (N, positive extends), the load direction phi_r and the pitch
/// phi0 (rad). On an error, `*out` is untouched and `*detail` names the cause.
///
/// # Safety
/// `motion` and `out` are NULL or valid; `detail` is NULL or writable.
#[no_mangle]
pub unsafe extern "C" fn linkgen_phi_d2(
    variant: u32,
    motion: *const LinkgenDriveMotion,
    f_lift: f64,
    f_tilt: f64,
    phi_r: f64,
    phi0: f64,
    out: *mut LinkgenEstimate,
    detail: *mut u32,
) -> i32 {
    match variant_of(variant) {
        Some((l, v)) => phi_d2_of(l, v, motion, [f_lift, f_tilt, phi_r, phi0], out, detail),
        None => unknown(detail),
    }
}

/// A streaming estimator of variant `variant` (the data-chosen window of at most
/// [`LINKGEN_STREAMING_WINDOW`] samples, running noise estimate, no σ), whose
/// outputs refer to the sample `delay` steps back (0..LINKGEN_STREAMING_WINDOW;
/// 25 is the offline command's central fit). The one allocation of its life
/// happens here. NULL for an unknown variant, a linkage without two drive
/// cylinders, or a delay out of range. Free it with [`linkgen_streaming_free`].
#[no_mangle]
pub extern "C" fn linkgen_streaming_new(variant: u32, delay: u32) -> *mut LinkgenStreaming {
    match variant_of(variant) {
        Some((l, v)) => streaming_new_of(l, v, delay),
        None => std::ptr::null_mut(),
    }
}

/// Takes one sample. Returns [`LINKGEN_WARMUP`] until the window is full (then
/// `*out` is untouched), else the output's status, with `*out` filled and
/// `*detail` naming the cause of a failure. Allocates nothing.
///
/// # Safety
/// `handle` is NULL or from [`linkgen_streaming_new`] and not freed; `sample`
/// and `out` are NULL or valid; `detail` is NULL or writable.
#[no_mangle]
pub unsafe extern "C" fn linkgen_streaming_push(
    handle: *mut LinkgenStreaming,
    sample: *const Sample,
    out: *mut LinkgenOutput,
    detail: *mut u32,
) -> i32 {
    streaming_push_of(None, handle, sample, out, detail)
}

/// [`LINKGEN_UNKNOWN`], with the detail reset.
fn unknown(detail: *mut u32) -> i32 {
    set_detail(detail, 0);
    LINKGEN_UNKNOWN
}

/// Writes `r`'s value into `*out` ([`LINKGEN_OK`]), or returns the status of its
/// error with the detail (then `*out` is untouched).
fn finish<T, O>(linkage: &dyn Linkage, r: Result<T, EvalError>, out: &mut O, detail: *mut u32) -> i32
where
    O: From<T>,
{
    match r {
        Ok(v) => {
            *out = O::from(v);
            LINKGEN_OK
        }
        Err(e) => {
            let (s, d) = eval_status(linkage, &e);
            set_detail(detail, d);
            s
        }
    }
}

impl From<JointMotion> for LinkgenMotion {
    fn from(j: JointMotion) -> Self {
        LinkgenMotion {
            q: j.q.into(),
            qd: j.qd.into(),
            qdd: j.qdd.into(),
        }
    }
}

impl From<DriveMotion> for LinkgenMotion {
    fn from(m: DriveMotion) -> Self {
        LinkgenMotion {
            q: m.q.into(),
            qd: m.qd.into(),
            qdd: m.qdd.into(),
        }
    }
}

impl From<Estimate> for LinkgenEstimate {
    fn from(e: Estimate) -> Self {
        LinkgenEstimate {
            f_vehicle: e.f_vehicle,
            f_buck_x0: e.f_buck_x0,
            f_buck_y0: e.f_buck_y0,
            m_buck3: e.m_buck3,
        }
    }
}

/// The body of every phi_k2 and phi_d2 entry point: NULL checks, then `eval` of
/// the drive motion into `*out`, under [`guarded`].
///
/// # Safety
/// `motion` and `out` are NULL or valid; `detail` is NULL or writable.
unsafe fn evaluate_into<T, O: From<T>>(
    l: &dyn Linkage,
    motion: *const LinkgenDriveMotion,
    out: *mut O,
    detail: *mut u32,
    eval: impl FnOnce(&DriveMotion) -> Result<T, EvalError>,
) -> i32 {
    guarded(|| {
        set_detail(detail, 0);
        let (Some(m), Some(out)) = (motion.as_ref(), out.as_mut()) else {
            return LINKGEN_NULL_POINTER;
        };
        finish(l, eval(&drive(m)), out, detail)
    })
}

/// Phi_k2 of `l` (every phi_k2 entry point).
///
/// # Safety
/// As [`linkgen_phi_k2`].
unsafe fn phi_k2_of(
    l: &dyn Linkage,
    motion: *const LinkgenDriveMotion,
    out: *mut LinkgenJointMotion,
    detail: *mut u32,
) -> i32 {
    evaluate_into(l, motion, out, detail, |m| l.phi_k2(m))
}

/// Phi_d2 of variant `v` of `l` (every phi_d2 entry point); `x` is (f_lift,
/// f_tilt, phi_r, phi0).
///
/// # Safety
/// As [`linkgen_phi_d2`].
unsafe fn phi_d2_of(
    l: &dyn Linkage,
    v: &dyn Variant,
    motion: *const LinkgenDriveMotion,
    x: [f64; 4],
    out: *mut LinkgenEstimate,
    detail: *mut u32,
) -> i32 {
    evaluate_into(l, motion, out, detail, |m| v.phi_d2(m, &Vector2::new(x[0], x[1]), x[2], x[3]))
}

/// The body of every streaming constructor: NULL without two drive cylinders or
/// for a delay out of range.
fn streaming_new_of(l: &'static dyn Linkage, v: &'static dyn Variant, delay: u32) -> *mut LinkgenStreaming {
    catch_unwind(AssertUnwindSafe(|| {
        let (_, names, range) = STROKES.iter().find(|(n, ..)| *n == l.name())?;
        let strokes = Strokes {
            names: *names,
            range: *range,
        };
        let cfg = StreamingConfig {
            order: 3,
            delay: delay as usize,
            noise: None,
        };
        let estimator = StreamingEstimator::new_auto(v, strokes, cfg).ok()?;
        Some(Box::into_raw(Box::new(LinkgenStreaming {
            linkage: l,
            variant: v,
            estimator,
        })))
    }))
    .ok()
    .flatten()
    .unwrap_or(std::ptr::null_mut())
}

/// The body of every streaming push. `only`: the (linkage, variant) names a
/// per-variant push accepts; a handle of another variant is
/// [`LINKGEN_INVALID_ARGUMENT`].
///
/// # Safety
/// As [`linkgen_streaming_push`].
unsafe fn streaming_push_of(
    only: Option<(&str, &str)>,
    handle: *mut LinkgenStreaming,
    sample: *const Sample,
    out: *mut LinkgenOutput,
    detail: *mut u32,
) -> i32 {
    guarded(|| {
        set_detail(detail, 0);
        let (Some(h), Some(s), Some(out)) = (handle.as_mut(), sample.as_ref(), out.as_mut()) else {
            return LINKGEN_NULL_POINTER;
        };
        if only.is_some_and(|w| w != (h.linkage.name(), h.variant.name())) {
            return LINKGEN_INVALID_ARGUMENT;
        }
        let Some(o) = h.estimator.push(s) else {
            return LINKGEN_WARMUP;
        };
        let names = STROKES
            .iter()
            .find(|(n, ..)| *n == h.linkage.name())
            .map_or(["", ""], |(_, names, _)| *names);
        let (status, d) = stream_status(&names, h.linkage, &o.status);
        set_detail(detail, d);
        let e = o.estimate;
        *out = LinkgenOutput {
            t: o.t,
            has_estimate: e.is_some() as i32,
            estimate: e.map_or(LinkgenEstimate::default(), LinkgenEstimate::from),
            cond: if e.is_some() && o.cond.is_finite() { o.cond } else { 0.0 },
            has_sd: o.sd.is_some() as i32,
            sd: o.sd.unwrap_or([0.0; 4]),
            motion: LinkgenDriveMotion::from(o.motion),
        };
        status
    })
}

/// Frees a streaming estimator; NULL is ignored.
///
/// # Safety
/// `handle` is NULL or from [`linkgen_streaming_new`], freed at most once.
#[no_mangle]
pub unsafe extern "C" fn linkgen_streaming_free(handle: *mut LinkgenStreaming) {
    if !handle.is_null() {
        // Dropping frees only plain data: nothing in it can panic.
        drop(Box::from_raw(handle));
    }
}

/// The CLI's status string of a status and detail of linkage `linkage`
/// (`ok`, `no_assembly:O4-O5-O6`, `out_of_stroke:lift`, `bad_input:t`, …),
/// written NUL-terminated into `buf` (at most `cap` bytes, cut short if needed).
/// Returns the string's full length without the NUL, as snprintf does; 0 for an
/// unknown status, linkage or detail.
///
/// # Safety
/// `buf` is NULL (with any `cap`: nothing is written) or holds `cap` bytes.
#[no_mangle]
pub unsafe extern "C" fn linkgen_status_text(linkage: u32, status: i32, detail: u32, buf: *mut c_char, cap: usize) -> usize {
    catch_unwind(|| {
        let text = status_text(linkage, status, detail)?;
        if !buf.is_null() && cap > 0 {
            let n = text.len().min(cap - 1);
            std::ptr::copy_nonoverlapping(text.as_ptr(), buf.cast::<u8>(), n);
            *buf.add(n) = 0;
        }
        Some(text.len())
    })
    .ok()
    .flatten()
    .unwrap_or(0)
}

fn status_text(linkage: u32, status: i32, detail: u32) -> Option<String> {
    let l = linkage_of(linkage)?;
    let pick = |list: &[&str]| list.get((detail as usize).checked_sub(1)?).map(|s| s.to_string());
    Some(match status {
        LINKGEN_OK => "ok".into(),
        LINKGEN_ILL_CONDITIONED => "ill_conditioned".into(),
        LINKGEN_SINGULAR => "singular".into(),
        LINKGEN_NO_ASSEMBLY => format!("no_assembly:{}", pick(l.triangles())?),
        LINKGEN_BAD_INPUT => format!("bad_input:{}", pick(&BAD_INPUTS)?),
        LINKGEN_OUT_OF_STROKE => {
            let (_, names, _) = STROKES.iter().find(|(n, ..)| *n == l.name())?;
            format!("out_of_stroke:{}", pick(names)?)
        }
        _ => return None,
    })
}
