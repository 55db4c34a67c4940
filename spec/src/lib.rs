//! The linkgen linkage spec (TOML, schema 1): the one reader of spec files.
//!
//! [`Spec::from_path`] parses the TOML, checks every name, number, reference
//! and unit (`check`), fills in the defaults and returns these serde types.
//! The build (`linkgen-codegen`) and the runtime (reference simulator, CLI)
//! both read specs through it, so they accept exactly the same files; the
//! symbolic derivation reads only [`Spec::canonical_json`], the validated spec
//! in a fixed, versioned JSON form (`canonical`). The schema is documented
//! field by field in `docs/spec-schema.md`, the JSON in `docs/canonical-spec.md`.

mod canonical;
mod check;
mod locate;

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

pub use canonical::CANONICAL_VERSION;
pub use check::{KEYS, RESERVED};
pub use locate::Location;

/// A whole linkage spec file.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Spec {
    /// Schema version; only 1 exists.
    pub schema: u32,
    /// Linkage name: a valid Rust identifier, used as the generated module's name.
    pub name: String,
    #[serde(default)]
    pub title: String,
    /// Optional gravity override (m/s^2); 9.81 when absent.
    #[serde(default)]
    pub gravity: Option<f64>,
    #[serde(rename = "body")]
    pub bodies: Vec<Body>,
    #[serde(rename = "point")]
    pub points: Vec<Point>,
    #[serde(rename = "joint")]
    pub joints: Vec<Joint>,
    #[serde(rename = "cylinder")]
    pub cylinders: Vec<Cylinder>,
    pub markers: Markers,
    pub coordinates: Coordinates,
    #[serde(default)]
    pub trajectory: Option<TrajectorySpec>,
    #[serde(default)]
    pub load: Option<LoadSpec>,
    /// The payload as a rigid body in the bucket (`linkgen weigh`).
    #[serde(default)]
    pub payload: Option<PayloadSpec>,
    #[serde(rename = "variant", default)]
    pub variants: Vec<Variant>,
    /// Which variant is exact and what the claims compare (`[comparison]`).
    #[serde(default)]
    pub comparison: Comparison,
    /// [`spec_hash`] of the file this spec was read from (empty when parsed from a string).
    #[serde(skip)]
    pub source_hash: String,
}

/// SHA-256 of a spec's text, line endings normalised: generated code records
/// it (`SPEC_HASH`), so the runtime can refuse a spec file that differs from
/// the one the code was generated from.
pub fn spec_hash(text: &str) -> String {
    use sha2::{Digest, Sha256};
    let digest = Sha256::digest(text.replace("\r\n", "\n").as_bytes());
    digest.iter().map(|b| format!("{b:02x}")).collect()
}

/// A rigid body (paper: body i with m_i, M_i, ^M I_i, Eqs. 20-21).
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Body {
    pub name: String,
    #[serde(default)]
    pub paper_body: Option<u32>,
    /// Mass in kg (> 0).
    pub mass: f64,
    /// Centre of mass in ground coordinates at the reference configuration, m.
    pub com: [f64; 2],
    /// Planar moment of inertia about the centre of mass, kg m^2.
    pub izz: f64,
    /// Optional full inertia tensor about the centre of mass (only Izz enters
    /// a planar model; the tensor is kept for documentation and checks).
    #[serde(default)]
    pub inertia: Option<[[f64; 3]; 3]>,
    #[serde(default)]
    pub note: String,
}

/// A named point in ground coordinates at the reference configuration.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Point {
    pub name: String,
    pub at: [f64; 2],
    /// The body carrying the point, unless a revolute joint sits at it.
    #[serde(default)]
    pub on: Option<String>,
    #[serde(default)]
    pub note: String,
}

/// A joint: a revolute pin between two bodies, or the vehicle's prismatic travel.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Joint {
    pub name: String,
    pub kind: JointKind,
    /// Revolute: the point where the pin sits.
    #[serde(default)]
    pub at: Option<String>,
    /// Revolute: the two bodies it joins.
    #[serde(default)]
    pub bodies: Vec<String>,
    /// Prismatic: the body that travels along the ground.
    #[serde(default)]
    pub body: Option<String>,
    /// Prismatic: the travel direction in ground coordinates (unit vector).
    #[serde(default)]
    pub axis: Option<[f64; 2]>,
    #[serde(default)]
    pub note: String,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum JointKind {
    Revolute,
    Prismatic,
}

