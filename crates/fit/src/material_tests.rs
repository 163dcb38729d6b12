//! Tests of the material identification (`material.rs`).

use super::*;
use rand::{Rng, SeedableRng};
use selvedge_physics::{LoadCase, PointLoad, Prestress, Simulation, SimulationConfig};
use selvedge_types::materials::MaterialValues;
use selvedge_types::scene::{BoundarySpec, EdgeCondition};
use selvedge_types::MonotonicClock;

fn hanging(size: [f64; 2], d: f64, zeta: f64) -> Sheet {
    let values = MaterialValues {
        young_modulus_pa: 2.5e7,
        poisson_ratio: 0.35,
        areal_density_kg_m2: 0.3,
        thickness_m: 8e-4,
        bending_rigidity_n_m: Some(d),
        damping_ratio: zeta,
    };
    let boundary = BoundarySpec { t_max: EdgeCondition::Pinned, ..Default::default() };
    let material = Material::new(values).unwrap_or_else(|e| panic!("{e}"));
    let mut sheet = Sheet { size, boundary, material, prestress: Prestress::NONE };
    sheet.prestress = sheet.gravity_prestress([0.0, 0.0], [0.0, -9.81]);
    sheet
}

/// The sheet released from a press at `at`, filmed at `fps` for `seconds`, each field
/// with uniform noise of ± `noise_m`.
fn ringing(sheet: &Sheet, at: [f64; 2], force_n: f64, fps: f64, seconds: f64, noise_m: f64) -> MotionObservation {
    let mesh = 8;
    let solver =
        SheetSolver::new(sheet.clone(), SheetMesh::with_long_side(mesh, sheet.size)).unwrap_or_else(|e| panic!("{e}"));
    let mut sim = Simulation::new(&solver, &SimulationConfig { modes: 16, ..Default::default() })
        .unwrap_or_else(|e| panic!("{e}"));
    let press = PointLoad { at, force: [0.0, 0.0, -force_n], radius: 0.03 };
    sim.release(&LoadCase { points: vec![press], ..Default::default() });
    let mut rng = rand_pcg::Pcg64::seed_from_u64(7);
    let every = (1.0 / (fps * 1e-3)).round() as u64;
    let mut obs = MotionObservation { times_s: Vec::new(), fields: Vec::new() };
    while sim.time_s() <= seconds {
        if sim.steps().is_multiple_of(every) {
            let mut f = sim.displacement().unwrap_or_else(|e| panic!("{e}")).clone();
            for j in 0..f.ny() {
                for i in 0..f.nx() {
                    let u = f.node(i, j);
                    f.set_node(i, j, [u[0], u[1], u[2] + noise_m * rng.gen_range(-1.0..1.0)]);
                }
            }
            obs.times_s.push(sim.time_s());
            obs.fields.push(f);
        }
        sim.step();
    }
    obs
}

fn options() -> MaterialFitOptions {
    MaterialFitOptions { modes: 16, mesh: 8, ..Default::default() }
}

#[test]
fn a_stiff_sheet_ringing_down_gives_its_rigidity_and_damping() {
    // Bending holds a fair share of this small stiff sheet's modes.
    let truth = hanging([0.4, 0.5], 2e-3, 0.04);
    let obs = ringing(&truth, [0.15, 0.2], 0.05, 30.0, 2.0, 2e-4);
    // The scene's guess is off by 3× in D and 2.5× in ζ.
    let guess = hanging([0.4, 0.5], 6e-3, 0.1);
    let fit = identify_material(&MonotonicClock::new(), &guess, &obs, &options()).unwrap_or_else(|e| panic!("{e}"));
    let d = fit.bending_rigidity_n_m;
    let z = fit.damping_ratio;
    assert!((d.value / 2e-3 - 1.0).abs() < 0.03, "{fit:?}");
    assert!((z.value / 0.04 - 1.0).abs() < 0.03, "{fit:?}");
    assert!(d.determined && z.determined && fit.reason.is_none(), "{fit:?}");
    assert!(fit.bending_share > 0.1, "{fit:?}");
    assert!(fit.residual_rms_m < 2e-4, "{fit:?}");
}

