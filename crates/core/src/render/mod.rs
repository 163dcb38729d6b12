//! Rendering a trained field on the CPU, the reference every other renderer must match.
//!
//! - [`composite`]: the compositing law of eqs. 4–5, its backward pass and the round
//!   scheduler of early termination ([`Rounds`]), shared with training;
//! - `view`: the tile renderer: samples from a [`crate::sampler::Sampler`] (the static
//!   scene or a deformed one), densities in batches, colour where the weight counts;
//! - [`jobs`]: chosen rays, whole or inside a distance range, with what a ray cache keeps.
//!
//! Entry points: [`NerfModel::render_view`], [`NerfModel::render_deformed`],
//! [`NerfModel::render_state`] (see [`crate::deform`]) and [`NerfModel::render_jobs`].

pub mod composite;
pub mod jobs;
mod view;

pub use composite::{absorb, composite, composite_backward, Composite, Rounds, MIN_TRANSMITTANCE};
pub use jobs::{RayJob, RayRecord, KEY_WEIGHT};

use crate::deform::{DeformError, DeformedSampler, MapStats, RestSheet};
use crate::model::NerfModel;
use crate::sampler::StaticSampler;
use selvedge_types::camera::Camera;
use selvedge_types::DeformationState;

/// Rays per tile (one rayon task, one scratch).
const TILE: usize = 128;

/// Settings of the CPU renderer.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RenderOptions {
    /// Samples evaluated per ray per round (rays of a tile advance together).
    pub samples_per_round: usize,
    /// Samples whose compositing weight is below this skip the colour network.
    pub min_weight: f32,
    /// The lighting to show a `lit` model under (e.g. its fitted lighting turned,
    /// [`crate::appearance::SheetLighting::rotated`]); `None`: the lighting it was fitted
    /// under. Reaches only samples that carry a rest normal (a deformed sampler's, or every
    /// fabric sample with [`DeformedSampler::with_every_normal`]).
    pub lighting: Option<crate::appearance::SheetLighting>,
    /// The naive-warp baseline (the report's comparison, not the station's renderer):
    /// deformed samples are still fetched from their canonical points, but the colour
    /// network sees the world view direction (no Rᵀ) and a lit model keeps each sample's
    /// rest shading (no deformed normal), as a plain displacement warp would.
    pub naive_warp: bool,
    /// How each ray's samples are found.
    pub query: Query,
}

impl Default for RenderOptions {
    fn default() -> Self {
        RenderOptions {
            samples_per_round: 16,
            min_weight: 1e-5,
            lighting: None,
            naive_warp: false,
            query: Query::Occupancy,
        }
    }
}

/// How a renderer finds the samples of a ray.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Query {
    /// Every lattice point in an occupied cell of the occupancy grid, at the model's step.
    #[default]
    Occupancy,
    /// The paper's hierarchical query ([`crate::hierarchical`]): a coarse pass with the
    /// light decoder finds each ray's critical interval, the fine pass samples only there,
    /// at the model's step divided by `refine` in the bins of high coarse weight. A model
    /// without a distilled decoder ([`NerfModel::coarse`]) marches as `Occupancy`.
    Hierarchical {
        /// Step division in the important bins (1: the model's step everywhere).
        refine: u32,
    },
}

impl RenderOptions {
    /// How `model`'s samples are reshaded under these options (`None` for a `radiance`
    /// model).
    pub fn reshading(&self, model: &NerfModel) -> Option<crate::appearance::Reshading> {
        let fitted = model.lighting?;
        Some(match self.lighting {
            Some(shown) => crate::appearance::Reshading::relit(fitted, shown),
            None => crate::appearance::Reshading::new(fitted),
        })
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
    /// Light-decoder evaluations of the hierarchical query's coarse pass (0 without it).
    pub coarse_samples: u64,
}

impl RenderedView {
    /// Mean density samples per pixel.
    pub fn samples_per_ray(&self) -> f64 {
        self.density_samples as f64 / (self.width as f64 * self.height as f64).max(1.0)
    }

