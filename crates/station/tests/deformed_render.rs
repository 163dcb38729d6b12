//! Deformed rendering through the real binary: a small tapestry pressed 6 cm, trained on
//! the rest pose, rendered with `--displacement` and scored against the generator's exact
//! ground truth of the pressed sheet. Rendering the same views without the field must be
//! clearly worse where the press changed the picture, so the test shows that the
//! deformation is what matches.

use selvedge_core::rgba::RgbaImage;
use std::path::{Path, PathBuf};
use std::process::Command;

fn selvedge(args: &[&str]) -> String {
    let out = Command::new(env!("CARGO_BIN_EXE_selvedge")).args(args).output().expect("run selvedge");
    assert!(out.status.success(), "selvedge {} failed:\n{}", args.join(" "), String::from_utf8_lossy(&out.stderr));
    String::from_utf8_lossy(&out.stdout).into_owned()
}

fn failure(args: &[&str]) -> String {
    let out = Command::new(env!("CARGO_BIN_EXE_selvedge")).args(args).output().expect("run selvedge");
    assert!(!out.status.success(), "selvedge {} should fail", args.join(" "));
    String::from_utf8_lossy(&out.stderr).into_owned()
}

fn s(p: &Path) -> &str {
    p.to_str().expect("utf-8 path")
}

fn composite(p: &Path) -> Vec<f32> {
    RgbaImage::load_png(p).unwrap_or_else(|e| panic!("{e}")).composite([1.0; 3])
}

/// PSNR of `pred` against the deformed ground truth over the pixels where the deformed
/// and the rest ground truth differ by more than 0.03 in some channel (on white), summed
/// over the views of the split; and how many pixels that is.
fn psnr_where_the_press_shows(scene: &Path, pred: &Path, views: usize) -> (f64, usize) {
    let (mut se, mut n) = (0.0f64, 0usize);
    for k in 0..views {
        let name = format!("r_{k:03}.png");
        let rest = composite(&scene.join("test").join(&name));
        let truth = composite(&scene.join("deformed_test").join(&name));
        let p = composite(&pred.join(&name));
        for i in 0..truth.len() / 3 {
            let px = 3 * i..3 * i + 3;
            if rest[px.clone()].iter().zip(&truth[px.clone()]).any(|(a, b)| (a - b).abs() > 0.03) {
                se += px.map(|c| f64::from(p[c] - truth[c]).powi(2)).sum::<f64>();
                n += 1;
            }
        }
    }
    (10.0 * (3.0 * n as f64 / se.max(1e-12)).log10(), n)
}

/// `selvedge view` of view 0 of the deformed_test split at 96² under Xvfb with `extra`
/// arguments; its JSON report.
fn view_under_xvfb(model: &Path, scene: &Path, extra: &[&str]) -> serde_json::Value {
    let out = Command::new("xvfb-run")
        .args(["-a", "-s", "-screen 0 320x240x24", env!("CARGO_BIN_EXE_selvedge"), "view", "--model", s(model)])
        .args(["--data", s(scene), "--split", "deformed_test", "--view", "0", "--size", "96", "--json"])
        .args(extra)
        .output()
        .expect("xvfb-run is needed for the window test (apt-get install xvfb xauth)");
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "selvedge view {} under Xvfb failed:\n{stdout}\n{}",
        extra.join(" "),
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_str(stdout.lines().last().expect("view JSON")).expect("JSON")
}

fn eval(scene: &Path, split: &str, pred: &Path) -> (f64, f64) {
    let v: serde_json::Value =
        serde_json::from_str(&selvedge(&["eval", "--data", s(scene), "--split", split, "--pred", s(pred), "--json"]))
            .expect("eval JSON");
    (v["psnr_db"].as_f64().expect("psnr_db"), v["ssim"].as_f64().expect("ssim"))
}

/// The tapestry pressed 6 cm at 96² (16 train / 3 test views), trained 300 steps.
struct Pressed {
    dir: tempfile::TempDir,
    scene: PathBuf,
    model: PathBuf,
    field: PathBuf,
}

