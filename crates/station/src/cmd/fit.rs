//! `selvedge fit-deformation`: how the fabric moved, recovered from views of it deformed
//! (selvedge-fit): the displacement that makes the trained rest model's deformed renders
//! match the photographs, in a grid, modal or contact-load basis.

use crate::output::print_json;
use anyhow::{anyhow, bail, Context, Result};
use clap::{Args, ValueEnum};
use indicatif::{ProgressBar, ProgressStyle};
use selvedge_core::checkpoint;
use selvedge_core::dataset::Dataset;
use selvedge_core::deform::RestSheet;
use selvedge_core::metrics::psnr;
use selvedge_core::render::RenderOptions;
use selvedge_fit::{
    conditioning, fit_deformation, Basis, BasisKind, Conditioning, FitOptions, FitViews, GridBasis, LoadBasis,
    ModeBasis, NetworkBasis, NetworkBasisOptions, ViewSelection, DEFAULT_MECHANICS_WEIGHT,
};
use selvedge_physics::{builtin_materials, LoadCase, Sheet, SheetMesh, SheetSolver, DEFAULT_MESH};
use selvedge_types::load::{LoadSpec, PointLoadSpec};
use selvedge_types::scene::{DisplacementField, SceneSpec};
use selvedge_types::{Clock, MonotonicClock};
use std::path::{Path, PathBuf};

/// `--basis`.
#[derive(ValueEnum, Debug, Clone, Copy, PartialEq, Eq)]
pub enum BasisArg {
    /// u_n at every node of the sheet's grid, with a bending prior.
    Grid,
    /// The sheet's lowest transverse modes.
    Modes,
    /// One fingertip contact through the static solver (an equilibrium by construction).
    Load,
    /// The paper's deformation network, trained from the mechanics for the measured load
    /// (`--load`), then fitted to the views with its physics loss kept in the objective.
    Network,
}

/// Arguments of `selvedge fit-deformation`.
#[derive(Args, Debug, Clone)]
pub struct FitDeformationArgs {
    /// The trained rest model (safetensors).
    #[arg(long)]
    pub model: PathBuf,
    /// The dataset: its scene.toml gives the sheet and its material, split `--split` the
    /// deformed views.
    #[arg(long)]
    pub data: PathBuf,
    /// The split holding the deformed views (e.g. deformed_test).
    #[arg(long)]
    pub split: String,
    /// Comma-separated frame indices of the split to fit to (all when absent).
    #[arg(long)]
    pub views: Option<String>,
    /// The fitted displacement field (DESIGN §8 CSV).
    #[arg(long, value_name = "FIELD.csv")]
    pub out: PathBuf,
    /// What is fitted.
    #[arg(long, value_enum, default_value_t = BasisArg::Load)]
    pub basis: BasisArg,
    /// With `--basis load`: where to write the fitted load (load.toml; default: next to
    /// --out as <stem>.load.toml).
    #[arg(long, value_name = "load.toml")]
    pub load_out: Option<PathBuf>,
    /// Most descent steps.
    #[arg(long, default_value_t = FitOptions::default().iterations)]
    pub iterations: usize,
    /// Wall-clock budget, seconds.
    #[arg(long, default_value_t = FitOptions::default().seconds)]
    pub seconds: f64,
    /// Pixels per step.
    #[arg(long, default_value_t = FitOptions::default().batch)]
    pub batch: usize,
    /// Learning-rate factor.
    #[arg(long, default_value_t = 1.0)]
    pub learning_rate: f64,
    /// Modes of `--basis modes`.
    #[arg(long, default_value_t = 48)]
    pub modes: usize,
    /// With `--basis grid`: fit the in-plane components u_s, u_t too (a wind's sway),
    /// not only u_n.
    #[arg(long)]
    pub in_plane: bool,
    /// Weight of the grid basis's bending prior.
    #[arg(long, default_value_t = 1e-4)]
    pub prior: f64,
    /// With `--basis network`: the load the station measured (load.toml), which the
    /// network's physics loss balances.
    #[arg(long, value_name = "load.toml")]
    pub load: Option<PathBuf>,
    /// With `--basis network`: Adam steps of mechanics-only training before the joint fit.
    #[arg(long, default_value_t = NetworkBasisOptions::default().pretrain_steps)]
    pub pretrain_steps: usize,
    /// With `--basis network`: weight of the physics loss against the photometric one.
    #[arg(long, default_value_t = DEFAULT_MECHANICS_WEIGHT)]
    pub mechanics_weight: f64,
    /// Contact radius of `--basis load`, metres (a fingertip).
    #[arg(long, default_value_t = 0.01)]
    pub contact_radius: f64,
    /// A known field to score the fit against (RMS and peak error of u_n).
    #[arg(long, value_name = "FIELD.csv")]
    pub truth: Option<PathBuf>,
    /// Seed of the pixel draws.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Print the summary as JSON.
    #[arg(long)]
    pub json: bool,
}

