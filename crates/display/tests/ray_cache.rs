//! The ray cache (DESIGN §6) against full renders of the same frames, on a small model
//! with two opaque slabs (a front one with a vertical edge over a back one) and a
//! textured colour, so frames have surfaces, silhouettes, disocclusions and background.

use glam::Vec3;
use rand::{Rng, SeedableRng};
use rand_pcg::Pcg64;
use selvedge_core::config::{HashGridConfig, ModelConfig};
use selvedge_core::deform::{RestSheet, SheetDeformation};
use selvedge_core::metrics::psnr;
use selvedge_core::model::NerfModel;
use selvedge_core::render::{RayJob, RayRecord, RenderOptions, RenderedView};
use selvedge_display::ray_cache::{
    CommitError, CpuExecutor, FrameCounts, FrameError, PixelMode, RayCache, RayCacheConfig, RayExecutor, SceneChange,
};
use selvedge_synth::shapes::PressShape;
use selvedge_types::camera::{Aabb, Camera};
use selvedge_types::scene::{DisplacementField, SheetSpec};
use selvedge_types::{MaterialRegion, SheetChange};

const SIZE: u32 = 64;

/// Box [-1, 1]² × [-0.5, 0.5], occupancy cells of 0.125: a front slab of cells
/// z ∈ [0, 0.25], x < 0.25 and a back slab z ∈ [-0.5, -0.375], x > -0.625. Density peaks
/// on the mid-plane of each (z = 0.125 and z = -0.4375): log σ = 7 − 300·(distance to
/// the nearer plane), built from ReLU units over a feature that is the unit-cube z
/// (level 0, feature 0) and one that is 1 everywhere (level 7, feature 0), so every
/// surface is opaque and a few steps thick inside cells that are mostly empty, as in a
/// trained model. All other features are random, O(1), which the colour network turns
/// into texture at every scale.
fn model() -> NerfModel {
    let config = ModelConfig {
        grid: HashGridConfig {
            // Level 3 (the last signature level) has cells of 0.25, about five pixel
            // footprints at 64², as the tapestry's level 3 has at 512².
            levels: 8,
            features_per_level: 4,
            log2_table_size: 15,
            base_resolution: 2,
            finest_resolution: 64,
        },
        density_hidden: 32,
        colour_hidden: 32,
        colour_layers: 2,
        occupancy_resolution: 16,
        steps_per_diagonal: 256,
    };
    let aabb = Aabb::new(Vec3::new(-1.0, -1.0, -0.5), Vec3::new(1.0, 1.0, 0.5));
    let mut m = NerfModel::new(config, aabb, 11);
    let mut rng = Pcg64::seed_from_u64(12);
    let f = 4;
    for v in m.field.grid.params.iter_mut() {
        *v = rng.gen_range(-1.0..1.0);
    }
    let levels = m.field.grid.levels().to_vec();
    let l0 = levels[0];
    assert!(l0.dense);
    let s0 = l0.resolution as usize + 1;
    for e in 0..l0.size as usize {
        // The unit-cube z, exactly (trilinear interpolation of a linear function).
        m.field.grid.params[(l0.offset as usize + e) * f] = (e / (s0 * s0)) as f32 / l0.resolution as f32;
    }
    let last = levels[7];
    for e in 0..last.size as usize {
        m.field.grid.params[(last.offset as usize + e) * f] = 1.0;
    }
    // Hidden units 0..4 (rows of the first layer over the encoding; z is input 0, the
    // constant input 28): relu(z2 − z), relu(z − z2), relu(z − zm), relu(z − z1), 1; then
    // log σ = 7 − k·(h0 + h1 − 2 h2 + 2 h3), k·(distance to the nearer plane).
    let (enc, hidden) = (config.grid.output_dim(), config.density_hidden as usize);
    let unit_z = |z: f32| (z + 0.5) / 2.0;
    let (z1, z2) = (unit_z(0.125), unit_z(-0.4375));
    let zm = 0.5 * (z1 + z2);
    let d = &mut m.field.density.params;
    d[..5 * enc].fill(0.0);
    for (u, (a, b)) in [(-1.0, z2), (1.0, -z2), (1.0, -zm), (1.0, -z1), (0.0, 1.0)].into_iter().enumerate() {
        d[u * enc] = a;
        d[u * enc + 7 * f] = b;
    }
    let k = 300.0 * 2.0; // per world unit, in unit-cube z
    let out0 = &mut d[enc * hidden..enc * hidden + hidden];
    out0.fill(0.0);
    out0[..5].copy_from_slice(&[-k, -k, 2.0 * k, -2.0 * k, 7.0]);
    let g = &mut m.occupancy;
    let mut cells = Vec::new();
    for i in 0..g.len() {
        let [x, y, z] = g.coords(i);
        let front = (4..=5).contains(&z) && x < 10 && (2..14).contains(&y);
        let back = z == 0 && x >= 3 && (1..15).contains(&y);
        if front || back {
            cells.push(i as u32);
        }
    }
    g.fill(false);
    g.update(&cells, &vec![1e6; cells.len()], 0.5, 0.01, 0.01);
    m
}

