//! `selvedge station`: the exhibition station — touch, press, drag, pinch or tilt, and the
//! fabric answers (docs/station.md). `--config` names the installation's station.toml;
//! `--model`, `--data`, `--split`, `--view` and `--size` override it. With `--replay` the
//! whole loop runs lock-step on a virtual clock from recordings (the same files give the
//! same frames, bit for bit), or with `--realtime` at their own pace through the live
//! station's threads; without `--replay` the configured devices drive it until Ctrl-C.
//! `--headless` writes frames instead of showing them.
//!
//! Split over a network: `--serve ADDR` runs the station as a render server for thin
//! clients (one at a time, `--sessions N` then exit), and `--connect ADDR` is the thin
//! client at the artwork — its devices (or `--replay`) go to the server, its frames come
//! back, and it reports the end-to-end latency it saw.

use std::net::TcpListener;
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;

use anyhow::{bail, Context, Result};
use clap::Args;
use selvedge_display::gpu::GpuContext;
use selvedge_display::window::frames::{show_frames, FrameWindowOptions};
use selvedge_mock::replay::{read_sources, Replay};
use selvedge_runtime::config::RendererChoice;
use selvedge_runtime::remote::client::{connect as connect_to, ClientInput, ClientOutput};
use selvedge_runtime::remote::server::serve as serve_sessions;
pub use selvedge_runtime::run::{run_station, StationRun};
use selvedge_runtime::station::render_pool;
use selvedge_runtime::{Station, StationConfig, StationSetup, StationSummary};

use crate::output::print_json;

/// Arguments of `selvedge station`.
#[derive(Args, Debug, Clone)]
pub struct StationArgs {
    /// The station's config (configs/station.toml); its defaults when absent.
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Trained model (overrides model.path).
    #[arg(long)]
    pub model: Option<PathBuf>,
    /// The baked sheet for the surface renderers (overrides model.surface; with --model
    /// and without it, the model is baked at start).
    #[arg(long, value_name = "SHEET.safetensors")]
    pub surface: Option<PathBuf>,
    /// Dataset folder with the cameras and scene.toml (overrides dataset.path).
    #[arg(long)]
    pub data: Option<PathBuf>,
    /// Split of the starting camera (overrides dataset.split).
    #[arg(long)]
    pub split: Option<String>,
    /// Index of the starting camera in the split (overrides dataset.view).
    #[arg(long)]
    pub view: Option<usize>,
    /// Frame size in pixels (overrides render.size).
    #[arg(long)]
    pub size: Option<u32>,
    /// nerf-cpu, nerf-gpu, surface or surface-cpu (overrides render.renderer).
    #[arg(long)]
    pub renderer: Option<String>,
    /// Renderer threads (overrides render.threads).
    #[arg(long)]
    pub threads: Option<usize>,
    /// Recordings (hid-recorder files, serial captures) to replay instead of live devices.
    #[arg(long, num_args = 1..)]
    pub replay: Vec<PathBuf>,
    /// Report descriptor for HID recordings without an R: line.
    #[arg(long)]
    pub descriptor: Option<PathBuf>,
    /// No window: frames go to --out (if given) and the summary. Without it the station
    /// window shows the frames (a replay then runs in real time).
    #[arg(long)]
    pub headless: bool,
    /// The window fills the screen.
    #[arg(long)]
    pub fullscreen: bool,
    /// Replay at the recordings' own pace on the host clock, through the live station's
    /// threads (instead of lock-step on a virtual clock).
    #[arg(long, requires = "replay")]
    pub realtime: bool,
    /// Stop after this many frames (a replay otherwise stops --tail after its last event).
    #[arg(long)]
    pub frames: Option<u64>,
    /// Seconds a replay runs on after its last event.
    #[arg(long, default_value_t = 0.5)]
    pub tail: f64,
    /// Write every frame here as frame_00000.png … (overrides output.frames_dir).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Write a Chrome trace (open in Perfetto) here (overrides output.trace).
    #[arg(long)]
    pub trace: Option<PathBuf>,
    /// Print the summary as one JSON document.
    #[arg(long)]
    pub json: bool,
    /// Run as a render server for thin clients on this address (HOST:PORT; port 0 picks
    /// one, printed on stderr).
    #[arg(long, value_name = "ADDR", conflicts_with_all = ["connect", "realtime", "replay"])]
    pub serve: Option<String>,
    /// With --serve: exit after this many client sessions (default: serve until Ctrl-C).
    #[arg(long, requires = "serve")]
    pub sessions: Option<u64>,
    /// Run as a thin client of the render server at this address: send the devices'
    /// bytes (or --replay at its own pace), show the frames that come back.
    #[arg(long, value_name = "ADDR", conflicts_with_all = ["model", "surface", "data", "split", "view", "size", "renderer", "threads", "realtime"])]
    pub connect: Option<String>,
}