/// A hydraulic cylinder: a massless two-force member between two pins.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Cylinder {
    pub name: String,
    /// Base pin point.
    pub from: String,
    /// Rod-end pin point.
    pub to: String,
    /// Pin-to-pin length range [min, max], m.
    pub stroke: [f64; 2],
    /// Bore (piston) diameter, m.
    pub bore: f64,
    /// Rod diameter, m.
    pub rod: f64,
    /// Number of identical cylinders acting as one in the plane.
    pub count: u32,
    #[serde(default)]
    pub note: String,
}

impl Cylinder {
    /// Head-side piston area of all `count` cylinders, m^2.
    pub fn head_area(&self) -> f64 {
        self.count as f64 * std::f64::consts::PI * self.bore * self.bore / 4.0
    }
    /// Rod-side annulus area of all `count` cylinders, m^2.
    pub fn rod_area(&self) -> f64 {
        self.count as f64 * std::f64::consts::PI * (self.bore * self.bore - self.rod * self.rod) / 4.0
    }
}

/// Named points with a role in the validation and the estimate.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Markers {
    /// The bucket tip P_tip.
    pub tip: String,
    /// A point on the bucket bottom: the attitude is the angle of bottom->tip.
    pub bottom: String,
    /// Default action point R of F_buck.
    #[serde(default)]
    pub load: Option<String>,
}

/// Drive space and joint space (Sections 2 and 3.1).
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Coordinates {
    /// Drive space: the prismatic joint, then the lift and the tilt cylinder.
    pub drive: Vec<String>,
    /// Joint space: s_v, then two body-line angles.
    pub joint: Vec<JointCoordinate>,
}

/// One joint-space coordinate: the prismatic travel, or the angle of a body line.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct JointCoordinate {
    pub name: String,
    #[serde(default)]
    pub joint: Option<String>,
    #[serde(default)]
    pub body: Option<String>,
    #[serde(default)]
    pub from: Option<String>,
    #[serde(default)]
    pub to: Option<String>,
    #[serde(default)]
    pub relative_to: Option<String>,
}

/// The planned tip path of Section 5.1 (Eqs. 43-44).
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TrajectorySpec {
    pub zeta: f64,
    pub t_max: f64,
    pub attitude_peak: f64,
}

/// The added bucket force of Section 5.2.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LoadSpec {
    pub xi: f64,
    pub profile: String,
    pub phi_r: f64,
    #[serde(default)]
    pub note: String,
}

/// The payload: a rigid body carried by the bucket (the body of `markers.tip`).
/// Its mass is what `weigh` estimates; the rest is nominal.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PayloadSpec {
    /// Nominal centre of mass in the bucket's frame (ground coordinates at the
    /// reference configuration, carried by the bucket), m.
    pub com: [f64; 2],
    /// 1σ of each coordinate of that centre of mass (material settles differently), m.
    pub com_sd: f64,
    /// Radius of gyration about the payload's own centre of mass, m.
    pub gyration: f64,
    #[serde(default)]
    pub note: String,
}

/// A model variant: named modelling assumptions (Section 5.2).
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Variant {
    pub name: String,
    #[serde(default)]
    pub title: String,
    /// Bodies whose kinetic energy enters, and how.
    pub kinetic: BTreeMap<String, Kinetic>,
    /// Bodies whose potential energy enters (Eq. 24); every body when absent
    /// (filled in by [`Spec::from_path`]).
    #[serde(default)]
    pub potential: Option<Vec<String>>,
    /// Joint coordinates whose velocity and acceleration terms are kept.
    pub inertia_coordinates: Vec<String>,
    /// Cylinders that enter the joint torques tau2, tau3.
    pub cylinders: Vec<String>,
}

