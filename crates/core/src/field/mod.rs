//! The radiance field: a [`HashGrid`] position encoding, a density MLP
//! (encoding → hidden → 16; output 0 is log-density, 1..16 are geometry features) and a
//! view-dependent colour MLP (SH degree 4 of the view direction + the 15 geometry
//! features → hidden → hidden → 3, sigmoid). Evaluated on blocks of samples.

pub mod hash_grid;
pub mod mlp;
pub mod sh;

pub use hash_grid::{GridLevel, HashGrid, TouchedEntries, HASH_PRIMES};
pub use mlp::{Mlp, MlpActivations};

use crate::config::ModelConfig;
use glam::Vec3;
use rand::Rng;
use selvedge_types::camera::Aabb;
use sh::{sh_degree4, sh_degree4_jacobian, SH_COEFFS};

/// Width of the density MLP's output: log-density plus 15 geometry features.
pub const DENSITY_OUT: usize = 16;
/// Width of the colour MLP's input.
pub const COLOUR_IN: usize = SH_COEFFS + DENSITY_OUT - 1;
/// Log-density is clamped to ±this before `exp`, so density stays finite.
pub const MAX_LOG_DENSITY: f32 = 15.0;

/// σ = exp(clamp(raw)) with NaN treated as empty space.
#[inline(always)]
pub fn density_activation(raw: f32) -> f32 {
    if raw.is_nan() {
        return 0.0;
    }
    raw.clamp(-MAX_LOG_DENSITY, MAX_LOG_DENSITY).exp()
}

/// The colour activation; NaN (a diverged network) gives mid-grey rather than a NaN pixel.
#[inline(always)]
fn sigmoid(x: f32) -> f32 {
    if x.is_nan() {
        return 0.5;
    }
    1.0 / (1.0 + (-x).exp())
}

/// Maps world points into the encoding's unit cube: the cube on the box's minimum corner
/// whose edge is the box's longest edge, so grid cells are cubic in world space.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct UnitCube {
    /// World position of the cube's (0,0,0) corner.
    pub origin: Vec3,
    /// Edge length in world units.
    pub scale: f32,
}

impl UnitCube {
    /// The cube for a scene box.
    pub fn for_box(aabb: &Aabb) -> Self {
        UnitCube { origin: aabb.min, scale: aabb.size().max_element().max(f32::MIN_POSITIVE) }
    }
    /// World point → unit-cube coordinates.
    #[inline(always)]
    pub fn to_unit(&self, p: Vec3) -> [f32; 3] {
        ((p - self.origin) / self.scale).to_array()
    }
}

/// The trainable field.
#[derive(Debug, Clone)]
pub struct NerfField {
    /// Position encoding.
    pub grid: HashGrid,
    /// Density network.
    pub density: Mlp,
    /// Colour network.
    pub colour: Mlp,
}

/// Reusable buffers for evaluating (and differentiating) the field on a block of samples.
/// Fill `positions` (unit cube) and `dirs` (unit world directions), then call
/// [`NerfField::forward`].
#[derive(Debug, Clone, Default)]
pub struct FieldBatch {
    /// Sample positions in unit-cube coordinates.
    pub positions: Vec<[f32; 3]>,
    /// Unit view directions (world space), one per sample.
    pub dirs: Vec<[f32; 3]>,
    /// Density σ per sample (after [`NerfField::forward`]).
    pub sigma: Vec<f32>,
    /// Colour per sample, `[n × 3]`.
    pub rgb: Vec<f32>,
    enc: Vec<f32>,
    dens: MlpActivations,
    colour_in: Vec<f32>,
    col: MlpActivations,
    d_dens_out: Vec<f32>,
    d_colour_out: Vec<f32>,
    d_colour_in: Vec<f32>,
    d_enc: Vec<f32>,
    weight_scratch: Vec<f32>,
}

