//! Crate-level tests: the generator end to end at tiny resolutions.

use std::path::{Path, PathBuf};

use glam::Vec3;
use selvedge_types::camera::{Camera, Ray};
use selvedge_types::scene::SceneSpec;
use selvedge_types::sequence::SequenceIndex;

use super::*;

/// A scratch folder under the system temp dir, removed on drop.
struct TestDir(PathBuf);

impl TestDir {
    fn new(name: &str) -> Self {
        let p = std::env::temp_dir().join(format!("selvedge-synth-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&p);
        TestDir(p)
    }
}

impl Drop for TestDir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

fn tiny(seed: u64) -> TapestryOptions {
    TapestryOptions { resolution: 16, train_views: 2, test_views: 1, seed, ..TapestryOptions::default() }
}

fn generate(opts: &TapestryOptions, dir: &Path) -> GenerateSummary {
    generate_tapestry(opts, dir).unwrap_or_else(|e| panic!("generate: {e}"))
}

/// Every file under `dir` with its bytes, sorted by relative path.
fn files(dir: &Path) -> Vec<(PathBuf, Vec<u8>)> {
    let mut out = Vec::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        let entries = std::fs::read_dir(&d).unwrap_or_else(|e| panic!("{}: {e}", d.display()));
        for entry in entries.flatten() {
            let p = entry.path();
            if p.is_dir() {
                stack.push(p);
            } else {
                let bytes = std::fs::read(&p).unwrap_or_else(|e| panic!("{}: {e}", p.display()));
                out.push((p.strip_prefix(dir).map(Path::to_path_buf).unwrap_or(p.clone()), bytes));
            }
        }
    }
    out.sort();
    out
}

fn renderer(seed: u64, displacement: Option<DisplacementField>) -> Renderer {
    let scene = tapestry_scene();
    let folds = Folds::from_seed(seed, 1.0, 1.4);
    let rig = ViewRig::for_sheet(&scene.sheet, 64);
    tapestry_renderer(&scene, &folds, &rig, seed, 4, displacement).unwrap_or_else(|e| panic!("{e}"))
}

fn down(x: f64, y: f64) -> Ray {
    Ray { origin: Vec3::new(x as f32, y as f32, 2.0), dir: Vec3::new(0.0, 0.0, -1.0) }
}

#[test]
fn same_seed_gives_identical_bytes_and_other_seeds_differ() {
    let (a, b, c) = (TestDir::new("det-a"), TestDir::new("det-b"), TestDir::new("det-c"));
    let sa = generate(&tiny(7), &a.0);
    generate(&tiny(7), &b.0);
    generate(&tiny(8), &c.0);
    let (fa, fb, fc) = (files(&a.0), files(&b.0), files(&c.0));
    assert_eq!(fa.len(), 2 + 2 + 2 + 1, "{:?}", fa.iter().map(|f| &f.0).collect::<Vec<_>>());
    assert_eq!(fa, fb);
    assert_eq!(sa.views_written, 3);
    for ((pa, ba), (pc, bc)) in fa.iter().zip(&fc) {
        assert_eq!(pa, pc);
        if pa.extension().is_some_and(|e| e == "png" || e == "csv") {
            assert_ne!(ba, bc, "{} should depend on the seed", pa.display());
        }
    }
}

#[test]
fn normal_ray_at_the_centre_hits_the_analytic_point() {
    let r = renderer(0, None);
    let folds = Folds::from_seed(0, 1.0, 1.4);
    for &(s, t) in &[(0.5, 0.7), (0.2371, 0.3319), (0.9, 1.2)] {
        let (un, _, _) = folds.value_and_gradient(s, t);
        let (x, y) = (s - 0.5, t - 0.7);
        let h = r.trace(&down(x, y)).unwrap_or_else(|| panic!("must hit"));
        // f32 ray origin: the lateral position is exact to ~1e-8 m.
        assert!((h.distance - (2.0 - un)).abs() < 2e-5, "{h:?} vs u_n {un}");
        assert!((h.position[2] - un).abs() < 2e-5);
        assert!((h.s - s).abs() < 1e-6 && (h.t - t).abs() < 1e-6, "{h:?}");
        assert!(h.front);
    }
    // The centre of the flat-faced sheet is lit by the default light.
    let hit = r.trace(&down(0.0, 0.0)).unwrap_or_else(|| panic!("must hit"));
    assert!(r.shade(&hit).iter().all(|c| *c > 0.0));
}

#[test]
fn missing_rays_give_alpha_zero() {
    let r = renderer(0, None);
    assert!(r.trace(&down(0.6, 0.0)).is_none());
    assert!(r.trace(&Ray { origin: Vec3::new(0.0, 0.0, 2.0), dir: Vec3::Z }).is_none());
    let away = Camera::look_at(Vec3::new(0.0, 0.0, 2.0), Vec3::new(0.0, 0.0, 5.0), Vec3::Y, 0.8, 12, 12);
    let img = r.render_view(&away);
    assert!(img.pixels().all(|p| p.0 == [0, 0, 0, 0]));
}

#[test]
fn edge_pixels_have_fractional_coverage() {
    let r = renderer(0, None);
    let (res, dist) = (16u32, 2.0f32);
    let probe = Camera::look_at(Vec3::new(0.0, 0.0, dist), Vec3::ZERO, Vec3::Y, 0.8, res, res);
    let half_pixel = 0.5 * dist / probe.fx;
    // The sheet's left edge (x = −0.5) projects onto the middle of column res/2 − 1.
    let eye = Vec3::new(-0.5 + half_pixel, 0.0, dist);
    let cam = Camera::look_at(eye, eye - Vec3::Z, Vec3::Y, 0.8, res, res);
    let img = r.render_view(&cam);
    let row = res / 2;
    let a = |i: u32| img.get_pixel(i, row).0[3];
    assert_eq!(a(res / 2 - 2), 0);
    assert_eq!(a(res / 2), 255);
    let edge = a(res / 2 - 1);
    assert!(edge > 64 && edge < 192, "edge alpha {edge}");
    assert_ne!(img.get_pixel(res / 2, row).0[..3], [0, 0, 0]);
    assert_eq!(img.get_pixel(res / 2 - 2, row).0, [0, 0, 0, 0]);
}

#[test]
fn uniform_normal_shift_moves_hits_along_the_normal() {
    let d = 0.0123;
    let field = DisplacementField::from_fn(5, 7, 1.0, 1.4, |_, _| [0.0, 0.0, d]).unwrap_or_else(|e| panic!("{e}"));
    let (rest, moved) = (renderer(1, None), renderer(1, Some(field)));
    for &(s, t) in &[(0.5, 0.7), (0.13, 0.21), (0.77, 1.31), (0.41, 0.99)] {
        let ray = down(s - 0.5, t - 0.7);
        let (h0, h1) = match (rest.trace(&ray), moved.trace(&ray)) {
            (Some(a), Some(b)) => (a, b),
            _ => panic!("both must hit"),
        };
        assert!((h0.distance - h1.distance - d).abs() < 1e-9, "{} vs {}", h0.distance, h1.distance);
        assert!((h0.s - h1.s).abs() < 1e-9 && (h0.t - h1.t).abs() < 1e-9);
        assert!((h1.position[2] - h0.position[2] - d).abs() < 1e-9);
        assert_eq!(h0.normal, h1.normal);
    }
}

#[test]
fn transforms_files_have_the_expected_keys() {
    let dir = TestDir::new("transforms");
    let field = DisplacementField::from_fn(9, 9, 1.0, 1.4, |s, t| [0.0, 0.0, 0.02 * (s * 3.0).sin() * (1.4 - t)])
        .unwrap_or_else(|e| panic!("{e}"));
    let opts = TapestryOptions { displacement: Some(field), ..tiny(3) };
    let summary = generate(&opts, &dir.0);
    assert_eq!(summary.views_written, 4);
    assert_eq!(summary.splits.iter().map(|s| s.name.as_str()).collect::<Vec<_>>(), ["train", "test", "deformed_test"]);
    let json = serde_json::to_string(&summary).unwrap_or_else(|e| panic!("{e}"));
    assert!(json.contains("\"seconds\""));

    let mut matrices = Vec::new();
    for (split, n) in [("train", 2), ("test", 1), ("deformed_test", 1)] {
        let path = dir.0.join(format!("transforms_{split}.json"));
        let text = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
        let v: serde_json::Value = serde_json::from_str(&text).unwrap_or_else(|e| panic!("{e}"));
        let angle = v["camera_angle_x"].as_f64().unwrap_or(0.0);
        assert!(angle > 0.7 && angle < 0.9, "{angle}");
        let aabb = v["aabb"].as_array().cloned().unwrap_or_default();
        assert_eq!(aabb.len(), 2);
        let lo: Vec<f64> = aabb[0].as_array().into_iter().flatten().filter_map(|x| x.as_f64()).collect();
        let hi: Vec<f64> = aabb[1].as_array().into_iter().flatten().filter_map(|x| x.as_f64()).collect();
        assert_eq!((lo.len(), hi.len()), (3, 3));
        assert!(lo[0] <= -0.55 + 1e-9 && hi[0] >= 0.55 - 1e-9 && lo[1] <= -0.75 + 1e-9 && hi[1] >= 0.75 - 1e-9);
        assert!(lo[2] <= -0.25 + 1e-9 && hi[2] >= 0.25 - 1e-9);
        let frames = v["frames"].as_array().cloned().unwrap_or_default();
        assert_eq!(frames.len(), n);
        for (k, f) in frames.iter().enumerate() {
            let fp = f["file_path"].as_str().unwrap_or("");
            assert_eq!(fp, format!("./{split}/r_{k:03}"));
            let png = dir.0.join(format!("{fp}.png"));
            let img = image::open(&png).unwrap_or_else(|e| panic!("{}: {e}", png.display()));
            assert_eq!((img.width(), img.height()), (16, 16));
            assert!(img.color().has_alpha());
            let m: Vec<Vec<f64>> = f["transform_matrix"]
                .as_array()
                .into_iter()
                .flatten()
                .map(|r| r.as_array().into_iter().flatten().filter_map(|x| x.as_f64()).collect())
                .collect();
            assert_eq!(m.len(), 4);
            assert!(m.iter().all(|r| r.len() == 4));
            assert_eq!(m[3], [0.0, 0.0, 0.0, 1.0]);
            // Orthonormal rotation; the camera is in front (+z) and looks towards the sheet.
            for a in 0..3 {
                for b in 0..3 {
                    let d: f64 = (0..3).map(|r| m[r][a] * m[r][b]).sum();
                    assert!((d - if a == b { 1.0 } else { 0.0 }).abs() < 1e-5);
                }
            }
            assert!(m[2][3] > 1.0 && m[2][2] > 0.5);
            if split != "train" {
                matrices.push(m);
            }
        }
        // The typed reader agrees.
        let typed: TransformsFile = serde_json::from_str(&text).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(typed.frames.len(), n);
    }
    assert_eq!(matrices[0], matrices[1], "deformed_test must reuse the test cameras");
    // The deformation changes the pictures.
    let (a, b) = (dir.0.join("test/r_000.png"), dir.0.join("deformed_test/r_000.png"));
    assert_ne!(std::fs::read(a).ok(), std::fs::read(b).ok());
}

#[test]
fn rest_offset_csv_round_trips_and_matches_the_rendered_surface() {
    let dir = TestDir::new("rest");
    let summary = generate(&TapestryOptions { train_views: 1, test_views: 0, ..tiny(5) }, &dir.0);
    let scene = SceneSpec::load(&summary.scene).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(scene, tapestry_scene());
    let csv = scene.rest_offset_path(&summary.scene).unwrap_or_else(|| panic!("rest offset"));
    assert_eq!(csv, summary.rest_offset);
    let field = DisplacementField::load(&csv).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!([field.nx(), field.ny()], summary.rest_offset_grid);
    assert_eq!(DisplacementField::from_csv_str(&field.to_csv_string(), "again").ok().as_ref(), Some(&field));
    assert!(summary.rest_offset_max_error_m <= 1e-4, "{}", summary.rest_offset_max_error_m);
    assert!(summary.mesh_max_error_m <= 1e-4, "{}", summary.mesh_max_error_m);
    assert!(field.u_s().iter().chain(field.u_t()).all(|v| *v == 0.0));
    assert!(field.max_abs() > 0.004, "folds should be visible: {}", field.max_abs());

    let r = renderer(5, None);
    for k in 0..300 {
        let s = 0.02 + 0.96 * ((k as f64 * 0.618_034) % 1.0);
        let t = 0.02 + 1.36 * ((k as f64 * 0.754_878) % 1.0);
        let p = scene.sheet.world_point(s, t, field.sample(s, t));
        let h = r.trace(&down(p[0], p[1])).unwrap_or_else(|| panic!("must hit at ({s}, {t})"));
        assert!((h.position[2] - p[2]).abs() < 1.2e-4, "({s}, {t}): {} vs {}", h.position[2], p[2]);
    }
}

#[test]
fn options_are_validated() {
    let dir = TestDir::new("bad");
    let e = generate_tapestry(&TapestryOptions { resolution: 0, ..tiny(0) }, &dir.0).err();
    assert!(e.map(|e| e.to_string()).unwrap_or_default().contains("resolution"));
    let e = generate_tapestry(&TapestryOptions { samples_per_pixel_side: 0, ..tiny(0) }, &dir.0).err();
    assert!(e.map(|e| e.to_string()).unwrap_or_default().contains("samples_per_pixel_side"));
    let wrong = DisplacementField::zeros(3, 3, 1.0, 1.0).unwrap_or_else(|e| panic!("{e}"));
    let e = generate_tapestry(&TapestryOptions { displacement: Some(wrong), ..tiny(0) }, &dir.0).err();
    assert!(e.map(|e| e.to_string()).unwrap_or_default().contains("displacement field"));
    // A file where the folder should be is reported with its path.
    let blocker = std::env::temp_dir().join(format!("selvedge-synth-blocker-{}", std::process::id()));
    let _ = std::fs::write(&blocker, b"x");
    let e = generate_tapestry(&tiny(0), &blocker.join("sub")).err().map(|e| e.to_string()).unwrap_or_default();
    assert!(e.contains("selvedge-synth-blocker"), "{e}");
    let _ = std::fs::remove_file(&blocker);
}

#[test]
fn a_motion_sequence_is_filmed_from_fixed_cameras_and_indexed() {
    let dir = TestDir::new("sequence");
    let field =
        |a: f64| DisplacementField::from_fn(5, 7, 1.0, 1.4, move |s, t| [0.0, 0.0, a * (s * 3.0).sin() * (1.4 - t)]);
    let fields: Vec<_> = [0.05, -0.03, 0.01].iter().map(|&a| field(a).unwrap_or_else(|e| panic!("{e}"))).collect();
    let seq = MotionSequence { times_s: vec![0.0, 0.1, 0.2], fields: fields.clone(), cameras: 2, source: None };
    let opts = TapestryOptions { sequence: Some(seq.clone()), ..tiny(4) };
    let summary = generate(&opts, &dir.0);
    assert_eq!(summary.splits.last().map(|s| (s.name.as_str(), s.views)), Some((SEQUENCE_SPLIT, 6)));
    let index = SequenceIndex::load(dir.0.join(SEQUENCE_INDEX_FILE), Some(6)).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(index.cameras, 2);
    assert_eq!(index.frames[1].views, vec![2, 3]);
    // The truth beside each instant is its field; the same camera sees the motion.
    for (k, f) in index.frames.iter().enumerate() {
        let truth = f.truth.as_ref().map(|t| dir.0.join(t)).unwrap_or_default();
        assert_eq!(DisplacementField::load(&truth).ok().as_ref(), Some(&fields[k]));
    }
    let text = std::fs::read_to_string(dir.0.join("transforms_sequence.json")).unwrap_or_else(|e| panic!("{e}"));
    let v: serde_json::Value = serde_json::from_str(&text).unwrap_or_else(|e| panic!("{e}"));
    let m = |i: usize| v["frames"][i]["transform_matrix"].to_string();
    assert_eq!(m(0), m(2));
    assert_ne!(m(0), m(1));
    let img = |i: usize| image::open(dir.0.join(format!("sequence/r_{i:03}.png"))).map(|i| i.to_rgba8().into_raw());
    assert_ne!(img(0).ok(), img(2).ok(), "the moving sheet should look different to the same camera");
    // Bad sequences are refused before anything is written.
    let bad = MotionSequence { times_s: vec![0.0, 0.0, 0.2], ..seq.clone() };
    let e = generate_tapestry(&TapestryOptions { sequence: Some(bad), ..tiny(4) }, &dir.0).err();
    assert!(e.map(|e| e.to_string()).unwrap_or_default().contains("times_s"));
    let none = MotionSequence { cameras: 0, ..seq };
    assert!(generate_tapestry(&TapestryOptions { sequence: Some(none), ..tiny(4) }, &dir.0).is_err());
}
