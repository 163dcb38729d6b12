//! The HID driver: a thread that opens a hidraw device through hidapi (a configured path,
//! or the first multitouch digitizer attached), reads its report descriptor, announces it
//! with [`DeviceKind::Hid`] and sends one [`DeviceEvent::Data`] per input report
//! (report ID first when the device uses IDs, as hidraw hands it over). A read error
//! (unplug) is a [`DeviceEvent::Disconnected`]; the driver then re-enumerates and
//! reopens with backoff. [`list_hid_devices`] describes what is attached.
//!
//! A device counts as a multitouch digitizer when its report descriptor has multitouch
//! input reports ([`MultitouchLayout`]); when the descriptor cannot be read, when a
//! top-level collection is a digitizer touch screen or touch pad (usage page 0x0D, usage
//! 0x04 or 0x05). Descriptors are read from sysfs
//! (`/sys/class/hidraw/<node>/device/report_descriptor`, readable without opening the
//! device) and otherwise through the open device.

use std::ffi::CString;
use std::sync::Arc;
use std::time::Duration;

use crossbeam_channel::Sender;
use hidapi::{BusType, HidApi, HidDevice};
use selvedge_types::Clock;

use super::{spawn_driver, Backoff, Connection, DriverHandle, LoopSettings, ReadOutcome, Source};
use crate::device::{DeviceDescription, DeviceEvent, DeviceId, DeviceKind};
use crate::hid::{MultitouchLayout, ReportDescriptor};

/// The largest report descriptor the kernel hands out (`HID_MAX_DESCRIPTOR_SIZE`).
const MAX_DESCRIPTOR: usize = 4096;
/// Read buffer: hidraw returns one report per read, and reports are far smaller.
const READ_BUF: usize = 4096;
/// HID usage page of digitizers.
const DIGITIZER_PAGE: u16 = 0x0d;
/// Digitizer usages of multitouch applications: touch screen, touch pad.
const TOUCH_USAGES: [u16; 2] = [0x04, 0x05];

/// Which HID device a driver opens.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum HidTarget {
    /// This hidraw node, e.g. `/dev/hidraw3`.
    Path(String),
    /// The first multitouch digitizer enumerated (looked for again at every reconnect).
    FirstMultitouch,
}

/// Configuration of a HID driver.
#[derive(Debug, Clone)]
pub struct HidConfig {
    /// The id its events carry.
    pub device: DeviceId,
    /// Which device to open.
    pub target: HidTarget,
    /// How long one read waits before the thread checks for stop (rounded to ms, at least 1).
    pub read_timeout: Duration,
    /// How long a report waits for room in the channel before it is dropped.
    pub send_timeout: Duration,
    /// Reconnect delays.
    pub backoff: Backoff,
}

impl HidConfig {
    /// Default timeouts (50 ms reads, 20 ms sends) and backoff (100 ms doubling to 5 s).
    pub fn new(device: DeviceId, target: HidTarget) -> Self {
        HidConfig {
            device,
            target,
            read_timeout: super::DEFAULT_READ_TIMEOUT,
            send_timeout: super::DEFAULT_SEND_TIMEOUT,
            backoff: Backoff::default(),
        }
    }
}

/// Starts a HID driver thread sending into `events`, stamping reports with `clock`.
/// Fails only when the thread cannot be spawned; device trouble becomes events.
pub fn spawn_hid(
    config: HidConfig,
    clock: Arc<dyn Clock>,
    events: Sender<DeviceEvent>,
) -> std::io::Result<DriverHandle> {
    let timeout_ms = i32::try_from(config.read_timeout.as_millis()).unwrap_or(i32::MAX).max(1);
    let name = format!("selvedge-hid-{}", config.device.0);
    let settings = LoopSettings {
        device: config.device,
        backoff: config.backoff,
        send_timeout: config.send_timeout,
        buf_len: READ_BUF,
    };
    spawn_driver(name, HidSource { target: config.target, api: None, timeout_ms }, settings, clock, events)
}

struct HidSource {
    target: HidTarget,
    api: Option<HidApi>,
    timeout_ms: i32,
}

struct HidConn {
    dev: HidDevice,
    path: String,
    timeout_ms: i32,
}

impl Connection for HidConn {
    fn read(&mut self, buf: &mut [u8]) -> ReadOutcome {
        match self.dev.read_timeout(buf, self.timeout_ms) {
            Ok(0) => ReadOutcome::Idle,
            Ok(n) => ReadOutcome::Data(n),
            Err(e) => ReadOutcome::Gone(format!("{}: read failed: {e}", self.path)),
        }
    }
}