fn camera_at(eye: Vec3) -> Camera {
    Camera::look_at(eye, Vec3::ZERO, Vec3::Y, 0.9, SIZE, SIZE)
}

fn eye0() -> Vec3 {
    Vec3::new(0.3, 0.2, 3.0)
}

/// `eye` turned by `deg` degrees about the vertical axis through the origin.
fn orbit(eye: Vec3, deg: f32) -> Vec3 {
    let (s, c) = deg.to_radians().sin_cos();
    Vec3::new(c * eye.x + s * eye.z, eye.y, -s * eye.x + c * eye.z)
}

fn over_white(v: &RenderedView) -> Vec<f32> {
    v.rgba.chunks_exact(4).flat_map(|p| [0, 1, 2].map(|c| p[c] * p[3] + (1.0 - p[3]))).collect()
}

fn psnr_db(a: &RenderedView, b: &RenderedView) -> f64 {
    psnr(&over_white(a), &over_white(b)).unwrap_or_else(|e| panic!("{e}"))
}

fn frame(
    cache: &mut RayCache,
    exec: &mut CpuExecutor<'_>,
    cam: &Camera,
    change: &SceneChange,
) -> (RenderedView, FrameCounts) {
    cache.render_frame(exec, cam, change).unwrap_or_else(|e| panic!("{e}"))
}

/// The sheet over the front slab: mid-surface z = 0.125, band 0.13.
fn sheet() -> SheetSpec {
    SheetSpec {
        width_m: 2.0,
        height_m: 2.0,
        origin_m: [-1.0, -1.0, 0.125],
        s_axis: [1.0, 0.0, 0.0],
        t_axis: [0.0, 1.0, 0.0],
        band_m: 0.13,
        rest_offset: None,
    }
}

fn press(depth_m: f64) -> (PressShape, DisplacementField) {
    let shape = PressShape { centre_m: [0.8, 1.0], radius_m: 0.3, depth_m, pull_m: 0.02 };
    let field = shape.field(&sheet(), 0.02).unwrap_or_else(|e| panic!("{e}"));
    (shape, field)
}

fn press_region(p: &PressShape) -> MaterialRegion {
    let [s, t] = p.centre_m;
    let r = p.radius_m;
    MaterialRegion { s_min: s - r, s_max: s + r, t_min: t - r, t_max: t + r }
}

fn zero_field() -> DisplacementField {
    DisplacementField::zeros(11, 11, 2.0, 2.0).unwrap_or_else(|e| panic!("{e}"))
}

fn deform<'a>(rest: &'a RestSheet, u: &'a DisplacementField) -> SheetDeformation<'a> {
    rest.deform(u, "test field").unwrap_or_else(|e| panic!("{e}"))
}

