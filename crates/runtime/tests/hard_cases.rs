//! The numerical hard cases in one suite (issue 16, item 5): extreme materials, grazing
//! and axis-parallel rays, saturated and vanishing density, huge presses, degenerate and
//! NaN cameras, empty scenes, clock wraps and resets, and NaN/inf in every input stream.
//! Each case states what the code returns for it, and that no NaN reaches a pixel, a
//! displacement or a frame. The scenes are written down, not trained (the analytic slab
//! of `selvedge_core::analytic`), so the whole suite runs in seconds.

mod common;

use glam::Vec3;
use selvedge_core::analytic::{slab_model, slab_sheet, SLAB_Z};
use selvedge_core::deform::RestSheet;
use selvedge_core::model::NerfModel;
use selvedge_core::render::{RenderOptions, RenderedView};
use selvedge_perception::device::SerialProtocol;
use selvedge_perception::filters::gyro_bias::GyroBiasParams;
use selvedge_perception::imu::{AhrsChoice, ImuStream};
use selvedge_perception::serial::selvedge::encode_frame;
use selvedge_perception::time::{AlignerParams, ClockAligner};
use selvedge_physics::{
    solve_static, LoadCase, Material, ModalBasis, ModalDynamics, PointLoad, Prestress, Sheet, SheetSolver,
};
use selvedge_runtime::config::{ForceConfig, PhysicsConfig};
use selvedge_runtime::physics_stage::PhysicsStage;
use selvedge_runtime::StationConfig;
use selvedge_surface::{bake_sheet, render_baked, BakeOptions, BakedSheet, SurfaceOptions};
use selvedge_types::camera::{Camera, Ray};
use selvedge_types::load::LoadSpec;
use selvedge_types::materials::MaterialValues;
use selvedge_types::scene::{BoundarySpec, DisplacementField, EdgeCondition};

/// Every value of a rendered view is finite, alpha and colour lie in [0, 1] and depth ≥ 0.
fn assert_clean(label: &str, v: &RenderedView) {
    assert_eq!(v.rgba.len(), (v.width * v.height * 4) as usize, "{label}: buffer size");
    if let Some(i) = v.rgba.iter().position(|x| !(x.is_finite() && (0.0..=1.0).contains(x))) {
        panic!("{label}: rgba value {i} is {}", v.rgba[i]);
    }
    if let Some(i) = v.depth.iter().position(|d| !(d.is_finite() && *d >= 0.0)) {
        panic!("{label}: depth {i} is {}", v.depth[i]);
    }
}

fn alpha_at(v: &RenderedView, x: u32, y: u32) -> f32 {
    v.rgba[(4 * (y * v.width + x) + 3) as usize]
}

fn coverage(v: &RenderedView) -> f32 {
    v.rgba.chunks_exact(4).map(|p| p[3]).sum::<f32>() / (v.width * v.height) as f32
}

/// An eye looking at the slab's centre.
fn look(eye: Vec3, up: Vec3, size: u32) -> Camera {
    Camera::look_at(eye, Vec3::new(0.0, 0.0, SLAB_Z), up, 0.75, size, size)
}

/// The cameras the grazing cases look through: 1 mm above the slab's plane, exactly in it,
/// and straight down an axis (the centre pixel's direction is exactly (0, 0, −1)).
fn hard_views() -> Vec<(&'static str, Camera)> {
    let axis = Camera::from_fov_x([[1.0, 0.0, 0.0, 0.0], [0.0, 1.0, 0.0, 0.0], [0.0, 0.0, 1.0, 2.2]], 0.75, 33, 33);
    vec![
        ("grazing 1 mm above the plane", look(Vec3::new(0.0, -2.5, SLAB_Z + 0.001), Vec3::Z, 24)),
        ("in the sheet's plane", look(Vec3::new(-2.5, 0.0, SLAB_Z), Vec3::Z, 24)),
        ("axis-parallel", axis),
    ]
}

fn baking_cameras() -> Vec<Camera> {
    (0..6)
        .map(|k| {
            let a = k as f32 * std::f32::consts::TAU / 6.0;
            look(Vec3::new(0.8 * a.cos(), 0.8 * a.sin(), 2.0), Vec3::Y, 32)
        })
        .collect()
}