impl FieldBatch {
    /// Empties the sample lists, keeping capacity.
    pub fn clear(&mut self) {
        self.positions.clear();
        self.dirs.clear();
    }
    /// Number of samples.
    pub fn len(&self) -> usize {
        self.positions.len()
    }
    /// Whether there are no samples.
    pub fn is_empty(&self) -> bool {
        self.positions.is_empty()
    }
    /// The hash-grid encodings of the last density pass, `[n × L·F]`.
    pub fn encoding(&self) -> &[f32] {
        &self.enc
    }
    /// The encoding buffer, for [`NerfField::forward_encoded`]: it must hold one row per
    /// position, each the encoding of that position.
    pub fn encoding_mut(&mut self) -> &mut Vec<f32> {
        &mut self.enc
    }
}

/// Gradients of the loss w.r.t. every parameter of a [`NerfField`].
#[derive(Debug, Clone)]
pub struct FieldGrads {
    /// Hash-table gradient (layout of `HashGrid::params`), non-zero only at touched entries.
    pub grid: Vec<f32>,
    /// The entries `grid` is non-zero at.
    pub touched: TouchedEntries,
    /// Density MLP weight gradient.
    pub density: Vec<f32>,
    /// Colour MLP weight gradient.
    pub colour: Vec<f32>,
}

impl FieldGrads {
    /// Zero gradients shaped like `field`.
    pub fn zeros_like(field: &NerfField) -> Self {
        FieldGrads {
            grid: vec![0.0; field.grid.params.len()],
            touched: TouchedEntries::new(field.grid.entries()),
            density: vec![0.0; field.density.params.len()],
            colour: vec![0.0; field.colour.params.len()],
        }
    }
}

impl NerfField {
    /// A freshly initialised field for `config`.
    pub fn new(config: &ModelConfig, rng: &mut impl Rng) -> Self {
        let grid = HashGrid::new(config.grid, rng);
        let (density_dims, colour_dims) = Self::mlp_dims(config);
        NerfField { grid, density: Mlp::new(&density_dims, rng), colour: Mlp::new(&colour_dims, rng) }
    }

    /// A field of the right shape with zero parameters (for loading a checkpoint into).
    pub fn zeroed(config: &ModelConfig) -> Self {
        let (density_dims, colour_dims) = Self::mlp_dims(config);
        NerfField {
            grid: HashGrid::zeroed(config.grid),
            density: Mlp::zeroed(&density_dims),
            colour: Mlp::zeroed(&colour_dims),
        }
    }

    /// Layer widths of the density and colour MLPs for a configuration.
    pub fn mlp_dims(config: &ModelConfig) -> (Vec<usize>, Vec<usize>) {
        let density = vec![config.grid.output_dim(), config.density_hidden as usize, DENSITY_OUT];
        let mut colour = vec![COLOUR_IN];
        colour.extend(std::iter::repeat_n(config.colour_hidden as usize, config.colour_layers as usize));
        colour.push(3);
        (density, colour)
    }

    /// Total number of trainable parameters.
    pub fn parameter_count(&self) -> usize {
        self.grid.params.len() + self.density.params.len() + self.colour.params.len()
    }

    /// Density only (for the occupancy grid): fills `b.sigma` from `b.positions`.
    pub fn forward_density(&self, b: &mut FieldBatch) {
        let n = b.len();
        let d = self.grid.output_dim();
        b.enc.resize(n * d, 0.0);
        self.grid.encode_batch(&b.positions, &mut b.enc);
        self.density_from_encoding(b);
    }

    /// The density MLP on `b`'s encodings (already in [`FieldBatch::encoding_mut`]).
    fn density_from_encoding(&self, b: &mut FieldBatch) {
        let n = b.len();
        self.density.forward(&b.enc[..n * self.grid.output_dim()], n, &mut b.dens);
        b.sigma.clear();
        b.sigma.extend(b.dens.output().chunks_exact(DENSITY_OUT).map(|o| density_activation(o[0])));
    }

    /// Density and colour of every sample in `b`, keeping what the backward pass needs.
    pub fn forward(&self, b: &mut FieldBatch) {
        self.forward_density(b);
        self.colour_from_density(b);
    }

