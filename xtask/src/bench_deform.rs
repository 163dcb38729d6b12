//! `cargo xtask bench deform [--seconds S] [--out DIR]`: deformed rendering against exact
//! ground truth. Generates the 256² tapestry (60 train / 12 test views, seed 0) with the
//! `press` (6 cm) and `wind` (4 cm) shapes' `deformed_test` splits, trains S seconds
//! (default 300) in release through the binary, renders each deformed split with
//! `--displacement` (and once without, for contrast), scores every render with
//! `selvedge eval`, and prints a Markdown table. Two more fields come from the physics
//! itself: a fingertip press solved with `physics solve --depth-m 0.06` and the
//! largest-swing frame of 20 s of `physics simulate --wind high`.

use anyhow::{Context, Result};
use std::path::{Path, PathBuf};

use super::{flag, output, run};

/// The shapes measured, as `selvedge scene --displacement-shape` names them.
const SHAPES: [&str; 2] = ["press", "wind"];

/// The first number after `"key":` in a JSON text (enough for the binary's own output,
/// whose top-level keys come before any nested ones).
fn json_number(text: &str, key: &str) -> Result<f64> {
    let pat = format!("\"{key}\":");
    let at = text.find(&pat).with_context(|| format!("no {key:?} in {text}"))? + pat.len();
    let rest = text[at..].trim_start();
    let end = rest.find(|c: char| !(c.is_ascii_digit() || "+-.eE".contains(c))).unwrap_or(rest.len());
    rest[..end].parse().with_context(|| format!("{key:?} is not a number in {text}"))
}

fn last_line(text: &str) -> &str {
    text.lines().last().unwrap_or("")
}

