//! Reading a transforms.json file into validated per-frame records (no images yet).
//!
//! The file is read as a `serde_json::Value` and taken apart by hand so that each error
//! names the exact field (`frames[3].transform_matrix`), and unknown keys are ignored.

use std::path::{Path, PathBuf};

use glam::Vec3;
use serde_json::{Map, Value};

use super::error::DatasetError;
use selvedge_types::camera::{Aabb, Camera};

/// Tolerance on the bottom row [0, 0, 0, 1] of a 4×4 transform.
const BOTTOM_ROW_TOL: f64 = 1e-4;
/// Tolerance on |RᵀR − I| for the rotation part of a transform.
const ORTHONORMAL_TOL: f64 = 1e-3;
/// Largest image side accepted from `w` / `h`.
const MAX_SIDE: f64 = (1u32 << 20) as f64;
/// instant-ngp's default world → unit-cube scale.
pub(super) const NGP_DEFAULT_SCALE: f64 = 0.33;
/// instant-ngp's default world → unit-cube offset.
pub(super) const NGP_DEFAULT_OFFSET: [f64; 3] = [0.5; 3];

/// Extensions removed from a `file_path` to form a frame's name.
const IMAGE_EXTENSIONS: [&str; 8] = ["png", "jpg", "jpeg", "exr", "webp", "tif", "tiff", "bmp"];

/// How a frame's focal length is given.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) enum Focal {
    /// `fl_x` (and `fl_y`, which defaults to `fl_x`), in pixels.
    Pixels { fx: f64, fy: f64 },
    /// `camera_angle_x`: horizontal field of view in radians; fy = fx.
    AngleX(f64),
    /// `camera_angle_y` alone: vertical field of view in radians; fx = fy.
    AngleY(f64),
}

/// A frame's intrinsics as the file gives them; the image size may still be unknown.
#[derive(Debug, Clone, PartialEq)]
pub(super) struct Intrinsics {
    pub focal: Focal,
    pub cx: Option<f64>,
    pub cy: Option<f64>,
    pub w: Option<u32>,
    pub h: Option<u32>,
}

impl Intrinsics {
    /// The pinhole camera for an image of `width × height` pixels.
    pub fn camera(&self, c2w: [[f32; 4]; 3], width: u32, height: u32) -> Camera {
        let (fx, fy) = match self.focal {
            Focal::Pixels { fx, fy } => (fx, fy),
            Focal::AngleX(a) => {
                let f = 0.5 * width as f64 / (0.5 * a).tan();
                (f, f)
            }
            Focal::AngleY(a) => {
                let f = 0.5 * height as f64 / (0.5 * a).tan();
                (f, f)
            }
        };
        Camera {
            c2w,
            fx: fx as f32,
            fy: fy as f32,
            cx: self.cx.unwrap_or(0.5 * width as f64) as f32,
            cy: self.cy.unwrap_or(0.5 * height as f64) as f32,
            width,
            height,
        }
    }

    /// Both declared sides, when the file gives both.
    pub fn declared_size(&self) -> Option<(u32, u32)> {
        Some((self.w?, self.h?))
    }

    /// Whether an image of this size agrees with the declared `w` / `h` (each if given).
    pub fn size_matches(&self, width: u32, height: u32) -> bool {
        self.w.is_none_or(|w| w == width) && self.h.is_none_or(|h| h == height)
    }
}

/// One frame of the file, validated, before its image is read.
#[derive(Debug, Clone)]
pub(super) struct RawFrame {
    /// Index in `frames`.
    pub index: usize,
    /// `file_path` as written.
    pub file_path: String,
    /// Basename of `file_path` without an image extension.
    pub name: String,
    /// Image paths to try, in order.
    pub candidates: Vec<PathBuf>,
    /// The first candidate that is a file.
    pub found: Option<PathBuf>,
    /// Rows of the camera-to-world matrix.
    pub c2w: [[f32; 4]; 3],
    /// Intrinsics.
    pub intr: Intrinsics,
}

/// The scene box the file asks for, if any.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) enum BoxSpec {
    /// Selvedge's `"aabb"` key.
    Explicit(Aabb),
    /// instant-ngp's `aabb_scale` (converted to a world box).
    NgpScale(Aabb),
    /// Nothing: derive from the cameras.
    None,
}

/// A parsed split file.
#[derive(Debug, Clone)]
pub(super) struct ParsedSplit {
    pub frames: Vec<RawFrame>,
    pub box_spec: BoxSpec,
}

/// Field-naming helpers bound to one json file.
struct Ctx<'a> {
    json: &'a Path,
}

