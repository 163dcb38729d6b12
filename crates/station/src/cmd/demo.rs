//! `selvedge demo`: the main job on the built-in default — generate the tapestry, train,
//! render its test views and print PSNR/SSIM; then press the fabric 6 cm deep with the
//! sheet solver and score the deformed render against the generator's exact ground
//! truth of the pressed sheet.

use crate::output::{print_eval, print_json};
use anyhow::{Context, Result};
use clap::Args;
use selvedge_core::checkpoint;
use selvedge_core::dataset::Dataset;
use selvedge_core::deform::RestSheet;
use selvedge_core::metrics::{evaluate_split, EvalReport};
use selvedge_core::render::RenderOptions;
use selvedge_core::train::{train_within, Budget, TrainEvent, TrainOutcome, Trainer, TrainingSetup};
use selvedge_core::{NerfModel, TrainConfig};
use selvedge_display::headless::render_split;
use selvedge_physics::{builtin_materials, solve_static, LoadCase, PointLoad, Sheet, SheetMesh, DEFAULT_MESH};
use selvedge_synth::{generate_tapestry, TapestryOptions};
use selvedge_types::scene::{DisplacementField, SceneSpec};
use selvedge_types::MonotonicClock;
use std::path::{Path, PathBuf};

/// Arguments of `selvedge demo`.
#[derive(Args, Debug, Clone)]
pub struct DemoArgs {
    /// Working folder for the scene, model and renders.
    #[arg(long, default_value = "out/demo")]
    pub out: PathBuf,
    /// Training seconds.
    #[arg(long, default_value_t = 300.0)]
    pub seconds: f64,
    /// Image resolution of the generated scene.
    #[arg(long, default_value_t = 256)]
    pub res: u32,
    /// Seed for the scene and training.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// The whole job in seconds: a 64² scene of 16 training and 3 test views, trained
    /// for 400 steps (what CI runs; scores far below the full demo's).
    #[arg(long, conflicts_with_all = ["seconds", "res"])]
    pub quick: bool,
    /// Print the scores as one JSON document at the end.
    #[arg(long)]
    pub json: bool,
}

/// What the demo's size and training budget are.
struct DemoPlan {
    res: u32,
    train_views: usize,
    test_views: usize,
    seconds: Option<f64>,
    steps: Option<u32>,
}

impl DemoPlan {
    fn of(a: &DemoArgs) -> Self {
        if a.quick {
            DemoPlan { res: 64, train_views: 16, test_views: 3, seconds: None, steps: Some(400) }
        } else {
            DemoPlan { res: a.res, train_views: 60, test_views: 12, seconds: Some(a.seconds), steps: None }
        }
    }
}

/// A fingertip press (1 cm contact) at `at_m` on the sheet of `scene`, scaled to
/// `depth_m` deep, solved on the default mesh and written to `out` as a field CSV.
fn press_sheet(scene: &Path, at_m: [f64; 2], depth_m: f64, out: &Path) -> Result<()> {
    let spec = SceneSpec::load(scene)?;
    let sheet = Sheet::from_scene(&spec, &builtin_materials()?, &scene.display().to_string())?;
    let press = PointLoad { at: at_m, force: [0.0, 0.0, -1.0], radius: 0.01 };
    let load = LoadCase { points: vec![press], ..Default::default() };
    let grid = SheetMesh::with_long_side(DEFAULT_MESH, sheet.size).nodes();
    let solution = solve_static(sheet, DEFAULT_MESH, &load, Some(depth_m))
        .with_context(|| format!("pressing the sheet of {}", scene.display()))?;
    solution.displacement.to_field(grid)?.save(out)?;
    Ok(())
}

/// Scores `pred` against split `split` of dataset `data` on white and prints the table.
fn score(data: &Path, split: &str, pred: &Path) -> Result<EvalReport> {
    let dataset =
        Dataset::load(data, split).with_context(|| format!("loading split {split:?} of {}", data.display()))?;
    let report = evaluate_split(&dataset, pred, [1.0; 3])?;
    print_eval(&report);
    Ok(report)
}

/// Writes the tapestry scene (the pressed one's `deformed_test` split too when
/// `displacement` is given) with the plan's size.
fn tapestry(plan: &DemoPlan, seed: u64, out: &Path, train_views: usize, displacement: Option<&Path>) -> Result<()> {
    let displacement = displacement.map(DisplacementField::load).transpose()?;
    let opts = TapestryOptions {
        resolution: plan.res,
        train_views,
        test_views: plan.test_views,
        seed,
        displacement,
        ..TapestryOptions::default()
    };
    generate_tapestry(&opts, out).with_context(|| format!("writing the scene to {}", out.display()))?;
    Ok(())
}

