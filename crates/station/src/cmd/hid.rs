//! `selvedge hid describe | decode`: the report layout of a HID device from its
//! hid-recorder file, and its recorded multitouch reports as logical values (DESIGN §8).

use std::path::{Path, PathBuf};

use anyhow::{bail, Context, Result};
use clap::{Args, Subcommand};
use selvedge_mock::recording::Recording;
use selvedge_perception::hid::{DescriptorSummary, MultitouchLayout, ReportDescriptor, TouchReport};

use crate::output::print_json;

/// Arguments of `selvedge hid`.
#[derive(Args, Debug, Clone)]
pub struct HidArgs {
    #[command(subcommand)]
    command: HidCommand,
}

#[derive(Subcommand, Debug, Clone)]
enum HidCommand {
    /// Report layout: report ids and sizes, contact slots, every field.
    Describe(DescribeArgs),
    /// Every E: line decoded: contact count, scan time and each slot's values as sent.
    Decode(DecodeArgs),
}

#[derive(Args, Debug, Clone)]
struct DescribeArgs {
    /// hid-recorder file with an R: line.
    file: PathBuf,
    /// Print JSON.
    #[arg(long)]
    json: bool,
}

#[derive(Args, Debug, Clone)]
struct DecodeArgs {
    /// hid-recorder file with E: lines.
    file: PathBuf,
    /// Take the report descriptor from this file (for events-only recordings).
    #[arg(long)]
    descriptor: Option<PathBuf>,
    /// Print one JSON document per E: line.
    #[arg(long)]
    json: bool,
}

/// Runs the command.
pub fn run(a: HidArgs) -> Result<()> {
    match a.command {
        HidCommand::Describe(d) => describe(d),
        HidCommand::Decode(d) => decode(d),
    }
}

fn descriptor_of(path: &Path) -> Result<ReportDescriptor> {
    let r = Recording::read(path)?;
    let Some(bytes) = r.descriptor else {
        bail!("{}: no R: (report descriptor) line; pass --descriptor FILE with one", path.display());
    };
    ReportDescriptor::parse(&bytes).with_context(|| format!("{}: report descriptor", path.display()))
}

/// What `hid describe --json` prints: the file and its descriptor's summary.
#[derive(serde::Serialize)]
struct Described {
    file: String,
    #[serde(flatten)]
    summary: DescriptorSummary,
}

fn describe(a: DescribeArgs) -> Result<()> {
    let d = descriptor_of(&a.file)?;
    let summary = DescriptorSummary::of(&d);
    if a.json {
        print_json(&Described { file: a.file.display().to_string(), summary })?;
    } else {
        for t in &summary.multitouch {
            println!("{}", serde_json::to_string(t)?);
        }
    }
    Ok(())
}

/// One decoded E: line as `hid decode --json` prints it.
#[derive(serde::Serialize)]
#[serde(untagged)]
enum Decoded<'a> {
    Report {
        time_s: f64,
        #[serde(flatten)]
        report: &'a TouchReport,
    },
    Error {
        time_s: f64,
        line: usize,
        error: String,
    },
}

fn decode(a: DecodeArgs) -> Result<()> {
    let rec = Recording::read(&a.file)?;
    let d = match &a.descriptor {
        Some(p) => descriptor_of(p)?,
        None => descriptor_of(&a.file)?,
    };
    let m = MultitouchLayout::from_descriptor(&d);
    let (mut ok, mut errors) = (0usize, 0usize);
    for e in &rec.events {
        let decoded = m.decode(&e.bytes);
        let doc = match &decoded {
            Ok(report) => {
                ok += 1;
                Decoded::Report { time_s: e.time_s(), report }
            }
            Err(err) => {
                errors += 1;
                Decoded::Error { time_s: e.time_s(), line: e.line, error: err.to_string() }
            }
        };
        if a.json {
            print_json(&doc)?;
        } else {
            println!("{}", serde_json::to_string(&doc)?);
        }
    }
    eprintln!("{ok} reports decoded, {errors} not multitouch input reports of this descriptor");
    Ok(())
}
