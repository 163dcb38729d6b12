//! `cargo xtask bench deform [--seconds S] [--out DIR]`: deformed rendering against exact
//! ground truth. Generates the 256² tapestry (60 train / 12 test views, seed 0) with the
//! `press` (6 cm) and `wind` (4 cm) shapes' `deformed_test` splits, trains S seconds
//! (default 300) in release through the binary, renders each deformed split with
//! `--displacement` (and once without, for contrast), scores every render with
//! `selvedge eval`, and prints a Markdown table. Two more fields come from the physics
//! itself: a fingertip press solved with `physics solve --depth-m 0.06` and the
//! largest-swing frame of 20 s of `physics simulate --wind high`. Each deformed split is
//! also rendered as the lit model trained, with its lighting ignored (`--appearance
//! radiance`) and with the declared band, each scored over the whole image and the moved
//! region, beside the rest renders over the same pixels; last, relit scenes (the
//! generator's light turned 40°, −15° and −60°, 20°) against the model relit and not.

use anyhow::{Context, Result};
use std::path::Path;

use super::{bench_setup, flag, output, run};

/// The shapes measured, as `selvedge scene --displacement-shape` names them.
const SHAPES: [&str; 2] = ["press", "wind"];

/// The number at `key`, searched depth-first through a JSON line of the binary's output.
fn json_number(text: &str, key: &str) -> Result<f64> {
    fn find(v: &serde_json::Value, key: &str) -> Option<f64> {
        match v {
            serde_json::Value::Object(m) => {
                m.get(key).and_then(|x| x.as_f64()).or_else(|| m.values().find_map(|x| find(x, key)))
            }
            serde_json::Value::Array(a) => a.iter().find_map(|x| find(x, key)),
            _ => None,
        }
    }
    let v: serde_json::Value = serde_json::from_str(text).with_context(|| format!("not JSON: {text}"))?;
    find(&v, key).with_context(|| format!("no number {key:?} in {text}"))
}

fn last_line(text: &str) -> &str {
    text.lines().last().unwrap_or("")
}

/// The binary and the output folder every step of the benchmark uses.
struct Bench<'a> {
    root: &'a Path,
    bin: &'a str,
    out: &'a Path,
}

/// One deformed split's scores: with the field, without it, and the render's figures.
struct Row {
    shape: String,
    psnr: f64,
    ssim: f64,
    still_psnr: f64,
    still_ssim: f64,
    seconds_per_view: f64,
    setup_seconds: f64,
    max_residual_m: f64,
    /// Whole-image PSNR / SSIM and moved-region PSNR per appearance variant.
    appearance: Vec<Variant>,
    /// The rest renders' PSNR over the same moved pixels against the rest truth: what
    /// the model shows there before anything moves.
    static_moved_psnr: f64,
}

/// The same model rendered one way.
struct Variant {
    name: &'static str,
    psnr: f64,
    ssim: f64,
    moved_psnr: f64,
    seconds_per_view: f64,
}

/// The ways each deformed split is rendered: the lit model as trained, its lighting
/// ignored (the radiance appearance), and that with the declared band (before issue 13).
const VARIANTS: [(&str, &[&str]); 3] = [
    ("lit", &[]),
    ("radiance", &["--appearance", "radiance"]),
    ("radiance, declared band", &["--appearance", "radiance", "--declared-band"]),
];

