//! The sheet at rest ([`RestSheet`]): the canonical geometry a trained model shows, its
//! sheet frame, and the slope bounds of its fields that decide whether the in-plane
//! solve of [`super::canonical_map`] is a contraction ([`SlopeBounds`],
//! [`InPlaneConvergence`]).

use std::path::Path;

use glam::{DMat3, DVec3};
use selvedge_types::scene::{DisplacementField, FieldSample, SceneError, SceneSpec, SheetSpec};

use super::canonical_map::SheetDeformation;

/// Why a deformation could not be set up.
#[derive(Debug, thiserror::Error)]
pub enum DeformError {
    /// Reading or validating the scene or a field failed (the message names the file).
    #[error(transparent)]
    Scene(#[from] SceneError),
    /// A field node holds NaN or an infinite value.
    #[error(
        "{origin}: node (i {i}, j {j}) at (s {s_m} m, t {t_m} m): {component} is {value}; displacements must be finite"
    )]
    NonFinite {
        /// The field's file (or name).
        origin: String,
        /// Node column.
        i: usize,
        /// Node row.
        j: usize,
        /// Material coordinate s of the node.
        s_m: f64,
        /// Material coordinate t of the node.
        t_m: f64,
        /// `u_s_m`, `u_t_m` or `u_n_m`.
        component: &'static str,
        /// The offending value.
        value: f64,
    },
    /// The sheet geometry is unusable.
    /// A deformed render needs the dataset's scene.toml and it is not there.
    #[error("{}: not found; a displacement field needs the scene description (sheet geometry) beside the dataset", .0.display())]
    MissingScene(std::path::PathBuf),
    #[error("sheet.{key} {message}")]
    Sheet {
        /// Key below `[sheet]`.
        key: &'static str,
        /// What is wrong.
        message: String,
    },
}

/// The sheet's frame: world = origin + Q · (a, b, h), Q = [s_axis | t_axis | n].
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct SheetFrame {
    origin: DVec3,
    /// World directions of s, t and the normal, as columns.
    pub(super) q: DMat3,
    q_inv: DMat3,
}

impl SheetFrame {
    fn new(sheet: &SheetSpec) -> Result<Self, DeformError> {
        let s = DVec3::from_array(sheet.s_axis);
        let t = DVec3::from_array(sheet.t_axis);
        let n = DVec3::from_array(sheet.normal());
        let q = DMat3::from_cols(s, t, n);
        let det = q.determinant();
        if !(q.is_finite() && det > 0.5) {
            return Err(DeformError::Sheet {
                key: "s_axis",
                message: format!("and sheet.t_axis must be orthonormal (frame determinant {det})"),
            });
        }
        let origin = DVec3::from_array(sheet.origin_m);
        if !origin.is_finite() {
            return Err(DeformError::Sheet { key: "origin_m", message: "must be finite".into() });
        }
        Ok(SheetFrame { origin, q, q_inv: q.inverse() })
    }

    #[inline]
    pub(super) fn sheet_of(&self, x: DVec3) -> DVec3 {
        self.q_inv * (x - self.origin)
    }

    #[inline]
    pub(super) fn world_of(&self, p: DVec3) -> DVec3 {
        self.origin + self.q * p
    }

    /// A sheet-frame matrix (e.g. F) in world axes.
    pub(super) fn matrix_to_world(&self, m: DMat3) -> DMat3 {
        self.q * m * self.q_inv
    }
}

/// Bounds on a field's partial derivatives, per component (u_s, u_t, u_n): the largest
/// node difference over the node spacing, which bounds the slope of the bilinear
/// interpolant everywhere (and of its clamped extension beyond the sheet).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct SlopeBounds {
    /// max |∂u_c/∂s|.
    pub d_ds: [f64; 3],
    /// max |∂u_c/∂t|.
    pub d_dt: [f64; 3],
}

