//! The thin client (`selvedge station --connect ADDR`): the visitor's screen and devices
//! at the artwork, the station itself on a render server. It sends its devices' raw
//! events (live drivers, or recordings at their own pace), shows the frames that come
//! back and measures what the visitor feels: the end-to-end latency from an input to the
//! first frame on screen that shows it, both ends read on the client's own clock (no
//! clock sync needed), and the spacing of the frames (jitter).

use std::collections::VecDeque;
use std::io::{BufReader, BufWriter, Write};
use std::net::{Shutdown, SocketAddr, TcpStream, ToSocketAddrs};
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Duration;

use crossbeam_channel::{bounded, Receiver, RecvTimeoutError};
use selvedge_core::rgba::RgbaImage;
use selvedge_display::window::frames::FrameSender;
use selvedge_mock::replay::Replay;
use selvedge_perception::device::DeviceEvent;
use selvedge_types::{Clock, MonotonicClock, Timestamp};

use super::wire::{Message, MessageReader, NO_INPUT};
use crate::config::DevicesConfig;
use crate::latency::{Percentiles, Series};
use crate::live::{open_devices, realtime_replay, EventSource, EVENT_CHANNEL};
use crate::station::StationError;

/// How long the client tries to reach the server.
pub const CONNECT_TIMEOUT: Duration = Duration::from_secs(10);
/// Inputs whose time the client remembers for the latency of the frame that shows them.
const SENT_KEPT: usize = 1 << 16;

/// Where the client's inputs come from.
pub enum ClientInput {
    /// Recordings at their own pace; the session ends `tail_s` after the last event.
    Replay {
        /// The recordings.
        replay: Replay,
        /// Seconds to run on after the last event.
        tail_s: f64,
    },
    /// The devices the config names (until `stop`).
    Devices(DevicesConfig),
}

/// What the thin client measured (the `station --connect --json` document).
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct ClientReport {
    /// The server's address.
    pub server: String,
    /// Device events sent.
    pub inputs_sent: u64,
    /// Frames received and shown.
    pub frames_received: u64,
    /// Frame numbers the server skipped (rendered while the link was busy).
    pub frames_skipped: u64,
    /// Input → first frame showing it, decoded at the client.
    pub end_to_end_ms: Percentiles,
    /// Standard deviation of the end-to-end latency.
    pub end_to_end_std_ms: f64,
    /// Inputs the end-to-end latency was measured on (frames that showed a newer input).
    pub end_to_end_samples: u64,
    /// Time between frames arriving.
    pub frame_interval_ms: Percentiles,
    /// Its standard deviation (the jitter the visitor sees).
    pub frame_interval_std_ms: f64,
    /// PNG decoding per frame.
    pub decode_ms: Percentiles,
    /// Bytes received.
    pub bytes_received: u64,
    /// Wall time of the session.
    pub seconds: f64,
    /// The server's summary of the session (its `station --json` document), when it
    /// arrived.
    pub server_summary: Option<serde_json::Value>,
}

/// What the client does with the frames beside measuring them.
#[derive(Default)]
pub struct ClientOutput<'a> {
    /// Write each as frame_00000.png … here.
    pub frames_dir: Option<PathBuf>,
    /// Stop after this many frames.
    pub frames: Option<u64>,
    /// Show them in the station window.
    pub window: Option<&'a FrameSender>,
}

