//! The CPU reference renderer of a baked sheet: the grid mesh, displaced, intersected
//! per pixel.
//!
//! [`SheetMesh`] is the mesh the GPU's vertex stage draws: nodes on a [`MeshLayout`]'s
//! lines, each at the baked surface point of its material coordinates moved by the
//! displacement (forward and exact: no inverse map), two triangles per cell. [`render_baked`] casts each pixel's ray (rayon over
//! tiles, triangles binned per tile by their projected bounds), keeps the nearest hit,
//! interpolates the material coordinates by its barycentrics — the perspective-correct
//! interpolation a rasteriser does — takes one parallax step from the mesh to the baked
//! height ([`BakedSheet::parallax`]) and shades there ([`BakedSheet::shade`]).

use glam::{DMat3, DVec3};
use rayon::prelude::*;
use selvedge_core::appearance::SheetLighting;
use selvedge_core::deform::SheetDeformation;
use selvedge_core::render::RenderedView;
use selvedge_types::camera::Camera;

use crate::layout::MeshLayout;
use crate::sheet::{BakedSheet, NodeFrame, SurfacePoint};

/// Pixels per side of a binning tile.
const TILE: u32 = 16;

/// The sheet as a grid mesh of `nx` × `ny` nodes (s fastest).
#[derive(Debug, Clone, PartialEq)]
pub struct SheetMesh {
    /// Nodes along s.
    pub nx: usize,
    /// Nodes along t.
    pub ny: usize,
    /// Material coordinates (s, t) of each node.
    pub material: Vec<[f64; 2]>,
    /// World position of each node.
    pub world: Vec<DVec3>,
    /// Orientation of each node (R of F, rest and deformed normals).
    pub frames: Vec<NodeFrame>,
    /// Each node's height along the sheet normal (the layout's).
    pub heights: Vec<f64>,
}

impl SheetMesh {
    /// The mesh of `sheet` on `layout`'s lines and node heights, at rest or moved by
    /// `deformation`.
    pub fn new(sheet: &BakedSheet, layout: &MeshLayout, deformation: Option<&SheetDeformation<'_>>) -> Self {
        let (nx, ny) = layout.size();
        let material = layout.nodes();
        let (world, frames) = material
            .par_iter()
            .zip(&layout.heights)
            .map(|(&[s, t], &h)| {
                let f = deformation.map_or(DMat3::IDENTITY, |m| m.gradient_at(s, t));
                let world = match deformation {
                    Some(d) => d.world_from_material(s, t, h),
                    None => sheet.rest.world_from_material(s, t, h),
                };
                (world, sheet.frame_at(s, t, f))
            })
            .unzip();
        SheetMesh { nx, ny, material, world, frames, heights: layout.heights.clone() }
    }

    /// Triangle `k`'s node indices (two per cell, cell-major, s fastest; the order the
    /// GPU's index buffer holds).
    pub fn triangle(&self, k: usize) -> [usize; 3] {
        let cell = k / 2;
        let (i, j) = (cell % (self.nx - 1), cell / (self.nx - 1));
        let a = j * self.nx + i;
        let (b, c, d) = (a + 1, a + self.nx, a + self.nx + 1);
        if k.is_multiple_of(2) {
            [a, b, d]
        } else {
            [a, d, c]
        }
    }

    /// The surface point at barycentrics `w` of triangle `tri` seen along `dir`: material
    /// coordinates, rotation and normals interpolated from the nodes (normals and the
    /// turned direction renormalised; where no node of the triangle moved, the direction
    /// and normals are the rest ones exactly).
    pub fn point(&self, tri: usize, w: [f64; 3], dir: DVec3) -> SurfacePoint {
        let nodes = self.triangle(tri);
        let lerp2 = |f: &dyn Fn(usize) -> [f64; 2]| {
            let (a, b, c) = (f(nodes[0]), f(nodes[1]), f(nodes[2]));
            [w[0] * a[0] + w[1] * b[0] + w[2] * c[0], w[0] * a[1] + w[1] * b[1] + w[2] * c[1]]
        };
        let [s, t] = lerp2(&|n| self.material[n]);
        let fr = nodes.map(|n| self.frames[n]);
        let lerp = |f: &dyn Fn(&NodeFrame) -> DVec3| {
            (f(&fr[0]) * w[0] + f(&fr[1]) * w[1] + f(&fr[2]) * w[2]).normalize_or_zero()
        };
        let n_rest = lerp(&|f| f.n_rest);
        let moved: f64 = (0..3).map(|k| if fr[k].moved { w[k] } else { 0.0 }).sum();
        if moved <= 0.0 {
            return SurfacePoint { s, t, dir, dir_c: dir, n_rest, n_now: n_rest };
        }
        let r = fr[0].rotation * w[0] + fr[1].rotation * w[1] + fr[2].rotation * w[2];
        let dir_c = (r.transpose() * dir).normalize_or_zero();
        SurfacePoint { s, t, dir, dir_c, n_rest, n_now: lerp(&|f| f.n_now) }
    }