impl Ctx<'_> {
    fn err(&self, field: impl Into<String>, reason: impl Into<String>) -> DatasetError {
        DatasetError::Field { json: self.json.to_path_buf(), field: field.into(), reason: reason.into() }
    }

    /// An optional finite number (`null` counts as absent).
    fn num(&self, obj: &Map<String, Value>, key: &str, prefix: &str) -> Result<Option<f64>, DatasetError> {
        match obj.get(key) {
            None | Some(Value::Null) => Ok(None),
            Some(v) => match v.as_f64() {
                Some(x) if x.is_finite() => Ok(Some(x)),
                _ => Err(self.err(format!("{prefix}{key}"), format!("expected a finite number, got {v}"))),
            },
        }
    }

    /// An optional positive focal length in pixels.
    fn focal_px(&self, obj: &Map<String, Value>, key: &str, prefix: &str) -> Result<Option<f64>, DatasetError> {
        let v = self.num(obj, key, prefix)?;
        if let Some(f) = v {
            if f <= 0.0 {
                return Err(self.err(format!("{prefix}{key}"), format!("focal length must be > 0, got {f}")));
            }
        }
        Ok(v)
    }

    /// An optional field of view in (0, π) radians.
    fn angle(&self, obj: &Map<String, Value>, key: &str, prefix: &str) -> Result<Option<f64>, DatasetError> {
        let v = self.num(obj, key, prefix)?;
        if let Some(a) = v {
            if !(a > 0.0 && a < std::f64::consts::PI) {
                return Err(
                    self.err(format!("{prefix}{key}"), format!("field of view must be in (0, π) radians, got {a}"))
                );
            }
        }
        Ok(v)
    }

    /// An optional image side in pixels (an integer, possibly written as 800.0).
    fn side(&self, obj: &Map<String, Value>, key: &str, prefix: &str) -> Result<Option<u32>, DatasetError> {
        let v = self.num(obj, key, prefix)?;
        match v {
            None => Ok(None),
            Some(x) if (1.0..=MAX_SIDE).contains(&x) && x.fract() == 0.0 => Ok(Some(x as u32)),
            Some(x) => {
                Err(self.err(format!("{prefix}{key}"), format!("expected a positive whole number of pixels, got {x}")))
            }
        }
    }

    /// Refuses lens distortion and non-pinhole models, which would silently give wrong rays.
    fn check_pinhole(&self, obj: &Map<String, Value>, prefix: &str) -> Result<(), DatasetError> {
        for key in ["k1", "k2", "k3", "k4", "p1", "p2"] {
            if let Some(v) = self.num(obj, key, prefix)? {
                if v != 0.0 {
                    return Err(self.err(
                        format!("{prefix}{key}"),
                        format!(
                            "lens distortion ({key} = {v}) is not supported; undistort the \
                             images first (e.g. COLMAP's image_undistorter) and drop k1..p2"
                        ),
                    ));
                }
            }
        }
        if let Some(m) = obj.get("camera_model") {
            let model = m.as_str().unwrap_or_default().to_ascii_uppercase();
            if model.contains("FISHEYE") || model.contains("EQUIRECTANGULAR") {
                return Err(self.err(
                    format!("{prefix}camera_model"),
                    format!("camera model {m} is not supported (pinhole cameras only)"),
                ));
            }
        }
        if obj.get("is_fisheye").and_then(Value::as_bool) == Some(true) {
            return Err(self.err(format!("{prefix}is_fisheye"), "fisheye cameras are not supported"));
        }
        Ok(())
    }

    /// The focal form of one object (top level or a frame), if it gives any.
    fn focal(&self, obj: &Map<String, Value>, prefix: &str) -> Result<Option<Focal>, DatasetError> {
        let fl_x = self.focal_px(obj, "fl_x", prefix)?;
        let fl_y = self.focal_px(obj, "fl_y", prefix)?;
        let ax = self.angle(obj, "camera_angle_x", prefix)?;
        let ay = self.angle(obj, "camera_angle_y", prefix)?;
        Ok(match (fl_x, fl_y, ax, ay) {
            (Some(fx), fy, _, _) => Some(Focal::Pixels { fx, fy: fy.unwrap_or(fx) }),
            (None, Some(fy), _, _) => Some(Focal::Pixels { fx: fy, fy }),
            (None, None, Some(a), _) => Some(Focal::AngleX(a)),
            (None, None, None, Some(a)) => Some(Focal::AngleY(a)),
            (None, None, None, None) => None,
        })
    }

    /// A 3×4 or 4×4 camera-to-world matrix: finite, bottom row [0, 0, 0, 1], rotation
    /// orthonormal with determinant +1.
    fn matrix(&self, v: Option<&Value>, field: &str) -> Result<[[f32; 4]; 3], DatasetError> {
        let v = v.ok_or_else(|| self.err(field, "missing (a 4×4 camera-to-world matrix)"))?;
        let shape_err = || self.err(field, "expected a 4×4 (or 3×4) array of numbers");
        let rows = v.as_array().ok_or_else(shape_err)?;
        if rows.len() != 3 && rows.len() != 4 {
            return Err(self.err(field, format!("expected 4 rows (or 3), got {}", rows.len())));
        }
        let mut m = [[0.0f64; 4]; 4];
        for (r, row) in rows.iter().enumerate() {
            let row = row.as_array().ok_or_else(shape_err)?;
            if row.len() != 4 {
                return Err(self.err(field, format!("row {r} has {} entries, expected 4", row.len())));
            }
            for (c, x) in row.iter().enumerate() {
                match x.as_f64() {
                    Some(x) if x.is_finite() => m[r][c] = x,
                    _ => return Err(self.err(field, format!("entry [{r}][{c}] is not a finite number: {x}"))),
                }
            }
        }
        if rows.len() == 4 {
            let dev = (0..4).map(|c| (m[3][c] - if c == 3 { 1.0 } else { 0.0 }).abs()).fold(0.0, f64::max);
            if dev > BOTTOM_ROW_TOL {
                return Err(
                    self.err(field, format!("bottom row is {:?}, expected [0, 0, 0, 1] (a projective matrix?)", m[3]))
                );
            }
        }
        let mut dev = 0.0f64;
        for i in 0..3 {
            for j in 0..3 {
                let dot: f64 = (0..3).map(|k| m[k][i] * m[k][j]).sum();
                dev = dev.max((dot - if i == j { 1.0 } else { 0.0 }).abs());
            }
        }
        let det = m[0][0] * (m[1][1] * m[2][2] - m[1][2] * m[2][1]) - m[0][1] * (m[1][0] * m[2][2] - m[1][2] * m[2][0])
            + m[0][2] * (m[1][0] * m[2][1] - m[1][1] * m[2][0]);
        if dev > ORTHONORMAL_TOL || det < 0.0 {
            return Err(self.err(
                field,
                format!(
                    "rotation part is not a rotation (max |RᵀR − I| = {dev:.2e}, det = {det:.4}); \
                     scaled, sheared or mirrored camera matrices are not supported"
                ),
            ));
        }
        let mut out = [[0.0f32; 4]; 3];
        for r in 0..3 {
            for c in 0..4 {
                out[r][c] = m[r][c] as f32;
            }
        }
        Ok(out)
    }

    /// A `[x, y, z]` array of finite numbers.
    fn vec3(&self, v: &Value, field: &str) -> Result<[f64; 3], DatasetError> {
        let bad = || self.err(field, format!("expected [x, y, z] of finite numbers, got {v}"));
        let a = v.as_array().filter(|a| a.len() == 3).ok_or_else(bad)?;
        let mut out = [0.0; 3];
        for (o, x) in out.iter_mut().zip(a) {
            *o = x.as_f64().filter(|x| x.is_finite()).ok_or_else(bad)?;
        }
        Ok(out)
    }

    /// The scene box the file asks for: Selvedge's `aabb`, else instant-ngp's `aabb_scale`.
    fn box_spec(&self, top: &Map<String, Value>) -> Result<BoxSpec, DatasetError> {
        if let Some(v) = top.get("aabb") {
            let bad = || self.err("aabb", format!("expected [[xmin, ymin, zmin], [xmax, ymax, zmax]], got {v}"));
            let corners = v.as_array().filter(|a| a.len() == 2).ok_or_else(bad)?;
            let lo = self.vec3(&corners[0], "aabb[0]")?;
            let hi = self.vec3(&corners[1], "aabb[1]")?;
            if (0..3).any(|k| lo[k] >= hi[k]) {
                return Err(self.err("aabb", format!("min {lo:?} must be below max {hi:?} on every axis")));
            }
            let to_v = |p: [f64; 3]| Vec3::new(p[0] as f32, p[1] as f32, p[2] as f32);
            return Ok(BoxSpec::Explicit(Aabb::new(to_v(lo), to_v(hi))));
        }
        let Some(k) = self.num(top, "aabb_scale", "")? else {
            return Ok(BoxSpec::None);
        };
        if k <= 0.0 {
            return Err(self.err("aabb_scale", format!("must be > 0, got {k}")));
        }
        let scale = self.num(top, "scale", "")?.unwrap_or(NGP_DEFAULT_SCALE);
        if scale <= 0.0 {
            return Err(self.err("scale", format!("must be > 0, got {scale}")));
        }
        let offset = match top.get("offset") {
            None | Some(Value::Null) => NGP_DEFAULT_OFFSET,
            Some(v) => self.vec3(v, "offset")?,
        };
        Ok(BoxSpec::NgpScale(ngp_box(k, scale, offset)))
    }
}

