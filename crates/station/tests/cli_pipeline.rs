//! The README's main job in miniature, through the real binary: generate a tiny tapestry,
//! train, render the test split, evaluate, and check the JSON contracts of DESIGN §8.

use std::path::Path;
use std::process::Command;

fn selvedge(args: &[&str]) -> String {
    let out = Command::new(env!("CARGO_BIN_EXE_selvedge")).args(args).output().expect("run selvedge");
    assert!(out.status.success(), "selvedge {} failed:\n{}", args.join(" "), String::from_utf8_lossy(&out.stderr));
    String::from_utf8_lossy(&out.stdout).into_owned()
}

fn s(p: &Path) -> &str {
    p.to_str().expect("utf-8 path")
}

#[test]
fn scene_train_render_eval_meets_a_psnr_floor() {
    let dir = tempfile::tempdir().expect("tempdir");
    let scene = dir.path().join("scene");
    let model = dir.path().join("m.safetensors");
    let pred = dir.path().join("pred");
    selvedge(&[
        "scene",
        "--preset",
        "tapestry",
        "--out",
        s(&scene),
        "--res",
        "48",
        "--train-views",
        "16",
        "--test-views",
        "2",
    ]);
    let train = selvedge(&["train", "--data", s(&scene), "--out", s(&model), "--steps", "300", "--json"]);
    let summary: serde_json::Value =
        serde_json::from_str(train.lines().last().expect("summary line")).expect("summary is JSON");
    assert_eq!(summary["steps"], 300);
    assert!(summary["parameters"].as_u64().is_some_and(|p| p > 0 && p <= 8_000_000));
    selvedge(&["render", "--model", s(&model), "--data", s(&scene), "--split", "test", "--out", s(&pred)]);
    assert!(pred.join("r_000.png").is_file() && pred.join("r_001.png").is_file());
    let eval: serde_json::Value = serde_json::from_str(&selvedge(&[
        "eval",
        "--data",
        s(&scene),
        "--split",
        "test",
        "--pred",
        s(&pred),
        "--json",
    ]))
    .expect("eval JSON");
    let psnr = eval["psnr_db"].as_f64().expect("psnr_db");
    let ssim = eval["ssim"].as_f64().expect("ssim");
    assert_eq!(eval["views"].as_array().map(Vec::len), Some(2));
    assert!(psnr >= 22.0, "test PSNR {psnr:.2} dB below the 22 dB floor after 300 steps");
    assert!(ssim >= 0.6, "test SSIM {ssim:.3}");
}

#[test]
fn bad_input_is_a_clear_error() {
    let dir = tempfile::tempdir().expect("tempdir");
    let fake = dir.path().join("fake.safetensors");
    std::fs::write(&fake, b"definitely not a model").expect("write");
    let out = Command::new(env!("CARGO_BIN_EXE_selvedge"))
        .args(["render", "--model", s(&fake), "--data", s(dir.path()), "--out", s(&dir.path().join("o"))])
        .output()
        .expect("run");
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("fake.safetensors"), "error should name the file: {err}");
    let out = Command::new(env!("CARGO_BIN_EXE_selvedge"))
        .args(["train", "--data", s(dir.path()), "--out", s(&fake), "--steps", "1"])
        .output()
        .expect("run");
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("transforms"), "error should say which dataset file is missing: {err}");
}

#[test]
fn one_euro_filter_streams_csv() {
    let input = "timestamp_s,value\n0,1.0\n0.01,1.5\n0.02,0.5\n";
    let mut child = Command::new(env!("CARGO_BIN_EXE_selvedge"))
        .args(["filter", "one-euro", "--mincutoff", "1", "--beta", "0.1", "--dcutoff", "1", "--freq", "100"])
        .stdin(std::process::Stdio::piped())
        .stdout(std::process::Stdio::piped())
        .spawn()
        .expect("spawn");
    use std::io::Write;
    child.stdin.take().expect("stdin").write_all(input.as_bytes()).expect("write");
    let out = child.wait_with_output().expect("wait");
    assert!(out.status.success());
    let text = String::from_utf8_lossy(&out.stdout);
    let lines: Vec<&str> = text.lines().collect();
    assert_eq!(lines[0], "timestamp_s,value,filtered");
    assert_eq!(lines.len(), 4);
    // The first sample passes through; later ones are smoothed towards the past.
    assert!(lines[1].ends_with(",1"), "{}", lines[1]);
    let second: f64 = lines[2].rsplit(',').next().and_then(|v| v.parse().ok()).expect("number");
    assert!(second > 1.0 && second < 1.5, "{second}");
}

