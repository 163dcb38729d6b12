//! A virtual serial port: a pseudo-terminal pair whose slave end is a real tty path, so
//! the real serial driver (and `selvedge record --serial`) opens it by name through
//! serialport, exactly as it would open `/dev/ttyUSB0`, while a test or a bench rig feeds
//! bytes — a serial capture with its recorded timing, or a raw log all at once — into the
//! master end. Closing it is an unplug: the driver reading the slave sees a hang-up.
//!
//! Both ends are in raw mode (no echo, no line editing, no CR/LF translation, no
//! XON/XOFF), so every byte arrives as written. The port keeps its own slave descriptor
//! open, so bytes written before a driver opens the path wait in the tty's input queue
//! instead of being lost.

use std::io::{ErrorKind, Write};
use std::time::Duration;

use selvedge_types::Clock;
use serialport::{SerialPort, TTYPort};

use crate::recording::{RecordedEvent, Recording, SerialHeader};

/// How long one write waits for room before it counts towards a stall.
const WRITE_POLL: Duration = Duration::from_millis(20);

/// Why a virtual port could not be made or written.
#[derive(Debug, thiserror::Error)]
pub enum PtyError {
    /// The OS would not make a pty pair.
    #[error("cannot create a pty pair: {0}")]
    Create(String),
    /// Writing into the master failed.
    #[error("{path}: writing the pty master failed after {written} of {total} bytes: {source}")]
    Write {
        /// The slave path (the port's name).
        path: String,
        /// Bytes written before the failure.
        written: usize,
        /// Bytes asked for.
        total: usize,
        /// The OS error.
        #[source]
        source: std::io::Error,
    },
    /// Nobody read the slave for the stall timeout, so the pty buffer stayed full.
    #[error("{path}: nothing read the port for {stalled_ms} ms ({written} of {total} bytes written)")]
    Stalled {
        /// The slave path.
        path: String,
        /// Bytes written so far.
        written: usize,
        /// Bytes asked for.
        total: usize,
        /// How long there was no room.
        stalled_ms: u128,
    },
    /// [`VirtualSerialPort::replay`] was given a recording without a `# serial` header.
    #[error("{0}: not a serial capture (no `# serial <protocol> <baud>` header)")]
    NotSerial(String),
    /// A replay speed that is not a positive finite number.
    #[error("replay speed {0}: must be a positive finite factor")]
    Speed(f64),
}

/// How [`VirtualSerialPort::replay`] paces a capture.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Pace {
    /// Every event's bytes back to back, as fast as the reader takes them.
    AllAtOnce,
    /// Each event when its recorded time (relative to the first event) divided by `speed`
    /// has passed: 1.0 is real time, 10.0 ten times faster.
    Recorded {
        /// Time-scale factor.
        speed: f64,
    },
}

/// What a replay wrote.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct ReplayStats {
    /// Events written.
    pub events: usize,
    /// Bytes written.
    pub bytes: usize,
}

/// A pty pair: the slave's path for the driver, the master for writing.
#[derive(Debug)]
pub struct VirtualSerialPort {
    master: TTYPort,
    // Held open so the tty (and bytes written before a driver opens it) stays.
    _slave: TTYPort,
    slave_path: String,
    stall_timeout: Duration,
}

impl VirtualSerialPort {
    /// A new pty pair, both ends raw. Writes give up when nothing reads the slave for 5 s
    /// ([`VirtualSerialPort::set_stall_timeout`]).
    pub fn new() -> Result<Self, PtyError> {
        let (mut master, slave) = TTYPort::pair().map_err(|e| PtyError::Create(e.to_string()))?;
        let slave_path = slave.name().ok_or_else(|| PtyError::Create("the pty slave has no path".into()))?;
        master.set_timeout(WRITE_POLL).map_err(|e| PtyError::Create(format!("{slave_path}: {e}")))?;
        // Non-blocking master: a tty write otherwise blocks until every byte fits, so a
        // reader that stopped reading would hang the writer instead of failing it.
        set_nonblocking(&master).map_err(|e| PtyError::Create(format!("{slave_path}: master O_NONBLOCK: {e}")))?;
        Ok(VirtualSerialPort { master, _slave: slave, slave_path, stall_timeout: Duration::from_secs(5) })
    }

    /// The slave's tty path (e.g. `/dev/pts/3`): what a serial driver opens.
    pub fn slave_path(&self) -> &str {
        &self.slave_path
    }

