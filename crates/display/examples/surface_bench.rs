//! Surface-renderer benchmark (`cargo xtask bench surface`): frame time and FPS of the
//! baked surface on the CPU reference and on wgpu (lavapipe, or a real GPU), side by side
//! with the NeRF path in the same run, at several sizes, for a static view, an orbit, a
//! pinch zoom and a deforming press (the field rewritten in place every frame). Prints
//! Markdown.
//!
//! Usage: surface_bench MODEL SHEET DATA FIELD.csv [FRAMES] [SIZES, e.g. 256,512,1024] [MESH]
//!
//! MESH: `relief` (default, [`MeshLayout::for_sheet`]) or `uniform:N` (N evenly spread
//! lines per axis, the earlier mesh), to compare the two.

use selvedge_core::checkpoint;
use selvedge_core::dataset::Dataset;
use selvedge_core::deform::RestSheet;
use selvedge_core::metrics::psnr;
use selvedge_core::model::NerfModel;
use selvedge_core::render::{RenderOptions, RenderedView};
use selvedge_display::gpu::{
    GpuBakedSheet, GpuContext, GpuDeformation, GpuSurfaceRenderer, SurfaceOutput, TexelPrecision,
};
use selvedge_surface::{file, render_mesh, BakedSheet, MeshLayout, SheetMesh, SurfaceOptions};
use selvedge_types::camera::Camera;
use selvedge_types::scene::DisplacementField;
use selvedge_types::{Clock, MonotonicClock};

fn over_white(v: &RenderedView) -> Vec<f32> {
    v.rgba.chunks_exact(4).flat_map(|p| [0, 1, 2].map(|c| p[c] * p[3] + (1.0 - p[3]))).collect()
}

fn stats(ms: &[f64]) -> (f64, f64) {
    let n = ms.len().max(1) as f64;
    let mean = ms.iter().sum::<f64>() / n;
    let var = ms.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / n;
    (mean, var.sqrt())
}

/// The four motions: each frame's camera and the press depth (fraction of the field).
#[derive(Clone, Copy, PartialEq)]
enum Motion {
    Static,
    Orbit,
    Zoom,
    Press,
}

impl Motion {
    fn name(self) -> &'static str {
        match self {
            Motion::Static => "static",
            Motion::Orbit => "orbit (2°/frame)",
            Motion::Zoom => "pinch zoom (3 %/frame)",
            Motion::Press => "deforming press",
        }
    }

    fn camera(self, base: &Camera, centre: glam::Vec3, k: usize) -> Camera {
        match self {
            Motion::Static | Motion::Press => *base,
            Motion::Orbit => {
                let eye = base.position() - centre;
                let r = glam::Mat3::from_rotation_y((2.0 * k as f32).to_radians());
                let up = glam::Vec3::new(base.c2w[0][1], base.c2w[1][1], base.c2w[2][1]);
                let fov = 2.0 * (0.5 * base.width as f32 / base.fx).atan();
                Camera::look_at(centre + r * eye, centre, up, fov, base.width, base.height)
            }
            Motion::Zoom => {
                let z = 1.0 + 0.03 * k as f32;
                Camera { fx: base.fx * z, fy: base.fy * z, ..*base }
            }
        }
    }

    /// The press depth of frame `k` of `n` (0 unless pressing: it deepens frame by frame).
    fn depth(self, k: usize, n: usize) -> f64 {
        if self == Motion::Press {
            (k + 1) as f64 / n as f64
        } else {
            0.0
        }
    }
}

fn scaled(field: &DisplacementField, f: f64) -> DisplacementField {
    DisplacementField::from_fn(field.nx(), field.ny(), field.width(), field.height(), |s, t| {
        field.sample(s, t).map(|v| v * f)
    })
    .unwrap_or_else(|e| panic!("{e}"))
}

struct Row {
    cpu: (f64, f64),
    gpu_draw: (f64, f64),
    gpu_draw_half: (f64, f64),
    gpu_read: (f64, f64),
    nerf: Option<(f64, f64)>,
    agreement: f64,
    display_agreement: f64,
}