fn bake_slab(model: &NerfModel) -> BakedSheet {
    let rest = RestSheet::new(&slab_sheet(), None).unwrap_or_else(|e| panic!("{e}"));
    let opts = BakeOptions { texels_per_m: Some(32.0), sh_degree: 1, max_views: 6, ..BakeOptions::default() };
    bake_sheet(model, &rest, &baking_cameras(), &opts).unwrap_or_else(|e| panic!("{e}")).0
}

#[test]
fn grazing_in_plane_and_axis_parallel_rays_render_clean_on_both_renderers() {
    let model = slab_model();
    let baked = bake_slab(&model);
    for (label, cam) in hard_views() {
        let nerf = model.render_view(&cam, &RenderOptions::default());
        assert_clean(&format!("NeRF, {label}"), &nerf);
        let surf = render_baked(&baked, &cam, None, &SurfaceOptions::default());
        assert_clean(&format!("surface, {label}"), &surf);
        eprintln!("{label}: coverage NeRF {:.3}, surface {:.3}", coverage(&nerf), coverage(&surf));
    }
    // Straight down an axis the centre ray hits the opaque slab on both.
    let (_, axis) = &hard_views()[2];
    let nerf = model.render_view(axis, &RenderOptions::default());
    let surf = render_baked(&baked, axis, None, &SurfaceOptions::default());
    assert!(alpha_at(&nerf, 16, 16) > 0.99 && alpha_at(&surf, 16, 16) > 0.99);
    // Rays given one by one: along each axis, through the slab's plane and parallel to it.
    let rays = [
        Ray { origin: Vec3::new(-1.5, 0.0, SLAB_Z), dir: Vec3::X },
        Ray { origin: Vec3::new(0.0, -1.5, SLAB_Z + 1e-4), dir: Vec3::Y },
        Ray { origin: Vec3::new(0.0, 0.0, 2.0), dir: Vec3::NEG_Z },
        Ray { origin: Vec3::new(0.3, 0.2, -2.0), dir: Vec3::Z },
        Ray { origin: Vec3::new(0.0, 0.0, 2.0), dir: Vec3::new(f32::NAN, 0.0, -1.0) },
        Ray { origin: Vec3::splat(f32::INFINITY), dir: Vec3::NEG_Z },
        Ray { origin: Vec3::new(0.0, 0.0, 2.0), dir: Vec3::ZERO },
    ];
    let out = model.render_rays(&rays.iter().map(|r| (*r, None)).collect::<Vec<_>>(), &RenderOptions::default());
    for (k, (rgba, depth)) in out.iter().enumerate() {
        assert!(rgba.iter().all(|v| v.is_finite() && (0.0..=1.0).contains(v)) && depth.is_finite(), "ray {k}");
    }
    assert!(out[2].0[3] > 0.99 && out[3].0[3] > 0.99, "the axis rays through the slab hit it: {out:?}");
    assert!(out[4..].iter().all(|(rgba, _)| *rgba == [0.0; 4]), "a NaN, infinite or zero ray shows nothing");
}

