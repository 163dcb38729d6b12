use super::*;
use crate::deform::tests::{field, press, rest_folds, sheet};
use rand::{Rng, SeedableRng};
use rand_pcg::Pcg64;
use selvedge_types::scene::{SceneSpec, SheetSpec};

const TAN60: f64 = 1.732_050_807_568_877_2;

/// u_n = A sin(k s) sin-ish along t with max slope tan 60° along s, on a fine grid.
fn steep(sheet: &SheetSpec) -> DisplacementField {
    let k = std::f64::consts::TAU / 0.3;
    let a = TAN60 / k;
    field(sheet, 0.0025, |s, t| [0.0, 0.0, a * (k * s).sin() * (0.6 + 0.4 * (3.0 * t).cos())])
}

/// Strong in-plane shear and stretch (‖∇u_in‖ ≈ 0.7) on top of steep out-of-plane slopes.
fn sheared(sheet: &SheetSpec) -> DisplacementField {
    let k = std::f64::consts::TAU / 0.3;
    let a = TAN60 / k;
    field(sheet, 0.0025, |s, t| {
        [
            0.45 * (t - 0.7) + 0.03 * (9.0 * t).sin(),
            0.3 * (s - 0.5) - 0.15 * (t - 0.7) + 0.02 * (7.0 * s).cos(),
            a * (k * (s + 0.3 * t)).sin(),
        ]
    })
}

fn max_slope(f: &DisplacementField) -> f64 {
    let b = SlopeBounds::of(f);
    b.d_ds[2].max(b.d_dt[2])
}

/// Material points on the band: (s, t) over the sheet and its edge strip, c within the band.
fn random_material(rng: &mut impl Rng, rest: &RestSheet) -> (f64, f64, f64) {
    let sh = rest.sheet();
    let m = 0.999 * rest.edge_margin();
    (
        rng.gen_range(-m..sh.width_m + m),
        rng.gen_range(-m..sh.height_m + m),
        rng.gen_range(-0.999 * sh.band_m..0.999 * sh.band_m),
    )
}

fn check_round_trips(rest: &RestSheet, u: &DisplacementField, points: usize, seed: u64) -> (u32, f64) {
    let def = rest.deform(u, "test field").unwrap_or_else(|e| panic!("{e}"));
    assert!(def.convergence().contraction, "{:?}", def.convergence());
    let size = rest.size();
    let mut rng = Pcg64::seed_from_u64(seed);
    let mut worst_iters = 0;
    let mut worst_res = 0.0f64;
    for _ in 0..points {
        let (s, t, c) = random_material(&mut rng, rest);
        let x = def.world_from_material(s, t, c);
        let SampleMap::Fabric(f) = def.map_point(x) else {
            panic!("({s}, {t}, {c}) → {x:?} must be on the fabric: {:?}", def.map_point(x));
        };
        worst_iters = worst_iters.max(f.iterations);
        worst_res = worst_res.max(f.residual_m);
        assert!(f.residual_m <= RESIDUAL_TOLERANCE * size, "residual {} m", f.residual_m);
        // The map found the material point, and mapping it forward gives x back.
        let back = def.world_from_material(f.material[0], f.material[1], f.normal_offset);
        assert!((back - x).length() <= RESIDUAL_TOLERANCE * size, "forward residual {:e}", (back - x).length());
        let err = (f.material[0] - s).hypot(f.material[1] - t);
        let bound = f.residual_m / (1.0 - def.convergence().lipschitz_bound) + 1e-12;
        assert!(err <= bound.max(1e-9), "material error {err:e} at ({s}, {t})");
        assert!((f.normal_offset - c).abs() < 1e-8, "c {} vs {c}", f.normal_offset);
        // X + u = x with X the rest point of the same material coordinates.
        let canonical = f.canonical(x);
        let want = rest.world_from_material(s, t, c);
        assert!((canonical - want).length() < 1e-8, "canonical {canonical:?} vs {want:?}");
        assert!(f.gradient.is_finite());
    }
    (worst_iters, worst_res)
}

