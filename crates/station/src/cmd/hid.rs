//! `selvedge hid describe | decode`: the report layout of a HID device from its
//! hid-recorder file, and its recorded multitouch reports as logical values (DESIGN §8).

use std::path::{Path, PathBuf};

use anyhow::{bail, Context, Result};
use clap::{Args, Subcommand};
use selvedge_mock::recording::Recording;
use selvedge_perception::hid::{MultitouchLayout, ReportDescriptor, ReportKind};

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

fn usage_name(u: u32) -> String {
    use selvedge_perception::hid::multitouch::usage as k;
    let name = match u {
        k::TIP_SWITCH => "tip_switch",
        k::IN_RANGE => "in_range",
        k::CONFIDENCE => "confidence",
        k::CONTACT_ID => "contact_id",
        k::CONTACT_COUNT => "contact_count",
        k::SCAN_TIME => "scan_time",
        k::TIP_PRESSURE => "tip_pressure",
        k::WIDTH => "width",
        k::HEIGHT => "height",
        k::X => "x",
        k::Y => "y",
        _ => return format!("0x{:04x}:0x{:04x}", u >> 16, u & 0xffff),
    };
    name.to_string()
}

fn describe(a: DescribeArgs) -> Result<()> {
    let d = descriptor_of(&a.file)?;
    let m = MultitouchLayout::from_descriptor(&d);
    let kind = |k: ReportKind| match k {
        ReportKind::Input => "input",
        ReportKind::Output => "output",
        ReportKind::Feature => "feature",
    };
    let reports: Vec<serde_json::Value> = d
        .report_bits
        .keys()
        .map(|&(k, id)| {
            serde_json::json!({
                "kind": kind(k),
                "id": id,
                "bytes": d.report_len(k, id),
                "fields": d.fields.iter().filter(|f| f.kind == k && f.report_id == id).map(|f| serde_json::json!({
                    "bit_offset": f.bit_offset,
                    "size": f.size,
                    "count": f.count,
                    "constant": f.is_constant(),
                    "variable": f.is_variable(),
                    "usages": f.usages.iter().take(16).map(|&u| usage_name(u)).collect::<Vec<_>>(),
                    "logical": [f.logical_min, f.logical_max],
                    "physical": [f.physical_min, f.physical_max],
                    "unit": f.unit,
                    "unit_exponent": f.unit_exponent,
                })).collect::<Vec<_>>(),
            })
        })
        .collect();
    let touch: Vec<serde_json::Value> = m
        .reports
        .iter()
        .map(|r| {
            let present = |s: &selvedge_perception::hid::multitouch::SlotLayout| {
                let mut v = Vec::new();
                for (name, f) in [
                    ("tip", s.tip),
                    ("in_range", s.in_range),
                    ("confidence", s.confidence),
                    ("id", s.id),
                    ("x", s.x),
                    ("y", s.y),
                    ("pressure", s.pressure),
                    ("width", s.width),
                    ("height", s.height),
                ] {
                    if f.is_some() {
                        v.push(name);
                    }
                }
                v
            };
            serde_json::json!({
                "report_id": r.report_id,
                "bytes": r.len,
                "application": if r.application == selvedge_perception::hid::multitouch::usage::TOUCH_PAD { "touch_pad" } else { "touch_screen" },
                "contact_slots": r.slots.len(),
                "contact_count": r.contact_count.is_some(),
                "scan_time": r.scan_time.is_some(),
                "slot_fields": r.slots.first().map(present).unwrap_or_default(),
            })
        })
        .collect();
    let doc = serde_json::json!({
        "file": a.file.display().to_string(),
        "report_ids": d.uses_report_ids,
        "reports": reports,
        "multitouch": touch,
        "warnings": d.warnings,
    });
    if a.json {
        print_json(&doc)?;
    } else {
        for t in &touch {
            println!("{t}");
        }
    }
    Ok(())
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
        let doc = match m.decode(&e.bytes) {
            Ok(t) => {
                ok += 1;
                serde_json::json!({
                    "time_s": e.time_s(),
                    "report_id": t.report_id,
                    "contact_count": t.contact_count,
                    "scan_time": t.scan_time,
                    "contacts": t.contacts.iter().map(|c| serde_json::json!({
                        "id": c.id, "tip": c.tip, "x": c.x, "y": c.y,
                        "pressure": c.pressure, "width": c.width, "height": c.height,
                    })).collect::<Vec<_>>(),
                })
            }
            Err(err) => {
                errors += 1;
                serde_json::json!({ "time_s": e.time_s(), "line": e.line, "error": err.to_string() })
            }
        };
        if a.json {
            print_json(&doc)?;
        } else {
            println!("{doc}");
        }
    }
    eprintln!("{ok} reports decoded, {errors} not multitouch input reports of this descriptor");
    Ok(())
}
