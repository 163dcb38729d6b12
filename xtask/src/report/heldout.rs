//! The report's held-out section: the whole pipeline on a textile set made by another
//! renderer (Blender's Cycles, `tests/fixtures/heldout/cycles-tapestry/`, made by
//! `cargo xtask heldout`): a model trained on its rest views, its test views by the NeRF
//! and the baked surface, and its pressed views (Cycles displaced its mesh by our solver's
//! field and shaded it itself) by the NeRF, the baked surface and the naive warp, each
//! against Cycles' images, also over the moved region alone.

use std::fmt::Write as _;
use std::path::Path;

use anyhow::{Context, Result};

use super::{num, s, Runner};

/// Where the set lives in the repository.
pub(super) const SET: &str = "tests/fixtures/heldout/cycles-tapestry";

/// One renderer's scores on the set.
pub(super) struct HeldoutRow {
    pub label: &'static str,
    pub psnr: f64,
    pub ssim: f64,
    pub lpips: f64,
    /// PSNR over the pixels the press changed (deformed rows only).
    pub moved_psnr: Option<f64>,
}

/// What the section shows.
pub(super) struct Heldout {
    pub train_seconds: f64,
    pub rows: Vec<HeldoutRow>,
    pub commands: String,
}

fn scores(r: &mut Runner, set: &Path, split: &str, pred: &Path, moved: bool) -> Result<(f64, f64, f64, Option<f64>)> {
    let mut args = vec!["eval", "--data", s(set), "--split", split, "--pred", s(pred), "--json"];
    if moved {
        args.extend(["--moved-against", "test"]);
    }
    let e = r.json(&args)?;
    let moved_psnr = if moved { e.pointer("/moved/psnr_db").and_then(|v| v.as_f64()) } else { None };
    Ok((num(&e, "/psnr_db")?, num(&e, "/ssim")?, num(&e, "/lpips")?, moved_psnr))
}

/// Trains on the set with `train` (the `train` flags of the budget), bakes with `bake`
/// (extra `bake` flags) and scores every renderer, working in `work/heldout`.
pub(super) fn measure(
    r: &mut Runner,
    root: &Path,
    work: &Path,
    train: &[String],
    bake: &[&str],
    seed: &str,
) -> Result<Heldout> {
    let from = r.log.len();
    let set = root.join(SET);
    let dir = work.join("heldout");
    std::fs::create_dir_all(&dir).with_context(|| format!("creating {}", dir.display()))?;
    let model = dir.join("model.safetensors");
    let mut args = vec!["train", "--data", s(&set), "--out", s(&model), "--seed", seed, "--json"];
    args.extend(train.iter().map(String::as_str));
    let summary = r.json(&args)?;
    let sheet = dir.join("sheet.safetensors");
    let mut args = vec!["bake", "--model", s(&model), "--data", s(&set), "--out", s(&sheet), "--json"];
    args.extend_from_slice(bake);
    r.json(&args)?;
    let press = set.join("press.csv");
    let surface = ["--renderer", "surface", "--surface", s(&sheet)];
    let mut rows = Vec::new();
    let cases: [(&'static str, &str, Vec<&str>); 5] = [
        ("NeRF, rest", "test", vec![]),
        ("baked surface, rest", "test", surface.to_vec()),
        ("NeRF, pressed", "deformed_test", vec!["--displacement", s(&press)]),
        ("baked surface, pressed", "deformed_test", [&["--displacement", s(&press)][..], &surface[..]].concat()),
        ("naive warp, pressed", "deformed_test", vec!["--displacement", s(&press), "--naive-warp"]),
    ];
    for (k, (label, split, extra)) in cases.iter().enumerate() {
        let out = dir.join(format!("views_{k}"));
        let mut args =
            vec!["render", "--model", s(&model), "--data", s(&set), "--split", split, "--out", s(&out), "--json"];
        args.extend(extra.iter().copied());
        r.json(&args)?;
        let (psnr, ssim, lpips, moved_psnr) = scores(r, &set, split, &out, *split != "test")?;
        rows.push(HeldoutRow { label, psnr, ssim, lpips, moved_psnr });
    }
    let train_seconds = summary.pointer("/seconds").and_then(|v| v.as_f64()).unwrap_or(f64::NAN);
    Ok(Heldout { train_seconds, rows, commands: r.commands_since(from) })
}

/// The section.
pub(super) fn write(md: &mut String, h: &Heldout) -> Result<()> {
    writeln!(md, "## Held-out set from another renderer (Blender Cycles)\n")?;
    writeln!(
        md,
        "`{SET}` (its README says how it was made): 60 rest views to train on ({:.0} s here), 12 rest \
         test views and the same 12 cameras with the sheet pressed 5 cm deep, 128², path traced and \
         denoised by Cycles with its own texture, sheen cloth, area light and shadows. \"Moved\" is the \
         PSNR over the pixels the press changed in Cycles' images (by more than 0.02).\n",
        h.train_seconds
    )?;
    writeln!(md, "| renderer | PSNR | SSIM | LPIPS | moved PSNR |\n|---|---|---|---|---|")?;
    for row in &h.rows {
        let moved = row.moved_psnr.map_or("—".to_string(), |p| format!("{p:.2}"));
        writeln!(md, "| {} | {:.2} | {:.4} | {:.4} | {moved} |", row.label, row.psnr, row.ssim, row.lpips)?;
    }
    writeln!(md, "\n{}", h.commands)?;
    Ok(())
}
