//! Tests on tiny datasets written to temporary folders.

use std::path::Path;

use glam::Vec3;
use serde_json::{json, Value};

use super::*;
use crate::rgba::RgbaImage;

const ANGLE_X: f64 = 0.691_111_2;

fn write_json(dir: &Path, name: &str, v: &Value) {
    std::fs::write(dir.join(name), serde_json::to_string_pretty(v).expect("json")).expect("write json");
}

/// An RGBA test image whose pixels encode their position.
fn test_image(w: u32, h: u32) -> RgbaImage {
    let mut data = Vec::new();
    for j in 0..h {
        for i in 0..w {
            data.extend([(i * 7) as u8, (j * 11) as u8, 40, (100 + i + j) as u8]);
        }
    }
    RgbaImage::from_raw(w, h, data).expect("len")
}

fn write_rgba(dir: &Path, rel: &str, w: u32, h: u32) {
    let p = dir.join(rel);
    std::fs::create_dir_all(p.parent().expect("parent")).expect("mkdir");
    test_image(w, h).save_png(&p).expect("png");
}

fn write_rgb(dir: &Path, rel: &str, w: u32, h: u32) {
    let p = dir.join(rel);
    std::fs::create_dir_all(p.parent().expect("parent")).expect("mkdir");
    let data: Vec<u8> = (0..w * h * 3).map(|v| (v % 251) as u8).collect();
    image::save_buffer(&p, &data, w, h, image::ExtendedColorType::Rgb8).expect("rgb png");
}

/// A camera-to-world matrix at `eye` looking at the origin (rows of a 4×4, OpenGL axes).
fn look_at_matrix(eye: Vec3) -> Value {
    let c = Camera::look_at(eye, Vec3::ZERO, Vec3::Z, 0.7, 4, 4);
    let m = c.c2w;
    json!([m[0], m[1], m[2], [0.0, 0.0, 0.0, 1.0]])
}

fn eye(k: usize) -> Vec3 {
    let a = k as f32 * 1.3;
    Vec3::new(4.0 * a.cos() * 0.8, 4.0 * a.sin() * 0.8, 4.0 * 0.6)
}

/// A Blender-style split file: camera_angle_x and frames ./<split>/r_<k> (no extension).
fn blender_json(split: &str, n: usize) -> Value {
    let frames: Vec<Value> = (0..n)
        .map(|k| {
            json!({
                "file_path": format!("./{split}/r_{k}"),
                "rotation": 0.0314,
                "transform_matrix": look_at_matrix(eye(k)),
            })
        })
        .collect();
    json!({ "camera_angle_x": ANGLE_X, "frames": frames })
}

fn blender_dataset(dir: &Path, split: &str, n: usize, w: u32, h: u32) {
    for k in 0..n {
        write_rgba(dir, &format!("{split}/r_{k}.png"), w, h);
    }
    write_json(dir, &format!("transforms_{split}.json"), &blender_json(split, n));
}

fn err_text(r: Result<Dataset, DatasetError>) -> String {
    match r {
        Ok(_) => panic!("expected an error"),
        Err(e) => e.to_string(),
    }
}

#[test]
fn loads_a_blender_split_with_extensionless_paths() {
    let tmp = tempfile::tempdir().expect("tempdir");
    let dir = tmp.path();
    blender_dataset(dir, "train", 3, 16, 12);
    let ds = Dataset::load(dir, "train").expect("load");
    assert_eq!(ds.split, "train");
    assert_eq!(ds.json_path, dir.join("transforms_train.json"));
    assert_eq!(ds.frames.len(), 3);
    let f = &ds.frames[1];
    assert_eq!(f.name, "r_1");
    assert_eq!(f.image_path, dir.join("./train/r_1.png"));
    assert_eq!(f.image, test_image(16, 12));
    assert_eq!((f.camera.width, f.camera.height), (16, 12));
    let want = Camera::from_fov_x(f.camera.c2w, ANGLE_X as f32, 16, 12);
    assert!((f.camera.fx - want.fx).abs() < 1e-4 && f.camera.fx == f.camera.fy);
    assert_eq!((f.camera.cx, f.camera.cy), (8.0, 6.0));
    assert!((f.camera.position() - eye(1)).length() < 1e-5);
    assert_eq!(ds.aabb_source, AabbSource::Cameras);
}

