//! The sheet's surface and an exact ray tracer for it.
//!
//! The smooth surface is X(s, t) = origin + (s + u_s)·s_axis + (t + u_t)·t_axis + u_n·n,
//! where u = rest offset + optional deformation (both in the sheet frame; the deformation
//! is a [`DisplacementField`], bilinear between its nodes as DESIGN §8 says). For ray
//! casting it is tessellated into a regular grid of quads (two triangles each) and the
//! triangles are intersected exactly (Möller–Trumbore, in f64) through an implicit
//! quadtree of bounding boxes over the grid cells. The hit's material coordinates come
//! from the barycentric coordinates (exact, since (s, t) is linear over each triangle);
//! its shading normal is the smooth surface's analytic normal at those coordinates.

use glam::DVec3;
use rayon::prelude::*;
use selvedge_types::camera::{Aabb, Ray};
use selvedge_types::scene::{DisplacementField, FieldSample, SheetSpec};

use crate::folds::Folds;
use crate::SynthError;

/// Quads per side of a quadtree leaf.
const LEAF: usize = 2;
/// Barycentric slack so that rays through shared edges never fall between triangles.
const BARY_EPS: f64 = 1e-9;
/// Most quads along one side of the tessellation.
const MAX_CELLS: usize = 1 << 14;

/// The rest shape of the sheet (its offset from the flat rectangle, sheet frame).
#[derive(Debug, Clone, PartialEq)]
pub enum RestShape {
    /// The flat rectangle.
    Flat,
    /// Analytic folds (the synthetic tapestry).
    Folds(Folds),
    /// A sampled offset, e.g. a scene's `rest_offset` CSV (bilinear between nodes).
    Field(DisplacementField),
}

impl RestShape {
    /// The offset and its derivatives at (s, t).
    pub fn sample(&self, s: f64, t: f64) -> FieldSample {
        match self {
            RestShape::Flat => FieldSample { value: [0.0; 3], d_ds: [0.0; 3], d_dt: [0.0; 3] },
            RestShape::Folds(f) => f.sample(s, t),
            RestShape::Field(f) => f.sample_with_gradient(s, t),
        }
    }
}

/// Where a ray meets the sheet.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Hit {
    /// Distance along the (unit) ray direction.
    pub distance: f64,
    /// World position of the hit (on the tessellated surface).
    pub position: DVec3,
    /// Material coordinate s of the hit.
    pub s: f64,
    /// Material coordinate t of the hit.
    pub t: f64,
    /// Unit normal of the smooth surface at (s, t), on the front side (∂X/∂s × ∂X/∂t,
    /// which is +n for the flat sheet).
    pub normal: DVec3,
    /// Whether the ray arrived from the front (+n) side.
    pub front: bool,
}

/// The (possibly deformed) sheet surface, tessellated and ready to trace.
#[derive(Debug, Clone)]
pub struct SheetSurface {
    sheet: SheetSpec,
    n: DVec3,
    rest: RestShape,
    displacement: Option<DisplacementField>,
    cells: [usize; 2],
    verts: Vec<DVec3>,
    tree: QuadTree,
}

impl SheetSurface {
    /// Tessellates the sheet with `cells_s` × `cells_t` quads. `displacement`, when
    /// given, must span the sheet's width and height.
    pub fn new(
        sheet: &SheetSpec,
        rest: RestShape,
        displacement: Option<DisplacementField>,
        cells_s: usize,
        cells_t: usize,
    ) -> Result<Self, SynthError> {
        for (name, c) in [("cells_s", cells_s), ("cells_t", cells_t)] {
            if c == 0 || c > MAX_CELLS {
                return Err(SynthError::option(name, format!("must be in 1..={MAX_CELLS} (found {c})")));
            }
        }
        if let Some(d) = &displacement {
            d.check_extent(sheet.width_m, sheet.height_m, "displacement field")?;
        }
        if let RestShape::Field(f) = &rest {
            f.check_extent(sheet.width_m, sheet.height_m, "rest offset")?;
        }
        let mut surface = SheetSurface {
            sheet: sheet.clone(),
            n: DVec3::from_array(sheet.normal()),
            rest,
            displacement,
            cells: [cells_s, cells_t],
            verts: Vec::new(),
            tree: QuadTree::default(),
        };
        let row = cells_s + 1;
        let mut verts = vec![DVec3::ZERO; row * (cells_t + 1)];
        verts.par_chunks_mut(row).enumerate().for_each(|(j, out)| {
            let t = surface.node_t(j);
            for (i, v) in out.iter_mut().enumerate() {
                *v = surface.position(surface.node_s(i), t);
            }
        });
        surface.verts = verts;
        surface.tree = QuadTree::build(&surface.verts, cells_s, cells_t);
        Ok(surface)
    }

