//! `cargo xtask bench perception`: the 1 kHz perception pipeline with ten contacts
//! (crates/mock/examples/perception_bench.rs, release build): CPU share, per-tick
//! cost, real-time lateness, and the position and attitude error, printed as Markdown.

use anyhow::Result;
use std::path::Path;

/// Runs the perception benchmark.
pub fn bench_perception(root: &Path) -> Result<()> {
    let args = ["run", "--release", "-p", "selvedge-mock", "--example", "perception_bench"];
    eprintln!("$ cargo {}", args.join(" "));
    let status = std::process::Command::new("cargo").current_dir(root).args(args).status()?;
    anyhow::ensure!(status.success(), "perception benchmark failed ({status})");
    Ok(())
}
