//! The station through the real binary, lock-step from recordings: a small tapestry,
//! trained on its rest pose and mounted on a stretcher (all four edges pinned), pressed
//! by a recorded fingertip on a real large-format touchscreen's report layout (FlatFrog),
//! then the bundled visit (press, drag, pinch). Checks the press lands where an
//! independent ray–surface intersection says, the deepest dent is under it, the pinch
//! zooms by the gesture's factor, and two runs give the same frames bit for bit.

use std::path::{Path, PathBuf};
use std::process::Command;

use selvedge_types::scene::DisplacementField;

fn selvedge(args: &[&str]) -> String {
    let out = Command::new(env!("CARGO_BIN_EXE_selvedge")).args(args).output().expect("run selvedge");
    assert!(out.status.success(), "selvedge {} failed:\n{}", args.join(" "), String::from_utf8_lossy(&out.stderr));
    String::from_utf8_lossy(&out.stdout).into_owned()
}

fn s(p: &Path) -> &str {
    p.to_str().expect("utf-8 path")
}

fn fixture(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../tests/fixtures/station").join(name)
}

/// A 48² tapestry (12 training views), trained 200 steps, its scene.toml changed to a
/// stretched mount: every edge pinned, 20 N/m tension.
fn framed_tapestry(dir: &Path) -> (PathBuf, PathBuf) {
    let scene = dir.join("scene");
    let model = dir.join("model.safetensors");
    selvedge(&[
        "scene",
        "--preset",
        "tapestry",
        "--out",
        s(&scene),
        "--res",
        "48",
        "--train-views",
        "12",
        "--test-views",
        "2",
    ]);
    selvedge(&["train", "--data", s(&scene), "--out", s(&model), "--steps", "200", "--json"]);
    let path = scene.join("scene.toml");
    let text = std::fs::read_to_string(&path).expect("scene.toml");
    let framed = text
        .replace("s_min = \"free\"", "s_min = \"pinned\"")
        .replace("s_max = \"free\"", "s_max = \"pinned\"")
        .replace("t_min = \"free\"", "t_min = \"pinned\"")
        .replace("tension_n_m = [0.0, 0.0]", "tension_n_m = [20.0, 20.0]");
    assert_ne!(framed, text, "the generated scene.toml changed its layout");
    std::fs::write(&path, framed).expect("write scene.toml");
    (scene, model)
}

fn station(model: &Path, scene: &Path, size: &str, replay: &[&Path], extra: &[&str]) -> serde_json::Value {
    let mut args = vec!["station", "--model", s(model), "--data", s(scene), "--size", size, "--threads", "2"];
    args.extend(["--headless", "--json", "--replay"]);
    args.extend(replay.iter().map(|p| s(p)));
    args.extend(extra);
    serde_json::from_str(selvedge(&args).lines().last().expect("summary")).expect("JSON summary")
}

/// The material point where the ray through `screen` of test camera 0 meets the rest
/// mid-surface (the sheet plane moved by the rest offset along its normal): computed
/// here from transforms_test.json and rest_offset.csv alone, by marching and bisection.
fn independent_hit(scene: &Path, screen: [f64; 2]) -> [f64; 2] {
    let t: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(scene.join("transforms_test.json")).expect("transforms"))
            .expect("transforms JSON");
    let m = &t["frames"][0]["transform_matrix"];
    let e = |r: usize, c: usize| m[r][c].as_f64().expect("matrix entry");
    let w = 48.0;
    let f = 0.5 * w / (0.5 * t["camera_angle_x"].as_f64().expect("fov")).tan();
    let d_cam = [(screen[0] * w - 0.5 * w) / f, -(screen[1] * w - 0.5 * w) / f, -1.0];
    let d: Vec<f64> = (0..3).map(|r| (0..3).map(|c| e(r, c) * d_cam[c]).sum()).collect();
    let o = [e(0, 3), e(1, 3), e(2, 3)];
    let rest = DisplacementField::load(scene.join("rest_offset.csv")).expect("rest offset");
    // The tapestry's frame: origin (−0.5, −0.7, 0), s = x, t = y, n = z.
    let at = |l: f64| {
        let x = [o[0] + l * d[0], o[1] + l * d[1], o[2] + l * d[2]];
        let (si, ti) = (x[0] + 0.5, x[1] + 0.7);
        (x[2] - rest.sample(si, ti)[2], [si, ti])
    };
    let (mut a, mut step) = (0.0, 1e-3);
    let mut fa = at(a).0;
    loop {
        let b = a + step;
        let fb = at(b).0;
        if fa.signum() != fb.signum() {
            let (mut lo, mut hi) = (a, b);
            for _ in 0..60 {
                let mid = 0.5 * (lo + hi);
                if at(mid).0.signum() == fa.signum() {
                    lo = mid;
                } else {
                    hi = mid;
                }
            }
            return at(lo).1;
        }
        (a, fa) = (b, fb);
        assert!(a < 20.0, "the ray misses the sheet");
        step = 1e-3;
    }
}

