//! [`BakedSheet`]: a trained field as textures over the sheet's material coordinates, and
//! the shading of one point of it, seen along a ray, at rest or deformed.
//!
//! Per texel node: the height `h` of the surface along the sheet normal n̂ (the canonical
//! point P(s, t) + h·n̂, so a deformation moves it exactly as it moves the NeRF's band),
//! the optical depth τ of the fabric along n̂, and the colour as spherical harmonics of
//! the canonical view direction (the field's own basis, `selvedge_core::field::sh`).
//!
//! Seen along world direction d where the deformation gradient is F = R S: the canonical
//! direction is d_c = Rᵀ d (as the NeRF path turns it; the mesh keeps R and the normals
//! per node and interpolates them across a triangle, as the GPU's vertex stage does); the colour is the SH series at
//! d_c, clamped to [0, 1]; the opacity is 1 − exp(−τ / |d_c·n̂|), the Beer–Lambert law
//! through a slab (|d_c·n̂| floored at [`MIN_COS`]); a lit model's colour is reshaded at
//! the deformed normal F⁻ᵀ n_rest ([`Reshading`]) as the NeRF path reshades its samples.

use glam::{DMat3, DVec2, DVec3};
use selvedge_core::appearance::{deformed_normal, Reshading, SheetLighting};
use selvedge_core::deform::RestSheet;
use selvedge_core::field::sh::{sh_degree4, SH_COEFFS};

use crate::grid::TexelGrid;

/// |d_c·n̂| is floored here in the opacity law: a grazing ray through a slab sees at most
/// 20× its normal optical depth.
pub const MIN_COS: f64 = 0.05;
/// Longest parallax step, texels (a grazing ray's step is clamped, not extrapolated).
pub const MAX_PARALLAX_TEXELS: f64 = 4.0;
/// Floor of |d_c·n̂| in the parallax step: near grazing the step would amplify any
/// error in the height or the direction twentyfold; it is held at four times the gap.
pub const PARALLAX_MIN_COS: f64 = 0.25;
/// Highest SH degree a bake may hold (the field's view encoding: 16 coefficients).
pub const MAX_SH_DEGREE: u32 = 3;

/// Number of SH coefficients of degree `d` (bands 0..=d).
pub fn sh_coefficients(degree: u32) -> usize {
    ((degree + 1) * (degree + 1)) as usize
}

/// A trained radiance field baked onto the fabric's surface.
#[derive(Debug, Clone, PartialEq)]
pub struct BakedSheet {
    /// The rest sheet the textures lie on (its band is the one the bake measured).
    pub rest: RestSheet,
    /// The texel lattice.
    pub grid: TexelGrid,
    /// SH degree of the colour (0..=[`MAX_SH_DEGREE`]).
    pub sh_degree: u32,
    /// Height of the surface along n̂ from the rest mid-surface, metres, per node.
    pub height: Vec<f32>,
    /// Optical depth along n̂ per node (opacity 1 − e^−τ seen head-on).
    pub tau: Vec<f32>,
    /// Colour SH coefficients: node k, coefficient m, channel c at `k·3M + 3m + c`
    /// (M = [`BakedSheet::coefficients`]).
    pub colour: Vec<f32>,
    /// A lit model's fitted lighting (the colour is then reshaded at the deformed normal).
    pub lighting: Option<SheetLighting>,
}

/// The orientation of one mesh node ([`BakedSheet::frame_at`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NodeFrame {
    /// R of F = R S (the identity where F is).
    pub rotation: DMat3,
    /// The rest normal (world).
    pub n_rest: DVec3,
    /// The deformed normal F⁻ᵀ n_rest (= `n_rest` where F = I).
    pub n_now: DVec3,
    /// Whether F ≠ I here.
    pub moved: bool,
}

/// One point of the sheet as a ray sees it: material coordinates, the world and the
/// canonical view directions, the rest and deformed normals.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SurfacePoint {
    /// Material s.
    pub s: f64,
    /// Material t.
    pub t: f64,
    /// Unit world view direction.
    pub dir: DVec3,
    /// The view direction in the canonical frame (Rᵀ d; `dir` at rest).
    pub dir_c: DVec3,
    /// The rest normal.
    pub n_rest: DVec3,
    /// The deformed normal.
    pub n_now: DVec3,
}

/// One shaded point: straight-alpha colour.
pub type Rgba = [f32; 4];

impl BakedSheet {
    /// SH coefficients per channel.
    pub fn coefficients(&self) -> usize {
        sh_coefficients(self.sh_degree)
    }

    /// Checks that every texture matches the grid and holds finite values; the error
    /// names the texture and the first bad node.
    pub fn check(&self) -> Result<(), String> {
        self.grid.check()?;
        if self.sh_degree > MAX_SH_DEGREE {
            return Err(format!("sh_degree {} is above the largest supported, {MAX_SH_DEGREE}", self.sh_degree));
        }
        let n = self.grid.len();
        for (name, v, per) in
            [("height", &self.height, 1), ("tau", &self.tau, 1), ("colour", &self.colour, 3 * self.coefficients())]
        {
            if v.len() != n * per {
                return Err(format!("texture {name} holds {} values; the {} nodes need {}", v.len(), n, n * per));
            }
            if let Some(k) = v.iter().position(|x| !x.is_finite()) {
                return Err(format!("texture {name}: value {k} (node {}) is {}", k / per, v[k]));
            }
        }
        if let Some(k) = self.tau.iter().position(|x| *x < 0.0) {
            return Err(format!("texture tau: node {k} is negative ({})", self.tau[k]));
        }
        Ok(())
    }

