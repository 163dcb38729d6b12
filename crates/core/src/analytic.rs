//! Models written down rather than trained: a field with exact, known geometry for tests
//! and benchmarks that need a sheet to look at without minutes of training (the bake's
//! round trip, the fit of a deformation to views).

use glam::Vec3;
use selvedge_types::camera::Aabb;
use selvedge_types::scene::SheetSpec;

use crate::config::{HashGridConfig, ModelConfig};
use crate::model::NerfModel;

/// The height (world z) of [`slab_model`]'s slab.
pub const SLAB_Z: f32 = 0.1;

/// A model in the box [−1, 1]² × [−0.5, 0.5] whose density is an opaque slab a few
/// lattice steps thick around z = [`SLAB_Z`] (log σ = 6 − 150·|z − SLAB_Z| per metre, from
/// ReLU units over the unit-cube z of level 0 and the constant 1 of the last level) and
/// whose other features are random, O(1), which the colour network turns into texture at
/// every scale. Occupied over x ∈ [−0.63, 0.63], y ∈ [−0.5, 0.5] about the slab: the
/// sheet of [`slab_sheet`].
pub fn slab_model() -> NerfModel {
    let config = ModelConfig {
        grid: HashGridConfig {
            levels: 6,
            features_per_level: 2,
            log2_table_size: 12,
            base_resolution: 2,
            finest_resolution: 96,
        },
        density_hidden: 16,
        colour_hidden: 16,
        colour_layers: 1,
        occupancy_resolution: 16,
        steps_per_diagonal: 256,
    };
    let aabb = Aabb::new(Vec3::new(-1.0, -1.0, -0.5), Vec3::new(1.0, 1.0, 0.5));
    let mut m = NerfModel::new(config, aabb, 5);
    let mut state = 0x9E37_79B9_7F4A_7C15u64;
    for v in m.field.grid.params.iter_mut() {
        state = state.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        *v = ((state >> 40) as f32 / (1u64 << 24) as f32) * 6.0 - 3.0;
    }
    let f = config.grid.features_per_level as usize;
    let levels = m.field.grid.levels().to_vec();
    let l0 = levels[0];
    let s0 = l0.resolution as usize + 1;
    for e in 0..l0.size as usize {
        m.field.grid.params[(l0.offset as usize + e) * f] = (e / (s0 * s0)) as f32 / l0.resolution as f32;
    }
    let last = levels[levels.len() - 1];
    for e in 0..last.size as usize {
        m.field.grid.params[(last.offset as usize + e) * f] = 1.0;
    }
    let (enc, hidden) = (config.grid.output_dim(), config.density_hidden as usize);
    let zp = (SLAB_Z + 0.5) / 2.0; // unit-cube z of the plane (the cube is the box's 2 m side from its corner)
    let one = (levels.len() - 1) * f;
    let d = &mut m.field.density.params;
    d[..3 * enc].fill(0.0);
    // relu(z − zp), relu(zp − z), 1.
    for (u, (a, b)) in [(1.0, -zp), (-1.0, zp), (0.0, 1.0)].into_iter().enumerate() {
        d[u * enc] = a;
        d[u * enc + one] = b;
    }
    let k = 300.0; // per unit-cube z: 150 per metre, a soft surface several lattice steps thick
    let out0 = &mut d[enc * hidden..enc * hidden + hidden];
    out0.fill(0.0);
    out0[..3].copy_from_slice(&[-k, -k, 6.0]);
    let g = &mut m.occupancy;
    let cells: Vec<u32> = (0..g.len() as u32)
        .filter(|&i| {
            let [x, y, z] = g.coords(i as usize);
            (3..=12).contains(&x) && (4..=11).contains(&y) && (4..=5).contains(&z)
        })
        .collect();
    g.fill(false);
    g.update(&cells, &vec![1e6; cells.len()], 0.5, 0.01, 0.01);
    m
}

/// The sheet [`slab_model`] shows: 1.25 m × 1.0 m centred on the z axis at z = SLAB_Z,
/// facing +z, band ±6 cm.
pub fn slab_sheet() -> SheetSpec {
    SheetSpec {
        width_m: 1.25,
        height_m: 1.0,
        origin_m: [-0.625, -0.5, f64::from(SLAB_Z)],
        s_axis: [1.0, 0.0, 0.0],
        t_axis: [0.0, 1.0, 0.0],
        band_m: 0.06,
        rest_offset: None,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::render::RenderOptions;
    use selvedge_types::camera::Camera;

    #[test]
    fn the_slab_is_opaque_where_the_sheet_is_and_empty_beside_it() {
        let m = slab_model();
        let cam = Camera::look_at(Vec3::new(0.0, 0.0, 2.2), Vec3::new(0.0, 0.0, SLAB_Z), Vec3::Y, 0.75, 32, 32);
        let v = m.render_view(&cam, &RenderOptions::default());
        let alpha = |x: usize, y: usize| v.rgba[4 * (y * 32 + x) + 3];
        assert!(alpha(16, 16) > 0.99, "centre alpha {}", alpha(16, 16));
        assert!(alpha(0, 0) < 0.01, "corner alpha {}", alpha(0, 0));
    }
}
