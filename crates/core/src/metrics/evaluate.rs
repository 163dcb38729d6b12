//! Scoring rendered views: every view of a dataset split, or two folders of same-named
//! PNGs, against its ground truth by PSNR, SSIM and (given the weights) LPIPS
//! (`selvedge eval`, DESIGN §8).

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use super::{psnr, ssim, Lpips, MetricError, PSNR_CAP_DB};
use crate::dataset::Dataset;
use crate::rgba::{RgbaError, RgbaImage};

/// PSNR, SSIM and LPIPS of one view.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ViewScore {
    /// The view's name: basename of its `file_path` without extension.
    pub name: String,
    /// PSNR in dB, capped at [`PSNR_CAP_DB`] (an exact match would be infinite).
    pub psnr_db: f64,
    /// SSIM in [−1, 1].
    pub ssim: f64,
    /// LPIPS (AlexNet, v0.1 heads); `None` (null) when scored without the network.
    #[serde(default)]
    pub lpips: Option<f64>,
}

/// The result of `selvedge eval`, serialised exactly as DESIGN §8 specifies:
/// `{"psnr_db": mean, "ssim": mean, "lpips": mean, "views": [{"name", "psnr_db", "ssim", "lpips"}]}`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EvalReport {
    /// Mean over views of the (capped) per-view PSNR, in dB.
    pub psnr_db: f64,
    /// Mean over views of the per-view SSIM.
    pub ssim: f64,
    /// Mean over views of the per-view LPIPS; `None` (null) when scored without it.
    #[serde(default)]
    pub lpips: Option<f64>,
    /// Per-view scores in the split's frame order.
    pub views: Vec<ViewScore>,
}

/// Errors from evaluating predictions against a dataset split.
#[derive(Debug, thiserror::Error)]
pub enum EvalError {
    /// A prediction PNG is missing or unreadable.
    #[error("prediction for view '{name}': {source}")]
    Prediction {
        /// The view.
        name: String,
        /// The load error (it names the file).
        source: RgbaError,
    },
    /// Prediction and ground truth differ in size.
    #[error(
        "{}: prediction is {}×{} but ground truth {} is {}×{}",
        pred.display(), pred_size.0, pred_size.1, truth.display(), truth_size.0, truth_size.1
    )]
    SizeMismatch {
        /// The prediction file.
        pred: PathBuf,
        /// Its (width, height).
        pred_size: (u32, u32),
        /// The ground-truth file.
        truth: PathBuf,
        /// Its (width, height).
        truth_size: (u32, u32),
    },
    /// Two frames of the split share a name, so they would share one prediction file.
    #[error("frames {} and {} both have the name '{name}' (predictions are <name>.png)",
        first.display(), second.display())]
    DuplicateName {
        /// The shared name.
        name: String,
        /// The first frame's image.
        first: PathBuf,
        /// The second frame's image.
        second: PathBuf,
    },
    /// The split has no frames.
    #[error("split '{split}' of {} has no frames to evaluate", dir.display())]
    NoViews {
        /// Dataset folder.
        dir: PathBuf,
        /// Split name.
        split: String,
    },
    /// A ground-truth PNG is unreadable.
    #[error("ground truth for view '{name}': {source}")]
    Truth {
        /// The view.
        name: String,
        /// The load error (it names the file).
        source: RgbaError,
    },
    /// The ground-truth folder could not be listed.
    #[error("{}: cannot list the folder: {source}", dir.display())]
    ReadDir {
        /// The folder.
        dir: PathBuf,
        /// The I/O error.
        source: std::io::Error,
    },
    /// The ground-truth folder holds no PNG.
    #[error("{}: no .png files to evaluate", dir.display())]
    NoImages {
        /// The folder.
        dir: PathBuf,
    },
    /// A deformed view has no rest view of the same name to find its moved region with.
    #[error("view '{name}' has no view of the same name in split '{split}' of {} (the rest views of the same cameras)", dir.display())]
    NoRestView {
        /// The view.
        name: String,
        /// The rest split.
        split: String,
        /// Its dataset folder.
        dir: PathBuf,
    },
    /// A metric failed on a view (e.g. the image is smaller than the SSIM window).
    #[error("view '{name}': {source}")]
    Metric {
        /// The view.
        name: String,
        /// The metric's error.
        source: MetricError,
    },
}

