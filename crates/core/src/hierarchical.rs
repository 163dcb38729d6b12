//! The hierarchical query of the paper (§II.C): a coarse pass reads only the hash grid's
//! low-resolution levels through a light decoder ([`CoarseDensity`]) at a long step and
//! finds each ray's critical interval; the fine pass samples the full model there only,
//! at a shorter step where the coarse weight is high (importance), and skips the rest.
//!
//! The light decoder is not trained with the field: it is distilled from the trained
//! density afterwards ([`CoarseDensity::distil`]), towards the density averaged over a
//! cube one coarse step wide, so a thin sheet that a point sample at the coarse step
//! would miss still shows up with about its optical depth. Its loss punishes
//! underestimates more than overestimates: a coarse pass that misses a surface leaves a
//! hole, one that finds too much only costs fine samples.
//!
//! Both passes share one walk of the ray's fine lattice through the occupancy grid (the
//! cheap part: a bit test per point, and for a deformed scene the map of the points near
//! the fabric): its samples are grouped into coarse bins, so no occupied stretch is ever
//! stepped over, and the light decoder is evaluated once per bin, at its middle sample,
//! over the bin's occupied length. [`CoarsePlan`] turns one ray's coarse weights into the
//! bins of the fine pass, whose samples the full model evaluates; the tile renderer
//! (`render::view`) runs both passes.

use crate::field::{density_activation, Mlp, MlpActivations};
use crate::model::NerfModel;
use crate::train::adam::{Adam, AdamParams};
use glam::Vec3;
use rand::{Rng, SeedableRng};
use rand_pcg::Pcg64;

/// A coarse bin whose coarse weight reaches this is sampled finely (with its neighbours).
pub const CRITICAL_WEIGHT: f32 = 1e-3;
/// A coarse bin whose coarse weight reaches this is sampled at the refined step.
pub const IMPORTANT_WEIGHT: f32 = 0.05;

/// The light decoder of the coarse pass: the first `levels` levels of the model's hash
/// grid (a constant input for a bias) → `hidden` → log-density.
#[derive(Debug, Clone)]
pub struct CoarseDensity {
    levels: usize,
    step_factor: u32,
    mlp: Mlp,
}

/// How the light decoder is distilled.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CoarseOptions {
    /// Hash levels it reads (the coarsest ones).
    pub levels: usize,
    /// Width of its one hidden layer.
    pub hidden: usize,
    /// Coarse step as a multiple of the model's fine step.
    pub step_factor: u32,
    /// Training points (three quarters in occupied cells, the rest anywhere in the box).
    pub points: usize,
    /// Adam iterations over mini-batches of 4096.
    pub iterations: usize,
    /// Seed of the points and the initial weights.
    pub seed: u64,
}

impl Default for CoarseOptions {
    fn default() -> Self {
        CoarseOptions { levels: 6, hidden: 32, step_factor: 4, points: 1 << 15, iterations: 1500, seed: 7 }
    }
}

/// How well the distilled decoder fits, on its own training points.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct DistilReport {
    /// RMS error of ln(max(σ, floor)) over the points.
    pub rms_log_error: f32,
    /// Fraction of points where the decoder's coarse-step opacity is below half the
    /// target's (where it might miss a surface).
    pub under_fraction: f32,
}

/// Scratch of the coarse decoder (reused across batches).
#[derive(Debug, Default)]
pub struct CoarseScratch {
    enc: Vec<f32>,
    input: Vec<f32>,
    acts: MlpActivations,
}

impl CoarseDensity {
    /// A decoder of `dims` weights `params` reading `levels` levels, for a coarse step of
    /// `step_factor` fine steps (as a checkpoint stores it); `None` if they do not fit
    /// together or a weight is not finite.
    pub fn from_parts(levels: usize, step_factor: u32, dims: &[usize], params: &[f32]) -> Option<Self> {
        let ok = dims.len() == 3
            && dims[2] == 1
            && dims[1] > 0
            && levels > 0
            && step_factor > 0
            && params.len() == dims[0] * dims[1] + dims[1]
            && params.iter().all(|p| p.is_finite());
        if !ok {
            return None;
        }
        let mut mlp = Mlp::zeroed(dims);
        mlp.params.copy_from_slice(params);
        Some(CoarseDensity { levels, step_factor, mlp })
    }

