//! The training loop. Each step draws rays uniformly over all pixels of all training
//! images (at a random point inside the pixel, so the field learns the pixel's area, as a
//! supersampled image shows it), composites them over a random background (so alpha is
//! learned, not baked in), and takes one Adam step.
//!
//! Determinism: the batch is split into one fixed chunk per rayon thread, each with its
//! own RNG stream and gradient buffers, reduced in chunk order — the same seed and thread
//! count give bit-identical models.

use crate::config::TrainConfig;
use crate::dataset::Dataset;
use crate::field::{FieldBatch, FieldGrads};
use crate::model::NerfModel;
use crate::render::{composite, composite_backward, Rounds};
use crate::sampler::{march, MarchParams};
use crate::train::adam::{Adam, AdamParams};
use glam::Vec3;
use rand::{Rng, SeedableRng};
use rand_pcg::Pcg64;
use rayon::prelude::*;

/// Marched samples per block of rays; the block's density rounds and its full
/// forward/backward pass (on the samples in front of each ray's termination) run together.
const MARCH_BLOCK_SAMPLES: usize = 8192;
/// Samples per ray in one density-only round of early termination.
const ROUND_SAMPLES: usize = 16;

/// What one training step did.
#[derive(Debug, Clone, Copy, PartialEq, Default, serde::Serialize)]
pub struct StepStats {
    /// 1-based step number.
    pub step: u32,
    /// Mean loss per ray and channel.
    pub loss: f32,
    /// Mean squared colour error of the batch (for a running PSNR).
    pub mse: f32,
    /// Rays in the batch.
    pub rays: u32,
    /// Network samples (forward + backward) in the batch.
    pub samples: u32,
    /// Samples marched (all of them get a density-only pass; `samples` of them a full one).
    pub marched: u32,
    /// Learning rate used.
    pub lr: f32,
    /// Occupied fraction of the occupancy grid after this step.
    pub occupied: f32,
}

/// Per-task state: gradients and reusable buffers.
struct Task {
    grads: FieldGrads,
    batch: FieldBatch,
    t: Vec<f32>,
    rays: Vec<RayItem>,
    d_sigma: Vec<f32>,
    d_rgb: Vec<f32>,
    owner: Vec<u32>,
    rounds: Rounds,
    enc_store: Vec<f32>,
    loss: f64,
    sq: f64,
    samples: u64,
    marched: u64,
}

#[derive(Clone, Copy)]
struct RayItem {
    origin: Vec3,
    dir: Vec3,
    target: [f32; 3],
    bg: [f32; 3],
    start: usize,
    end: usize,
    used: usize,
}

/// Trains a [`NerfModel`] on a dataset's training split.
pub struct Trainer<'a> {
    model: NerfModel,
    data: &'a Dataset,
    cfg: TrainConfig,
    seed: u64,
    step: u32,
    rays_per_batch: usize,
    pixel_offsets: Vec<u64>,
    tasks: Vec<Task>,
    adam_grid: Adam,
    adam_density: Adam,
    adam_colour: Adam,
    occupancy_updates: u32,
}

fn huber(x: f32, delta: f32) -> (f32, f32) {
    if x.abs() <= delta {
        (0.5 * x * x / delta, x / delta)
    } else {
        (x.abs() - 0.5 * delta, x.signum())
    }
}

