//! Headless output: rendered views to PNG files (RGBA8, straight alpha, so the same file
//! composites correctly on any background), and whole dataset splits rendered into a
//! folder on the CPU reference renderer or the GPU ([`render_split`]).

use selvedge_core::dataset::CameraFrame;
use selvedge_core::deform::{DeformedSampler, MapStats};
use selvedge_core::model::NerfModel;
use selvedge_core::render::{RenderOptions, RenderedView};
use selvedge_core::rgba::{RgbaError, RgbaImage};
use selvedge_types::{Clock, MonotonicClock};
use std::path::{Path, PathBuf};

use crate::gpu::{GpuContext, GpuDeformation, GpuError, GpuModel, GpuRenderer};

/// Converts a rendered view to an 8-bit image (rounded, clamped; NaN becomes 0).
pub fn to_image(view: &RenderedView) -> Result<RgbaImage, RgbaError> {
    RgbaImage::from_rgba_f32(view.width, view.height, &view.rgba)
}

/// Writes a rendered view as a PNG.
pub fn save_view(view: &RenderedView, path: &Path) -> Result<(), RgbaError> {
    to_image(view)?.save_png(path)
}

/// The GPU side of a split render: the device, the pipeline, the model on it and, for a
/// deformed render, the deformation on it.
pub struct GpuViews<'a> {
    /// The device.
    pub ctx: &'a GpuContext,
    /// The pipeline.
    pub renderer: &'a GpuRenderer,
    /// The model's buffers.
    pub model: &'a GpuModel,
    /// The deformation's buffers (the same deformation as the sampler's).
    pub deformation: Option<&'a GpuDeformation>,
}

/// One view written by [`render_split`].
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct ViewWritten {
    /// The frame's name.
    pub name: String,
    /// The PNG written.
    pub path: PathBuf,
    /// Seconds to render it.
    pub seconds: f64,
    /// Density samples per ray (CPU renderer; 0 on the GPU, which does not count them).
    pub samples_per_ray: f64,
    /// Light-decoder samples per ray of the hierarchical query's coarse pass (CPU; 0
    /// without it).
    pub coarse_samples_per_ray: f64,
}

/// What [`render_split`] did.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct SplitRendered {
    /// Views written.
    pub views: usize,
    /// Mean seconds per view, writing the PNG included.
    pub seconds_per_view: f64,
    /// Mean density samples per ray.
    pub samples_per_ray: f64,
    /// Mean light-decoder samples per ray (the hierarchical query's coarse pass).
    pub coarse_samples_per_ray: f64,
    /// How the deformed samples were mapped, over all views (CPU renderer).
    pub map_stats: MapStats,
}

