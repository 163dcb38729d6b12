//! Volume rendering (paper eqs. 4–5): C = Σ T_i (1 − exp(−σ_i δ_i)) c_i with
//! T_i = exp(−Σ_{j<i} σ_j δ_j), early termination once T < [`MIN_TRANSMITTANCE`], the rest
//! of the ray showing the background. Its exact backward pass, and the CPU reference
//! renderer of a whole view, static ([`NerfModel::render_view`]) or deformed
//! ([`NerfModel::render_deformed`], [`NerfModel::render_state`]; see [`crate::deform`]).
//! [`NerfModel::render_jobs`] renders a chosen set of rays, each over its whole length or
//! only inside a distance range, and reports per ray what a ray cache keeps
//! ([`RayJob`] → [`RayRecord`]; the contract the GPU renderer implements too).

use crate::deform::{canonical_dir, DeformError, DeformedSampler, MapStats, RestSheet};
use crate::field::FieldBatch;
use crate::model::NerfModel;
use crate::sampler::{walk_lattice, LatticePoint, RaySample};
use rayon::prelude::*;
use selvedge_types::camera::{Camera, Ray};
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

/// Compositing weight above which a sample belongs to a ray's key interval
/// ([`RayRecord::interval`]): samples below it change the pixel by less than this each.
pub const KEY_WEIGHT: f32 = 1e-3;

/// One ray for [`NerfModel::render_jobs`]: a pixel of the camera, marched over its whole
/// length or only inside a distance range (a ray cache's local repair).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RayJob {
    /// Pixel index `row · width + column` (a pixel outside the image gives an empty record).
    pub pixel: u32,
    /// `None`: the whole ray, exactly as [`NerfModel::render_view`] marches it.
    /// `Some((a, b))`: only the lattice points with a ≤ t ≤ b, on the same lattice
    /// t = (k + ½)·step, so a repaired pixel evaluates exactly the points a full march
    /// takes inside the range (the `max_samples` cap counts from the ray's start here and
    /// from the range's start on the GPU; it only binds for rays longer than the box's
    /// diagonal). A NaN bound leaves that side open; a > b marches nothing, a = b at most
    /// the one point at t = a.
    pub t_range: Option<(f32, f32)>,
}

impl RayJob {
    /// The whole ray of `pixel`.
    pub fn full(pixel: u32) -> Self {
        RayJob { pixel, t_range: None }
    }

    /// The part a ≤ t ≤ b of `pixel`'s ray.
    pub fn ranged(pixel: u32, a: f32, b: f32) -> Self {
        RayJob { pixel, t_range: Some((a, b)) }
    }
}

/// What one marched ray gives: the pixel, and the key samples a ray cache keeps to
/// predict the next frame. Plain data (the GPU renderer fills the same record).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct RayRecord {
    /// Straight-alpha RGBA, as [`RenderedView::rgba`] holds it.
    pub rgba: [f32; 4],
    /// Expected ray distance of the visible surface (0 where nothing was hit).
    pub depth: f32,
    /// First and last t of the samples whose weight exceeded [`KEY_WEIGHT`]; [0, 0] when
    /// none did (the ray hit nothing).
    pub interval: [f32; 2],
    /// origin + dir · depth: the visible surface point in the world.
    pub key_world: [f32; 3],
    /// The canonical (field) position of the sample with the largest weight: where the
    /// hash grid was read (the world point itself in a static scene); `key_world` when no
    /// sample was evaluated.
    pub key_canonical: [f32; 3],
    /// Density evaluations of this ray.
    pub samples: u32,
}

impl RayRecord {
    /// Whether some sample's weight exceeded [`KEY_WEIGHT`] (the ray saw a surface).
    pub fn is_hit(&self) -> bool {
        self.interval[1] > 0.0
    }
}

/// Per-ray tally of the key samples while a tile is composited.
#[derive(Debug, Clone, Copy)]
struct KeyTrack {
    first: f32,
    last: f32,
    best_weight: f32,
    best: u32,
    samples: u32,
}

