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
    /// Photometric loss on the fixed report sample with the sheet at rest (no
    /// deformation): what there is to explain.
    pub loss_at_rest: f64,
    /// ... at the start.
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

impl FitOutcome {
    /// The fraction of the rest sheet's loss the fit removed, 1 − L_final / L_rest (≤ 0
    /// when the fitted field explains the views no better than no deformation at all).
    pub fn explained(&self) -> f64 {
        if self.loss_at_rest > 0.0 {
            1.0 - self.loss_final / self.loss_at_rest
        } else {
            0.0
        }
    }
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
    progress: impl FnMut(FitProgress),
) -> Result<FitOutcome, FitError> {
    fit_deformation_from(clock, model, rest, views, basis, basis.initial(), options, progress)
}

/// The photometric loss of `basis`'s field at `params` over a fixed sample of about
/// `pixels` of `views` (every k-th pixel, unweighted), as the fit reports its losses.
pub fn photometric_loss(
    model: &NerfModel,
    rest: &RestSheet,
    views: &FitViews,
    basis: &dyn Basis,
    params: &[f64],
    pixels: usize,
) -> Result<f64, FitError> {
    let report = views.every(views.len().div_ceil(pixels.max(1)));
    let field = basis.field(params)?;
    let map = rest.deform(&field, "the fitted field")?;
    Ok(model.photometric_gradient(&model.deformed_sampler(&map), &report).loss)
}

/// [`fit_deformation`] from the parameters `start` instead of the basis's own start (a
/// warm start from a neighbouring instant's answer).
#[allow(clippy::too_many_arguments)]
pub fn fit_deformation_from(
    clock: &dyn Clock,
    model: &NerfModel,
    rest: &RestSheet,
    views: &FitViews,
    basis: &dyn Basis,
    start_params: Vec<f64>,
    options: &FitOptions,
    mut progress: impl FnMut(FitProgress),
) -> Result<FitOutcome, FitError> {
    if start_params.len() != basis.initial().len() {
        return Err(FitError::Views(format!(
            "a start of {} parameters for a basis of {}",
            start_params.len(),
            basis.initial().len()
        )));
    }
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
    let loss_at_rest = {
        let zero = basis.field(&basis.initial())?;
        let flat = DisplacementField::zeros(zero.nx(), zero.ny(), zero.width(), zero.height())?;
        let map = rest.deform(&flat, "the rest sheet")?;
        model.photometric_gradient(&model.deformed_sampler(&map), &report).loss
    };
    let mut params = start_params;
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
    Ok(FitOutcome { params, field, loss_at_rest, loss_initial, loss_final, trace, iterations: it, seconds: elapsed() })
}

/// Fits one field per instant of a sequence (`instants[k]`: that instant's views), each
/// started from the previous instant's answer, since a ringing sheet moves little between
/// frames, or from rest where that explains the views better (a fast mode can carry the
/// sheet far between frames); the first starts from rest and gets four times the steps.
/// `progress(k, p)` reports instant k's descent.
#[allow(clippy::too_many_arguments)]
pub fn fit_instants(
    clock: &dyn Clock,
    model: &selvedge_core::model::NerfModel,
    rest: &selvedge_core::deform::RestSheet,
    instants: &[crate::FitViews],
    basis: &dyn crate::Basis,
    options: &crate::FitOptions,
    mut progress: impl FnMut(usize, crate::FitProgress),
) -> Result<Vec<crate::FitOutcome>, FitError> {
    let mut out: Vec<crate::FitOutcome> = Vec::with_capacity(instants.len());
    for (k, views) in instants.iter().enumerate() {
        let mut start = basis.initial();
        if let Some(prev) = out.last() {
            let at = |p: &[f64]| photometric_loss(model, rest, views, basis, p, options.report_pixels);
            if at(&prev.params)? < at(&start)? {
                start = prev.params.clone();
            }
        }
        let cold = crate::FitOptions { iterations: 4 * options.iterations, ..*options };
        let opts = if k == 0 { &cold } else { options };
        let o = fit_deformation_from(clock, model, rest, views, basis, start, opts, |p| progress(k, p))?;
        out.push(o);
    }
    Ok(out)
}

