use super::*;
use std::path::{Path, PathBuf};

const EXAMPLE: &str = r#"
format = "selvedge-scene/1"
[sheet]
width_m = 1.0
height_m = 1.4
origin_m = [-0.5, -0.7, 0.0]
s_axis = [1.0, 0.0, 0.0]
t_axis = [0.0, 1.0, 0.0]
band_m = 0.02
rest_offset = "rest_offset.csv"
[boundary]
s_min = "free"
s_max = "simply-supported"
t_min = "clamped"
t_max = "pinned"
[material]
preset = "silk"
young_modulus_pa = 1.0e8
poisson_ratio = 0.3
areal_density_kg_m2 = 0.06
thickness_m = 2.0e-4
bending_rigidity_n_m = 1.0e-5
damping_ratio = 0.02
[prestress]
gravity_m_s2 = [0.0, -9.81, 0.0]
tension_n_m = [0.0, 0.0]
"#;

fn example() -> SceneSpec {
    match SceneSpec::from_toml_str(EXAMPLE, "scene.toml") {
        Ok(s) => s,
        Err(e) => panic!("example must parse: {e}"),
    }
}

#[test]
fn parses_the_design_example() {
    let s = example();
    assert_eq!(s.boundary.t_max, EdgeCondition::Pinned);
    assert_eq!(s.boundary.s_max, EdgeCondition::SimplySupported);
    assert_eq!(s.boundary.t_min, EdgeCondition::Clamped);
    assert_eq!(s.boundary.s_min, EdgeCondition::Free);
    assert_eq!(s.material.preset.as_deref(), Some("silk"));
    assert_eq!(s.prestress.map(|p| p.gravity_m_s2), Some([0.0, -9.81, 0.0]));
    assert_eq!(s.sheet.normal(), [0.0, 0.0, 1.0]);
    assert_eq!(s.sheet.world_point(0.5, 0.7, [0.0; 3]), [0.0, 0.0, 0.0]);
    assert_eq!(s.sheet.world_point(0.25, 0.1, [0.01, 0.02, 0.03]), [-0.24, -0.58, 0.03]);
    assert_eq!(s.rest_offset_path(Path::new("data/scene.toml")), Some(PathBuf::from("data/rest_offset.csv")));
}

#[test]
fn defaults_for_optional_tables() {
    let text = r#"
format = "selvedge-scene/1"
[sheet]
width_m = 2.0
height_m = 1.0
origin_m = [0.0, 0.0, 0.0]
s_axis = [0.0, 0.0, 1.0]
t_axis = [1.0, 0.0, 0.0]
band_m = 0.01
[prestress]
gravity_m_s2 = [0.0, 0.0, -9.81]
"#;
    let s = SceneSpec::from_toml_str(text, "mini.toml").map_err(|e| e.to_string());
    let s = s.unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(s.boundary, BoundarySpec::default());
    assert_eq!(s.material, MaterialSpec::default());
    assert_eq!(s.prestress.map(|p| p.tension_n_m), Some([0.0, 0.0]));
    assert_eq!(s.sheet.normal(), [0.0, 1.0, 0.0]);
    assert!(s.sheet.rest_offset.is_none());
}

#[test]
fn toml_round_trip() {
    let s = example();
    let text = s.to_toml_string().unwrap_or_else(|e| panic!("{e}"));
    let back = SceneSpec::from_toml_str(&text, "written.toml").unwrap_or_else(|e| panic!("{e}\n{text}"));
    assert_eq!(back, s);
    assert!(text.contains("t_max = \"pinned\""), "{text}");
    assert!(text.contains("s_max = \"simply-supported\""), "{text}");
    // Without the optional parts, too.
    let mut bare = s.clone();
    bare.prestress = None;
    bare.material = MaterialSpec::default();
    bare.sheet.rest_offset = None;
    let text = bare.to_toml_string().unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(SceneSpec::from_toml_str(&text, "bare.toml").ok(), Some(bare));
}