/// The fitted contact of `--basis load`.
#[derive(Debug, serde::Serialize)]
pub struct FittedLoad {
    /// Material coordinates (s, t), metres.
    pub at_m: [f64; 2],
    /// Normal force, newtons (negative pushes against the sheet normal).
    pub force_n: f64,
    /// The contact radius it was fitted with, metres.
    pub radius_m: f64,
}

/// The fitted field against a known one.
#[derive(Debug, serde::Serialize)]
pub struct TruthScore {
    /// RMS of u_n − u_n* over the sheet, metres.
    pub rms_u_n_m: f64,
    /// The true peak |u_n|, metres, and where.
    pub true_peak_m: f64,
    /// Where the true peak is (s, t).
    pub true_peak_at_m: [f64; 2],
    /// The fitted peak |u_n|, metres.
    pub fitted_peak_m: f64,
    /// Where the fitted peak is (s, t).
    pub fitted_peak_at_m: [f64; 2],
    /// |fitted peak − true peak| / true peak.
    pub peak_relative_error: f64,
    /// Distance between the peaks, metres.
    pub peak_distance_m: f64,
}

/// What `--basis network` did besides the fit: its mechanics-only start, and how far
/// the answer is from the measured load's equilibrium.
#[derive(Debug, serde::Serialize)]
pub struct NetworkFit {
    /// Mechanics-only training steps before the joint fit.
    pub pretrain_steps: usize,
    /// ... and their seconds.
    pub pretrain_seconds: f64,
    /// The physics loss (the network's training loss) at the start of the joint fit ...
    pub physics_loss_start: f64,
    /// ... and at its end, on the same collocation points.
    pub physics_loss_final: f64,
    /// RMS of u_n between the mechanics-only network and the sheet solver's equilibrium
    /// under the same load, metres.
    pub start_rms_from_equilibrium_m: f64,
    /// ... and between the fitted network and that equilibrium.
    pub rms_from_equilibrium_m: f64,
    /// RMS of u_n between the mechanics-only network and `--truth`, metres.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub start_rms_from_truth_m: Option<f64>,
    /// RMS of u_n between the solver's equilibrium for the load and `--truth`, metres.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub equilibrium_rms_from_truth_m: Option<f64>,
}

/// The views of the split the fit did not see.
#[derive(Debug, serde::Serialize)]
pub struct HeldOut {
    /// How many.
    pub views: usize,
    /// Mean PSNR rendered with the fitted field, dB.
    pub psnr_db_fitted: f64,
    /// ... with the true field (`--truth`), dB.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub psnr_db_true_field: Option<f64>,
    /// ... at rest, dB.
    pub psnr_db_at_rest: f64,
}

