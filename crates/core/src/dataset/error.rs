//! Errors from loading a transforms.json dataset; every one names the file and the field.

use std::path::PathBuf;

use crate::rgba::RgbaError;

/// Why a dataset split could not be loaded. Messages name the json file and the field
/// (`frames[3].transform_matrix`, `fl_x`, ...) so a user can fix the file.
#[derive(Debug, thiserror::Error)]
pub enum DatasetError {
    /// The split has no json file; `found` lists the transforms*.json files present.
    #[error(
        "{}: no {} for split '{split}'; transforms files present: {}{}",
        dir.display(),
        tried.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default(),
        if found.is_empty() { "none".to_string() } else { found.join(", ") },
        if found.iter().any(|f| f == "transforms.json") && split != "train" {
            " (transforms.json is used only for split 'train')"
        } else {
            ""
        }
    )]
    MissingSplit {
        /// The dataset folder.
        dir: PathBuf,
        /// The split asked for.
        split: String,
        /// The file looked for.
        tried: PathBuf,
        /// Names of the transforms*.json files in the folder.
        found: Vec<String>,
    },
    /// The split name cannot form a file name (empty, or contains a path separator).
    #[error("invalid split name {split:?}: use a plain name such as train, val or test")]
    BadSplitName {
        /// The split asked for.
        split: String,
    },
    /// A file or folder could not be read.
    #[error("{}: {source}", path.display())]
    Io {
        /// The path.
        path: PathBuf,
        /// The I/O error.
        source: std::io::Error,
    },
    /// The json file is not valid JSON (serde_json's message gives line and column).
    #[error("{}: invalid JSON: {source}", path.display())]
    Json {
        /// The json file.
        path: PathBuf,
        /// The parser's error.
        source: serde_json::Error,
    },
    /// A field is missing, malformed or unsupported.
    #[error("{}: {field}: {reason}", json.display())]
    Field {
        /// The json file.
        json: PathBuf,
        /// The field, with its frame index where it is per frame (`frames[3].transform_matrix`).
        field: String,
        /// What is wrong and, where possible, how to fix it.
        reason: String,
    },
    /// A frame's image file does not exist under any of the names tried.
    #[error(
        "{}: frames[{frame}].file_path = {file_path:?}: no image file; tried {}",
        json.display(),
        tried.iter().map(|p| p.display().to_string()).collect::<Vec<_>>().join(" and ")
    )]
    MissingImage {
        /// The json file.
        json: PathBuf,
        /// Index of the frame in `frames`.
        frame: usize,
        /// The `file_path` as written.
        file_path: String,
        /// The paths tried, in order.
        tried: Vec<PathBuf>,
    },
    /// A frame's image exists but cannot be decoded.
    #[error("{}: frames[{frame}].file_path: {source}", json.display())]
    Image {
        /// The json file.
        json: PathBuf,
        /// Index of the frame in `frames`.
        frame: usize,
        /// The image error (it names the image file).
        source: RgbaError,
    },
    /// A frame's image size differs from the `w`, `h` the json declares.
    #[error(
        "{}: frames[{frame}]: image {} is {}×{} but w, h declare {}×{}",
        json.display(), image.display(), actual.0, actual.1, declared.0, declared.1
    )]
    ImageSize {
        /// The json file.
        json: PathBuf,
        /// Index of the frame in `frames`.
        frame: usize,
        /// The image file.
        image: PathBuf,
        /// (w, h) from the json.
        declared: (u32, u32),
        /// (width, height) of the image.
        actual: (u32, u32),
    },
    /// No scene box could be derived from the cameras (and the file gives none).
    #[error(
        "{}: cannot derive a scene box from the cameras: {reason}; add a top-level \
         \"aabb\": [[xmin, ymin, zmin], [xmax, ymax, zmax]]",
        json.display()
    )]
    SceneBox {
        /// The json file.
        json: PathBuf,
        /// Why the cameras do not determine a box.
        reason: String,
    },
}
