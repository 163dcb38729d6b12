//! The `scene.toml` schema and the displacement-field CSV format (DESIGN §8).
//!
//! A scene describes the fabric beside a dataset: a rectangular sheet with material
//! coordinates (s, t) in metres, its world frame (s, t, n) with n = s × t, the boundary
//! condition of each edge, the material and an optional prestress. Displacement fields
//! (`s_m,t_m,u_s_m,u_t_m,u_n_m`) hold a vector per node of a regular grid over the sheet,
//! in the sheet frame, interpolated bilinearly between nodes. Both formats are contracts
//! between tools, so parsing is strict: unknown keys, out-of-range values and irregular
//! grids are errors that name the file and the key (or line and column).

use std::fmt;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

/// The `format` value this version of the schema reads and writes.
pub const SCENE_FORMAT: &str = "selvedge-scene/1";

/// The exact header line of a displacement-field CSV.
pub const DISPLACEMENT_CSV_HEADER: &str = "s_m,t_m,u_s_m,u_t_m,u_n_m";

/// Column names of the displacement-field CSV, in order.
const CSV_COLUMNS: [&str; 5] = ["s_m", "t_m", "u_s_m", "u_t_m", "u_n_m"];

/// Largest allowed deviation of an axis length from 1 and of the axes' dot product from 0.
const AXIS_TOLERANCE: f64 = 1e-4;

/// Why a scene file or displacement field could not be read, written or accepted.
#[derive(Debug, thiserror::Error)]
pub enum SceneError {
    /// Reading or writing a file failed.
    #[error("{path}: {source}")]
    Io {
        /// The file that was being read or written.
        path: PathBuf,
        /// The operating-system error.
        #[source]
        source: std::io::Error,
    },
    /// The TOML text did not parse or did not match the schema (unknown key, wrong
    /// type); the message is toml's own, with line and column.
    #[error("{origin}: {message}")]
    Toml {
        /// The file (or name) the text came from.
        origin: String,
        /// toml's message, including the line/column excerpt.
        message: String,
    },
    /// A value parsed but is out of range or inconsistent.
    #[error("{origin}: {key} {message}")]
    Invalid {
        /// The file (or name) the value came from.
        origin: String,
        /// Dotted key of the offending value, e.g. `sheet.s_axis`.
        key: String,
        /// What is wrong, e.g. `must be a unit vector (length 1.2)`.
        message: String,
    },
    /// A displacement-field CSV is malformed at a given line.
    #[error("{origin}:{line}: {}{message}", column_prefix(.column))]
    Csv {
        /// The file (or name) the text came from.
        origin: String,
        /// 1-based line number.
        line: usize,
        /// Column name when the problem is in one field.
        column: Option<String>,
        /// What is wrong.
        message: String,
    },
    /// Serialising to TOML failed (a value TOML cannot represent).
    #[error("cannot write scene as TOML: {0}")]
    Serialize(String),
}

impl SceneError {
    /// The dotted key of an [`SceneError::Invalid`] error (`None` for other kinds).
    pub fn key(&self) -> Option<&str> {
        match self {
            SceneError::Invalid { key, .. } => Some(key),
            _ => None,
        }
    }

    /// The 1-based line number of a [`SceneError::Csv`] error (`None` for other kinds).
    pub fn line(&self) -> Option<usize> {
        match self {
            SceneError::Csv { line, .. } => Some(*line),
            _ => None,
        }
    }

    fn invalid(origin: &str, key: &str, message: impl Into<String>) -> Self {
        SceneError::Invalid { origin: origin.to_string(), key: key.to_string(), message: message.into() }
    }

    fn csv(origin: &str, line: usize, column: Option<&str>, message: impl Into<String>) -> Self {
        SceneError::Csv {
            origin: origin.to_string(),
            line,
            column: column.map(str::to_string),
            message: message.into(),
        }
    }
}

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

fn column_prefix(column: &Option<String>) -> String {
    column.as_ref().map(|c| format!("column {c}: ")).unwrap_or_default()
}

