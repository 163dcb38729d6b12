//! `cargo xtask`: the project's automation.
//!
//! - `cargo xtask ci`: what CI runs — format check, clippy with warnings as errors, the
//!   layering rules of DESIGN §1, and the whole test suite.
//! - `cargo xtask bench nerf [--seconds S]`: the NeRF benchmark (training throughput and
//!   the time → PSNR/SSIM curve, render time at 512², parameters, peak memory) on the
//!   built-in tapestry, printed as Markdown for docs/benchmarks.md.
//! - `cargo xtask bench physics [--network-steps N]`: sheet solver, modes, modal step,
//!   displacement evaluation and the deformation network against the solver.
//! - `cargo xtask bench deform [--seconds S]`: a trained tapestry rendered deformed
//!   against the generator's ground truth.
//! - `cargo xtask bench display [--seconds S | --model M --data D] [--gpu-frames K]`: CPU
//!   and wgpu frame times at 512² with the GPU's PSNR against the CPU, then the ray cache
//!   (press, orbit, pinch zoom) and the static / dynamic-scaling frame times on both.
//! - `cargo xtask bench perception`: the 1 kHz perception pipeline with ten contacts —
//!   CPU share, per-tick cost, real-time lateness, position and attitude error.

mod bench_deform;
mod bench_display;
mod bench_perception;
mod bench_physics;

use anyhow::{bail, Context, Result};
use std::path::{Path, PathBuf};
use std::process::Command;

fn main() -> Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let root = workspace_root()?;
    match args.first().map(String::as_str) {
        Some("ci") => ci(&root),
        Some("bench") => match args.get(1).map(String::as_str) {
            Some("nerf") => bench_nerf(&root, &args[2..]),
            Some("deform") => bench_deform::bench_deform(&root, &args[2..]),
            Some("physics") => bench_physics::bench_physics(&root, &args[2..]),
            Some("perception") => bench_perception::bench_perception(&root),
            Some("display") => bench_display::bench_display(&root, &args[2..]),
            other => bail!("unknown benchmark {other:?}; available: nerf, deform, physics, perception, display"),
        },
        Some("layering") => layering(&root),
        _ => {
            eprintln!("usage: cargo xtask <ci | layering | bench nerf|deform|physics|perception|display [options]>");
            std::process::exit(2);
        }
    }
}

fn workspace_root() -> Result<PathBuf> {
    let manifest = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    manifest.parent().map(Path::to_path_buf).context("xtask must live one level below the workspace root")
}

fn run(root: &Path, program: &str, args: &[&str]) -> Result<()> {
    eprintln!("$ {program} {}", args.join(" "));
    let status = Command::new(program)
        .args(args)
        .current_dir(root)
        .status()
        .with_context(|| format!("could not start {program}"))?;
    if !status.success() {
        bail!("`{program} {}` failed ({status})", args.join(" "));
    }
    Ok(())
}

fn output(root: &Path, program: &str, args: &[&str]) -> Result<String> {
    let out = Command::new(program)
        .args(args)
        .current_dir(root)
        .output()
        .with_context(|| format!("could not start {program}"))?;
    if !out.status.success() {
        bail!("`{program} {}` failed: {}", args.join(" "), String::from_utf8_lossy(&out.stderr));
    }
    Ok(String::from_utf8_lossy(&out.stdout).into_owned())
}

fn ci(root: &Path) -> Result<()> {
    run(root, "cargo", &["fmt", "--all", "--", "--check"])?;
    run(root, "cargo", &["clippy", "--workspace", "--all-targets", "--", "-D", "warnings"])?;
    layering(root)?;
    run(root, "cargo", &["test", "--workspace", "--all-targets"])?;
    run(root, "cargo", &["test", "--workspace", "--doc"])?;
    Ok(())
}

