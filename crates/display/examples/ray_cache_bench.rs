//! Ray-cache and frame-time benchmark (DESIGN §6, §9; the paper's Fig. 2): frame time of
//! the ray cache against a full render of the same frame by the same renderer (the CPU
//! reference, or with `--gpu` the wgpu renderer: lavapipe or a real GPU), with the cached
//! frame's PSNR against that full render, on a trained model at SIZE² (default 512²).
//! Scenarios: (s) a static view, rendered in full every frame (and, cached, reused);
//! (a) a still view while a local press deepens (2 mm → 2 cm, radius 8 cm, at the sheet
//! centre; the physics' dirty region is the press's bounding square); (b) a slow orbit,
//! 0.5° per frame about the vertical axis through the scene centre; (c) a pinch zoom —
//! the paper's dynamic scaling — focal length × 1.02 per frame. FRAMES timed frames each
//! (default 10) after one that fills the cache. Prints Markdown.
//!
//! Usage: ray_cache_bench MODEL DATA [--size N] [--frames K] [--gpu]  (DATA holds
//! transforms_test.json and scene.toml; the first test view is the camera)

use std::path::Path;

use glam::{Mat3, Vec3};
use selvedge_core::checkpoint;
use selvedge_core::dataset::Dataset;
use selvedge_core::deform::DeformedSampler;
use selvedge_core::deform::RestSheet;
use selvedge_core::metrics::psnr;
use selvedge_core::model::NerfModel;
use selvedge_core::render::{RenderOptions, RenderedView};
use selvedge_display::gpu::{FrameTarget, GpuContext, GpuDeformation, GpuExecutor, GpuModel, GpuRenderer};
use selvedge_display::ray_cache::{CpuExecutor, FrameCounts, RayCache, SceneChange};
use selvedge_synth::shapes::{PressShape, SHAPE_SPACING_M};
use selvedge_types::camera::Camera;
use selvedge_types::scene::DisplacementField;
use selvedge_types::{Clock, MaterialRegion, MonotonicClock, SheetChange, Timestamp};

fn over_white(v: &RenderedView) -> Vec<f32> {
    v.rgba.chunks_exact(4).flat_map(|p| [0, 1, 2].map(|c| p[c] * p[3] + (1.0 - p[3]))).collect()
}

fn mean_std(x: &[f64]) -> (f64, f64) {
    let n = x.len().max(1) as f64;
    let mean = x.iter().sum::<f64>() / n;
    let var = x.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / n;
    (mean, var.sqrt())
}

/// One timed frame of a scenario.
struct Frame {
    cached_ms: f64,
    full_ms: f64,
    setup_ms: f64,
    psnr_db: f64,
    counts: FrameCounts,
    full_samples: u64,
}

fn fail(msg: String) -> ! {
    eprintln!("ray_cache_bench: {msg}");
    std::process::exit(1);
}

fn psnr_db(a: &RenderedView, b: &RenderedView) -> f64 {
    psnr(&over_white(a), &over_white(b)).unwrap_or(f64::NAN)
}

/// `cam` turned by `deg` degrees about the world vertical axis through the origin.
fn orbit(cam: &Camera, deg: f32) -> Camera {
    let r = Mat3::from_rotation_y(deg.to_radians());
    let m = &cam.c2w;
    let rot = Mat3::from_cols(
        Vec3::new(m[0][0], m[1][0], m[2][0]),
        Vec3::new(m[0][1], m[1][1], m[2][1]),
        Vec3::new(m[0][2], m[1][2], m[2][2]),
    );
    let (q, p) = (r * rot, r * cam.position());
    let c2w = [
        [q.x_axis.x, q.y_axis.x, q.z_axis.x, p.x],
        [q.x_axis.y, q.y_axis.y, q.z_axis.y, p.y],
        [q.x_axis.z, q.y_axis.z, q.z_axis.z, p.z],
    ];
    Camera { c2w, ..*cam }
}

/// Who marches: the CPU reference, or the wgpu renderer with its buffers.
enum Backend {
    Cpu,
    Gpu(Box<GpuParts>),
}

/// The device, pipelines, model and image buffers of the GPU backend.
struct GpuParts {
    ctx: GpuContext,
    renderer: GpuRenderer,
    gpu: GpuModel,
    target: FrameTarget,
}

impl Backend {
    fn name(&self) -> String {
        match self {
            Backend::Cpu => {
                let threads = std::thread::available_parallelism().map_or(1, |v| v.get());
                format!("CPU reference renderer ({threads} threads)")
            }
            Backend::Gpu(g) => format!("wgpu: {}", g.ctx.adapter().name),
        }
    }