    /// Mean light-decoder samples per pixel (the hierarchical query's coarse pass).
    pub fn coarse_samples_per_ray(&self) -> f64 {
        self.coarse_samples as f64 / (self.width as f64 * self.height as f64).max(1.0)
    }
}

/// A view of a deformed scene with the tally of how its samples were mapped.
#[derive(Debug, Clone, PartialEq)]
pub struct DeformedView {
    /// The rendered view.
    pub view: RenderedView,
    /// How the samples in cells near the fabric were mapped.
    pub stats: MapStats,
}

impl NerfModel {
    /// Renders a camera view on the CPU (the reference renderer).
    pub fn render_view(&self, camera: &Camera, opts: &RenderOptions) -> RenderedView {
        self.render_tiles(camera, opts, &self.static_sampler()).0
    }

    /// The trained scene as it is, sampled through this model's occupancy grid.
    pub fn static_sampler(&self) -> StaticSampler<'_> {
        StaticSampler::new(&self.occupancy)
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
        let (view, stats) = self.render_tiles(camera, opts, sampler);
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
}

#[cfg(test)]
mod tests {
    use super::*;
    use selvedge_types::scene::DisplacementField;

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

    /// Light from +x: the irradiance grows with the normal's x.
    fn light_from_plus_x() -> crate::appearance::SheetLighting {
        let mut l = crate::appearance::SheetLighting::uniform([0.5; 3]);
        l.coefficients[3] = [-0.4; 3]; // Y_3 = −0.4886 x
        l
    }

    #[test]
    fn a_lit_model_shades_the_dent_anew_and_leaves_the_rest_alone() {
        use crate::deform::tests::{press, sheet};
        let sh = sheet();
        let rest = RestSheet::new(&sh, None).unwrap_or_else(|e| panic!("{e}"));
        let u = press(&sh, 0.05);
        let map = rest.deform(&u, "press").unwrap_or_else(|e| panic!("{e}"));
        let zero = DisplacementField::zeros(11, 15, sh.width_m, sh.height_m).unwrap_or_else(|e| panic!("{e}"));
        let still_map = rest.deform(&zero, "zero").unwrap_or_else(|e| panic!("{e}"));
        let mut model = sheet_model(4);
        let cam = jobs_camera();
        let opts = RenderOptions::default();
        let radiance = model.render_deformed(&cam, &model.deformed_sampler(&map), &opts).view;
        let still = model.render_view(&cam, &opts);
        model.lighting = Some(light_from_plus_x());
        let lit = model.render_deformed(&cam, &model.deformed_sampler(&map), &opts).view;
        // At rest a lit model renders as trained, bit for bit, with or without the map.
        assert_eq!(model.render_view(&cam, &opts).rgba, still.rgba);
        assert_eq!(model.render_deformed(&cam, &model.deformed_sampler(&still_map), &opts).view.rgba, still.rgba);
        // Only pixels the press changed are reshaded; the dent's flank facing the light
        // (−x, its normal tilts towards +x) brightens and the other darkens.
        let (mut changed, mut brighter, mut darker) = (0, 0, 0);
        for p in 0..(cam.width * cam.height) as usize {
            let d: f32 = (0..3).map(|c| lit.rgba[4 * p + c] - radiance.rgba[4 * p + c]).sum();
            if d == 0.0 {
                continue;
            }
            assert_ne!(radiance.rgba[4 * p..4 * p + 4], still.rgba[4 * p..4 * p + 4], "pixel {p} did not move");
            changed += 1;
            let ray = cam.pixel_ray(p as u32 % cam.width, p as u32 / cam.width);
            let x = ray.at(lit.depth[p]).x;
            if d.abs() > 1e-3 {
                brighter += usize::from((x < -0.02) == (d > 0.0) && x.abs() > 0.02);
                darker += usize::from((x < -0.02) != (d > 0.0) && x.abs() > 0.02);
            }
        }
        assert!(changed > 50, "{changed} pixels reshaded");
        assert!(brighter > 10 * darker.max(1), "{brighter} pixels shaded as the light says, {darker} against it");
    }

