//! Baked sheets in safetensors: the textures as tensors, the sheet, grid and SH degree in
//! the metadata with the format and its version. Loading checks all of it, so a wrong,
//! truncated or foreign file is refused with a message that says what it is, never
//! half-loaded. Round trips are bit for bit.

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use safetensors::tensor::{Dtype, TensorView};
use safetensors::SafeTensors;
use selvedge_core::appearance::{SheetLighting, SH2_COEFFS};
use selvedge_core::deform::RestSheet;
use selvedge_types::scene::{DisplacementField, SheetSpec};

use crate::grid::TexelGrid;
use crate::sheet::BakedSheet;

/// The `format` metadata value this version writes and reads.
pub const FORMAT: &str = "selvedge-surface/1";

/// Why a baked sheet could not be written or read.
#[derive(Debug, thiserror::Error)]
pub enum SurfaceFileError {
    /// Reading or writing the file failed.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The I/O error.
        source: std::io::Error,
    },
    /// Not a readable safetensors file.
    #[error("{path}: not a readable safetensors file ({detail}); was it truncated or is it another format?")]
    Format {
        /// The file.
        path: PathBuf,
        /// What the parser said.
        detail: String,
    },
    /// A safetensors file that is not a baked sheet of this version, or inconsistent.
    #[error("{path}: {detail}")]
    Content {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        detail: String,
    },
}

fn le_bytes<T: Copy, const N: usize>(v: &[T], f: impl Fn(T) -> [u8; N]) -> Vec<u8> {
    v.iter().flat_map(|x| f(*x)).collect()
}

/// Serialises a baked sheet; `extra` metadata (e.g. the model it came from) is kept.
pub fn to_bytes(sheet: &BakedSheet, extra: &[(String, String)]) -> Result<Vec<u8>, String> {
    sheet.check()?;
    let (nu, nv, m) = (sheet.grid.nu, sheet.grid.nv, sheet.coefficients());
    let mut tensors: Vec<(&str, Dtype, Vec<usize>, Vec<u8>)> = vec![
        ("height", Dtype::F32, vec![nv, nu], le_bytes(&sheet.height, f32::to_le_bytes)),
        ("tau", Dtype::F32, vec![nv, nu], le_bytes(&sheet.tau, f32::to_le_bytes)),
        ("colour", Dtype::F32, vec![nv, nu, m, 3], le_bytes(&sheet.colour, f32::to_le_bytes)),
    ];
    if let Some(l) = &sheet.lighting {
        let flat: Vec<f32> = l.coefficients.iter().flatten().copied().collect();
        tensors.push(("lighting.sh2", Dtype::F32, vec![SH2_COEFFS, 3], le_bytes(&flat, f32::to_le_bytes)));
    }
    if let Some(r) = sheet.rest.rest_offset() {
        let flat: Vec<f64> = (0..r.nx() * r.ny()).flat_map(|k| [r.u_s()[k], r.u_t()[k], r.u_n()[k]]).collect();
        tensors.push(("rest.offset", Dtype::F64, vec![r.ny(), r.nx(), 3], le_bytes(&flat, f64::to_le_bytes)));
    }
    let mut meta: HashMap<String, String> = extra.iter().cloned().collect();
    meta.insert("format".into(), FORMAT.into());
    meta.insert("sheet".into(), serde_json::to_string(sheet.rest.sheet()).map_err(|e| e.to_string())?);
    meta.insert("grid".into(), serde_json::to_string(&sheet.grid).map_err(|e| e.to_string())?);
    meta.insert("sh_degree".into(), sheet.sh_degree.to_string());
    meta.insert("appearance".into(), if sheet.lighting.is_some() { "lit" } else { "radiance" }.into());
    let views: Vec<(String, TensorView)> = tensors
        .iter()
        .map(|(n, dt, shape, data)| TensorView::new(*dt, shape.clone(), data).map(|v| (n.to_string(), v)))
        .collect::<Result<_, _>>()
        .map_err(|e| e.to_string())?;
    safetensors::serialize(views, &Some(meta)).map_err(|e| e.to_string())
}

/// Writes a baked sheet.
pub fn save(sheet: &BakedSheet, path: &Path, extra: &[(String, String)]) -> Result<(), SurfaceFileError> {
    let bytes = to_bytes(sheet, extra).map_err(|detail| SurfaceFileError::Content { path: path.into(), detail })?;
    std::fs::write(path, bytes).map_err(|source| SurfaceFileError::Io { path: path.into(), source })
}

/// Reads a baked sheet written by [`save`].
pub fn load(path: &Path) -> Result<BakedSheet, SurfaceFileError> {
    let bytes = std::fs::read(path).map_err(|source| SurfaceFileError::Io { path: path.into(), source })?;
    from_bytes(&bytes, path)
}