/// What `fit-deformation` prints with `--json`.
#[derive(Debug, serde::Serialize)]
pub struct FitSummary {
    /// The basis.
    pub basis: BasisKind,
    /// Fitted parameters.
    pub parameters: usize,
    /// Photometric loss (mean squared error per pixel, on white) with the sheet at rest ...
    pub loss_at_rest: f64,
    /// ... at the start of the fit ...
    pub loss_initial: f64,
    /// ... and at the end, on the same fixed pixels.
    pub loss_final: f64,
    /// Mean PSNR of the fitted field's renders over the fit views, dB.
    pub psnr_db_fit_views: f64,
    /// ... and of the rest model (no deformation), for comparison.
    pub psnr_db_fit_views_at_rest: f64,
    /// Seconds the fit took (loading excluded).
    pub seconds: f64,
    /// Descent steps.
    pub iterations: usize,
    /// The field written.
    pub out: PathBuf,
    /// The fitted load (`--basis load`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub load: Option<FittedLoad>,
    /// The split's other views, rendered with the fitted field (and the true one).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub held_out: Option<HeldOut>,
    /// What the network basis did besides the fit (`--basis network`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub network: Option<NetworkFit>,
    /// How well the views determine the answer (bases of at most 64 parameters).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub conditioning: Option<Conditioning>,
    /// The score against `--truth`.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub truth: Option<TruthScore>,
}