impl Variant {
    /// The short name tables and figures show: the title up to its first `:`
    /// ("Model 1: two-bar …" gives "Model 1"); the variant's name when the title
    /// has no colon or is empty.
    pub fn label(&self) -> &str {
        match self.title.split_once(':') {
            Some((head, _)) if !head.trim().is_empty() => head.trim(),
            _ => &self.name,
        }
    }
}

/// The roles of the variants in the validation (`[comparison]`): which one is
/// exact (the default of `estimate`, and the check that the generated equations
/// and the reference simulator describe the same mechanism), and the claims that
/// compare one variant's errors with others'.
#[derive(Debug, Clone, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Comparison {
    /// The exact variant: every body with its full inertia.
    #[serde(default)]
    pub exact: Option<String>,
    /// Claims of the form "`variant`'s error is at most `limit` times each of
    /// `against`'s", for the average and the maximum absolute error.
    #[serde(rename = "claim", default)]
    pub claims: Vec<Claim>,
}

/// One claim: `variant`'s error in each of `forces`, as a fraction of each of
/// `against`'s, is at most `limit` (avg and max over the run).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Claim {
    pub variant: String,
    pub against: Vec<String>,
    pub forces: Vec<ClaimForce>,
    /// The largest allowed ratio (0.2 for 20 %).
    pub limit: f64,
    #[serde(default)]
    pub note: String,
}

/// An estimated force a claim compares (the column names of the forces CSV).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ClaimForce {
    FVehicle,
    FBuckX0,
    FBuckY0,
}

impl ClaimForce {
    /// The index in (F_vehicle, F_buck,x0, F_buck,y0).
    pub fn index(self) -> usize {
        match self {
            ClaimForce::FVehicle => 0,
            ClaimForce::FBuckX0 => 1,
            ClaimForce::FBuckY0 => 2,
        }
    }
}

/// How a body's kinetic energy enters a variant.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(untagged)]
pub enum Kinetic {
    /// `"full"`: translation and rotation (only that exact string).
    Full(Full),
    /// `{ point_mass = "P" }`: the body's mass moves with point P (a plane translation, Eqs. 26-27).
    PointMass { point_mass: String },
}

/// The one string `"full"` of [`Kinetic::Full`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Full {
    Full,
}

/// Reading a spec failed. The message is `FILE: ENTRY: REASON`, with FILE
/// followed by `:LINE:COLUMN` where the TOML gives the entry's place.
#[derive(Debug, thiserror::Error)]
pub enum SpecError {
    #[error("{}: file: cannot read: {source}", path.display())]
    Io { path: PathBuf, source: std::io::Error },
    #[error("{}{}: {entry}: {reason}", path.display(), at.map(|l| l.to_string()).unwrap_or_default())]
    Invalid {
        path: PathBuf,
        /// Line and column of the offending key or value, when known.
        at: Option<Location>,
        entry: String,
        reason: String,
    },
}

impl SpecError {
    /// The entry the error names (`body.boom`, `markers.tip`, `file`).
    pub fn entry(&self) -> &str {
        match self {
            SpecError::Io { .. } => "file",
            SpecError::Invalid { entry, .. } => entry,
        }
    }
}

fn read(path: &Path) -> Result<String, SpecError> {
    std::fs::read_to_string(path).map_err(|source| SpecError::Io {
        path: path.to_owned(),
        source,
    })
}

impl Spec {
    /// Reads, checks and completes a spec file.
    pub fn from_path(path: &Path) -> Result<Spec, SpecError> {
        let text = read(path)?;
        Spec::parse(&text, path)
    }

    /// [`Spec::from_path`] for generating a module from the file: the linkage
    /// name must also equal the file's stem, since it names the generated module
    /// (the runtime instead selects the compiled module by the stem and refuses
    /// a file that differs from the one it was generated from).
    pub fn from_module_path(path: &Path) -> Result<Spec, SpecError> {
        let text = read(path)?;
        let spec = Spec::parse(&text, path)?;
        let stem = path.file_stem().map(|s| s.to_string_lossy()).unwrap_or_default();
        if spec.name != stem {
            return Err(SpecError::Invalid {
                path: path.to_owned(),
                at: locate::Locator::new(&text).find(&[locate::Seg::Key("name".into())]),
                entry: "name".into(),
                reason: format!(
                    "the linkage name '{}' must equal the file name '{stem}' (it names the generated module)",
                    spec.name
                ),
            });
        }
        Ok(spec)
    }