impl StationArgs {
    /// Where the Chrome trace goes (`--trace`, else the config's output.trace), read
    /// before logging starts; a config that does not load has none (the run reports why).
    pub fn trace_path(&self) -> Option<PathBuf> {
        self.trace.clone().or_else(|| self.config.as_ref().and_then(|p| StationConfig::load(p).ok()?.output.trace))
    }

    /// The config with the command line's overrides applied and checked.
    pub fn config(&self) -> Result<StationConfig> {
        let mut c = match &self.config {
            Some(p) => StationConfig::load(p)?,
            None => StationConfig::default(),
        };
        if let Some(p) = &self.model {
            c.model.path = p.clone();
            // The config's baked sheet belongs to its own model.
            c.model.surface = None;
        }
        if let Some(p) = &self.surface {
            c.model.surface = Some(p.clone());
        }
        if let Some(p) = &self.data {
            c.dataset.path = p.clone();
        }
        if let Some(s) = &self.split {
            c.dataset.split = s.clone();
        }
        if let Some(v) = self.view {
            c.dataset.view = v;
        }
        if let Some(n) = self.size {
            c.render.size = n;
            c.render.interactive_size = c.render.interactive_size.min(n);
        }
        if let Some(r) = &self.renderer {
            c.render.renderer = RendererChoice::from_name(r)
                .ok_or_else(|| anyhow::anyhow!("--renderer {r:?}: one of nerf-cpu, nerf-gpu, surface, surface-cpu"))?;
        }
        if let Some(n) = self.threads {
            c.render.threads = n;
        }
        if let Some(p) = &self.out {
            c.output.frames_dir = Some(p.clone());
        }
        if let Some(p) = &self.trace {
            c.output.trace = Some(p.clone());
        }
        c.validate("the command line")?;
        Ok(c)
    }
}

/// Runs the command.
pub fn run(a: StationArgs) -> Result<()> {
    if !(a.tail.is_finite() && (0.0..=3600.0).contains(&a.tail)) {
        bail!("--tail {}: must be 0..=3600 seconds", a.tail);
    }
    if a.frames == Some(0) {
        bail!("--frames 0: a run needs at least one frame");
    }
    if let Some(addr) = &a.serve {
        return serve(&a, addr);
    }
    if let Some(addr) = &a.connect {
        return connect(&a, addr);
    }
    let config = a.config()?;
    let run = StationRun {
        replay: a.replay.clone(),
        descriptor: a.descriptor.clone(),
        realtime: a.realtime,
        window: !a.headless,
        fullscreen: a.fullscreen,
        frames: a.frames,
        tail: a.tail,
        animation: None,
    };
    let view = config.dataset.clone();
    let (summary, window) = run_station(config, &run, stop_on_ctrl_c(&run)?)?;
    if let Some(w) = window {
        eprintln!(
            "window: {} frames received, {} presented{}",
            w.received,
            w.presented,
            if w.closed_early { ", closed by the visitor" } else { "" }
        );
    }
    if a.json {
        print_json(&summary)?;
    } else {
        eprintln!("view {} of split {:?} of {}", view.view, view.split, view.path.display());
        print_station(&summary);
    }
    Ok(())
}

/// `--serve ADDR`: sessions until Ctrl-C or `--sessions`; each one's summary printed.
fn serve(a: &StationArgs, addr: &str) -> Result<()> {
    let config = a.config()?;
    let pool = render_pool(config.render.threads)?;
    let listener = TcpListener::bind(addr).with_context(|| format!("--serve {addr}: cannot listen there"))?;
    let local = listener.local_addr().context("the listening address")?;
    let stop = Arc::new(AtomicBool::new(false));
    let flag = Arc::clone(&stop);
    ctrlc::set_handler(move || flag.store(true, Ordering::Relaxed)).context("installing the Ctrl-C handler")?;
    // Loaded (and baked, for a surface renderer without a sheet) before the first client
    // comes, so a bad config fails now; each later session loads afresh.
    let mut first = Some(StationSetup::load(config.clone())?);
    eprintln!("serving the station on {local} (Ctrl-C stops)");
    let make = || match first.take() {
        Some(setup) => Station::new(setup),
        None => Station::new(StationSetup::load(config.clone())?),
    };
    let mut failed = None;
    pool.install(|| {
        serve_sessions(&listener, make, &stop, a.sessions, |s| {
            if a.json {
                if let Err(e) = print_json(s) {
                    failed = Some(e);
                }
            } else {
                eprintln!(
                    "session with {}: {}; {} inputs in, {} frames out ({} superseded), {:.1} MB, encode {:.1} ms mean",
                    s.link.client,
                    s.link.ended,
                    s.link.inputs,
                    s.link.frames_sent,
                    s.link.frames_superseded,
                    s.link.bytes_sent as f64 / 1e6,
                    s.link.encode_ms.mean
                );
                print_station(&s.station);
            }
        })
    })?;
    failed.map_or(Ok(()), Err)
}