    /// Like [`SheetSurface::new`], with square-ish quads no larger than `max_cell_m`.
    pub fn with_max_cell(
        sheet: &SheetSpec,
        rest: RestShape,
        displacement: Option<DisplacementField>,
        max_cell_m: f64,
    ) -> Result<Self, SynthError> {
        if !(max_cell_m.is_finite() && max_cell_m > 0.0) {
            return Err(SynthError::option("max_cell_m", format!("must be positive (found {max_cell_m})")));
        }
        let cs = (sheet.width_m / max_cell_m).ceil().min(MAX_CELLS as f64) as usize;
        let ct = (sheet.height_m / max_cell_m).ceil().min(MAX_CELLS as f64) as usize;
        Self::new(sheet, rest, displacement, cs.max(1), ct.max(1))
    }

    /// The sheet geometry this surface was built from.
    pub fn sheet(&self) -> &SheetSpec {
        &self.sheet
    }

    /// The rest shape.
    pub fn rest(&self) -> &RestShape {
        &self.rest
    }

    /// The deformation, if any.
    pub fn displacement(&self) -> Option<&DisplacementField> {
        self.displacement.as_ref()
    }

    /// Quads along s and t.
    pub fn cells(&self) -> [usize; 2] {
        self.cells
    }

    fn node_s(&self, i: usize) -> f64 {
        grid_coord(i, self.cells[0], self.sheet.width_m)
    }

    fn node_t(&self, j: usize) -> f64 {
        grid_coord(j, self.cells[1], self.sheet.height_m)
    }

    /// Total sheet-frame displacement (rest offset + deformation) and its derivatives.
    pub fn offset(&self, s: f64, t: f64) -> FieldSample {
        let mut u = self.rest.sample(s, t);
        if let Some(d) = &self.displacement {
            let v = d.sample_with_gradient(s, t);
            for c in 0..3 {
                u.value[c] += v.value[c];
                u.d_ds[c] += v.d_ds[c];
                u.d_dt[c] += v.d_dt[c];
            }
        }
        u
    }

    /// World position of material point (s, t) on the smooth surface.
    pub fn position(&self, s: f64, t: f64) -> DVec3 {
        DVec3::from_array(self.sheet.world_point(s, t, self.offset(s, t).value))
    }

    /// Unit front-side normal ∂X/∂s × ∂X/∂t of the smooth surface at (s, t).
    pub fn normal(&self, s: f64, t: f64) -> DVec3 {
        let u = self.offset(s, t);
        let (sa, ta, n) = (DVec3::from_array(self.sheet.s_axis), DVec3::from_array(self.sheet.t_axis), self.n);
        let xs = sa * (1.0 + u.d_ds[0]) + ta * u.d_ds[1] + n * u.d_ds[2];
        let xt = sa * u.d_dt[0] + ta * (1.0 + u.d_dt[1]) + n * u.d_dt[2];
        let c = xs.cross(xt);
        let l = c.length();
        if l > 0.0 {
            c / l
        } else {
            c
        }
    }

    /// A box containing the tessellated surface.
    pub fn bounds(&self) -> Aabb {
        let b = self.tree.root();
        Aabb::new(glam::Vec3::new(b[0], b[1], b[2]), glam::Vec3::new(b[3], b[4], b[5]))
    }

    /// Largest distance between the tessellation and the smooth surface, probed at every
    /// triangle's centroid and every quad's diagonal midpoint (where linear interpolation
    /// of a smooth surface deviates most).
    pub fn max_mesh_deviation(&self) -> f64 {
        let [cs, ct] = self.cells;
        (0..ct)
            .into_par_iter()
            .map(|j| {
                let mut worst = 0.0f64;
                let (t0, t1) = (self.node_t(j), self.node_t(j + 1));
                for i in 0..cs {
                    let (s0, s1) = (self.node_s(i), self.node_s(i + 1));
                    let [v00, v10, v01, v11] = self.quad(i, j);
                    let probes = [
                        ((2.0 * s1 + s0) / 3.0, (2.0 * t0 + t1) / 3.0, (v00 + v10 + v11) / 3.0),
                        ((2.0 * s0 + s1) / 3.0, (2.0 * t1 + t0) / 3.0, (v00 + v11 + v01) / 3.0),
                        (0.5 * (s0 + s1), 0.5 * (t0 + t1), v00 + (v11 - v00) * 0.5),
                    ];
                    for (s, t, m) in probes {
                        worst = worst.max((self.position(s, t) - m).length());
                    }
                }
                worst
            })
            .reduce(|| 0.0, f64::max)
    }