impl Source for HidSource {
    type Conn = HidConn;

    fn open(&mut self) -> Result<(HidConn, DeviceDescription), String> {
        // The context is made once; every reconnect enumerates afresh.
        let api = match self.api.as_mut() {
            Some(api) => {
                if self.target == HidTarget::FirstMultitouch {
                    api.refresh_devices().map_err(|e| format!("HID enumeration failed: {e}"))?;
                }
                api
            }
            None => self.api.insert(HidApi::new().map_err(|e| format!("HID enumeration failed: {e}"))?),
        };
        let path = match &self.target {
            HidTarget::Path(p) => p.clone(),
            HidTarget::FirstMultitouch => first_multitouch(api)?,
        };
        let c_path = CString::new(path.as_str()).map_err(|_| format!("{path:?}: not a device path (contains NUL)"))?;
        let dev = api.open_path(&c_path).map_err(|e| format!("{path}: cannot open: {e}"))?;
        let descriptor = read_descriptor(&path, Some(&dev))?;
        let name =
            dev.get_product_string().ok().flatten().filter(|s| !s.trim().is_empty()).unwrap_or_else(|| path.clone());
        let description = DeviceDescription { name, path: path.clone(), kind: DeviceKind::Hid { descriptor } };
        Ok((HidConn { dev, path, timeout_ms: self.timeout_ms }, description))
    }
}

/// The first multitouch digitizer among the enumerated devices.
fn first_multitouch(api: &HidApi) -> Result<String, String> {
    let devices = group_by_path(api);
    for d in &devices {
        let by_descriptor =
            read_descriptor(&d.path, None).ok().map(|desc| multitouch_slots(&desc).ok().flatten().is_some());
        let by_usage = d.usages.iter().any(|&[page, usage]| page == DIGITIZER_PAGE && TOUCH_USAGES.contains(&usage));
        if by_descriptor.unwrap_or(by_usage) {
            return Ok(d.path.clone());
        }
    }
    Err(format!(
        "no multitouch digitizer among {} HID device(s) (looked for multitouch input reports, or usage page 0x0D touch screen / touch pad)",
        devices.len()
    ))
}

/// The report descriptor of the hidraw node at `path`: from sysfs, else from `dev` when
/// given. The error names the path.
fn read_descriptor(path: &str, dev: Option<&HidDevice>) -> Result<Vec<u8>, String> {
    let node = std::path::Path::new(path).file_name().and_then(|n| n.to_str()).unwrap_or("");
    let mut sys_err = String::from("not a hidraw node name");
    if node.starts_with("hidraw") {
        let sys = format!("/sys/class/hidraw/{node}/device/report_descriptor");
        match std::fs::read(&sys) {
            Ok(bytes) if !bytes.is_empty() => return Ok(bytes),
            Ok(_) => sys_err = format!("{sys} is empty"),
            Err(e) => sys_err = format!("{sys}: {e}"),
        }
    }
    let Some(dev) = dev else {
        return Err(format!("{path}: cannot read the report descriptor ({sys_err})"));
    };
    let mut buf = vec![0u8; MAX_DESCRIPTOR];
    match dev.get_report_descriptor(&mut buf) {
        Ok(n) if n > 0 => {
            buf.truncate(n);
            Ok(buf)
        }
        Ok(_) => Err(format!("{path}: the report descriptor is empty ({sys_err})")),
        Err(e) => Err(format!("{path}: cannot read the report descriptor: {e} ({sys_err})")),
    }
}

/// `Some(contact slots of the widest multitouch report)` when the descriptor has
/// multitouch input reports, `None` when it has none; the error is the parser's.
fn multitouch_slots(descriptor: &[u8]) -> Result<Option<usize>, String> {
    let desc = ReportDescriptor::parse(descriptor).map_err(|e| e.to_string())?;
    let layout = MultitouchLayout::from_descriptor(&desc);
    Ok(layout.reports.iter().map(|r| r.slots.len()).max())
}