/// DESIGN §1's dependency rules, checked on the real dependency graph.
fn layering(root: &Path) -> Result<()> {
    let rules: [(&str, &[&str]); 5] = [
        (
            "selvedge-types",
            &["selvedge-core", "selvedge-perception", "selvedge-display", "selvedge-mock", "selvedge-synth"],
        ),
        ("selvedge-core", &["selvedge-perception", "selvedge-display", "selvedge-mock", "selvedge-synth"]),
        ("selvedge-perception", &["selvedge-core", "selvedge-display", "selvedge-synth"]),
        ("selvedge-display", &["selvedge-perception", "selvedge-mock"]),
        ("selvedge-mock", &["selvedge-core", "selvedge-display"]),
    ];
    for (krate, banned) in rules {
        let tree =
            output(root, "cargo", &["tree", "-p", krate, "-e", "normal,build", "--prefix", "none", "--format", "{p}"])?;
        for line in tree.lines() {
            let name = line.split_whitespace().next().unwrap_or("");
            if banned.contains(&name) {
                bail!("layering: {krate} depends on {name}, which DESIGN §1 forbids");
            }
        }
    }
    eprintln!("layering: ok");
    Ok(())
}

fn flag<'a>(args: &'a [String], name: &str) -> Option<&'a str> {
    args.iter().position(|a| a == name).and_then(|i| args.get(i + 1)).map(String::as_str)
}

/// What every binary-driven benchmark starts with: the output folder (`--out`, else
/// `default_out`, relative to the workspace root; created) and the release `selvedge`
/// binary, built.
fn bench_setup(root: &Path, args: &[String], default_out: &str) -> Result<(PathBuf, String)> {
    let out = PathBuf::from(flag(args, "--out").unwrap_or(default_out));
    let out = if out.is_absolute() { out } else { root.join(out) };
    run(root, "cargo", &["build", "--release", "-p", "selvedge"])?;
    let bin = root.join("target/release/selvedge");
    let bin = bin.to_str().context("non-UTF-8 path")?.to_string();
    std::fs::create_dir_all(&out).with_context(|| format!("creating {}", out.display()))?;
    Ok((out, bin))
}

fn bench_nerf(root: &Path, args: &[String]) -> Result<()> {
    let seconds = flag(args, "--seconds").unwrap_or("600");
    let (out, bin) = bench_setup(root, args, "target/bench-nerf")?;
    let bin = bin.as_str();
    let p = |s: &str| out.join(s).to_string_lossy().into_owned();
    run(
        root,
        bin,
        &[
            "scene",
            "--preset",
            "tapestry",
            "--out",
            &p("scene"),
            "--res",
            "256",
            "--train-views",
            "60",
            "--test-views",
            "12",
            "--seed",
            "0",
        ],
    )?;
    run(
        root,
        bin,
        &[
            "scene",
            "--preset",
            "tapestry",
            "--out",
            &p("scene512"),
            "--res",
            "512",
            "--train-views",
            "0",
            "--test-views",
            "3",
            "--seed",
            "0",
        ],
    )?;
    let train = output(
        root,
        bin,
        &[
            "train",
            "--data",
            &p("scene"),
            "--out",
            &p("model.safetensors"),
            "--seconds",
            seconds,
            "--eval-every",
            "30",
            "--json",
        ],
    )?;
    println!("## training (stream of JSON lines)\n```\n{train}```");
    run(
        root,
        bin,
        &["render", "--model", &p("model.safetensors"), "--data", &p("scene"), "--split", "test", "--out", &p("pred")],
    )?;
    let eval = output(root, bin, &["eval", "--data", &p("scene"), "--split", "test", "--pred", &p("pred"), "--json"])?;
    println!("## eval 256² test views\n```\n{eval}```");
    let r512 = output(
        root,
        bin,
        &[
            "render",
            "--model",
            &p("model.safetensors"),
            "--data",
            &p("scene512"),
            "--split",
            "test",
            "--out",
            &p("pred512"),
            "--json",
        ],
    )?;
    println!("## render 512²\n```\n{r512}```");
    Ok(())
}
