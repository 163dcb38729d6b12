//! Volume rendering (paper eqs. 4–5): C = Σ T_i (1 − exp(−σ_i δ_i)) c_i with
//! T_i = exp(−Σ_{j<i} σ_j δ_j), early termination once T < [`MIN_TRANSMITTANCE`], the rest
//! of the ray showing the background. Its exact backward pass, and the CPU reference
//! renderer of a whole view, static ([`NerfModel::render_view`]) or deformed
//! ([`NerfModel::render_deformed`], [`NerfModel::render_state`]; see [`crate::deform`]).

use crate::camera::{Camera, Ray};
use crate::deform::{canonical_dir, DeformError, DeformedSampler, MapStats, RestSheet};
use crate::field::FieldBatch;
use crate::model::NerfModel;
use crate::sampler::{walk_lattice, LatticePoint, RaySample};
use rayon::prelude::*;
use selvedge_types::DeformationState;

/// Transmittance below which a ray stops (nothing behind can change the pixel by more
/// than this fraction).
pub const MIN_TRANSMITTANCE: f32 = 1e-4;

/// One ray's composite.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Composite {
    /// Colour including the background seen through the remaining transmittance.
    pub rgb: [f32; 3],
    /// Accumulated opacity Σ w_i.
    pub opacity: f32,
    /// Samples that contributed before early termination.
    pub used: usize,
}

/// Composites samples of constant spacing `dt` (σ and rgb per sample) over background
/// `bg`.
pub fn composite(sigma: &[f32], rgb: &[f32], dt: f32, bg: [f32; 3]) -> Composite {
    let mut t = 1.0f32;
    let mut c = [0f32; 3];
    let mut used = 0;
    for (i, s) in sigma.iter().enumerate() {
        if t < MIN_TRANSMITTANCE {
            break;
        }
        let alpha = 1.0 - (-s * dt).exp();
        let w = t * alpha;
        for k in 0..3 {
            c[k] += w * rgb[3 * i + k];
        }
        t *= 1.0 - alpha;
        used = i + 1;
    }
    for k in 0..3 {
        c[k] += t * bg[k];
    }
    Composite { rgb: c, opacity: 1.0 - t, used }
}

/// Backward of [`composite`]: given dL/dC (`d_rgb_out`), writes dL/dσ and dL/dc per
/// sample (zero past early termination). With τ_k = σ_k δ:
/// dC/dτ_k = T_{k+1} c_k − (C − Σ_{i≤k} w_i c_i), where C includes the background.
pub fn composite_backward(
    sigma: &[f32],
    rgb: &[f32],
    dt: f32,
    out: &Composite,
    d_rgb_out: [f32; 3],
    d_sigma: &mut [f32],
    d_rgb: &mut [f32],
) {
    let mut t = 1.0f32;
    let mut acc = [0f32; 3];
    for i in 0..sigma.len() {
        if i >= out.used {
            d_sigma[i] = 0.0;
            d_rgb[3 * i..3 * i + 3].fill(0.0);
            continue;
        }
        let alpha = 1.0 - (-sigma[i] * dt).exp();
        let w = t * alpha;
        let t_next = t * (1.0 - alpha);
        let mut dtau = 0.0;
        for k in 0..3 {
            let c = rgb[3 * i + k];
            acc[k] += w * c;
            dtau += d_rgb_out[k] * (t_next * c - (out.rgb[k] - acc[k]));
            d_rgb[3 * i + k] = d_rgb_out[k] * w;
        }
        d_sigma[i] = dtau * dt;
        t = t_next;
    }
}

/// Settings of the CPU renderer.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RenderOptions {
    /// Samples evaluated per ray per round (rays of a tile advance together).
    pub samples_per_round: usize,
    /// Samples whose compositing weight is below this skip the colour network.
    pub min_weight: f32,
}

impl Default for RenderOptions {
    fn default() -> Self {
        RenderOptions { samples_per_round: 16, min_weight: 1e-5 }
    }
}

/// A rendered view: straight-alpha RGBA and expected depth per pixel, plus counts.
#[derive(Debug, Clone, PartialEq)]
pub struct RenderedView {
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
    /// RGBA, straight alpha, row-major from the top-left, 4 floats per pixel.
    pub rgba: Vec<f32>,
    /// Expected ray distance of the visible surface (0 where nothing was hit).
    pub depth: Vec<f32>,
    /// Density evaluations over all rays.
    pub density_samples: u64,
    /// Colour evaluations over all rays.
    pub colour_samples: u64,
}

