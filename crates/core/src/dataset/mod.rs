//! transforms.json datasets (DESIGN §8), as instant-ngp, nerfstudio and the Blender
//! synthetic scenes write them.
//!
//! - Split files: `transforms_<split>.json` for any split name; when it is missing and
//!   `transforms.json` exists, that file serves split `train` (all its frames).
//! - Intrinsics: `camera_angle_x` (fx = fy = 0.5·w / tan(0.5·angle), principal point at
//!   the centre; `camera_angle_y` is used only without `camera_angle_x`), or
//!   `fl_x, fl_y, cx, cy, w, h`; `fl_x` wins over an angle. Any of them may also be given
//!   per frame (nerfstudio): a frame that gives a focal key of its own replaces the
//!   top-level focal form, and `cx, cy, w, h` override one by one. Image sizes missing
//!   from the file come from the PNG. Nonzero distortion (`k1..k4, p1, p2`) and fisheye
//!   models are refused, not ignored.
//! - Frames: `file_path` relative to the dataset folder, tried as written and then with
//!   `.png` appended; `transform_matrix` camera-to-world, 4×4 (or 3×4), OpenGL axes, a
//!   proper rotation (orthonormal within 1e-3, no scale or mirror). Unknown keys are
//!   ignored.
//! - Scene box, first that applies: Selvedge's top-level `"aabb": [[min], [max]]`;
//!   instant-ngp's `aabb_scale` (centre (0.5 − offset)/scale, half-extent
//!   aabb_scale/(2·scale), defaults scale 0.33 and offset 0.5, so ≈ ±1.515·aabb_scale
//!   around the origin); else derived from the cameras (see [`AabbSource::Cameras`]).
//!   When the cameras determine none (one view, parallel axes) loading still succeeds
//!   with `aabb: None`; [`Dataset::scene_box`] then returns the error.
//!   The box is per split: a renderer must use the box stored with the trained model,
//!   not the one of the split it renders.

mod error;
mod parse;
mod scene_box;
#[cfg(test)]
mod tests;

use std::path::{Path, PathBuf};

use rayon::prelude::*;

pub use error::DatasetError;
use parse::{BoxSpec, RawFrame};

use crate::rgba::RgbaImage;
use selvedge_types::camera::{Aabb, Camera};

/// Where a dataset's scene box came from.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum AabbSource {
    /// Selvedge's top-level `"aabb"` key.
    Explicit,
    /// instant-ngp's `aabb_scale` (with its `scale` / `offset`, or their defaults).
    AabbScale,
    /// Derived from the cameras: the cube around the least-squares meeting point of the
    /// optical axes, half-extent = mean camera distance × tan(half horizontal fov) × 1.1,
    /// capped at 0.9 × the nearest camera's L∞ distance so that no camera is inside.
    Cameras,
    /// The file gives no box and the cameras determine none (a single view, parallel
    /// optical axes, cameras looking outward); the reason says which. Loading still
    /// succeeds, since evaluating or rendering a split does not need the box; training
    /// does and gets the error from `scene_box()`.
    Undetermined(String),
}

/// One view of a split with its image.
#[derive(Debug, Clone)]
pub struct Frame {
    /// Basename of `file_path` without its image extension (`./test/r_0` → `r_0`); the
    /// renderer writes `<name>.png`.
    pub name: String,
    /// The image file that was read.
    pub image_path: PathBuf,
    /// The camera, its width and height those of the image.
    pub camera: Camera,
    /// The photograph (RGBA8, straight alpha; RGB files have alpha 255).
    pub image: RgbaImage,
}

/// One view of a split without its image (see [`Dataset::load_cameras_only`]).
#[derive(Debug, Clone)]
pub struct CameraFrame {
    /// As [`Frame::name`].
    pub name: String,
    /// The image file, or where it would be (with `.png` appended when `file_path` has
    /// no extension) when [`Self::image_exists`] is false.
    pub image_path: PathBuf,
    /// The camera.
    pub camera: Camera,
    /// Whether the image file exists (a split to render may come without images).
    pub image_exists: bool,
}

