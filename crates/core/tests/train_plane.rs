//! End-to-end on an analytic scene: a textured square rendered by exact ray–plane
//! intersection, trained for a few hundred steps, rendered and scored. Asserts a PSNR
//! floor and that training is deterministic for a seed and thread count.

use glam::Vec3;
use selvedge_core::checkpoint;
use selvedge_core::config::{HashGridConfig, ModelConfig, TrainConfig};
use selvedge_core::dataset::{AabbSource, Dataset, Frame};
use selvedge_core::metrics::psnr;
use selvedge_core::render::RenderOptions;
use selvedge_core::rgba::RgbaImage;
use selvedge_core::train::Trainer;
use selvedge_core::NerfModel;
use selvedge_types::camera::{Aabb, Camera};
use std::path::PathBuf;

/// Colour of the square at (x, y) ∈ [−0.5, 0.5]²: smooth bands and a disc.
fn albedo(x: f32, y: f32) -> [f32; 3] {
    let disc = ((x - 0.1).powi(2) + (y + 0.05).powi(2) < 0.04) as i32 as f32;
    [0.2 + 0.6 * (3.0 * x).sin().abs(), 0.3 + 0.5 * disc, 0.7 - 0.5 * (y + 0.5)]
}

/// Exact render: 4×4 supersampled coverage and colour of the square z = 0.
fn render_truth(cam: &Camera) -> RgbaImage {
    let (w, h) = (cam.width, cam.height);
    let mut rgba = vec![0f32; (w * h * 4) as usize];
    for j in 0..h {
        for i in 0..w {
            let mut acc = [0f32; 4];
            for sy in 0..4 {
                for sx in 0..4 {
                    let r = cam.ray_through(i as f32 + (sx as f32 + 0.5) / 4.0, j as f32 + (sy as f32 + 0.5) / 4.0);
                    if r.dir.z.abs() < 1e-6 {
                        continue;
                    }
                    let t = -r.origin.z / r.dir.z;
                    let p = r.at(t);
                    if t > 0.0 && p.x.abs() <= 0.5 && p.y.abs() <= 0.5 {
                        let c = albedo(p.x, p.y);
                        acc[0] += c[0];
                        acc[1] += c[1];
                        acc[2] += c[2];
                        acc[3] += 1.0;
                    }
                }
            }
            let px = &mut rgba[((j * w + i) * 4) as usize..((j * w + i) * 4 + 4) as usize];
            if acc[3] > 0.0 {
                for c in 0..3 {
                    px[c] = acc[c] / acc[3];
                }
            }
            px[3] = acc[3] / 16.0;
        }
    }
    RgbaImage::from_rgba_f32(w, h, &rgba).expect("image")
}

fn camera(k: u32, n: u32, res: u32) -> Camera {
    let a = k as f32 / n as f32 * std::f32::consts::TAU;
    let eye = Vec3::new(0.6 * a.cos(), 0.6 * a.sin(), 1.6);
    Camera::look_at(eye, Vec3::ZERO, Vec3::Y, 0.9, res, res)
}

fn dataset(n: u32, res: u32, offset: u32) -> Dataset {
    let frames = (0..n)
        .map(|k| {
            let cam = camera(2 * k + offset, 2 * n, res);
            Frame { name: format!("r_{k}"), image_path: PathBuf::new(), camera: cam, image: render_truth(&cam) }
        })
        .collect();
    Dataset {
        dir: PathBuf::new(),
        split: "train".into(),
        json_path: PathBuf::new(),
        frames,
        aabb: Some(Aabb::new(Vec3::new(-0.6, -0.6, -0.15), Vec3::new(0.6, 0.6, 0.15))),
        aabb_source: AabbSource::Explicit,
    }
}

fn config() -> ModelConfig {
    ModelConfig {
        grid: HashGridConfig {
            levels: 8,
            features_per_level: 2,
            log2_table_size: 14,
            base_resolution: 8,
            finest_resolution: 128,
        },
        density_hidden: 32,
        colour_hidden: 32,
        colour_layers: 1,
        occupancy_resolution: 32,
        steps_per_diagonal: 256,
    }
}

fn train(data: &Dataset, steps: u32, seed: u64) -> NerfModel {
    let aabb = data.aabb.expect("box");
    let model = NerfModel::new(config(), aabb, seed);
    let cfg = TrainConfig { samples_per_batch: 1 << 13, occupancy_warmup: 64, ..TrainConfig::default() };
    let mut t = Trainer::new(model, data, cfg, seed);
    for s in 0..steps {
        t.step(s as f32 / steps as f32);
    }
    t.into_model()
}