impl RenderedView {
    /// Mean density samples per pixel.
    pub fn samples_per_ray(&self) -> f64 {
        self.density_samples as f64 / (self.width as f64 * self.height as f64).max(1.0)
    }
}

/// Per-thread scratch for rendering a tile.
#[derive(Default)]
struct TileScratch {
    batch: FieldBatch,
    candidates: Vec<RaySample>,
    gradients: Vec<glam::DMat3>,
    sample_index: Vec<u32>,
    stats: MapStats,
    ranges: Vec<(usize, usize)>,
    cursor: Vec<usize>,
    trans: Vec<f32>,
    acc: Vec<[f32; 5]>,
    owner: Vec<u32>,
    sample_t: Vec<f32>,
    weights: Vec<f32>,
    keep: Vec<u32>,
}

/// A view of a deformed scene with the tally of how its samples were mapped.
#[derive(Debug, Clone, PartialEq)]
pub struct DeformedView {
    /// The rendered view.
    pub view: RenderedView,
    /// How the samples in cells near the fabric were mapped.
    pub stats: MapStats,
}

/// Where a tile's samples come from.
#[derive(Clone, Copy)]
enum Sampling<'a> {
    /// The canonical scene as trained.
    Static,
    /// The scene deformed: samples mapped to the canonical scene.
    Deformed(&'a DeformedSampler<'a>),
}

const TILE: usize = 128;

impl NerfModel {
    /// Renders a camera view on the CPU (the reference renderer).
    pub fn render_view(&self, camera: &Camera, opts: &RenderOptions) -> RenderedView {
        self.render_tiles(camera, opts, Sampling::Static).0
    }

