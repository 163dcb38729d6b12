//! The baked surface on wgpu's render pipeline against selvedge-surface's CPU reference:
//! the same sheet, at rest and deformed, from frontal, oblique and grazing views, ≥ 45 dB
//! (measured 88–91 dB, 53 at grazing pressed where the silhouette is edge-on),
//! and the same hit distances (the vertex stage puts every node where the CPU mesh has
//! it). Runs on whatever Vulkan adapter there is — lavapipe in CI; no adapter is a
//! failure that says how to install one, never a skip.

use glam::Vec3;
use selvedge_core::appearance::SheetLighting;
use selvedge_core::deform::RestSheet;
use selvedge_core::metrics::psnr;
use selvedge_core::render::RenderedView;
use selvedge_display::gpu::{
    GpuBakedSheet, GpuContext, GpuDeformation, GpuSurfaceRenderer, SurfaceOutput, TexelPrecision,
};
use selvedge_surface::sheet::sh_coefficients;
use selvedge_surface::{render_baked, render_mesh, BakedSheet, MeshLayout, SheetMesh, SurfaceOptions, TexelGrid};
use selvedge_types::camera::Camera;
use selvedge_types::scene::{DisplacementField, SheetSpec};

fn context() -> GpuContext {
    GpuContext::new().unwrap_or_else(|e| panic!("the GPU tests need a Vulkan adapter: {e}"))
}

/// A 1 × 1.4 m sheet with folds in its rest offset (and a small in-plane part), a woven
/// colour pattern with some view dependence, opaque inside and fading out over the edge
/// strip, lit from the upper left.
fn sheet(sh_degree: u32, lit: bool) -> BakedSheet {
    let spec = SheetSpec {
        width_m: 1.0,
        height_m: 1.4,
        origin_m: [-0.5, -0.7, 0.0],
        s_axis: [1.0, 0.0, 0.0],
        t_axis: [0.0, 1.0, 0.0],
        band_m: 0.04,
        rest_offset: None,
    };
    let rest_offset = DisplacementField::from_fn(41, 57, 1.0, 1.4, |s, t| {
        [0.004 * (5.0 * t).sin(), 0.0, 0.025 * (std::f64::consts::TAU * s / 0.31).sin() * (0.5 + 0.5 * t)]
    })
    .expect("rest");
    let rest = RestSheet::new(&spec, Some(rest_offset)).expect("rest sheet");
    let grid = TexelGrid::covering([-0.04, 1.04], [-0.04, 1.44], 0.008, 4096);
    let m = sh_coefficients(sh_degree);
    let (mut height, mut tau, mut colour) = (Vec::new(), Vec::new(), Vec::new());
    for j in 0..grid.nv {
        for i in 0..grid.nu {
            let [s, t] = grid.node(i, j);
            height.push((0.004 * (40.0 * s).sin() * (31.0 * t).cos()) as f32);
            let inside = |x: f64, extent: f64| {
                ((x + 0.02) / 0.02).clamp(0.0, 1.0) * ((extent + 0.02 - x) / 0.02).clamp(0.0, 1.0)
            };
            tau.push((6.0 * inside(s, 1.0) * inside(t, 1.4)) as f32);
            let weave = 0.5 + 0.3 * (60.0 * s).sin() * (45.0 * t).sin();
            let base = [weave, 0.4 + 0.3 * (7.0 * t).cos(), 0.3 + 0.2 * (9.0 * s).sin()];
            for k in 0..m {
                for c in 0..3 {
                    // The constant band carries the colour (Y_0 = 0.2821), the others a
                    // little view dependence.
                    let v = if k == 0 { base[c] / 0.282_094_79 } else { 0.04 * ((k + c) as f64 * 1.7 + 3.0 * s).sin() };
                    colour.push(v as f32);
                }
            }
        }
    }
    let lighting = lit.then(|| {
        let mut l = SheetLighting::uniform([0.7, 0.68, 0.65]);
        l.coefficients[1] = [-0.8; 3];
        l.coefficients[3] = [0.7; 3];
        l.coefficients[2] = [0.5; 3];
        l
    });
    let baked = BakedSheet { rest, grid, sh_degree, height, tau, colour, lighting };
    baked.check().expect("a consistent sheet");
    baked
}

/// A press with a shear and a stretch, so F has every kind of term.
fn press() -> DisplacementField {
    DisplacementField::from_fn(33, 45, 1.0, 1.4, |s, t| {
        let r2 = ((s - 0.55).powi(2) + (t - 0.6).powi(2)) / 0.18f64.powi(2);
        let g = (-r2).exp();
        [0.015 * g * (t - 0.6) / 0.18, -0.01 * g, -0.07 * g]
    })
    .expect("press")
}