/// instant-ngp's render box in world units: in its unit-cube space (world · scale + offset)
/// the box is 0.5 ± 0.5·aabb_scale, so in world space the centre is (0.5 − offset)/scale
/// and the half-extent aabb_scale/(2·scale) (≈ 1.515·aabb_scale with the defaults).
pub(super) fn ngp_box(aabb_scale: f64, scale: f64, offset: [f64; 3]) -> Aabb {
    let half = 0.5 * aabb_scale / scale;
    let c = |k: usize| (0.5 - offset[k]) / scale;
    let lo = Vec3::new((c(0) - half) as f32, (c(1) - half) as f32, (c(2) - half) as f32);
    let hi = Vec3::new((c(0) + half) as f32, (c(1) + half) as f32, (c(2) + half) as f32);
    Aabb::new(lo, hi)
}

/// The frame name for a `file_path`: its basename, without the extension when that is
/// an image extension (`./test/r_0` → `r_0`, `images/f_001.png` → `f_001`).
pub(super) fn frame_name(file_path: &str) -> String {
    let base = file_path.rsplit(['/', '\\']).next().unwrap_or(file_path);
    if let Some((stem, ext)) = base.rsplit_once('.') {
        if !stem.is_empty() && IMAGE_EXTENSIONS.iter().any(|e| e.eq_ignore_ascii_case(ext)) {
            return stem.to_string();
        }
    }
    base.to_string()
}

