//! The wgpu renderer against the CPU reference renderer on the same model: PSNR ≥ 120 dB
//! (DESIGN §6). Runs on whatever Vulkan adapter there is — lavapipe in CI; no
//! adapter is a failure that says how to install one, never a skip.

use glam::Vec3;
use rand::{Rng, SeedableRng};
use rand_pcg::Pcg64;
use selvedge_core::appearance::SheetLighting;
use selvedge_core::config::{HashGridConfig, ModelConfig};
use selvedge_core::deform::RestSheet;
use selvedge_core::metrics::psnr;
use selvedge_core::model::NerfModel;
use selvedge_core::render::{RayJob, RenderOptions, RenderedView};
use selvedge_display::gpu::{GpuContext, GpuDeformation, GpuModel, GpuRenderer};
use selvedge_types::camera::{Aabb, Camera};
use selvedge_types::scene::{DisplacementField, SheetSpec};

fn context() -> GpuContext {
    GpuContext::new().unwrap_or_else(|e| panic!("the GPU tests need a Vulkan adapter: {e}"))
}

/// A small model whose field has structure at every scale: random hash features of
/// order one and a density bias that puts a soft slab through the middle of the box,
/// so rays see empty space, partial opacity and opaque surfaces.
fn model(seed: u64, carve: bool) -> NerfModel {
    let config = ModelConfig {
        grid: HashGridConfig {
            levels: 6,
            features_per_level: 4,
            log2_table_size: 12,
            base_resolution: 4,
            finest_resolution: 96,
        },
        density_hidden: 32,
        colour_hidden: 32,
        colour_layers: 2,
        occupancy_resolution: 16,
        steps_per_diagonal: 256,
    };
    let aabb = Aabb::new(Vec3::new(-1.0, -1.0, -0.5), Vec3::new(1.0, 1.0, 0.5));
    let mut m = NerfModel::new(config, aabb, seed);
    let mut rng = Pcg64::seed_from_u64(seed ^ 0xA5A5);
    for v in m.field.grid.params.iter_mut() {
        *v = rng.gen_range(-1.0..1.0);
    }
    if carve {
        // Empty the cells of one half of the box so the marcher jumps over them.
        let mut cells = Vec::new();
        for i in 0..m.occupancy.len() {
            let c = m.occupancy.coords(i);
            if c[0] >= 8 {
                cells.push(i as u32);
            }
        }
        let dens = vec![1e6f32; cells.len()];
        m.occupancy.fill(false);
        m.occupancy.update(&cells, &dens, 0.5, 0.01, 0.01);
    }
    m
}

/// [`model`] with only the cells of the slab |z| < 0.125 occupied: a thick "fabric" a
/// press visibly moves.
fn slab_model(seed: u64) -> NerfModel {
    let mut m = model(seed, false);
    // Denser than the random initialisation, so much of the slab is opaque.
    for w in m.field.density.params.iter_mut() {
        *w *= 2.5;
    }
    let cells: Vec<u32> = (0..m.occupancy.len())
        .filter(|&i| {
            let c = m.occupancy.coords(i);
            (3..=4).contains(&c[2])
        })
        .map(|i| i as u32)
        .collect();
    let dens = vec![1e6f32; cells.len()];
    m.occupancy.fill(false);
    m.occupancy.update(&cells, &dens, 0.5, 0.01, 0.01);
    m
}

fn views() -> Vec<Camera> {
    let mut v = Vec::new();
    for (k, eye) in
        [Vec3::new(0.0, 0.0, 3.0), Vec3::new(2.0, 1.0, 2.0), Vec3::new(-2.5, -0.5, 0.3), Vec3::new(0.0, 3.0, 0.01)]
            .into_iter()
            .enumerate()
    {
        v.push(Camera::look_at(eye, Vec3::ZERO, if k == 3 { Vec3::Z } else { Vec3::Y }, 0.9, 48, 40));
    }
    v
}

/// Premultiplied over mid-grey, so alpha and colour both count.
fn over_grey(v: &RenderedView) -> Vec<f32> {
    v.rgba.chunks_exact(4).flat_map(|p| [0, 1, 2].map(|c| p[c] * p[3] + 0.5 * (1.0 - p[3]))).collect()
}

