//! The tile renderer every CPU path shares: rays in (whole, or inside a distance range),
//! their samples from a [`Sampler`], densities in batches, early termination by
//! [`Rounds`], colour only where the weight counts; pixels, depths and each ray's key
//! samples out.

use super::composite::Rounds;
use super::jobs::{KeyTrack, KEY_WEIGHT};
use super::{RenderOptions, RenderedView, TILE};
use crate::appearance::{deformed_normal, Reshading};
use crate::deform::{canonical_dir, MapStats};
use crate::field::FieldBatch;
use crate::hierarchical::{CoarseDensity, CoarsePlan, CoarseScratch};
use crate::model::NerfModel;
use crate::render::{Query, MIN_TRANSMITTANCE};
use crate::sampler::{open_range, MarchParams, RaySample, RaySamples, Sampler};
use glam::Vec3;
use rayon::prelude::*;
use selvedge_types::camera::{Camera, Ray};

/// Per-thread scratch for rendering a tile.
#[derive(Default)]
pub(super) struct TileScratch {
    batch: FieldBatch,
    pub(super) samples: RaySamples,
    sample_index: Vec<u32>,
    spans: Vec<(usize, usize)>,
    rounds: Rounds,
    acc: Vec<[f32; 5]>,
    owner: Vec<u32>,
    sample_t: Vec<f32>,
    weights: Vec<f32>,
    keep: Vec<u32>,
    pub(super) rays: Vec<(Ray, Option<(f32, f32)>)>,
    pub(super) keys: Vec<KeyTrack>,
    pub(super) rgba: Vec<f32>,
    pub(super) depth: Vec<f32>,
    /// Each sample's spacing δ when the samples come from the hierarchical query (steps
    /// differ between bins); empty: every sample has the model's step.
    sample_dt: Vec<f32>,
    round_dt: Vec<f32>,
    /// Light-decoder evaluations of the last `render_pixels` call.
    pub(super) coarse_samples: u64,
    coarse: CoarseTileScratch,
}

/// One coarse bin of a ray's walk: its index along the ray (distances [kΔ, (k + 1)Δ)),
/// the walked sample the decoder is evaluated at, and how many walked samples it holds.
#[derive(Debug, Clone, Copy)]
struct CoarseBin {
    k: i64,
    middle: usize,
    count: u32,
}

/// The coarse pass's scratch.
#[derive(Default)]
struct CoarseTileScratch {
    /// Every ray's walk of its fine lattice (samples, gradients, normals).
    samples: RaySamples,
    /// Each ray's range of walked samples.
    walked: Vec<(usize, usize)>,
    bins: Vec<CoarseBin>,
    /// Each ray's range of bins.
    spans: Vec<(usize, usize)>,
    rounds: Rounds,
    positions: Vec<[f32; 3]>,
    owner: Vec<u32>,
    picked: Vec<u32>,
    sigma: Vec<f32>,
    decoder: CoarseScratch,
    plans: Vec<CoarsePlan>,
}

