//! `selvedge physics solve | modes | simulate`: the sheet solver on a scene's fabric
//! (DESIGN §8 formats): static displacement under a load file, natural frequencies, and
//! a modal simulation in wind written frame by frame.

use std::path::{Path, PathBuf};

use anyhow::{bail, Context, Result};
use clap::{Args, Subcommand};
use selvedge_core::physics::wind::{add_wind_forces, Wind, WindLevel};
use selvedge_core::physics::{
    mesh_for_load, LoadCase, ModalBasis, ModalDynamics, Sheet, SheetMesh, SheetSolver, DEFAULT_MESH,
};
use selvedge_types::load::LoadSpec;
use selvedge_types::materials::MaterialLibrary;
use selvedge_types::scene::{DisplacementField, SceneSpec};
use selvedge_types::{Clock, MonotonicClock};

use crate::output::print_json;

/// Arguments of `selvedge physics`.
#[derive(Args, Debug, Clone)]
pub struct PhysicsArgs {
    #[command(subcommand)]
    command: PhysicsCommand,
}

#[derive(Subcommand, Debug, Clone)]
enum PhysicsCommand {
    /// Static displacement of the sheet under point loads and pressure.
    Solve(SolveArgs),
    /// Natural frequencies of the sheet's transverse motion.
    Modes(ModesArgs),
    /// Modal simulation in wind (and an optional constant load), one field per frame.
    Simulate(SimulateArgs),
    /// Fit the rest frame (plane + folds) to a trained density; writes scene.toml and
    /// rest_offset.csv for a dataset that came without them.
    FitSheet(FitSheetArgs),
}

#[derive(Args, Debug, Clone)]
struct FitSheetArgs {
    /// Trained model (safetensors).
    #[arg(long)]
    model: PathBuf,
    /// Dataset whose cameras say which side of the sheet is the front (optional).
    #[arg(long)]
    data: Option<PathBuf>,
    /// Output folder (created): scene.toml and rest_offset.csv.
    #[arg(long)]
    out: PathBuf,
    /// Material preset written into scene.toml.
    #[arg(long, default_value = "wool")]
    preset: String,
    /// Edge held in the rest state: s_min, s_max, t_min, t_max (pinned) or none. A pinned
    /// edge also gets gravity prestress (world −y).
    #[arg(long, default_value = "t_max")]
    pinned: String,
    /// Densities below this are empty space.
    #[arg(long, default_value_t = 5.0)]
    threshold: f32,
    /// Print a JSON summary.
    #[arg(long)]
    json: bool,
}

/// What every physics command needs to build the sheet.
#[derive(Args, Debug, Clone)]
struct SheetArgs {
    /// The fabric: scene.toml (DESIGN §8).
    #[arg(long)]
    scene: PathBuf,
    /// Elements along the sheet's longer side (bicubic Hermite rectangles).
    #[arg(long, default_value_t = DEFAULT_MESH)]
    mesh: usize,
    /// Material presets to resolve `material.preset` against (default: the built-in
    /// configs/materials.toml).
    #[arg(long)]
    materials: Option<PathBuf>,
}

#[derive(Args, Debug, Clone)]
struct SolveArgs {
    #[command(flatten)]
    sheet: SheetArgs,
    /// The loads: load.toml (DESIGN §8).
    #[arg(long)]
    load: PathBuf,
    /// Displacement field to write (CSV on the regular grid of --mesh).
    #[arg(long)]
    out: PathBuf,
    /// Scale every load so that the largest |u_n| is this many metres (linear theory:
    /// "press it 6 cm deep"); the JSON reports the factor.
    #[arg(long)]
    depth_m: Option<f64>,
    /// Print a JSON summary.
    #[arg(long)]
    json: bool,
}

#[derive(Args, Debug, Clone)]
struct ModesArgs {
    #[command(flatten)]
    sheet: SheetArgs,
    /// How many modes.
    #[arg(long, default_value_t = 16)]
    count: usize,
    /// Print JSON.
    #[arg(long)]
    json: bool,
}

#[derive(Args, Debug, Clone)]
struct SimulateArgs {
    #[command(flatten)]
    sheet: SheetArgs,
    /// Wind level: low, medium or high (see docs/physics.md for the gust model).
    #[arg(long)]
    wind: Option<String>,
    /// A constant load applied from t = 0.
    #[arg(long)]
    load: Option<PathBuf>,
    /// Simulated seconds.
    #[arg(long, default_value_t = 2.0)]
    seconds: f64,
    /// Frames per second written.
    #[arg(long, default_value_t = 30.0)]
    fps: f64,
    /// Modes kept.
    #[arg(long, default_value_t = 64)]
    modes: usize,
    /// Gust seed.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Output folder (created): frame_NNNN.csv and index.json.
    #[arg(long)]
    out: PathBuf,
    /// Print the index as JSON.
    #[arg(long)]
    json: bool,
}

