//! The photometric error of a deformed view and its gradient w.r.t. the displacement
//! field's node values: what a fit of the deformation to photographs descends along
//! (issue 15, "gradients through the deformed renderer").
//!
//! Forward, per ray: the deformed march of [`super::sampler`] (the same lattice, the same
//! classification), the field at each sample's canonical point seen along Rᵀd, a lit
//! model's reshading at F⁻ᵀn, and the compositing of eqs. 4–5 over the target's
//! background. The loss is the mean over rays of w ‖C − C*‖² (w a pixel's weight). Backward, in reverse order:
//! [`composite_backward`], [`Reshading::apply_backward`] and
//! [`Reshading::factor_backward`], [`deformed_normal_backward`], the field's input
//! gradients ([`crate::field::NerfField::backward_inputs`]: position and view direction),
//! the polar rotation's ([`rotation_backward`]), and last each fabric sample's chain to the
//! nodes ([`SheetDeformation::fabric_backward`]). Which samples exist and where the band
//! ends are piecewise constant in u: the gradient is that of the piece the current field
//! lies on, exact there.

use glam::{DMat3, DVec3, Vec3};
use rayon::prelude::*;

use super::canonical_map::{FabricPoint, NodalGradient, SampleMap};
use super::polar::{polar_decomposition, rotation_backward};
use super::sampler::DeformedSampler;
use crate::appearance::{deformed_normal, deformed_normal_backward, Reshading};
use crate::field::FieldBatch;
use crate::model::NerfModel;
use crate::render::{composite, composite_backward};
use crate::sampler::{walk_lattice, LatticePoint};
use selvedge_types::camera::Ray;

/// Rays per parallel task (their samples go through the field in one batch).
const TILE: usize = 64;

/// One observed pixel: its ray, the colour seen and the background it was seen on.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PixelTarget {
    /// The camera ray through the pixel.
    pub ray: Ray,
    /// The observed colour composited on `background` (sRGB-encoded, 0..1).
    pub rgb: [f32; 3],
    /// The background the observation and the render are composited on.
    pub background: [f32; 3],
    /// The pixel's weight in the loss (1, or an importance weight 1/(N p) for pixels
    /// drawn with probability p from N).
    pub weight: f32,
}

/// The loss over a set of pixels and its gradient.
#[derive(Debug, Clone, PartialEq)]
pub struct PhotometricGradient {
    /// Mean over rays of w ‖C − C*‖² (C composited on the pixel's background, w the
    /// pixel's weight).
    pub loss: f64,
    /// dL/d(node value) of the displacement field.
    pub gradient: NodalGradient,
    /// Rays evaluated.
    pub rays: usize,
    /// Samples on the moving fabric (the only ones u reaches).
    pub fabric_samples: u64,
}

/// A sample of the forward pass with what its backward needs.
#[derive(Debug, Clone, Copy)]
struct Sample {
    /// World view direction.
    dir: Vec3,
    /// The fabric point it maps to (None: static scene, no dependence on u).
    fabric: Option<FabricPoint>,
}

#[derive(Default)]
struct Scratch {
    batch: FieldBatch,
    samples: Vec<Sample>,
    spans: Vec<(usize, usize)>,
    raw_rgb: Vec<f32>,
    shaded: Vec<f32>,
    factors: Vec<[f64; 3]>,
    normals: Vec<(DVec3, DVec3)>,
    d_sigma: Vec<f32>,
    d_rgb: Vec<f32>,
    d_pos: Vec<[f32; 3]>,
    d_dir: Vec<[f32; 3]>,
}

