//! `selvedge imu decode`: a serial IMU stream (a raw log, or a serial capture in the
//! recording format) decoded packet by packet, then a summary of what was dropped.

use std::path::PathBuf;

use anyhow::{bail, Context, Result};
use clap::{Args, Subcommand};
use selvedge_mock::recording::Recording;
use selvedge_perception::serial::WitmotionDecoder;

use crate::output::print_json;

/// Arguments of `selvedge imu`.
#[derive(Args, Debug, Clone)]
pub struct ImuArgs {
    #[command(subcommand)]
    command: ImuCommand,
}

#[derive(Subcommand, Debug, Clone)]
enum ImuCommand {
    /// Decode a serial IMU stream.
    Decode(DecodeArgs),
}

#[derive(Args, Debug, Clone)]
struct DecodeArgs {
    /// Protocol: witmotion (the Selvedge framing arrives with the custom-board driver).
    #[arg(long)]
    protocol: String,
    /// A raw byte log, or a serial capture (`# serial <protocol> <baud>` + `E:` lines).
    file: PathBuf,
    /// Print one JSON document per packet, then the summary.
    #[arg(long)]
    json: bool,
}

/// Runs the command.
pub fn run(a: ImuArgs) -> Result<()> {
    match a.command {
        ImuCommand::Decode(d) => decode(d),
    }
}

fn decode(a: DecodeArgs) -> Result<()> {
    if a.protocol != "witmotion" {
        bail!("--protocol {:?}: only witmotion is implemented so far", a.protocol);
    }
    let raw = std::fs::read(&a.file).with_context(|| format!("reading {}", a.file.display()))?;
    // A serial capture is text starting with a comment; anything else is raw bytes.
    let bytes = if raw.starts_with(b"# serial") {
        let rec = Recording::from_bytes(&raw, &a.file.display().to_string())?;
        rec.events.iter().flat_map(|e| e.bytes.iter().copied()).collect()
    } else {
        raw
    };
    let mut d = WitmotionDecoder::new();
    let emit = |p: &selvedge_perception::serial::WitmotionPacket| -> Result<()> {
        if a.json {
            print_json(p)
        } else {
            println!("{}", serde_json::to_string(p)?);
            Ok(())
        }
    };
    for chunk in bytes.chunks(4096) {
        for p in d.push(chunk) {
            emit(&p)?;
        }
    }
    for p in d.finish() {
        emit(&p)?;
    }
    let st = d.stats();
    if a.json {
        print_json(&st)?;
    } else {
        eprintln!("{} packets, {} checksum errors, {} bytes skipped", st.packets, st.checksum_errors, st.bytes_skipped);
    }
    Ok(())
}