#[test]
fn saturated_vanishing_and_nan_fields_stay_finite_with_the_expected_opacity() {
    let cam = look(Vec3::new(0.0, 0.0, 2.2), Vec3::Y, 24);
    let with_density = |raw: f32| {
        let mut m = slab_model();
        let cfg = m.config;
        let (enc, hidden) = (cfg.grid.output_dim(), cfg.density_hidden as usize);
        // The output unit that is log σ: only the constant unit feeds it.
        let out0 = &mut m.field.density.params[enc * hidden..enc * hidden + hidden];
        out0.fill(0.0);
        out0[2] = raw;
        m.occupancy.fill(true);
        m
    };
    // σ = e¹⁵ everywhere: zero transmittance after the first step into the box.
    let saturated = with_density(1e6);
    let v = saturated.render_view(&cam, &RenderOptions::default());
    assert_clean("saturated", &v);
    assert!(v.rgba.chunks_exact(4).all(|p| p[3] > 0.999), "every ray is stopped");
    // Each ray stops at the box: depth is the distance to it, 2.2 − 0.5 m at the centre.
    let centre = v.depth[(12 * 24 + 12) as usize];
    assert!((centre - 1.7).abs() < 0.05, "depth at the centre {centre}");
    // The march stops after its first round of samples (it composites rounds of 16).
    assert!(v.samples_per_ray() <= 16.0, "the march stops once opaque: {}", v.samples_per_ray());
    // σ = e⁻¹⁵: nothing there.
    let vanishing = with_density(-1e6);
    let v = vanishing.render_view(&cam, &RenderOptions::default());
    assert_clean("vanishing", &v);
    assert!(coverage(&v) < 1e-4 && v.depth.iter().all(|d| *d == 0.0), "{}", coverage(&v));
    // A NaN log-density counts as empty space; NaN colour weights give grey, not NaN.
    let nan = with_density(f32::NAN);
    assert!(coverage(&nan.render_view(&cam, &RenderOptions::default())) == 0.0);
    let mut grey = slab_model();
    grey.field.colour.params.fill(f32::NAN);
    let v = grey.render_view(&cam, &RenderOptions::default());
    assert_clean("NaN colour network", &v);
    assert!(alpha_at(&v, 12, 12) > 0.99 && v.rgba[(4 * (12 * 24 + 12)) as usize] == 0.5);
}

#[test]
fn an_empty_scene_renders_nothing_without_sampling_and_its_bake_is_refused_or_empty() {
    let mut model = slab_model();
    model.occupancy.fill(false);
    let cam = look(Vec3::new(0.3, -0.4, 2.0), Vec3::Y, 24);
    let v = model.render_view(&cam, &RenderOptions::default());
    assert_clean("empty", &v);
    assert_eq!((coverage(&v), v.density_samples), (0.0, 0), "no occupied cell, no sample");
    let rest = RestSheet::new(&slab_sheet(), None).unwrap_or_else(|e| panic!("{e}"));
    let press = DisplacementField::from_fn(9, 9, 1.25, 1.0, |_, _| [0.0, 0.0, -0.05]).unwrap_or_else(|e| panic!("{e}"));
    let map = rest.deform(&press, "press").unwrap_or_else(|e| panic!("{e}"));
    let d = model.render_deformed(&cam, &model.deformed_sampler(&map), &RenderOptions::default());
    assert_clean("empty, deformed", &d.view);
    assert_eq!(coverage(&d.view), 0.0);
    let opts = BakeOptions { texels_per_m: Some(32.0), sh_degree: 0, max_views: 6, ..BakeOptions::default() };
    match bake_sheet(&model, &rest, &baking_cameras(), &opts) {
        Ok((baked, report)) => {
            eprintln!("empty scene baked: {report:?}");
            assert_eq!(report.fabric_fraction, 0.0);
            let surf = render_baked(&baked, &cam, None, &SurfaceOptions::default());
            assert_clean("empty, baked", &surf);
            assert!(coverage(&surf) < 1e-3);
        }
        Err(e) => {
            let text = e.to_string();
            eprintln!("empty scene bake refused: {text}");
            assert!(!text.is_empty());
        }
    }
}