/// How well the views determine a fit's parameters, from the curvature of the loss at the
/// answer: H by differences of the analytic gradient on a fixed batch (each column one
/// more gradient), scaled by the basis's step sizes D so that parameters of different
/// units compare (H̃ = D H D).
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Conditioning {
    /// Eigenvalues of H̃, ascending.
    pub eigenvalues: Vec<f64>,
    /// Largest over smallest |eigenvalue| (∞ when one is ≤ 0: a direction the views do
    /// not constrain, or a saddle).
    pub condition: f64,
    /// Standard error of each parameter under independent pixel noise of the final loss's
    /// size, σ_k = √((L/3)(2/N) H⁻¹_kk) (optimistic: model error is correlated).
    pub standard_errors: Vec<f64>,
    /// Whether the views pin the answer down: H̃ positive definite with a condition below
    /// 1e6, and no reason from the basis against it.
    pub determined: bool,
    /// Why not, when not.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub reason: Option<String>,
}

/// The [`Conditioning`] of `basis` at the fit's answer over `pixels` drawn from `views`.
/// A fit that removed less than a tenth of the rest sheet's loss is undetermined whatever
/// the curvature: the views show nothing it could place.
pub fn conditioning(
    model: &NerfModel,
    rest: &RestSheet,
    views: &FitViews,
    basis: &dyn Basis,
    fit: &FitOutcome,
    pixels: usize,
    seed: u64,
) -> Result<Conditioning, FitError> {
    let params = &fit.params[..];
    let mut rng = Pcg64::seed_from_u64(seed ^ 0xc0d1);
    let batch = views.batch(&mut rng, pixels);
    let grad_at = |p: &[f64]| -> Result<(f64, Vec<f64>), FitError> {
        let field = basis.field(p)?;
        let map = rest.deform(&field, "the fitted field")?;
        let sampler = model.deformed_sampler(&map);
        let pg = model.photometric_gradient(&sampler, &batch);
        let mut g = basis.pullback(p, &pg.gradient)?;
        basis.prior(p, &mut g);
        Ok((pg.loss, g))
    };
    let n = params.len();
    let d = basis.step_sizes();
    let (loss, _) = grad_at(params)?;
    let mut h = vec![vec![0.0; n]; n];
    for j in 0..n {
        // A tenth of a step either way: the loss's curvature over the scale the descent
        // moves on, not the kinks of single samples.
        let e = 0.1 * d[j];
        let (mut up, mut dn) = (params.to_vec(), params.to_vec());
        up[j] += e;
        dn[j] -= e;
        let (gu, gd) = (grad_at(&up)?.1, grad_at(&dn)?.1);
        for i in 0..n {
            h[i][j] = (gu[i] - gd[i]) / (2.0 * e);
        }
    }
    // Symmetrise, scale, and take the eigenvalues (Jacobi: n is small).
    let mut ht = vec![vec![0.0; n]; n];
    for i in 0..n {
        for j in 0..n {
            ht[i][j] = 0.5 * (h[i][j] + h[j][i]) * d[i] * d[j];
        }
    }
    let (eigenvalues, vectors) = symmetric_eigen(&ht);
    let (lo, hi) = eigenvalues.iter().fold((f64::INFINITY, 0.0f64), |(lo, hi), v| (lo.min(*v), hi.max(v.abs())));
    let condition = if lo > 0.0 { hi / lo } else { f64::INFINITY };
    // H⁻¹_kk = D_k² Σ_m V_km² / λ_m.
    let noise = (loss / 3.0) * 2.0 / batch.len().max(1) as f64;
    let standard_errors: Vec<f64> = (0..n)
        .map(|k| {
            let inv: f64 = (0..n).map(|m| vectors[k][m].powi(2) / eigenvalues[m]).sum::<f64>() * d[k] * d[k];
            if inv > 0.0 && inv.is_finite() {
                (noise * inv).sqrt()
            } else {
                f64::INFINITY
            }
        })
        .collect();
    let explained = fit.explained();
    let reason = if explained < 0.1 {
        Some(format!(
            "the fit removed {:.0} % of the loss the rest sheet leaves (at least 10 % needed): the views show nothing \
             this basis can place",
            100.0 * explained
        ))
    } else if lo.is_nan() || lo <= 0.0 {
        Some(format!("the loss is flat or saddle-shaped along a direction (smallest curvature {lo:.2e})"))
    } else if condition >= 1e6 {
        Some(format!("the loss's curvature is ill-conditioned ({condition:.2e}): some combination is not seen"))
    } else {
        basis.undetermined_reason(params, &standard_errors)
    };
    Ok(Conditioning { eigenvalues, condition, standard_errors, determined: reason.is_none(), reason })
}

