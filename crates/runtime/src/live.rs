//! The station live: the same stages as the lock-step replay, each on its own thread on
//! the host clock.
//!
//! - **perception** (1 kHz): drains the device events (drivers, or a recording replayed
//!   at its own pace), produces every tick due and sends it to motion over a bounded
//!   channel. A full channel never blocks it and loses nothing at first: ticks wait in a
//!   backlog (counted and logged); only a backlog past [`MAX_BACKLOG_TICKS`] (motion
//!   stalled for seconds) drops the oldest ticks, counted.
//! - **motion** (1 kHz): interaction and physics on every tick, in order; when the
//!   render side asks, a [`MotionSnapshot`] into a [`LatestSlot`].
//! - **render** (the calling thread, capped at the frame rate, on the capped rayon
//!   pool): takes the newest snapshot, renders, hands the camera, depth and shown
//!   displacement back through slots for picking.
//!
//! A lost device degrades to no input (its contacts lift), is logged, and its driver
//! reopens it with backoff. The run ends when `stop` is set (Ctrl-C, a window closed),
//! after `frames` frames, or when a replayed recording has ended and its tail passed.

use std::collections::VecDeque;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::Duration;

use crossbeam_channel::{bounded, Receiver, RecvTimeoutError, Sender, TrySendError};
use selvedge_mock::replay::{RealtimeReplay, Replay};
use selvedge_perception::device::{DeviceEvent, DeviceId, SerialProtocol};
use selvedge_perception::drivers::{spawn_hid, spawn_serial, DriverHandle, HidConfig, HidTarget, SerialConfig};
use selvedge_perception::pipeline::{PerceptionPipeline, PipelineStats};
use selvedge_types::scene::DisplacementField;
use selvedge_types::{Clock, InputFrame, MonotonicClock, Timestamp};

use crate::config::{DeviceMode, DevicesConfig};
use crate::frames::StationFrame;
use crate::interaction::PickFrame;
use crate::latency::{LatencyBook, Stage};
use crate::motion::{seconds, MotionSnapshot, MotionStage};
use crate::slot::LatestSlot;
use crate::station::{summarise, LiveCounts, Station, StationError, StationSummary};

/// Ticks the channel from perception to motion holds (a quarter second).
pub const TICK_CHANNEL: usize = 256;
/// Ticks perception keeps waiting for a full channel before it drops the oldest (10 s).
pub const MAX_BACKLOG_TICKS: usize = 10_000;
/// Device events the drivers' channel holds.
pub const EVENT_CHANNEL: usize = 4096;
/// How long the render side waits for a snapshot before it reuses the last one.
const SNAPSHOT_WAIT: Duration = Duration::from_millis(100);

/// Where a live run's device events come from.
pub enum EventSource {
    /// Real drivers (hidapi, serialport), reconnecting on their own.
    Drivers(Vec<DriverHandle>),
    /// Recordings replayed at their own pace on the host clock; the run ends `tail_s`
    /// after the last event.
    Replay {
        /// The replay thread.
        player: RealtimeReplay,
        /// When its last event is due.
        end: Timestamp,
        /// Seconds to run on after it.
        tail_s: f64,
    },
    /// A thin client's devices over the network (`station --serve`): the link's reader
    /// thread sends their events and sets the run's stop flag when the client leaves.
    Remote,
    /// No devices: the station shows the artwork at rest (or ringing down).
    None,
}

impl std::fmt::Debug for EventSource {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            EventSource::Drivers(d) => write!(f, "Drivers({})", d.len()),
            EventSource::Replay { end, .. } => write!(f, "Replay(until {end:?})"),
            EventSource::Remote => write!(f, "Remote"),
            EventSource::None => write!(f, "None"),
        }
    }
}

