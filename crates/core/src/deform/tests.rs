//! Shared test fields, and the sampler and renderer under deformation.

use super::*;
use crate::config::ModelConfig;
use crate::deform::photometric::{PhotometricGradient, PixelTarget};
use crate::model::NerfModel;
use crate::occupancy::OccupancyGrid;
use crate::render::RenderOptions;
use crate::sampler::{march, MarchParams, RaySample};
use glam::Vec3;
use rand::{Rng, SeedableRng};
use rand_pcg::Pcg64;
use selvedge_types::camera::{Aabb, Camera, Ray};
use selvedge_types::scene::{DisplacementField, SheetSpec};
use selvedge_types::{DeformationState, Timestamp};

/// The synthetic tapestry's sheet: 1.0 m × 1.4 m centred on the origin, facing +z.
pub(crate) fn sheet() -> SheetSpec {
    SheetSpec {
        width_m: 1.0,
        height_m: 1.4,
        origin_m: [-0.5, -0.7, 0.0],
        s_axis: [1.0, 0.0, 0.0],
        t_axis: [0.0, 1.0, 0.0],
        band_m: 0.02,
        rest_offset: None,
    }
}

/// A field over the sheet with nodes about `spacing` apart.
pub(crate) fn field(sheet: &SheetSpec, spacing: f64, f: impl FnMut(f64, f64) -> [f64; 3]) -> DisplacementField {
    let nx = (sheet.width_m / spacing).round() as usize + 1;
    let ny = (sheet.height_m / spacing).round() as usize + 1;
    DisplacementField::from_fn(nx, ny, sheet.width_m, sheet.height_m, f).unwrap_or_else(|e| panic!("{e}"))
}

/// Gentle vertical folds (≈ 1 cm), like the tapestry's rest shape.
pub(crate) fn rest_folds(sheet: &SheetSpec) -> DisplacementField {
    let h = sheet.height_m;
    field(sheet, 0.01, |s, t| {
        let fade = 1.0 - (-((h - t) / 0.3).powi(2)).exp();
        [0.0, 0.0, fade * (0.007 * (s * 21.0 + 0.4 * t).cos() + 0.004 * (s * 13.0 + 1.0).sin())]
    })
}

/// A press of `depth` at the sheet centre, radius 0.25 m, with a 3 mm in-plane pull
/// towards it.
pub(crate) fn press(sheet: &SheetSpec, depth: f64) -> DisplacementField {
    let (cs, ct, r) = (0.5 * sheet.width_m, 0.5 * sheet.height_m, 0.25);
    field(sheet, 0.01, |s, t| {
        let (ds, dt) = (s - cs, t - ct);
        let q = 1.0 - (ds * ds + dt * dt) / (r * r);
        if q <= 0.0 {
            return [0.0; 3];
        }
        let b = q * q;
        [-0.003 * b * ds / r, -0.003 * b * dt / r, -depth * b]
    })
}

fn scene_box() -> Aabb {
    Aabb::new(Vec3::new(-0.55, -0.75, -0.25), Vec3::new(0.55, 0.75, 0.25))
}

/// An occupancy grid with the cells that lie inside the rest band occupied, plus `extra`
/// of the others at random.
fn occupancy(rest: &RestSheet, extra: f64, seed: u64) -> OccupancyGrid {
    let mut g = OccupancyGrid::new(scene_box(), 128);
    let half_diagonal = 0.5 * 3f32.sqrt() * g.cell_size();
    g.fill(false);
    let mut rng = Pcg64::seed_from_u64(seed);
    let mut cells = Vec::new();
    for i in 0..g.len() {
        let c = g.coords(i);
        let centre = g.cell_min(c) + Vec3::splat(0.5 * g.cell_size());
        let (s, t) = (f64::from(centre.x) + 0.5, f64::from(centre.y) + 0.7);
        let surface = rest.world_from_material(s.clamp(0.0, 1.0), t.clamp(0.0, 1.4), 0.0).z as f32;
        let near =
            (0.0..=1.0).contains(&s) && (0.0..=1.4).contains(&t) && (centre.z - surface).abs() + half_diagonal < 0.019;
        if near || rng.gen_bool(extra) {
            cells.push(i as u32);
        }
    }
    let d = vec![1e6f32; cells.len()];
    g.update(&cells, &d, 0.95, 0.01, 0.01);
    g
}

