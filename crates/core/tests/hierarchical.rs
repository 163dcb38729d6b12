//! The hierarchical query against the occupancy marcher on the analytic slab: a sharp
//! surface inside a loose occupancy grid (two 12.5 cm cells thick), where the marcher
//! samples a lot of empty band. The query must show the same image with far fewer
//! full-model samples, static, deformed and at grazing angles, and its light decoder
//! must survive a checkpoint round trip.

use glam::Vec3;
use selvedge_core::analytic::{slab_model, slab_sheet};
use selvedge_core::checkpoint;
use selvedge_core::deform::RestSheet;
use selvedge_core::hierarchical::{CoarseDensity, CoarseOptions};
use selvedge_core::metrics::psnr;
use selvedge_core::render::{Query, RenderOptions, RenderedView};
use selvedge_core::rgba::RgbaImage;
use selvedge_core::NerfModel;
use selvedge_types::camera::Camera;
use selvedge_types::scene::DisplacementField;
use std::path::Path;

fn distilled() -> NerfModel {
    let mut m = slab_model();
    let opts = CoarseOptions { levels: 3, points: 1 << 14, iterations: 800, ..CoarseOptions::default() };
    let (coarse, report) = CoarseDensity::distil(&m, opts);
    eprintln!("decoder fit: {report:?}");
    assert!(report.under_fraction < 0.02, "the decoder misses the slab at {} of points", report.under_fraction);
    m.coarse = Some(coarse);
    m
}

fn image(v: &RenderedView) -> Vec<f32> {
    let img = RgbaImage::from_rgba_f32(v.width, v.height, &v.rgba).unwrap_or_else(|e| panic!("{e}"));
    img.composite([1.0; 3])
}

fn cameras() -> Vec<(&'static str, Camera)> {
    let look = |eye: Vec3, target: Vec3| Camera::look_at(eye, target, Vec3::Y, 0.8, 40, 40);
    vec![
        ("above", look(Vec3::new(0.1, -0.2, 1.8), Vec3::new(0.0, 0.0, 0.1))),
        ("oblique", look(Vec3::new(0.9, -1.1, 1.2), Vec3::new(0.0, 0.0, 0.1))),
        ("grazing", look(Vec3::new(-1.6, 0.2, 0.3), Vec3::new(0.2, 0.0, 0.08))),
    ]
}

fn hierarchical(refine: u32) -> RenderOptions {
    RenderOptions { query: Query::Hierarchical { refine }, ..RenderOptions::default() }
}

fn compare(label: &str, occ: &RenderedView, hier: &RenderedView) {
    let p = psnr(&image(occ), &image(hier)).unwrap_or_else(|e| panic!("{e}"));
    eprintln!(
        "{label}: {p:.1} dB apart; full-model samples/ray {:.2} (occupancy) vs {:.2} + {:.2} coarse (hierarchical)",
        occ.samples_per_ray(),
        hier.samples_per_ray(),
        hier.coarse_samples_per_ray()
    );
    assert!(p >= 40.0, "{label}: the hierarchical view is {p:.1} dB from the occupancy marcher's");
    assert!(
        10 * hier.density_samples < 7 * occ.density_samples,
        "{label}: the fine pass took {} full-model samples, the marcher {}",
        hier.density_samples,
        occ.density_samples
    );
    assert!(hier.coarse_samples > 0 && occ.coarse_samples == 0);
}