    /// Hash levels read.
    pub fn levels(&self) -> usize {
        self.levels
    }
    /// Coarse step in fine steps.
    pub fn step_factor(&self) -> u32 {
        self.step_factor
    }
    /// The decoder network (widths input, hidden, 1; weights `[out × in]` row-major).
    pub fn mlp(&self) -> &Mlp {
        &self.mlp
    }
    /// Whether it fits `model`'s hash grid (its input width is that grid's coarse levels).
    pub fn fits(&self, model: &NerfModel) -> bool {
        let g = &model.field.grid;
        self.levels <= g.levels().len() && self.mlp.input_dim() == self.levels * g.features() + 1
    }

    /// Coarse density of unit-cube points `positions` into `sigma`, for `model` (whose hash
    /// grid's coarse levels it reads).
    pub fn density(&self, model: &NerfModel, positions: &[[f32; 3]], s: &mut CoarseScratch, sigma: &mut Vec<f32>) {
        coarse_raw(self.levels, &self.mlp, model, positions, s);
        sigma.clear();
        sigma.extend(s.acts.output().iter().map(|&r| density_activation(r)));
    }

    /// Distils the decoder from `model`'s trained density: targets are the full density
    /// averaged over a cube one coarse step wide (8 stratified points) around each
    /// training point; the loss is the squared error of the log-density, four times
    /// heavier where the decoder is below its target, and only "not above" where the
    /// target is under the floor (the density whose opacity over a coarse step is 10⁻³).
    /// Inputs are standardised for the fit and the scaling folded into the weights.
    pub fn distil(model: &NerfModel, opts: CoarseOptions) -> (Self, DistilReport) {
        let grid = &model.field.grid;
        let levels = opts.levels.clamp(1, grid.levels().len());
        let din = levels * grid.features() + 1;
        let dims = vec![din, opts.hidden.max(1), 1];
        let mut rng = Pcg64::seed_from_u64(opts.seed);
        let coarse_step = model.march_params().step * opts.step_factor.max(1) as f32;
        let unit_step = coarse_step / model.cube.scale;
        let points = training_points(model, opts.points.max(64), &mut rng);
        // Targets: the full density averaged over the coarse cube around each point.
        let mut targets = vec![0f32; points.len()];
        let mut probe = Vec::with_capacity(points.len() * 8);
        for p in &points {
            for c in 0..8u32 {
                let u = Vec3::new(
                    ((c & 1) as f32 + rng.gen::<f32>()) / 2.0 - 0.5,
                    (((c >> 1) & 1) as f32 + rng.gen::<f32>()) / 2.0 - 0.5,
                    (((c >> 2) & 1) as f32 + rng.gen::<f32>()) / 2.0 - 0.5,
                );
                probe.push((Vec3::from_array(*p) + u * unit_step).clamp(Vec3::ZERO, Vec3::ONE).to_array());
            }
        }
        let full = full_density(model, &probe);
        for (t, chunk) in targets.iter_mut().zip(full.chunks_exact(8)) {
            *t = chunk.iter().sum::<f32>() / 8.0;
        }
        let floor = 1e-3 / coarse_step.max(f32::MIN_POSITIVE);
        let log_target: Vec<f32> = targets.iter().map(|&t| t.max(floor).ln()).collect();

        // The inputs once, standardised per column (coarse features vary little over the
        // band a surface lies in, and a sharp surface needs a steep function of them);
        // the standardisation is folded into the first layer afterwards.
        let mut scratch = CoarseScratch::default();
        let d = din - 1;
        let mut x = vec![0f32; points.len() * din];
        let mut enc = vec![0f32; points.len() * d];
        grid.encode_levels_batch(&points, levels, &mut enc);
        for (row, e) in x.chunks_exact_mut(din).zip(enc.chunks_exact(d.max(1))) {
            row[..d].copy_from_slice(&e[..d]);
            row[d] = 1.0;
        }
        let n = points.len() as f64;
        let mut mean = vec![0f32; din];
        let mut scale = vec![1f32; din];
        for j in 0..d {
            let m = x.chunks_exact(din).map(|r| f64::from(r[j])).sum::<f64>() / n;
            let v = x.chunks_exact(din).map(|r| (f64::from(r[j]) - m).powi(2)).sum::<f64>() / n;
            mean[j] = m as f32;
            scale[j] = (v.sqrt() as f32).max(1e-6);
        }
        for row in x.chunks_exact_mut(din) {
            for j in 0..d {
                row[j] = (row[j] - mean[j]) / scale[j];
            }
        }

        let mut mlp = Mlp::new(&dims, &mut rng);
        let mut adam = Adam::new(mlp.params.len());
        let mut grad = vec![0f32; mlp.params.len()];
        let mut acts = MlpActivations::default();
        let batch = 4096.min(points.len());
        let mut input = Vec::with_capacity(batch * din);
        let mut picked = Vec::with_capacity(batch);
        let mut d_out = Vec::with_capacity(batch);
        for it in 0..opts.iterations {
            input.clear();
            picked.clear();
            for _ in 0..batch {
                let i = rng.gen_range(0..points.len());
                input.extend_from_slice(&x[i * din..(i + 1) * din]);
                picked.push(i);
            }
            mlp.forward(&input, batch, &mut acts);
            d_out.clear();
            for (r, &i) in acts.output().iter().zip(&picked) {
                let y = log_target[i];
                // Above the floor the log-density itself; at the floor only "not more".
                let err = if targets[i] > floor { r - y } else { (r - y).max(0.0) };
                let w = if err < 0.0 { 4.0 } else { 1.0 };
                d_out.push(2.0 * w * err / batch as f32);
            }
            mlp.backward(&input, batch, &mut acts, &d_out, &mut grad, None);
            let lr = 1e-2 * (0.5 * (1.0 + (std::f32::consts::PI * it as f32 / opts.iterations as f32).cos())).max(0.02);
            let hp = AdamParams { lr, beta1: 0.9, beta2: 0.99, epsilon: 1e-15, weight_decay: 0.0, step: it as u32 + 1 };
            adam.update_dense(&mut mlp.params, &mut grad, &hp);
        }
        // Fold the standardisation into the first layer: W (x − μ)/s = (W/s) x − (W μ/s)·1.
        let hidden = dims[1];
        for o in 0..hidden {
            let row = &mut mlp.params[o * din..(o + 1) * din];
            let mut shift = 0f32;
            for j in 0..d {
                shift += row[j] * mean[j] / scale[j];
                row[j] /= scale[j];
            }
            row[d] -= shift;
        }
        let decoder = CoarseDensity { levels, step_factor: opts.step_factor.max(1), mlp };
        // The fit on every training point.
        let mut sigma = Vec::new();
        let (mut se, mut under) = (0f64, 0usize);
        for (chunk, tchunk) in points.chunks(4096).zip(targets.chunks(4096)) {
            decoder.density(model, chunk, &mut scratch, &mut sigma);
            for (&s, &t) in sigma.iter().zip(tchunk) {
                let e = f64::from(s.max(floor).ln() - t.max(floor).ln());
                se += e * e;
                let (a_s, a_t) = (1.0 - (-s * coarse_step).exp(), 1.0 - (-t * coarse_step).exp());
                if a_t > 0.01 && a_s < 0.5 * a_t {
                    under += 1;
                }
            }
        }
        let report = DistilReport {
            rms_log_error: (se / points.len() as f64).sqrt() as f32,
            under_fraction: under as f32 / points.len() as f32,
        };
        (decoder, report)
    }
}