fn random_ray(rng: &mut impl Rng) -> Ray {
    let origin = Vec3::new(rng.gen_range(-0.8..0.8), rng.gen_range(-0.8..0.8), rng.gen_range(1.2..2.0));
    let target = Vec3::new(rng.gen_range(-0.5..0.5), rng.gen_range(-0.7..0.7), 0.0);
    Ray { origin, dir: (target - origin).normalize() }
}

/// Every lattice point mapped, none skipped: what the sampler must reproduce (samples with
/// their canonical view direction resolved).
fn brute_force(sampler: &DeformedSampler, ray: &Ray, params: MarchParams, jitter: f32) -> Vec<RaySample> {
    let grid = sampler.grid();
    let mut out = Vec::new();
    let Some((t0, t1)) = grid.aabb().intersect(ray) else { return out };
    let mut k = (t0 / params.step - jitter).ceil().max(0.0);
    loop {
        let t = (k + jitter) * params.step;
        if t > t1 || out.len() >= params.max_samples {
            break;
        }
        let p = ray.at(t);
        k += 1.0;
        if grid.cell_of(p).is_none() {
            continue;
        }
        match sampler.map().map_point(p.as_dvec3()) {
            SampleMap::Fabric(f) => {
                let x = p - f.displacement_world.as_vec3();
                if grid.is_occupied(x) {
                    out.push(RaySample::plain(t, x, f.view_to_canonical(ray.dir.as_dvec3()).as_vec3()));
                }
            }
            SampleMap::Static if grid.is_occupied(p) => out.push(RaySample::plain(t, p, ray.dir)),
            _ => {}
        }
    }
    out
}

#[test]
fn zero_field_marches_exactly_like_the_static_scene() {
    let sh = sheet();
    let rest = RestSheet::new(&sh, Some(rest_folds(&sh))).unwrap_or_else(|e| panic!("{e}"));
    let zero = field(&sh, 0.05, |_, _| [0.0; 3]);
    let map = rest.deform(&zero, "zero").unwrap_or_else(|e| panic!("{e}"));
    let grid = occupancy(&rest, 0.2, 1);
    let sampler = DeformedSampler::new(&map, &grid);
    assert!(sampler.marked_cells() > 0);
    let params = MarchParams { step: 0.004, max_samples: 1000 };
    let mut rng = Pcg64::seed_from_u64(2);
    let mut stats = MapStats::default();
    for _ in 0..300 {
        let ray = random_ray(&mut rng);
        let mut ts = Vec::new();
        march(&ray, &grid, params, 0.5, &mut ts);
        let (mut got, mut gradients, mut normals) = (Vec::new(), Vec::new(), Vec::new());
        sampler.march(&ray, params, 0.5, &mut got, &mut gradients, &mut normals, &mut stats);
        let want: Vec<RaySample> = ts.iter().map(|&t| RaySample::plain(t, ray.at(t), ray.dir)).collect();
        assert_eq!(got, want);
        assert!(gradients.is_empty());
    }
    assert_eq!((stats.vacated, stats.unresolved), (0, 0));
    assert!(stats.fabric > 0);
}