/// `eval --gt DIR --pred DIR` on the shared metric pairs (`NAME_a.png` as ground truth,
/// `NAME_b.png` as prediction, copied under one name into two folders) gives
/// scikit-image's PSNR to 0.01 dB and SSIM to 1e-4 and the reference LPIPS to 0.005 for
/// every pair, per view in the JSON (LPIPS weights from `cargo xtask fetch-lpips`).
#[test]
fn eval_of_two_folders_matches_the_reference_metrics() {
    let fixtures = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../../shared/fixtures/metrics");
    let reference: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(fixtures.join("reference.json"))
            .unwrap_or_else(|e| panic!("{e} (the shared fixtures must sit beside the checkout)")),
    )
    .expect("reference JSON");
    let pairs = reference["pairs"].as_array().expect("pairs");
    let dir = tempfile::tempdir().expect("tempdir");
    let (gt, pred) = (dir.path().join("gt"), dir.path().join("pred"));
    std::fs::create_dir_all(&gt).expect("mkdir");
    std::fs::create_dir_all(&pred).expect("mkdir");
    for p in pairs {
        let name = p["name"].as_str().expect("name");
        for (key, folder) in [("a", &gt), ("b", &pred)] {
            let file = p[key].as_str().expect("file");
            std::fs::copy(fixtures.join(file), folder.join(format!("{name}.png"))).expect("copy");
        }
    }
    let out: serde_json::Value =
        serde_json::from_str(&selvedge(&["eval", "--gt", s(&gt), "--pred", s(&pred), "--json"])).expect("eval JSON");
    let views = out["views"].as_array().expect("views");
    assert_eq!(views.len(), pairs.len());
    for p in pairs {
        let name = p["name"].as_str().expect("name");
        let v = views.iter().find(|v| v["name"] == name).unwrap_or_else(|| panic!("no view {name} in {out}"));
        let (psnr, ssim) = (v["psnr_db"].as_f64().expect("psnr"), v["ssim"].as_f64().expect("ssim"));
        let want_ssim = p["ssim"].as_f64().expect("ssim");
        assert!((ssim - want_ssim).abs() < 1e-4, "{name}: SSIM {ssim} vs {want_ssim}");
        // Identical images (null in the reference) are capped at 100 dB in reports.
        let want_psnr = p["psnr_db"].as_f64().unwrap_or(100.0);
        assert!((psnr - want_psnr).abs() < 0.01, "{name}: PSNR {psnr} vs {want_psnr}");
        let (lpips, want_lpips) = (v["lpips"].as_f64().expect("lpips"), p["lpips_alex"].as_f64().expect("lpips"));
        assert!((lpips - want_lpips).abs() <= 0.005, "{name}: LPIPS {lpips} vs {want_lpips}");
    }
    let mean = views.iter().filter_map(|v| v["lpips"].as_f64()).sum::<f64>() / views.len() as f64;
    assert!(out["lpips"].as_f64().is_some_and(|l| (l - mean).abs() < 1e-12), "{out}");
    // Without weights, eval says how to get them; --no-lpips scores without them.
    let missing = Command::new(env!("CARGO_BIN_EXE_selvedge"))
        .args(["eval", "--gt", s(&gt), "--pred", s(&pred), "--lpips-weights", "/nonexistent/alex.safetensors"])
        .output()
        .expect("run selvedge");
    let err = String::from_utf8_lossy(&missing.stderr);
    assert!(
        !missing.status.success() && err.contains("cargo xtask fetch-lpips") && err.contains("--no-lpips"),
        "{err}"
    );
    let bare: serde_json::Value =
        serde_json::from_str(&selvedge(&["eval", "--gt", s(&gt), "--pred", s(&pred), "--no-lpips", "--json"]))
            .expect("eval JSON");
    assert!(bare["lpips"].is_null() && bare["views"][0]["lpips"].is_null(), "{bare}");
    // A ground truth without its prediction is an error naming the file.
    std::fs::remove_file(pred.join("blur.png")).expect("rm");
    let bad = Command::new(env!("CARGO_BIN_EXE_selvedge"))
        .args(["eval", "--gt", s(&gt), "--pred", s(&pred)])
        .output()
        .expect("run selvedge");
    let err = String::from_utf8_lossy(&bad.stderr);
    assert!(!bad.status.success() && err.contains("blur.png"), "{err}");
}