    /// As [`forward`](Self::forward), but `b`'s encodings were already written (e.g. kept
    /// from an earlier density-only pass over the same positions), so the hash grid is not
    /// read again.
    pub fn forward_encoded(&self, b: &mut FieldBatch) {
        self.density_from_encoding(b);
        self.colour_from_density(b);
    }

    fn colour_from_density(&self, b: &mut FieldBatch) {
        let n = b.len();
        b.colour_in.resize(n * COLOUR_IN, 0.0);
        let dens_out = b.dens.output();
        for s in 0..n {
            let row = &mut b.colour_in[s * COLOUR_IN..(s + 1) * COLOUR_IN];
            sh_degree4(b.dirs[s], &mut row[..SH_COEFFS]);
            row[SH_COEFFS..].copy_from_slice(&dens_out[s * DENSITY_OUT + 1..(s + 1) * DENSITY_OUT]);
        }
        self.colour.forward(&b.colour_in, n, &mut b.col);
        b.rgb.clear();
        b.rgb.extend(b.col.output().iter().map(|v| sigmoid(*v)));
    }

    /// Colour of a subset of samples after [`forward_density`](Self::forward_density): for
    /// each `keep[j]`, writes its colour to `b.rgb[3j..3j+3]`. Renderers call this only for
    /// samples whose compositing weight matters.
    pub fn forward_colour_subset(&self, b: &mut FieldBatch, keep: &[u32]) {
        let n = keep.len();
        b.colour_in.resize(n * COLOUR_IN, 0.0);
        let dens_out = b.dens.output();
        for (j, &s) in keep.iter().enumerate() {
            let s = s as usize;
            let row = &mut b.colour_in[j * COLOUR_IN..(j + 1) * COLOUR_IN];
            sh_degree4(b.dirs[s], &mut row[..SH_COEFFS]);
            row[SH_COEFFS..].copy_from_slice(&dens_out[s * DENSITY_OUT + 1..(s + 1) * DENSITY_OUT]);
        }
        self.colour.forward(&b.colour_in, n, &mut b.col);
        b.rgb.clear();
        b.rgb.extend(b.col.output().iter().map(|v| sigmoid(*v)));
    }

    /// Backward pass after [`forward`](Self::forward) on the same batch: `d_sigma` and
    /// `d_rgb` are dL/dσ and dL/d(rgb) per sample; parameter gradients are added to `g`.
    pub fn backward(&self, b: &mut FieldBatch, d_sigma: &[f32], d_rgb: &[f32], g: &mut FieldGrads) {
        self.mlps_backward(b, d_sigma, d_rgb, &mut g.colour, &mut g.density);
        self.grid.backward_batch(&b.positions, &b.d_enc, &mut g.grid, &mut g.touched);
    }

    /// Both MLPs backward after [`forward`](Self::forward): the colour network through its
    /// sigmoid, then the density network's outputs (log-density: exp activation,
    /// straight-through at the clamp; and the geometry features that fed the colour
    /// network). Weight gradients are added to `colour_grad` and `density_grad`; dL/d(SH
    /// of the direction) is left in `b.d_colour_in` and dL/d(encoding) in `b.d_enc`.
    fn mlps_backward(
        &self,
        b: &mut FieldBatch,
        d_sigma: &[f32],
        d_rgb: &[f32],
        colour_grad: &mut [f32],
        density_grad: &mut [f32],
    ) {
        let n = b.len();
        b.d_colour_out.clear();
        b.d_colour_out.extend(d_rgb[..n * 3].iter().zip(&b.rgb).map(|(d, c)| d * c * (1.0 - c)));
        b.d_colour_in.resize(n * COLOUR_IN, 0.0);
        self.colour.backward(&b.colour_in, n, &mut b.col, &b.d_colour_out, colour_grad, Some(&mut b.d_colour_in));
        b.d_dens_out.resize(n * DENSITY_OUT, 0.0);
        for s in 0..n {
            let row = &mut b.d_dens_out[s * DENSITY_OUT..(s + 1) * DENSITY_OUT];
            row[0] = d_sigma[s] * b.sigma[s];
            row[1..].copy_from_slice(&b.d_colour_in[s * COLOUR_IN + SH_COEFFS..(s + 1) * COLOUR_IN]);
        }
        b.d_enc.resize(n * self.grid.output_dim(), 0.0);
        self.density.backward(&b.enc, n, &mut b.dens, &b.d_dens_out, density_grad, Some(&mut b.d_enc));
    }

