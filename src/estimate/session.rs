//! [`Session`]: what one run resolved from the spec and the flags (the compiled
//! linkage and variant, calibrated parameters, strokes, areas, the filter's
//! bandwidth), shared by `estimate`, `weigh` and `identify`.

use std::path::{Path, PathBuf};

use super::eval::Strokes;
use super::input::Areas;
use super::{pipeline, EstimateError, LogArgs};
use crate::runtime::{Linkage, Variant};

/// What was resolved from the spec and the flags.
pub(crate) struct Session {
    pub variant: &'static dyn Variant,
    pub linkage: &'static dyn Linkage,
    pub spec_path: PathBuf,
    pub strokes: Strokes,
    pub areas: Areas,
    pub phi_r_default: Option<f64>,
    pub gravity: f64,
    /// The spec's `[payload]` and the body that carries it (that of `markers.tip`).
    pub payload: Option<linkgen_spec::PayloadSpec>,
    pub payload_body: Option<String>,
    pub bandwidth: pipeline::Bandwidth,
}

pub(crate) use crate::validation::default_spec_path;

impl Session {
    pub fn new(args: &LogArgs) -> Result<Self, EstimateError> {
        let spec_path = args.spec.clone().unwrap_or_else(default_spec_path);
        let spec = linkgen_spec::Spec::from_path(&spec_path)?;
        Session::from_spec(args, &spec, spec_path)
    }

    /// The session of an already parsed spec (`spec_path` names it and its
    /// compiled linkage, by its stem).
    pub fn from_spec(args: &LogArgs, spec: &linkgen_spec::Spec, spec_path: PathBuf) -> Result<Self, EstimateError> {
        let linkage = compiled_linkage(spec, &spec_path)?;
        let wanted = match (&args.variant, spec.exact_variant()) {
            (Some(v), _) => v.clone(),
            (None, Some(exact)) => exact.to_string(),
            (None, None) => return Err(EstimateError::NoExactVariant { path: spec_path }),
        };
        let variant = select_variant(linkage, &wanted, args.params.as_deref())?;
        let bad_spec = || {
            EstimateError::Args(format!(
                "`{}`: the drive needs exactly two cylinders",
                spec_path.display()
            ))
        };
        let strokes = Strokes::from_spec(spec).ok_or_else(bad_spec)?;
        let areas = Areas::from_spec(spec).ok_or_else(bad_spec)?;
        Ok(Session {
            variant,
            linkage,
            strokes,
            areas,
            phi_r_default: spec.load.as_ref().map(|l| l.phi_r),
            gravity: spec.gravity(),
            payload: spec.payload.clone(),
            payload_body: spec.bodies_of_point(&spec.markers.tip).first().map(|b| b.to_string()),
            bandwidth: bandwidth(args.window, args.order)?,
            spec_path,
        })
    }
}

/// The compiled linkage named by the spec file's stem, generated from this very spec.
pub(crate) fn compiled_linkage(
    spec: &linkgen_spec::Spec,
    spec_path: &Path,
) -> Result<&'static dyn Linkage, EstimateError> {
    let stem = spec_path
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_default();
    let linkage = crate::generated::linkage(&stem).ok_or_else(|| EstimateError::LinkageNotCompiled {
        stem: stem.clone(),
        path: spec_path.into(),
        available: crate::generated::LINKAGES
            .iter()
            .map(|l| l.name())
            .collect::<Vec<_>>()
            .join(", "),
    })?;
    if spec.source_hash != linkage.spec_hash() {
        return Err(EstimateError::Args(format!(
            "`{}` differs from the spec the compiled linkage `{}` was generated from; put it in model/ and \
             run `cargo build` to regenerate",
            spec_path.display(),
            linkage.name()
        )));
    }
    Ok(linkage)
}

/// The variant named `name`, with the parameter file's values on top of the
/// spec's when one is given.
pub(crate) fn select_variant(
    linkage: &'static dyn Linkage,
    name: &str,
    params: Option<&Path>,
) -> Result<&'static dyn Variant, EstimateError> {
    let variant = linkage
        .variants()
        .iter()
        .copied()
        .find(|v| v.name() == name)
        .ok_or_else(|| EstimateError::UnknownVariant {
            linkage: linkage.name().into(),
            name: name.into(),
            available: linkage
                .variants()
                .iter()
                .map(|v| v.name())
                .collect::<Vec<_>>()
                .join(", "),
        })?;
    // A calibrated parameter set lives as long as the command: leaked once, not per row.
    Ok(match params {
        None => variant,
        Some(p) => Box::leak(
            crate::identify::params_file::variant_with_file(p, linkage, variant.name()).map_err(EstimateError::Args)?,
        ),
    })
}

/// The differentiator's bandwidth: chosen from the data, or `--window`/`--order`.
fn bandwidth(window: Option<usize>, order: Option<usize>) -> Result<pipeline::Bandwidth, EstimateError> {
    if window.is_none() && order.is_none() {
        return Ok(pipeline::Bandwidth::Auto);
    }
    let (window, order) = (window.unwrap_or(21), order.unwrap_or(3));
    if order != 2 && order != 3 {
        return Err(EstimateError::Args(format!("--order must be 2 or 3, got {order}")));
    }
    if window % 2 == 0 || window < order + 1 || window > 2001 {
        return Err(EstimateError::Args(format!(
            "--window must be odd, at least {} for order {} and at most 2001; got {}",
            if order == 2 { 3 } else { 5 },
            order,
            window
        )));
    }
    Ok(pipeline::Bandwidth::Fixed { window, order })
}