fn error_of(edit: impl Fn(&str) -> String) -> SceneError {
    match SceneSpec::from_toml_str(&edit(EXAMPLE), "scene.toml") {
        Ok(_) => panic!("edited scene should be rejected"),
        Err(e) => e,
    }
}

#[test]
fn every_validation_error_names_its_key() {
    let cases: &[(&str, &str, &str)] = &[
        ("format = \"selvedge-scene/1\"", "format = \"selvedge-scene/2\"", "format"),
        ("width_m = 1.0", "width_m = 0.0", "sheet.width_m"),
        ("width_m = 1.0", "width_m = -1.0", "sheet.width_m"),
        ("width_m = 1.0", "width_m = inf", "sheet.width_m"),
        ("height_m = 1.4", "height_m = nan", "sheet.height_m"),
        ("band_m = 0.02", "band_m = 0.0", "sheet.band_m"),
        ("origin_m = [-0.5, -0.7, 0.0]", "origin_m = [-0.5, nan, 0.0]", "sheet.origin_m"),
        ("s_axis = [1.0, 0.0, 0.0]", "s_axis = [1.2, 0.0, 0.0]", "sheet.s_axis"),
        ("t_axis = [0.0, 1.0, 0.0]", "t_axis = [0.0, 0.5, 0.0]", "sheet.t_axis"),
        ("t_axis = [0.0, 1.0, 0.0]", "t_axis = [0.6, 0.8, 0.0]", "sheet.t_axis"),
        ("rest_offset = \"rest_offset.csv\"", "rest_offset = \" \"", "sheet.rest_offset"),
        ("preset = \"silk\"", "preset = \"\"", "material.preset"),
        ("young_modulus_pa = 1.0e8", "young_modulus_pa = 0.0", "material.young_modulus_pa"),
        ("poisson_ratio = 0.3", "poisson_ratio = 0.5", "material.poisson_ratio"),
        ("poisson_ratio = 0.3", "poisson_ratio = -1.0", "material.poisson_ratio"),
        ("areal_density_kg_m2 = 0.06", "areal_density_kg_m2 = -0.06", "material.areal_density_kg_m2"),
        ("thickness_m = 2.0e-4", "thickness_m = 0.0", "material.thickness_m"),
        ("bending_rigidity_n_m = 1.0e-5", "bending_rigidity_n_m = -1.0", "material.bending_rigidity_n_m"),
        ("damping_ratio = 0.02", "damping_ratio = -0.1", "material.damping_ratio"),
        ("gravity_m_s2 = [0.0, -9.81, 0.0]", "gravity_m_s2 = [0.0, inf, 0.0]", "prestress.gravity_m_s2"),
        ("tension_n_m = [0.0, 0.0]", "tension_n_m = [nan, 0.0]", "prestress.tension_n_m"),
    ];
    for (from, to, key) in cases {
        assert!(EXAMPLE.contains(from), "{from}");
        let e = error_of(|t| t.replacen(from, to, 1));
        assert_eq!(e.key(), Some(*key), "{to}: {e}");
        let msg = e.to_string();
        assert!(msg.starts_with("scene.toml: "), "{msg}");
        assert!(msg.contains(key), "{msg}");
    }
    let e = error_of(|t| t.replacen("s_axis = [1.0, 0.0, 0.0]", "s_axis = [1.2, 0.0, 0.0]", 1));
    assert_eq!(e.to_string(), "scene.toml: sheet.s_axis must be a unit vector (length 1.2)");
}

#[test]
fn unknown_keys_and_bad_values_keep_toml_positions() {
    let e = error_of(|t| t.replacen("band_m = 0.02", "band_m = 0.02\nbandwidth = 3", 1));
    let msg = e.to_string();
    assert!(msg.starts_with("scene.toml: "), "{msg}");
    assert!(msg.contains("bandwidth") && msg.contains("line"), "{msg}");
    let e = error_of(|t| t.replacen("t_max = \"pinned\"", "t_max = \"glued\"", 1));
    let msg = e.to_string();
    assert!(msg.contains("glued") && msg.contains("line 15"), "{msg}");
    let e = error_of(|t| t.replacen("[0.0, 0.0]", "[0.0]", 1));
    assert!(e.to_string().contains("line"), "{e}");
    let e = error_of(|t| t.replacen("[material]", "[materials]", 1));
    assert!(e.to_string().contains("materials"), "{e}");
}

