//! Real device drivers (DESIGN §5, §7): one thread per configured device — a hidraw
//! multitouch digitizer through hidapi ([`hid`]), a serial IMU or force sensor through
//! serialport ([`serial`]) — that opens the device, announces it
//! ([`DeviceEvent::Connected`]), sends every read as [`DeviceEvent::Data`] stamped with
//! the station [`Clock`] right after the read returned, reports a lost device
//! ([`DeviceEvent::Disconnected`]) and reopens it with exponential [`Backoff`].
//!
//! The drivers do not decode: bytes go downstream as read, so a replayed recording and a
//! live device pass through the same decoders. They send into a bounded channel the
//! station creates; a consumer that falls behind costs dropped reads (counted in
//! [`DriverStats`]), never a blocked driver. Nothing the OS or a device does panics a
//! driver: every failure becomes a reason string naming the device path. Reads use a
//! short timeout so [`DriverHandle::stop`] (or dropping the handle) ends the thread within
//! about one read timeout.
//!
//! [`list_devices`] enumerates what is attached, for `selvedge devices`.

pub mod backoff;
pub mod hid;
pub mod serial;

use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::Duration;

use crossbeam_channel::{Receiver, RecvTimeoutError, SendTimeoutError, Sender, TryRecvError};
use selvedge_types::Clock;

use crate::device::{DeviceDescription, DeviceEvent, DeviceId};

pub use backoff::Backoff;
pub use hid::{list_hid_devices, spawn_hid, HidConfig, HidDeviceEntry, HidTarget};
pub use serial::{list_serial_ports, spawn_serial, SerialConfig, SerialPortEntry};

/// How long a driver waits for room in the channel before it drops a read.
pub const DEFAULT_SEND_TIMEOUT: Duration = Duration::from_millis(20);
/// How long one read waits for data before the driver checks whether it should stop.
pub const DEFAULT_READ_TIMEOUT: Duration = Duration::from_millis(50);

/// What a driver has done so far (a snapshot; see [`DriverHandle::stats`]).
#[derive(Debug, Clone, Default, PartialEq, Eq, serde::Serialize)]
pub struct DriverStats {
    /// Whether the device is open right now.
    pub connected: bool,
    /// Successful opens.
    pub connects: u64,
    /// Open connections lost (read errors, unplugs); not counting [`DriverHandle::stop`].
    pub disconnects: u64,
    /// Failed open attempts (device absent, no permission, ...).
    pub open_failures: u64,
    /// Reads delivered as [`DeviceEvent::Data`].
    pub reads: u64,
    /// Bytes delivered.
    pub bytes: u64,
    /// Reads dropped because the channel stayed full for the send timeout.
    pub dropped_reads: u64,
    /// Bytes in the dropped reads.
    pub dropped_bytes: u64,
    /// The last open or read failure, naming the device path.
    pub last_error: Option<String>,
}

#[derive(Debug, Default)]
struct SharedStats {
    connected: AtomicBool,
    connects: AtomicU64,
    disconnects: AtomicU64,
    open_failures: AtomicU64,
    reads: AtomicU64,
    bytes: AtomicU64,
    dropped_reads: AtomicU64,
    dropped_bytes: AtomicU64,
    last_error: Mutex<Option<String>>,
}

impl SharedStats {
    fn snapshot(&self) -> DriverStats {
        let get = |a: &AtomicU64| a.load(Ordering::Relaxed);
        DriverStats {
            connected: self.connected.load(Ordering::Relaxed),
            connects: get(&self.connects),
            disconnects: get(&self.disconnects),
            open_failures: get(&self.open_failures),
            reads: get(&self.reads),
            bytes: get(&self.bytes),
            dropped_reads: get(&self.dropped_reads),
            dropped_bytes: get(&self.dropped_bytes),
            last_error: self.last_error.lock().unwrap_or_else(|e| e.into_inner()).clone(),
        }
    }

    fn set_error(&self, reason: &str) {
        *self.last_error.lock().unwrap_or_else(|e| e.into_inner()) = Some(reason.to_string());
    }
}