/// Trains a model on `scene` within the plan's budget and writes it to `out`, printing
/// progress now and then.
fn train(scene: &Path, out: &Path, plan: &DemoPlan, seed: u64) -> Result<TrainOutcome> {
    let budget = match (plan.seconds, plan.steps) {
        (Some(s), _) => Budget::Seconds(s),
        (None, n) => Budget::Steps(n.unwrap_or(0)),
    };
    let setup = TrainingSetup::load(scene, seed, "test", 30.0)?;
    if let Some(problem) = &setup.holdout_problem {
        eprintln!("warning: no held-out PSNR during training: {problem}");
    }
    let TrainingSetup { data, model, holdout, .. } = setup;
    let mut trainer = Trainer::new(model, &data, TrainConfig::default(), seed);
    let clock = MonotonicClock::new();
    let outcome = train_within(&mut trainer, budget, holdout.as_ref(), &clock, |event| match event {
        TrainEvent::Holdout(p) => {
            eprintln!("  {:.0} s, step {}: held-out {:.2} dB", p.seconds, p.step, p.holdout_psnr_db)
        }
        TrainEvent::Step { stats, .. } if stats.step % 500 == 0 => {
            eprintln!("  step {}: loss {:.5}", stats.step, stats.loss)
        }
        TrainEvent::Step { .. } => {}
    });
    if let Some(parent) = out.parent().filter(|p| !p.as_os_str().is_empty()) {
        std::fs::create_dir_all(parent).with_context(|| format!("creating {}", parent.display()))?;
    }
    checkpoint::save(trainer.model(), out, &[("dataset".to_string(), scene.display().to_string())])?;
    eprintln!("trained {} steps in {:.1} s; wrote {}", outcome.steps, outcome.seconds, out.display());
    Ok(outcome)
}

/// Renders `split` of `data` into `out` on the CPU, deformed by the field at
/// `displacement` (on the sheet of `data`'s scene.toml) when given.
fn render(model: &NerfModel, data: &Path, split: &str, out: &Path, displacement: Option<&Path>) -> Result<()> {
    let cams = Dataset::load_cameras_only(data, split)
        .with_context(|| format!("loading cameras of split {split:?} of {}", data.display()))?;
    std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
    let deformation = match displacement {
        Some(p) => Some((RestSheet::with_field(data, p)?, p.display().to_string())),
        None => None,
    };
    let map = match &deformation {
        Some(((rest, field), origin)) => Some(rest.deform(field, origin)?),
        None => None,
    };
    let sampler = map.as_ref().map(|m| model.deformed_sampler(m));
    let done = render_split(model, &cams.frames, sampler.as_ref(), None, out, &RenderOptions::default(), |_| {})?;
    eprintln!("rendered {} views to {} ({:.3} s/view)", done.views, out.display(), done.seconds_per_view);
    Ok(())
}

/// Runs the command.
pub fn run(a: DemoArgs) -> Result<()> {
    let plan = DemoPlan::of(&a);
    let scene = a.out.join("scene");
    let model = a.out.join("model.safetensors");
    let pred = a.out.join("test_renders");
    let press = a.out.join("press.csv");
    let pressed = a.out.join("pressed");
    let pressed_pred = a.out.join("pressed_renders");
    eprintln!("[1/6] generating the tapestry scene in {}", scene.display());
    tapestry(&plan, a.seed, &scene, plan.train_views, None)?;
    eprintln!("[2/6] pressing the sheet 6 cm deep at its centre (sheet solver) and rendering the ground truth");
    press_sheet(&scene.join("scene.toml"), [0.5, 0.7], 0.06, &press)?;
    tapestry(&plan, a.seed, &pressed, 0, Some(&press))?;
    match (plan.seconds, plan.steps) {
        (Some(s), _) => eprintln!("[3/6] training for {s} s"),
        (None, n) => eprintln!("[3/6] training for {} steps", n.unwrap_or(0)),
    }
    let trained = train(&scene, &model, &plan, a.seed)?;
    eprintln!("[4/6] rendering the test views to {}", pred.display());
    let trained_model = checkpoint::load(&model)?;
    render(&trained_model, &scene, "test", &pred, None)?;
    eprintln!("[5/6] scoring against the generator's ground truth");
    let test = score(&scene, "test", &pred)?;
    eprintln!("[6/6] rendering the pressed tapestry (--displacement) and scoring it against the pressed ground truth");
    render(&trained_model, &pressed, "deformed_test", &pressed_pred, Some(&press))?;
    let deformed = score(&pressed, "deformed_test", &pressed_pred)?;
    if a.json {
        print_json(&serde_json::json!({
            "train_steps": trained.steps,
            "train_seconds": trained.seconds,
            "test": {"psnr_db": test.psnr_db, "ssim": test.ssim},
            "pressed": {"psnr_db": deformed.psnr_db, "ssim": deformed.ssim},
        }))?;
    }
    Ok(())
}