#[test]
fn degenerate_and_nan_cameras_give_empty_frames_on_both_renderers() {
    let model = slab_model();
    let baked = bake_slab(&model);
    let good = look(Vec3::new(0.0, 0.0, 2.2), Vec3::Y, 16);
    assert!(good.is_usable());
    let cams = [
        ("NaN focal length", Camera { fx: f32::NAN, ..good }),
        ("zero field of view (infinite focal length)", Camera { fx: f32::INFINITY, fy: f32::INFINITY, ..good }),
        ("zero focal length", Camera { fx: 0.0, fy: 0.0, ..good }),
        ("eye on the target", Camera::look_at(Vec3::ZERO, Vec3::ZERO, Vec3::Y, 0.75, 16, 16)),
        ("up along the view", Camera::look_at(Vec3::new(0.0, 0.0, 2.0), Vec3::ZERO, Vec3::Z, 0.75, 16, 16)),
        (
            "singular rotation",
            Camera { c2w: [[0.0, 0.0, 0.0, 0.0], [0.0, 0.0, 0.0, 0.0], [0.0, 0.0, 0.0, 2.0]], ..good },
        ),
        (
            "NaN position",
            Camera { c2w: [[1.0, 0.0, 0.0, f32::NAN], [0.0, 1.0, 0.0, 0.0], [0.0, 0.0, 1.0, 2.0]], ..good },
        ),
    ];
    for (label, cam) in cams {
        let nerf = model.render_view(&cam, &RenderOptions::default());
        assert_clean(&format!("NeRF, {label}"), &nerf);
        let surf = render_baked(&baked, &cam, None, &SurfaceOptions::default());
        assert_clean(&format!("surface, {label}"), &surf);
        eprintln!("{label}: coverage NeRF {:.3}, surface {:.3}", coverage(&nerf), coverage(&surf));
        assert!(!cam.is_usable(), "{label}");
        assert_eq!((coverage(&nerf), coverage(&surf)), (0.0, 0.0), "{label}: no ray is defined");
        assert_eq!(nerf.density_samples, 0, "{label}: nothing is sampled");
    }
    // In a dataset, such cameras are refused with the file and the field named.
    let dir = tempfile::tempdir().expect("tempdir");
    for (angle, matrix, want) in [
        ("0.0", "[[1,0,0,0],[0,1,0,0],[0,0,1,2],[0,0,0,1]]", "camera_angle_x"),
        ("-0.5", "[[1,0,0,0],[0,1,0,0],[0,0,1,2],[0,0,0,1]]", "camera_angle_x"),
        ("0.7", "[[0,0,0,0],[0,0,0,0],[0,0,0,2],[0,0,0,1]]", "transform_matrix"),
    ] {
        let json = format!(
            r#"{{"camera_angle_x": {angle}, "w": 8, "h": 8, "frames": [{{"file_path": "./r_0", "transform_matrix": {matrix}}}]}}"#
        );
        std::fs::write(dir.path().join("transforms_test.json"), json).expect("write");
        let e = selvedge_core::dataset::Dataset::load_cameras_only(dir.path(), "test")
            .expect_err("a degenerate camera is refused")
            .to_string();
        assert!(e.contains("transforms_test.json") && e.contains(want), "{angle} {matrix}: {e}");
    }
}

fn material(b: f64, rho: f64, zeta: f64) -> Material {
    Material::new(MaterialValues {
        young_modulus_pa: 1e8,
        poisson_ratio: 0.3,
        areal_density_kg_m2: rho,
        thickness_m: 3e-4,
        bending_rigidity_n_m: Some(b),
        damping_ratio: zeta,
    })
    .unwrap_or_else(|e| panic!("B {b} ρ {rho} ζ {zeta}: {e}"))
}

fn pinned_sheet(material: Material, tension: f64) -> SheetSolver {
    let p = EdgeCondition::Pinned;
    let sheet = Sheet {
        size: [1.0, 1.4],
        boundary: BoundarySpec { s_min: p, s_max: p, t_min: p, t_max: p },
        material,
        prestress: Prestress::uniform([tension, tension]),
    };
    let mesh = selvedge_physics::SheetMesh::with_long_side(12, sheet.size);
    SheetSolver::new(sheet, mesh).unwrap_or_else(|e| panic!("{e}"))
}

fn press(force: f64) -> LoadCase {
    LoadCase {
        points: vec![PointLoad { at: [0.4, 0.7], force: [0.0, 0.0, -force], radius: 0.01 }],
        ..Default::default()
    }
}

