//! Material from a filmed ringing, end to end on the analytic slab model (no training):
//! a stiff sheet released from a press, filmed at 20 frames a second from three cameras
//! as 8-bit images; each instant's field fitted to its views, then the bending rigidity
//! and damping identified from the fields.

use glam::Vec3;
use selvedge_core::analytic::{slab_model, slab_sheet, SLAB_Z};
use selvedge_core::deform::RestSheet;
use selvedge_core::model::NerfModel;
use selvedge_core::render::RenderOptions;
use selvedge_core::rgba::RgbaImage;
use selvedge_fit::{
    fit_instants, identify_material, FitOptions, FitViews, GridBasis, MaterialFitOptions, MotionObservation,
};
use selvedge_physics::{
    LoadCase, Material, PointLoad, Prestress, Sheet, SheetMesh, SheetSolver, Simulation, SimulationConfig,
};
use selvedge_types::camera::Camera;
use selvedge_types::materials::MaterialValues;
use selvedge_types::scene::{BoundarySpec, DisplacementField, EdgeCondition};
use selvedge_types::MonotonicClock;

/// The slab's sheet as a stiff board-like fabric, pinned all round under light tension,
/// so that bending holds a good share of its low modes.
fn physics_sheet(d: f64, zeta: f64) -> Sheet {
    let spec = slab_sheet();
    let material = Material::new(MaterialValues {
        young_modulus_pa: 5e6,
        poisson_ratio: 0.3,
        areal_density_kg_m2: 0.2,
        thickness_m: 5e-4,
        bending_rigidity_n_m: Some(d),
        damping_ratio: zeta,
    })
    .unwrap_or_else(|e| panic!("{e}"));
    let p = EdgeCondition::Pinned;
    Sheet {
        size: [spec.width_m, spec.height_m],
        boundary: BoundarySpec { s_min: p, s_max: p, t_min: p, t_max: p },
        material,
        prestress: Prestress::uniform([2.0, 2.0]),
    }
}

fn cameras() -> Vec<Camera> {
    (0..3)
        .map(|k| {
            let (angle, tilt) = (k as f32 * 2.1, 0.35 + 0.2 * k as f32);
            let eye = Vec3::new(1.5 * tilt.sin() * angle.cos(), 1.5 * tilt.sin() * angle.sin(), 1.5 * tilt.cos());
            Camera::look_at(eye, Vec3::new(0.0, 0.0, SLAB_Z), Vec3::Y, 0.75, 48, 48)
        })
        .collect()
}

fn observe(model: &NerfModel, rest: &RestSheet, u: &DisplacementField, cams: &[Camera]) -> Vec<RgbaImage> {
    let map = rest.deform(u, "truth").unwrap_or_else(|e| panic!("{e}"));
    let sampler = model.deformed_sampler(&map);
    cams.iter()
        .map(|c| {
            let v = model.render_deformed(c, &sampler, &RenderOptions::default()).view;
            RgbaImage::from_rgba_f32(v.width, v.height, &v.rgba).unwrap_or_else(|e| panic!("{e}"))
        })
        .collect()
}

#[test]
fn rigidity_and_damping_are_identified_from_views_of_a_released_press() {
    let (d_true, zeta_true) = (0.02, 0.06);
    let truth = physics_sheet(d_true, zeta_true);
    let mesh = SheetMesh::with_long_side(8, truth.size);
    let solver = SheetSolver::new(truth.clone(), mesh).unwrap_or_else(|e| panic!("{e}"));
    let mut sim = Simulation::new(&solver, &SimulationConfig { modes: 12, ..Default::default() })
        .unwrap_or_else(|e| panic!("{e}"));
    let press = PointLoad { at: [0.45, 0.4], force: [0.0, 0.0, -0.4], radius: 0.05 };
    sim.release(&LoadCase { points: vec![press], ..Default::default() });
    let (model, cams) = (slab_model(), cameras());
    let rest = RestSheet::new(&slab_sheet(), None).unwrap_or_else(|e| panic!("{e}"));
    let mut times_s = Vec::new();
    let mut true_fields = Vec::new();
    let mut instants = Vec::new();
    for k in 0..16 {
        while sim.time_s() + 1e-9 < 0.05 * k as f64 {
            sim.step();
        }
        let u = sim.displacement().unwrap_or_else(|e| panic!("{e}")).clone();
        let images = observe(&model, &rest, &u, &cams);
        let views = FitViews::from_images(
            &model,
            cams.iter().zip(&images).enumerate().map(|(v, (c, im))| (format!("t{k}v{v}"), *c, im)),
            [1.0; 3],
        )
        .unwrap_or_else(|e| panic!("{e}"));
        times_s.push(sim.time_s());
        true_fields.push(u);
        instants.push(views);
    }
    let peak = true_fields[0].max_abs();
    assert!(peak > 0.02 && peak < 0.08, "the release starts {peak} m deep");
    let basis = GridBasis::new(&truth, 1e-4);
    let options = FitOptions { iterations: 50, batch: 1024, report_pixels: 2048, ..FitOptions::default() };
    let clock = MonotonicClock::new();
    let fitted =
        fit_instants(&clock, &model, &rest, &instants, &basis, &options, |_, _| {}).unwrap_or_else(|e| panic!("{e}"));
    let fields: Vec<DisplacementField> = fitted.into_iter().map(|o| o.field).collect();
    // The scene's guess: 3× too stiff, damping a third of the truth.
    let guess = physics_sheet(3.0 * d_true, zeta_true / 3.0);
    let opts = MaterialFitOptions { modes: 12, mesh: 8, ..Default::default() };
    let from_views = identify_material(&clock, &guess, &MotionObservation { times_s: times_s.clone(), fields }, &opts)
        .unwrap_or_else(|e| panic!("{e}"));
    let exact = identify_material(&clock, &guess, &MotionObservation { times_s, fields: true_fields }, &opts)
        .unwrap_or_else(|e| panic!("{e}"));
    // From the exact fields: the mechanics alone, to rounding.
    assert!((exact.bending_rigidity_n_m.value / d_true - 1.0).abs() < 1e-3, "{exact:?}");
    assert!((exact.damping_ratio.value / zeta_true - 1.0).abs() < 1e-3, "{exact:?}");
    // From the views: within 15 %, and the fit says it is determined.
    let (d, z) = (from_views.bending_rigidity_n_m, from_views.damping_ratio);
    assert!((d.value / d_true - 1.0).abs() < 0.15, "{from_views:?}");
    assert!((z.value / zeta_true - 1.0).abs() < 0.15, "{from_views:?}");
    assert!(d.determined && z.determined, "{from_views:?}");
}
