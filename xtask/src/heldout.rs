//! `cargo xtask heldout [--res N] [--out DIR]`: the held-out textile set made by another
//! renderer (Blender's Cycles), so that training, the bake, the deformed renderers and
//! the fit are checked on images our own generator did not make.
//!
//! Steps: Blender as a Python module (`bpy` 4.2.0 from PyPI, the last line built for this
//! machine's Python 3.11; 1.6 GB, installed once under `target/bpy`); the scene's
//! `scene.toml` written here (a 1.2 m × 0.9 m wool hanging pinned along its top); a 5 cm
//! press solved by our own solver (`selvedge physics solve`), whose field Cycles applies
//! to its mesh; then `tools/heldout/cycles_tapestry.py` renders the rest train and test
//! splits and the pressed test split. The result is committed under
//! `tests/fixtures/heldout/cycles-tapestry/` (README there), so nothing downstream needs
//! Blender.

use anyhow::{bail, Context, Result};
use std::path::Path;

use super::{flag, output, run};

/// The set's sheet (also written into its scene.toml).
const WIDTH_M: f64 = 1.2;
const HEIGHT_M: f64 = 0.9;
const ORIGIN_M: [f64; 3] = [-0.6, -0.45, 0.0];

/// Where the press lands and how deep it goes.
const PRESS_AT_M: [f64; 2] = [0.7, 0.4];
const PRESS_DEPTH_M: f64 = 0.05;

pub fn heldout(root: &Path, args: &[String]) -> Result<()> {
    let res: u32 = flag(args, "--res").unwrap_or("128").parse().context("--res")?;
    let out = root.join(flag(args, "--out").unwrap_or("tests/fixtures/heldout/cycles-tapestry"));
    let bpy = root.join("target/bpy");
    if !bpy.join("bpy").is_dir() {
        eprintln!("installing Blender as a Python module (bpy 4.2.0, about 1.6 GB) into {}", bpy.display());
        run(root, "python3", &["-m", "pip", "install", "--quiet", "--target", s(&bpy), "bpy==4.2.0"])?;
    }
    run(root, "cargo", &["build", "-q", "--release", "-p", "selvedge"])?;
    let bin = root.join("target/release/selvedge");
    std::fs::create_dir_all(&out).with_context(|| format!("creating {}", out.display()))?;
    let scene = out.join("scene.toml");
    std::fs::write(&scene, scene_toml()).with_context(|| format!("writing {}", scene.display()))?;
    // The press: 1 N, then the force that presses PRESS_DEPTH_M deep (the solver is linear).
    let work = root.join("target/heldout-work");
    std::fs::create_dir_all(&work)?;
    let load = work.join("press.toml");
    let field = out.join("press.csv");
    let mut force = 1.0;
    for _ in 0..2 {
        let text = format!(
            "[[point]]\nat_m = [{}, {}]\nforce_n = [0.0, 0.0, {}]\nradius_m = 0.015\n",
            PRESS_AT_M[0], PRESS_AT_M[1], -force
        );
        std::fs::write(&load, text)?;
        let json = output(
            root,
            s(&bin),
            &["physics", "solve", "--scene", s(&scene), "--load", s(&load), "--out", s(&field), "--json"],
        )?;
        let v: serde_json::Value = serde_json::from_str(json.lines().last().unwrap_or(""))
            .context("`physics solve --json` printed no JSON")?;
        let depth = v["max_abs_u_n_m"].as_f64().context("no max_abs_u_n_m")?;
        if depth.is_nan() || depth <= 0.0 {
            bail!("the press does not move the sheet ({depth} m)");
        }
        force *= PRESS_DEPTH_M / depth;
    }
    std::fs::copy(&load, out.join("press.toml"))?;
    let params = serde_json::json!({
        "width_m": WIDTH_M,
        "height_m": HEIGHT_M,
        "origin_m": ORIGIN_M,
        "res": res,
        "train_views": 60,
        "test_views": 12,
        "camera_angle_x": 0.8,
        "seed": 7,
        "samples": 96,
        "aabb": [[-0.68, -0.52, -0.2], [0.68, 0.52, 0.2]],
    });
    let params_path = work.join("params.json");
    std::fs::write(&params_path, serde_json::to_string_pretty(&params)?)?;
    let script = root.join("tools/heldout/cycles_tapestry.py");
    let status = std::process::Command::new("python3")
        .args([s(&script), "--out", s(&out), "--params", s(&params_path), "--press", s(&field)])
        .env("PYTHONPATH", &bpy)
        .current_dir(root)
        .stdout(std::process::Stdio::null())
        .status()
        .context("could not start python3")?;
    if !status.success() {
        bail!("{} failed ({status})", script.display());
    }
    eprintln!("held-out set: {}", out.display());
    Ok(())
}

fn scene_toml() -> String {
    format!(
        "format = \"selvedge-scene/1\"\n\n[sheet]\nwidth_m = {WIDTH_M}\nheight_m = {HEIGHT_M}\n\
         origin_m = [{}, {}, {}]\ns_axis = [1.0, 0.0, 0.0]\nt_axis = [0.0, 1.0, 0.0]\nband_m = 0.02\n\n\
         [boundary]\ns_min = \"free\"\ns_max = \"free\"\nt_min = \"free\"\nt_max = \"pinned\"\n\n\
         [material]\npreset = \"wool\"\n\n[prestress]\ngravity_m_s2 = [0.0, -9.81, 0.0]\ntension_n_m = [0.0, 0.0]\n",
        ORIGIN_M[0], ORIGIN_M[1], ORIGIN_M[2]
    )
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap_or("<non-UTF-8 path>")
}