#[test]
fn extreme_materials_solve_ring_and_settle_finitely() {
    // Bending rigidity from far below silk (~1e-6 N·m) to far above canvas (~1e-2), tension
    // from none to a drumhead's, areal density from tissue to lead sheet, damping from
    // none to far past critical.
    let mut table = Vec::new();
    for b in [1e-12, 1e-6, 1e-2, 1e2] {
        for tension in [0.0, 1e6] {
            for (rho, zeta) in [(1e-4, 0.0), (10.0, 1e3)] {
                let solver = pinned_sheet(material(b, rho, zeta), tension);
                let u = solver.solve(&press(1.0)).unwrap_or_else(|e| panic!("B {b} T {tension}: {e}"));
                let field = u.to_field([12, 17]).unwrap_or_else(|e| panic!("{e}"));
                assert!(field.u_n().iter().all(|v| v.is_finite()), "B {b} T {tension} ρ {rho}: a static NaN");
                let (peak, _) = u.max_abs_normal(&[]);
                let modes = ModalBasis::compute(&solver, 6).unwrap_or_else(|e| panic!("B {b} T {tension}: {e}"));
                let w = modes.angular_frequencies();
                assert!(w.iter().all(|x| x.is_finite() && *x > 0.0), "B {b} T {tension} ρ {rho}: ω {w:?}");
                let mut dynamics = ModalDynamics::new(&modes, 1e-3).unwrap_or_else(|e| panic!("{e}"));
                let mut f = vec![0.0; modes.len()];
                modes.modal_forces(&press(1.0), &mut f);
                for _ in 0..2000 {
                    dynamics.step(&f);
                }
                let q = dynamics.amplitudes();
                assert!(q.iter().chain(dynamics.velocities()).all(|x| x.is_finite()), "B {b} T {tension} ρ {rho}");
                table.push(format!("B {b:e} T {tension:e} ρ {rho:e} ζ {zeta:e}: peak {peak:.3e} m, ω₁ {:.3e}", w[0]));
            }
        }
    }
    // Stiffer is never softer: a drum under 1e6 N/m dents less than a slack sheet.
    let slack = pinned_sheet(material(1e-12, 0.1, 0.0), 0.0).solve(&press(1.0)).expect("slack").max_abs_normal(&[]).0;
    let drum = pinned_sheet(material(1e-12, 0.1, 0.0), 1e6).solve(&press(1.0)).expect("drum").max_abs_normal(&[]).0;
    assert!(drum < slack, "{drum} vs {slack}");
    eprintln!("{}", table.join("\n"));
}

#[test]
fn huge_presses_are_refused_or_held_at_the_deepest_dent_and_render_clean() {
    let solver = pinned_sheet(material(1e-5, 0.3, 0.02), 20.0);
    // 1e300 N overflows the solve: an error, never an infinite field.
    match solver.solve(&press(1e300)) {
        Ok(u) => {
            let field = u.to_field([12, 17]).expect("field");
            assert!(field.u_n().iter().all(|v| v.is_finite()), "a huge press gave a non-finite field");
        }
        Err(e) => eprintln!("1e300 N: {e}"),
    }
    // Finite but enormous modal forces: a mode driven past f64's range restarts from rest
    // instead of holding inf, and the restart is counted.
    let modes = ModalBasis::compute(&solver, 4).expect("modes");
    let mut dynamics = ModalDynamics::new(&modes, 1e-3).expect("dynamics");
    for _ in 0..50 {
        dynamics.step(&[1e307, -1e307, 1e300, 1.0]);
    }
    assert!(dynamics.amplitudes().iter().chain(dynamics.velocities()).all(|x| x.is_finite()));
    let mut slow = ModalDynamics::from_frequencies(&[1e-3, 2.0], 0.0, 1.0);
    for _ in 0..4 {
        slow.step(&[f64::MAX, 1.0]);
    }
    assert!(slow.amplitudes().iter().chain(slow.velocities()).all(|x| x.is_finite()));
    assert!(slow.overflows() > 0 && slow.amplitudes()[1] != 0.0, "{} overflows", slow.overflows());
    // Through the station's physics stage: every state stays within the deepest dent.
    let force = ForceConfig::default();
    let config = PhysicsConfig { mesh: 12, modes: 6, ..PhysicsConfig::default() };
    let scene_sheet = solver.sheet().clone();
    let mut stage = PhysicsStage::new(solver, config, &force).expect("stage");
    for step in 0..300 {
        stage.step(&press(if step < 150 { 1e9 } else { 0.0 }));
        if step % 10 == 0 {
            let state = stage.state().unwrap_or_else(|e| panic!("step {step}: {e}"));
            let f = &state.displacement;
            let peak = f.u_n().iter().chain(f.u_s()).chain(f.u_t()).fold(0.0f64, |m, v| {
                assert!(v.is_finite(), "step {step}: a NaN node");
                m.max(v.abs())
            });
            assert!(peak <= force.max_depth_m + 1e-12, "step {step}: {peak} m past {} m", force.max_depth_m);
        }
    }
    // A press pushed half a metre deep (the band is 6 cm) renders clean on both renderers.
    let model = slab_model();
    let rest = RestSheet::new(&slab_sheet(), None).expect("rest");
    let deep = DisplacementField::from_fn(17, 14, 1.25, 1.0, |s, t| {
        let r2 = ((s - 0.6).powi(2) + (t - 0.5).powi(2)) / 0.15f64.powi(2);
        [0.0, 0.0, -0.5 * (-r2).exp()]
    })
    .expect("field");
    let map = rest.deform(&deep, "deep press").expect("map");
    let cam = look(Vec3::new(0.5, -1.2, 1.6), Vec3::Z, 24);
    let d = model.render_deformed(&cam, &model.deformed_sampler(&map), &RenderOptions::default());
    assert_clean("NeRF, 0.5 m press", &d.view);
    eprintln!("0.5 m press, NeRF: {:?}", d.stats);
    let baked = bake_slab(&model);
    let surf = render_baked(&baked, &cam, Some(&map), &SurfaceOptions::default());
    assert_clean("surface, 0.5 m press", &surf);
    // The press solved to a depth past the band: scaled to exactly that depth.
    let s = solve_static(scene_sheet, 12, &press(1.0), Some(0.5)).expect("to depth");
    let (peak, _) = s.displacement.max_abs_normal(&[]);
    assert!((peak - 0.5).abs() < 1e-9, "{peak}");
}

