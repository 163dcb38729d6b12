//! `selvedge train`: fits a model to a dataset's training split within a step or time
//! budget, reporting loss, throughput and held-out PSNR as it goes.

use crate::output::print_json;
use anyhow::{bail, Context, Result};
use clap::Args;
use indicatif::{ProgressBar, ProgressStyle};
use selvedge_core::appearance::{fit_dataset_lighting, DatasetLightingError, LightingFit, LightingFitOptions};
use selvedge_core::checkpoint;
use selvedge_core::dataset::Dataset;
use selvedge_core::model::NerfModel;
use selvedge_core::train::{train_within, Budget, CurvePoint, TrainEvent, Trainer, TrainingSetup};
use selvedge_core::TrainConfig;
use selvedge_types::MonotonicClock;
use std::path::PathBuf;

/// Arguments of `selvedge train`.
#[derive(Args, Debug, Clone)]
pub struct TrainArgs {
    /// Dataset folder (transforms_train.json, images).
    #[arg(long)]
    pub data: PathBuf,
    /// Where to write the model (safetensors).
    #[arg(long)]
    pub out: PathBuf,
    /// Training budget in wall-clock seconds.
    #[arg(long, conflicts_with = "steps")]
    pub seconds: Option<f64>,
    /// Training budget in optimiser steps.
    #[arg(long)]
    pub steps: Option<u32>,
    /// Random seed (with the same thread count, the same seed gives the same model).
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Held-out split for progress PSNR (skipped when the dataset has none).
    #[arg(long, default_value = "test")]
    pub holdout: String,
    /// Seconds between held-out evaluations.
    #[arg(long, default_value_t = 30.0)]
    pub eval_every: f64,
    /// Appearance: `lit` (albedo × a lighting fitted over the sheet of the dataset's
    /// scene.toml, so deformed views are shaded anew) or `radiance` (one colour per
    /// point; the rest shading moves with the texture). Default: `lit` when the dataset
    /// has a scene.toml, else `radiance`.
    #[arg(long, value_enum)]
    pub appearance: Option<AppearanceArg>,
    /// Hash-table entries per level as log2 (default 17): a smaller model, e.g. for the
    /// report's model-size curve.
    #[arg(long, value_parser = clap::value_parser!(u32).range(8..=24))]
    pub log2_table_size: Option<u32>,
    /// Hash-grid levels (default 8), from the base resolution to the finest.
    #[arg(long, value_parser = clap::value_parser!(u32).range(1..=24))]
    pub levels: Option<u32>,
    /// Occupancy-grid cells per axis (default 128).
    #[arg(long, value_parser = clap::value_parser!(u32).range(8..=1024))]
    pub occupancy_resolution: Option<u32>,
    /// Print JSON lines (progress, then a summary) instead of a progress bar.
    #[arg(long)]
    pub json: bool,
}

/// `--appearance` (see [`selvedge_core::appearance::Appearance`]).
#[derive(clap::ValueEnum, Debug, Clone, Copy, PartialEq, Eq)]
pub enum AppearanceArg {
    /// Albedo × fitted lighting.
    Lit,
    /// One view-dependent colour.
    Radiance,
}

/// The lighting for `data` as `wanted` asks: fitted for `lit`, none for `radiance`, and
/// for no choice fitted when the dataset has a scene.toml (else, or when the views do not
/// show enough of the sheet to fit it, none, with a note).
pub fn dataset_lighting(data: &Dataset, wanted: Option<AppearanceArg>) -> Result<Option<LightingFit>> {
    let opts = LightingFitOptions::default();
    match wanted {
        Some(AppearanceArg::Radiance) => Ok(None),
        Some(AppearanceArg::Lit) => Ok(Some(fit_dataset_lighting(data, &opts)?)),
        None => match fit_dataset_lighting(data, &opts) {
            Ok(f) => Ok(Some(f)),
            Err(DatasetLightingError::MissingScene(p)) => {
                eprintln!(
                    "note: {} not found: training the radiance appearance (deformed views keep the rest shading)",
                    p.display()
                );
                Ok(None)
            }
            Err(e @ DatasetLightingError::Fit { .. }) => {
                eprintln!("warning: {e}; training the radiance appearance (deformed views keep the rest shading)");
                Ok(None)
            }
            Err(e) => Err(e.into()),
        },
    }
}

/// What a training run did.
#[derive(Debug, Clone, serde::Serialize)]
pub struct TrainSummary {
    /// The model file written.
    pub model: PathBuf,
    /// Steps taken.
    pub steps: u32,
    /// Training seconds.
    pub seconds: f64,
    /// Rays per second.
    pub rays_per_second: f64,
    /// Network samples per second through the full forward + backward pass.
    pub samples_per_second: f64,
    /// Samples per second through the density-only early-termination pass (every marched
    /// sample takes it; those in front of the termination point then take the full pass).
    pub marched_per_second: f64,
    /// Trainable parameters.
    pub parameters: usize,
    /// Final running loss.
    pub loss: f32,
    /// Held-out PSNR at the end (first held-out view).
    pub holdout_psnr_db: Option<f64>,
    /// Held-out PSNR over time.
    pub curve: Vec<CurvePoint>,
    /// Peak resident memory of the process (Linux VmHWM), MiB.
    pub peak_rss_mib: Option<f64>,
    /// `lit` or `radiance`.
    pub appearance: &'static str,
    /// The lighting fit of a `lit` model.
    pub lighting_fit: Option<LightingFit>,
}

/// Peak resident set size of this process in MiB, from /proc/self/status (Linux only).
pub fn peak_rss_mib() -> Option<f64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = status.lines().find(|l| l.starts_with("VmHWM:"))?;
    let kb: f64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kb / 1024.0)
}