#[test]
fn load_names_the_file() {
    let missing = Path::new("/nonexistent/selvedge/scene.toml");
    let e = SceneSpec::load(missing).err().map(|e| e.to_string()).unwrap_or_default();
    assert!(e.contains("/nonexistent/selvedge/scene.toml"), "{e}");
    let e = DisplacementField::load("/nonexistent/field.csv").err().map(|e| e.to_string()).unwrap_or_default();
    assert!(e.contains("/nonexistent/field.csv"), "{e}");
}

fn field(text: &str) -> Result<DisplacementField, SceneError> {
    DisplacementField::from_csv_str(text, "field.csv")
}

fn bilinear_field() -> DisplacementField {
    // u is bilinear in (s, t), so its bilinear interpolant is exact.
    DisplacementField::from_fn(5, 4, 1.0, 1.5, |s, t| [1.0 + 2.0 * s - t + 0.5 * s * t, -s * t, 0.25 * t - 3.0 * s])
        .unwrap_or_else(|e| panic!("{e}"))
}

#[test]
fn csv_round_trip_is_exact() {
    let f = DisplacementField::from_fn(7, 9, 1.0, 1.4, |s, t| [s.sin() * 1e-3, (t * 3.0).cos() * 1e-2, s * t / 3.0])
        .unwrap_or_else(|e| panic!("{e}"));
    let text = f.to_csv_string();
    assert!(text.starts_with("s_m,t_m,u_s_m,u_t_m,u_n_m\n"));
    assert_eq!(text.lines().count(), 1 + 7 * 9);
    let back = field(&text).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(back, f);
    assert_eq!((back.nx(), back.ny(), back.width(), back.height()), (7, 9, 1.0, 1.4));
    // CRLF line endings and a trailing blank line are accepted.
    let crlf = text.replace('\n', "\r\n") + "\r\n";
    assert_eq!(field(&crlf).ok(), Some(f));
}