impl SlopeBounds {
    /// The bounds of `field`.
    pub fn of(field: &DisplacementField) -> Self {
        let (nx, ny) = (field.nx(), field.ny());
        let ds = field.width() / (nx - 1) as f64;
        let dt = field.height() / (ny - 1) as f64;
        let mut out = SlopeBounds::default();
        for (c, comp) in [field.u_s(), field.u_t(), field.u_n()].into_iter().enumerate() {
            let (mut ms, mut mt) = (0.0f64, 0.0f64);
            for j in 0..ny {
                for i in 0..nx {
                    let k = j * nx + i;
                    if i + 1 < nx {
                        ms = ms.max((comp[k + 1] - comp[k]).abs());
                    }
                    if j + 1 < ny {
                        mt = mt.max((comp[k + nx] - comp[k]).abs());
                    }
                }
            }
            out.d_ds[c] = ms / ds;
            out.d_dt[c] = mt / dt;
        }
        out
    }

    pub(super) fn plus(&self, o: &SlopeBounds) -> SlopeBounds {
        SlopeBounds {
            d_ds: std::array::from_fn(|c| self.d_ds[c] + o.d_ds[c]),
            d_dt: std::array::from_fn(|c| self.d_dt[c] + o.d_dt[c]),
        }
    }

    /// A bound on the in-plane Jacobian's spectral norm (its Frobenius norm).
    pub fn in_plane_norm(&self) -> f64 {
        (self.d_ds[0].powi(2) + self.d_dt[0].powi(2) + self.d_ds[1].powi(2) + self.d_dt[1].powi(2)).sqrt()
    }
}

/// Whether the in-plane solve is guaranteed to converge for a field.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct InPlaneConvergence {
    /// Upper bound L on ‖∇w_in‖ over the sheet (w = rest offset + displacement).
    pub lipschitz_bound: f64,
    /// L < 1: the fixed-point map is a contraction, the solution is unique and found
    /// from any start.
    pub contraction: bool,
}

/// The sheet at rest: the canonical geometry a trained model shows.
#[derive(Debug, Clone, PartialEq)]
pub struct RestSheet {
    pub(super) sheet: SheetSpec,
    pub(super) frame: SheetFrame,
    rest: Option<DisplacementField>,
    pub(super) rest_in_plane: bool,
    pub(super) rest_slopes: SlopeBounds,
}

pub(super) fn zero_sample() -> FieldSample {
    FieldSample { value: [0.0; 3], d_ds: [0.0; 3], d_dt: [0.0; 3] }
}

/// Checks that every node of `field` is finite; errors name `origin` and the node.
pub fn check_finite(field: &DisplacementField, origin: &str) -> Result<(), DeformError> {
    let names = ["u_s_m", "u_t_m", "u_n_m"];
    for (c, comp) in [field.u_s(), field.u_t(), field.u_n()].into_iter().enumerate() {
        if let Some(k) = comp.iter().position(|v| !v.is_finite()) {
            let (i, j) = (k % field.nx(), k / field.nx());
            return Err(DeformError::NonFinite {
                origin: origin.to_string(),
                i,
                j,
                s_m: field.node_s(i),
                t_m: field.node_t(j),
                component: names[c],
                value: comp[k],
            });
        }
    }
    Ok(())
}

impl RestSheet {
    /// The rest sheet of `sheet`, with its rest offset (`None`: flat). The offset must
    /// span the sheet and be finite.
    pub fn new(sheet: &SheetSpec, rest: Option<DisplacementField>) -> Result<Self, DeformError> {
        for (key, v) in [("width_m", sheet.width_m), ("height_m", sheet.height_m), ("band_m", sheet.band_m)] {
            if !(v.is_finite() && v > 0.0) {
                return Err(DeformError::Sheet { key, message: format!("must be positive and finite (found {v})") });
            }
        }
        let frame = SheetFrame::new(sheet)?;
        if let Some(r) = &rest {
            r.check_extent(sheet.width_m, sheet.height_m, "rest offset")?;
            check_finite(r, "rest offset")?;
        }
        let rest_in_plane = rest.as_ref().is_some_and(|r| r.u_s().iter().chain(r.u_t()).any(|v| *v != 0.0));
        let rest_slopes = rest.as_ref().map(SlopeBounds::of).unwrap_or_default();
        Ok(RestSheet { sheet: sheet.clone(), frame, rest, rest_in_plane, rest_slopes })
    }