impl Pressed {
    fn make() -> Pressed {
        let dir = tempfile::tempdir().expect("tempdir");
        let scene = dir.path().join("scene");
        let model = dir.path().join("m.safetensors");
        selvedge(&[
            "scene",
            "--preset",
            "tapestry",
            "--out",
            s(&scene),
            "--res",
            "96",
            "--train-views",
            "16",
            "--test-views",
            "3",
            "--displacement-shape",
            "press",
        ]);
        let field = scene.join("displacement.csv");
        assert!(field.is_file() && scene.join("transforms_deformed_test.json").is_file());
        let train = selvedge(&["train", "--data", s(&scene), "--out", s(&model), "--steps", "300", "--json"]);
        std::fs::write(dir.path().join("train.json"), train.lines().last().expect("summary")).expect("write");
        let rest_test = dir.path().join("rest_test");
        selvedge(&["render", "--model", s(&model), "--data", s(&scene), "--split", "test", "--out", s(&rest_test)]);
        Pressed { dir, scene, model, field }
    }

    fn path(&self, name: &str) -> PathBuf {
        self.dir.path().join(name)
    }

    /// `selvedge render` of the deformed_test split into `out` with `extra` flags; the
    /// JSON summary line.
    fn render(&self, out: &Path, extra: &[&str]) -> serde_json::Value {
        let split = ["render", "--model", s(&self.model), "--data", s(&self.scene), "--split", "deformed_test"];
        let stdout = selvedge(&[&split[..], &["--out", s(out), "--json"], extra].concat());
        serde_json::from_str(stdout.lines().last().expect("summary")).expect("JSON")
    }
}

/// Renders of the deformed_test split: CPU with and without the field, GPU without and
/// with it.
struct Renders {
    deformed: PathBuf,
    still: PathBuf,
    on_gpu: PathBuf,
    deformed_gpu: PathBuf,
}

/// The CPU render with the field: every point resolved, to the solve's tolerance.
fn cpu_deformed_render(fx: &Pressed) -> PathBuf {
    let deformed = fx.path("deformed");
    let summary = fx.render(&deformed, &["--displacement", s(&fx.field)]);
    let d = &summary["deformed"];
    assert_eq!(d["contraction"], true, "{summary}");
    assert_eq!(d["samples"]["unresolved"], 0, "{summary}");
    assert!(d["samples"]["vacated"].as_u64().is_some_and(|v| v > 0), "{summary}");
    // What the in-plane solve achieved on the 1.4 m sheet: ~1e-11 of its size, far
    // below the 1e-6 above which a point would be counted unresolved (asserted 0 above).
    eprintln!("deformed render: {}", d["samples"]);
    assert!(d["samples"]["max_residual_m"].as_f64().is_some_and(|r| r <= 1.4e-10), "{summary}");

    deformed
}

/// Each PNG of `a` against the same-named one of `b`: at least 85 dB apart, three views.
fn assert_gpu_matches_cpu(cpu: &Path, gpu: &Path, what: &str) {
    let mut compared = 0;
    for entry in std::fs::read_dir(cpu).expect("renders") {
        let name = entry.expect("entry").file_name();
        let (a, b) = (composite(&cpu.join(&name)), composite(&gpu.join(&name)));
        let p = selvedge_core::metrics::psnr(&a, &b).expect("same size");
        eprintln!("{} {what}: GPU vs CPU {p:.1} dB", name.to_string_lossy());
        assert!(p >= 85.0, "{} {what}: GPU vs CPU {p:.2} dB < 85", name.to_string_lossy());
        compared += 1;
    }
    assert_eq!(compared, 3, "three {what} views");
}

/// The still and pressed views on the GPU (lavapipe in CI) against the CPU's.
fn gpu_renders(fx: &Pressed, deformed: PathBuf) -> Renders {
    let still = fx.path("still");
    fx.render(&still, &[]);
    // The same views on the GPU (lavapipe in CI): within 45 dB of the CPU reference.
    let on_gpu = fx.path("gpu");
    let summary = fx.render(&on_gpu, &["--gpu"]);
    let renderer = summary["renderer"].as_str().unwrap_or("");
    assert!(
        renderer.starts_with("gpu:"),
        "render --gpu fell back to {renderer:?}: this test needs a Vulkan adapter (apt-get install mesa-vulkan-drivers libvulkan1)"
    );
    // Measured: identical on two views, 91.5 dB on the third; the floor sits just below.
    assert_gpu_matches_cpu(&still, &on_gpu, "still");
    // The pressed views on the GPU against the CPU's deformed renders.
    let deformed_gpu = fx.path("deformed_gpu");
    let summary = fx.render(&deformed_gpu, &["--displacement", s(&fx.field), "--gpu"]);
    assert!(summary["renderer"].as_str().unwrap_or("").starts_with("gpu:"), "{summary}");
    assert_gpu_matches_cpu(&deformed, &deformed_gpu, "pressed");
    Renders { deformed, still, on_gpu, deformed_gpu }
}