/// Starts the drivers `c` names, sending into `tx` and stamping with `clock`: `auto`
/// opens the first multitouch digitizer (found again at every reconnect) and the listed
/// serial ports; `paths` only the listed devices; `none` nothing.
pub fn open_devices(
    c: &DevicesConfig,
    clock: Arc<dyn Clock>,
    tx: &Sender<DeviceEvent>,
) -> Result<Vec<DriverHandle>, StationError> {
    let mut handles = Vec::new();
    let mut next = 0u16;
    let mut id = || {
        next += 1;
        DeviceId(next - 1)
    };
    let fail = |what: String, e: std::io::Error| StationError::Output(format!("starting the driver of {what}: {e}"));
    match c.mode {
        DeviceMode::None => return Ok(handles),
        DeviceMode::Auto => {
            let h = spawn_hid(HidConfig::new(id(), HidTarget::FirstMultitouch), Arc::clone(&clock), tx.clone())
                .map_err(|e| fail("the first multitouch digitizer".into(), e))?;
            handles.push(h);
        }
        DeviceMode::Paths => {
            for p in &c.hid {
                let path = p.display().to_string();
                let h = spawn_hid(HidConfig::new(id(), HidTarget::Path(path.clone())), Arc::clone(&clock), tx.clone())
                    .map_err(|e| fail(path, e))?;
                handles.push(h);
            }
        }
    }
    let name = c.serial_protocol.as_deref().unwrap_or("witmotion");
    let protocol = SerialProtocol::from_name(name).ok_or_else(|| {
        StationError::Output(format!("devices.serial_protocol = {name:?}: not one of witmotion, selvedge"))
    })?;
    for p in &c.serial {
        let path = p.display().to_string();
        let config = SerialConfig::new(id(), path.as_str(), protocol, c.baud.unwrap_or(115_200));
        handles.push(spawn_serial(config, Arc::clone(&clock), tx.clone()).map_err(|e| fail(path, e))?);
    }
    Ok(handles)
}

/// A recording replayed on `clock` into a fresh event channel.
pub fn realtime_replay(replay: &Replay, clock: Arc<dyn Clock>, tail_s: f64) -> (EventSource, Receiver<DeviceEvent>) {
    let (tx, rx) = bounded(EVENT_CHANNEL);
    let end = replay.events().iter().map(DeviceEvent::time).max().unwrap_or(Timestamp(0));
    (EventSource::Replay { player: replay.spawn_realtime(clock, tx), end, tail_s }, rx)
}

/// The state the render side hands back to motion for picking.
#[derive(Clone, Default)]
struct Feedback {
    seen: LatestSlot<PickFrame>,
    shown: LatestSlot<DisplacementField>,
}

/// Counters the threads share.
#[derive(Default)]
struct Shared {
    stop: AtomicBool,
    want_snapshot: AtomicBool,
}

struct PerceptionResult {
    stats: PipelineStats,
    latency: LatencyBook,
    counts: LiveCounts,
}

/// Runs `station` live on `clock` from `source`'s events arriving on `events` (see the
/// module docs). `frame_rate_hz` caps the render loop; `frames` ends it after that many.
pub fn run_live(
    station: Station,
    clock: Arc<dyn Clock>,
    source: EventSource,
    events: Receiver<DeviceEvent>,
    stop: Arc<AtomicBool>,
    frames: Option<u64>,
    mut sink: impl FnMut(&StationFrame) -> Result<(), String>,
) -> Result<StationSummary, StationError> {
    let (pipeline, motion, mut frame_stage, rest_field, period_ns) = station.into_parts();
    let shared = Arc::new(Shared::default());
    let feedback = Feedback::default();
    let snapshots: LatestSlot<MotionSnapshot> = LatestSlot::new();
    let (tick_tx, tick_rx) = bounded::<InputFrame>(TICK_CHANNEL);

    let p_thread = {
        let (shared, clock) = (Arc::clone(&shared), Arc::clone(&clock));
        std::thread::Builder::new()
            .name("selvedge-perception".into())
            .spawn(move || perception_loop(pipeline, &*clock, &events, &tick_tx, &shared, MAX_BACKLOG_TICKS))
            .map_err(|e| StationError::Output(format!("starting the perception thread: {e}")))?
    };
    let m_thread = {
        let (shared, feedback, snapshots) = (Arc::clone(&shared), feedback.clone(), snapshots.clone());
        std::thread::Builder::new()
            .name("selvedge-motion".into())
            .spawn(move || motion_loop(motion, rest_field, &tick_rx, &feedback, &snapshots, &shared))
            .map_err(|e| StationError::Output(format!("starting the motion thread: {e}")))?
    };

    let mut latency = LatencyBook::default();
    let mut counts = LiveCounts::default();
    let (mut last_version, mut last): (u64, Option<Arc<MotionSnapshot>>) = (0, None);
    let stopwatch = MonotonicClock::new();
    let started = stopwatch.now();
    let mut result = Ok(());
    while !stop.load(Ordering::Relaxed) && frames.is_none_or(|n| frame_stage.frames() < n) {
        let frame_start = clock.now();
        if let EventSource::Replay { end, tail_s, .. } = &source {
            if frame_start.0 > end.0.saturating_add((tail_s * 1e9) as u64) {
                break;
            }
        }
        shared.want_snapshot.store(true, Ordering::Release);
        let wait_until = stopwatch.now().0.saturating_add(SNAPSHOT_WAIT.as_nanos() as u64);
        let snap = loop {
            if let Some((v, s)) = snapshots.newer_than(last_version) {
                last_version = v;
                break Some(s);
            }
            if stopwatch.now().0 > wait_until || m_thread.is_finished() {
                counts.motion_stalls += u64::from(last.is_some());
                if last.is_some() {
                    tracing::warn!(
                        "motion did not answer within {:?}: the frame shows the last snapshot",
                        SNAPSHOT_WAIT
                    );
                }
                break last.clone();
            }
            std::thread::sleep(Duration::from_micros(200));
        };
        let Some(snap) = snap else { continue };
        last = Some(Arc::clone(&snap));
        let frame = match frame_stage.frame(&snap, clock.now(), 0.0, &mut latency) {
            Ok(f) => f,
            Err(e) => {
                result = Err(e.into());
                break;
            }
        };
        if let (Some(seen), Some(shown)) = (frame_stage.seen(), frame_stage.shown()) {
            feedback.seen.publish(seen.clone());
            feedback.shown.publish(shown.clone());
        }
        if let Err(e) = sink(&frame) {
            result = Err(StationError::Output(e));
            break;
        }
        let spent = clock.now().0.saturating_sub(frame_start.0);
        if spent < period_ns {
            std::thread::sleep(Duration::from_nanos(period_ns - spent));
        }
    }
    let wall_s = seconds(started, stopwatch.now());
    shared.stop.store(true, Ordering::Release);
    let dropped_reads = match source {
        EventSource::Drivers(handles) => handles.into_iter().map(|h| h.stop().dropped_reads).sum(),
        EventSource::Replay { player, .. } => {
            drop(player);
            0
        }
        EventSource::Remote | EventSource::None => 0,
    };
    let p = p_thread.join().map_err(|_| StationError::Output("the perception thread panicked".into()))?;
    let (motion, m_latency) = m_thread.join().map_err(|_| StationError::Output("the motion thread panicked".into()))?;
    result?;
    latency.merge(&p.latency);
    latency.merge(&m_latency);
    counts.device_connects = p.counts.device_connects;
    counts.device_losses = p.counts.device_losses;
    counts.channel_full = p.counts.channel_full;
    counts.ticks_dropped = p.counts.ticks_dropped;
    counts.dropped_reads = dropped_reads;
    Ok(summarise(&frame_stage, &motion, p.stats, &latency, wall_s, counts))
}

