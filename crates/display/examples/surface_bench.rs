//! Surface-renderer benchmark (`cargo xtask bench surface`): frame time and FPS of the
//! baked surface on the CPU reference and on wgpu (lavapipe, or a real GPU), side by side
//! with the NeRF path in the same run, at several sizes, for a static view, an orbit, a
//! pinch zoom and a deforming press (the field rewritten in place every frame). Prints
//! Markdown.
//!
//! Usage: surface_bench MODEL SHEET DATA FIELD.csv [FRAMES] [SIZES, e.g. 256,512,1024]

use selvedge_core::checkpoint;
use selvedge_core::dataset::Dataset;
use selvedge_core::deform::RestSheet;
use selvedge_core::metrics::psnr;
use selvedge_core::model::NerfModel;
use selvedge_core::render::{RenderOptions, RenderedView};
use selvedge_display::gpu::{GpuBakedSheet, GpuContext, GpuDeformation, GpuSurfaceRenderer};
use selvedge_surface::{file, render_mesh, BakedSheet, SheetMesh, SurfaceOptions};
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
    gpu_read: (f64, f64),
    nerf: Option<(f64, f64)>,
    agreement: f64,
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
    gpu: (&GpuContext, &GpuSurfaceRenderer, &GpuBakedSheet),
) -> Row {
    let (ctx, renderer, sheet) = gpu;
    let clock = MonotonicClock::new();
    let sheet_spec = baked.rest.sheet();
    let centre = baked.rest.world_from_material(0.5 * sheet_spec.width_m, 0.5 * sheet_spec.height_m, 0.0).as_vec3();
    let fields: Vec<DisplacementField> = (0..frames).map(|k| scaled(field, motion.depth(k, frames))).collect();
    let cams: Vec<Camera> = (0..frames).map(|k| motion.camera(base, centre, k)).collect();
    let deformed = motion == Motion::Press;
    let opts = SurfaceOptions::default();
    // CPU: a frame is the mesh (rebuilt when the sheet moves) and the render.
    let (mut cpu_ms, mut cpu_views) = (Vec::new(), Vec::new());
    let still_mesh = SheetMesh::new(baked, None);
    for (cam, u) in cams.iter().zip(&fields) {
        let t0 = clock.now();
        let map = deformed.then(|| baked.rest.deform(u, "press").unwrap_or_else(|e| panic!("{e}")));
        let v = match &map {
            Some(m) => render_mesh(baked, &SheetMesh::new(baked, Some(m)), cam, &opts),
            None => render_mesh(baked, &still_mesh, cam, &opts),
        };
        cpu_ms.push(clock.now().seconds_since(t0) * 1e3);
        cpu_views.push(v);
    }
    // GPU: the deformation rewritten in place, the view drawn into a reused target; timed
    // to the GPU's finish (what a window presents), and again with the readback.
    let target = renderer.target(ctx, base.width, base.height).unwrap_or_else(|e| panic!("{e}"));
    let mut def = GpuDeformation::of_sheet(ctx, &baked.rest, None).unwrap_or_else(|e| panic!("{e}"));
    renderer.draw(ctx, sheet, &def, &target, &cams[0]).unwrap_or_else(|e| panic!("{e}"));
    ctx.wait().unwrap_or_else(|e| panic!("{e}"));
    let (mut draw_ms, mut read_ms) = (Vec::new(), Vec::new());
    let mut agreement = f64::INFINITY;
    for ((cam, u), cpu) in cams.iter().zip(&fields).zip(&cpu_views) {
        let t0 = clock.now();
        if deformed {
            let m = baked.rest.deform(u, "press").unwrap_or_else(|e| panic!("{e}"));
            def.update_sheet(ctx, &baked.rest, Some(&m)).unwrap_or_else(|e| panic!("{e}"));
        }
        renderer.draw(ctx, sheet, &def, &target, cam).unwrap_or_else(|e| panic!("{e}"));
        ctx.wait().unwrap_or_else(|e| panic!("{e}"));
        draw_ms.push(clock.now().seconds_since(t0) * 1e3);
        let v = target.read(ctx).unwrap_or_else(|e| panic!("{e}"));
        read_ms.push(clock.now().seconds_since(t0) * 1e3);
        agreement = agreement.min(psnr(&over_white(&v), &over_white(cpu)).unwrap_or(f64::NAN));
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
    Row { cpu: stats(&cpu_ms), gpu_draw: stats(&draw_ms), gpu_read: stats(&read_ms), nerf, agreement }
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
    let renderer = GpuSurfaceRenderer::new(&ctx).unwrap_or_else(|e| panic!("{e}"));
    let clock = MonotonicClock::new();
    let t0 = clock.now();
    let sheet = GpuBakedSheet::upload(&ctx, &baked).unwrap_or_else(|e| panic!("{e}"));
    let upload_ms = clock.now().seconds_since(t0) * 1e3;
    let threads = std::thread::available_parallelism().map_or(1, |n| n.get());
    println!("### Surface renderer frame times (ms, mean ± std over {frames} frames; FPS in brackets)\n");
    println!(
        "CPU: the reference renderer, rayon on {threads} threads (the mesh rebuilt per frame when it moves). \
         GPU: {} — *draw* is the frame to a texture up to the GPU's finish (what a window presents), \
         *+ readback* adds copying it to the host. NeRF: the CPU reference renderer on the first \
         frames of the same motion. Texels {}×{}, SH degree {}, sheet upload {upload_ms:.0} ms (once).\n",
        ctx.adapter().name,
        baked.grid.nu,
        baked.grid.nv,
        baked.sh_degree
    );
    println!("| size | motion | surface, CPU | surface, GPU draw | surface, GPU + readback | NeRF, CPU | GPU vs CPU (worst) |");
    println!("|---|---|---:|---:|---:|---:|---:|");
    for &size in &sizes {
        let base = cams.frames[0].camera.resized(size, size);
        let nerf_frames = match size {
            0..=256 => 3,
            257..=512 => 2,
            _ => 1,
        };
        for motion in [Motion::Static, Motion::Orbit, Motion::Zoom, Motion::Press] {
            let r =
                measure(motion, &base, frames, nerf_frames, &baked, &field, &model, &rest, (&ctx, &renderer, &sheet));
            let cell = |(m, s): (f64, f64)| format!("{m:.1} ± {s:.1} ({:.0})", 1e3 / m);
            println!(
                "| {size}² | {} | {} | {} | {} | {} | {:.1} dB |",
                motion.name(),
                cell(r.cpu),
                cell(r.gpu_draw),
                cell(r.gpu_read),
                r.nerf.map_or("—".into(), |(m, s)| format!("{m:.0} ± {s:.0} ({:.2})", 1e3 / m)),
                r.agreement
            );
        }
    }
}
