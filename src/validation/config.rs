//! The run's parameters: defaults from the spec's `[trajectory]` and `[load]`, their
//! checks, and the load directions.

use crate::trajectory::{LoadParams, LoadProfile, TrajectoryParams};

use super::{ValidationError, DEFAULT_SAMPLES};
use crate::paper::PRINTED_PHI_R;

/// The run's parameters. Build with [`ValidationConfig::from_spec`], then override.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct ValidationConfig {
    /// Variant names to evaluate; empty = all, in the spec's order.
    pub variants: Vec<String>,
    /// ζ of Eq. 43 (m).
    pub zeta: f64,
    /// t_max (s).
    pub t_max: f64,
    /// θ_tip1, the attitude at t_max/2 (rad).
    pub attitude_peak: f64,
    /// ξ, the load's characteristic coefficient (N).
    pub xi: f64,
    /// The load magnitude's time law (paper-notes §10).
    pub profile: LoadProfile,
    /// Load directions φ_R (rad), one dynamic run each; the first is the main run.
    pub phi_r: Vec<f64>,
    /// Ground pitch φ0 (rad), > 0: travel in +x is uphill.
    pub phi0: f64,
    /// Samples over [0, t_max], both ends included.
    pub samples: usize,
    /// Where each default came from, for the report.
    pub sources: Sources,
}

/// Where the trajectory and load defaults were taken from.
#[derive(Debug, Clone, PartialEq, Eq, serde::Serialize)]
pub struct Sources {
    pub trajectory: String,
    pub load: String,
    /// The masses, centres of mass and inertias: the spec's, or a params file over them.
    pub params: String,
}

impl ValidationConfig {
    /// Defaults from the spec's `[trajectory]` and `[load]` tables, else the paper's values
    /// (ζ = 1 m, t_max = 10 s, θ_tip1 = 0.6 rad; ξ = 50 kN, ξ sin(πt), φ_R = 4π/3);
    /// load directions [φ_R, 3π/2]; φ0 = 0; 1001 samples; all variants.
    pub fn from_spec(spec: &linkgen_spec::Spec) -> Result<Self, ValidationError> {
        let tp = TrajectoryParams::default();
        let lp = LoadParams::default();
        let (zeta, t_max, attitude_peak, trajectory) = match &spec.trajectory {
            Some(t) => (t.zeta, t.t_max, t.attitude_peak, "spec [trajectory]".to_string()),
            None => (
                tp.zeta,
                tp.t_max,
                tp.attitude_peak,
                "paper defaults (spec has no [trajectory])".to_string(),
            ),
        };
        let (xi, profile, phi_r, load) = match &spec.load {
            Some(l) => (
                l.xi,
                l.profile.parse::<LoadProfile>()?,
                l.phi_r,
                "spec [load]".to_string(),
            ),
            None => (
                lp.xi,
                lp.profile,
                lp.phi_r,
                "paper defaults with φ_R = 4π/3 (spec has no [load])".to_string(),
            ),
        };
        Ok(ValidationConfig {
            variants: Vec::new(),
            zeta,
            t_max,
            attitude_peak,
            xi,
            profile,
            phi_r: directions(phi_r),
            phi0: 0.0,
            samples: DEFAULT_SAMPLES,
            sources: Sources {
                trajectory,
                load,
                params: "spec".to_string(),
            },
        })
    }

    /// Checks finiteness, positivity and sample count.
    pub fn validate(&self) -> Result<(), ValidationError> {
        let bad = |m: String| Err(ValidationError::Parameter(m));
        if self.samples < 2 {
            return bad(format!("samples must be at least 2, got {}", self.samples));
        }
        if self.phi_r.is_empty() {
            return bad("at least one load direction phi_r is needed".into());
        }
        if let Some(p) = self.phi_r.iter().find(|p| !p.is_finite()) {
            return bad(format!("phi_r must be finite, got {p}"));
        }
        if !self.phi0.is_finite() {
            return bad(format!("phi0 must be finite, got {}", self.phi0));
        }
        self.trajectory_params_at([0.0, 0.0], 0.0).validate()?;
        self.load_params(self.phi_r[0]).validate()?;
        Ok(())
    }

    fn trajectory_params_at(&self, start: [f64; 2], attitude_start: f64) -> TrajectoryParams {
        TrajectoryParams {
            zeta: self.zeta,
            t_max: self.t_max,
            attitude_peak: self.attitude_peak,
            attitude_start,
            start,
        }
    }

    /// The load of the run in direction `phi_r`.
    pub fn load_params(&self, phi_r: f64) -> LoadParams {
        LoadParams {
            xi: self.xi,
            profile: self.profile,
            phi_r,
        }
    }
}

/// [main, 3π/2] without a duplicate.
pub fn directions(main: f64) -> Vec<f64> {
    let mut v = vec![main];
    if (main - PRINTED_PHI_R).abs() > 1e-12 {
        v.push(PRINTED_PHI_R);
    }
    v
}
