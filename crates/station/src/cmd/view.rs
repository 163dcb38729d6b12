//! `selvedge view`: the station window — a trained model rendered on the GPU through the
//! ray cache and shown in a winit window (512×512 by default, resizable, `--fullscreen`),
//! starting at a dataset camera; drag or the arrow keys orbit, the wheel or +/− zoom, R
//! resets. `--displacement FIELD.csv` shows the fabric deformed by a physics field.
//! `--orbit` / `--zoom` move the camera by themselves every frame. With
//! `--frames N` it closes after N frames, saving the last one with `--screenshot`.
//! `--renderer surface --surface SHEET` shows the baked surface instead (`selvedge bake`).

use std::path::PathBuf;

use anyhow::{bail, Context, Result};
use clap::Args;
use selvedge_core::checkpoint;
use selvedge_core::dataset::Dataset;
use selvedge_core::render::RenderOptions;
use selvedge_display::gpu::GpuContext;
use selvedge_display::window::{show, show_surface, Motion, WindowOptions};

use crate::output::{parse_background, print_json};

/// Arguments of `selvedge view`.
#[derive(Args, Debug, Clone)]
pub struct ViewArgs {
    /// Trained model (safetensors); not needed with --renderer surface.
    #[arg(long)]
    model: Option<PathBuf>,
    /// What draws the view: the radiance field through the ray cache, or its baked
    /// surface (`selvedge bake`; give it with --surface) on the render pipeline.
    #[arg(long, value_enum, default_value_t = super::render::RendererArg::Nerf)]
    renderer: super::render::RendererArg,
    /// The baked sheet the surface renderer draws.
    #[arg(long, value_name = "SHEET.safetensors")]
    surface: Option<PathBuf>,
    /// Dataset folder whose camera to show.
    #[arg(long)]
    data: PathBuf,
    /// Split the camera comes from.
    #[arg(long, default_value = "test")]
    split: String,
    /// Index of the camera in the split.
    #[arg(long, default_value_t = 0)]
    view: usize,
    /// Window and image size in pixels (the camera is rescaled to it).
    #[arg(long, default_value_t = 512)]
    size: u32,
    /// Borderless fullscreen.
    #[arg(long)]
    fullscreen: bool,
    /// Close after this many frames.
    #[arg(long)]
    frames: Option<u32>,
    /// Save the last presented frame as a PNG (with --frames).
    #[arg(long)]
    screenshot: Option<PathBuf>,
    /// Show the fabric deformed by this displacement field (DESIGN §8 CSV; the sheet comes
    /// from DATA/scene.toml).
    #[arg(long)]
    displacement: Option<PathBuf>,
    /// Orbit the camera by this many degrees per frame (a scripted visit).
    #[arg(long, default_value_t = 0.0, allow_hyphen_values = true)]
    orbit: f32,
    /// Zoom by this factor per frame (1: none).
    #[arg(long, default_value_t = 1.0)]
    zoom: f32,
    /// Background: white, black or r,g,b.
    #[arg(long, default_value = "white")]
    background: String,
    /// Print a JSON summary.
    #[arg(long)]
    json: bool,
}

/// Runs the command.
pub fn run(a: ViewArgs) -> Result<()> {
    if a.size == 0 || a.size > 8192 {
        bail!("--size {}: must be 1..=8192", a.size);
    }
    if a.screenshot.is_some() && a.frames.is_none() {
        bail!("--screenshot needs --frames N (the frame to save is the last one)");
    }
    if !(a.orbit.is_finite() && a.orbit.abs() <= 90.0) {
        bail!("--orbit {}: degrees per frame, within ±90", a.orbit);
    }
    if !(a.zoom.is_finite() && (0.5..=2.0).contains(&a.zoom)) {
        bail!("--zoom {}: a factor per frame within 0.5..=2", a.zoom);
    }
    let cams = Dataset::load_cameras_only(&a.data, &a.split)
        .with_context(|| format!("loading cameras of split {:?} of {}", a.split, a.data.display()))?;
    let Some(frame) = cams.frames.get(a.view) else {
        bail!("--view {}: split {:?} of {} has {} cameras", a.view, a.split, a.data.display(), cams.frames.len());
    };
    let camera = frame.camera.resized(a.size, a.size);
    let ctx = GpuContext::new()?;
    let opts = WindowOptions {
        size: [a.size, a.size],
        fullscreen: a.fullscreen,
        frames: a.frames,
        screenshot: a.screenshot.clone(),
        background: parse_background(&a.background)?,
        title: format!("Selvedge — {}", frame.name),
        motion: Motion { orbit_deg: a.orbit, zoom: a.zoom },
    };
    let report = if a.renderer == super::render::RendererArg::Surface {
        let Some(path) = &a.surface else {
            bail!("--renderer surface needs --surface SHEET.safetensors (make one with `selvedge bake`)");
        };
        if !a.size.is_multiple_of(16) {
            bail!("--size {}: the surface window needs a multiple of 16", a.size);
        }
        let sheet = selvedge_surface::file::load(path)?;
        let field = match &a.displacement {
            Some(p) => {
                let f = selvedge_types::scene::DisplacementField::load(p)?;
                let spec = sheet.rest.sheet();
                f.check_extent(spec.width_m, spec.height_m, &p.display().to_string())?;
                Some((p.display().to_string(), f))
            }
            None => None,
        };
        let map = match &field {
            Some((origin, f)) => Some(sheet.rest.deform(f, origin)?),
            None => None,
        };
        show_surface(&ctx, &sheet, map.as_ref(), &camera, &opts)?
    } else {
        let Some(model_path) = &a.model else { bail!("--model MODEL is needed to view the radiance field") };
        let model = checkpoint::load(model_path)?;
        let deformation = match &a.displacement {
            Some(p) => {
                let (rest, field) = selvedge_core::deform::RestSheet::with_field(&a.data, p)?;
                Some((p.display().to_string(), (model.fit_band(&rest).0, field)))
            }
            None => None,
        };
        let map = match &deformation {
            Some((origin, (rest, field))) => Some(rest.deform(field, origin)?),
            None => None,
        };
        let sampler = map.as_ref().map(|m| model.deformed_sampler(m));
        show(&ctx, &model, &camera, &RenderOptions::default(), &opts, sampler.as_ref())?
    };
    if a.json {
        print_json(&serde_json::json!({"adapter": ctx.adapter(), "view": frame.name, "report": report}))?;
    } else {
        eprintln!(
            "presented {} frames on {} ({}); rendered {} at {:.1} ± {:.1} ms (pixels reused {}, repaired {}, re-marched {})",
            report.frames,
            ctx.adapter().name,
            report.format,
            report.rendered,
            report.render_ms.0,
            report.render_ms.1,
            report.pixels[0],
            report.pixels[1],
            report.pixels[2]
        );
    }
    Ok(())
}