/// Image paths to try for a `file_path`: as given, then with `.png` appended (unless it
/// already ends in `.png`), relative to the dataset folder.
pub(super) fn image_candidates(dir: &Path, file_path: &str) -> Vec<PathBuf> {
    let given = dir.join(file_path);
    let mut out = vec![given.clone()];
    if !file_path.to_ascii_lowercase().ends_with(".png") {
        out.push(dir.join(format!("{file_path}.png")));
    }
    out
}

/// Parses the json text of a split file found at `json` in dataset folder `dir`.
pub(super) fn parse_split(json: &Path, dir: &Path, text: &str) -> Result<ParsedSplit, DatasetError> {
    let ctx = Ctx { json };
    let root: Value =
        serde_json::from_str(text).map_err(|source| DatasetError::Json { path: json.to_path_buf(), source })?;
    let top = root.as_object().ok_or_else(|| ctx.err("(top level)", "expected a JSON object"))?;
    ctx.check_pinhole(top, "")?;
    let top_focal = ctx.focal(top, "")?;
    let top_cx = ctx.num(top, "cx", "")?;
    let top_cy = ctx.num(top, "cy", "")?;
    let top_w = ctx.side(top, "w", "")?;
    let top_h = ctx.side(top, "h", "")?;
    let box_spec = ctx.box_spec(top)?;

    let frames_v =
        top.get("frames").ok_or_else(|| ctx.err("frames", "missing (the list of images with their camera poses)"))?;
    let frames_a = frames_v.as_array().ok_or_else(|| ctx.err("frames", "expected an array"))?;
    if frames_a.is_empty() {
        return Err(ctx.err("frames", "is empty"));
    }
    let mut frames = Vec::with_capacity(frames_a.len());
    for (index, fv) in frames_a.iter().enumerate() {
        let prefix = format!("frames[{index}].");
        let f = fv.as_object().ok_or_else(|| ctx.err(format!("frames[{index}]"), "expected an object"))?;
        let file_path = match f.get("file_path") {
            Some(Value::String(s)) if !s.trim().is_empty() => s.clone(),
            Some(v) => {
                return Err(ctx.err(format!("{prefix}file_path"), format!("expected a non-empty string, got {v}")))
            }
            None => return Err(ctx.err(format!("{prefix}file_path"), "missing")),
        };
        let c2w = ctx.matrix(f.get("transform_matrix"), &format!("{prefix}transform_matrix"))?;
        ctx.check_pinhole(f, &prefix)?;
        // A frame that gives any focal key of its own overrides the whole top-level form.
        let focal = match ctx.focal(f, &prefix)? {
            Some(fl) => fl,
            None => top_focal.ok_or_else(|| {
                ctx.err(
                    "camera_angle_x",
                    format!(
                        "no intrinsics for frames[{index}]: give camera_angle_x, or fl_x, fl_y, \
                         cx, cy, w, h (top level or per frame)"
                    ),
                )
            })?,
        };
        let intr = Intrinsics {
            focal,
            cx: ctx.num(f, "cx", &prefix)?.or(top_cx),
            cy: ctx.num(f, "cy", &prefix)?.or(top_cy),
            w: ctx.side(f, "w", &prefix)?.or(top_w),
            h: ctx.side(f, "h", &prefix)?.or(top_h),
        };
        let candidates = image_candidates(dir, &file_path);
        let found = candidates.iter().find(|p| p.is_file()).cloned();
        frames.push(RawFrame { index, name: frame_name(&file_path), file_path, candidates, found, c2w, intr });
    }
    Ok(ParsedSplit { frames, box_spec })
}