#[test]
fn file_path_with_extension_and_rgb_images() {
    let tmp = tempfile::tempdir().expect("tempdir");
    let dir = tmp.path();
    write_rgb(dir, "images/frame_0001.png", 8, 6);
    write_rgba(dir, "images/frame_0002.png", 8, 6);
    write_rgba(dir, "images/odd.name.png", 8, 6);
    let v = json!({
        "fl_x": 10.0, "fl_y": 11.0, "cx": 4.0, "cy": 3.0, "w": 8, "h": 6,
        "ply_file_path": "sparse_pc.ply",
        "frames": [
            {"file_path": "images/frame_0001.png", "transform_matrix": look_at_matrix(eye(0)), "colmap_im_id": 1},
            {"file_path": "./images/frame_0002", "transform_matrix": look_at_matrix(eye(1)), "frame_id": 2},
            {"file_path": "images/odd.name", "transform_matrix": look_at_matrix(eye(2))},
        ]
    });
    write_json(dir, "transforms_train.json", &v);
    let ds = Dataset::load(dir, "train").expect("load");
    let names: Vec<&str> = ds.frames.iter().map(|f| f.name.as_str()).collect();
    assert_eq!(names, ["frame_0001", "frame_0002", "odd.name"]);
    // RGB: alpha 255; RGBA kept as stored.
    assert!(ds.frames[0].image.data.chunks_exact(4).all(|p| p[3] == 255));
    assert_eq!(ds.frames[0].image.data[0..3], [0, 1, 2]);
    assert_eq!(ds.frames[1].image, test_image(8, 6));
    let c = ds.frames[0].camera;
    assert_eq!((c.fx, c.fy, c.cx, c.cy), (10.0, 11.0, 4.0, 3.0));
}

#[test]
fn both_camera_forms_give_the_same_rays() {
    let tmp = tempfile::tempdir().expect("tempdir");
    let a = tmp.path().join("a");
    let b = tmp.path().join("b");
    std::fs::create_dir_all(&a).expect("mkdir");
    std::fs::create_dir_all(&b).expect("mkdir");
    let (w, h) = (20u32, 14u32);
    blender_dataset(&a, "test", 2, w, h);
    for k in 0..2 {
        write_rgba(&b, &format!("test/r_{k}.png"), w, h);
    }
    let f = 0.5 * w as f64 / (0.5 * ANGLE_X).tan();
    let mut v = blender_json("test", 2);
    let obj = v.as_object_mut().expect("object");
    obj.remove("camera_angle_x");
    for (k, x) in [("fl_x", f), ("fl_y", f), ("cx", w as f64 / 2.0), ("cy", h as f64 / 2.0), ("w", 20.0), ("h", 14.0)] {
        obj.insert(k.into(), json!(x));
    }
    write_json(&b, "transforms_test.json", &v);
    let da = Dataset::load(&a, "test").expect("angle form");
    let db = Dataset::load(&b, "test").expect("focal form");
    for (fa, fb) in da.frames.iter().zip(&db.frames) {
        for (i, j) in [(0, 0), (19, 0), (7, 13), (10, 7)] {
            let (ra, rb) = (fa.camera.pixel_ray(i, j), fb.camera.pixel_ray(i, j));
            assert!((ra.origin - rb.origin).length() < 1e-6);
            assert!((ra.dir - rb.dir).length() < 1e-6, "{ra:?} vs {rb:?}");
        }
    }
    // The Camera helper agrees too.
    let c = Camera::from_fov_x(da.frames[0].camera.c2w, ANGLE_X as f32, w, h);
    assert!((c.pixel_ray(3, 4).dir - da.frames[0].camera.pixel_ray(3, 4).dir).length() < 1e-6);
}

