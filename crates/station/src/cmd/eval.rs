//! `selvedge eval`: PSNR, SSIM and LPIPS of rendered views against a split's images, or
//! of two folders of same-named PNGs.

use crate::output::{parse_background, print_eval, print_json, print_moved};
use anyhow::{Context, Result};
use clap::Args;
use selvedge_core::dataset::Dataset;
use selvedge_core::metrics::{
    default_weights_path, evaluate_folders, evaluate_moved, evaluate_split, EvalReport, Lpips, MOVED_THRESHOLD,
};
use std::path::PathBuf;

/// Arguments of `selvedge eval`.
#[derive(Args, Debug, Clone)]
#[command(group = clap::ArgGroup::new("truth").required(true).args(["data", "gt"]))]
pub struct EvalArgs {
    /// Dataset folder (with transforms_<split>.json) whose split is the ground truth.
    #[arg(long)]
    pub data: Option<PathBuf>,
    /// Split to score (with --data).
    #[arg(long, default_value = "test")]
    pub split: String,
    /// Folder of ground-truth PNGs instead of a dataset: each is scored against the
    /// prediction of the same file name.
    #[arg(long)]
    pub gt: Option<PathBuf>,
    /// Folder of predictions, <name>.png per view.
    #[arg(long)]
    pub pred: PathBuf,
    /// Background both images are composited on: white, black or r,g,b.
    #[arg(long, default_value = "white")]
    pub background: String,
    /// Print the report as one JSON document.
    #[arg(long)]
    pub json: bool,
    /// With --data: also score the moved region, the pixels whose ground truth differs
    /// from this split's view of the same name (the same cameras at rest) by more than
    /// 0.02; the JSON gains a "moved" object.
    #[arg(long, value_name = "REST_SPLIT", requires = "data")]
    pub moved_against: Option<String>,
    /// LPIPS weights (safetensors from `cargo xtask fetch-lpips`); default
    /// $SELVEDGE_LPIPS_WEIGHTS, else ~/.local/share/selvedge/lpips/alexnet-v0.1.safetensors.
    #[arg(long, value_name = "FILE")]
    pub lpips_weights: Option<PathBuf>,
    /// Score PSNR and SSIM only ("lpips" is then null).
    #[arg(long, conflicts_with = "lpips_weights")]
    pub no_lpips: bool,
}

/// Runs the command and returns the report.
pub fn run(a: EvalArgs) -> Result<EvalReport> {
    let bg = parse_background(&a.background)?;
    let lpips = match (a.no_lpips, &a.lpips_weights) {
        (true, _) => None,
        (false, path) => Some(
            Lpips::load(&path.clone().unwrap_or_else(default_weights_path))
                .context("LPIPS is part of the report; give --no-lpips to score PSNR and SSIM only")?,
        ),
    };
    let lpips = lpips.as_ref();
    let mut moved = None;
    let report = match (&a.data, &a.gt) {
        (Some(dir), _) => {
            let data = Dataset::load(dir, &a.split)
                .with_context(|| format!("loading split {:?} of {}", a.split, dir.display()))?;
            if let Some(rest) = &a.moved_against {
                let rest = Dataset::load(dir, rest)
                    .with_context(|| format!("loading the rest split {rest:?} of {}", dir.display()))?;
                moved = Some(evaluate_moved(&data, &rest, &a.pred, bg, MOVED_THRESHOLD)?);
            }
            evaluate_split(&data, &a.pred, bg, lpips)?
        }
        (None, Some(gt)) => evaluate_folders(gt, &a.pred, bg, lpips)?,
        (None, None) => anyhow::bail!("give --data DIR (a dataset split) or --gt DIR (a folder of PNGs)"),
    };
    if a.json {
        let mut v = serde_json::to_value(&report)?;
        if let (Some(m), Some(obj)) = (&moved, v.as_object_mut()) {
            obj.insert("moved".into(), serde_json::to_value(m)?);
        }
        print_json(&v)?;
    } else {
        print_eval(&report);
        if let Some(m) = &moved {
            print_moved(m);
        }
    }
    Ok(report)
}
