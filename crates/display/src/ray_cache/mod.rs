//! The ray cache (DESIGN §6, paper §II.C): per pixel, the last frame's key samples — the
//! interval of the samples that carried weight, the visible surface point, the canonical
//! point the hash grid was read at and a *signature* of the hash entries read there — so
//! the next frame marches only what changed.
//!
//! Per pixel and frame the cache decides ([`RayCache::plan`]):
//! - **reuse**: the camera did not move, the pixel's ray misses every box the scene
//!   changed in ([`SceneChange`]) and its entry came from a whole-ray march; the cached
//!   pixel is the one a full march gives, bit for bit, because every sample along that ray
//!   maps as before. An entry a repair made is approximate: on the first still frame it is
//!   re-marched in full (*refined*), so a view that stops moving settles on the exact
//!   image ([`RayCache::approximate_pixels`] says how many are left);
//! - **repair**: the camera moved. The last frame's surface points are projected into the
//!   new view (a forward splat with a z-test, so the nearest surface wins a pixel); a
//!   pixel no splat landed on takes the inverse warp's fixed point instead (the cached
//!   key of pixel p lands at p′, δ = p′ − p, try the entry at p − δ, twice). The entry is
//!   accepted when the new ray passes within [`RayCacheConfig::max_miss_px`] pixel
//!   footprints of its key point and the cosine between the entry's signature and the
//!   signature at the predicted canonical point (its key canonical point moved with the
//!   new ray's closest approach) is at least [`RayCacheConfig::min_cosine`]: both say the
//!   new ray reads the same part of the field. Only the entry's interval, shifted to the
//!   predicted depth and widened by a margin, is marched (a [`RayJob`] range). If a nearer
//!   surface of the last frame splats next to the pixel, the range is extended to it, so
//!   an occluder that moves in front is not skipped. A repaired ray whose opacity moved
//!   by more than [`RayCacheConfig::max_opacity_change`] (its surface left the interval)
//!   is re-marched in full within the same frame (a *repair fallback*);
//! - **re-march**: everything else — no usable entry, a ray through a dirty box, a
//!   rejected prediction, a background pixel no surface moved into, the image border.
//!
//! The cache does not render: a [`RayExecutor`] marches the jobs (the CPU reference here,
//! [`CpuExecutor`]; the wgpu renderer implements the same trait), so the same cache serves
//! both and its speed-up is measured against the same executor's full frame
//! (`examples/ray_cache_bench.rs`).

mod change;
mod executor;
mod plan;
mod signature;
mod warp;

pub use change::{SceneChange, DIRTY_PAD_M};
pub use executor::{CpuExecutor, RayExecutor};
pub use plan::{FrameCounts, FramePlan, PixelMode, PlanCounts};
pub use signature::{SIGNATURE_LEVELS, SIGNATURE_MAX_FEATURES};

use change::hits_any;
use signature::{cosine, signature, signature_len, SIGNATURE_MAX};
use warp::{image_rect, Splat};

use glam::Vec3;
use rayon::prelude::*;
use selvedge_core::model::NerfModel;
use selvedge_core::render::{RayJob, RayRecord, RenderedView};
use selvedge_types::camera::{Aabb, Camera, Projection, Ray};

/// No entry / no job.
const NONE: u32 = u32::MAX;

/// The cache's tunables.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RayCacheConfig {
    /// Smallest signature cosine for a repair (the paper's "similarity is high").
    pub min_cosine: f32,
    /// Largest distance, in pixel footprints at the predicted depth, between the new ray
    /// and the cached key point it is predicted from.
    pub max_miss_px: f32,
    /// Steps added before and after a repaired ray's shifted interval; the margin also
    /// holds the predicted depth change and twice the miss distance (the depth error of
    /// a surface tilted up to 63° to the ray).
    pub margin_steps: f32,
    /// Largest opacity change a repair may bring; beyond it the ray is re-marched fully.
    pub max_opacity_change: f32,
    /// Fixed-point steps of the inverse warp for pixels no splat landed on.
    pub fixed_point_iterations: u32,
    /// Re-march, under camera motion, the pixels within the image-space motion (+1 px) of
    /// the border: what enters the view from outside was never cached.
    pub border_guard: bool,
}

