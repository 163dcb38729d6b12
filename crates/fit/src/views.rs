//! The observations a fit matches: every pixel of the chosen views of a deformed split,
//! composited on one background, and a sampler that draws mini-batches of them.
//!
//! A press moves a small part of the picture, so uniform batches would spend most rays
//! where nothing changed. Pixels are drawn with probability p ∝ r + r̄, r the pixel's
//! difference from the rest model's render of the same view and r̄ its mean (half the
//! draws follow the change, half are spread over the views, so the parts that did not
//! move keep the field at rest there), and carry the importance weight 1/(N p): the batch
//! loss is an unbiased estimate of the mean over all N pixels, whatever the draw.

use rand::Rng;
use selvedge_core::dataset::Dataset;
use selvedge_core::deform::{PixelTarget, SheetDeformation};
use selvedge_core::model::NerfModel;
use selvedge_core::render::RenderOptions;
use selvedge_core::rgba::RgbaImage;
use selvedge_types::camera::Camera;

use crate::FitError;

/// Which frames of the split a fit sees.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum ViewSelection {
    /// Every frame.
    All,
    /// These frame indices (in file order).
    Indices(Vec<usize>),
}

impl ViewSelection {
    /// Parses `--views`: comma-separated frame indices (`0,3,7`).
    pub fn parse(list: &str) -> Result<Self, FitError> {
        let mut out = Vec::new();
        for part in list.split(',').map(str::trim).filter(|p| !p.is_empty()) {
            let i = part
                .parse::<usize>()
                .map_err(|_| FitError::Views(format!("--views: {part:?} is not a frame index (e.g. --views 0,3,7)")))?;
            if !out.contains(&i) {
                out.push(i);
            }
        }
        if out.is_empty() {
            return Err(FitError::Views("--views: no frame index given (e.g. --views 0,3,7)".into()));
        }
        Ok(ViewSelection::Indices(out))
    }

    /// The chosen indices of a split of `frames` frames; errors name the first index out
    /// of range.
    pub fn indices(&self, frames: usize) -> Result<Vec<usize>, FitError> {
        match self {
            ViewSelection::All => Ok((0..frames).collect()),
            ViewSelection::Indices(v) => {
                if let Some(bad) = v.iter().find(|&&i| i >= frames) {
                    return Err(FitError::Views(format!(
                        "view {bad} is not in the split, which has {frames} frames (indices 0..{})",
                        frames.saturating_sub(1)
                    )));
                }
                Ok(v.clone())
            }
        }
    }
}

/// One observed pixel.
#[derive(Debug, Clone, Copy)]
struct Pixel {
    view: u32,
    x: u32,
    y: u32,
    rgb: [f32; 3],
}

/// The pixels of the fit views and the distribution batches are drawn from.
#[derive(Debug, Clone)]
pub struct FitViews {
    cameras: Vec<Camera>,
    names: Vec<String>,
    pixels: Vec<Pixel>,
    /// Cumulative draw probabilities, one per pixel (the last is 1).
    cumulative: Vec<f64>,
    /// Importance weight 1/(N p) per pixel.
    weights: Vec<f32>,
    background: [f32; 3],
    /// Per-pixel difference from the rest render (RMS over channels).
    residual: Vec<f32>,
    /// Its mean.
    rest_difference: f64,
}

impl FitViews {
    /// The chosen frames of `dataset` composited on `background`, with their draw
    /// probabilities from `model`'s rest render of each (module docs).
    pub fn new(
        model: &NerfModel,
        dataset: &Dataset,
        selection: &ViewSelection,
        background: [f32; 3],
    ) -> Result<Self, FitError> {
        let chosen = selection.indices(dataset.frames.len())?;
        if chosen.is_empty() {
            return Err(FitError::Views(format!(
                "split {:?} of {} has no frames to fit to",
                dataset.split,
                dataset.dir.display()
            )));
        }
        let frames: Vec<_> = chosen.iter().map(|&i| &dataset.frames[i]).collect();
        Self::from_images(model, frames.iter().map(|f| (f.name.clone(), f.camera, &f.image)), background)
    }

