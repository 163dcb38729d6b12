//! Bake → render round trips against the NeRF the bake came from, on an analytic sheet
//! model (no training: a thin opaque slab with texture at every scale), and the file.

use glam::{DVec3, Vec3};
use selvedge_core::deform::RestSheet;
use selvedge_core::metrics::psnr;
use selvedge_core::render::{RenderOptions, RenderedView};
use selvedge_surface::{bake_sheet, file, render_baked, BakeOptions, MeshLayout, SheetMesh, SurfaceOptions};
use selvedge_types::camera::Camera;
use selvedge_types::scene::DisplacementField;

use selvedge_core::analytic::{slab_model, slab_sheet as sheet, SLAB_Z as PLANE_Z};

fn camera(angle: f32, tilt: f32, size: u32) -> Camera {
    let eye = Vec3::new(2.2 * tilt.sin() * angle.cos(), 2.2 * tilt.sin() * angle.sin(), 2.2 * tilt.cos());
    Camera::look_at(eye, Vec3::new(0.0, 0.0, PLANE_Z), Vec3::Y, 0.75, size, size)
}

fn training_cameras() -> Vec<Camera> {
    (0..24).map(|k| camera(k as f32 * 0.7, 0.15 + 0.45 * (k % 4) as f32 / 3.0, 48)).collect()
}

fn over_white(v: &RenderedView) -> Vec<f32> {
    v.rgba.chunks_exact(4).flat_map(|p| [0, 1, 2].map(|c| p[c] * p[3] + (1.0 - p[3]))).collect()
}

/// PSNR over the pixels both views see as opaque fabric (the sheet's edges left out).
fn interior_psnr(a: &RenderedView, b: &RenderedView) -> f64 {
    let (mut se, mut n) = (0.0, 0);
    for (p, q) in a.rgba.chunks_exact(4).zip(b.rgba.chunks_exact(4)) {
        if p[3] > 0.98 && q[3] > 0.98 {
            se += (0..3).map(|c| f64::from(p[c] - q[c]).powi(2)).sum::<f64>();
            n += 3;
        }
    }
    10.0 * (n as f64 / se.max(1e-20)).log10()
}

fn press() -> DisplacementField {
    DisplacementField::from_fn(26, 21, 1.25, 1.0, |s, t| {
        let r2 = ((s - 0.5).powi(2) + (t - 0.55).powi(2)) / 0.2f64.powi(2);
        [0.0, 0.0, -0.15 * (-r2).exp()]
    })
    .expect("field")
}

#[test]
fn baked_views_match_the_nerf_at_rest_and_pressed() {
    let model = slab_model();
    let rest = RestSheet::new(&sheet(), None).expect("sheet");
    // The random colour network is far more view-dependent than a textile: degree 2 from
    // all 24 directions.
    let opts = BakeOptions { texels_per_m: Some(80.0), sh_degree: 2, max_views: 24, ..BakeOptions::default() };
    let (baked, report) = bake_sheet(&model, &rest, &training_cameras(), &opts).expect("bake");
    eprintln!("{report:?}");
    assert!(report.fabric_fraction > 0.5, "the slab covers the sheet: {}", report.fabric_fraction);
    // The slab's surface height: its density is symmetric about the plane, so the column
    // seen from the front ends slightly in front of it.
    let h = baked.height_at(0.625, 0.5);
    assert!(h.abs() < 0.01, "height at the centre {h}");
    let u = press();
    let map = rest.deform(&u, "press").expect("map");
    let sampler = model.deformed_sampler(&map);
    for (k, cam) in [camera(0.35, 0.3, 64), camera(2.0, 0.55, 64), camera(4.0, 0.1, 64)].iter().enumerate() {
        let nerf = model.render_view(cam, &RenderOptions::default());
        let surf = render_baked(&baked, cam, None, &SurfaceOptions::default());
        let p = psnr(&over_white(&surf), &over_white(&nerf)).expect("psnr");
        if std::env::var_os("BAKE_DEBUG").is_some() {
            let (mut da, mut dc, mut n) = (0.0, 0.0, 0);
            for (a, b) in surf.rgba.chunks_exact(4).zip(nerf.rgba.chunks_exact(4)) {
                da += (a[3] - b[3]).abs();
                if a[3] > 0.9 && b[3] > 0.9 {
                    dc += (0..3).map(|c| (a[c] - b[c]).abs()).sum::<f32>() / 3.0;
                    n += 1;
                }
            }
            eprintln!(
                "mean |da| {} mean |dc| {} over {n}; interior {:.2} dB",
                da / (surf.rgba.len() / 4) as f32,
                dc / n.max(1) as f32,
                interior_psnr(&surf, &nerf)
            );
            let img = |v: &RenderedView, name: &str| {
                selvedge_core::rgba::RgbaImage::from_rgba_f32(v.width, v.height, &v.rgba)
                    .expect("img")
                    .save_png(std::path::Path::new(&format!("/tmp/{name}{k}.png")))
                    .expect("png");
            };
            img(&surf, "surf");
            img(&nerf, "nerf");
        }
        let nerf_d = model.render_deformed(cam, &sampler, &RenderOptions::default()).view;
        let surf_d = render_baked(&baked, cam, Some(&map), &SurfaceOptions::default());
        let pd = psnr(&over_white(&surf_d), &over_white(&nerf_d)).expect("psnr");
        let moved = interior_psnr(&nerf_d, &nerf);
        let (inside, inside_d) = (interior_psnr(&surf, &nerf), interior_psnr(&surf_d, &nerf_d));
        eprintln!(
            "view {k}: baked vs NeRF {p:.2} dB at rest ({inside:.2} inside the edges), {pd:.2} dB pressed \
             ({inside_d:.2}; the press changes the NeRF's view by {moved:.2} dB)"
        );
        // The test model's edges are hard cuts of its occupancy grid, which bilinear
        // opacity over 1.25 cm texels softens (measured ~27 dB whole, ~38 inside, where the texels are as fine as the texture).
        assert!(p >= 25.0 && inside >= 35.0, "view {k} at rest: {p:.2} dB, {inside:.2} inside");
        assert!(
            pd >= 25.0 && inside_d >= 35.0 && inside_d > moved + 3.0,
            "view {k} pressed: {pd:.2} dB, {inside_d:.2} inside"
        );
    }
}