    /// Parses and checks spec text; `path` is only named in errors. The
    /// defaults are filled in (title, gravity, the prismatic axis, `markers.load`,
    /// each variant's title and `potential`), so the result is the canonical spec.
    pub fn parse(text: &str, path: &Path) -> Result<Spec, SpecError> {
        let mut spec = check::read(text).map_err(|e| SpecError::Invalid {
            path: path.to_owned(),
            at: e.at,
            entry: e.entry,
            reason: e.reason,
        })?;
        // `[comparison]` refers to variants by name: checked once they are read.
        if let Err((entry, reason)) = spec.check_comparison() {
            return Err(SpecError::Invalid {
                path: path.to_owned(),
                at: locate::Locator::new(text).find(&[locate::Seg::Key("comparison".into())]),
                entry,
                reason,
            });
        }
        spec.source_hash = spec_hash(text);
        Ok(spec)
    }

    /// The canonical JSON form of this (checked) spec: `canonical_version`
    /// first, every key in a fixed order, defaults filled in, numbers as the
    /// shortest text that parses back to the same f64 (docs/canonical-spec.md).
    pub fn canonical_json(&self) -> Result<String, serde_json::Error> {
        canonical::to_json(self)
    }

    /// Reads [`Spec::canonical_json`]'s output back (for tools and round-trip tests).
    pub fn from_canonical_json(text: &str) -> Result<Spec, String> {
        canonical::from_json(text)
    }

    /// `[comparison]` names only variants of this spec, and every limit is a ratio > 0.
    fn check_comparison(&self) -> Result<(), (String, String)> {
        let known = |entry: String, name: &str| -> Result<(), (String, String)> {
            if self.variant(name).is_some() {
                return Ok(());
            }
            let names: Vec<&str> = self.variants.iter().map(|v| v.name.as_str()).collect();
            Err((
                entry,
                format!("unknown variant '{name}' (variants: {})", names.join(", ")),
            ))
        };
        if let Some(e) = &self.comparison.exact {
            known("comparison.exact".into(), e)?;
        }
        for (i, c) in self.comparison.claims.iter().enumerate() {
            let entry = format!("comparison.claim[{i}]");
            known(format!("{entry}.variant"), &c.variant)?;
            for a in &c.against {
                known(format!("{entry}.against"), a)?;
            }
            if c.against.is_empty() || c.forces.is_empty() {
                return Err((entry, "against and forces must each name at least one entry".into()));
            }
            if !(c.limit.is_finite() && c.limit > 0.0) {
                return Err((
                    format!("{entry}.limit"),
                    format!("must be finite and > 0 (got {})", c.limit),
                ));
            }
        }
        Ok(())
    }

    pub fn variant(&self, name: &str) -> Option<&Variant> {
        self.variants.iter().find(|v| v.name == name)
    }

    /// The name of the exact variant (`[comparison] exact`), if the spec has one.
    pub fn exact_variant(&self) -> Option<&str> {
        self.comparison.exact.as_deref()
    }

    pub fn body(&self, name: &str) -> Option<&Body> {
        self.bodies.iter().find(|b| b.name == name)
    }
    pub fn point(&self, name: &str) -> Option<&Point> {
        self.points.iter().find(|p| p.name == name)
    }
    pub fn cylinder(&self, name: &str) -> Option<&Cylinder> {
        self.cylinders.iter().find(|c| c.name == name)
    }
    pub fn body_index(&self, name: &str) -> Option<usize> {
        self.bodies.iter().position(|b| b.name == name)
    }

    /// The prismatic joint (the vehicle's travel).
    pub fn prismatic(&self) -> Option<&Joint> {
        self.joints.iter().find(|j| j.kind == JointKind::Prismatic)
    }