/// The perception thread (see the module docs).
fn perception_loop(
    mut pipeline: PerceptionPipeline,
    clock: &dyn Clock,
    events: &Receiver<DeviceEvent>,
    ticks: &Sender<InputFrame>,
    shared: &Shared,
    max_backlog: usize,
) -> PerceptionResult {
    let mut latency = LatencyBook::default();
    let mut counts = LiveCounts::default();
    let mut backlog: VecDeque<InputFrame> = VecDeque::new();
    let mut out = Vec::new();
    let mut full = false;
    let stopwatch = MonotonicClock::new();
    while !shared.stop.load(Ordering::Acquire) {
        // Wake on an event or at the next millisecond.
        match events.recv_timeout(Duration::from_millis(1)) {
            Ok(ev) => {
                take(&mut pipeline, &ev, &mut counts, clock, &mut out);
                while let Ok(ev) = events.try_recv() {
                    take(&mut pipeline, &ev, &mut counts, clock, &mut out);
                }
            }
            Err(RecvTimeoutError::Timeout) => {}
            // Every source has hung up (a replay that ended): keep the 1 kHz pace.
            Err(RecvTimeoutError::Disconnected) => std::thread::sleep(Duration::from_millis(1)),
        }
        let t0 = stopwatch.now();
        pipeline.advance(clock.now(), &mut out);
        if !out.is_empty() {
            latency.record(Stage::Perception, seconds(t0, stopwatch.now()));
        }
        backlog.extend(out.drain(..));
        while let Some(f) = backlog.pop_front() {
            match ticks.try_send(f) {
                Ok(()) => full = false,
                Err(TrySendError::Full(f)) => {
                    if !full {
                        counts.channel_full += 1;
                        tracing::warn!(backlog = backlog.len() + 1, "the tick channel to motion is full: ticks wait");
                    }
                    full = true;
                    backlog.push_front(f);
                    break;
                }
                Err(TrySendError::Disconnected(_)) => {
                    return PerceptionResult { stats: pipeline.stats(), latency, counts }
                }
            }
        }
        if backlog.len() > max_backlog {
            let n = backlog.len() - max_backlog;
            backlog.drain(..n);
            counts.ticks_dropped += n as u64;
            tracing::error!(dropped = n, "motion stalled: the oldest ticks are dropped");
        }
    }
    PerceptionResult { stats: pipeline.stats(), latency, counts }
}