#[test]
fn per_frame_intrinsics_override_the_top_level() {
    let tmp = tempfile::tempdir().expect("tempdir");
    let dir = tmp.path();
    write_rgba(dir, "a.png", 8, 6);
    write_rgba(dir, "b.png", 10, 4);
    let v = json!({
        "camera_angle_x": 0.9,
        "frames": [
            {"file_path": "a", "transform_matrix": look_at_matrix(eye(0))},
            {"file_path": "b", "transform_matrix": look_at_matrix(eye(1)),
             "fl_x": 9.0, "fl_y": 8.0, "cx": 5.5, "cy": 2.5, "w": 10, "h": 4},
        ]
    });
    write_json(dir, "transforms_train.json", &v);
    let ds = Dataset::load(dir, "train").expect("load");
    let a = ds.frames[0].camera;
    assert!((a.fx - 4.0 / (0.45f32).tan()).abs() < 1e-4);
    let b = ds.frames[1].camera;
    assert_eq!((b.fx, b.fy, b.cx, b.cy, b.width, b.height), (9.0, 8.0, 5.5, 2.5, 10, 4));
}

#[test]
fn camera_angle_y_only_when_no_angle_x() {
    let tmp = tempfile::tempdir().expect("tempdir");
    let dir = tmp.path();
    write_rgba(dir, "a.png", 8, 6);
    let mut v = json!({
        "camera_angle_x": 0.9, "camera_angle_y": 0.2,
        "frames": [{"file_path": "a.png", "transform_matrix": look_at_matrix(eye(0))}]
    });
    write_json(dir, "transforms_train.json", &v);
    let fx = Dataset::load(dir, "train").expect("load").frames[0].camera.fx;
    assert!((fx - 4.0 / (0.45f32).tan()).abs() < 1e-4);
    v.as_object_mut().expect("obj").remove("camera_angle_x");
    write_json(dir, "transforms_train.json", &v);
    let c = Dataset::load(dir, "train").expect("load").frames[0].camera;
    assert!((c.fy - 3.0 / (0.1f32).tan()).abs() < 1e-3 && c.fx == c.fy);
}

#[test]
fn single_transforms_json_serves_train_only() {
    let tmp = tempfile::tempdir().expect("tempdir");
    let dir = tmp.path();
    write_rgba(dir, "train/r_0.png", 4, 4);
    write_rgba(dir, "train/r_1.png", 4, 4);
    write_json(dir, "transforms.json", &blender_json("train", 2));
    let ds = Dataset::load(dir, "train").expect("train from transforms.json");
    assert_eq!(ds.json_path, dir.join("transforms.json"));
    assert_eq!(ds.frames.len(), 2);
    let e = err_text(Dataset::load(dir, "test"));
    assert!(e.contains("transforms_test.json") && e.contains("transforms.json"), "{e}");
    assert!(e.contains("only for split 'train'"), "{e}");
}

#[test]
fn missing_split_lists_present_files_and_any_split_name_works() {
    let tmp = tempfile::tempdir().expect("tempdir");
    let dir = tmp.path();
    blender_dataset(dir, "deformed_test", 1, 4, 4);
    blender_dataset(dir, "val", 1, 4, 4);
    assert_eq!(Dataset::load(dir, "deformed_test").expect("custom split").frames.len(), 1);
    let e = err_text(Dataset::load(dir, "test"));
    assert!(e.contains("transforms_test.json"), "{e}");
    assert!(e.contains("transforms_deformed_test.json, transforms_val.json"), "{e}");
    assert!(matches!(Dataset::load(dir, "../x"), Err(DatasetError::BadSplitName { .. })));
    let e = err_text(Dataset::load(&dir.join("nope"), "train"));
    assert!(e.contains("nope"), "{e}");
}