/// The station window under Xvfb: still, pressed and orbited frames against headless
/// GPU renders.
fn window_frames(fx: &Pressed, r: &Renders) {
    let (on_gpu, deformed_gpu) = (&r.on_gpu, &r.deformed_gpu);
    let shot = fx.path("window.png");
    let report = view_under_xvfb(&fx.model, &fx.scene, &["--frames", "3", "--screenshot", s(&shot)]);
    assert_eq!(report["report"]["frames"], 3, "{report}");
    assert_eq!(report["report"]["screenshot"][1], true, "the screenshot is read from the presented surface: {report}");
    let name = format!("{}.png", report["view"].as_str().expect("view name"));
    let p = selvedge_core::metrics::psnr(&composite(&shot), &composite(&on_gpu.join(&name))).expect("same size");
    eprintln!("window screenshot vs headless GPU render: {p:.1} dB");
    // Measured 65.1 dB (the window's 8-bit surface against the headless PNG).
    assert!(p >= 60.0, "window screenshot vs headless render: {p:.2} dB");
    // The pressed fabric in the window: its frame against the headless pressed GPU render.
    let pressed_shot = fx.path("window_pressed.png");
    let report = view_under_xvfb(
        &fx.model,
        &fx.scene,
        &["--frames", "2", "--displacement", s(&fx.field), "--screenshot", s(&pressed_shot)],
    );
    let name = format!("{}.png", report["view"].as_str().expect("view name"));
    let pressed_png = composite(&pressed_shot);
    let p_pressed = selvedge_core::metrics::psnr(&pressed_png, &composite(&deformed_gpu.join(&name))).expect("size");
    let p_still = selvedge_core::metrics::psnr(&pressed_png, &composite(&on_gpu.join(&name))).expect("size");
    eprintln!(
        "pressed window frame vs headless pressed render: {p_pressed:.1} dB (vs the unpressed one: {p_still:.1} dB)"
    );
    assert!(
        p_pressed >= 60.0 && p_pressed > p_still + 10.0,
        "pressed window {p_pressed:.1} dB, unpressed {p_still:.1} dB"
    );
    // A scripted orbit in the window: each frame re-rendered through the ray cache; the last
    // presented frame against a headless GPU render of the camera it reports.
    let moved = fx.path("orbit.png");
    let report = view_under_xvfb(
        &fx.model,
        &fx.scene,
        &["--frames", "4", "--orbit", "0.8", "--zoom", "1.01", "--screenshot", s(&moved)],
    );
    let r = &report["report"];
    assert_eq!(r["rendered"], 4, "every moved frame is rendered: {report}");
    assert!(r["pixels"][1].as_u64().is_some_and(|p| p > 500), "moved frames repair pixels: {report}");
    let cam = &r["last_camera"];
    let num = |v: &serde_json::Value| v.as_f64().expect("number") as f32;
    let rows: Vec<[f32; 4]> = (0..3).map(|i| std::array::from_fn(|k| num(&cam[0][i][k]))).collect();
    let k: [f32; 4] = std::array::from_fn(|i| num(&cam[1][i]));
    let last = selvedge_types::camera::Camera {
        c2w: [rows[0], rows[1], rows[2]],
        fx: k[0],
        fy: k[1],
        cx: k[2],
        cy: k[3],
        width: 96,
        height: 96,
    };
    let m = selvedge_core::checkpoint::load(&fx.model).expect("model");
    let ctx = selvedge_display::gpu::GpuContext::new().expect("adapter");
    let renderer = selvedge_display::gpu::GpuRenderer::new(&ctx).expect("pipeline");
    let gpu = selvedge_display::gpu::GpuModel::upload(&ctx, &m).expect("upload");
    let opts = selvedge_core::render::RenderOptions::default();
    let headless = renderer.render(&ctx, &m, &gpu, None, &last, &opts).expect("render");
    let reference: Vec<f32> =
        headless.rgba.chunks_exact(4).flat_map(|p| [0, 1, 2].map(|c| p[c] * p[3] + (1.0 - p[3]))).collect();
    let p = selvedge_core::metrics::psnr(&composite(&moved), &reference).expect("same size");
    let p_first = selvedge_core::metrics::psnr(&composite(&shot), &reference).expect("same size");
    eprintln!("orbited window frame vs headless render of its camera: {p:.1} dB (unmoved frame: {p_first:.1} dB)");
    // Measured 53.0 dB (the cache repairs what the orbit moved; unmoved: 19.6 dB).
    assert!(p >= 48.0 && p > p_first + 20.0, "orbited frame {p:.1} dB, unmoved {p_first:.1} dB");
}

