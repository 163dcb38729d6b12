//! `selvedge demo`: the main job on the built-in default — generate the tapestry, train,
//! render its test views and print PSNR/SSIM; press the fabric 6 cm deep with the sheet
//! solver and score the deformed render against the generator's exact ground truth of the
//! pressed sheet; bake the model onto its sheet and score the surface renderer the same
//! way; then run the station on the bundled visit (a press, a drag, a pinch on a
//! touchscreen and a tilt of the IMU; `tests/fixtures/station/`), writing its frames as
//! PNGs and one animated PNG and printing FPS and latency. The scene and model are kept
//! in the output folder and reused by the next run with the same settings (`--fresh`
//! rebuilds them); `--window` shows the station in a window as it runs, drawn by the
//! baked surface on wgpu.

use crate::output::{print_eval, print_json, print_moved};
use anyhow::{bail, Context, Result};
use clap::Args;
use indicatif::{ProgressBar, ProgressStyle};
use selvedge_core::checkpoint;
use selvedge_core::dataset::Dataset;
use selvedge_core::deform::RestSheet;
use selvedge_core::metrics::{evaluate_moved, evaluate_split, EvalReport, Lpips, MOVED_THRESHOLD};
use selvedge_core::render::RenderOptions;
use selvedge_core::train::{train_within, Budget, TrainEvent, TrainOutcome, Trainer, TrainingSetup};
use selvedge_core::{NerfModel, TrainConfig};
use selvedge_display::headless::render_split;
use selvedge_physics::{builtin_materials, solve_static, LoadCase, PointLoad, Sheet, SheetMesh, DEFAULT_MESH};
use selvedge_runtime::config::RendererChoice;
use selvedge_runtime::StationConfig;
use selvedge_synth::{generate_tapestry, TapestryOptions};
use selvedge_types::scene::{DisplacementField, SceneSpec};
use selvedge_types::MonotonicClock;
use std::path::{Path, PathBuf};

use super::station::{print_station, run_station, stop_on_ctrl_c, StationRun};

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
    /// Rebuild the scene and the model even when the output folder has them.
    #[arg(long)]
    pub fresh: bool,
    /// Show the station in a window (real time) instead of only writing its frames.
    #[arg(long)]
    pub window: bool,
    /// The bundled station recordings (press-drag-pinch.hid, tilt.serial).
    #[arg(long, default_value = concat!(env!("CARGO_MANIFEST_DIR"), "/../../tests/fixtures/station"))]
    pub recordings: PathBuf,
}

