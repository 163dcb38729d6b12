//! `selvedge bake`: a trained model baked onto its sheet's surface (selvedge-surface):
//! textures over the material coordinates that the surface renderer draws deformed,
//! written as a safetensors file.

use crate::output::print_json;
use anyhow::{bail, Context, Result};
use clap::Args;
use selvedge_core::checkpoint;
use selvedge_core::dataset::Dataset;
use selvedge_core::deform::RestSheet;
use selvedge_surface::{bake_sheet, file, BakeOptions};
use selvedge_types::{Clock, MonotonicClock};
use std::path::PathBuf;

/// Arguments of `selvedge bake`.
#[derive(Args, Debug, Clone)]
pub struct BakeArgs {
    /// Trained model (safetensors).
    #[arg(long)]
    pub model: PathBuf,
    /// The dataset it was trained on: its scene.toml says where the sheet is, its
    /// training cameras which directions to fit.
    #[arg(long)]
    pub data: PathBuf,
    /// The baked sheet to write (safetensors).
    #[arg(long, value_name = "SHEET.safetensors")]
    pub out: PathBuf,
    /// Texel nodes per metre of fabric (default: three per pixel footprint of the closest
    /// training camera).
    #[arg(long)]
    pub texels_per_m: Option<f64>,
    /// Spherical-harmonic degree of the view-dependent colour, 0..=3.
    #[arg(long, default_value_t = BakeOptions::default().sh_degree)]
    pub sh_degree: u32,
    /// Most training cameras whose directions are fitted per texel (evenly chosen).
    #[arg(long, default_value_t = BakeOptions::default().max_views)]
    pub max_views: usize,
    /// Print the summary as JSON.
    #[arg(long)]
    pub json: bool,
}

/// What a bake did.
#[derive(Debug, serde::Serialize)]
pub struct BakeSummary {
    /// The file written.
    pub out: PathBuf,
    /// Its size, bytes.
    pub bytes: u64,
    /// Texel nodes along s and t.
    pub nodes: [usize; 2],
    /// SH degree of the colour.
    pub sh_degree: u32,
    /// Training directions fitted per texel.
    pub views: usize,
    /// NeRF rays rendered.
    pub rays: u64,
    /// Fraction of texels that hold fabric.
    pub fabric_fraction: f64,
    /// Opacity-weighted RMS of the colour fit against the NeRF's segments.
    pub fit_rms: f64,
    /// The band the bake used (the measured one where the density is wider than declared).
    pub band_m: f64,
    /// Seconds the bake took (loading excluded).
    pub seconds: f64,
}

/// Runs the command.
pub fn run(a: BakeArgs) -> Result<BakeSummary> {
    let model = checkpoint::load(&a.model)?;
    let scene = a.data.join("scene.toml");
    if !scene.is_file() {
        bail!(
            "{}: not found; bake needs the sheet the model shows (a dataset made by `selvedge scene`, \
             or write one from `selvedge physics fit-sheet`)",
            scene.display()
        );
    }
    let (_, rest) = RestSheet::from_scene_file(&scene)?;
    let cams = Dataset::load_cameras_only(&a.data, "train")
        .with_context(|| format!("loading the training cameras of {}", a.data.display()))?;
    let cameras: Vec<_> = cams.frames.iter().map(|f| f.camera).collect();
    let clock = MonotonicClock::new();
    let start = clock.now();
    let (rest, band) = model.fit_band(&rest);
    let opts = BakeOptions {
        texels_per_m: a.texels_per_m,
        sh_degree: a.sh_degree,
        max_views: a.max_views,
        ..BakeOptions::default()
    };
    let (baked, report) = bake_sheet(&model, &rest, &cameras, &opts)?;
    let seconds = clock.now().seconds_since(start);
    let extra =
        [("model".to_string(), a.model.display().to_string()), ("seconds".to_string(), format!("{seconds:.3}"))];
    file::save(&baked, &a.out, &extra)?;
    let bytes = std::fs::metadata(&a.out).map(|m| m.len()).unwrap_or(0);
    let summary = BakeSummary {
        out: a.out.clone(),
        bytes,
        nodes: report.nodes,
        sh_degree: a.sh_degree,
        views: report.views,
        rays: report.rays,
        fabric_fraction: report.fabric_fraction,
        fit_rms: report.fit_rms,
        band_m: band.band_m(),
        seconds,
    };
    if a.json {
        print_json(&summary)?;
    } else {
        eprintln!(
            "baked {} onto {}×{} texels (SH degree {}, {} directions, band {:.3} m) in {:.1} s: {} ({:.1} MB), fit RMS {:.4}",
            a.model.display(),
            summary.nodes[0],
            summary.nodes[1],
            summary.sh_degree,
            summary.views,
            summary.band_m,
            seconds,
            a.out.display(),
            bytes as f64 / 1e6,
            summary.fit_rms
        );
    }
    Ok(summary)
}