#[test]
fn clock_wraps_silences_and_resets_keep_event_times_monotone_and_finite() {
    // 16-bit HID scan time (100 µs ticks, wraps every 6.5536 s) at 100 Hz for 30 s, with a
    // 20 s silence (three wraps) in the middle; 2 ms of transport jitter.
    let mut a = ClockAligner::new(AlignerParams::hid_scan_time());
    let mut last = f64::NEG_INFINITY;
    let mut worst = 0.0f64;
    let mut host = 0.0;
    let mut device = 0.0f64;
    let mut k = 0u64;
    while device < 30.0 {
        if (5.0..25.0).contains(&device) {
            device += 20.0;
        }
        let ticks = ((device / 1e-4).round() as u64) % (1 << 16);
        host = 100.0 + device + 0.002 * ((k * 7919 % 13) as f64 / 13.0);
        let t = a.observe(ticks, host).expect("aligned");
        assert!(t.is_finite() && t >= last - 1e-9, "{k}: {t} after {last}");
        worst = worst.max((t - (100.0 + device)).abs());
        last = t;
        device += 0.01;
        k += 1;
    }
    assert!(worst < 0.005, "event times within 5 ms across a 20 s silence: {worst}");
    assert_eq!(a.resets(), 0, "a silence is not a reset");
    // The device restarts its clock (scan time back to 0): one reset, times go on.
    let t = a.observe(0, host + 0.01).expect("after the reset");
    assert!(t.is_finite() && a.resets() == 1, "{t} {}", a.resets());
    // Garbage: ticks far past the counter, u64::MAX, a NaN and an infinite host time.
    assert!(a.observe(u64::MAX, host + 0.02).is_some_and(f64::is_finite));
    assert!(a.observe(10, f64::NAN).is_none() && a.observe(10, f64::INFINITY).is_none());
    let mut fresh = ClockAligner::new(AlignerParams::hid_scan_time());
    assert!(fresh.observe(1 << 20, 5.0).is_some_and(f64::is_finite), "a first sample past the wrap");
    assert!(fresh.observe(100, 5.01).is_some_and(f64::is_finite));
    // A counter that never wraps (wrap 0) and a host clock running backwards.
    let mut never = ClockAligner::new(AlignerParams { wrap_ticks: 0, ..AlignerParams::micros_u32() });
    for (i, h) in [10.0, 10.001, 9.5, 9.0, 8.0].into_iter().enumerate() {
        let t = never.observe(1000 * i as u64, h);
        assert!(t.is_none_or(f64::is_finite), "{i}: {t:?}");
    }
}