fn views() -> Vec<(&'static str, Camera)> {
    let at = Vec3::new(0.0, 0.0, 0.0);
    vec![
        ("frontal", Camera::look_at(Vec3::new(0.05, 0.1, 2.4), at, Vec3::Y, 0.8, 64, 80)),
        ("oblique", Camera::look_at(Vec3::new(1.4, 0.5, 1.6), at, Vec3::Y, 0.8, 72, 64)),
        ("grazing", Camera::look_at(Vec3::new(2.3, 0.2, 0.25), at, Vec3::Y, 0.8, 64, 64)),
        ("low", Camera::look_at(Vec3::new(0.0, -2.0, 0.9), at, Vec3::Z, 0.9, 64, 64)),
    ]
}

/// Premultiplied over mid-grey, so alpha and colour both count.
fn over_grey(v: &RenderedView) -> Vec<f32> {
    v.rgba.chunks_exact(4).flat_map(|p| [0, 1, 2].map(|c| p[c] * p[3] + 0.5 * (1.0 - p[3]))).collect()
}

#[test]
fn gpu_surface_matches_the_cpu_reference() {
    let ctx = context();
    eprintln!("adapter: {:?}", ctx.adapter());
    let renderer = GpuSurfaceRenderer::new(&ctx).unwrap_or_else(|e| panic!("{e}"));
    let u = press();
    for (degree, lit) in [(1, true), (2, false)] {
        let baked = sheet(degree, lit);
        // Both draw the same mesh: the relief's lines and the field's.
        let layout = MeshLayout::for_sheet(&baked, Some([u.nx(), u.ny()]));
        let gpu = GpuBakedSheet::upload(&ctx, &baked, &layout).unwrap_or_else(|e| panic!("{e}"));
        let map = baked.rest.deform(&u, "press").expect("map");
        let still = GpuDeformation::of_sheet(&ctx, &baked.rest, None).unwrap_or_else(|e| panic!("{e}"));
        let pressed = GpuDeformation::of_sheet(&ctx, &baked.rest, Some(&map)).unwrap_or_else(|e| panic!("{e}"));
        for (name, cam) in views() {
            for (what, cpu_map, gpu_def) in [("at rest", None, &still), ("pressed", Some(&map), &pressed)] {
                let mesh = SheetMesh::new(&baked, &layout, cpu_map);
                let cpu = render_mesh(&baked, &mesh, &cam, &SurfaceOptions::default());
                let got = renderer.render(&ctx, &gpu, gpu_def, &cam).unwrap_or_else(|e| panic!("{e}"));
                let p = psnr(&over_grey(&got), &over_grey(&cpu)).expect("psnr");
                let seen = cpu.rgba.chunks_exact(4).filter(|q| q[3] > 0.5).count();
                // Hit distances where both see the sheet well inside its coverage.
                let mut worst = 0f32;
                let mut both = 0;
                for (k, (a, b)) in got.depth.iter().zip(&cpu.depth).enumerate() {
                    if *a > 0.0 && *b > 0.0 && got.rgba[4 * k + 3] > 0.9 && cpu.rgba[4 * k + 3] > 0.9 {
                        worst = worst.max((a - b).abs());
                        both += 1;
                    }
                }
                eprintln!("SH {degree}, lit {lit}, {name} {what}: {p:.1} dB, {seen} px on the sheet, distance within {worst:.2e} m over {both}");
                assert!(seen > 150, "{name} {what}: the view should see the sheet ({seen} px)");
                assert!(p >= 45.0, "SH {degree} {name} {what}: GPU vs CPU {p:.2} dB < 45");
                assert!(worst < 2e-3, "{name} {what}: hit distances differ by {worst} m");
            }
        }
    }
}

