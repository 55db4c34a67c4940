//! `validate --params`: a calibrated machine. The params file's values (masses,
//! centres of mass, inertias about the centre of mass, g) go on top of the spec's
//! on both sides of the comparison: into the reference simulator's bodies, and into
//! every generated variant through its run-time `Params`. The validation then checks
//! the generated models against the reference on the calibrated machine.

use std::path::Path;

use super::{Setup, ValidationError};
use crate::reference::ReferenceModel;
use crate::runtime::Variant;

/// The parameter values applied to a [`Setup`], in the linkage's `param_names` order.
#[derive(Debug, Clone, PartialEq)]
pub struct AppliedParams {
    /// The params file, for the report.
    pub path: std::path::PathBuf,
    pub values: Vec<f64>,
}

impl Setup {
    /// This setup on the machine of the params file at `path`: the spec's bodies
    /// and gravity take the file's values, and the reference model is rebuilt.
    pub fn with_params(mut self, path: &Path) -> Result<Self, ValidationError> {
        let values = crate::identify::params_file::load(path, self.linkage).map_err(ValidationError::Parameter)?;
        let names = self.linkage.param_names();
        let value = |n: &str| names.iter().position(|p| *p == n).map(|i| values[i]);
        for b in &mut self.spec.bodies {
            let get = |what: &str| value(&what.replace("{}", &b.name));
            if let (Some(m), Some(cx), Some(cy), Some(izz)) =
                (get("m_{}"), get("com_{}_x"), get("com_{}_y"), get("izz_{}"))
            {
                b.mass = m;
                b.com = [cx, cy];
                b.izz = izz;
            }
        }
        if let Some(g) = value("g") {
            self.spec.gravity = Some(g);
        }
        self.reference = ReferenceModel::new(&self.spec).map_err(|source| ValidationError::Reference {
            stage: format!(
                "building the model from `{}` with `{}`",
                self.spec_path.display(),
                path.display()
            ),
            source,
        })?;
        self.params = Some(AppliedParams {
            path: path.to_path_buf(),
            values,
        });
        Ok(self)
    }

    /// The compiled variant, or with the applied parameters (leaked once per
    /// variant and run: the validation holds `&'static` variants).
    pub(super) fn variant_for_run(&self, v: &'static dyn Variant) -> Result<&'static dyn Variant, ValidationError> {
        let Some(p) = &self.params else { return Ok(v) };
        let boxed = self.linkage.variant_with_params(v.name(), &p.values).ok_or_else(|| {
            ValidationError::Parameter(format!(
                "linkage `{}` has no variant `{}`",
                self.linkage.name(),
                v.name()
            ))
        })?;
        Ok(Box::leak(boxed))
    }
}