impl Default for RayCacheConfig {
    fn default() -> Self {
        RayCacheConfig {
            min_cosine: 0.98,
            max_miss_px: 2.0,
            margin_steps: 2.0,
            max_opacity_change: 0.1,
            fixed_point_iterations: 2,
            border_guard: true,
        }
    }
}

/// Why a plan and its records do not fit the cache.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum CommitError {
    /// The records are not one per job.
    #[error("{got} ray records for {expected} jobs")]
    RecordCount {
        /// Jobs in the plan.
        expected: usize,
        /// Records given.
        got: usize,
    },
    /// The cache changed since the plan was made (plan and commit must alternate).
    #[error("the frame plan is stale: the ray cache committed another frame after it was made")]
    StalePlan,
}

/// Why [`RayCache::render_frame`] failed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum FrameError<E> {
    /// The executor failed.
    #[error("ray executor: {0}")]
    Executor(E),
    /// The executor's records did not fit the plan.
    #[error(transparent)]
    Commit(#[from] CommitError),
}

/// The per-pixel cache of the last frame (see the module docs).
#[derive(Debug, Clone)]
pub struct RayCache {
    width: u32,
    height: u32,
    config: RayCacheConfig,
    /// The camera of the cached frame; `None` while nothing usable is cached.
    camera: Option<Camera>,
    entries: Vec<RayRecord>,
    /// Whether each entry came from a whole-ray march (a repair's is approximate).
    exact: Vec<bool>,
    /// `sig_len` floats per pixel.
    signatures: Vec<f32>,
    sig_len: usize,
    generation: u64,
}

/// A camera whose rays and projections are finite.
fn usable(c: &Camera) -> bool {
    c.c2w.iter().flatten().all(|v| v.is_finite())
        && [c.fx, c.fy, c.cx, c.cy].iter().all(|v| v.is_finite())
        && c.fx != 0.0
        && c.fy != 0.0
}

/// One pixel's decision.
#[derive(Debug, Clone, Copy)]
enum Decision {
    Reuse,
    Repair { source: u32, a: f32, b: f32, extended: bool },
    Full(Why),
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Why {
    Dirty,
    Unsourced,
    Miss,
    Signature,
    Border,
    Refine,
}

impl RayCache {
    /// An empty cache for `width` × `height` frames with the default configuration.
    pub fn new(width: u32, height: u32) -> Self {
        Self::with_config(width, height, RayCacheConfig::default())
    }

    /// An empty cache with the given tunables.
    pub fn with_config(width: u32, height: u32, config: RayCacheConfig) -> Self {
        let n = width as usize * height as usize;
        RayCache {
            width,
            height,
            config,
            camera: None,
            entries: vec![RayRecord::default(); n],
            exact: vec![false; n],
            signatures: Vec::new(),
            sig_len: 0,
            generation: 0,
        }
    }

    /// The frame size the cache holds, (width, height).
    pub fn size(&self) -> (u32, u32) {
        (self.width, self.height)
    }

    /// The tunables.
    pub fn config(&self) -> &RayCacheConfig {
        &self.config
    }

    /// Forgets the cached frame (the next one is marched in full).
    pub fn invalidate(&mut self) {
        self.camera = None;
        self.generation += 1;
    }

    /// Whether a frame is cached.
    pub fn is_valid(&self) -> bool {
        self.camera.is_some()
    }

    /// Cached pixels that came from a repair, not a whole-ray march: the next still frame
    /// re-marches them (0 once a still view has settled on the exact image).
    pub fn approximate_pixels(&self) -> usize {
        if self.camera.is_none() {
            return 0;
        }
        self.exact.iter().filter(|e| !**e).count()
    }

    /// The cached record of pixel `p` (row-major), while a frame is cached.
    pub fn entry(&self, p: usize) -> Option<&RayRecord> {
        self.camera.and(self.entries.get(p))
    }