#[test]
fn bad_csv_names_line_and_column() {
    let good = bilinear_field().to_csv_string();
    let lines: Vec<&str> = good.lines().collect();
    let join = |ls: &[String]| ls.join("\n");

    // Wrong header.
    let e = field(&good.replacen("u_n_m", "u_z_m", 1)).err().map(|e| e.to_string()).unwrap_or_default();
    assert!(e.starts_with("field.csv:1: header must be exactly"), "{e}");
    assert!(e.contains("missing column `u_n_m`"), "{e}");
    let e = field(&good.replacen("s_m,t_m", "t_m,s_m", 1)).err().map(|e| e.to_string()).unwrap_or_default();
    assert!(e.starts_with("field.csv:1: header"), "{e}");

    // Missing column in a data row (line 4 = third data row).
    let mut ls: Vec<String> = lines.iter().map(|s| s.to_string()).collect();
    ls[3] = ls[3].rsplit_once(',').map(|(a, _)| a.to_string()).unwrap_or_default();
    let e = field(&join(&ls)).err().unwrap_or_else(|| panic!("must fail"));
    assert_eq!(e.line(), Some(4), "{e}");
    assert!(e.to_string().contains("expected 5 columns, found 4"), "{e}");

    // NaN and garbage values name the column.
    let mut ls: Vec<String> = lines.iter().map(|s| s.to_string()).collect();
    let cols: Vec<&str> = lines[6].split(',').collect();
    ls[6] = format!("{},{},{},NaN,{}", cols[0], cols[1], cols[2], cols[4]);
    let e = field(&join(&ls)).err().map(|e| e.to_string()).unwrap_or_default();
    assert!(e.starts_with("field.csv:7: column u_t_m: value must be finite"), "{e}");
    ls[6] = format!("{},{},abc,{},{}", cols[0], cols[1], cols[3], cols[4]);
    let e = field(&join(&ls)).err().map(|e| e.to_string()).unwrap_or_default();
    assert!(e.starts_with("field.csv:7: column u_s_m: not a number"), "{e}");

    // Ragged: one node missing from the second grid row.
    let mut ls: Vec<String> = lines.iter().map(|s| s.to_string()).collect();
    ls.remove(7);
    let e = field(&join(&ls)).err().unwrap_or_else(|| panic!("must fail"));
    assert!(e.to_string().contains("ragged"), "{e}");
    assert!(e.line().is_some(), "{e}");

    // Ragged but a multiple: a whole row too short and another too long.
    let mut ls: Vec<String> = lines.iter().map(|s| s.to_string()).collect();
    ls.remove(7);
    ls.insert(12, ls[11].clone());
    let e = field(&join(&ls)).err().unwrap_or_else(|| panic!("must fail"));
    assert!(e.to_string().contains("grid"), "{e}");
    assert_eq!(e.line(), Some(8), "{e}");

    // Irregular spacing.
    let mut ls: Vec<String> = lines.iter().map(|s| s.to_string()).collect();
    ls[2] = ls[2].replacen("0.25,", "0.3,", 1);
    let e = field(&join(&ls)).err().map(|e| e.to_string()).unwrap_or_default();
    assert!(e.starts_with("field.csv:3: column s_m: irregular"), "{e}");

    // Empty and header-only files.
    assert_eq!(field("").err().and_then(|e| e.line()), Some(1));
    assert!(field("s_m,t_m,u_s_m,u_t_m,u_n_m\n").is_err());
    // A single row along s is not a grid.
    assert!(field("s_m,t_m,u_s_m,u_t_m,u_n_m\n0,0,0,0,0\n1,0,0,0,0\n").is_err());
}

#[test]
fn bilinear_sampling_is_exact_on_bilinear_functions() {
    let f = bilinear_field();
    for &(s, t) in &[(0.0, 0.0), (0.13, 0.77), (0.5, 1.5), (1.0, 0.2), (0.999, 1.234), (0.62, 0.01)] {
        let u = f.sample(s, t);
        let want = [1.0 + 2.0 * s - t + 0.5 * s * t, -s * t, 0.25 * t - 3.0 * s];
        for c in 0..3 {
            assert!((u[c] - want[c]).abs() < 1e-12, "({s}, {t}) c{c}: {} vs {}", u[c], want[c]);
        }
        let g = f.sample_with_gradient(s, t);
        let ds = [2.0 + 0.5 * t, -t, -3.0];
        let dt = [-1.0 + 0.5 * s, -s, 0.25];
        for c in 0..3 {
            assert!((g.d_ds[c] - ds[c]).abs() < 1e-9 && (g.d_dt[c] - dt[c]).abs() < 1e-9, "({s}, {t})");
        }
    }
    // Clamped outside the domain, with zero derivative across the clamp.
    assert_eq!(f.sample(-1.0, 0.5), f.sample(0.0, 0.5));
    assert_eq!(f.sample(0.3, 9.0), f.sample(0.3, 1.5));
    let g = f.sample_with_gradient(2.0, 0.5);
    assert_eq!(g.d_ds, [0.0; 3]);
    assert!(g.d_dt.iter().any(|v| *v != 0.0));
}

