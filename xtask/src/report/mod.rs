//! `cargo xtask report [--quick] [--out DIR] [--seed S]`: the evaluation report (issue 16)
//! built from fresh runs of the `selvedge` binary, as Markdown with SVG plots.
//!
//! Every number in it comes from a command the report names next to it, run here in
//! order from one seed: the tapestry generated, a model trained, the test views rendered
//! by the NeRF and by baked surfaces of several texel densities and SH degrees (speed
//! against error), the fabric deformed by a touch and by low, medium and high wind with
//! the generator's exact ground truth (deformation fidelity: PSNR, SSIM, LPIPS), the
//! training's parameters, memory and time to quality (resources), smaller models on one
//! budget (model size), the hierarchical query on every model trained (hierarchical.rs),
//! the whole pipeline on a held-out set rendered by Blender's Cycles (heldout.rs), the
//! physics' mesh and mode curves, and the station's latency on the bundled visit, local
//! and as a render server with a thin client over emulated links (link.rs). `--quick` is the same report on a 64² scene with 400
//! training steps (CI runs it); without it, the demo's 256² scene trained 300 s, in release.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::process::Command;

use anyhow::{bail, Context, Result};
use serde_json::Value;

use crate::link;

mod deployment;
mod heldout;
mod hierarchical;
mod plots;

use deployment::{deployment, write_deployments};
use plots::{plot_fidelity, plot_physics, plot_points, plot_speed};

/// How deep the touch condition presses the fabric, metres (the demo's press).
const TOUCH_DEPTH_M: f64 = 0.06;

/// The default model's label in the model-size curve.
const DEFAULT_SIZE: &str = "default (T 2^17, L 8, occupancy 128³)";

/// How big a report is.
struct Plan {
    res: u32,
    train_views: u32,
    test_views: u32,
    train: Vec<String>,
    /// (label, --texels-per-m, --sh-degree) of each bake.
    bakes: Vec<(&'static str, Option<u32>, u32)>,
    wind_seconds: f64,
    wind_fps: f64,
    station_size: u32,
    /// Meshes (elements along the long side) of the physics curve; the last is the reference.
    meshes: Vec<u32>,
    /// Mode counts of the physics curve; the last is the reference.
    modes: Vec<u32>,
    /// The held-out PSNR the resources table times the training to.
    psnr_threshold_db: f64,
    /// March steps across the box diagonal of the samples-per-ray points (the model's own
    /// 1024 is the NeRF row).
    samples: Vec<u32>,
    /// (label, extra `train` flags) of the model-size curve.
    sizes: Vec<(&'static str, Vec<&'static str>)>,
    /// The training budget of each model-size variant.
    size_train: Vec<String>,
    /// The training budget on the held-out set from another renderer, and the bake's
    /// extra flags there.
    heldout_train: Vec<String>,
    heldout_bake: Vec<&'static str>,
    /// Adam steps of the deformation network on the touch, and points on its curve.
    network_steps: (u32, u32),
}

impl Plan {
    fn new(quick: bool) -> Self {
        if quick {
            Plan {
                res: 64,
                train_views: 16,
                test_views: 3,
                train: vec!["--steps".into(), "400".into()],
                bakes: vec![("default", None, 2), ("SH 0", None, 0), ("coarse", Some(40), 2)],
                wind_seconds: 1.0,
                wind_fps: 10.0,
                station_size: 48,
                meshes: vec![6, 12, 24, 48],
                modes: vec![4, 8, 16, 32],
                psnr_threshold_db: 25.0,
                samples: vec![128, 512],
                sizes: vec![("T 2^13", vec!["--log2-table-size", "13"]), (DEFAULT_SIZE, vec![])],
                size_train: vec!["--steps".into(), "60".into()],
                heldout_train: vec!["--steps".into(), "100".into()],
                // A young model's loose occupancy makes a full bake slow: fewer views, coarser texels.
                heldout_bake: vec!["--max-views", "4", "--texels-per-m", "100"],
                network_steps: (300, 3),
            }
        } else {
            Plan {
                res: 256,
                train_views: 60,
                test_views: 12,
                train: vec!["--seconds".into(), "300".into()],
                bakes: vec![
                    ("default", None, 2),
                    ("SH 0", None, 0),
                    ("SH 1", None, 1),
                    ("coarse", Some(60), 2),
                    ("fine", Some(400), 2),
                ],
                wind_seconds: 3.0,
                wind_fps: 10.0,
                station_size: 128,
                meshes: vec![6, 8, 12, 16, 24, 32, 48, 64, 96],
                modes: vec![4, 8, 16, 32, 64, 128],
                psnr_threshold_db: 30.0,
                samples: vec![128, 256, 512, 2048],
                sizes: vec![
                    ("T 2^13", vec!["--log2-table-size", "13"]),
                    ("T 2^15", vec!["--log2-table-size", "15"]),
                    (DEFAULT_SIZE, vec![]),
                    ("L 6", vec!["--levels", "6"]),
                    ("L 4", vec!["--levels", "4"]),
                    ("occupancy 64³", vec!["--occupancy-resolution", "64"]),
                ],
                size_train: vec!["--seconds".into(), "120".into()],
                heldout_train: vec!["--seconds".into(), "300".into()],
                heldout_bake: vec![],
                network_steps: (3000, 6),
            }
        }
    }
}

/// Runs the `selvedge` binary and keeps every command line for the report.
struct Runner {
    bin: PathBuf,
    root: PathBuf,
    log: Vec<String>,
}

impl Runner {
    /// Runs `selvedge ARGS` and returns its stdout; the command line is logged with the
    /// workspace paths shortened.
    fn run(&mut self, args: &[&str]) -> Result<String> {
        let line = format!("selvedge {}", args.join(" "));
        let root = format!("{}/", self.root.display());
        eprintln!("$ {line}");
        self.log.push(line.replace(&root, ""));
        let out = Command::new(&self.bin)
            .args(args)
            .current_dir(&self.root)
            .env("XDG_RUNTIME_DIR", std::env::var_os("XDG_RUNTIME_DIR").unwrap_or_else(|| "/tmp".into()))
            .output()
            .with_context(|| format!("could not start {}", self.bin.display()))?;
        if !out.status.success() {
            bail!("`{line}` failed ({}): {}", out.status, String::from_utf8_lossy(&out.stderr));
        }
        Ok(String::from_utf8_lossy(&out.stdout).into_owned())
    }