/// What the cached scene and model were made with (`demo.json` in the output folder).
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
struct DemoStamp {
    res: u32,
    train_views: usize,
    test_views: usize,
    seed: u64,
    seconds: Option<f64>,
    steps: Option<u32>,
    train_steps: u64,
    train_seconds: f64,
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

/// Scores `pred` against split `split` of dataset `data` on white (LPIPS too when the
/// weights are there) and prints the table.
fn score(data: &Path, split: &str, pred: &Path, lpips: Option<&Lpips>) -> Result<EvalReport> {
    let dataset =
        Dataset::load(data, split).with_context(|| format!("loading split {split:?} of {}", data.display()))?;
    let report = evaluate_split(&dataset, pred, [1.0; 3], lpips)?;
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
    let TrainingSetup { data, mut model, holdout, .. } = setup;
    let fit = super::train::dataset_lighting(&data, None)?;
    if let Some(f) = &fit {
        eprintln!(
            "  lighting fitted over {} sheet points (rest normals within {:.0}° of the sheet's)",
            f.points[0] + f.points[1],
            f.normal_spread_deg
        );
    }
    model.lighting = fit.map(|f| f.lighting);
    let mut trainer = Trainer::new(model, &data, TrainConfig::default(), seed);
    let clock = MonotonicClock::new();
    let bar = ProgressBar::new(1000);
    bar.set_style(
        ProgressStyle::with_template("  training {elapsed_precise} [{bar:30}] {percent:>3}% {msg}")
            .unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
    let mut held_out = String::new();
    let outcome = train_within(&mut trainer, budget, holdout.as_ref(), &clock, |event| match event {
        TrainEvent::Holdout(p) => held_out = format!(", held-out {:.2} dB", p.holdout_psnr_db),
        TrainEvent::Step { stats, progress, .. } if stats.step % 10 == 0 => {
            bar.set_position((progress * 1000.0) as u64);
            bar.set_message(format!("step {} loss {:.5}{held_out}", stats.step, stats.loss));
        }
        TrainEvent::Step { .. } => {}
    });
    bar.finish_and_clear();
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
        Some(p) => {
            let (rest, field) = RestSheet::with_field(data, p)?;
            Some(((model.fit_band(&rest).0, field), p.display().to_string()))
        }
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

/// The scene, its pressed twin and the trained model: reused from `out` when its
/// `demo.json` says they were made with this plan, else made (and stamped).
fn scene_and_model(a: &DemoArgs, plan: &DemoPlan, out: &Path) -> Result<DemoStamp> {
    let (scene, pressed, press, model) =
        (out.join("scene"), out.join("pressed"), out.join("press.csv"), out.join("model.safetensors"));
    let stamp_path = out.join("demo.json");
    let wanted = |train_steps, train_seconds| DemoStamp {
        res: plan.res,
        train_views: plan.train_views,
        test_views: plan.test_views,
        seed: a.seed,
        seconds: plan.seconds,
        steps: plan.steps,
        train_steps,
        train_seconds,
    };
    if !a.fresh && model.is_file() && scene.join("scene.toml").is_file() && pressed.is_dir() && press.is_file() {
        let cached: Option<DemoStamp> =
            std::fs::read_to_string(&stamp_path).ok().and_then(|t| serde_json::from_str(&t).ok());
        if let Some(c) = cached.filter(|c| *c == wanted(c.train_steps, c.train_seconds)) {
            eprintln!("[1-3/7] reusing the scene and the model in {} (--fresh rebuilds them)", out.display());
            return Ok(c);
        }
    }
    eprintln!("[1/8] generating the tapestry scene in {}", scene.display());
    tapestry(plan, a.seed, &scene, plan.train_views, None)?;
    eprintln!("[2/8] pressing the sheet 6 cm deep at its centre (sheet solver) and rendering the ground truth");
    press_sheet(&scene.join("scene.toml"), [0.5, 0.7], 0.06, &press)?;
    tapestry(plan, a.seed, &pressed, 0, Some(&press))?;
    match (plan.seconds, plan.steps) {
        (Some(s), _) => eprintln!("[3/8] training for {s} s"),
        (None, n) => eprintln!("[3/8] training for {} steps", n.unwrap_or(0)),
    }
    let trained = train(&scene, &model, plan, a.seed)?;
    let stamp = wanted(u64::from(trained.steps), trained.seconds);
    std::fs::write(&stamp_path, serde_json::to_string_pretty(&stamp)?)
        .with_context(|| format!("writing {}", stamp_path.display()))?;
    Ok(stamp)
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
    let trained = scene_and_model(&a, &plan, &a.out)?;
    eprintln!("[4/8] rendering the test views to {}", pred.display());
    let trained_model = checkpoint::load(&model)?;
    render(&trained_model, &scene, "test", &pred, None)?;
    eprintln!("[5/8] scoring against the generator's ground truth");
    // LPIPS needs weights fetched once (`cargo xtask fetch-lpips`); without them the demo
    // scores PSNR and SSIM and says why LPIPS is missing.
    let lpips = match Lpips::load_default() {
        Ok(net) => Some(net),
        Err(e) => {
            eprintln!("LPIPS not scored: {e}");
            None
        }
    };
    let lpips = lpips.as_ref();
    let test = score(&scene, "test", &pred, lpips)?;
    eprintln!("[6/8] rendering the pressed tapestry (--displacement) and scoring it against the pressed ground truth");
    render(&trained_model, &pressed, "deformed_test", &pressed_pred, Some(&press))?;
    let deformed = score(&pressed, "deformed_test", &pressed_pred, lpips)?;
    let moved = {
        let (d, r) = (Dataset::load(&pressed, "deformed_test")?, Dataset::load(&pressed, "test")?);
        evaluate_moved(&d, &r, &pressed_pred, [1.0; 3], MOVED_THRESHOLD)?
    };
    print_moved(&moved);
    let sheet = a.out.join("sheet.safetensors");
    eprintln!("[7/8] baking the model onto its sheet ({}) and scoring the surface renderer", sheet.display());
    let bake = super::bake::run(super::bake::BakeArgs {
        model: model.clone(),
        data: scene.clone(),
        out: sheet.clone(),
        texels_per_m: None,
        sh_degree: selvedge_surface::BakeOptions::default().sh_degree,
        max_views: selvedge_surface::BakeOptions::default().max_views,
        json: false,
    })?;
    let surface_split = |data: &Path, split: &str, out: &Path, displacement: Option<&Path>| -> Result<EvalReport> {
        super::render::run(super::render::RenderArgs {
            model: model.clone(),
            data: data.to_path_buf(),
            split: split.to_string(),
            out: out.to_path_buf(),
            displacement: displacement.map(Path::to_path_buf),
            gpu: false,
            rotate_light_deg: None,
            appearance: None,
            declared_band: false,
            renderer: super::render::RendererArg::Surface,
            surface: Some(sheet.clone()),
            naive_warp: false,
            steps_per_diagonal: None,
            query: super::render::QueryArg::Occupancy,
            refine: 1,
            coarse_levels: None,
            json: false,
        })?;
        score(data, split, out, lpips)
    };
    let surface_test = surface_split(&scene, "test", &a.out.join("surface_test_renders"), None)?;
    let surface_pressed =
        surface_split(&pressed, "deformed_test", &a.out.join("surface_pressed_renders"), Some(&press))?;
    let frames = a.out.join("station");
    let visit = [a.recordings.join("press-drag-pinch.hid"), a.recordings.join("tilt.serial")];
    if let Some(missing) = visit.iter().find(|p| !p.is_file()) {
        bail!("{}: the bundled station recording is missing; give their folder with --recordings", missing.display());
    }
    eprintln!(
        "[8/8] the station: the bundled visit (press, drag, pinch, tilt) replayed {} into {}",
        if a.window { "in a window, in real time, on the baked surface," } else { "lock-step" },
        frames.display()
    );
    let mut config = StationConfig::default();
    config.model.path = model.clone();
    config.model.surface = Some(sheet.clone());
    if a.window {
        // The live window draws the baked surface on wgpu: real time on modest hardware.
        config.render.renderer = RendererChoice::Surface;
    }
    config.dataset.path = scene.clone();
    config.render.size = plan.res.min(128);
    config.render.interactive_size = config.render.size / 2;
    config.output.frames_dir = Some(frames.clone());
    let run = StationRun {
        replay: visit.to_vec(),
        realtime: a.window,
        window: a.window,
        animation: Some(frames.join("station.png")),
        ..StationRun::default()
    };
    let (summary, _) = run_station(config, &run, stop_on_ctrl_c(&run)?)?;
    print_station(&summary);
    if a.json {
        let e = summary.latency_ms.end_to_end;
        print_json(&serde_json::json!({
            "train_steps": trained.train_steps,
            "train_seconds": trained.train_seconds,
            "test": {"psnr_db": test.psnr_db, "ssim": test.ssim, "lpips": test.lpips},
            "pressed": {"psnr_db": deformed.psnr_db, "ssim": deformed.ssim, "lpips": deformed.lpips,
                "moved_psnr_db": moved.psnr_db, "moved_fraction": moved.moved_fraction},
            "surface": {"test": {"psnr_db": surface_test.psnr_db, "ssim": surface_test.ssim,
                    "lpips": surface_test.lpips},
                "pressed": {"psnr_db": surface_pressed.psnr_db, "ssim": surface_pressed.ssim,
                    "lpips": surface_pressed.lpips},
                "bake_seconds": bake.seconds, "bytes": bake.bytes, "nodes": bake.nodes},
            "station": {"frames": summary.frames, "fps": summary.fps,
                "end_to_end_ms": {"mean": e.mean, "p50": e.p50, "p99": e.p99},
                "touches": summary.touches.len(), "frames_sha256": summary.frames_sha256},
        }))?;
    }
    Ok(())
}
