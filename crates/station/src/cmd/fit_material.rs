//! `selvedge fit-material`: the fabric's bending rigidity and damping from a filmed
//! sequence of it ringing down (selvedge-fit): each instant's field fitted to its views
//! through the deformed renderer, then the modal free response fitted to the fields.

use crate::output::print_json;
use anyhow::{bail, Context, Result};
use clap::Args;
use indicatif::{ProgressBar, ProgressStyle};
use selvedge_core::checkpoint;
use selvedge_core::dataset::Dataset;
use selvedge_core::deform::RestSheet;
use selvedge_fit::{
    fit_instants, identify_material, FitOptions, FitViews, GridBasis, MaterialFit, MaterialFitOptions,
    MotionObservation,
};
use selvedge_physics::{builtin_materials, Material, Sheet};
use selvedge_types::materials::{MaterialLibrary, MaterialValues};
use selvedge_types::scene::{DisplacementField, SceneSpec};
use selvedge_types::sequence::SequenceIndex;
use selvedge_types::{Clock, MonotonicClock};
use std::path::PathBuf;

/// Arguments of `selvedge fit-material`.
#[derive(Args, Debug, Clone)]
pub struct FitMaterialArgs {
    /// The trained rest model (safetensors).
    #[arg(long)]
    pub model: PathBuf,
    /// The dataset: its scene.toml gives the sheet, its edges, areal density and
    /// prestress (taken as known) and the starting material.
    #[arg(long)]
    pub data: PathBuf,
    /// The sequence index (sequence.json from `selvedge scene --displacement-sequence`):
    /// which views of which split were filmed at which time.
    #[arg(long, value_name = "INDEX.json")]
    pub sequence: PathBuf,
    /// Where to write the identified material: a presets file with one preset,
    /// `fitted` (use it with `--materials` and `material.preset = "fitted"`).
    #[arg(long, value_name = "material.toml")]
    pub out: PathBuf,
    /// Material presets the scene's preset resolves against (default: the built-in ones).
    #[arg(long)]
    pub materials: Option<PathBuf>,
    /// Centre the search on this bending rigidity, N·m, instead of the scene's.
    #[arg(long)]
    pub start_rigidity: Option<f64>,
    /// Start from this damping ratio instead of the scene's.
    #[arg(long)]
    pub start_damping: Option<f64>,
    /// Modes in the model of the motion.
    #[arg(long, default_value_t = MaterialFitOptions::default().modes)]
    pub modes: usize,
    /// Elements along the sheet's longer side for the modes.
    #[arg(long, default_value_t = MaterialFitOptions::default().mesh)]
    pub mesh: usize,
    /// Descent steps per instant (each starts from the previous instant's field).
    #[arg(long, default_value_t = 60)]
    pub iterations: usize,
    /// Pixels per descent step.
    #[arg(long, default_value_t = 2048)]
    pub batch: usize,
    /// Weight of the grid's bending prior.
    #[arg(long, default_value_t = 1e-4)]
    pub prior: f64,
    /// Use the sequence's exact fields (its `truth` files) instead of fitting them to the
    /// views: the mechanics alone, to tell the two stages' errors apart.
    #[arg(long)]
    pub from_truth: bool,
    /// Seed of the pixel draws.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Print the summary as JSON.
    #[arg(long)]
    pub json: bool,
}

/// What `fit-material` prints with `--json`.
#[derive(Debug, serde::Serialize)]
pub struct MaterialSummary {
    /// The identification.
    pub fit: MaterialFit,
    /// The scene's own material (for a generated sequence, the truth).
    pub scene_bending_rigidity_n_m: f64,
    /// The scene's damping ratio.
    pub scene_damping_ratio: f64,
    /// The bending rigidity the search was centred on (the scene's unless
    /// `--start-rigidity`).
    pub start_bending_rigidity_n_m: f64,
    /// The damping ratio the search started from.
    pub start_damping_ratio: f64,
    /// Instants used.
    pub instants: usize,
    /// Seconds fitting the instants' fields to their views (0 with --from-truth).
    pub seconds_fields: f64,
    /// RMS of the fitted fields against the sequence's exact ones, metres (when known).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub fields_rms_error_m: Option<f64>,
    /// The presets file written.
    pub out: PathBuf,
}

