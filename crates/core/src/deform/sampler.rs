//! Ray marching through a deformed scene with the canonical occupancy grid.
//!
//! Rays march in world space on the same fixed lattice as [`crate::sampler::march`]. The
//! grid's cells that may meet the deformed band or the rest band (conservatively, from
//! [`SheetDeformation::cover_bands`]) are marked once per deformation. Outside marked
//! cells the map is the identity, so the canonical occupancy applies as it is: occupied
//! cells are sampled, empty ones skipped in one jump. Inside marked cells every lattice
//! point is mapped: fabric points are kept where the canonical occupancy at their
//! canonical point is set (with their deformation gradient, so the colour pass can turn
//! the view direction by Rᵀ; see [`canonical_dir`]), vacated points are dropped (empty),
//! and static points are tested at themselves. So skipping stays exact under deformation:
//! a sample is dropped only where its canonical point is in an empty cell.

use glam::{DMat3, DVec3, Vec3};

use super::canonical_map::{SampleMap, SheetDeformation};
use super::polar::polar_decomposition;
use crate::occupancy::OccupancyGrid;
use crate::sampler::{open_range, walk_lattice_within, LatticePoint, MarchParams, RaySample, RaySamples, Sampler};
use selvedge_types::camera::Ray;

/// The view direction the colour network sees for `sample`: Rᵀ·dir with R the polar
/// rotation of its deformation gradient, or `dir` itself (bit for bit) without one.
pub fn canonical_dir(sample: &RaySample, gradients: &[DMat3]) -> Vec3 {
    match gradients.get(sample.gradient as usize).filter(|f| **f != DMat3::IDENTITY) {
        Some(&f) => match polar_decomposition(f) {
            Some(p) => (p.rotation.transpose() * sample.dir.as_dvec3()).as_vec3(),
            None => sample.dir,
        },
        None => sample.dir,
    }
}

/// Counts of how the samples in marked cells were mapped.
#[derive(Debug, Clone, Copy, PartialEq, Default, serde::Serialize)]
pub struct MapStats {
    /// Lattice points that went through the map.
    pub mapped: u64,
    /// ... of which on the moving fabric band.
    pub fabric: u64,
    /// ... of which in the vacated rest band (empty).
    pub vacated: u64,
    /// ... of which outside both bands (identity).
    pub static_points: u64,
    /// ... of which unresolved (in-plane solve above tolerance; treated as empty).
    pub unresolved: u64,
    /// Largest in-plane residual of a fabric point, metres.
    pub max_residual_m: f64,
    /// Most solve iterations of a fabric point.
    pub max_iterations: u32,
}

impl MapStats {
    /// Adds another tally into this one.
    pub fn merge(&mut self, o: &MapStats) {
        self.mapped += o.mapped;
        self.fabric += o.fabric;
        self.vacated += o.vacated;
        self.static_points += o.static_points;
        self.unresolved += o.unresolved;
        self.max_residual_m = self.max_residual_m.max(o.max_residual_m);
        self.max_iterations = self.max_iterations.max(o.max_iterations);
    }
}

/// A deformation prepared for marching against one canonical occupancy grid.
#[derive(Debug, Clone)]
pub struct DeformedSampler<'a> {
    map: &'a SheetDeformation<'a>,
    grid: &'a OccupancyGrid,
    mask: Vec<u64>,
    marked: usize,
    every_fabric_sample: bool,
}

impl<'a> DeformedSampler<'a> {
    /// Marks the cells of `grid` that may meet either band of `map`.
    pub fn new(map: &'a SheetDeformation<'a>, grid: &'a OccupancyGrid) -> Self {
        let n = grid.len();
        let mut mask = vec![0u64; n.div_ceil(64)];
        let cell = f64::from(grid.cell_size());
        let lo = grid.aabb().min.as_dvec3();
        let res = grid.resolution();
        // Slack for the f32 rounding of sample points and of their cell lookups.
        let extent = f64::from(grid.aabb().size().max_element());
        let pad = 1e-3 * cell + 1e-6 * (lo.abs().max_element() + extent);
        map.cover_bands(0.5 * cell, |bmin, bmax| {
            let a = ((bmin - DVec3::splat(pad) - lo) / cell).floor();
            let b = ((bmax + DVec3::splat(pad) - lo) / cell).floor();
            let mut from = [0u32; 3];
            let mut to = [0u32; 3];
            for k in 0..3 {
                let top = f64::from(res[k]) - 1.0;
                if !(b[k] >= 0.0 && a[k] <= top) {
                    return;
                }
                from[k] = a[k].max(0.0) as u32;
                to[k] = b[k].min(top) as u32;
            }
            for z in from[2]..=to[2] {
                for y in from[1]..=to[1] {
                    for x in from[0]..=to[0] {
                        let i = grid.index([x, y, z]);
                        mask[i >> 6] |= 1u64 << (i & 63);
                    }
                }
            }
        });
        let marked = mask.iter().map(|w| w.count_ones() as usize).sum();
        DeformedSampler { map, grid, mask, marked, every_fabric_sample: false }
    }

