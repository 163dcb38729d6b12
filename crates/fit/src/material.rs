//! Identifying the material from the sheet ringing down (`fit-material`): bending
//! rigidity D and the modal damping ratio ζ from a time sequence of displacement fields
//! (each fitted to that instant's views by [`crate::fit_deformation`], or exact).
//!
//! Free motion after a release is a sum of the sheet's modes, each a damped oscillation:
//!
//! u_n(x, t) = Σ_k φ_k(x) e^{−ζ ω_k t} (a_k cos ω_dk t + b_k sin ω_dk t),  ω_dk = ω_k √(1 − ζ²),
//!
//! with ω_k² the eigenvalues of K(D) = K_T + D K_B against M. The amplitudes (a, b) are
//! linear, (ln D, ln ζ) are not. The fit is variable projection: for given (D, ζ) the best
//! amplitudes are a linear least-squares solve, so a coarse search over (ln D, ln ζ) costs
//! little; Levenberg–Marquardt then refines all unknowns together with the analytic
//! Jacobian (dω_k²/dD = φ_kᵀ K_B φ_k, [`ModalBasis::bending_sensitivities`]; no finite
//! differences). Within one pass the mode shapes are those of the current D; the modes
//! are recomputed at the new D and the pass repeated until D stops moving.
//!
//! Everything the sheet's physics already knows (size, edges, areal density, gravity's
//! prestress) comes from the scene; what moves the frequencies is then D and the
//! prestress. A hanging fabric's low modes are held almost entirely by its weight's
//! tension (the bending share is reported): there D barely moves what a camera sees and
//! the fit says "undetermined" from its standard error, instead of returning the start.

use faer::{Mat, Side};
use selvedge_physics::{Material, ModalBasis, Sheet, SheetMesh, SheetSolver};
use selvedge_types::materials::MaterialValues;
use selvedge_types::scene::DisplacementField;
use selvedge_types::Clock;

use crate::FitError;

/// A sheet's observed motion: u_n on one grid at increasing times.
#[derive(Debug, Clone)]
pub struct MotionObservation {
    /// Seconds of each field (any origin; the first is the reference).
    pub times_s: Vec<f64>,
    /// The fields, all on the same grid covering the sheet.
    pub fields: Vec<DisplacementField>,
}

/// How [`identify_material`] runs.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MaterialFitOptions {
    /// Modes in the model of the motion.
    pub modes: usize,
    /// Elements along the sheet's longer side for the modes.
    pub mesh: usize,
    /// Passes (modes recomputed at the current D) at most.
    pub passes: usize,
    /// The coarse search spans D / this .. D × this around the scene's D.
    pub rigidity_span: f64,
    /// ... and these damping ratios.
    pub damping_range: [f64; 2],
    /// A value counts as determined when 3 standard errors are at most this fraction of it.
    pub determined_within: f64,
}

impl Default for MaterialFitOptions {
    fn default() -> Self {
        MaterialFitOptions {
            modes: 32,
            mesh: selvedge_physics::DEFAULT_MESH,
            passes: 6,
            rigidity_span: 30.0,
            damping_range: [1e-3, 0.6],
            determined_within: 0.15,
        }
    }
}

/// One identified value with its uncertainty.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct Estimate {
    /// The value.
    pub value: f64,
    /// One standard error, relative to the value (from the fit's curvature, the other
    /// unknowns marginalised, assuming independent errors per node and instant).
    pub relative_error: f64,
    /// Whether 3 standard errors are within [`MaterialFitOptions::determined_within`].
    pub determined: bool,
}

/// What [`identify_material`] found.
#[derive(Debug, Clone, serde::Serialize)]
pub struct MaterialFit {
    /// Bending rigidity D, N·m.
    pub bending_rigidity_n_m: Estimate,
    /// Modal damping ratio ζ.
    pub damping_ratio: Estimate,
    /// Of the motion's energy, the fraction of the stiffness that bending holds (the rest
    /// is the prestress): near 0, D cannot show in the motion.
    pub bending_share: f64,
    /// RMS of what the modal model leaves of the observed fields, metres.
    pub residual_rms_m: f64,
    /// RMS of the observed fields, metres.
    pub observed_rms_m: f64,
    /// The model's frequencies at the answer, Hz.
    pub frequencies_hz: Vec<f64>,
    /// Passes run.
    pub passes: usize,
    /// Wall-clock seconds.
    pub seconds: f64,
    /// Why a value is not determined, when one is not.
    pub reason: Option<String>,
}

