//! Fits on the analytic slab model (no training): views of it pressed by a known contact
//! (8-bit images, as photographs are), then the press recovered from them by each basis.

mod common;
use common::{observe, slab_physics_sheet, views_of};

use glam::Vec3;
use selvedge_core::analytic::{slab_model, slab_sheet, SLAB_Z};
use selvedge_core::deform::RestSheet;
use selvedge_core::model::NerfModel;
use selvedge_fit::{
    conditioning, fit_deformation, Basis, FitOptions, GridBasis, LoadBasis, ModeBasis, NetworkBasis,
    NetworkBasisOptions,
};
use selvedge_physics::loads::PointLoad;
use selvedge_physics::LoadCase;
use selvedge_physics::Sheet;
use selvedge_types::camera::Camera;
use selvedge_types::scene::DisplacementField;
use selvedge_types::MonotonicClock;

fn cameras() -> Vec<Camera> {
    (0..8)
        .map(|k| {
            let (angle, tilt) = (k as f32 * 0.8, 0.2 + 0.35 * (k % 3) as f32);
            let eye = Vec3::new(1.5 * tilt.sin() * angle.cos(), 1.5 * tilt.sin() * angle.sin(), 1.5 * tilt.cos());
            Camera::look_at(eye, Vec3::new(0.0, 0.0, SLAB_Z), Vec3::Y, 0.75, 56, 56)
        })
        .collect()
}

fn rms_u_n(a: &DisplacementField, b: &DisplacementField) -> f64 {
    let (an, bn) = (a.u_n(), b.u_n());
    (an.iter().zip(bn).map(|(x, y)| (x - y).powi(2)).sum::<f64>() / an.len() as f64).sqrt()
}

#[test]
fn a_press_is_recovered_from_views_by_the_load_grid_and_mode_bases() {
    let model = slab_model();
    let rest = RestSheet::new(&slab_sheet(), None).unwrap_or_else(|e| panic!("{e}"));
    let sheet = slab_physics_sheet(None, 0.02, 20.0);
    // The truth: a fingertip at (0.72, 0.43) pressing 4 cm deep.
    let probe = LoadBasis::new(&sheet, 0.01, [0.72, 0.43], 0.04).unwrap_or_else(|e| panic!("{e}"));
    let truth_params = probe.initial();
    let truth = probe.field(&truth_params).unwrap_or_else(|e| panic!("{e}"));
    let peak = truth.u_n().iter().fold(0.0f64, |m, v| m.max(v.abs()));
    assert!((peak - 0.04).abs() < 0.01, "the truth presses {peak} m");
    let cams = cameras();
    let images = observe(&model, &rest, &truth, &cams);
    let views = views_of(&model, &cams, &images, "");
    assert!(views.rest_difference() > 0.003, "the press does not show: {}", views.rest_difference());
    let zero = DisplacementField::zeros(2, 2, sheet.size[0], sheet.size[1]).unwrap_or_else(|e| panic!("{e}"));
    let at_rest = rest.deform(&zero, "rest").unwrap_or_else(|e| panic!("{e}"));
    let centre = views.change_centre(&at_rest, 0.02).unwrap_or_else(|| panic!("no change seen"));
    eprintln!("change centre {centre:?}");
    assert!((centre[0] - 0.72).hypot(centre[1] - 0.43) < 0.1, "the change is seen at {centre:?}");
    let clock = MonotonicClock::new();
    let options =
        FitOptions { iterations: 120, seconds: 600.0, batch: 2048, report_pixels: 8000, ..FitOptions::default() };

    // The load: the issue asks for 2 cm and 10 %; views rendered by the same model leave
    // only 8-bit rounding and batch noise, so much tighter holds.
    let basis = LoadBasis::new(&sheet, 0.01, centre, 0.005).unwrap_or_else(|e| panic!("{e}"));
    let fit =
        fit_deformation(&clock, &model, &rest, &views, &basis, &options, |_| {}).unwrap_or_else(|e| panic!("{e}"));
    let p = &fit.params;
    let (dist, force_err) = ((p[0] - 0.72).hypot(p[1] - 0.43), (p[2] / truth_params[2] - 1.0).abs());
    eprintln!(
        "load: at ({:.4}, {:.4}) ({:.1} mm off), force {:.4} vs {:.4} N ({:.1} %), loss {:.3e} → {:.3e}, u_n RMS {:.2} mm",
        p[0],
        p[1],
        1e3 * dist,
        p[2],
        truth_params[2],
        100.0 * force_err,
        fit.loss_initial,
        fit.loss_final,
        1e3 * rms_u_n(&fit.field, &truth)
    );
    assert!(fit.loss_final < 0.3 * fit.loss_initial, "{} → {}", fit.loss_initial, fit.loss_final);
    assert!(dist < 0.005 && force_err < 0.03, "load off by {dist} m and {force_err} in force");

    // The grid: u_n within 3 mm RMS over the sheet asked for; 1 mm here.
    let grid = GridBasis::new(&sheet, 1e-4);
    let fit = fit_deformation(&clock, &model, &rest, &views, &grid, &options, |_| {}).unwrap_or_else(|e| panic!("{e}"));
    let rms = rms_u_n(&fit.field, &truth);
    eprintln!("grid: u_n RMS {:.2} mm, loss {:.3e} → {:.3e}", 1e3 * rms, fit.loss_initial, fit.loss_final);
    assert!(rms < 1e-3, "grid RMS {rms} m");

    // The modes: smooth by construction, they at least get the sheet closer than at rest.
    let modes = ModeBasis::new(&sheet, 24).unwrap_or_else(|e| panic!("{e}"));
    let fit =
        fit_deformation(&clock, &model, &rest, &views, &modes, &options, |_| {}).unwrap_or_else(|e| panic!("{e}"));
    let rms = rms_u_n(&fit.field, &truth);
    let rest_rms = rms_u_n(&zero_like(&truth), &truth);
    eprintln!("modes: u_n RMS {:.2} mm (at rest {:.2} mm)", 1e3 * rms, 1e3 * rest_rms);
    assert!(rms < 0.7 * rest_rms, "modes RMS {rms} vs {rest_rms} at rest");
}