#[test]
fn skipping_under_deformation_drops_only_empty_samples() {
    let sh = sheet();
    let rest = RestSheet::new(&sh, Some(rest_folds(&sh))).unwrap_or_else(|e| panic!("{e}"));
    let k = std::f64::consts::TAU / 0.3;
    let wind =
        field(&sh, 0.01, |s, t| [0.004 * (3.0 * t).sin(), 0.01 * (1.4 - t), 0.04 * (1.0 - t / 1.4) * (k * s).sin()]);
    for (name, u) in [("press", press(&sh, 0.06)), ("wind", wind)] {
        let map = rest.deform(&u, name).unwrap_or_else(|e| panic!("{e}"));
        let grid = occupancy(&rest, 0.3, 3);
        let sampler = DeformedSampler::new(&map, &grid);
        let params = MarchParams { step: 0.003, max_samples: 2000 };
        let mut rng = Pcg64::seed_from_u64(4);
        let mut stats = MapStats::default();
        let mut fabric_samples = 0;
        for _ in 0..300 {
            let ray = random_ray(&mut rng);
            let (mut got, mut gradients, mut normals) = (Vec::new(), Vec::new(), Vec::new());
            sampler.march(&ray, params, 0.5, &mut got, &mut gradients, &mut normals, &mut stats);
            fabric_samples += got.iter().filter(|s| s.gradient != RaySample::NO_GRADIENT).count();
            let resolved: Vec<RaySample> =
                got.iter().map(|s| RaySample::plain(s.t, s.position, canonical_dir(s, &gradients))).collect();
            assert_eq!(resolved, brute_force(&sampler, &ray, params, 0.5), "{name}");
        }
        assert!(stats.fabric > 0 && stats.vacated > 0 && stats.unresolved == 0, "{name}: {stats:?}");
        assert!(fabric_samples > 0, "{name}: no turned view directions");
        // What the solve achieved, not what the classification allows: fabric points
        // converge to ~1e-11 of the sheet size (above RESIDUAL_TOLERANCE they would be
        // unresolved, counted above), so a solve that merely scrapes under the tolerance
        // fails here.
        eprintln!(
            "{name}: largest residual {:.3e} m, {} iterations at most",
            stats.max_residual_m, stats.max_iterations
        );
        assert!(stats.max_residual_m <= 1e-4 * RESIDUAL_TOLERANCE * rest.size(), "{name}: {stats:?}");
        // Far fewer cells mapped than the whole grid.
        assert!(sampler.marked_cells() * 4 < grid.len(), "{name}: {} of {}", sampler.marked_cells(), grid.len());
    }
}

#[test]
fn vacated_samples_are_never_evaluated() {
    // A ray straight through the press centre: nothing is sampled where the sheet was,
    // and the dented sheet 6 cm behind is sampled at its canonical (rest) point.
    let sh = sheet();
    let rest = RestSheet::new(&sh, None).unwrap_or_else(|e| panic!("{e}"));
    let u = press(&sh, 0.06);
    let map = rest.deform(&u, "press").unwrap_or_else(|e| panic!("{e}"));
    let mut grid = OccupancyGrid::new(scene_box(), 64);
    grid.fill(true);
    let sampler = DeformedSampler::new(&map, &grid);
    let ray = Ray { origin: Vec3::new(0.0, 0.0, 1.0), dir: Vec3::new(0.0, 0.0, -1.0) };
    let (mut out, mut gradients, mut normals) = (Vec::new(), Vec::new(), Vec::new());
    let mut stats = MapStats::default();
    sampler.march(
        &ray,
        MarchParams { step: 0.002, max_samples: 5000 },
        0.5,
        &mut out,
        &mut gradients,
        &mut normals,
        &mut stats,
    );
    let world_z = |s: &RaySample| 1.0 - s.t;
    assert!(out.iter().all(|s| !(-0.02..=0.02).contains(&world_z(s))), "samples in the vacated band");
    let band: Vec<&RaySample> = out.iter().filter(|s| (world_z(s) + 0.06).abs() <= 0.0199).collect();
    assert!(band.len() >= 18, "{}", band.len());
    for s in band {
        assert!((s.position.z - (world_z(s) + 0.06)).abs() < 1e-5, "{s:?}");
    }
    assert!(stats.vacated >= 18);
}