    /// Decides, per pixel of `camera`'s frame, whether to reuse, repair or re-march it
    /// (see the module docs), for `model` (the executor's) after `change`.
    pub fn plan(&self, model: &NerfModel, camera: &Camera, change: &SceneChange) -> FramePlan {
        let n = camera.width as usize * camera.height as usize;
        let store = usable(camera);
        let boxes: Option<&[Aabb]> = match change {
            SceneChange::Unchanged => Some(&[]),
            SceneChange::Dirty(b) if b.iter().all(|b| b.min.is_finite() && b.max.is_finite()) => Some(b),
            // A box that is not finite could hold anything.
            SceneChange::Dirty(_) | SceneChange::Everything => None,
        };
        let cached = self.camera.filter(|c| {
            c.width == camera.width && c.height == camera.height && self.sig_len == signature_len(&model.field.grid)
        });
        let decisions: Vec<Decision> = match (cached, boxes, store) {
            (Some(_), None, true) => vec![Decision::Full(Why::Dirty); n],
            (Some(prev), Some(boxes), true) if prev == *camera => self.decide_still(camera, boxes),
            (Some(_), Some(boxes), true) => match camera.projection() {
                Some(proj) => self.decide_moved(model, camera, &proj, boxes),
                None => vec![Decision::Full(Why::Unsourced); n],
            },
            _ => vec![Decision::Full(Why::Unsourced); n],
        };
        let mut plan = FramePlan {
            camera: *camera,
            generation: self.generation,
            jobs: Vec::new(),
            sources: Vec::new(),
            fallback: Vec::new(),
            job_of_pixel: vec![NONE; n],
            modes: vec![PixelMode::Reused; n],
            counts: PlanCounts::default(),
            store,
        };
        let c = &mut plan.counts;
        for (p, d) in decisions.iter().enumerate() {
            let (job, source, mode) = match *d {
                Decision::Reuse => {
                    c.reused += 1;
                    continue;
                }
                Decision::Repair { source, a, b, extended } => {
                    c.repaired += 1;
                    c.occlusion_extended += usize::from(extended);
                    (RayJob::ranged(p as u32, a, b), source, PixelMode::Repaired)
                }
                Decision::Full(why) => {
                    c.remarched += 1;
                    match why {
                        Why::Dirty => c.dirty += 1,
                        Why::Unsourced => c.unsourced += 1,
                        Why::Miss => c.miss_rejects += 1,
                        Why::Signature => c.signature_rejects += 1,
                        Why::Border => c.border += 1,
                        Why::Refine => c.refined += 1,
                    }
                    (RayJob::full(p as u32), NONE, PixelMode::Remarched)
                }
            };
            plan.job_of_pixel[p] = plan.jobs.len() as u32;
            plan.modes[p] = mode;
            plan.jobs.push(job);
            plan.sources.push(source);
        }
        plan.fallback = vec![false; plan.jobs.len()];
        plan
    }

    /// Same camera: reuse every pixel whose ray misses the dirty boxes. Only the pixels
    /// inside a box's projected rectangle can meet it (a box wholly in front of the
    /// camera projects into the hull of its corners), so only those rays are tested.
    fn decide_still(&self, camera: &Camera, boxes: &[Aabb]) -> Vec<Decision> {
        let n = camera.width as usize * camera.height as usize;
        let exact = &self.exact;
        let settled = |p: usize| {
            if exact.get(p).copied().unwrap_or(false) {
                Decision::Reuse
            } else {
                Decision::Full(Why::Refine)
            }
        };
        if boxes.is_empty() {
            return (0..n).map(settled).collect();
        }
        let w = camera.width as usize;
        let everywhere = [f32::NEG_INFINITY, f32::NEG_INFINITY, f32::INFINITY, f32::INFINITY];
        let rects: Vec<[f32; 4]> = match camera.projection() {
            Some(proj) => boxes.iter().map(|b| image_rect(&proj, b).unwrap_or(everywhere)).collect(),
            None => vec![everywhere; boxes.len()],
        };
        (0..n)
            .into_par_iter()
            .map(|p| {
                let (x, y) = ((p % w) as f32 + 0.5, (p / w) as f32 + 0.5);
                let near = rects.iter().any(|r| x >= r[0] && y >= r[1] && x <= r[2] && y <= r[3]);
                if near && hits_any(&camera.pixel_ray((p % w) as u32, (p / w) as u32), boxes) {
                    Decision::Full(Why::Dirty)
                } else {
                    settled(p)
                }
            })
            .collect()
    }