    #[inline]
    fn quad(&self, i: usize, j: usize) -> [DVec3; 4] {
        let row = self.cells[0] + 1;
        let k = j * row + i;
        [self.verts[k], self.verts[k + 1], self.verts[k + row], self.verts[k + row + 1]]
    }

    /// The nearest intersection of `ray` with the sheet (either side), if any.
    pub fn trace(&self, ray: &Ray) -> Option<Hit> {
        let (o, d) = (ray.origin.as_dvec3(), ray.dir.as_dvec3());
        let inv = [1.0 / ray.dir.x, 1.0 / ray.dir.y, 1.0 / ray.dir.z];
        let org = [ray.origin.x, ray.origin.y, ray.origin.z];
        let tree = &self.tree;
        let top = tree.levels.len() - 1;
        let mut stack = [(0u8, 0u32, 0u32, 0.0f32); 96];
        let mut sp = 0usize;
        if let Some(tn) = box_entry(tree.root(), org, inv, f32::INFINITY) {
            stack[0] = (top as u8, 0, 0, tn);
            sp = 1;
        }
        let mut best: Option<(f64, f64, f64, bool, usize, usize, bool)> = None; // t, u, v, tri B, i, j, front
        let mut best_t = f64::INFINITY;
        while sp > 0 {
            sp -= 1;
            let (level, x, y, tn) = stack[sp];
            if f64::from(tn) > best_t {
                continue;
            }
            let (x, y) = (x as usize, y as usize);
            if level == 0 {
                let i_end = ((x + 1) * LEAF).min(self.cells[0]);
                let j_end = ((y + 1) * LEAF).min(self.cells[1]);
                for j in y * LEAF..j_end {
                    for i in x * LEAF..i_end {
                        let [v00, v10, v01, v11] = self.quad(i, j);
                        if let Some((t, u, v, front)) = intersect_triangle(o, d, v00, v10, v11, best_t) {
                            best_t = t;
                            best = Some((t, u, v, false, i, j, front));
                        }
                        if let Some((t, u, v, front)) = intersect_triangle(o, d, v00, v11, v01, best_t) {
                            best_t = t;
                            best = Some((t, u, v, true, i, j, front));
                        }
                    }
                }
                continue;
            }
            let child = &tree.levels[level as usize - 1];
            let limit = best_t.min(f64::from(f32::MAX)) as f32;
            let mut kids = [(0u32, 0u32, f32::INFINITY); 4];
            let mut nk = 0;
            for (cx, cy) in [(2 * x, 2 * y), (2 * x + 1, 2 * y), (2 * x, 2 * y + 1), (2 * x + 1, 2 * y + 1)] {
                if cx < child.nx && cy < child.ny {
                    if let Some(t) = box_entry(&child.boxes[cy * child.nx + cx], org, inv, limit) {
                        kids[nk] = (cx as u32, cy as u32, t);
                        nk += 1;
                    }
                }
            }
            // Push the farthest first so the nearest child is traced first.
            kids[..nk].sort_unstable_by(|a, b| b.2.total_cmp(&a.2));
            for &(cx, cy, t) in &kids[..nk] {
                stack[sp] = (level - 1, cx, cy, t);
                sp += 1;
            }
        }
        let (t, u, v, tri_b, i, j, front) = best?;
        let (u, v) = (u.clamp(0.0, 1.0), v.clamp(0.0, 1.0));
        let (s0, s1) = (self.node_s(i), self.node_s(i + 1));
        let (t0, t1) = (self.node_t(j), self.node_t(j + 1));
        let (fs, ft) = if tri_b { (u, u + v) } else { (u + v, v) };
        let s = (s0 + fs.min(1.0) * (s1 - s0)).clamp(s0, s1);
        let tt = (t0 + ft.min(1.0) * (t1 - t0)).clamp(t0, t1);
        Some(Hit { distance: t, position: o + d * t, s, t: tt, normal: self.normal(s, tt), front })
    }
}

