//! The moved region of a deformed view: the pixels whose ground truth changes by more
//! than a threshold between the rest view and the deformed view of the same camera. A
//! deformed render is judged there too, because a whole-image score hides a bad dent
//! under the unchanged rest of the picture.

use std::collections::HashMap;
use std::path::Path;

use rayon::prelude::*;
use serde::Serialize;

use super::evaluate::EvalError;
use super::{MetricError, PSNR_CAP_DB};
use crate::dataset::Dataset;
use crate::rgba::RgbaImage;

/// A pixel moved when some channel of its ground truth changed by more than this (values
/// in [0, 1], composited on the background).
pub const MOVED_THRESHOLD: f32 = 0.02;

/// Which pixels moved: `rest` and `deformed` are interleaved images with `channels`
/// values per pixel; a pixel moved when any channel differs by more than `threshold`.
pub fn moved_mask(rest: &[f32], deformed: &[f32], channels: usize, threshold: f32) -> Result<Vec<bool>, MetricError> {
    if rest.len() != deformed.len() || channels == 0 || !rest.len().is_multiple_of(channels) {
        return Err(MetricError::LengthMismatch { a: rest.len(), b: deformed.len() });
    }
    Ok(rest
        .chunks_exact(channels)
        .zip(deformed.chunks_exact(channels))
        .map(|(a, b)| a.iter().zip(b).any(|(x, y)| (x - y).abs() > threshold))
        .collect())
}

/// PSNR (dB, uncapped) of `a` against `b` over the pixels of `mask` (all their channels),
/// or `None` when the mask is empty. The same definition as [`super::psnr`]: with every
/// pixel in the mask the two agree.
///
/// ```
/// use selvedge_core::metrics::{psnr, psnr_masked};
/// let (a, b) = ([0.2f32, 0.4, 0.6, 0.8], [0.3f32, 0.4, 0.6, 0.6]);
/// assert_eq!(psnr_masked(&a, &b, &[true, true], 2)?, Some(psnr(&a, &b)?));
/// assert!((psnr_masked(&a, &b, &[true, false], 2)?.unwrap_or(0.0) - 23.0103).abs() < 1e-3);
/// assert_eq!(psnr_masked(&a, &b, &[false, false], 2)?, None);
/// # Ok::<(), selvedge_core::metrics::MetricError>(())
/// ```
pub fn psnr_masked(a: &[f32], b: &[f32], mask: &[bool], channels: usize) -> Result<Option<f64>, MetricError> {
    if a.len() != b.len() || a.len() != mask.len() * channels {
        return Err(MetricError::LengthMismatch { a: a.len(), b: b.len() });
    }
    let (mut sse, mut n) = (0.0f64, 0usize);
    for (k, ((pa, pb), _)) in
        a.chunks_exact(channels).zip(b.chunks_exact(channels)).zip(mask).enumerate().filter(|(_, (_, m))| **m)
    {
        for (c, (&x, &y)) in pa.iter().zip(pb).enumerate() {
            if !(x.is_finite() && y.is_finite()) {
                let value = if x.is_finite() { y } else { x };
                return Err(MetricError::NonFinite { index: k * channels + c, value });
            }
            let d = f64::from(x) - f64::from(y);
            sse += d * d;
            n += 1;
        }
    }
    if n == 0 {
        return Ok(None);
    }
    let mse = sse / n as f64;
    Ok(Some(if mse == 0.0 { f64::INFINITY } else { -10.0 * mse.log10() }))
}

/// One view's moved region and its score.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct MovedView {
    /// The view's name.
    pub name: String,
    /// Share of its pixels that moved.
    pub moved_fraction: f64,
    /// PSNR over them, capped at [`PSNR_CAP_DB`] (`None`: nothing moved in this view).
    pub psnr_db: Option<f64>,
}

/// The moved-region scores of a deformed split.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct MovedReport {
    /// Mean PSNR over the views where something moved, dB (`None`: nothing moved).
    pub psnr_db: Option<f64>,
    /// Mean share of moved pixels over the views.
    pub moved_fraction: f64,
    /// The threshold a pixel's ground truth had to change by.
    pub threshold: f32,
    /// Per view, in the split's order.
    pub views: Vec<MovedView>,
}