/// Runs the command.
pub fn run(a: FitDeformationArgs) -> Result<FitSummary> {
    let model = checkpoint::load(&a.model)?;
    let scene_path = a.data.join("scene.toml");
    if !scene_path.is_file() {
        bail!("{}: not found; fit-deformation needs the sheet the model shows", scene_path.display());
    }
    let spec = SceneSpec::load(&scene_path)?;
    let sheet = Sheet::from_scene(&spec, &builtin_materials()?, &scene_path.display().to_string())?;
    let (_, rest) = RestSheet::from_scene_file(&scene_path)?;
    let (rest, _) = model.fit_band(&rest);
    let dataset = Dataset::load(&a.data, &a.split)
        .with_context(|| format!("loading split {:?} of {}", a.split, a.data.display()))?;
    let selection = match &a.views {
        Some(list) => ViewSelection::parse(list)?,
        None => ViewSelection::All,
    };
    let background = [1.0f32; 3];
    let views = FitViews::new(&model, &dataset, &selection, background)?;
    let clock = MonotonicClock::new();
    let mut pretrain_seconds = 0.0;
    let (network, other): (Option<NetworkBasis>, Option<Box<dyn Basis>>) = match a.basis {
        BasisArg::Grid => (None, Some(Box::new(GridBasis::with_components(&sheet, a.prior, a.in_plane)))),
        BasisArg::Modes => (None, Some(Box::new(ModeBasis::new(&sheet, a.modes)?))),
        BasisArg::Load => {
            let zero = DisplacementField::zeros(2, 2, sheet.size[0], sheet.size[1])?;
            let at_rest = rest.deform(&zero, "the rest sheet")?;
            let centre = views.change_centre(&at_rest, 0.02).ok_or_else(|| {
                anyhow!("none of the views' changed pixels sees the sheet: nothing to place a load at")
            })?;
            (None, Some(Box::new(LoadBasis::new(&sheet, a.contact_radius, centre, 0.005)?)))
        }
        BasisArg::Network => {
            let path = a.load.as_ref().ok_or_else(|| {
                anyhow!("--basis network needs --load LOAD.toml: the touch the network's physics loss balances")
            })?;
            let load = LoadCase::from_spec(&LoadSpec::load(path)?);
            let options = NetworkBasisOptions {
                pretrain_steps: a.pretrain_steps,
                mechanics_weight: a.mechanics_weight,
                seed: a.seed,
                ..NetworkBasisOptions::default()
            };
            let started = clock.now();
            let basis = NetworkBasis::new(&sheet, load, &options)
                .with_context(|| format!("training the deformation network for {}", path.display()))?;
            pretrain_seconds = clock.now().seconds_since(started);
            (Some(basis), None)
        }
    };
    let basis: &dyn Basis = match (&network, &other) {
        (Some(n), _) => n,
        (None, Some(b)) => b.as_ref(),
        (None, None) => bail!("no basis was made"),
    };
    let options = FitOptions {
        iterations: a.iterations,
        seconds: a.seconds,
        batch: a.batch,
        learning_rate: a.learning_rate,
        seed: a.seed,
        ..FitOptions::default()
    };
    let bar = if a.json {
        ProgressBar::hidden()
    } else {
        let b = ProgressBar::new(a.iterations as u64);
        b.set_style(
            ProgressStyle::with_template("{elapsed_precise} [{bar:30}] {pos}/{len} {msg}")
                .unwrap_or_else(|_| ProgressStyle::default_bar()),
        );
        b
    };
    let outcome = fit_deformation(&clock, &model, &rest, &views, basis, &options, |p| {
        bar.set_position(p.iteration as u64);
        bar.set_message(format!("loss {:.6}", p.loss));
    })?;
    bar.finish_and_clear();
    if let Some(dir) = a.out.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    }
    outcome.field.save(&a.out).with_context(|| format!("writing {}", a.out.display()))?;
    let load = if a.basis == BasisArg::Load {
        let p = &outcome.params;
        let fitted = FittedLoad { at_m: [p[0], p[1]], force_n: p[2], radius_m: a.contact_radius };
        let path = a.load_out.clone().unwrap_or_else(|| a.out.with_extension("load.toml"));
        write_load(&path, &fitted)?;
        Some(fitted)
    } else {
        None
    };
    let fit_views: Scored = views.cameras().iter().enumerate().map(|(v, c)| (*c, views.observed(v))).collect();
    let psnr_fit = mean_psnr(&model, &rest, Some(&outcome.field), &fit_views, background)?;
    let psnr_rest = mean_psnr(&model, &rest, None, &fit_views, background)?;
    let chosen = selection.indices(dataset.frames.len())?;
    let held_out: Scored = (0..dataset.frames.len())
        .filter(|i| !chosen.contains(i))
        .map(|i| (dataset.frames[i].camera, dataset.frames[i].image.composite(background)))
        .collect();
    let true_field = a.truth.as_ref().map(DisplacementField::load).transpose()?;
    let held_out_score = if held_out.is_empty() {
        None
    } else {
        Some(HeldOut {
            views: held_out.len(),
            psnr_db_fitted: mean_psnr(&model, &rest, Some(&outcome.field), &held_out, background)?,
            psnr_db_true_field: match &true_field {
                Some(t) => Some(mean_psnr(&model, &rest, Some(t), &held_out, background)?),
                None => None,
            },
            psnr_db_at_rest: mean_psnr(&model, &rest, None, &held_out, background)?,
        })
    };
    let truth = match &true_field {
        Some(t) => Some(score_against(&outcome.field, t)?),
        None => None,
    };
    let conditioning = if outcome.params.len() <= 64 {
        Some(conditioning(&model, &rest, &views, basis, &outcome, 8192, a.seed)?)
    } else {
        None
    };
    let network = match &network {
        Some(n) => {
            Some(network_report(n, &sheet, &outcome.params, a.pretrain_steps, pretrain_seconds, true_field.as_ref())?)
        }
        None => None,
    };
    if a.load.is_some() && a.basis != BasisArg::Network {
        eprintln!("warning: --load applies to --basis network only (--basis load fits the load)");
    }
    if a.in_plane && a.basis != BasisArg::Grid {
        eprintln!("warning: --in-plane applies to --basis grid only; the {} basis fits u_n", basis.kind().name());
    }
    let summary = FitSummary {
        basis: basis.kind(),
        parameters: outcome.params.len(),
        loss_at_rest: outcome.loss_at_rest,
        loss_initial: outcome.loss_initial,
        loss_final: outcome.loss_final,
        psnr_db_fit_views: psnr_fit,
        psnr_db_fit_views_at_rest: psnr_rest,
        seconds: outcome.seconds,
        iterations: outcome.iterations,
        out: a.out.clone(),
        load,
        held_out: held_out_score,
        network,
        conditioning,
        truth,
    };
    if a.json {
        print_json(&summary)?;
    } else {
        eprintln!(
            "fitted {} ({} parameters) to {} views in {:.1} s ({} steps): loss {:.3e} → {:.3e}, fit views {:.2} dB (at rest {:.2} dB); wrote {}",
            basis.kind().name(),
            summary.parameters,
            views.cameras().len(),
            summary.seconds,
            summary.iterations,
            summary.loss_initial,
            summary.loss_final,
            summary.psnr_db_fit_views,
            summary.psnr_db_fit_views_at_rest,
            a.out.display()
        );
        if let Some(l) = &summary.load {
            eprintln!(
                "  load: {:.4} N at ({:.3}, {:.3}) m, radius {:.3} m",
                l.force_n, l.at_m[0], l.at_m[1], l.radius_m
            );
        }
        if let Some(h) = &summary.held_out {
            let truth = h.psnr_db_true_field.map(|p| format!(", true field {p:.2} dB")).unwrap_or_default();
            eprintln!(
                "  {} held-out views: fitted {:.2} dB{truth}, at rest {:.2} dB",
                h.views, h.psnr_db_fitted, h.psnr_db_at_rest
            );
        }
        if let Some(n) = &summary.network {
            eprintln!(
                "  network: {} mechanics-only steps ({:.1} s); physics loss {:.3e} → {:.3e}; u_n from the load's equilibrium {:.2} → {:.2} mm RMS",
                n.pretrain_steps,
                n.pretrain_seconds,
                n.physics_loss_start,
                n.physics_loss_final,
                1e3 * n.start_rms_from_equilibrium_m,
                1e3 * n.rms_from_equilibrium_m
            );
        }
        if let Some(c) = &summary.conditioning {
            let verdict = match &c.reason {
                None => "the views determine the answer".to_string(),
                Some(r) => format!("the views do NOT determine the answer: {r}"),
            };
            eprintln!(
                "  conditioning {:.3e} ({verdict}); standard errors {:?}",
                c.condition,
                c.standard_errors.iter().map(|e| format!("{e:.3e}")).collect::<Vec<_>>()
            );
        }
        if let Some(t) = &summary.truth {
            eprintln!(
                "  against the truth: u_n RMS {:.2} mm; peak {:.1} mm vs {:.1} mm ({:.1} %), {:.1} cm apart",
                1e3 * t.rms_u_n_m,
                1e3 * t.fitted_peak_m,
                1e3 * t.true_peak_m,
                100.0 * t.peak_relative_error,
                100.0 * t.peak_distance_m
            );
        }
    }
    Ok(summary)
}