/// A loaded dataset split: frames with images, and the scene box.
#[derive(Debug, Clone)]
pub struct Dataset {
    /// The dataset folder.
    pub dir: PathBuf,
    /// The split name (`train`, `test`, `deformed_test`, ...).
    pub split: String,
    /// The json file the split was read from.
    pub json_path: PathBuf,
    /// The frames in file order.
    pub frames: Vec<Frame>,
    /// The scene box; `None` when [`Self::aabb_source`] is [`AabbSource::Undetermined`].
    pub aabb: Option<Aabb>,
    /// Which rule produced [`Self::aabb`].
    pub aabb_source: AabbSource,
}

/// A dataset split's cameras without images: what a renderer needs.
#[derive(Debug, Clone)]
pub struct CameraSet {
    /// The dataset folder.
    pub dir: PathBuf,
    /// The split name.
    pub split: String,
    /// The json file the split was read from.
    pub json_path: PathBuf,
    /// The frames in file order.
    pub frames: Vec<CameraFrame>,
    /// The scene box, by the same rules as [`Dataset::aabb`].
    pub aabb: Option<Aabb>,
    /// Which rule produced [`Self::aabb`].
    pub aabb_source: AabbSource,
}

/// The transforms*.json file names present in `dir`, sorted.
fn transforms_files(dir: &Path) -> Result<Vec<String>, DatasetError> {
    let rd = std::fs::read_dir(dir).map_err(|source| DatasetError::Io { path: dir.to_path_buf(), source })?;
    let mut out: Vec<String> = rd
        .filter_map(|e| e.ok())
        .filter_map(|e| e.file_name().into_string().ok())
        .filter(|n| n.starts_with("transforms") && n.ends_with(".json"))
        .collect();
    out.sort();
    Ok(out)
}

/// The json file of a split: `dir/transforms_<split>.json`, or `dir/transforms.json` for
/// split `train` when the former does not exist.
pub fn split_json_path(dir: &Path, split: &str) -> Result<PathBuf, DatasetError> {
    if split.is_empty() || split.contains(['/', '\\']) || split == "." || split == ".." {
        return Err(DatasetError::BadSplitName { split: split.to_string() });
    }
    let tried = dir.join(format!("transforms_{split}.json"));
    if tried.is_file() {
        return Ok(tried);
    }
    let single = dir.join("transforms.json");
    if split == "train" && single.is_file() {
        return Ok(single);
    }
    let found = transforms_files(dir)?;
    Err(DatasetError::MissingSplit { dir: dir.to_path_buf(), split: split.to_string(), tried, found })
}

/// Reads and parses a split file.
fn read_split(dir: &Path, split: &str) -> Result<(PathBuf, parse::ParsedSplit), DatasetError> {
    let json = split_json_path(dir, split)?;
    let text = std::fs::read_to_string(&json).map_err(|source| DatasetError::Io { path: json.clone(), source })?;
    let parsed = parse::parse_split(&json, dir, &text)?;
    Ok((json, parsed))
}

/// Checks an image's size against the file's declared `w`, `h`.
fn check_size(json: &Path, f: &RawFrame, image: &Path, width: u32, height: u32) -> Result<(), DatasetError> {
    if f.intr.size_matches(width, height) {
        return Ok(());
    }
    Err(DatasetError::ImageSize {
        json: json.to_path_buf(),
        frame: f.index,
        image: image.to_path_buf(),
        declared: (f.intr.w.unwrap_or(width), f.intr.h.unwrap_or(height)),
        actual: (width, height),
    })
}

fn missing_image(json: &Path, f: &RawFrame) -> DatasetError {
    DatasetError::MissingImage {
        json: json.to_path_buf(),
        frame: f.index,
        file_path: f.file_path.clone(),
        tried: f.candidates.clone(),
    }
}

/// The scene box by the module's priority rules.
fn scene_box<'a>(spec: BoxSpec, cams: impl IntoIterator<Item = &'a Camera>) -> (Option<Aabb>, AabbSource) {
    match spec {
        BoxSpec::Explicit(b) => (Some(b), AabbSource::Explicit),
        BoxSpec::NgpScale(b) => (Some(b), AabbSource::AabbScale),
        BoxSpec::None => match scene_box::box_from_cameras(cams) {
            Ok(b) => (Some(b), AabbSource::Cameras),
            Err(reason) => (None, AabbSource::Undetermined(reason)),
        },
    }
}