/// Connects to the server at `addr`, sends `input`'s events and takes the frames until
/// the input ends (a replay's tail passed), `stop` is set or the server ends the
/// session. An unreachable server, or a stream that is not the link format, is an error
/// naming the address (and the byte offset).
pub fn connect(
    addr: &str,
    input: ClientInput,
    output: &ClientOutput<'_>,
    stop: &Arc<AtomicBool>,
) -> Result<ClientReport, StationError> {
    let fail = |what: String| StationError::Output(what);
    let target = resolve(addr)?;
    let stream = TcpStream::connect_timeout(&target, CONNECT_TIMEOUT).map_err(|e| {
        fail(format!("connecting to the render server at {addr}: {e}; is `selvedge station --serve` running there?"))
    })?;
    stream.set_nodelay(true).map_err(|e| fail(format!("setting TCP_NODELAY ({addr}): {e}")))?;
    if let Some(d) = &output.frames_dir {
        std::fs::create_dir_all(d).map_err(|e| fail(format!("creating {}: {e}", d.display())))?;
    }
    let clock: Arc<dyn Clock> = Arc::new(MonotonicClock::new());
    let started = clock.now();
    let (source, events, end) = match &input {
        ClientInput::Replay { replay, tail_s } => {
            let (source, rx) = realtime_replay(replay, Arc::clone(&clock), *tail_s);
            let end = match &source {
                EventSource::Replay { end, tail_s, .. } => Some(Timestamp(end.0.saturating_add((tail_s * 1e9) as u64))),
                _ => None,
            };
            (source, rx, end)
        }
        ClientInput::Devices(devices) => {
            let (tx, rx) = bounded(EVENT_CHANNEL);
            let handles = open_devices(devices, Arc::clone(&clock), &tx)?;
            if handles.is_empty() {
                tracing::warn!("no devices (devices.mode = \"none\"): the client only watches");
            }
            (EventSource::Drivers(handles), rx, None)
        }
    };
    let sent: Arc<Mutex<VecDeque<(u64, Timestamp)>>> = Arc::new(Mutex::new(VecDeque::new()));
    let inputs_sent = Arc::new(AtomicU64::new(0));
    let sender = {
        let stream = stream.try_clone().map_err(|e| fail(format!("cloning the socket: {e}")))?;
        let (clock, sent, inputs_sent, stop) =
            (Arc::clone(&clock), Arc::clone(&sent), Arc::clone(&inputs_sent), Arc::clone(stop));
        std::thread::Builder::new()
            .name("selvedge-link-in".into())
            .spawn(move || {
                let r = send_inputs(&stream, &events, &*clock, end, &sent, &inputs_sent, &stop);
                // The server ends the session when the client's side closes.
                let _ = stream.shutdown(Shutdown::Write);
                r
            })
            .map_err(|e| fail(format!("starting the input sender: {e}")))?
    };

    let mut reader =
        MessageReader::new(BufReader::new(stream.try_clone().map_err(|e| fail(format!("cloning the socket: {e}")))?));
    let stopwatch = MonotonicClock::new();
    let (mut e2e, mut interval, mut decode) = (Series::default(), Series::default(), Series::default());
    let (mut frames, mut skipped, mut last_index, mut last_seq) = (0u64, 0u64, None::<u64>, None::<u64>);
    let mut last_arrival: Option<Timestamp> = None;
    let mut summary = None;
    let mut result = Ok(());
    loop {
        let msg = match reader.next_message() {
            Ok(Some(m)) => m,
            Ok(None) => break,
            Err(e) => {
                result = Err(fail(format!("the render server at {addr}: {e}")));
                break;
            }
        };
        match msg {
            Message::Frame { index, input_seq, png } => {
                let t0 = stopwatch.now();
                let image = match RgbaImage::decode_png(&png, &format!("frame {index} from {addr}")) {
                    Ok(i) => i,
                    Err(e) => {
                        result = Err(fail(e.to_string()));
                        break;
                    }
                };
                decode.record(crate::motion::seconds(t0, stopwatch.now()));
                let now = clock.now();
                if let Some(prev) = last_arrival {
                    interval.record(now.0.saturating_sub(prev.0) as f64 * 1e-9);
                }
                last_arrival = Some(now);
                if let Some(prev) = last_index {
                    skipped += index.saturating_sub(prev + 1);
                }
                last_index = Some(index);
                if input_seq != NO_INPUT && last_seq.is_none_or(|s| input_seq > s) {
                    last_seq = Some(input_seq);
                    if let Some(t) = sent_time(&sent, input_seq) {
                        e2e.record(now.0.saturating_sub(t.0) as f64 * 1e-9);
                    }
                }
                if let Some(d) = &output.frames_dir {
                    let path = d.join(format!("frame_{frames:05}.png"));
                    if let Err(e) = image.save_png(&path) {
                        result = Err(fail(e.to_string()));
                        break;
                    }
                }
                if let Some(w) = output.window {
                    w.send(image);
                }
                frames += 1;
                if output.frames.is_some_and(|n| frames >= n) {
                    stop.store(true, Ordering::Relaxed);
                }
            }
            Message::End { summary: s } => {
                summary = serde_json::from_str(&s).ok();
                break;
            }
            other => {
                result = Err(fail(format!(
                    "the render server at {addr}, byte {}: a server sent a client's message ({:?})",
                    reader.offset(),
                    other.seq()
                )));
                break;
            }
        }
    }
    stop.store(true, Ordering::Relaxed);
    let _ = stream.shutdown(Shutdown::Both);
    let send_result = sender.join().map_err(|_| fail("the input sender panicked".into()))?;
    match source {
        EventSource::Drivers(handles) => handles.into_iter().for_each(|h| {
            h.stop();
        }),
        other => drop(other),
    }
    result?;
    if let Err(e) = send_result {
        // Sending fails once the server has closed; only an early failure matters.
        if summary.is_none() {
            return Err(fail(format!("sending inputs to {addr}: {e}")));
        }
    }
    Ok(ClientReport {
        server: addr.to_string(),
        inputs_sent: inputs_sent.load(Ordering::Relaxed),
        frames_received: frames,
        frames_skipped: skipped,
        end_to_end_ms: e2e.summary(),
        end_to_end_std_ms: e2e.std_ms(),
        end_to_end_samples: e2e.len(),
        frame_interval_ms: interval.summary(),
        frame_interval_std_ms: interval.std_ms(),
        decode_ms: decode.summary(),
        bytes_received: reader.offset(),
        seconds: clock.now().0.saturating_sub(started.0) as f64 * 1e-9,
        server_summary: summary,
    })
}