    #[test]
    fn the_naive_warp_moves_the_same_density_but_keeps_rest_shading_and_world_directions() {
        use crate::deform::tests::{press, sheet};
        let sh = sheet();
        let rest = RestSheet::new(&sh, None).unwrap_or_else(|e| panic!("{e}"));
        let u = press(&sh, 0.05);
        let map = rest.deform(&u, "press").unwrap_or_else(|e| panic!("{e}"));
        let zero = DisplacementField::zeros(11, 15, sh.width_m, sh.height_m).unwrap_or_else(|e| panic!("{e}"));
        let still_map = rest.deform(&zero, "zero").unwrap_or_else(|e| panic!("{e}"));
        let mut model = sheet_model(4);
        model.lighting = Some(light_from_plus_x());
        let cam = jobs_camera();
        let naive_opts = RenderOptions { naive_warp: true, ..RenderOptions::default() };
        let sampler = model.deformed_sampler(&map);
        let aware = model.render_deformed(&cam, &sampler, &RenderOptions::default()).view;
        let naive = model.render_deformed(&cam, &sampler, &naive_opts).view;
        // The same geometry: every sample's density and position, so opacity and depth.
        assert_eq!(naive.depth, aware.depth);
        assert!(naive.rgba.chunks_exact(4).zip(aware.rgba.chunks_exact(4)).all(|(a, b)| a[3] == b[3]));
        // The colour differs where the dent turned the fabric.
        let differ = naive
            .rgba
            .chunks_exact(4)
            .zip(aware.rgba.chunks_exact(4))
            .filter(|(a, b)| (0..3).any(|c| (a[c] - b[c]).abs() > 1e-3))
            .count();
        assert!(differ > 50, "{differ} pixels shaded differently");
        // Undeformed, the baseline is the renderer, bit for bit.
        let still = model.deformed_sampler(&still_map);
        assert_eq!(
            model.render_deformed(&cam, &still, &naive_opts).view.rgba,
            model.render_deformed(&cam, &still, &RenderOptions::default()).view.rgba
        );
    }

    #[test]
    fn a_relit_view_changes_the_whole_sheet_and_no_change_is_bit_exact() {
        use crate::deform::tests::sheet;
        let sh = sheet();
        let rest = RestSheet::new(&sh, None).unwrap_or_else(|e| panic!("{e}"));
        let zero = DisplacementField::zeros(11, 15, sh.width_m, sh.height_m).unwrap_or_else(|e| panic!("{e}"));
        let map = rest.deform(&zero, "zero").unwrap_or_else(|e| panic!("{e}"));
        let mut model = sheet_model(7);
        let fitted = light_from_plus_x();
        model.lighting = Some(fitted);
        let cam = jobs_camera();
        let still = model.render_view(&cam, &RenderOptions::default());
        let sampler = model.deformed_sampler(&map).with_every_normal();
        let same = RenderOptions { lighting: Some(fitted), ..RenderOptions::default() };
        assert_eq!(model.render_deformed(&cam, &sampler, &same).view.rgba, still.rgba);
        // The light swung from +x to −x: the sheet (normal +z, no x) keeps its irradiance
        // level but a light from the front (+z) brightens it everywhere.
        let front = fitted.rotated(glam::DMat3::from_rotation_y(-std::f64::consts::FRAC_PI_2));
        let relit = model
            .render_deformed(&cam, &sampler, &RenderOptions { lighting: Some(front), ..RenderOptions::default() })
            .view;
        // (Pixels that see only the model's stray cells off the sheet stay as they were.)
        let (mut up, mut down, mut hit) = (0, 0, 0);
        for p in 0..(cam.width * cam.height) as usize {
            if still.rgba[4 * p + 3] > 0.5 && still.rgba[4 * p + 1] > 0.02 && still.rgba[4 * p + 1] < 0.98 {
                hit += 1;
                up += usize::from(relit.rgba[4 * p + 1] > still.rgba[4 * p + 1]);
                down += usize::from(relit.rgba[4 * p + 1] < still.rgba[4 * p + 1]);
            }
        }
        assert!(hit > 100 && up * 10 > hit * 7 && down == 0, "{up} of {hit} sheet pixels brightened, {down} darkened");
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
