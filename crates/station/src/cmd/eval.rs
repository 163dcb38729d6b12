//! `selvedge eval`: PSNR and SSIM of rendered views against a split's images.

use crate::output::{parse_background, print_json};
use anyhow::{Context, Result};
use clap::Args;
use selvedge_core::dataset::Dataset;
use selvedge_core::metrics::{evaluate_split, EvalReport};
use std::path::PathBuf;

/// Arguments of `selvedge eval`.
#[derive(Args, Debug, Clone)]
pub struct EvalArgs {
    /// Dataset folder (with transforms_<split>.json).
    #[arg(long)]
    pub data: PathBuf,
    /// Split to score.
    #[arg(long, default_value = "test")]
    pub split: String,
    /// Folder of predictions, <name>.png per view.
    #[arg(long)]
    pub pred: PathBuf,
    /// Background both images are composited on: white, black or r,g,b.
    #[arg(long, default_value = "white")]
    pub background: String,
    /// Print the report as one JSON document.
    #[arg(long)]
    pub json: bool,
}

/// Runs the command and returns the report.
pub fn run(a: EvalArgs) -> Result<EvalReport> {
    let bg = parse_background(&a.background)?;
    let data = Dataset::load(&a.data, &a.split)
        .with_context(|| format!("loading split {:?} of {}", a.split, a.data.display()))?;
    let report = evaluate_split(&data, &a.pred, bg)?;
    if a.json {
        print_json(&report)?;
    } else {
        for v in &report.views {
            println!("{:<24} PSNR {:6.2} dB  SSIM {:.4}", v.name, v.psnr_db, v.ssim);
        }
        println!("mean over {} views: PSNR {:.2} dB, SSIM {:.4}", report.views.len(), report.psnr_db, report.ssim);
    }
    Ok(report)
}
