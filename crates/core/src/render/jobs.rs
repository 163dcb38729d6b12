//! Ray jobs: a chosen set of pixels, each marched whole or only inside a distance range,
//! each reporting what a ray cache keeps ([`RayJob`] → [`RayRecord`]; the contract the
//! GPU renderer implements too).

use super::view::TileScratch;
use super::{RenderOptions, TILE};
use crate::deform::DeformedSampler;
use crate::model::NerfModel;
use rayon::prelude::*;
use selvedge_types::camera::{Camera, Ray};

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
pub(super) struct KeyTrack {
    pub(super) first: f32,
    pub(super) last: f32,
    pub(super) best_weight: f32,
    pub(super) best: u32,
    pub(super) samples: u32,
}

impl Default for KeyTrack {
    fn default() -> Self {
        KeyTrack { first: f32::INFINITY, last: 0.0, best_weight: 0.0, best: u32::MAX, samples: 0 }
    }
}

impl NerfModel {
    /// Renders the rays of `jobs` (pixels of `camera`, each whole or inside a distance
    /// range) of the static scene (`deformed` None) or of the scene deformed as `deformed`
    /// says, with the batched machinery of [`NerfModel::render_view`] (rayon over chunks of
    /// jobs). Returns one [`RayRecord`] per job, in order, and the density and colour
    /// evaluations. A full-range job gives bit for bit the pixel `render_view` (or
    /// [`NerfModel::render_deformed`]) gives.
    pub fn render_jobs(
        &self,
        camera: &Camera,
        jobs: &[RayJob],
        deformed: Option<&DeformedSampler<'_>>,
        opts: &RenderOptions,
    ) -> (Vec<RayRecord>, u64, u64) {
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
                let counts = match deformed {
                    Some(d) => self.render_pixels(&rays, opts, d, s, &mut rgba, &mut depth),
                    None => self.render_pixels(&rays, opts, &self.static_sampler(), s, &mut rgba, &mut depth),
                };
                for (r, rec) in out.iter_mut().enumerate() {
                    let (ray, key) = (rays[r].0, s.keys[r]);
                    let hit = key.first.is_finite();
                    let key_world = if ray.origin.is_finite() { ray.at(depth[r]) } else { glam::Vec3::ZERO };
                    let key_canonical = match s.samples.samples.get(key.best as usize) {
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

    /// Renders arbitrary rays of the static scene, each whole or inside its distance
    /// range (e.g. short segments through the sheet, which a bake samples the field
    /// along): straight-alpha RGBA and expected distance per ray, in order, with the
    /// batched machinery of [`NerfModel::render_view`] (rayon over chunks of rays).
    pub fn render_rays(&self, rays: &[(Ray, Option<(f32, f32)>)], opts: &RenderOptions) -> Vec<([f32; 4], f32)> {
        let mut out = vec![([0.0; 4], 0.0); rays.len()];
        out.par_chunks_mut(TILE).zip(rays.par_chunks(TILE)).for_each_init(TileScratch::default, |s, (out, chunk)| {
            let (mut rgba, mut depth) = (std::mem::take(&mut s.rgba), std::mem::take(&mut s.depth));
            rgba.clear();
            rgba.resize(4 * chunk.len(), 0.0);
            depth.clear();
            depth.resize(chunk.len(), 0.0);
            self.render_pixels(chunk, opts, &self.static_sampler(), s, &mut rgba, &mut depth);
            for (r, o) in out.iter_mut().enumerate() {
                *o = ([rgba[4 * r], rgba[4 * r + 1], rgba[4 * r + 2], rgba[4 * r + 3]], depth[r]);
            }
            s.rgba = rgba;
            s.depth = depth;
        });
        out
    }
}