#[test]
fn a_still_view_without_change_reuses_every_pixel() {
    let m = model();
    let opts = RenderOptions::default();
    let cam = camera_at(eye0());
    let mut exec = CpuExecutor::new(&m, None, opts);
    let mut cache = RayCache::new(SIZE, SIZE);
    let full = m.render_view(&cam, &opts);
    let (first, c0) = frame(&mut cache, &mut exec, &cam, &SceneChange::Unchanged);
    assert_eq!(c0.remarched, (SIZE * SIZE) as usize, "an empty cache marches everything");
    assert_eq!(first.rgba, full.rgba, "the cache's full frame is the reference renderer's, bit for bit");
    assert_eq!(first.depth, full.depth);
    let opaque = full.rgba.chunks_exact(4).filter(|p| p[3] > 0.99).count();
    let empty = full.rgba.chunks_exact(4).filter(|p| p[3] < 0.01).count();
    assert!(opaque > 1000 && empty > 300, "the scene must show surfaces ({opaque}) and background ({empty})");
    let before = exec.density_samples;
    let (second, c1) = frame(&mut cache, &mut exec, &cam, &SceneChange::Unchanged);
    assert_eq!(c1.reused, (SIZE * SIZE) as usize, "{c1:?}");
    assert_eq!(exec.density_samples, before, "nothing is marched");
    assert_eq!(second.rgba, full.rgba);
    assert_eq!(second.depth, full.depth);
    // An empty list of boxes is no change either.
    let (_, c2) = frame(&mut cache, &mut exec, &cam, &SceneChange::Dirty(Vec::new()));
    assert_eq!(c2.reused, (SIZE * SIZE) as usize);
}

#[test]
fn a_press_remarches_only_the_rays_through_its_boxes_and_matches_a_full_render() {
    press_remarches_only_the_rays_through_its_boxes(&model());
}

/// A lit model's reshaded normals change only where the displacement's gradient does,
/// inside the dirty region: the same boxes cover them.
#[test]
fn a_lit_models_reshaded_press_stays_inside_the_boxes() {
    let mut m = model();
    let mut light = selvedge_core::appearance::SheetLighting::uniform([0.4; 3]);
    light.coefficients[3] = [-0.5; 3];
    light.coefficients[1] = [0.3; 3];
    m.lighting = Some(light);
    press_remarches_only_the_rays_through_its_boxes(&m);
}

fn press_remarches_only_the_rays_through_its_boxes(m: &NerfModel) {
    let opts = RenderOptions::default();
    let cam = camera_at(eye0());
    let rest = RestSheet::new(&sheet(), None).unwrap_or_else(|e| panic!("{e}"));
    let zero = zero_field();
    let mut cache = RayCache::new(SIZE, SIZE);
    let still = m.render_view(&cam, &opts);
    frame(&mut cache, &mut CpuExecutor::new(m, None, opts), &cam, &SceneChange::Unchanged);

    let mut previous = deform(&rest, &zero);
    let mut prev_view = still;
    let fields: Vec<(PressShape, DisplacementField)> = [0.05, 0.1].into_iter().map(press).collect();
    for (shape, u) in &fields {
        let map = deform(&rest, u);
        let sampler = m.deformed_sampler(&map);
        let full = m.render_deformed(&cam, &sampler, &opts).view;
        let region = press_region(shape);
        let change = SceneChange::deformation(&previous, &map, &SheetChange::Within(region));
        let SceneChange::Dirty(boxes) = &change else { panic!("a press is a change: {change:?}") };
        let mut exec = CpuExecutor::new(m, Some(&sampler), opts);
        let (got, counts) = frame(&mut cache, &mut exec, &cam, &change);
        let n = (SIZE * SIZE) as usize;
        // Exactly the rays through a box are re-marched.
        let through = (0..n)
            .filter(|&p| {
                let ray = cam.pixel_ray(p as u32 % SIZE, p as u32 / SIZE);
                boxes.iter().any(|b| b.intersect(&ray).is_some())
            })
            .count();
        assert_eq!(counts.remarched, through, "{counts:?}");
        assert_eq!(counts.reused, n - through);
        assert!(through > 20 && through * 3 < n, "{through} of {n} rays meet the press's boxes");
        // Conservative: every pixel the press changed is among them.
        for p in 0..n {
            if full.rgba[4 * p..4 * p + 4] != prev_view.rgba[4 * p..4 * p + 4] {
                let ray = cam.pixel_ray(p as u32 % SIZE, p as u32 / SIZE);
                assert!(boxes.iter().any(|b| b.intersect(&ray).is_some()), "pixel {p} changed outside the boxes");
            }
        }
        let changed = (0..n).filter(|&p| full.rgba[4 * p..4 * p + 4] != prev_view.rgba[4 * p..4 * p + 4]).count();
        assert!(changed > 10, "the press must change the image ({changed} pixels)");
        // And the frame is the full render of the deformed scene.
        let worst = got.rgba.iter().zip(&full.rgba).map(|(a, b)| (a - b).abs()).fold(0f32, f32::max);
        let exact = (0..n).filter(|&p| got.rgba[4 * p..4 * p + 4] == full.rgba[4 * p..4 * p + 4]).count();
        assert!(worst <= 1e-6, "cached frame differs from the full render by {worst} ({exact} of {n} exact)");
        assert!(exec.density_samples * 2 < full.density_samples, "the cache must march less");
        previous = map;
        prev_view = full;
    }
}

