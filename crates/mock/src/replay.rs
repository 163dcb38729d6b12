//! Replaying recordings as devices: each [`Recording`] becomes a [`ReplaySource`] that
//! announces itself like a driver would (`Connected` with its descriptor or serial
//! protocol), then sends its `E:` lines as `Data` at their recorded times, and a
//! [`Replay`] merges several sources in time order.
//!
//! Two ways to run one:
//! - [`Replay::run_virtual`]: on a [`VirtualClock`], as fast as the CPU allows. The clock
//!   jumps to each event's time; the pipeline produces every tick due before the event is
//!   pushed, exactly as a live station would see it. Same recordings and parameters → the
//!   same frames, bit for bit.
//! - [`Replay::spawn_realtime`]: a thread that sends the events into a channel at their
//!   times on any [`Clock`] (a [`selvedge_types::MonotonicClock`] for a live demo).
//!
//! Recorded times are rebased so the earliest event of all sources is at `start_s`. An
//! event stamped earlier than the one before it in the same file (some published
//! recordings are out of order) is sent at the earlier event's time and counted.

use std::path::Path;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::Duration;

use crossbeam_channel::Sender;
use selvedge_perception::device::{DeviceDescription, DeviceEvent, DeviceId, DeviceKind, SerialProtocol};
use selvedge_perception::pipeline::PerceptionPipeline;
use selvedge_types::{Clock, InputFrame, Timestamp, VirtualClock};

use crate::recording::Recording;

/// Why a recording cannot be replayed.
#[derive(Debug, thiserror::Error)]
pub enum ReplayError {
    /// A HID recording without an `R:` line and no descriptor given.
    #[error("{origin}: no report descriptor (R: line); give the device's descriptor with --descriptor")]
    NoDescriptor {
        /// The recording.
        origin: String,
    },
    /// A serial capture of a protocol no decoder speaks.
    #[error("{origin}: serial protocol {protocol:?} is not one of witmotion, selvedge")]
    UnknownProtocol {
        /// The recording.
        origin: String,
        /// What the header said.
        protocol: String,
    },
    /// The recording could not be read.
    #[error(transparent)]
    Recording(#[from] crate::recording::RecordingError),
}

/// One recorded device.
#[derive(Debug, Clone)]
pub struct ReplaySource {
    device: DeviceId,
    description: DeviceDescription,
    /// (recorded time, bytes), times made non-decreasing.
    events: Vec<(u64, Vec<u8>)>,
    reordered: u64,
}

impl ReplaySource {
    /// A source from a recording. `descriptor` stands in for a missing `R:` line.
    pub fn new(
        rec: &Recording,
        device: DeviceId,
        origin: &str,
        descriptor: Option<&[u8]>,
    ) -> Result<Self, ReplayError> {
        let kind = match &rec.serial {
            Some(h) => DeviceKind::Serial {
                protocol: SerialProtocol::from_name(&h.protocol).ok_or_else(|| ReplayError::UnknownProtocol {
                    origin: origin.to_string(),
                    protocol: h.protocol.clone(),
                })?,
                baud: h.baud,
            },
            None => DeviceKind::Hid {
                descriptor: rec
                    .descriptor
                    .clone()
                    .or_else(|| descriptor.map(<[u8]>::to_vec))
                    .ok_or_else(|| ReplayError::NoDescriptor { origin: origin.to_string() })?,
            },
        };
        let mut events = Vec::with_capacity(rec.events.len());
        let mut last = 0u64;
        let mut reordered = 0;
        for e in &rec.events {
            let mut t = e.timestamp().0;
            if t < last {
                reordered += 1;
                t = last;
            }
            last = t;
            events.push((t, e.bytes.clone()));
        }
        Ok(Self {
            device,
            description: DeviceDescription {
                name: rec.name.clone().unwrap_or_else(|| origin.to_string()),
                path: origin.to_string(),
                kind,
            },
            events,
            reordered,
        })
    }

    /// A source read from a file.
    pub fn read(path: &Path, device: DeviceId, descriptor: Option<&[u8]>) -> Result<Self, ReplayError> {
        let rec = Recording::read(path)?;
        Self::new(&rec, device, &path.display().to_string(), descriptor)
    }

    /// Events whose recorded time was earlier than the event before them.
    pub fn reordered(&self) -> u64 {
        self.reordered
    }

