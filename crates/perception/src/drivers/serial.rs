//! The serial driver: a thread that opens a tty through serialport (8N1, no flow
//! control, raw), announces it with [`DeviceKind::Serial`] and sends whatever each read
//! returns as one [`DeviceEvent::Data`] — chunk boundaries are the OS's, the decoders
//! reassemble packets across them. A read error or hang-up (USB adapter unplugged, pty
//! master closed) is a [`DeviceEvent::Disconnected`]; the driver reopens the same path with
//! backoff, so a port that appears later (or a symlink that is re-pointed) is picked up.
//! [`list_serial_ports`] lists the ports the OS knows.

use std::io::{ErrorKind, Read};
use std::sync::Arc;
use std::time::Duration;

use crossbeam_channel::Sender;
use selvedge_types::Clock;
use serialport::{SerialPort, SerialPortType};

use super::{spawn_driver, Backoff, Connection, DriverHandle, LoopSettings, ReadOutcome, Source};
use crate::device::{DeviceDescription, DeviceEvent, DeviceId, DeviceKind, SerialProtocol};

/// Read buffer: more than a 115 200-baud port delivers in one 50 ms read timeout.
const READ_BUF: usize = 4096;

/// Configuration of a serial driver.
#[derive(Debug, Clone)]
pub struct SerialConfig {
    /// The id its events carry.
    pub device: DeviceId,
    /// The tty, e.g. `/dev/ttyUSB0` (a symlink such as `/dev/serial/by-id/...` is fine).
    pub path: String,
    /// What the device speaks (announced to the decoders; the driver does not decode).
    pub protocol: SerialProtocol,
    /// Baud rate.
    pub baud: u32,
    /// How long one read waits before the thread checks for stop.
    pub read_timeout: Duration,
    /// How long a read waits for room in the channel before it is dropped.
    pub send_timeout: Duration,
    /// Reconnect delays.
    pub backoff: Backoff,
    /// Open the port exclusively (TIOCEXCL + flock), so no other program steals bytes.
    pub exclusive: bool,
}

impl SerialConfig {
    /// Default timeouts (50 ms reads, 20 ms sends), backoff (100 ms doubling to 5 s) and
    /// exclusive access.
    pub fn new(device: DeviceId, path: impl Into<String>, protocol: SerialProtocol, baud: u32) -> Self {
        SerialConfig {
            device,
            path: path.into(),
            protocol,
            baud,
            read_timeout: super::DEFAULT_READ_TIMEOUT,
            send_timeout: super::DEFAULT_SEND_TIMEOUT,
            backoff: Backoff::default(),
            exclusive: true,
        }
    }
}

/// Starts a serial driver thread sending into `events`, stamping reads with `clock`.
/// Fails only when the thread cannot be spawned; device trouble becomes events.
pub fn spawn_serial(
    config: SerialConfig,
    clock: Arc<dyn Clock>,
    events: Sender<DeviceEvent>,
) -> std::io::Result<DriverHandle> {
    let name = format!("selvedge-serial-{}", config.device.0);
    let settings = LoopSettings {
        device: config.device,
        backoff: config.backoff.clone(),
        send_timeout: config.send_timeout,
        buf_len: READ_BUF,
    };
    spawn_driver(name, SerialSource { config }, settings, clock, events)
}

struct SerialSource {
    config: SerialConfig,
}

struct SerialConn {
    port: Box<dyn SerialPort>,
    path: String,
}

impl Connection for SerialConn {
    fn read(&mut self, buf: &mut [u8]) -> ReadOutcome {
        match self.port.read(buf) {
            // The port waits for data first, so no bytes after a wake-up means hang-up.
            Ok(0) => ReadOutcome::Gone(format!("{}: end of stream (hung up)", self.path)),
            Ok(n) => ReadOutcome::Data(n),
            Err(e) if matches!(e.kind(), ErrorKind::TimedOut | ErrorKind::WouldBlock | ErrorKind::Interrupted) => {
                ReadOutcome::Idle
            }
            Err(e) => ReadOutcome::Gone(format!("{}: read failed: {e}", self.path)),
        }
    }
}

impl Source for SerialSource {
    type Conn = SerialConn;

    fn open(&mut self) -> Result<(SerialConn, DeviceDescription), String> {
        let c = &self.config;
        let builder = serialport::new(c.path.as_str(), c.baud).timeout(c.read_timeout.max(Duration::from_millis(1)));
        #[cfg(unix)]
        let builder = builder.exclusive(c.exclusive);
        let port = builder.open().map_err(|e| format!("{}: cannot open at {} baud: {e}", c.path, c.baud))?;
        let description = DeviceDescription {
            name: c.path.clone(),
            path: c.path.clone(),
            kind: DeviceKind::Serial { protocol: c.protocol, baud: c.baud },
        };
        Ok((SerialConn { port, path: c.path.clone() }, description))
    }
}

