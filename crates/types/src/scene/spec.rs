//! The `scene.toml` schema: the sheet, its edges, material and prestress, with the
//! validation every reader applies.

use std::fmt;
use std::path::{Path, PathBuf};

use glam::DVec3;
use serde::{Deserialize, Serialize};

use super::error::{finite_vec, positive};
use super::SceneError;

/// The `format` value this version of the schema reads and writes.
pub const SCENE_FORMAT: &str = "selvedge-scene/1";

/// Largest allowed deviation of an axis length from 1 and of the axes' dot product from 0.
const AXIS_TOLERANCE: f64 = 1e-4;

/// A whole `scene.toml`: the fabric sheet, its boundary, material and prestress.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SceneSpec {
    /// Schema version; must be [`SCENE_FORMAT`].
    pub format: String,
    /// Geometry of the sheet's mid-surface.
    pub sheet: SheetSpec,
    /// Boundary condition per edge (all free when the table is absent).
    #[serde(default)]
    pub boundary: BoundarySpec,
    /// Material parameters (a preset name and/or explicit values; empty when absent).
    #[serde(default)]
    pub material: MaterialSpec,
    /// Gravity and uniform in-plane tension acting on the rest shape.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub prestress: Option<PrestressSpec>,
}

/// The rectangular sheet: extent, world frame and the optional rest-shape offset.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SheetSpec {
    /// Extent along s, metres.
    pub width_m: f64,
    /// Extent along t, metres.
    pub height_m: f64,
    /// World position of material point (s, t) = (0, 0).
    pub origin_m: [f64; 3],
    /// Unit world direction of increasing s.
    pub s_axis: [f64; 3],
    /// Unit world direction of increasing t, orthogonal to `s_axis`.
    pub t_axis: [f64; 3],
    /// Half-thickness of the region around the sheet that moves with it, metres.
    pub band_m: f64,
    /// Displacement-field CSV holding the rest shape's offset (folds), relative to the
    /// scene file's folder.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rest_offset: Option<String>,
}

/// Boundary condition of one edge of the sheet.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum EdgeCondition {
    /// No constraint.
    #[default]
    Free,
    /// Displacement fixed, rotation free (a hanging tapestry's top edge).
    Pinned,
    /// Out-of-plane displacement fixed, in-plane and rotation free.
    SimplySupported,
    /// Displacement and rotation fixed.
    Clamped,
}

impl fmt::Display for EdgeCondition {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            EdgeCondition::Free => "free",
            EdgeCondition::Pinned => "pinned",
            EdgeCondition::SimplySupported => "simply-supported",
            EdgeCondition::Clamped => "clamped",
        })
    }
}

/// Boundary conditions of the four edges (each defaults to free).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BoundarySpec {
    /// Edge s = 0.
    #[serde(default)]
    pub s_min: EdgeCondition,
    /// Edge s = width.
    #[serde(default)]
    pub s_max: EdgeCondition,
    /// Edge t = 0.
    #[serde(default)]
    pub t_min: EdgeCondition,
    /// Edge t = height.
    #[serde(default)]
    pub t_max: EdgeCondition,
}

/// Material parameters as written: a preset name and explicit overrides. Resolving the
/// preset against the shipped presets happens in selvedge-physics.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MaterialSpec {
    /// Name of a preset (e.g. "silk", "wool"); explicit keys below override it.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub preset: Option<String>,
    /// Young's modulus E, pascals (> 0).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub young_modulus_pa: Option<f64>,
    /// Poisson ratio ν, in (−1, 0.5).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub poisson_ratio: Option<f64>,
    /// Areal density ρ_A, kg/m² (> 0).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub areal_density_kg_m2: Option<f64>,
    /// Thickness h, metres (> 0).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub thickness_m: Option<f64>,
    /// Measured bending rigidity B, N·m (> 0); else derived from E, h, ν.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub bending_rigidity_n_m: Option<f64>,
    /// Modal damping ratio (≥ 0).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub damping_ratio: Option<f64>,
}

/// Loads present in the rest state.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PrestressSpec {
    /// Gravitational acceleration in world coordinates, m/s².
    #[serde(default)]
    pub gravity_m_s2: [f64; 3],
    /// Uniform in-plane tension along s and t, N/m.
    #[serde(default)]
    pub tension_n_m: [f64; 2],
}

impl SheetSpec {
    /// The sheet normal n = s_axis × t_axis (unit for a valid sheet).
    pub fn normal(&self) -> [f64; 3] {
        DVec3::from(self.s_axis).cross(DVec3::from(self.t_axis)).to_array()
    }

    /// World position of material point (s, t) displaced by `u` (sheet frame:
    /// u_s along s_axis, u_t along t_axis, u_n along the normal).
    pub fn world_point(&self, s: f64, t: f64, u: [f64; 3]) -> [f64; 3] {
        let (a, b) = (s + u[0], t + u[1]);
        let p = DVec3::from(self.origin_m)
            + a * DVec3::from(self.s_axis)
            + b * DVec3::from(self.t_axis)
            + u[2] * DVec3::from(self.normal());
        p.to_array()
    }