    /// Views given as (name, camera, image) (an image the camera's size), composited on
    /// `background`.
    pub fn from_images<'a>(
        model: &NerfModel,
        views: impl IntoIterator<Item = (String, Camera, &'a RgbaImage)>,
        background: [f32; 3],
    ) -> Result<Self, FitError> {
        let mut cameras = Vec::new();
        let mut names = Vec::new();
        let mut pixels = Vec::new();
        let mut residual = Vec::new();
        let opts = RenderOptions::default();
        for (v, (name, camera, image)) in views.into_iter().enumerate() {
            let (w, h) = (camera.width, camera.height);
            if (image.width, image.height) != (w, h) {
                return Err(FitError::Views(format!(
                    "view {name}: the image is {}×{} but its camera {w}×{h}",
                    image.width, image.height
                )));
            }
            let observed = image.composite(background);
            let rest = model.render_view(&camera, &opts);
            for y in 0..h {
                for x in 0..w {
                    let p = (y * w + x) as usize;
                    let rgb = [observed[3 * p], observed[3 * p + 1], observed[3 * p + 2]];
                    let a = rest.rgba[4 * p + 3];
                    let mut d = 0.0;
                    for c in 0..3 {
                        let r = rest.rgba[4 * p + c] * a + background[c] * (1.0 - a);
                        d += f64::from(r - rgb[c]).powi(2);
                    }
                    residual.push((d / 3.0).sqrt());
                    pixels.push(Pixel { view: v as u32, x, y, rgb });
                }
            }
            cameras.push(camera);
            names.push(name);
        }
        if pixels.is_empty() {
            return Err(FitError::Views("no pixels to fit to".into()));
        }
        let n = pixels.len() as f64;
        let mean = residual.iter().sum::<f64>() / n;
        let floor = mean.max(1e-6);
        let total: f64 = residual.iter().map(|r| r + floor).sum();
        let mut cumulative = Vec::with_capacity(pixels.len());
        let mut weights = Vec::with_capacity(pixels.len());
        let mut acc = 0.0;
        for r in &residual {
            let p = (r + floor) / total;
            acc += p;
            cumulative.push(acc);
            weights.push((1.0 / (n * p)) as f32);
        }
        if let Some(last) = cumulative.last_mut() {
            *last = 1.0;
        }
        let residual = residual.iter().map(|&r| r as f32).collect();
        Ok(FitViews { cameras, names, pixels, cumulative, weights, background, residual, rest_difference: mean })
    }

    /// Number of observed pixels.
    pub fn len(&self) -> usize {
        self.pixels.len()
    }

    /// Whether there are no pixels.
    pub fn is_empty(&self) -> bool {
        self.pixels.is_empty()
    }

    /// The fit views' cameras.
    pub fn cameras(&self) -> &[Camera] {
        &self.cameras
    }

    /// The fit views' frame names.
    pub fn names(&self) -> &[String] {
        &self.names
    }

    /// The background everything is composited on.
    pub fn background(&self) -> [f32; 3] {
        self.background
    }

    /// Mean RMS difference of the observations from the rest render: how much the views
    /// show the sheet moved (near the model's own error when they do not).
    pub fn rest_difference(&self) -> f64 {
        self.rest_difference
    }

    /// `n` pixels drawn from the importance distribution, with their weights.
    pub fn batch(&self, rng: &mut impl Rng, n: usize) -> Vec<PixelTarget> {
        (0..n)
            .map(|_| {
                let u: f64 = rng.gen();
                let k = self.cumulative.partition_point(|&c| c < u).min(self.pixels.len() - 1);
                self.target(k, self.weights[k])
            })
            .collect()
    }

    /// Every `stride`-th pixel with weight 1 (a fixed, unweighted sample for reporting).
    pub fn every(&self, stride: usize) -> Vec<PixelTarget> {
        (0..self.pixels.len()).step_by(stride.max(1)).map(|k| self.target(k, 1.0)).collect()
    }

    fn target(&self, k: usize, weight: f32) -> PixelTarget {
        let p = self.pixels[k];
        PixelTarget {
            ray: self.cameras[p.view as usize].pixel_ray(p.x, p.y),
            rgb: p.rgb,
            background: self.background,
            weight,
        }
    }

    /// Where on the rest sheet the views changed most: the residual-weighted mean of the
    /// material points that the most-changed pixels' rays hit (the top `fraction` of
    /// pixels by difference from the rest render), or `None` when none of them hits.
    /// Seeds a load fit where the change is.
    pub fn change_centre(&self, rest: &SheetDeformation<'_>, fraction: f64) -> Option<[f64; 2]> {
        let mut order: Vec<usize> = (0..self.pixels.len()).collect();
        order.sort_by(|a, b| self.residual[*b].total_cmp(&self.residual[*a]));
        let take = ((fraction.clamp(0.0, 1.0) * order.len() as f64).ceil() as usize).clamp(1, order.len());
        let (mut acc, mut wsum) = ([0.0f64; 2], 0.0);
        for &k in &order[..take] {
            let p = self.pixels[k];
            let ray = self.cameras[p.view as usize].pixel_ray(p.x, p.y);
            if let Some(hit) = rest.intersect(&ray, 0.0, 1e3) {
                let w = f64::from(self.residual[k]);
                acc[0] += w * hit.material[0];
                acc[1] += w * hit.material[1];
                wsum += w;
            }
        }
        (wsum > 0.0).then(|| [acc[0] / wsum, acc[1] / wsum])
    }

    /// The observed image of fit view `v`, composited (RGB, 3 floats per pixel).
    pub fn observed(&self, v: usize) -> Vec<f32> {
        self.pixels.iter().filter(|p| p.view as usize == v).flat_map(|p| p.rgb).collect()
    }
}
