//! Generates the synthetic tapestry dataset and prints the summary as JSON.
//!
//! `cargo run --release -p selvedge-synth --example tapestry -- OUT_DIR [RES] [TRAIN] [TEST] [SEED] [FIELD.csv]`
//!
//! With FIELD.csv (a displacement field over the 1.0 m × 1.4 m sheet) it also writes the
//! `deformed_test` split.

use std::path::PathBuf;
use std::process::ExitCode;

use selvedge_synth::{generate_tapestry, DisplacementField, TapestryOptions};

fn main() -> ExitCode {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let Some(out) = args.first().map(PathBuf::from) else {
        eprintln!("usage: tapestry OUT_DIR [RES] [TRAIN] [TEST] [SEED] [FIELD.csv]");
        return ExitCode::from(2);
    };
    let mut opts = TapestryOptions::default();
    let number = |k: usize, name: &str| -> Result<Option<u64>, String> {
        args.get(k).map(|a| a.parse::<u64>().map_err(|_| format!("{name} must be an integer, found `{a}`"))).transpose()
    };
    let parsed = (|| -> Result<(), String> {
        if let Some(v) = number(1, "RES")? {
            opts.resolution = u32::try_from(v).map_err(|_| "RES too large".to_string())?;
        }
        if let Some(v) = number(2, "TRAIN")? {
            opts.train_views = v as usize;
        }
        if let Some(v) = number(3, "TEST")? {
            opts.test_views = v as usize;
        }
        if let Some(v) = number(4, "SEED")? {
            opts.seed = v;
        }
        if let Some(path) = args.get(5) {
            opts.displacement = Some(DisplacementField::load(path).map_err(|e| e.to_string())?);
        }
        Ok(())
    })();
    if let Err(e) = parsed {
        eprintln!("{e}");
        return ExitCode::from(2);
    }
    match generate_tapestry(&opts, &out) {
        Ok(summary) => {
            match serde_json::to_string_pretty(&summary) {
                Ok(s) => println!("{s}"),
                Err(e) => eprintln!("cannot print summary: {e}"),
            }
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::FAILURE
        }
    }
}