/// The deformed renders against the pressed ground truth, whole views and where the press
/// shows, clearly better than the renders without the field.
fn scores_against_ground_truth(fx: &Pressed, r: &Renders) {
    let (deformed, still) = (&r.deformed, &r.still);
    let (p_def, ssim_def) = eval(&fx.scene, "deformed_test", deformed);
    let (p_still, _) = eval(&fx.scene, "deformed_test", still);
    // Measured 29.4–29.9 dB per view (the model itself: ≈ 29.6 dB on the rest test views).
    assert!(p_def >= 27.0, "deformed render {p_def:.2} dB against the pressed ground truth");
    assert!(ssim_def >= 0.85, "deformed SSIM {ssim_def:.3}");
    assert!(p_def > p_still + 0.25, "whole views: with the field {p_def:.2} dB, without {p_still:.2} dB");
    // Where the press changed the picture (measured: ≈ 23 dB with the field, ≈ 20 dB
    // without, the rest ground truth itself ≈ 19.5 dB).
    let (m_def, n) = psnr_where_the_press_shows(&fx.scene, deformed, 3);
    let (m_still, _) = psnr_where_the_press_shows(&fx.scene, still, 3);
    eprintln!(
        "deformed_test: {p_def:.2} dB / SSIM {ssim_def:.4} with the field, {p_still:.2} dB without; \
         where the press shows ({n} px): {m_def:.2} dB with, {m_still:.2} dB without"
    );
    assert!(n > 300, "the press must show in the ground truth ({n} pixels changed)");
    assert!(m_def >= m_still + 2.0, "where the press shows: with the field {m_def:.2} dB, without {m_still:.2} dB");
}

/// The model was trained lit (the default with a scene.toml): turning its light as the
/// generator turns its own brings the test views closer to the relit ground truth than
/// the unturned render; a radiance model refuses to be relit.
fn relit_views_follow_the_moved_light(fx: &Pressed) {
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(fx.path("train.json")).expect("train summary")).expect("JSON");
    assert_eq!(summary["appearance"], "lit", "{summary}");
    assert!(summary["lighting_fit"]["points"][0].as_u64().is_some_and(|n| n > 100), "{summary}");
    let relit = fx.path("relit_scene");
    // The light swung to the other side and up (measured at 96², 300 steps: relit
    // 28.6 dB, not relit 22.2 dB, the rest views at rest 29.9 dB).
    let turn = "-60,20";
    selvedge(&[
        "scene",
        "--out",
        s(&relit),
        "--res",
        "96",
        "--train-views",
        "0",
        "--test-views",
        "3",
        "--rotate-light-deg",
        turn,
    ]);
    let (relit_r, plain_r) = (fx.path("relit"), fx.path("unrelit"));
    let base = ["render", "--model", s(&fx.model), "--data", s(&relit), "--split", "test"];
    selvedge(&[&base[..], &["--out", s(&relit_r), "--rotate-light-deg", turn]].concat());
    selvedge(&[&base[..], &["--out", s(&plain_r)]].concat());
    let (p_relit, _) = eval(&relit, "test", &relit_r);
    let (p_plain, _) = eval(&relit, "test", &plain_r);
    let (p_rest, _) = eval(&fx.scene, "test", &fx.path("rest_test"));
    eprintln!(
        "light turned {turn}: relit {p_relit:.2} dB, not relit {p_plain:.2} dB (rest views at rest {p_rest:.2} dB)"
    );
    assert!(p_relit > p_plain + 3.0, "relit {p_relit:.2} dB vs not relit {p_plain:.2} dB against the relit truth");
    assert!(p_relit > p_rest - 2.5, "relit {p_relit:.2} dB, the model at rest {p_rest:.2} dB");
    // A radiance model has no lighting to turn.
    let radiance = fx.path("radiance.safetensors");
    selvedge(&["train", "--data", s(&fx.scene), "--out", s(&radiance), "--steps", "2", "--appearance", "radiance"]);
    let e = failure(&[
        "render",
        "--model",
        s(&radiance),
        "--data",
        s(&relit),
        "--out",
        s(&fx.path("x")),
        "--rotate-light-deg",
        turn,
    ]);
    assert!(e.contains("radiance") && e.contains("--appearance lit"), "{e}");
    let e = failure(&[&base[..], &["--out", s(&fx.path("x")), "--rotate-light-deg", "40"]].concat());
    assert!(e.contains("YAW,PITCH"), "{e}");
}

