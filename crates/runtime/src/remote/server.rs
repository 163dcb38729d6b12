//! The render server (`selvedge station --serve ADDR`): the whole station — perception,
//! physics, rendering — runs here; a thin client sends its devices' raw bytes and shows
//! the frames that come back.
//!
//! One client at a time (a station has one visitor screen), each session on a fresh
//! station from the caller's factory. A session's inputs are stamped on arrival with the
//! server's clock, exactly as a local driver stamps a read, so the perception pipeline
//! (its clock aligner absorbing the link's jitter like a USB transport's) is the one a
//! local station runs. Frames leave through a one-frame mailbox: a link slower than the
//! renderer drops the frames it had no time for (counted) instead of queueing them,
//! because a queue only adds latency. A client that vanishes or sends anything that is
//! not the link format ends its session (logged, with the byte offset); the server waits
//! for the next.

use std::collections::VecDeque;
use std::io::{BufReader, BufWriter, Write};
use std::net::{Shutdown, SocketAddr, TcpListener, TcpStream};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Condvar, Mutex};
use std::time::Duration;

use crossbeam_channel::{bounded, Sender};
use selvedge_core::rgba::RgbaImage;
use selvedge_perception::device::DeviceEvent;
use selvedge_types::{Clock, MonotonicClock, Timestamp};

use super::wire::{Message, MessageReader, WireError, NO_INPUT};
use crate::latency::{Percentiles, Series};
use crate::live::{run_live, EventSource, EVENT_CHANNEL};
use crate::station::{Station, StationError, StationSummary};

/// Inputs whose arrival the server remembers for naming the input a frame shows.
const ARRIVALS_KEPT: usize = 1 << 16;
/// How often a waiting server looks at its stop flag.
const ACCEPT_POLL: Duration = Duration::from_millis(50);

/// What one session's link did, beside the station's own summary.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct ServerLinkCounts {
    /// The client's address.
    pub client: String,
    /// Device events received.
    pub inputs: u64,
    /// Frames sent.
    pub frames_sent: u64,
    /// Frames rendered but replaced by a newer one before the link could take them.
    pub frames_superseded: u64,
    /// Bytes sent.
    pub bytes_sent: u64,
    /// PNG encoding per frame sent.
    pub encode_ms: Percentiles,
    /// Why the session ended (the client closed, or what went wrong).
    pub ended: String,
}

/// One session: the station's summary and the link's counts.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct ServedSession {
    /// The station run (the `station --json` document).
    pub station: StationSummary,
    /// The link.
    pub link: ServerLinkCounts,
}

/// Serves clients from `listener` one after another, each on a station from
/// `make_station`, until `stop` is set or `sessions` have been served; `on_session` gets
/// each one's report. A station that cannot be made is an error (the server stops:
/// nothing would work for the next client either); a client's trouble only ends its
/// session.
pub fn serve(
    listener: &TcpListener,
    mut make_station: impl FnMut() -> Result<Station, StationError>,
    stop: &Arc<AtomicBool>,
    sessions: Option<u64>,
    mut on_session: impl FnMut(&ServedSession),
) -> Result<u64, StationError> {
    let io = |what: &str, e: std::io::Error| StationError::Output(format!("{what}: {e}"));
    listener.set_nonblocking(true).map_err(|e| io("the listening socket", e))?;
    let mut served = 0u64;
    while !stop.load(Ordering::Relaxed) && sessions.is_none_or(|n| served < n) {
        let (stream, peer) = match listener.accept() {
            Ok(c) => c,
            Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => {
                std::thread::sleep(ACCEPT_POLL);
                continue;
            }
            Err(e) => {
                tracing::warn!(error = %e, "accepting a client failed");
                std::thread::sleep(ACCEPT_POLL);
                continue;
            }
        };
        stream.set_nonblocking(false).map_err(|e| io("the client's socket", e))?;
        tracing::info!(%peer, "client connected");
        let station = make_station()?;
        let session = run_session(station, stream, peer, stop)?;
        tracing::info!(%peer, frames = session.station.frames, ended = %session.link.ended, "session over");
        on_session(&session);
        served += 1;
    }
    Ok(served)
}

/// Input sequence numbers by the server time they arrived, oldest first.
type Arrivals = Arc<Mutex<VecDeque<(Timestamp, u64)>>>;

