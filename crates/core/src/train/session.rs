//! A training run within a budget: steps the [`Trainer`] until a step count or a time
//! budget is spent, scores a held-out view now and then (its time not counted against
//! the budget), and reports progress to the caller as it goes.

use selvedge_types::camera::Camera;
use selvedge_types::Clock;

use super::trainer::{StepStats, Trainer};
use crate::metrics::psnr;
use crate::render::RenderOptions;
use crate::rgba::RgbaImage;

/// How long to train.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Budget {
    /// Seconds of training (held-out scoring excluded).
    Seconds(f64),
    /// A number of steps.
    Steps(u32),
}

/// A view not trained on, scored during training.
#[derive(Debug, Clone)]
pub struct Holdout {
    /// Its camera.
    pub camera: Camera,
    /// Its image.
    pub truth: RgbaImage,
    /// Seconds of training between two scorings.
    pub every_s: f64,
}

/// One point of the held-out curve.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct CurvePoint {
    /// Training seconds so far.
    pub seconds: f64,
    /// Steps so far.
    pub step: u32,
    /// PSNR of the held-out view, dB (on white).
    pub holdout_psnr_db: f64,
}

/// What a run reports while it goes.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum TrainEvent {
    /// A step was taken.
    Step {
        /// The step's own figures.
        stats: StepStats,
        /// Fraction of the budget spent.
        progress: f64,
        /// Training seconds so far.
        seconds: f64,
        /// PSNR of a running mean of the batches' squared error, dB.
        train_psnr_db: f64,
        /// Network samples per second so far.
        samples_per_second: f64,
        /// Rays per second so far.
        rays_per_second: f64,
    },
    /// The held-out view was scored.
    Holdout(CurvePoint),
}

/// What a run did.
#[derive(Debug, Clone, PartialEq)]
pub struct TrainOutcome {
    /// Steps taken.
    pub steps: u32,
    /// Training seconds (held-out scoring excluded).
    pub seconds: f64,
    /// Rays, network samples and marched samples over the run.
    pub rays: u64,
    /// Network samples (forward + backward).
    pub samples: u64,
    /// Samples that took the density-only pass.
    pub marched: u64,
    /// Loss of the last step.
    pub loss: f32,
    /// The held-out curve, the final score last.
    pub curve: Vec<CurvePoint>,
    /// The held-out PSNR of the trained model (`None` without a held-out view).
    pub holdout_psnr_db: Option<f64>,
}

/// Trains with `trainer` until `budget` is spent, timed by `clock`, scoring `holdout`
/// every `holdout.every_s` training seconds and once at the end; `observe` sees every
/// step and every score. The same seed and thread count give the same model for a step
/// budget.
pub fn train_within(
    trainer: &mut Trainer<'_>,
    budget: Budget,
    holdout: Option<&Holdout>,
    clock: &dyn Clock,
    mut observe: impl FnMut(&TrainEvent),
) -> TrainOutcome {
    let start = clock.now();
    let mut scoring = 0.0; // seconds spent on held-out views, not counted as training
    let mut last_score = 0.0;
    let mut out = TrainOutcome {
        steps: 0,
        seconds: 0.0,
        rays: 0,
        samples: 0,
        marched: 0,
        loss: 0.0,
        curve: Vec::new(),
        holdout_psnr_db: None,
    };
    let mut ema_mse: Option<f32> = None;
    let elapsed = |scoring: f64| clock.now().seconds_since(start) - scoring;
    loop {
        let progress = match budget {
            Budget::Seconds(s) => elapsed(scoring) / s,
            Budget::Steps(n) => trainer.steps() as f64 / n.max(1) as f64,
        };
        if progress >= 1.0 {
            break;
        }
        let stats = trainer.step(progress as f32);
        out.rays += stats.rays as u64;
        out.samples += stats.samples as u64;
        out.marched += stats.marched as u64;
        out.loss = stats.loss;
        let mse = ema_mse.map_or(stats.mse, |e| 0.95 * e + 0.05 * stats.mse);
        ema_mse = Some(mse);
        let seconds = elapsed(scoring);
        observe(&TrainEvent::Step {
            stats,
            progress,
            seconds,
            train_psnr_db: -10.0 * (mse.max(1e-12) as f64).log10(),
            samples_per_second: out.samples as f64 / seconds.max(1e-9),
            rays_per_second: out.rays as f64 / seconds.max(1e-9),
        });
        if let Some(h) = holdout.filter(|h| seconds - last_score >= h.every_s) {
            let t0 = clock.now();
            if let Some(p) = holdout_psnr(trainer, h) {
                let point = CurvePoint { seconds, step: stats.step, holdout_psnr_db: p };
                out.curve.push(point);
                observe(&TrainEvent::Holdout(point));
            }
            scoring += clock.now().seconds_since(t0);
            last_score = seconds;
        }
    }
    out.seconds = elapsed(scoring);
    out.steps = trainer.steps();
    out.holdout_psnr_db = holdout.and_then(|h| holdout_psnr(trainer, h));
    if let Some(p) = out.holdout_psnr_db {
        out.curve.push(CurvePoint { seconds: out.seconds, step: out.steps, holdout_psnr_db: p });
    }
    out
}

/// PSNR of the model's render of the held-out view, both on white.
fn holdout_psnr(trainer: &Trainer<'_>, h: &Holdout) -> Option<f64> {
    let v = trainer.model().render_view(&h.camera, &RenderOptions::default());
    let img = RgbaImage::from_rgba_f32(v.width, v.height, &v.rgba).ok()?;
    psnr(&h.truth.composite([1.0; 3]), &img.composite([1.0; 3])).ok()
}