impl NerfModel {
    /// Renders every pixel of `camera` with samples from `sampler`, tile by tile in
    /// parallel; the view and how the deformed samples were mapped.
    pub(super) fn render_tiles<S: Sampler>(
        &self,
        camera: &Camera,
        opts: &RenderOptions,
        sampler: &S,
    ) -> (RenderedView, MapStats) {
        let (w, h) = (camera.width as usize, camera.height as usize);
        let n = w * h;
        let mut rgba = vec![0f32; n * 4];
        let mut depth = vec![0f32; n];
        if !camera.is_usable() {
            let view = RenderedView {
                width: camera.width,
                height: camera.height,
                rgba,
                depth,
                density_samples: 0,
                colour_samples: 0,
                coarse_samples: 0,
            };
            return (view, MapStats::default());
        }
        let counts: Vec<(u64, u64, u64, MapStats)> = rgba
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
                let (ds, cs) = self.render_pixels(&rays, opts, sampler, s, px, dp);
                s.rays = rays;
                (ds, cs, s.coarse_samples, s.samples.stats)
            })
            .collect();
        let mut stats = MapStats::default();
        let (mut ds, mut cs, mut coarse) = (0, 0, 0);
        for (d, c, k, st) in &counts {
            ds += d;
            cs += c;
            coarse += k;
            stats.merge(st);
        }
        let view = RenderedView {
            width: camera.width,
            height: camera.height,
            rgba,
            depth,
            density_samples: ds,
            colour_samples: cs,
            coarse_samples: coarse,
        };
        (view, stats)
    }

    /// Renders `rays` (each whole or inside its distance range) into `rgba` (4 per ray)
    /// and `depth`, and leaves each ray's key samples in `s.keys`; returns the density
    /// and colour evaluations.
    pub(super) fn render_pixels<S: Sampler>(
        &self,
        rays: &[(Ray, Option<(f32, f32)>)],
        opts: &RenderOptions,
        sampler: &S,
        s: &mut TileScratch,
        rgba: &mut [f32],
        depth: &mut [f32],
    ) -> (u64, u64) {
        let params = self.march_params();
        s.samples.clear();
        s.spans.clear();
        s.sample_dt.clear();
        s.coarse_samples = 0;
        match (opts.query, &self.coarse) {
            (Query::Hierarchical { refine }, Some(coarse)) if coarse.fits(self) => {
                self.hierarchical_samples(rays, params, refine, coarse, sampler, s);
            }
            _ => {
                for (ray, range) in rays {
                    let start = s.samples.samples.len();
                    sampler.sample(ray, params, *range, &mut s.samples);
                    s.spans.push((start, s.samples.samples.len()));
                }
            }
        }
        let nr = rays.len();
        s.rounds.reset(s.spans.iter().copied());
        s.acc.clear();
        s.acc.resize(nr, [0.0; 5]); // r, g, b, opacity, depth
        s.keys.clear();
        s.keys.resize(nr, KeyTrack::default());
        let dt = params.step;
        let reshading = opts.reshading(self);
        let mut density_samples = 0u64;
        let mut colour_samples = 0u64;
        loop {
            s.batch.clear();
            s.owner.clear();
            s.sample_t.clear();
            s.sample_index.clear();
            s.round_dt.clear();
            let taken = s.rounds.round(opts.samples_per_round, |r, c| {
                let smp = s.samples.samples[c];
                s.batch.positions.push(self.cube.to_unit(smp.position));
                s.batch.dirs.push(smp.dir.to_array());
                s.owner.push(r as u32);
                s.sample_t.push(smp.t);
                s.round_dt.push(s.sample_dt.get(c).copied().unwrap_or(dt));
                s.sample_index.push(c as u32);
                s.keys[r].samples += 1;
            });
            if taken == 0 {
                break;
            }
            density_samples += s.batch.len() as u64;
            self.field.forward_density(&mut s.batch);
            self.weigh_round(opts, s);
            if !s.keep.is_empty() {
                colour_samples += s.keep.len() as u64;
                self.shade_round(s, reshading.as_ref(), !opts.naive_warp);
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

    /// The hierarchical query's samples of `rays` into `s.samples` / `s.spans` /
    /// `s.sample_dt`: one walk of each ray's fine lattice through the occupancy grid, its
    /// samples grouped into coarse bins; the coarse pass (the light decoder at each bin's
    /// middle sample over the bin's occupied length, rays in rounds until their coarse
    /// transmittance runs out); each ray's plan of critical bins; and the fine samples of
    /// those bins only (at the refined step in the important ones).
    fn hierarchical_samples<S: Sampler>(
        &self,
        rays: &[(Ray, Option<(f32, f32)>)],
        params: MarchParams,
        refine: u32,
        coarse: &CoarseDensity,
        sampler: &S,
        s: &mut TileScratch,
    ) {
        let c = &mut s.coarse;
        let coarse_step = params.step * coarse.step_factor() as f32;
        c.samples.clear();
        c.bins.clear();
        c.spans.clear();
        c.walked.clear();
        for (ray, range) in rays {
            let first_bin = c.bins.len();
            let start = c.samples.samples.len();
            sampler.sample(ray, params, *range, &mut c.samples);
            c.walked.push((start, c.samples.samples.len()));
            let mut i = start;
            let end = c.samples.samples.len();
            while i < end {
                let k = (c.samples.samples[i].t / coarse_step).floor();
                let mut j = i + 1;
                while j < end && (c.samples.samples[j].t / coarse_step).floor() == k {
                    j += 1;
                }
                c.bins.push(CoarseBin { k: k as i64, middle: (i + j) / 2, count: (j - i) as u32 });
                i = j;
            }
            c.spans.push((first_bin, c.bins.len()));
        }
        c.rounds.reset(c.spans.iter().copied());
        c.plans.resize_with(rays.len(), CoarsePlan::default);
        for p in &mut c.plans[..rays.len()] {
            p.clear();
        }
        loop {
            c.positions.clear();
            c.owner.clear();
            c.picked.clear();
            let (samples, bins) = (&c.samples.samples, &c.bins);
            let (positions, owner, picked) = (&mut c.positions, &mut c.owner, &mut c.picked);
            let taken = c.rounds.round(8, |r, b| {
                positions.push(self.cube.to_unit(samples[bins[b].middle].position));
                owner.push(r as u32);
                picked.push(b as u32);
            });
            if taken == 0 {
                break;
            }
            s.coarse_samples += taken as u64;
            coarse.density(self, &c.positions, &mut c.decoder, &mut c.sigma);
            for k in 0..c.owner.len() {
                let r = c.owner[k] as usize;
                let bin = c.bins[c.picked[k] as usize];
                if let Some(w) = c.rounds.absorb(r, c.sigma[k], bin.count as f32 * params.step) {
                    let last = c.rounds.transmittance(r) < MIN_TRANSMITTANCE;
                    c.plans[r].record(bin.k, w, last);
                }
            }
        }
        s.samples.stats.merge(&c.samples.stats);
        let refined = params.step / refine.max(1) as f32;
        for (r, (ray, range)) in rays.iter().enumerate() {
            let start = s.samples.samples.len();
            let (lo, hi) = range.map(|(a, b)| open_range(a, b)).unwrap_or((f32::NEG_INFINITY, f32::INFINITY));
            let walked = &c.samples;
            // The walk's samples of this ray.
            let (mut cursor, ray_end) = c.walked[r];
            let (out, dts) = (&mut s.samples, &mut s.sample_dt);
            c.plans[r].ranges(coarse_step, params.step, refined, |a, b, step| {
                let (a, b) = (a.max(lo), b.min(hi));
                if a > b {
                    return;
                }
                if step == params.step {
                    // The walk's own samples of the range, with their gradients.
                    while cursor < ray_end && walked.samples[cursor].t < a {
                        cursor += 1;
                    }
                    while cursor < ray_end && walked.samples[cursor].t <= b {
                        let mut smp = walked.samples[cursor];
                        let g = smp.gradient as usize;
                        if let (Some(f), Some(n)) = (walked.gradients.get(g), walked.rest_normals.get(g)) {
                            smp.gradient = out.gradients.len() as u32;
                            out.gradients.push(*f);
                            out.rest_normals.push(*n);
                        }
                        out.samples.push(smp);
                        cursor += 1;
                    }
                } else {
                    sampler.sample_within(ray, MarchParams { step, ..params }, (a, b), out);
                }
                dts.resize(out.samples.len(), step);
            });
            s.spans.push((start, s.samples.samples.len()));
        }
    }

    /// The round's weights in ray order (samples of one ray are contiguous and in order),
    /// the samples whose colour counts in `s.keep`, and each ray's key samples.
    fn weigh_round(&self, opts: &RenderOptions, s: &mut TileScratch) {
        s.weights.clear();
        s.keep.clear();
        for (k, &o) in s.owner.iter().enumerate() {
            let r = o as usize;
            let Some(wgt) = s.rounds.absorb(r, s.batch.sigma[k], s.round_dt[k]) else {
                s.weights.push(0.0);
                continue;
            };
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
    }

    /// Colours of the kept samples, accumulated into their rays; samples with a rest
    /// normal are reshaded at their deformed normal when the model is `lit`. Without
    /// `physics_aware` (the naive-warp baseline) directions stay in the world and the
    /// shading at rest.
    fn shade_round(&self, s: &mut TileScratch, reshading: Option<&Reshading>, physics_aware: bool) {
        let keep = std::mem::take(&mut s.keep);
        if !s.samples.gradients.is_empty() && physics_aware {
            // Deformed samples see their view direction turned into the canonical frame;
            // only those whose colour counts pay for the polar decomposition.
            for &k in &keep {
                let smp = &s.samples.samples[s.sample_index[k as usize] as usize];
                if smp.gradient != RaySample::NO_GRADIENT {
                    s.batch.dirs[k as usize] = canonical_dir(smp, &s.samples.gradients).to_array();
                }
            }
        }
        self.field.forward_colour_subset(&mut s.batch, &keep);
        if let Some(r) = reshading.filter(|_| !s.samples.rest_normals.is_empty()) {
            for (j, &k) in keep.iter().enumerate() {
                let smp = &s.samples.samples[s.sample_index[k as usize] as usize];
                let g = smp.gradient as usize;
                let (Some(f), Some(n)) = (s.samples.gradients.get(g), s.samples.rest_normals.get(g)) else {
                    continue;
                };
                let d_c = Vec3::from_array(s.batch.dirs[k as usize]).as_dvec3();
                let n_now = if physics_aware { deformed_normal(*f, *n) } else { *n };
                let k3 = r.factor(*n, d_c, n_now, smp.dir.as_dvec3());
                let rgb = &mut s.batch.rgb[3 * j..3 * j + 3];
                let out = Reshading::apply([rgb[0], rgb[1], rgb[2]], k3);
                rgb.copy_from_slice(&out);
            }
        }
        for (j, &k) in keep.iter().enumerate() {
            let k = k as usize;
            let r = s.owner[k] as usize;
            let wgt = s.weights[k];
            let a = &mut s.acc[r];
            for c in 0..3 {
                a[c] += wgt * s.batch.rgb[3 * j + c];
            }
            a[3] += wgt;
            a[4] += wgt * s.sample_t[k];
        }
        s.keep = keep;
    }
}
