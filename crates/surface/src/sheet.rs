//! [`BakedSheet`]: a trained field as textures over the sheet's material coordinates, and
//! the shading of one point of it, seen along a ray, at rest or deformed.
//!
//! Per texel node: the height `h` of the surface along the sheet normal n̂ (the canonical
//! point P(s, t) + h·n̂, so a deformation moves it exactly as it moves the NeRF's band),
//! the optical depth τ of the fabric along n̂, and the colour as spherical harmonics of
//! the canonical view direction (the field's own basis, `selvedge_core::field::sh`).
//!
//! Seen along world direction d where the deformation gradient is F = R S: the canonical
//! direction is d_c = Rᵀ d (as the NeRF path turns it); the colour is the SH series at
//! d_c, clamped to [0, 1]; the opacity is 1 − exp(−τ / |d_c·n̂|), the Beer–Lambert law
//! through a slab (|d_c·n̂| floored at [`MIN_COS`]); a lit model's colour is reshaded at
//! the deformed normal F⁻ᵀ n_rest ([`Reshading`]) as the NeRF path reshades its samples.

use glam::{DMat3, DVec3};
use selvedge_core::appearance::{deformed_normal, Reshading, SheetLighting};
use selvedge_core::deform::{RestSheet, SheetDeformation};
use selvedge_core::field::sh::{sh_degree4, SH_COEFFS};

use crate::grid::TexelGrid;

/// |d_c·n̂| is floored here in the opacity law: a grazing ray through a slab sees at most
/// 20× its normal optical depth.
pub const MIN_COS: f64 = 0.05;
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

    /// World position of the surface at material point (s, t): at rest, or moved by
    /// `deformation` (the same map the NeRF path inverts).
    pub fn world_at(&self, s: f64, t: f64, deformation: Option<&SheetDeformation<'_>>) -> DVec3 {
        let h = self.height_at(s, t);
        match deformation {
            Some(d) => d.world_from_material(s, t, h),
            None => self.rest.world_from_material(s, t, h),
        }
    }

    /// The colour of surface point (s, t) seen along unit world direction `dir` where the
    /// deformation gradient is `gradient` (the identity at rest), reshaded by `shading`
    /// for a lit bake. Straight alpha; never NaN (a non-finite input gives transparent
    /// black).
    pub fn shade(&self, s: f64, t: f64, dir: DVec3, gradient: DMat3, shading: Option<&Reshading>) -> Rgba {
        if !(s.is_finite() && t.is_finite() && dir.is_finite() && gradient.is_finite()) {
            return [0.0; 4];
        }
        let dir_c = if gradient == DMat3::IDENTITY {
            dir
        } else {
            let r = selvedge_core::deform::polar_decomposition(gradient).map_or(DMat3::IDENTITY, |p| p.rotation);
            r.transpose() * dir
        };
        let b = self.grid.bilinear(s, t);
        let m = self.coefficients();
        let mut basis = [0f32; SH_COEFFS];
        sh_degree4(dir_c.as_vec3().to_array(), &mut basis);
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
        let cos = dir_c.dot(normal).abs().max(MIN_COS);
        let alpha = 1.0 - (-tau / cos).exp();
        let mut out = rgb.map(|v| v.clamp(0.0, 1.0) as f32);
        if let Some(r) = shading {
            let n_rest = self.rest.normal_at(s, t);
            let n_now = deformed_normal(gradient, n_rest);
            out = Reshading::apply(out, r.factor(n_rest, dir_c, n_now, dir));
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
