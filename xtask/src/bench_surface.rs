//! `cargo xtask bench surface [--seconds S | --model M --data D] [--out DIR] [--frames K]
//! [--sizes 256,512,1024]`: the baked surface renderer against the NeRF it was baked from.
//! Generates the 256² tapestry (60 train / 12 test views, seed 0) and its `press` (6 cm)
//! and `wind` (4 cm) deformed splits, trains S seconds (default 300) unless a model is
//! given, bakes it (`selvedge bake`: time and size), renders the test and both deformed
//! splits with the NeRF and with the surface (CPU reference) and scores them against the
//! ground truth, then times frames on the CPU reference, on wgpu (lavapipe or a GPU) and
//! on the NeRF path in one run (crates/display/examples/surface_bench.rs). Prints
//! Markdown.

use anyhow::{Context, Result};
use std::path::Path;

use super::{bench_setup, flag, output, run};

/// The deformed splits scored, as `selvedge scene --displacement-shape` names them.
const SHAPES: [&str; 2] = ["press", "wind"];

fn eval(root: &Path, bin: &str, data: &str, split: &str, pred: &str) -> Result<(f64, f64)> {
    let text = output(root, bin, &["eval", "--data", data, "--split", split, "--pred", pred, "--json"])?;
    let v: serde_json::Value = serde_json::from_str(text.lines().last().unwrap_or("")).context("eval JSON")?;
    Ok((v["psnr_db"].as_f64().context("psnr_db")?, v["ssim"].as_f64().context("ssim")?))
}

fn seconds_per_view(text: &str) -> f64 {
    serde_json::from_str::<serde_json::Value>(text.lines().last().unwrap_or(""))
        .ok()
        .and_then(|v| v["seconds_per_view"].as_f64())
        .unwrap_or(f64::NAN)
}

/// Runs the surface benchmark.
pub fn bench_surface(root: &Path, args: &[String]) -> Result<()> {
    let (out, bin) = bench_setup(root, args, "target/bench-surface")?;
    let bin = bin.as_str();
    let p = |s: &str| out.join(s).to_string_lossy().into_owned();
    let scene_args = |name: &str, train: &str| {
        let mut a: Vec<String> = ["scene", "--preset", "tapestry", "--out", &p(name), "--res", "256"]
            .iter()
            .map(|s| s.to_string())
            .collect();
        a.extend(["--train-views", train, "--test-views", "12", "--seed", "0"].map(String::from));
        a
    };
    let (model, data) = match (flag(args, "--model"), flag(args, "--data")) {
        (Some(m), Some(d)) => (m.to_string(), d.to_string()),
        _ => {
            let a = scene_args("scene", "60");
            run(root, bin, &a.iter().map(String::as_str).collect::<Vec<_>>())?;
            let seconds = flag(args, "--seconds").unwrap_or("300");
            run(root, bin, &["train", "--data", &p("scene"), "--out", &p("model.safetensors"), "--seconds", seconds])?;
            (p("model.safetensors"), p("scene"))
        }
    };
    for shape in SHAPES {
        let mut a = scene_args(shape, "0");
        a.extend(["--displacement-shape".to_string(), shape.to_string()]);
        run(root, bin, &a.iter().map(String::as_str).collect::<Vec<_>>())?;
    }
    let sheet = p("sheet.safetensors");
    let bake = output(root, bin, &["bake", "--model", &model, "--data", &data, "--out", &sheet, "--json"])?;
    let bake: serde_json::Value = serde_json::from_str(bake.lines().last().unwrap_or("")).context("bake JSON")?;
    println!("## Baked surface\n");
    println!(
        "Bake: {:.1} s, {:.1} MB, {}×{} texels, SH degree {}, {} directions, fit RMS {:.4}.\n",
        bake["seconds"].as_f64().unwrap_or(f64::NAN),
        bake["bytes"].as_f64().unwrap_or(f64::NAN) / 1e6,
        bake["nodes"][0],
        bake["nodes"][1],
        bake["sh_degree"],
        bake["views"],
        bake["fit_rms"].as_f64().unwrap_or(f64::NAN)
    );
    println!("| split | NeRF PSNR / SSIM | surface PSNR / SSIM | Δ PSNR | NeRF s/view | surface s/view (CPU) |");
    println!("|---|---|---|---:|---:|---:|");
    let mut splits = vec![("test".to_string(), data.clone(), "test", None)];
    for shape in SHAPES {
        let d = p(shape);
        let field = out.join(shape).join("displacement.csv").to_string_lossy().into_owned();
        splits.push((format!("{shape} (deformed_test)"), d, "deformed_test", Some(field)));
    }
    for (name, d, split, field) in &splits {
        let mut scores = Vec::new();
        for renderer in ["nerf", "surface"] {
            let pred = p(&format!("r_{renderer}_{}", name.split(' ').next().unwrap_or(name)));
            let mut a = vec!["render", "--model", &model, "--data", d, "--split", split, "--out", &pred, "--json"];
            a.extend(["--renderer", renderer, "--surface", &sheet]);
            if let Some(f) = field {
                a.extend(["--displacement", f]);
            }
            let text = output(root, bin, &a)?;
            let (psnr, ssim) = eval(root, bin, d, split, &pred)?;
            scores.push((psnr, ssim, seconds_per_view(&text)));
        }
        let ((np, ns, nt), (sp, ss, st)) = (scores[0], scores[1]);
        println!("| {name} | {np:.2} / {ns:.4} | {sp:.2} / {ss:.4} | {:+.2} | {nt:.3} | {st:.3} |", sp - np);
    }
    println!();
    let frames = flag(args, "--frames").unwrap_or("8");
    let sizes = flag(args, "--sizes").unwrap_or("256,512,1024");
    let press = out.join("press").join("displacement.csv").to_string_lossy().into_owned();
    run(
        root,
        "cargo",
        &[
            "run",
            "--release",
            "-p",
            "selvedge-display",
            "--example",
            "surface_bench",
            "--",
            &model,
            &sheet,
            &data,
            &press,
            frames,
            sizes,
        ],
    )
}