fn small_model(seed: u64) -> NerfModel {
    let mut cfg = ModelConfig::default();
    cfg.grid.log2_table_size = 12;
    cfg.grid.finest_resolution = 64;
    cfg.occupancy_resolution = 128;
    cfg.steps_per_diagonal = 400;
    let mut m = NerfModel::new(cfg, scene_box(), seed);
    // Make the random field dense enough to be seen: O(1) features, and a log-density
    // output row with positive weights over the (non-negative) hidden layer.
    let mut rng = Pcg64::seed_from_u64(seed ^ 0xabc);
    for v in &mut m.field.grid.params {
        *v = rng.gen_range(-1.0..1.0);
    }
    let (enc, hidden) = (cfg.grid.output_dim(), cfg.density_hidden as usize);
    for v in &mut m.field.density.params[enc * hidden..enc * hidden + hidden] {
        *v = 0.3 * v.abs() + 0.6;
    }
    m
}

fn camera(eye: Vec3, size: u32) -> Camera {
    Camera::look_at(eye, Vec3::ZERO, Vec3::Y, 0.9, size, size)
}

#[test]
fn zero_displacement_renders_the_static_image() {
    let sh = sheet();
    let rest = RestSheet::new(&sh, Some(rest_folds(&sh))).unwrap_or_else(|e| panic!("{e}"));
    let mut model = small_model(7);
    model.occupancy = occupancy(&rest, 0.05, 8);
    let zero = field(&sh, 0.05, |_, _| [0.0; 3]);
    let opts = RenderOptions::default();
    for eye in [Vec3::new(0.0, 0.0, 1.6), Vec3::new(0.7, -0.3, 1.4)] {
        let cam = camera(eye, 40);
        let still = model.render_view(&cam, &opts);
        let state = DeformationState::new(Timestamp(0), zero.clone());
        let deformed = model.render_state(&cam, &rest, &state, &opts).unwrap_or_else(|e| panic!("{e}"));
        assert!(deformed.stats.fabric > 0);
        assert_eq!(deformed.view, still, "zero displacement must not change a single value");
        assert!(still.rgba.iter().any(|v| *v > 0.01), "the test scene must show something");
    }
}

#[test]
fn pressed_render_differs_where_pressed_and_is_finite() {
    let sh = sheet();
    let rest = RestSheet::new(&sh, Some(rest_folds(&sh))).unwrap_or_else(|e| panic!("{e}"));
    let mut model = small_model(9);
    model.occupancy = occupancy(&rest, 0.0, 10);
    let u = press(&sh, 0.06);
    let map = rest.deform(&u, "press").unwrap_or_else(|e| panic!("{e}"));
    let sampler = model.deformed_sampler(&map);
    let opts = RenderOptions::default();
    let cam = camera(Vec3::new(0.5, 0.2, 1.5), 64);
    let still = model.render_view(&cam, &opts);
    let pressed = model.render_deformed(&cam, &sampler, &opts);
    assert!(pressed.view.rgba.iter().chain(&pressed.view.depth).all(|v| v.is_finite()));
    assert!(pressed.stats.vacated > 0 && pressed.stats.unresolved == 0, "{:?}", pressed.stats);
    // Pixels whose surface lies well outside the press are untouched, bit for bit; near
    // its centre the sheet is seen 6 cm deeper.
    let (w, h) = (cam.width as usize, cam.height as usize);
    let (mut far, mut deeper) = (0, 0);
    for j in 0..h {
        for i in 0..w {
            let k = j * w + i;
            if still.rgba[4 * k + 3] < 0.5 {
                continue;
            }
            let hit = cam.pixel_ray(i as u32, j as u32).at(still.depth[k]);
            let r = hit.truncate().length();
            if r > 0.4 {
                assert_eq!(still.rgba[4 * k..4 * k + 4], pressed.view.rgba[4 * k..4 * k + 4], "pixel ({i}, {j})");
                far += 1;
            } else if r < 0.1 && pressed.view.rgba[4 * k + 3] > 0.5 {
                // The field is nearly opaque in its occupied cells, so the visible point
                // is the first sample in one: under the press it must be a fabric point
                // whose canonical point is occupied, about the press depth lower.
                let ray = cam.pixel_ray(i as u32, j as u32);
                let seen = ray.at(pressed.view.depth[k]);
                let SampleMap::Fabric(f) = map.map_point(seen.as_dvec3()) else {
                    panic!("pixel ({i}, {j}) shows {seen:?}, not the fabric");
                };
                assert!(model.occupancy.is_occupied(seen - f.displacement_world.as_vec3()));
                let drop = f64::from(hit.z - seen.z);
                let depth_at = |p: Vec3| -u.sample(f64::from(p.x) + 0.5, f64::from(p.y) + 0.7)[2];
                let (lo, hi) = (depth_at(hit).min(depth_at(seen)), depth_at(hit).max(depth_at(seen)));
                let cell = 1.5 * f64::from(model.occupancy.cell_size());
                assert!(drop > lo - cell && drop < hi + cell, "pixel ({i}, {j}) dropped {drop} m, press {lo}..{hi} m");
                deeper += 1;
            }
        }
    }
    assert!(far > 100 && deeper > 10, "{far} far pixels, {deeper} at the centre");
    // A non-finite field is refused, never rendered.
    let mut bad = u.clone();
    bad.set_node(10, 10, [f64::NAN, 0.0, 0.0]);
    let state = DeformationState::new(Timestamp(1), bad);
    assert!(model.render_state(&cam, &rest, &state, &opts).is_err());
}