#[test]
fn gpu_views_match_the_cpu_reference() {
    let ctx = context();
    eprintln!("adapter: {:?}", ctx.adapter());
    let renderer = GpuRenderer::new(&ctx).unwrap_or_else(|e| panic!("{e}"));
    let opts = RenderOptions::default();
    for (seed, carve) in [(1, false), (2, true)] {
        let m = model(seed, carve);
        let gpu = GpuModel::upload(&ctx, &m).unwrap_or_else(|e| panic!("{e}"));
        for (k, cam) in views().iter().enumerate() {
            let cpu = m.render_view(cam, &opts);
            let got = renderer.render(&ctx, &m, &gpu, None, cam, &opts).unwrap_or_else(|e| panic!("{e}"));
            let p = psnr(&over_grey(&got), &over_grey(&cpu)).unwrap();
            let opaque = cpu.rgba.chunks_exact(4).filter(|p| p[3] > 0.5).count();
            eprintln!("model {seed} (carved {carve}) view {k}: {p:.1} dB, {opaque} opaque pixels");
            assert!(opaque > 20 && opaque < cpu.rgba.len() / 4, "view {k} should see both fabric and background");
            // Measured 138–143 dB: the floor catches a regression, not only a broken kernel.
            assert!(p >= 125.0, "model {seed} view {k}: GPU vs CPU {p:.2} dB < 125");
            let depth_err = got.depth.iter().zip(&cpu.depth).map(|(a, b)| (a - b).abs()).fold(0.0f32, f32::max);
            assert!(depth_err < 0.05, "depth differs by {depth_err}");
        }
    }
}

/// A 1.0 m × 1.4 m sheet through the middle of the model's box, facing +z, with a band
/// thick enough to hold much of the random field.
fn sheet() -> SheetSpec {
    SheetSpec {
        width_m: 1.0,
        height_m: 1.4,
        origin_m: [-0.5, -0.7, 0.0],
        s_axis: [1.0, 0.0, 0.0],
        t_axis: [0.0, 1.0, 0.0],
        band_m: 0.13,
        rest_offset: None,
    }
}

fn field(sheet: &SheetSpec, n: usize, f: impl FnMut(f64, f64) -> [f64; 3]) -> DisplacementField {
    DisplacementField::from_fn(n, (n as f64 * 1.4) as usize, sheet.width_m, sheet.height_m, f)
        .unwrap_or_else(|e| panic!("{e}"))
}

/// A deep press (0.15 m, radius 0.35 m) with an in-plane pull towards its centre, so the
/// in-plane solve, the vacated band and the turned view directions all matter.
fn press(sheet: &SheetSpec) -> DisplacementField {
    field(sheet, 41, |s, t| {
        let (ds, dt, r) = (s - 0.5, t - 0.7, 0.35);
        let q = 1.0 - (ds * ds + dt * dt) / (r * r);
        if q <= 0.0 {
            return [0.0; 3];
        }
        let b = q * q;
        [-0.04 * b * ds / r, -0.04 * b * dt / r, -0.15 * b]
    })
}

#[test]
fn deformed_gpu_views_match_the_cpu_reference() {
    let ctx = context();
    let renderer = GpuRenderer::new(&ctx).unwrap_or_else(|e| panic!("{e}"));
    let opts = RenderOptions::default();
    let m = slab_model(4);
    let gpu = GpuModel::upload(&ctx, &m).unwrap_or_else(|e| panic!("{e}"));
    let sh = sheet();
    // Folds at rest, one with an in-plane part: the rest offset's own solve runs too.
    let folds = field(&sh, 33, |s, t| [0.01 * (7.0 * t).sin(), 0.0, 0.03 * (9.0 * s + t).cos()]);
    for (name, rest) in [("flat", None), ("folded", Some(folds))] {
        let rest = RestSheet::new(&sh, rest).unwrap_or_else(|e| panic!("{e}"));
        let u = press(&sh);
        let map = rest.deform(&u, "press").unwrap_or_else(|e| panic!("{e}"));
        assert!(map.convergence().contraction);
        let sampler = m.deformed_sampler(&map);
        let deformation = GpuDeformation::upload(&ctx, &sampler).unwrap_or_else(|e| panic!("{e}"));
        for (k, cam) in views().iter().enumerate() {
            let cpu = m.render_deformed(cam, &sampler, &opts);
            assert!(cpu.stats.fabric > 0 && cpu.stats.vacated > 0, "{name} view {k}: {:?}", cpu.stats);
            let got = renderer.render(&ctx, &m, &gpu, Some(&deformation), cam, &opts).unwrap_or_else(|e| panic!("{e}"));
            let p = psnr(&over_grey(&got), &over_grey(&cpu.view)).unwrap();
            // The press must show: the deformed image is not the static one.
            let still = m.render_view(cam, &opts);
            let moved = psnr(&over_grey(&still), &over_grey(&cpu.view)).unwrap();
            eprintln!("{name} rest, view {k}: GPU vs CPU {p:.1} dB (deformed vs static {moved:.1} dB)");
            assert!(moved < 45.0, "{name} view {k}: the press hardly changes the image ({moved:.1} dB)");
            // Measured 129–136 dB.
            assert!(p >= 120.0, "{name} rest, view {k}: GPU vs CPU {p:.2} dB < 120");
        }
    }
}