/// `physics solve --json`.
#[derive(Debug, serde::Serialize)]
pub struct SolveSummary {
    /// Largest |u_n|, metres.
    pub max_abs_u_n_m: f64,
    /// Where, (s, t) metres.
    pub at_m: [f64; 2],
    /// Free unknowns of the discretisation.
    pub dofs: usize,
    /// Wall time of assembly + solve.
    pub seconds: f64,
    /// Elements (s, t).
    pub mesh: [usize; 2],
    /// Factor the loads were scaled by (1 without --depth-m).
    pub load_scale: f64,
}

/// `physics modes --json`.
#[derive(Debug, serde::Serialize)]
pub struct ModesSummary {
    /// Natural frequencies, Hz, ascending.
    pub frequencies_hz: Vec<f64>,
    /// Free transverse unknowns.
    pub dofs: usize,
    /// Wall time.
    pub seconds: f64,
}

#[derive(Debug, serde::Serialize)]
struct FrameEntry {
    time_s: f64,
    file: String,
    max_abs_u_n_m: f64,
}

#[derive(Debug, serde::Serialize)]
struct SimulationIndex {
    format: &'static str,
    fps: f64,
    seconds: f64,
    step_s: f64,
    modes: usize,
    wind: Option<String>,
    frequencies_hz: Vec<f64>,
    frames: Vec<FrameEntry>,
}

/// Runs the command.
pub fn run(a: PhysicsArgs) -> Result<()> {
    match a.command {
        PhysicsCommand::Solve(s) => solve(s).map(|_| ()),
        PhysicsCommand::Modes(m) => modes(m).map(|_| ()),
        PhysicsCommand::Simulate(s) => simulate(s),
        PhysicsCommand::FitSheet(f) => fit_sheet(f),
    }
}

fn load_sheet(a: &SheetArgs) -> Result<Sheet> {
    if !(2..=1024).contains(&a.mesh) {
        bail!("--mesh {}: must be between 2 and 1024 elements along the longer side", a.mesh);
    }
    let scene = SceneSpec::load(&a.scene)?;
    let library = match &a.materials {
        Some(p) => MaterialLibrary::load(p)?,
        None => MaterialLibrary::builtin()?,
    };
    Ok(Sheet::from_scene(&scene, &library, &a.scene.display().to_string())?)
}

fn build_solver(a: &SheetArgs) -> Result<SheetSolver> {
    let sheet = load_sheet(a)?;
    let mesh = SheetMesh::with_long_side(a.mesh, sheet.size);
    SheetSolver::new(sheet, mesh).with_context(|| format!("building the sheet of {}", a.scene.display()))
}

fn load_case(path: &Path) -> Result<(LoadCase, Vec<[f64; 2]>)> {
    let spec = LoadSpec::load(path)?;
    let points = spec.point.iter().map(|p| p.at_m).collect();
    Ok((LoadCase::from_spec(&spec), points))
}

/// A fingertip press (1 cm contact) at `at_m` on `scene`'s sheet, scaled to `depth_m`,
/// solved on the default mesh and written to `out` (what `demo` shows the visitor's press with).
pub fn solve_press(scene: &Path, at_m: [f64; 2], depth_m: f64, out: &Path) -> Result<SolveSummary> {
    let dir = out.parent().unwrap_or_else(|| Path::new("."));
    let load = dir.join("press_load.toml");
    let text = format!("[[point]]\nat_m = [{}, {}]\nforce_n = [0.0, 0.0, -1.0]\nradius_m = 0.01\n", at_m[0], at_m[1]);
    std::fs::write(&load, text).with_context(|| format!("writing {}", load.display()))?;
    solve(SolveArgs {
        sheet: SheetArgs { scene: scene.to_path_buf(), mesh: DEFAULT_MESH, materials: None },
        load,
        out: out.to_path_buf(),
        depth_m: Some(depth_m),
        json: false,
    })
}