#[test]
fn nan_and_inf_inside_imu_frames_never_reach_the_attitude() {
    let mut s = ImuStream::new(SerialProtocol::Selvedge, AhrsChoice::default(), GyroBiasParams::default());
    let frame = |seq: u16, us: u32, v: [f32; 6]| {
        let data: Vec<u8> = v.iter().flat_map(|x| x.to_le_bytes()).collect();
        encode_frame(0x01, seq, us, &data)
    };
    let mut t = 0.0;
    for k in 0..2000u16 {
        let bad = [f32::NAN, f32::INFINITY, f32::NEG_INFINITY, 1e38, -1e38, f32::MIN_POSITIVE];
        let v = if k % 7 == 3 {
            let x = bad[usize::from(k) % bad.len()];
            [0.0, x, 1.0, x, 0.0, -x]
        } else {
            [0.0, 0.0, 1.0, 0.5, -0.3, 0.1]
        };
        t = f64::from(k) * 0.005;
        // The device clock is microseconds and wraps at 2³²: start just before the wrap.
        let us = (u32::MAX - 2_000_000).wrapping_add(u32::from(k) * 5000);
        s.push(t + 0.001, &frame(k, us, v));
    }
    let (attitude, _) = s.attitude_at(t).expect("an attitude");
    let q = attitude.quaternion;
    assert!(attitude.rate_rad_s.iter().chain(&attitude.gyro_bias_rad_s).all(|v| v.is_finite()));
    assert!(q.iter().all(|v| v.is_finite()), "{q:?}");
    let norm = q.iter().map(|v| v * v).sum::<f64>().sqrt();
    assert!((norm - 1.0).abs() < 1e-6, "|q| = {norm}");
    let stats = s.stats();
    eprintln!("IMU with garbage values: {stats:?}");
    assert!(stats.samples > 1500, "the good samples all count: {stats:?}");
}

#[test]
fn nan_and_inf_in_every_file_and_config_are_errors_naming_the_key() {
    // load.toml.
    for (text, key) in [
        ("[[point]]\nat_m = [0.5, 0.5]\nforce_n = [0.0, 0.0, nan]\n", "force_n"),
        ("[[point]]\nat_m = [inf, 0.5]\nforce_n = [0.0, 0.0, -1.0]\n", "at_m"),
        ("[[point]]\nat_m = [0.5, 0.5]\nforce_n = [0.0, 0.0, -1.0]\nradius_m = nan\n", "radius_m"),
        ("[[pressure]]\nnormal_pa = -inf\n", "normal_pa"),
    ] {
        let e = LoadSpec::from_toml_str(text, "load.toml").expect_err(text).to_string();
        assert!(e.contains("load.toml") && e.contains(key), "{text}: {e}");
    }
    // A displacement CSV with an infinite cell.
    let csv = "s_m,t_m,u_s_m,u_t_m,u_n_m\n0,0,0,0,0\n1,0,0,0,0\n0,1,0,0,inf\n1,1,0,0,0\n";
    let e = DisplacementField::from_csv_str(csv, "field.csv").expect_err("inf cell").to_string();
    assert!(e.contains("field.csv") && e.contains('4'), "{e}");
    // station.toml.
    for (text, key) in [
        ("[force]\nmax_depth_m = nan\n", "max_depth_m"),
        ("[force]\nnewtons_per_pressure = inf\n", "newtons_per_pressure"),
        ("[render]\nsize = 0\n", "size"),
    ] {
        let e = StationConfig::from_toml_str(text, std::path::Path::new("station.toml")).expect_err(text).to_string();
        assert!(e.contains("station.toml") && e.contains(key), "{text}: {e}");
    }
    // A config built in code is checked when the station starts.
    let dir = tempfile::tempdir().expect("tempdir");
    let e = common::tiny_station_with(dir.path(), |c| c.force.max_depth_m = f64::NAN)
        .expect_err("a NaN deepest dent is refused")
        .to_string();
    assert!(e.contains("max_depth_m"), "{e}");
}
