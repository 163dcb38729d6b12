//! `selvedge render`: every view of a split rendered with a trained model, written as
//! `<name>.png` (RGBA, straight alpha). With `--displacement FIELD.csv` the fabric is
//! shown deformed by the field (DESIGN §4): the dataset's `scene.toml` (and the rest
//! offset it names) says where the sheet is.

use crate::output::print_json;
use anyhow::{anyhow, bail, Context, Result};
use clap::Args;
use selvedge_core::checkpoint;
use selvedge_core::dataset::Dataset;
use selvedge_core::deform::{BandMeasurement, MapStats, RestSheet};
use selvedge_core::render::{Query, RenderOptions};
use selvedge_display::headless::{render_split, GpuViews};
use selvedge_types::scene::DisplacementField;
use selvedge_types::{Clock, MonotonicClock};
use std::path::PathBuf;

/// Arguments of `selvedge render`.
#[derive(Args, Debug, Clone)]
pub struct RenderArgs {
    /// Trained model (safetensors).
    #[arg(long)]
    pub model: PathBuf,
    /// Dataset folder whose cameras to render.
    #[arg(long)]
    pub data: PathBuf,
    /// Split to render.
    #[arg(long, default_value = "test")]
    pub split: String,
    /// Output folder (created).
    #[arg(long)]
    pub out: PathBuf,
    /// Render the fabric deformed by this displacement field (DESIGN §8 CSV, sheet frame,
    /// spanning the sheet of DATA/scene.toml).
    #[arg(long, value_name = "FIELD.csv")]
    pub displacement: Option<PathBuf>,
    /// Render on the GPU (wgpu, Vulkan: a real GPU or lavapipe). Without an adapter the
    /// command says so and renders on the CPU.
    #[arg(long)]
    pub gpu: bool,
    /// Show a lit model (`train --appearance lit`) with the room's light turned by
    /// YAW,PITCH degrees (about +y, after about +x; `selvedge scene --rotate-light-deg`
    /// renders the same turn as ground truth): every point of the sheet is shaded anew.
    /// Renders on the CPU.
    #[arg(long, value_name = "YAW,PITCH", allow_hyphen_values = true)]
    pub rotate_light_deg: Option<super::flags::LightTurn>,
    /// Render a lit model as `radiance` (its lighting ignored: the rest shading moves with
    /// the texture), to compare the two appearances on the same model; `lit` insists on
    /// a lit model.
    #[arg(long, value_enum)]
    pub appearance: Option<super::train::AppearanceArg>,
    /// Deform with the band scene.toml declares even where the trained density reaches
    /// further (by default the wider measured band is used; a warning names both).
    #[arg(long)]
    pub declared_band: bool,
    /// Which renderer draws the views: the radiance field (the reference), or its baked
    /// surface (`selvedge bake`; give it with --surface).
    #[arg(long, value_enum, default_value_t = RendererArg::Nerf)]
    pub renderer: RendererArg,
    /// The baked sheet the surface renderer draws (`selvedge bake --out`).
    #[arg(long, value_name = "SHEET.safetensors")]
    pub surface: Option<PathBuf>,
    /// The naive-warp baseline (our implementation, for comparisons): with
    /// --displacement, deformed samples keep the world view direction and their rest
    /// shading instead of the rotated direction and the deformed normal.
    #[arg(long, requires = "displacement")]
    pub naive_warp: bool,
    /// Samples per ray: march steps across the box's diagonal (default: the model's, 1024
    /// for a trained one), for the speed-against-error curve. NeRF renderer only.
    #[arg(long, value_parser = clap::value_parser!(u32).range(16..=65536))]
    pub steps_per_diagonal: Option<u32>,
    /// How rays find their samples: every lattice point in an occupied cell of the
    /// occupancy grid, or the paper's hierarchical query (a coarse pass on the hash
    /// grid's coarse levels with a light decoder finds each ray's critical interval, the
    /// fine pass samples only there). A model trained before the decoder existed has it
    /// distilled first (seconds). NeRF renderer, CPU or GPU (refine 1).
    #[arg(long, value_enum, default_value_t = QueryArg::Occupancy)]
    pub query: QueryArg,
    /// With --query hierarchical: the fine step is divided by this in the bins of high
    /// coarse weight (importance sampling; 1: the model's step everywhere). CPU only.
    #[arg(long, default_value_t = 1, value_parser = clap::value_parser!(u32).range(1..=16))]
    pub refine: u32,
    /// With --query hierarchical: distil the light decoder anew reading this many of the
    /// hash grid's coarsest levels (default: the model's own decoder, or 6, or all of a
    /// grid with fewer).
    #[arg(long, value_parser = clap::value_parser!(u32).range(1..=32))]
    pub coarse_levels: Option<u32>,
    /// Print one JSON line per view and a summary.
    #[arg(long)]
    pub json: bool,
}