fn solve(a: SolveArgs) -> Result<SolveSummary> {
    let clock = MonotonicClock::new();
    let t0 = clock.now();
    let (load, points) = load_case(&a.load)?;
    let sheet = load_sheet(&a.sheet)?;
    // The field is written on the regular grid of --mesh; the solve itself refines
    // around point forces (see mesh_for_load).
    let grid = SheetMesh::with_long_side(a.sheet.mesh, sheet.size).nodes();
    let mesh = mesh_for_load(&sheet, a.sheet.mesh, &load);
    let solver = SheetSolver::new(sheet, mesh)?;
    let u = solver
        .solve(&load)
        .with_context(|| format!("solving {} under {}", a.sheet.scene.display(), a.load.display()))?;
    let seconds = clock.now().seconds_since(t0);
    let (mut max, at) = u.max_abs_normal(&points);
    let mut load_scale = 1.0;
    let mut u = u;
    if let Some(depth) = a.depth_m {
        if !(depth.is_finite() && depth > 0.0) {
            bail!("--depth-m {depth}: must be positive");
        }
        if max == 0.0 {
            bail!("--depth-m: the load does not move the sheet out of its plane, so it cannot be scaled to a depth");
        }
        load_scale = depth / max;
        u = u.scaled(load_scale);
        max = depth;
    }
    u.to_field(grid)?.save(&a.out)?;
    let summary = SolveSummary {
        max_abs_u_n_m: max,
        at_m: at,
        dofs: solver.equations(),
        seconds,
        mesh: solver.mesh().cells,
        load_scale,
    };
    if a.json {
        print_json(&summary)?;
    } else {
        eprintln!(
            "max |u_n| = {:.6e} m at ({:.4}, {:.4}) m; {} unknowns; {:.3} s; wrote {}",
            max,
            at[0],
            at[1],
            summary.dofs,
            seconds,
            a.out.display()
        );
    }
    Ok(summary)
}

fn modes(a: ModesArgs) -> Result<ModesSummary> {
    if a.count == 0 {
        bail!("--count must be at least 1");
    }
    let clock = MonotonicClock::new();
    let t0 = clock.now();
    let solver = build_solver(&a.sheet)?;
    let basis = ModalBasis::compute(&solver, a.count)?;
    let summary = ModesSummary {
        frequencies_hz: basis.frequencies_hz(),
        dofs: solver.transverse_equations(),
        seconds: clock.now().seconds_since(t0),
    };
    if a.json {
        print_json(&summary)?;
    } else {
        for (i, f) in summary.frequencies_hz.iter().enumerate() {
            println!("{:3}  {:.6} Hz", i + 1, f);
        }
    }
    Ok(summary)
}

fn simulate(a: SimulateArgs) -> Result<()> {
    if !(a.seconds.is_finite() && a.seconds > 0.0 && a.seconds <= 3600.0) {
        bail!("--seconds {}: must be in (0, 3600]", a.seconds);
    }
    if !(a.fps.is_finite() && a.fps > 0.0 && a.fps <= 1000.0) {
        bail!("--fps {}: must be in (0, 1000]", a.fps);
    }
    if a.modes == 0 {
        bail!("--modes must be at least 1");
    }
    let wind_level = match &a.wind {
        Some(w) => Some(WindLevel::parse(w).with_context(|| format!("--wind {w:?}: expected low, medium or high"))?),
        None => None,
    };
    if wind_level.is_none() && a.load.is_none() {
        bail!("nothing drives the sheet: give --wind and/or --load");
    }
    let solver = build_solver(&a.sheet)?;
    let basis = ModalBasis::compute(&solver, a.modes)?;
    let dt = 1e-3;
    let mut dynamics = ModalDynamics::new(&basis, dt)?;
    let mut constant = vec![0.0; basis.len()];
    if let Some(p) = &a.load {
        let (load, _) = load_case(p)?;
        basis.modal_forces(&load, &mut constant);
    }
    let wind = wind_level.map(|w| Wind::new(w, solver.sheet().size[0], a.seed));
    let patterns = wind.as_ref().map(|w| w.modal_patterns(&basis));
    std::fs::create_dir_all(&a.out).with_context(|| format!("creating {}", a.out.display()))?;
    let [ni, nj] = basis.mesh().nodes();
    let size = basis.mesh().size;
    let mut field = DisplacementField::zeros(ni, nj, size[0], size[1])?;
    let total_steps = (a.seconds / dt).round() as u64;
    let frame_every = 1.0 / a.fps;
    let mut next_frame = 0.0;
    let mut frames = Vec::new();
    let mut forces = vec![0.0; basis.len()];
    for step in 0..=total_steps {
        let time = step as f64 * dt;
        if time + 0.5 * dt >= next_frame {
            dynamics.displacement_into(&basis, &mut field)?;
            let file = format!("frame_{:04}.csv", frames.len());
            field.save(a.out.join(&file))?;
            let max_un = field.u_n().iter().fold(0.0f64, |m, x| m.max(x.abs()));
            frames.push(FrameEntry { time_s: time, file, max_abs_u_n_m: max_un });
            next_frame += frame_every;
        }
        if step == total_steps {
            break;
        }
        forces.copy_from_slice(&constant);
        if let (Some(w), Some(p)) = (&wind, &patterns) {
            // Force held over the step: sampled at the step's midpoint.
            add_wind_forces(w, p, time + 0.5 * dt, &mut forces);
        }
        dynamics.step(&forces);
    }
    let index = SimulationIndex {
        format: "selvedge-simulation/1",
        fps: a.fps,
        seconds: a.seconds,
        step_s: dt,
        modes: basis.len(),
        wind: a.wind.clone(),
        frequencies_hz: basis.frequencies_hz(),
        frames,
    };
    let path = a.out.join("index.json");
    let text = serde_json::to_string_pretty(&index)?;
    std::fs::write(&path, text).with_context(|| format!("writing {}", path.display()))?;
    if a.json {
        print_json(&index)?;
    } else {
        eprintln!("wrote {} frames to {}", index.frames.len(), a.out.display());
    }
    Ok(())
}