    /// Backward pass w.r.t. the inputs after [`forward`](Self::forward) on the same batch:
    /// given dL/dσ and dL/d(rgb) per sample, writes dL/d(position) (unit-cube coordinates)
    /// to `d_pos` and dL/d(direction) (of the direction as given, not projected onto the
    /// sphere) to `d_dir`, one per sample. The parameters stay as they are: this is what
    /// carries a photometric error back into where a deformation put the samples.
    pub fn backward_inputs(
        &self,
        b: &mut FieldBatch,
        d_sigma: &[f32],
        d_rgb: &[f32],
        d_pos: &mut Vec<[f32; 3]>,
        d_dir: &mut Vec<[f32; 3]>,
    ) {
        let n = b.len();
        let mut scratch = std::mem::take(&mut b.weight_scratch);
        scratch.clear();
        scratch.resize(self.colour.params.len() + self.density.params.len(), 0.0);
        let (colour_scratch, density_scratch) = scratch.split_at_mut(self.colour.params.len());
        self.mlps_backward(b, d_sigma, d_rgb, colour_scratch, density_scratch);
        b.weight_scratch = scratch;
        d_dir.clear();
        d_dir.extend((0..n).map(|s| {
            let jac = sh_degree4_jacobian(b.dirs[s]);
            let d_sh = &b.d_colour_in[s * COLOUR_IN..s * COLOUR_IN + SH_COEFFS];
            let mut g = [0f32; 3];
            for (k, row) in jac.iter().enumerate() {
                for a in 0..3 {
                    g[a] += d_sh[k] * row[a];
                }
            }
            g
        }));
        d_pos.clear();
        d_pos.resize(n, [0.0; 3]);
        self.grid.position_gradient_batch(&b.positions, &b.d_enc, d_pos);
    }