/// How the NeRF renderer finds a ray's samples.
#[derive(clap::ValueEnum, Debug, Clone, Copy, PartialEq, Eq)]
pub enum QueryArg {
    /// The occupancy grid's occupied cells at the model's step.
    Occupancy,
    /// The hierarchical coarse/fine query.
    Hierarchical,
}

/// The light decoder a hierarchical render used.
#[derive(Debug, serde::Serialize)]
pub struct CoarseSummary {
    /// Hash levels it reads.
    pub levels: usize,
    /// Coarse step in fine steps.
    pub step_factor: u32,
    /// Step division in the important bins.
    pub refine: u32,
    /// Seconds spent distilling it here (0 when the model had one).
    pub distil_seconds: f64,
    /// Its fit, when distilled here.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub fit: Option<selvedge_core::hierarchical::DistilReport>,
}

/// The renderers a view can be drawn with.
#[derive(clap::ValueEnum, Debug, Clone, Copy, PartialEq, Eq)]
pub enum RendererArg {
    /// The radiance field, marched per ray (the reference).
    Nerf,
    /// The baked surface, drawn as a displaced mesh.
    Surface,
}

/// How a deformed render went.
#[derive(Debug, serde::Serialize)]
pub struct DeformedSummary {
    /// The displacement field.
    pub field: PathBuf,
    /// Largest |u| component, metres.
    pub max_abs_u_m: f64,
    /// Bound on the in-plane gradient of rest offset + field.
    pub in_plane_lipschitz_bound: f64,
    /// Whether that bound is < 1 (the inverse map is unique and always converges).
    pub contraction: bool,
    /// Occupancy cells whose samples went through the map.
    pub mapped_cells: usize,
    /// Seconds spent preparing the deformation (once for all views).
    pub setup_seconds: f64,
    /// Sample tallies over all views (the CPU renderer counts them; zero on the GPU).
    pub samples: MapStats,
    /// The band the fabric moved with: the declared one, or the one measured from the
    /// model's density when that is wider.
    pub band: BandMeasurement,
}

/// What a render run did.
#[derive(Debug, serde::Serialize)]
pub struct RenderSummary {
    /// Views written.
    pub views: usize,
    /// Mean seconds per view (rendering and writing the PNG).
    pub seconds_per_view: f64,
    /// Mean density samples per ray (CPU renderer; the GPU renderer does not count them).
    pub samples_per_ray: f64,
    /// Mean light-decoder samples per ray of the hierarchical query's coarse pass.
    pub coarse_samples_per_ray: f64,
    /// "cpu", or "gpu: <adapter name>".
    pub renderer: String,
    /// Present when rendered with `--displacement`.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub deformed: Option<DeformedSummary>,
    /// Present when rendered with `--query hierarchical`.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub hierarchical: Option<CoarseSummary>,
}

