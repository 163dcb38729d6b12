//! The station assembled: [`StationSetup`] loads what a config names (model, cameras,
//! sheet, physics), [`Station`] joins the stages — perception → motion (interaction,
//! physics) → frames — and [`Station::run_replay`] drives them lock-step on a virtual
//! clock from recordings: the same recordings give the same frames, bit for bit.

use std::path::PathBuf;
use std::sync::Arc;

use selvedge_core::appearance::Appearance;
use selvedge_core::checkpoint;
use selvedge_core::dataset::Dataset;
use selvedge_core::deform::{DeformError, RestSheet};
use selvedge_core::model::NerfModel;
use selvedge_mock::replay::Replay;
use selvedge_perception::device::DeviceEvent;
use selvedge_perception::pipeline::{PerceptionPipeline, PipelineParams, PipelineStats};
use selvedge_physics::{builtin_materials, PhysicsError, Sheet, SheetMesh, SheetSolver};
use selvedge_surface::BakedSheet;
use selvedge_types::camera::Camera;
use selvedge_types::scene::{DisplacementField, SceneSpec};
use selvedge_types::{Clock, InputFrame, MonotonicClock, Timestamp};

use crate::adaptive::{AdaptiveUpdate, ModeCounts};
use crate::config::RendererChoice;
use crate::config::StationConfig;
use crate::frames::{FrameStage, PeakDisplacement, PixelTotals, StationFrame};
use crate::interaction::{Interaction, InteractionParams, TouchRecord};
use crate::latency::{LatencyBook, LatencySummary, Percentiles, Stage};
use crate::motion::{seconds, MotionStage};
use crate::network_deformer::NetworkCounts;
use crate::physics_stage::{PhysicsCounts, PhysicsStage};
use crate::render_stage::{Backend, GpuBackend, RenderError, RenderStage, SurfaceBackend};

