//! What can be wrong with a scene file or a displacement field: errors that name the
//! file and the key, or the line and column.

use std::path::PathBuf;

/// Why a scene file or displacement field could not be read, written or accepted.
#[derive(Debug, thiserror::Error)]
pub enum SceneError {
    /// Reading or writing a file failed.
    #[error("{path}: {source}")]
    Io {
        /// The file that was being read or written.
        path: PathBuf,
        /// The operating-system error.
        #[source]
        source: std::io::Error,
    },
    /// The TOML text did not parse or did not match the schema (unknown key, wrong
    /// type); the message is toml's own, with line and column.
    #[error("{origin}: {message}")]
    Toml {
        /// The file (or name) the text came from.
        origin: String,
        /// toml's message, including the line/column excerpt.
        message: String,
    },
    /// A value parsed but is out of range or inconsistent.
    #[error("{origin}: {key} {message}")]
    Invalid {
        /// The file (or name) the value came from.
        origin: String,
        /// Dotted key of the offending value, e.g. `sheet.s_axis`.
        key: String,
        /// What is wrong, e.g. `must be a unit vector (length 1.2)`.
        message: String,
    },
    /// A displacement-field CSV is malformed at a given line.
    #[error("{origin}:{line}: {}{message}", column_prefix(.column))]
    Csv {
        /// The file (or name) the text came from.
        origin: String,
        /// 1-based line number.
        line: usize,
        /// Column name when the problem is in one field.
        column: Option<String>,
        /// What is wrong.
        message: String,
    },
    /// A JSON index (a simulation's or a sequence's) did not parse or did not match its
    /// schema; the message is serde_json's own, with line and column.
    #[error("{origin}: {message}")]
    Json {
        /// The file the text came from.
        origin: String,
        /// serde_json's message.
        message: String,
    },
    /// Serialising to TOML failed (a value TOML cannot represent).
    #[error("cannot write scene as TOML: {0}")]
    Serialize(String),
}

impl SceneError {
    /// The dotted key of an [`SceneError::Invalid`] error (`None` for other kinds).
    pub fn key(&self) -> Option<&str> {
        match self {
            SceneError::Invalid { key, .. } => Some(key),
            _ => None,
        }
    }

    /// The 1-based line number of a [`SceneError::Csv`] error (`None` for other kinds).
    pub fn line(&self) -> Option<usize> {
        match self {
            SceneError::Csv { line, .. } => Some(*line),
            _ => None,
        }
    }

    pub(crate) fn invalid(origin: &str, key: &str, message: impl Into<String>) -> Self {
        SceneError::Invalid { origin: origin.to_string(), key: key.to_string(), message: message.into() }
    }

    pub(crate) fn csv(origin: &str, line: usize, column: Option<&str>, message: impl Into<String>) -> Self {
        SceneError::Csv {
            origin: origin.to_string(),
            line,
            column: column.map(str::to_string),
            message: message.into(),
        }
    }
}

fn column_prefix(column: &Option<String>) -> String {
    column.as_ref().map(|c| format!("column {c}: ")).unwrap_or_default()
}

/// `v` as a positive finite value, else an error naming `key`.
pub(super) fn positive(origin: &str, key: &str, v: f64) -> Result<(), SceneError> {
    if v.is_finite() && v > 0.0 {
        Ok(())
    } else {
        Err(SceneError::invalid(origin, key, format!("must be positive and finite (found {v})")))
    }
}

/// Every component of `v` finite, else an error naming `key` and the component.
pub(super) fn finite_vec(origin: &str, key: &str, v: &[f64]) -> Result<(), SceneError> {
    match v.iter().position(|x| !x.is_finite()) {
        None => Ok(()),
        Some(i) => Err(SceneError::invalid(origin, key, format!("must be finite (component {i} is {})", v[i]))),
    }
}