/// Why a split could not be rendered.
#[derive(Debug, thiserror::Error)]
pub enum SplitError {
    /// The GPU renderer failed.
    #[error(transparent)]
    Gpu(#[from] GpuError),
    /// A PNG could not be written (the path is in the message).
    #[error("{}: {source}", path.display())]
    Write {
        /// The file.
        path: PathBuf,
        /// Why.
        source: RgbaError,
    },
}

/// Renders every frame of a split into `out/<name>.png` — on the GPU when `gpu` is given,
/// else on the CPU, deformed by `sampler` when given — calling `on_view` after each.
pub fn render_split(
    model: &NerfModel,
    frames: &[CameraFrame],
    sampler: Option<&DeformedSampler<'_>>,
    gpu: Option<&GpuViews<'_>>,
    out: &Path,
    opts: &RenderOptions,
    on_view: impl FnMut(&ViewWritten),
) -> Result<SplitRendered, SplitError> {
    let mut stats = MapStats::default();
    let mut done = render_frames(
        frames,
        out,
        |camera| {
            Ok(match (sampler, gpu) {
                (_, Some(g)) => g.renderer.render(g.ctx, model, g.model, g.deformation, camera, opts)?,
                (Some(s), None) => {
                    let d = model.render_deformed(camera, s, opts);
                    stats.merge(&d.stats);
                    d.view
                }
                (None, None) => model.render_view(camera, opts),
            })
        },
        on_view,
    )?;
    done.map_stats = stats;
    Ok(done)
}

/// Renders every frame of a split with `render` (any renderer: the NeRF, the baked
/// surface) into `out/<name>.png`, calling `on_view` after each.
pub fn render_frames(
    frames: &[CameraFrame],
    out: &Path,
    mut render: impl FnMut(&selvedge_types::Camera) -> Result<RenderedView, SplitError>,
    mut on_view: impl FnMut(&ViewWritten),
) -> Result<SplitRendered, SplitError> {
    let clock = MonotonicClock::new();
    let start = clock.now();
    let mut done = SplitRendered::default();
    for f in frames {
        let t0 = clock.now();
        let view = render(&f.camera)?;
        let seconds = clock.now().seconds_since(t0);
        let path = out.join(format!("{}.png", f.name));
        save_view(&view, &path).map_err(|source| SplitError::Write { path: path.clone(), source })?;
        done.views += 1;
        done.samples_per_ray += view.samples_per_ray();
        done.coarse_samples_per_ray += view.coarse_samples_per_ray();
        on_view(&ViewWritten {
            name: f.name.clone(),
            path,
            seconds,
            samples_per_ray: view.samples_per_ray(),
            coarse_samples_per_ray: view.coarse_samples_per_ray(),
        });
    }
    let n = done.views.max(1) as f64;
    done.seconds_per_view = clock.now().seconds_since(start) / n;
    done.samples_per_ray /= n;
    done.coarse_samples_per_ray /= n;
    Ok(done)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn view_round_trips_through_png() {
        let view = RenderedView {
            width: 2,
            height: 1,
            rgba: vec![1.0, 0.5, 0.0, 1.0, 0.2, 0.4, f32::NAN, 0.5],
            depth: vec![1.0, 2.0],
            density_samples: 0,
            colour_samples: 0,
            coarse_samples: 0,
        };
        let dir = tempfile::tempdir().expect("tempdir");
        let p = dir.path().join("v.png");
        save_view(&view, &p).expect("save");
        let img = RgbaImage::load_png(&p).expect("load");
        assert_eq!(img.data, vec![255, 128, 0, 255, 51, 102, 0, 128]);
    }
}

/// Why an animation could not be written.
#[derive(Debug, thiserror::Error)]
pub enum AnimationError {
    /// Nothing to animate.
    #[error("{0}: no frames to write")]
    Empty(PathBuf),
    /// The file could not be written.
    #[error("{path}: {message}")]
    Write {
        /// The file.
        path: PathBuf,
        /// What failed.
        message: String,
    },
}

/// Writes `frames` as one animated PNG (APNG, played in a loop at `fps`): frames smaller
/// than the largest (the interactive size while the view moved) are scaled up to it,
/// nearest pixel, so every frame fills the picture.
pub fn save_animation(frames: &[RgbaImage], fps: u16, path: &Path) -> Result<(), AnimationError> {
    let (w, h) = frames
        .iter()
        .map(|f| (f.width, f.height))
        .max_by_key(|(w, h)| u64::from(*w) * u64::from(*h))
        .ok_or_else(|| AnimationError::Empty(path.to_path_buf()))?;
    let fail = |message: String| AnimationError::Write { path: path.to_path_buf(), message };
    let file = std::fs::File::create(path).map_err(|e| fail(e.to_string()))?;
    let mut enc = png::Encoder::new(std::io::BufWriter::new(file), w, h);
    enc.set_color(png::ColorType::Rgba);
    enc.set_depth(png::BitDepth::Eight);
    let n = u32::try_from(frames.len()).map_err(|_| fail("too many frames".into()))?;
    enc.set_animated(n, 0).map_err(|e| fail(e.to_string()))?;
    enc.set_frame_delay(1, fps.max(1)).map_err(|e| fail(e.to_string()))?;
    let mut writer = enc.write_header().map_err(|e| fail(e.to_string()))?;
    for f in frames {
        let data = if (f.width, f.height) == (w, h) { f.data.clone() } else { scale_nearest(f, w, h) };
        writer.write_image_data(&data).map_err(|e| fail(e.to_string()))?;
    }
    writer.finish().map_err(|e| fail(e.to_string()))
}

/// `f` scaled to `w`×`h`, nearest pixel.
fn scale_nearest(f: &RgbaImage, w: u32, h: u32) -> Vec<u8> {
    let mut out = Vec::with_capacity((w * h * 4) as usize);
    for y in 0..h {
        let sy = (u64::from(y) * u64::from(f.height) / u64::from(h.max(1))) as u32;
        for x in 0..w {
            let sx = (u64::from(x) * u64::from(f.width) / u64::from(w.max(1))) as u32;
            let k = ((sy * f.width + sx) * 4) as usize;
            out.extend_from_slice(f.data.get(k..k + 4).unwrap_or(&[0, 0, 0, 255]));
        }
    }
    out
}
