//! `selvedge scene`: writes a synthetic textile scene with exact ground truth as a
//! transforms.json dataset (plus scene.toml and rest_offset.csv), optionally with a
//! `deformed_test` split of the sheet under a displacement field.

use crate::output::print_json;
use anyhow::{bail, Context, Result};
use clap::Args;
use selvedge_synth::{generate_tapestry, tapestry_scene, DisplacementShape, Lighting, MotionSequence, TapestryOptions};
use selvedge_types::scene::DisplacementField;
use selvedge_types::sequence::SimulationIndex;
use std::path::PathBuf;

/// Where `--displacement-shape` writes its field, inside the output folder.
pub const DISPLACEMENT_FILE: &str = "displacement.csv";

/// Arguments of `selvedge scene`.
#[derive(Args, Debug, Clone)]
pub struct SceneArgs {
    /// Which scene: `tapestry` (a hanging woven sheet with an embroidered motif).
    #[arg(long, default_value = "tapestry")]
    pub preset: String,
    /// Output dataset folder (created).
    #[arg(long)]
    pub out: PathBuf,
    /// Image width and height in pixels.
    #[arg(long, default_value_t = 256)]
    pub res: u32,
    /// Training views.
    #[arg(long, default_value_t = 60)]
    pub train_views: usize,
    /// Test views.
    #[arg(long, default_value_t = 12)]
    pub test_views: usize,
    /// Seed (same seed, same bytes).
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Also render the test cameras with the sheet deformed by this displacement field
    /// (DESIGN §8 CSV) as split `deformed_test`.
    #[arg(long, conflicts_with = "displacement_shape")]
    pub displacement: Option<PathBuf>,
    /// Like --displacement, with a built-in shape: `press` (a 6 cm dent at the centre,
    /// R = 0.25 m) or `wind` (a 4 cm billow, still along the pinned top edge). The field is
    /// also written as `displacement.csv` in the output folder.
    #[arg(long, value_name = "SHAPE")]
    pub displacement_shape: Option<DisplacementShape>,
    /// Also film a sheet in motion: the frames of a `physics simulate` output folder
    /// (its index.json), each instant from the same --sequence-cameras cameras, as split
    /// `sequence` with `sequence.json` indexing it and each frame's field as its truth
    /// (`sequence_truth/`): what `fit-material` identifies a material from.
    #[arg(long, value_name = "DIR")]
    pub displacement_sequence: Option<PathBuf>,
    /// Cameras filming --displacement-sequence.
    #[arg(long, default_value_t = 3)]
    pub sequence_cameras: usize,
    /// Film only every k-th frame of --displacement-sequence.
    #[arg(long, default_value_t = 1)]
    pub sequence_every: usize,
    /// Render every view with the light turned by YAW,PITCH degrees (about +y, after
    /// about +x): relit ground truth for `selvedge render --rotate-light-deg`.
    #[arg(long, value_name = "YAW,PITCH", allow_hyphen_values = true)]
    pub rotate_light_deg: Option<super::flags::LightTurn>,
    /// Print a JSON summary.
    #[arg(long)]
    pub json: bool,
}

/// Runs the command.
pub fn run(a: SceneArgs) -> Result<()> {
    if a.preset != "tapestry" {
        bail!("--preset {:?}: unknown scene preset (available: tapestry)", a.preset);
    }
    if !(8..=4096).contains(&a.res) {
        bail!("--res {}: must be between 8 and 4096", a.res);
    }
    let displacement = match (&a.displacement, a.displacement_shape) {
        (Some(p), _) => Some(DisplacementField::load(p)?),
        (None, Some(shape)) => {
            let field = shape.field(&tapestry_scene().sheet)?;
            std::fs::create_dir_all(&a.out).with_context(|| format!("creating {}", a.out.display()))?;
            let path = a.out.join(DISPLACEMENT_FILE);
            field.save(&path)?;
            Some(field)
        }
        (None, None) => None,
    };
    let sequence = match &a.displacement_sequence {
        Some(dir) => Some(motion_sequence(dir, a.sequence_cameras, a.sequence_every)?),
        None => None,
    };
    let mut lighting = Lighting::default();
    if let Some(turn) = a.rotate_light_deg {
        lighting.direction = (turn.rotation() * lighting.direction).normalize();
    }
    let opts = TapestryOptions {
        resolution: a.res,
        train_views: a.train_views,
        test_views: a.test_views,
        seed: a.seed,
        displacement,
        lighting,
        sequence,
        ..TapestryOptions::default()
    };
    let summary =
        generate_tapestry(&opts, &a.out).with_context(|| format!("writing the scene to {}", a.out.display()))?;
    if a.json {
        print_json(&summary)?;
    } else {
        eprintln!("wrote the tapestry scene to {}", a.out.display());
    }
    Ok(())
}

/// The frames of a simulation folder as a sequence to film (every `every`-th).
fn motion_sequence(dir: &std::path::Path, cameras: usize, every: usize) -> Result<MotionSequence> {
    if every == 0 {
        bail!("--sequence-every must be at least 1");
    }
    let (index, base) = SimulationIndex::load(dir)?;
    let mut times_s = Vec::new();
    let mut fields = Vec::new();
    for f in index.frames.iter().step_by(every) {
        times_s.push(f.time_s);
        fields.push(DisplacementField::load(base.join(&f.file))?);
    }
    Ok(MotionSequence { times_s, fields, cameras, source: Some(dir.display().to_string()) })
}