fn zero_like(f: &DisplacementField) -> DisplacementField {
    DisplacementField::zeros(f.nx(), f.ny(), f.width(), f.height()).unwrap_or_else(|e| panic!("{e}"))
}

/// Views of the sheet only edge-on (cameras a centimetre above its plane, looking across
/// it): grazing views still see a dent (the weave compresses where the sheet turns
/// towards the eye), and the fit finds it and says so.
#[test]
fn a_press_seen_edge_on_is_still_found() {
    let model = slab_model();
    let rest = RestSheet::new(&slab_sheet(), None).unwrap_or_else(|e| panic!("{e}"));
    let sheet = slab_physics_sheet(None, 0.02, 20.0);
    let cams: Vec<Camera> = (0..4)
        .map(|k| {
            let a = k as f32 * std::f32::consts::FRAC_PI_2 + 0.3;
            let eye = Vec3::new(1.6 * a.cos(), 1.6 * a.sin(), SLAB_Z + 0.01);
            Camera::look_at(eye, Vec3::new(0.0, 0.0, SLAB_Z), Vec3::Z, 0.5, 48, 48)
        })
        .collect();
    let probe = LoadBasis::new(&sheet, 0.01, [0.62, 0.5], 0.04).unwrap_or_else(|e| panic!("{e}"));
    let truth_params = probe.initial();
    let truth = probe.field(&truth_params).unwrap_or_else(|e| panic!("{e}"));
    let (fit, c) = fit_load(&model, &rest, &sheet, &cams, &truth);
    let dist = (fit.params[0] - 0.62).hypot(fit.params[1] - 0.5);
    let force_err = (fit.params[2] / truth_params[2] - 1.0).abs();
    eprintln!("edge-on: {:?} ({:.1} mm off, force {:.1} %), {c:?}", fit.params, 1e3 * dist, 100.0 * force_err);
    assert!(c.determined, "{c:?}");
    assert!(dist < 0.02 && force_err < 0.1, "edge-on: {dist} m, {force_err} in force");
}

/// Views of the sheet at rest: there is no press to find, and the fit says the views do
/// not determine one instead of returning a confident load.
#[test]
fn views_without_a_press_give_no_confident_load() {
    let model = slab_model();
    let rest = RestSheet::new(&slab_sheet(), None).unwrap_or_else(|e| panic!("{e}"));
    let sheet = slab_physics_sheet(None, 0.02, 20.0);
    let still = DisplacementField::zeros(2, 2, sheet.size[0], sheet.size[1]).unwrap_or_else(|e| panic!("{e}"));
    let (fit, c) = fit_load(&model, &rest, &sheet, &cameras()[..4], &still);
    eprintln!("no press: {:?}, loss at rest {:.3e}, final {:.3e}, {c:?}", fit.params, fit.loss_at_rest, fit.loss_final);
    assert!(!c.determined && c.reason.is_some(), "a load is reported determined on views of the sheet at rest: {c:?}");
}