/// A running driver thread. [`DriverHandle::stop`] or dropping the handle stops the
/// thread and waits for it (within about one read timeout).
#[derive(Debug)]
pub struct DriverHandle {
    device: DeviceId,
    stop: Option<Sender<()>>,
    thread: Option<JoinHandle<()>>,
    stats: Arc<SharedStats>,
}

impl DriverHandle {
    /// The device id its events carry.
    pub fn device(&self) -> DeviceId {
        self.device
    }

    /// What the driver has done so far.
    pub fn stats(&self) -> DriverStats {
        self.stats.snapshot()
    }

    /// Whether the thread has ended (stopped, or every receiver of its channel is gone).
    pub fn is_finished(&self) -> bool {
        self.thread.as_ref().is_none_or(|t| t.is_finished())
    }

    /// Stops the thread, waits for it and returns the final counts.
    pub fn stop(mut self) -> DriverStats {
        self.shutdown();
        self.stats.snapshot()
    }

    fn shutdown(&mut self) {
        // Dropping the only sender disconnects the stop channel, which wakes the thread
        // out of a backoff wait at once and ends its read loop at the next timeout.
        self.stop.take();
        if let Some(t) = self.thread.take() {
            // A panicked driver has nothing more to report; its stats stay readable.
            let _ = t.join();
        }
        self.stats.connected.store(false, Ordering::Relaxed);
    }
}

impl Drop for DriverHandle {
    fn drop(&mut self) {
        self.shutdown();
    }
}

/// What one read of an open device gave.
pub(crate) enum ReadOutcome {
    /// This many bytes at the start of the buffer.
    Data(usize),
    /// Nothing within the read timeout.
    Idle,
    /// The device is gone; the reason names its path.
    Gone(String),
}

/// An open device.
pub(crate) trait Connection {
    /// One read into `buf`, waiting at most the driver's read timeout.
    fn read(&mut self, buf: &mut [u8]) -> ReadOutcome;
}

/// Something a driver thread can (re)open.
pub(crate) trait Source: Send + 'static {
    /// The open device.
    type Conn: Connection;
    /// Opens the device and describes it, or says why not (naming the path).
    fn open(&mut self) -> Result<(Self::Conn, DeviceDescription), String>;
}

/// Settings every driver shares.
#[derive(Debug, Clone)]
pub(crate) struct LoopSettings {
    pub device: DeviceId,
    pub backoff: Backoff,
    pub send_timeout: Duration,
    pub buf_len: usize,
}

/// Starts the thread that runs `source` (see the module docs for what it sends).
pub(crate) fn spawn_driver<S: Source>(
    thread_name: String,
    source: S,
    settings: LoopSettings,
    clock: Arc<dyn Clock>,
    events: Sender<DeviceEvent>,
) -> std::io::Result<DriverHandle> {
    let (stop_tx, stop_rx) = crossbeam_channel::bounded::<()>(0);
    let stats = Arc::new(SharedStats::default());
    let device = settings.device;
    let ctx = LoopCtx { settings, clock, events, stop: stop_rx, stats: Arc::clone(&stats) };
    let thread = std::thread::Builder::new().name(thread_name).spawn(move || ctx.run(source))?;
    Ok(DriverHandle { device, stop: Some(stop_tx), thread: Some(thread), stats })
}

struct LoopCtx {
    settings: LoopSettings,
    clock: Arc<dyn Clock>,
    events: Sender<DeviceEvent>,
    stop: Receiver<()>,
    stats: Arc<SharedStats>,
}

/// A driver loop ends: the handle asked it to, or nobody listens any more.
struct Stop;

impl LoopCtx {
    fn stopped(&self) -> bool {
        !matches!(self.stop.try_recv(), Err(TryRecvError::Empty))
    }

    /// Waits `d` unless asked to stop first; true when asked to stop.
    fn wait(&self, d: Duration) -> bool {
        !matches!(self.stop.recv_timeout(d), Err(RecvTimeoutError::Timeout))
    }

