//! `selvedge demo`: the main job on the built-in default — generate the tapestry, train,
//! render its test views and print PSNR/SSIM; then press the fabric 6 cm deep with the
//! sheet solver and score the deformed render against the generator's exact ground
//! truth of the pressed sheet.

use crate::output::{print_eval, print_json};
use anyhow::{Context, Result};
use clap::Args;
use selvedge_core::dataset::Dataset;
use selvedge_core::metrics::{evaluate_split, EvalReport};
use selvedge_physics::{builtin_materials, solve_static, LoadCase, PointLoad, Sheet, SheetMesh, DEFAULT_MESH};
use selvedge_synth::{generate_tapestry, TapestryOptions};
use selvedge_types::scene::{DisplacementField, SceneSpec};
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
    let trained = super::train::run(super::train::TrainArgs {
        data: scene.clone(),
        out: model.clone(),
        seconds: plan.seconds,
        steps: plan.steps,
        seed: a.seed,
        holdout: "test".into(),
        eval_every: 30.0,
        json: false,
    })?;
    eprintln!("[4/6] rendering the test views to {}", pred.display());
    super::render::run(super::render::RenderArgs {
        model: model.clone(),
        data: scene.clone(),
        split: "test".into(),
        out: pred.clone(),
        displacement: None,
        gpu: false,
        json: false,
    })?;
    eprintln!("[5/6] scoring against the generator's ground truth");
    let test = score(&scene, "test", &pred)?;
    eprintln!("[6/6] rendering the pressed tapestry (--displacement) and scoring it against the pressed ground truth");
    super::render::run(super::render::RenderArgs {
        model,
        data: pressed.clone(),
        split: "deformed_test".into(),
        out: pressed_pred.clone(),
        displacement: Some(press),
        gpu: false,
        json: false,
    })?;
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