/// The decoder's raw log-density of `positions` in `s.acts`.
fn coarse_raw(levels: usize, mlp: &Mlp, model: &NerfModel, positions: &[[f32; 3]], s: &mut CoarseScratch) {
    let n = positions.len();
    let grid = &model.field.grid;
    let d = levels.min(grid.levels().len()) * grid.features();
    s.enc.resize(n * d, 0.0);
    grid.encode_levels_batch(positions, levels, &mut s.enc);
    let din = d + 1;
    s.input.resize(n * din, 0.0);
    for (i, row) in s.input.chunks_exact_mut(din).enumerate() {
        row[..d].copy_from_slice(&s.enc[i * d..(i + 1) * d]);
        row[d] = 1.0;
    }
    mlp.forward(&s.input, n, &mut s.acts);
}

/// Unit-cube training points: three quarters uniform in occupied cells, a quarter uniform
/// in the box (so empty space is learnt as empty).
fn training_points(model: &NerfModel, n: usize, rng: &mut Pcg64) -> Vec<[f32; 3]> {
    let occ = &model.occupancy;
    let occupied: Vec<usize> = (0..occ.len()).filter(|&i| occ.is_occupied_index(i)).collect();
    let (lo, size) = (model.aabb.min, model.aabb.size());
    let cell = occ.cell_size();
    (0..n)
        .map(|k| {
            let world = if k % 4 != 3 && !occupied.is_empty() {
                let c = occ.coords(occupied[rng.gen_range(0..occupied.len())]);
                occ.cell_min(c) + Vec3::new(rng.gen(), rng.gen(), rng.gen()) * cell
            } else {
                lo + Vec3::new(rng.gen(), rng.gen(), rng.gen()) * size
            };
            model.cube.to_unit(world.clamp(model.aabb.min, model.aabb.max))
        })
        .collect()
}