/// PSNR (dB, uncapped) and SSIM of a prediction against a ground truth, both composited
/// on the same background first. Sizes must match (the caller reports which files).
pub fn score_images(truth: &RgbaImage, pred: &RgbaImage, background: [f32; 3]) -> Result<(f64, f64), MetricError> {
    if (truth.width, truth.height) != (pred.width, pred.height) {
        return Err(MetricError::LengthMismatch { a: truth.data.len(), b: pred.data.len() });
    }
    let t = truth.composite(background);
    let p = pred.composite(background);
    let psnr_db = psnr(&t, &p)?;
    let s = ssim(&t, &p, truth.width as usize, truth.height as usize, 3)?;
    Ok((psnr_db, s))
}

/// Scores every frame of `dataset` against `pred_dir/<name>.png` (as `selvedge render`
/// writes them): prediction and ground truth are composited on `background`, then PSNR,
/// SSIM and, with `lpips`, LPIPS are computed per view (views in parallel) and averaged.
/// PSNR of an exact match is stored as [`PSNR_CAP_DB`] so that the report stays valid JSON.
pub fn evaluate_split(
    dataset: &Dataset,
    pred_dir: &Path,
    background: [f32; 3],
    lpips: Option<&Lpips>,
) -> Result<EvalReport, EvalError> {
    if dataset.frames.is_empty() {
        return Err(EvalError::NoViews { dir: dataset.dir.clone(), split: dataset.split.clone() });
    }
    let mut seen: HashMap<&str, &Path> = HashMap::new();
    for f in &dataset.frames {
        if let Some(first) = seen.insert(&f.name, &f.image_path) {
            return Err(EvalError::DuplicateName {
                name: f.name.clone(),
                first: first.to_path_buf(),
                second: f.image_path.clone(),
            });
        }
    }
    let results: Vec<Result<ViewScore, EvalError>> = dataset
        .frames
        .par_iter()
        .map(|frame| {
            let pred_path = pred_dir.join(format!("{}.png", frame.name));
            score_view(&frame.name, &frame.image, &frame.image_path, &pred_path, background, lpips)
        })
        .collect();
    Ok(EvalReport::from_views(results.into_iter().collect::<Result<Vec<_>, _>>()?))
}

/// Scores two folders of same-named PNGs: every `*.png` in `gt_dir` (in name order)
/// against the file of the same name in `pred_dir`, both composited on `background`, by
/// PSNR, SSIM and (with `lpips`) LPIPS. A view's name is its file name without `.png`.
/// Files in `pred_dir` without a ground truth are ignored; a ground truth without a
/// prediction is an error naming the file.
pub fn evaluate_folders(
    gt_dir: &Path,
    pred_dir: &Path,
    background: [f32; 3],
    lpips: Option<&Lpips>,
) -> Result<EvalReport, EvalError> {
    let entries =
        std::fs::read_dir(gt_dir).map_err(|source| EvalError::ReadDir { dir: gt_dir.to_path_buf(), source })?;
    let mut names = Vec::new();
    for entry in entries {
        let entry = entry.map_err(|source| EvalError::ReadDir { dir: gt_dir.to_path_buf(), source })?;
        let path = entry.path();
        let is_png = path.extension().and_then(|e| e.to_str()).is_some_and(|e| e.eq_ignore_ascii_case("png"));
        if let (true, Some(stem)) = (is_png && path.is_file(), path.file_stem().and_then(|s| s.to_str())) {
            names.push((stem.to_string(), path.file_name().map(|f| f.to_owned()).unwrap_or_default()));
        }
    }
    if names.is_empty() {
        return Err(EvalError::NoImages { dir: gt_dir.to_path_buf() });
    }
    names.sort();
    let results: Vec<Result<ViewScore, EvalError>> = names
        .par_iter()
        .map(|(name, file)| {
            let truth_path = gt_dir.join(file);
            let truth =
                RgbaImage::load_png(&truth_path).map_err(|source| EvalError::Truth { name: name.clone(), source })?;
            score_view(name, &truth, &truth_path, &pred_dir.join(file), background, lpips)
        })
        .collect();
    Ok(EvalReport::from_views(results.into_iter().collect::<Result<Vec<_>, _>>()?))
}