    /// The mesh's height at barycentrics `w` of triangle `tri`.
    pub fn height(&self, tri: usize, w: [f64; 3]) -> f64 {
        let n = self.triangle(tri);
        w[0] * self.heights[n[0]] + w[1] * self.heights[n[1]] + w[2] * self.heights[n[2]]
    }

    /// Number of triangles.
    pub fn triangles(&self) -> usize {
        2 * (self.nx - 1) * (self.ny - 1)
    }
}

/// Settings of the surface renderer.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct SurfaceOptions {
    /// The lighting to show a lit bake under; `None`: the one it was fitted under.
    pub lighting: Option<SheetLighting>,
}

/// The nearest hit of a ray on the mesh: distance and barycentrics of triangle `tri`.
#[derive(Debug, Clone, Copy)]
struct Hit {
    t: f64,
    tri: usize,
    u: f64,
    v: f64,
}

/// Möller–Trumbore: distance and barycentrics (of b and c) where the ray meets the
/// triangle, both faces, in front of the origin.
fn intersect(o: DVec3, d: DVec3, a: DVec3, b: DVec3, c: DVec3) -> Option<(f64, f64, f64)> {
    let (e1, e2) = (b - a, c - a);
    let p = d.cross(e2);
    let det = e1.dot(p);
    if det.abs() < 1e-18 {
        return None;
    }
    let inv = 1.0 / det;
    let s = o - a;
    let u = s.dot(p) * inv;
    if !(0.0..=1.0).contains(&u) {
        return None;
    }
    let q = s.cross(e1);
    let v = d.dot(q) * inv;
    if v < 0.0 || u + v > 1.0 {
        return None;
    }
    let t = e2.dot(q) * inv;
    (t > 0.0).then_some((t, u, v))
}

/// Renders `sheet` as `camera` sees it, at rest or deformed, on the CPU: straight-alpha
/// RGBA and the hit distance per pixel (0 where the ray misses the sheet). The mesh is
/// laid out for the sheet and the deformation's field ([`MeshLayout::for_sheet`]); a
/// caller drawing many views builds it once and calls [`render_mesh`].
pub fn render_baked(
    sheet: &BakedSheet,
    camera: &Camera,
    deformation: Option<&SheetDeformation<'_>>,
    opts: &SurfaceOptions,
) -> RenderedView {
    let field = deformation.map(|d| [d.displacement().nx(), d.displacement().ny()]);
    let mesh = SheetMesh::new(sheet, &MeshLayout::for_sheet(sheet, field), deformation);
    render_mesh(sheet, &mesh, camera, opts)
}