/// The full model's density at unit-cube points, in parallel blocks.
fn full_density(model: &NerfModel, points: &[[f32; 3]]) -> Vec<f32> {
    use rayon::prelude::*;
    points
        .par_chunks(4096)
        .map_init(crate::field::FieldBatch::default, |b, chunk| {
            b.clear();
            b.positions.extend_from_slice(chunk);
            b.dirs.resize(chunk.len(), [0.0, 0.0, 1.0]);
            model.field.forward_density(b);
            b.sigma.clone()
        })
        .flatten_iter()
        .collect()
}

/// One ray's coarse pass turned into the fine pass's bins: coarse bin k is the distance
/// range [k·Δ, (k + 1)·Δ) of the coarse step Δ (its coarse sample sits at its centre).
#[derive(Debug, Clone, Default)]
pub struct CoarsePlan {
    bins: Vec<(i64, bool)>,
}

impl CoarsePlan {
    /// Empties the plan.
    pub fn clear(&mut self) {
        self.bins.clear();
    }

    /// Records coarse bin `k` (of the coarse step) with compositing weight `weight`;
    /// `last` when the ray's coarse transmittance ran out in it. A bin of weight ≥
    /// [`CRITICAL_WEIGHT`] is kept with the bin after it (two after the last, for a coarse
    /// estimate that saturates early); one of weight ≥ [`IMPORTANT_WEIGHT`] is marked for
    /// the refined step. No bin before is added: a bin's coarse sample stands for exactly
    /// the fine lattice points it holds, and a bin before the surface would cost every one
    /// of them (behind it, the fine pass has terminated and they cost nothing).
    pub fn record(&mut self, k: i64, weight: f32, last: bool) {
        let critical = weight >= CRITICAL_WEIGHT; // false for NaN
        if !critical && !last {
            return;
        }
        let important = weight >= IMPORTANT_WEIGHT;
        let after = if last { 2 } else { 1 };
        for j in k..=k + after {
            self.push(j, important && j == k);
        }
    }

    fn push(&mut self, k: i64, important: bool) {
        match self.bins.iter_mut().rev().take(4).find(|b| b.0 == k) {
            Some(b) => b.1 |= important,
            None => self.bins.push((k, important)),
        }
    }

