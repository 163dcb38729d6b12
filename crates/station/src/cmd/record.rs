//! `selvedge record`: runs a real driver (HID or serial) for a while on the host
//! monotonic clock and writes what it read as a recording (DESIGN §8) — hid-recorder
//! format for HID (`N:`, `I:` when known, `R:` descriptor, one `E:` per report) or a
//! serial capture (`# serial <protocol> <baud>`, one `E:` per read) — with times relative
//! to the first event, so `selvedge replay`, `hid decode` and `imu decode` read it back.

use std::path::PathBuf;
use std::sync::Arc;

use anyhow::{bail, Context, Result};
use clap::{ArgGroup, Args};
use selvedge_mock::capture::Capture;
use selvedge_mock::recording::DeviceInfo;
use selvedge_perception::device::{DeviceEvent, DeviceId};
use selvedge_perception::drivers::{
    list_hid_devices, spawn_hid, spawn_serial, DriverHandle, HidConfig, HidTarget, SerialConfig,
};
use selvedge_types::{Clock, MonotonicClock, Timestamp};

use super::flags::ProtocolFlag;
use crate::output::print_json;

/// Arguments of `selvedge record`.
#[derive(Args, Debug, Clone)]
#[command(group(ArgGroup::new("source").required(true).args(["hid", "serial"])))]
pub struct RecordArgs {
    /// hidraw node to record (e.g. /dev/hidraw3), or `auto` for the first multitouch digitizer.
    #[arg(long, value_name = "PATH")]
    hid: Option<String>,
    /// Serial port to record (e.g. /dev/ttyUSB0).
    #[arg(long, value_name = "PATH")]
    serial: Option<String>,
    /// Serial protocol, written in the capture header.
    #[arg(long, value_enum, default_value_t = ProtocolFlag::Witmotion, conflicts_with = "hid")]
    protocol: ProtocolFlag,
    /// Serial baud rate.
    #[arg(long, default_value_t = 115_200, conflicts_with = "hid")]
    baud: u32,
    /// How long to record, in seconds.
    #[arg(long)]
    seconds: f64,
    /// The recording to write.
    #[arg(long)]
    out: PathBuf,
    /// Print the summary as one JSON document.
    #[arg(long)]
    json: bool,
}

/// What `selvedge record` prints when it is done.
#[derive(Debug, Clone, serde::Serialize)]
struct Summary {
    out: String,
    kind: &'static str,
    path: String,
    name: String,
    events: usize,
    bytes: usize,
    connects: u64,
    disconnects: u64,
    dropped_reads: u64,
    seconds: f64,
}

/// The longest recording one call makes (a day); longer is almost surely a typo.
const MAX_SECONDS: f64 = 86_400.0;

/// Runs the command.
pub fn run(a: RecordArgs) -> Result<()> {
    if !(a.seconds.is_finite() && a.seconds > 0.0 && a.seconds <= MAX_SECONDS) {
        bail!("--seconds {}: must be a positive number of seconds (at most {MAX_SECONDS})", a.seconds);
    }
    let clock: Arc<dyn Clock> = Arc::new(MonotonicClock::new());
    let (tx, rx) = crossbeam_channel::bounded::<DeviceEvent>(4096);
    let device = DeviceId(0);
    let (path, serial) = match (&a.hid, &a.serial) {
        (Some(p), None) => (p.clone(), None),
        (None, Some(p)) => {
            let protocol = a.protocol.protocol();
            if a.baud == 0 {
                bail!("--baud 0: must be a positive baud rate");
            }
            (p.clone(), Some(protocol))
        }
        _ => bail!("give exactly one of --hid PATH and --serial PATH"),
    };
    // A mistyped output folder fails before recording, not after (and an existing file is
    // only replaced once there is something to put in it).
    let parent = a.out.parent().filter(|p| !p.as_os_str().is_empty()).unwrap_or(std::path::Path::new("."));
    if !parent.is_dir() {
        bail!("{}: the folder {} does not exist", a.out.display(), parent.display());
    }
    let driver: DriverHandle = match serial {
        Some(protocol) => {
            spawn_serial(SerialConfig::new(device, path.as_str(), protocol, a.baud), Arc::clone(&clock), tx)
        }
        None => {
            let target = if path == "auto" { HidTarget::FirstMultitouch } else { HidTarget::Path(path.clone()) };
            spawn_hid(HidConfig::new(device, target), Arc::clone(&clock), tx)
        }
    }
    .with_context(|| format!("starting the driver for {path}"))?;

    let label = if a.hid.as_deref() == Some("auto") { "--hid auto".to_string() } else { path.clone() };
    let start = clock.now();
    let end = Timestamp(start.0.saturating_add((a.seconds * 1e9) as u64));
    let mut c = Capture::default();
    c.collect_until(&rx, &*clock, end);
    let recorded_s = clock.now().seconds_since(start);
    let stats = driver.stop();
    // Reads that arrived in time but were still queued.
    c.drain(&rx, end);
    let Some((name, dev_path)) = c.device().map(|(n, p)| (n.to_string(), p.to_string())) else {
        let why = c.last_reason().map(str::to_string).or(stats.last_error).unwrap_or_else(|| "no reason given".into());
        bail!("{label}: no device connected within {} s ({why}); nothing written to {}", a.seconds, a.out.display());
    };
    let bytes = c.bytes();
    let mut rec = c.into_recording();
    if rec.descriptor.is_some() {
        // The I: line, when enumeration knows the node.
        if let Ok(list) = list_hid_devices() {
            if let Some(d) = list.iter().find(|d| d.path == dev_path) {
                if let Some(bus) = d.linux_bus {
                    rec.info = Some(DeviceInfo { bus, vid: d.vendor_id, pid: d.product_id });
                }
            }
        }
    }
    rec.comments.push(format!(
        "selvedge record: {dev_path}, {} s, {} disconnect(s), {} dropped read(s)",
        a.seconds, stats.disconnects, stats.dropped_reads
    ));
    let file = std::fs::File::create(&a.out).with_context(|| format!("creating {}", a.out.display()))?;
    let mut w = std::io::BufWriter::new(file);
    {
        use std::io::Write;
        rec.write_to(&mut w).and_then(|()| w.flush()).with_context(|| format!("writing {}", a.out.display()))?;
    }
    let summary = Summary {
        out: a.out.display().to_string(),
        kind: if rec.serial.is_some() { "serial" } else { "hid" },
        path: dev_path,
        name,
        events: rec.events.len(),
        bytes,
        connects: stats.connects,
        disconnects: stats.disconnects,
        dropped_reads: stats.dropped_reads,
        seconds: recorded_s,
    };
    if a.json {
        print_json(&summary)?;
    } else {
        println!(
            "{}: {} events, {} bytes from {} in {:.1} s; {} disconnect(s), {} dropped read(s)",
            summary.out,
            summary.events,
            summary.bytes,
            summary.path,
            summary.seconds,
            summary.disconnects,
            summary.dropped_reads
        );
    }
    Ok(())
}