fn dot(a: [f64; 3], b: [f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

fn cross(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]
}

impl SheetSpec {
    /// The sheet normal n = s_axis × t_axis (unit for a valid sheet).
    pub fn normal(&self) -> [f64; 3] {
        cross(self.s_axis, self.t_axis)
    }

    /// World position of material point (s, t) displaced by `u` (sheet frame:
    /// u_s along s_axis, u_t along t_axis, u_n along the normal).
    pub fn world_point(&self, s: f64, t: f64, u: [f64; 3]) -> [f64; 3] {
        let n = self.normal();
        let (a, b) = (s + u[0], t + u[1]);
        std::array::from_fn(|k| self.origin_m[k] + a * self.s_axis[k] + b * self.t_axis[k] + u[2] * n[k])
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
            let len = dot(axis, axis).sqrt();
            if (len - 1.0).abs() > AXIS_TOLERANCE {
                return Err(SceneError::invalid(o, key, format!("must be a unit vector (length {len})")));
            }
        }
        let d = dot(sh.s_axis, sh.t_axis);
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

    /// The sheet normal n = s_axis × t_axis.
    pub fn normal(&self) -> [f64; 3] {
        self.sheet.normal()
    }

    /// World position of material point (s, t) displaced by `u` in the sheet frame.
    pub fn world_point(&self, s: f64, t: f64, u: [f64; 3]) -> [f64; 3] {
        self.sheet.world_point(s, t, u)
    }

    /// Where the rest-offset CSV lies, given the path of this scene file (relative
    /// paths are taken from the scene file's folder); `None` without a rest offset.
    pub fn rest_offset_path(&self, scene_file: &Path) -> Option<PathBuf> {
        let rel = self.sheet.rest_offset.as_ref()?;
        let dir = scene_file.parent().unwrap_or_else(|| Path::new(""));
        Some(dir.join(rel))
    }
}

fn positive(origin: &str, key: &str, v: f64) -> Result<(), SceneError> {
    if v.is_finite() && v > 0.0 {
        Ok(())
    } else {
        Err(SceneError::invalid(origin, key, format!("must be positive and finite (found {v})")))
    }
}

fn finite_vec(origin: &str, key: &str, v: &[f64]) -> Result<(), SceneError> {
    match v.iter().position(|x| !x.is_finite()) {
        None => Ok(()),
        Some(i) => Err(SceneError::invalid(origin, key, format!("must be finite (component {i} is {})", v[i]))),
    }
}

/// A vector field on the sheet, sampled on a regular grid of nodes over
/// [0, width] × [0, height] (DESIGN §8): one (u_s, u_t, u_n) per node in the sheet frame,
/// bilinear between nodes. Used for rest-shape offsets and for deformations.
#[derive(Debug, Clone, PartialEq)]
pub struct DisplacementField {
    nx: usize,
    ny: usize,
    width: f64,
    height: f64,
    u_s: Vec<f64>,
    u_t: Vec<f64>,
    u_n: Vec<f64>,
}

/// Value of a field at a point together with its derivatives along s and t.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FieldSample {
    /// (u_s, u_t, u_n) at the point.
    pub value: [f64; 3],
    /// ∂u/∂s (each component).
    pub d_ds: [f64; 3],
    /// ∂u/∂t (each component).
    pub d_dt: [f64; 3],
}

impl DisplacementField {
    /// A zero field on an `nx` × `ny` node grid over `width` × `height` metres
    /// (at least 2 nodes per axis, positive finite extent).
    pub fn zeros(nx: usize, ny: usize, width: f64, height: f64) -> Result<Self, SceneError> {
        check_grid(nx, ny, width, height)?;
        let n = nx * ny;
        Ok(DisplacementField { nx, ny, width, height, u_s: vec![0.0; n], u_t: vec![0.0; n], u_n: vec![0.0; n] })
    }

    /// A field whose node (i, j) holds `f(s_i, t_j)`; same grid rules as
    /// [`DisplacementField::zeros`].
    pub fn from_fn(
        nx: usize,
        ny: usize,
        width: f64,
        height: f64,
        mut f: impl FnMut(f64, f64) -> [f64; 3],
    ) -> Result<Self, SceneError> {
        let mut field = Self::zeros(nx, ny, width, height)?;
        for j in 0..ny {
            let t = field.node_t(j);
            for i in 0..nx {
                let u = f(field.node_s(i), t);
                field.set_node(i, j, u);
            }
        }
        Ok(field)
    }

    /// Number of nodes along s.
    pub fn nx(&self) -> usize {
        self.nx
    }
    /// Number of nodes along t.
    pub fn ny(&self) -> usize {
        self.ny
    }
    /// Extent along s, metres.
    pub fn width(&self) -> f64 {
        self.width
    }
    /// Extent along t, metres.
    pub fn height(&self) -> f64 {
        self.height
    }
    /// u_s per node, s varying fastest.
    pub fn u_s(&self) -> &[f64] {
        &self.u_s
    }
    /// u_t per node, s varying fastest.
    pub fn u_t(&self) -> &[f64] {
        &self.u_t
    }
    /// u_n per node, s varying fastest.
    pub fn u_n(&self) -> &[f64] {
        &self.u_n
    }

    /// Material coordinate s of node column `i` (exactly `width` for the last one).
    pub fn node_s(&self, i: usize) -> f64 {
        grid_coord(i, self.nx, self.width)
    }
    /// Material coordinate t of node row `j` (exactly `height` for the last one).
    pub fn node_t(&self, j: usize) -> f64 {
        grid_coord(j, self.ny, self.height)
    }

    /// The vector at node (i, j). Panics when the node is outside the grid.
    pub fn node(&self, i: usize, j: usize) -> [f64; 3] {
        let k = self.index(i, j);
        [self.u_s[k], self.u_t[k], self.u_n[k]]
    }

    /// Sets the vector at node (i, j). Panics when the node is outside the grid.
    pub fn set_node(&mut self, i: usize, j: usize, u: [f64; 3]) {
        let k = self.index(i, j);
        self.u_s[k] = u[0];
        self.u_t[k] = u[1];
        self.u_n[k] = u[2];
    }

