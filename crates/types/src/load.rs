//! The `load.toml` format (DESIGN §8): point forces and uniform pressure on the sheet,
//! in the sheet frame (s, t, n).

use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::scene::SceneError;

/// One point force: where on the sheet and how strong along (s, t, n).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PointLoadSpec {
    /// Material coordinates (s, t), metres.
    pub at_m: [f64; 2],
    /// Force (f_s, f_t, f_n), newtons.
    pub force_n: [f64; 3],
    /// Radius of the contact disc the force is spread over, metres (0 or absent: a point).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub radius_m: Option<f64>,
}

/// A uniform pressure along the sheet normal.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PressureLoadSpec {
    /// Pressure along +n, pascals.
    pub normal_pa: f64,
}

/// A whole `load.toml`.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LoadSpec {
    /// Point forces.
    #[serde(default)]
    pub point: Vec<PointLoadSpec>,
    /// Uniform pressures (summed).
    #[serde(default)]
    pub pressure: Vec<PressureLoadSpec>,
}

impl LoadSpec {
    /// Reads and validates a `load.toml`; errors name the file and key.
    pub fn load(path: impl AsRef<Path>) -> Result<Self, SceneError> {
        let path = path.as_ref();
        let text =
            std::fs::read_to_string(path).map_err(|source| SceneError::Io { path: path.to_path_buf(), source })?;
        Self::from_toml_str(&text, &path.display().to_string())
    }

    /// Parses and validates TOML text; `origin` prefixes errors.
    pub fn from_toml_str(text: &str, origin: &str) -> Result<Self, SceneError> {
        let spec: LoadSpec = toml::from_str(text)
            .map_err(|e| SceneError::Toml { origin: origin.to_string(), message: e.to_string() })?;
        spec.validate(origin)?;
        Ok(spec)
    }

    /// Serialises as TOML.
    pub fn to_toml_string(&self) -> Result<String, SceneError> {
        toml::to_string(self).map_err(|e| SceneError::Serialize(e.to_string()))
    }

    /// Every value finite, radii non-negative; errors name `origin` and e.g. `point[2].force_n`.
    pub fn validate(&self, origin: &str) -> Result<(), SceneError> {
        let bad = |key: String, message: String| SceneError::Invalid { origin: origin.to_string(), key, message };
        for (i, p) in self.point.iter().enumerate() {
            for (name, v) in [("at_m", &p.at_m[..]), ("force_n", &p.force_n[..])] {
                if let Some(c) = v.iter().position(|x| !x.is_finite()) {
                    return Err(bad(
                        format!("point[{i}].{name}"),
                        format!("must be finite (component {c} is {})", v[c]),
                    ));
                }
            }
            if let Some(r) = p.radius_m {
                if !(r.is_finite() && r >= 0.0) {
                    return Err(bad(format!("point[{i}].radius_m"), format!("must be finite and >= 0 (found {r})")));
                }
            }
        }
        for (i, p) in self.pressure.iter().enumerate() {
            if !p.normal_pa.is_finite() {
                return Err(bad(format!("pressure[{i}].normal_pa"), format!("must be finite (found {})", p.normal_pa)));
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_the_design_example_and_round_trips() {
        let text = "[[point]]\nat_m = [0.5, 0.7]\nforce_n = [0.0, 0.0, -1.5]\n\n[[pressure]]\nnormal_pa = 2.0\n";
        let l = LoadSpec::from_toml_str(text, "load.toml").unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(l.point.len(), 1);
        assert_eq!(l.point[0].force_n[2], -1.5);
        assert_eq!(l.pressure[0].normal_pa, 2.0);
        let again = LoadSpec::from_toml_str(&l.to_toml_string().unwrap_or_default(), "x").ok();
        assert_eq!(again.as_ref(), Some(&l));
    }

    #[test]
    fn errors_name_file_and_key() {
        let e = LoadSpec::from_toml_str("[[point]]\nat_m = [0.5, 0.7]\nforce_n = [0.0, 0.0, nan]\n", "l.toml")
            .err()
            .map(|e| e.to_string())
            .unwrap_or_default();
        assert!(e.contains("l.toml") && e.contains("point[0].force_n"), "{e}");
        let e = LoadSpec::from_toml_str("[[point]]\nat = [0.5, 0.7]\n", "l.toml").err().map(|e| e.to_string());
        assert!(e.unwrap_or_default().contains("l.toml"));
    }
}