#[test]
fn an_unknown_dirty_region_remarches_the_whole_sheet_exactly() {
    let m = model();
    let opts = RenderOptions::default();
    let cam = camera_at(eye0());
    let rest = RestSheet::new(&sheet(), None).unwrap_or_else(|e| panic!("{e}"));
    let zero = zero_field();
    let mut cache = RayCache::new(SIZE, SIZE);
    frame(&mut cache, &mut CpuExecutor::new(&m, None, opts), &cam, &SceneChange::Unchanged);
    let (_, u) = press(0.08);
    let (before, map) = (deform(&rest, &zero), deform(&rest, &u));
    let sampler = m.deformed_sampler(&map);
    let change = SceneChange::deformation(&before, &map, &SheetChange::Everywhere);
    let (got, counts) = frame(&mut cache, &mut CpuExecutor::new(&m, Some(&sampler), opts), &cam, &change);
    let full = m.render_deformed(&cam, &sampler, &opts).view;
    assert_eq!(got.rgba, full.rgba);
    // Every ray that meets the front slab's sheet is re-marched; rays beside it are not.
    assert!(counts.remarched > counts.reused && counts.reused > 50, "{counts:?}");
}

#[test]
fn region_bounds_cover_the_band_over_the_region() {
    let rest = RestSheet::new(&sheet(), None).unwrap_or_else(|e| panic!("{e}"));
    let (shape, u) = press(0.1);
    let map = deform(&rest, &u);
    let region = press_region(&shape);
    let (lo, hi) = map.region_bounds(&region, 0.0).expect("a region on the sheet has a box");
    let band = sheet().band_m;
    let mut rng = Pcg64::seed_from_u64(3);
    for _ in 0..5000 {
        let s = rng.gen_range(region.s_min..=region.s_max);
        let t = rng.gen_range(region.t_min..=region.t_max);
        let c = rng.gen_range(-band..=band);
        let x = map.world_from_material(s, t, c);
        assert!(x.cmpge(lo).all() && x.cmple(hi).all(), "{x:?} outside {lo:?}..{hi:?}");
    }
    // The dent is inside; the box is the region's size (grown by a node), not the sheet's.
    assert!(lo.z < 0.125 - 0.1 - band + 1e-3 && hi.z < 0.125 + band + 0.02, "{lo:?} {hi:?}");
    assert!(hi.x - lo.x < 0.7 && hi.y - lo.y < 0.7, "{lo:?} {hi:?}");
    // Empty and inverted regions have none; NaN bounds open to the whole sheet.
    let empty = MaterialRegion { s_min: 0.5, s_max: 0.4, ..region };
    assert!(map.region_bounds(&empty, 0.0).is_none());
    let off = MaterialRegion { s_min: 5.0, s_max: 6.0, ..region };
    assert!(map.region_bounds(&off, 0.0).is_none());
    let nan = MaterialRegion { s_min: f64::NAN, s_max: f64::NAN, t_min: f64::NAN, t_max: f64::NAN };
    let (wlo, whi) = map.region_bounds(&nan, 0.0).expect("NaN is the whole sheet");
    assert!(wlo.cmple(lo).all() && whi.cmpge(hi).all());
    assert!(whi.x - wlo.x >= 2.0 + 2.0 * band && whi.y - wlo.y >= 2.0 + 2.0 * band);
    let empty_change = SceneChange::deformation(&map, &map, &SheetChange::Within(empty));
    assert_eq!(empty_change, SceneChange::Unchanged);
    assert_eq!(SceneChange::deformation(&map, &map, &SheetChange::Nowhere), SceneChange::Unchanged);
}