/// `--connect ADDR`: the thin client; its report printed.
fn connect(a: &StationArgs, addr: &str) -> Result<()> {
    let config = a.config()?;
    let input = if a.replay.is_empty() {
        ClientInput::Devices(config.devices.clone())
    } else {
        let sources = read_sources(&a.replay, a.descriptor.as_deref()).context("reading the recordings")?;
        ClientInput::Replay { replay: Replay::new(&sources, Some(0.0)), tail_s: a.tail }
    };
    let stop = Arc::new(AtomicBool::new(false));
    let flag = Arc::clone(&stop);
    ctrlc::set_handler(move || flag.store(true, Ordering::Relaxed)).context("installing the Ctrl-C handler")?;
    let frames_dir = config.output.frames_dir.clone();
    let report = if a.headless {
        let out = ClientOutput { frames_dir, frames: a.frames, window: None };
        connect_to(addr, input, &out, &stop)?
    } else {
        let ctx = GpuContext::new()?;
        let size = config.render.size;
        let opts = FrameWindowOptions {
            size: [size, size],
            fullscreen: a.fullscreen,
            title: format!("Selvedge — {addr}"),
            closed: Arc::clone(&stop),
        };
        let (frames, addr_owned, stop2) = (a.frames, addr.to_string(), Arc::clone(&stop));
        let (_, report) = show_frames(&ctx, &opts, move |sender| {
            let out = ClientOutput { frames_dir, frames, window: Some(sender) };
            connect_to(&addr_owned, input, &out, &stop2)
        })?;
        report?
    };
    if a.json {
        print_json(&report)?;
    } else {
        let (l, f) = (&report.end_to_end_ms, &report.frame_interval_ms);
        eprintln!(
            "{} frames from {} ({} skipped by the server), {} inputs sent, {:.1} MB in {:.1} s",
            report.frames_received,
            report.server,
            report.frames_skipped,
            report.inputs_sent,
            report.bytes_received as f64 / 1e6,
            report.seconds
        );
        eprintln!(
            "end to end ms (input → frame on screen): {:.1} ± {:.1} mean, {:.1} p50, {:.1} p99 over {} inputs; frames every {:.1} ± {:.1} ms",
            l.mean, report.end_to_end_std_ms, l.p50, l.p99, report.end_to_end_samples, f.mean, report.frame_interval_std_ms
        );
    }
    Ok(())
}

/// The flag a live run stops on, set by Ctrl-C (a lock-step replay ends by itself).
pub fn stop_on_ctrl_c(run: &StationRun) -> Result<Arc<AtomicBool>> {
    let stop = Arc::new(AtomicBool::new(false));
    if run.is_live() {
        let flag = Arc::clone(&stop);
        ctrlc::set_handler(move || flag.store(true, Ordering::Relaxed)).context("installing the Ctrl-C handler")?;
    }
    Ok(stop)
}

/// The summary as a few lines on stderr.
pub fn print_station(s: &StationSummary) {
    let l = &s.latency_ms;
    eprintln!(
        "{} frames at {:.1} FPS of work (frame {:.1} ms mean, {:.1} p99); {} ticks",
        s.frames, s.fps, s.frame_ms.mean, s.frame_ms.p99, s.ticks
    );
    eprintln!(
        "latency ms (mean / p50 / p99): end to end {:.1} / {:.1} / {:.1}; perception {:.3}, interaction {:.3}, physics {:.3}, render {:.1} (means)",
        l.end_to_end.mean, l.end_to_end.p50, l.end_to_end.p99, l.perception.mean, l.interaction.mean, l.physics.mean, l.render.mean
    );
    eprintln!(
        "frames: {} burst, {} normal, {} steady; {} touches",
        s.modes.burst,
        s.modes.normal,
        s.modes.steady,
        s.touches.len()
    );
    if let Some(p) = &s.peak_displacement {
        eprintln!(
            "deepest: {:.1} mm at (s {:.3}, t {:.3}) m, {:.2} s",
            p.u_n_m * 1e3,
            p.at_material_m[0],
            p.at_material_m[1],
            p.time_s
        );
    }
    eprintln!("frames sha256 {}", s.frames_sha256);
}
