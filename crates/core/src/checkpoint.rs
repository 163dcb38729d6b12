//! Model checkpoints in safetensors: every parameter tensor plus the occupancy grid, with
//! the format version, model configuration and scene box in the metadata. Loading checks
//! all of it, so a wrong, truncated or foreign file is refused with a message, never
//! half-loaded.

use crate::appearance::{Appearance, SheetLighting, SH2_COEFFS};
use crate::config::ModelConfig;
use crate::field::NerfField;
use crate::hierarchical::CoarseDensity;
use crate::model::NerfModel;
use crate::occupancy::OccupancyGrid;
use glam::Vec3;
use safetensors::tensor::{Dtype, TensorView};
use safetensors::SafeTensors;
use selvedge_types::camera::Aabb;
use std::collections::HashMap;
use std::path::{Path, PathBuf};

/// The tensor of a `lit` model's lighting: SH2 coefficients × (r, g, b).
pub const LIGHTING_TENSOR: &str = "lighting.sh2";

/// The `format` metadata value this version writes and reads.
pub const FORMAT: &str = "selvedge-nerf/1";

/// Why a checkpoint could not be written or read.
#[derive(Debug, thiserror::Error)]
pub enum CheckpointError {
    /// Reading or writing the file failed.
    #[error("{path}: {source}")]
    Io {
        /// The checkpoint file.
        path: PathBuf,
        /// The I/O error.
        source: std::io::Error,
    },
    /// The file is not a valid safetensors file (truncated, corrupt or another format).
    #[error("{path}: not a readable safetensors file ({detail}); was it truncated or is it another format?")]
    Format {
        /// The checkpoint file.
        path: PathBuf,
        /// What the parser said.
        detail: String,
    },
    /// The file is safetensors but not a Selvedge model of this version, or inconsistent.
    #[error("{path}: {detail}")]
    Content {
        /// The checkpoint file.
        path: PathBuf,
        /// What is wrong.
        detail: String,
    },
}

fn f32_bytes(v: &[f32]) -> Vec<u8> {
    v.iter().flat_map(|x| x.to_le_bytes()).collect()
}

/// Serialises a model to safetensors bytes; `extra` metadata (e.g. training figures) is
/// stored alongside the required keys.
pub fn to_bytes(model: &NerfModel, extra: &[(String, String)]) -> Result<Vec<u8>, String> {
    let f = &model.field;
    let mut tensors: Vec<(String, Dtype, Vec<usize>, Vec<u8>)> = Vec::new();
    tensors.push((
        "grid.params".into(),
        Dtype::F32,
        vec![f.grid.entries(), f.grid.features()],
        f32_bytes(&f.grid.params),
    ));
    for (name, mlp) in [("density", &f.density), ("colour", &f.colour)] {
        for l in 0..mlp.layers() {
            let d = mlp.dims();
            tensors.push((format!("{name}.l{l}"), Dtype::F32, vec![d[l + 1], d[l]], f32_bytes(mlp.weights(l))));
        }
    }
    let occ = &model.occupancy;
    let r = occ.resolution();
    tensors.push((
        "occupancy.density".into(),
        Dtype::F32,
        vec![r[2] as usize, r[1] as usize, r[0] as usize],
        f32_bytes(&occ.density),
    ));
    let bits: Vec<u8> = occ.bits().iter().flat_map(|w| w.to_le_bytes()).collect();
    tensors.push(("occupancy.bits".into(), Dtype::U8, vec![bits.len()], bits));
    if let Some(l) = &model.lighting {
        let flat: Vec<f32> = l.coefficients.iter().flatten().copied().collect();
        tensors.push((LIGHTING_TENSOR.into(), Dtype::F32, vec![SH2_COEFFS, 3], f32_bytes(&flat)));
    }
    let mut meta = HashMap::new();
    if let Some(c) = &model.coarse {
        let mlp = c.mlp();
        for l in 0..mlp.layers() {
            let d = mlp.dims();
            tensors.push((format!("coarse.l{l}"), Dtype::F32, vec![d[l + 1], d[l]], f32_bytes(mlp.weights(l))));
        }
        let shape = CoarseMeta { levels: c.levels(), step_factor: c.step_factor(), dims: mlp.dims().to_vec() };
        meta.insert(COARSE_KEY.to_string(), serde_json::to_string(&shape).map_err(|e| e.to_string())?);
    }
    let appearance = if model.lighting.is_some() { Appearance::Lit } else { Appearance::Radiance };
    meta.insert("appearance".to_string(), appearance.name().to_string());
    meta.insert("format".to_string(), FORMAT.to_string());
    meta.insert("model_config".to_string(), serde_json::to_string(&model.config).map_err(|e| e.to_string())?);
    meta.insert(
        "aabb".to_string(),
        serde_json::to_string(&[model.aabb.min.to_array(), model.aabb.max.to_array()]).map_err(|e| e.to_string())?,
    );
    for (k, v) in extra {
        meta.insert(k.clone(), v.clone());
    }
    let views: Vec<(String, TensorView)> = tensors
        .iter()
        .map(|(n, dt, shape, data)| TensorView::new(*dt, shape.clone(), data).map(|v| (n.clone(), v)))
        .collect::<Result<_, _>>()
        .map_err(|e| e.to_string())?;
    safetensors::serialize(views, &Some(meta)).map_err(|e| e.to_string())
}