/// Runs `frames` camera steps (`step` maps the previous camera to the next) through the
/// cache and against full renders; returns the per-frame counts and PSNRs, and the
/// cache's and the full renders' density samples.
fn motion(
    step: impl Fn(&Camera) -> Camera,
    frames: usize,
    config: RayCacheConfig,
) -> (Vec<FrameCounts>, Vec<f64>, u64, u64) {
    let m = model();
    let opts = RenderOptions::default();
    let mut cam = camera_at(eye0());
    let mut exec = CpuExecutor::new(&m, None, opts);
    let mut cache = RayCache::with_config(SIZE, SIZE, config);
    frame(&mut cache, &mut exec, &cam, &SceneChange::Unchanged);
    let (mut counts, mut psnrs) = (Vec::new(), Vec::new());
    let before = exec.density_samples;
    let mut full_samples = 0;
    for _ in 0..frames {
        cam = step(&cam);
        let (got, c) = frame(&mut cache, &mut exec, &cam, &SceneChange::Unchanged);
        let full = m.render_view(&cam, &opts);
        full_samples += full.density_samples;
        psnrs.push(psnr_db(&got, &full));
        counts.push(c);
    }
    (counts, psnrs, exec.density_samples - before, full_samples)
}

fn assert_mostly_repaired(name: &str, counts: &[FrameCounts], psnrs: &[f64], cached: u64, full: u64) {
    for (k, (c, p)) in counts.iter().zip(psnrs).enumerate() {
        eprintln!("{name} frame {k}: {p:.1} dB, {c:?}");
        let hit = c.repaired + c.repair_fallbacks + c.plan.miss_rejects + c.plan.signature_rejects;
        assert!(c.repaired * 10 >= hit * 8, "{name} frame {k}: only {} of {hit} surface pixels repaired", c.repaired);
        assert!(c.repaired > 1000, "{name} frame {k}: {c:?}");
        assert!(*p >= 40.0, "{name} frame {k}: {p:.1} dB against the full render");
        assert_eq!(c.reused, 0, "a moved camera reuses nothing");
        assert!(c.plan.signature_rejects * 50 <= c.repaired, "{name} frame {k}: near predictions rejected: {c:?}");
    }
    eprintln!("{name}: cache {cached} density samples, full renders {full}");
    assert!(cached * 10 < full * 8, "{name}: the cache marched {cached} samples, full renders {full}");
}