fn resolve(addr: &str) -> Result<SocketAddr, StationError> {
    addr.to_socket_addrs()
        .map_err(|e| StationError::Output(format!("--connect {addr:?}: not an address ({e}); give HOST:PORT")))?
        .next()
        .ok_or_else(|| StationError::Output(format!("--connect {addr:?}: resolves to no address")))
}

/// When input `seq` happened (its source's stamp on the client clock).
fn sent_time(sent: &Mutex<VecDeque<(u64, Timestamp)>>, seq: u64) -> Option<Timestamp> {
    let s = sent.lock().unwrap_or_else(|p| p.into_inner());
    let first = s.front()?.0;
    let i = usize::try_from(seq.checked_sub(first)?).ok()?;
    s.get(i).filter(|(q, _)| *q == seq).map(|&(_, t)| t)
}

/// Sends the events as they come, numbered, until the input ends (`end` passed, or every
/// source hung up), `stop` is set, or the link fails.
fn send_inputs(
    stream: &TcpStream,
    events: &Receiver<DeviceEvent>,
    clock: &dyn Clock,
    end: Option<Timestamp>,
    sent: &Mutex<VecDeque<(u64, Timestamp)>>,
    inputs_sent: &AtomicU64,
    stop: &AtomicBool,
) -> Result<(), String> {
    let mut out = BufWriter::new(stream);
    let mut seq = 0u64;
    while !stop.load(Ordering::Relaxed) {
        if end.is_some_and(|e| clock.now() > e) {
            break;
        }
        let ev = match events.recv_timeout(Duration::from_millis(20)) {
            Ok(ev) => ev,
            Err(RecvTimeoutError::Timeout) => continue,
            // Every source hung up: a replay waits out its tail, drivers are done.
            Err(RecvTimeoutError::Disconnected) if end.is_some() => {
                std::thread::sleep(Duration::from_millis(20));
                continue;
            }
            Err(RecvTimeoutError::Disconnected) => break,
        };
        let at = ev.time();
        let msg = match ev {
            DeviceEvent::Connected { device, description, .. } => Message::Connected { device, seq, description },
            DeviceEvent::Data { device, bytes, .. } => Message::Data { device, seq, bytes },
            DeviceEvent::Disconnected { device, reason, .. } => Message::Disconnected { device, seq, reason },
        };
        {
            let mut s = sent.lock().unwrap_or_else(|p| p.into_inner());
            if s.len() == SENT_KEPT {
                s.pop_front();
            }
            s.push_back((seq, at));
        }
        msg.write_to(&mut out).map_err(|e| e.to_string())?;
        out.flush().map_err(|e| e.to_string())?;
        inputs_sent.fetch_add(1, Ordering::Relaxed);
        seq += 1;
    }
    Ok(())
}