    fn index(&self, i: usize, j: usize) -> usize {
        assert!(i < self.nx && j < self.ny, "node ({i}, {j}) outside a {}x{} grid", self.nx, self.ny);
        j * self.nx + i
    }

    /// Checks that the field spans `width` × `height` (relative tolerance 1e-6), e.g. the
    /// sheet of the scene it is used with; errors name `origin_name`.
    pub fn check_extent(&self, width: f64, height: f64, origin_name: &str) -> Result<(), SceneError> {
        let close = |a: f64, b: f64| (a - b).abs() <= 1e-6 * a.abs().max(b.abs());
        if !close(self.width, width) {
            return Err(SceneError::invalid(
                origin_name,
                "s_m",
                format!("grid spans width {} m but the sheet is {width} m wide", self.width),
            ));
        }
        if !close(self.height, height) {
            return Err(SceneError::invalid(
                origin_name,
                "t_m",
                format!("grid spans height {} m but the sheet is {height} m high", self.height),
            ));
        }
        Ok(())
    }

    /// Bilinear interpolation at (s, t), clamped to the grid's domain.
    pub fn sample(&self, s: f64, t: f64) -> [f64; 3] {
        self.sample_with_gradient(s, t).value
    }

    /// Bilinear value and its derivatives ∂u/∂s, ∂u/∂t at (s, t). The derivative is that
    /// of the interpolant actually sampled: piecewise (per cell), and zero along an axis
    /// where (s, t) lies outside the domain (the clamped field is constant there).
    pub fn sample_with_gradient(&self, s: f64, t: f64) -> FieldSample {
        let (i, a, ds_scale) = cell_of(s, self.nx, self.width);
        let (j, b, dt_scale) = cell_of(t, self.ny, self.height);
        let k00 = j * self.nx + i;
        let (k10, k01, k11) = (k00 + 1, k00 + self.nx, k00 + self.nx + 1);
        let mut out = FieldSample { value: [0.0; 3], d_ds: [0.0; 3], d_dt: [0.0; 3] };
        for (c, comp) in [&self.u_s, &self.u_t, &self.u_n].into_iter().enumerate() {
            let (v00, v10, v01, v11) = (comp[k00], comp[k10], comp[k01], comp[k11]);
            let lo = v00 + a * (v10 - v00);
            let hi = v01 + a * (v11 - v01);
            out.value[c] = lo + b * (hi - lo);
            out.d_ds[c] = ((v10 - v00) * (1.0 - b) + (v11 - v01) * b) * ds_scale;
            out.d_dt[c] = (hi - lo) * dt_scale;
        }
        out
    }

    /// Largest |component| over all nodes (0 for a zero field).
    pub fn max_abs(&self) -> f64 {
        self.u_s.iter().chain(&self.u_t).chain(&self.u_n).fold(0.0f64, |m, v| m.max(v.abs()))
    }

    /// Reads a displacement-field CSV; errors name the file, line and column.
    pub fn load(path: impl AsRef<Path>) -> Result<Self, SceneError> {
        let path = path.as_ref();
        let text =
            std::fs::read_to_string(path).map_err(|source| SceneError::Io { path: path.to_path_buf(), source })?;
        Self::from_csv_str(&text, &path.display().to_string())
    }

    /// Writes the field as CSV to `path`.
    pub fn save(&self, path: impl AsRef<Path>) -> Result<(), SceneError> {
        let path = path.as_ref();
        std::fs::write(path, self.to_csv_string()).map_err(|source| SceneError::Io { path: path.to_path_buf(), source })
    }

    /// The CSV text: the header, then one row per node, s varying fastest. Numbers are
    /// written in Rust's shortest round-trip form, so reading them back is exact.
    pub fn to_csv_string(&self) -> String {
        use std::fmt::Write as _;
        let mut out = String::with_capacity(64 * self.nx * self.ny + 32);
        out.push_str(DISPLACEMENT_CSV_HEADER);
        out.push('\n');
        for j in 0..self.ny {
            let t = self.node_t(j);
            for i in 0..self.nx {
                let k = j * self.nx + i;
                // Writing to a String cannot fail.
                let _ = writeln!(out, "{},{},{},{},{}", self.node_s(i), t, self.u_s[k], self.u_t[k], self.u_n[k]);
            }
        }
        out
    }

