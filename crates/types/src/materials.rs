//! Material presets files and their resolution against a scene's `[material]` table:
//! the preset supplies every value, explicit keys override it.
//!
//! This is only the file format; the presets Selvedge ships, and what the numbers mean
//! (Lamé constants, bending rigidity), belong to selvedge-physics.

use std::collections::BTreeMap;
use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::scene::{MaterialSpec, SceneError};

/// Damping ratio used when neither the preset nor the scene gives one.
pub const DEFAULT_DAMPING_RATIO: f64 = 0.02;

/// One preset: every value the sheet solver needs (bending rigidity optional).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MaterialValues {
    /// Young's modulus E, Pa.
    pub young_modulus_pa: f64,
    /// Poisson ratio ν.
    pub poisson_ratio: f64,
    /// Areal density ρ_A, kg/m².
    pub areal_density_kg_m2: f64,
    /// Thickness h, m.
    pub thickness_m: f64,
    /// Measured bending rigidity B, N·m; `None` derives D = E h³ / (12 (1 − ν²)).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub bending_rigidity_n_m: Option<f64>,
    /// Modal damping ratio.
    #[serde(default = "default_damping")]
    pub damping_ratio: f64,
}

fn default_damping() -> f64 {
    DEFAULT_DAMPING_RATIO
}

/// A set of named presets, e.g. silk, cotton, linen, wool.
#[derive(Debug, Clone, PartialEq)]
pub struct MaterialLibrary {
    presets: BTreeMap<String, MaterialValues>,
}

impl MaterialLibrary {
    /// Reads a presets file (one table per preset); errors name the file.
    pub fn load(path: impl AsRef<Path>) -> Result<Self, SceneError> {
        let path = path.as_ref();
        let text =
            std::fs::read_to_string(path).map_err(|source| SceneError::Io { path: path.to_path_buf(), source })?;
        Self::from_toml_str(&text, &path.display().to_string())
    }

    /// Parses presets from TOML text; `origin` prefixes errors.
    pub fn from_toml_str(text: &str, origin: &str) -> Result<Self, SceneError> {
        let presets: BTreeMap<String, MaterialValues> = toml::from_str(text)
            .map_err(|e| SceneError::Toml { origin: origin.to_string(), message: e.to_string() })?;
        for (name, v) in &presets {
            v.validate(origin, name)?;
        }
        Ok(Self { presets })
    }

    /// Preset names, sorted.
    pub fn names(&self) -> impl Iterator<Item = &str> {
        self.presets.keys().map(String::as_str)
    }

    /// The preset called `name`.
    pub fn get(&self, name: &str) -> Option<&MaterialValues> {
        self.presets.get(name)
    }

    /// The values a scene's `[material]` table means: its preset (if any) with the
    /// explicit keys on top. Every value must end up given; errors name `origin` and the key.
    pub fn resolve(&self, spec: &MaterialSpec, origin: &str) -> Result<MaterialValues, SceneError> {
        let base = match &spec.preset {
            Some(name) => Some(*self.get(name).ok_or_else(|| SceneError::Invalid {
                origin: origin.to_string(),
                key: "material.preset".to_string(),
                message: format!(
                    "unknown preset {name:?} (available: {})",
                    self.names().collect::<Vec<_>>().join(", ")
                ),
            })?),
            None => None,
        };
        let need = |v: Option<f64>, from_base: Option<f64>, key: &str| {
            v.or(from_base).ok_or_else(|| SceneError::Invalid {
                origin: origin.to_string(),
                key: format!("material.{key}"),
                message: "is required when material.preset is not given".to_string(),
            })
        };
        let values = MaterialValues {
            young_modulus_pa: need(spec.young_modulus_pa, base.map(|b| b.young_modulus_pa), "young_modulus_pa")?,
            poisson_ratio: need(spec.poisson_ratio, base.map(|b| b.poisson_ratio), "poisson_ratio")?,
            areal_density_kg_m2: need(
                spec.areal_density_kg_m2,
                base.map(|b| b.areal_density_kg_m2),
                "areal_density_kg_m2",
            )?,
            thickness_m: need(spec.thickness_m, base.map(|b| b.thickness_m), "thickness_m")?,
            bending_rigidity_n_m: spec.bending_rigidity_n_m.or(base.and_then(|b| b.bending_rigidity_n_m)),
            damping_ratio: spec.damping_ratio.or(base.map(|b| b.damping_ratio)).unwrap_or(DEFAULT_DAMPING_RATIO),
        };
        values.validate(origin, "material")?;
        Ok(values)
    }
}