/// A lit model (lighting from upper left, SH2 with every band) reshades the pressed
/// fabric at its deformed normals on the GPU as on the CPU.
#[test]
fn lit_deformed_gpu_views_match_the_cpu_reference() {
    let ctx = context();
    let renderer = GpuRenderer::new(&ctx).unwrap_or_else(|e| panic!("{e}"));
    let opts = RenderOptions::default();
    let radiance = slab_model(8);
    let mut lit = radiance.clone();
    let mut light = SheetLighting::uniform([0.3, 0.28, 0.25]);
    for (k, c) in [(1, -0.4f32), (2, 0.2), (3, 0.5), (4, 0.05), (6, -0.04), (8, 0.03)] {
        light.coefficients[k] = [c, 0.9 * c, 0.8 * c];
    }
    lit.lighting = Some(light);
    let gpu = GpuModel::upload(&ctx, &lit).unwrap_or_else(|e| panic!("{e}"));
    let sh = sheet();
    let folds = field(&sh, 33, |s, t| [0.0, 0.0, 0.03 * (9.0 * s + t).cos()]);
    let rest = RestSheet::new(&sh, Some(folds)).unwrap_or_else(|e| panic!("{e}"));
    let u = press(&sh);
    let map = rest.deform(&u, "press").unwrap_or_else(|e| panic!("{e}"));
    let sampler = lit.deformed_sampler(&map);
    let deformation = GpuDeformation::upload(&ctx, &sampler).unwrap_or_else(|e| panic!("{e}"));
    for (k, cam) in views().iter().enumerate().take(3) {
        let cpu = lit.render_deformed(cam, &sampler, &opts);
        let got = renderer.render(&ctx, &lit, &gpu, Some(&deformation), cam, &opts).unwrap_or_else(|e| panic!("{e}"));
        let p = psnr(&over_grey(&got), &over_grey(&cpu.view)).unwrap();
        let unshaded = radiance.render_deformed(cam, &radiance.deformed_sampler(&map), &opts);
        let reshaded =
            over_grey(&unshaded.view).iter().zip(over_grey(&cpu.view)).filter(|(a, b)| (*a - b).abs() > 0.01).count();
        eprintln!("lit view {k}: GPU vs CPU {p:.1} dB ({reshaded} channels reshaded by > 0.01)");
        assert!(reshaded > 10, "view {k}: the shading hardly changes the image ({reshaded} channels)");
        // Measured 125–131 dB (the issue asks for 45).
        assert!(p >= 110.0, "lit view {k}: GPU vs CPU {p:.2} dB < 110");
    }
}

#[test]
fn a_deformation_update_rewrites_the_buffers_in_place() {
    let ctx = context();
    let renderer = GpuRenderer::new(&ctx).unwrap_or_else(|e| panic!("{e}"));
    let opts = RenderOptions::default();
    let m = model(5, true);
    let gpu = GpuModel::upload(&ctx, &m).unwrap_or_else(|e| panic!("{e}"));
    let sh = sheet();
    let rest = RestSheet::new(&sh, None).unwrap_or_else(|e| panic!("{e}"));
    let zero = field(&sh, 41, |_, _| [0.0; 3]);
    let u = press(&sh);
    let zero_map = rest.deform(&zero, "zero").unwrap_or_else(|e| panic!("{e}"));
    let press_map = rest.deform(&u, "press").unwrap_or_else(|e| panic!("{e}"));
    let (zero_s, press_s) = (m.deformed_sampler(&zero_map), m.deformed_sampler(&press_map));
    let mut deformation = GpuDeformation::upload(&ctx, &zero_s).unwrap_or_else(|e| panic!("{e}"));
    let cam = &views()[1];
    // A zero displacement renders the static image.
    let flat = renderer.render(&ctx, &m, &gpu, Some(&deformation), cam, &opts).unwrap_or_else(|e| panic!("{e}"));
    let still = renderer.render(&ctx, &m, &gpu, None, cam, &opts).unwrap_or_else(|e| panic!("{e}"));
    let p = psnr(&over_grey(&flat), &over_grey(&still)).unwrap();
    eprintln!("zero displacement vs static: {p:.1} dB");
    assert!(p >= 120.0, "zero displacement vs static: {p:.1} dB");
    deformation.update(&ctx, &press_s).unwrap_or_else(|e| panic!("{e}"));
    let pressed = renderer.render(&ctx, &m, &gpu, Some(&deformation), cam, &opts).unwrap_or_else(|e| panic!("{e}"));
    let cpu = m.render_deformed(cam, &press_s, &opts);
    let p = psnr(&over_grey(&pressed), &over_grey(&cpu.view)).unwrap();
    eprintln!("after update: GPU vs CPU {p:.1} dB");
    assert!(p >= 120.0, "after update: GPU vs CPU {p:.1} dB");
}