    /// Runs a `--json` command and returns its last line as JSON.
    fn json(&mut self, args: &[&str]) -> Result<Value> {
        let text = self.run(args)?;
        last_json(&text, args)
    }

    /// [`Self::json`] of `program ARGS` (a wrapper such as `ip netns exec NS selvedge …`),
    /// logged with the binary's path shortened to `selvedge`.
    fn json_of(&mut self, program: &str, args: &[&str]) -> Result<Value> {
        let line = format!("{program} {}", args.join(" "));
        let shown = line.replace(s(&self.bin), "selvedge").replace(&format!("{}/", self.root.display()), "");
        eprintln!("$ {shown}");
        self.log.push(shown);
        let out = Command::new(program)
            .args(args)
            .current_dir(&self.root)
            .output()
            .with_context(|| format!("could not start {program}"))?;
        if !out.status.success() {
            bail!("`{line}` failed ({}): {}", out.status, String::from_utf8_lossy(&out.stderr));
        }
        last_json(&String::from_utf8_lossy(&out.stdout), args)
    }

    /// The command lines logged since `from`, as a Markdown code block.
    fn commands_since(&self, from: usize) -> String {
        format!("```sh\n{}\n```\n", self.log[from..].join("\n"))
    }
}

/// The last line of `text` that is a JSON object.
fn last_json(text: &str, args: &[&str]) -> Result<Value> {
    let last = text.lines().rev().find(|l| l.starts_with('{')).context("the command printed no JSON")?;
    serde_json::from_str(last).with_context(|| format!("JSON of `{}`", args.join(" ")))
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap_or("<non-UTF-8 path>")
}

fn num(v: &Value, key: &str) -> Result<f64> {
    v.pointer(key).and_then(Value::as_f64).with_context(|| format!("no {key} in {v}"))
}

/// One deformation condition scored three ways.
struct Fidelity {
    label: String,
    /// Largest |u_n| of its field, metres.
    peak: f64,
    nerf: Scores,
    surface: Scores,
    /// The naive-warp baseline (`render --naive-warp`).
    naive: Scores,
}

/// PSNR, SSIM and LPIPS of one rendered folder.
#[derive(Clone, Copy)]
struct Scores {
    psnr: f64,
    ssim: f64,
    lpips: f64,
    seconds_per_view: f64,
    /// Density samples per ray (the NeRF renderer counts them; 0 for the surface).
    samples_per_ray: f64,
    /// Light-decoder samples per ray of the hierarchical query (0 without it).
    coarse_samples_per_ray: f64,
}

/// `cargo xtask report`.
pub fn report(root: &Path, args: &[String]) -> Result<()> {
    let quick = args.iter().any(|a| a == "--quick");
    let seed = super::flag(args, "--seed").unwrap_or("7").to_string();
    let out = match super::flag(args, "--out") {
        Some(o) => root.join(o),
        None if quick => root.join("target/report-quick"),
        None => root.join("docs/report"),
    };
    let plan = Plan::new(quick);
    // The code is what the build below compiles: read the commit (and whether the tree
    // differs from it) now, not after the runs, when later edits would be counted.
    let mut commit =
        super::output(root, "git", &["rev-parse", "--short", "HEAD"]).unwrap_or_default().trim().to_string();
    let dirty =
        super::output(root, "git", &["status", "--porcelain", "--", "crates", "xtask", "Cargo.toml", "Cargo.lock"])
            .unwrap_or_default();
    if !dirty.trim().is_empty() {
        commit.push_str(" (with uncommitted changes)");
    }
    super::fetch_lpips(root, false)?;
    let profile: &[&str] = if quick { &[] } else { &["--release"] };
    let mut build = vec!["build", "-q", "-p", "selvedge"];
    build.extend_from_slice(profile);
    super::run(root, "cargo", &build)?;
    let bin = root.join(if quick { "target/debug/selvedge" } else { "target/release/selvedge" });
    let work = root.join(if quick { "target/report-quick-work" } else { "out/report-work" });
    if work.exists() {
        std::fs::remove_dir_all(&work).with_context(|| format!("clearing {}", work.display()))?;
    }
    std::fs::create_dir_all(&work)?;
    std::fs::create_dir_all(&out).with_context(|| format!("creating {}", out.display()))?;
    let mut r = Runner { bin, root: root.to_path_buf(), log: Vec::new() };
    let (res, train_views, test_views) =
        (plan.res.to_string(), plan.train_views.to_string(), plan.test_views.to_string());

    // The scene and the model.
    let scene = work.join("scene");
    let model = work.join("model.safetensors");
    let from = r.log.len();
    r.run(&[
        "scene",
        "--preset",
        "tapestry",
        "--out",
        s(&scene),
        "--res",
        &res,
        "--train-views",
        &train_views,
        "--test-views",
        &test_views,
        "--seed",
        &seed,
    ])?;
    let mut train_args = vec!["train", "--data", s(&scene), "--out", s(&model), "--seed", &seed, "--json"];
    train_args.extend(plan.train.iter().map(String::as_str));
    let train_text = r.run(&train_args)?;
    let setup_commands = r.commands_since(from);
    let train_lines: Vec<Value> = train_text.lines().filter_map(|l| serde_json::from_str(l).ok()).collect();
    let trained = train_lines.last().context("train printed no summary")?.clone();
    let holdout: Vec<(f64, u64, f64)> = train_lines
        .iter()
        .filter(|v| v["event"] == "holdout")
        .filter_map(|v| Some((v["seconds"].as_f64()?, v["step"].as_u64()?, v["psnr_db"].as_f64()?)))
        .collect();
    // Speed against error: the NeRF and the bakes on the test views.
    let from = r.log.len();
    let mut speed: Vec<(String, Scores, Option<f64>)> = Vec::new();
    let nerf = render_scored(&mut r, &model, &scene, "test", &work.join("nerf_test"), &[])?;
    speed.push(("NeRF (CPU)".into(), nerf, None));
    let mut default_sheet = None;
    for (k, (label, texels, sh)) in plan.bakes.iter().enumerate() {
        let sheet = work.join(format!("sheet_{k}.safetensors"));
        let sh = sh.to_string();
        let mut args = vec!["bake", "--model", s(&model), "--data", s(&scene), "--out", s(&sheet), "--sh-degree", &sh];
        let t = texels.map(|t| t.to_string());
        if let Some(t) = &t {
            args.extend(["--texels-per-m", t.as_str()]);
        }
        args.push("--json");
        let bake = r.json(&args)?;
        let scores = render_scored(
            &mut r,
            &model,
            &scene,
            "test",
            &work.join(format!("surface_test_{k}")),
            &["--renderer", "surface", "--surface", s(&sheet)],
        )?;
        speed.push((
            format!("surface, {label} ({} B)", num(&bake, "/bytes")? as u64),
            scores,
            Some(num(&bake, "/seconds")?),
        ));
        if k == 0 {
            default_sheet = Some(sheet);
        }
    }
    for n in &plan.samples {
        let n = n.to_string();
        let dir = work.join(format!("nerf_samples_{n}"));
        let scores = render_scored(&mut r, &model, &scene, "test", &dir, &["--steps-per-diagonal", &n])?;
        speed.push((format!("NeRF, {n} steps/diagonal"), scores, None));
    }
    let speed_commands = r.commands_since(from);
    let sheet = default_sheet.context("no bake")?;

    // Model size: smaller tables, fewer levels, a coarser occupancy grid, each variant
    // trained on the same budget from the same seed.
    let from = r.log.len();
    let mut sizes: Vec<SizeRow> = Vec::new();
    for (k, (label, extra)) in plan.sizes.iter().enumerate() {
        let m = work.join(format!("size_{k}.safetensors"));
        let mut args = vec!["train", "--data", s(&scene), "--out", s(&m), "--seed", &seed, "--json"];
        args.extend(plan.size_train.iter().map(String::as_str));
        args.extend(extra.iter().copied());
        let text = r.run(&args)?;
        let summary = text
            .lines()
            .rev()
            .find_map(|l| serde_json::from_str::<Value>(l).ok())
            .context("train printed no summary")?;
        let scores = render_scored(&mut r, &m, &scene, "test", &work.join(format!("size_test_{k}")), &[])?;
        let bytes = std::fs::metadata(&m).with_context(|| format!("{}", m.display()))?.len();
        sizes.push(SizeRow { label, parameters: num(&summary, "/parameters")?, bytes, scores });
    }
    let size_commands = r.commands_since(from);

    // The hierarchical query on every model trained above.
    let from = r.log.len();
    let mut query_models = vec![(format!("default, {}", plan.train.join(" ")), model.clone(), nerf, true)];
    // The quick report keeps its time for the held-out set: the default model only.
    for (k, row) in sizes.iter().enumerate().filter(|_| !quick) {
        let m = work.join(format!("size_{k}.safetensors"));
        query_models.push((format!("{}, {}", row.label, plan.size_train.join(" ")), m, row.scores, false));
    }
    let query_rows = hierarchical::measure(&mut r, &work, &scene, &query_models)?;
    let query_commands = r.commands_since(from);
    let held = heldout::measure(&mut r, root, &work, &plan.heldout_train, &plan.heldout_bake, &seed)?;

    // Deformation fidelity: a touch and three winds, against the generator's exact truth.
    let from = r.log.len();
    let scene_toml = scene.join("scene.toml");
    // The solver is linear: a 1 N press, then the force that presses 6 cm deep (the demo's).
    let touch_load = work.join("touch.toml");
    let touch_field = work.join("touch.csv");
    let mut force = 1.0;
    let mut solved = Value::Null;
    for _ in 0..2 {
        let load = format!("[[point]]\nat_m = [0.45, 0.55]\nforce_n = [0.0, 0.0, {}]\nradius_m = 0.01\n", -force);
        std::fs::write(&touch_load, load)?;
        solved = r.json(&[
            "physics",
            "solve",
            "--scene",
            s(&scene_toml),
            "--load",
            s(&touch_load),
            "--out",
            s(&touch_field),
            "--json",
        ])?;
        force *= TOUCH_DEPTH_M / num(&solved, "/max_abs_u_n_m")?;
    }
    let touch_label = format!("touch ({:.0} mN)", 1e3 * force);
    let mut conditions = vec![(touch_label, touch_field, num(&solved, "/max_abs_u_n_m")?)];
    for level in ["low", "medium", "high"] {
        let dir = work.join(format!("wind_{level}"));
        let frames = simulate(&mut r, &scene_toml, level, None, &plan, &seed, &dir)?;
        let (file, peak) = frames
            .iter()
            .filter_map(|f| Some((f["file"].as_str()?.to_string(), f["max_abs_u_n_m"].as_f64()?)))
            .max_by(|a, b| a.1.total_cmp(&b.1))
            .context("index.json frames are empty")?;
        conditions.push((format!("wind {level}"), dir.join(file), peak));
    }
    let mut fidelity = Vec::new();
    for (k, (label, field, peak)) in conditions.iter().enumerate() {
        let data = work.join(format!("deformed_{k}"));
        r.run(&[
            "scene",
            "--preset",
            "tapestry",
            "--out",
            s(&data),
            "--res",
            &res,
            "--train-views",
            "0",
            "--test-views",
            &test_views,
            "--seed",
            &seed,
            "--displacement",
            s(field),
        ])?;
        let d = ["--displacement", s(field)];
        let nerf = render_scored(&mut r, &model, &data, "deformed_test", &work.join(format!("def_nerf_{k}")), &d)?;
        let surf_args = ["--displacement", s(field), "--renderer", "surface", "--surface", s(&sheet)];
        let surf =
            render_scored(&mut r, &model, &data, "deformed_test", &work.join(format!("def_surf_{k}")), &surf_args)?;
        let naive_args = ["--displacement", s(field), "--naive-warp"];
        let naive =
            render_scored(&mut r, &model, &data, "deformed_test", &work.join(format!("def_naive_{k}")), &naive_args)?;
        fidelity.push(Fidelity { label: label.clone(), peak: *peak, nerf, surface: surf, naive });
    }
    let fidelity_commands = r.commands_since(from);

    // Latency on the bundled visit, lock-step, on the CPU renderers.
    let from = r.log.len();
    let visit = root.join("tests/fixtures/station");
    let (hid, serial) = (visit.join("press-drag-pinch.hid"), visit.join("tilt.serial"));
    let size = plan.station_size.to_string();
    let mut latency = Vec::new();
    for renderer in ["nerf-cpu", "surface-cpu"] {
        let mut args = vec![
            "station",
            "--model",
            s(&model),
            "--data",
            s(&scene),
            "--size",
            &size,
            "--renderer",
            renderer,
            "--replay",
            s(&hid),
            s(&serial),
            "--headless",
            "--json",
        ];
        if renderer.starts_with("surface") {
            args.extend(["--surface", s(&sheet)]);
        } else if quick {
            // The NeRF on the CPU is half a second a frame even at 48²: CI's check needs
            // the first second of the visit only.
            args.extend(["--frames", "30"]);
        }
        latency.push((renderer, r.json(&args)?));
    }
    let latency_commands = r.commands_since(from);

    // Deployment modes: the station local and live, then a render server with a thin
    // client over loopback, a LAN-like and a cloud-like link.
    let from = r.log.len();
    let station: Vec<&str> = vec![
        "station",
        "--model",
        s(&model),
        "--data",
        s(&scene),
        "--size",
        &size,
        "--renderer",
        "surface-cpu",
        "--surface",
        s(&sheet),
    ];
    let deployments = deployment(&mut r, &station, &hid, &serial, &seed)?;
    let deployment_commands = r.commands_since(from);

    // Physics speed against error: the static solve's mesh and the simulation's modes.
    let from = r.log.len();
    let mut mesh_rows = Vec::new();
    for m in &plan.meshes {
        let m = m.to_string();
        let field = work.join(format!("mesh_{m}.csv"));
        let v = r.json(&[
            "physics",
            "solve",
            "--scene",
            s(&scene_toml),
            "--load",
            s(&touch_load),
            "--mesh",
            &m,
            "--out",
            s(&field),
            "--json",
        ])?;
        mesh_rows.push((m, num(&v, "/seconds")?, num(&v, "/max_abs_u_n_m")?, num(&v, "/dofs")? as u64));
    }
    let mut mode_rows = Vec::new();
    for k in &plan.modes {
        let k = k.to_string();
        let modes = r.json(&["physics", "modes", "--scene", s(&scene_toml), "--count", &k, "--json"])?;
        let dir = work.join(format!("modes_{k}"));
        let peaks: Vec<f64> = simulate(&mut r, &scene_toml, "high", Some(&k), &plan, &seed, &dir)?
            .iter()
            .filter_map(|f| f["max_abs_u_n_m"].as_f64())
            .collect();
        mode_rows.push((k, num(&modes, "/seconds")?, peaks));
    }
    let (steps, checkpoints) = (plan.network_steps.0.to_string(), plan.network_steps.1.to_string());
    let network = r.json(&[
        "physics",
        "network",
        "--scene",
        s(&scene_toml),
        "--load",
        s(&touch_load),
        "--steps",
        &steps,
        "--checkpoints",
        &checkpoints,
        "--seed",
        &seed,
        "--json",
    ])?;
    let physics_commands = r.commands_since(from);

    // The report.
    let machine = machine();
    let date = super::output(root, "date", &["-u", "+%Y-%m-%d %H:%M UTC"]).unwrap_or_default();
    let mut md = String::new();
    writeln!(md, "# Selvedge evaluation report{}\n", if quick { " (quick)" } else { "" })?;
    writeln!(
        md,
        "Made by `cargo xtask report{}` (seed {seed}) at commit {} on {}: {machine}. Every figure names \
         the commands that made it; they run in this order from a clean folder.\n",
        if quick { " --quick" } else { "" },
        commit,
        date.trim()
    )?;
    let high = fidelity.iter().find(|f| f.label == "wind high").context("no high wind")?;
    let (e2e_nerf, e2e) = (&latency[0].1["latency_ms"]["end_to_end"], &latency[1].1["latency_ms"]["end_to_end"]);
    writeln!(md, "## Headline, next to the paper's\n")?;
    writeln!(md, "| | paper | Selvedge (this run) |\n|---|---|---|")?;
    writeln!(
        md,
        "| high wind: LPIPS / SSIM | 0.31 / 0.75 | {:.3} / {:.3} (NeRF), {:.3} / {:.3} (baked surface) |",
        high.nerf.lpips, high.nerf.ssim, high.surface.lpips, high.surface.ssim
    )?;
    writeln!(
        md,
        "| parameters, peak memory (training) | 39.2 M, 6.8 GB | {:.2} M, {:.0} MiB |",
        num(&trained, "/parameters")? / 1e6,
        trained["peak_rss_mib"].as_f64().unwrap_or(f64::NAN)
    )?;
    writeln!(
        md,
        "| local end-to-end latency (touch → frame) | 36.5 ms | {:.1} ms mean, {:.1} ms p99 baked surface; {:.1} ms NeRF (CPU, {size}², lock-step replay) |",
        num(e2e, "/mean")?,
        num(e2e, "/p99")?,
        num(e2e_nerf, "/mean")?
    )?;
    let surface_frame = speed[1].1.seconds_per_view * 1e3;
    writeln!(
        md,
        "| frame time, {res}² view | 41.9 ± 9.8 ms (23.9 FPS, 512², dynamic scaling, GPU) | {:.1} ms NeRF, {:.1} ms baked surface (CPU reference) |",
        nerf.seconds_per_view * 1e3,
        surface_frame
    )?;
    let e2e_of = |name: &str| {
        deployments
            .iter()
            .find(|d| d.name == name)
            .and_then(|d| d.report.as_ref())
            .map(|v| v["end_to_end_ms"]["mean"].as_f64())
    };
    if let (Some(Some(lan)), Some(Some(cloud))) = (e2e_of(link::LAN.name), e2e_of(link::CLOUD.name)) {
        writeln!(
            md,
            "| end-to-end latency, LAN → cloud | 36.5 → 123.7 ms | {lan:.1} → {cloud:.1} ms mean (render server + thin client, baked surface on the CPU, {size}²) |"
        )?;
    }
    writeln!(md, "\nThe paper's figures come from its GPU testbed; this run's from the machine above.\n")?;

    writeln!(md, "## Deformation fidelity (paper Fig. 3)\n")?;
    writeln!(
        md,
        "Test views of the fabric deformed, against the generator's exact ground truth of the same field: \
         Selvedge's NeRF (the canonical map with rotated view directions and shading at the deformed normal), \
         its baked surface, and the naive-warp baseline (our implementation: the same map, world view \
         directions and rest shading; `render --naive-warp`).\n"
    )?;
    writeln!(
        md,
        "| condition | peak \\|u_n\\| | NeRF PSNR / SSIM / LPIPS | baked surface | naive warp (baseline) |\n|---|---|---|---|---|"
    )?;
    let cell = |s: &Scores| format!("{:.2} dB / {:.4} / {:.4}", s.psnr, s.ssim, s.lpips);
    for f in &fidelity {
        writeln!(
            md,
            "| {} | {:.1} mm | {} | {} | {} |",
            f.label,
            f.peak * 1e3,
            cell(&f.nerf),
            cell(&f.surface),
            cell(&f.naive)
        )?;
    }
    plot_fidelity(&out.join("fidelity.svg"), &fidelity)?;
    writeln!(md, "\n![deformation fidelity](fidelity.svg)\n\n{fidelity_commands}")?;

    writeln!(md, "## Speed against error (paper Fig. 2, §e)\n")?;
    writeln!(md, "Rest test views, {res}², one CPU renderer each (seconds per view as `render --json` times it).\n")?;
    writeln!(md, "| renderer | ms per view | PSNR | SSIM | LPIPS | bake s |\n|---|---|---|---|---|---|")?;
    for (label, sc, bake) in &speed {
        let bake = bake.map(|b| format!("{b:.1}")).unwrap_or_else(|| "—".into());
        writeln!(
            md,
            "| {label} | {:.1} | {:.2} | {:.4} | {:.4} | {bake} |",
            sc.seconds_per_view * 1e3,
            sc.psnr,
            sc.ssim,
            sc.lpips
        )?;
    }
    plot_speed(&out.join("speed_vs_error.svg"), &speed)?;
    writeln!(md, "\n![speed against error](speed_vs_error.svg)\n\n{speed_commands}")?;
    write_sizes(&mut md, &sizes, &plan.size_train.join(" "), &out)?;
    writeln!(md, "\n{size_commands}")?;
    hierarchical::write(&mut md, &query_rows, plan.res, &query_commands)?;
    heldout::write(&mut md, &held)?;

    writeln!(md, "## Resources (paper Table 1)\n")?;
    let reached = holdout.iter().find(|h| h.2 >= plan.psnr_threshold_db);
    writeln!(md, "| | |\n|---|---|")?;
    writeln!(md, "| parameters | {} |", num(&trained, "/parameters")? as u64)?;
    writeln!(
        md,
        "| peak resident memory (training process, VmHWM) | {:.0} MiB |",
        trained["peak_rss_mib"].as_f64().unwrap_or(f64::NAN)
    )?;
    writeln!(
        md,
        "| training steps, seconds | {}, {:.1} s |",
        num(&trained, "/steps")? as u64,
        num(&trained, "/seconds")?
    )?;
    writeln!(md, "| samples per second (training) | {:.2} M |", num(&trained, "/samples_per_second")? / 1e6)?;
    match reached {
        Some((secs, step, p)) => writeln!(
            md,
            "| held-out PSNR ≥ {} dB first reached | step {step}, {secs:.1} s ({p:.2} dB) |",
            plan.psnr_threshold_db
        )?,
        None => writeln!(md, "| held-out PSNR ≥ {} dB | not reached in this budget |", plan.psnr_threshold_db)?,
    }
    // No PMU is exposed to this machine (/sys/bus/event_source/devices has no cpu), so
    // the traffic is an estimate from what each sample must touch.
    let (levels, features) = grid_shape(&model)?;
    let per_sample = levels * 8.0 * features * 4.0;
    let train_gb_s = 2.0 * per_sample * num(&trained, "/samples_per_second")? / 1e9;
    let pixels = f64::from(plan.res).powi(2);
    let render_gb_s = per_sample * nerf.samples_per_ray * pixels / nerf.seconds_per_view.max(1e-9) / 1e9;
    writeln!(
        md,
        "| memory traffic (**estimate**: this machine exposes no hardware counter) | training {train_gb_s:.2} GB/s, \
         rendering {render_gb_s:.2} GB/s of hash-table traffic: {levels} levels × 8 corners × {features} features × 4 B \
         = {per_sample} B per sample, read forward and written back as a gradient in training, read once per sample in \
         rendering ({:.1} samples per ray over {res}² rays per view); the MLP's weights stay in cache and are not counted |\n\n{setup_commands}",
        nerf.samples_per_ray
    )?;

    writeln!(md, "## Physics: speed against error (§e)\n")?;
    writeln!(
        md,
        "The touch's static solve on coarser meshes against the finest (the error of its peak |u_n|), and \
         the high-wind simulation with fewer modes against the most (the RMS over frames of the difference \
         in peak |u_n|, relative to the largest peak); time is the solve's, and the modal precompute's.\n"
    )?;
    let (ref_peak, ref_modes) =
        (mesh_rows.last().map(|r| r.2).context("no mesh")?, mode_rows.last().map(|r| r.2.clone()).context("no modes")?);
    writeln!(md, "| mesh | unknowns | solve s | peak \\|u_n\\| | error of the peak |\n|---|---|---|---|---|")?;
    let mut mesh_pts = Vec::new();
    for (m, secs, peak, dofs) in &mesh_rows {
        let err = (peak - ref_peak).abs() / ref_peak.abs().max(1e-12);
        writeln!(md, "| {m} | {dofs} | {secs:.3} | {:.2} mm | {:.2} % |", peak * 1e3, 100.0 * err)?;
        mesh_pts.push((m.clone(), *secs, err));
    }
    let largest = ref_modes.iter().copied().fold(1e-12, f64::max);
    writeln!(md, "\n| modes | precompute s | RMS peak error (of the largest peak) |\n|---|---|---|")?;
    let mut mode_pts = Vec::new();
    for (k, secs, peaks) in &mode_rows {
        let n = peaks.len().min(ref_modes.len()).max(1);
        let rms = (peaks.iter().zip(&ref_modes).map(|(a, b)| (a - b).powi(2)).sum::<f64>() / n as f64).sqrt() / largest;
        writeln!(md, "| {k} | {secs:.3} | {:.2} % |", 100.0 * rms)?;
        mode_pts.push((k.clone(), *secs, rms));
    }
    writeln!(
        md,
        "\nThe deformation network (the paper's path, `deformation = \"network\"` in the station) trained for the same touch \
         from the mechanics alone, against the solver's field (relative L2 of u_n on a 61² grid); the solver's own solve \
         took {:.3} s ({} unknowns), the network has {} parameters.\n",
        num(&network, "/solver_seconds")?,
        num(&network, "/solver_equations")? as u64,
        num(&network, "/parameters")? as u64
    )?;
    writeln!(md, "| network steps | training s | relative L2 of u_n |\n|---|---|---|")?;
    let mut network_pts = Vec::new();
    for p in network["curve"].as_array().context("physics network printed no curve")? {
        let (steps, secs, err) = (num(p, "/steps")?, num(p, "/seconds")?, num(p, "/relative_l2")?);
        writeln!(md, "| {steps} | {secs:.2} | {:.2} % |", 100.0 * err)?;
        network_pts.push((format!("{steps} steps"), secs, err));
    }
    plot_physics(&out.join("physics_speed_vs_error.svg"), &mesh_pts, &mode_pts, &network_pts)?;
    writeln!(md, "\n![physics speed against error](physics_speed_vs_error.svg)\n\n{physics_commands}")?;

    writeln!(md, "## End-to-end latency (paper Fig. 4)\n")?;
    writeln!(
        md,
        "The bundled visit (press, drag, pinch on a FlatFrog touchscreen, a WitMotion tilt), replayed lock-step at {size}²{}.\n",
        if quick { " (the NeRF for its first 30 frames)" } else { "" }
    )?;
    writeln!(md, "| renderer | frames | end to end mean / p50 / p99 ms | render mean ms | physics mean ms |\n|---|---|---|---|---|")?;
    for (renderer, v) in &latency {
        let l = &v["latency_ms"];
        writeln!(
            md,
            "| {renderer} | {} | {:.1} / {:.1} / {:.1} | {:.1} | {:.2} |",
            v["frames"],
            num(l, "/end_to_end/mean")?,
            num(l, "/end_to_end/p50")?,
            num(l, "/end_to_end/p99")?,
            num(l, "/render/mean")?,
            num(l, "/physics/mean")?
        )?;
    }
    writeln!(md, "\n{latency_commands}")?;
    write_deployments(&mut md, &deployments, &size)?;
    writeln!(md, "\n{deployment_commands}")?;
    writeln!(
        md,
        "## Not in this report yet\n\nThe baselines vanilla NeRF and a Plenoxels-style grid and the \
         hierarchical coarse/fine query are not built yet (issue 16); the numerical hard cases are a test \
         suite (`crates/runtime/tests/hard_cases.rs`), run by CI."
    )?;
    let path = out.join("README.md");
    std::fs::write(&path, md).with_context(|| format!("writing {}", path.display()))?;
    eprintln!("report: {}", path.display());
    Ok(())
}

/// (levels, features per level) of a model, from its safetensors header's metadata.
fn grid_shape(model: &Path) -> Result<(f64, f64)> {
    use std::io::Read;
    let mut f = std::fs::File::open(model).with_context(|| format!("opening {}", model.display()))?;
    let mut len = [0u8; 8];
    f.read_exact(&mut len).with_context(|| format!("{}: no safetensors header", model.display()))?;
    let n = usize::try_from(u64::from_le_bytes(len)).context("header length")?;
    if n > 1 << 24 {
        bail!("{}: a safetensors header of {n} bytes", model.display());
    }
    let mut header = vec![0u8; n];
    f.read_exact(&mut header).with_context(|| format!("{}: truncated safetensors header", model.display()))?;
    let header: Value = serde_json::from_slice(&header).with_context(|| format!("{}: header", model.display()))?;
    let config = header["__metadata__"]["model_config"].as_str().context("no model_config in the metadata")?;
    let config: Value = serde_json::from_str(config).context("model_config")?;
    Ok((num(&config, "/grid/levels")?, num(&config, "/grid/features_per_level")?))
}

/// One variant of the model-size curve.
struct SizeRow {
    label: &'static str,
    parameters: f64,
    bytes: u64,
    scores: Scores,
}

/// The model-size table, its plot and what it says about the default.
fn write_sizes(md: &mut String, rows: &[SizeRow], budget: &str, out: &Path) -> Result<()> {
    writeln!(md, "## Model size: what the scene needs (§6)\n")?;
    writeln!(
        md,
        "Each variant trained `{budget}` from the same seed (shorter than the main model's budget, so the \
         sweep stays minutes) and scored on the rest test views; the physics mesh and mode counts are the \
         physics section's curves.\n"
    )?;
    writeln!(
        md,
        "| model | parameters | file MB | PSNR | SSIM | LPIPS | ms per view |\n|---|---|---|---|---|---|---|"
    )?;
    for r in rows {
        writeln!(
            md,
            "| {} | {:.2} M | {:.1} | {:.2} | {:.4} | {:.4} | {:.1} |",
            r.label,
            r.parameters / 1e6,
            r.bytes as f64 / 1e6,
            r.scores.psnr,
            r.scores.ssim,
            r.scores.lpips,
            r.scores.seconds_per_view * 1e3
        )?;
    }
    let default = rows.iter().find(|r| r.label == DEFAULT_SIZE).context("no default model in the size curve")?;
    let holding: Vec<&SizeRow> = rows
        .iter()
        .filter(|r| r.parameters < default.parameters && r.scores.psnr >= default.scores.psnr - 0.2)
        .collect();
    match holding.iter().min_by(|a, b| a.parameters.total_cmp(&b.parameters)) {
        Some(r) => writeln!(
            md,
            "\nSmallest within 0.2 dB of the default at this budget: **{}** ({:.2} M parameters, {:.2} dB vs {:.2}).",
            r.label,
            r.parameters / 1e6,
            r.scores.psnr,
            default.scores.psnr
        )?,
        None => writeln!(md, "\nNo smaller variant holds the default's PSNR within 0.2 dB at this budget.")?,
    }
    let points: Vec<(String, f64, f64)> =
        rows.iter().map(|r| (r.label.to_string(), r.parameters / 1e6, r.scores.psnr)).collect();
    plot_points(&out.join("model_size.svg"), "Model size: parameters vs PSNR", "parameters, M (log)", &points)?;
    writeln!(md, "\n![model size](model_size.svg)")?;
    Ok(())
}

/// What CI runs: `report --quick`, then the report checked for every section, the plots,
/// a command block per figure, finite LPIPS scores in the fidelity table and every
/// deployment mode measured (the emulated links need root, as CI has).
pub fn check_quick(root: &Path) -> Result<()> {
    report(root, &["--quick".to_string()])?;
    let dir = root.join("target/report-quick");
    let md = std::fs::read_to_string(dir.join("README.md")).context("report --quick wrote no README.md")?;
    for heading in [
        "## Headline",
        "## Deformation fidelity",
        "## Speed against error",
        "## Model size",
        "## Resources",
        "## Physics",
        "## End-to-end latency",
        "### Deployment modes",
        "## Hierarchical query",
        "## Held-out set from another renderer",
    ] {
        if !md.contains(heading) {
            bail!("report --quick: no section {heading:?}");
        }
    }
    if md.matches("```sh").count() < 9 {
        bail!("report --quick: a figure without its commands");
    }
    for svg in ["fidelity.svg", "speed_vs_error.svg", "physics_speed_vs_error.svg", "model_size.svg"] {
        let text = std::fs::read_to_string(dir.join(svg)).with_context(|| format!("report --quick: no {svg}"))?;
        if !text.starts_with("<svg") || text.len() < 2000 {
            bail!("report --quick: {svg} is not a plot ({} bytes)", text.len());
        }
    }
    for mode in ["| local |", "| thin client |", "| LAN-like |", "| cloud-like |"] {
        let row = md
            .lines()
            .find(|l| l.starts_with(mode))
            .with_context(|| format!("report --quick: no deployment row {mode:?}"))?;
        if row.contains("not measured") {
            bail!("report --quick: {row}");
        }
    }
    let held = ["| NeRF, rest |", "| baked surface, rest |", "| NeRF, pressed |", "| naive warp, pressed |"];
    if let Some(missing) = held.iter().find(|row| !md.contains(*row)) {
        bail!("report --quick: no held-out row {missing:?}");
    }
    let rows = md.lines().filter(|l| l.starts_with("| wind ") || l.starts_with("| touch ")).count();
    if rows != 4 || md.contains("NaN") {
        bail!("report --quick: the fidelity table has {rows} rows of 4, or a NaN");
    }
    eprintln!("report --quick: {} ({} bytes)", dir.display(), md.len());
    Ok(())
}

/// `physics simulate` in `wind` (with `modes` when given) for the plan's seconds and
/// frame rate into `dir`; its index.json's frames.
fn simulate(
    r: &mut Runner,
    scene_toml: &Path,
    wind: &str,
    modes: Option<&str>,
    plan: &Plan,
    seed: &str,
    dir: &Path,
) -> Result<Vec<Value>> {
    let (secs, fps) = (plan.wind_seconds.to_string(), plan.wind_fps.to_string());
    let mut args = vec!["physics", "simulate", "--scene", s(scene_toml), "--wind", wind];
    if let Some(k) = modes {
        args.extend(["--modes", k]);
    }
    args.extend(["--seconds", &secs, "--fps", &fps, "--seed", seed, "--out", s(dir)]);
    r.run(&args)?;
    let index: Value = serde_json::from_str(&std::fs::read_to_string(dir.join("index.json"))?)?;
    index["frames"].as_array().cloned().context("index.json has no frames")
}

/// `render` of a split, then `eval` of what it wrote.
fn render_scored(r: &mut Runner, model: &Path, data: &Path, split: &str, out: &Path, extra: &[&str]) -> Result<Scores> {
    let mut args = vec!["render", "--model", s(model), "--data", s(data), "--split", split, "--out", s(out), "--json"];
    args.extend_from_slice(extra);
    let render = r.json(&args)?;
    let eval = r.json(&["eval", "--data", s(data), "--split", split, "--pred", s(out), "--json"])?;
    Ok(Scores {
        psnr: num(&eval, "/psnr_db")?,
        ssim: num(&eval, "/ssim")?,
        lpips: num(&eval, "/lpips")?,
        seconds_per_view: num(&render, "/seconds_per_view")?,
        samples_per_ray: render["samples_per_ray"].as_f64().unwrap_or(0.0),
        coarse_samples_per_ray: render["coarse_samples_per_ray"].as_f64().unwrap_or(0.0),
    })
}

/// The CPU model and core count, from /proc/cpuinfo.
fn machine() -> String {
    let cpu = std::fs::read_to_string("/proc/cpuinfo")
        .ok()
        .and_then(|t| {
            t.lines()
                .find(|l| l.starts_with("model name"))
                .map(|l| l.split(':').nth(1).unwrap_or("").trim().to_string())
        })
        .unwrap_or_else(|| "unknown CPU".into());
    let cores = std::thread::available_parallelism().map(|n| n.get()).unwrap_or(0);
    format!("{cpu}, {cores} cores")
}