impl<'a> Trainer<'a> {
    /// A trainer for `model` on `data` (which must have at least one frame).
    pub fn new(model: NerfModel, data: &'a Dataset, cfg: TrainConfig, seed: u64) -> Self {
        let mut pixel_offsets = vec![0u64];
        for f in &data.frames {
            let last = pixel_offsets[pixel_offsets.len() - 1];
            pixel_offsets.push(last + f.image.width as u64 * f.image.height as u64);
        }
        let n_tasks = rayon::current_num_threads().max(1);
        let tasks = (0..n_tasks)
            .map(|_| Task {
                grads: FieldGrads::zeros_like(&model.field),
                batch: FieldBatch::default(),
                t: Vec::new(),
                rays: Vec::new(),
                d_sigma: Vec::new(),
                d_rgb: Vec::new(),
                owner: Vec::new(),
                rounds: Rounds::default(),
                enc_store: Vec::new(),
                loss: 0.0,
                sq: 0.0,
                samples: 0,
                marched: 0,
            })
            .collect();
        let f = &model.field;
        let initial_rays =
            (cfg.samples_per_batch as usize / (model.config.steps_per_diagonal as usize / 2).max(1)).max(64);
        Trainer {
            adam_grid: Adam::new(f.grid.params.len()),
            adam_density: Adam::new(f.density.params.len()),
            adam_colour: Adam::new(f.colour.params.len()),
            model,
            data,
            cfg,
            seed,
            step: 0,
            rays_per_batch: initial_rays,
            pixel_offsets,
            tasks,
            occupancy_updates: 0,
        }
    }

    /// The model being trained.
    pub fn model(&self) -> &NerfModel {
        &self.model
    }
    /// Gives the trained model back.
    pub fn into_model(self) -> NerfModel {
        self.model
    }
    /// Steps taken so far.
    pub fn steps(&self) -> u32 {
        self.step
    }

    /// Learning rate at training progress `p` ∈ [0, 1]: constant for the first half, then
    /// a geometric decay to a tenth at the end.
    pub fn learning_rate(&self, progress: f32) -> f32 {
        let p = progress.clamp(0.0, 1.0);
        let lr = self.cfg.learning_rate;
        if p < 0.5 {
            lr
        } else {
            lr * 0.1f32.powf((p - 0.5) / 0.5)
        }
    }

    /// One optimisation step; `progress` (∈ [0, 1], the fraction of the training budget
    /// spent) drives the learning-rate schedule.
    pub fn step(&mut self, progress: f32) -> StepStats {
        self.step += 1;
        if self.step.is_multiple_of(self.cfg.occupancy_interval.max(1)) {
            self.refresh_occupancy();
        }
        let n_tasks = self.tasks.len();
        let rays_total = self.rays_per_batch;
        let per_task = rays_total.div_ceil(n_tasks);
        let (model, data, cfg, seed, step, offsets) =
            (&self.model, self.data, &self.cfg, self.seed, self.step, &self.pixel_offsets);
        self.tasks.par_iter_mut().enumerate().for_each(|(ti, task)| {
            let n = per_task.min(rays_total.saturating_sub(ti * per_task));
            let mut rng = Pcg64::seed_from_u64(mix(seed, step as u64, ti as u64));
            run_task(model, data, cfg, offsets, n, &mut rng, task);
        });
        // Reduce losses and counts in task order.
        let (mut loss, mut sq, mut samples, mut marched) = (0.0f64, 0.0f64, 0u64, 0u64);
        for t in &mut self.tasks {
            loss += t.loss;
            sq += t.sq;
            samples += t.samples;
            marched += t.marched;
        }
        let lr = self.learning_rate(progress);
        self.apply_gradients(lr);
        // Aim the next batch at the target sample count.
        // The batch size counts full-pass samples; density-only ones cost about a fifth.
        let mean = (samples as f64 + 0.2 * marched as f64) / rays_total.max(1) as f64;
        if mean > 0.0 {
            self.rays_per_batch = ((self.cfg.samples_per_batch as f64 / mean) as usize).clamp(64, 1 << 18);
        }
        let denom = (rays_total.max(1) * 3) as f64;
        StepStats {
            step: self.step,
            loss: (loss / denom) as f32,
            mse: (sq / denom) as f32,
            rays: rays_total as u32,
            samples: samples as u32,
            marched: marched as u32,
            lr,
            occupied: self.model.occupancy.occupied_count() as f32 / self.model.occupancy.len().max(1) as f32,
        }
    }

