//! The dataset writer: renders the tapestry from the rig's views and writes the
//! Blender/instant-ngp layout of DESIGN §8 beside `scene.toml` and `rest_offset.csv`.

use std::path::{Path, PathBuf};

use image::RgbaImage;
use selvedge_types::camera::Camera;
use selvedge_types::scene::{
    BoundarySpec, DisplacementField, EdgeCondition, MaterialSpec, PrestressSpec, SceneSpec, SheetSpec, SCENE_FORMAT,
};
use selvedge_types::sequence::{SequenceFrame, SequenceIndex, SEQUENCE_FORMAT};
use selvedge_types::{Clock, MonotonicClock};
use serde::{Deserialize, Serialize};

use crate::folds::{Folds, REST_GRID_TOLERANCE_M};
use crate::render::{Lighting, Renderer};
use crate::surface::{RestShape, SheetSurface};
use crate::texture::TapestryTexture;
use crate::views::ViewRig;
use crate::SynthError;

/// Name of the rest-offset CSV written beside `scene.toml`.
pub const REST_OFFSET_FILE: &str = "rest_offset.csv";
/// Largest tessellation quad, metres (keeps the mesh within ~0.02 mm of the folds).
const MAX_CELL_M: f64 = 0.004;
/// Margin of the scene box around the sheet in s and t, metres.
const AABB_MARGIN_ST_M: f64 = 0.05;
/// Margin of the scene box on each side of the sheet along n, metres.
const AABB_MARGIN_N_M: f64 = 0.25;

/// What to generate.
#[derive(Debug, Clone, PartialEq)]
pub struct TapestryOptions {
    /// Image width and height, pixels.
    pub resolution: u32,
    /// Number of training views.
    pub train_views: usize,
    /// Number of held-out test views.
    pub test_views: usize,
    /// Seed of the folds, texture variation, camera placement and sample jitter.
    pub seed: u64,
    /// Supersamples per pixel side (n² per pixel).
    pub samples_per_pixel_side: u32,
    /// When given, also render split `deformed_test`: the test cameras looking at the
    /// sheet displaced by this field (sheet frame, on top of the rest folds).
    pub displacement: Option<DisplacementField>,
    /// The light every view is rendered under (a moved light gives relit ground truth).
    pub lighting: Lighting,
    /// When given, also render split `sequence`: the sheet in motion, filmed at every
    /// instant from the same few cameras, with `sequence.json` indexing it.
    pub sequence: Option<MotionSequence>,
}

/// A sheet in motion to film: one field per instant.
#[derive(Debug, Clone, PartialEq)]
pub struct MotionSequence {
    /// Seconds of each instant, increasing.
    pub times_s: Vec<f64>,
    /// The field at each instant (sheet frame, on top of the rest folds).
    pub fields: Vec<DisplacementField>,
    /// Cameras filming it (fixed, seeded positions on the view cap, not the test ones).
    pub cameras: usize,
    /// Where the motion came from, recorded in `sequence.json`.
    pub source: Option<String>,
}

/// The split a [`MotionSequence`] is written as.
pub const SEQUENCE_SPLIT: &str = "sequence";
/// The index of that split, in the dataset folder.
pub const SEQUENCE_INDEX_FILE: &str = "sequence.json";

impl Default for TapestryOptions {
    fn default() -> Self {
        TapestryOptions {
            resolution: 256,
            train_views: 60,
            test_views: 12,
            seed: 0,
            samples_per_pixel_side: 4,
            displacement: None,
            lighting: Lighting::default(),
            sequence: None,
        }
    }
}