/// Parses a baked sheet; errors name `path`.
pub fn from_bytes(bytes: &[u8], path: &Path) -> Result<BakedSheet, SurfaceFileError> {
    let content = |detail: String| SurfaceFileError::Content { path: path.into(), detail };
    let (_, header) = SafeTensors::read_metadata(bytes)
        .map_err(|e| SurfaceFileError::Format { path: path.into(), detail: e.to_string() })?;
    let st = SafeTensors::deserialize(bytes)
        .map_err(|e| SurfaceFileError::Format { path: path.into(), detail: e.to_string() })?;
    let meta = header.metadata().clone().unwrap_or_default();
    let key = |k: &str| meta.get(k).ok_or_else(|| content(format!("metadata key `{k}` is missing")));
    let format = meta.get("format").map(String::as_str).unwrap_or("none");
    if format != FORMAT {
        let hint = if format.starts_with("selvedge-nerf") {
            " (this is a model checkpoint: bake it with `selvedge bake`)"
        } else {
            ""
        };
        return Err(content(format!("format is `{format}`, expected `{FORMAT}`{hint}")));
    }
    let sheet: SheetSpec =
        serde_json::from_str(key("sheet")?).map_err(|e| content(format!("metadata `sheet`: {e}")))?;
    let grid: TexelGrid = serde_json::from_str(key("grid")?).map_err(|e| content(format!("metadata `grid`: {e}")))?;
    grid.check().map_err(|e| content(format!("metadata `grid`: {e}")))?;
    let sh_degree: u32 = key("sh_degree")?.parse().map_err(|e| content(format!("metadata `sh_degree`: {e}")))?;
    let (nu, nv) = (grid.nu, grid.nv);
    let m = crate::sheet::sh_coefficients(sh_degree.min(crate::sheet::MAX_SH_DEGREE));
    let f32s = |name: &str, shape: &[usize]| -> Result<Vec<f32>, SurfaceFileError> {
        let t = st.tensor(name).map_err(|_| content(format!("tensor `{name}` is missing")))?;
        if t.dtype() != Dtype::F32 || t.shape() != shape {
            return Err(content(format!("tensor `{name}` is {:?} {:?}, expected F32 {shape:?}", t.dtype(), t.shape())));
        }
        Ok(t.data().chunks_exact(4).map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]])).collect())
    };
    let height = f32s("height", &[nv, nu])?;
    let tau = f32s("tau", &[nv, nu])?;
    let colour = f32s("colour", &[nv, nu, m, 3])?;
    let lit = match meta.get("appearance").map(String::as_str) {
        Some("lit") => true,
        Some("radiance") | None => false,
        Some(other) => return Err(content(format!("metadata `appearance` is `{other}`, expected lit or radiance"))),
    };
    let lighting = if lit {
        let flat = f32s("lighting.sh2", &[SH2_COEFFS, 3])?;
        let mut coefficients = [[0f32; 3]; SH2_COEFFS];
        for (k, c) in coefficients.iter_mut().enumerate() {
            c.copy_from_slice(&flat[3 * k..3 * k + 3]);
        }
        Some(SheetLighting { coefficients })
    } else {
        None
    };
    let rest_offset = match st.tensor("rest.offset") {
        Ok(t) => {
            let shape = t.shape().to_vec();
            if t.dtype() != Dtype::F64 || shape.len() != 3 || shape[2] != 3 {
                return Err(content(format!(
                    "tensor `rest.offset` is {:?} {shape:?}, expected F64 [ny, nx, 3]",
                    t.dtype()
                )));
            }
            let v: Vec<f64> = t
                .data()
                .chunks_exact(8)
                .map(|b| f64::from_le_bytes([b[0], b[1], b[2], b[3], b[4], b[5], b[6], b[7]]))
                .collect();
            let (ny, nx) = (shape[0], shape[1]);
            let mut f = DisplacementField::zeros(nx, ny, sheet.width_m, sheet.height_m)
                .map_err(|e| content(format!("tensor `rest.offset`: {e}")))?;
            for j in 0..ny {
                for i in 0..nx {
                    let k = 3 * (j * nx + i);
                    f.set_node(i, j, [v[k], v[k + 1], v[k + 2]]);
                }
            }
            Some(f)
        }
        Err(_) => None,
    };
    let rest = RestSheet::new(&sheet, rest_offset).map_err(|e| content(format!("metadata `sheet`: {e}")))?;
    let baked = BakedSheet { rest, grid, sh_degree, height, tau, colour, lighting };
    baked.check().map_err(content)?;
    Ok(baked)
}