    /// Parses CSV text (see [`DISPLACEMENT_CSV_HEADER`]); the grid size is inferred from
    /// the s and t columns, which must form a complete regular grid starting at (0, 0)
    /// with s varying fastest. Blank lines are skipped. `origin_name` prefixes errors.
    ///
    /// ```
    /// use selvedge_types::scene::DisplacementField;
    /// let text = "s_m,t_m,u_s_m,u_t_m,u_n_m\n0,0,0,0,0\n1,0,0,0,0\n0,2,0,0,0.02\n1,2,0,0,0.04\n";
    /// let u = DisplacementField::from_csv_str(text, "press.csv")?;
    /// assert_eq!((u.nx(), u.ny()), (2, 2));
    /// assert!((u.sample(0.5, 1.0)[2] - 0.015).abs() < 1e-12); // bilinear between nodes
    /// let bad = DisplacementField::from_csv_str("s_m,t_m,u_s_m,u_t_m,u_n_m\n0,0,0,0,x\n", "bad.csv");
    /// assert!(bad.unwrap_err().to_string().contains("bad.csv"));
    /// # Ok::<(), selvedge_types::scene::SceneError>(())
    /// ```
    pub fn from_csv_str(text: &str, origin_name: &str) -> Result<Self, SceneError> {
        let o = origin_name;
        let mut lines = text.lines().enumerate().map(|(k, l)| (k + 1, l.trim_end_matches('\r')));
        let header = loop {
            match lines.next() {
                Some((_, l)) if l.trim().is_empty() => continue,
                Some((n, l)) => break (n, l),
                None => {
                    return Err(SceneError::csv(
                        o,
                        1,
                        None,
                        format!("empty file: expected header `{DISPLACEMENT_CSV_HEADER}`"),
                    ))
                }
            }
        };
        let (hline, htext) = header;
        let names: Vec<&str> = htext.trim_start_matches('\u{feff}').split(',').map(str::trim).collect();
        if names != CSV_COLUMNS {
            let problem = match CSV_COLUMNS.iter().find(|c| !names.contains(c)) {
                Some(missing) => format!("missing column `{missing}`"),
                None => "columns out of order or extra columns".to_string(),
            };
            return Err(SceneError::csv(
                o,
                hline,
                None,
                format!("header must be exactly `{DISPLACEMENT_CSV_HEADER}` ({problem}; found `{htext}`)"),
            ));
        }

        let mut rows: Vec<(usize, [f64; 5])> = Vec::new();
        for (n, l) in lines {
            if l.trim().is_empty() {
                continue;
            }
            let fields: Vec<&str> = l.split(',').collect();
            if fields.len() != 5 {
                return Err(SceneError::csv(o, n, None, format!("expected 5 columns, found {}", fields.len())));
            }
            let mut row = [0.0; 5];
            for (c, f) in fields.iter().enumerate() {
                let f = f.trim();
                let v: f64 = f
                    .parse()
                    .map_err(|_| SceneError::csv(o, n, Some(CSV_COLUMNS[c]), format!("not a number: `{f}`")))?;
                if !v.is_finite() {
                    return Err(SceneError::csv(
                        o,
                        n,
                        Some(CSV_COLUMNS[c]),
                        format!("value must be finite (found {f})"),
                    ));
                }
                row[c] = v;
            }
            rows.push((n, row));
        }
        if rows.is_empty() {
            return Err(SceneError::csv(o, hline, None, "no data rows after the header"));
        }

        // Grid size: the first grid row is the run of rows sharing the first row's t.
        let (first_line, first) = rows[0];
        if first[0] != 0.0 || first[1] != 0.0 {
            return Err(SceneError::csv(
                o,
                first_line,
                Some(if first[0] != 0.0 { "s_m" } else { "t_m" }),
                format!("the first node must be (s, t) = (0, 0), found ({}, {})", first[0], first[1]),
            ));
        }
        let nx = rows.iter().take_while(|(_, r)| r[1] == first[1]).count();
        if nx < 2 {
            return Err(SceneError::csv(
                o,
                rows.get(1).map_or(first_line, |r| r.0),
                Some("t_m"),
                "the grid needs at least 2 nodes along s (t changes after the first row)",
            ));
        }
        if !rows.len().is_multiple_of(nx) {
            let (last_line, _) = rows[rows.len() - 1];
            return Err(SceneError::csv(
                o,
                last_line,
                None,
                format!(
                    "ragged grid: {} rows is not a multiple of the {nx} nodes in the first grid row (t = 0)",
                    rows.len()
                ),
            ));
        }
        let ny = rows.len() / nx;
        if ny < 2 {
            return Err(SceneError::csv(
                o,
                rows[rows.len() - 1].0,
                Some("t_m"),
                "the grid needs at least 2 nodes along t",
            ));
        }
        let width = rows[nx - 1].1[0];
        let height = rows[rows.len() - 1].1[1];
        if width <= 0.0 {
            return Err(SceneError::csv(
                o,
                rows[nx - 1].0,
                Some("s_m"),
                format!("grid width must be positive (found {width})"),
            ));
        }
        if height <= 0.0 {
            return Err(SceneError::csv(
                o,
                rows[rows.len() - 1].0,
                Some("t_m"),
                format!("grid height must be positive (found {height})"),
            ));
        }
        let tol_s = 1e-3 * width / (nx - 1) as f64;
        let tol_t = 1e-3 * height / (ny - 1) as f64;
        let mut field = DisplacementField::zeros(nx, ny, width, height)
            .map_err(|e| SceneError::csv(o, first_line, None, e.to_string()))?;
        for (k, (n, r)) in rows.iter().enumerate() {
            let (i, j) = (k % nx, k / nx);
            let (es, et) = (field.node_s(i), field.node_t(j));
            if (r[0] - es).abs() > tol_s {
                return Err(SceneError::csv(
                    o,
                    *n,
                    Some("s_m"),
                    format!(
                        "irregular or ragged grid: node ({i}, {j}) of a {nx}x{ny} grid should have s = {es}, found {}",
                        r[0]
                    ),
                ));
            }
            if (r[1] - et).abs() > tol_t {
                return Err(SceneError::csv(
                    o,
                    *n,
                    Some("t_m"),
                    format!(
                        "irregular or ragged grid: node ({i}, {j}) of a {nx}x{ny} grid should have t = {et}, found {}",
                        r[1]
                    ),
                ));
            }
            field.u_s[k] = r[2];
            field.u_t[k] = r[3];
            field.u_n[k] = r[4];
        }
        Ok(field)
    }
}