/// The newest input that had arrived by `t`.
fn shown_input(arrivals: &Arrivals, t: Timestamp) -> u64 {
    let a = arrivals.lock().unwrap_or_else(|p| p.into_inner());
    a.iter().rev().find(|(at, _)| *at <= t).map_or(NO_INPUT, |&(_, seq)| seq)
}

/// One client's session on `station`.
fn run_session(
    station: Station,
    stream: TcpStream,
    peer: SocketAddr,
    stop: &Arc<AtomicBool>,
) -> Result<ServedSession, StationError> {
    let io = |what: &str, e: std::io::Error| StationError::Output(format!("{what} ({peer}): {e}"));
    // Frames are small messages that must leave at once.
    stream.set_nodelay(true).map_err(|e| io("setting TCP_NODELAY", e))?;
    let clock: Arc<dyn Clock> = Arc::new(MonotonicClock::new());
    let session_stop = Arc::new(AtomicBool::new(false));
    let arrivals: Arrivals = Arc::new(Mutex::new(VecDeque::new()));
    let (tx, rx) = bounded(EVENT_CHANNEL);
    let ended = Arc::new(Mutex::new(String::from("the server stopped")));

    let reader = {
        let stream = stream.try_clone().map_err(|e| io("cloning the socket", e))?;
        let (clock, session_stop, arrivals, ended) =
            (Arc::clone(&clock), Arc::clone(&session_stop), Arc::clone(&arrivals), Arc::clone(&ended));
        std::thread::Builder::new()
            .name("selvedge-link-in".into())
            .spawn(move || {
                let (inputs, why) = read_inputs(stream, &*clock, &tx, &arrivals);
                *ended.lock().unwrap_or_else(|p| p.into_inner()) = why;
                session_stop.store(true, Ordering::Release);
                inputs
            })
            .map_err(|e| io("starting the link reader", e))?
    };
    let mailbox = Arc::new(Mailbox::default());
    let writer = {
        let stream = stream.try_clone().map_err(|e| io("cloning the socket", e))?;
        let (mailbox, session_stop, ended) = (Arc::clone(&mailbox), Arc::clone(&session_stop), Arc::clone(&ended));
        std::thread::Builder::new()
            .name("selvedge-link-out".into())
            .spawn(move || {
                let out = send_frames(stream, &mailbox);
                if let Some(e) = &out.2 {
                    *ended.lock().unwrap_or_else(|p| p.into_inner()) = format!("sending frames failed: {e}");
                    session_stop.store(true, Ordering::Release);
                }
                out
            })
            .map_err(|e| io("starting the link writer", e))?
    };

    let superseded = AtomicU64::new(0);
    let result = run_live(station, clock, EventSource::Remote, rx, Arc::clone(&session_stop), None, |f| {
        if stop.load(Ordering::Relaxed) {
            session_stop.store(true, Ordering::Release);
        }
        let input_seq = shown_input(&arrivals, f.input_time);
        if mailbox.put(OutFrame { index: f.index, input_seq, image: f.image.clone() }) {
            superseded.fetch_add(1, Ordering::Relaxed);
        }
        Ok(())
    });
    mailbox.close();
    let (mut out, sent, _) = writer.join().map_err(|_| StationError::Output("the link writer panicked".into()))?;
    let station = result?;
    // The summary goes last, then the socket closes both ways (which ends the reader).
    if let Ok(summary) = serde_json::to_string(&station) {
        let end = Message::End { summary };
        let sent = end
            .write_to(&mut out)
            .and_then(|()| out.flush().map_err(|source| WireError::Io { what: "sending the summary".into(), source }));
        if let Err(e) = sent {
            tracing::warn!(error = %e, "the session's summary did not reach the client");
        }
    }
    drop(out);
    let _ = stream.shutdown(Shutdown::Both);
    let inputs = reader.join().map_err(|_| StationError::Output("the link reader panicked".into()))?;
    let ended = ended.lock().unwrap_or_else(|p| p.into_inner()).clone();
    Ok(ServedSession {
        station,
        link: ServerLinkCounts {
            client: peer.to_string(),
            inputs,
            frames_sent: sent.frames,
            frames_superseded: superseded.load(Ordering::Relaxed),
            bytes_sent: sent.bytes,
            encode_ms: sent.encode.summary(),
            ended,
        },
    })
}