/// The network basis's start and answer against the solver's equilibrium for its load
/// (and against the truth, when known).
fn network_report(
    basis: &NetworkBasis,
    sheet: &Sheet,
    fitted: &[f64],
    pretrain_steps: usize,
    pretrain_seconds: f64,
    truth: Option<&DisplacementField>,
) -> Result<NetworkFit> {
    let start = basis.field(&basis.initial())?;
    let end = basis.field(fitted)?;
    let solver = SheetSolver::new(sheet.clone(), SheetMesh::with_long_side(DEFAULT_MESH, sheet.size))?;
    let equilibrium = solver.solve(basis.load())?.to_field([start.nx(), start.ny()])?;
    Ok(NetworkFit {
        pretrain_steps,
        pretrain_seconds,
        physics_loss_start: basis.physics_loss(&basis.initial()).total(),
        physics_loss_final: basis.physics_loss(fitted).total(),
        start_rms_from_equilibrium_m: rms_u_n(&start, &equilibrium)?,
        rms_from_equilibrium_m: rms_u_n(&end, &equilibrium)?,
        start_rms_from_truth_m: truth.map(|t| rms_u_n(&start, t)).transpose()?,
        equilibrium_rms_from_truth_m: truth.map(|t| rms_u_n(&equilibrium, t)).transpose()?,
    })
}

fn write_load(path: &Path, load: &FittedLoad) -> Result<()> {
    let spec = LoadSpec {
        point: vec![PointLoadSpec {
            at_m: load.at_m,
            force_n: [0.0, 0.0, load.force_n],
            radius_m: Some(load.radius_m),
        }],
        ..LoadSpec::default()
    };
    std::fs::write(path, spec.to_toml_string()?).with_context(|| format!("writing {}", path.display()))
}

/// Views to score a field on: cameras and their observed images composited on `bg`.
type Scored = Vec<(selvedge_types::camera::Camera, Vec<f32>)>;