pub(crate) fn bench_deform(root: &Path, args: &[String]) -> Result<()> {
    let seconds = flag(args, "--seconds").unwrap_or("300");
    let out = PathBuf::from(flag(args, "--out").unwrap_or("target/bench-deform"));
    let out = if out.is_absolute() { out } else { root.join(out) };
    run(root, "cargo", &["build", "--release", "-p", "selvedge"])?;
    let bin = root.join("target/release/selvedge");
    let bin = bin.to_str().context("non-UTF-8 path")?;
    let p = |s: &str| out.join(s).to_string_lossy().into_owned();
    std::fs::create_dir_all(&out)?;
    // Same seed: identical rest sheet and test cameras; the training views come from the
    // first scene only.
    for (k, shape) in SHAPES.iter().enumerate() {
        let train_views = if k == 0 { "60" } else { "0" };
        run(
            root,
            bin,
            &[
                "scene",
                "--preset",
                "tapestry",
                "--out",
                &p(shape),
                "--res",
                "256",
                "--train-views",
                train_views,
                "--test-views",
                "12",
                "--seed",
                "0",
                "--displacement-shape",
                shape,
            ],
        )?;
    }
    // Physics-made fields on the same sheet (the press scene's scene.toml).
    let scene_toml = out.join(SHAPES[0]).join("scene.toml").to_string_lossy().into_owned();
    let load = p("press_load.toml");
    std::fs::write(&load, "[[point]]\nat_m = [0.5, 0.7]\nforce_n = [0.0, 0.0, -1.0]\nradius_m = 0.01\n")?;
    let press_field = p("press_solver.csv");
    run(
        root,
        bin,
        &[
            "physics",
            "solve",
            "--scene",
            &scene_toml,
            "--load",
            &load,
            "--depth-m",
            "0.06",
            "--mesh",
            "64",
            "--out",
            &press_field,
        ],
    )?;
    let index = output(
        root,
        bin,
        &[
            "physics",
            "simulate",
            "--scene",
            &scene_toml,
            "--wind",
            "high",
            "--seconds",
            "20",
            "--fps",
            "5",
            "--out",
            &p("wind_sim"),
            "--json",
        ],
    )?;
    let index: serde_json::Value = serde_json::from_str(last_line(&index)).context("simulate index")?;
    let frames = index["frames"].as_array().context("frames in the simulate index")?;
    let peak = frames
        .iter()
        .max_by(|a, b| {
            a["max_abs_u_n_m"].as_f64().unwrap_or(0.0).total_cmp(&b["max_abs_u_n_m"].as_f64().unwrap_or(0.0))
        })
        .context("no frames")?;
    let wind_field =
        out.join("wind_sim").join(peak["file"].as_str().context("frame file")?).to_string_lossy().into_owned();
    println!(
        "## physics fields\npress: 6 cm deep (solver); wind: frame at {:.1} s, max |u_n| {:.3} m\n",
        peak["time_s"].as_f64().unwrap_or(0.0),
        peak["max_abs_u_n_m"].as_f64().unwrap_or(0.0)
    );
    let physics_fields = [("press-solver", press_field.clone()), ("wind-solver", wind_field.clone())];
    for (name, field) in &physics_fields {
        run(
            root,
            bin,
            &[
                "scene",
                "--preset",
                "tapestry",
                "--out",
                &p(name),
                "--res",
                "256",
                "--train-views",
                "0",
                "--test-views",
                "12",
                "--seed",
                "0",
                "--displacement",
                field,
            ],
        )?;
    }
    let data = p(SHAPES[0]);
    let model = p("model.safetensors");
    let train = output(root, bin, &["train", "--data", &data, "--out", &model, "--seconds", seconds, "--json"])?;
    println!("## training\n```\n{}\n```", last_line(&train));

    let render = |data: &str, split: &str, pred: &str, field: Option<&str>| -> Result<String> {
        let mut a = vec!["render", "--model", &model, "--data", data, "--split", split, "--out", pred, "--json"];
        if let Some(f) = field {
            a.extend(["--displacement", f]);
        }
        Ok(last_line(&output(root, bin, &a)?).to_string())
    };
    let eval = |data: &str, split: &str, pred: &str| -> Result<(f64, f64)> {
        let e = output(root, bin, &["eval", "--data", data, "--split", split, "--pred", pred, "--json"])?;
        Ok((json_number(&e, "psnr_db")?, json_number(&e, "ssim")?))
    };

    let r = render(&data, "test", &p("pred_test"), None)?;
    let (tp, ts) = eval(&data, "test", &p("pred_test"))?;
    let test_spv = json_number(&r, "seconds_per_view")?;

    let mut rows = Vec::new();
    let mut cases: Vec<(String, String)> = SHAPES
        .iter()
        .map(|s| (s.to_string(), out.join(s).join("displacement.csv").to_string_lossy().into_owned()))
        .collect();
    cases.extend(physics_fields.iter().map(|(n, f)| (n.to_string(), f.clone())));
    for (shape, field) in &cases {
        let (shape, field) = (shape.as_str(), field.as_str());
        let d = p(shape);
        let pred = p(&format!("pred_{shape}"));
        let summary = render(&d, "deformed_test", &pred, Some(field))?;
        println!("## render {shape} (summary)\n```\n{summary}\n```");
        let (dp, ds) = eval(&d, "deformed_test", &pred)?;
        let still = p(&format!("pred_{shape}_without_field"));
        render(&d, "deformed_test", &still, None)?;
        let (sp, ss) = eval(&d, "deformed_test", &still)?;
        rows.push((
            shape,
            dp,
            ds,
            sp,
            ss,
            json_number(&summary, "seconds_per_view")?,
            json_number(&summary, "setup_seconds")?,
            json_number(&summary, "max_residual_m")?,
        ));
    }

    println!("## deformed rendering, 256², 12 views, {seconds} s of training\n");
    println!("| split | PSNR (dB) | SSIM | without the field: PSNR / SSIM | s/view | setup s | max residual (m) |");
    println!("|---|---:|---:|---:|---:|---:|---:|");
    println!("| test (undeformed) | {tp:.2} | {ts:.4} | — | {test_spv:.3} | — | — |");
    for (shape, dp, ds, sp, ss, spv, setup, res) in rows {
        println!(
            "| deformed_test, {shape} | {dp:.2} | {ds:.4} | {sp:.2} / {ss:.4} | {spv:.3} | {setup:.3} | {res:.1e} |"
        );
    }
    println!("\ntargets: PSNR ≥ 28 dB and SSIM ≥ 0.92 on both shapes");
    Ok(())
}