/// Runs the command.
pub fn run(a: RenderArgs) -> Result<RenderSummary> {
    if a.renderer == RendererArg::Surface {
        if a.steps_per_diagonal.is_some() {
            bail!("--steps-per-diagonal sets the NeRF renderer's samples; the baked surface takes none");
        }
        if a.naive_warp {
            bail!("--naive-warp is a baseline of the NeRF renderer; the baked surface always turns its normals");
        }
        if a.query != QueryArg::Occupancy {
            bail!("--query chooses how the NeRF renderer samples rays; the baked surface marches none");
        }
        return run_surface(&a);
    }
    if a.query == QueryArg::Hierarchical && a.gpu && a.refine != 1 {
        bail!("--refine {} runs on the CPU (the GPU marches the fine jobs at the model's step); give --refine 1 or leave out --gpu", a.refine);
    }
    if a.naive_warp && a.gpu {
        bail!("--naive-warp is a baseline of the CPU renderer; leave out --gpu");
    }
    let mut model = checkpoint::load(&a.model)?;
    if let Some(n) = a.steps_per_diagonal {
        model.config.steps_per_diagonal = n;
    }
    let hierarchical = match a.query {
        QueryArg::Occupancy => None,
        QueryArg::Hierarchical => Some(prepare_coarse(&mut model, &a)?),
    };
    match a.appearance {
        Some(super::train::AppearanceArg::Radiance) => model.lighting = None,
        Some(super::train::AppearanceArg::Lit) if model.lighting.is_none() => bail!(
            "{}: --appearance lit, but the model has the radiance appearance (no lighting); train it with --appearance lit",
            a.model.display()
        ),
        _ => {}
    }
    let band_of = |rest: &RestSheet| {
        if a.declared_band {
            (rest.clone(), model.measure_band(rest))
        } else {
            model.fit_band(rest)
        }
    };
    let relit = match a.rotate_light_deg {
        Some(turn) => Some(
            model
                .lighting
                .ok_or_else(|| {
                    anyhow!(
                        "{}: --rotate-light-deg needs a lit model, and this one has the radiance appearance \
                         (no lighting to turn); train it with --appearance lit",
                        a.model.display()
                    )
                })?
                .rotated(turn.rotation()),
        ),
        None => None,
    };
    let deformation = match &a.displacement {
        Some(p) => {
            let (rest, field) = RestSheet::with_field(&a.data, p)?;
            Some((p.clone(), (band_of(&rest), field)))
        }
        None if relit.is_some() => {
            // Relit at rest: the sheet's normals come from the rest sheet, undeformed.
            let scene = a.data.join("scene.toml");
            if !scene.is_file() {
                bail!("{}: not found; --rotate-light-deg needs the sheet of the dataset", scene.display());
            }
            let (_, rest) = RestSheet::from_scene_file(&scene)?;
            let (w, h) = (rest.sheet().width_m, rest.sheet().height_m);
            Some((PathBuf::from("(none: relit at rest)"), (band_of(&rest), DisplacementField::zeros(2, 2, w, h)?)))
        }
        None => None,
    };
    let cams = Dataset::load_cameras_only(&a.data, &a.split)
        .with_context(|| format!("loading cameras of split {:?} of {}", a.split, a.data.display()))?;
    let clock = MonotonicClock::new();
    std::fs::create_dir_all(&a.out).with_context(|| format!("creating {}", a.out.display()))?;
    let query = match a.query {
        QueryArg::Occupancy => Query::Occupancy,
        QueryArg::Hierarchical => Query::Hierarchical { refine: a.refine },
    };
    let opts = RenderOptions { lighting: relit, naive_warp: a.naive_warp, query, ..RenderOptions::default() };
    let setup_start = clock.now();
    let map = match &deformation {
        Some((p, ((rest, band), field))) => Some((p, rest.deform(field, &p.display().to_string())?, band)),
        None => None,
    };
    let sampler = map.as_ref().map(|(_, m, _)| {
        let s = model.deformed_sampler(m);
        if relit.is_some() {
            s.with_every_normal()
        } else {
            s
        }
    });
    if a.gpu && relit.is_some() {
        eprintln!("note: a relit view renders on the CPU (the GPU kernel reshades deformed samples only)");
    }
    let gpu = if a.gpu && relit.is_none() {
        match selvedge_display::gpu::GpuContext::new() {
            Ok(ctx) => {
                let renderer = selvedge_display::gpu::GpuRenderer::new(&ctx)?;
                let uploaded = selvedge_display::gpu::GpuModel::upload(&ctx, &model)?;
                let deformation = match &sampler {
                    Some(s) => Some(selvedge_display::gpu::GpuDeformation::upload(&ctx, s)?),
                    None => None,
                };
                Some((ctx, renderer, uploaded, deformation))
            }
            Err(e) => {
                eprintln!("warning: {e}; rendering on the CPU instead");
                None
            }
        }
    } else {
        None
    };
    let setup_seconds = clock.now().seconds_since(setup_start);
    let views = gpu.as_ref().map(|(ctx, renderer, model, deformation)| GpuViews {
        ctx,
        renderer,
        model,
        deformation: deformation.as_ref(),
    });
    let mut printed = Ok(());
    let done = render_split(&model, &cams.frames, sampler.as_ref(), views.as_ref(), &a.out, &opts, |v| {
        if a.json && printed.is_ok() {
            printed = print_json(v);
        }
    })?;
    printed?;
    let deformed = match (&map, &sampler) {
        (Some((p, m, band)), Some(s)) => Some(DeformedSummary {
            field: (*p).clone(),
            max_abs_u_m: m.max_abs_displacement(),
            in_plane_lipschitz_bound: m.convergence().lipschitz_bound,
            contraction: m.convergence().contraction,
            mapped_cells: s.marked_cells(),
            setup_seconds,
            samples: done.map_stats,
            band: (*band).clone(),
        }),
        _ => None,
    };
    if let Some(d) = &deformed {
        if !d.contraction {
            eprintln!(
                "warning: {}: in-plane gradient bound {:.3} ≥ 1, the sheet may fold over itself; {} samples could not be mapped",
                d.field.display(),
                d.in_plane_lipschitz_bound,
                d.samples.unresolved
            );
        }
    }
    let summary = RenderSummary {
        views: done.views,
        seconds_per_view: done.seconds_per_view,
        samples_per_ray: done.samples_per_ray,
        coarse_samples_per_ray: done.coarse_samples_per_ray,
        renderer: gpu.as_ref().map_or("cpu".to_string(), |g| format!("gpu: {}", g.0.adapter().name)),
        deformed,
        hierarchical,
    };
    if a.json {
        print_json(&summary)?;
    } else {
        eprintln!(
            "rendered {} views to {} on the {} ({:.3} s/view, {:.1} samples/ray{})",
            summary.views,
            a.out.display(),
            summary.renderer,
            summary.seconds_per_view,
            summary.samples_per_ray,
            match (&summary.deformed, relit) {
                (_, Some(_)) if a.displacement.is_some() => ", deformed and relit",
                (_, Some(_)) => ", relit",
                (Some(_), None) => ", deformed",
                (None, None) => "",
            }
        );
    }
    Ok(summary)
}