#[test]
fn gradient_matches_finite_differences() {
    let f =
        DisplacementField::from_fn(9, 11, 1.0, 1.4, |s, t| [(3.0 * s).sin() * t, (s - t).powi(2), (4.0 * t).cos() + s])
            .unwrap_or_else(|e| panic!("{e}"));
    let h = 1e-7;
    // Points away from cell boundaries, where the piecewise derivative is continuous.
    for &(s, t) in &[(0.07, 0.05), (0.43, 0.91), (0.81, 1.33), (0.3, 0.6)] {
        let g = f.sample_with_gradient(s, t);
        let (sp, sm) = (f.sample(s + h, t), f.sample(s - h, t));
        let (tp, tm) = (f.sample(s, t + h), f.sample(s, t - h));
        for c in 0..3 {
            let fd_s = (sp[c] - sm[c]) / (2.0 * h);
            let fd_t = (tp[c] - tm[c]) / (2.0 * h);
            assert!((g.d_ds[c] - fd_s).abs() < 1e-6, "d/ds c{c} at ({s},{t}): {} vs {fd_s}", g.d_ds[c]);
            assert!((g.d_dt[c] - fd_t).abs() < 1e-6, "d/dt c{c} at ({s},{t}): {} vs {fd_t}", g.d_dt[c]);
        }
        assert_eq!(g.value, f.sample(s, t));
    }
}

#[test]
fn constructors_reject_bad_grids() {
    assert_eq!(
        DisplacementField::zeros(1, 3, 1.0, 1.0).err().and_then(|e| e.key().map(String::from)),
        Some("nx".into())
    );
    assert_eq!(
        DisplacementField::zeros(3, 0, 1.0, 1.0).err().and_then(|e| e.key().map(String::from)),
        Some("ny".into())
    );
    assert!(DisplacementField::zeros(3, 3, 0.0, 1.0).is_err());
    assert!(DisplacementField::zeros(3, 3, 1.0, f64::NAN).is_err());
    let z = DisplacementField::zeros(3, 4, 1.0, 1.4).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(z.max_abs(), 0.0);
    assert!(z.check_extent(1.0, 1.4, "z.csv").is_ok());
    let e = z.check_extent(1.2, 1.4, "z.csv").err().map(|e| e.to_string()).unwrap_or_default();
    assert!(e.starts_with("z.csv: s_m"), "{e}");
}

#[test]
fn csv_file_round_trip() {
    let dir = std::env::temp_dir().join(format!("selvedge-types-scene-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap_or_else(|e| panic!("{e}"));
    let f = bilinear_field();
    let p = dir.join("field.csv");
    f.save(&p).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(DisplacementField::load(&p).ok(), Some(f));
    let s = example();
    let sp = dir.join("scene.toml");
    s.save(&sp).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(SceneSpec::load(&sp).ok(), Some(s));
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn stencil_reproduces_the_bilinear_sample_and_its_mixed_derivative() {
    let f = DisplacementField::from_fn(5, 4, 1.0, 0.6, |s, t| {
        [0.01 * s * t, (3.0 * s).sin() * 0.02, 0.03 * (s - 0.4) * (t - 0.2) + 0.01 * s * s]
    })
    .expect("field");
    for &(s, t) in &[(0.13, 0.07), (0.5, 0.31), (0.99, 0.59), (-0.1, 0.3), (0.4, 0.7)] {
        let st = f.stencil(s, t);
        let smp = f.sample_with_gradient(s, t);
        for c in 0..3 {
            let v = f.component(c);
            assert!((st.apply(&st.weight, v) - smp.value[c]).abs() < 1e-15, "value at ({s}, {t})");
            assert!((st.apply(&st.d_ds, v) - smp.d_ds[c]).abs() < 1e-13, "d/ds at ({s}, {t})");
            assert!((st.apply(&st.d_dt, v) - smp.d_dt[c]).abs() < 1e-13, "d/dt at ({s}, {t})");
            // The mixed derivative: the change of ∂u/∂s along t, inside one cell.
            let h = 1e-6;
            let (a, b) = (f.sample_with_gradient(s, t + h).d_ds[c], f.sample_with_gradient(s, t - h).d_ds[c]);
            let fd = (a - b) / (2.0 * h);
            assert!((st.apply(&st.d_dsdt, v) - fd).abs() < 1e-6 * (1.0 + fd.abs()), "d2/dsdt at ({s}, {t})");
        }
    }
}