/// Runs the command.
pub fn run(a: FitMaterialArgs) -> Result<MaterialSummary> {
    let scene_path = a.data.join("scene.toml");
    if !scene_path.is_file() {
        bail!("{}: not found; fit-material needs the sheet the model shows", scene_path.display());
    }
    let spec = SceneSpec::load(&scene_path)?;
    let library = match &a.materials {
        Some(p) => MaterialLibrary::load(p)?,
        None => builtin_materials()?,
    };
    let mut sheet = Sheet::from_scene(&spec, &library, &scene_path.display().to_string())?;
    let mut start = *sheet.material.values();
    let scene_material = (sheet.material.bending_rigidity(), start.damping_ratio);
    if let Some(d) = a.start_rigidity {
        start.bending_rigidity_n_m = Some(d);
    }
    if let Some(z) = a.start_damping {
        start.damping_ratio = z;
    }
    sheet.material = Material::new(start).context("--start-rigidity / --start-damping")?;
    let peek = SequenceIndex::load(&a.sequence, None)?;
    let dataset = Dataset::load(&a.data, &peek.split)
        .with_context(|| format!("loading split {:?} of {}", peek.split, a.data.display()))?;
    let index = SequenceIndex::load(&a.sequence, Some(dataset.frames.len()))?;
    let base = a.sequence.parent().map(PathBuf::from).unwrap_or_default();
    let truths: Option<Vec<DisplacementField>> = index
        .frames
        .iter()
        .map(|f| f.truth.as_ref().map(|t| DisplacementField::load(base.join(t))))
        .collect::<Option<Result<Vec<_>, _>>>()
        .transpose()?;
    let times_s: Vec<f64> = index.frames.iter().map(|f| f.time_s).collect();
    let clock = MonotonicClock::new();
    let (fields, seconds_fields): (Vec<DisplacementField>, f64) = if a.from_truth {
        match &truths {
            Some(t) => (t.clone(), 0.0),
            None => bail!("--from-truth: {} has instants without a truth field", a.sequence.display()),
        }
    } else {
        let model = checkpoint::load(&a.model)?;
        let (_, rest) = RestSheet::from_scene_file(&scene_path)?;
        let (rest, _) = model.fit_band(&rest);
        let background = [1.0f32; 3];
        let mut instants = Vec::with_capacity(index.frames.len());
        for f in &index.frames {
            let frames = f.views.iter().map(|&v| &dataset.frames[v]);
            instants.push(FitViews::from_images(
                &model,
                frames.map(|fr| (fr.name.clone(), fr.camera, &fr.image)),
                background,
            )?);
        }
        let basis = GridBasis::new(&sheet, a.prior);
        let options = FitOptions {
            iterations: a.iterations,
            seconds: 600.0,
            batch: a.batch,
            seed: a.seed,
            report_pixels: 4096,
            ..FitOptions::default()
        };
        let bar = if a.json {
            ProgressBar::hidden()
        } else {
            let b = ProgressBar::new((instants.len() * a.iterations) as u64);
            b.set_style(
                ProgressStyle::with_template("{elapsed_precise} [{bar:30}] instant {msg}")
                    .unwrap_or_else(|_| ProgressStyle::default_bar()),
            );
            b
        };
        let t0 = clock.now();
        let n = instants.len();
        let outcomes = fit_instants(&clock, &model, &rest, &instants, &basis, &options, |k, p| {
            bar.set_position((k * a.iterations + p.iteration) as u64);
            bar.set_message(format!("{}/{n}, loss {:.6}", k + 1, p.loss));
        })?;
        bar.finish_and_clear();
        (outcomes.into_iter().map(|o| o.field).collect(), clock.now().seconds_since(t0))
    };
    let fields_rms_error_m = match (&truths, a.from_truth) {
        (Some(t), false) => Some(rms_between(&fields, t)?),
        _ => None,
    };
    let obs = MotionObservation { times_s, fields };
    let options = MaterialFitOptions { modes: a.modes, mesh: a.mesh, ..MaterialFitOptions::default() };
    let fit = identify_material(&clock, &sheet, &obs, &options)?;
    let fitted = MaterialValues {
        bending_rigidity_n_m: Some(fit.bending_rigidity_n_m.value),
        damping_ratio: fit.damping_ratio.value,
        ..start
    };
    write_presets(&a.out, &fitted, &fit)?;
    let summary = MaterialSummary {
        scene_bending_rigidity_n_m: scene_material.0,
        scene_damping_ratio: scene_material.1,
        start_bending_rigidity_n_m: sheet.material.bending_rigidity(),
        start_damping_ratio: start.damping_ratio,
        instants: obs.fields.len(),
        seconds_fields,
        fields_rms_error_m,
        out: a.out.clone(),
        fit,
    };
    if a.json {
        print_json(&summary)?;
    } else {
        let f = &summary.fit;
        let line = |name: &str, e: &selvedge_fit::Estimate| {
            format!(
                "{name} {:.4e} ± {:.1} % ({})",
                e.value,
                100.0 * e.relative_error.min(99.99),
                if e.determined { "determined" } else { "NOT determined" }
            )
        };
        eprintln!(
            "from {} instants: {}; {}; bending holds {:.1} % of the moving stiffness; residual {:.2} mm of {:.2} mm; wrote {}",
            summary.instants,
            line("bending rigidity", &f.bending_rigidity_n_m),
            line("damping ratio", &f.damping_ratio),
            100.0 * f.bending_share,
            1e3 * f.residual_rms_m,
            1e3 * f.observed_rms_m,
            a.out.display()
        );
        if let Some(r) = &f.reason {
            eprintln!("  {r}");
        }
    }
    Ok(summary)
}