/// Repaired pixels are approximate: once the camera stops they are re-marched, and the
/// still view settles on the exact image.
#[test]
fn a_view_that_stops_moving_settles_on_the_exact_image() {
    let m = model();
    let opts = RenderOptions::default();
    let mut cam = camera_at(eye0());
    let mut exec = CpuExecutor::new(&m, None, opts);
    let mut cache = RayCache::new(SIZE, SIZE);
    frame(&mut cache, &mut exec, &cam, &SceneChange::Unchanged);
    assert_eq!(cache.approximate_pixels(), 0, "a full frame is exact");
    for _ in 0..2 {
        cam = camera_at(orbit(cam.position(), 0.5));
        frame(&mut cache, &mut exec, &cam, &SceneChange::Unchanged);
    }
    let pending = cache.approximate_pixels();
    assert!(pending > 1000, "the orbit left {pending} repaired pixels");
    let (still, c) = frame(&mut cache, &mut exec, &cam, &SceneChange::Unchanged);
    assert_eq!(c.plan.refined, pending, "{c:?}");
    assert_eq!(c.remarched, pending);
    assert_eq!(cache.approximate_pixels(), 0);
    let full = m.render_view(&cam, &opts);
    assert_eq!(still.rgba, full.rgba, "the settled frame is the full render, bit for bit");
    let (again, c) = frame(&mut cache, &mut exec, &cam, &SceneChange::Unchanged);
    assert_eq!(c.reused, (SIZE * SIZE) as usize);
    assert_eq!(again.rgba, full.rgba);
}

#[test]
fn a_slow_orbit_is_mostly_repaired() {
    let (counts, psnrs, cached, full) = motion(
        |c| {
            let eye = orbit(c.position(), 0.5);
            camera_at(eye)
        },
        3,
        RayCacheConfig::default(),
    );
    assert_mostly_repaired("orbit", &counts, &psnrs, cached, full);
}

#[test]
fn a_pinch_zoom_is_mostly_repaired() {
    let (counts, psnrs, cached, full) =
        motion(|c| Camera { fx: c.fx * 1.02, fy: c.fy * 1.02, ..*c }, 3, RayCacheConfig::default());
    assert_mostly_repaired("zoom", &counts, &psnrs, cached, full);
}

#[test]
fn signatures_reject_far_predictions_at_a_disocclusion() {
    // A sideways step close to the scene: the front slab's edge slides over the back slab
    // (about 6 px of parallax), uncovering a strip no cached surface splats into. Its
    // pixels fall back to the inverse warp's fixed point, which ends on the front slab's
    // edge, several pixels from the new ray; with the distance test off, only the
    // signature can turn those predictions away before they are marched.
    let m = model();
    let opts = RenderOptions::default();
    let eye = Vec3::new(0.2, 0.1, 2.0);
    let cam0 = camera_at(eye);
    let side = Vec3::new(0.75, 0.0, 0.0);
    let cam1 = Camera::look_at(eye + side, side, Vec3::Y, 0.9, SIZE, SIZE);
    let full = m.render_view(&cam1, &opts);
    let run = |min_cosine: f32, max_miss_px: f32| {
        let config = RayCacheConfig { min_cosine, max_miss_px, border_guard: false, ..RayCacheConfig::default() };
        let mut cache = RayCache::with_config(SIZE, SIZE, config);
        let mut exec = CpuExecutor::new(&m, None, opts);
        frame(&mut cache, &mut exec, &cam0, &SceneChange::Unchanged);
        let (got, c) = frame(&mut cache, &mut exec, &cam1, &SceneChange::Unchanged);
        (psnr_db(&got, &full), c)
    };
    let (with, cw) = run(0.98, 1e9);
    let (without, cn) = run(-2.0, 1e9);
    eprintln!("with signatures {with:.1} dB {cw:?}\nwithout {without:.1} dB {cn:?}");
    assert!(cw.plan.signature_rejects >= 20, "{cw:?}");
    assert_eq!(cn.plan.signature_rejects, 0);
    assert!(with >= 40.0 && without >= 40.0, "{with:.1} / {without:.1} dB");
    // What the signatures turned away were bad predictions: without them, a third more
    // repairs fail and are marched twice.
    assert!(
        cw.repair_fallbacks * 3 <= cn.repair_fallbacks * 2,
        "fallbacks {} with, {} without",
        cw.repair_fallbacks,
        cn.repair_fallbacks
    );
    // And they turn away only far ones: with the distance test at 2.5 px, they reject
    // nothing more.
    let (_, cd) = run(0.98, 2.5);
    assert!(cd.plan.signature_rejects * 20 <= cw.plan.signature_rejects, "{cd:?}");
}