/// Ray jobs (whole rays and distance ranges, static and deformed) give the records the
/// CPU's `render_jobs` gives: what a ray cache on the GPU relies on.
#[test]
fn gpu_ray_jobs_match_the_cpu_records() {
    let ctx = context();
    let renderer = GpuRenderer::new(&ctx).unwrap_or_else(|e| panic!("{e}"));
    let opts = RenderOptions::default();
    let m = slab_model(6);
    let gpu = GpuModel::upload(&ctx, &m).unwrap_or_else(|e| panic!("{e}"));
    let sh = sheet();
    let rest = RestSheet::new(&sh, None).unwrap_or_else(|e| panic!("{e}"));
    let u = press(&sh);
    let map = rest.deform(&u, "press").unwrap_or_else(|e| panic!("{e}"));
    let sampler = m.deformed_sampler(&map);
    let deformation = GpuDeformation::upload(&ctx, &sampler).unwrap_or_else(|e| panic!("{e}"));
    let cam = &views()[1];
    let target = renderer.target(&ctx, cam.width, cam.height).unwrap_or_else(|e| panic!("{e}"));
    let n = cam.width * cam.height;
    // Every third pixel whole, the others over ranges around the slab (some empty,
    // some cutting the surface, one inverted), and one pixel outside the image.
    let full = m.render_view(cam, &opts);
    let mut jobs: Vec<RayJob> = (0..n)
        .map(|p| match p % 3 {
            0 => RayJob::full(p),
            1 => {
                let d = full.depth[p as usize];
                RayJob::ranged(p, d - 0.1, d + 0.1)
            }
            _ => RayJob::ranged(p, f32::NAN, full.depth[p as usize]),
        })
        .collect();
    jobs[5] = RayJob::ranged(5, 3.0, 2.0);
    jobs[7] = RayJob::ranged(7, f32::NEG_INFINITY, f32::INFINITY);
    let last = jobs.len() - 1;
    jobs[last] = RayJob::full(n + 7);
    for (name, cpu_sampler, gpu_deform) in [("static", None, None), ("pressed", Some(&sampler), Some(&deformation))] {
        let (cpu, _, _) = m.render_jobs(cam, &jobs, cpu_sampler, &opts);
        let got = renderer
            .render_jobs(&ctx, &m, &gpu, gpu_deform, &target, cam, &jobs, &opts)
            .unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(got.len(), jobs.len());
        let (mut worst_rgba, mut worst_t, mut worst_key, mut hits) = (0.0f32, 0.0f32, 0.0f32, 0);
        for (g, c) in got.iter().zip(&cpu) {
            for k in 0..4 {
                worst_rgba = worst_rgba.max((g.rgba[k] - c.rgba[k]).abs());
            }
            assert_eq!(g.is_hit(), c.is_hit(), "{name}: {g:?} vs {c:?}");
            // The CPU evaluates a round of samples past a ray's termination; the GPU stops.
            assert!(g.samples <= c.samples && (g.samples == 0) == (c.samples == 0), "{name}: {g:?} vs {c:?}");
            if c.is_hit() {
                hits += 1;
                worst_t = worst_t.max((g.interval[0] - c.interval[0]).abs()).max((g.interval[1] - c.interval[1]).abs());
                worst_t = worst_t.max((g.depth - c.depth).abs());
                for k in 0..3 {
                    worst_key = worst_key.max((g.key_canonical[k] - c.key_canonical[k]).abs());
                    worst_key = worst_key.max((g.key_world[k] - c.key_world[k]).abs());
                }
            }
        }
        eprintln!("{name}: {hits} hits; worst |Δrgba| {worst_rgba:.2e}, |Δt| {worst_t:.2e}, |Δkey| {worst_key:.2e}");
        assert!(hits > 100, "{name}: the jobs should see the slab");
        assert!(worst_rgba < 1e-3 && worst_t < 1e-3 && worst_key < 1e-3, "{name}");
    }
}