/// The observation sampled for one modal basis: Gram matrix and projections.
struct Projected {
    /// K × K: Σ_nodes φ_k φ_l.
    gram: Vec<f64>,
    /// Per instant, K: Σ_nodes φ_k y.
    proj: Vec<Vec<f64>>,
    /// Per instant: Σ_nodes y².
    energy: Vec<f64>,
    /// ω_k² at the basis's D.
    lambda: Vec<f64>,
    /// dω_k²/dD.
    beta: Vec<f64>,
    /// The D the basis was computed at.
    rigidity: f64,
}

/// Unknowns: θ = (ln D, ln ζ), then (a_k, b_k) per mode.
struct Model<'a> {
    p: &'a Projected,
    times: Vec<f64>,
}

/// The normal equations JᵀJ, Jᵀr and the cost ½‖r‖² at a point.
struct Normal {
    jtj: Vec<f64>,
    jtr: Vec<f64>,
    cost: f64,
}

impl Model<'_> {
    fn k(&self) -> usize {
        self.p.lambda.len()
    }

    /// ω_k at ln D (shapes frozen: ω² = λ_k + (D − D_basis) β_k).
    fn omega(&self, ln_d: f64) -> Vec<f64> {
        let d = ln_d.exp();
        self.p.lambda.iter().zip(&self.p.beta).map(|(l, b)| (l + (d - self.p.rigidity) * b).max(1e-12).sqrt()).collect()
    }

    /// The normal equations over all unknowns (`full`) or the amplitudes only.
    fn normal(&self, x: &[f64], full: bool) -> Normal {
        let kk = self.k();
        let (ln_d, ln_z) = (x[0], x[1]);
        let zeta = ln_z.exp().min(0.95);
        let sz = (1.0 - zeta * zeta).sqrt();
        let d = ln_d.exp();
        let omega = self.omega(ln_d);
        let off = if full { 2 } else { 0 };
        let np = off + 2 * kk;
        let mut jtj = vec![0.0; np * np];
        let mut jtr = vec![0.0; np];
        let mut cost = 0.0;
        // Column c of J at time t is Φ · col[c] (a K-vector), so JᵀJ = Σ_t colᵀ G col.
        let mut col = vec![0.0; kk * np];
        let mut gcol = vec![0.0; kk * np];
        let mut q = vec![0.0; kk];
        for (ti, &t) in self.times.iter().enumerate() {
            col.iter_mut().for_each(|v| *v = 0.0);
            for k in 0..kk {
                let w = omega[k];
                let e = (-zeta * w * t).exp();
                let (s, c) = (w * sz * t).sin_cos();
                let (gc, gs) = (e * c, e * s);
                let (a, b) = (x[2 + 2 * k], x[3 + 2 * k]);
                q[k] = a * gc + b * gs;
                col[k * np + off + 2 * k] = gc;
                col[k * np + off + 2 * k + 1] = gs;
                if full {
                    let dgc_dw = -zeta * t * gc - sz * t * gs;
                    let dgs_dw = -zeta * t * gs + sz * t * gc;
                    let dgc_dz = -w * t * gc + w * t * (zeta / sz) * gs;
                    let dgs_dz = -w * t * gs - w * t * (zeta / sz) * gc;
                    let dw_dlnd = d * self.p.beta[k] / (2.0 * w);
                    col[k * np] = (a * dgc_dw + b * dgs_dw) * dw_dlnd;
                    col[k * np + 1] = (a * dgc_dz + b * dgs_dz) * zeta;
                }
            }
            let g = &self.p.gram;
            let z = &self.p.proj[ti];
            // r = y − Φ q: ‖r‖² = yy − 2 q·z + qᵀ G q; Jᵀr = colᵀ (z − G q).
            let mut gq = vec![0.0; kk];
            for k in 0..kk {
                gq[k] = (0..kk).map(|l| g[k * kk + l] * q[l]).sum();
            }
            let rr = self.p.energy[ti] - 2.0 * dot(&q, z) + dot(&q, &gq);
            cost += 0.5 * rr;
            for k in 0..kk {
                for c in 0..np {
                    gcol[k * np + c] = (0..kk).map(|l| g[k * kk + l] * col[l * np + c]).sum();
                }
            }
            for c1 in 0..np {
                let mut r = 0.0;
                for k in 0..kk {
                    r += col[k * np + c1] * (z[k] - gq[k]);
                }
                jtr[c1] += r;
                for c2 in c1..np {
                    let mut v = 0.0;
                    for k in 0..kk {
                        v += col[k * np + c1] * gcol[k * np + c2];
                    }
                    jtj[c1 * np + c2] += v;
                }
            }
        }
        for c1 in 0..np {
            for c2 in 0..c1 {
                jtj[c1 * np + c2] = jtj[c2 * np + c1];
            }
        }
        Normal { jtj, jtr, cost }
    }

    /// The best amplitudes for θ = x[0..2] (variable projection); returns the cost.
    fn project(&self, x: &mut [f64]) -> f64 {
        let kk = self.k();
        x[2..].iter_mut().for_each(|v| *v = 0.0);
        let n = self.normal(x, false);
        let step = solve_psd(&n.jtj, &n.jtr, 2 * kk, 0.0);
        for (v, s) in x[2..].iter_mut().zip(&step) {
            *v += s;
        }
        self.normal(x, false).cost
    }
}

fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

/// x = (A + μ diag A)⁺ b for a symmetric positive semi-definite A (n × n, row-major),
/// through its eigen-decomposition (directions with eigenvalues below 1e-12 of the
/// largest are left out).
fn solve_psd(a: &[f64], b: &[f64], n: usize, mu: f64) -> Vec<f64> {
    let m = Mat::<f64>::from_fn(n, n, |i, j| a[i * n + j] + if i == j { mu * a[i * n + i] } else { 0.0 });
    let Ok(evd) = m.self_adjoint_eigen(Side::Lower) else {
        return vec![0.0; n];
    };
    let s = evd.S().column_vector();
    let u = evd.U();
    let top = (0..n).map(|i| s[i].abs()).fold(0.0, f64::max);
    let mut x = vec![0.0; n];
    for k in 0..n {
        if s[k].is_nan() || s[k] <= 1e-12 * top {
            continue;
        }
        let c = (0..n).map(|i| u[(i, k)] * b[i]).sum::<f64>() / s[k];
        for i in 0..n {
            x[i] += c * u[(i, k)];
        }
    }
    x
}

/// The diagonal of (A)⁺ restricted to the first `m` unknowns after eliminating the rest
/// (the marginal variances of a Gaussian with precision A), or ∞ where A is singular
/// along them.
fn marginal_variances(a: &[f64], n: usize, m: usize) -> Vec<f64> {
    let mat = Mat::<f64>::from_fn(n, n, |i, j| a[i * n + j]);
    let Ok(evd) = mat.self_adjoint_eigen(Side::Lower) else {
        return vec![f64::INFINITY; m];
    };
    let s = evd.S().column_vector();
    let u = evd.U();
    let top = (0..n).map(|i| s[i].abs()).fold(0.0, f64::max);
    (0..m)
        .map(|i| {
            let mut v = 0.0;
            for k in 0..n {
                let uk = u[(i, k)];
                if s[k] > 1e-13 * top {
                    v += uk * uk / s[k];
                } else if uk.abs() > 1e-6 {
                    return f64::INFINITY;
                }
            }
            v
        })
        .collect()
}

/// `sheet` with bending rigidity `d` and damping `zeta`.
fn with_material(sheet: &Sheet, d: f64, zeta: f64) -> Result<Sheet, FitError> {
    let mut values = *sheet.material.values();
    values.bending_rigidity_n_m = Some(d);
    values.damping_ratio = zeta;
    let mut out = sheet.clone();
    out.material = Material::new(values)?;
    Ok(out)
}

