//! Material from a filmed ringing, end to end on the analytic slab model (no training):
//! a stiff sheet released from a press, filmed at 20 frames a second from three cameras
//! as 8-bit images; each instant's field fitted to its views, then the bending rigidity
//! and damping identified from the fields.

mod common;
use common::{observe, slab_physics_sheet, views_of};

use glam::Vec3;
use selvedge_core::analytic::{slab_model, slab_sheet, SLAB_Z};
use selvedge_core::deform::RestSheet;
use selvedge_fit::{fit_instants, identify_material, FitOptions, GridBasis, MaterialFitOptions, MotionObservation};
use selvedge_physics::{LoadCase, PointLoad, SheetMesh, SheetSolver, Simulation, SimulationConfig};
use selvedge_types::camera::Camera;
use selvedge_types::scene::DisplacementField;
use selvedge_types::MonotonicClock;

fn cameras() -> Vec<Camera> {
    (0..3)
        .map(|k| {
            let (angle, tilt) = (k as f32 * 2.1, 0.35 + 0.2 * k as f32);
            let eye = Vec3::new(1.5 * tilt.sin() * angle.cos(), 1.5 * tilt.sin() * angle.sin(), 1.5 * tilt.cos());
            Camera::look_at(eye, Vec3::new(0.0, 0.0, SLAB_Z), Vec3::Y, 0.75, 48, 48)
        })
        .collect()
}

#[test]
fn rigidity_and_damping_are_identified_from_views_of_a_released_press() {
    let (d_true, zeta_true) = (0.02, 0.06);
    // A stiff board-like fabric under light tension, so that bending holds a good share
    // of its low modes.
    let truth = slab_physics_sheet(Some(d_true), zeta_true, 2.0);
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
        let views = views_of(&model, &cams, &images, &format!("t{k}"));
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
    let guess = slab_physics_sheet(Some(3.0 * d_true), zeta_true / 3.0, 2.0);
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