/// A soft sheet: σ = 300 exp(−½ (c / 1 cm)²) at distance c from the rest surface of `rest`
/// (flat here, facing +z), and a wall 8–9 cm behind it that is not the fabric.
fn soft_sheet_density(points: &[Vec3]) -> Vec<f32> {
    points
        .iter()
        .map(|p| {
            let inside = (-0.5..=0.5).contains(&p.x) && (-0.7..=0.7).contains(&p.y);
            let e = p.z / 0.01;
            let sheet = if inside { 300.0 * (-0.5 * e * e).exp() } else { 0.0 };
            let wall = if (-0.09..=-0.08).contains(&p.z) { 500.0 } else { 0.0 };
            sheet + wall
        })
        .collect()
}

#[test]
fn the_band_is_measured_from_the_density_and_stops_at_empty_space() {
    let rest = RestSheet::new(&sheet(), None).unwrap_or_else(|e| panic!("{e}"));
    let m = measure_band(&soft_sheet_density, &rest, BandOptions::default());
    // Analytic: the tails beyond ±b hold 7.52·erfc(b / (√2 cm)) of optical depth; ≤ 1e-3
    // at b = 3.8 cm. The wall behind the gap is not counted.
    assert!((m.measured_m - 0.038).abs() <= 0.002, "{m:?}");
    assert_eq!((m.cut_regions(), m.region_m.len(), m.at_reach), (64, 64, 0), "{m:?}");
    assert_eq!(m.band_m(), m.measured_m);
    // A declared band that holds the density is kept.
    let wide = rest.with_band(0.05);
    let (fitted, m) = fit_band(&soft_sheet_density, &wide, BandOptions::default());
    assert_eq!((fitted.sheet().band_m, m.cut_regions()), (0.05, 0));
    // Empty space, NaN density: no band beyond the declared one, no panic.
    let m = measure_band(&|p: &[Vec3]| vec![f32::NAN; p.len()], &rest, BandOptions::default());
    assert_eq!((m.measured_m, m.band_m()), (0.0, 0.02));
}