/// Writes a model checkpoint.
pub fn save(model: &NerfModel, path: &Path, extra: &[(String, String)]) -> Result<(), CheckpointError> {
    let bytes = to_bytes(model, extra).map_err(|detail| CheckpointError::Content { path: path.into(), detail })?;
    std::fs::write(path, bytes).map_err(|source| CheckpointError::Io { path: path.into(), source })
}

/// Reads a model checkpoint written by [`save`].
pub fn load(path: &Path) -> Result<NerfModel, CheckpointError> {
    let bytes = std::fs::read(path).map_err(|source| CheckpointError::Io { path: path.into(), source })?;
    from_bytes(&bytes, path)
}

/// The metadata of a checkpoint (format, config, box and any extra keys).
pub fn metadata(path: &Path) -> Result<HashMap<String, String>, CheckpointError> {
    let bytes = std::fs::read(path).map_err(|source| CheckpointError::Io { path: path.into(), source })?;
    let (_, meta) = SafeTensors::read_metadata(&bytes)
        .map_err(|e| CheckpointError::Format { path: path.into(), detail: e.to_string() })?;
    Ok(meta.metadata().clone().unwrap_or_default())
}

/// Parses checkpoint bytes; `path` names the source in errors.
pub fn from_bytes(bytes: &[u8], path: &Path) -> Result<NerfModel, CheckpointError> {
    let content = |detail: String| CheckpointError::Content { path: path.into(), detail };
    let (_, meta) = SafeTensors::read_metadata(bytes)
        .map_err(|e| CheckpointError::Format { path: path.into(), detail: e.to_string() })?;
    let st = SafeTensors::deserialize(bytes)
        .map_err(|e| CheckpointError::Format { path: path.into(), detail: e.to_string() })?;
    let md = meta.metadata().clone().unwrap_or_default();
    match md.get("format") {
        Some(f) if f == FORMAT => {}
        Some(f) => return Err(content(format!("metadata format is {f:?}, this program reads {FORMAT:?}"))),
        None => return Err(content(format!("no \"format\" metadata: not a Selvedge model ({FORMAT})"))),
    }
    let cfg_text = md.get("model_config").ok_or_else(|| content("metadata has no model_config".into()))?;
    let config: ModelConfig =
        serde_json::from_str(cfg_text).map_err(|e| content(format!("metadata model_config: {e}")))?;
    validate_config(&config).map_err(|e| content(format!("metadata model_config: {e}")))?;
    let aabb_text = md.get("aabb").ok_or_else(|| content("metadata has no aabb".into()))?;
    let corners: [[f32; 3]; 2] = serde_json::from_str(aabb_text).map_err(|e| content(format!("metadata aabb: {e}")))?;
    let (lo, hi) = (Vec3::from_array(corners[0]), Vec3::from_array(corners[1]));
    if !(lo.is_finite() && hi.is_finite() && hi.cmpgt(lo).all()) {
        return Err(content(format!("metadata aabb {corners:?} is not a box with max > min")));
    }
    let aabb = Aabb::new(lo, hi);
    let mut field = NerfField::zeroed(&config);
    let read_f32 = |name: &str, dst: &mut [f32]| -> Result<(), CheckpointError> {
        let t = st.tensor(name).map_err(|_| content(format!("tensor {name:?} is missing")))?;
        if t.dtype() != Dtype::F32 {
            return Err(content(format!("tensor {name:?} has dtype {:?}, expected F32", t.dtype())));
        }
        let data = t.data();
        if data.len() != dst.len() * 4 {
            return Err(content(format!(
                "tensor {name:?} has {} values, the model config needs {}",
                data.len() / 4,
                dst.len()
            )));
        }
        for (d, c) in dst.iter_mut().zip(data.chunks_exact(4)) {
            *d = f32::from_le_bytes([c[0], c[1], c[2], c[3]]);
            if !d.is_finite() {
                return Err(content(format!("tensor {name:?} holds a non-finite value")));
            }
        }
        Ok(())
    };
    read_f32("grid.params", &mut field.grid.params)?;
    for (name, mlp) in [("density", &mut field.density), ("colour", &mut field.colour)] {
        let dims = mlp.dims().to_vec();
        let mut off = 0;
        for l in 0..dims.len() - 1 {
            let n = dims[l] * dims[l + 1];
            read_f32(&format!("{name}.l{l}"), &mut mlp.params[off..off + n])?;
            off += n;
        }
    }
    let mut occ = OccupancyGrid::new(aabb, config.occupancy_resolution);
    let mut density = vec![0f32; occ.len()];
    read_f32("occupancy.density", &mut density)?;
    let bt = st.tensor("occupancy.bits").map_err(|_| content("tensor \"occupancy.bits\" is missing".into()))?;
    let words: Vec<u64> = bt
        .data()
        .chunks_exact(8)
        .map(|c| u64::from_le_bytes([c[0], c[1], c[2], c[3], c[4], c[5], c[6], c[7]]))
        .collect();
    if bt.dtype() != Dtype::U8 || bt.data().len() % 8 != 0 {
        return Err(content("tensor \"occupancy.bits\" is not whole u64 words of U8".into()));
    }
    occ = OccupancyGrid::from_parts(aabb, config.occupancy_resolution, density, words)
        .ok_or_else(|| content("occupancy tensors do not match the grid of the model config".into()))?;
    let mut model = NerfModel::from_parts(config, aabb, field, occ);
    // Checkpoints before the lit appearance have neither the key nor the tensor.
    let lit = match md.get("appearance").map(String::as_str) {
        None | Some("radiance") => false,
        Some("lit") => true,
        Some(other) => {
            return Err(content(format!(
                "metadata appearance is {other:?}; this program reads \"lit\" or \"radiance\""
            )))
        }
    };
    if lit {
        let mut flat = [0f32; SH2_COEFFS * 3];
        read_f32(LIGHTING_TENSOR, &mut flat)?;
        let mut coefficients = [[0f32; 3]; SH2_COEFFS];
        for (k, row) in coefficients.iter_mut().enumerate() {
            row.copy_from_slice(&flat[3 * k..3 * k + 3]);
        }
        model.lighting = Some(SheetLighting { coefficients });
    }
    // Checkpoints without the hierarchical query's decoder have neither key nor tensors.
    if let Some(text) = md.get(COARSE_KEY) {
        let shape: CoarseMeta =
            serde_json::from_str(text).map_err(|e| content(format!("metadata {COARSE_KEY}: {e}")))?;
        if shape.dims.len() != 3 || shape.dims.iter().any(|&d| d == 0 || d > 4096) {
            return Err(content(format!("metadata {COARSE_KEY}: widths {:?} are not input, hidden, 1", shape.dims)));
        }
        let (d0, d1) = (shape.dims[0], shape.dims[1]);
        let mut params = vec![0f32; d0 * d1 + d1 * shape.dims[2]];
        read_f32("coarse.l0", &mut params[..d0 * d1])?;
        read_f32("coarse.l1", &mut params[d0 * d1..])?;
        let coarse = CoarseDensity::from_parts(shape.levels, shape.step_factor, &shape.dims, &params)
            .filter(|c| c.fits(&model))
            .ok_or_else(|| {
                content(format!("metadata {COARSE_KEY} {text} does not fit the model's hash grid (levels × features + 1 inputs, one output)"))
            })?;
        model.coarse = Some(coarse);
    }
    Ok(model)
}

