//! A trained (or training) radiance field together with everything needed to render it:
//! its configuration, scene box, the field and the occupancy grid.

use crate::appearance::SheetLighting;
use crate::config::ModelConfig;
use crate::field::{FieldBatch, NerfField, UnitCube};
use crate::occupancy::OccupancyGrid;
use crate::sampler::MarchParams;
use glam::Vec3;
use rand::SeedableRng;
use rand_pcg::Pcg64;
use selvedge_types::camera::{Aabb, Camera};

/// The model: field + occupancy grid over a scene box.
#[derive(Debug, Clone)]
pub struct NerfModel {
    /// Shapes of every part.
    pub config: ModelConfig,
    /// The scene box the field lives in.
    pub aabb: Aabb,
    /// World → encoding coordinates.
    pub cube: UnitCube,
    /// The trainable field.
    pub field: NerfField,
    /// Empty-space skipping.
    pub occupancy: OccupancyGrid,
    /// The room's lighting fitted to the training images (the `lit` appearance): deformed
    /// and relit views are shaded at their new normals ([`crate::appearance`]). `None`:
    /// the `radiance` appearance, the rest shading moves with the texture.
    pub lighting: Option<SheetLighting>,
    /// The hierarchical query's light decoder, distilled from the trained density
    /// ([`crate::hierarchical::CoarseDensity::distil`]); `None` until distilled, and then
    /// every renderer marches with the occupancy grid alone.
    pub coarse: Option<crate::hierarchical::CoarseDensity>,
}

impl NerfModel {
    /// A freshly initialised model (deterministic for `seed`).
    pub fn new(config: ModelConfig, aabb: Aabb, seed: u64) -> Self {
        let mut rng = Pcg64::seed_from_u64(seed);
        let field = NerfField::new(&config, &mut rng);
        Self::from_parts(config, aabb, field, OccupancyGrid::new(aabb, config.occupancy_resolution))
    }

    /// Assembles a model from loaded parts.
    pub fn from_parts(config: ModelConfig, aabb: Aabb, field: NerfField, occupancy: OccupancyGrid) -> Self {
        NerfModel { config, aabb, cube: UnitCube::for_box(&aabb), field, occupancy, lighting: None, coarse: None }
    }

    /// Density σ at world points, evaluated in batches; 0 outside the scene box (the
    /// field is not defined there). For probes of the field such as the rest-sheet fit.
    pub fn density_at(&self, points: &[Vec3]) -> Vec<f32> {
        let mut out = vec![0.0; points.len()];
        let mut batch = FieldBatch::default();
        let inside: Vec<usize> = (0..points.len()).filter(|&i| self.aabb.contains(points[i])).collect();
        for chunk in inside.chunks(4096) {
            batch.clear();
            for &i in chunk {
                batch.positions.push(self.cube.to_unit(points[i]));
                batch.dirs.push([0.0, 0.0, 1.0]);
            }
            self.field.forward_density(&mut batch);
            for (k, &i) in chunk.iter().enumerate() {
                out[i] = batch.sigma[k];
            }
        }
        out
    }

    /// Sampling step and cap: `steps_per_diagonal` steps across the box diagonal.
    pub fn march_params(&self) -> MarchParams {
        let steps = self.config.steps_per_diagonal.max(1);
        MarchParams { step: self.aabb.size().length() / steps as f32, max_samples: steps as usize + 1 }
    }
}

impl ModelConfig {
    /// The default model with its finest grid resolution matched to the data: about two
    /// grid cells per pixel footprint at the box centre for the sharpest camera, clamped
    /// to [64, 4096]. A scene seen at 256² needs far less than a scene seen at 800².
    pub fn for_scene(aabb: &Aabb, cameras: &[Camera]) -> Self {
        let mut cfg = ModelConfig::default();
        let extent = aabb.size().max_element();
        let centre = aabb.center();
        let finest = cameras
            .iter()
            .filter_map(|c| {
                let dist = (c.position() - centre).length();
                let footprint = dist / c.fx.max(c.fy);
                (footprint.is_finite() && footprint > 0.0).then_some(2.0 * extent / footprint)
            })
            .fold(0.0f32, f32::max);
        if finest > 0.0 {
            cfg.grid.finest_resolution = (finest.round() as u32).clamp(64, 4096);
        }
        cfg.grid.base_resolution = cfg.grid.base_resolution.min(cfg.grid.finest_resolution);
        cfg
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn finest_resolution_follows_the_pixel_footprint() {
        let aabb = Aabb::new(Vec3::splat(-1.5), Vec3::splat(1.5));
        let cam = |w: u32| Camera::look_at(Vec3::new(0.0, 0.0, 4.0), Vec3::ZERO, Vec3::Y, 0.69, w, w);
        let lo = ModelConfig::for_scene(&aabb, &[cam(200)]);
        let hi = ModelConfig::for_scene(&aabb, &[cam(800)]);
        assert!(hi.grid.finest_resolution > 3 * lo.grid.finest_resolution);
        // 800 px Blender-like views: fx ≈ 1111, footprint 3.6 mm → about 1.7 k.
        assert!((1400..=2100).contains(&hi.grid.finest_resolution), "{}", hi.grid.finest_resolution);
    }
}