    fn apply_gradients(&mut self, lr: f32) {
        let hp = AdamParams {
            lr,
            beta1: self.cfg.beta1,
            beta2: self.cfg.beta2,
            epsilon: self.cfg.epsilon,
            weight_decay: 0.0,
            step: self.step,
        };
        let hp_mlp = AdamParams { weight_decay: self.cfg.mlp_weight_decay, ..hp };
        // MLPs: sum task gradients into the first task's buffers, then a dense step.
        let (first, rest) = self.tasks.split_at_mut(1);
        let g0 = &mut first[0].grads;
        for t in rest.iter_mut() {
            for (a, b) in g0.density.iter_mut().zip(t.grads.density.iter_mut()) {
                *a += *b;
                *b = 0.0;
            }
            for (a, b) in g0.colour.iter_mut().zip(t.grads.colour.iter_mut()) {
                *a += *b;
                *b = 0.0;
            }
        }
        self.adam_density.update_dense(&mut self.model.field.density.params, &mut g0.density, &hp_mlp);
        self.adam_colour.update_dense(&mut self.model.field.colour.params, &mut g0.colour, &hp_mlp);
        // Hash table: union of touched entries, then a sparse step in parallel chunks.
        let mut touched: Vec<u64> = first[0].grads.touched.words().to_vec();
        for t in rest.iter() {
            for (a, b) in touched.iter_mut().zip(t.grads.touched.words()) {
                *a |= *b;
            }
        }
        for t in self.tasks.iter_mut() {
            t.grads.touched.words_mut().fill(0);
        }
        let f = self.model.field.grid.features();
        const WORDS_PER_CHUNK: usize = 256;
        let floats = WORDS_PER_CHUNK * 64 * f;
        let mut task_chunks: Vec<std::vec::IntoIter<&mut [f32]>> =
            self.tasks.iter_mut().map(|t| t.grads.grid.chunks_mut(floats).collect::<Vec<_>>().into_iter()).collect();
        let n_chunks = touched.len().div_ceil(WORDS_PER_CHUNK);
        let mut per_chunk: Vec<Vec<&mut [f32]>> = Vec::with_capacity(n_chunks);
        for _ in 0..n_chunks {
            per_chunk.push(task_chunks.iter_mut().filter_map(|it| it.next()).collect());
        }
        let (m, v) = self.adam_grid.moments_mut();
        self.model
            .field
            .grid
            .params
            .par_chunks_mut(floats)
            .zip(m.par_chunks_mut(floats))
            .zip(v.par_chunks_mut(floats))
            .zip(touched.par_chunks(WORDS_PER_CHUNK))
            .zip(per_chunk.par_iter_mut())
            .for_each(|((((p, m), v), words), grads)| {
                Adam::update_entries(m, v, p, grads, words, f, &hp);
            });
    }

    /// Re-estimates cell densities (all cells during warm-up; afterwards one cell in eight
    /// in rotation plus every occupied cell) and rebuilds the occupancy bits. Occupied
    /// cells are probed at [`PROBES_OCCUPIED`] random points (the maximum counts), so a
    /// thin sheet crossing a cell is rarely missed and never flickers out.
    pub fn refresh_occupancy(&mut self) {
        let occ = &self.model.occupancy;
        let warm = self.step <= self.cfg.occupancy_warmup;
        let phase = self.occupancy_updates % 8;
        self.occupancy_updates += 1;
        let cells: Vec<u32> =
            (0..occ.len() as u32).filter(|&i| warm || i % 8 == phase || occ.is_occupied_index(i as usize)).collect();
        let cell = occ.cell_size();
        let seed = mix(self.seed, self.step as u64, 0xCE11);
        let model = &self.model;
        let dens: Vec<f32> = cells
            .par_chunks(2048)
            .enumerate()
            .flat_map_iter(|(ci, chunk)| {
                let mut rng = Pcg64::seed_from_u64(mix(seed, ci as u64, 1));
                let mut b = FieldBatch::default();
                let mut probes = Vec::with_capacity(chunk.len());
                for &c in chunk {
                    let lo = model.occupancy.cell_min(model.occupancy.coords(c as usize));
                    let k = if model.occupancy.is_occupied_index(c as usize) { PROBES_OCCUPIED } else { 1 };
                    for _ in 0..k {
                        let j = Vec3::new(rng.gen(), rng.gen(), rng.gen());
                        b.positions.push(model.cube.to_unit(lo + j * cell));
                    }
                    probes.push(k);
                }
                model.field.forward_density(&mut b);
                let mut out = Vec::with_capacity(chunk.len());
                let mut o = 0;
                for k in probes {
                    out.push(b.sigma[o..o + k].iter().fold(0.0f32, |a, &s| a.max(s)));
                    o += k;
                }
                out.into_iter()
            })
            .collect();
        let step = self.model.march_params().step;
        self.model.occupancy.update(&cells, &dens, self.cfg.occupancy_decay, self.cfg.occupancy_threshold, step);
    }
}