/// Writes one frame with `frame` merged over a valid frame and returns the load error.
fn frame_error(top: Value, frame: Value) -> String {
    let tmp = tempfile::tempdir().expect("tempdir");
    let dir = tmp.path();
    write_rgba(dir, "ok.png", 8, 6);
    write_rgba(dir, "r_1.png", 8, 6);
    let mut v = json!({
        "camera_angle_x": 0.8,
        "frames": [
            {"file_path": "ok", "transform_matrix": look_at_matrix(eye(0))},
            {"file_path": "r_1", "transform_matrix": look_at_matrix(eye(1))},
        ]
    });
    let obj = v.as_object_mut().expect("object");
    for (k, x) in top.as_object().expect("top object") {
        if x.is_null() {
            obj.remove(k);
        } else {
            obj.insert(k.clone(), x.clone());
        }
    }
    if let Some(f1) = obj.get_mut("frames").and_then(|f| f.get_mut(1)).and_then(Value::as_object_mut) {
        for (k, x) in frame.as_object().expect("frame object") {
            if x.is_null() {
                f1.remove(k);
            } else {
                f1.insert(k.clone(), x.clone());
            }
        }
    }
    write_json(dir, "transforms_train.json", &v);
    let e = err_text(Dataset::load(dir, "train"));
    assert!(e.contains("transforms_train.json"), "error does not name the file: {e}");
    e
}

#[test]
fn frame_errors_name_file_index_and_field() {
    let e = frame_error(json!({}), json!({"file_path": "missing/r_9"}));
    assert!(e.contains("frames[1].file_path") && e.contains("r_9.png") && e.contains("tried"), "{e}");

    let e = frame_error(json!({}), json!({"transform_matrix": [[1, 0, 0], [0, 1, 0], [0, 0, 1]]}));
    assert!(e.contains("frames[1].transform_matrix") && e.contains("row 0"), "{e}");
    let e = frame_error(json!({}), json!({"transform_matrix": [[1, 0, 0, 0]]}));
    assert!(e.contains("frames[1].transform_matrix") && e.contains("4 rows"), "{e}");
    let e = frame_error(json!({}), json!({"transform_matrix": null}));
    assert!(e.contains("frames[1].transform_matrix") && e.contains("missing"), "{e}");
    let e = frame_error(
        json!({}),
        json!({"transform_matrix": [[1, 0, 0, "nan"], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]]}),
    );
    assert!(e.contains("frames[1].transform_matrix") && e.contains("[0][3]"), "{e}");
    let e =
        frame_error(json!({}), json!({"transform_matrix": [[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0.5, 1]]}));
    assert!(e.contains("frames[1].transform_matrix") && e.contains("bottom row"), "{e}");
    let e =
        frame_error(json!({}), json!({"transform_matrix": [[2, 0, 0, 0], [0, 2, 0, 0], [0, 0, 2, 0], [0, 0, 0, 1]]}));
    assert!(e.contains("frames[1].transform_matrix") && e.contains("not a rotation"), "{e}");
    let e =
        frame_error(json!({}), json!({"transform_matrix": [[-1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]]}));
    assert!(e.contains("mirrored"), "{e}");

    let e = frame_error(json!({}), json!({"file_path": 3}));
    assert!(e.contains("frames[1].file_path"), "{e}");
    let e = frame_error(json!({}), json!({"fl_x": -3.0}));
    assert!(e.contains("frames[1].fl_x"), "{e}");
    let e = frame_error(json!({}), json!({"k1": 0.01}));
    assert!(e.contains("frames[1].k1") && e.contains("not supported"), "{e}");
    let e = frame_error(json!({}), json!({"w": 9}));
    assert!(e.contains("frames[1]") && e.contains("8×6") && e.contains("9×6") && e.contains("r_1.png"), "{e}");
}

