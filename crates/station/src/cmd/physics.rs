//! `selvedge physics solve | modes | simulate | network`: the sheet solver on a scene's
//! fabric (DESIGN §8 formats): static displacement under a load file, natural
//! frequencies, a modal simulation in wind written frame by frame, and the deformation
//! network trained for a load with its error against the solver as it learns.

use std::path::{Path, PathBuf};

use anyhow::{bail, Context, Result};
use clap::{Args, Subcommand, ValueEnum};
use selvedge_core::network::{learning_curve, LearningPoint, NetworkConfig, NetworkTrainer};
use selvedge_physics::wind::{Wind, WindLevel};
use selvedge_physics::{
    builtin_materials, mesh_for_load, solve_static, LoadCase, ModalBasis, Sheet, SheetMesh, SheetSolver, Simulation,
    SimulationConfig, DEFAULT_MESH,
};
use selvedge_types::load::LoadSpec;
use selvedge_types::materials::MaterialLibrary;
use selvedge_types::scene::{EdgeCondition, SceneSpec};
use selvedge_types::sequence::{SimulationFrame, SimulationIndex, SIMULATION_FORMAT};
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
    /// Train the deformation network for a load from the mechanics alone, scoring u_n
    /// against the sheet solver's as it learns (the network-against-solver curve).
    Network(NetworkArgs),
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
    /// Edge held in the rest state (pinned), or none. A pinned edge also gets gravity
    /// prestress (world −y).
    #[arg(long, value_enum, default_value_t = PinnedEdge::TMax)]
    pinned: PinnedEdge,
    /// Densities below this are empty space.
    #[arg(long, default_value_t = 5.0)]
    threshold: f32,
    /// Print a JSON summary.
    #[arg(long)]
    json: bool,
}

/// `fit-sheet --pinned`: which edge of the fitted sheet hangs from its rail.
#[derive(ValueEnum, Debug, Clone, Copy, PartialEq, Eq)]
#[value(rename_all = "snake_case")]
enum PinnedEdge {
    SMin,
    SMax,
    TMin,
    TMax,
    None,
}

/// `simulate --wind`: the gust model's level (docs/physics.md).
#[derive(ValueEnum, Debug, Clone, Copy, PartialEq, Eq)]
enum WindArg {
    Low,
    Medium,
    High,
}