    /// Reads `scene.toml` and the rest-offset CSV it names (relative to its folder); errors
    /// name the file.
    pub fn from_scene_file(path: &Path) -> Result<(SceneSpec, RestSheet), DeformError> {
        let scene = SceneSpec::load(path)?;
        let rest = match scene.rest_offset_path(path) {
            Some(p) => {
                let f = DisplacementField::load(&p)?;
                f.check_extent(scene.sheet.width_m, scene.sheet.height_m, &p.display().to_string())?;
                check_finite(&f, &p.display().to_string())?;
                Some(f)
            }
            None => None,
        };
        let rest = RestSheet::new(&scene.sheet, rest)?;
        Ok((scene, rest))
    }

    /// The rest sheet of dataset folder `data` (its scene.toml and the rest offset that
    /// names) and the displacement field at `field_path`, checked to span the sheet and be
    /// finite; errors name the file at fault.
    pub fn with_field(data: &Path, field_path: &Path) -> Result<(RestSheet, DisplacementField), DeformError> {
        let scene_path = data.join("scene.toml");
        if !scene_path.is_file() {
            return Err(DeformError::MissingScene(scene_path));
        }
        let (scene, rest) = RestSheet::from_scene_file(&scene_path)?;
        let field = DisplacementField::load(field_path)?;
        let origin = field_path.display().to_string();
        field.check_extent(scene.sheet.width_m, scene.sheet.height_m, &origin)?;
        check_finite(&field, &origin)?;
        Ok((rest, field))
    }

    /// The same rest sheet with band half-thickness `band_m` (e.g. measured from the
    /// trained density, [`super::band::fit_band`]); a non-positive or non-finite band
    /// keeps the current one.
    pub fn with_band(&self, band_m: f64) -> RestSheet {
        let mut out = self.clone();
        if band_m.is_finite() && band_m > 0.0 {
            out.sheet.band_m = band_m;
        }
        out
    }

    /// The sheet geometry.
    pub fn sheet(&self) -> &SheetSpec {
        &self.sheet
    }

    /// The rest offset, if any.
    pub fn rest_offset(&self) -> Option<&DisplacementField> {
        self.rest.as_ref()
    }

    /// The sheet size the residual tolerance refers to: max(width, height).
    pub fn size(&self) -> f64 {
        self.sheet.width_m.max(self.sheet.height_m)
    }

    /// How far beyond each edge the band extends (the border strip that moves with the
    /// edge): the band half-thickness.
    pub fn edge_margin(&self) -> f64 {
        self.sheet.band_m
    }

    /// The unit world normal of the rest mid-surface at material point (s, t): the cross
    /// product of its tangents ∂P/∂s × ∂P/∂t (the sheet normal n where the rest is flat).
    /// Shading evaluates the fitted lighting here ([`crate::appearance`]).
    pub fn normal_at(&self, s: f64, t: f64) -> DVec3 {
        let r = self.rest_sample(s, t);
        let ps = DVec3::new(1.0 + r.d_ds[0], r.d_ds[1], r.d_ds[2]);
        let pt = DVec3::new(r.d_dt[0], 1.0 + r.d_dt[1], r.d_dt[2]);
        let n = self.frame.q * ps.cross(pt);
        let l = n.length();
        if l > 0.0 && l.is_finite() {
            n / l
        } else {
            self.frame.q.z_axis
        }
    }

    pub(super) fn rest_sample(&self, s: f64, t: f64) -> FieldSample {
        match &self.rest {
            Some(r) => r.sample_with_gradient(s, t),
            None => zero_sample(),
        }
    }

    pub(super) fn inside(&self, s: f64, t: f64) -> bool {
        let m = self.edge_margin();
        (-m..=self.sheet.width_m + m).contains(&s) && (-m..=self.sheet.height_m + m).contains(&t)
    }

    /// World position of canonical point (s, t, c): the rest surface point of material
    /// (s, t) moved c along the sheet normal.
    pub fn world_from_material(&self, s: f64, t: f64, c: f64) -> DVec3 {
        let r = self.rest_sample(s, t).value;
        self.frame.world_of(DVec3::new(s + r[0], t + r[1], r[2] + c))
    }

    /// The deformation of this sheet by `displacement` (sheet frame, spanning the sheet,
    /// finite); errors name `origin` (the field's file).
    pub fn deform<'a>(
        &'a self,
        displacement: &'a DisplacementField,
        origin: &str,
    ) -> Result<SheetDeformation<'a>, DeformError> {
        SheetDeformation::new(self, displacement, origin)
    }
}