#[test]
fn top_level_errors_name_file_and_field() {
    let e = frame_error(json!({"camera_angle_x": null}), json!({}));
    assert!(e.contains("camera_angle_x") && e.contains("frames[0]"), "{e}");
    let e = frame_error(json!({"camera_angle_x": 4.0}), json!({}));
    assert!(e.contains("camera_angle_x") && e.contains("(0, π)"), "{e}");
    let e = frame_error(json!({"w": 8, "h": 5}), json!({}));
    assert!(e.contains("8×6") && e.contains("8×5"), "{e}");
    let e = frame_error(json!({"w": 8.5}), json!({}));
    assert!(e.contains(": w:"), "{e}");
    let e = frame_error(json!({"p2": -0.001}), json!({}));
    assert!(e.contains("p2") && e.contains("distortion"), "{e}");
    let e = frame_error(json!({"camera_model": "OPENCV_FISHEYE"}), json!({}));
    assert!(e.contains("camera_model"), "{e}");
    let e = frame_error(json!({"frames": []}), json!({}));
    assert!(e.contains("frames") && e.contains("empty"), "{e}");
    let e = frame_error(json!({"aabb": [[0, 0, 0], [1, -1, 1]]}), json!({}));
    assert!(e.contains("aabb") && e.contains("below"), "{e}");
    let e = frame_error(json!({"aabb": [0, 1]}), json!({}));
    assert!(e.contains("aabb"), "{e}");
    let e = frame_error(json!({"aabb_scale": 0}), json!({}));
    assert!(e.contains("aabb_scale"), "{e}");
    let e = frame_error(json!({"offset": [0.5, 0.5], "aabb_scale": 2}), json!({}));
    assert!(e.contains("offset"), "{e}");
}

#[test]
fn invalid_json_and_undecodable_images_name_the_file() {
    let tmp = tempfile::tempdir().expect("tempdir");
    let dir = tmp.path();
    std::fs::write(dir.join("transforms_train.json"), "{\"frames\": [1e999]}").expect("write");
    let e = err_text(Dataset::load(dir, "train"));
    assert!(e.contains("transforms_train.json"), "{e}");
    std::fs::write(dir.join("transforms_train.json"), "{\"frames\": [ ").expect("write");
    let e = err_text(Dataset::load(dir, "train"));
    assert!(e.contains("transforms_train.json") && e.contains("line"), "{e}");

    std::fs::write(dir.join("bad.png"), b"not a png").expect("write");
    let v =
        json!({"camera_angle_x": 0.8, "frames": [{"file_path": "bad", "transform_matrix": look_at_matrix(eye(0))}]});
    write_json(dir, "transforms_train.json", &v);
    let e = err_text(Dataset::load(dir, "train"));
    assert!(e.contains("transforms_train.json") && e.contains("frames[0]") && e.contains("bad.png"), "{e}");
}

#[test]
fn zero_distortion_and_3x4_matrices_are_accepted() {
    let tmp = tempfile::tempdir().expect("tempdir");
    let dir = tmp.path();
    write_rgba(dir, "a.png", 8, 6);
    let m = look_at_matrix(eye(0));
    let m34 = json!([m[0], m[1], m[2]]);
    let v = json!({
        "fl_x": 7.0, "k1": 0.0, "k2": 0, "p1": 0.0, "p2": 0.0, "camera_model": "OPENCV",
        "frames": [{"file_path": "a.png", "transform_matrix": m34}]
    });
    write_json(dir, "transforms_train.json", &v);
    let ds = Dataset::load(dir, "train");
    let c = ds.as_ref().map(|d| d.frames[0].camera);
    assert!(matches!(c, Ok(c) if c.fx == 7.0 && c.fy == 7.0 && c.cx == 4.0 && c.cy == 3.0), "{ds:?}");
}