/// Reads the client's inputs into `tx`, stamped on arrival, until the stream ends or is
/// not the link format; returns how many and why it stopped.
fn read_inputs(stream: TcpStream, clock: &dyn Clock, tx: &Sender<DeviceEvent>, arrivals: &Arrivals) -> (u64, String) {
    let mut reader = MessageReader::new(BufReader::new(stream));
    let mut inputs = 0u64;
    loop {
        let msg = match reader.next_message() {
            Ok(Some(m)) => m,
            Ok(None) => return (inputs, "the client closed the link".into()),
            Err(e) => {
                tracing::warn!(error = %e, "the client's stream is unreadable: the session ends");
                return (inputs, e.to_string());
            }
        };
        let at = clock.now();
        let seq = msg.seq();
        let ev = match msg {
            Message::Connected { device, description, .. } => DeviceEvent::Connected { device, description, at },
            Message::Data { device, bytes, .. } => DeviceEvent::Data { device, arrived: at, bytes },
            Message::Disconnected { device, reason, .. } => DeviceEvent::Disconnected { device, at, reason },
            Message::Frame { .. } | Message::End { .. } => {
                let why = format!("the link's byte {}: a client sent a server's message", reader.offset());
                tracing::warn!("{why}: the session ends");
                return (inputs, why);
            }
        };
        if tx.send(ev).is_err() {
            return (inputs, "the station stopped".into());
        }
        inputs += 1;
        if let Some(seq) = seq {
            let mut a = arrivals.lock().unwrap_or_else(|p| p.into_inner());
            if a.len() == ARRIVALS_KEPT {
                a.pop_front();
            }
            a.push_back((at, seq));
        }
    }
}

/// A rendered frame waiting for the link.
struct OutFrame {
    index: u64,
    input_seq: u64,
    image: RgbaImage,
}

/// The newest frame not yet sent (one slot: a newer frame replaces it).
#[derive(Default)]
struct Mailbox {
    slot: Mutex<(Option<OutFrame>, bool)>,
    ready: Condvar,
}

impl Mailbox {
    /// Leaves `f` for the writer; true when it replaced a frame never sent.
    fn put(&self, f: OutFrame) -> bool {
        let mut s = self.slot.lock().unwrap_or_else(|p| p.into_inner());
        let replaced = s.0.replace(f).is_some();
        self.ready.notify_one();
        replaced
    }

    /// No more frames: the writer finishes.
    fn close(&self) {
        self.slot.lock().unwrap_or_else(|p| p.into_inner()).1 = true;
        self.ready.notify_one();
    }

    /// The next frame, or `None` once closed and empty.
    fn take(&self) -> Option<OutFrame> {
        let mut s = self.slot.lock().unwrap_or_else(|p| p.into_inner());
        loop {
            if let Some(f) = s.0.take() {
                return Some(f);
            }
            if s.1 {
                return None;
            }
            s = self.ready.wait(s).unwrap_or_else(|p| p.into_inner());
        }
    }
}

#[derive(Default)]
struct SentCounts {
    frames: u64,
    bytes: u64,
    encode: Series,
}

/// Sends the mailbox's frames until it closes or the link fails; returns the stream (for
/// the summary), what was sent and the error that stopped it.
fn send_frames(stream: TcpStream, mailbox: &Mailbox) -> (BufWriter<TcpStream>, SentCounts, Option<String>) {
    let mut out = BufWriter::new(stream);
    let mut c = SentCounts::default();
    let stopwatch = MonotonicClock::new();
    while let Some(f) = mailbox.take() {
        let t0 = stopwatch.now();
        let png = match f.image.encode_png() {
            Ok(p) => p,
            Err(e) => return (out, c, Some(e.to_string())),
        };
        c.encode.record(crate::motion::seconds(t0, stopwatch.now()));
        let msg = Message::Frame { index: f.index, input_seq: f.input_seq, png }.encode();
        if let Err(e) = out.write_all(&msg).and_then(|()| out.flush()) {
            return (out, c, Some(e.to_string()));
        }
        c.frames += 1;
        c.bytes += msg.len() as u64;
    }
    (out, c, None)
}
