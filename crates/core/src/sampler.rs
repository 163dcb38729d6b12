//! Ray marching through the occupancy grid: samples at a fixed step along the ray
//! (aligned to the ray's own step lattice, so a pixel samples the same points every
//! frame), skipping each empty cell in one jump to its exit. A [`Sampler`] turns a ray
//! (and a distance range) into the samples a renderer evaluates: [`StaticSampler`] for
//! the scene as trained, `deform::DeformedSampler` for the scene deformed.

use crate::deform::MapStats;
use crate::occupancy::OccupancyGrid;
use glam::{DMat3, DVec3, Vec3};
use selvedge_types::camera::Ray;

/// One sample of a ray ready for the field: its distance along the ray, the point the
/// field is evaluated at (the ray's own for a static scene, the canonical one for a
/// deformed scene) and its view direction.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RaySample {
    /// Distance along the ray (the sample stands for [t, t + step)).
    pub t: f32,
    /// World point the field is evaluated at.
    pub position: Vec3,
    /// Unit world view direction.
    pub dir: Vec3,
    /// [`RaySample::NO_GRADIENT`], or the index of the deformation gradient F in the list
    /// the deformed marcher filled: the colour network then sees Rᵀ·dir with R the polar
    /// rotation of F (computed only for the samples whose colour is needed).
    pub gradient: u32,
}

impl RaySample {
    /// `gradient` of a sample whose view direction is used as it is.
    pub const NO_GRADIENT: u32 = u32::MAX;

    /// A sample seen along its own direction.
    #[inline]
    pub fn plain(t: f32, position: Vec3, dir: Vec3) -> Self {
        RaySample { t, position, dir, gradient: Self::NO_GRADIENT }
    }
}

/// Where and how densely rays are sampled.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MarchParams {
    /// Distance between samples along a ray (world units).
    pub step: f32,
    /// Upper bound on samples per ray.
    pub max_samples: usize,
}

/// What a lattice point turned out to be, as decided by the caller of [`walk_lattice`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LatticePoint {
    /// A sample was produced (counts towards `max_samples`).
    Sampled,
    /// Nothing here; go to the next lattice point.
    Passed,
    /// The whole cell is empty: jump to the first lattice point past its exit.
    EmptyCell,
}

/// Walks the fixed lattice t = (k + jitter)·step of `ray` inside the grid's box, calling
/// `visit(t, point, cell)` for every lattice point in a cell (points outside every cell
/// are passed over), until `max_samples` points reported [`LatticePoint::Sampled`].
/// Returns how many did. Both the static marcher ([`march`]) and the deformed one
/// (`deform::DeformedSampler::march`) are this walk with a different `visit`.
#[inline]
pub fn walk_lattice(
    ray: &Ray,
    grid: &OccupancyGrid,
    params: MarchParams,
    jitter: f32,
    visit: impl FnMut(f32, Vec3, [u32; 3]) -> LatticePoint,
) -> usize {
    walk_lattice_within(ray, grid, params, jitter, (f32::NEG_INFINITY, f32::INFINITY), visit)
}

/// [`walk_lattice`] over the lattice points with a ≤ t ≤ b only, starting at the first
/// one (the points before `a` are neither visited nor counted towards `max_samples`):
/// what the hierarchical query's fine pass walks inside a ray's critical interval.
#[inline]
pub fn walk_lattice_within(
    ray: &Ray,
    grid: &OccupancyGrid,
    params: MarchParams,
    jitter: f32,
    (a, b): (f32, f32),
    mut visit: impl FnMut(f32, Vec3, [u32; 3]) -> LatticePoint,
) -> usize {
    let Some((t0, t1)) = grid.aabb().intersect(ray) else {
        return 0;
    };
    let (t0, t1) = (t0.max(a), t1.min(b));
    let step = params.step;
    if step.is_nan() || step <= 0.0 || !ray.dir.is_finite() || !ray.origin.is_finite() {
        return 0;
    }
    let inv_dir = Vec3::ONE / ray.dir;
    let mut taken = 0;
    // Samples lie at t = (k + jitter) · step for integer k: a lattice fixed to the ray.
    let mut k = (t0 / step - jitter).ceil().max(0.0);
    loop {
        let t = (k + jitter) * step;
        if t > t1 || taken >= params.max_samples {
            break;
        }
        let p = ray.at(t);
        let Some(c) = grid.cell_of(p) else {
            k += 1.0;
            continue;
        };
        match visit(t, p, c) {
            LatticePoint::Sampled => {
                taken += 1;
                k += 1.0;
            }
            LatticePoint::Passed => k += 1.0,
            LatticePoint::EmptyCell => {
                // Jump to the first lattice point past the cell's exit.
                let t_exit = grid.exit_distance(c, ray.origin, inv_dir);
                let k_next = (t_exit / step - jitter).ceil();
                k = if k_next > k { k_next } else { k + 1.0 };
            }
        }
    }
    taken
}