impl TapestryOptions {
    /// Checks the ranges: resolution 1..=8192, samples per side 1..=32, a unit light
    /// direction and non-negative light.
    pub fn validate(&self) -> Result<(), SynthError> {
        if !(1..=8192).contains(&self.resolution) {
            return Err(SynthError::option("resolution", format!("must be in 1..=8192 (found {})", self.resolution)));
        }
        if !(1..=32).contains(&self.samples_per_pixel_side) {
            return Err(SynthError::option(
                "samples_per_pixel_side",
                format!("must be in 1..=32 (found {})", self.samples_per_pixel_side),
            ));
        }
        let l = &self.lighting;
        if !(l.direction.is_finite() && (l.direction.length() - 1.0).abs() < 1e-6) {
            return Err(SynthError::option(
                "lighting.direction",
                format!("must be a unit vector (found {})", l.direction),
            ));
        }
        if !(l.ambient.is_finite() && l.diffuse.is_finite() && l.ambient >= 0.0 && l.diffuse >= 0.0) {
            return Err(SynthError::option("lighting", "ambient and diffuse must be finite and ≥ 0".to_string()));
        }
        Ok(())
    }
}

/// One split written to disk.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SplitSummary {
    /// Split name (`train`, `test`, `deformed_test`).
    pub name: String,
    /// Number of images.
    pub views: usize,
    /// The `transforms_<split>.json` file.
    pub transforms: PathBuf,
}

/// What [`generate_tapestry`] wrote, with the accuracy of the ground truth.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GenerateSummary {
    /// The dataset folder.
    pub out_dir: PathBuf,
    /// The splits, in the order written.
    pub splits: Vec<SplitSummary>,
    /// Images written over all splits.
    pub views_written: usize,
    /// Image width = height, pixels.
    pub resolution: u32,
    /// Supersamples per pixel.
    pub samples_per_pixel: u32,
    /// The seed used.
    pub seed: u64,
    /// The `scene.toml` written.
    pub scene: PathBuf,
    /// The `rest_offset.csv` written.
    pub rest_offset: PathBuf,
    /// Nodes of the rest-offset grid along s and t.
    pub rest_offset_grid: [usize; 2],
    /// Largest distance between the CSV's bilinear surface and the rendered folds, metres.
    pub rest_offset_max_error_m: f64,
    /// Tessellation quads along s and t.
    pub mesh_cells: [usize; 2],
    /// Largest distance between the tessellation and the smooth rest surface, metres.
    pub mesh_max_error_m: f64,
    /// Horizontal field of view of every camera, radians.
    pub camera_angle_x: f64,
    /// Nominal camera distance from the sheet centre, metres.
    pub camera_distance_m: f64,
    /// The scene box written as `aabb` in the transforms files.
    pub aabb: [[f64; 3]; 2],
    /// Wall-clock seconds the generation took.
    pub seconds: f64,
}

/// One frame of a transforms file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TransformsFrame {
    /// Image path relative to the dataset folder, without extension (`./train/r_000`).
    pub file_path: String,
    /// Camera-to-world matrix, OpenGL axes, rows.
    pub transform_matrix: [[f64; 4]; 4],
}

/// A `transforms_<split>.json` as written (Blender layout plus the `aabb` extension).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TransformsFile {
    /// Horizontal field of view, radians.
    pub camera_angle_x: f64,
    /// Selvedge extension: the world box containing the sheet and its motion margins.
    pub aabb: [[f64; 3]; 2],
    /// The frames.
    pub frames: Vec<TransformsFrame>,
}

/// The synthetic tapestry's `scene.toml`: a 1.0 m × 1.4 m wool hanging centred on the
/// world origin facing +z, pinned along its top edge, under gravity.
pub fn tapestry_scene() -> SceneSpec {
    SceneSpec {
        format: SCENE_FORMAT.to_string(),
        sheet: SheetSpec {
            width_m: 1.0,
            height_m: 1.4,
            origin_m: [-0.5, -0.7, 0.0],
            s_axis: [1.0, 0.0, 0.0],
            t_axis: [0.0, 1.0, 0.0],
            band_m: 0.02,
            rest_offset: Some(REST_OFFSET_FILE.to_string()),
        },
        boundary: BoundarySpec {
            s_min: EdgeCondition::Free,
            s_max: EdgeCondition::Free,
            t_min: EdgeCondition::Free,
            t_max: EdgeCondition::Pinned,
        },
        // A heavy wool tapestry weave. Fabrics bend far more easily than a plate of the
        // same E and h would (E h³/12(1−ν²) ≈ 6e-3 N·m here), hence the explicit B.
        material: MaterialSpec {
            preset: Some("wool".to_string()),
            young_modulus_pa: Some(2.0e7),
            poisson_ratio: Some(0.3),
            areal_density_kg_m2: Some(0.45),
            thickness_m: Some(1.5e-3),
            bending_rigidity_n_m: Some(5.0e-5),
            damping_ratio: Some(0.03),
        },
        prestress: Some(PrestressSpec { gravity_m_s2: [0.0, -9.81, 0.0], tension_n_m: [0.0, 0.0] }),
    }
}