impl MaterialValues {
    /// Range checks (E > 0, ν ∈ (−1, 0.5), ρ_A > 0, h > 0, B > 0, damping ≥ 0, all finite);
    /// errors name `origin` and `table.key`.
    pub fn validate(&self, origin: &str, table: &str) -> Result<(), SceneError> {
        let bad = |key: &str, message: String| SceneError::Invalid {
            origin: origin.to_string(),
            key: format!("{table}.{key}"),
            message,
        };
        let positive = |key: &str, v: f64| {
            if v.is_finite() && v > 0.0 {
                Ok(())
            } else {
                Err(bad(key, format!("must be positive and finite (found {v})")))
            }
        };
        positive("young_modulus_pa", self.young_modulus_pa)?;
        positive("areal_density_kg_m2", self.areal_density_kg_m2)?;
        positive("thickness_m", self.thickness_m)?;
        if let Some(b) = self.bending_rigidity_n_m {
            positive("bending_rigidity_n_m", b)?;
        }
        let nu = self.poisson_ratio;
        if !(nu.is_finite() && nu > -1.0 && nu < 0.5) {
            return Err(bad("poisson_ratio", format!("must be in (-1, 0.5) (found {nu})")));
        }
        let c = self.damping_ratio;
        if !(c.is_finite() && c >= 0.0) {
            return Err(bad("damping_ratio", format!("must be finite and >= 0 (found {c})")));
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Two presets in the presets-file format.
    fn library() -> MaterialLibrary {
        let text = "[silk]\nyoung_modulus_pa = 5e7\npoisson_ratio = 0.3\nareal_density_kg_m2 = 0.069\n\
                    thickness_m = 1e-4\n[wool]\nyoung_modulus_pa = 2e7\npoisson_ratio = 0.3\n\
                    areal_density_kg_m2 = 0.3\nthickness_m = 1e-3\ndamping_ratio = 0.05\n";
        MaterialLibrary::from_toml_str(text, "presets.toml").unwrap_or_else(|e| panic!("{e}"))
    }

    #[test]
    fn explicit_keys_override_the_preset() {
        let lib = library();
        let spec = MaterialSpec { preset: Some("silk".into()), poisson_ratio: Some(0.45), ..Default::default() };
        let v = lib.resolve(&spec, "scene.toml").unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(v.poisson_ratio, 0.45);
        assert_eq!(v.areal_density_kg_m2, lib.get("silk").map(|s| s.areal_density_kg_m2).unwrap_or(0.0));
    }

    #[test]
    fn errors_name_the_key() {
        let lib = library();
        let spec = MaterialSpec { young_modulus_pa: Some(1e8), ..Default::default() };
        let e = lib.resolve(&spec, "scene.toml").err().map(|e| e.to_string()).unwrap_or_default();
        assert!(e.contains("material.poisson_ratio") && e.contains("scene.toml"), "{e}");
        let spec = MaterialSpec { preset: Some("velvet".into()), ..Default::default() };
        let e = lib.resolve(&spec, "scene.toml").err().map(|e| e.to_string()).unwrap_or_default();
        assert!(e.contains("velvet") && e.contains("silk"), "{e}");
        let bad = "[x]\nyoung_modulus_pa = -1.0\npoisson_ratio = 0.3\nareal_density_kg_m2 = 0.1\nthickness_m = 1e-4\n";
        let e = MaterialLibrary::from_toml_str(bad, "m.toml").err().map(|e| e.to_string()).unwrap_or_default();
        assert!(e.contains("x.young_modulus_pa"), "{e}");
        let e = MaterialLibrary::from_toml_str("[x]\nfoo = 1\n", "m.toml").err().map(|e| e.to_string());
        assert!(e.unwrap_or_default().contains("m.toml"));
    }
}