/// Random probes per occupied cell in an occupancy refresh.
pub const PROBES_OCCUPIED: usize = 4;

/// SplitMix-style mixing of seed, step and stream into one RNG seed.
fn mix(a: u64, b: u64, c: u64) -> u64 {
    let mut z = a ^ b.wrapping_mul(0x9E37_79B9_7F4A_7C15) ^ c.wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

fn run_task(
    model: &NerfModel,
    data: &Dataset,
    cfg: &TrainConfig,
    offsets: &[u64],
    n_rays: usize,
    rng: &mut Pcg64,
    task: &mut Task,
) {
    task.loss = 0.0;
    task.sq = 0.0;
    task.samples = 0;
    task.marched = 0;
    let total = offsets[offsets.len() - 1];
    if total == 0 || n_rays == 0 {
        return;
    }
    let mut params = model.march_params();
    params.max_samples = params.max_samples.min(cfg.max_samples_per_ray.max(1) as usize);
    draw_rays(model, data, offsets, n_rays, params, rng, task);
    // Early termination, as rendering does it: rays of a block advance together through
    // density-only rounds of ROUND_SAMPLES samples until their transmittance falls below
    // MIN_TRANSMITTANCE, so samples behind an opaque surface (e.g. the half of the box
    // behind a sheet, never observed and so never carved) are mostly never evaluated;
    // the samples in front of the termination point then take the full pass.
    let mut r0 = 0;
    while r0 < task.rays.len() {
        let mut r1 = r0;
        let mut count = 0;
        while r1 < task.rays.len()
            && (count == 0 || count + (task.rays[r1].end - task.rays[r1].start) <= MARCH_BLOCK_SAMPLES)
        {
            count += task.rays[r1].end - task.rays[r1].start;
            r1 += 1;
        }
        terminate_block(model, params.step, r0..r1, task);
        full_pass(model, cfg, params.step, n_rays, r0..r1, task);
        r0 = r1;
    }
}

/// Draws `n_rays` random training pixels (a jittered point in each, a random background
/// behind its alpha) and marches them on a jittered lattice into `task.t`.
fn draw_rays(
    model: &NerfModel,
    data: &Dataset,
    offsets: &[u64],
    n_rays: usize,
    params: MarchParams,
    rng: &mut Pcg64,
    task: &mut Task,
) {
    let total = offsets[offsets.len() - 1];
    task.t.clear();
    task.rays.clear();
    for _ in 0..n_rays {
        let u = rng.gen_range(0..total);
        let fi = offsets.partition_point(|&o| o <= u) - 1;
        let frame = &data.frames[fi];
        let local = u - offsets[fi];
        let w = frame.image.width as u64;
        let (i, j) = ((local % w) as u32, (local / w) as u32);
        let ray = frame.camera.ray_through(i as f32 + rng.gen::<f32>(), j as f32 + rng.gen::<f32>());
        let px = frame.image.pixel_f32(i, j);
        let bg = [rng.gen::<f32>(), rng.gen::<f32>(), rng.gen::<f32>()];
        let target = [0, 1, 2].map(|c| px[c] * px[3] + bg[c] * (1.0 - px[3]));
        let start = task.t.len();
        march(&ray, &model.occupancy, params, rng.gen::<f32>(), &mut task.t);
        task.rays.push(RayItem { origin: ray.origin, dir: ray.dir, target, bg, start, end: task.t.len(), used: 0 });
    }
}

/// The density-only rounds of rays `block`: each ray's `used` becomes the samples in
/// front of its termination point, whose encodings are kept in `task.enc_store` (by
/// index in `task.t`, relative to the block) so the full pass does not read the hash
/// grid again.
fn terminate_block(model: &NerfModel, dt: f32, block: std::ops::Range<usize>, task: &mut Task) {
    let enc_dim = model.field.grid.output_dim();
    let (r0, r1) = (block.start, block.end);
    let b = &mut task.batch;
    let block_first = task.rays[r0].start;
    task.enc_store.resize((task.rays[r1 - 1].end - block_first) * enc_dim, 0.0);
    for r in task.rays[r0..r1].iter_mut() {
        r.used = 0;
    }
    task.rounds.reset(task.rays[r0..r1].iter().map(|r| (r.start, r.end)));
    loop {
        b.clear();
        task.owner.clear();
        let (rays, t, owner) = (&task.rays[r0..r1], &task.t, &mut task.owner);
        let taken = task.rounds.round(ROUND_SAMPLES, |k, i| {
            let r = &rays[k];
            b.positions.push(model.cube.to_unit(r.origin + r.dir * t[i]));
            owner.push(k as u32);
        });
        if taken == 0 {
            break;
        }
        task.marched += b.len() as u64;
        model.field.forward_density(b);
        for (j, (&k, &s)) in task.owner.iter().zip(&b.sigma).enumerate() {
            if task.rounds.absorb(k as usize, s, dt).is_some() {
                let r = &mut task.rays[r0 + k as usize];
                let slot = r.start + r.used - block_first;
                task.enc_store[slot * enc_dim..(slot + 1) * enc_dim]
                    .copy_from_slice(&b.encoding()[j * enc_dim..(j + 1) * enc_dim]);
                r.used += 1;
            }
        }
    }
}

/// The full pass of rays `block` over their used samples: colour from the kept
/// encodings, the composite against the target (Huber loss), and the gradients into
/// `task.grads`.
fn full_pass(
    model: &NerfModel,
    cfg: &TrainConfig,
    dt: f32,
    n_rays: usize,
    block: std::ops::Range<usize>,
    task: &mut Task,
) {
    let enc_dim = model.field.grid.output_dim();
    let rays = &task.rays[block];
    let block_first = rays[0].start;
    let b = &mut task.batch;
    b.clear();
    let enc = b.encoding_mut();
    enc.clear();
    for r in rays {
        let (a, z) = ((r.start - block_first) * enc_dim, (r.start + r.used - block_first) * enc_dim);
        enc.extend_from_slice(&task.enc_store[a..z]);
    }
    for r in rays {
        for &t in &task.t[r.start..r.start + r.used] {
            b.positions.push(model.cube.to_unit(r.origin + r.dir * t));
            b.dirs.push(r.dir.to_array());
        }
    }
    if !b.is_empty() {
        model.field.forward_encoded(b);
    }
    task.d_sigma.resize(b.len(), 0.0);
    task.d_rgb.resize(b.len() * 3, 0.0);
    let scale = 1.0 / (n_rays as f32 * 3.0);
    let mut off = 0;
    for r in rays {
        let n = r.used;
        let (s, c) = (&b.sigma[off..off + n], &b.rgb[3 * off..3 * (off + n)]);
        let out = composite(s, c, dt, r.bg);
        let mut d_out = [0f32; 3];
        for k in 0..3 {
            let e = out.rgb[k] - r.target[k];
            let (l, g) = huber(e, cfg.huber_delta);
            task.loss += l as f64;
            task.sq += (e * e) as f64;
            d_out[k] = g * scale;
        }
        if n > 0 {
            composite_backward(
                s,
                c,
                dt,
                &out,
                d_out,
                &mut task.d_sigma[off..off + n],
                &mut task.d_rgb[3 * off..3 * (off + n)],
            );
        }
        off += n;
    }
    if !b.is_empty() {
        task.samples += b.len() as u64;
        model.field.backward(b, &task.d_sigma, &task.d_rgb, &mut task.grads);
    }
}
