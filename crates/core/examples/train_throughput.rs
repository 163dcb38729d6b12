//! Profiling target: training throughput of the default model on an analytic textured
//! square (no files needed). `cargo run --release -p selvedge-core --example
//! train_throughput -- [steps]`; run it under `perf record` or callgrind to profile.

use glam::Vec3;
use selvedge_core::dataset::{AabbSource, Dataset, Frame};
use selvedge_core::rgba::RgbaImage;
use selvedge_core::train::Trainer;
use selvedge_core::{ModelConfig, NerfModel, TrainConfig};
use selvedge_types::camera::{Aabb, Camera};
use selvedge_types::{Clock, MonotonicClock};
use std::path::PathBuf;

fn main() {
    let steps: u32 = std::env::args().nth(1).and_then(|s| s.parse().ok()).unwrap_or(300);
    let res = 128;
    let frames: Vec<Frame> = (0..16)
        .map(|k| {
            let a = k as f32 / 16.0 * std::f32::consts::TAU;
            let cam = Camera::look_at(Vec3::new(0.5 * a.cos(), 0.5 * a.sin(), 1.8), Vec3::ZERO, Vec3::Y, 0.8, res, res);
            let mut px = vec![0f32; (res * res * 4) as usize];
            for j in 0..res {
                for i in 0..res {
                    let r = cam.pixel_ray(i, j);
                    let t = -r.origin.z / r.dir.z;
                    let p = r.at(t);
                    if p.x.abs() < 0.5 && p.y.abs() < 0.7 {
                        let o = ((j * res + i) * 4) as usize;
                        let v = ((p.x * 40.0).sin() * (p.y * 40.0).cos() * 0.4 + 0.5).clamp(0.0, 1.0);
                        px[o..o + 4].copy_from_slice(&[v, 0.5 * v + 0.2, 1.0 - v, 1.0]);
                    }
                }
            }
            Frame {
                name: format!("r_{k}"),
                image_path: PathBuf::new(),
                camera: cam,
                image: RgbaImage::from_rgba_f32(res, res, &px).expect("image"),
            }
        })
        .collect();
    let aabb = Aabb::new(Vec3::new(-0.55, -0.75, -0.25), Vec3::new(0.55, 0.75, 0.25));
    let cams: Vec<Camera> = frames.iter().map(|f| f.camera).collect();
    let data = Dataset {
        dir: PathBuf::new(),
        split: "train".into(),
        json_path: PathBuf::new(),
        frames,
        aabb: Some(aabb),
        aabb_source: AabbSource::Explicit,
    };
    let model = NerfModel::new(ModelConfig::for_scene(&aabb, &cams), aabb, 0);
    println!("parameters: {}", model.field.parameter_count());
    let mut t = Trainer::new(model, &data, TrainConfig::default(), 0);
    let clock = MonotonicClock::new();
    // Warm up past the occupancy warm-up so the measured phase is the steady state.
    for s in 0..300 {
        t.step(s as f32 / 1000.0);
    }
    let t0 = clock.now();
    let (mut samples, mut rays) = (0u64, 0u64);
    let mut last = None;
    for s in 0..steps {
        let st = t.step(0.3 + 0.7 * s as f32 / steps as f32);
        samples += st.samples as u64;
        rays += st.rays as u64;
        last = Some(st);
    }
    let secs = clock.now().seconds_since(t0);
    println!(
        "{steps} steps in {secs:.2} s: {:.3} M samples/s, {:.1} k rays/s, {:.1} samples/ray; last {last:?}",
        samples as f64 / secs / 1e6,
        rays as f64 / secs / 1e3,
        samples as f64 / rays as f64
    );
}