/// Errors name the file at fault.
fn errors_name_the_file(fx: &Pressed) {
    let bare = fx.path("bare");
    std::fs::create_dir_all(&bare).expect("mkdir");
    let transforms = "transforms_deformed_test.json";
    std::fs::copy(fx.scene.join(transforms), bare.join(transforms)).expect("copy");
    let e = failure(&[
        "render",
        "--model",
        s(&fx.model),
        "--data",
        s(&bare),
        "--split",
        "deformed_test",
        "--out",
        s(&fx.path("o")),
        "--displacement",
        s(&fx.field),
    ]);
    assert!(e.contains("scene.toml"), "{e}");
    let narrow = fx.path("narrow.csv");
    std::fs::write(&narrow, "s_m,t_m,u_s_m,u_t_m,u_n_m\n0,0,0,0,0\n0.5,0,0,0,0\n0,1.4,0,0,0\n0.5,1.4,0,0,0\n")
        .expect("write");
    let e = failure(&[
        "render",
        "--model",
        s(&fx.model),
        "--data",
        s(&fx.scene),
        "--split",
        "deformed_test",
        "--out",
        s(&fx.path("o")),
        "--displacement",
        s(&narrow),
    ]);
    assert!(e.contains("narrow.csv") && e.contains("width"), "{e}");
}

/// The model baked onto its sheet and drawn by the surface renderer scores close to the
/// NeRF itself against the ground truth, at rest and pressed.
fn baked_surface_scores_like_the_nerf(fx: &Pressed, r: &Renders) {
    let sheet = fx.path("sheet.safetensors");
    // Coarser and from fewer directions than the defaults, to keep the test short
    // (measured: 29.97 dB at rest with the defaults, 22 s).
    let out = selvedge(&[
        "bake",
        "--model",
        s(&fx.model),
        "--data",
        s(&fx.scene),
        "--out",
        s(&sheet),
        "--texels-per-m",
        "120",
        "--max-views",
        "8",
        "--json",
    ]);
    let bake: serde_json::Value = serde_json::from_str(out.lines().last().expect("summary")).expect("JSON");
    assert!(bake["bytes"].as_u64().is_some_and(|b| b > 1000) && bake["fabric_fraction"].as_f64() > Some(0.3), "{bake}");
    let base =
        ["render", "--renderer", "surface", "--surface", s(&sheet), "--model", s(&fx.model), "--data", s(&fx.scene)];
    let (rest, pressed) = (fx.path("surface_rest"), fx.path("surface_pressed"));
    selvedge(&[&base[..], &["--split", "test", "--out", s(&rest)]].concat());
    selvedge(
        &[&base[..], &["--split", "deformed_test", "--out", s(&pressed), "--displacement", s(&fx.field)]].concat(),
    );
    let (p_rest, ssim_rest) = eval(&fx.scene, "test", &rest);
    let (p_nerf, ssim_nerf) = eval(&fx.scene, "test", &fx.path("rest_test"));
    let (p_def, _) = eval(&fx.scene, "deformed_test", &pressed);
    let (p_nerf_def, _) = eval(&fx.scene, "deformed_test", &r.deformed);
    eprintln!(
        "baked surface: {p_rest:.2} dB / {ssim_rest:.4} at rest (NeRF {p_nerf:.2} / {ssim_nerf:.4}), \
         {p_def:.2} dB pressed (NeRF {p_nerf_def:.2}); bake {bake}"
    );
    assert!(p_rest > p_nerf - 1.0 && ssim_rest > ssim_nerf - 0.01, "at rest {p_rest:.2} dB vs the NeRF's {p_nerf:.2}");
    assert!(p_def > p_nerf_def - 1.0, "pressed {p_def:.2} dB vs the NeRF's {p_nerf_def:.2}");
    // The viewer window draws the same pressed surface (wgpu under Xvfb, 8-bit surface).
    let shot = fx.path("surface_window.png");
    let report = view_under_xvfb(
        &fx.model,
        &fx.scene,
        &[
            "--renderer",
            "surface",
            "--surface",
            s(&sheet),
            "--frames",
            "2",
            "--displacement",
            s(&fx.field),
            "--screenshot",
            s(&shot),
        ],
    );
    assert_eq!(report["report"]["frames"], 2, "{report}");
    let name = format!("{}.png", report["view"].as_str().expect("view name"));
    let p_window = selvedge_core::metrics::psnr(&composite(&shot), &composite(&pressed.join(&name))).expect("size");
    eprintln!("surface window vs headless CPU surface render: {p_window:.1} dB");
    assert!(p_window >= 45.0, "surface window frame vs the CPU surface render: {p_window:.2} dB");
    let no_sheet = ["render", "--renderer", "surface", "--model", s(&fx.model), "--data", s(&fx.scene)];
    let e = failure(&[&no_sheet[..], &["--out", s(&fx.path("x"))]].concat());
    assert!(e.contains("--surface"), "{e}");
    let e = failure(&[
        "render",
        "--renderer",
        "surface",
        "--surface",
        s(&fx.model),
        "--model",
        s(&fx.model),
        "--data",
        s(&fx.scene),
        "--out",
        s(&fx.path("x")),
    ]);
    assert!(e.contains("selvedge bake"), "{e}");
}