impl NerfModel {
    /// The photometric loss of `targets` under the deformation of `sampler` (made by
    /// [`NerfModel::deformed_sampler`] from this model) and its gradient w.r.t. the node
    /// values of that deformation's displacement field (module docs).
    pub fn photometric_gradient(&self, sampler: &DeformedSampler<'_>, targets: &[PixelTarget]) -> PhotometricGradient {
        let map = sampler.map();
        let zero = NodalGradient::zeros_like(map.displacement());
        let (loss, gradient, fabric_samples) = targets
            .par_chunks(TILE)
            .map_init(Scratch::default, |s, tile| {
                let mut g = zero.clone();
                let (loss, fabric) = self.tile_backward(sampler, tile, s, &mut g);
                (loss, g, fabric)
            })
            .reduce(
                || (0.0, zero.clone(), 0),
                |(la, mut ga, fa), (lb, gb, fb)| {
                    ga.add(&gb);
                    (la + lb, ga, fa + fb)
                },
            );
        let n = targets.len().max(1) as f64;
        let mut gradient = gradient;
        gradient.scale(1.0 / n);
        PhotometricGradient { loss: loss / n, gradient, rays: targets.len(), fabric_samples }
    }

    /// Forward and backward of one tile: the summed loss and fabric samples; the summed
    /// gradient is added to `grad`.
    fn tile_backward(
        &self,
        sampler: &DeformedSampler<'_>,
        tile: &[PixelTarget],
        s: &mut Scratch,
        grad: &mut NodalGradient,
    ) -> (f64, u64) {
        let map = sampler.map();
        let rest = map.rest();
        let grid = sampler.grid();
        let params = self.march_params();
        let dt = params.step;
        s.batch.clear();
        s.samples.clear();
        s.spans.clear();
        for target in tile {
            let ray = &target.ray;
            let start = s.samples.len();
            walk_lattice(ray, grid, params, 0.5, |_, p, c| {
                let i = grid.index(c);
                if !sampler.is_marked(i) {
                    if grid.is_occupied_index(i) {
                        s.batch.positions.push(self.cube.to_unit(p));
                        s.batch.dirs.push(ray.dir.to_array());
                        s.samples.push(Sample { dir: ray.dir, fabric: None });
                        return LatticePoint::Sampled;
                    }
                    return LatticePoint::EmptyCell;
                }
                match map.map_point(p.as_dvec3()) {
                    SampleMap::Fabric(f) => {
                        let x = p - f.displacement_world.as_vec3();
                        if !grid.is_occupied(x) {
                            return LatticePoint::Passed;
                        }
                        s.batch.positions.push(self.cube.to_unit(x));
                        s.batch.dirs.push(f.view_to_canonical(ray.dir.as_dvec3()).as_vec3().to_array());
                        s.samples.push(Sample { dir: ray.dir, fabric: Some(f) });
                        LatticePoint::Sampled
                    }
                    SampleMap::Static if grid.is_occupied_index(i) => {
                        s.batch.positions.push(self.cube.to_unit(p));
                        s.batch.dirs.push(ray.dir.to_array());
                        s.samples.push(Sample { dir: ray.dir, fabric: None });
                        LatticePoint::Sampled
                    }
                    _ => LatticePoint::Passed,
                }
            });
            s.spans.push((start, s.samples.len()));
        }
        if s.samples.is_empty() {
            return (tile.iter().map(|t| f64::from(t.weight) * sq_error(t.background, t.rgb)).sum(), 0);
        }
        self.field.forward(&mut s.batch);
        // A lit model shades every fabric sample at its deformed normal.
        let reshading = self.lighting.map(Reshading::new);
        s.raw_rgb.clone_from(&s.batch.rgb);
        s.shaded.clone_from(&s.batch.rgb);
        s.factors.clear();
        s.normals.clear();
        for (k, smp) in s.samples.iter().enumerate() {
            let (Some(r), Some(f)) = (reshading.as_ref(), smp.fabric.as_ref()) else {
                s.factors.push([1.0; 3]);
                s.normals.push((DVec3::ZERO, DVec3::ZERO));
                continue;
            };
            let n_rest = rest.normal_at(f.material[0], f.material[1]);
            let n_now = deformed_normal(f.gradient, n_rest);
            let d_c = Vec3::from_array(s.batch.dirs[k]).as_dvec3();
            let factor = r.factor(n_rest, d_c, n_now, smp.dir.as_dvec3());
            let raw = [s.raw_rgb[3 * k], s.raw_rgb[3 * k + 1], s.raw_rgb[3 * k + 2]];
            s.shaded[3 * k..3 * k + 3].copy_from_slice(&Reshading::apply(raw, factor));
            s.factors.push(factor);
            s.normals.push((n_rest, n_now));
        }
        let n = s.samples.len();
        s.d_sigma.clear();
        s.d_sigma.resize(n, 0.0);
        s.d_rgb.clear();
        s.d_rgb.resize(3 * n, 0.0);
        let mut loss = 0.0;
        for (target, &(a, b)) in tile.iter().zip(&s.spans) {
            let out = composite(&s.batch.sigma[a..b], &s.shaded[3 * a..3 * b], dt, target.background);
            loss += f64::from(target.weight) * sq_error(out.rgb, target.rgb);
            let d_out: [f32; 3] = std::array::from_fn(|c| 2.0 * target.weight * (out.rgb[c] - target.rgb[c]));
            composite_backward(
                &s.batch.sigma[a..b],
                &s.shaded[3 * a..3 * b],
                dt,
                &out,
                d_out,
                &mut s.d_sigma[a..b],
                &mut s.d_rgb[3 * a..3 * b],
            );
        }
        // Back through the reshading: dL/d(raw colour), and dL/dF, dL/dn_rest per sample.
        let mut shading_grads = vec![(DMat3::ZERO, DVec3::ZERO); n];
        for (k, smp) in s.samples.iter().enumerate() {
            let (Some(r), Some(f)) = (reshading.as_ref(), smp.fabric.as_ref()) else { continue };
            let raw = [s.raw_rgb[3 * k], s.raw_rgb[3 * k + 1], s.raw_rgb[3 * k + 2]];
            let d_out = [s.d_rgb[3 * k], s.d_rgb[3 * k + 1], s.d_rgb[3 * k + 2]];
            let (d_raw, d_factor) = Reshading::apply_backward(raw, s.factors[k], d_out);
            s.d_rgb[3 * k..3 * k + 3].copy_from_slice(&d_raw);
            let (n_rest, n_now) = s.normals[k];
            let d_c = Vec3::from_array(s.batch.dirs[k]).as_dvec3();
            let (d_rest, d_now) = r.factor_backward(n_rest, d_c, n_now, smp.dir.as_dvec3(), d_factor);
            let (d_f, d_n) = deformed_normal_backward(f.gradient, n_rest, d_now);
            shading_grads[k] = (d_f, d_rest + d_n);
        }
        // The field's colour network saw the raw colours.
        s.batch.rgb.clone_from(&s.raw_rgb);
        self.field.backward_inputs(&mut s.batch, &s.d_sigma, &s.d_rgb, &mut s.d_pos, &mut s.d_dir);
        let inv_scale = 1.0 / f64::from(self.cube.scale);
        let mut fabric = 0;
        for (k, smp) in s.samples.iter().enumerate() {
            let Some(f) = smp.fabric.as_ref() else { continue };
            fabric += 1;
            let d_x = Vec3::from_array(s.d_pos[k]).as_dvec3() * inv_scale;
            let (mut d_f, d_n) = shading_grads[k];
            // d_c = Rᵀ d: dL/dR = d ⊗ dL/dd_c.
            let g_dc = Vec3::from_array(s.d_dir[k]).as_dvec3();
            if g_dc != DVec3::ZERO {
                if let Some(p) = polar_decomposition(f.gradient) {
                    let d = smp.dir.as_dvec3();
                    let d_r = DMat3::from_cols(d * g_dc.x, d * g_dc.y, d * g_dc.z);
                    d_f += rotation_backward(&p, d_r);
                }
            }
            map.fabric_backward(f, d_x, d_f, d_n, grad);
        }
        (loss, fabric)
    }
}

fn sq_error(a: [f32; 3], b: [f32; 3]) -> f64 {
    (0..3).map(|c| f64::from(a[c] - b[c]).powi(2)).sum()
}