#[test]
fn trains_renders_and_scores_above_a_floor_deterministically() {
    let pool = rayon::ThreadPoolBuilder::new().num_threads(2).build().expect("pool");
    pool.install(|| {
        let train_set = dataset(12, 32, 0);
        let test_set = dataset(2, 32, 1);
        let model = train(&train_set, 1200, 5);
        let mut scores = Vec::new();
        for f in &test_set.frames {
            let v = model.render_view(&f.camera, &RenderOptions::default());
            let img = RgbaImage::from_rgba_f32(v.width, v.height, &v.rgba).expect("img");
            scores.push(psnr(&f.image.composite([1.0; 3]), &img.composite([1.0; 3])).expect("psnr"));
        }
        let mean = scores.iter().sum::<f64>() / scores.len() as f64;
        assert!(mean >= 30.0, "held-out PSNR {mean:.2} dB below the 30 dB floor ({scores:?})");
        // Empty space was carved out of the occupancy grid (all cells start occupied; the
        // space behind the square is never seen and may stay occupied).
        let occ = model.occupancy.occupied_count() as f64 / model.occupancy.len() as f64;
        assert!(occ < 0.75, "occupied fraction {occ}");
        // Save → load renders bit-identically.
        let bytes = checkpoint::to_bytes(&model, &[]).expect("bytes");
        let loaded = checkpoint::from_bytes(&bytes, std::path::Path::new("mem")).expect("load");
        let cam = test_set.frames[0].camera;
        assert_eq!(
            model.render_view(&cam, &RenderOptions::default()).rgba,
            loaded.render_view(&cam, &RenderOptions::default()).rgba
        );
        // Same seed and thread count: the same model, bit for bit.
        let again = train(&train_set, 40, 9);
        let twice = train(&train_set, 40, 9);
        assert_eq!(again.field.grid.params, twice.field.grid.params);
        assert_eq!(again.field.colour.params, twice.field.colour.params);
        let other = train(&train_set, 40, 10);
        assert_ne!(again.field.colour.params, other.field.colour.params);
    });
}

/// A step budget ends at exactly that step, on a virtual clock the held-out view is scored
/// at every interval boundary and once at the end, and the run equals stepping by hand.
#[test]
fn a_budgeted_run_scores_its_holdout_and_equals_stepping_by_hand() {
    use selvedge_core::train::{train_within, Budget, Holdout, TrainEvent};
    use selvedge_types::{Clock, VirtualClock};
    let pool = rayon::ThreadPoolBuilder::new().num_threads(2).build().expect("pool");
    pool.install(|| {
        let train_set = dataset(6, 24, 0);
        let test_set = dataset(1, 24, 1);
        let frame = &test_set.frames[0];
        let holdout = Holdout { camera: frame.camera, truth: frame.image.clone(), every_s: 0.004 };
        let aabb = train_set.aabb.expect("box");
        let cfg = TrainConfig { samples_per_batch: 1 << 12, occupancy_warmup: 16, ..TrainConfig::default() };
        let mut trainer = Trainer::new(NerfModel::new(config(), aabb, 3), &train_set, cfg, 3);
        // A clock that moves 1 ms per reading: the run sees time pass without a wall clock.
        struct Ticking(VirtualClock);
        impl Clock for Ticking {
            fn now(&self) -> selvedge_types::Timestamp {
                self.0.advance(1_000_000);
                self.0.now()
            }
        }
        let clock = Ticking(VirtualClock::new());
        let (mut steps, mut scores) = (0, 0);
        let out = train_within(&mut trainer, Budget::Steps(30), Some(&holdout), &clock, |e| match e {
            TrainEvent::Step { .. } => steps += 1,
            TrainEvent::Holdout(_) => scores += 1,
        });
        assert_eq!((out.steps, steps), (30, 30));
        assert!(scores >= 3, "{scores} held-out scores");
        assert_eq!(out.curve.len(), scores + 1, "the final score ends the curve");
        let last = out.holdout_psnr_db.expect("a held-out view was given");
        assert_eq!(out.curve.last().map(|c| c.holdout_psnr_db), Some(last));
        assert!(last.is_finite() && out.rays > 0 && out.samples > 0 && out.marched >= out.samples);
        // The same steps taken by hand give the same model.
        let mut by_hand = Trainer::new(NerfModel::new(config(), aabb, 3), &train_set, cfg, 3);
        for s in 0..30 {
            by_hand.step(s as f32 / 30.0);
        }
        assert_eq!(by_hand.model().field.grid.params, trainer.model().field.grid.params);
    });
}