/// `fit-deformation` recovers the press from two of the pressed views and scores the
/// third, which it did not see; a view index outside the split is refused by name.
fn fit_recovers_the_press(fx: &Pressed) {
    let out = fx.path("fitted.csv");
    let stdout = selvedge(&[
        "fit-deformation",
        "--model",
        s(&fx.model),
        "--data",
        s(&fx.scene),
        "--split",
        "deformed_test",
        "--views",
        "0,1",
        "--basis",
        "grid",
        "--iterations",
        "120",
        "--batch",
        "1024",
        "--out",
        s(&out),
        "--truth",
        s(&fx.field),
        "--json",
    ]);
    let fit: serde_json::Value = serde_json::from_str(stdout.lines().last().expect("summary")).expect("JSON");
    eprintln!("fit-deformation: {fit}");
    let num = |v: &serde_json::Value| v.as_f64().unwrap_or(f64::NAN);
    assert!(out.is_file());
    // A 300-step model at 96² seen in two views, and a short budget: the plumbing, not
    // the accuracy (crates/fit's tests and docs/benchmarks.md have that). The fit
    // explains part of what the rest sheet leaves, the unseen view improves, and the
    // 6 cm dent comes back deeper than 2 cm.
    assert!(num(&fit["loss_final"]) < 0.8 * num(&fit["loss_at_rest"]), "{fit}");
    let held = &fit["held_out"];
    assert_eq!(held["views"].as_u64(), Some(1), "{fit}");
    assert!(num(&held["psnr_db_fitted"]) > num(&held["psnr_db_at_rest"]) + 0.1, "{fit}");
    assert!(num(&fit["truth"]["fitted_peak_m"]) > 0.02, "{fit}");
    let e = failure(&[
        "fit-deformation",
        "--model",
        s(&fx.model),
        "--data",
        s(&fx.scene),
        "--split",
        "deformed_test",
        "--views",
        "0,7",
        "--out",
        s(&out),
    ]);
    assert!(e.contains("view 7") && e.contains("3 frames"), "{e}");
}