    /// The deformation on the device (GPU only; uploaded or rewritten in place).
    fn upload(&self, sampler: &DeformedSampler<'_>, slot: &mut Option<GpuDeformation>) {
        if let Backend::Gpu(g) = self {
            let r = match slot {
                Some(d) => d.update(&g.ctx, sampler),
                None => GpuDeformation::upload(&g.ctx, sampler).map(|d| *slot = Some(d)),
            };
            r.unwrap_or_else(|e| fail(e.to_string()));
        }
    }

    /// A full render of the frame.
    fn full(
        &self,
        model: &NerfModel,
        cam: &Camera,
        sampler: Option<&DeformedSampler<'_>>,
        deformation: Option<&GpuDeformation>,
        opts: &RenderOptions,
    ) -> RenderedView {
        match (self, sampler) {
            (Backend::Cpu, None) => model.render_view(cam, opts),
            (Backend::Cpu, Some(s)) => model.render_deformed(cam, s, opts).view,
            (Backend::Gpu(g), _) => {
                g.renderer.render(&g.ctx, model, &g.gpu, deformation, cam, opts).unwrap_or_else(|e| fail(e.to_string()))
            }
        }
    }

    /// A cached frame.
    #[allow(clippy::too_many_arguments)]
    fn cached(
        &self,
        cache: &mut RayCache,
        model: &NerfModel,
        cam: &Camera,
        change: &SceneChange,
        sampler: Option<&DeformedSampler<'_>>,
        deformation: Option<&GpuDeformation>,
        opts: RenderOptions,
    ) -> (RenderedView, FrameCounts) {
        match self {
            Backend::Cpu => cache
                .render_frame(&mut CpuExecutor::new(model, sampler, opts), cam, change)
                .unwrap_or_else(|e| fail(e.to_string())),
            Backend::Gpu(g) => {
                let mut x = GpuExecutor::new(&g.ctx, &g.renderer, model, &g.gpu, &g.target);
                x.deformation = deformation;
                x.opts = opts;
                cache.render_frame(&mut x, cam, change).unwrap_or_else(|e| fail(e.to_string()))
            }
        }
    }
}

fn flag<'a>(args: &'a [String], name: &str) -> Option<&'a str> {
    args.iter().position(|a| a == name).and_then(|i| args.get(i + 1)).map(String::as_str)
}

fn report(name: &str, frames: &[Frame], n: usize) {
    for (k, f) in frames.iter().enumerate() {
        eprintln!(
            "{name} frame {}: cached {:.0} ms, full {:.0} ms, {:.1} dB, {:?}",
            k + 1,
            f.cached_ms,
            f.full_ms,
            f.psnr_db,
            f.counts
        );
    }
    let cached: Vec<f64> = frames.iter().map(|f| f.cached_ms).collect();
    let full: Vec<f64> = frames.iter().map(|f| f.full_ms).collect();
    let (cm, cs) = mean_std(&cached);
    let (fm, fs) = mean_std(&full);
    let worst = frames.iter().map(|f| f.psnr_db).fold(f64::INFINITY, f64::min);
    let mean_psnr = frames.iter().map(|f| f.psnr_db).sum::<f64>() / frames.len().max(1) as f64;
    let share = |g: fn(&FrameCounts) -> usize| {
        100.0 * frames.iter().map(|f| g(&f.counts) as f64).sum::<f64>() / (frames.len().max(1) * n) as f64
    };
    let samples = |g: fn(&Frame) -> u64| frames.iter().map(|f| g(f) as f64).sum::<f64>() / frames.len().max(1) as f64;
    let setup = mean_std(&frames.iter().map(|f| f.setup_ms).collect::<Vec<_>>());
    println!(
        "| {name} | {cm:.0} ± {cs:.0} | {fm:.0} ± {fs:.0} | {:.1}× | {worst:.1} / {mean_psnr:.1} | {:.1} / {:.1} / {:.1} / {:.2} | {:.2} / {} | {} |",
        fm / cm,
        share(|c| c.reused),
        share(|c| c.repaired),
        share(|c| c.remarched),
        share(|c| c.repair_fallbacks),
        samples(|f| f.counts.density_samples) / n as f64,
        // The GPU renderer does not count a full frame's samples.
        match samples(|f| f.full_samples) {
            0.0 => "—".to_string(),
            s => format!("{:.2}", s / n as f64),
        },
        if setup.0 > 0.0 { format!("{:.0} ± {:.0}", setup.0, setup.1) } else { "—".into() },
    );
}

/// What every scenario shares: the model, its rest sheet, who marches, the first camera.
struct Bench {
    model: NerfModel,
    rest: RestSheet,
    backend: Backend,
    cam0: Camera,
    opts: RenderOptions,
    size: u32,
    frames: usize,
    clock: MonotonicClock,
}