    /// How long a write may find no room before it fails with [`PtyError::Stalled`].
    pub fn set_stall_timeout(&mut self, timeout: Duration) {
        self.stall_timeout = timeout;
    }

    /// Writes all of `bytes` into the master, waiting for the reader to make room.
    pub fn write_bytes(&mut self, bytes: &[u8]) -> Result<(), PtyError> {
        let mut written = 0;
        let mut stalled = Duration::ZERO;
        while written < bytes.len() {
            match self.master.write(&bytes[written..]) {
                Ok(n) if n > 0 => {
                    written += n;
                    stalled = Duration::ZERO;
                }
                // No room: the poll inside `write` waited WRITE_POLL for some.
                Ok(_) => stalled += WRITE_POLL,
                Err(e) if matches!(e.kind(), ErrorKind::TimedOut | ErrorKind::Interrupted) => stalled += WRITE_POLL,
                // Room went between the poll and the write.
                Err(e) if e.kind() == ErrorKind::WouldBlock => {
                    std::thread::sleep(Duration::from_millis(1));
                    stalled += Duration::from_millis(1);
                }
                Err(source) => {
                    return Err(PtyError::Write { path: self.slave_path.clone(), written, total: bytes.len(), source })
                }
            }
            if stalled >= self.stall_timeout {
                return Err(PtyError::Stalled {
                    path: self.slave_path.clone(),
                    written,
                    total: bytes.len(),
                    stalled_ms: stalled.as_millis(),
                });
            }
        }
        Ok(())
    }

    /// Writes a serial capture's events into the master, paced by `pace`; `clock` (a
    /// `MonotonicClock` for real pacing) measures the schedule, so a late write does not
    /// delay the ones after it. `origin` names the capture in errors.
    pub fn replay(
        &mut self,
        capture: &Recording,
        pace: Pace,
        clock: &dyn Clock,
        origin: &str,
    ) -> Result<ReplayStats, PtyError> {
        if capture.serial.is_none() {
            return Err(PtyError::NotSerial(origin.to_string()));
        }
        let speed = match pace {
            Pace::AllAtOnce => None,
            Pace::Recorded { speed } if speed.is_finite() && speed > 0.0 => Some(speed),
            Pace::Recorded { speed } => return Err(PtyError::Speed(speed)),
        };
        let start = clock.now();
        let first_us = capture.events.first().map_or(0, RecordedEvent::micros);
        let mut stats = ReplayStats::default();
        for e in &capture.events {
            if let Some(speed) = speed {
                let offset_ns = (e.micros().saturating_sub(first_us) as f64 * 1e3 / speed).min(u64::MAX as f64) as u64;
                let due = start.0.saturating_add(offset_ns);
                let now = clock.now().0;
                if due > now {
                    std::thread::sleep(Duration::from_nanos(due - now));
                }
            }
            self.write_bytes(&e.bytes)?;
            stats.events += 1;
            stats.bytes += e.bytes.len();
        }
        Ok(stats)
    }

    /// Closes both ends: a driver reading the slave sees the port hang up.
    pub fn close(self) {}
}

impl Write for VirtualSerialPort {
    /// One write into the master (may be short; `write_all` retries).
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        self.master.write(buf)
    }

    /// Nothing is buffered on this side.
    fn flush(&mut self) -> std::io::Result<()> {
        Ok(())
    }
}

fn set_nonblocking(port: &TTYPort) -> nix::Result<()> {
    use nix::fcntl::{fcntl, FcntlArg, OFlag};
    use std::os::fd::AsRawFd;
    let fd = port.as_raw_fd();
    let flags = OFlag::from_bits_truncate(fcntl(fd, FcntlArg::F_GETFL)?);
    fcntl(fd, FcntlArg::F_SETFL(flags | OFlag::O_NONBLOCK)).map(drop)
}

/// A raw byte log as a serial capture: `chunk`-byte events timed as a `baud` port
/// (8N1: 10 bits a byte) would deliver them, for replaying raw logs at their line rate.
pub fn capture_from_raw(bytes: &[u8], protocol: &str, baud: u32, chunk: usize) -> Recording {
    let baud = baud.max(1);
    let mut rec =
        Recording { serial: Some(SerialHeader { protocol: protocol.to_string(), baud }), ..Recording::default() };
    let mut offset = 0u64;
    for c in bytes.chunks(chunk.max(1)) {
        let micros = offset.saturating_mul(10_000_000) / u64::from(baud);
        rec.events.push(RecordedEvent::from_micros(micros, c.to_vec()));
        offset += c.len() as u64;
    }
    rec
}