/// RMS of u_n over all instants, `a` against `b` (sampled on `b`'s grid).
fn rms_between(a: &[DisplacementField], b: &[DisplacementField]) -> Result<f64> {
    let (mut sq, mut n) = (0.0, 0usize);
    for (fa, fb) in a.iter().zip(b) {
        for j in 0..fb.ny() {
            for i in 0..fb.nx() {
                let (s, t) = (fb.node_s(i), fb.node_t(j));
                sq += (fa.sample(s, t)[2] - fb.node(i, j)[2]).powi(2);
                n += 1;
            }
        }
    }
    if n == 0 {
        bail!("no nodes to compare");
    }
    Ok((sq / n as f64).sqrt())
}

/// Writes `values` as the presets file `path` with one preset, `fitted`, and the fit's
/// uncertainties as comments.
fn write_presets(path: &std::path::Path, values: &MaterialValues, fit: &MaterialFit) -> Result<()> {
    let mut table = std::collections::BTreeMap::new();
    table.insert("fitted".to_string(), *values);
    let body = toml::to_string(&table).context("writing the material as TOML")?;
    let note = |e: &selvedge_fit::Estimate| {
        format!(
            "±{:.1} % at 1σ, {}",
            100.0 * e.relative_error.min(99.99),
            if e.determined { "determined" } else { "NOT determined by the sequence" }
        )
    };
    let text = format!(
        "# Identified by `selvedge fit-material` from a ringing sequence.\n# bending_rigidity_n_m {}\n# damping_ratio {}\n# The other values are the scene's, taken as known.\n{body}",
        note(&fit.bending_rigidity_n_m),
        note(&fit.damping_ratio)
    );
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    }
    std::fs::write(path, text).with_context(|| format!("writing {}", path.display()))?;
    // What was written must read back as a presets file.
    MaterialLibrary::load(path).with_context(|| format!("reading back {}", path.display()))?;
    Ok(())
}