#[test]
fn a_deep_press_leaves_no_density_behind_with_the_measured_band() {
    // A ray straight through a 6 cm press: what it accumulates in front of the dented
    // sheet (world z > −2 cm, where the sheet's own density is below 3e-4 optical depth)
    // is the ghost of the rest pose left outside the band.
    let declared = RestSheet::new(&sheet(), None).unwrap_or_else(|e| panic!("{e}"));
    let (measured, _) = fit_band(&soft_sheet_density, &declared, BandOptions::default());
    let u = press(&sheet(), 0.06);
    let ghost = |rest: &RestSheet| {
        let map = rest.deform(&u, "press").unwrap_or_else(|e| panic!("{e}"));
        let mut grid = OccupancyGrid::new(scene_box(), 64);
        grid.fill(true);
        let sampler = DeformedSampler::new(&map, &grid);
        let ray = Ray { origin: Vec3::new(0.0, 0.0, 1.0), dir: Vec3::new(0.0, 0.0, -1.0) };
        let (mut out, mut gradients, mut normals) = (Vec::new(), Vec::new(), Vec::new());
        let mut stats = MapStats::default();
        let step = 0.001;
        sampler.march(
            &ray,
            MarchParams { step, max_samples: 5000 },
            0.5,
            &mut out,
            &mut gradients,
            &mut normals,
            &mut stats,
        );
        let front: Vec<Vec3> = out.iter().filter(|s| 1.0 - s.t > -0.02).map(|s| s.position).collect();
        let tau: f64 = soft_sheet_density(&front).iter().map(|&s| f64::from(s) * step as f64).sum();
        1.0 - (-tau).exp()
    };
    let (cut, kept) = (ghost(&declared), ghost(&measured));
    assert!(cut > 0.1, "the declared 2 cm band should leave a visible ghost: opacity {cut}");
    assert!(kept < 1e-2, "opacity {kept} left at the vacated rest position (floor 1e-2)");
    eprintln!("ghost opacity in front of a 6 cm dent: declared band {cut:.3}, measured band {kept:.2e}");
}

/// The photometric loss of random targets over `rays` under field `u`, and its gradient.
fn photometric(model: &NerfModel, rest: &RestSheet, u: &DisplacementField, rays: &[Ray]) -> PhotometricGradient {
    let map = rest.deform(u, "fit").unwrap_or_else(|e| panic!("{e}"));
    let sampler = model.deformed_sampler(&map);
    let mut rng = Pcg64::seed_from_u64(77);
    let targets: Vec<PixelTarget> = rays
        .iter()
        .map(|ray| PixelTarget {
            ray: *ray,
            rgb: [rng.gen_range(0.0..1.0), rng.gen_range(0.0..1.0), rng.gen_range(0.0..1.0)],
            background: [0.9, 0.85, 0.8],
            weight: rng.gen_range(0.5..2.0),
        })
        .collect();
    model.photometric_gradient(&sampler, &targets)
}

/// Rays at the sheet from the front, grazing ones (80° from the normal) and ones at its
/// edges, where samples leave the band.
fn fit_rays(rng: &mut impl Rng) -> Vec<Ray> {
    let mut rays: Vec<Ray> = (0..160).map(|_| random_ray(rng)).collect();
    for k in 0..40 {
        let target = Vec3::new(rng.gen_range(-0.3..0.3), rng.gen_range(-0.4..0.4), 0.0);
        let side = if k % 2 == 0 { 1.0 } else { -1.0 };
        let dir = Vec3::new(side * 80f32.to_radians().sin(), 0.05, -(80f32.to_radians().cos())).normalize();
        rays.push(Ray { origin: target - dir * 1.0, dir });
    }
    for k in 0..40 {
        let edge = if k % 2 == 0 { -0.49 } else { 0.49 };
        let target = Vec3::new(edge + rng.gen_range(-0.01..0.01), rng.gen_range(-0.6..0.6), 0.0);
        let origin = Vec3::new(rng.gen_range(-0.3..0.3), rng.gen_range(-0.3..0.3), 1.5);
        rays.push(Ray { origin, dir: (target - origin).normalize() });
    }
    rays
}

