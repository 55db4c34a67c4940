//! Checks of the planned path, attitude and load laws against finite differences and
//! their closed-form properties.

use std::f64::consts::PI;

use super::*;

#[test]
fn angles_parse() {
    use std::f64::consts::PI;
    assert_eq!(parse_angle("0.6").unwrap(), 0.6);
    assert!((parse_angle("4pi/3").unwrap() - 4.0 * PI / 3.0).abs() < 1e-15);
    assert!((parse_angle("3*pi/2").unwrap() - 1.5 * PI).abs() < 1e-15);
    assert!((parse_angle("-pi/2").unwrap() + 0.5 * PI).abs() < 1e-15);
    assert!((parse_angle("pi").unwrap() - PI).abs() < 1e-15);
    assert!((parse_angle("240deg").unwrap() - 4.0 * PI / 3.0).abs() < 1e-12);
    assert!(parse_angle("four").is_err());
    assert!(parse_angle("pi/x").is_err());
    assert!(parse_angle("inf").is_err());
}

fn params() -> TrajectoryParams {
    TrajectoryParams {
        start: [3.2, -0.4],
        ..TrajectoryParams::default()
    }
}

fn close(a: f64, b: f64, tol: f64) -> bool {
    (a - b).abs() <= tol
}

/// Times spread over the cycle, including both ends and the cusp at t_max/2.
fn probe_times(t_max: f64) -> Vec<f64> {
    let mut ts = sample_times(t_max, 41);
    ts.extend([0.123, 4.999, 5.0, 7.77]);
    ts
}

/// Position, rate and acceleration of the tip and its attitude, as three components each.
fn pose(a: &TipTarget) -> [f64; 3] {
    [a.pos[0], a.pos[1], a.attitude]
}
fn rate(a: &TipTarget) -> [f64; 3] {
    [a.vel[0], a.vel[1], a.attitude_rate]
}
fn accel(a: &TipTarget) -> [f64; 3] {
    [a.acc[0], a.acc[1], a.attitude_acc]
}

/// At every probe time, `exact(a)` against `fd(minus, a, plus)` of the targets at
/// t − h, t, t + h, componentwise within `tol`.
fn matches_differences(
    h: f64,
    tol: f64,
    exact: fn(&TipTarget) -> [f64; 3],
    fd: impl Fn(&TipTarget, &TipTarget, &TipTarget) -> [f64; 3],
) {
    let p = params();
    for t in probe_times(p.t_max) {
        let (minus, a, plus) = (tip_target(&p, t - h), tip_target(&p, t), tip_target(&p, t + h));
        let (got, want) = (exact(&a), fd(&minus, &a, &plus));
        for k in 0..3 {
            assert!(
                close(got[k], want[k], tol),
                "t={t} component {k}: {} vs {}",
                got[k],
                want[k]
            );
        }
    }
}

/// The central difference of `f` over [t − h, t + h].
fn central(f: fn(&TipTarget) -> [f64; 3], h: f64) -> impl Fn(&TipTarget, &TipTarget, &TipTarget) -> [f64; 3] {
    move |m, _, p| {
        let (fm, fp) = (f(m), f(p));
        [0, 1, 2].map(|k| (fp[k] - fm[k]) / (2.0 * h))
    }
}

/// Velocity and attitude rate against central differences of position/attitude.
///
/// Central difference error is h²/6·|f'''| (truncation) + ε|f|/h (rounding). Here
/// |d³p/dθ³| ≤ 5ζ (e.g. x''' = ζ(4 cos 2θ + sin θ)) and |θ̇| = 2π/10, so
/// |d³p/dt³| ≤ 5·0.25 ≈ 1.3 and with h = 1e-4 s truncation ≤ 2.1e-9; rounding is
/// ≈ 2.2e-16·5/1e-4 ≈ 1e-11 (|p| ≤ 5 m). The attitude is quadratic, so exact but for
/// rounding. A 1e-7 bound is safe and far below a wrong-sign or wrong-factor error
/// (≥ 1e-2).
#[test]
fn velocity_matches_central_difference() {
    matches_differences(1e-4, 1e-7, rate, central(pose, 1e-4));
}

/// Accelerations against the second central difference of position.
///
/// Error h²/12·|f''''| + 4ε|f|/h². |d⁴p/dθ⁴| ≤ 9ζ, so |d⁴p/dt⁴| ≤ 9·θ̇⁴ ≈ 1.4 and
/// h = 1e-3 s gives truncation ≈ 1.2e-7; rounding ≈ 4·2.2e-16·5/1e-6 ≈ 4.4e-9:
/// bound 1e-6.
#[test]
fn acceleration_matches_second_difference() {
    let h = 1e-3;
    matches_differences(h, 1e-6, accel, |m, a, p| {
        let (fm, fa, fp) = (pose(m), pose(a), pose(p));
        [0, 1, 2].map(|k| (fp[k] - 2.0 * fa[k] + fm[k]) / (h * h))
    });
}

/// Acceleration against the central difference of the analytic velocity (h = 1e-4,
/// same error budget as the velocity test).
#[test]
fn acceleration_matches_difference_of_velocity() {
    matches_differences(1e-4, 1e-7, accel, central(rate, 1e-4));
}

#[test]
fn starts_at_start_point() {
    let p = params();
    let a = tip_target(&p, 0.0);
    assert!(close(a.pos[0], p.start[0], 1e-12) && close(a.pos[1], p.start[1], 1e-12));
    assert_eq!(a.attitude, p.attitude_start);
}