/// One view: the prediction at `pred_path` against `truth` (read from `truth_path`),
/// PSNR capped at [`PSNR_CAP_DB`].
fn score_view(
    name: &str,
    truth: &RgbaImage,
    truth_path: &Path,
    pred_path: &Path,
    background: [f32; 3],
    lpips: Option<&Lpips>,
) -> Result<ViewScore, EvalError> {
    let pred =
        RgbaImage::load_png(pred_path).map_err(|source| EvalError::Prediction { name: name.to_string(), source })?;
    if (pred.width, pred.height) != (truth.width, truth.height) {
        return Err(EvalError::SizeMismatch {
            pred: pred_path.to_path_buf(),
            pred_size: (pred.width, pred.height),
            truth: truth_path.to_path_buf(),
            truth_size: (truth.width, truth.height),
        });
    }
    let metric = |source| EvalError::Metric { name: name.to_string(), source };
    let (p, s) = score_images(truth, &pred, background).map_err(metric)?;
    let lpips = match lpips {
        Some(net) => Some(lpips_of_images(net, truth, &pred, background).map_err(metric)?),
        None => None,
    };
    Ok(ViewScore { name: name.to_string(), psnr_db: p.min(PSNR_CAP_DB), ssim: s, lpips })
}

/// LPIPS of a prediction against a ground truth, both composited on the same background.
pub fn lpips_of_images(
    net: &Lpips,
    truth: &RgbaImage,
    pred: &RgbaImage,
    background: [f32; 3],
) -> Result<f64, MetricError> {
    if (truth.width, truth.height) != (pred.width, pred.height) {
        return Err(MetricError::LengthMismatch { a: truth.data.len(), b: pred.data.len() });
    }
    let (t, p) = (truth.composite(background), pred.composite(background));
    net.distance(&t, &p, truth.width as usize, truth.height as usize)
}