/// The model's light decoder for `--query hierarchical`: its own, or distilled now (when
/// it has none, or `--coarse-levels` asks for another).
fn prepare_coarse(model: &mut selvedge_core::NerfModel, a: &RenderArgs) -> Result<CoarseSummary> {
    use selvedge_core::hierarchical::{CoarseDensity, CoarseOptions};
    let wanted = a.coarse_levels.map(|l| l as usize);
    if let Some(c) = model.coarse.as_ref().filter(|c| wanted.is_none_or(|l| l == c.levels())) {
        return Ok(CoarseSummary {
            levels: c.levels(),
            step_factor: c.step_factor(),
            refine: a.refine,
            distil_seconds: 0.0,
            fit: None,
        });
    }
    let grid_levels = model.config.grid.levels as usize;
    if let Some(l) = wanted.filter(|&l| l > grid_levels) {
        bail!("--coarse-levels {l} but the model's hash grid has {grid_levels} levels");
    }
    // Without --coarse-levels: the default, or every level of a grid that has fewer.
    let levels = wanted.unwrap_or(CoarseOptions::default().levels.min(grid_levels));
    let opts = CoarseOptions { levels, ..CoarseOptions::default() };
    let clock = MonotonicClock::new();
    let start = clock.now();
    let (coarse, fit) = CoarseDensity::distil(model, opts);
    let distil_seconds = clock.now().seconds_since(start);
    if !a.json {
        eprintln!(
            "distilled the hierarchical query's light decoder ({} levels) in {distil_seconds:.1} s: \
             RMS log error {:.3}, {:.2} % of points under half the opacity",
            coarse.levels(),
            fit.rms_log_error,
            100.0 * fit.under_fraction
        );
    }
    let summary = CoarseSummary {
        levels: coarse.levels(),
        step_factor: coarse.step_factor(),
        refine: a.refine,
        distil_seconds,
        fit: Some(fit),
    };
    model.coarse = Some(coarse);
    Ok(summary)
}

