//! `selvedge imu decode`: a serial IMU stream (a raw log, or a serial capture in the
//! recording format) decoded packet by packet, then a summary of what was dropped.

use std::path::PathBuf;

use anyhow::{bail, Context, Result};
use clap::{Args, Subcommand};
use selvedge_mock::recording::Recording;
use selvedge_perception::filters::{ahrs_csv, AhrsFilter};
use selvedge_perception::serial::WitmotionDecoder;

use super::flags::{AlgorithmFlag, ProtocolFlag};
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
    /// Attitude from a CSV of gyro, accelerometer (and magnetometer) samples.
    Ahrs(AhrsArgs),
}

#[derive(Args, Debug, Clone)]
struct AhrsArgs {
    /// Input CSV: a header line, then time_s, gyro x y z (deg/s), accel x y z (g)
    /// [, mag x y z (uT)] by position.
    #[arg(long)]
    csv: PathBuf,
    /// Attitude filter.
    #[arg(long, value_enum)]
    algorithm: AlgorithmFlag,
    /// Fixed sample rate (Hz); else dt from time_s.
    #[arg(long)]
    rate: Option<f64>,
    /// Madgwick: β (default 0.1). Mahony: k_P (default 1.0).
    #[arg(long)]
    gain: Option<f64>,
    /// Mahony: k_I (default 0).
    #[arg(long, default_value_t = 0.0)]
    ki: f64,
    /// Output CSV: time_s,qw,qx,qy,qz (one row per input row).
    #[arg(long)]
    out: PathBuf,
}

#[derive(Args, Debug, Clone)]
struct DecodeArgs {
    /// Protocol (docs/serial-framing.md for selvedge).
    #[arg(long, value_enum)]
    protocol: ProtocolFlag,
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
        ImuCommand::Ahrs(h) => ahrs(h),
    }
}

fn decode(a: DecodeArgs) -> Result<()> {
    let raw = std::fs::read(&a.file).with_context(|| format!("reading {}", a.file.display()))?;
    // A serial capture is text starting with a comment; anything else is raw bytes.
    let bytes = if raw.starts_with(b"# serial") {
        let rec = Recording::from_bytes(&raw, &a.file.display().to_string())?;
        rec.events.iter().flat_map(|e| e.bytes.iter().copied()).collect()
    } else {
        raw
    };
    if a.protocol == ProtocolFlag::Selvedge {
        let mut d = selvedge_perception::serial::SelvedgeDecoder::new();
        for chunk in bytes.chunks(4096) {
            for p in d.push(chunk) {
                if a.json {
                    print_json(&p)?;
                } else {
                    println!("{}", serde_json::to_string(&p)?);
                }
            }
        }
        d.finish();
        let st = d.stats();
        if a.json {
            print_json(&st)?;
        } else {
            eprintln!(
                "{} packets, {} checksum errors, {} frame errors, {} bytes skipped, {} lost",
                st.packets, st.checksum_errors, st.frame_errors, st.bytes_skipped, st.lost
            );
        }
        return Ok(());
    }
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

fn ahrs(a: AhrsArgs) -> Result<()> {
    use selvedge_perception::filters::ahrs::{Madgwick, Mahony};
    use std::io::Write;
    let mut filter = match a.algorithm {
        AlgorithmFlag::Madgwick => AhrsFilter::Madgwick(Madgwick::new(a.gain.unwrap_or(0.1))),
        AlgorithmFlag::Mahony => AhrsFilter::Mahony(Mahony::new(a.gain.unwrap_or(1.0), a.ki)),
    };
    if let Some(r) = a.rate {
        if !(r.is_finite() && r > 0.0) {
            bail!("--rate {r}: must be positive");
        }
    }
    let text = std::fs::read_to_string(&a.csv).with_context(|| format!("reading {}", a.csv.display()))?;
    let orientations = ahrs_csv(&text, &a.csv.display().to_string(), &mut filter, a.rate)?;
    let file = std::fs::File::create(&a.out).with_context(|| format!("creating {}", a.out.display()))?;
    let mut w = std::io::BufWriter::new(file);
    writeln!(w, "time_s,qw,qx,qy,qz")?;
    for (t, q) in &orientations {
        writeln!(w, "{t},{},{},{},{}", q[0], q[1], q[2], q[3])?;
    }
    w.flush()?;
    eprintln!("{} rows to {}", orientations.len(), a.out.display());
    Ok(())
}