/// One hidraw node as [`list_hid_devices`] reports it.
#[derive(Debug, Clone, PartialEq, Eq, serde::Serialize)]
pub struct HidDeviceEntry {
    /// Device node, e.g. `/dev/hidraw3` (what `selvedge record --hid` takes).
    pub path: String,
    /// USB (or other bus) vendor id.
    pub vendor_id: u16,
    /// Product id.
    pub product_id: u16,
    /// `usb`, `bluetooth`, `i2c`, `spi` or `unknown`.
    pub bus: String,
    /// The Linux bus number (`BUS_USB` = 0x03, ...) as hid-recorder's `I:` line has it.
    pub linux_bus: Option<u16>,
    /// Manufacturer string.
    pub manufacturer: Option<String>,
    /// Product string.
    pub product: Option<String>,
    /// Usage page of the first top-level collection.
    pub usage_page: u16,
    /// Usage of the first top-level collection.
    pub usage: u16,
    /// Every top-level collection as (usage page, usage).
    pub usages: Vec<[u16; 2]>,
    /// Report descriptor length, when it could be read.
    pub descriptor_len: Option<usize>,
    /// Whether the descriptor has multitouch input reports (`None`: not readable).
    pub multitouch: Option<bool>,
    /// Contact slots of its widest multitouch report.
    pub contact_slots: Option<usize>,
    /// Why the descriptor could not be read or parsed.
    pub descriptor_error: Option<String>,
}

/// The Linux bus number of hidapi's bus type, for the `I:` line of recordings.
fn linux_bus(b: BusType) -> (&'static str, Option<u16>) {
    match b {
        BusType::Usb => ("usb", Some(0x03)),
        BusType::Bluetooth => ("bluetooth", Some(0x05)),
        BusType::I2c => ("i2c", Some(0x18)),
        BusType::Spi => ("spi", Some(0x1c)),
        BusType::Unknown => ("unknown", None),
    }
}

/// hidapi lists one entry per top-level collection; this folds them per node.
fn group_by_path(api: &HidApi) -> Vec<HidDeviceEntry> {
    let mut out: Vec<HidDeviceEntry> = Vec::new();
    for info in api.device_list() {
        let path = info.path().to_string_lossy().into_owned();
        let pair = [info.usage_page(), info.usage()];
        if let Some(e) = out.iter_mut().find(|e| e.path == path) {
            if !e.usages.contains(&pair) {
                e.usages.push(pair);
            }
            continue;
        }
        let (bus, linux_bus) = linux_bus(info.bus_type());
        out.push(HidDeviceEntry {
            path,
            vendor_id: info.vendor_id(),
            product_id: info.product_id(),
            bus: bus.to_string(),
            linux_bus,
            manufacturer: info.manufacturer_string().map(str::to_string).filter(|s| !s.is_empty()),
            product: info.product_string().map(str::to_string).filter(|s| !s.is_empty()),
            usage_page: pair[0],
            usage: pair[1],
            usages: vec![pair],
            descriptor_len: None,
            multitouch: None,
            contact_slots: None,
            descriptor_error: None,
        });
    }
    out
}

/// Every hidraw device with its ids, strings, usages and (when its descriptor can be
/// read) whether it is a multitouch digitizer. The error says why enumeration failed.
pub fn list_hid_devices() -> Result<Vec<HidDeviceEntry>, String> {
    let api = HidApi::new().map_err(|e| format!("HID enumeration failed: {e}"))?;
    let mut devices = group_by_path(&api);
    for d in &mut devices {
        // sysfs first; opening the node (which may need permissions) only as a fallback.
        let descriptor = read_descriptor(&d.path, None).or_else(|sys_err| {
            let c = CString::new(d.path.as_str()).map_err(|_| sys_err.clone())?;
            let dev = api.open_path(&c).map_err(|e| format!("{sys_err}; cannot open it: {e}"))?;
            read_descriptor(&d.path, Some(&dev))
        });
        match descriptor {
            Ok(bytes) => {
                d.descriptor_len = Some(bytes.len());
                match multitouch_slots(&bytes) {
                    Ok(slots) => {
                        d.multitouch = Some(slots.is_some());
                        d.contact_slots = slots;
                    }
                    Err(e) => d.descriptor_error = Some(format!("{}: report descriptor: {e}", d.path)),
                }
            }
            Err(e) => d.descriptor_error = Some(e),
        }
    }
    Ok(devices)
}

#[cfg(test)]
mod tests {
    use super::*;
    use selvedge_types::VirtualClock;