impl Bench<'_> {
    /// A path in the output folder.
    fn p(&self, name: &str) -> String {
        self.out.join(name).to_string_lossy().into_owned()
    }

    /// `selvedge scene` of the 256² tapestry, seed 0, into `name`, with `extra` flags.
    fn scene(&self, name: &str, train_views: &str, extra: &[&str]) -> Result<()> {
        let out = self.p(name);
        let mut a = vec!["scene", "--preset", "tapestry", "--out", &out, "--res", "256", "--train-views", train_views];
        a.extend(["--test-views", "12", "--seed", "0"]);
        a.extend(extra);
        run(self.root, self.bin, &a)
    }

    /// The physics-made fields on the press scene's sheet: a fingertip press solved 6 cm
    /// deep, and the largest-swing frame of 20 s of high wind.
    fn physics_fields(&self) -> Result<[(String, String); 2]> {
        let scene_toml = self.out.join(SHAPES[0]).join("scene.toml").to_string_lossy().into_owned();
        let load = self.p("press_load.toml");
        std::fs::write(&load, "[[point]]\nat_m = [0.5, 0.7]\nforce_n = [0.0, 0.0, -1.0]\nradius_m = 0.01\n")?;
        let press_field = self.p("press_solver.csv");
        let solve = ["physics", "solve", "--scene", &scene_toml, "--load", &load, "--depth-m", "0.06"];
        run(self.root, self.bin, &[&solve[..], &["--mesh", "64", "--out", &press_field]].concat())?;
        let sim_dir = self.p("wind_sim");
        let simulate = ["physics", "simulate", "--scene", &scene_toml, "--wind", "high", "--seconds", "20"];
        let index =
            output(self.root, self.bin, &[&simulate[..], &["--fps", "5", "--out", &sim_dir, "--json"]].concat())?;
        let index: serde_json::Value = serde_json::from_str(last_line(&index)).context("simulate index")?;
        let frames = index["frames"].as_array().context("frames in the simulate index")?;
        let swing = |f: &serde_json::Value| f["max_abs_u_n_m"].as_f64().unwrap_or(0.0);
        let peak = frames.iter().max_by(|a, b| swing(a).total_cmp(&swing(b))).context("no frames")?;
        let file = peak["file"].as_str().context("frame file")?;
        let wind_field = self.out.join("wind_sim").join(file).to_string_lossy().into_owned();
        println!(
            "## physics fields\npress: 6 cm deep (solver); wind: frame at {:.1} s, max |u_n| {:.3} m\n",
            peak["time_s"].as_f64().unwrap_or(0.0),
            swing(peak)
        );
        Ok([("press-solver".into(), press_field), ("wind-solver".into(), wind_field)])
    }

    /// Renders `split` of `data` into `pred` (deformed by `field` when given); the
    /// render's JSON summary line.
    fn render(&self, model: &str, data: &str, split: &str, pred: &str, field: Option<&str>) -> Result<String> {
        self.render_with(model, data, split, pred, field, &[])
    }

    /// [`Self::render`] with `extra` flags.
    fn render_with(
        &self,
        model: &str,
        data: &str,
        split: &str,
        pred: &str,
        field: Option<&str>,
        extra: &[&str],
    ) -> Result<String> {
        let mut a = vec!["render", "--model", model, "--data", data, "--split", split, "--out", pred, "--json"];
        if let Some(f) = field {
            a.extend(["--displacement", f]);
        }
        a.extend(extra);
        Ok(last_line(&output(self.root, self.bin, &a)?).to_string())
    }

    /// PSNR over the moved region of `pred` against `split` of `data` (the pixels whose
    /// truth differs from `against`'s view of the same name by > 0.02).
    fn eval_moved(&self, data: &str, split: &str, pred: &str, against: &str) -> Result<f64> {
        let a = ["eval", "--data", data, "--split", split, "--pred", pred, "--moved-against", against, "--json"];
        let e = output(self.root, self.bin, &a)?;
        let v: serde_json::Value = serde_json::from_str(last_line(&e)).context("eval JSON")?;
        v["moved"]["psnr_db"].as_f64().context("no moved.psnr_db in the eval report")
    }

    /// PSNR and SSIM of the renders in `pred` against `split` of `data`.
    fn eval(&self, data: &str, split: &str, pred: &str) -> Result<(f64, f64)> {
        let e = output(self.root, self.bin, &["eval", "--data", data, "--split", split, "--pred", pred, "--json"])?;
        Ok((json_number(&e, "psnr_db")?, json_number(&e, "ssim")?))
    }

    /// Renders and scores the deformed split of scene `shape` with `field` and without.
    fn score(&self, model: &str, shape: &str, field: &str) -> Result<Row> {
        let d = self.p(shape);
        let pred = self.p(&format!("pred_{shape}"));
        let summary = self.render(model, &d, "deformed_test", &pred, Some(field))?;
        println!("## render {shape} (summary)\n```\n{summary}\n```");
        let (psnr, ssim) = self.eval(&d, "deformed_test", &pred)?;
        let still = self.p(&format!("pred_{shape}_without_field"));
        self.render(model, &d, "deformed_test", &still, None)?;
        let (still_psnr, still_ssim) = self.eval(&d, "deformed_test", &still)?;
        let mut appearance = Vec::new();
        for (name, flags) in VARIANTS {
            let out = self.p(&format!("pred_{shape}_{}", name.replace([' ', ','], "_")));
            let summary = self.render_with(model, &d, "deformed_test", &out, Some(field), flags)?;
            let (psnr, ssim) = self.eval(&d, "deformed_test", &out)?;
            let moved_psnr = self.eval_moved(&d, "deformed_test", &out, "test")?;
            let seconds_per_view = json_number(&summary, "seconds_per_view")?;
            appearance.push(Variant { name, psnr, ssim, moved_psnr, seconds_per_view });
        }
        let rest_pred = self.p(&format!("pred_{shape}_rest"));
        self.render(model, &d, "test", &rest_pred, None)?;
        let static_moved_psnr = self.eval_moved(&d, "test", &rest_pred, "deformed_test")?;
        Ok(Row {
            appearance,
            static_moved_psnr,
            shape: shape.to_string(),
            psnr,
            ssim,
            still_psnr,
            still_ssim,
            seconds_per_view: json_number(&summary, "seconds_per_view")?,
            setup_seconds: json_number(&summary, "setup_seconds")?,
            max_residual_m: json_number(&summary, "max_residual_m")?,
        })
    }
}

