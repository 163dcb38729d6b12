//! What a training run starts from ([`TrainingSetup`]): a dataset's training split, a
//! fresh model sized for its scene box and cameras, and the first view of a held-out
//! split to score progress on — the same for `selvedge train` and the demo.

use std::path::{Path, PathBuf};

use selvedge_types::camera::Camera;

use super::session::Holdout;
use crate::dataset::{split_json_path, Dataset, DatasetError};
use crate::model::NerfModel;
use crate::rgba::RgbaImage;
use crate::ModelConfig;

/// Why a dataset cannot be trained on.
#[derive(Debug, thiserror::Error)]
pub enum SetupError {
    /// The training split could not be read.
    #[error("loading the training split of {}", dir.display())]
    Dataset {
        /// The dataset folder.
        dir: PathBuf,
        /// What went wrong.
        source: DatasetError,
    },
    /// The training split lists no frames.
    #[error("{}: the training split has no frames", .0.display())]
    NoFrames(PathBuf),
    /// Neither the file nor its cameras give the scene box.
    #[error("{}: could not determine the scene box (add \"aabb\" or \"aabb_scale\")", .0.display())]
    NoSceneBox(PathBuf),
}

/// A model ready to be fitted to a dataset.
#[derive(Debug)]
pub struct TrainingSetup {
    /// The training split.
    pub data: Dataset,
    /// The untrained model, seeded.
    pub model: NerfModel,
    /// The held-out view scored during training, if the split exists and could be read.
    pub holdout: Option<Holdout>,
    /// Why a held-out split that exists could not be used (training goes on without it).
    pub holdout_problem: Option<String>,
}

impl TrainingSetup {
    /// Loads `dir`'s training split and the first view of `holdout_split` (scored every
    /// `every_s` seconds of training), and makes a model for the scene with `seed`.
    pub fn load(dir: &Path, seed: u64, holdout_split: &str, every_s: f64) -> Result<Self, SetupError> {
        let data =
            Dataset::load(dir, "train").map_err(|source| SetupError::Dataset { dir: dir.to_path_buf(), source })?;
        if data.frames.is_empty() {
            return Err(SetupError::NoFrames(data.json_path.clone()));
        }
        let aabb = data.aabb.ok_or_else(|| SetupError::NoSceneBox(data.json_path.clone()))?;
        let (holdout, holdout_problem) = match first_view(dir, holdout_split) {
            Ok(Some((camera, truth))) => (Some(Holdout { camera, truth, every_s }), None),
            Ok(None) => (None, None),
            Err(e) => (None, Some(e)),
        };
        let cameras: Vec<_> = data.frames.iter().map(|f| f.camera).collect();
        let model = NerfModel::new(ModelConfig::for_scene(&aabb, &cameras), aabb, seed);
        Ok(TrainingSetup { data, model, holdout, holdout_problem })
    }
}

/// The first view (camera and image) of `split`: only that view is loaded. `None` when
/// the dataset has no such split; an error when it exists but cannot be read.
fn first_view(dir: &Path, split: &str) -> Result<Option<(Camera, RgbaImage)>, String> {
    // split_json_path fails exactly when the split's file does not exist.
    if split_json_path(dir, split).is_err() {
        return Ok(None);
    }
    let cams = Dataset::load_cameras_only(dir, split).map_err(|e| e.to_string())?;
    let f = cams.frames.into_iter().next().ok_or_else(|| format!("split {split:?} has no frames"))?;
    let img = RgbaImage::load_png(&f.image_path).map_err(|e| e.to_string())?;
    Ok(Some((f.camera, img)))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_missing_training_split_names_the_folder() {
        let dir = tempfile::tempdir().expect("tempdir");
        let e = TrainingSetup::load(dir.path(), 0, "test", 30.0).expect_err("no dataset");
        assert!(e.to_string().contains(&dir.path().display().to_string()), "{e}");
        // The cause (which file is missing) travels as the source, for `{:#}` chains.
        let cause = std::error::Error::source(&e).map(|c| c.to_string()).unwrap_or_default();
        assert!(cause.contains("transforms"), "{cause}");
    }
}