#[test]
fn inverse_map_is_exact_at_sixty_degree_slopes() {
    let sh = sheet();
    let rest = RestSheet::new(&sh, Some(rest_folds(&sh))).unwrap_or_else(|e| panic!("{e}"));
    let u = steep(&sh);
    assert!(max_slope(&u) > 59.5f64.to_radians().tan(), "slope {}", max_slope(&u).atan().to_degrees());
    let (iters, res) = check_round_trips(&rest, &u, 4000, 1);
    // No in-plane motion: the solve is exact without iterating.
    assert_eq!(iters, 0);
    assert_eq!(res, 0.0);
}

#[test]
fn inverse_map_is_exact_under_strong_in_plane_shear() {
    let sh = sheet();
    let rest = RestSheet::new(&sh, Some(rest_folds(&sh))).unwrap_or_else(|e| panic!("{e}"));
    let u = sheared(&sh);
    assert!(max_slope(&u) > 59.5f64.to_radians().tan());
    let def = rest.deform(&u, "sheared").unwrap_or_else(|e| panic!("{e}"));
    let l = def.convergence().lipschitz_bound;
    assert!(l > 0.5 && l < 1.0, "bound {l}");
    let (iters, res) = check_round_trips(&rest, &u, 4000, 2);
    assert!(iters <= 12, "{iters} iterations");
    assert!(res <= 1e-10, "worst residual {res:e}");
}

#[test]
fn inverse_map_with_an_in_plane_rest_offset() {
    // A rest shape whose folds also draw the weave in-plane (the CSV format allows it).
    let sh = sheet();
    let r = field(&sh, 0.01, |s, t| [0.01 * (5.0 * t).sin(), -0.008 * (4.0 * s).cos(), 0.01 * (9.0 * s).sin()]);
    let rest = RestSheet::new(&sh, Some(r)).unwrap_or_else(|e| panic!("{e}"));
    check_round_trips(&rest, &sheared(&sh), 2000, 3);
    check_round_trips(&rest, &press(&sh, 0.06), 2000, 4);
}

#[test]
fn vacated_fabric_and_static_regions() {
    let sh = sheet();
    let rest = RestSheet::new(&sh, None).unwrap_or_else(|e| panic!("{e}"));
    let u = press(&sh, 0.06);
    let def = rest.deform(&u, "press").unwrap_or_else(|e| panic!("{e}"));
    let (sc, tc) = (0.5, 0.7);
    // Where the sheet was: vacated. Where it is now: fabric, mapped back to the rest.
    assert_eq!(def.map_point(rest.world_from_material(sc, tc, 0.0)), SampleMap::Vacated);
    assert_eq!(def.map_point(rest.world_from_material(sc, tc, 0.015)), SampleMap::Vacated);
    let dented = def.world_from_material(sc, tc, 0.0);
    assert!((dented.z + 0.06).abs() < 1e-12, "{dented:?}");
    match def.map_point(dented) {
        SampleMap::Fabric(f) => assert!((f.canonical(dented) - rest.world_from_material(sc, tc, 0.0)).length() < 1e-12),
        other => panic!("{other:?}"),
    }
    // Far in front, behind, and beyond the edge strip: the static scene.
    assert_eq!(def.map_point(rest.world_from_material(sc, tc, 0.2)), SampleMap::Static);
    assert_eq!(def.map_point(rest.world_from_material(sc, tc, -0.2)), SampleMap::Static);
    let m = rest.edge_margin();
    assert_eq!(def.map_point(rest.world_from_material(-1.01 * m, tc, 0.0)), SampleMap::Static);
    assert_eq!(def.map_point(rest.world_from_material(sh.width_m + 1.01 * m, 0.3, 0.0)), SampleMap::Static);
    // The edge strip moves with its edge; away from the press, band and rest coincide.
    assert!(matches!(def.map_point(rest.world_from_material(-0.99 * m, tc, 0.0)), SampleMap::Fabric(_)));
    assert!(matches!(def.map_point(rest.world_from_material(0.05, 0.05, 0.0)), SampleMap::Fabric(_)));
}