    /// Density at a unit-cube point and its gradient w.r.t. that point (the outward normal
    /// of a surface is −∇σ / |∇σ| after the unit-cube → world scale).
    pub fn density_with_gradient(&self, p: [f32; 3]) -> (f32, [f32; 3]) {
        let d = self.grid.output_dim();
        let mut enc = vec![0.0; d];
        let mut jac = vec![0.0; d * 3];
        self.grid.encode_with_jacobian(p, &mut enc, &mut jac);
        let mut acts = MlpActivations::default();
        self.density.forward(&enc, 1, &mut acts);
        let raw = acts.output()[0];
        let sigma = density_activation(raw);
        let mut up = vec![0.0; DENSITY_OUT];
        up[0] = sigma;
        let mut scratch = vec![0.0; self.density.params.len()];
        let mut d_enc = vec![0.0; d];
        self.density.backward(&enc, 1, &mut acts, &up, &mut scratch, Some(&mut d_enc));
        let mut grad = [0f32; 3];
        for k in 0..d {
            for (a, g) in grad.iter_mut().enumerate() {
                *g += d_enc[k] * jac[k * 3 + a];
            }
        }
        (sigma, grad)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::HashGridConfig;
    use rand::SeedableRng;
    use rand_pcg::Pcg64;

    pub(crate) fn tiny_config() -> ModelConfig {
        ModelConfig {
            grid: HashGridConfig {
                levels: 4,
                features_per_level: 2,
                log2_table_size: 10,
                base_resolution: 4,
                finest_resolution: 32,
            },
            density_hidden: 16,
            colour_hidden: 16,
            colour_layers: 2,
            occupancy_resolution: 8,
            steps_per_diagonal: 64,
        }
    }

    fn field() -> NerfField {
        let mut rng = Pcg64::seed_from_u64(7);
        let mut f = NerfField::new(&tiny_config(), &mut rng);
        for v in f.grid.params.iter_mut() {
            *v = rng.gen_range(-0.5..0.5);
        }
        f
    }

    fn batch() -> FieldBatch {
        let mut b = FieldBatch::default();
        let mut rng = Pcg64::seed_from_u64(9);
        for _ in 0..6 {
            b.positions.push([rng.gen_range(0.05..0.95), rng.gen_range(0.05..0.95), rng.gen_range(0.05..0.95)]);
            let d = Vec3::new(rng.gen_range(-1.0..1.0), rng.gen_range(-1.0..1.0), rng.gen_range(-1.0..1.0)).normalize();
            b.dirs.push(d.to_array());
        }
        b
    }

    /// L = Σ a_s σ_s + Σ b_sc rgb_sc, checked against central differences for every
    /// parameter block.
    #[test]
    fn field_gradients_match_finite_differences() {
        let mut f = field();
        let mut b = batch();
        let n = b.len();
        let a: Vec<f32> = (0..n).map(|s| 0.3 - 0.1 * s as f32).collect();
        let c: Vec<f32> = (0..n * 3).map(|i| ((i % 5) as f32 - 2.0) * 0.2).collect();
        let loss = |f: &NerfField, b: &mut FieldBatch| -> f64 {
            f.forward(b);
            let ls: f64 = b.sigma.iter().zip(&a).map(|(s, w)| *s as f64 * *w as f64).sum();
            let lc: f64 = b.rgb.iter().zip(&c).map(|(s, w)| *s as f64 * *w as f64).sum();
            ls + lc
        };
        loss(&f, &mut b);
        let mut g = FieldGrads::zeros_like(&f);
        f.backward(&mut b, &a, &c, &mut g);
        let h = 1e-3f32;
        let mut check = |name: &str, get: &dyn Fn(&mut NerfField) -> &mut Vec<f32>, grad: &[f32]| {
            let len = get(&mut f).len();
            let mut checked = 0;
            let idx: Vec<usize> = if name == "grid" {
                (0..len).filter(|&i| grad[i] != 0.0).step_by(7).take(60).collect()
            } else {
                (0..len).step_by((len / 60).max(1)).collect()
            };
            for i in idx {
                let old = get(&mut f)[i];
                get(&mut f)[i] = old + h;
                let lp = loss(&f, &mut b);
                get(&mut f)[i] = old - h;
                let lm = loss(&f, &mut b);
                get(&mut f)[i] = old;
                let fd = (lp - lm) / (2.0 * h as f64);
                assert!((fd - grad[i] as f64).abs() < 3e-3 * (1.0 + fd.abs()), "{name}[{i}]: fd {fd} vs {}", grad[i]);
                checked += 1;
            }
            assert!(checked > 5, "{name}: only {checked} checked");
        };
        check("density", &|f| &mut f.density.params, &g.density);
        check("colour", &|f| &mut f.colour.params, &g.colour);
        check("grid", &|f| &mut f.grid.params, &g.grid);
    }

    #[test]
    fn density_position_gradient_matches_finite_differences() {
        let f = field();
        let p = [0.37f32, 0.61, 0.44];
        let (s, g) = f.density_with_gradient(p);
        let eval = |q: [f32; 3]| {
            let mut b = FieldBatch::default();
            b.positions.push(q);
            f.forward_density(&mut b);
            b.sigma[0]
        };
        assert!((s - eval(p)).abs() < 1e-5 * (1.0 + s));
        let h = 1e-4;
        for a in 0..3 {
            let (mut pp, mut pm) = (p, p);
            pp[a] += h;
            pm[a] -= h;
            let fd = (eval(pp) - eval(pm)) / (2.0 * h);
            assert!((fd - g[a]).abs() < 2e-2 * (1.0 + fd.abs()), "axis {a}: fd {fd} vs {}", g[a]);
        }
    }

    /// L = Σ a_s σ_s + Σ b_sc rgb_sc w.r.t. each sample's position and direction.
    #[test]
    fn input_gradients_match_finite_differences() {
        let f = field();
        let mut b = batch();
        let n = b.len();
        let a: Vec<f32> = (0..n).map(|s| 0.3 - 0.1 * s as f32).collect();
        let c: Vec<f32> = (0..n * 3).map(|i| ((i % 5) as f32 - 2.0) * 0.2).collect();
        let loss = |b: &mut FieldBatch| -> f64 {
            f.forward(b);
            let ls: f64 = b.sigma.iter().zip(&a).map(|(s, w)| *s as f64 * *w as f64).sum();
            let lc: f64 = b.rgb.iter().zip(&c).map(|(s, w)| *s as f64 * *w as f64).sum();
            ls + lc
        };
        loss(&mut b);
        let (mut d_pos, mut d_dir) = (Vec::new(), Vec::new());
        f.backward_inputs(&mut b, &a, &c, &mut d_pos, &mut d_dir);
        let h = 1e-4f32;
        // The interpolant has kinks on every level's cell faces: check the samples whose
        // difference stencil stays inside one cell of every level.
        let inside_cells = |p: [f32; 3]| {
            f.grid
                .levels()
                .iter()
                .all(|l| l.cell(p).1.iter().all(|fr| fr.min(1.0 - fr) > 4.0 * h * l.resolution as f32))
        };
        let checked: Vec<usize> = (0..n).filter(|&s| inside_cells(b.positions[s])).collect();
        assert!(checked.len() >= 2, "only {} samples away from cell faces", checked.len());
        for &s in &checked {
            for ax in 0..3 {
                for (which, grad) in [("position", d_pos[s][ax]), ("direction", d_dir[s][ax])] {
                    // The MLPs' ReLUs add kinks too: the closest of three step sizes counts
                    // (a difference across a kink is not the derivative).
                    let fd = |h: f32| {
                        let (mut bp, mut bm) = (b.clone(), b.clone());
                        if which == "position" {
                            bp.positions[s][ax] += h;
                            bm.positions[s][ax] -= h;
                        } else {
                            bp.dirs[s][ax] += h;
                            bm.dirs[s][ax] -= h;
                        }
                        (loss(&mut bp) - loss(&mut bm)) / (2.0 * h as f64)
                    };
                    let err = [h, 0.5 * h, 0.25 * h]
                        .map(|h| (fd(h) - grad as f64).abs() / (1.0 + fd(h).abs()))
                        .into_iter()
                        .fold(f64::INFINITY, f64::min);
                    assert!(err < 1e-2, "sample {s} {which} axis {ax}: relative error {err} ({grad}, fd {})", fd(h));
                }
            }
        }
    }

    #[test]
    fn forward_from_kept_encodings_matches_forward() {
        let f = field();
        let mut a = batch();
        f.forward(&mut a);
        let mut b = batch();
        let enc = a.encoding().to_vec();
        *b.encoding_mut() = enc;
        f.forward_encoded(&mut b);
        assert_eq!(a.sigma, b.sigma);
        assert_eq!(a.rgb, b.rgb);
    }

    #[test]
    fn batch_encoding_matches_single_point_encoding() {
        let f = field();
        let b = batch();
        let d = f.grid.output_dim();
        let mut all = vec![0.0; b.len() * d];
        f.grid.encode_batch(&b.positions, &mut all);
        for (s, p) in b.positions.iter().enumerate() {
            let mut one = vec![0.0; d];
            f.grid.encode(*p, &mut one);
            for k in 0..d {
                assert!((one[k] - all[s * d + k]).abs() < 1e-6, "sample {s} feature {k}");
            }
        }
    }

    #[test]
    fn density_activation_is_finite_for_any_input() {
        for raw in [f32::NAN, f32::INFINITY, f32::NEG_INFINITY, 1e30, -1e30, 0.0] {
            let s = density_activation(raw);
            assert!(s.is_finite() && s >= 0.0, "raw {raw} gave {s}");
        }
    }
}