    /// The same sampler giving every fabric sample its deformation gradient and rest
    /// normal, also where F = I: what a relit view needs (every point of the sheet is
    /// shaded anew, not only the moved ones).
    pub fn with_every_normal(mut self) -> Self {
        self.every_fabric_sample = true;
        self
    }

    /// The deformation.
    pub fn map(&self) -> &'a SheetDeformation<'a> {
        self.map
    }

    /// The canonical occupancy grid.
    pub fn grid(&self) -> &'a OccupancyGrid {
        self.grid
    }

    /// Number of cells whose samples go through the map.
    pub fn marked_cells(&self) -> usize {
        self.marked
    }

    /// The marked cells as bits, in the occupancy grid's layout (bit i % 64 of word
    /// i / 64 is cell i): what the GPU renderer uploads.
    pub fn marked_words(&self) -> &[u64] {
        &self.mask
    }

    /// Whether cell index `i` may meet a band.
    #[inline(always)]
    pub fn is_marked(&self, i: usize) -> bool {
        (self.mask[i >> 6] >> (i & 63)) & 1 == 1
    }

    /// Appends the samples of `ray` to `out` (lattice t = (k + jitter)·step as in
    /// [`crate::sampler::march`]), the deformation gradients they refer to to
    /// `gradients` and the rest normals at their material points to `rest_normals` (same
    /// indices); returns how many samples were added.
    #[allow(clippy::too_many_arguments)]
    pub fn march(
        &self,
        ray: &Ray,
        params: MarchParams,
        jitter: f32,
        out: &mut Vec<RaySample>,
        gradients: &mut Vec<DMat3>,
        rest_normals: &mut Vec<DVec3>,
        stats: &mut MapStats,
    ) -> usize {
        let all = (f32::NEG_INFINITY, f32::INFINITY);
        self.march_within(ray, params, jitter, all, out, gradients, rest_normals, stats)
    }

    /// [`DeformedSampler::march`] over the lattice points with a ≤ t ≤ b only, walked
    /// from `a` ([`walk_lattice_within`]).
    #[allow(clippy::too_many_arguments)]
    pub fn march_within(
        &self,
        ray: &Ray,
        params: MarchParams,
        jitter: f32,
        range: (f32, f32),
        out: &mut Vec<RaySample>,
        gradients: &mut Vec<DMat3>,
        rest_normals: &mut Vec<DVec3>,
        stats: &mut MapStats,
    ) -> usize {
        let grid = self.grid;
        walk_lattice_within(ray, grid, params, jitter, range, |t, p, c| {
            let i = grid.index(c);
            if !self.is_marked(i) {
                if grid.is_occupied_index(i) {
                    out.push(RaySample::plain(t, p, ray.dir));
                    return LatticePoint::Sampled;
                }
                return LatticePoint::EmptyCell;
            }
            stats.mapped += 1;
            let before = out.len();
            match self.map.map_point(p.as_dvec3()) {
                SampleMap::Fabric(f) => {
                    stats.fabric += 1;
                    stats.max_residual_m = stats.max_residual_m.max(f.residual_m);
                    stats.max_iterations = stats.max_iterations.max(f.iterations);
                    let x = p - f.displacement_world.as_vec3();
                    if grid.is_occupied(x) {
                        let mut smp = RaySample::plain(t, x, ray.dir);
                        if f.gradient != DMat3::IDENTITY || self.every_fabric_sample {
                            smp.gradient = gradients.len() as u32;
                            gradients.push(f.gradient);
                            rest_normals.push(self.map.rest().normal_at(f.material[0], f.material[1]));
                        }
                        out.push(smp);
                    }
                }
                SampleMap::Vacated => stats.vacated += 1,
                SampleMap::Static => {
                    stats.static_points += 1;
                    if grid.is_occupied_index(i) {
                        out.push(RaySample::plain(t, p, ray.dir));
                    }
                }
                SampleMap::Unresolved => stats.unresolved += 1,
            }
            if out.len() > before {
                LatticePoint::Sampled
            } else {
                LatticePoint::Passed
            }
        })
    }
}

impl Sampler for DeformedSampler<'_> {
    fn sample(&self, ray: &Ray, params: MarchParams, range: Option<(f32, f32)>, out: &mut RaySamples) {
        let start = out.samples.len();
        self.march(ray, params, 0.5, &mut out.samples, &mut out.gradients, &mut out.rest_normals, &mut out.stats);
        if let Some((a, b)) = range {
            // The deformed walk has no range of its own: keep the in-range samples (their
            // gradient indices stay valid; unused gradients are harmless).
            let (a, b) = open_range(a, b);
            let mut k = start;
            for i in start..out.samples.len() {
                let t = out.samples[i].t;
                if t >= a && t <= b {
                    out.samples[k] = out.samples[i];
                    k += 1;
                }
            }
            out.samples.truncate(k);
        }
    }

    fn sample_within(&self, ray: &Ray, params: MarchParams, range: (f32, f32), out: &mut RaySamples) {
        let range = open_range(range.0, range.1);
        let o = out;
        self.march_within(ray, params, 0.5, range, &mut o.samples, &mut o.gradients, &mut o.rest_normals, &mut o.stats);
    }
}