/// The display pipeline draws what the reference does, composited: its 8-bit image (from
/// 8-bit texels) over the background matches the CPU reference composited and rounded
/// the same way, at rest and pressed, grazing included; a display target refuses the f32
/// readback. (The ≥ 45 dB agreement of the maths is the reference pipeline's test above.)
#[test]
fn the_display_pipeline_shows_the_reference_over_its_background() {
    let ctx = context();
    let background = [0.5, 0.3, 0.8];
    let output = SurfaceOutput::Display { format: wgpu::TextureFormat::Rgba8Unorm, background };
    let renderer = GpuSurfaceRenderer::with_output(&ctx, output).unwrap_or_else(|e| panic!("{e}"));
    let baked = sheet(1, true);
    let u = press();
    let layout = MeshLayout::for_sheet(&baked, Some([u.nx(), u.ny()]));
    // The display's own texels: 8 bits over each layer's range.
    let gpu = GpuBakedSheet::upload_with(&ctx, &baked, &layout, TexelPrecision::Byte).unwrap_or_else(|e| panic!("{e}"));
    let map = baked.rest.deform(&u, "press").expect("map");
    let still = GpuDeformation::of_sheet(&ctx, &baked.rest, None).unwrap_or_else(|e| panic!("{e}"));
    let pressed = GpuDeformation::of_sheet(&ctx, &baked.rest, Some(&map)).unwrap_or_else(|e| panic!("{e}"));
    for (name, cam) in views() {
        let target = renderer.target(&ctx, cam.width, cam.height).unwrap_or_else(|e| panic!("{e}"));
        for (what, cpu_map, def) in [("at rest", None, &still), ("pressed", Some(&map), &pressed)] {
            renderer.draw(&ctx, &gpu, def, &target, &cam).unwrap_or_else(|e| panic!("{e}"));
            let shown = target.read_rgba8(&ctx).unwrap_or_else(|e| panic!("{e}"));
            assert!(shown.chunks_exact(4).all(|p| p[3] == 255), "{name} {what}: the display image is opaque");
            let shown: Vec<f32> =
                shown.chunks_exact(4).flat_map(|p| [p[0], p[1], p[2]].map(|c| f32::from(c) / 255.0)).collect();
            let cpu = render_mesh(&baked, &SheetMesh::new(&baked, &layout, cpu_map), &cam, &SurfaceOptions::default());
            let want: Vec<f32> = cpu
                .rgba
                .chunks_exact(4)
                .flat_map(|p| {
                    [0, 1, 2].map(|c| {
                        let v = p[c] * p[3] + background[c] as f32 * (1.0 - p[3]);
                        (v.clamp(0.0, 1.0) * 255.0).round() / 255.0
                    })
                })
                .collect();
            let p = psnr(&shown, &want).expect("psnr");
            eprintln!("display, {name} {what}: {p:.1} dB");
            // Both sides rounded to 8 bits (a pixel off by one step where they round apart)
            // and the texels to 8 bits; edge-on, the f32 silhouette: 48–52 dB measured, 46 at
            // grazing pressed.
            assert!(p >= 42.0, "{name} {what}: display vs CPU {p:.2} dB < 42");
        }
        assert!(target.read(&ctx).is_err(), "a display target has no f32 view to read");
    }
}

#[test]
fn a_deformation_is_rewritten_in_place() {
    let ctx = context();
    let renderer = GpuSurfaceRenderer::new(&ctx).unwrap_or_else(|e| panic!("{e}"));
    let baked = sheet(1, true);
    let u = press();
    let layout = MeshLayout::for_sheet(&baked, Some([u.nx(), u.ny()]));
    let gpu = GpuBakedSheet::upload(&ctx, &baked, &layout).unwrap_or_else(|e| panic!("{e}"));
    let map = baked.rest.deform(&u, "press").expect("map");
    let mut def = GpuDeformation::of_sheet(&ctx, &baked.rest, Some(&map)).unwrap_or_else(|e| panic!("{e}"));
    let (_, cam) = views().remove(1);
    let first = renderer.render(&ctx, &gpu, &def, &cam).unwrap_or_else(|e| panic!("{e}"));
    // Back to rest in the same buffers: the image is the rest image.
    def.update_sheet(&ctx, &baked.rest, None).unwrap_or_else(|e| panic!("{e}"));
    let rest = renderer.render(&ctx, &gpu, &def, &cam).unwrap_or_else(|e| panic!("{e}"));
    let cpu_rest = render_mesh(&baked, &SheetMesh::new(&baked, &layout, None), &cam, &SurfaceOptions::default());
    let p_rest = psnr(&over_grey(&rest), &over_grey(&cpu_rest)).expect("psnr");
    let p_change = psnr(&over_grey(&rest), &over_grey(&first)).expect("psnr");
    assert!(
        p_rest >= 45.0 && p_change < 40.0,
        "rest after update {p_rest:.1} dB; the press changed it by {p_change:.1} dB"
    );
    // The lit bake is reshaded where pressed: without its lighting the press looks
    // different, and the GPU follows the lit one.
    let mut unlit = baked.clone();
    unlit.lighting = None;
    let cpu_lit = render_baked(&baked, &cam, Some(&map), &SurfaceOptions::default());
    let cpu_unlit = render_baked(&unlit, &cam, Some(&map), &SurfaceOptions::default());
    let p_shading = psnr(&over_grey(&cpu_lit), &over_grey(&cpu_unlit)).expect("psnr");
    let p_first = psnr(&over_grey(&first), &over_grey(&cpu_lit)).expect("psnr");
    eprintln!("reshading changes the pressed view by {p_shading:.1} dB; GPU vs CPU lit {p_first:.1} dB");
    assert!(p_shading < 52.0 && p_first > p_shading + 40.0, "reshading {p_shading:.1} dB, GPU {p_first:.1} dB");
    // A camera of another size than the target is refused.
    let target = renderer.target(&ctx, 8, 8).unwrap_or_else(|e| panic!("{e}"));
    assert!(renderer.draw(&ctx, &gpu, &def, &target, &cam).is_err());
}
