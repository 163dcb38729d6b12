//! Display benchmark (`cargo xtask bench display --model M --data D`): frame time of the
//! CPU reference renderer and the wgpu renderer on the same views of a trained model at
//! 512×512, mean ± std and FPS, with the GPU's PSNR against the CPU. Prints Markdown.
//!
//! Usage: render_bench MODEL DATA [SPLIT] [SIZE] [FRAMES]

use selvedge_core::checkpoint;
use selvedge_core::dataset::Dataset;
use selvedge_core::metrics::psnr;
use selvedge_core::render::{RenderOptions, RenderedView};
use selvedge_display::gpu::{GpuContext, GpuModel, GpuRenderer};
use selvedge_types::camera::Camera;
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

fn main() {
    let args: Vec<String> = std::env::args().collect();
    if args.len() < 3 {
        eprintln!("usage: render_bench MODEL DATA [SPLIT] [SIZE] [FRAMES]");
        std::process::exit(2);
    }
    let model = checkpoint::load(std::path::Path::new(&args[1])).unwrap_or_else(|e| panic!("{e}"));
    let split = args.get(3).map_or("test", String::as_str);
    let size: u32 = args.get(4).and_then(|s| s.parse().ok()).unwrap_or(512);
    let frames: usize = args.get(5).and_then(|s| s.parse().ok()).unwrap_or(6);
    let cams = Dataset::load_cameras_only(std::path::Path::new(&args[2]), split).unwrap_or_else(|e| panic!("{e}"));
    let views: Vec<Camera> = cams.frames.iter().cycle().take(frames).map(|f| f.camera.resized(size, size)).collect();
    let opts = RenderOptions::default();
    let clock = MonotonicClock::new();

    let mut cpu_ms = Vec::new();
    let mut cpu_views = Vec::new();
    for cam in &views {
        let t0 = clock.now();
        let v = model.render_view(cam, &opts);
        cpu_ms.push(clock.now().seconds_since(t0) * 1e3);
        cpu_views.push(v);
    }
    let ctx = GpuContext::new().unwrap_or_else(|e| panic!("{e}"));
    let renderer = GpuRenderer::new(&ctx).unwrap_or_else(|e| panic!("{e}"));
    let t0 = clock.now();
    let gpu_model = GpuModel::upload(&ctx, &model).unwrap_or_else(|e| panic!("{e}"));
    let upload_ms = clock.now().seconds_since(t0) * 1e3;
    // One warm-up frame (pipeline compilation in the driver), then the timed ones.
    let _ = renderer.render(&ctx, &model, &gpu_model, None, &views[0], &opts);
    let mut gpu_ms = Vec::new();
    let mut worst_psnr = f64::INFINITY;
    for (cam, cpu) in views.iter().zip(&cpu_views) {
        let t0 = clock.now();
        let v = renderer.render(&ctx, &model, &gpu_model, None, cam, &opts).unwrap_or_else(|e| panic!("{e}"));
        gpu_ms.push(clock.now().seconds_since(t0) * 1e3);
        let p = psnr(&over_white(&v), &over_white(cpu)).unwrap_or(f64::NAN);
        worst_psnr = worst_psnr.min(p);
    }
    let (cm, cs) = stats(&cpu_ms);
    let (gm, gs) = stats(&gpu_ms);
    println!("### Static view, {size}×{size}, {frames} test views ({} samples/ray on the CPU)\n", {
        let spr: f64 = cpu_views.iter().map(|v| v.samples_per_ray()).sum::<f64>() / cpu_views.len().max(1) as f64;
        format!("{spr:.1}")
    });
    println!("| renderer | frame time (ms) | FPS | PSNR vs CPU (worst view) |");
    println!("|---|---:|---:|---:|");
    println!("| CPU reference (rayon, {} threads) | {cm:.0} ± {cs:.0} | {:.2} | — |", rayon_threads(), 1e3 / cm);
    println!("| wgpu: {} | {gm:.0} ± {gs:.0} | {:.2} | {worst_psnr:.1} dB |", ctx.adapter().name, 1e3 / gm);
    println!("\nModel upload {upload_ms:.0} ms (once). Frame time includes the readback.");
}

fn rayon_threads() -> usize {
    std::thread::available_parallelism().map_or(1, |n| n.get())
}