    /// The surface height at (s, t), bilinear.
    pub fn height_at(&self, s: f64, t: f64) -> f64 {
        let b = self.grid.bilinear(s, t);
        (0..4).map(|k| b.weights[k] * f64::from(self.height[b.nodes[k]])).sum()
    }

    /// `p` moved along its ray from the mesh, which passes at height `mesh_height` there,
    /// to the baked height: one parallax step in the canonical frame, (s, t) shifted by
    /// (h(s, t) − h_mesh)·(d_s, d_t)/d_n (|d_n| floored at [`PARALLAX_MIN_COS`]), at most
    /// [`MAX_PARALLAX_TEXELS`] texels. A coarse
    /// mesh so shows each texel where the bake put it (its colour was fitted there).
    pub fn parallax(&self, p: SurfacePoint, mesh_height: f64) -> SurfacePoint {
        let spec = self.rest.sheet();
        let (a, b, n) = (DVec3::from(spec.s_axis), DVec3::from(spec.t_axis), DVec3::from(spec.normal()));
        let (ds, dt, dn) = (p.dir_c.dot(a), p.dir_c.dot(b), p.dir_c.dot(n));
        let dh = self.height_at(p.s, p.t) - mesh_height;
        // Along the ray by δ = Δh / d_n (the height changes by δ·d_n).
        let step = if dn == 0.0 { 0.0 } else { dh * dn.signum() / dn.abs().max(PARALLAX_MIN_COS) };
        let [gs, gt] = self.grid.spacing();
        let limit = MAX_PARALLAX_TEXELS * gs.min(gt);
        let shift = DVec2::new(ds, dt) * step;
        let shift = if shift.length() > limit { shift * (limit / shift.length()) } else { shift };
        if !shift.is_finite() {
            return p;
        }
        SurfacePoint { s: p.s + shift.x, t: p.t + shift.y, ..p }
    }

    /// How the sheet is oriented at material point (s, t) where the deformation gradient
    /// is `gradient` (the identity at rest): the rotation of F = R S, the rest normal and
    /// the deformed normal F⁻ᵀ n_rest. The mesh keeps one per node.
    pub fn frame_at(&self, s: f64, t: f64, gradient: DMat3) -> NodeFrame {
        let n_rest = self.rest.normal_at(s, t);
        if gradient == DMat3::IDENTITY || !gradient.is_finite() {
            return NodeFrame { rotation: DMat3::IDENTITY, n_rest, n_now: n_rest, moved: false };
        }
        let rotation = selvedge_core::deform::polar_decomposition(gradient).map_or(DMat3::IDENTITY, |p| p.rotation);
        NodeFrame { rotation, n_rest, n_now: deformed_normal(gradient, n_rest), moved: true }
    }

    /// The colour of surface point `p`, reshaded by `shading` for a lit bake. Straight
    /// alpha; never NaN (a non-finite input gives transparent black).
    pub fn shade(&self, p: &SurfacePoint, shading: Option<&Reshading>) -> Rgba {
        let finite = p.dir.is_finite() && p.dir_c.is_finite() && p.n_rest.is_finite() && p.n_now.is_finite();
        if !(p.s.is_finite() && p.t.is_finite() && finite) {
            return [0.0; 4];
        }
        let b = self.grid.bilinear(p.s, p.t);
        let m = self.coefficients();
        let mut basis = [0f32; SH_COEFFS];
        sh_degree4(p.dir_c.as_vec3().to_array(), &mut basis);
        let (mut rgb, mut tau) = ([0f64; 3], 0f64);
        for (node, w) in b.nodes.into_iter().zip(b.weights) {
            if w == 0.0 {
                continue;
            }
            tau += w * f64::from(self.tau[node]);
            let c = &self.colour[node * 3 * m..(node + 1) * 3 * m];
            for (k, y) in basis[..m].iter().enumerate() {
                for ch in 0..3 {
                    rgb[ch] += w * f64::from(c[3 * k + ch] * y);
                }
            }
        }
        let normal = DVec3::from(self.rest.sheet().normal());
        let cos = p.dir_c.dot(normal).abs().max(MIN_COS);
        let alpha = 1.0 - (-tau / cos).exp();
        // A non-finite texel (only reachable in memory: files are checked) shows black.
        let mut out = rgb.map(|v| if v.is_finite() { v.clamp(0.0, 1.0) as f32 } else { 0.0 });
        if let Some(r) = shading {
            out = Reshading::apply(out, r.factor(p.n_rest, p.dir_c, p.n_now, p.dir));
        }
        let alpha = if alpha.is_finite() { alpha.clamp(0.0, 1.0) as f32 } else { 0.0 };
        [out[0], out[1], out[2], alpha]
    }

    /// How a lit bake is shaded under `shown` lighting (its fitted one when `None`);
    /// `None` for a radiance bake.
    pub fn reshading(&self, shown: Option<SheetLighting>) -> Option<Reshading> {
        let fitted = self.lighting?;
        Some(match shown {
            Some(s) => Reshading::relit(fitted, s),
            None => Reshading::new(fitted),
        })
    }
}