    /// Sends a Connected/Disconnected event, waiting for room as long as it takes (these
    /// must not be lost), unless asked to stop.
    fn send_control(&self, mut ev: DeviceEvent) -> Result<(), Stop> {
        loop {
            match self.events.send_timeout(ev, Duration::from_millis(50)) {
                Ok(()) => return Ok(()),
                Err(SendTimeoutError::Timeout(e)) => {
                    if self.stopped() {
                        return Err(Stop);
                    }
                    ev = e;
                }
                Err(SendTimeoutError::Disconnected(_)) => return Err(Stop),
            }
        }
    }

    fn send_data(&self, bytes: Vec<u8>, arrived: selvedge_types::Timestamp) -> Result<(), Stop> {
        let n = bytes.len() as u64;
        let ev = DeviceEvent::Data { device: self.settings.device, arrived, bytes };
        match self.events.send_timeout(ev, self.settings.send_timeout) {
            Ok(()) => {
                self.stats.reads.fetch_add(1, Ordering::Relaxed);
                self.stats.bytes.fetch_add(n, Ordering::Relaxed);
                Ok(())
            }
            Err(SendTimeoutError::Timeout(_)) => {
                self.stats.dropped_reads.fetch_add(1, Ordering::Relaxed);
                self.stats.dropped_bytes.fetch_add(n, Ordering::Relaxed);
                Ok(())
            }
            Err(SendTimeoutError::Disconnected(_)) => Err(Stop),
        }
    }

    fn run<S: Source>(self, mut source: S) {
        let _ = self.run_inner(&mut source);
        self.stats.connected.store(false, Ordering::Relaxed);
    }

    fn run_inner<S: Source>(&self, source: &mut S) -> Result<(), Stop> {
        let device = self.settings.device;
        let mut backoff = self.settings.backoff.clone();
        let mut buf = vec![0u8; self.settings.buf_len.max(1)];
        // Whether downstream has been told the device is absent since it was last seen, so
        // a device missing for an hour is announced once, not at every retry.
        let mut told_absent = false;
        loop {
            if self.stopped() {
                return Err(Stop);
            }
            match source.open() {
                Ok((mut conn, description)) => {
                    backoff.reset();
                    self.stats.connects.fetch_add(1, Ordering::Relaxed);
                    self.stats.connected.store(true, Ordering::Relaxed);
                    self.send_control(DeviceEvent::Connected { device, description, at: self.clock.now() })?;
                    loop {
                        if self.stopped() {
                            return Err(Stop);
                        }
                        match conn.read(&mut buf) {
                            ReadOutcome::Data(n) => {
                                let arrived = self.clock.now();
                                let n = n.min(buf.len());
                                self.send_data(buf[..n].to_vec(), arrived)?;
                            }
                            ReadOutcome::Idle => {}
                            ReadOutcome::Gone(reason) => {
                                self.stats.connected.store(false, Ordering::Relaxed);
                                self.stats.disconnects.fetch_add(1, Ordering::Relaxed);
                                self.stats.set_error(&reason);
                                told_absent = true;
                                self.send_control(DeviceEvent::Disconnected { device, at: self.clock.now(), reason })?;
                                break;
                            }
                        }
                    }
                }
                Err(reason) => {
                    self.stats.open_failures.fetch_add(1, Ordering::Relaxed);
                    self.stats.set_error(&reason);
                    if !told_absent {
                        told_absent = true;
                        self.send_control(DeviceEvent::Disconnected { device, at: self.clock.now(), reason })?;
                    }
                }
            }
            if self.wait(backoff.next_delay()) {
                return Err(Stop);
            }
        }
    }
}

/// Everything attached that a driver could open, for `selvedge devices`.
#[derive(Debug, Clone, Default, PartialEq, Eq, serde::Serialize)]
pub struct DeviceList {
    /// hidraw devices, one entry per device node.
    pub hid: Vec<HidDeviceEntry>,
    /// Why HID enumeration failed, when it did (the list is then empty).
    pub hid_error: Option<String>,
    /// Serial ports.
    pub serial: Vec<SerialPortEntry>,
    /// Why serial enumeration failed, when it did (the list is then empty).
    pub serial_error: Option<String>,
}