/// d(loss)/d(node value) against central differences, on the nodes with the largest
/// gradients of each component and some others: the chain through the map (with the
/// in-plane solve), the turned view direction and, for a lit model, the reshading.
fn check_photometric_gradient(model: &NerfModel, rest: &RestSheet, u: &DisplacementField, name: &str) {
    let mut rng = Pcg64::seed_from_u64(31);
    let rays = fit_rays(&mut rng);
    let base = photometric(model, rest, u, &rays);
    assert!(base.fabric_samples > 1000, "{name}: {} fabric samples", base.fabric_samples);
    let mut checked = 0;
    let mut worst: f64 = 0.0;
    for c in 0..3 {
        let g = &base.gradient.components[c];
        let mut order: Vec<usize> = (0..g.len()).filter(|&k| g[k] != 0.0).collect();
        order.sort_by(|a, b| g[*b].abs().total_cmp(&g[*a].abs()));
        let picks: Vec<usize> = order.iter().take(4).chain(order.iter().skip(4).step_by(7).take(3)).copied().collect();
        let scale = order.first().map_or(0.0, |&k| g[k].abs());
        assert!(scale > 0.0, "{name}: component {c} has no gradient");
        for k in picks {
            // Piecewise smooth (ReLU kinks, cell faces, samples crossing the band's edge or
            // an occupancy face): small steps, and the closest of three counts, as a
            // difference across a jump is not the derivative. Steps of 1e-4 m already move
            // a few samples across faces.
            let err = [1e-5, 5e-6, 2.5e-6]
                .iter()
                .map(|h| {
                    let mut up = u.clone();
                    up.component_mut(c)[k] += h;
                    let mut dn = u.clone();
                    dn.component_mut(c)[k] -= h;
                    let fd = (photometric(model, rest, &up, &rays).loss - photometric(model, rest, &dn, &rays).loss)
                        / (2.0 * h);
                    (fd - g[k]).abs() / (g[k].abs() + 0.02 * scale)
                })
                .fold(f64::INFINITY, f64::min);
            worst = worst.max(err);
            assert!(err < 0.02, "{name}: component {c} node {k}: gradient {} off by {err:.3} (relative)", g[k]);
            checked += 1;
        }
    }
    eprintln!("{name}: {checked} node values checked, worst relative error {worst:.2e}");
}

#[test]
fn photometric_gradient_matches_finite_differences() {
    let sh = sheet();
    // A lit model over folds (the rest normal moves with the material point), pressed with
    // an in-plane pull (the in-plane solve moves the material point).
    let rest = RestSheet::new(&sh, Some(rest_folds(&sh))).unwrap_or_else(|e| panic!("{e}"));
    let mut model = small_model(5);
    model.occupancy = occupancy(&rest, 0.0, 6);
    let mut light = crate::appearance::SheetLighting::uniform([0.6; 3]);
    light.coefficients[3] = [-0.4, -0.3, -0.2];
    light.coefficients[2] = [0.3; 3];
    model.lighting = Some(light);
    let press = field(&sh, 0.1, |s, t| {
        let (ds, dt) = (s - 0.5, t - 0.7);
        let q = (1.0 - (ds * ds + dt * dt) / 0.16).max(0.0);
        [-0.01 * q * q * ds, -0.01 * q * q * dt, -0.05 * q * q]
    });
    check_photometric_gradient(&model, &rest, &press, "lit, press over folds");
    // A radiance model over a rest shape with an in-plane part (K = (I + ∇r_in)⁻¹), in wind.
    let shifted = field(&sh, 0.05, |s, t| [0.004 * (4.0 * t).sin(), 0.003 * (5.0 * s).cos(), 0.006 * (9.0 * s).sin()]);
    let rest = RestSheet::new(&sh, Some(shifted)).unwrap_or_else(|e| panic!("{e}"));
    model.lighting = None;
    model.occupancy = occupancy(&rest, 0.0, 7);
    let wind = field(&sh, 0.1, |s, t| [0.003 * t, 0.002 * s, 0.03 * (1.0 - t / 1.4) * (6.0 * s).sin()]);
    check_photometric_gradient(&model, &rest, &wind, "radiance, wind over an in-plane rest offset");
}
