//! Shared command-line helpers: background colours, JSON printing, score tables.

use anyhow::{bail, Result};

/// Parses a background colour: `white`, `black`, or `r,g,b` in [0, 1].
pub fn parse_background(s: &str) -> Result<[f32; 3]> {
    match selvedge_runtime::config::parse_background(s) {
        Some(c) => Ok(c),
        None => bail!("--background {s:?}: expected white, black or r,g,b with each value a number in [0, 1]"),
    }
}

/// Prints one JSON document on its own line. A closed pipe (`selvedge ... | head`) is
/// not an error: the reader has what it wanted.
pub fn print_json<T: serde::Serialize>(value: &T) -> Result<()> {
    use std::io::Write;
    let text = serde_json::to_string(value)?;
    let mut out = std::io::stdout().lock();
    match writeln!(out, "{text}").and_then(|()| out.flush()) {
        Err(e) if e.kind() == std::io::ErrorKind::BrokenPipe => Ok(()),
        r => Ok(r?),
    }
}

/// Prints an evaluation as a table: one line per view, then the means.
pub fn print_eval(report: &selvedge_core::metrics::EvalReport) {
    let lpips = |l: Option<f64>| l.map(|l| format!("  LPIPS {l:.4}")).unwrap_or_default();
    for v in &report.views {
        println!("{:<24} PSNR {:6.2} dB  SSIM {:.4}{}", v.name, v.psnr_db, v.ssim, lpips(v.lpips));
    }
    println!(
        "mean over {} views: PSNR {:.2} dB, SSIM {:.4}{}",
        report.views.len(),
        report.psnr_db,
        report.ssim,
        lpips(report.lpips)
    );
}

/// Prints a moved-region report's summary line.
pub fn print_moved(report: &selvedge_core::metrics::MovedReport) {
    match report.psnr_db {
        Some(p) => println!(
            "moved region (ground truth changed by > {}): {:.1} % of the pixels, PSNR {p:.2} dB",
            report.threshold,
            100.0 * report.moved_fraction
        ),
        None => println!("moved region: no pixel's ground truth changed by more than {}", report.threshold),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn backgrounds_parse_and_bad_ones_are_named() {
        assert_eq!(parse_background("white").ok(), Some([1.0; 3]));
        assert_eq!(parse_background("0,0.5,1").ok(), Some([0.0, 0.5, 1.0]));
        assert!(parse_background("2,0,0").is_err());
        let e = parse_background("red").err().map(|e| e.to_string()).unwrap_or_default();
        assert!(e.contains("red"));
    }
}