#[test]
fn the_query_shows_the_marchers_image_with_far_fewer_full_samples() {
    let model = distilled();
    for (label, cam) in cameras() {
        let occ = model.render_view(&cam, &RenderOptions::default());
        let hier = model.render_view(&cam, &hierarchical(1));
        compare(label, &occ, &hier);
    }
    // Deformed: a 5 cm press, the fabric samples mapped in both passes.
    let rest = RestSheet::new(&slab_sheet(), None).unwrap_or_else(|e| panic!("{e}"));
    let press = DisplacementField::from_fn(17, 17, 1.25, 1.0, |s, t| {
        let r2 = (s - 0.6).powi(2) + (t - 0.5).powi(2);
        [0.0, 0.0, -0.05 * (-r2 / 0.02).exp()]
    })
    .unwrap_or_else(|e| panic!("{e}"));
    let map = rest.deform(&press, "press").unwrap_or_else(|e| panic!("{e}"));
    let sampler = model.deformed_sampler(&map);
    for (label, cam) in cameras() {
        let occ = model.render_deformed(&cam, &sampler, &RenderOptions::default()).view;
        let hier = model.render_deformed(&cam, &sampler, &hierarchical(1)).view;
        compare(&format!("{label}, pressed"), &occ, &hier);
        let rest_view = model.render_view(&cam, &RenderOptions::default());
        let moved = psnr(&image(&rest_view), &image(&hier)).unwrap_or_else(|e| panic!("{e}"));
        assert!(moved < 40.0 || label != "oblique", "{label}: the press does not show ({moved:.1} dB from rest)");
    }
}

#[test]
fn importance_refinement_samples_finer_where_the_weight_is_as_a_finer_march_does() {
    let mut model = distilled();
    let (_, cam) = cameras()[1];
    let plain = model.render_view(&cam, &hierarchical(1));
    let refined = model.render_view(&cam, &hierarchical(4));
    let occ = model.render_view(&cam, &RenderOptions::default());
    assert!(refined.density_samples > plain.density_samples, "refinement added no samples");
    // The reference for a refined view is the marcher at the refined step everywhere.
    model.config.steps_per_diagonal *= 4;
    let fine = model.render_view(&cam, &RenderOptions::default());
    let to_fine = psnr(&image(&fine), &image(&refined)).unwrap_or_else(|e| panic!("{e}"));
    let plain_to_fine = psnr(&image(&fine), &image(&plain)).unwrap_or_else(|e| panic!("{e}"));
    let occ_to_fine = psnr(&image(&fine), &image(&occ)).unwrap_or_else(|e| panic!("{e}"));
    eprintln!(
        "to the 4× finer march: refined {to_fine:.1} dB ({:.2} samples/ray), plain {plain_to_fine:.1} dB, \
         the marcher {occ_to_fine:.1} dB; the finer march takes {:.2}",
        refined.samples_per_ray(),
        fine.samples_per_ray()
    );
    assert!(to_fine > plain_to_fine + 3.0, "refinement did not approach the finer march");
    assert!(refined.density_samples < fine.density_samples, "refinement cost as much as marching finely");
}

#[test]
fn the_decoder_round_trips_through_a_checkpoint_and_a_model_without_one_marches() {
    let model = distilled();
    let (_, cam) = cameras()[0];
    let bytes = checkpoint::to_bytes(&model, &[]).unwrap_or_else(|e| panic!("{e}"));
    let loaded = checkpoint::from_bytes(&bytes, Path::new("mem")).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(model.render_view(&cam, &hierarchical(1)).rgba, loaded.render_view(&cam, &hierarchical(1)).rgba);
    // Without a decoder the query falls back to the marcher, sample for sample.
    let plain = slab_model();
    let a = plain.render_view(&cam, &hierarchical(1));
    let b = plain.render_view(&cam, &RenderOptions::default());
    assert_eq!((a.rgba, a.density_samples, a.coarse_samples), (b.rgba, b.density_samples, 0));
    // A decoder whose metadata does not fit the grid is refused by name.
    let mut bad = bytes.clone();
    let key = br#"levels\":3"#;
    let at = bad.windows(key.len()).position(|w| w == key).unwrap_or_else(|| panic!("no decoder metadata"));
    bad[at + key.len() - 1] = b'9';
    let err = checkpoint::from_bytes(&bad, Path::new("bad.safetensors"))
        .err()
        .unwrap_or_else(|| panic!("a decoder reading 9 of 6 levels was accepted"));
    assert!(err.to_string().contains("coarse_density"), "{err}");
}