pub(crate) fn bench_deform(root: &Path, args: &[String]) -> Result<()> {
    let seconds = flag(args, "--seconds").unwrap_or("300");
    let (out, bin) = bench_setup(root, args, "target/bench-deform")?;
    let bench = Bench { root, bin: &bin, out: &out };
    // Same seed: identical rest sheet and test cameras; the training views come from the
    // first scene only.
    for (k, shape) in SHAPES.iter().enumerate() {
        bench.scene(shape, if k == 0 { "60" } else { "0" }, &["--displacement-shape", shape])?;
    }
    let physics_fields = bench.physics_fields()?;
    for (name, field) in &physics_fields {
        bench.scene(name, "0", &["--displacement", field])?;
    }
    let data = bench.p(SHAPES[0]);
    let model = bench.p("model.safetensors");
    let train = output(root, &bin, &["train", "--data", &data, "--out", &model, "--seconds", seconds, "--json"])?;
    println!("## training\n```\n{}\n```", last_line(&train));

    let r = bench.render(&model, &data, "test", &bench.p("pred_test"), None)?;
    let (tp, ts) = bench.eval(&data, "test", &bench.p("pred_test"))?;
    let test_spv = json_number(&r, "seconds_per_view")?;

    let mut cases: Vec<(String, String)> = SHAPES
        .iter()
        .map(|s| (s.to_string(), out.join(s).join("displacement.csv").to_string_lossy().into_owned()))
        .collect();
    cases.extend(physics_fields);
    let rows = cases.iter().map(|(shape, field)| bench.score(&model, shape, field)).collect::<Result<Vec<_>>>()?;

    println!("## deformed rendering, 256², 12 views, {seconds} s of training\n");
    println!("| split | PSNR (dB) | SSIM | without the field: PSNR / SSIM | s/view | setup s | max residual (m) |");
    println!("|---|---:|---:|---:|---:|---:|---:|");
    println!("| test (undeformed) | {tp:.2} | {ts:.4} | — | {test_spv:.3} | — | — |");
    for r in &rows {
        println!(
            "| deformed_test, {} | {:.2} | {:.4} | {:.2} / {:.4} | {:.3} | {:.3} | {:.1e} |",
            r.shape, r.psnr, r.ssim, r.still_psnr, r.still_ssim, r.seconds_per_view, r.setup_seconds, r.max_residual_m
        );
    }
    println!("\ntargets: PSNR ≥ 28 dB and SSIM ≥ 0.92 on both shapes");

    println!("\n## appearance: the lit model, its lighting ignored, and the declared band\n");
    println!("| split | rendered as | PSNR (dB) | SSIM | moved-region PSNR (dB) | s/view |");
    println!("|---|---|---:|---:|---:|---:|");
    for r in &rows {
        for v in &r.appearance {
            println!(
                "| {} | {} | {:.2} | {:.4} | {:.2} | {:.3} |",
                r.shape, v.name, v.psnr, v.ssim, v.moved_psnr, v.seconds_per_view
            );
        }
        println!("| {} | the rest views over the same pixels | — | — | {:.2} | — |", r.shape, r.static_moved_psnr);
    }

    // The light turned: the generator's relit truth against the model relit and not.
    println!("\n## relit: the light turned (yaw, pitch) in the generator and in the model\n");
    println!("| turn | render | PSNR (dB) | SSIM | s/view |");
    println!("|---|---|---:|---:|---:|");
    for turn in ["40,-15", "-60,20"] {
        let name = format!("relit_{}", turn.replace([',', '-'], "_"));
        bench.scene(&name, "0", &[&format!("--rotate-light-deg={turn}")])?;
        let relit = bench.p(&name);
        let flag = format!("--rotate-light-deg={turn}");
        for (what, flags) in [("relit", &[flag.as_str()][..]), ("not relit", &[][..])] {
            let pred = bench.p(&format!("pred_{name}_{}", what.replace(' ', "_")));
            let summary = bench.render_with(&model, &relit, "test", &pred, None, flags)?;
            let (p, s) = bench.eval(&relit, "test", &pred)?;
            println!("| {turn} | {what} | {p:.2} | {s:.4} | {:.3} |", json_number(&summary, "seconds_per_view")?);
        }
    }
    println!("| — | the model at rest against the rest truth | {tp:.2} | {ts:.4} | {test_spv:.3} |");
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::json_number;

    #[test]
    fn finds_top_level_and_nested_numbers_in_a_render_summary() {
        let line = "{\"views\":12,\"seconds_per_view\":0.21961808783333336,\"samples_per_ray\":8.535962422688803,\"deformed\":{\"field\":\"/work/main/target/bench-deform/press/displacement.csv\",\"max_abs_u_m\":0.06,\"in_plane_lipschitz_bound\":0.06304410652225137,\"contraction\":true,\"mapped_cells\":58848,\"setup_seconds\":0.009285814,\"samples\":{\"mapped\":10591590,\"fabric\":6697103,\"vacated\":382272,\"static_points\":3512215,\"unresolved\":0,\"max_residual_m\":1.3999926253631397e-11,\"max_iterations\":3}}}";
        assert!((json_number(line, "seconds_per_view").unwrap_or(0.0) - 0.2196).abs() < 1e-3);
        assert!((json_number(line, "setup_seconds").unwrap_or(0.0) - 0.0093).abs() < 1e-3);
        assert!(json_number(line, "max_residual_m").is_ok_and(|r| r > 0.0 && r < 1e-10));
        assert!(json_number(line, "no_such_key").is_err() && json_number("not json", "x").is_err());
    }
}
