//! `selvedge mock gesture | imu`: synthetic device recordings from a gesture script
//! (selvedge-mock's generator): HID input reports for a chosen real report descriptor, or
//! a serial IMU capture, each optionally with its ground truth as JSON.

use std::path::{Path, PathBuf};

use anyhow::{bail, Context, Result};
use clap::{Args, Subcommand};
use selvedge_mock::generator::{GestureScript, HidGenerator, ImuGenerator};
use selvedge_mock::recording::Recording;

use super::flags::ProtocolFlag;
use crate::output::print_json;

/// Arguments of `selvedge mock`.
#[derive(Args, Debug, Clone)]
pub struct MockArgs {
    #[command(subcommand)]
    command: MockCommand,
}

#[derive(Subcommand, Debug, Clone)]
enum MockCommand {
    /// Touch actions of a script → hid-recorder file of input reports for a real descriptor.
    Gesture(GestureArgs),
    /// Tilt / rest actions of a script → serial IMU capture (WitMotion or Selvedge framing).
    Imu(ImuArgs),
}

#[derive(Args, Debug, Clone)]
struct GestureArgs {
    /// hid-recorder file with the report descriptor (R: line); its N: and I: are copied.
    #[arg(long)]
    descriptor: PathBuf,
    /// Gesture script (TOML; see configs/gestures/).
    #[arg(long)]
    script: PathBuf,
    /// Output hid-recorder file.
    #[arg(long)]
    out: PathBuf,
    /// Seed for jitter (overrides the script's options.seed).
    #[arg(long)]
    seed: Option<u64>,
    /// Multitouch input report to use (default: the one with the most contact slots).
    #[arg(long)]
    report_id: Option<u8>,
    /// Also write the ground truth (contacts, frames, events) as JSON here.
    #[arg(long)]
    truth: Option<PathBuf>,
    /// Print a JSON summary.
    #[arg(long)]
    json: bool,
}

#[derive(Args, Debug, Clone)]
struct ImuArgs {
    /// Gesture script (TOML) with tilt / rest actions.
    #[arg(long)]
    script: PathBuf,
    /// Framing.
    #[arg(long, value_enum)]
    protocol: ProtocolFlag,
    /// Output serial capture.
    #[arg(long)]
    out: PathBuf,
    /// Seed for jitter and noise (overrides the script's options.seed).
    #[arg(long)]
    seed: Option<u64>,
    /// Baud rate written in the capture's header.
    #[arg(long, default_value_t = 115_200)]
    baud: u32,
    /// Also write the ground truth (attitude, rates, what was sent) as JSON here.
    #[arg(long)]
    truth: Option<PathBuf>,
    /// Print a JSON summary.
    #[arg(long)]
    json: bool,
}

/// Runs the command.
pub fn run(a: MockArgs) -> Result<()> {
    match a.command {
        MockCommand::Gesture(g) => gesture(g),
        MockCommand::Imu(i) => imu(i),
    }
}

fn read_script(path: &Path, seed: Option<u64>) -> Result<GestureScript> {
    let mut s = GestureScript::read(path)?;
    if let Some(seed) = seed {
        s.options.seed = seed;
    }
    Ok(s)
}

fn write_truth<T: serde::Serialize>(path: &Path, truth: &T) -> Result<()> {
    let file = std::fs::File::create(path).with_context(|| format!("creating {}", path.display()))?;
    let mut w = std::io::BufWriter::new(file);
    serde_json::to_writer(&mut w, truth).with_context(|| format!("writing {}", path.display()))?;
    std::io::Write::flush(&mut w).with_context(|| format!("writing {}", path.display()))?;
    Ok(())
}

fn gesture(a: GestureArgs) -> Result<()> {
    let script = read_script(&a.script, a.seed)?;
    let dev = Recording::read(&a.descriptor)?;
    let Some(bytes) = dev.descriptor.as_deref() else {
        bail!("{}: no R: (report descriptor) line", a.descriptor.display());
    };
    let mut g = HidGenerator::new(bytes)
        .with_context(|| format!("{}: report descriptor", a.descriptor.display()))?
        .with_device(dev.name.clone(), dev.info);
    if let Some(id) = a.report_id {
        g = g.with_report_id(id).with_context(|| format!("{}: --report-id", a.descriptor.display()))?;
    }
    let s = g.generate(&script)?;
    s.recording.write(&a.out)?;
    if let Some(t) = &a.truth {
        write_truth(t, &s.truth)?;
    }
    let duration = s.recording.events.last().map_or(0.0, |e| e.time_s());
    let doc = serde_json::json!({
        "out": a.out.display().to_string(),
        "report_id": s.truth.report_id,
        "slots": s.truth.slots,
        "events": s.recording.events.len(),
        "frames": s.truth.frames.len(),
        "hybrid_frames": s.truth.frames.iter().filter(|f| f.reports > 1).count(),
        "contacts": s.truth.contacts.len(),
        "duration_s": duration,
        "seed": script.options.seed,
    });
    if a.json {
        print_json(&doc)?;
    } else {
        eprintln!(
            "{}: {} reports ({} frames, {} contacts) for report {} over {:.3} s",
            a.out.display(),
            s.recording.events.len(),
            s.truth.frames.len(),
            s.truth.contacts.len(),
            s.truth.report_id,
            duration
        );
    }
    Ok(())
}

fn imu(a: ImuArgs) -> Result<()> {
    let protocol = a.protocol.protocol();
    let script = read_script(&a.script, a.seed)?;
    let s = ImuGenerator::new(protocol).with_baud(a.baud).generate(&script)?;
    s.recording.write(&a.out)?;
    if let Some(t) = &a.truth {
        write_truth(t, &s.truth)?;
    }
    let duration = s.truth.samples.last().map_or(0.0, |x| x.time_s);
    let doc = serde_json::json!({
        "out": a.out.display().to_string(),
        "protocol": protocol.name(),
        "samples": s.truth.samples.len(),
        "bytes": s.recording.events.iter().map(|e| e.bytes.len()).sum::<usize>(),
        "duration_s": duration,
        "seed": script.options.seed,
    });
    if a.json {
        print_json(&doc)?;
    } else {
        eprintln!("{}: {} {} samples over {:.3} s", a.out.display(), s.truth.samples.len(), protocol.name(), duration);
    }
    Ok(())
}