/// The scene box: the sheet ± 5 cm in s and t and ± 25 cm along n, grown to contain
/// `surface` ± the band half-thickness.
pub fn scene_aabb(sheet: &SheetSpec, surface: &SheetSurface) -> [[f64; 3]; 2] {
    let mut lo = [f64::INFINITY; 3];
    let mut hi = [f64::NEG_INFINITY; 3];
    let mut grow = |p: [f64; 3]| {
        for k in 0..3 {
            lo[k] = lo[k].min(p[k]);
            hi[k] = hi[k].max(p[k]);
        }
    };
    let (ms, mn) = (AABB_MARGIN_ST_M, AABB_MARGIN_N_M);
    for s in [-ms, sheet.width_m + ms] {
        for t in [-ms, sheet.height_m + ms] {
            for n in [-mn, mn] {
                grow(sheet.world_point(s, t, [0.0, 0.0, n]));
            }
        }
    }
    let b = surface.bounds();
    let band = sheet.band_m;
    grow([f64::from(b.min.x) - band, f64::from(b.min.y) - band, f64::from(b.min.z) - band]);
    grow([f64::from(b.max.x) + band, f64::from(b.max.y) + band, f64::from(b.max.z) + band]);
    [lo, hi]
}

/// The 4×4 camera-to-world matrix of a camera (rows, last row 0 0 0 1).
pub fn transform_matrix(camera: &Camera) -> [[f64; 4]; 4] {
    let m = camera.c2w;
    let row = |r: usize| [f64::from(m[r][0]), f64::from(m[r][1]), f64::from(m[r][2]), f64::from(m[r][3])];
    [row(0), row(1), row(2), [0.0, 0.0, 0.0, 1.0]]
}

/// The renderer for the synthetic tapestry with `seed`'s folds and `displacement` on top,
/// tessellated finely enough for `rig`'s pixel size, under the default light (set
/// `lighting` on the result to move it).
pub fn tapestry_renderer(
    scene: &SceneSpec,
    folds: &Folds,
    rig: &ViewRig,
    seed: u64,
    samples_per_side: u32,
    displacement: Option<DisplacementField>,
) -> Result<Renderer, SynthError> {
    // At least two quads across each pixel's footprint on the sheet.
    let cell = (0.5 * rig.pixel_footprint_m()).min(MAX_CELL_M);
    let surface = SheetSurface::with_max_cell(&scene.sheet, RestShape::Folds(folds.clone()), displacement, cell)?;
    Ok(Renderer {
        surface,
        texture: TapestryTexture::new(scene.sheet.width_m, scene.sheet.height_m, seed),
        lighting: Lighting::default(),
        samples_per_side,
        seed,
    })
}