/// An executor that returns too few records.
struct Short<'a>(CpuExecutor<'a>);

impl RayExecutor for Short<'_> {
    type Error = std::convert::Infallible;
    fn model(&self) -> &NerfModel {
        self.0.model
    }
    fn execute(&mut self, camera: &Camera, jobs: &[RayJob]) -> Result<Vec<RayRecord>, Self::Error> {
        let mut r = self.0.execute(camera, jobs)?;
        r.pop();
        Ok(r)
    }
}

#[test]
fn bad_cameras_regions_and_records_are_handled() {
    let m = model();
    let opts = RenderOptions::default();
    let cam = camera_at(eye0());
    let n = (SIZE * SIZE) as usize;
    let mut exec = CpuExecutor::new(&m, None, opts);
    let mut cache = RayCache::new(SIZE, SIZE);
    frame(&mut cache, &mut exec, &cam, &SceneChange::Unchanged);
    // NaN and infinite cameras: an empty frame, and nothing cached from it.
    for bad in
        [Camera { fx: f32::NAN, ..cam }, Camera { c2w: [[f32::INFINITY; 4]; 3], ..cam }, Camera { fy: 0.0, ..cam }]
    {
        let (v, c) = frame(&mut cache, &mut exec, &bad, &SceneChange::Unchanged);
        assert_eq!(c.remarched, n);
        assert!(v.rgba.iter().chain(&v.depth).all(|x| *x == 0.0), "a bad camera sees nothing");
        assert!(!cache.is_valid());
        let (v, c) = frame(&mut cache, &mut exec, &cam, &SceneChange::Unchanged);
        assert_eq!(c.remarched, n, "after a bad camera everything is marched again");
        assert_eq!(v.rgba, m.render_view(&cam, &opts).rgba);
    }
    // A box that is not finite, or "everything", re-marches all.
    let nan_box = Aabb { min: Vec3::splat(f32::NAN), max: Vec3::ONE };
    assert_eq!(frame(&mut cache, &mut exec, &cam, &SceneChange::Dirty(vec![nan_box])).1.remarched, n);
    assert_eq!(frame(&mut cache, &mut exec, &cam, &SceneChange::Everything).1.remarched, n);
    // A box nothing sees: all reused; one around the camera: every ray meets it.
    let away = Aabb::new(Vec3::splat(50.0), Vec3::splat(51.0));
    assert_eq!(frame(&mut cache, &mut exec, &cam, &SceneChange::Dirty(vec![away])).1.reused, n);
    let around = Aabb::new(cam.position() - 0.1, cam.position() + 0.1);
    let (v, c) = frame(&mut cache, &mut exec, &cam, &SceneChange::Dirty(vec![around, away]));
    assert_eq!(c.plan.dirty, n);
    assert_eq!(v.rgba, m.render_view(&cam, &opts).rgba);
    // A new size: the cache starts over.
    let small = cam.resized(32, 40);
    let (v, c) = frame(&mut cache, &mut exec, &small, &SceneChange::Unchanged);
    assert_eq!((c.remarched, v.width, v.height), (32 * 40, 32, 40));
    assert_eq!(frame(&mut cache, &mut exec, &small, &SceneChange::Unchanged).1.reused, 32 * 40);
    // Plans must be committed in order, with one record per job.
    let plan = cache.plan(&m, &cam, &SceneChange::Unchanged);
    assert!(plan.modes().iter().all(|m| *m == PixelMode::Remarched));
    let records = exec.execute(&cam, plan.jobs()).unwrap_or_else(|e| match e {});
    let stale = cache.plan(&m, &cam, &SceneChange::Unchanged);
    assert!(matches!(
        cache.commit(&m, plan.clone(), &records[1..]),
        Err(CommitError::RecordCount { got, expected }) if got + 1 == expected
    ));
    assert!(cache.commit(&m, plan, &records).is_ok());
    assert_eq!(cache.commit(&m, stale, &records).err(), Some(CommitError::StalePlan));
    let mut short = Short(CpuExecutor::new(&m, None, opts));
    assert!(matches!(
        cache.render_frame(&mut short, &orbit_cam(), &SceneChange::Unchanged),
        Err(FrameError::Commit(CommitError::RecordCount { .. }))
    ));
}

