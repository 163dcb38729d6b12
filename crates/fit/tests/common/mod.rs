//! What the fit's integration tests share: the analytic slab as an elastic sheet, and its
//! deformed views as 8-bit images (as photographs are) made into fit views.

use selvedge_core::analytic::slab_sheet;
use selvedge_core::deform::RestSheet;
use selvedge_core::model::NerfModel;
use selvedge_core::render::RenderOptions;
use selvedge_core::rgba::RgbaImage;
use selvedge_fit::FitViews;
use selvedge_physics::{Material, Prestress, Sheet};
use selvedge_types::camera::Camera;
use selvedge_types::materials::MaterialValues;
use selvedge_types::scene::{BoundarySpec, DisplacementField, EdgeCondition};

/// The slab's sheet as a cotton-like elastic sheet pinned all round under `tension` N/m,
/// with a measured bending rigidity when given (else the one E, h and ν make).
pub fn slab_physics_sheet(bending_rigidity: Option<f64>, damping: f64, tension: f64) -> Sheet {
    let spec = slab_sheet();
    let material = Material::new(MaterialValues {
        young_modulus_pa: 5e6,
        poisson_ratio: 0.3,
        areal_density_kg_m2: 0.2,
        thickness_m: 5e-4,
        bending_rigidity_n_m: bending_rigidity,
        damping_ratio: damping,
    })
    .unwrap_or_else(|e| panic!("{e}"));
    let p = EdgeCondition::Pinned;
    Sheet {
        size: [spec.width_m, spec.height_m],
        boundary: BoundarySpec { s_min: p, s_max: p, t_min: p, t_max: p },
        material,
        prestress: Prestress::uniform([tension, tension]),
    }
}

/// The model's views of its sheet deformed by `u`, as 8-bit images.
pub fn observe(model: &NerfModel, rest: &RestSheet, u: &DisplacementField, cams: &[Camera]) -> Vec<RgbaImage> {
    let map = rest.deform(u, "truth").unwrap_or_else(|e| panic!("{e}"));
    let sampler = model.deformed_sampler(&map);
    cams.iter()
        .map(|c| {
            let v = model.render_deformed(c, &sampler, &RenderOptions::default()).view;
            RgbaImage::from_rgba_f32(v.width, v.height, &v.rgba).unwrap_or_else(|e| panic!("{e}"))
        })
        .collect()
}

/// The images as fit views on white, named `{prefix}v{k}`.
pub fn views_of(model: &NerfModel, cams: &[Camera], images: &[RgbaImage], prefix: &str) -> FitViews {
    FitViews::from_images(
        model,
        cams.iter().zip(images).enumerate().map(|(k, (c, im))| (format!("{prefix}v{k}"), *c, im)),
        [1.0; 3],
    )
    .unwrap_or_else(|e| panic!("{e}"))
}