/// Generates the synthetic tapestry dataset in `out_dir` (created if needed):
/// `scene.toml`, `rest_offset.csv`, `transforms_{train,test}.json` with `train/r_XXX.png`
/// and `test/r_XXX.png`, and, when `options.displacement` is set, the `deformed_test`
/// split rendered from the test cameras. Same options → byte-identical files.
pub fn generate_tapestry(options: &TapestryOptions, out_dir: &Path) -> Result<GenerateSummary, SynthError> {
    let clock = MonotonicClock::new();
    let start = clock.now();
    options.validate()?;
    let scene = tapestry_scene();
    let sheet = &scene.sheet;
    if let Some(d) = &options.displacement {
        d.check_extent(sheet.width_m, sheet.height_m, "displacement field")?;
    }
    if let Some(seq) = &options.sequence {
        seq.validate(sheet)?;
    }
    std::fs::create_dir_all(out_dir).map_err(SynthError::io(out_dir))?;

    let folds = Folds::from_seed(options.seed, sheet.width_m, sheet.height_m);
    let (rest_field, rest_err) = folds.fitted_field(REST_GRID_TOLERANCE_M)?;
    let rest_path = out_dir.join(REST_OFFSET_FILE);
    rest_field.save(&rest_path)?;
    let scene_path = out_dir.join("scene.toml");
    scene.save(&scene_path)?;

    let rig = ViewRig::for_sheet(sheet, options.resolution);
    let spp = options.samples_per_pixel_side;
    let mut renderer = tapestry_renderer(&scene, &folds, &rig, options.seed, spp, None)?;
    renderer.lighting = options.lighting;
    let aabb = scene_aabb(sheet, &renderer.surface);
    let train = rig.train_cameras(options.train_views, options.seed);
    let test = rig.test_cameras(options.test_views, options.seed);

    let mut splits = Vec::new();
    splits.push(write_split(&renderer, out_dir, "train", &train, rig.camera_angle_x, aabb)?);
    splits.push(write_split(&renderer, out_dir, "test", &test, rig.camera_angle_x, aabb)?);
    let mesh_cells = renderer.surface.cells();
    let mesh_max_error_m = renderer.surface.max_mesh_deviation();
    drop(renderer);
    if let Some(d) = &options.displacement {
        let mut deformed = tapestry_renderer(&scene, &folds, &rig, options.seed, spp, Some(d.clone()))?;
        deformed.lighting = options.lighting;
        splits.push(write_split(&deformed, out_dir, "deformed_test", &test, rig.camera_angle_x, aabb)?);
    }
    if let Some(seq) = &options.sequence {
        splits.push(write_sequence(&scene, &folds, &rig, options, seq, out_dir, aabb)?);
    }

    Ok(GenerateSummary {
        out_dir: out_dir.to_path_buf(),
        views_written: splits.iter().map(|s| s.views).sum(),
        splits,
        resolution: options.resolution,
        samples_per_pixel: spp * spp,
        seed: options.seed,
        scene: scene_path,
        rest_offset: rest_path,
        rest_offset_grid: [rest_field.nx(), rest_field.ny()],
        rest_offset_max_error_m: rest_err,
        mesh_cells,
        mesh_max_error_m,
        camera_angle_x: f64::from(rig.camera_angle_x),
        camera_distance_m: rig.distance_m,
        aabb,
        seconds: clock.now().seconds_since(start),
    })
}

/// Renders `cameras` (all with horizontal field of view `camera_angle_x`) into
/// `<out>/<split>/r_XXX.png` and writes `transforms_<split>.json`.
pub fn write_split(
    renderer: &Renderer,
    out_dir: &Path,
    split: &str,
    cameras: &[Camera],
    camera_angle_x: f32,
    aabb: [[f64; 3]; 2],
) -> Result<SplitSummary, SynthError> {
    let view = |k: usize| Ok((cameras[k], renderer.render_view(&cameras[k])));
    write_views(cameras.len(), view, out_dir, split, camera_angle_x, aabb)
}

/// [`write_split`] for `count` views that `view(k)` renders (a sheet in motion has a
/// renderer per instant), in order.
fn write_views(
    count: usize,
    mut view: impl FnMut(usize) -> Result<(Camera, RgbaImage), SynthError>,
    out_dir: &Path,
    split: &str,
    camera_angle_x: f32,
    aabb: [[f64; 3]; 2],
) -> Result<SplitSummary, SynthError> {
    let dir = out_dir.join(split);
    std::fs::create_dir_all(&dir).map_err(SynthError::io(&dir))?;
    let digits = count.saturating_sub(1).to_string().len().max(3);
    let mut frames = Vec::with_capacity(count);
    for k in 0..count {
        let name = format!("r_{k:0digits$}");
        let path = dir.join(format!("{name}.png"));
        let (cam, img) = view(k)?;
        img.save_with_format(&path, image::ImageFormat::Png)
            .map_err(|source| SynthError::Image { path: path.clone(), source })?;
        frames
            .push(TransformsFrame { file_path: format!("./{split}/{name}"), transform_matrix: transform_matrix(&cam) });
    }
    let file = TransformsFile { camera_angle_x: f64::from(camera_angle_x), aabb, frames };
    let path = out_dir.join(format!("transforms_{split}.json"));
    let text = serde_json::to_string_pretty(&file).map_err(|source| SynthError::Json { path: path.clone(), source })?;
    std::fs::write(&path, text + "\n").map_err(SynthError::io(&path))?;
    Ok(SplitSummary { name: split.to_string(), views: count, transforms: path })
}

