//! `cargo xtask bench station [--seconds S | --model M --data D] [--frames F] [--gpu-frames K]
//! [--sizes 256,512] [--scenarios steady,press,drag,pinch] [--renderers nerf-cpu,nerf-gpu]`: the station's end-to-end latency (mean, p50, p99) and FPS, lock-step
//! from recordings, at each size, steady (nobody touching) and during a press, a drag and
//! a pinch, with the CPU executor (F frames per run, default 20) and the wgpu renderer
//! (lavapipe or a real GPU; K frames, default 3), printed as a Markdown table next to the
//! paper's 36.5 ms local latency. Renders use all cores but the two the live station keeps
//! for its 1 kHz threads (at least one). Trains the tapestry first (S seconds, default 120) unless
//! `--model M --data D` are given. The recordings are made by `selvedge mock` in the
//! bundled FlatFrog touchscreen's report layout.

use anyhow::{Context, Result};
use std::path::Path;

use crate::{bench_setup, flag, output, run};

/// The touch scenarios: name and gesture script (the gesture starts 50 ms in). The steady
/// one replays the bundled IMU at rest (its first 4 s): nobody touches, nothing tilts.
const SCENARIOS: [(&str, &str); 3] = [
    ("press", "[[press]]\nat = [0.5, 0.5]\nstart_s = 0.05\nduration_s = 2.0\npressure = 0.5\n"),
    ("drag", "[[drag]]\nfrom = [0.35, 0.5]\nto = [0.65, 0.5]\nstart_s = 0.05\nduration_s = 1.0\n"),
    ("pinch", "[[pinch]]\ncentre = [0.5, 0.5]\nradius_from = 0.1\nradius_to = 0.2\nangle_deg = 0\nstart_s = 0.05\nduration_s = 1.0\n"),
];

/// Runs the station benchmark.
pub fn bench_station(root: &Path, args: &[String]) -> Result<()> {
    let (out, bin) = bench_setup(root, args, "target/bench-station")?;
    let s = |p: &Path| p.to_str().map(str::to_string).context("non-UTF-8 path");
    let (model, data) = match (flag(args, "--model"), flag(args, "--data")) {
        (Some(m), Some(d)) => (m.to_string(), d.to_string()),
        _ => {
            let scene = out.join("scene");
            let model = out.join("model.safetensors");
            run(root, &bin, &["scene", "--preset", "tapestry", "--out", &s(&scene)?])?;
            let seconds = flag(args, "--seconds").unwrap_or("120");
            run(root, &bin, &["train", "--data", &s(&scene)?, "--out", &s(&model)?, "--seconds", seconds])?;
            (s(&model)?, s(&scene)?)
        }
    };
    let descriptor = root.join("tests/fixtures/station/press-drag-pinch.hid");
    let mut recordings = vec![("steady", s(&root.join("tests/fixtures/station/tilt.serial"))?)];
    for (name, gesture) in SCENARIOS {
        let script = out.join(format!("{name}.toml"));
        let text = format!("[options]\nseed = 1\nrate_hz = 120\ncontact_size = 0.01\n\n{gesture}");
        std::fs::write(&script, text).with_context(|| format!("writing {}", script.display()))?;
        let rec = out.join(format!("{name}.hid"));
        run(
            root,
            &bin,
            &["mock", "gesture", "--descriptor", &s(&descriptor)?, "--script", &s(&script)?, "--out", &s(&rec)?],
        )?;
        recordings.push((name, s(&rec)?));
    }
    let sizes: Vec<&str> = flag(args, "--sizes").unwrap_or("256,512").split(',').collect();
    let wanted: Vec<&str> = flag(args, "--scenarios").unwrap_or("steady,press,drag,pinch").split(',').collect();
    recordings.retain(|(name, _)| wanted.contains(name));
    let renderers: Vec<&str> = flag(args, "--renderers").unwrap_or("nerf-cpu,nerf-gpu").split(',').collect();
    let cpu_frames = flag(args, "--frames").unwrap_or("20");
    let gpu_frames = flag(args, "--gpu-frames").unwrap_or("3");
    let mut rows = Vec::new();
    let mut device = String::new();
    for (renderer, frames) in [("nerf-cpu", cpu_frames), ("nerf-gpu", gpu_frames)] {
        if !renderers.contains(&renderer) {
            continue;
        }
        for size in &sizes {
            for (name, rec) in &recordings {
                let args = [
                    "station",
                    "--model",
                    &model,
                    "--data",
                    &data,
                    "--size",
                    size,
                    "--renderer",
                    renderer,
                    "--replay",
                    rec,
                    "--headless",
                    "--frames",
                    frames,
                    "--json",
                ];
                eprintln!("$ {bin} {}", args.join(" "));
                let text = output(root, &bin, &args)?;
                let v: serde_json::Value = serde_json::from_str(text.lines().last().context("no summary")?)?;
                if renderer == "nerf-gpu" && device.is_empty() {
                    device = v["render_device"].as_str().unwrap_or("?").to_string();
                }
                rows.push(row(renderer, size, name, &v));
            }
        }
    }
    println!("\nStation, lock-step from recordings (CPU executor; wgpu on {device}); the paper reports 36.5 ms local latency.\n");
    println!("| renderer | size | scenario | frames | FPS | end-to-end mean / p50 / p99 ms | render mean ms | physics p99 ms | pixels re-marched |");
    println!("|---|---|---|---|---|---|---|---|---|");
    for r in rows {
        println!("{r}");
    }
    Ok(())
}

fn row(renderer: &str, size: &str, scenario: &str, v: &serde_json::Value) -> String {
    let f = |p: &serde_json::Value| p.as_f64().unwrap_or(f64::NAN);
    let e = &v["latency_ms"]["end_to_end"];
    let px = &v["pixels"];
    let total = f(&px["reused"]) + f(&px["repaired"]) + f(&px["remarched"]);
    format!(
        "| {renderer} | {size}² | {scenario} | {} | {:.2} | {:.0} / {:.0} / {:.0} | {:.0} | {:.2} | {:.0} % |",
        v["frames"],
        f(&v["fps"]),
        f(&e["mean"]),
        f(&e["p50"]),
        f(&e["p99"]),
        f(&v["latency_ms"]["render"]["mean"]),
        f(&v["latency_ms"]["physics"]["p99"]),
        100.0 * f(&px["remarched"]) / total.max(1.0),
    )
}