/// Mean PSNR of the model deformed by `field` (at rest for `None`) over `views`.
fn mean_psnr(
    model: &selvedge_core::model::NerfModel,
    rest: &RestSheet,
    field: Option<&DisplacementField>,
    views: &Scored,
    bg: [f32; 3],
) -> Result<f64> {
    let opts = RenderOptions::default();
    let over = |rgba: &[f32]| -> Vec<f32> {
        rgba.chunks_exact(4).flat_map(|p| (0..3).map(move |c| p[c] * p[3] + bg[c] * (1.0 - p[3]))).collect()
    };
    let mut total = 0.0;
    match field {
        Some(f) => {
            let map = rest.deform(f, "the field")?;
            let sampler = model.deformed_sampler(&map);
            for (cam, observed) in views {
                total += psnr(&over(&model.render_deformed(cam, &sampler, &opts).view.rgba), observed)?;
            }
        }
        None => {
            for (cam, observed) in views {
                total += psnr(&over(&model.render_view(cam, &opts).rgba), observed)?;
            }
        }
    }
    Ok(total / views.len().max(1) as f64)
}

/// The largest |u_n| of `f` and where: the best node, its position refined by the vertex
/// of the parabola through it and its neighbours along s and along t (a bilinear field
/// peaks at a node; the surface it samples peaks between them).
fn peak_of(f: &DisplacementField) -> (f64, [f64; 2]) {
    let (nx, ny) = (f.nx(), f.ny());
    let un = f.u_n();
    let (best, value) =
        un.iter().enumerate().fold((0, 0.0f64), |b, (k, v)| if v.abs() > b.1 { (k, v.abs()) } else { b });
    let (i, j) = (best % nx, best / nx);
    let vertex = |a: f64, b: f64, c: f64| {
        let d = a - 2.0 * b + c;
        if d.abs() > 1e-15 {
            (0.5 * (a - c) / d).clamp(-0.5, 0.5)
        } else {
            0.0
        }
    };
    let at = |ii: usize, jj: usize| un[jj * nx + ii].abs();
    let ds = if i > 0 && i + 1 < nx { vertex(at(i - 1, j), at(i, j), at(i + 1, j)) } else { 0.0 };
    let dt = if j > 0 && j + 1 < ny { vertex(at(i, j - 1), at(i, j), at(i, j + 1)) } else { 0.0 };
    let (hs, ht) = (f.width() / (nx - 1) as f64, f.height() / (ny - 1) as f64);
    (value, [f.node_s(i) + ds * hs, f.node_t(j) + dt * ht])
}

/// u_n of `fitted` against `truth` (RMS on the finer of their grids, peaks refined).
fn score_against(fitted: &DisplacementField, truth: &DisplacementField) -> Result<TruthScore> {
    let (w, h) = (truth.width(), truth.height());
    fitted.check_extent(w, h, "the fitted field")?;
    let (nx, ny) = (fitted.nx().max(truth.nx()), fitted.ny().max(truth.ny()));
    let grid = DisplacementField::zeros(nx, ny, w, h)?;
    let (mut sq, mut n) = (0.0, 0usize);
    for j in 0..ny {
        for i in 0..nx {
            let (s, t) = (grid.node_s(i), grid.node_t(j));
            let (a, b) = (fitted.sample(s, t)[2], truth.sample(s, t)[2]);
            sq += (a - b) * (a - b);
            n += 1;
        }
    }
    let ((tp, tp_at), (fp, fp_at)) = (peak_of(truth), peak_of(fitted));
    Ok(TruthScore {
        rms_u_n_m: (sq / n.max(1) as f64).sqrt(),
        true_peak_m: tp,
        true_peak_at_m: tp_at,
        fitted_peak_m: fp,
        fitted_peak_at_m: fp_at,
        peak_relative_error: if tp > 0.0 { (fp - tp).abs() / tp } else { f64::NAN },
        peak_distance_m: ((fp_at[0] - tp_at[0]).powi(2) + (fp_at[1] - tp_at[1]).powi(2)).sqrt(),
    })
}

/// RMS of u_n between two fields over the sheet.
fn rms_u_n(a: &DisplacementField, b: &DisplacementField) -> Result<f64> {
    Ok(score_against(a, b)?.rms_u_n_m)
}