fn check_grid(nx: usize, ny: usize, width: f64, height: f64) -> Result<(), SceneError> {
    let o = "displacement field";
    if nx < 2 {
        return Err(SceneError::invalid(o, "nx", format!("must be at least 2 (found {nx})")));
    }
    if ny < 2 {
        return Err(SceneError::invalid(o, "ny", format!("must be at least 2 (found {ny})")));
    }
    positive(o, "width", width)?;
    positive(o, "height", height)
}

/// Coordinate of node `i` of `n` over [0, extent], exact at both ends.
fn grid_coord(i: usize, n: usize, extent: f64) -> f64 {
    if i + 1 >= n {
        extent
    } else {
        extent * i as f64 / (n - 1) as f64
    }
}

/// Cell index, fraction within the cell and d(fraction)/d(coordinate) for coordinate `x`
/// on an `n`-node grid over [0, extent]; clamped (derivative 0) outside.
fn cell_of(x: f64, n: usize, extent: f64) -> (usize, f64, f64) {
    let cells = (n - 1) as f64;
    let scale = cells / extent;
    let inside = (0.0..=extent).contains(&x);
    let g = (x.clamp(0.0, extent) * scale).clamp(0.0, cells);
    // NaN input clamps to NaN; map it to cell 0 so indices stay in range.
    let i = if g.is_nan() { 0 } else { (g.floor() as usize).min(n - 2) };
    (i, g - i as f64, if inside { scale } else { 0.0 })
}

#[cfg(test)]
mod tests {
    use super::*;

    const EXAMPLE: &str = r#"
format = "selvedge-scene/1"
[sheet]
width_m = 1.0
height_m = 1.4
origin_m = [-0.5, -0.7, 0.0]
s_axis = [1.0, 0.0, 0.0]
t_axis = [0.0, 1.0, 0.0]
band_m = 0.02
rest_offset = "rest_offset.csv"
[boundary]
s_min = "free"
s_max = "simply-supported"
t_min = "clamped"
t_max = "pinned"
[material]
preset = "silk"
young_modulus_pa = 1.0e8
poisson_ratio = 0.3
areal_density_kg_m2 = 0.06
thickness_m = 2.0e-4
bending_rigidity_n_m = 1.0e-5
damping_ratio = 0.02
[prestress]
gravity_m_s2 = [0.0, -9.81, 0.0]
tension_n_m = [0.0, 0.0]
"#;

    fn example() -> SceneSpec {
        match SceneSpec::from_toml_str(EXAMPLE, "scene.toml") {
            Ok(s) => s,
            Err(e) => panic!("example must parse: {e}"),
        }
    }

    #[test]
    fn parses_the_design_example() {
        let s = example();
        assert_eq!(s.boundary.t_max, EdgeCondition::Pinned);
        assert_eq!(s.boundary.s_max, EdgeCondition::SimplySupported);
        assert_eq!(s.boundary.t_min, EdgeCondition::Clamped);
        assert_eq!(s.boundary.s_min, EdgeCondition::Free);
        assert_eq!(s.material.preset.as_deref(), Some("silk"));
        assert_eq!(s.prestress.map(|p| p.gravity_m_s2), Some([0.0, -9.81, 0.0]));
        assert_eq!(s.normal(), [0.0, 0.0, 1.0]);
        assert_eq!(s.world_point(0.5, 0.7, [0.0; 3]), [0.0, 0.0, 0.0]);
        assert_eq!(s.world_point(0.25, 0.1, [0.01, 0.02, 0.03]), [-0.24, -0.58, 0.03]);
        assert_eq!(s.rest_offset_path(Path::new("data/scene.toml")), Some(PathBuf::from("data/rest_offset.csv")));
    }

    #[test]
    fn defaults_for_optional_tables() {
        let text = r#"
format = "selvedge-scene/1"
[sheet]
width_m = 2.0
height_m = 1.0
origin_m = [0.0, 0.0, 0.0]
s_axis = [0.0, 0.0, 1.0]
t_axis = [1.0, 0.0, 0.0]
band_m = 0.01
[prestress]
gravity_m_s2 = [0.0, 0.0, -9.81]
"#;
        let s = SceneSpec::from_toml_str(text, "mini.toml").map_err(|e| e.to_string());
        let s = s.unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(s.boundary, BoundarySpec::default());
        assert_eq!(s.material, MaterialSpec::default());
        assert_eq!(s.prestress.map(|p| p.tension_n_m), Some([0.0, 0.0]));
        assert_eq!(s.normal(), [0.0, 1.0, 0.0]);
        assert!(s.sheet.rest_offset.is_none());
    }