/// `render --renderer surface`: the baked sheet drawn by the CPU reference renderer, or
/// with `--gpu` by the wgpu surface pipeline.
fn run_surface(a: &RenderArgs) -> Result<RenderSummary> {
    let Some(path) = &a.surface else {
        bail!("--renderer surface needs --surface SHEET.safetensors (make one with `selvedge bake`)");
    };
    let mut baked = selvedge_surface::file::load(path)?;
    match a.appearance {
        Some(super::train::AppearanceArg::Radiance) => baked.lighting = None,
        Some(super::train::AppearanceArg::Lit) if baked.lighting.is_none() => {
            bail!("{}: --appearance lit, but the bake has the radiance appearance (no lighting)", path.display())
        }
        _ => {}
    }
    let lighting = match a.rotate_light_deg {
        Some(turn) => Some(
            baked
                .lighting
                .ok_or_else(|| {
                    anyhow!("{}: --rotate-light-deg needs a lit bake (no lighting to turn)", path.display())
                })?
                .rotated(turn.rotation()),
        ),
        None => None,
    };
    let field = match &a.displacement {
        Some(p) => {
            let f = DisplacementField::load(p)?;
            let sheet = baked.rest.sheet();
            f.check_extent(sheet.width_m, sheet.height_m, &p.display().to_string())?;
            Some((p.clone(), f))
        }
        None => None,
    };
    let map = match &field {
        Some((p, f)) => Some(baked.rest.deform(f, &p.display().to_string())?),
        None => None,
    };
    let cams = Dataset::load_cameras_only(&a.data, &a.split)
        .with_context(|| format!("loading cameras of split {:?} of {}", a.split, a.data.display()))?;
    std::fs::create_dir_all(&a.out).with_context(|| format!("creating {}", a.out.display()))?;
    let opts = selvedge_surface::SurfaceOptions { lighting };
    if a.gpu && lighting.is_some() {
        eprintln!("note: a relit view renders on the CPU (the surface pipeline shades at the fitted lighting)");
    }
    let layout = selvedge_surface::MeshLayout::for_sheet(&baked, field.as_ref().map(|(_, f)| [f.nx(), f.ny()]));
    let gpu = if a.gpu && lighting.is_none() {
        use selvedge_display::gpu::{GpuBakedSheet, GpuContext, GpuDeformation, GpuSurfaceRenderer};
        match GpuContext::new() {
            Ok(ctx) => {
                let renderer = GpuSurfaceRenderer::new(&ctx)?;
                let sheet = GpuBakedSheet::upload(&ctx, &baked, &layout)?;
                let deformation = GpuDeformation::of_sheet(&ctx, &baked.rest, map.as_ref())?;
                Some((ctx, renderer, sheet, deformation))
            }
            Err(e) => {
                eprintln!("warning: {e}; rendering on the CPU instead");
                None
            }
        }
    } else {
        None
    };
    let mesh = selvedge_surface::SheetMesh::new(&baked, &layout, map.as_ref());
    let mut printed = Ok(());
    let done = selvedge_display::headless::render_frames(
        &cams.frames,
        &a.out,
        |camera| match &gpu {
            Some((ctx, renderer, sheet, deformation)) => Ok(renderer.render(ctx, sheet, deformation, camera)?),
            None => Ok(selvedge_surface::render_mesh(&baked, &mesh, camera, &opts)),
        },
        |v| {
            if a.json && printed.is_ok() {
                printed = print_json(v);
            }
        },
    )?;
    printed?;
    let summary = RenderSummary {
        views: done.views,
        seconds_per_view: done.seconds_per_view,
        samples_per_ray: 0.0,
        coarse_samples_per_ray: 0.0,
        renderer: gpu
            .as_ref()
            .map_or("surface (cpu)".to_string(), |g| format!("surface (gpu: {})", g.0.adapter().name)),
        deformed: None,
        hierarchical: None,
    };
    if a.json {
        print_json(&summary)?;
    } else {
        eprintln!(
            "rendered {} views of {} to {} on the {} ({:.3} s/view{})",
            summary.views,
            path.display(),
            a.out.display(),
            summary.renderer,
            summary.seconds_per_view,
            if map.is_some() { ", deformed" } else { "" }
        );
    }
    Ok(summary)
}
