//! `selvedge replay`: recorded HID and serial devices through the perception pipeline,
//! one InputFrame per 1 ms tick as JSON lines (DESIGN §8). On a virtual clock by default,
//! so the same files give the same frames on every run; `--realtime` paces the replay on
//! the host clock through a channel, as live drivers would.

use std::io::Write;
use std::path::PathBuf;
use std::sync::Arc;

use super::flags::AlgorithmFlag;
use anyhow::{bail, Result};
use clap::Args;
use selvedge_mock::replay::{read_sources, Replay};
use selvedge_perception::imu::AhrsChoice;
use selvedge_perception::pipeline::{PerceptionPipeline, PipelineParams};
use selvedge_types::{Clock, InputFrame, MonotonicClock, Timestamp, VirtualClock};

/// Arguments of `selvedge replay`.
#[derive(Args, Debug, Clone)]
pub struct ReplayArgs {
    /// Recordings: hid-recorder files and serial captures, replayed together.
    #[arg(required = true)]
    files: Vec<PathBuf>,
    /// Report descriptor (a hid-recorder file with an R: line) for HID recordings without one.
    #[arg(long)]
    descriptor: Option<PathBuf>,
    /// Seconds to run on after the last event (lifts, staleness).
    #[arg(long, default_value_t = 0.1)]
    tail: f64,
    /// Added latency of the resampler, seconds.
    #[arg(long, default_value_t = 0.012)]
    delay: f64,
    /// Attitude filter.
    #[arg(long, value_enum, default_value_t = AlgorithmFlag::Madgwick)]
    algorithm: AlgorithmFlag,
    /// Pace the replay on the host clock instead of a virtual one.
    #[arg(long)]
    realtime: bool,
    /// Print only frames with contacts, gestures or a change of staleness.
    #[arg(long)]
    changes: bool,
    /// Print frames as JSON lines (the only output format; kept for symmetry with other commands).
    #[arg(long)]
    json: bool,
}

/// Runs the command.
pub fn run(a: ReplayArgs) -> Result<()> {
    if !(a.tail.is_finite() && a.tail >= 0.0) {
        bail!("--tail {}: must be a finite number of seconds >= 0", a.tail);
    }
    if !(a.delay.is_finite() && (0.0..=1.0).contains(&a.delay)) {
        bail!("--delay {}: must be between 0 and 1 s", a.delay);
    }
    let sources = read_sources(&a.files, a.descriptor.as_deref())?;
    for (f, s) in a.files.iter().zip(&sources) {
        if s.reordered() > 0 {
            eprintln!(
                "{}: {} events stamped before the one above them; replayed in file order",
                f.display(),
                s.reordered()
            );
        }
    }
    let params = PipelineParams {
        delay_s: a.delay,
        ahrs: match a.algorithm {
            AlgorithmFlag::Madgwick => AhrsChoice::Madgwick { beta: 0.1 },
            AlgorithmFlag::Mahony => AhrsChoice::Mahony { kp: 1.0, ki: 0.0 },
        },
        ..PipelineParams::default()
    };
    let mut pipeline = PerceptionPipeline::new(params)?;
    let replay = Replay::new(&sources, Some(0.05));

    let mut out = std::io::BufWriter::new(std::io::stdout().lock());
    let mut printer = FramePrinter { changes: a.changes, last_stale: None, error: None };
    if a.realtime {
        let clock: Arc<dyn Clock> = Arc::new(MonotonicClock::new());
        let (tx, rx) = crossbeam_channel::bounded(1024);
        let player = replay.spawn_realtime(clock.clone(), tx);
        let end = replay.events().last().map_or(Timestamp(0), |e| e.time());
        let stop = Timestamp(end.0.saturating_add(Timestamp::from_secs_f64(a.tail + a.delay).0));
        let mut frames = Vec::new();
        loop {
            match rx.recv_timeout(std::time::Duration::from_millis(1)) {
                Ok(ev) => {
                    frames.clear();
                    pipeline.advance(clock.now(), &mut frames);
                    frames.iter().for_each(|f| printer.print(&mut out, f));
                    pipeline.push(&ev);
                }
                Err(crossbeam_channel::RecvTimeoutError::Timeout) => {}
                Err(crossbeam_channel::RecvTimeoutError::Disconnected) => {}
            }
            frames.clear();
            pipeline.advance(clock.now(), &mut frames);
            frames.iter().for_each(|f| printer.print(&mut out, f));
            if player.is_finished() && rx.is_empty() && clock.now() >= stop {
                break;
            }
            if printer.error.is_some() {
                break;
            }
        }
    } else {
        let clock = VirtualClock::new();
        replay.run_virtual(&mut pipeline, &clock, a.tail + a.delay, |f| printer.print(&mut out, f));
    }
    if let Some(e) = printer.error {
        if e.kind() != std::io::ErrorKind::BrokenPipe {
            return Err(e.into());
        }
        return Ok(());
    }
    match out.flush() {
        Err(e) if e.kind() == std::io::ErrorKind::BrokenPipe => return Ok(()),
        r => r?,
    }
    let stats = pipeline.stats();
    eprintln!("{}", serde_json::to_string(&stats)?);
    Ok(())
}

struct FramePrinter {
    changes: bool,
    last_stale: Option<selvedge_types::Staleness>,
    error: Option<std::io::Error>,
}

impl FramePrinter {
    fn print(&mut self, out: &mut impl Write, f: &InputFrame) {
        if self.error.is_some() {
            return;
        }
        if self.changes && f.contacts.is_empty() && f.gestures.is_empty() && self.last_stale == Some(f.stale) {
            return;
        }
        self.last_stale = Some(f.stale);
        let r = serde_json::to_string(f).map_err(std::io::Error::other).and_then(|text| writeln!(out, "{text}"));
        if let Err(e) = r {
            self.error = Some(e);
        }
    }
}
