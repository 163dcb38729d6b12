use super::*;

fn parse(text: &str) -> Result<StationConfig, ConfigError> {
    StationConfig::from_toml_str(text, Path::new("station.toml"))
}

#[test]
fn the_shipped_config_parses_and_paths_are_relative_to_it() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs/station.toml");
    let c = StationConfig::load(&path).unwrap_or_else(|e| panic!("{e}"));
    assert!(c.model.path.starts_with(path.parent().unwrap_or(Path::new("."))), "{:?}", c.model.path);
    assert_eq!(c.render.renderer, RendererChoice::NerfCpu);
    assert_eq!(parse("").unwrap_or_else(|e| panic!("{e}")), StationConfig::default());
}

#[test]
fn errors_name_the_file_and_the_key() {
    let e = parse("[force]\nnewtons_per_presure = 2.0\n").map(|_| ()).unwrap_err().to_string();
    assert!(e.contains("station.toml") && e.contains("newtons_per_presure"), "{e}");
    let e = parse("[force]\nfriction = 1.5\n").map(|_| ()).unwrap_err().to_string();
    assert!(e.contains("force.friction = 1.5"), "{e}");
    let e = parse("[render]\nsize = \"big\"\n").map(|_| ()).unwrap_err().to_string();
    assert!(e.contains("size") && e.contains("line 2"), "{e}");
    let e = parse("[intensity]\nsteady_threshold = 0.9\n").map(|_| ()).unwrap_err().to_string();
    assert!(e.contains("intensity.steady_threshold"), "{e}");
    let e = parse("[render]\nbackground = \"1,2,3\"\n").map(|_| ()).unwrap_err().to_string();
    assert!(e.contains("render.background"), "{e}");
    let e = parse("[devices]\nmode = \"paths\"\n").map(|_| ()).unwrap_err().to_string();
    assert!(e.contains("devices.mode"), "{e}");
    let e = parse("[imu]\nmode = \"sideways\"\n").map(|_| ()).unwrap_err().to_string();
    assert!(e.contains("sideways"), "{e}");
    let e = parse("[physics.network.update]\nstep = 3\n").map(|_| ()).unwrap_err().to_string();
    assert!(e.contains("step"), "{e}");
    let e = parse("[physics.network.update]\nrate = -1.0\n").map(|_| ()).unwrap_err().to_string();
    assert!(e.contains("physics.network.update.rate"), "{e}");
    let e = parse("[model]\npath = \"m.safetensors\"\nappearance = \"glossy\"\n").map(|_| ()).unwrap_err().to_string();
    assert!(e.contains("glossy") && e.contains("appearance"), "{e}");
    let c = parse("[model]\npath = \"m.safetensors\"\nappearance = \"radiance\"\n").unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(c.model.appearance, Some(selvedge_core::appearance::Appearance::Radiance));
}

#[test]
fn the_network_path_is_chosen_by_one_key_and_its_budget_by_a_table() {
    let c = parse("[physics]\ndeformation = \"network\"\n[physics.network]\npretrain_steps = 50\n[physics.network.update]\nsteps = 8\n")
        .unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(c.physics.deformation, DeformationSource::Network);
    assert_eq!((c.physics.network.pretrain_steps, c.physics.network.update.steps), (50, 8));
    assert_eq!(c.physics.network.update.batch, selvedge_core::network::LocalUpdate::default().batch);
    assert_eq!(StationConfig::default().physics.deformation, DeformationSource::Modal);
}

#[test]
fn backgrounds() {
    assert_eq!(parse_background("0.5, 0.25,1"), Some([0.5, 0.25, 1.0]));
    assert_eq!(parse_background("NaN,0,0"), None);
    assert_eq!(parse_background("grey"), None);
}