/// Eigenvalues (ascending) and eigenvectors (columns: `v[k][m]` is component k of vector
/// m) of a small symmetric matrix by cyclic Jacobi rotations.
fn symmetric_eigen(a: &[Vec<f64>]) -> (Vec<f64>, Vec<Vec<f64>>) {
    let n = a.len();
    let mut a = a.to_vec();
    let mut v = vec![vec![0.0; n]; n];
    for (i, row) in v.iter_mut().enumerate() {
        row[i] = 1.0;
    }
    for _ in 0..64 {
        let off: f64 = (0..n)
            .flat_map(|i| (0..n).filter(move |&j| j != i).map(move |j| (i, j)))
            .map(|(i, j)| a[i][j].powi(2))
            .sum();
        let diag: f64 = (0..n).map(|i| a[i][i].powi(2)).sum();
        if off <= 1e-30 * diag.max(f64::MIN_POSITIVE) {
            break;
        }
        for p in 0..n {
            for q in p + 1..n {
                if a[p][q] == 0.0 {
                    continue;
                }
                let theta = (a[q][q] - a[p][p]) / (2.0 * a[p][q]);
                let t = theta.signum() / (theta.abs() + (theta * theta + 1.0).sqrt());
                let t = if theta == 0.0 { 1.0 } else { t };
                let c = 1.0 / (t * t + 1.0).sqrt();
                let s = t * c;
                for k in 0..n {
                    let (akp, akq) = (a[k][p], a[k][q]);
                    a[k][p] = c * akp - s * akq;
                    a[k][q] = s * akp + c * akq;
                }
                for k in 0..n {
                    let (apk, aqk) = (a[p][k], a[q][k]);
                    a[p][k] = c * apk - s * aqk;
                    a[q][k] = s * apk + c * aqk;
                }
                for row in v.iter_mut() {
                    let (vkp, vkq) = (row[p], row[q]);
                    row[p] = c * vkp - s * vkq;
                    row[q] = s * vkp + c * vkq;
                }
            }
        }
    }
    let mut order: Vec<usize> = (0..n).collect();
    order.sort_by(|x, y| a[*x][*x].total_cmp(&a[*y][*y]));
    let values = order.iter().map(|&m| a[m][m]).collect();
    let vectors = (0..n).map(|k| order.iter().map(|&m| v[k][m]).collect()).collect();
    (values, vectors)
}

#[cfg(test)]
mod tests {
    use super::symmetric_eigen;

    #[test]
    fn jacobi_eigenpairs_reconstruct_the_matrix() {
        let a = vec![vec![4.0, 1.0, -2.0], vec![1.0, 3.0, 0.5], vec![-2.0, 0.5, 1.0]];
        let (w, v) = symmetric_eigen(&a);
        assert!(w.windows(2).all(|p| p[0] <= p[1]));
        for i in 0..3 {
            for j in 0..3 {
                let r: f64 = (0..3).map(|m| v[i][m] * w[m] * v[j][m]).sum();
                assert!((r - a[i][j]).abs() < 1e-10, "({i}, {j}): {r} vs {}", a[i][j]);
            }
        }
    }
}