/// A short load fit to the model's views of its sheet deformed by `truth`, seeded where
/// the views changed, and its conditioning.
fn fit_load(
    model: &NerfModel,
    rest: &RestSheet,
    sheet: &Sheet,
    cams: &[Camera],
    truth: &DisplacementField,
) -> (selvedge_fit::FitOutcome, selvedge_fit::Conditioning) {
    let images = observe(model, rest, truth, cams);
    let views = views_of(model, cams, &images, "");
    let zero = DisplacementField::zeros(2, 2, sheet.size[0], sheet.size[1]).unwrap_or_else(|e| panic!("{e}"));
    let at_rest = rest.deform(&zero, "rest").unwrap_or_else(|e| panic!("{e}"));
    let centre = views.change_centre(&at_rest, 0.02).unwrap_or([0.6, 0.5]);
    let basis = LoadBasis::new(sheet, 0.01, centre, 0.005).unwrap_or_else(|e| panic!("{e}"));
    let clock = MonotonicClock::new();
    let options =
        FitOptions { iterations: 60, seconds: 600.0, batch: 1024, report_pixels: 4000, ..FitOptions::default() };
    let fit = fit_deformation(&clock, model, rest, &views, &basis, &options, |_| {}).unwrap_or_else(|e| panic!("{e}"));
    let c = conditioning(model, rest, &views, &basis, &fit, 2048, 0).unwrap_or_else(|e| panic!("{e}"));
    (fit, c)
}

/// The paper's path: the deformation network trained from the mechanics for the load the
/// station measured, then fitted to the views with its physics loss kept. The force
/// sensor here reads 30 % low, so the mechanics-only network presses too shallow; the
/// views pull the joint answer towards the truth and off the measured load's equilibrium.
#[test]
fn the_network_fitted_jointly_corrects_a_load_that_reads_low() {
    let model = slab_model();
    let rest = RestSheet::new(&slab_sheet(), None).unwrap_or_else(|e| panic!("{e}"));
    let sheet = slab_physics_sheet(None, 0.02, 20.0);
    let probe = LoadBasis::new(&sheet, 0.01, [0.72, 0.43], 0.04).unwrap_or_else(|e| panic!("{e}"));
    let truth_params = probe.initial();
    let truth = probe.field(&truth_params).unwrap_or_else(|e| panic!("{e}"));
    let cams = cameras();
    let images = observe(&model, &rest, &truth, &cams);
    let views = views_of(&model, &cams, &images, "");
    let measured = LoadCase {
        points: vec![PointLoad { at: [0.72, 0.43], force: [0.0, 0.0, 0.7 * truth_params[2]], radius: 0.01 }],
        ..Default::default()
    };
    let options = NetworkBasisOptions { pretrain_steps: 1000, ..NetworkBasisOptions::default() };
    let basis = NetworkBasis::new(&sheet, measured, &options).unwrap_or_else(|e| panic!("{e}"));
    let start = basis.field(&basis.initial()).unwrap_or_else(|e| panic!("{e}"));
    // The physics loss knows the depth the measured load makes: scaled either way, the
    // mechanics-only network costs more.
    let at = |k: f64| {
        let mut net = basis.network(&basis.initial());
        net.scale_outputs(k);
        basis.physics_loss(net.params()).total()
    };
    let (shallow, start_loss, deep) = (at(0.7), at(1.0), at(1.43));
    assert!(shallow > start_loss && deep > start_loss, "{shallow} / {start_loss} / {deep}");
    let low = probe.field(&[0.72, 0.43, 0.7 * truth_params[2]]).unwrap_or_else(|e| panic!("{e}"));
    let clock = MonotonicClock::new();
    let fit_options =
        FitOptions { iterations: 100, seconds: 600.0, batch: 2048, report_pixels: 8000, ..FitOptions::default() };
    let fit =
        fit_deformation(&clock, &model, &rest, &views, &basis, &fit_options, |_| {}).unwrap_or_else(|e| panic!("{e}"));
    let (start_rms, fit_rms) = (rms_u_n(&start, &truth), rms_u_n(&fit.field, &truth));
    let (start_eq, fit_eq) = (rms_u_n(&start, &low), rms_u_n(&fit.field, &low));
    let physics = (basis.physics_loss(&basis.initial()).total(), basis.physics_loss(&fit.params).total());
    eprintln!(
        "network: u_n RMS from the truth {:.2} → {:.2} mm, from the measured load's equilibrium {:.2} → {:.2} mm; \
         loss {:.3e} → {:.3e}; physics loss {:.3e} → {:.3e}",
        1e3 * start_rms,
        1e3 * fit_rms,
        1e3 * start_eq,
        1e3 * fit_eq,
        fit.loss_initial,
        fit.loss_final,
        physics.0,
        physics.1
    );
    // The mechanics alone learn the measured load's equilibrium ...
    assert!(start_eq < 0.3 * start_rms, "the network did not learn its load: {start_eq} vs {start_rms}");
    // ... and the views move the answer towards what they show.
    assert!(fit.loss_final < 0.5 * fit.loss_initial, "{} → {}", fit.loss_initial, fit.loss_final);
    assert!(fit_rms < 0.6 * start_rms, "u_n RMS {start_rms} → {fit_rms} m");
    assert!(fit_eq > start_eq, "the answer did not leave the wrong equilibrium: {start_eq} → {fit_eq}");
}