/// A press released on the tapestry rings down (`physics simulate --release`), is filmed
/// (`scene --displacement-sequence`), and `fit-material` identifies the fabric's damping
/// and rigidity: exactly from the sequence's true fields, and through the views end to
/// end (here the plumbing: a short fit of a 300-step model).
fn fit_material_from_a_ringing(fx: &Pressed) {
    let load = fx.path("release.toml");
    std::fs::write(&load, "[[point]]\nat_m = [0.35, 0.8]\nforce_n = [0.0, 0.0, -0.05]\nradius_m = 0.03\n")
        .expect("write");
    let sim = fx.path("ringing");
    let scene_toml = fx.scene.join("scene.toml");
    selvedge(&[
        "physics",
        "simulate",
        "--scene",
        s(&scene_toml),
        "--release",
        s(&load),
        "--seconds",
        "1.2",
        "--fps",
        "10",
        "--modes",
        "8",
        "--out",
        s(&sim),
    ]);
    let index: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(sim.join("index.json")).expect("index")).expect("JSON");
    assert_eq!(index["frames"].as_array().map(Vec::len), Some(13), "{index}");
    let filmed = fx.path("filmed");
    selvedge(&[
        "scene",
        "--out",
        s(&filmed),
        "--res",
        "96",
        "--train-views",
        "0",
        "--test-views",
        "0",
        "--displacement-sequence",
        s(&sim),
        "--sequence-cameras",
        "2",
    ]);
    let sequence = filmed.join("sequence.json");
    assert!(sequence.is_file() && filmed.join("transforms_sequence.json").is_file());
    let fit = |extra: &[&str]| -> serde_json::Value {
        let out = fx.path("material.toml");
        let args = [
            "fit-material",
            "--model",
            s(&fx.model),
            "--data",
            s(&filmed),
            "--sequence",
            s(&sequence),
            "--out",
            s(&out),
            "--modes",
            "8",
            "--start-rigidity",
            "1e-4",
            "--start-damping",
            "0.02",
            "--json",
        ];
        let stdout = selvedge(&[&args[..], extra].concat());
        assert!(std::fs::read_to_string(&out).expect("material.toml").contains("[fitted]"));
        serde_json::from_str(stdout.lines().last().expect("summary")).expect("JSON")
    };
    let num = |v: &serde_json::Value| v.as_f64().unwrap_or(f64::NAN);
    // The exact fields: the mechanics alone. The fit's own modes are on its own mesh,
    // not the simulation's, so not to rounding.
    let exact = fit(&["--from-truth"]);
    eprintln!("fit-material --from-truth: {exact}");
    // The sequence was simulated with the scene's own material: that is the truth.
    let (d, z) = (&exact["fit"]["bending_rigidity_n_m"], &exact["fit"]["damping_ratio"]);
    let (true_d, true_z) = (num(&exact["scene_bending_rigidity_n_m"]), num(&exact["scene_damping_ratio"]));
    assert!(true_d > 0.0 && true_z > 0.0 && (true_d / 1e-4 - 1.0).abs() > 0.15, "{exact}");
    assert!((num(&z["value"]) / true_z - 1.0).abs() < 0.05, "{exact}");
    assert!((num(&d["value"]) / true_d - 1.0).abs() < 0.15, "{exact}");
    // Through the views: the fields come back and the verdicts are stated.
    let seen = fit(&["--iterations", "15", "--batch", "512"]);
    eprintln!("fit-material: {seen}");
    assert_eq!(seen["instants"].as_u64(), Some(13), "{seen}");
    assert!(num(&seen["fields_rms_error_m"]) < 0.01, "{seen}");
    for v in ["bending_rigidity_n_m", "damping_ratio"] {
        let e = &seen["fit"][v];
        assert!(num(&e["value"]) > 0.0 && e["determined"].is_boolean(), "{seen}");
    }
    // A foreign index is refused by name.
    let foreign = fx.path("foreign.json");
    std::fs::write(&foreign, r#"{"format": "other/1", "split": "sequence", "cameras": 2, "frames": []}"#)
        .expect("write");
    let e = failure(&[
        "fit-material",
        "--model",
        s(&fx.model),
        "--data",
        s(&filmed),
        "--sequence",
        s(&foreign),
        "--out",
        s(&fx.path("m2.toml")),
    ]);
    assert!(e.contains("foreign.json") && e.contains("format"), "{e}");
}

#[test]
fn pressed_tapestry_matches_its_ground_truth() {
    let fx = Pressed::make();
    let deformed = cpu_deformed_render(&fx);
    let renders = gpu_renders(&fx, deformed);
    window_frames(&fx, &renders);
    scores_against_ground_truth(&fx, &renders);
    baked_surface_scores_like_the_nerf(&fx, &renders);
    fit_recovers_the_press(&fx);
    fit_material_from_a_ringing(&fx);
    relit_views_follow_the_moved_light(&fx);
    errors_name_the_file(&fx);
}