#[test]
fn scene_box_priority() {
    let tmp = tempfile::tempdir().expect("tempdir");
    let dir = tmp.path();
    blender_dataset(dir, "train", 4, 4, 4);
    let base = blender_json("train", 4);

    let mut v = base.clone();
    v["aabb"] = json!([[-1, -2, -3], [1, 2, 3]]);
    v["aabb_scale"] = json!(4);
    write_json(dir, "transforms_train.json", &v);
    let ds = Dataset::load(dir, "train").expect("explicit");
    assert_eq!(ds.aabb_source, AabbSource::Explicit);
    assert_eq!(ds.aabb, Some(Aabb::new(Vec3::new(-1.0, -2.0, -3.0), Vec3::new(1.0, 2.0, 3.0))));

    let mut v = base.clone();
    v["aabb_scale"] = json!(2);
    write_json(dir, "transforms_train.json", &v);
    let ds = Dataset::load(dir, "train").expect("aabb_scale");
    assert_eq!(ds.aabb_source, AabbSource::AabbScale);
    let half = 1.0 / 0.33;
    let b = ds.scene_box().expect("box");
    assert!((b.max - Vec3::splat(half)).length() < 1e-5 && (b.min + Vec3::splat(half)).length() < 1e-5);

    v["scale"] = json!(0.5);
    v["offset"] = json!([0.5, 0.0, 1.0]);
    write_json(dir, "transforms_train.json", &v);
    let b = Dataset::load(dir, "train").expect("offset").scene_box().expect("box");
    assert!((b.center() - Vec3::new(0.0, 1.0, -1.0)).length() < 1e-6, "{b:?}");
    assert!((b.size() - Vec3::splat(4.0)).length() < 1e-6, "{b:?}");

    write_json(dir, "transforms_train.json", &base);
    let ds = Dataset::load(dir, "train").expect("cameras");
    assert_eq!(ds.aabb_source, AabbSource::Cameras);
    let b = ds.scene_box().expect("box");
    assert!(b.center().length() < 1e-4, "{b:?}");
    // radius 4, tan(0.3456) ≈ 0.36, ×1.1 → ≈ 1.58.
    let h = 0.5 * b.size().x;
    assert!((h - 4.0 * (0.5 * ANGLE_X as f32).tan() * 1.1).abs() < 1e-3, "{h}");
}

#[test]
fn cameras_only_reads_headers_and_allows_missing_images_with_declared_size() {
    let tmp = tempfile::tempdir().expect("tempdir");
    let dir = tmp.path();
    blender_dataset(dir, "test", 2, 12, 10);
    let cams = Dataset::load_cameras_only(dir, "test").expect("cameras");
    let full = Dataset::load(dir, "test").expect("full");
    assert_eq!(cams.frames.len(), 2);
    for (c, f) in cams.frames.iter().zip(&full.frames) {
        assert_eq!(c.camera, f.camera);
        assert_eq!(c.name, f.name);
        assert_eq!(c.image_path, f.image_path);
        assert!(c.image_exists);
    }
    assert_eq!(cams.aabb, full.aabb);

    // No images: fine when w, h are declared, an error otherwise.
    let mut v = blender_json("render", 2);
    write_json(dir, "transforms_render.json", &v);
    let e = Dataset::load_cameras_only(dir, "render").expect_err("no size");
    assert!(e.to_string().contains("frames[0].file_path") && e.to_string().contains("render/r_0.png"), "{e}");
    v["w"] = json!(32);
    v["h"] = json!(24);
    write_json(dir, "transforms_render.json", &v);
    let cams = Dataset::load_cameras_only(dir, "render").expect("declared size");
    let c = &cams.frames[1];
    assert!(!c.image_exists);
    assert_eq!(c.name, "r_1");
    assert_eq!(c.image_path, dir.join("./render/r_1.png"));
    assert_eq!((c.camera.width, c.camera.height, c.camera.cx), (32, 24, 16.0));
    assert!(Dataset::load(dir, "render").is_err());

    // A present image must still match the declared size.
    let mut v = blender_json("test", 2);
    v["w"] = json!(13);
    write_json(dir, "transforms_test.json", &v);
    let e = Dataset::load_cameras_only(dir, "test").expect_err("size");
    assert!(e.to_string().contains("12×10") && e.to_string().contains("13×10"), "{e}");
}

#[test]
fn a_single_view_loads_without_a_scene_box() {
    let tmp = tempfile::tempdir().expect("tempdir");
    let dir = tmp.path();
    blender_dataset(dir, "test", 1, 4, 4);
    let ds = Dataset::load(dir, "test").expect("one view");
    assert!(ds.aabb.is_none());
    assert!(matches!(ds.aabb_source, AabbSource::Undetermined(_)));
    let e = ds.scene_box().expect_err("no box").to_string();
    assert!(e.contains("transforms_test.json") && e.contains("\"aabb\""), "{e}");
    let mut v = blender_json("test", 1);
    v["aabb"] = json!([[-1, -1, -1], [1, 1, 1]]);
    write_json(dir, "transforms_test.json", &v);
    assert!(Dataset::load_cameras_only(dir, "test").expect("cams").scene_box().is_ok());
}