#[test]
fn a_model_too_wide_for_the_shader_is_a_clear_error() {
    let ctx = context();
    let mut config = ModelConfig::default();
    config.grid.log2_table_size = 10;
    config.density_hidden = 128;
    let m = NerfModel::new(config, Aabb::new(Vec3::splat(-1.0), Vec3::splat(1.0)), 3);
    let err = GpuModel::upload(&ctx, &m).err().expect("128-wide hidden layer is rejected");
    assert!(err.to_string().contains("128"), "{err}");
}

/// The hierarchical query on the GPU (the `coarse` pass planning one fine job per pixel,
/// then the ranged march) against the CPU's, on the slab model static and pressed, with
/// a light decoder distilled from its density; and refinement, which only the CPU does,
/// refused by name.
#[test]
fn hierarchical_gpu_views_match_the_cpu_reference() {
    use selvedge_core::hierarchical::{CoarseDensity, CoarseOptions};
    use selvedge_core::render::Query;
    let ctx = context();
    let renderer = GpuRenderer::new(&ctx).unwrap_or_else(|e| panic!("{e}"));
    let mut m = slab_model(4);
    let coarse_opts = CoarseOptions { levels: 3, points: 1 << 13, iterations: 400, ..CoarseOptions::default() };
    m.coarse = Some(CoarseDensity::distil(&m, coarse_opts).0);
    let gpu = GpuModel::upload(&ctx, &m).unwrap_or_else(|e| panic!("{e}"));
    let opts = RenderOptions { query: Query::Hierarchical { refine: 1 }, ..RenderOptions::default() };
    let sh = sheet();
    let rest = RestSheet::new(&sh, None).unwrap_or_else(|e| panic!("{e}"));
    let u = press(&sh);
    let map = rest.deform(&u, "press").unwrap_or_else(|e| panic!("{e}"));
    let sampler = m.deformed_sampler(&map);
    let deformation = GpuDeformation::upload(&ctx, &sampler).unwrap_or_else(|e| panic!("{e}"));
    // The view from above and the grazing one (the others add time, not cases).
    for (k, cam) in views().iter().enumerate().step_by(2) {
        let marched = m.render_view(cam, &RenderOptions::default());
        let cpu = m.render_view(cam, &opts);
        assert!(cpu.coarse_samples > 0 && cpu.density_samples < marched.density_samples, "view {k}: no saving");
        let got = renderer.render(&ctx, &m, &gpu, None, cam, &opts).unwrap_or_else(|e| panic!("{e}"));
        let p = psnr(&over_grey(&got), &over_grey(&cpu)).unwrap();
        let to_marcher = psnr(&over_grey(&got), &over_grey(&marched)).unwrap();
        let cpu_d = m.render_deformed(cam, &sampler, &opts).view;
        let got_d = renderer.render(&ctx, &m, &gpu, Some(&deformation), cam, &opts).unwrap_or_else(|e| panic!("{e}"));
        let p_d = psnr(&over_grey(&got_d), &over_grey(&cpu_d)).unwrap();
        eprintln!(
            "view {k}: GPU vs CPU {p:.1} dB static, {p_d:.1} dB pressed; GPU query vs CPU marcher {to_marcher:.1} dB; \
             full samples/ray {:.2} vs {:.2} marched",
            cpu.samples_per_ray(),
            marched.samples_per_ray()
        );
        // A coarse weight within float rounding of the threshold can keep a bin on one
        // side and not the other (a change below 10⁻³ of a pixel): hence not the
        // marcher's 120 dB.
        assert!(p >= 60.0 && p_d >= 60.0, "view {k}: GPU vs CPU {p:.1} / {p_d:.1} dB");
        assert!(to_marcher >= 35.0, "view {k}: the GPU query is {to_marcher:.1} dB from the marcher");
    }
    let refined = RenderOptions { query: Query::Hierarchical { refine: 2 }, ..RenderOptions::default() };
    let err = renderer.render(&ctx, &m, &gpu, None, &views()[0], &refined).err().map(|e| e.to_string());
    assert!(err.as_deref().is_some_and(|e| e.contains("refine")), "refinement on the GPU: {err:?}");
}