/// The GPU's parts: the device, the reference and display pipelines, the sheet.
struct Gpu<'a> {
    ctx: &'a GpuContext,
    reference: &'a GpuSurfaceRenderer,
    display: &'a GpuSurfaceRenderer,
    sheet: &'a GpuBakedSheet,
    /// The same sheet with 8-bit texels, for the display output.
    display_sheet: &'a GpuBakedSheet,
    layout: &'a MeshLayout,
}

/// A CPU view over white, 8-bit RGB (what the display target shows).
fn rgb8_over_white(v: &RenderedView) -> Vec<f32> {
    over_white(v).iter().map(|c| (c.clamp(0.0, 1.0) * 255.0).round() / 255.0).collect()
}

#[allow(clippy::too_many_arguments)]
fn measure(
    motion: Motion,
    base: &Camera,
    frames: usize,
    nerf_frames: usize,
    baked: &BakedSheet,
    field: &DisplacementField,
    model: &NerfModel,
    rest: &RestSheet,
    gpu: &Gpu<'_>,
) -> Row {
    let (ctx, sheet, display_sheet) = (gpu.ctx, gpu.sheet, gpu.display_sheet);
    let clock = MonotonicClock::new();
    let sheet_spec = baked.rest.sheet();
    let centre = baked.rest.world_from_material(0.5 * sheet_spec.width_m, 0.5 * sheet_spec.height_m, 0.0).as_vec3();
    let fields: Vec<DisplacementField> = (0..frames).map(|k| scaled(field, motion.depth(k, frames))).collect();
    let cams: Vec<Camera> = (0..frames).map(|k| motion.camera(base, centre, k)).collect();
    let deformed = motion == Motion::Press;
    let opts = SurfaceOptions::default();
    // CPU: a frame is the mesh (rebuilt when the sheet moves) and the render.
    let (mut cpu_ms, mut cpu_views) = (Vec::new(), Vec::new());
    let layout = gpu.layout;
    let still_mesh = SheetMesh::new(baked, layout, None);
    for (cam, u) in cams.iter().zip(&fields) {
        let t0 = clock.now();
        let map = deformed.then(|| baked.rest.deform(u, "press").unwrap_or_else(|e| panic!("{e}")));
        let v = match &map {
            Some(m) => render_mesh(baked, &SheetMesh::new(baked, layout, Some(m)), cam, &opts),
            None => render_mesh(baked, &still_mesh, cam, &opts),
        };
        cpu_ms.push(clock.now().seconds_since(t0) * 1e3);
        cpu_views.push(v);
    }
    // GPU: the deformation rewritten in place, the view drawn into a reused 8-bit display
    // target over white, timed to the GPU's finish (what a window presents); then the
    // reference pipeline's f32 view with its readback.
    let display = gpu.display.target(ctx, base.width, base.height).unwrap_or_else(|e| panic!("{e}"));
    let reference = gpu.reference.target(ctx, base.width, base.height).unwrap_or_else(|e| panic!("{e}"));
    // Warm-up: lavapipe compiles a pipeline at its first draw, so each one this motion
    // uses (at rest, and deformed when pressing) draws once untimed.
    let mut def = GpuDeformation::of_sheet(ctx, &baked.rest, None).unwrap_or_else(|e| panic!("{e}"));
    let warm = deformed.then(|| baked.rest.deform(&fields[frames - 1], "press").unwrap_or_else(|e| panic!("{e}")));
    for map in [None, warm.as_ref()] {
        def.update_sheet(ctx, &baked.rest, map).unwrap_or_else(|e| panic!("{e}"));
        gpu.display.draw(ctx, display_sheet, &def, &display, &cams[0]).unwrap_or_else(|e| panic!("{e}"));
        gpu.display.draw(ctx, sheet, &def, &display, &cams[0]).unwrap_or_else(|e| panic!("{e}"));
        gpu.reference.draw(ctx, sheet, &def, &reference, &cams[0]).unwrap_or_else(|e| panic!("{e}"));
        ctx.wait().unwrap_or_else(|e| panic!("{e}"));
    }
    def.update_sheet(ctx, &baked.rest, None).unwrap_or_else(|e| panic!("{e}"));
    let (mut draw_ms, mut half_ms, mut read_ms) = (Vec::new(), Vec::new(), Vec::new());
    let (mut agreement, mut display_agreement) = (f64::INFINITY, f64::INFINITY);
    for ((cam, u), cpu) in cams.iter().zip(&fields).zip(&cpu_views) {
        let t0 = clock.now();
        if deformed {
            let m = baked.rest.deform(u, "press").unwrap_or_else(|e| panic!("{e}"));
            def.update_sheet(ctx, &baked.rest, Some(&m)).unwrap_or_else(|e| panic!("{e}"));
        }
        let moved_ms = clock.now().seconds_since(t0) * 1e3;
        // The display output from half-float texels, then from 8-bit ones (the image kept).
        let t_half = clock.now();
        gpu.display.draw(ctx, sheet, &def, &display, cam).unwrap_or_else(|e| panic!("{e}"));
        ctx.wait().unwrap_or_else(|e| panic!("{e}"));
        half_ms.push(moved_ms + clock.now().seconds_since(t_half) * 1e3);
        let t_byte = clock.now();
        gpu.display.draw(ctx, display_sheet, &def, &display, cam).unwrap_or_else(|e| panic!("{e}"));
        ctx.wait().unwrap_or_else(|e| panic!("{e}"));
        draw_ms.push(moved_ms + clock.now().seconds_since(t_byte) * 1e3);
        let t1 = clock.now();
        gpu.reference.draw(ctx, sheet, &def, &reference, cam).unwrap_or_else(|e| panic!("{e}"));
        let v = reference.read(ctx).unwrap_or_else(|e| panic!("{e}"));
        read_ms.push(clock.now().seconds_since(t1) * 1e3);
        agreement = agreement.min(psnr(&over_white(&v), &over_white(cpu)).unwrap_or(f64::NAN));
        let shown = display.read_rgba8(ctx).unwrap_or_else(|e| panic!("{e}"));
        let shown: Vec<f32> =
            shown.chunks_exact(4).flat_map(|p| [p[0], p[1], p[2]].map(|c| f32::from(c) / 255.0)).collect();
        display_agreement = display_agreement.min(psnr(&shown, &rgb8_over_white(cpu)).unwrap_or(f64::NAN));
    }
    // The NeRF path on the same frames (the first `nerf_frames`).
    let nerf = (nerf_frames > 0).then(|| {
        let mut ms = Vec::new();
        for (cam, u) in cams.iter().zip(&fields).take(nerf_frames) {
            let t0 = clock.now();
            if deformed {
                let map = rest.deform(u, "press").unwrap_or_else(|e| panic!("{e}"));
                let sampler = model.deformed_sampler(&map);
                model.render_deformed(cam, &sampler, &RenderOptions::default());
            } else {
                model.render_view(cam, &RenderOptions::default());
            }
            ms.push(clock.now().seconds_since(t0) * 1e3);
        }
        stats(&ms)
    });
    Row {
        cpu: stats(&cpu_ms),
        gpu_draw: stats(&draw_ms),
        gpu_draw_half: stats(&half_ms),
        gpu_read: stats(&read_ms),
        nerf,
        agreement,
        display_agreement,
    }
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    if args.len() < 5 {
        eprintln!("usage: surface_bench MODEL SHEET DATA FIELD.csv [FRAMES] [SIZES]");
        std::process::exit(2);
    }
    let model = checkpoint::load(std::path::Path::new(&args[1])).unwrap_or_else(|e| panic!("{e}"));
    let baked = file::load(std::path::Path::new(&args[2])).unwrap_or_else(|e| panic!("{e}"));
    let data = std::path::Path::new(&args[3]);
    let field = DisplacementField::load(std::path::Path::new(&args[4])).unwrap_or_else(|e| panic!("{e}"));
    let frames: usize = args.get(5).and_then(|s| s.parse().ok()).unwrap_or(8);
    let sizes: Vec<u32> =
        args.get(6).map_or(vec![256, 512, 1024], |s| s.split(',').filter_map(|x| x.parse().ok()).collect());
    let cams = Dataset::load_cameras_only(data, "test").unwrap_or_else(|e| panic!("{e}"));
    let (_, rest) = RestSheet::from_scene_file(&data.join("scene.toml")).unwrap_or_else(|e| panic!("{e}"));
    let (rest, _) = model.fit_band(&rest);
    let ctx = GpuContext::new().unwrap_or_else(|e| panic!("{e}"));
    let reference = GpuSurfaceRenderer::new(&ctx).unwrap_or_else(|e| panic!("{e}"));
    let output = SurfaceOutput::Display { format: wgpu::TextureFormat::Rgba8Unorm, background: [1.0; 3] };
    let display = GpuSurfaceRenderer::with_output(&ctx, output).unwrap_or_else(|e| panic!("{e}"));
    let clock = MonotonicClock::new();
    let t0 = clock.now();
    let layout = match args.get(7).map(String::as_str) {
        None | Some("relief") => MeshLayout::for_sheet(&baked, Some([field.nx(), field.ny()])),
        Some(m) => match m.strip_prefix("uniform:").and_then(|n| n.parse().ok()) {
            Some(n) => MeshLayout::uniform(&baked, n, n),
            None => {
                eprintln!("MESH is relief or uniform:N, not {m:?}");
                std::process::exit(2);
            }
        },
    };
    let sheet = GpuBakedSheet::upload(&ctx, &baked, &layout).unwrap_or_else(|e| panic!("{e}"));
    let display_sheet =
        GpuBakedSheet::upload_with(&ctx, &baked, &layout, TexelPrecision::Byte).unwrap_or_else(|e| panic!("{e}"));
    let upload_ms = clock.now().seconds_since(t0) * 1e3;
    let gpu = Gpu {
        ctx: &ctx,
        reference: &reference,
        display: &display,
        sheet: &sheet,
        display_sheet: &display_sheet,
        layout: &layout,
    };
    let (nx, ny) = layout.size();
    let threads = std::thread::available_parallelism().map_or(1, |n| n.get());
    println!("### Surface renderer frame times (ms, mean ± std over {frames} frames; FPS in brackets)\n");
    println!(
        "CPU: the reference renderer, rayon on {threads} threads (the mesh rebuilt per frame when it moves). \
         GPU: {} — *display* is the frame drawn from 8-bit (or half-float) texels into an 8-bit image over \
         the background up to the GPU's finish (what a window presents), the deformation's upload included, *reference + readback* the f32 straight-alpha view \
         from half-float texels and hit distances copied to the host (what tests and picking read). NeRF: the CPU reference \
         renderer on the first frames of the same motion. Texels {}×{}, SH degree {}, mesh {nx}×{ny} \
         nodes ({} triangles), sheet upload {upload_ms:.0} ms (once, both precisions).\n",
        ctx.adapter().name,
        baked.grid.nu,
        baked.grid.nv,
        baked.sh_degree,
        2 * (nx - 1) * (ny - 1)
    );
    println!("| size | motion | surface, CPU | GPU display, 8-bit texels | GPU display, half texels | GPU reference + readback | NeRF, CPU | GPU vs CPU: reference / display (worst) |");
    println!("|---|---|---:|---:|---:|---:|---:|---:|");
    for &size in &sizes {
        let base = cams.frames[0].camera.resized(size, size);
        let nerf_frames = match size {
            0..=256 => 3,
            257..=512 => 2,
            _ => 1,
        };
        for motion in [Motion::Static, Motion::Orbit, Motion::Zoom, Motion::Press] {
            let r = measure(motion, &base, frames, nerf_frames, &baked, &field, &model, &rest, &gpu);
            let cell = |(m, s): (f64, f64)| format!("{m:.1} ± {s:.1} ({:.0})", 1e3 / m);
            println!(
                "| {size}² | {} | {} | {} | {} | {} | {} | {:.1} / {:.1} dB |",
                motion.name(),
                cell(r.cpu),
                cell(r.gpu_draw),
                cell(r.gpu_draw_half),
                cell(r.gpu_read),
                r.nerf.map_or("—".into(), |(m, s)| format!("{m:.0} ± {s:.0} ({:.2})", 1e3 / m)),
                r.agreement,
                r.display_agreement
            );
        }
    }
}
