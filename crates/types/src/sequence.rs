//! The two JSON indexes of a sheet in motion: a simulation's (`physics simulate` writes
//! one displacement field per frame with its time) and a rendered sequence's (`scene
//! --displacement-sequence` renders those frames from a few fixed cameras, the way a
//! camera rig films a released press ringing down). `fit-material` reads the second.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::scene::SceneError;

/// `format` of a simulation's `index.json`.
pub const SIMULATION_FORMAT: &str = "selvedge-simulation/1";
/// `format` of a rendered sequence's `sequence.json`.
pub const SEQUENCE_FORMAT: &str = "selvedge-sequence/1";

/// One frame of a simulation: its time and its field (DESIGN §8 CSV).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SimulationFrame {
    /// Simulated time, seconds since the start (the release, for a released load).
    pub time_s: f64,
    /// The field's file, relative to the index.
    pub file: String,
    /// Largest |u_n| of the frame, metres.
    pub max_abs_u_n_m: f64,
}

/// A simulation's `index.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SimulationIndex {
    /// [`SIMULATION_FORMAT`].
    pub format: String,
    /// Frames per simulated second written.
    pub fps: f64,
    /// Simulated seconds.
    pub seconds: f64,
    /// The physics step, seconds.
    pub step_s: f64,
    /// Modes kept.
    pub modes: usize,
    /// The wind level, if any blew.
    pub wind: Option<String>,
    /// The load file released at t = 0, if the sheet started held by one.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub released: Option<String>,
    /// The kept modes' frequencies, Hz.
    pub frequencies_hz: Vec<f64>,
    /// The frames, in time order.
    pub frames: Vec<SimulationFrame>,
}

/// One instant of a rendered sequence: its time and the views filmed at it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SequenceFrame {
    /// Seconds since the sequence's start.
    pub time_s: f64,
    /// Indices into the split's frames (`transforms_<split>.json`), one per camera.
    pub views: Vec<usize>,
    /// The exact field rendered (DESIGN §8 CSV, relative to the dataset), when known.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub truth: Option<String>,
}

/// A rendered sequence's `sequence.json`, beside the dataset's transforms files.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SequenceIndex {
    /// [`SEQUENCE_FORMAT`].
    pub format: String,
    /// The dataset split holding the images.
    pub split: String,
    /// Cameras filming every instant (the same cameras throughout).
    pub cameras: usize,
    /// The instants, in time order.
    pub frames: Vec<SequenceFrame>,
    /// Where the motion came from (the simulation's index), for the record.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub source: Option<String>,
}

fn read_json<T: serde::de::DeserializeOwned>(path: &Path) -> Result<T, SceneError> {
    let text = std::fs::read_to_string(path).map_err(|source| SceneError::Io { path: path.to_path_buf(), source })?;
    serde_json::from_str(&text)
        .map_err(|e| SceneError::Json { origin: path.display().to_string(), message: e.to_string() })
}

fn check_times<'a>(origin: &str, times: impl Iterator<Item = &'a f64>) -> Result<(), SceneError> {
    let mut last = f64::NEG_INFINITY;
    for (i, &t) in times.enumerate() {
        if !t.is_finite() || t < 0.0 {
            return Err(SceneError::invalid(
                origin,
                &format!("frames[{i}].time_s"),
                format!("must be finite and ≥ 0 (found {t})"),
            ));
        }
        if t <= last {
            return Err(SceneError::invalid(
                origin,
                &format!("frames[{i}].time_s"),
                format!("must increase (found {t} after {last})"),
            ));
        }
        last = t;
    }
    Ok(())
}

impl SimulationIndex {
    /// Reads `path` (an `index.json`, or the folder holding one) and checks the format and
    /// that time increases; returns it with the folder its files are relative to.
    pub fn load(path: impl AsRef<Path>) -> Result<(Self, PathBuf), SceneError> {
        let path = path.as_ref();
        let file = if path.is_dir() { path.join("index.json") } else { path.to_path_buf() };
        let origin = file.display().to_string();
        let index: SimulationIndex = read_json(&file)?;
        if index.format != SIMULATION_FORMAT {
            return Err(SceneError::invalid(
                &origin,
                "format",
                format!(
                    "is {:?}, expected {SIMULATION_FORMAT:?} (an index.json from `selvedge physics simulate`)",
                    index.format
                ),
            ));
        }
        if index.frames.is_empty() {
            return Err(SceneError::invalid(&origin, "frames", "is empty"));
        }
        check_times(&origin, index.frames.iter().map(|f| &f.time_s))?;
        let dir = file.parent().map(Path::to_path_buf).unwrap_or_default();
        Ok((index, dir))
    }
}