#[test]
fn returns_to_start_at_t_max() {
    let p = params();
    let a = tip_target(&p, p.t_max);
    assert!(close(a.pos[0], p.start[0], 1e-12) && close(a.pos[1], p.start[1], 1e-12));
    assert!(close(a.attitude, p.attitude_start, 1e-15));
}

/// The start is the lowest point of the curve, and the cusp (x0, y0 + 2ζ) is reached
/// at t_max/2.
#[test]
fn start_is_lowest_point_and_cusp_at_half_cycle() {
    let p = params();
    for t in sample_times(p.t_max, 1001) {
        assert!(tip_target(&p, t).pos[1] >= p.start[1] - 1e-12, "t={t}");
    }
    let mid = tip_target(&p, p.t_max / 2.0);
    assert!(close(mid.pos[0], p.start[0], 1e-12));
    assert!(close(mid.pos[1], p.start[1] + 2.0 * p.zeta, 1e-12));
}

/// Clockwise: the shoelace signed area of the closed sampled path is negative, and
/// its magnitude is the cardioid's area 3πζ²/2.
#[test]
fn runs_clockwise_once() {
    let p = params();
    let pts: Vec<[f64; 2]> = sample_times(p.t_max, 4001)
        .into_iter()
        .map(|t| tip_target(&p, t).pos)
        .collect();
    let area: f64 = pts
        .windows(2)
        .map(|w| w[0][0] * w[1][1] - w[1][0] * w[0][1])
        .sum::<f64>()
        / 2.0;
    let expected = -1.5 * PI * p.zeta * p.zeta;
    assert!(close(area, expected, 1e-5), "area {area} vs {expected}");
}

#[test]
fn attitude_peaks_at_half_cycle() {
    let p = params();
    let mid = tip_target(&p, p.t_max / 2.0);
    assert_eq!(mid.attitude, p.attitude_peak);
    assert_eq!(mid.attitude_rate, 0.0);
    for t in sample_times(p.t_max, 101) {
        assert!(attitude(&p, t) <= p.attitude_peak + 1e-15);
    }
}

#[test]
fn sample_times_cover_both_ends() {
    assert!(sample_times(10.0, 0).is_empty());
    assert_eq!(sample_times(10.0, 1), vec![0.0]);
    let ts = sample_times(10.0, 1001);
    assert_eq!(ts.len(), 1001);
    assert_eq!(ts[0], 0.0);
    assert_eq!(ts[1000], 10.0);
    assert!(close(ts[500], 5.0, 1e-12));
    assert!(ts.windows(2).all(|w| w[1] > w[0]));
}

#[test]
fn validate_rejects_bad_params() {
    assert!(TrajectoryParams::default().validate().is_ok());
    let bad = TrajectoryParams {
        t_max: 0.0,
        ..TrajectoryParams::default()
    };
    assert!(matches!(
        bad.validate(),
        Err(TrajectoryError::NotPositive { name: "t_max", .. })
    ));
    let bad = TrajectoryParams {
        start: [f64::NAN, 0.0],
        ..TrajectoryParams::default()
    };
    assert!(bad.validate().is_err());
    assert!(LoadParams::default().validate().is_ok());
}

#[test]
fn load_straight_down_has_no_x_component() {
    let p = LoadParams {
        phi_r: 1.5 * PI,
        ..LoadParams::default()
    };
    for t in sample_times(10.0, 201) {
        let f = load_force(&p, t, 10.0);
        assert!(f[0].abs() <= 1e-9 * p.xi, "t={t}: {}", f[0]);
    }
    let f = load_force(&p, 0.5, 10.0);
    assert!(close(f[1], -p.xi, 1e-9 * p.xi));
}

/// The default 4π/3 direction: x/y = cot(4π/3) = 1/√3 = tan 30° (paper-notes §9).
#[test]
fn default_load_direction_ratio_is_tan_30() {
    let p = LoadParams::default();
    let f = load_force(&p, 0.5, 10.0);
    assert!(f[0] < 0.0 && f[1] < 0.0);
    assert!(close(f[0] / f[1], (PI / 6.0).tan(), 1e-12));
}

#[test]
fn load_profiles() {
    let mut p = LoadParams {
        phi_r: 0.0,
        ..LoadParams::default()
    };
    assert!(close(load_magnitude(&p, 0.5, 10.0), 50e3, 1e-9));
    assert!(close(load_magnitude(&p, 1.5, 10.0), -50e3, 1e-9));
    p.profile = LoadProfile::SinPiTOverTmax;
    assert!(close(load_magnitude(&p, 5.0, 10.0), 50e3, 1e-9));
    assert!(load_magnitude(&p, 7.0, 10.0) > 0.0);
    assert!(close(load_magnitude(&p, 10.0, 10.0), 0.0, 1e-9));
    p.profile = LoadProfile::Constant;
    assert_eq!(load_force(&p, 3.3, 10.0), [50e3, 0.0]);
}

#[test]
fn load_profile_parses_names_and_lists_them_on_error() {
    for name in LoadProfile::NAMES {
        let prof: LoadProfile = name.parse().unwrap();
        assert_eq!(prof.name(), name);
        assert_eq!(prof.to_string(), name);
    }
    let err = "sin".parse::<LoadProfile>().unwrap_err().to_string();
    assert!(err.contains("`sin`"), "{err}");
    for name in LoadProfile::NAMES {
        assert!(err.contains(name), "{err}");
    }
}

#[test]
fn load_profile_serde_names_match_from_str() {
    for name in LoadProfile::NAMES {
        let prof: LoadProfile = serde_json::from_str(&format!("\"{name}\"")).unwrap();
        assert_eq!(prof.name(), name);
    }
}