fn orbit_cam() -> Camera {
    camera_at(orbit(eye0(), 0.5))
}

/// The same cached frames with the GPU marching the jobs (lavapipe in CI): a press and a
/// short orbit match the CPU executor's frames and the plans agree.
#[test]
fn the_gpu_executor_gives_the_cpu_executors_frames() {
    use selvedge_display::gpu::{GpuContext, GpuDeformation, GpuExecutor, GpuModel, GpuRenderer};
    let ctx = GpuContext::new().unwrap_or_else(|e| panic!("the GPU tests need a Vulkan adapter: {e}"));
    let renderer = GpuRenderer::new(&ctx).unwrap_or_else(|e| panic!("{e}"));
    let m = model();
    let gpu = GpuModel::upload(&ctx, &m).unwrap_or_else(|e| panic!("{e}"));
    let target = renderer.target(&ctx, SIZE, SIZE).unwrap_or_else(|e| panic!("{e}"));
    let opts = RenderOptions::default();
    let rest = RestSheet::new(&sheet(), None).unwrap_or_else(|e| panic!("{e}"));
    let zero = zero_field();
    let (shape, u) = press(0.08);
    let (before, map) = (deform(&rest, &zero), deform(&rest, &u));
    let sampler = m.deformed_sampler(&map);
    let deformation = GpuDeformation::upload(&ctx, &sampler).unwrap_or_else(|e| panic!("{e}"));
    let change = SceneChange::deformation(&before, &map, &SheetChange::Within(press_region(&shape)));
    let mut on_cpu = RayCache::new(SIZE, SIZE);
    let mut on_gpu = RayCache::new(SIZE, SIZE);
    let mut cam = camera_at(eye0());
    let mut run = |cam: &Camera, change: &SceneChange, deformed: bool| {
        let mut cpu = CpuExecutor::new(&m, deformed.then_some(&sampler), opts);
        let mut gx = GpuExecutor::new(&ctx, &renderer, &m, &gpu, &target);
        gx.deformation = deformed.then_some(&deformation);
        let (a, ca) = on_cpu.render_frame(&mut cpu, cam, change).unwrap_or_else(|e| panic!("{e}"));
        let (b, cb) = on_gpu.render_frame(&mut gx, cam, change).unwrap_or_else(|e| panic!("{e}"));
        let p = psnr_db(&a, &b);
        eprintln!("GPU vs CPU cached frame: {p:.1} dB; {ca:?} / {cb:?}");
        // Measured 126–134 dB with identical plans.
        assert!(p >= 115.0, "{p:.1} dB");
        assert_eq!((ca.reused, ca.remarched), (cb.reused, cb.remarched));
        assert!(ca.repaired.abs_diff(cb.repaired) <= ca.repaired / 100 + 2, "{ca:?} vs {cb:?}");
        // The GPU target holds the frame too (the window blits it).
        let shown = target.read(&ctx).unwrap_or_else(|e| panic!("{e}"));
        let q = psnr_db(&shown, &b);
        assert!(q >= 60.0, "the target's image vs the cached frame: {q:.1} dB");
        (ca, cb)
    };
    run(&cam, &SceneChange::Unchanged, false);
    let (pressed, _) = run(&cam, &change, true);
    assert!(pressed.remarched > 20 && pressed.reused > pressed.remarched, "{pressed:?}");
    for _ in 0..2 {
        cam = camera_at(orbit(cam.position(), 0.5));
        let (moved, _) = run(&cam, &SceneChange::Unchanged, true);
        assert!(moved.repaired > 1000, "{moved:?}");
    }
}