    /// The fine pass's distance ranges in order along the ray, each with its step:
    /// `(a, b, step)` with the lattice points a ≤ t ≤ b to sample (b stops short of the
    /// next bin's first point). They cover the hull of the kept bins (a faint bin between
    /// two critical ones is marched too, as the GPU's single fine job per pixel does);
    /// adjacent bins of one step are joined.
    pub fn ranges(&mut self, coarse_step: f32, fine_step: f32, refined_step: f32, mut out: impl FnMut(f32, f32, f32)) {
        self.bins.sort_unstable_by_key(|b| b.0);
        self.bins.dedup_by(|b, a| {
            if a.0 == b.0 {
                a.1 |= b.1;
                true
            } else {
                false
            }
        });
        // Fill the gaps of the hull.
        let (Some(&(lo, _)), Some(&(hi, _))) = (self.bins.first(), self.bins.last()) else {
            return;
        };
        if (hi - lo + 1) as usize > self.bins.len() {
            let kept = std::mem::take(&mut self.bins);
            let mut it = kept.into_iter().peekable();
            for k in lo..=hi {
                let important = it.next_if(|b| b.0 == k).is_some_and(|b| b.1);
                self.bins.push((k, important));
            }
        }
        let mut run: Option<(i64, i64, f32)> = None;
        for &(k, important) in &self.bins {
            let step = if important { refined_step } else { fine_step };
            run = match run {
                Some((a, b, s)) if b + 1 == k && s == step => Some((a, k, s)),
                Some((a, b, s)) => {
                    out(a as f32 * coarse_step, (b + 1) as f32 * coarse_step - 0.5 * s, s);
                    Some((k, k, step))
                }
                None => Some((k, k, step)),
            };
        }
        if let Some((a, b, s)) = run {
            out(a as f32 * coarse_step, (b + 1) as f32 * coarse_step - 0.5 * s, s);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_plan_keeps_critical_bins_with_the_next_and_joins_runs() {
        let mut plan = CoarsePlan::default();
        // Bins 10 (faint), 11 (critical), 12 (important, the last).
        plan.record(10, 1e-4, false);
        plan.record(11, 0.01, false);
        plan.record(12, 0.9, true);
        let mut ranges = Vec::new();
        plan.ranges(1.0, 0.25, 0.125, |a, b, s| ranges.push((a, b, s)));
        // Bin 11 at the fine step, 12 refined, 13–14 (after the last) fine; the faint
        // bin 10 is skipped.
        assert_eq!(ranges, vec![(11.0, 11.875, 0.25), (12.0, 12.9375, 0.125), (13.0, 14.875, 0.25)]);
        // A faint gap between two critical bins is inside the hull.
        let mut gap = CoarsePlan::default();
        gap.record(3, 0.5, false);
        gap.record(7, 0.002, false);
        let mut ranges = Vec::new();
        gap.ranges(1.0, 0.5, 0.25, |a, b, s| ranges.push((a, b, s)));
        assert_eq!(ranges, vec![(3.0, 3.875, 0.25), (4.0, 8.75, 0.5)]);
        // A ray whose coarse pass saw nothing has no fine pass.
        let mut empty = CoarsePlan::default();
        empty.record(3, 0.0, false);
        let mut n = 0;
        empty.ranges(1.0, 0.25, 0.25, |_, _, _| n += 1);
        assert_eq!(n, 0);
    }

    #[test]
    fn a_nan_weight_is_not_critical_but_a_last_bin_still_pads() {
        let mut plan = CoarsePlan::default();
        plan.record(5, f32::NAN, false);
        let mut n = 0;
        plan.ranges(1.0, 0.5, 0.5, |_, _, _| n += 1);
        assert_eq!(n, 0);
        plan.record(5, f32::NAN, true);
        let mut ranges = Vec::new();
        plan.ranges(1.0, 0.5, 0.5, |a, b, s| ranges.push((a, b, s)));
        assert_eq!(ranges, vec![(5.0, 7.75, 0.5)]);
    }
}