#[test]
fn zero_field_is_the_identity_bit_for_bit() {
    let sh = sheet();
    let rest = RestSheet::new(&sh, Some(rest_folds(&sh))).unwrap_or_else(|e| panic!("{e}"));
    let u = field(&sh, 0.05, |_, _| [0.0; 3]);
    let def = rest.deform(&u, "zero").unwrap_or_else(|e| panic!("{e}"));
    let mut rng = Pcg64::seed_from_u64(5);
    let mut on_fabric = 0;
    for _ in 0..2000 {
        let x = DVec3::new(rng.gen_range(-0.6..0.6), rng.gen_range(-0.8..0.8), rng.gen_range(-0.05..0.05));
        match def.map_point(x) {
            SampleMap::Fabric(f) => {
                assert_eq!(f.canonical(x), x);
                assert_eq!(f.gradient, DMat3::IDENTITY);
                let d = DVec3::new(0.3, -0.2, -0.93);
                assert_eq!(f.view_to_canonical(d), d);
                on_fabric += 1;
            }
            SampleMap::Static => {}
            other => panic!("{x:?}: {other:?}"),
        }
    }
    assert!(on_fabric > 500, "{on_fabric}");
}

#[test]
fn rigid_in_plane_rotation_turns_view_directions() {
    let sh = sheet();
    let rest = RestSheet::new(&sh, None).unwrap_or_else(|e| panic!("{e}"));
    let th = 25f64.to_radians();
    let (c, s) = (th.cos(), th.sin());
    // u = (R(θ) − I)(p − centre): the sheet turned by θ about its centre (linear, so the
    // bilinear field is exact).
    let u = field(&sh, 0.1, |a, b| {
        let (x, y) = (a - 0.5, b - 0.7);
        [c * x - s * y - x, s * x + c * y - y, 0.0]
    });
    let def = rest.deform(&u, "rotation").unwrap_or_else(|e| panic!("{e}"));
    assert!(def.convergence().contraction);
    let x = def.world_from_material(0.3, 0.9, 0.0);
    let SampleMap::Fabric(f) = def.map_point(x) else { panic!("on the fabric") };
    let want = DMat3::from_rotation_z(th);
    assert!(f.rotation().abs_diff_eq(want, 1e-9), "{:?}", f.rotation());
    let d = DVec3::new(0.6, 0.0, -0.8);
    let dc = f.view_to_canonical(d);
    assert!(dc.abs_diff_eq(DMat3::from_rotation_z(-th) * d, 1e-9), "{dc:?}");
}

#[test]
fn normals_follow_the_inverse_transpose() {
    let sh = sheet();
    let r = rest_folds(&sh);
    let rest = RestSheet::new(&sh, Some(r.clone())).unwrap_or_else(|e| panic!("{e}"));
    let u = sheared(&sh);
    let def = rest.deform(&u, "sheared").unwrap_or_else(|e| panic!("{e}"));
    let surface_normal = |g: FieldSample| {
        let xs = DVec3::new(1.0 + g.d_ds[0], g.d_ds[1], g.d_ds[2]);
        let xt = DVec3::new(g.d_dt[0], 1.0 + g.d_dt[1], g.d_dt[2]);
        xs.cross(xt).normalize()
    };
    let add = |a: FieldSample, b: FieldSample| FieldSample {
        value: std::array::from_fn(|k| a.value[k] + b.value[k]),
        d_ds: std::array::from_fn(|k| a.d_ds[k] + b.d_ds[k]),
        d_dt: std::array::from_fn(|k| a.d_dt[k] + b.d_dt[k]),
    };
    let mut rng = Pcg64::seed_from_u64(6);
    let mut checked = 0;
    for _ in 0..500 {
        // Stay inside grid cells of both fields (the gradient is piecewise).
        let (s, t) = (rng.gen_range(0.01..0.99), rng.gen_range(0.01..1.39));
        let off = |v: f64, h: f64| ((v / h) - (v / h).round()).abs() * h;
        if off(s, 0.0025) < 2e-4 || off(t, 0.0025) < 2e-4 || off(s, 0.01) < 2e-4 || off(t, 0.01) < 2e-4 {
            continue;
        }
        let x = def.world_from_material(s, t, 0.0);
        let SampleMap::Fabric(f) = def.map_point(x) else { panic!("on the fabric") };
        let rs = r.sample_with_gradient(s, t);
        let n_rest = surface_normal(rs);
        let n_def = surface_normal(add(rs, u.sample_with_gradient(s, t)));
        let n = f.normal_to_world(n_rest);
        assert!((n - n_def).length() < 1e-9, "({s}, {t}): {n:?} vs {n_def:?}");
        checked += 1;
    }
    assert!(checked > 300);
}