/// Bounding boxes of the grid cells, level by level (level 0: leaves of LEAF×LEAF quads;
/// each level above halves the resolution; the last level is the 1×1 root).
#[derive(Debug, Clone, Default)]
struct QuadTree {
    levels: Vec<Level>,
}

#[derive(Debug, Clone, Default)]
struct Level {
    nx: usize,
    ny: usize,
    /// [min x, min y, min z, max x, max y, max z], padded outwards to cover f32 rounding.
    boxes: Vec<[f32; 6]>,
}

impl QuadTree {
    fn build(verts: &[DVec3], cells_s: usize, cells_t: usize) -> Self {
        let row = cells_s + 1;
        let (nx, ny) = (cells_s.div_ceil(LEAF), cells_t.div_ceil(LEAF));
        let mut leaves = vec![[0.0f32; 6]; nx * ny];
        leaves.par_chunks_mut(nx).enumerate().for_each(|(ly, out)| {
            for (lx, b) in out.iter_mut().enumerate() {
                let mut lo = [f64::INFINITY; 3];
                let mut hi = [f64::NEG_INFINITY; 3];
                for j in ly * LEAF..=((ly + 1) * LEAF).min(cells_t) {
                    for i in lx * LEAF..=((lx + 1) * LEAF).min(cells_s) {
                        let v = verts[j * row + i];
                        for k in 0..3 {
                            lo[k] = lo[k].min(v[k]);
                            hi[k] = hi[k].max(v[k]);
                        }
                    }
                }
                for k in 0..3 {
                    let pad = 1e-6 + 1e-6 * lo[k].abs().max(hi[k].abs());
                    b[k] = (lo[k] - pad) as f32;
                    b[k + 3] = (hi[k] + pad) as f32;
                }
            }
        });
        let mut levels = vec![Level { nx, ny, boxes: leaves }];
        while levels.last().is_some_and(|l| l.nx > 1 || l.ny > 1) {
            let Some(prev) = levels.last() else { break };
            let (px, py) = (prev.nx, prev.ny);
            let (nx, ny) = (px.div_ceil(2), py.div_ceil(2));
            let mut boxes = vec![
                [
                    f32::INFINITY,
                    f32::INFINITY,
                    f32::INFINITY,
                    f32::NEG_INFINITY,
                    f32::NEG_INFINITY,
                    f32::NEG_INFINITY
                ];
                nx * ny
            ];
            for y in 0..py {
                for x in 0..px {
                    let c = prev.boxes[y * px + x];
                    let b = &mut boxes[(y / 2) * nx + x / 2];
                    for k in 0..3 {
                        b[k] = b[k].min(c[k]);
                        b[k + 3] = b[k + 3].max(c[k + 3]);
                    }
                }
            }
            levels.push(Level { nx, ny, boxes });
        }
        QuadTree { levels }
    }

    fn root(&self) -> &[f32; 6] {
        &self.levels[self.levels.len() - 1].boxes[0]
    }
}

/// Entry distance of a ray into a box (clipped to ≥ 0), if it enters before `limit`.
#[inline(always)]
fn box_entry(b: &[f32; 6], o: [f32; 3], inv: [f32; 3], limit: f32) -> Option<f32> {
    let mut t0 = 0.0f32;
    let mut t1 = limit;
    for k in 0..3 {
        let ta = (b[k] - o[k]) * inv[k];
        let tb = (b[k + 3] - o[k]) * inv[k];
        // min/max ignore NaN (0 · ∞ for a ray on a slab plane), keeping the other bound.
        t0 = t0.max(ta.min(tb));
        t1 = t1.min(ta.max(tb));
    }
    (t0 <= t1).then_some(t0)
}

/// Möller–Trumbore: distance, barycentrics (of v1, v2) and whether the ray hit the side
/// the winding's normal (v1 − v0) × (v2 − v0) faces, for hits nearer than `t_max`.
#[inline(always)]
fn intersect_triangle(
    o: DVec3,
    d: DVec3,
    v0: DVec3,
    v1: DVec3,
    v2: DVec3,
    t_max: f64,
) -> Option<(f64, f64, f64, bool)> {
    let e1 = v1 - v0;
    let e2 = v2 - v0;
    let p = d.cross(e2);
    let det = e1.dot(p);
    if det == 0.0 || !det.is_finite() {
        return None;
    }
    let inv = 1.0 / det;
    let tv = o - v0;
    let u = tv.dot(p) * inv;
    if !(-BARY_EPS..=1.0 + BARY_EPS).contains(&u) {
        return None;
    }
    let q = tv.cross(e1);
    let v = d.dot(q) * inv;
    if v < -BARY_EPS || u + v > 1.0 + BARY_EPS {
        return None;
    }
    let t = e2.dot(q) * inv;
    // det > 0 ⇔ d · (e1 × e2) < 0: the ray travels against the winding normal.
    (t > 0.0 && t < t_max).then_some((t, u, v, det > 0.0))
}