    #[test]
    fn toml_round_trip() {
        let s = example();
        let text = s.to_toml_string().unwrap_or_else(|e| panic!("{e}"));
        let back = SceneSpec::from_toml_str(&text, "written.toml").unwrap_or_else(|e| panic!("{e}\n{text}"));
        assert_eq!(back, s);
        assert!(text.contains("t_max = \"pinned\""), "{text}");
        assert!(text.contains("s_max = \"simply-supported\""), "{text}");
        // Without the optional parts, too.
        let mut bare = s.clone();
        bare.prestress = None;
        bare.material = MaterialSpec::default();
        bare.sheet.rest_offset = None;
        let text = bare.to_toml_string().unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(SceneSpec::from_toml_str(&text, "bare.toml").ok(), Some(bare));
    }

    fn error_of(edit: impl Fn(&str) -> String) -> SceneError {
        match SceneSpec::from_toml_str(&edit(EXAMPLE), "scene.toml") {
            Ok(_) => panic!("edited scene should be rejected"),
            Err(e) => e,
        }
    }

    #[test]
    fn every_validation_error_names_its_key() {
        let cases: &[(&str, &str, &str)] = &[
            ("format = \"selvedge-scene/1\"", "format = \"selvedge-scene/2\"", "format"),
            ("width_m = 1.0", "width_m = 0.0", "sheet.width_m"),
            ("width_m = 1.0", "width_m = -1.0", "sheet.width_m"),
            ("width_m = 1.0", "width_m = inf", "sheet.width_m"),
            ("height_m = 1.4", "height_m = nan", "sheet.height_m"),
            ("band_m = 0.02", "band_m = 0.0", "sheet.band_m"),
            ("origin_m = [-0.5, -0.7, 0.0]", "origin_m = [-0.5, nan, 0.0]", "sheet.origin_m"),
            ("s_axis = [1.0, 0.0, 0.0]", "s_axis = [1.2, 0.0, 0.0]", "sheet.s_axis"),
            ("t_axis = [0.0, 1.0, 0.0]", "t_axis = [0.0, 0.5, 0.0]", "sheet.t_axis"),
            ("t_axis = [0.0, 1.0, 0.0]", "t_axis = [0.6, 0.8, 0.0]", "sheet.t_axis"),
            ("rest_offset = \"rest_offset.csv\"", "rest_offset = \" \"", "sheet.rest_offset"),
            ("preset = \"silk\"", "preset = \"\"", "material.preset"),
            ("young_modulus_pa = 1.0e8", "young_modulus_pa = 0.0", "material.young_modulus_pa"),
            ("poisson_ratio = 0.3", "poisson_ratio = 0.5", "material.poisson_ratio"),
            ("poisson_ratio = 0.3", "poisson_ratio = -1.0", "material.poisson_ratio"),
            ("areal_density_kg_m2 = 0.06", "areal_density_kg_m2 = -0.06", "material.areal_density_kg_m2"),
            ("thickness_m = 2.0e-4", "thickness_m = 0.0", "material.thickness_m"),
            ("bending_rigidity_n_m = 1.0e-5", "bending_rigidity_n_m = -1.0", "material.bending_rigidity_n_m"),
            ("damping_ratio = 0.02", "damping_ratio = -0.1", "material.damping_ratio"),
            ("gravity_m_s2 = [0.0, -9.81, 0.0]", "gravity_m_s2 = [0.0, inf, 0.0]", "prestress.gravity_m_s2"),
            ("tension_n_m = [0.0, 0.0]", "tension_n_m = [nan, 0.0]", "prestress.tension_n_m"),
        ];
        for (from, to, key) in cases {
            assert!(EXAMPLE.contains(from), "{from}");
            let e = error_of(|t| t.replacen(from, to, 1));
            assert_eq!(e.key(), Some(*key), "{to}: {e}");
            let msg = e.to_string();
            assert!(msg.starts_with("scene.toml: "), "{msg}");
            assert!(msg.contains(key), "{msg}");
        }
        let e = error_of(|t| t.replacen("s_axis = [1.0, 0.0, 0.0]", "s_axis = [1.2, 0.0, 0.0]", 1));
        assert_eq!(e.to_string(), "scene.toml: sheet.s_axis must be a unit vector (length 1.2)");
    }

    #[test]
    fn unknown_keys_and_bad_values_keep_toml_positions() {
        let e = error_of(|t| t.replacen("band_m = 0.02", "band_m = 0.02\nbandwidth = 3", 1));
        let msg = e.to_string();
        assert!(msg.starts_with("scene.toml: "), "{msg}");
        assert!(msg.contains("bandwidth") && msg.contains("line"), "{msg}");
        let e = error_of(|t| t.replacen("t_max = \"pinned\"", "t_max = \"glued\"", 1));
        let msg = e.to_string();
        assert!(msg.contains("glued") && msg.contains("line 15"), "{msg}");
        let e = error_of(|t| t.replacen("[0.0, 0.0]", "[0.0]", 1));
        assert!(e.to_string().contains("line"), "{e}");
        let e = error_of(|t| t.replacen("[material]", "[materials]", 1));
        assert!(e.to_string().contains("materials"), "{e}");
    }