/// Runs the command.
pub fn run(a: TrainArgs) -> Result<TrainSummary> {
    let budget = match (a.seconds, a.steps) {
        (Some(s), _) if !(s > 0.0 && s.is_finite()) => bail!("--seconds {s}: must be a positive number"),
        (Some(s), _) => Budget::Seconds(s),
        (None, Some(n)) => Budget::Steps(n),
        (None, None) => bail!("give a budget: --seconds S or --steps N"),
    };
    let clock = MonotonicClock::new();
    let setup = TrainingSetup::load(&a.data, a.seed, &a.holdout, a.eval_every)?;
    if let Some(problem) = &setup.holdout_problem {
        eprintln!("warning: no held-out PSNR during training: {problem}");
    }
    let TrainingSetup { data, mut model, holdout, .. } = setup;
    if a.log2_table_size.is_some() || a.levels.is_some() || a.occupancy_resolution.is_some() {
        let mut config = model.config;
        config.grid.log2_table_size = a.log2_table_size.unwrap_or(config.grid.log2_table_size);
        config.grid.levels = a.levels.unwrap_or(config.grid.levels);
        config.occupancy_resolution = a.occupancy_resolution.unwrap_or(config.occupancy_resolution);
        model = NerfModel::new(config, model.aabb, a.seed);
    }
    let lighting_fit = dataset_lighting(&data, a.appearance)?;
    model.lighting = lighting_fit.map(|f| f.lighting);
    let parameters = model.field.parameter_count();
    let mut trainer = Trainer::new(model, &data, TrainConfig::default(), a.seed);
    let bar = if a.json {
        ProgressBar::hidden()
    } else {
        let b = ProgressBar::new(1000);
        b.set_style(
            ProgressStyle::with_template("{elapsed_precise} [{bar:30}] {percent:>3}% {msg}")
                .unwrap_or_else(|_| ProgressStyle::default_bar()),
        );
        b
    };
    let mut held_out = None;
    let mut printed = Ok(());
    let outcome = train_within(&mut trainer, budget, holdout.as_ref(), &clock, |event| match *event {
        TrainEvent::Holdout(point) => {
            held_out = Some(point.holdout_psnr_db);
            if a.json && printed.is_ok() {
                printed = print_json(&serde_json::json!({"event": "holdout", "seconds": point.seconds,
                    "step": point.step, "psnr_db": point.holdout_psnr_db}));
            }
        }
        TrainEvent::Step { stats: st, progress, seconds, train_psnr_db, samples_per_second, rays_per_second } => {
            if st.step % 10 != 0 {
                return;
            }
            let hold = held_out.map(|p| format!(" held-out {p:.2} dB")).unwrap_or_default();
            bar.set_position((progress * 1000.0) as u64);
            bar.set_message(format!(
                "step {} loss {:.5} train {:.2} dB{} | {:.2} M samples/s, {:.0} k rays/s, {:.1} spr, occ {:.1}%",
                st.step,
                st.loss,
                train_psnr_db,
                hold,
                samples_per_second / 1e6,
                rays_per_second / 1e3,
                st.samples as f64 / st.rays.max(1) as f64,
                st.occupied * 100.0
            ));
            if a.json && st.step % 100 == 0 && printed.is_ok() {
                printed = print_json(&serde_json::json!({
                    "event": "progress", "step": st.step, "seconds": seconds, "loss": st.loss,
                    "train_psnr_db": train_psnr_db, "samples_per_second": samples_per_second, "lr": st.lr
                }));
            }
        }
    });
    printed?;
    bar.finish_and_clear();
    let model = trainer.model();
    let seconds = outcome.seconds;
    let final_psnr = outcome.holdout_psnr_db;
    let summary = TrainSummary {
        model: a.out.clone(),
        steps: outcome.steps,
        seconds,
        rays_per_second: outcome.rays as f64 / seconds.max(1e-9),
        samples_per_second: outcome.samples as f64 / seconds.max(1e-9),
        marched_per_second: outcome.marched as f64 / seconds.max(1e-9),
        parameters,
        loss: outcome.loss,
        holdout_psnr_db: final_psnr,
        curve: outcome.curve,
        peak_rss_mib: peak_rss_mib(),
        appearance: if lighting_fit.is_some() { "lit" } else { "radiance" },
        lighting_fit,
    };
    if let Some(parent) = a.out.parent().filter(|p| !p.as_os_str().is_empty()) {
        std::fs::create_dir_all(parent).with_context(|| format!("creating {}", parent.display()))?;
    }
    let extra = vec![
        ("training".to_string(), serde_json::to_string(&summary)?),
        ("dataset".to_string(), data.dir.display().to_string()),
    ];
    checkpoint::save(model, &a.out, &extra)?;
    if a.json {
        print_json(&summary)?;
    } else {
        eprintln!(
            "trained {} steps in {:.1} s ({:.2} M samples/s, {:.0} k rays/s, {} parameters){}; {}; wrote {}",
            summary.steps,
            summary.seconds,
            summary.samples_per_second / 1e6,
            summary.rays_per_second / 1e3,
            summary.parameters,
            final_psnr.map(|p| format!(", held-out PSNR {p:.2} dB")).unwrap_or_default(),
            match &summary.lighting_fit {
                Some(f) => format!(
                    "lit: lighting fitted over {} sheet points (rest normals within {:.0}°)",
                    f.points[0] + f.points[1],
                    f.normal_spread_deg
                ),
                None => "radiance appearance".to_string(),
            },
            a.out.display()
        );
    }
    Ok(summary)
}