impl Bench {
    /// Reads the model and the dataset's first test camera, and opens the backend.
    fn open(args: &[String]) -> Bench {
        let model: NerfModel = checkpoint::load(Path::new(&args[1])).unwrap_or_else(|e| fail(e.to_string()));
        let data = Path::new(&args[2]);
        let number = |name: &str, default: u32| match flag(args, name) {
            None => default,
            Some(s) => {
                s.parse().ok().filter(|v| *v > 0).unwrap_or_else(|| fail(format!("{name} {s:?} is not a count")))
            }
        };
        let size = number("--size", 512);
        let frames = number("--frames", 10) as usize;
        let (_, rest) = RestSheet::from_scene_file(&data.join("scene.toml")).unwrap_or_else(|e| fail(e.to_string()));
        let cams = Dataset::load_cameras_only(data, "test").unwrap_or_else(|e| fail(e.to_string()));
        let Some(first) = cams.frames.first() else { fail("the test split has no views".into()) };
        let cam0 = first.camera.resized(size, size);
        let opts = RenderOptions::default();
        let backend = if args.iter().any(|a| a == "--gpu") {
            let ctx = GpuContext::new().unwrap_or_else(|e| fail(e.to_string()));
            let renderer = GpuRenderer::new(&ctx).unwrap_or_else(|e| fail(e.to_string()));
            let gpu = GpuModel::upload(&ctx, &model).unwrap_or_else(|e| fail(e.to_string()));
            let target = renderer.target(&ctx, size, size).unwrap_or_else(|e| fail(e.to_string()));
            // One frame first: the driver compiles the pipelines on first use.
            let _ = renderer.render(&ctx, &model, &gpu, None, &cam0.resized(16, 16), &opts);
            Backend::Gpu(Box::new(GpuParts { ctx, renderer, gpu, target }))
        } else {
            Backend::Cpu
        };
        Bench { model, rest, backend, cam0, opts, size, frames, clock: MonotonicClock::new() }
    }

    fn ms(&self, t0: Timestamp) -> f64 {
        self.clock.now().seconds_since(t0) * 1e3
    }

    /// (s) Static view, (b) orbit and (c) pinch zoom: camera steps over the scene at rest
    /// (the identity step for the static view: a full render every frame; cached, every
    /// pixel is reused).
    fn motion(&self, step: &dyn Fn(&Camera) -> Camera) -> Vec<Frame> {
        let (backend, model, opts) = (&self.backend, &self.model, self.opts);
        let mut cache = RayCache::new(self.size, self.size);
        let mut cam = self.cam0;
        backend.cached(&mut cache, model, &cam, &SceneChange::Unchanged, None, None, opts);
        let mut out = Vec::new();
        for _ in 0..self.frames {
            cam = step(&cam);
            let t0 = self.clock.now();
            let (got, counts) = backend.cached(&mut cache, model, &cam, &SceneChange::Unchanged, None, None, opts);
            let cached_ms = self.ms(t0);
            let t0 = self.clock.now();
            let full = backend.full(model, &cam, None, None, &opts);
            let full_ms = self.ms(t0);
            out.push(Frame {
                cached_ms,
                full_ms,
                setup_ms: 0.0,
                psnr_db: psnr_db(&got, &full),
                counts,
                full_samples: full.density_samples,
            });
        }
        out
    }

    /// The press fields 2 mm → 2 cm deep at the sheet centre (R 8 cm), after the rest
    /// state on the same grid, and the material region they change.
    fn press_fields(&self) -> (Vec<DisplacementField>, MaterialRegion) {
        let sheet = self.rest.sheet();
        let press = |depth_m: f64| PressShape {
            centre_m: [0.5 * sheet.width_m, 0.5 * sheet.height_m],
            radius_m: 0.08,
            depth_m,
            pull_m: 0.003,
        };
        let p = press(0.0);
        let region = MaterialRegion {
            s_min: p.centre_m[0] - p.radius_m,
            s_max: p.centre_m[0] + p.radius_m,
            t_min: p.centre_m[1] - p.radius_m,
            t_max: p.centre_m[1] + p.radius_m,
        };
        let mut fields: Vec<DisplacementField> = (1..=self.frames)
            .map(|k| {
                let depth = 0.02 * k as f64 / self.frames as f64;
                press(depth).field(sheet, SHAPE_SPACING_M).unwrap_or_else(|e| fail(e.to_string()))
            })
            .collect();
        // The rest state on the same grid (the region bounds grow by one node spacing).
        let zero = DisplacementField::zeros(fields[0].nx(), fields[0].ny(), sheet.width_m, sheet.height_m)
            .unwrap_or_else(|e| fail(e.to_string()));
        fields.insert(0, zero);
        (fields, region)
    }