#[cfg(test)]
mod tests {
    use super::*;
    use selvedge_types::MonotonicClock;

    fn open_slave(p: &VirtualSerialPort) -> Box<dyn SerialPort> {
        serialport::new(p.slave_path(), 115_200)
            .timeout(Duration::from_millis(200))
            .exclusive(false)
            .open()
            .unwrap_or_else(|e| panic!("{}: {e}", p.slave_path()))
    }

    fn read_n(port: &mut dyn SerialPort, n: usize) -> Vec<u8> {
        let mut out = Vec::new();
        let mut buf = [0u8; 1024];
        while out.len() < n {
            match port.read(&mut buf) {
                Ok(k) => out.extend_from_slice(&buf[..k]),
                Err(e) => panic!("after {} of {n} bytes: {e}", out.len()),
            }
        }
        out
    }

    #[test]
    fn every_byte_value_arrives_as_written() {
        let mut p = VirtualSerialPort::new().expect("pty");
        assert!(p.slave_path().starts_with("/dev/"), "{}", p.slave_path());
        // Written before anyone opened the path: waits in the tty.
        let all: Vec<u8> = (0..=255u8).chain((0..=255u8).rev()).collect();
        p.write_bytes(&all).expect("write");
        let mut port = open_slave(&p);
        assert_eq!(read_n(port.as_mut(), all.len()), all, "raw mode: no echo, CR/LF or XON/XOFF handling");
    }

    #[test]
    fn replay_keeps_the_recorded_schedule_scaled() {
        let mut p = VirtualSerialPort::new().expect("pty");
        let mut port = open_slave(&p);
        // 5 events 100 ms apart, replayed at 4x: about 100 ms in all.
        let mut rec =
            Recording { serial: Some(SerialHeader { protocol: "witmotion".into(), baud: 9600 }), ..Default::default() };
        for i in 0..5u8 {
            rec.events.push(RecordedEvent::from_micros(1_000_000 + u64::from(i) * 100_000, vec![i; 7]));
        }
        let clock = MonotonicClock::new();
        let t0 = clock.now();
        let st = p.replay(&rec, Pace::Recorded { speed: 4.0 }, &clock, "t").expect("replay");
        let took = clock.now().seconds_since(t0);
        assert_eq!(st, ReplayStats { events: 5, bytes: 35 });
        assert!((0.095..0.5).contains(&took), "took {took} s, expected 0.1 s");
        let got = read_n(port.as_mut(), 35);
        assert_eq!(got, rec.events.iter().flat_map(|e| e.bytes.clone()).collect::<Vec<_>>());
        // All at once does not wait.
        let t0 = clock.now();
        p.replay(&rec, Pace::AllAtOnce, &clock, "t").expect("replay");
        assert!(clock.now().seconds_since(t0) < 0.05);
        assert_eq!(read_n(port.as_mut(), 35).len(), 35);
        // Bad input is an error, not a hang.
        assert!(matches!(p.replay(&rec, Pace::Recorded { speed: 0.0 }, &clock, "t"), Err(PtyError::Speed(_))));
        let hid = Recording::default();
        let e = p.replay(&hid, Pace::AllAtOnce, &clock, "touch.hid").expect_err("not serial");
        assert!(e.to_string().starts_with("touch.hid: not a serial capture"), "{e}");
    }

    #[test]
    fn a_reader_that_never_reads_is_a_stall_error() {
        let mut p = VirtualSerialPort::new().expect("pty");
        p.set_stall_timeout(Duration::from_millis(100));
        let e = p.write_bytes(&vec![0x55; 4 << 20]).expect_err("4 MiB cannot fit in a pty buffer");
        assert!(matches!(e, PtyError::Stalled { written, .. } if written > 0), "{e}");
        assert!(e.to_string().contains(p.slave_path()), "{e}");
    }

    #[test]
    fn raw_logs_become_captures_timed_at_the_line_rate() {
        let rec = capture_from_raw(&[1u8; 25], "witmotion", 9600, 10);
        assert_eq!(rec.serial, Some(SerialHeader { protocol: "witmotion".into(), baud: 9600 }));
        let times: Vec<u64> = rec.events.iter().map(RecordedEvent::micros).collect();
        // 10 bytes at 9600 baud (960 bytes/s) take 10.4166 ms.
        assert_eq!(times, vec![0, 10_416, 20_833]);
        assert_eq!(rec.events.iter().map(|e| e.bytes.len()).collect::<Vec<_>>(), vec![10, 10, 5]);
    }
}