fn fit_sheet(a: FitSheetArgs) -> Result<()> {
    use selvedge_core::field::FieldBatch;
    use selvedge_core::physics::fit::{fit_sheet as fit, SheetFitOptions};
    use selvedge_types::scene::{BoundarySpec, EdgeCondition, MaterialSpec, PrestressSpec, SCENE_FORMAT};
    let model = selvedge_core::checkpoint::load(&a.model)?;
    let facing = match &a.data {
        Some(d) => {
            let cams = selvedge_core::dataset::Dataset::load_cameras_only(d, "train")
                .with_context(|| format!("loading the cameras of {}", d.display()))?;
            let n = cams.frames.len().max(1) as f32;
            Some(cams.frames.iter().map(|f| f.camera.position()).sum::<glam::Vec3>() / n)
        }
        None => None,
    };
    let density = |pts: &[glam::Vec3]| -> Vec<f32> {
        let mut out = vec![0.0; pts.len()];
        let mut batch = FieldBatch::default();
        let inside: Vec<usize> = (0..pts.len()).filter(|&i| model.aabb.contains(pts[i])).collect();
        for chunk in inside.chunks(4096) {
            batch.clear();
            for &i in chunk {
                batch.positions.push(model.cube.to_unit(pts[i]));
                batch.dirs.push([0.0, 0.0, 1.0]);
            }
            model.field.forward_density(&mut batch);
            for (k, &i) in chunk.iter().enumerate() {
                out[i] = batch.sigma[k];
            }
        }
        out
    };
    let opts = SheetFitOptions { threshold: a.threshold, ..Default::default() };
    let fitted = fit(&density, &model.aabb, facing, opts)?;
    let mut boundary = BoundarySpec::default();
    let pinned = match a.pinned.as_str() {
        "none" => false,
        "s_min" => {
            boundary.s_min = EdgeCondition::Pinned;
            true
        }
        "s_max" => {
            boundary.s_max = EdgeCondition::Pinned;
            true
        }
        "t_min" => {
            boundary.t_min = EdgeCondition::Pinned;
            true
        }
        "t_max" => {
            boundary.t_max = EdgeCondition::Pinned;
            true
        }
        other => bail!("--pinned {other:?}: expected s_min, s_max, t_min, t_max or none"),
    };
    let scene = SceneSpec {
        format: SCENE_FORMAT.to_string(),
        sheet: fitted.sheet.clone(),
        boundary,
        material: MaterialSpec { preset: Some(a.preset.clone()), ..Default::default() },
        prestress: pinned.then_some(PrestressSpec { gravity_m_s2: [0.0, -9.81, 0.0], tension_n_m: [0.0, 0.0] }),
    };
    std::fs::create_dir_all(&a.out).with_context(|| format!("creating {}", a.out.display()))?;
    scene.save(a.out.join("scene.toml"))?;
    fitted.rest_offset.save(a.out.join("rest_offset.csv"))?;
    let summary = serde_json::json!({
        "width_m": fitted.sheet.width_m,
        "height_m": fitted.sheet.height_m,
        "origin_m": fitted.sheet.origin_m,
        "s_axis": fitted.sheet.s_axis,
        "t_axis": fitted.sheet.t_axis,
        "band_m": fitted.sheet.band_m,
        "occupied_samples": fitted.occupied,
        "rms_rest_offset_m": fitted.rms_offset_m,
    });
    if a.json {
        print_json(&summary)?;
    } else {
        eprintln!("wrote {}/scene.toml and rest_offset.csv ({})", a.out.display(), summary);
    }
    Ok(())
}