    /// (a) Still view, a press deepening at the sheet centre.
    fn press(&self) -> Vec<Frame> {
        let (backend, model, opts, cam0) = (&self.backend, &self.model, self.opts, &self.cam0);
        let (fields, region) = self.press_fields();
        let maps: Vec<_> =
            fields.iter().map(|f| self.rest.deform(f, "press").unwrap_or_else(|e| fail(e.to_string()))).collect();
        let mut cache = RayCache::new(self.size, self.size);
        backend.cached(&mut cache, model, cam0, &SceneChange::Unchanged, None, None, opts);
        let mut frames = Vec::new();
        let mut on_device = None;
        for k in 1..=self.frames {
            let t0 = self.clock.now();
            let sampler = model.deformed_sampler(&maps[k]);
            backend.upload(&sampler, &mut on_device);
            let setup_ms = self.ms(t0);
            let t0 = self.clock.now();
            let change = SceneChange::deformation(&maps[k - 1], &maps[k], &SheetChange::Within(region));
            let (got, counts) =
                backend.cached(&mut cache, model, cam0, &change, Some(&sampler), on_device.as_ref(), opts);
            let cached_ms = self.ms(t0);
            let t0 = self.clock.now();
            let full = backend.full(model, cam0, Some(&sampler), on_device.as_ref(), &opts);
            let full_ms = self.ms(t0);
            frames.push(Frame {
                cached_ms,
                full_ms,
                setup_ms,
                psnr_db: psnr_db(&got, &full),
                counts,
                full_samples: full.density_samples,
            });
        }
        frames
    }
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    if args.len() < 3 {
        eprintln!("usage: ray_cache_bench MODEL DATA [--size N] [--frames K] [--gpu]");
        std::process::exit(2);
    }
    let bench = Bench::open(&args);
    let static_frames = bench.motion(&|c| *c);
    let press_frames = bench.press();
    let orbit_frames = bench.motion(&|c| orbit(c, 0.5));
    let zoom_frames = bench.motion(&|c| Camera { fx: c.fx * 1.02, fy: c.fy * 1.02, ..*c });
    let (size, frames_per) = (bench.size, bench.frames);
    let n = (size * size) as usize;

    println!("### Ray cache, {size}×{size}, {}, {frames_per} frames per scenario\n", bench.backend.name());
    println!(
        "| scenario | cached frame (ms) | full render (ms) | speed-up | PSNR vs full, worst / mean (dB) | reused / repaired / re-marched / fallback (% px) | density samples per px, cached / full | deformation setup (ms, both) |"
    );
    println!("|---|---:|---:|---:|---:|---:|---:|---:|");
    report("(s) static view", &static_frames, n);
    report("(a) still view, press 2 mm → 2 cm, R 8 cm", &press_frames, n);
    report("(b) orbit 0.5°/frame", &orbit_frames, n);
    report("(c) pinch zoom ×1.02/frame", &zoom_frames, n);
    println!(
        "\nFrame times include planning, both marches of a fallback and committing (signatures); \
         the deformation setup (marking the occupancy cells the bands may meet) is shared by \
         both renderers and not in either column. PSNR over white."
    );
    println!("\nFrames per second (mean frame time; the paper's Fig. 2 pair is static view and dynamic scaling):\n");
    println!("| | static view | dynamic scaling (pinch zoom) |");
    println!("|---|---:|---:|");
    let fps = |f: &[Frame], full: bool| {
        let (m, s) = mean_std(&f.iter().map(|x| if full { x.full_ms } else { x.cached_ms }).collect::<Vec<_>>());
        format!("{m:.1} ± {s:.1} ms, {:.2} FPS", 1e3 / m)
    };
    println!("| full render | {} | {} |", fps(&static_frames, true), fps(&zoom_frames, true));
    println!("| ray cache | {} | {} |", fps(&static_frames, false), fps(&zoom_frames, false));
    print_reasons(&[("press", &press_frames), ("orbit", &orbit_frames), ("zoom", &zoom_frames)]);
}

/// Per scenario and frame, why pixels were re-marched.
fn print_reasons(scenarios: &[(&str, &Vec<Frame>)]) {
    for (name, frames) in scenarios {
        let p = frames.iter().map(|f| f.counts.plan).fold((0, 0, 0, 0, 0, 0), |a, c| {
            (
                a.0 + c.dirty,
                a.1 + c.unsourced,
                a.2 + c.miss_rejects,
                a.3 + c.signature_rejects,
                a.4 + c.border,
                a.5 + c.occlusion_extended,
            )
        });
        let k = frames.len().max(1);
        println!(
            "- {name}: per frame, re-marched because dirty {}, unsourced {}, miss {}, signature {}, border {}; ranges extended to an occluder {}",
            p.0 / k,
            p.1 / k,
            p.2 / k,
            p.3 / k,
            p.4 / k,
            p.5 / k
        );
    }
}