fn distance(a: [f64; 2], b: &serde_json::Value) -> f64 {
    let b = [b[0].as_f64().expect("s"), b[1].as_f64().expect("t")];
    (a[0] - b[0]).hypot(a[1] - b[1])
}

#[test]
fn a_recorded_press_dents_the_fabric_under_the_finger_and_replays_bit_for_bit() {
    let dir = tempfile::tempdir().expect("tempdir");
    let (scene, model) = framed_tapestry(dir.path());
    // A 1 s press at 50 % tip pressure, in the touchscreen's own report layout (the
    // bundled recording's R: line is FlatFrog's descriptor).
    let script = dir.path().join("press.toml");
    std::fs::write(
        &script,
        "[options]\nseed = 3\nrate_hz = 120\ncontact_size = 0.01\n\n[[press]]\nat = [0.45, 0.55]\nstart_s = 0.1\nduration_s = 1.0\npressure = 0.5\n",
    )
    .expect("script");
    let press = dir.path().join("press.hid");
    selvedge(&[
        "mock",
        "gesture",
        "--descriptor",
        s(&fixture("press-drag-pinch.hid")),
        "--script",
        s(&script),
        "--out",
        s(&press),
    ]);
    let frames = dir.path().join("frames");
    let a = station(&model, &scene, "48", &[&press], &["--out", s(&frames)]);
    let b = station(&model, &scene, "48", &[&press], &[]);
    assert_eq!(a["frames_sha256"], b["frames_sha256"], "two replays of one recording differ");
    let n = a["frames"].as_u64().expect("frames");
    assert!(n >= 30, "{n} frames");
    assert!(frames.join(format!("frame_{:05}.png", n - 1)).is_file());
    for key in ["end_to_end", "perception", "interaction", "physics", "render"] {
        let p = &a["latency_ms"][key];
        for q in ["mean", "p50", "p99"] {
            assert!(p[q].as_f64().is_some_and(|v| v > 0.0), "latency_ms.{key}.{q}: {p}");
        }
    }
    assert!(a["fps"].as_f64().is_some_and(|v| v > 0.0));
    assert!(a["modes"]["burst"].as_u64().is_some_and(|v| v > 0), "a press is a burst: {}", a["modes"]);

    let touches = a["touches"].as_array().expect("touches");
    assert_eq!(touches.len(), 1, "{touches:?}");
    let screen = [touches[0]["screen"][0].as_f64().expect("x"), touches[0]["screen"][1].as_f64().expect("y")];
    assert!((screen[0] - 0.45).abs() < 0.01 && (screen[1] - 0.55).abs() < 0.01, "{screen:?}");
    let hit = &touches[0]["hit_material_m"];
    let want = independent_hit(&scene, screen);
    let off = distance(want, hit);
    assert!(off < 0.01, "press hit {hit} vs ray–surface intersection {want:?}: {off} m apart");
    let peak = &a["peak_displacement"];
    let u = peak["u_n_m"].as_f64().expect("u_n_m");
    assert!(u < -0.005, "the press pushes the fabric away from the viewer: u_n {u}");
    let off = distance(want, &peak["at_material_m"]);
    assert!(off < 0.02, "deepest point {peak} is {off} m from the press at {want:?}");

    // The baked surface (baked at start from the model): the same press dents the same
    // place, on the CPU reference and on wgpu's render pipeline.
    for renderer in ["surface-cpu", "surface"] {
        let surf = station(&model, &scene, "48", &[&press], &["--renderer", renderer]);
        let device = surf["render_device"].as_str().unwrap_or("");
        assert!(device.starts_with("surface"), "{renderer}: render_device {device}");
        assert_eq!(surf["frames"], a["frames"], "{renderer}: frames");
        assert_eq!(surf["touches"][0]["hit_material_m"], a["touches"][0]["hit_material_m"], "{renderer}: the hit");
        let off = distance(want, &surf["peak_displacement"]["at_material_m"]);
        assert!(off < 0.02, "{renderer}: deepest point {} is {off} m from the press", surf["peak_displacement"]);
    }

    // The network path: the same press through the deformation network (trained at
    // start-up, one local update when the finger lands) dents the fabric under it too.
    let config = dir.path().join("network.toml");
    std::fs::write(
        &config,
        "[physics]\ndeformation = \"network\"\n[physics.network]\npretrain_steps = 150\npretrain_batch = 256\n\
         [physics.network.update]\nsteps = 16\n",
    )
    .expect("config");
    let net = station(&model, &scene, "24", &[&press], &["--config", s(&config)]);
    let updates = net["network"]["updates"].as_u64().expect("network.updates");
    assert!(updates >= 1, "{}", net["network"]);
    let peak = &net["peak_displacement"];
    assert!(peak["u_n_m"].as_f64().is_some_and(|u| u < -0.003), "network path: {peak}");
    let off = distance(want, &peak["at_material_m"]);
    assert!(off < 0.05, "network path: deepest point {peak} is {off} m from the press at {want:?}");

    // The bundled visit: the pinch zooms by its factor (radius 0.1 → 0.2: 2×), its fingers
    // press nothing, and the press and the drag land on the fabric.
    let visit = station(&model, &scene, "24", &[&fixture("press-drag-pinch.hid")], &[]);
    let zoom = visit["camera"]["zoom"].as_f64().expect("zoom");
    assert!((zoom - 2.0).abs() < 0.06, "pinch 0.1 → 0.2 zoomed {zoom}×");
    let t = visit["touches"].as_array().expect("touches");
    assert_eq!(t.len(), 4, "{t:?}");
    assert!(t[0]["hit_material_m"].is_array() && t[1]["hit_material_m"].is_array(), "{t:?}");
    assert!(t[2]["hit_material_m"].is_null() && t[3]["hit_material_m"].is_null(), "pinch fingers pressed: {t:?}");

    // The station window (under Xvfb): the press replayed in real time, 8 frames shown.
    let out = Command::new("xvfb-run")
        .args(["-a", "-s", "-screen 0 320x240x24", env!("CARGO_BIN_EXE_selvedge"), "station", "--model", s(&model)])
        .args(["--data", s(&scene), "--size", "24", "--frames", "8", "--json", "--replay", s(&press)])
        .output()
        .expect("xvfb-run is needed for the window test (apt-get install xvfb xauth)");
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "the station window failed:\n{stderr}");
    let summary: serde_json::Value =
        serde_json::from_str(String::from_utf8_lossy(&out.stdout).lines().last().expect("summary")).expect("JSON");
    assert_eq!(summary["frames"], 8, "{summary}");
    let line =
        stderr.lines().find(|l| l.starts_with("window: ")).unwrap_or_else(|| panic!("no window report:\n{stderr}"));
    let received: u64 = line["window: ".len()..].split(' ').next().and_then(|n| n.parse().ok()).expect("count");
    assert_eq!(received, 8, "{line}");
    assert!(!line.contains(" 0 presented"), "{line}");
}