/// [`render_baked`] with the mesh already built (a station reuses it across views): the
/// mesh carries the deformation (its nodes' positions and frames).
pub fn render_mesh(sheet: &BakedSheet, mesh: &SheetMesh, camera: &Camera, opts: &SurfaceOptions) -> RenderedView {
    let (w, h) = (camera.width, camera.height);
    let (tx, ty) = (w.div_ceil(TILE) as usize, h.div_ceil(TILE) as usize);
    let mut bins: Vec<Vec<u32>> = vec![Vec::new(); tx * ty];
    // Each triangle's projected bounds, pixels.
    let mut bounds: Vec<[f32; 4]> = vec![[0.0; 4]; mesh.triangles()];
    if let Some(proj) = camera.projection() {
        let px: Vec<Option<[f32; 2]>> = mesh.world.iter().map(|x| proj.project(x.as_vec3()).map(|p| p.0)).collect();
        for (k, bound) in bounds.iter_mut().enumerate() {
            // A triangle crossing the camera plane is left out (a station's camera looks
            // at the sheet from a distance).
            let Some(p) = mesh.triangle(k).iter().map(|&n| px[n]).collect::<Option<Vec<_>>>() else { continue };
            let lo = |c: usize| p.iter().map(|q| q[c]).fold(f32::INFINITY, f32::min);
            let hi = |c: usize| p.iter().map(|q| q[c]).fold(f32::NEG_INFINITY, f32::max);
            // Padded by a pixel: the f32 projection and the f64 intersection may disagree
            // on a pixel centre at an edge.
            let b = [lo(0) - 1.0, lo(1) - 1.0, hi(0) + 1.0, hi(1) + 1.0];
            if b[2] < 0.0 || b[3] < 0.0 || b[0] > w as f32 || b[1] > h as f32 {
                continue;
            }
            *bound = b;
            let tile = |v: f32, n: usize| ((v.max(0.0) as u32 / TILE) as usize).min(n - 1);
            for j in tile(b[1], ty)..=tile(b[3], ty) {
                for i in tile(b[0], tx)..=tile(b[2], tx) {
                    bins[j * tx + i].push(k as u32);
                }
            }
        }
    }
    let shading = sheet.reshading(opts.lighting);
    let tiles: Vec<(usize, Vec<[f32; 4]>, Vec<f32>)> = bins
        .par_iter()
        .enumerate()
        .map(|(b, tris)| {
            let (bi, bj) = ((b % tx) as u32, (b / tx) as u32);
            let (i0, j0) = (bi * TILE, bj * TILE);
            let (i1, j1) = (((bi + 1) * TILE).min(w), ((bj + 1) * TILE).min(h));
            let tw = (i1 - i0) as usize;
            let n = tw * (j1 - j0) as usize;
            let dirs: Vec<DVec3> = (0..n)
                .map(|p| {
                    camera.pixel_ray(i0 + (p % tw) as u32, j0 + (p / tw) as u32).dir.as_dvec3().normalize_or_zero()
                })
                .collect();
            let origin = camera.position().as_dvec3();
            let mut best: Vec<Option<Hit>> = vec![None; n];
            for &k in tris {
                let bound = bounds[k as usize];
                // Pixel centres i + ½ inside the bounds, within this tile.
                let (xa, xb) = (
                    ((bound[0] - 0.5).ceil().max(i0 as f32)) as u32,
                    ((bound[2] - 0.5).floor().min((i1 - 1) as f32)) as i64,
                );
                let (ya, yb) = (
                    ((bound[1] - 0.5).ceil().max(j0 as f32)) as u32,
                    ((bound[3] - 0.5).floor().min((j1 - 1) as f32)) as i64,
                );
                let [a, bb, c] = mesh.triangle(k as usize).map(|v| mesh.world[v]);
                for j in ya as i64..=yb {
                    for i in xa as i64..=xb {
                        let p = (j as usize - j0 as usize) * tw + (i as usize - i0 as usize);
                        if let Some((t, u, v)) = intersect(origin, dirs[p], a, bb, c) {
                            if best[p].is_none_or(|h| t < h.t) {
                                best[p] = Some(Hit { t, tri: k as usize, u, v });
                            }
                        }
                    }
                }
            }
            let mut rgba = Vec::with_capacity(n);
            let mut depth = Vec::with_capacity(n);
            for (p, hit) in best.iter().enumerate() {
                let (px, dist) = match hit {
                    Some(hit) => {
                        let w = [1.0 - hit.u - hit.v, hit.u, hit.v];
                        let point = mesh.point(hit.tri, w, dirs[p]);
                        let point = sheet.parallax(point, mesh.height(hit.tri, w));
                        (sheet.shade(&point, shading.as_ref()), hit.t as f32)
                    }
                    None => ([0.0; 4], 0.0),
                };
                rgba.push(px);
                depth.push(dist);
            }
            (b, rgba, depth)
        })
        .collect();
    let mut view = RenderedView {
        width: w,
        height: h,
        rgba: vec![0.0; 4 * (w * h) as usize],
        depth: vec![0.0; (w * h) as usize],
        density_samples: 0,
        colour_samples: 0,
        coarse_samples: 0,
    };
    for (b, rgba, depth) in tiles {
        let (bi, bj) = ((b % tx) as u32, (b / tx) as u32);
        let mut k = 0;
        for j in bj * TILE..((bj + 1) * TILE).min(h) {
            for i in bi * TILE..((bi + 1) * TILE).min(w) {
                let p = (j * w + i) as usize;
                view.rgba[4 * p..4 * p + 4].copy_from_slice(&rgba[k]);
                view.depth[p] = depth[k];
                k += 1;
            }
        }
    }
    view
}
