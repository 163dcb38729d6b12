//! Errors of the generator; every variant that touches a file names it.

use std::path::PathBuf;

use selvedge_types::scene::SceneError;

/// Why a synthetic scene could not be built or written.
#[derive(Debug, thiserror::Error)]
pub enum SynthError {
    /// Creating a folder or writing a file failed.
    #[error("{path}: {source}")]
    Io {
        /// The file or folder.
        path: PathBuf,
        /// The operating-system error.
        #[source]
        source: std::io::Error,
    },
    /// Encoding or writing a PNG failed.
    #[error("{path}: cannot write PNG: {source}")]
    Image {
        /// The image file.
        path: PathBuf,
        /// The encoder's error.
        #[source]
        source: image::ImageError,
    },
    /// Serialising a transforms file failed.
    #[error("{path}: cannot write JSON: {source}")]
    Json {
        /// The JSON file.
        path: PathBuf,
        /// serde_json's error.
        #[source]
        source: serde_json::Error,
    },
    /// A scene file or displacement field was rejected or could not be written.
    #[error(transparent)]
    Scene(#[from] SceneError),
    /// An option is out of range.
    #[error("invalid option {option}: {message}")]
    InvalidOption {
        /// The option's name, e.g. `resolution`.
        option: &'static str,
        /// What is wrong with it.
        message: String,
    },
}

impl SynthError {
    pub(crate) fn io(path: impl Into<PathBuf>) -> impl FnOnce(std::io::Error) -> SynthError {
        let path = path.into();
        move |source| SynthError::Io { path, source }
    }

    pub(crate) fn option(option: &'static str, message: impl Into<String>) -> SynthError {
        SynthError::InvalidOption { option, message: message.into() }
    }
}