    /// Camera moved: forward splat of the cached key points with a z-test, then one
    /// prediction per pixel.
    fn decide_moved(&self, model: &NerfModel, camera: &Camera, proj: &Projection, boxes: &[Aabb]) -> Vec<Decision> {
        let (w, h) = (camera.width as usize, camera.height as usize);
        let splat = Splat::new(&self.entries, proj, boxes, w, h);
        let iterations = self.config.fixed_point_iterations.max(1) as usize;
        (0..w * h)
            .into_par_iter()
            .map(|p| {
                let ray = camera.pixel_ray((p % w) as u32, (p / w) as u32);
                if hits_any(&ray, boxes) {
                    return Decision::Full(Why::Dirty);
                }
                match splat.source(p, iterations) {
                    Some(q) => self.accept(model, camera, &splat, &ray, p, q),
                    None => Decision::Full(Why::Unsourced),
                }
            })
            .collect()
    }

    /// Whether pixel `p` (ray `ray`) may repair from entry `q`: away from the image
    /// border by the entry's own shift, the new ray passing close to the cached key point,
    /// the predicted canonical point reading the same hash entries (signature cosine);
    /// then the interval to march, the cached one shifted and widened, extended to a nearer
    /// surface splatted beside the pixel.
    fn accept(&self, model: &NerfModel, camera: &Camera, splat: &Splat, ray: &Ray, p: usize, q: usize) -> Decision {
        let cfg = self.config;
        let (w, h) = (splat.w as f32, splat.h as f32);
        let (i, j) = (p % splat.w, p / splat.w);
        let e = &self.entries[q];
        if cfg.border_guard {
            let [x, y] = splat.landed[q].0;
            let cq = splat.centre(q);
            let guard = (x - cq[0]).abs().max((y - cq[1]).abs()).ceil() + 1.0;
            let (fi, fj) = (i as f32, j as f32);
            if !(fi >= guard && fj >= guard && fi < w - guard && fj < h - guard) {
                return Decision::Full(Why::Border);
            }
        }
        // The new ray's closest approach to the entry's key point.
        let key = Vec3::from_array(e.key_world);
        let t_pred = (key - ray.origin).dot(ray.dir);
        let ahead = t_pred > 0.0; // false for NaN too
        if !ahead {
            return Decision::Full(Why::Miss);
        }
        let closest = ray.at(t_pred);
        let miss = (closest - key).length();
        let footprint = 1.0 / camera.fx.abs().min(camera.fy.abs());
        if miss > cfg.max_miss_px * footprint * t_pred {
            return Decision::Full(Why::Miss);
        }
        // Does the predicted canonical point read the entries the cached one did?
        let sl = self.sig_len;
        let predicted = Vec3::from_array(e.key_canonical) + (closest - key);
        let mut sig = [0f32; SIGNATURE_MAX];
        signature(&model.field.grid, model.cube.to_unit(predicted), &mut sig[..sl]);
        if cosine(&sig[..sl], &self.signatures[q * sl..(q + 1) * sl]) < cfg.min_cosine {
            return Decision::Full(Why::Signature);
        }
        let shift = t_pred - e.depth;
        let margin = cfg.margin_steps * model.march_params().step + shift.abs() + 2.0 * miss;
        let mut a = e.interval[0] + shift - margin;
        let b = e.interval[1] + shift + margin;
        // A nearer cached surface splatted beside this pixel may now cover it.
        let near = splat.nearest_around(i, j);
        let extended = near < a;
        if extended {
            a = near - margin;
        }
        if !(a.is_finite() && b.is_finite()) {
            return Decision::Full(Why::Miss);
        }
        Decision::Repair { source: q as u32, a: a.max(0.0), b, extended }
    }

    /// Job indices of `plan`'s repairs whose records moved the opacity by more than
    /// [`RayCacheConfig::max_opacity_change`] from the entry they were predicted from
    /// (or are not finite): their surface left the interval.
    pub fn failed_repairs(&self, plan: &FramePlan, records: &[RayRecord]) -> Vec<usize> {
        plan.sources
            .iter()
            .zip(records)
            .enumerate()
            .filter_map(|(k, (&src, r))| {
                let e = self.entries.get(src as usize)?;
                let ok = r.rgba.iter().all(|v| v.is_finite())
                    && (r.rgba[3] - e.rgba[3]).abs() <= self.config.max_opacity_change;
                (!ok).then_some(k)
            })
            .collect()
    }