/// The observation projected on the modes of `sheet` with rigidity `d`.
fn project_on_modes(
    sheet: &Sheet,
    d: f64,
    obs: &MotionObservation,
    options: &MaterialFitOptions,
) -> Result<Projected, FitError> {
    let sheet = with_material(sheet, d, sheet.material.damping_ratio())?;
    let mesh = SheetMesh::with_long_side(options.mesh, sheet.size);
    let solver = SheetSolver::new(sheet, mesh)?;
    let basis = ModalBasis::compute(&solver, options.modes)?;
    let beta = basis.bending_sensitivities(&solver)?;
    let kk = basis.len();
    let f0 = &obs.fields[0];
    let (nx, ny) = (f0.nx(), f0.ny());
    let mut phi = vec![0.0; nx * ny * kk];
    for j in 0..ny {
        for i in 0..nx {
            for k in 0..kk {
                phi[(j * nx + i) * kk + k] = basis.shape_at(k, f0.node_s(i), f0.node_t(j));
            }
        }
    }
    let nodes = nx * ny;
    let mut gram = vec![0.0; kk * kk];
    for n in 0..nodes {
        let row = &phi[n * kk..(n + 1) * kk];
        for k in 0..kk {
            for l in 0..kk {
                gram[k * kk + l] += row[k] * row[l];
            }
        }
    }
    let mut proj = Vec::with_capacity(obs.fields.len());
    let mut energy = Vec::with_capacity(obs.fields.len());
    for f in &obs.fields {
        let y = f.u_n();
        let mut z = vec![0.0; kk];
        for n in 0..nodes {
            for k in 0..kk {
                z[k] += phi[n * kk + k] * y[n];
            }
        }
        proj.push(z);
        energy.push(y.iter().map(|v| v * v).sum());
    }
    let lambda = basis.angular_frequencies().iter().map(|w| w * w).collect();
    Ok(Projected { gram, proj, energy, lambda, beta, rigidity: d })
}

/// Identifies D and ζ of `sheet` (whose other values are taken as known) from its free
/// motion `obs` (module docs); the scene's D and ζ only centre the search.
///
/// Each value's error is the larger of two: the curvature's (independent errors per node
/// and instant) and a delete-a-block jackknife over [`JACKKNIFE_BLOCKS`] runs of
/// consecutive instants (with at least twice that many instants), which sees what
/// the curvature cannot: fields fitted to views err alike from node to node and drift
/// from instant to instant, and a value the instants disagree on is not determined.
pub fn identify_material(
    clock: &dyn Clock,
    sheet: &Sheet,
    obs: &MotionObservation,
    options: &MaterialFitOptions,
) -> Result<MaterialFit, FitError> {
    let start = clock.now();
    let mut fit = identify_once(sheet, obs, options)?;
    let n = obs.fields.len();
    if n >= 2 * JACKKNIFE_BLOCKS {
        let mut centred = sheet.clone();
        centred.material = Material::new(MaterialValues {
            bending_rigidity_n_m: Some(fit.bending_rigidity_n_m.value),
            damping_ratio: fit.damping_ratio.value,
            ..*sheet.material.values()
        })?;
        let mut samples = Vec::with_capacity(JACKKNIFE_BLOCKS);
        for b in 0..JACKKNIFE_BLOCKS {
            let (lo, hi) = (b * n / JACKKNIFE_BLOCKS, (b + 1) * n / JACKKNIFE_BLOCKS);
            let keep = |k: &usize| *k < lo || *k >= hi;
            let sub = MotionObservation {
                times_s: (0..n).filter(keep).map(|k| obs.times_s[k]).collect(),
                fields: (0..n).filter(keep).map(|k| obs.fields[k].clone()).collect(),
            };
            let f = identify_once(&centred, &sub, options)?;
            samples.push([f.bending_rigidity_n_m.value.ln(), f.damping_ratio.value.ln()]);
        }
        let m = JACKKNIFE_BLOCKS as f64;
        for (c, est) in [&mut fit.bending_rigidity_n_m, &mut fit.damping_ratio].into_iter().enumerate() {
            let mean = samples.iter().map(|s| s[c]).sum::<f64>() / m;
            let var = (m - 1.0) / m * samples.iter().map(|s| (s[c] - mean).powi(2)).sum::<f64>();
            est.relative_error = est.relative_error.max(var.sqrt());
            est.determined = 3.0 * est.relative_error <= options.determined_within;
        }
        fit.reason = undetermined_reason(&fit);
    }
    fit.seconds = clock.now().seconds_since(start);
    Ok(fit)
}