/// Enumerates HID devices and serial ports. Never fails: an enumeration that cannot run
/// (no `/sys`, no permission) is reported in the list's `*_error` fields.
pub fn list_devices() -> DeviceList {
    let (hid, hid_error) = match list_hid_devices() {
        Ok(v) => (v, None),
        Err(e) => (Vec::new(), Some(e)),
    };
    let (serial, serial_error) = match list_serial_ports() {
        Ok(v) => (v, None),
        Err(e) => (Vec::new(), Some(e)),
    };
    DeviceList { hid, hid_error, serial, serial_error }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::device::{DeviceKind, SerialProtocol};
    use selvedge_types::VirtualClock;
    use std::collections::VecDeque;

    /// A scripted device: each open takes the next script (None: the open fails); each
    /// read pops the next outcome, and an empty script reads as idle.
    struct Scripted {
        opens: VecDeque<Option<VecDeque<Step>>>,
        clock: VirtualClock,
    }

    #[derive(Clone)]
    enum Step {
        Bytes(Vec<u8>),
        Gone,
    }

    struct ScriptedConn {
        steps: VecDeque<Step>,
        clock: VirtualClock,
    }

    impl Connection for ScriptedConn {
        fn read(&mut self, buf: &mut [u8]) -> ReadOutcome {
            self.clock.advance(1_000);
            match self.steps.pop_front() {
                Some(Step::Bytes(b)) => {
                    buf[..b.len()].copy_from_slice(&b);
                    ReadOutcome::Data(b.len())
                }
                Some(Step::Gone) => ReadOutcome::Gone("scripted: gone".into()),
                None => {
                    std::thread::sleep(Duration::from_millis(1));
                    ReadOutcome::Idle
                }
            }
        }
    }

    impl Source for Scripted {
        type Conn = ScriptedConn;
        fn open(&mut self) -> Result<(ScriptedConn, DeviceDescription), String> {
            match self.opens.pop_front().flatten() {
                Some(steps) => Ok((
                    ScriptedConn { steps, clock: self.clock.clone() },
                    DeviceDescription {
                        name: "scripted".into(),
                        path: "/dev/scripted".into(),
                        kind: DeviceKind::Serial { protocol: SerialProtocol::Witmotion, baud: 9600 },
                    },
                )),
                None => Err("/dev/scripted: not there".into()),
            }
        }
    }

    fn settings(send_timeout_ms: u64) -> LoopSettings {
        LoopSettings {
            device: DeviceId(7),
            backoff: Backoff::new(Duration::from_millis(5), Duration::from_millis(20)),
            send_timeout: Duration::from_millis(send_timeout_ms),
            buf_len: 64,
        }
    }

    fn recv(rx: &Receiver<DeviceEvent>) -> DeviceEvent {
        match rx.recv_timeout(Duration::from_secs(5)) {
            Ok(ev) => ev,
            Err(e) => panic!("no event within 5 s: {e}"),
        }
    }

    #[test]
    fn connects_reads_loses_and_reconnects_after_failed_opens() {
        let clock = VirtualClock::new();
        let first = VecDeque::from([Step::Bytes(vec![1, 2]), Step::Bytes(vec![3]), Step::Gone]);
        let second = VecDeque::from([Step::Bytes(vec![4])]);
        let source =
            Scripted { opens: VecDeque::from([None, Some(first), None, None, Some(second)]), clock: clock.clone() };
        let (tx, rx) = crossbeam_channel::bounded(16);
        let h = spawn_driver("t".into(), source, settings(20), Arc::new(clock), tx).expect("spawn");
        // The first failed open is announced once, naming the path.
        assert!(matches!(recv(&rx), DeviceEvent::Disconnected { ref reason, .. } if reason.contains("/dev/scripted")));
        assert!(matches!(recv(&rx), DeviceEvent::Connected { device: DeviceId(7), .. }));
        let mut times = Vec::new();
        for want in [vec![1u8, 2], vec![3]] {
            match recv(&rx) {
                DeviceEvent::Data { bytes, arrived, .. } => {
                    assert_eq!(bytes, want);
                    times.push(arrived);
                }
                other => panic!("expected data, got {other:?}"),
            }
        }
        assert!(times[1] > times[0], "arrival times come from the clock after each read");
        assert!(matches!(recv(&rx), DeviceEvent::Disconnected { ref reason, .. } if reason == "scripted: gone"));
        // Two failed opens after the loss are not announced again; then it is back.
        assert!(matches!(recv(&rx), DeviceEvent::Connected { .. }));
        assert!(matches!(recv(&rx), DeviceEvent::Data { ref bytes, .. } if bytes == &[4]));
        let st = h.stop();
        assert_eq!((st.connects, st.disconnects, st.open_failures), (2, 1, 3));
        assert_eq!((st.reads, st.bytes, st.dropped_reads), (3, 4, 0));
        assert!(!st.connected, "a stopped driver is not connected");
        assert!(rx.try_recv().is_err(), "stop sends nothing");
    }

    #[test]
    fn a_full_channel_drops_reads_and_counts_them() {
        let clock = VirtualClock::new();
        let steps: VecDeque<Step> = (0..10u8).map(|i| Step::Bytes(vec![i; 3])).collect();
        let source = Scripted { opens: VecDeque::from([Some(steps)]), clock: clock.clone() };
        // Room for Connected and one read; nobody receives until the driver has tried all.
        let (tx, rx) = crossbeam_channel::bounded(2);
        let h = spawn_driver("t".into(), source, settings(1), Arc::new(clock), tx).expect("spawn");
        let mut st = h.stats();
        for _ in 0..500 {
            st = h.stats();
            if st.reads + st.dropped_reads == 10 {
                break;
            }
            std::thread::sleep(Duration::from_millis(5));
        }
        assert_eq!((st.reads, st.dropped_reads, st.dropped_bytes), (1, 9, 27));
        assert!(matches!(rx.try_recv(), Ok(DeviceEvent::Connected { .. })));
        assert!(matches!(rx.try_recv(), Ok(DeviceEvent::Data { ref bytes, .. }) if bytes == &[0, 0, 0]));
        drop(h);
    }

    #[test]
    fn stops_promptly_while_backing_off_and_when_nobody_listens() {
        let clock = VirtualClock::new();
        let source = Scripted { opens: VecDeque::new(), clock: clock.clone() };
        let mut s = settings(20);
        s.backoff = Backoff::new(Duration::from_secs(30), Duration::from_secs(30));
        let (tx, rx) = crossbeam_channel::bounded(4);
        let h = spawn_driver("t".into(), source, s, Arc::new(clock.clone()), tx).expect("spawn");
        assert!(matches!(recv(&rx), DeviceEvent::Disconnected { .. }));
        // It is now in a 30 s backoff; stop must not wait for it.
        let (done_tx, done_rx) = crossbeam_channel::bounded(1);
        std::thread::spawn(move || {
            let st = h.stop();
            let _ = done_tx.send(st);
        });
        let st = done_rx.recv_timeout(Duration::from_secs(2)).expect("stop returns within 2 s");
        assert_eq!(st.open_failures, 1);
        // Dropping the receiver ends a connected driver by itself.
        let steps: VecDeque<Step> = (0..1000u16).map(|i| Step::Bytes(i.to_le_bytes().to_vec())).collect();
        let source = Scripted { opens: VecDeque::from([Some(steps)]), clock: clock.clone() };
        let (tx, rx) = crossbeam_channel::bounded(4);
        let h = spawn_driver("t".into(), source, settings(20), Arc::new(clock), tx).expect("spawn");
        drop(rx);
        for _ in 0..400 {
            if h.is_finished() {
                break;
            }
            std::thread::sleep(Duration::from_millis(5));
        }
        assert!(h.is_finished(), "a driver with no receiver ends");
    }
}