#[test]
fn mesh_nodes_move_by_the_displacement() {
    let rest = RestSheet::new(&sheet(), None).expect("sheet");
    let model = slab_model();
    let opts = BakeOptions { texels_per_m: Some(20.0), sh_degree: 1, ..BakeOptions::default() };
    let (baked, _) = bake_sheet(&model, &rest, &training_cameras(), &opts).expect("bake");
    let u = press();
    let map = rest.deform(&u, "press").expect("map");
    let layout = MeshLayout::for_sheet(&baked, Some([u.nx(), u.ny()]));
    let at_rest = SheetMesh::new(&baked, &layout, None);
    let pressed = SheetMesh::new(&baked, &layout, Some(&map));
    for (k, &[s, t]) in at_rest.material.iter().enumerate() {
        let moved = pressed.world[k] - at_rest.world[k];
        let want = u.sample(s, t);
        let want = DVec3::new(want[0], want[1], want[2]); // the sheet frame is the world's
        assert!((moved - want).length() < 1e-12, "node {k} at ({s}, {t}) moved {moved} not {want}");
    }
}

#[test]
fn the_file_round_trips_bit_for_bit_and_refuses_others() {
    let model = slab_model();
    let rest = RestSheet::new(&sheet(), None).expect("sheet");
    let opts = BakeOptions { texels_per_m: Some(16.0), sh_degree: 2, ..BakeOptions::default() };
    let (mut baked, _) = bake_sheet(&model, &rest, &training_cameras(), &opts).expect("bake");
    baked.lighting = Some(selvedge_core::appearance::SheetLighting::uniform([0.7, 0.6, 0.5]));
    let dir = tempfile::tempdir().expect("tmp");
    let path = dir.path().join("sheet.safetensors");
    file::save(&baked, &path, &[("model".into(), "slab".into())]).expect("save");
    let back = file::load(&path).expect("load");
    assert_eq!(back, baked);
    let bytes = std::fs::read(&path).expect("read");
    // Saved again, it reads back the same (the metadata's key order may differ).
    let again = file::from_bytes(&file::to_bytes(&back, &[]).expect("bytes"), &path).expect("again");
    assert!(again == baked, "a second round trip changed the bake");

    // Truncated: a format error naming the file.
    let cut = dir.path().join("cut.safetensors");
    std::fs::write(&cut, &bytes[..bytes.len() / 2]).expect("write");
    let e = file::load(&cut).expect_err("truncated").to_string();
    assert!(e.contains("cut.safetensors") && e.contains("truncated"), "{e}");
    // A model checkpoint: refused with what to do.
    let ckpt = dir.path().join("model.safetensors");
    selvedge_core::checkpoint::save(&model, &ckpt, &[]).expect("checkpoint");
    let e = file::load(&ckpt).expect_err("a model").to_string();
    assert!(e.contains("selvedge bake"), "{e}");
    // A texture of the wrong shape, and a NaN texel: each named.
    let mut bad = baked.clone();
    bad.tau.pop();
    assert!(file::to_bytes(&bad, &[]).expect_err("short").contains("tau"));
    let mut bad = baked.clone();
    bad.colour[7] = f32::NAN;
    assert!(file::to_bytes(&bad, &[]).expect_err("nan").contains("colour"));
}

#[test]
fn bake_options_are_checked() {
    let model = slab_model();
    let rest = RestSheet::new(&sheet(), None).expect("sheet");
    let e = bake_sheet(&model, &rest, &training_cameras(), &BakeOptions { sh_degree: 4, ..BakeOptions::default() });
    assert!(e.expect_err("degree").to_string().contains("--sh-degree"));
    let e = bake_sheet(
        &model,
        &rest,
        &training_cameras(),
        &BakeOptions { texels_per_m: Some(-1.0), ..BakeOptions::default() },
    );
    assert!(e.expect_err("texels").to_string().contains("--texels-per-m"));
    assert!(bake_sheet(&model, &rest, &[], &BakeOptions::default()).is_err());
}