/// One event into the pipeline, after the ticks due before it; connects and losses logged.
fn take(
    pipeline: &mut PerceptionPipeline,
    ev: &DeviceEvent,
    counts: &mut LiveCounts,
    clock: &dyn Clock,
    out: &mut Vec<InputFrame>,
) {
    match ev {
        DeviceEvent::Connected { description, .. } => {
            counts.device_connects += 1;
            tracing::info!(device = %description.name, path = %description.path, "device connected");
        }
        DeviceEvent::Disconnected { reason, .. } => {
            counts.device_losses += 1;
            tracing::warn!(%reason, "device lost: no input from it until it is back");
        }
        DeviceEvent::Data { .. } => {}
    }
    pipeline.advance(ev.time().min(clock.now()), out);
    pipeline.push(ev);
}

/// The motion thread (see the module docs).
fn motion_loop(
    mut motion: MotionStage,
    rest_field: DisplacementField,
    ticks: &Receiver<InputFrame>,
    feedback: &Feedback,
    snapshots: &LatestSlot<MotionSnapshot>,
    shared: &Shared,
) -> (MotionStage, LatencyBook) {
    let mut latency = LatencyBook::default();
    let rest_field = Arc::new(rest_field);
    while !shared.stop.load(Ordering::Acquire) {
        let first = match ticks.recv_timeout(Duration::from_millis(1)) {
            Ok(f) => Some(f),
            Err(RecvTimeoutError::Timeout) => None,
            Err(RecvTimeoutError::Disconnected) => break,
        };
        let seen = feedback.seen.latest().map(|(_, s)| s);
        let shown = feedback.shown.latest().map_or_else(|| Arc::clone(&rest_field), |(_, s)| s);
        for f in first.into_iter().chain(std::iter::from_fn(|| ticks.try_recv().ok())) {
            motion.step(&f, seen.as_deref(), &shown, &mut latency);
        }
        if shared.want_snapshot.swap(false, Ordering::AcqRel) {
            match motion.snapshot() {
                Ok(s) => snapshots.publish(s),
                Err(e) => tracing::error!(error = %e, "physics state could not be read out"),
            }
        }
    }
    (motion, latency)
}

#[cfg(test)]
mod tests {
    use super::*;
    use selvedge_perception::pipeline::PipelineParams;
    use selvedge_types::VirtualClock;

    fn wait_for(cond: impl Fn() -> bool) {
        for _ in 0..5000 {
            if cond() {
                return;
            }
            std::thread::sleep(Duration::from_millis(1));
        }
        panic!("timed out");
    }

    #[test]
    fn a_full_tick_channel_loses_no_tick_and_an_overflowing_backlog_drops_the_oldest() {
        let pipeline = PerceptionPipeline::new(PipelineParams::default()).unwrap_or_else(|e| panic!("{e}"));
        let clock = VirtualClock::new();
        let (_ev_tx, ev_rx) = bounded::<DeviceEvent>(4);
        let (tick_tx, tick_rx) = bounded::<InputFrame>(4);
        let shared = Arc::new(Shared::default());
        let t = {
            let (clock, shared) = (clock.clone(), Arc::clone(&shared));
            std::thread::spawn(move || perception_loop(pipeline, &clock, &ev_rx, &tick_tx, &shared, 50))
        };
        // 30 ms: ticks 0..=18 are due (12 ms resampler delay); only 4 fit the channel.
        clock.advance_to(Timestamp::from_secs_f64(0.030));
        wait_for(|| tick_rx.is_full());
        std::thread::sleep(Duration::from_millis(20));
        let mut got: Vec<u64> = Vec::new();
        while got.len() < 19 {
            got.extend(tick_rx.recv_timeout(Duration::from_secs(5)).map(|f| f.tick));
        }
        assert_eq!(got, (0..19).collect::<Vec<u64>>(), "ticks lost or reordered behind a full channel");
        // 200 ms more with nobody reading: the backlog passes 50 and the oldest go.
        clock.advance_to(Timestamp::from_secs_f64(0.230));
        std::thread::sleep(Duration::from_millis(50));
        let mut rest: Vec<u64> = Vec::new();
        while rest.last() != Some(&218) {
            rest.extend(tick_rx.recv_timeout(Duration::from_secs(5)).map(|f| f.tick));
        }
        shared.stop.store(true, Ordering::Release);
        let r = t.join().unwrap_or_else(|_| panic!("perception thread panicked"));
        assert!(r.counts.channel_full >= 2, "{:?}", r.counts);
        let dropped = 200 - rest.len() as u64;
        assert!(dropped > 0 && r.counts.ticks_dropped == dropped, "{:?}, received {}", r.counts, rest.len());
        assert!(rest.windows(2).all(|w| w[1] > w[0]), "ticks out of order");
    }
}