    #[test]
    fn a_missing_path_is_announced_and_retried_without_panicking() {
        let (tx, rx) = crossbeam_channel::bounded(8);
        let mut cfg = HidConfig::new(DeviceId(3), HidTarget::Path("/dev/hidraw-selvedge-missing".into()));
        cfg.backoff = Backoff::new(Duration::from_millis(5), Duration::from_millis(10));
        let h = spawn_hid(cfg, Arc::new(VirtualClock::new()), tx).expect("spawn");
        match rx.recv_timeout(Duration::from_secs(5)) {
            Ok(DeviceEvent::Disconnected { device, reason, .. }) => {
                assert_eq!(device, DeviceId(3));
                assert!(reason.contains("/dev/hidraw-selvedge-missing"), "{reason}");
            }
            other => panic!("expected Disconnected, got {other:?}"),
        }
        let mut st = h.stats();
        for _ in 0..400 {
            st = h.stats();
            if st.open_failures >= 3 {
                break;
            }
            std::thread::sleep(Duration::from_millis(5));
        }
        assert!(st.open_failures >= 3, "keeps retrying: {st:?}");
        assert_eq!((st.connects, st.connected), (0, false));
        assert!(rx.try_recv().is_err(), "a device that stays missing is announced once");
        let st = h.stop();
        assert!(st.last_error.is_some_and(|e| e.contains("hidraw-selvedge-missing")));
    }

    #[test]
    fn a_non_hidraw_file_fails_to_open_not_panics() {
        // /dev/null opens but is not a hidraw node; NUL inside a path cannot be opened.
        for path in ["/dev/null", "bad\0path"] {
            let mut src = HidSource { target: HidTarget::Path(path.into()), api: None, timeout_ms: 1 };
            match src.open() {
                Err(e) => assert!(e.contains(path.split('\0').next().unwrap_or(path)), "{e}"),
                Ok(_) => panic!("{path} opened as a HID device"),
            }
        }
    }

    #[test]
    fn auto_finds_no_digitizer_here_and_says_so() {
        // This machine has no hidraw devices: the error says what it looked for.
        if list_hid_devices().is_ok_and(|v| v.iter().any(|d| d.multitouch == Some(true))) {
            return; // a real digitizer is attached; nothing to check here
        }
        let mut src = HidSource { target: HidTarget::FirstMultitouch, api: None, timeout_ms: 1 };
        match src.open() {
            Err(e) => assert!(e.contains("no multitouch digitizer") || e.contains("cannot open"), "{e}"),
            Ok((_, d)) => panic!("opened {d:?}"),
        }
    }

    #[test]
    fn descriptors_classify_as_multitouch_or_not() {
        // The Steam Deck's touch screen (a real descriptor): 4 contact slots.
        let p = concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../../../shared/fixtures/hid/recordings/steam-deck_fts3528_2808_1015.hid"
        );
        let text = std::fs::read_to_string(p)
            .unwrap_or_else(|e| panic!("{p}: {e}: the shared fixtures must sit beside the checkout"));
        let r_line = text.lines().find_map(|l| l.strip_prefix("R: ")).expect("an R: line");
        let touch: Vec<u8> =
            r_line.split_whitespace().skip(1).map(|h| u8::from_str_radix(h, 16).expect("hex byte")).collect();
        assert_eq!(multitouch_slots(&touch), Ok(Some(4)));
        // A mouse is not.
        let mouse: &[u8] = &[
            0x05, 0x01, 0x09, 0x02, 0xa1, 0x01, 0x09, 0x01, 0xa1, 0x00, 0x05, 0x09, 0x19, 0x01, 0x29, 0x03, 0x15, 0x00,
            0x25, 0x01, 0x95, 0x03, 0x75, 0x01, 0x81, 0x02, 0x95, 0x01, 0x75, 0x05, 0x81, 0x03, 0x05, 0x01, 0x09, 0x30,
            0x09, 0x31, 0x15, 0x81, 0x25, 0x7f, 0x75, 0x08, 0x95, 0x02, 0x81, 0x06, 0xc0, 0xc0,
        ];
        assert_eq!(multitouch_slots(mouse), Ok(None));
        assert!(multitouch_slots(&[0xa1]).is_err(), "a truncated item is a parse error");
    }

    #[test]
    fn listing_never_panics() {
        // No hidraw devices on CI machines: an empty list or an error string, both fine.
        match list_hid_devices() {
            Ok(list) => {
                for d in list {
                    assert!(d.path.starts_with('/'), "{d:?}");
                    assert_eq!(d.usages[0], [d.usage_page, d.usage]);
                }
            }
            Err(e) => assert!(e.contains("HID"), "{e}"),
        }
    }
}