fn grid_coord(i: usize, cells: usize, extent: f64) -> f64 {
    if i >= cells {
        extent
    } else {
        extent * i as f64 / cells as f64
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::Vec3;

    fn sheet() -> SheetSpec {
        SheetSpec { rest_offset: None, ..crate::dataset::tapestry_scene().sheet }
    }

    fn down(x: f32, y: f32) -> Ray {
        Ray { origin: Vec3::new(x, y, 2.0), dir: Vec3::new(0.0, 0.0, -1.0) }
    }

    #[test]
    fn flat_sheet_hits_and_misses() {
        let surf = SheetSurface::new(&sheet(), RestShape::Flat, None, 37, 53).unwrap_or_else(|e| panic!("{e}"));
        let h = surf.trace(&down(0.1, -0.3)).unwrap_or_else(|| panic!("must hit"));
        assert!((h.distance - 2.0).abs() < 1e-9);
        assert!((h.s - 0.6).abs() < 1e-6 && (h.t - 0.4).abs() < 1e-6, "{h:?}");
        assert!(h.front);
        assert_eq!(h.normal, DVec3::Z);
        assert!(surf.trace(&down(0.6, 0.0)).is_none());
        assert!(surf.trace(&Ray { origin: Vec3::new(0.0, 0.0, 2.0), dir: Vec3::Z }).is_none());
        let back = surf.trace(&Ray { origin: Vec3::new(0.2, 0.1, -1.0), dir: Vec3::Z });
        assert_eq!(back.map(|h| h.front), Some(false));
        // Through a vertex and along a shared edge: no cracks.
        for k in 0..=37 {
            let x = -0.5 + k as f32 / 37.0 * 1.0;
            let x = x.clamp(-0.4999, 0.4999);
            assert!(surf.trace(&down(x, 0.123)).is_some(), "x {x}");
        }
    }

    #[test]
    fn oblique_rays_hit_the_folded_surface_exactly() {
        let folds = Folds::from_seed(5, 1.0, 1.4);
        let surf = SheetSurface::with_max_cell(&sheet(), RestShape::Folds(folds), None, 0.004)
            .unwrap_or_else(|e| panic!("{e}"));
        let dev = surf.max_mesh_deviation();
        assert!(dev < 1e-4, "mesh deviation {dev}");
        let eye = Vec3::new(0.7, 0.4, 1.8);
        for k in 0..200 {
            let (s, t) = (0.05 + 0.9 * ((k as f64 * 0.618) % 1.0), 0.05 + 1.3 * ((k as f64 * 0.755) % 1.0));
            let p = surf.position(s, t);
            let target = Vec3::new(p[0] as f32, p[1] as f32, p[2] as f32);
            let ray = Ray { origin: eye, dir: (target - eye).normalize() };
            let h = surf.trace(&ray).unwrap_or_else(|| panic!("must hit at ({s},{t})"));
            // Either this point or a nearer fold; the smooth point at the hit's (s, t) lies
            // within the mesh tolerance of the hit position.
            let q = surf.position(h.s, h.t);
            assert!((q - h.position).length() < 1e-4 + 1e-6, "{k}: {h:?}");
            if (h.s - s).abs() < 1e-3 {
                assert!((h.t - t).abs() < 1e-3);
            }
        }
    }

    #[test]
    fn rejects_bad_cells_and_mismatched_fields() {
        assert!(SheetSurface::new(&sheet(), RestShape::Flat, None, 0, 4).is_err());
        let f = DisplacementField::zeros(3, 3, 2.0, 1.4).unwrap_or_else(|e| panic!("{e}"));
        let e = SheetSurface::new(&sheet(), RestShape::Flat, Some(f), 4, 4).err().map(|e| e.to_string());
        assert!(e.unwrap_or_default().contains("displacement field"));
    }
}