impl Default for KeyTrack {
    fn default() -> Self {
        KeyTrack { first: f32::INFINITY, last: 0.0, best_weight: 0.0, best: u32::MAX, samples: 0 }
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
    rays: Vec<(Ray, Option<(f32, f32)>)>,
    keys: Vec<KeyTrack>,
    rgba: Vec<f32>,
    depth: Vec<f32>,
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

    /// Renders the rays of `jobs` (pixels of `camera`, each whole or inside a distance
    /// range) of the static scene (`sampling` None) or of the scene deformed as `sampling`
    /// says, with the batched machinery of [`NerfModel::render_view`] (rayon over chunks of
    /// jobs). Returns one [`RayRecord`] per job, in order, and the density and colour
    /// evaluations. A full-range job gives bit for bit the pixel `render_view` (or
    /// [`NerfModel::render_deformed`]) gives.
    pub fn render_jobs(
        &self,
        camera: &Camera,
        jobs: &[RayJob],
        sampling: Option<&DeformedSampler<'_>>,
        opts: &RenderOptions,
    ) -> (Vec<RayRecord>, u64, u64) {
        let sampling = match sampling {
            Some(d) => Sampling::Deformed(d),
            None => Sampling::Static,
        };
        let n = camera.width as usize * camera.height as usize;
        let w = camera.width.max(1);
        let nowhere = Ray { origin: glam::Vec3::NAN, dir: glam::Vec3::NAN };
        let mut records = vec![RayRecord::default(); jobs.len()];
        let counts: Vec<(u64, u64)> = records
            .par_chunks_mut(TILE)
            .zip(jobs.par_chunks(TILE))
            .map_init(TileScratch::default, |s, (out, chunk)| {
                let mut rays = std::mem::take(&mut s.rays);
                rays.clear();
                rays.extend(chunk.iter().map(|j| {
                    // A pixel outside the image marches nothing (a NaN ray has no samples).
                    let ray = if (j.pixel as usize) < n { camera.pixel_ray(j.pixel % w, j.pixel / w) } else { nowhere };
                    (ray, j.t_range)
                }));
                let (mut rgba, mut depth) = (std::mem::take(&mut s.rgba), std::mem::take(&mut s.depth));
                rgba.clear();
                rgba.resize(4 * chunk.len(), 0.0);
                depth.clear();
                depth.resize(chunk.len(), 0.0);
                let counts = self.render_pixels(&rays, opts, sampling, s, &mut rgba, &mut depth);
                for (r, rec) in out.iter_mut().enumerate() {
                    let (ray, key) = (rays[r].0, s.keys[r]);
                    let hit = key.first.is_finite();
                    let key_world = if ray.origin.is_finite() { ray.at(depth[r]) } else { glam::Vec3::ZERO };
                    let key_canonical = match s.candidates.get(key.best as usize) {
                        Some(smp) => smp.position,
                        None => key_world,
                    };
                    *rec = RayRecord {
                        rgba: [rgba[4 * r], rgba[4 * r + 1], rgba[4 * r + 2], rgba[4 * r + 3]],
                        depth: depth[r],
                        interval: if hit { [key.first, key.last] } else { [0.0, 0.0] },
                        key_world: key_world.to_array(),
                        key_canonical: key_canonical.to_array(),
                        samples: key.samples,
                    };
                }
                s.rays = rays;
                s.rgba = rgba;
                s.depth = depth;
                counts
            })
            .collect();
        let (ds, cs) = counts.iter().fold((0, 0), |(a, b), (d, c)| (a + d, b + c));
        (records, ds, cs)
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
                let mut rays = std::mem::take(&mut s.rays);
                rays.clear();
                rays.extend(
                    (first..first + dp.len()).map(|p| (camera.pixel_ray((p % w) as u32, (p / w) as u32), None)),
                );
                s.stats = MapStats::default();
                let (ds, cs) = self.render_pixels(&rays, opts, sampling, s, px, dp);
                s.rays = rays;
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

    /// Appends `ray`'s samples to `s.candidates`; with a `range`, only those with
    /// a ≤ t ≤ b (the points a full march takes there).
    fn sample_ray(&self, ray: &Ray, range: Option<(f32, f32)>, sampling: Sampling<'_>, s: &mut TileScratch) {
        let params = self.march_params();
        let start = s.candidates.len();
        match (sampling, range) {
            (Sampling::Static, None) => {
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
            (Sampling::Static, Some((a, b))) => {
                let grid = &self.occupancy;
                let (a, b) = open_range(a, b);
                walk_lattice(ray, grid, params, 0.5, |t, p, c| {
                    if t > b {
                        // Nothing past the range is needed: jump through the rest.
                        return LatticePoint::EmptyCell;
                    }
                    if grid.is_occupied_index(grid.index(c)) {
                        if t >= a {
                            s.candidates.push(RaySample::plain(t, p, ray.dir));
                        }
                        // Counted towards max_samples even before the range, as a full
                        // march counts it.
                        LatticePoint::Sampled
                    } else {
                        LatticePoint::EmptyCell
                    }
                });
            }
            (Sampling::Deformed(d), range) => {
                d.march(ray, params, 0.5, &mut s.candidates, &mut s.gradients, &mut s.stats);
                if let Some((a, b)) = range {
                    // The deformed walk has no range of its own: keep the in-range samples
                    // (their gradient indices stay valid; unused gradients are harmless).
                    let (a, b) = open_range(a, b);
                    let mut k = start;
                    for i in start..s.candidates.len() {
                        let t = s.candidates[i].t;
                        if t >= a && t <= b {
                            s.candidates[k] = s.candidates[i];
                            k += 1;
                        }
                    }
                    s.candidates.truncate(k);
                }
            }
        }
    }

    /// Renders `rays` (each whole or inside its distance range) into `rgba` (4 per ray)
    /// and `depth`, and leaves each ray's key samples in `s.keys`.
    fn render_pixels(
        &self,
        rays: &[(Ray, Option<(f32, f32)>)],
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
        for (ray, range) in rays {
            let start = s.candidates.len();
            self.sample_ray(ray, *range, sampling, s);
            s.ranges.push((start, s.candidates.len()));
        }
        let nr = rays.len();
        s.cursor.clear();
        s.cursor.extend(s.ranges.iter().map(|r| r.0));
        s.trans.clear();
        s.trans.resize(nr, 1.0);
        s.acc.clear();
        s.acc.resize(nr, [0.0; 5]); // r, g, b, opacity, depth
        s.keys.clear();
        s.keys.resize(nr, KeyTrack::default());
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
                s.keys[r].samples += (end - s.cursor[r]) as u32;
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
                let key = &mut s.keys[r];
                if wgt > KEY_WEIGHT {
                    let t = s.sample_t[k];
                    key.first = key.first.min(t);
                    key.last = t;
                }
                if wgt > key.best_weight {
                    key.best_weight = wgt;
                    key.best = s.sample_index[k];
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

/// A job's range with NaN bounds opened (−∞ below, +∞ above).
fn open_range(a: f32, b: f32) -> (f32, f32) {
    (if a.is_nan() { f32::NEG_INFINITY } else { a }, if b.is_nan() { f32::INFINITY } else { b })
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

    /// A model of the deform tests' sheet (1 m × 1.4 m at z = 0): O(1) random features, a
    /// positive log-density row, and occupancy only near the sheet plus a few random cells.
    fn sheet_model(seed: u64) -> NerfModel {
        use rand::{Rng, SeedableRng};
        let mut cfg = crate::config::ModelConfig::default();
        cfg.grid.log2_table_size = 12;
        cfg.grid.finest_resolution = 64;
        cfg.occupancy_resolution = 64;
        cfg.steps_per_diagonal = 300;
        let aabb =
            selvedge_types::camera::Aabb::new(glam::Vec3::new(-0.55, -0.75, -0.25), glam::Vec3::new(0.55, 0.75, 0.25));
        let mut m = NerfModel::new(cfg, aabb, seed);
        let mut rng = rand_pcg::Pcg64::seed_from_u64(seed ^ 0x5eed);
        for v in &mut m.field.grid.params {
            *v = rng.gen_range(-1.0..1.0);
        }
        let (enc, hidden) = (cfg.grid.output_dim(), cfg.density_hidden as usize);
        for v in &mut m.field.density.params[enc * hidden..enc * hidden + hidden] {
            *v = 0.3 * v.abs() + 0.4;
        }
        let g = &mut m.occupancy;
        let mut cells = Vec::new();
        for i in 0..g.len() {
            let c = g.cell_min(g.coords(i)) + glam::Vec3::splat(0.5 * g.cell_size());
            if c.z.abs() < 0.03 || rng.gen_bool(0.02) {
                cells.push(i as u32);
            }
        }
        g.fill(false);
        g.update(&cells, &vec![1e6; cells.len()], 0.95, 0.01, 0.01);
        m
    }

    fn jobs_camera() -> Camera {
        Camera::look_at(glam::Vec3::new(0.4, -0.2, 1.5), glam::Vec3::ZERO, glam::Vec3::Y, 0.9, 40, 36)
    }

    /// Every pixel, in a scrambled order (so chunks hold other rays than render_view's tiles).
    fn scrambled_jobs(n: u32) -> Vec<RayJob> {
        (0..n).map(|k| RayJob::full((k * 7919) % n)).collect()
    }

    fn assert_records_match(view: &RenderedView, jobs: &[RayJob], recs: &[RayRecord]) {
        assert_eq!(recs.len(), jobs.len());
        for (j, r) in jobs.iter().zip(recs) {
            let p = j.pixel as usize;
            assert_eq!(r.rgba[..], view.rgba[4 * p..4 * p + 4], "pixel {p}");
            assert_eq!(r.depth, view.depth[p], "pixel {p}");
        }
    }

    #[test]
    fn full_jobs_reproduce_render_view_bit_for_bit() {
        let model = sheet_model(3);
        let cam = jobs_camera();
        let opts = RenderOptions::default();
        let view = model.render_view(&cam, &opts);
        let jobs = scrambled_jobs(cam.width * cam.height);
        let (recs, ds, cs) = model.render_jobs(&cam, &jobs, None, &opts);
        assert_records_match(&view, &jobs, &recs);
        assert_eq!((ds, cs), (view.density_samples, view.colour_samples));
        assert_eq!(recs.iter().map(|r| u64::from(r.samples)).sum::<u64>(), ds);
        let hits = recs.iter().filter(|r| r.is_hit()).count();
        assert!(hits > 100 && hits < recs.len(), "{hits} of {} rays hit", recs.len());
        let step = model.march_params().step;
        for (j, r) in jobs.iter().zip(&recs) {
            let ray = cam.pixel_ray(j.pixel % cam.width, j.pixel / cam.width);
            if !r.is_hit() {
                assert_eq!(r.interval, [0.0, 0.0]);
                continue;
            }
            assert!(r.interval[0] <= r.interval[1] && r.interval[0] > 0.0, "{r:?}");
            let kw = ray.at(r.depth);
            assert_eq!(r.key_world, kw.to_array());
            // Static scene: the key canonical point is a lattice point of this very ray.
            let kc = glam::Vec3::from_array(r.key_canonical);
            let t = (kc - ray.origin).dot(ray.dir);
            assert!((ray.at(t) - kc).length() < 1e-5, "{r:?}");
            let k = t / step - 0.5;
            assert!((k - k.round()).abs() < 1e-2, "t {t} is not on the lattice");
            assert!(t >= r.interval[0] - 1e-4 && t <= r.interval[1] + 1e-4, "{r:?}");
        }
    }

    #[test]
    fn full_jobs_reproduce_render_deformed_bit_for_bit() {
        use crate::deform::tests::{press, sheet};
        let sh = sheet();
        let rest = RestSheet::new(&sh, None).unwrap_or_else(|e| panic!("{e}"));
        let u = press(&sh, 0.05);
        let map = rest.deform(&u, "press").unwrap_or_else(|e| panic!("{e}"));
        let model = sheet_model(4);
        let sampler = model.deformed_sampler(&map);
        let cam = jobs_camera();
        let opts = RenderOptions::default();
        let view = model.render_deformed(&cam, &sampler, &opts).view;
        let still = model.render_view(&cam, &opts);
        assert_ne!(view.rgba, still.rgba, "the press must show");
        let jobs = scrambled_jobs(cam.width * cam.height);
        let (recs, ds, _) = model.render_jobs(&cam, &jobs, Some(&sampler), &opts);
        assert_records_match(&view, &jobs, &recs);
        assert_eq!(ds, view.density_samples);
        // Pressed fabric: its key canonical point lies above the world point it shows.
        let moved = recs.iter().filter(|r| r.is_hit() && r.key_canonical[2] > r.key_world[2] + 0.01).count();
        assert!(moved > 10, "{moved} rays see the dent's canonical points");
    }

    #[test]
    fn ranged_jobs_take_the_full_marchs_points_inside_the_range() {
        let model = sheet_model(5);
        let cam = jobs_camera();
        let opts = RenderOptions::default();
        let n = cam.width * cam.height;
        let full: Vec<RayJob> = (0..n).map(RayJob::full).collect();
        let (recs, _, _) = model.render_jobs(&cam, &full, None, &opts);
        // An unbounded range is the full ray, bit for bit; a NaN bound is open.
        let open: Vec<RayJob> = (0..n).map(|p| RayJob::ranged(p, 0.0, f32::INFINITY)).collect();
        assert_eq!(model.render_jobs(&cam, &open, None, &opts).0, recs);
        let nan: Vec<RayJob> = (0..n).map(|p| RayJob::ranged(p, f32::NAN, f32::NAN)).collect();
        assert_eq!(model.render_jobs(&cam, &nan, None, &opts).0, recs);
        // Around the key interval: the same surface, from fewer samples.
        let step = model.march_params().step;
        let around: Vec<RayJob> = recs
            .iter()
            .enumerate()
            .filter(|(_, r)| r.is_hit())
            .map(|(p, r)| RayJob::ranged(p as u32, r.interval[0] - 3.0 * step, r.interval[1] + 3.0 * step))
            .collect();
        let (near, _, _) = model.render_jobs(&cam, &around, None, &opts);
        let (mut fewer, mut worst) = (0, 0f32);
        for (j, r) in around.iter().zip(&near) {
            let f = &recs[j.pixel as usize];
            assert!(r.samples <= f.samples);
            fewer += usize::from(r.samples < f.samples);
            worst = worst.max((r.rgba[3] - f.rgba[3]).abs());
            assert!(r.interval[0] >= j.t_range.map_or(0.0, |t| t.0));
        }
        assert!(fewer * 2 > around.len(), "{fewer} of {} ranged rays took fewer samples", around.len());
        assert!(worst < 0.05, "opacity differs by {worst} around the key interval");
        // Past the surface and inverted ranges: nothing there.
        let past: Vec<RayJob> = (0..n).map(|p| RayJob::ranged(p, 100.0, 200.0)).collect();
        assert!(model.render_jobs(&cam, &past, None, &opts).0.iter().all(|r| r.samples == 0 && !r.is_hit()));
        let inverted: Vec<RayJob> = (0..n).map(|p| RayJob::ranged(p, 2.0, 1.0)).collect();
        assert!(model.render_jobs(&cam, &inverted, None, &opts).0.iter().all(|r| r.samples == 0));
    }

    #[test]
    fn bad_pixels_and_cameras_give_empty_records() {
        let model = sheet_model(6);
        let opts = RenderOptions::default();
        let cam = jobs_camera();
        let (recs, ds, _) =
            model.render_jobs(&cam, &[RayJob::full(u32::MAX), RayJob::full(cam.width * cam.height)], None, &opts);
        assert_eq!(ds, 0);
        assert!(recs.iter().all(|r| *r == RayRecord::default()));
        let mut nan = cam;
        nan.c2w[0][3] = f32::NAN;
        nan.fx = f32::INFINITY;
        let (recs, ds, _) = model.render_jobs(&nan, &[RayJob::full(0), RayJob::ranged(5, 0.0, 1.0)], None, &opts);
        assert_eq!(ds, 0);
        assert!(recs.iter().all(|r| !r.is_hit() && r.rgba == [0.0; 4]));
        assert!(model.render_jobs(&cam, &[], None, &opts).0.is_empty());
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
