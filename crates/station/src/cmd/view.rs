//! `selvedge view`: the station window — a trained model rendered on the GPU through the
//! ray cache and shown in a winit window (512×512 by default, resizable, `--fullscreen`),
//! starting at a dataset camera; drag or the arrow keys orbit, the wheel or +/− zoom, R
//! resets. `--displacement FIELD.csv` shows the fabric deformed by a physics field.
//! `--orbit` / `--zoom` move the camera by themselves every frame. With
//! `--frames N` it closes after N frames, saving the last one with `--screenshot`.

use std::path::PathBuf;

use anyhow::{bail, Context, Result};
use clap::Args;
use selvedge_core::checkpoint;
use selvedge_core::dataset::Dataset;
use selvedge_core::render::RenderOptions;
use selvedge_display::gpu::GpuContext;
use selvedge_display::window::{show, Motion, WindowOptions};

use crate::output::{parse_background, print_json};

/// Arguments of `selvedge view`.
#[derive(Args, Debug, Clone)]
pub struct ViewArgs {
    /// Trained model (safetensors).
    #[arg(long)]
    model: PathBuf,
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
    let model = checkpoint::load(&a.model)?;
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
    let report = show(&ctx, &model, &camera, &RenderOptions::default(), &opts, sampler.as_ref())?;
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