impl MotionSequence {
    /// Checks the sequence: as many times as fields, times finite and increasing, at
    /// least one camera, every field covering the sheet.
    pub fn validate(&self, sheet: &SheetSpec) -> Result<(), SynthError> {
        if self.fields.is_empty() || self.fields.len() != self.times_s.len() {
            return Err(SynthError::option(
                "sequence",
                format!(
                    "needs one time per field ({} times, {} fields, at least one)",
                    self.times_s.len(),
                    self.fields.len()
                ),
            ));
        }
        if self.cameras == 0 {
            return Err(SynthError::option("sequence.cameras", "must be at least 1".to_string()));
        }
        if self.times_s.iter().any(|t| !t.is_finite()) || self.times_s.windows(2).any(|w| w[1] <= w[0]) {
            return Err(SynthError::option("sequence.times_s", "must be finite and increasing".to_string()));
        }
        for (k, f) in self.fields.iter().enumerate() {
            f.check_extent(sheet.width_m, sheet.height_m, &format!("sequence field {k}"))?;
        }
        Ok(())
    }
}

/// Films `seq` from its cameras into split [`SEQUENCE_SPLIT`] (instant-major: the views
/// of instant k are `k·cameras ..`), copies each field beside it as the truth, and writes
/// [`SEQUENCE_INDEX_FILE`].
fn write_sequence(
    scene: &SceneSpec,
    folds: &Folds,
    rig: &ViewRig,
    options: &TapestryOptions,
    seq: &MotionSequence,
    out_dir: &Path,
    aabb: [[f64; 3]; 2],
) -> Result<SplitSummary, SynthError> {
    let cameras = rig.test_cameras(seq.cameras, options.seed ^ 0x5e9a_0000_0000_0003);
    let truth_dir = out_dir.join("sequence_truth");
    std::fs::create_dir_all(&truth_dir).map_err(SynthError::io(&truth_dir))?;
    let mut frames = Vec::with_capacity(seq.fields.len());
    for (k, (time_s, field)) in seq.times_s.iter().zip(&seq.fields).enumerate() {
        let truth = format!("sequence_truth/frame_{k:04}.csv");
        field.save(out_dir.join(&truth))?;
        frames.push(SequenceFrame {
            time_s: *time_s,
            views: (k * seq.cameras..(k + 1) * seq.cameras).collect(),
            truth: Some(truth),
        });
    }
    // One instant's renderer at a time (a fine tessellation each).
    let mut current: Option<(usize, Renderer)> = None;
    let view = |v: usize| -> Result<(Camera, RgbaImage), SynthError> {
        let instant = v / seq.cameras;
        if current.as_ref().map(|(k, _)| *k) != Some(instant) {
            let field = seq.fields[instant].clone();
            let mut r =
                tapestry_renderer(scene, folds, rig, options.seed, options.samples_per_pixel_side, Some(field))?;
            r.lighting = options.lighting;
            current = Some((instant, r));
        }
        let cam = cameras[v % seq.cameras];
        let img = current.as_ref().map(|(_, r)| r.render_view(&cam)).unwrap_or_else(|| RgbaImage::new(1, 1));
        Ok((cam, img))
    };
    let summary = write_views(seq.fields.len() * seq.cameras, view, out_dir, SEQUENCE_SPLIT, rig.camera_angle_x, aabb)?;
    let index = SequenceIndex {
        format: SEQUENCE_FORMAT.to_string(),
        split: SEQUENCE_SPLIT.to_string(),
        cameras: seq.cameras,
        frames,
        source: seq.source.clone(),
    };
    index.save(out_dir.join(SEQUENCE_INDEX_FILE))?;
    Ok(summary)
}