/// Why the station cannot start or stopped.
#[derive(Debug, thiserror::Error)]
pub enum StationError {
    /// The model checkpoint.
    #[error("model {path}: {message}")]
    Model {
        /// The checkpoint.
        path: PathBuf,
        /// What failed.
        message: String,
    },
    /// The dataset's cameras.
    #[error("dataset {path}: {message}")]
    Dataset {
        /// The dataset folder.
        path: PathBuf,
        /// What failed.
        message: String,
    },
    /// scene.toml or a field.
    #[error(transparent)]
    Deform(#[from] DeformError),
    /// The sheet's mechanics.
    #[error("physics of {scene}: {source}")]
    Physics {
        /// The scene file.
        scene: PathBuf,
        /// What failed.
        source: PhysicsError,
    },
    /// A frame.
    #[error(transparent)]
    Render(#[from] RenderError),
    /// The GPU renderer could not start.
    #[error("render.renderer = \"nerf-gpu\": {0}")]
    Gpu(#[from] selvedge_display::gpu::GpuError),
    /// The frame sink (writing PNGs, a window) failed.
    #[error("frame output: {0}")]
    Output(String),
    /// A value of the config is out of range (a config built in code, not read from a
    /// file, is checked here too).
    #[error(transparent)]
    Config(#[from] crate::config::ConfigError),
}

/// Everything a config names, loaded and checked.
#[derive(Debug)]
pub struct StationSetup {
    /// The config.
    pub config: StationConfig,
    /// The trained model at rest.
    pub model: Arc<NerfModel>,
    /// scene.toml.
    pub scene: SceneSpec,
    /// The sheet at rest.
    pub rest: RestSheet,
    /// The starting camera.
    pub camera: Camera,
    /// Its name in the dataset.
    pub view_name: String,
    /// The sheet's solver on the configured mesh.
    pub solver: SheetSolver,
    /// The baked sheet, for the surface renderers (`None` for the NeRF ones).
    pub surface: Option<Arc<BakedSheet>>,
}

impl StationSetup {
    /// Loads the model, the starting camera, the sheet and its solver.
    pub fn load(config: StationConfig) -> Result<Self, StationError> {
        let mut model = checkpoint::load(&config.model.path)
            .map_err(|e| StationError::Model { path: config.model.path.clone(), message: e.to_string() })?;
        match config.model.appearance {
            Some(Appearance::Radiance) => model.lighting = None,
            Some(Appearance::Lit) if model.lighting.is_none() => {
                return Err(StationError::Model {
                    path: config.model.path.clone(),
                    message: "model.appearance = \"lit\", but the model has the radiance appearance (no lighting); \
                              train it with --appearance lit"
                        .into(),
                })
            }
            _ => {}
        }
        let data = &config.dataset;
        let cams = Dataset::load_cameras_only(&data.path, &data.split)
            .map_err(|e| StationError::Dataset { path: data.path.clone(), message: e.to_string() })?;
        let frame = cams.frames.get(data.view).ok_or_else(|| StationError::Dataset {
            path: data.path.clone(),
            message: format!("dataset.view = {}: split {:?} has {} cameras", data.view, data.split, cams.frames.len()),
        })?;
        let scene_path = data.path.join("scene.toml");
        if !scene_path.is_file() {
            return Err(DeformError::MissingScene(scene_path).into());
        }
        let (scene, rest) = RestSheet::from_scene_file(&scene_path)?;
        // The band that moves with the fabric holds all of the model's density there.
        let (rest, _) = model.fit_band(&rest);
        let physics = |source| StationError::Physics { scene: scene_path.clone(), source };
        let library = builtin_materials().map_err(|e| physics(PhysicsError::Scene(e)))?;
        let sheet = Sheet::from_scene(&scene, &library, &scene_path.display().to_string()).map_err(physics)?;
        let mesh = SheetMesh::with_long_side(config.physics.mesh, sheet.size);
        let solver = SheetSolver::new(sheet, mesh).map_err(physics)?;
        let size = config.render.size;
        let surface = if config.render.renderer.is_surface() {
            Some(Arc::new(load_or_bake_surface(&config, &model, &rest)?))
        } else {
            None
        };
        Ok(StationSetup {
            surface,
            camera: frame.camera.resized(size, size),
            view_name: frame.name.clone(),
            model: Arc::new(model),
            scene,
            rest,
            solver,
            config,
        })
    }
}

/// The baked sheet `model.surface` names, or — when it names none or a missing file —
/// the model baked now from the dataset's training cameras (written to the named file,
/// so the next start loads it).
fn load_or_bake_surface(
    config: &StationConfig,
    model: &NerfModel,
    rest: &RestSheet,
) -> Result<BakedSheet, StationError> {
    if let Some(p) = config.model.surface.as_ref().filter(|p| p.is_file()) {
        return selvedge_surface::file::load(p)
            .map_err(|e| StationError::Model { path: p.clone(), message: e.to_string() });
    }
    let data = &config.dataset.path;
    let cams = Dataset::load_cameras_only(data, "train")
        .map_err(|e| StationError::Dataset { path: data.clone(), message: e.to_string() })?;
    let cameras: Vec<Camera> = cams.frames.iter().map(|f| f.camera).collect();
    tracing::info!(views = cameras.len(), "baking the model onto its sheet for the surface renderer");
    let (baked, report) =
        selvedge_surface::bake_sheet(model, rest, &cameras, &selvedge_surface::BakeOptions::default())
            .map_err(|e| StationError::Model { path: config.model.path.clone(), message: format!("baking: {e}") })?;
    tracing::info!(nodes = ?report.nodes, fit_rms = report.fit_rms, "baked");
    if let Some(p) = &config.model.surface {
        let extra = [("model".to_string(), config.model.path.display().to_string())];
        selvedge_surface::file::save(&baked, p, &extra)
            .map_err(|e| StationError::Model { path: p.clone(), message: e.to_string() })?;
    }
    Ok(baked)
}

/// What a run reports (the `--json` output contract, docs/station.md).
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct StationSummary {
    /// Frames rendered.
    pub frames: u64,
    /// What rendered them: `cpu` or the GPU adapter's name.
    pub render_device: String,
    /// Frames per wall-clock second of rendering work.
    pub fps: f64,
    /// Wall time per frame.
    pub frame_ms: Percentiles,
    /// Per stage and end to end.
    pub latency_ms: LatencySummary,
    /// Frames per update mode.
    pub modes: ModeCounts,
    /// Pixels the ray cache reused, repaired and re-marched.
    pub pixels: PixelTotals,
    /// Every touch.
    pub touches: Vec<TouchRecord>,
    /// The deepest displacement (`None`: the sheet never moved).
    pub peak_displacement: Option<PeakDisplacement>,
    /// Hex SHA-256 of every frame's RGBA bytes in order.
    pub frames_sha256: String,
    /// The view at the end.
    pub camera: CameraSummary,
    /// 1 kHz ticks consumed.
    pub ticks: u64,
    /// What physics did.
    pub physics: PhysicsCounts,
    /// What the deformation network did, with `deformation = "network"`.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub network: Option<NetworkCounts>,
    /// What perception saw (connects, disconnects, decode errors, clock resets, …).
    pub perception: PipelineStats,
    /// What the threads of a live run had to cope with (zero in a replay).
    pub live: LiveCounts,
}

/// Trouble a live run met and survived, each also logged when it happened.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize)]
pub struct LiveCounts {
    /// Devices (re)connected.
    pub device_connects: u64,
    /// Devices lost (unplugged, read errors); their drivers reopen them.
    pub device_losses: u64,
    /// Times the tick channel to motion was found full (ticks wait in a backlog).
    pub channel_full: u64,
    /// Ticks dropped because the backlog overflowed (motion stalled for seconds).
    pub ticks_dropped: u64,
    /// Frames rendered from the previous snapshot because motion did not answer in time.
    pub motion_stalls: u64,
    /// Device reads the drivers dropped because the event channel stayed full.
    pub dropped_reads: u64,
}

/// The view at the end of a run.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct CameraSummary {
    /// Zoom relative to the start (a pinch's factor).
    pub zoom: f64,
}

/// The stages joined (see the module docs).
pub struct Station {
    perception: PerceptionPipeline,
    motion: MotionStage,
    frames: FrameStage,
    latency: LatencyBook,
    rest_field: DisplacementField,
    ticks: Vec<InputFrame>,
    frame_period_ns: u64,
    stopwatch: MonotonicClock,
    wall_s: f64,
}

impl std::fmt::Debug for Station {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Station").field("frames", &self.frames.frames()).field("ticks", &self.motion.ticks()).finish()
    }
}

impl Station {
    /// The station of `setup`, its sheet at rest.
    pub fn new(setup: StationSetup) -> Result<Self, StationError> {
        let c = &setup.config;
        c.validate("the station config")?;
        let perception = PerceptionPipeline::new(PipelineParams::default())
            .map_err(|e| StationError::Output(format!("perception: {e}")))?;
        let gravity_world = setup.scene.prestress.as_ref().map_or([0.0; 3], |p| p.gravity_m_s2);
        let params = InteractionParams {
            force: c.force,
            camera: c.camera,
            imu: c.imu,
            intensity: c.intensity,
            gravity_world,
            areal_density: setup.solver.sheet().material.areal_density(),
            render_size: c.render.size,
        };
        let centre = setup.model.aabb.center();
        let interaction = Interaction::new(params, setup.rest.clone(), setup.camera, centre);
        let [nx, ny] = setup.solver.mesh().nodes();
        let physics = PhysicsStage::new(setup.solver, c.physics, &c.force)
            .map_err(|source| StationError::Physics { scene: c.dataset.path.join("scene.toml"), source })?;
        let surface = |gpu: bool| -> Result<Backend, StationError> {
            let sheet = setup.surface.clone().ok_or_else(|| StationError::Model {
                path: c.model.path.clone(),
                message: "the surface renderer needs the baked sheet (model.surface)".into(),
            })?;
            Ok(Backend::Surface(Box::new(SurfaceBackend::new(sheet, [nx, ny], gpu)?)))
        };
        let backend = match c.render.renderer {
            RendererChoice::NerfCpu => Backend::Cpu,
            RendererChoice::NerfGpu => Backend::Gpu(Box::new(GpuBackend::new(&setup.model)?)),
            RendererChoice::Surface => surface(true)?,
            RendererChoice::SurfaceCpu => surface(false)?,
        };
        let render = RenderStage::new(setup.model.clone(), setup.rest.clone(), c.background(), backend);
        let frames =
            FrameStage::new(render, AdaptiveUpdate::new(c.intensity), c.render.size, c.render.interactive_size);
        let s = setup.rest.sheet();
        let rest_field = DisplacementField::zeros(nx, ny, s.width_m, s.height_m).map_err(DeformError::from)?;
        Ok(Station {
            perception,
            motion: MotionStage::new(interaction, physics),
            frames,
            latency: LatencyBook::default(),
            rest_field,
            ticks: Vec::new(),
            frame_period_ns: (1e9 / c.render.frame_rate_hz).round() as u64,
            stopwatch: MonotonicClock::new(),
            wall_s: 0.0,
        })
    }

    /// Takes one device event, first producing (and running) every tick due before it.
    /// Returns the wall time spent.
    pub fn ingest(&mut self, ev: &DeviceEvent) -> f64 {
        let mut spent = self.advance(ev.time());
        let t0 = self.stopwatch.now();
        self.perception.push(ev);
        spent += seconds(t0, self.stopwatch.now());
        spent
    }

    /// Produces every tick due by `now` and runs each through motion; the wall time spent.
    pub fn advance(&mut self, now: Timestamp) -> f64 {
        let t0 = self.stopwatch.now();
        self.ticks.clear();
        tracing::trace_span!("perception").in_scope(|| self.perception.advance(now, &mut self.ticks));
        let t1 = self.stopwatch.now();
        if !self.ticks.is_empty() {
            self.latency.record(Stage::Perception, seconds(t0, t1));
        }
        let shown = self.frames.shown().unwrap_or(&self.rest_field);
        for f in &self.ticks {
            self.motion.step(f, self.frames.seen(), shown, &mut self.latency);
        }
        seconds(t0, self.stopwatch.now())
    }

    /// The frame due at `now`; `upstream_s` is the wall time its input took upstream.
    pub fn frame(&mut self, now: Timestamp, upstream_s: f64) -> Result<StationFrame, StationError> {
        let t0 = self.stopwatch.now();
        let snap = self
            .motion
            .snapshot()
            .map_err(|source| StationError::Physics { scene: PathBuf::from("scene.toml"), source })?;
        let frame = self.frames.frame(&snap, now, upstream_s, &mut self.latency)?;
        self.wall_s += seconds(t0, self.stopwatch.now()) + upstream_s;
        Ok(frame)
    }

    /// Runs `replay` lock-step: frame k is due at (k + 1) frame periods of the virtual
    /// clock; before it, every event up to that time is ingested and every tick due is
    /// run. Stops after `frames` frames, or (`None`) `tail_s` after the last event. Each
    /// frame goes to `sink`.
    pub fn run_replay(
        &mut self,
        replay: &Replay,
        frames: Option<u64>,
        tail_s: f64,
        mut sink: impl FnMut(&StationFrame) -> Result<(), String>,
    ) -> Result<StationSummary, StationError> {
        let events = replay.events();
        let last = events.iter().map(DeviceEvent::time).max().unwrap_or(Timestamp(0));
        let end = Timestamp(last.0.saturating_add((tail_s.max(0.0) * 1e9) as u64));
        let mut next = 0usize;
        let mut k = 0u64;
        loop {
            let due = Timestamp(self.frame_period_ns.saturating_mul(k + 1));
            let done = match frames {
                Some(n) => k >= n,
                None => due > end && next >= events.len(),
            };
            if done {
                break;
            }
            let mut upstream = 0.0;
            while next < events.len() && events[next].time() <= due {
                // The disconnects at the end of a recording are the end of the file, not an
                // unplug: a device going quiet is what a replay shows.
                if !(matches!(events[next], DeviceEvent::Disconnected { .. }) && is_final(events, next)) {
                    upstream += self.ingest(&events[next]);
                }
                next += 1;
            }
            upstream += self.advance(due);
            let frame = self.frame(due, upstream)?;
            sink(&frame).map_err(StationError::Output)?;
            k += 1;
        }
        Ok(self.summary())
    }

    /// The run so far.
    pub fn summary(&self) -> StationSummary {
        summarise(
            &self.frames,
            &self.motion,
            self.perception.stats(),
            &self.latency,
            self.wall_s,
            LiveCounts::default(),
        )
    }

    /// The stages, for a run that puts them on threads of their own.
    pub(crate) fn into_parts(self) -> (PerceptionPipeline, MotionStage, FrameStage, DisplacementField, u64) {
        (self.perception, self.motion, self.frames, self.rest_field, self.frame_period_ns)
    }
}

/// A summary from the stages and the books of a run.
pub(crate) fn summarise(
    frames: &FrameStage,
    motion: &MotionStage,
    perception: PipelineStats,
    latency: &LatencyBook,
    wall_s: f64,
    live: LiveCounts,
) -> StationSummary {
    let n = frames.frames();
    StationSummary {
        frames: n,
        render_device: frames.device(),
        fps: if wall_s > 0.0 { n as f64 / wall_s } else { 0.0 },
        frame_ms: latency.frames(),
        latency_ms: latency.summary(),
        modes: frames.modes(),
        pixels: frames.pixels(),
        touches: motion.touches().to_vec(),
        peak_displacement: frames.peak(),
        frames_sha256: frames.frames_sha256(),
        camera: CameraSummary { zoom: f64::from(motion.zoom()) },
        ticks: motion.ticks(),
        physics: motion.physics_counts(),
        network: motion.network_counts(),
        perception,
        live,
    }
}

/// The worker pool frames are rendered on: `threads` workers, or (0) every core but two,
/// which the 1 kHz perception and motion threads keep (at least one worker). A replay's
/// frames do not depend on the count (every ray is marched on its own).
pub fn render_pool(threads: usize) -> Result<rayon::ThreadPool, StationError> {
    let n = if threads > 0 {
        threads
    } else {
        std::thread::available_parallelism().map_or(1, |n| n.get().saturating_sub(2).max(1))
    };
    rayon::ThreadPoolBuilder::new()
        .num_threads(n)
        .thread_name(|k| format!("render-{k}"))
        .build()
        .map_err(|e| StationError::Output(format!("render threads: {e}")))
}

/// Whether event `k` (a disconnect) is its device's last event.
fn is_final(events: &[DeviceEvent], k: usize) -> bool {
    let dev = events[k].device();
    !events[k + 1..].iter().any(|e| e.device() == dev)
}