    #[test]
    fn load_names_the_file() {
        let missing = Path::new("/nonexistent/selvedge/scene.toml");
        let e = SceneSpec::load(missing).err().map(|e| e.to_string()).unwrap_or_default();
        assert!(e.contains("/nonexistent/selvedge/scene.toml"), "{e}");
        let e = DisplacementField::load("/nonexistent/field.csv").err().map(|e| e.to_string()).unwrap_or_default();
        assert!(e.contains("/nonexistent/field.csv"), "{e}");
    }

    fn field(text: &str) -> Result<DisplacementField, SceneError> {
        DisplacementField::from_csv_str(text, "field.csv")
    }

    fn bilinear_field() -> DisplacementField {
        // u is bilinear in (s, t), so its bilinear interpolant is exact.
        DisplacementField::from_fn(5, 4, 1.0, 1.5, |s, t| [1.0 + 2.0 * s - t + 0.5 * s * t, -s * t, 0.25 * t - 3.0 * s])
            .unwrap_or_else(|e| panic!("{e}"))
    }

    #[test]
    fn csv_round_trip_is_exact() {
        let f =
            DisplacementField::from_fn(7, 9, 1.0, 1.4, |s, t| [s.sin() * 1e-3, (t * 3.0).cos() * 1e-2, s * t / 3.0])
                .unwrap_or_else(|e| panic!("{e}"));
        let text = f.to_csv_string();
        assert!(text.starts_with("s_m,t_m,u_s_m,u_t_m,u_n_m\n"));
        assert_eq!(text.lines().count(), 1 + 7 * 9);
        let back = field(&text).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(back, f);
        assert_eq!((back.nx(), back.ny(), back.width(), back.height()), (7, 9, 1.0, 1.4));
        // CRLF line endings and a trailing blank line are accepted.
        let crlf = text.replace('\n', "\r\n") + "\r\n";
        assert_eq!(field(&crlf).ok(), Some(f));
    }

    #[test]
    fn bad_csv_names_line_and_column() {
        let good = bilinear_field().to_csv_string();
        let lines: Vec<&str> = good.lines().collect();
        let join = |ls: &[String]| ls.join("\n");

        // Wrong header.
        let e = field(&good.replacen("u_n_m", "u_z_m", 1)).err().map(|e| e.to_string()).unwrap_or_default();
        assert!(e.starts_with("field.csv:1: header must be exactly"), "{e}");
        assert!(e.contains("missing column `u_n_m`"), "{e}");
        let e = field(&good.replacen("s_m,t_m", "t_m,s_m", 1)).err().map(|e| e.to_string()).unwrap_or_default();
        assert!(e.starts_with("field.csv:1: header"), "{e}");

        // Missing column in a data row (line 4 = third data row).
        let mut ls: Vec<String> = lines.iter().map(|s| s.to_string()).collect();
        ls[3] = ls[3].rsplit_once(',').map(|(a, _)| a.to_string()).unwrap_or_default();
        let e = field(&join(&ls)).err().unwrap_or_else(|| panic!("must fail"));
        assert_eq!(e.line(), Some(4), "{e}");
        assert!(e.to_string().contains("expected 5 columns, found 4"), "{e}");

        // NaN and garbage values name the column.
        let mut ls: Vec<String> = lines.iter().map(|s| s.to_string()).collect();
        let cols: Vec<&str> = lines[6].split(',').collect();
        ls[6] = format!("{},{},{},NaN,{}", cols[0], cols[1], cols[2], cols[4]);
        let e = field(&join(&ls)).err().map(|e| e.to_string()).unwrap_or_default();
        assert!(e.starts_with("field.csv:7: column u_t_m: value must be finite"), "{e}");
        ls[6] = format!("{},{},abc,{},{}", cols[0], cols[1], cols[3], cols[4]);
        let e = field(&join(&ls)).err().map(|e| e.to_string()).unwrap_or_default();
        assert!(e.starts_with("field.csv:7: column u_s_m: not a number"), "{e}");

        // Ragged: one node missing from the second grid row.
        let mut ls: Vec<String> = lines.iter().map(|s| s.to_string()).collect();
        ls.remove(7);
        let e = field(&join(&ls)).err().unwrap_or_else(|| panic!("must fail"));
        assert!(e.to_string().contains("ragged"), "{e}");
        assert!(e.line().is_some(), "{e}");

        // Ragged but a multiple: a whole row too short and another too long.
        let mut ls: Vec<String> = lines.iter().map(|s| s.to_string()).collect();
        ls.remove(7);
        ls.insert(12, ls[11].clone());
        let e = field(&join(&ls)).err().unwrap_or_else(|| panic!("must fail"));
        assert!(e.to_string().contains("grid"), "{e}");
        assert_eq!(e.line(), Some(8), "{e}");

        // Irregular spacing.
        let mut ls: Vec<String> = lines.iter().map(|s| s.to_string()).collect();
        ls[2] = ls[2].replacen("0.25,", "0.3,", 1);
        let e = field(&join(&ls)).err().map(|e| e.to_string()).unwrap_or_default();
        assert!(e.starts_with("field.csv:3: column s_m: irregular"), "{e}");

        // Empty and header-only files.
        assert_eq!(field("").err().and_then(|e| e.line()), Some(1));
        assert!(field("s_m,t_m,u_s_m,u_t_m,u_n_m\n").is_err());
        // A single row along s is not a grid.
        assert!(field("s_m,t_m,u_s_m,u_t_m,u_n_m\n0,0,0,0,0\n1,0,0,0,0\n").is_err());
    }