    /// The device as announced.
    pub fn description(&self) -> &DeviceDescription {
        &self.description
    }
}

/// The recordings `files` as sources, device ids 0, 1, … in order; `descriptor` is a
/// hid-recorder file whose `R:` line stands in for HID recordings without one.
pub fn read_sources(files: &[impl AsRef<Path>], descriptor: Option<&Path>) -> Result<Vec<ReplaySource>, ReplayError> {
    let descriptor = match descriptor {
        Some(p) => Some(
            Recording::read(p)?
                .descriptor
                .ok_or_else(|| ReplayError::NoDescriptor { origin: format!("{} (--descriptor)", p.display()) })?,
        ),
        None => None,
    };
    files
        .iter()
        .enumerate()
        .map(|(i, f)| {
            let id = u16::try_from(i).unwrap_or(u16::MAX);
            ReplaySource::read(f.as_ref(), DeviceId(id), descriptor.as_deref())
        })
        .collect()
}

/// Several sources, merged in time order.
#[derive(Debug, Clone)]
pub struct Replay {
    events: Vec<DeviceEvent>,
}

impl Replay {
    /// Merges `sources`, rebasing so the earliest event is at `start_s` seconds (`None`:
    /// keep the recorded times, for generated sessions whose times are the truth). Each
    /// source connects at the start (before any event) and disconnects after its last.
    /// Ties keep the order of `sources`, then file order.
    pub fn new(sources: &[ReplaySource], start_s: Option<f64>) -> Self {
        let first = sources.iter().filter_map(|s| s.events.first().map(|e| e.0)).min().unwrap_or(0);
        let (base, start) = match start_s {
            Some(s) => (first, Timestamp::from_secs_f64(s).0),
            None => (0, 0),
        };
        let at = |t: u64| Timestamp(t - base + start);
        // (time, source index, sequence, event)
        let mut all: Vec<(u64, usize, usize, DeviceEvent)> = Vec::new();
        for (si, s) in sources.iter().enumerate() {
            all.push((
                start,
                si,
                0,
                DeviceEvent::Connected { device: s.device, description: s.description.clone(), at: Timestamp(start) },
            ));
            for (k, (t, bytes)) in s.events.iter().enumerate() {
                all.push((
                    at(*t).0,
                    si,
                    k + 1,
                    DeviceEvent::Data { device: s.device, arrived: at(*t), bytes: bytes.clone() },
                ));
            }
            let end = s.events.last().map_or(start, |e| at(e.0).0);
            all.push((
                end,
                si,
                usize::MAX,
                DeviceEvent::Disconnected {
                    device: s.device,
                    at: Timestamp(end),
                    reason: "end of recording".to_string(),
                },
            ));
        }
        all.sort_by_key(|e| (e.0, e.2 == usize::MAX, e.1, e.2));
        Self { events: all.into_iter().map(|e| e.3).collect() }
    }

    /// The merged events.
    pub fn events(&self) -> &[DeviceEvent] {
        &self.events
    }

    /// Runs the replay through `pipeline` on `clock`, handing every frame to `sink`, and
    /// runs on for `tail_s` seconds after the last event (so lifts and stale flags show).
    /// The disconnects at the end of the recordings are not sent, so the tail shows what a
    /// device going quiet looks like rather than an unplug.
    pub fn run_virtual(
        &self,
        pipeline: &mut PerceptionPipeline,
        clock: &VirtualClock,
        tail_s: f64,
        mut sink: impl FnMut(&InputFrame),
    ) {
        let mut frames = Vec::new();
        // The clock moves in steps of at most 0.25 s, so a long pause in a recording is
        // replayed tick by tick rather than skipped as a stalled station would skip it.
        let mut step_to = |pipeline: &mut PerceptionPipeline, t: Timestamp, frames: &mut Vec<InputFrame>| {
            while clock.now() < t {
                let next = Timestamp(clock.now().0.saturating_add(250_000_000).min(t.0));
                clock.advance_to(next);
                frames.clear();
                pipeline.advance(clock.now(), frames);
                frames.iter().for_each(&mut sink);
            }
        };
        for ev in &self.events {
            if matches!(ev, DeviceEvent::Disconnected { .. }) {
                continue;
            }
            step_to(pipeline, ev.time(), &mut frames);
            pipeline.push(ev);
        }
        let end = Timestamp(clock.now().0.saturating_add(Timestamp::from_secs_f64(tail_s.max(0.0)).0));
        step_to(pipeline, end, &mut frames);
    }

    /// Sends the events into `tx` at their times on `clock` from a thread, as a driver
    /// would; stops early when the handle is stopped or the receiver hangs up.
    pub fn spawn_realtime(&self, clock: Arc<dyn Clock>, tx: Sender<DeviceEvent>) -> RealtimeReplay {
        let events = self.events.clone();
        let stop = Arc::new(AtomicBool::new(false));
        let flag = stop.clone();
        let handle = std::thread::spawn(move || {
            for ev in events {
                loop {
                    if flag.load(Ordering::Relaxed) {
                        return;
                    }
                    let now = clock.now();
                    if now >= ev.time() {
                        break;
                    }
                    let wait = Duration::from_nanos((ev.time().0 - now.0).min(2_000_000));
                    std::thread::sleep(wait);
                }
                if tx.send(ev).is_err() {
                    return;
                }
            }
        });
        RealtimeReplay { stop, handle: Some(handle) }
    }
}

/// A replay running on its own thread; dropping it stops and joins the thread.
pub struct RealtimeReplay {
    stop: Arc<AtomicBool>,
    handle: Option<JoinHandle<()>>,
}

impl RealtimeReplay {
    /// Whether every event has been sent (or the replay was stopped).
    pub fn is_finished(&self) -> bool {
        self.handle.as_ref().is_none_or(|h| h.is_finished())
    }
}

impl Drop for RealtimeReplay {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(h) = self.handle.take() {
            let _ = h.join();
        }
    }
}