/// One serial port as [`list_serial_ports`] reports it.
#[derive(Debug, Clone, PartialEq, Eq, serde::Serialize)]
pub struct SerialPortEntry {
    /// Device path, e.g. `/dev/ttyUSB0` (what `selvedge record --serial` takes).
    pub path: String,
    /// `usb`, `pci`, `bluetooth` or `unknown`.
    pub port_type: String,
    /// USB vendor id (USB ports only).
    pub vendor_id: Option<u16>,
    /// USB product id.
    pub product_id: Option<u16>,
    /// USB manufacturer string.
    pub manufacturer: Option<String>,
    /// USB product string.
    pub product: Option<String>,
    /// USB serial number.
    pub serial_number: Option<String>,
}

/// The serial ports the OS lists. The error says why enumeration failed.
pub fn list_serial_ports() -> Result<Vec<SerialPortEntry>, String> {
    // serialport's sysfs scan (Linux without libudev) panics when /sys/class/tty is
    // missing; check first, and catch anything else it might do.
    #[cfg(target_os = "linux")]
    if let Err(e) = std::fs::read_dir("/sys/class/tty") {
        return Err(format!("serial enumeration failed: /sys/class/tty: {e}"));
    }
    let ports = std::panic::catch_unwind(serialport::available_ports)
        .map_err(|_| "serial enumeration failed (the enumerator panicked)".to_string())?
        .map_err(|e| format!("serial enumeration failed: {e}"))?;
    Ok(ports
        .into_iter()
        .map(|p| {
            let mut e = SerialPortEntry {
                path: p.port_name,
                port_type: String::new(),
                vendor_id: None,
                product_id: None,
                manufacturer: None,
                product: None,
                serial_number: None,
            };
            e.port_type = match p.port_type {
                SerialPortType::UsbPort(u) => {
                    e.vendor_id = Some(u.vid);
                    e.product_id = Some(u.pid);
                    e.manufacturer = u.manufacturer;
                    e.product = u.product;
                    e.serial_number = u.serial_number;
                    "usb"
                }
                SerialPortType::PciPort => "pci",
                SerialPortType::BluetoothPort => "bluetooth",
                SerialPortType::Unknown => "unknown",
            }
            .to_string();
            e
        })
        .collect())
}

#[cfg(test)]
mod tests {
    use super::*;
    use selvedge_types::VirtualClock;

    #[test]
    fn a_missing_port_is_announced_once_and_retried() {
        let (tx, rx) = crossbeam_channel::bounded(8);
        let mut cfg = SerialConfig::new(DeviceId(1), "/dev/ttySELVEDGE-missing", SerialProtocol::Witmotion, 9600);
        cfg.backoff = Backoff::new(Duration::from_millis(5), Duration::from_millis(10));
        let h = spawn_serial(cfg, Arc::new(VirtualClock::new()), tx).expect("spawn");
        match rx.recv_timeout(Duration::from_secs(5)) {
            Ok(DeviceEvent::Disconnected { device, reason, .. }) => {
                assert_eq!(device, DeviceId(1));
                assert!(reason.contains("/dev/ttySELVEDGE-missing") && reason.contains("9600"), "{reason}");
            }
            other => panic!("expected Disconnected, got {other:?}"),
        }
        for _ in 0..400 {
            if h.stats().open_failures >= 3 {
                break;
            }
            std::thread::sleep(Duration::from_millis(5));
        }
        let st = h.stop();
        assert!(st.open_failures >= 3, "{st:?}");
        assert!(rx.try_recv().is_err(), "announced once");
    }

    #[test]
    fn a_file_that_is_not_a_tty_fails_to_open() {
        let mut src =
            SerialSource { config: SerialConfig::new(DeviceId(0), "/dev/null", SerialProtocol::Selvedge, 115_200) };
        match src.open() {
            Err(e) => assert!(e.starts_with("/dev/null: cannot open"), "{e}"),
            Ok(_) => panic!("/dev/null opened as a serial port"),
        }
    }

    #[test]
    fn listing_never_panics() {
        match list_serial_ports() {
            Ok(ports) => assert!(ports.iter().all(|p| !p.path.is_empty() && !p.port_type.is_empty())),
            Err(e) => assert!(e.contains("serial enumeration failed"), "{e}"),
        }
    }
}
