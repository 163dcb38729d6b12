//! `selvedge render`: every view of a split rendered with a trained model, written as
//! `<name>.png` (RGBA, straight alpha).

use crate::output::print_json;
use anyhow::{Context, Result};
use clap::Args;
use selvedge_core::checkpoint;
use selvedge_core::dataset::Dataset;
use selvedge_core::render::RenderOptions;
use selvedge_display::headless::save_view;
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
    /// Print one JSON line per view and a summary.
    #[arg(long)]
    pub json: bool,
}

/// What a render run did.
#[derive(Debug, serde::Serialize)]
pub struct RenderSummary {
    /// Views written.
    pub views: usize,
    /// Mean seconds per view.
    pub seconds_per_view: f64,
    /// Mean density samples per ray.
    pub samples_per_ray: f64,
}

/// Runs the command.
pub fn run(a: RenderArgs) -> Result<RenderSummary> {
    let model = checkpoint::load(&a.model)?;
    let cams = Dataset::load_cameras_only(&a.data, &a.split)
        .with_context(|| format!("loading cameras of split {:?} of {}", a.split, a.data.display()))?;
    std::fs::create_dir_all(&a.out).with_context(|| format!("creating {}", a.out.display()))?;
    let clock = MonotonicClock::new();
    let opts = RenderOptions::default();
    let mut spr = 0.0;
    for f in &cams.frames {
        let t0 = clock.now();
        let view = model.render_view(&f.camera, &opts);
        let secs = clock.now().seconds_since(t0);
        let path = a.out.join(format!("{}.png", f.name));
        save_view(&view, &path)?;
        spr += view.samples_per_ray();
        if a.json {
            print_json(
                &serde_json::json!({"name": f.name, "path": path, "seconds": secs, "samples_per_ray": view.samples_per_ray()}),
            )?;
        }
    }
    let n = cams.frames.len().max(1) as f64;
    let summary = RenderSummary {
        views: cams.frames.len(),
        seconds_per_view: clock.now().as_secs_f64() / n,
        samples_per_ray: spr / n,
    };
    if a.json {
        print_json(&summary)?;
    } else {
        eprintln!(
            "rendered {} views to {} ({:.3} s/view, {:.1} samples/ray)",
            summary.views,
            a.out.display(),
            summary.seconds_per_view,
            summary.samples_per_ray
        );
    }
    Ok(summary)
}