/// Appends the sample distances of `ray` to `out` (each sample stands for the interval
/// [t, t + step)); `jitter` ∈ [0, 1) shifts the lattice for training. Returns how many
/// samples were added.
pub fn march(ray: &Ray, grid: &OccupancyGrid, params: MarchParams, jitter: f32, out: &mut Vec<f32>) -> usize {
    walk_lattice(ray, grid, params, jitter, |t, _, c| {
        if grid.is_occupied_index(grid.index(c)) {
            out.push(t);
            LatticePoint::Sampled
        } else {
            LatticePoint::EmptyCell
        }
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use selvedge_types::camera::Aabb;

    #[test]
    fn empty_cells_are_skipped_and_occupied_ones_sampled() {
        let mut g = OccupancyGrid::new(Aabb::new(Vec3::ZERO, Vec3::ONE), 8);
        g.fill(false);
        // Occupy the slab of cells with z index 4 (z in [0.5, 0.625)).
        let mut cells = Vec::new();
        for y in 0..8 {
            for x in 0..8 {
                cells.push(g.index([x, y, 4]) as u32);
            }
        }
        let d: Vec<f32> = vec![1e6; cells.len()];
        g.update(&cells, &d, 0.95, 0.01, 0.01);
        let ray = Ray { origin: Vec3::new(0.3, 0.4, 2.0), dir: Vec3::new(0.0, 0.0, -1.0) };
        let mut out = Vec::new();
        let n = march(&ray, &g, MarchParams { step: 0.01, max_samples: 1000 }, 0.0, &mut out);
        assert!((12..=13).contains(&n), "{n} samples in a 0.125-thick slab at step 0.01");
        for t in &out {
            let z = 2.0 - t;
            assert!((0.5 - 1e-4..=0.625 + 1e-4).contains(&z), "sample at z = {z}");
            // On the ray's lattice.
            assert!(((t / 0.01) - (t / 0.01).round()).abs() < 1e-3);
        }
    }

    #[test]
    fn grazing_and_degenerate_rays_terminate() {
        let g = OccupancyGrid::new(Aabb::new(Vec3::ZERO, Vec3::ONE), 8);
        let mut out = Vec::new();
        let graze = Ray { origin: Vec3::new(-1.0, 0.0, 0.0), dir: Vec3::X };
        let n = march(&graze, &g, MarchParams { step: 0.01, max_samples: 500 }, 0.5, &mut out);
        assert!(n > 0 && n <= 101);
        let nan = Ray { origin: Vec3::splat(f32::NAN), dir: Vec3::X };
        assert_eq!(march(&nan, &g, MarchParams { step: 0.01, max_samples: 500 }, 0.0, &mut out), 0);
        let capped = Ray { origin: Vec3::new(0.5, 0.5, 2.0), dir: Vec3::new(0.0, 0.0, -1.0) };
        assert_eq!(march(&capped, &g, MarchParams { step: 1e-4, max_samples: 50 }, 0.0, &mut out), 50);
    }
}

/// The samples a renderer collects from a [`Sampler`] for a batch of rays.
#[derive(Debug, Clone, Default)]
pub struct RaySamples {
    /// Every ray's samples, ray after ray, each in order along its ray.
    pub samples: Vec<RaySample>,
    /// The deformation gradients [`RaySample::gradient`] indexes (empty for a static scene).
    pub gradients: Vec<DMat3>,
    /// The rest-sheet normal (world axes) at each gradient's material point, same indices:
    /// shading turns it by F⁻ᵀ ([`crate::appearance::Reshading`]).
    pub rest_normals: Vec<DVec3>,
    /// How the samples near the fabric were mapped (zero for a static scene).
    pub stats: MapStats,
}

impl RaySamples {
    /// Empties the samples, gradients and counts, keeping the memory.
    pub fn clear(&mut self) {
        self.samples.clear();
        self.gradients.clear();
        self.rest_normals.clear();
        self.stats = MapStats::default();
    }
}

/// Where a renderer's samples come from: a ray and an optional distance range in, the
/// samples to evaluate out.
pub trait Sampler: Sync {
    /// Appends the samples of `ray` on the lattice t = (k + ½)·step of `params` to `out`:
    /// all of them, or with `range` = (a, b) only those with a ≤ t ≤ b, exactly the points
    /// a whole march takes there (a NaN bound leaves that side open).
    fn sample(&self, ray: &Ray, params: MarchParams, range: Option<(f32, f32)>, out: &mut RaySamples);

    /// Appends the samples of `ray`'s lattice t = (k + ½)·step with a ≤ t ≤ b, walked from
    /// `a` directly (points before it are not visited, nor counted towards `max_samples`):
    /// the fine pass of the hierarchical query, inside a critical interval the coarse pass
    /// found.
    fn sample_within(&self, ray: &Ray, params: MarchParams, range: (f32, f32), out: &mut RaySamples);
}

/// The scene as trained: lattice points in occupied cells.
#[derive(Debug, Clone, Copy)]
pub struct StaticSampler<'a> {
    grid: &'a OccupancyGrid,
}

impl<'a> StaticSampler<'a> {
    /// Samples through `grid`.
    pub fn new(grid: &'a OccupancyGrid) -> Self {
        StaticSampler { grid }
    }
}

impl Sampler for StaticSampler<'_> {
    fn sample(&self, ray: &Ray, params: MarchParams, range: Option<(f32, f32)>, out: &mut RaySamples) {
        let grid = self.grid;
        let Some((a, b)) = range.map(|(a, b)| open_range(a, b)) else {
            walk_lattice(ray, grid, params, 0.5, |t, p, c| self.visit(ray, t, p, c, out));
            return;
        };
        walk_lattice(ray, grid, params, 0.5, |t, p, c| {
            if t > b {
                // Nothing past the range is needed: jump through the rest.
                return LatticePoint::EmptyCell;
            }
            if grid.is_occupied_index(grid.index(c)) {
                if t >= a {
                    out.samples.push(RaySample::plain(t, p, ray.dir));
                }
                // Counted towards max_samples even before the range, as a full march
                // counts it.
                LatticePoint::Sampled
            } else {
                LatticePoint::EmptyCell
            }
        });
    }

    fn sample_within(&self, ray: &Ray, params: MarchParams, range: (f32, f32), out: &mut RaySamples) {
        let range = open_range(range.0, range.1);
        walk_lattice_within(ray, self.grid, params, 0.5, range, |t, p, c| self.visit(ray, t, p, c, out));
    }
}

impl StaticSampler<'_> {
    fn visit(&self, ray: &Ray, t: f32, p: Vec3, c: [u32; 3], out: &mut RaySamples) -> LatticePoint {
        if self.grid.is_occupied_index(self.grid.index(c)) {
            out.samples.push(RaySample::plain(t, p, ray.dir));
            LatticePoint::Sampled
        } else {
            LatticePoint::EmptyCell
        }
    }
}

/// A range with NaN bounds opened (−∞ below, +∞ above).
pub fn open_range(a: f32, b: f32) -> (f32, f32) {
    (if a.is_nan() { f32::NEG_INFINITY } else { a }, if b.is_nan() { f32::INFINITY } else { b })
}
