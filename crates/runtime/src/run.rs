//! One station run as the command line and the demo start it ([`run_station`]): the
//! recordings read, the stages set up, lock-step or live, headless or in the station
//! window, every frame written as a PNG (and, on request, all of them as one APNG).

use std::path::PathBuf;
use std::sync::atomic::AtomicBool;
use std::sync::Arc;

use selvedge_display::gpu::GpuContext;
use selvedge_display::headless::save_animation;
use selvedge_display::window::frames::{show_frames, FrameSender, FrameWindowOptions, FrameWindowReport};
use selvedge_mock::replay::{read_sources, Replay};
use selvedge_types::{Clock, MonotonicClock};

use crate::config::{DevicesConfig, StationConfig};
use crate::frames::StationFrame;
use crate::live::{open_devices, realtime_replay, run_live, EventSource, EVENT_CHANNEL};
use crate::station::{render_pool, Station, StationError, StationSetup, StationSummary};

/// How one station run is driven (the command's flags, or the demo's choice).
#[derive(Debug, Clone)]
pub struct StationRun {
    /// Recordings to replay (none: the configured devices).
    pub replay: Vec<PathBuf>,
    /// Report descriptor for HID recordings without an R: line.
    pub descriptor: Option<PathBuf>,
    /// Replay at the recordings' pace through the live threads.
    pub realtime: bool,
    /// Show the frames in the station window (replays then run in real time).
    pub window: bool,
    /// The window fills the screen.
    pub fullscreen: bool,
    /// Stop after this many frames.
    pub frames: Option<u64>,
    /// Seconds a replay runs on after its last event.
    pub tail: f64,
    /// Also write every frame into one animated PNG here.
    pub animation: Option<PathBuf>,
}

impl StationRun {
    /// Whether the run is live (threads on the host clock): devices, a real-time replay,
    /// or anything shown in the window. Only a headless replay runs lock-step.
    pub fn is_live(&self) -> bool {
        self.window || self.realtime || self.replay.is_empty()
    }
}

impl Default for StationRun {
    fn default() -> Self {
        StationRun {
            replay: Vec::new(),
            descriptor: None,
            realtime: false,
            window: false,
            fullscreen: false,
            frames: None,
            tail: 0.5,
            animation: None,
        }
    }
}

/// Runs the station of `config` as `run` says: lock-step from recordings, or live (the
/// configured devices, or recordings at their pace), headless or in the window; frames
/// go to the config's frames folder (and `run.animation`) when set. Setting `stop` (the
/// caller's Ctrl-C handler) ends a live run; closing the window sets it too. Returns the
/// summary and, with the window, what it showed.
pub fn run_station(
    config: StationConfig,
    run: &StationRun,
    stop: Arc<AtomicBool>,
) -> Result<(StationSummary, Option<FrameWindowReport>), StationError> {
    let out_dir = config.output.frames_dir.clone();
    if let Some(d) = &out_dir {
        std::fs::create_dir_all(d).map_err(|e| StationError::Output(format!("creating {}: {e}", d.display())))?;
    }
    let replay = if run.replay.is_empty() {
        None
    } else {
        let sources = read_sources(&run.replay, run.descriptor.as_deref())
            .map_err(|e| StationError::Output(format!("reading the recordings: {e}")))?;
        Some(Replay::new(&sources, Some(0.0)))
    };
    let pool = render_pool(config.render.threads)?;
    let devices = config.devices.clone();
    let size = config.render.size;
    let setup = StationSetup::load(config)?;
    let title = format!("Selvedge — {}", setup.view_name);
    let station = Station::new(setup)?;
    let live = run.is_live();
    let job = Job { station, replay, devices, pool, out_dir, run: run.clone(), stop: Arc::clone(&stop), live };
    if !run.window {
        return Ok((job.run(None)?, None));
    }
    let ctx = GpuContext::new()?;
    let opts = FrameWindowOptions { size: [size, size], fullscreen: run.fullscreen, title, closed: stop };
    let (report, summary) = show_frames(&ctx, &opts, move |sender| job.run(Some(sender)))?;
    Ok((summary?, Some(report)))
}

/// Everything one run needs, movable onto the window's producer thread.
struct Job {
    station: Station,
    replay: Option<Replay>,
    devices: DevicesConfig,
    pool: rayon::ThreadPool,
    out_dir: Option<PathBuf>,
    run: StationRun,
    stop: Arc<AtomicBool>,
    live: bool,
}

impl Job {
    fn run(self, window: Option<&FrameSender>) -> Result<StationSummary, StationError> {
        let Job { station, replay, devices, pool, out_dir, run, stop, live } = self;
        let mut animation = Vec::new();
        let keep = run.animation.is_some();
        let sink = |f: &StationFrame| {
            if let Some(d) = &out_dir {
                let path = d.join(format!("frame_{:05}.png", f.index));
                f.image.save_png(&path).map_err(|e| format!("{}: {e}", path.display()))?;
            }
            if keep {
                animation.push(f.image.clone());
            }
            if let Some(w) = window {
                w.send(f.image.clone());
            }
            Ok(())
        };
        let summary = match replay {
            Some(r) if !live => {
                let mut station = station;
                pool.install(|| station.run_replay(&r, run.frames, run.tail, sink))?
            }
            replay => {
                let clock: Arc<dyn Clock> = Arc::new(MonotonicClock::new());
                let (source, events) = match &replay {
                    Some(r) => realtime_replay(r, Arc::clone(&clock), run.tail),
                    None => {
                        let (tx, rx) = crossbeam_channel::bounded(EVENT_CHANNEL);
                        let handles = open_devices(&devices, Arc::clone(&clock), &tx)?;
                        if handles.is_empty() {
                            tracing::warn!("no devices (devices.mode = \"none\"): the artwork is shown at rest");
                        }
                        (EventSource::Drivers(handles), rx)
                    }
                };
                pool.install(|| run_live(station, clock, source, events, stop, run.frames, sink))?
            }
        };
        if let Some(path) = &run.animation {
            save_animation(&animation, 30, path).map_err(|e| StationError::Output(e.to_string()))?;
        }
        Ok(summary)
    }
}
