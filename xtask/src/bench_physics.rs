//! `cargo xtask bench physics`: the sheet solver, modal dynamics and deformation network
//! figures (crates/core/examples/physics_bench.rs, release build), printed as Markdown.

use anyhow::Result;
use std::path::Path;

/// Runs the physics benchmark; `--network-steps N` sets the network's training length.
pub fn bench_physics(root: &Path, args: &[String]) -> Result<()> {
    let steps = args.iter().position(|a| a == "--network-steps").and_then(|i| args.get(i + 1)).cloned();
    let mut cmd = std::process::Command::new("cargo");
    cmd.current_dir(root).args(["run", "--release", "-p", "selvedge-core", "--example", "physics_bench"]);
    if let Some(s) = steps {
        cmd.env("NETWORK_STEPS", s);
    }
    eprintln!("$ cargo run --release -p selvedge-core --example physics_bench");
    let status = cmd.status()?;
    anyhow::ensure!(status.success(), "physics benchmark failed ({status})");
    Ok(())
}