#[test]
fn a_hanging_wool_sheet_shows_its_rigidity_in_the_modes_across_its_width() {
    // Its weight tensions a hanging only along t: side-by-side strips would swing as
    // independent chains, and bending is what couples them, so the modes that vary
    // across the width carry D even for soft wool.
    let truth = hanging([1.0, 1.4], 2.94e-5, 0.05);
    let obs = ringing(&truth, [0.3, 0.7], 0.05, 30.0, 3.0, 1e-3);
    let guess = hanging([1.0, 1.4], 1e-4, 0.02);
    let fit = identify_material(&MonotonicClock::new(), &guess, &obs, &options()).unwrap_or_else(|e| panic!("{e}"));
    assert!((fit.damping_ratio.value / 0.05 - 1.0).abs() < 0.05, "{fit:?}");
    assert!((fit.bending_rigidity_n_m.value / 2.94e-5 - 1.0).abs() < 0.05, "{fit:?}");
    assert!(fit.damping_ratio.determined && fit.bending_rigidity_n_m.determined, "{fit:?}");
}

#[test]
fn a_sheet_stretched_on_a_frame_gives_its_damping_and_says_its_rigidity_is_not_seen() {
    // 200 N/m both ways holds every visible mode: D moves nothing a camera sees (a
    // high-speed one: the fundamental is 16 Hz).
    let values = *hanging([1.0, 1.4], 2.94e-5, 0.05).material.values();
    let p = EdgeCondition::Pinned;
    let framed = |d: f64, zeta: f64| Sheet {
        size: [1.0, 1.4],
        boundary: BoundarySpec { s_min: p, s_max: p, t_min: p, t_max: p },
        material: Material::new(MaterialValues { bending_rigidity_n_m: Some(d), damping_ratio: zeta, ..values })
            .unwrap_or_else(|e| panic!("{e}")),
        prestress: Prestress::uniform([200.0, 200.0]),
    };
    let obs = ringing(&framed(2.94e-5, 0.05), [0.3, 0.7], 5.0, 250.0, 0.4, 1e-3);
    let fit = identify_material(&MonotonicClock::new(), &framed(1e-4, 0.02), &obs, &options())
        .unwrap_or_else(|e| panic!("{e}"));
    assert!((fit.damping_ratio.value / 0.05 - 1.0).abs() < 0.1, "{fit:?}");
    assert!(fit.damping_ratio.determined, "{fit:?}");
    assert!(!fit.bending_rigidity_n_m.determined, "{fit:?}");
    assert!(fit.bending_share < 0.01, "{fit:?}");
    let why = fit.reason.unwrap_or_default();
    assert!(why.contains("bending rigidity") && why.contains("prestress"), "{why}");
    assert!(fit.bending_rigidity_n_m.value.is_finite() && fit.bending_rigidity_n_m.relative_error > 0.05);
}

#[test]
fn a_still_sheet_or_bad_input_determines_nothing_and_stays_finite() {
    let sheet = hanging([0.4, 0.5], 2e-3, 0.04);
    let still = DisplacementField::zeros(9, 11, 0.4, 0.5).unwrap_or_else(|e| panic!("{e}"));
    let obs = MotionObservation { times_s: vec![0.0, 0.1, 0.2, 0.3], fields: vec![still.clone(); 4] };
    let fit = identify_material(&MonotonicClock::new(), &sheet, &obs, &options()).unwrap_or_else(|e| panic!("{e}"));
    assert!(!fit.bending_rigidity_n_m.determined && !fit.damping_ratio.determined, "{fit:?}");
    assert!(fit.bending_rigidity_n_m.value.is_finite() && fit.damping_ratio.value.is_finite());
    // Too few instants, times that go back, a NaN node, another grid: clear errors.
    let two = MotionObservation { times_s: vec![0.0, 0.1], fields: vec![still.clone(); 2] };
    assert!(identify_material(&MonotonicClock::new(), &sheet, &two, &options()).is_err());
    let back = MotionObservation { times_s: vec![0.0, 0.2, 0.1], fields: vec![still.clone(); 3] };
    let e = identify_material(&MonotonicClock::new(), &sheet, &back, &options()).err().map(|e| e.to_string());
    assert!(e.unwrap_or_default().contains("increasing"));
    let mut nan = still.clone();
    nan.set_node(3, 3, [0.0, 0.0, f64::NAN]);
    let bad = MotionObservation { times_s: vec![0.0, 0.1, 0.2], fields: vec![still.clone(), nan, still.clone()] };
    let e = identify_material(&MonotonicClock::new(), &sheet, &bad, &options()).err().map(|e| e.to_string());
    assert!(e.unwrap_or_default().contains("field 1"));
    let other = DisplacementField::zeros(5, 5, 0.4, 0.5).unwrap_or_else(|e| panic!("{e}"));
    let mixed = MotionObservation { times_s: vec![0.0, 0.1, 0.2], fields: vec![still.clone(), other, still] };
    assert!(identify_material(&MonotonicClock::new(), &sheet, &mixed, &options()).is_err());
}
