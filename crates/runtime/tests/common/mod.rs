//! What the runtime's integration tests share: a tiny station over a stretched sheet.

use std::path::Path;
use std::sync::Arc;

use glam::Vec3;
use selvedge_core::config::{HashGridConfig, ModelConfig};
use selvedge_core::deform::RestSheet;
use selvedge_core::model::NerfModel;
use selvedge_physics::{builtin_materials, Sheet, SheetMesh, SheetSolver};
use selvedge_runtime::{Station, StationConfig, StationError, StationSetup};
use selvedge_types::camera::{Aabb, Camera};

const SCENE: &str = r#"format = "selvedge-scene/1"

[sheet]
width_m = 1.0
height_m = 1.4
origin_m = [-0.5, -0.7, 0.0]
s_axis = [1.0, 0.0, 0.0]
t_axis = [0.0, 1.0, 0.0]
band_m = 0.02

[boundary]
s_min = "pinned"
s_max = "pinned"
t_min = "pinned"
t_max = "pinned"

[material]
preset = "wool"

[prestress]
gravity_m_s2 = [0.0, -9.81, 0.0]
tension_n_m = [20.0, 20.0]
"#;

/// A 16² station of a tiny untrained model over a stretched 1 × 1.4 m sheet.
#[allow(dead_code)] // not every test binary uses every helper
pub fn tiny_station(dir: &Path) -> Station {
    tiny_station_with(dir, |_| {}).unwrap_or_else(|e| panic!("{e}"))
}

/// [`tiny_station`] with its config changed by `edit` first; what `Station::new` says.
#[allow(dead_code)]
pub fn tiny_station_with(dir: &Path, edit: impl FnOnce(&mut StationConfig)) -> Result<Station, StationError> {
    let scene_path = dir.join("scene.toml");
    std::fs::write(&scene_path, SCENE).expect("scene.toml");
    let (scene, rest) = RestSheet::from_scene_file(&scene_path).unwrap_or_else(|e| panic!("{e}"));
    let library = builtin_materials().unwrap_or_else(|e| panic!("{e}"));
    let sheet = Sheet::from_scene(&scene, &library, "scene.toml").unwrap_or_else(|e| panic!("{e}"));
    let mesh = SheetMesh::with_long_side(16, sheet.size);
    let solver = SheetSolver::new(sheet, mesh).unwrap_or_else(|e| panic!("{e}"));
    let config = ModelConfig {
        grid: HashGridConfig {
            levels: 4,
            features_per_level: 2,
            log2_table_size: 12,
            base_resolution: 8,
            finest_resolution: 64,
        },
        density_hidden: 16,
        colour_hidden: 16,
        colour_layers: 1,
        occupancy_resolution: 16,
        steps_per_diagonal: 64,
    };
    let aabb = Aabb::new(Vec3::new(-0.6, -0.8, -0.3), Vec3::new(0.6, 0.8, 0.3));
    let model = NerfModel::new(config, aabb, 7);
    let mut c = StationConfig::default();
    c.physics.mesh = 16;
    c.physics.modes = 8;
    c.render.size = 16;
    c.render.interactive_size = 8;
    edit(&mut c);
    let camera = Camera::look_at(Vec3::new(0.0, 0.0, 2.5), Vec3::ZERO, Vec3::Y, 0.8, 16, 16);
    let setup = StationSetup {
        config: c,
        model: Arc::new(model),
        scene,
        rest,
        camera,
        view_name: "test".into(),
        solver,
        surface: None,
    };
    Station::new(setup)
}