/// Scores `pred_dir/<name>.png` against the deformed split `deformed` over each view's
/// moved region, found against the view of the same name in `rest` (the same camera at
/// rest); everything is composited on `background` first.
pub fn evaluate_moved(
    deformed: &Dataset,
    rest: &Dataset,
    pred_dir: &Path,
    background: [f32; 3],
    threshold: f32,
) -> Result<MovedReport, EvalError> {
    if deformed.frames.is_empty() {
        return Err(EvalError::NoViews { dir: deformed.dir.clone(), split: deformed.split.clone() });
    }
    let rest_by_name: HashMap<&str, &crate::dataset::Frame> =
        rest.frames.iter().map(|f| (f.name.as_str(), f)).collect();
    let views: Vec<Result<MovedView, EvalError>> = deformed
        .frames
        .par_iter()
        .map(|frame| {
            let name = frame.name.clone();
            let r = rest_by_name.get(frame.name.as_str()).ok_or_else(|| EvalError::NoRestView {
                name: name.clone(),
                split: rest.split.clone(),
                dir: rest.dir.clone(),
            })?;
            let metric = |source| EvalError::Metric { name: name.clone(), source };
            let pred_path = pred_dir.join(format!("{}.png", frame.name));
            let pred = RgbaImage::load_png(&pred_path)
                .map_err(|source| EvalError::Prediction { name: name.clone(), source })?;
            for (img, path) in [(&pred, &pred_path), (&r.image, &r.image_path)] {
                if (img.width, img.height) != (frame.image.width, frame.image.height) {
                    return Err(EvalError::SizeMismatch {
                        pred: path.clone(),
                        pred_size: (img.width, img.height),
                        truth: frame.image_path.clone(),
                        truth_size: (frame.image.width, frame.image.height),
                    });
                }
            }
            let truth = frame.image.composite(background);
            let mask = moved_mask(&r.image.composite(background), &truth, 3, threshold).map_err(metric)?;
            let psnr = psnr_masked(&truth, &pred.composite(background), &mask, 3).map_err(metric)?;
            let moved = mask.iter().filter(|m| **m).count() as f64 / mask.len().max(1) as f64;
            Ok(MovedView { name, moved_fraction: moved, psnr_db: psnr.map(|p| p.min(PSNR_CAP_DB)) })
        })
        .collect();
    let views = views.into_iter().collect::<Result<Vec<_>, _>>()?;
    let scored: Vec<f64> = views.iter().filter_map(|v| v.psnr_db).collect();
    Ok(MovedReport {
        psnr_db: (!scored.is_empty()).then(|| scored.iter().sum::<f64>() / scored.len() as f64),
        moved_fraction: views.iter().map(|v| v.moved_fraction).sum::<f64>() / views.len() as f64,
        threshold,
        views,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_moved_region_is_where_the_truth_changed_and_is_scored_there_alone() {
        // 4 pixels, RGB: pixel 1 changes by 0.5 in red, pixel 2 by 0.01 (under 0.02).
        let rest = [0.1f32, 0.1, 0.1, 0.2, 0.2, 0.2, 0.3, 0.3, 0.3, 0.4, 0.4, 0.4];
        let mut deformed = rest;
        deformed[3] += 0.5;
        deformed[6] += 0.01;
        let mask = moved_mask(&rest, &deformed, 3, MOVED_THRESHOLD).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(mask, [false, true, false, false]);
        // A prediction that kept the rest pose: right everywhere but the moved pixel, where
        // its error is 0.5 in one of 3 values: MSE 0.25 / 3 → 10.79 dB.
        let p = psnr_masked(&deformed, &rest, &mask, 3).unwrap_or_else(|e| panic!("{e}"));
        assert!((p.unwrap_or(0.0) - 10.0 * (3.0f64 / 0.25).log10()).abs() < 1e-4, "{p:?}");
        assert!(psnr_masked(&deformed, &rest, &mask[..3], 3).is_err());
        let mut nan = deformed;
        nan[4] = f32::NAN;
        assert!(psnr_masked(&nan, &rest, &mask, 3).is_err());
    }

    /// A one-frame split named `split` holding `image` as view `r_0`.
    fn split(split: &str, image: RgbaImage) -> Dataset {
        let camera = selvedge_types::camera::Camera::from_fov_x(
            [[1.0, 0.0, 0.0, 0.0], [0.0, 1.0, 0.0, 0.0], [0.0, 0.0, 1.0, 4.0]],
            0.7,
            image.width,
            image.height,
        );
        Dataset {
            dir: "ds".into(),
            split: split.into(),
            json_path: format!("ds/transforms_{split}.json").into(),
            frames: vec![crate::dataset::Frame { name: "r_0".into(), image_path: "ds/r_0.png".into(), camera, image }],
            aabb: None,
            aabb_source: crate::dataset::AabbSource::Undetermined(split.into()),
        }
    }

    #[test]
    fn a_render_that_kept_the_rest_pose_scores_low_in_the_moved_region_only() {
        // 16×16 grey; the deformed truth darkens a 4×4 block (the dent).
        let grey = |dent: bool| {
            let mut d = Vec::new();
            for y in 0..16u32 {
                for x in 0..16u32 {
                    let v = if dent && (6..10).contains(&x) && (6..10).contains(&y) { 60 } else { 160 };
                    d.extend([v, v, v, 255]);
                }
            }
            RgbaImage::from_raw(16, 16, d).unwrap_or_else(|e| panic!("{e}"))
        };
        let dir = tempfile::tempdir().unwrap_or_else(|e| panic!("{e}"));
        grey(false).save_png(&dir.path().join("r_0.png")).unwrap_or_else(|e| panic!("{e}"));
        let r = evaluate_moved(
            &split("deformed_test", grey(true)),
            &split("test", grey(false)),
            dir.path(),
            [1.0; 3],
            MOVED_THRESHOLD,
        )
        .unwrap_or_else(|e| panic!("{e}"));
        // 16 of 256 pixels moved, each off by 100/255: 8.13 dB there.
        assert!((r.moved_fraction - 16.0 / 256.0).abs() < 1e-12, "{r:?}");
        let want = -20.0 * (100.0f64 / 255.0).log10();
        assert!((r.psnr_db.unwrap_or(0.0) - want).abs() < 1e-3, "{r:?} vs {want}");
        // A missing rest view is named.
        let mut other = split("test", grey(false));
        other.frames[0].name = "r_9".into();
        let e = evaluate_moved(&split("deformed_test", grey(true)), &other, dir.path(), [1.0; 3], MOVED_THRESHOLD)
            .map(|_| ())
            .unwrap_err()
            .to_string();
        assert!(e.contains("r_0") && e.contains("'test'"), "{e}");
    }
}