impl WindArg {
    fn level(self) -> WindLevel {
        match self {
            WindArg::Low => WindLevel::Low,
            WindArg::Medium => WindLevel::Medium,
            WindArg::High => WindLevel::High,
        }
    }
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
    /// silk, cotton, linen and wool of crates/physics/materials.toml).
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
struct NetworkArgs {
    /// The fabric; --mesh is the solver reference's mesh (graded around the load).
    #[command(flatten)]
    sheet: SheetArgs,
    /// The load: load.toml (DESIGN §8); its contacts need a radius (the network's loss
    /// integrates a contact pressure).
    #[arg(long)]
    load: PathBuf,
    /// Adam steps in all.
    #[arg(long, default_value_t = 3000)]
    steps: usize,
    /// Points on the curve (equal pieces of the steps).
    #[arg(long, default_value_t = 6)]
    checkpoints: usize,
    /// Seed of the network's initial weights and collocation.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Print a JSON summary.
    #[arg(long)]
    json: bool,
}

/// `physics network --json`.
#[derive(Debug, Clone, serde::Serialize)]
struct NetworkSummary {
    /// The reference solve (assembly, factor, solve), seconds.
    solver_seconds: f64,
    /// Its unknowns.
    solver_equations: usize,
    /// The network's parameters.
    parameters: usize,
    /// Error against the solver as the network learns.
    curve: Vec<LearningPoint>,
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
    /// Wind level (see docs/physics.md for the gust model).
    #[arg(long, value_enum)]
    wind: Option<WindArg>,
    /// A constant load applied from t = 0.
    #[arg(long)]
    load: Option<PathBuf>,
    /// A load that held the sheet until t = 0 and is let go then: the sheet starts in
    /// the kept modes' static dent under it, at rest, and rings down (what
    /// `fit-material` identifies damping and stiffness from).
    #[arg(long)]
    release: Option<PathBuf>,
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

/// Runs the command.
pub fn run(a: PhysicsArgs) -> Result<()> {
    match a.command {
        PhysicsCommand::Solve(s) => solve(s),
        PhysicsCommand::Modes(m) => modes(m).map(|_| ()),
        PhysicsCommand::Simulate(s) => simulate(s),
        PhysicsCommand::Network(n) => network(n),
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
        None => builtin_materials()?,
    };
    Ok(Sheet::from_scene(&scene, &library, &a.scene.display().to_string())?)
}

fn build_solver(a: &SheetArgs) -> Result<SheetSolver> {
    let sheet = load_sheet(a)?;
    let mesh = SheetMesh::with_long_side(a.mesh, sheet.size);
    SheetSolver::new(sheet, mesh).with_context(|| format!("building the sheet of {}", a.scene.display()))
}

fn load_case(path: &Path) -> Result<LoadCase> {
    Ok(LoadCase::from_spec(&LoadSpec::load(path)?))
}

fn network(a: NetworkArgs) -> Result<()> {
    if a.steps == 0 || a.checkpoints == 0 {
        bail!("--steps {} --checkpoints {}: both must be at least 1", a.steps, a.checkpoints);
    }
    let load = load_case(&a.load)?;
    let sheet = load_sheet(&a.sheet)?;
    let clock = MonotonicClock::new();
    let t0 = clock.now();
    let what = || format!("solving {} under {}", a.sheet.scene.display(), a.load.display());
    let solver = SheetSolver::new(sheet.clone(), mesh_for_load(&sheet, a.sheet.mesh, &load)).with_context(what)?;
    let reference = solver.solve(&load).with_context(what)?;
    let solver_seconds = clock.now().seconds_since(t0);
    let mut trainer = NetworkTrainer::new(sheet, load, NetworkConfig::default(), a.seed)
        .with_context(|| format!("the deformation network for {}", a.load.display()))?;
    let curve =
        learning_curve(&mut trainer, a.steps, a.checkpoints, 1e-2, |s, t| reference.sample(s, t)[2], 60, &clock);
    let summary = NetworkSummary {
        solver_seconds,
        solver_equations: solver.equations(),
        parameters: trainer.network().parameter_count(),
        curve,
    };
    if a.json {
        print_json(&summary)?;
    } else {
        eprintln!(
            "solver: {:.3} s, {} unknowns; network: {} parameters",
            solver_seconds, summary.solver_equations, summary.parameters
        );
        for p in &summary.curve {
            eprintln!(
                "{:>6} steps  {:>7.1} s  u_n {:.2} % from the solver's",
                p.steps,
                p.seconds,
                100.0 * p.relative_l2
            );
        }
    }
    Ok(())
}

fn solve(a: SolveArgs) -> Result<()> {
    let clock = MonotonicClock::new();
    let t0 = clock.now();
    let load = load_case(&a.load)?;
    if let Some(depth) = a.depth_m {
        if !(depth.is_finite() && depth > 0.0) {
            bail!("--depth-m {depth}: must be positive");
        }
    }
    let sheet = load_sheet(&a.sheet)?;
    // The field is written on the regular grid of --mesh; the solve itself refines
    // around point forces (see mesh_for_load).
    let grid = SheetMesh::with_long_side(a.sheet.mesh, sheet.size).nodes();
    let solution = solve_static(sheet, a.sheet.mesh, &load, a.depth_m)
        .with_context(|| format!("solving {} under {}", a.sheet.scene.display(), a.load.display()))?;
    let seconds = clock.now().seconds_since(t0);
    solution.displacement.to_field(grid)?.save(&a.out)?;
    let summary = SolveSummary {
        max_abs_u_n_m: solution.max_abs_u_n_m,
        at_m: solution.at_m,
        dofs: solution.equations,
        seconds,
        mesh: solution.mesh_cells,
        load_scale: solution.load_scale,
    };
    if a.json {
        print_json(&summary)?;
    } else {
        eprintln!(
            "max |u_n| = {:.6e} m at ({:.4}, {:.4}) m; {} unknowns; {:.3} s; wrote {}",
            summary.max_abs_u_n_m,
            summary.at_m[0],
            summary.at_m[1],
            summary.dofs,
            seconds,
            a.out.display()
        );
    }
    Ok(())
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
    if a.wind.is_none() && a.load.is_none() && a.release.is_none() {
        bail!("nothing drives the sheet: give --wind, --load and/or --release");
    }
    let solver = build_solver(&a.sheet)?;
    let config = SimulationConfig { modes: a.modes, ..Default::default() };
    let mut sim = Simulation::new(&solver, &config)?;
    if let Some(p) = &a.release {
        sim.release(&load_case(p)?);
    }
    if let Some(p) = &a.load {
        sim.set_constant_load(&load_case(p)?);
    }
    sim.set_wind(a.wind.map(|w| Wind::new(w.level(), solver.sheet().size[0], a.seed)));
    std::fs::create_dir_all(&a.out).with_context(|| format!("creating {}", a.out.display()))?;
    let dt = config.step_s;
    let total_steps = (a.seconds / dt).round() as u64;
    let frame_every = 1.0 / a.fps;
    let mut next_frame = 0.0;
    let mut frames = Vec::new();
    loop {
        let time = sim.time_s();
        if time + 0.5 * dt >= next_frame {
            let field = sim.displacement()?;
            let file = format!("frame_{:04}.csv", frames.len());
            field.save(a.out.join(&file))?;
            frames.push(SimulationFrame { time_s: time, file, max_abs_u_n_m: field.max_abs() });
            next_frame += frame_every;
        }
        if sim.steps() == total_steps {
            break;
        }
        sim.step();
    }
    let index = SimulationIndex {
        format: SIMULATION_FORMAT.to_string(),
        fps: a.fps,
        seconds: a.seconds,
        step_s: dt,
        modes: sim.basis().len(),
        wind: a.wind.map(|w| w.level().name().to_string()),
        released: a.release.as_ref().map(|p| p.display().to_string()),
        frequencies_hz: sim.basis().frequencies_hz(),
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
    use selvedge_core::sheet_fit::{fit_sheet as fit, SheetFitOptions};
    use selvedge_types::scene::{BoundarySpec, MaterialSpec, PrestressSpec, SCENE_FORMAT};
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
    let density = |pts: &[glam::Vec3]| model.density_at(pts);
    let opts = SheetFitOptions { threshold: a.threshold, ..Default::default() };
    let fitted = fit(&density, &model.aabb, facing, opts)?;
    let mut boundary = BoundarySpec::default();
    let edge = match a.pinned {
        PinnedEdge::SMin => Some(&mut boundary.s_min),
        PinnedEdge::SMax => Some(&mut boundary.s_max),
        PinnedEdge::TMin => Some(&mut boundary.t_min),
        PinnedEdge::TMax => Some(&mut boundary.t_max),
        PinnedEdge::None => None,
    };
    let pinned = edge.map(|e| *e = EdgeCondition::Pinned).is_some();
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