/// Runs of consecutive instants the jackknife leaves out in turn.
pub const JACKKNIFE_BLOCKS: usize = 4;

fn undetermined_reason(fit: &MaterialFit) -> Option<String> {
    let mut reason = Vec::new();
    let (d, z) = (&fit.bending_rigidity_n_m, &fit.damping_ratio);
    if !d.determined {
        reason.push(format!(
            "the motion does not determine the bending rigidity (±{:.0} % at 1σ; bending holds {:.1} % of the stiffness of what moved, the prestress the rest)",
            100.0 * d.relative_error.min(99.99),
            100.0 * fit.bending_share
        ));
    }
    if !z.determined {
        reason.push(format!(
            "the motion does not determine the damping (±{:.0} % at 1σ)",
            100.0 * z.relative_error.min(99.99)
        ));
    }
    (!reason.is_empty()).then(|| reason.join("; "))
}

/// One identification, its errors from the curvature alone.
fn identify_once(
    sheet: &Sheet,
    obs: &MotionObservation,
    options: &MaterialFitOptions,
) -> Result<MaterialFit, FitError> {
    check_observation(sheet, obs)?;
    if options.modes == 0
        || options.passes == 0
        || options.rigidity_span.is_nan()
        || options.rigidity_span < 1.0
        || !(2..=1024).contains(&options.mesh)
    {
        return Err(FitError::Views(
            "fit-material: needs modes ≥ 1, passes ≥ 1, a span ≥ 1 and 2 to 1024 mesh elements".into(),
        ));
    }
    let t0 = obs.times_s[0];
    let times: Vec<f64> = obs.times_s.iter().map(|t| t - t0).collect();
    let nominal_d = sheet.material.bending_rigidity();
    let [z_lo, z_hi] = options.damping_range;
    let mut ln_d = nominal_d.ln();
    let mut ln_z = sheet.material.damping_ratio().clamp(z_lo, z_hi).ln();
    let mut passes = 0;
    let mut last: Option<(Projected, Vec<f64>)> = None;
    for pass in 0..options.passes {
        passes = pass + 1;
        let d_here = ln_d.exp();
        let p = project_on_modes(sheet, d_here, obs, options)?;
        let kk = p.lambda.len();
        let model = Model { p: &p, times: times.clone() };
        let mut x = vec![0.0; 2 + 2 * kk];
        // Coarse search over (ln D, ln ζ): the whole span on the first pass, ±30 % after.
        let span = if pass == 0 { options.rigidity_span.ln() } else { 0.3f64.min(options.rigidity_span.ln()) };
        let (nd, nz) = (if pass == 0 { 25 } else { 7 }, 25);
        let mut best = (f64::INFINITY, ln_d, ln_z);
        for i in 0..nd {
            let ld = d_here.ln() - span + 2.0 * span * i as f64 / (nd - 1) as f64;
            for j in 0..nz {
                let lz = z_lo.ln() + (z_hi / z_lo).ln() * j as f64 / (nz - 1) as f64;
                x[0] = ld;
                x[1] = lz;
                let c = model.project(&mut x);
                if c < best.0 {
                    best = (c, ld, lz);
                }
            }
        }
        x[0] = best.1;
        x[1] = best.2;
        model.project(&mut x);
        // Levenberg–Marquardt on everything.
        let lo = (nominal_d / options.rigidity_span).ln();
        let hi = (nominal_d * options.rigidity_span).ln();
        let mut mu = 1e-3;
        let mut n = model.normal(&x, true);
        for _ in 0..60 {
            let step = solve_psd(&n.jtj, &n.jtr, x.len(), mu);
            let mut trial: Vec<f64> = x.iter().zip(&step).map(|(a, b)| a + b).collect();
            trial[0] = trial[0].clamp(lo, hi);
            trial[1] = trial[1].clamp(z_lo.ln(), z_hi.ln());
            let tn = model.normal(&trial, true);
            if tn.cost.is_finite() && tn.cost <= n.cost {
                let gain = n.cost - tn.cost;
                x = trial;
                n = tn;
                mu = (mu / 3.0).max(1e-9);
                if gain <= 1e-10 * n.cost.max(1e-300) {
                    break;
                }
            } else {
                mu *= 4.0;
                if mu > 1e8 {
                    break;
                }
            }
        }
        let moved = (x[0] - d_here.ln()).abs();
        ln_d = x[0];
        ln_z = x[1];
        last = Some((p, x));
        if moved < 1e-3 {
            break;
        }
    }
    let Some((p, x)) = last else {
        return Err(FitError::Views("fit-material: no pass ran".into()));
    };
    // Statistics at the answer (the last pass's modes).
    let model = Model { p: &p, times };
    let n = model.normal(&x, true);
    let observations = obs.fields.len() * obs.fields[0].u_n().len();
    let dof = observations.saturating_sub(x.len()).max(1);
    let sigma2 = (2.0 * n.cost).max(0.0) / dof as f64;
    let var = marginal_variances(&n.jtj, x.len(), 2);
    let rel = |v: f64| if v.is_finite() { (sigma2 * v).sqrt() } else { f64::INFINITY };
    let estimate = |ln: f64, v: f64| {
        let r = rel(v);
        Estimate { value: ln.exp(), relative_error: r, determined: 3.0 * r <= options.determined_within }
    };
    let d_est = estimate(x[0], var[0]);
    let z_est = estimate(x[1], var[1]);
    let omega = model.omega(x[0]);
    let d = x[0].exp();
    let kk = omega.len();
    let (mut e_total, mut e_bend) = (0.0, 0.0);
    for k in 0..kk {
        let amp = x[2 + 2 * k].powi(2) + x[3 + 2 * k].powi(2);
        let e = omega[k] * omega[k] * amp;
        e_total += e;
        e_bend += amp * d * p.beta[k];
    }
    let bending_share = if e_total > 0.0 { e_bend / e_total } else { 0.0 };
    let total_energy: f64 = p.energy.iter().sum();
    Ok(MaterialFit {
        bending_rigidity_n_m: d_est,
        damping_ratio: z_est,
        bending_share,
        residual_rms_m: (2.0 * n.cost.max(0.0) / observations as f64).sqrt(),
        observed_rms_m: (total_energy / observations as f64).sqrt(),
        frequencies_hz: omega.iter().map(|w| w / std::f64::consts::TAU).collect(),
        passes,
        seconds: 0.0,
        reason: None,
    })
    .map(|mut f| {
        f.reason = undetermined_reason(&f);
        f
    })
}

fn check_observation(sheet: &Sheet, obs: &MotionObservation) -> Result<(), FitError> {
    if obs.fields.len() < 3 || obs.fields.len() != obs.times_s.len() {
        return Err(FitError::Views(format!(
            "fit-material needs at least 3 instants with one time each ({} fields, {} times)",
            obs.fields.len(),
            obs.times_s.len()
        )));
    }
    if obs.times_s.iter().any(|t| !t.is_finite()) || obs.times_s.windows(2).any(|w| w[1] <= w[0]) {
        return Err(FitError::Views("fit-material: the instants' times must be finite and increasing".into()));
    }
    let f0 = &obs.fields[0];
    for (k, f) in obs.fields.iter().enumerate() {
        if (f.nx(), f.ny()) != (f0.nx(), f0.ny()) {
            return Err(FitError::Views(format!("fit-material: field {k} is on another grid than field 0")));
        }
        f.check_extent(sheet.size[0], sheet.size[1], &format!("field {k}"))?;
        if f.u_n().iter().any(|v| !v.is_finite()) {
            return Err(FitError::Views(format!("fit-material: field {k} has non-finite values")));
        }
    }
    Ok(())
}

#[cfg(test)]
#[path = "material_tests.rs"]
mod tests;