    /// Bodies carrying point `name`: its `on` body and the bodies of a revolute at it.
    pub fn bodies_of_point(&self, name: &str) -> Vec<&str> {
        let mut out: Vec<&str> = Vec::new();
        if let Some(p) = self.point(name) {
            if let Some(b) = &p.on {
                out.push(b);
            }
        }
        for j in &self.joints {
            if j.kind == JointKind::Revolute && j.at.as_deref() == Some(name) {
                for b in &j.bodies {
                    if !out.contains(&b.as_str()) {
                        out.push(b);
                    }
                }
            }
        }
        out
    }

    /// Drive cylinders in drive-space order (the entries after the prismatic joint).
    pub fn drive_cylinders(&self) -> Vec<&Cylinder> {
        self.coordinates.drive.iter().filter_map(|n| self.cylinder(n)).collect()
    }

    pub fn gravity(&self) -> f64 {
        self.gravity.unwrap_or(check::DEFAULT_GRAVITY)
    }

    /// The default action point R of F_buck: `markers.load`, which defaults to the tip.
    pub fn load_marker(&self) -> &str {
        self.markers.load.as_deref().unwrap_or(&self.markers.tip)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn default_spec_parses_and_resolves_names() {
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../model/reverse_six_bar.toml");
        let spec = Spec::from_path(&path).unwrap();
        assert_eq!(spec.bodies.len(), 5);
        assert_eq!(spec.bodies_of_point("O6"), vec!["link", "bucket"]);
        assert_eq!(spec.drive_cylinders().len(), 2);
        assert_eq!(spec.variants.len(), 5);
        assert_eq!(spec.exact_variant(), Some("model_f"));
        assert_eq!(spec.variant("model_n").unwrap().label(), "Model N");
        assert_eq!(spec.comparison.claims.len(), 2);
    }

    #[test]
    fn labels_come_from_titles() {
        let v = |name: &str, title: &str| Variant {
            name: name.into(),
            title: title.into(),
            kinetic: BTreeMap::new(),
            potential: None,
            inertia_coordinates: Vec::new(),
            cylinders: Vec::new(),
        };
        assert_eq!(v("model_1", "Model 1: two-bar").label(), "Model 1");
        assert_eq!(v("exact", "every body with its full inertia").label(), "exact");
        assert_eq!(v("light", "").label(), "light");
        assert_eq!(v("odd", ": no head").label(), "odd");
    }

    #[test]
    fn comparison_names_only_known_variants() {
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../model/reverse_six_bar.toml");
        let text = std::fs::read_to_string(&path).unwrap();
        let bad_exact = text.replace("exact = \"model_f\"", "exact = \"model_g\"");
        assert_ne!(bad_exact, text);
        let e = Spec::parse(&bad_exact, &path).unwrap_err();
        let reason = e.to_string();
        assert_eq!(e.entry(), "comparison.exact");
        assert!(reason.contains("model_g") && reason.contains("model_f"), "{reason}");
        let bad_limit = text.replace("limit = 0.20", "limit = -0.2");
        assert_ne!(bad_limit, text);
        let e = Spec::parse(&bad_limit, &path).unwrap_err();
        assert_eq!(e.entry(), "comparison.claim[0].limit");
        let misspelt = text.replacen("limit = 0.20", "limt = 0.20", 1);
        let e = Spec::parse(&misspelt, &path).unwrap_err();
        assert_eq!(e.entry(), "comparison.claim[0]");
        assert!(e.to_string().contains("unknown key limt"), "{e}");
    }

    #[test]
    fn unknown_body_is_named() {
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../model/reverse_six_bar.toml");
        let text = std::fs::read_to_string(&path)
            .unwrap()
            .replace("on = \"rocker\"", "on = \"rockr\"");
        let e = Spec::parse(&text, Path::new("x.toml")).unwrap_err();
        assert_eq!(e.entry(), "point.B1");
        let msg = e.to_string();
        assert!(msg.starts_with("x.toml:106:6: point.B1: unknown body 'rockr'"), "{msg}");
    }
}