impl SequenceIndex {
    /// Reads `path` and checks the format, the times, and that every instant has
    /// `cameras` views with indices below `split_frames` (the split's frame count, when
    /// known) and no view used twice.
    pub fn load(path: impl AsRef<Path>, split_frames: Option<usize>) -> Result<Self, SceneError> {
        let path = path.as_ref();
        let origin = path.display().to_string();
        let index: SequenceIndex = read_json(path)?;
        if index.format != SEQUENCE_FORMAT {
            return Err(SceneError::invalid(
                &origin,
                "format",
                format!("is {:?}, expected {SEQUENCE_FORMAT:?} (a sequence.json from `selvedge scene --displacement-sequence`)", index.format),
            ));
        }
        if index.frames.is_empty() {
            return Err(SceneError::invalid(&origin, "frames", "is empty"));
        }
        check_times(&origin, index.frames.iter().map(|f| &f.time_s))?;
        let mut seen = std::collections::HashSet::new();
        for (i, f) in index.frames.iter().enumerate() {
            if f.views.len() != index.cameras || f.views.is_empty() {
                return Err(SceneError::invalid(
                    &origin,
                    &format!("frames[{i}].views"),
                    format!("has {} views, the sequence {} cameras", f.views.len(), index.cameras),
                ));
            }
            for &v in &f.views {
                if split_frames.is_some_and(|n| v >= n) {
                    return Err(SceneError::invalid(
                        &origin,
                        &format!("frames[{i}].views"),
                        format!("view {v} is past the split's {} frames", split_frames.unwrap_or(0)),
                    ));
                }
                if !seen.insert(v) {
                    return Err(SceneError::invalid(
                        &origin,
                        &format!("frames[{i}].views"),
                        format!("view {v} is used twice"),
                    ));
                }
            }
        }
        Ok(index)
    }

    /// Writes the index as pretty JSON.
    pub fn save(&self, path: impl AsRef<Path>) -> Result<(), SceneError> {
        let path = path.as_ref();
        let text = serde_json::to_string_pretty(self).map_err(|e| SceneError::Serialize(e.to_string()))?;
        std::fs::write(path, text + "\n").map_err(|source| SceneError::Io { path: path.to_path_buf(), source })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn write(dir: &Path, name: &str, text: &str) -> PathBuf {
        let p = dir.join(name);
        std::fs::write(&p, text).unwrap_or_else(|e| panic!("{e}"));
        p
    }

    #[test]
    fn bad_indexes_are_refused_by_key() {
        let dir = std::env::temp_dir().join(format!("selvedge-seq-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap_or_else(|e| panic!("{e}"));
        let good = SequenceIndex {
            format: SEQUENCE_FORMAT.into(),
            split: "sequence".into(),
            cameras: 2,
            frames: vec![
                SequenceFrame { time_s: 0.0, views: vec![0, 1], truth: Some("truth/0.csv".into()) },
                SequenceFrame { time_s: 0.1, views: vec![2, 3], truth: None },
            ],
            source: None,
        };
        let p = dir.join("sequence.json");
        good.save(&p).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(SequenceIndex::load(&p, Some(4)).ok(), Some(good.clone()));
        let key = |r: Result<SequenceIndex, SceneError>| r.err().and_then(|e| e.key().map(str::to_string));
        assert_eq!(key(SequenceIndex::load(&p, Some(3))).as_deref(), Some("frames[1].views"));
        let mut back = good.clone();
        back.frames[1].time_s = 0.0;
        back.save(&p).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(key(SequenceIndex::load(&p, None)).as_deref(), Some("frames[1].time_s"));
        let mut twice = good.clone();
        twice.frames[1].views = vec![1, 2];
        twice.save(&p).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(key(SequenceIndex::load(&p, None)).as_deref(), Some("frames[1].views"));
        let foreign = write(&dir, "foreign.json", r#"{"format": "other/1", "split": "s", "cameras": 1, "frames": []}"#);
        assert_eq!(key(SequenceIndex::load(&foreign, None)).as_deref(), Some("format"));
        let broken = write(&dir, "broken.json", "{\"format\": ");
        let e = SequenceIndex::load(&broken, None).err().map(|e| e.to_string()).unwrap_or_default();
        assert!(e.contains("broken.json") && e.contains("line 1"), "{e}");
        let sim = write(
            &dir,
            "index.json",
            r#"{"format": "selvedge-simulation/1", "fps": 30, "seconds": 1, "step_s": 0.001, "modes": 4, "wind": null, "frequencies_hz": [], "frames": [{"time_s": NaN}]}"#,
        );
        assert!(SimulationIndex::load(&sim).is_err());
        std::fs::remove_dir_all(&dir).ok();
    }
}