    /// Stores `records` (one per `plan` job, in order) with their signatures, fills the
    /// reused pixels from the cache, and returns the frame and its counts. The frame's
    /// `density_samples` are the records' samples; `colour_samples` are not reported
    /// through records (0; a [`CpuExecutor`] counts them).
    pub fn commit(
        &mut self,
        model: &NerfModel,
        plan: FramePlan,
        records: &[RayRecord],
    ) -> Result<(RenderedView, FrameCounts), CommitError> {
        if plan.generation != self.generation {
            return Err(CommitError::StalePlan);
        }
        if records.len() != plan.jobs.len() {
            return Err(CommitError::RecordCount { expected: plan.jobs.len(), got: records.len() });
        }
        let cam = plan.camera;
        let n = cam.width as usize * cam.height as usize;
        let grid = &model.field.grid;
        let sl = signature_len(grid);
        if self.width != cam.width || self.height != cam.height || self.sig_len != sl || self.entries.len() != n {
            // Only a plan that marches every pixel can be made for a resized cache.
            self.width = cam.width;
            self.height = cam.height;
            self.sig_len = sl;
            self.entries = vec![RayRecord::default(); n];
            self.exact = vec![false; n];
            self.signatures = vec![0.0; n * sl];
        }
        // One pass over the pixels: a reused pixel is read from its entry, a marched one
        // written to the frame and stored with its new signature.
        let mut rgba = vec![0f32; 4 * n];
        let mut depth = vec![0f32; n];
        let job_of = &plan.job_of_pixel;
        let jobs = &plan.jobs;
        self.entries
            .par_iter_mut()
            .zip(self.exact.par_iter_mut())
            .zip(self.signatures.par_chunks_mut(sl))
            .zip(rgba.par_chunks_mut(4))
            .zip(depth.par_iter_mut())
            .enumerate()
            .for_each(|(p, ((((entry, exact), sig), px), d))| {
                let job = job_of[p];
                if job != NONE {
                    let r = &records[job as usize];
                    *entry = *r;
                    *exact = jobs[job as usize].t_range.is_none();
                    sig.fill(0.0);
                    if r.is_hit() {
                        signature(grid, model.cube.to_unit(Vec3::from_array(r.key_canonical)), sig);
                    }
                }
                px.copy_from_slice(&entry.rgba);
                *d = entry.depth;
            });
        let fallbacks = plan.fallback.iter().filter(|f| **f).count();
        let density_samples = records.iter().map(|r| u64::from(r.samples)).sum();
        let counts = FrameCounts {
            reused: plan.counts.reused,
            repaired: plan.counts.repaired - fallbacks,
            remarched: plan.counts.remarched,
            repair_fallbacks: fallbacks,
            plan: plan.counts,
            density_samples,
        };
        self.camera = plan.store.then_some(cam);
        self.generation += 1;
        let view = RenderedView {
            width: cam.width,
            height: cam.height,
            rgba,
            depth,
            density_samples,
            colour_samples: 0,
            coarse_samples: 0,
        };
        Ok((view, counts))
    }

    /// One frame: plan, march the jobs with `executor`, re-march failed repairs in full,
    /// commit. The frame's `density_samples` include the discarded first marches of the
    /// fallbacks.
    pub fn render_frame<X: RayExecutor>(
        &mut self,
        executor: &mut X,
        camera: &Camera,
        change: &SceneChange,
    ) -> Result<(RenderedView, FrameCounts), FrameError<X::Error>> {
        let mut plan = self.plan(executor.model(), camera, change);
        let mut records = executor.execute(camera, plan.jobs()).map_err(FrameError::Executor)?;
        if records.len() != plan.jobs.len() {
            return Err(CommitError::RecordCount { expected: plan.jobs.len(), got: records.len() }.into());
        }
        let failed = self.failed_repairs(&plan, &records);
        let mut wasted = 0u64;
        if !failed.is_empty() {
            let jobs = plan.mark_fallbacks(&failed);
            let again = executor.execute(camera, &jobs).map_err(FrameError::Executor)?;
            if again.len() != jobs.len() {
                return Err(CommitError::RecordCount { expected: jobs.len(), got: again.len() }.into());
            }
            for (&k, r) in failed.iter().zip(again) {
                wasted += u64::from(records[k].samples);
                records[k] = r;
            }
        }
        let (mut view, mut counts) = self.commit(executor.model(), plan, &records)?;
        view.density_samples += wasted;
        counts.density_samples += wasted;
        Ok((view, counts))
    }
}
