//! Recording a live device ([`Capture`]): a real driver's events turned into a
//! [`Recording`] — the first connect gives the header (name and report descriptor, or the
//! serial protocol and baud), every read one `E:` line timed from the first read — so
//! `selvedge record` writes what `selvedge replay` and the decoders read back.

use std::time::Duration;

use crossbeam_channel::{Receiver, RecvTimeoutError};
use selvedge_perception::device::{DeviceEvent, DeviceKind};
use selvedge_types::{Clock, Timestamp};

use crate::recording::{RecordedEvent, Recording, SerialHeader};

/// How long [`Capture::collect_until`] waits for one event before it looks at the clock.
const POLL: Duration = Duration::from_millis(100);

/// A recording being made from a driver's events.
#[derive(Debug, Default)]
pub struct Capture {
    rec: Recording,
    /// (name, path) of the first connect.
    described: Option<(String, String)>,
    first: Option<Timestamp>,
    bytes: usize,
    last_reason: Option<String>,
}

impl Capture {
    /// Takes one driver event: a connect (the first one describes the device; a
    /// reconnect keeps it), a read, or a disconnect (its reason is kept for the error
    /// when nothing ever connects).
    pub fn take(&mut self, ev: DeviceEvent) {
        match ev {
            DeviceEvent::Connected { description, .. } => {
                if self.described.is_some() {
                    return;
                }
                match &description.kind {
                    DeviceKind::Hid { descriptor } => {
                        self.rec.name = Some(description.name.clone());
                        self.rec.descriptor = Some(descriptor.clone());
                    }
                    DeviceKind::Serial { protocol, baud } => {
                        self.rec.serial = Some(SerialHeader { protocol: protocol.name().to_string(), baud: *baud });
                    }
                }
                self.described = Some((description.name, description.path));
            }
            DeviceEvent::Data { arrived, bytes, .. } => {
                let t0 = *self.first.get_or_insert(arrived);
                let micros = arrived.0.saturating_sub(t0.0) / 1_000;
                self.bytes += bytes.len();
                self.rec.events.push(RecordedEvent::from_micros(micros, bytes));
            }
            DeviceEvent::Disconnected { reason, .. } => self.last_reason = Some(reason),
        }
    }

    /// Takes the events of `rx` until `clock` reaches `end` or the driver hangs up.
    pub fn collect_until(&mut self, rx: &Receiver<DeviceEvent>, clock: &dyn Clock, end: Timestamp) {
        loop {
            let now = clock.now();
            if now >= end {
                return;
            }
            match rx.recv_timeout(Duration::from_nanos(end.0 - now.0).min(POLL)) {
                Ok(ev) => self.take(ev),
                Err(RecvTimeoutError::Timeout) => {}
                Err(RecvTimeoutError::Disconnected) => return,
            }
        }
    }

    /// Takes the events still queued in `rx` that arrived by `end` (the driver stopped).
    pub fn drain(&mut self, rx: &Receiver<DeviceEvent>, end: Timestamp) {
        while let Ok(ev) = rx.try_recv() {
            if ev.time() <= end {
                self.take(ev);
            }
        }
    }

    /// The (name, path) of the device that connected, if one did.
    pub fn device(&self) -> Option<(&str, &str)> {
        self.described.as_ref().map(|(n, p)| (n.as_str(), p.as_str()))
    }

    /// Bytes read so far.
    pub fn bytes(&self) -> usize {
        self.bytes
    }

    /// Why the device last disconnected, if it did.
    pub fn last_reason(&self) -> Option<&str> {
        self.last_reason.as_deref()
    }

    /// The recording so far.
    pub fn recording(&self) -> &Recording {
        &self.rec
    }

    /// The recording.
    pub fn into_recording(self) -> Recording {
        self.rec
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use selvedge_perception::device::SerialProtocol;
    use selvedge_perception::device::{DeviceDescription, DeviceId};
    use selvedge_types::VirtualClock;

    fn hid(descriptor: Vec<u8>) -> DeviceDescription {
        DeviceDescription { name: "Touch".into(), path: "/dev/hidraw1".into(), kind: DeviceKind::Hid { descriptor } }
    }

    #[test]
    fn hid_events_become_a_hid_recorder_file() {
        let mut c = Capture::default();
        let d = DeviceId(0);
        c.take(DeviceEvent::Connected { device: d, description: hid(vec![0x05, 0x0d]), at: Timestamp(5) });
        c.take(DeviceEvent::Data { device: d, arrived: Timestamp(2_000_000_000), bytes: vec![1, 0xff] });
        c.take(DeviceEvent::Disconnected { device: d, at: Timestamp(2_100_000_000), reason: "gone".into() });
        // A reconnect keeps the first header; times stay relative to the first report.
        c.take(DeviceEvent::Connected { device: d, description: hid(vec![9]), at: Timestamp(3_000_000_000) });
        c.take(DeviceEvent::Data { device: d, arrived: Timestamp(3_500_250_000), bytes: vec![2] });
        assert_eq!(c.recording().to_text(), "N: Touch\nR: 2 05 0d\nE: 000000.000000 2 01 ff\nE: 000001.500250 1 02\n");
        assert_eq!((c.bytes(), c.last_reason()), (3, Some("gone")));
        assert_eq!(c.device(), Some(("Touch", "/dev/hidraw1")));
    }

    #[test]
    fn serial_reads_until_the_end_time_and_queued_ones_by_it() {
        let (tx, rx) = crossbeam_channel::unbounded();
        let d = DeviceId(1);
        let description = DeviceDescription {
            name: "imu".into(),
            path: "/dev/ttyUSB0".into(),
            kind: DeviceKind::Serial { protocol: SerialProtocol::Witmotion, baud: 115_200 },
        };
        tx.send(DeviceEvent::Connected { device: d, description, at: Timestamp(0) }).expect("send");
        for (t, b) in [(1_000_000, 0x55), (3_000_000, 0x51), (9_000_000, 0x52)] {
            tx.send(DeviceEvent::Data { device: d, arrived: Timestamp(t), bytes: vec![b] }).expect("send");
        }
        // The clock is already past the end: nothing is taken by waiting…
        let clock = VirtualClock::new();
        clock.advance_to(Timestamp(5_000_000));
        let mut c = Capture::default();
        c.collect_until(&rx, &clock, Timestamp(5_000_000));
        assert!(c.device().is_none());
        // …and draining keeps what arrived by the end, dropping the late read.
        c.drain(&rx, Timestamp(5_000_000));
        assert_eq!(c.device(), Some(("imu", "/dev/ttyUSB0")));
        assert_eq!(
            c.into_recording().to_text(),
            "# serial witmotion 115200\nE: 000000.000000 1 55\nE: 000000.002000 1 51\n"
        );
    }
}