    /// World position of the sheet's centre, (s, t) = (width/2, height/2), undisplaced.
    pub fn center(&self) -> [f64; 3] {
        self.world_point(0.5 * self.width_m, 0.5 * self.height_m, [0.0; 3])
    }
}

impl SceneSpec {
    /// Reads and validates a `scene.toml`; errors name the file.
    pub fn load(path: impl AsRef<Path>) -> Result<SceneSpec, SceneError> {
        let path = path.as_ref();
        let text =
            std::fs::read_to_string(path).map_err(|source| SceneError::Io { path: path.to_path_buf(), source })?;
        Self::from_toml_str(&text, &path.display().to_string())
    }

    /// Parses and validates TOML text; `origin_name` (usually the file name) prefixes
    /// every error message.
    pub fn from_toml_str(text: &str, origin_name: &str) -> Result<SceneSpec, SceneError> {
        let spec: SceneSpec = toml::from_str(text)
            .map_err(|e| SceneError::Toml { origin: origin_name.to_string(), message: e.to_string() })?;
        spec.validate(origin_name)?;
        Ok(spec)
    }

    /// Serialises the scene as TOML (the inverse of [`SceneSpec::from_toml_str`]).
    pub fn to_toml_string(&self) -> Result<String, SceneError> {
        toml::to_string(self).map_err(|e| SceneError::Serialize(e.to_string()))
    }

    /// Validates and writes the scene as TOML to `path`.
    pub fn save(&self, path: impl AsRef<Path>) -> Result<(), SceneError> {
        let path = path.as_ref();
        self.validate(&path.display().to_string())?;
        let text = self.to_toml_string()?;
        std::fs::write(path, text).map_err(|source| SceneError::Io { path: path.to_path_buf(), source })
    }

    /// Checks every range and consistency rule of the schema; errors name `origin_name`
    /// and the dotted key.
    pub fn validate(&self, origin_name: &str) -> Result<(), SceneError> {
        let o = origin_name;
        if self.format != SCENE_FORMAT {
            return Err(SceneError::invalid(
                o,
                "format",
                format!("must be \"{SCENE_FORMAT}\" (found \"{}\")", self.format),
            ));
        }
        let sh = &self.sheet;
        positive(o, "sheet.width_m", sh.width_m)?;
        positive(o, "sheet.height_m", sh.height_m)?;
        positive(o, "sheet.band_m", sh.band_m)?;
        finite_vec(o, "sheet.origin_m", &sh.origin_m)?;
        for (key, axis) in [("sheet.s_axis", sh.s_axis), ("sheet.t_axis", sh.t_axis)] {
            finite_vec(o, key, &axis)?;
            let len = DVec3::from(axis).length();
            if (len - 1.0).abs() > AXIS_TOLERANCE {
                return Err(SceneError::invalid(o, key, format!("must be a unit vector (length {len})")));
            }
        }
        let d = DVec3::from(sh.s_axis).dot(DVec3::from(sh.t_axis));
        if d.abs() > AXIS_TOLERANCE {
            return Err(SceneError::invalid(
                o,
                "sheet.t_axis",
                format!("must be orthogonal to sheet.s_axis (dot {d})"),
            ));
        }
        if let Some(r) = &sh.rest_offset {
            if r.trim().is_empty() {
                return Err(SceneError::invalid(o, "sheet.rest_offset", "must be a non-empty path"));
            }
        }
        let m = &self.material;
        if let Some(p) = &m.preset {
            if p.trim().is_empty() {
                return Err(SceneError::invalid(o, "material.preset", "must be a non-empty name"));
            }
        }
        if let Some(e) = m.young_modulus_pa {
            positive(o, "material.young_modulus_pa", e)?;
        }
        if let Some(nu) = m.poisson_ratio {
            if !(nu.is_finite() && nu > -1.0 && nu < 0.5) {
                return Err(SceneError::invalid(
                    o,
                    "material.poisson_ratio",
                    format!("must be in (-1, 0.5) (found {nu})"),
                ));
            }
        }
        if let Some(rho) = m.areal_density_kg_m2 {
            positive(o, "material.areal_density_kg_m2", rho)?;
        }
        if let Some(h) = m.thickness_m {
            positive(o, "material.thickness_m", h)?;
        }
        if let Some(b) = m.bending_rigidity_n_m {
            positive(o, "material.bending_rigidity_n_m", b)?;
        }
        if let Some(c) = m.damping_ratio {
            if !(c.is_finite() && c >= 0.0) {
                return Err(SceneError::invalid(
                    o,
                    "material.damping_ratio",
                    format!("must be finite and >= 0 (found {c})"),
                ));
            }
        }
        if let Some(p) = &self.prestress {
            finite_vec(o, "prestress.gravity_m_s2", &p.gravity_m_s2)?;
            finite_vec(o, "prestress.tension_n_m", &p.tension_n_m)?;
        }
        Ok(())
    }

    /// Where the rest-offset CSV lies, given the path of this scene file (relative
    /// paths are taken from the scene file's folder); `None` without a rest offset.
    pub fn rest_offset_path(&self, scene_file: &Path) -> Option<PathBuf> {
        let rel = self.sheet.rest_offset.as_ref()?;
        let dir = scene_file.parent().unwrap_or_else(|| Path::new(""));
        Some(dir.join(rel))
    }
}