#[test]
fn folding_fields_are_reported_and_never_give_nan() {
    let sh = sheet();
    let rest = RestSheet::new(&sh, None).unwrap_or_else(|e| panic!("{e}"));
    // ∂u_s/∂s = −1.6 on a stripe: the sheet folds over itself in-plane.
    let pi = std::f64::consts::PI;
    let u = field(&sh, 0.005, |s, _| [-(1.6 * 0.05 / pi) * (s / 0.05 * pi).sin().max(0.0), 0.0, 0.0]);
    let def = rest.deform(&u, "fold").unwrap_or_else(|e| panic!("{e}"));
    assert!(!def.convergence().contraction, "{:?}", def.convergence());
    let mut rng = Pcg64::seed_from_u64(7);
    for _ in 0..3000 {
        let x = DVec3::new(rng.gen_range(-0.6..0.6), rng.gen_range(-0.8..0.8), rng.gen_range(-0.03..0.03));
        match def.map_point(x) {
            SampleMap::Fabric(f) => {
                assert!(f.residual_m <= RESIDUAL_TOLERANCE * rest.size());
                assert!(f.canonical(x).is_finite() && f.gradient.is_finite());
                assert!(f.view_to_canonical(DVec3::Z).is_finite());
            }
            SampleMap::Vacated | SampleMap::Static | SampleMap::Unresolved => {}
        }
    }
    assert_eq!(def.map_point(DVec3::new(f64::NAN, 0.0, 0.0)), SampleMap::Unresolved);
    assert_eq!(def.map_point(DVec3::new(0.0, f64::INFINITY, 0.0)), SampleMap::Unresolved);
}

#[test]
fn bad_fields_are_errors_naming_the_field() {
    let sh = sheet();
    let rest = RestSheet::new(&sh, None).unwrap_or_else(|e| panic!("{e}"));
    let mut u = field(&sh, 0.1, |_, _| [0.0; 3]);
    u.set_node(3, 4, [0.0, f64::NAN, 0.0]);
    let e = rest.deform(&u, "wind.csv").err().map(|e| e.to_string()).unwrap_or_default();
    assert!(e.starts_with("wind.csv: node (i 3, j 4)") && e.contains("u_t_m is NaN"), "{e}");
    u.set_node(3, 4, [0.0, 0.0, f64::INFINITY]);
    assert!(rest.deform(&u, "wind.csv").is_err());
    let wrong = DisplacementField::zeros(3, 3, 1.2, 1.4).unwrap_or_else(|e| panic!("{e}"));
    let e = rest.deform(&wrong, "press.csv").err().map(|e| e.to_string()).unwrap_or_default();
    assert!(e.starts_with("press.csv: s_m"), "{e}");
    let mut bad = sh.clone();
    bad.band_m = 0.0;
    assert!(RestSheet::new(&bad, None).is_err());
    let mut bad = sh.clone();
    bad.t_axis = [1.0, 0.0, 0.0];
    assert!(RestSheet::new(&bad, None).is_err());
}

#[test]
fn scene_files_load_with_their_rest_offset() {
    let dir = tempfile::tempdir().unwrap_or_else(|e| panic!("{e}"));
    let sh = sheet();
    let scene = SceneSpec {
        format: selvedge_types::scene::SCENE_FORMAT.to_string(),
        sheet: SheetSpec { rest_offset: Some("rest.csv".into()), ..sh.clone() },
        boundary: Default::default(),
        material: Default::default(),
        prestress: None,
    };
    let path = dir.path().join("scene.toml");
    scene.save(&path).unwrap_or_else(|e| panic!("{e}"));
    let e = RestSheet::from_scene_file(&path).err().map(|e| e.to_string()).unwrap_or_default();
    assert!(e.contains("rest.csv"), "{e}");
    rest_folds(&sh).save(dir.path().join("rest.csv")).unwrap_or_else(|e| panic!("{e}"));
    let (_, rest) = RestSheet::from_scene_file(&path).unwrap_or_else(|e| panic!("{e}"));
    assert!(rest.rest_offset().is_some());
    let e = RestSheet::from_scene_file(&dir.path().join("missing.toml")).err().map(|e| e.to_string());
    assert!(e.unwrap_or_default().contains("missing.toml"));
}