    /// A deformation prepared for rendering with this model's occupancy grid (reuse it for
    /// every view of the same deformation).
    pub fn deformed_sampler<'a>(&'a self, map: &'a crate::deform::SheetDeformation<'a>) -> DeformedSampler<'a> {
        DeformedSampler::new(map, &self.occupancy)
    }

    /// Renders a camera view of the scene deformed as `sampler` says (made by
    /// [`NerfModel::deformed_sampler`] from this model). A zero displacement renders the
    /// same image as [`NerfModel::render_view`].
    pub fn render_deformed(
        &self,
        camera: &Camera,
        sampler: &DeformedSampler<'_>,
        opts: &RenderOptions,
    ) -> DeformedView {
        let (view, stats) = self.render_tiles(camera, opts, Sampling::Deformed(sampler));
        DeformedView { view, stats }
    }

    /// Renders a camera view of `rest` deformed by `state`'s displacement (the whole view;
    /// the dirty region is for ray caches). Errors when the field does not fit the sheet or
    /// is not finite.
    pub fn render_state(
        &self,
        camera: &Camera,
        rest: &RestSheet,
        state: &DeformationState,
        opts: &RenderOptions,
    ) -> Result<DeformedView, DeformError> {
        let map = rest.deform(&state.displacement, "deformation state")?;
        let sampler = self.deformed_sampler(&map);
        Ok(self.render_deformed(camera, &sampler, opts))
    }

    fn render_tiles(&self, camera: &Camera, opts: &RenderOptions, sampling: Sampling<'_>) -> (RenderedView, MapStats) {
        let (w, h) = (camera.width as usize, camera.height as usize);
        let n = w * h;
        let mut rgba = vec![0f32; n * 4];
        let mut depth = vec![0f32; n];
        let counts: Vec<(u64, u64, MapStats)> = rgba
            .par_chunks_mut(TILE * 4)
            .zip(depth.par_chunks_mut(TILE))
            .enumerate()
            .map_init(TileScratch::default, |s, (tile, (px, dp))| {
                let first = tile * TILE;
                let pixels: Vec<(u32, u32)> =
                    (first..first + dp.len()).map(|p| ((p % w) as u32, (p / w) as u32)).collect();
                s.stats = MapStats::default();
                let (ds, cs) = self.render_pixels(camera, &pixels, opts, sampling, s, px, dp);
                (ds, cs, s.stats)
            })
            .collect();
        let mut stats = MapStats::default();
        let (mut ds, mut cs) = (0, 0);
        for (d, c, st) in &counts {
            ds += d;
            cs += c;
            stats.merge(st);
        }
        let view = RenderedView {
            width: camera.width,
            height: camera.height,
            rgba,
            depth,
            density_samples: ds,
            colour_samples: cs,
        };
        (view, stats)
    }

    /// Appends `ray`'s samples to `s.candidates`.
    fn sample_ray(&self, ray: &Ray, sampling: Sampling<'_>, s: &mut TileScratch) {
        let params = self.march_params();
        match sampling {
            Sampling::Static => {
                let grid = &self.occupancy;
                walk_lattice(ray, grid, params, 0.5, |t, p, c| {
                    if grid.is_occupied_index(grid.index(c)) {
                        s.candidates.push(RaySample::plain(t, p, ray.dir));
                        LatticePoint::Sampled
                    } else {
                        LatticePoint::EmptyCell
                    }
                });
            }
            Sampling::Deformed(d) => {
                d.march(ray, params, 0.5, &mut s.candidates, &mut s.gradients, &mut s.stats);
            }
        }
    }

    /// Renders the given pixels of `camera` into `rgba` (4 per pixel) and `depth`.
    #[allow(clippy::too_many_arguments)]
    fn render_pixels(
        &self,
        camera: &Camera,
        pixels: &[(u32, u32)],
        opts: &RenderOptions,
        sampling: Sampling<'_>,
        s: &mut TileScratch,
        rgba: &mut [f32],
        depth: &mut [f32],
    ) -> (u64, u64) {
        let params = self.march_params();
        s.candidates.clear();
        s.gradients.clear();
        s.ranges.clear();
        let rays: Vec<_> = pixels.iter().map(|&(i, j)| camera.pixel_ray(i, j)).collect();
        for ray in &rays {
            let start = s.candidates.len();
            self.sample_ray(ray, sampling, s);
            s.ranges.push((start, s.candidates.len()));
        }
        let nr = rays.len();
        s.cursor.clear();
        s.cursor.extend(s.ranges.iter().map(|r| r.0));
        s.trans.clear();
        s.trans.resize(nr, 1.0);
        s.acc.clear();
        s.acc.resize(nr, [0.0; 5]); // r, g, b, opacity, depth
        let dt = params.step;
        let mut density_samples = 0u64;
        let mut colour_samples = 0u64;
        loop {
            s.batch.clear();
            s.owner.clear();
            s.sample_t.clear();
            s.sample_index.clear();
            for r in 0..nr {
                if s.trans[r] < MIN_TRANSMITTANCE {
                    continue;
                }
                let end = s.ranges[r].1.min(s.cursor[r] + opts.samples_per_round);
                for c in s.cursor[r]..end {
                    let smp = s.candidates[c];
                    s.batch.positions.push(self.cube.to_unit(smp.position));
                    s.batch.dirs.push(smp.dir.to_array());
                    s.owner.push(r as u32);
                    s.sample_t.push(smp.t);
                    s.sample_index.push(c as u32);
                }
                s.cursor[r] = end;
            }
            if s.batch.is_empty() {
                break;
            }
            density_samples += s.batch.len() as u64;
            self.field.forward_density(&mut s.batch);
            // Weights in ray order (samples of one ray are contiguous and in order).
            s.weights.clear();
            s.keep.clear();
            for (k, &o) in s.owner.iter().enumerate() {
                let r = o as usize;
                let tr = s.trans[r];
                if tr < MIN_TRANSMITTANCE {
                    s.weights.push(0.0);
                    continue;
                }
                let alpha = 1.0 - (-s.batch.sigma[k] * dt).exp();
                let wgt = tr * alpha;
                s.trans[r] = tr * (1.0 - alpha);
                s.weights.push(wgt);
                if wgt > opts.min_weight {
                    s.keep.push(k as u32);
                }
            }
            if !s.keep.is_empty() {
                colour_samples += s.keep.len() as u64;
                let keep = std::mem::take(&mut s.keep);
                if !s.gradients.is_empty() {
                    // Deformed samples see their view direction turned into the canonical
                    // frame; only those whose colour counts pay for the polar decomposition.
                    for &k in &keep {
                        let smp = &s.candidates[s.sample_index[k as usize] as usize];
                        if smp.gradient != RaySample::NO_GRADIENT {
                            s.batch.dirs[k as usize] = canonical_dir(smp, &s.gradients).to_array();
                        }
                    }
                }
                self.field.forward_colour_subset(&mut s.batch, &keep);
                for (j, &k) in keep.iter().enumerate() {
                    let k = k as usize;
                    let r = s.owner[k] as usize;
                    let wgt = s.weights[k];
                    let a = &mut s.acc[r];
                    for c in 0..3 {
                        a[c] += wgt * s.batch.rgb[3 * j + c];
                    }
                    a[3] += wgt;
                    let t = s.sample_t[k];
                    a[4] += wgt * t;
                }
                s.keep = keep;
            }
        }
        for r in 0..nr {
            let a = s.acc[r];
            let op = a[3];
            let px = &mut rgba[4 * r..4 * r + 4];
            if op > 1e-6 {
                for c in 0..3 {
                    px[c] = (a[c] / op).clamp(0.0, 1.0);
                }
                depth[r] = a[4] / op;
            }
            px[3] = op.clamp(0.0, 1.0);
        }
        (density_samples, colour_samples)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn loss(sigma: &[f32], rgb: &[f32], dt: f32, bg: [f32; 3], up: [f32; 3]) -> f64 {
        let c = composite(sigma, rgb, dt, bg);
        (0..3).map(|k| c.rgb[k] as f64 * up[k] as f64).sum()
    }

    #[test]
    fn compositing_gradient_matches_finite_differences() {
        let sigma = [0.5f32, 3.0, 0.2, 8.0, 1.0];
        let rgb = [0.1f32, 0.2, 0.3, 0.9, 0.5, 0.1, 0.4, 0.4, 0.4, 0.7, 0.8, 0.2, 0.3, 0.6, 0.9];
        let (dt, bg, up) = (0.1, [0.2, 0.7, 0.4], [0.6, -1.1, 0.8]);
        let out = composite(&sigma, &rgb, dt, bg);
        assert_eq!(out.used, 5);
        let mut ds = [0f32; 5];
        let mut dc = [0f32; 15];
        composite_backward(&sigma, &rgb, dt, &out, up, &mut ds, &mut dc);
        let h = 1e-3f32;
        for i in 0..5 {
            let (mut p, mut m) = (sigma, sigma);
            p[i] += h;
            m[i] -= h;
            let fd = (loss(&p, &rgb, dt, bg, up) - loss(&m, &rgb, dt, bg, up)) / (2.0 * h as f64);
            assert!((fd - ds[i] as f64).abs() < 1e-3, "sigma {i}: fd {fd} vs {}", ds[i]);
        }
        for i in 0..15 {
            let (mut p, mut m) = (rgb, rgb);
            p[i] += h;
            m[i] -= h;
            let fd = (loss(&sigma, &p, dt, bg, up) - loss(&sigma, &m, dt, bg, up)) / (2.0 * h as f64);
            assert!((fd - dc[i] as f64).abs() < 1e-3, "rgb {i}: fd {fd} vs {}", dc[i]);
        }
    }

    #[test]
    fn saturated_and_vanishing_density_are_stable() {
        let rgb = [0.5f32; 9];
        // Saturated: the first sample is opaque, the rest terminate early.
        let s = [1e30f32, 1e30, 1e30];
        let out = composite(&s, &rgb, 0.01, [1.0; 3]);
        assert_eq!(out.used, 1);
        assert!((out.opacity - 1.0).abs() < 1e-6);
        let mut ds = [9f32; 3];
        let mut dc = [9f32; 9];
        composite_backward(&s, &rgb, 0.01, &out, [1.0; 3], &mut ds, &mut dc);
        assert!(ds.iter().chain(&dc).all(|v| v.is_finite()));
        assert_eq!(ds[1], 0.0, "terminated samples get no gradient");
        // Vanishing: only background.
        let out = composite(&[0.0; 3], &rgb, 0.01, [0.25, 0.5, 0.75]);
        assert_eq!(out.rgb, [0.25, 0.5, 0.75]);
        assert_eq!(out.opacity, 0.0);
        // Empty ray.
        let out = composite(&[], &[], 0.01, [0.1, 0.2, 0.3]);
        assert_eq!(out.rgb, [0.1, 0.2, 0.3]);
    }
}