/// The box, or the error saying why there is none.
fn require_box(json: &Path, aabb: Option<Aabb>, source: &AabbSource) -> Result<Aabb, DatasetError> {
    match (aabb, source) {
        (Some(b), _) => Ok(b),
        (None, AabbSource::Undetermined(reason)) => {
            Err(DatasetError::SceneBox { json: json.to_path_buf(), reason: reason.clone() })
        }
        (None, _) => Err(DatasetError::SceneBox { json: json.to_path_buf(), reason: "no box was set".into() }),
    }
}

/// The first error in frame order, so that messages do not depend on thread timing.
fn collect_in_order<T>(results: Vec<Result<T, DatasetError>>) -> Result<Vec<T>, DatasetError> {
    results.into_iter().collect()
}

impl CameraSet {
    /// The scene box, or a [`DatasetError::SceneBox`] naming the file and saying why the
    /// cameras determine none.
    pub fn scene_box(&self) -> Result<Aabb, DatasetError> {
        require_box(&self.json_path, self.aabb, &self.aabb_source)
    }
}

impl Dataset {
    /// The scene box, or a [`DatasetError::SceneBox`] naming the file and saying why the
    /// cameras determine none (what a trainer calls).
    pub fn scene_box(&self) -> Result<Aabb, DatasetError> {
        require_box(&self.json_path, self.aabb, &self.aabb_source)
    }

    /// Loads split `split` of the dataset in `dir` with all its images (read in
    /// parallel), validating every field; see the module docs for the rules.
    pub fn load(dir: &Path, split: &str) -> Result<Dataset, DatasetError> {
        let (json, parsed) = read_split(dir, split)?;
        let results: Vec<Result<Frame, DatasetError>> = parsed
            .frames
            .par_iter()
            .map(|f| {
                let path = f.found.clone().ok_or_else(|| missing_image(&json, f))?;
                let image = RgbaImage::load_png(&path).map_err(|source| DatasetError::Image {
                    json: json.clone(),
                    frame: f.index,
                    source,
                })?;
                check_size(&json, f, &path, image.width, image.height)?;
                let camera = f.intr.camera(f.c2w, image.width, image.height);
                Ok(Frame { name: f.name.clone(), image_path: path, camera, image })
            })
            .collect();
        let frames = collect_in_order(results)?;
        let (aabb, aabb_source) = scene_box(parsed.box_spec, frames.iter().map(|f| &f.camera));
        tracing::debug!(json = %json.display(), frames = frames.len(), ?aabb, ?aabb_source, "dataset loaded");
        Ok(Dataset { dir: dir.to_path_buf(), split: split.to_string(), json_path: json, frames, aabb, aabb_source })
    }

    /// Loads only the cameras of a split. Image sizes come from `w`, `h` in the file, or
    /// else from the PNG headers (no pixels are decoded). A missing image is accepted when
    /// the file declares `w` and `h` (a split to render may have no ground truth); an
    /// existing image must match them.
    pub fn load_cameras_only(dir: &Path, split: &str) -> Result<CameraSet, DatasetError> {
        let (json, parsed) = read_split(dir, split)?;
        let results: Vec<Result<CameraFrame, DatasetError>> = parsed
            .frames
            .par_iter()
            .map(|f| {
                let (image_path, size, image_exists) = match &f.found {
                    Some(path) => {
                        let (w, h) = RgbaImage::png_dimensions(path).map_err(|source| DatasetError::Image {
                            json: json.clone(),
                            frame: f.index,
                            source,
                        })?;
                        check_size(&json, f, path, w, h)?;
                        (path.clone(), (w, h), true)
                    }
                    None => {
                        let size = f.intr.declared_size().ok_or_else(|| missing_image(&json, f))?;
                        let path = f.candidates.last().cloned().unwrap_or_default();
                        (path, size, false)
                    }
                };
                let camera = f.intr.camera(f.c2w, size.0, size.1);
                Ok(CameraFrame { name: f.name.clone(), image_path, camera, image_exists })
            })
            .collect();
        let frames = collect_in_order(results)?;
        let (aabb, aabb_source) = scene_box(parsed.box_spec, frames.iter().map(|f| &f.camera));
        Ok(CameraSet { dir: dir.to_path_buf(), split: split.to_string(), json_path: json, frames, aabb, aabb_source })
    }
}