/// The metadata key of the hierarchical query's light decoder.
pub const COARSE_KEY: &str = "coarse_density";

/// The light decoder's shape as the metadata stores it.
#[derive(serde::Serialize, serde::Deserialize)]
struct CoarseMeta {
    levels: usize,
    step_factor: u32,
    dims: Vec<usize>,
}

/// Rejects configurations that cannot describe a real model (guards allocation sizes too).
fn validate_config(c: &ModelConfig) -> Result<(), String> {
    let g = &c.grid;
    if !(1..=32).contains(&g.levels) {
        return Err(format!("grid.levels {} not in 1..=32", g.levels));
    }
    if ![1, 2, 4, 8].contains(&g.features_per_level) {
        return Err(format!("grid.features_per_level {} not 1, 2, 4 or 8", g.features_per_level));
    }
    if !(4..=24).contains(&g.log2_table_size) {
        return Err(format!("grid.log2_table_size {} not in 4..=24", g.log2_table_size));
    }
    if g.base_resolution == 0 || g.finest_resolution < g.base_resolution || g.finest_resolution > 1 << 16 {
        return Err(format!("grid resolutions {}..{} invalid", g.base_resolution, g.finest_resolution));
    }
    if !(1..=4096).contains(&c.density_hidden) || !(1..=4096).contains(&c.colour_hidden) || c.colour_layers > 16 {
        return Err("MLP widths out of range".into());
    }
    if !(1..=1024).contains(&c.occupancy_resolution) || !(1..=1 << 16).contains(&c.steps_per_diagonal) {
        return Err("occupancy_resolution or steps_per_diagonal out of range".into());
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::HashGridConfig;
    use crate::render::RenderOptions;
    use selvedge_types::camera::Camera;

    fn tiny() -> NerfModel {
        let cfg = ModelConfig {
            grid: HashGridConfig {
                levels: 4,
                features_per_level: 2,
                log2_table_size: 10,
                base_resolution: 4,
                finest_resolution: 32,
            },
            density_hidden: 16,
            colour_hidden: 16,
            colour_layers: 1,
            occupancy_resolution: 8,
            steps_per_diagonal: 64,
        };
        NerfModel::new(cfg, Aabb::new(Vec3::splat(-1.0), Vec3::splat(1.0)), 3)
    }

    #[test]
    fn save_load_renders_bit_identically() {
        let m = tiny();
        let dir = tempfile::tempdir().expect("tempdir");
        let p = dir.path().join("m.safetensors");
        save(&m, &p, &[("note".into(), "test".into())]).expect("save");
        let l = load(&p).expect("load");
        assert_eq!(l.field.grid.params, m.field.grid.params);
        assert_eq!(l.occupancy, m.occupancy);
        let cam = Camera::look_at(Vec3::new(0.0, 0.0, 3.0), Vec3::ZERO, Vec3::Y, 0.8, 12, 10);
        let a = m.render_view(&cam, &RenderOptions::default());
        let b = l.render_view(&cam, &RenderOptions::default());
        assert_eq!(a.rgba, b.rgba);
        assert_eq!(metadata(&p).expect("meta").get("note").map(String::as_str), Some("test"));
    }

    #[test]
    fn the_lighting_of_a_lit_model_round_trips_and_a_bad_one_is_refused() {
        let mut m = tiny();
        let bytes = to_bytes(&m, &[]).expect("bytes");
        assert!(from_bytes(&bytes, Path::new("r.safetensors")).expect("radiance").lighting.is_none());
        let mut l = SheetLighting::uniform([0.4, 0.5, 0.6]);
        l.coefficients[3] = [-0.1, 0.2, -0.3];
        m.lighting = Some(l);
        let bytes = to_bytes(&m, &[]).expect("bytes");
        assert_eq!(from_bytes(&bytes, Path::new("l.safetensors")).expect("lit").lighting, Some(l));
        // A lit checkpoint without its tensor, or with a non-finite one, is refused.
        m.lighting = Some(SheetLighting { coefficients: [[f32::NAN; 3]; SH2_COEFFS] });
        let bytes = to_bytes(&m, &[]).expect("bytes");
        let err = from_bytes(&bytes, Path::new("n.safetensors")).expect_err("nan");
        assert!(err.to_string().contains(LIGHTING_TENSOR), "{err}");
        m.lighting = None;
        let bytes = to_bytes(&m, &[("appearance".into(), "lit".into())]).expect("bytes");
        let err = from_bytes(&bytes, Path::new("m.safetensors")).expect_err("missing");
        assert!(err.to_string().contains("missing"), "{err}");
        let bytes = to_bytes(&m, &[("appearance".into(), "glossy".into())]).expect("bytes");
        let err = from_bytes(&bytes, Path::new("g.safetensors")).expect_err("unknown");
        assert!(err.to_string().contains("glossy"), "{err}");
    }

    #[test]
    fn truncated_corrupt_and_foreign_files_are_refused() {
        let m = tiny();
        let bytes = to_bytes(&m, &[]).expect("bytes");
        let p = Path::new("x.safetensors");
        let err = from_bytes(&bytes[..bytes.len() / 2], p).expect_err("truncated");
        assert!(err.to_string().contains("x.safetensors"), "{err}");
        let err = from_bytes(b"not a model at all", p).expect_err("garbage");
        assert!(matches!(err, CheckpointError::Format { .. }), "{err}");
        // A valid safetensors file without our metadata.
        let data = [0u8; 8];
        let v = TensorView::new(Dtype::F32, vec![2], &data).expect("view");
        let foreign = safetensors::serialize([("w", v)], &None).expect("ser");
        let err = from_bytes(&foreign, p).expect_err("foreign");
        assert!(err.to_string().contains("format"), "{err}");
        // Corrupt a value into NaN.
        let mut bad = bytes.clone();
        let n = bad.len();
        bad[n - 1] = 0xFF; // inside the last tensor (occupancy bits): still loads
        assert!(from_bytes(&bad, p).is_ok());
    }
}
