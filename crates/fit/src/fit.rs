//! The descent: Adam on the basis parameters, each step on a fresh importance-weighted
//! batch of observed pixels ([`FitViews::batch`]), the gradient through the deformed
//! renderer ([`NerfModel::photometric_gradient`]) pulled back by the basis, plus its
//! prior. The step size decays by half over the budget (cosine), so the last steps
//! average out the batch noise. Stops at the step or time budget, whichever comes first.

use rand::SeedableRng;
use rand_pcg::Pcg64;
use selvedge_core::deform::RestSheet;
use selvedge_core::model::NerfModel;
use selvedge_types::scene::DisplacementField;
use selvedge_types::Clock;

use crate::basis::Basis;
use crate::views::FitViews;
use crate::FitError;

/// How long and how a fit runs.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FitOptions {
    /// Most descent steps.
    pub iterations: usize,
    /// Wall-clock budget, seconds.
    pub seconds: f64,
    /// Pixels per step.
    pub batch: usize,
    /// Learning-rate factor on the basis's step sizes.
    pub learning_rate: f64,
    /// Seed of the pixel draws.
    pub seed: u64,
    /// Pixels in the fixed sample the initial and final losses are measured on (every
    /// k-th pixel of the views, unweighted).
    pub report_pixels: usize,
}

impl Default for FitOptions {
    fn default() -> Self {
        FitOptions { iterations: 400, seconds: 240.0, batch: 4096, learning_rate: 1.0, seed: 0, report_pixels: 20_000 }
    }
}

/// Where a fit stands, for a progress bar.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FitProgress {
    /// Steps done.
    pub iteration: usize,
    /// Most steps.
    pub iterations: usize,
    /// The batch loss of the last step (photometric + prior).
    pub loss: f64,
}

/// What a fit found.
#[derive(Debug, Clone)]
pub struct FitOutcome {
    /// The fitted parameters.
    pub params: Vec<f64>,
    /// The field they make.
    pub field: DisplacementField,
    /// Photometric loss on the fixed report sample at the start.
    pub loss_initial: f64,
    /// ... and at the end.
    pub loss_final: f64,
    /// Batch loss per step.
    pub trace: Vec<f64>,
    /// Steps taken.
    pub iterations: usize,
    /// Wall-clock seconds.
    pub seconds: f64,
}

/// Fits `basis`'s parameters so that `model`, deformed by the field they make over
/// `rest`, renders `views` (module docs); the time budget is read from `clock`.
#[allow(clippy::too_many_arguments)]
pub fn fit_deformation(
    clock: &dyn Clock,
    model: &NerfModel,
    rest: &RestSheet,
    views: &FitViews,
    basis: &dyn Basis,
    options: &FitOptions,
    mut progress: impl FnMut(FitProgress),
) -> Result<FitOutcome, FitError> {
    let start = clock.now();
    let elapsed = || clock.now().seconds_since(start);
    let mut rng = Pcg64::seed_from_u64(options.seed);
    let report = views.every(views.len().div_ceil(options.report_pixels.max(1)));
    let loss_of = |params: &[f64]| -> Result<f64, FitError> {
        let field = basis.field(params)?;
        let map = rest.deform(&field, "the fitted field")?;
        let sampler = model.deformed_sampler(&map);
        Ok(model.photometric_gradient(&sampler, &report).loss)
    };
    let mut params = basis.initial();
    basis.project(&mut params);
    let loss_initial = loss_of(&params)?;
    let steps = basis.step_sizes();
    let n = params.len();
    let (mut m, mut v) = (vec![0.0; n], vec![0.0; n]);
    let (b1, b2, eps) = (0.9f64, 0.999f64, 1e-12f64);
    let mut trace = Vec::new();
    let mut it = 0;
    while it < options.iterations && elapsed() < options.seconds {
        let batch = views.batch(&mut rng, options.batch);
        let field = basis.field(&params)?;
        let map = rest.deform(&field, "the fitted field")?;
        let sampler = model.deformed_sampler(&map);
        let pg = model.photometric_gradient(&sampler, &batch);
        let mut g = basis.pullback(&params, &pg.gradient)?;
        let prior = basis.prior(&params, &mut g);
        let loss = pg.loss + prior;
        trace.push(loss);
        // Cosine decay to half the rate over whichever budget ends first.
        let done =
            (it as f64 / options.iterations.max(1) as f64).max(elapsed() / options.seconds.max(1e-9)).clamp(0.0, 1.0);
        let rate = options.learning_rate * (0.75 + 0.25 * (std::f64::consts::PI * done).cos());
        let t = (it + 1) as i32;
        let (c1, c2) = (1.0 - b1.powi(t), 1.0 - b2.powi(t));
        for k in 0..n {
            if !g[k].is_finite() {
                continue;
            }
            m[k] = b1 * m[k] + (1.0 - b1) * g[k];
            v[k] = b2 * v[k] + (1.0 - b2) * g[k] * g[k];
            let step = (m[k] / c1) / ((v[k] / c2).sqrt() + eps);
            params[k] -= rate * steps[k] * step;
        }
        basis.project(&mut params);
        it += 1;
        progress(FitProgress { iteration: it, iterations: options.iterations, loss });
    }
    let loss_final = loss_of(&params)?;
    let field = basis.field(&params)?;
    Ok(FitOutcome { params, field, loss_initial, loss_final, trace, iterations: it, seconds: elapsed() })
}
