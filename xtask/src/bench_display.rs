//! `cargo xtask bench display [--seconds S]`: frame time of the CPU reference renderer
//! and the wgpu renderer (lavapipe, or a real GPU) at 512² on the trained tapestry
//! (crates/display/examples/render_bench.rs), printed as Markdown. Trains the tapestry
//! first (S seconds, default 120) unless `--model M --data D` are given.

use anyhow::{Context, Result};
use std::path::Path;

use crate::{bench_setup, flag, run};

/// Runs the display benchmark.
pub fn bench_display(root: &Path, args: &[String]) -> Result<()> {
    let (model, data) = match (flag(args, "--model"), flag(args, "--data")) {
        (Some(m), Some(d)) => (m.to_string(), d.to_string()),
        _ => {
            let (out, bin) = bench_setup(root, args, "target/bench-display")?;
            let scene = out.join("scene");
            let model = out.join("model.safetensors");
            let s = |p: &Path| p.to_str().map(str::to_string).context("non-UTF-8 path");
            run(root, &bin, &["scene", "--preset", "tapestry", "--out", &s(&scene)?])?;
            let seconds = flag(args, "--seconds").unwrap_or("120");
            run(root, &bin, &["train", "--data", &s(&scene)?, "--out", &s(&model)?, "--seconds", seconds])?;
            (s(&model)?, s(&scene)?)
        }
    };
    run(
        root,
        "cargo",
        &["run", "--release", "-p", "selvedge-display", "--example", "render_bench", "--", &model, &data],
    )
}