    #[test]
    fn bilinear_sampling_is_exact_on_bilinear_functions() {
        let f = bilinear_field();
        for &(s, t) in &[(0.0, 0.0), (0.13, 0.77), (0.5, 1.5), (1.0, 0.2), (0.999, 1.234), (0.62, 0.01)] {
            let u = f.sample(s, t);
            let want = [1.0 + 2.0 * s - t + 0.5 * s * t, -s * t, 0.25 * t - 3.0 * s];
            for c in 0..3 {
                assert!((u[c] - want[c]).abs() < 1e-12, "({s}, {t}) c{c}: {} vs {}", u[c], want[c]);
            }
            let g = f.sample_with_gradient(s, t);
            let ds = [2.0 + 0.5 * t, -t, -3.0];
            let dt = [-1.0 + 0.5 * s, -s, 0.25];
            for c in 0..3 {
                assert!((g.d_ds[c] - ds[c]).abs() < 1e-9 && (g.d_dt[c] - dt[c]).abs() < 1e-9, "({s}, {t})");
            }
        }
        // Clamped outside the domain, with zero derivative across the clamp.
        assert_eq!(f.sample(-1.0, 0.5), f.sample(0.0, 0.5));
        assert_eq!(f.sample(0.3, 9.0), f.sample(0.3, 1.5));
        let g = f.sample_with_gradient(2.0, 0.5);
        assert_eq!(g.d_ds, [0.0; 3]);
        assert!(g.d_dt.iter().any(|v| *v != 0.0));
    }

    #[test]
    fn gradient_matches_finite_differences() {
        let f = DisplacementField::from_fn(9, 11, 1.0, 1.4, |s, t| {
            [(3.0 * s).sin() * t, (s - t).powi(2), (4.0 * t).cos() + s]
        })
        .unwrap_or_else(|e| panic!("{e}"));
        let h = 1e-7;
        // Points away from cell boundaries, where the piecewise derivative is continuous.
        for &(s, t) in &[(0.07, 0.05), (0.43, 0.91), (0.81, 1.33), (0.3, 0.6)] {
            let g = f.sample_with_gradient(s, t);
            let (sp, sm) = (f.sample(s + h, t), f.sample(s - h, t));
            let (tp, tm) = (f.sample(s, t + h), f.sample(s, t - h));
            for c in 0..3 {
                let fd_s = (sp[c] - sm[c]) / (2.0 * h);
                let fd_t = (tp[c] - tm[c]) / (2.0 * h);
                assert!((g.d_ds[c] - fd_s).abs() < 1e-6, "d/ds c{c} at ({s},{t}): {} vs {fd_s}", g.d_ds[c]);
                assert!((g.d_dt[c] - fd_t).abs() < 1e-6, "d/dt c{c} at ({s},{t}): {} vs {fd_t}", g.d_dt[c]);
            }
            assert_eq!(g.value, f.sample(s, t));
        }
    }

    #[test]
    fn constructors_reject_bad_grids() {
        assert_eq!(
            DisplacementField::zeros(1, 3, 1.0, 1.0).err().and_then(|e| e.key().map(String::from)),
            Some("nx".into())
        );
        assert_eq!(
            DisplacementField::zeros(3, 0, 1.0, 1.0).err().and_then(|e| e.key().map(String::from)),
            Some("ny".into())
        );
        assert!(DisplacementField::zeros(3, 3, 0.0, 1.0).is_err());
        assert!(DisplacementField::zeros(3, 3, 1.0, f64::NAN).is_err());
        let z = DisplacementField::zeros(3, 4, 1.0, 1.4).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(z.max_abs(), 0.0);
        assert!(z.check_extent(1.0, 1.4, "z.csv").is_ok());
        let e = z.check_extent(1.2, 1.4, "z.csv").err().map(|e| e.to_string()).unwrap_or_default();
        assert!(e.starts_with("z.csv: s_m"), "{e}");
    }

    #[test]
    fn csv_file_round_trip() {
        let dir = std::env::temp_dir().join(format!("selvedge-types-scene-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap_or_else(|e| panic!("{e}"));
        let f = bilinear_field();
        let p = dir.join("field.csv");
        f.save(&p).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(DisplacementField::load(&p).ok(), Some(f));
        let s = example();
        let sp = dir.join("scene.toml");
        s.save(&sp).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(SceneSpec::load(&sp).ok(), Some(s));
        let _ = std::fs::remove_dir_all(&dir);
    }
}