impl EvalReport {
    /// The report of `views` (at least one): their means and the views themselves.
    fn from_views(views: Vec<ViewScore>) -> Self {
        let n = views.len().max(1) as f64;
        let lpips = views.iter().map(|v| v.lpips).sum::<Option<f64>>().map(|s| s / n);
        EvalReport {
            psnr_db: views.iter().map(|v| v.psnr_db).sum::<f64>() / n,
            ssim: views.iter().map(|v| v.ssim).sum::<f64>() / n,
            lpips,
            views,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};

    /// A one-view-per-image dataset held in memory (ground truth need not be on disk).
    fn dataset(images: Vec<(&str, RgbaImage)>) -> Dataset {
        let frames = images
            .into_iter()
            .map(|(name, image)| crate::dataset::Frame {
                name: name.to_string(),
                image_path: PathBuf::from(format!("gt/{name}.png")),
                camera: selvedge_types::camera::Camera::from_fov_x(
                    [[1.0, 0.0, 0.0, 0.0], [0.0, 1.0, 0.0, 0.0], [0.0, 0.0, 1.0, 4.0]],
                    0.7,
                    image.width,
                    image.height,
                ),
                image,
            })
            .collect();
        Dataset {
            dir: PathBuf::from("ds"),
            split: "test".into(),
            json_path: PathBuf::from("ds/transforms_test.json"),
            frames,
            aabb: None,
            aabb_source: crate::dataset::AabbSource::Undetermined("test".into()),
        }
    }

    fn rgba_image(rng: &mut rand_pcg::Pcg64, w: u32, h: u32) -> RgbaImage {
        RgbaImage::from_raw(w, h, (0..w * h * 4).map(|_| rng.gen::<u8>()).collect()).expect("len")
    }

    #[test]
    fn evaluate_split_scores_views_and_caps_exact_matches() {
        let mut rng = rand_pcg::Pcg64::seed_from_u64(3);
        let tmp = tempfile::tempdir().expect("tempdir");
        let a = rgba_image(&mut rng, 16, 12);
        let b = rgba_image(&mut rng, 16, 12);
        let ds = dataset(vec![("r_0", a.clone()), ("r_1", b.clone())]);
        a.save_png(&tmp.path().join("r_0.png")).expect("save");
        // The second prediction: RGB, composited on white, with a little noise.
        let bg = [1.0, 1.0, 1.0];
        let comp: Vec<f32> = b.composite(bg).iter().map(|v| v + 0.05 * (rng.gen::<f32>() - 0.5)).collect();
        let pred = RgbaImage::from_rgb_f32(16, 12, &comp).expect("len");
        pred.save_png(&tmp.path().join("r_1.png")).expect("save");

        let r = evaluate_split(&ds, tmp.path(), bg, None).expect("eval");
        assert_eq!(r.views.len(), 2);
        assert_eq!((r.views[0].name.as_str(), r.views[0].psnr_db), ("r_0", PSNR_CAP_DB));
        assert!((r.views[0].ssim - 1.0).abs() < 1e-12);
        let (p1, s1) = score_images(&b, &pred, bg).expect("score");
        assert_eq!((r.views[1].psnr_db, r.views[1].ssim), (p1, s1));
        assert!(p1 > 25.0 && p1 < 60.0 && s1 < 1.0, "{p1} {s1}");
        assert!((r.psnr_db - 0.5 * (PSNR_CAP_DB + p1)).abs() < 1e-9);
        assert!((r.ssim - 0.5 * (1.0 + s1)).abs() < 1e-12);
        let text = serde_json::to_string(&r).expect("json");
        assert!(serde_json::from_str::<EvalReport>(&text).is_ok());
    }

    #[test]
    fn evaluate_split_errors_name_the_files() {
        let mut rng = rand_pcg::Pcg64::seed_from_u64(5);
        let tmp = tempfile::tempdir().expect("tempdir");
        let ds = dataset(vec![("r_0", rgba_image(&mut rng, 16, 12))]);
        let e = evaluate_split(&ds, tmp.path(), [0.0; 3], None).expect_err("missing").to_string();
        assert!(e.contains("r_0") && e.contains("r_0.png"), "{e}");
        rgba_image(&mut rng, 12, 16).save_png(&tmp.path().join("r_0.png")).expect("save");
        let e = evaluate_split(&ds, tmp.path(), [0.0; 3], None).expect_err("size").to_string();
        assert!(e.contains("12×16") && e.contains("16×12") && e.contains("gt/r_0.png"), "{e}");
        let small = dataset(vec![("s", rgba_image(&mut rng, 8, 8))]);
        rgba_image(&mut rng, 8, 8).save_png(&tmp.path().join("s.png")).expect("save");
        let e = evaluate_split(&small, tmp.path(), [0.0; 3], None).expect_err("small").to_string();
        assert!(e.contains("'s'") && e.contains("11×11"), "{e}");
        let dup = dataset(vec![("d", rgba_image(&mut rng, 16, 12)), ("d", rgba_image(&mut rng, 16, 12))]);
        assert!(matches!(evaluate_split(&dup, tmp.path(), [0.0; 3], None), Err(EvalError::DuplicateName { .. })));
        assert!(matches!(evaluate_split(&dataset(vec![]), tmp.path(), [0.0; 3], None), Err(EvalError::NoViews { .. })));
    }

    #[test]
    fn report_serialises_in_the_design_shape() {
        let r = EvalReport {
            psnr_db: 30.0,
            ssim: 0.9,
            lpips: Some(0.25),
            views: vec![ViewScore { name: "r_0".into(), psnr_db: 30.0, ssim: 0.9, lpips: Some(0.25) }],
        };
        let v: serde_json::Value = serde_json::to_value(&r).expect("json");
        let want = serde_json::json!({
            "psnr_db": 30.0, "ssim": 0.9, "lpips": 0.25,
            "views": [{"name": "r_0", "psnr_db": 30.0, "ssim": 0.9, "lpips": 0.25}]
        });
        assert_eq!(v, want);
    }
}
