//! `cargo xtask bench display [--seconds S | --model M --data D] [--gpu-frames K]`: frame
//! time of the CPU reference renderer and the wgpu renderer (lavapipe, or a real GPU) at
//! 512² on the trained tapestry (crates/display/examples/render_bench.rs), then the ray
//! cache and the static / dynamic-scaling frame times with the CPU renderer and with the
//! wgpu renderer (examples/ray_cache_bench.rs; K frames per scenario on the GPU, default
//! 3: lavapipe takes ~25 s a frame), printed as Markdown. Trains the tapestry first (S
//! seconds, default 120) unless `--model M --data D` are given.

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
    )?;
    let cache = ["run", "--release", "-p", "selvedge-display", "--example", "ray_cache_bench", "--"];
    let mut cpu: Vec<&str> = cache.to_vec();
    cpu.extend([model.as_str(), data.as_str()]);
    run(root, "cargo", &cpu)?;
    let frames = flag(args, "--gpu-frames").unwrap_or("3");
    let mut gpu: Vec<&str> = cache.to_vec();
    gpu.extend([model.as_str(), data.as_str(), "--gpu", "--frames", frames]);
    run(root, "cargo", &gpu)
}
