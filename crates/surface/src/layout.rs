//! Where the surface mesh's node lines lie: as few as the sheet's relief allows, plus the
//! lines of the displacement field it will carry.
//!
//! A rasteriser pays per triangle (on a software adapter a triangle of two pixels still
//! shades whole blocks of them), and a hanging textile's relief is smooth: gentle folds
//! across the width, slow change down the height. So the mesh is a tensor grid whose
//! lines along each axis are placed greedily, each as far from the last as the relief
//! lets a straight segment stay within [`RELIEF_TOLERANCE_TEXELS`] of it on every row of
//! texels, and no farther apart than the displacement field's nodes (a field that is
//! bilinear between its nodes needs nothing finer, and nothing coarser shows a dent; a
//! field denser than [`MAX_FIELD_LINES`] is taken as smooth at that spacing).
//!
//! The baked height is the trained field's termination depth, which scatters from texel
//! to texel by about a tenth of a millimetre (the density's own uncertainty, not relief).
//! So the relief the lines follow is the height smoothed over [`RELIEF_SMOOTHING_TEXELS`];
//! what the mesh leaves out between its nodes the fragment stage puts back by one
//! parallax step to the baked height ([`crate::BakedSheet::parallax`]).

use glam::DVec3;
use rayon::prelude::*;

use crate::sheet::BakedSheet;

/// Most mesh lines along either axis (beyond this, the lines are spread evenly).
pub const MAX_MESH_NODES: usize = 193;
/// How far, in texel spacings, the mesh may stray from the relief between lines.
pub const RELIEF_TOLERANCE_TEXELS: f64 = 1.0;
/// Most field node lines the mesh follows per axis: a denser field (a generator's) is
/// taken as smooth at this spacing, the physics' own mesh is coarser.
pub const MAX_FIELD_LINES: usize = 65;
/// Half-width, in texels, of the smoothing that separates relief from depth scatter.
pub const RELIEF_SMOOTHING_TEXELS: usize = 3;

/// The mesh's node lines over a baked sheet (material coordinates along s and along t,
/// increasing, the first and last on the texel grid's bounds) and each node's height.
#[derive(Debug, Clone, PartialEq)]
pub struct MeshLayout {
    /// The lines' s, metres.
    pub s: Vec<f64>,
    /// The lines' t, metres.
    pub t: Vec<f64>,
    /// Each node's height along the rest normal, metres (s fastest).
    pub heights: Vec<f64>,
}

impl MeshLayout {
    /// `nx` × `ny` lines spread evenly over `sheet`'s texel grid.
    pub fn uniform(sheet: &BakedSheet, nx: usize, ny: usize) -> Self {
        let g = &sheet.grid;
        Self::with_lines(sheet, even(g.s_min, g.s_max, nx.max(2)), even(g.t_min, g.t_max, ny.max(2)))
    }

    /// The layout on the given lines (increasing, within the texel grid), each node at
    /// the baked height there.
    fn with_lines(sheet: &BakedSheet, s: Vec<f64>, t: Vec<f64>) -> Self {
        let heights = t.iter().flat_map(|&t| s.iter().map(move |&s| sheet.height_at(s, t))).collect();
        MeshLayout { s, t, heights }
    }

    /// The lines `sheet`'s relief needs, no farther apart than the nodes of an `[nx, ny]`
    /// displacement field spanning the sheet (as the physics gives it).
    pub fn for_sheet(sheet: &BakedSheet, field_nodes: Option<[usize; 2]>) -> Self {
        Self::with_tolerance(sheet, field_nodes, RELIEF_TOLERANCE_TEXELS)
    }

    /// [`Self::for_sheet`] with the relief followed to `texels` texel spacings.
    pub fn with_tolerance(sheet: &BakedSheet, field_nodes: Option<[usize; 2]>, texels: f64) -> Self {
        let g = &sheet.grid;
        let [ds, dt] = g.spacing();
        let tol = texels * ds.min(dt);
        // The relief at every texel node, s fastest.
        let smooth = smoothed_heights(sheet, RELIEF_SMOOTHING_TEXELS);
        let points: Vec<DVec3> = (0..g.len())
            .into_par_iter()
            .map(|k| {
                let [s, t] = g.node(k % g.nu, k / g.nu);
                sheet.rest.world_from_material(s, t, smooth[k])
            })
            .collect();
        // The longest span, texels: the field's node spacing (of at most MAX_FIELD_LINES).
        let spec = sheet.rest.sheet();
        let span = |n: usize, extent: f64, texel: f64| match field_nodes {
            Some(_) if n >= 2 => ((extent / (n.min(MAX_FIELD_LINES) - 1) as f64 / texel).floor() as usize).max(1),
            _ => usize::MAX,
        };
        let [fx, fy] = field_nodes.unwrap_or([0, 0]);
        let along_s = relief_lines(g.nu, g.nv, &|i, j| points[j * g.nu + i], tol, span(fx, spec.width_m, ds));
        let along_t = relief_lines(g.nv, g.nu, &|j, i| points[j * g.nu + i], tol, span(fy, spec.height_m, dt));
        let s: Vec<f64> = along_s.iter().map(|&i| g.node(i, 0)[0]).collect();
        let t: Vec<f64> = along_t.iter().map(|&j| g.node(0, j)[1]).collect();
        let s = if s.len() > MAX_MESH_NODES { even(g.s_min, g.s_max, MAX_MESH_NODES) } else { s };
        let t = if t.len() > MAX_MESH_NODES { even(g.t_min, g.t_max, MAX_MESH_NODES) } else { t };
        Self::with_lines(sheet, s, t)
    }

    /// Lines along s and along t.
    pub fn size(&self) -> (usize, usize) {
        (self.s.len(), self.t.len())
    }

    /// Material coordinates of every node, s fastest (the order of [`Self::heights`]).
    pub fn nodes(&self) -> Vec<[f64; 2]> {
        self.t.iter().flat_map(|&t| self.s.iter().map(move |&s| [s, t])).collect()
    }
}

/// A texel's weight in the fits: its opacity at normal incidence, floored so that an
/// empty region still has the mid-surface.
fn weight(tau: f32) -> f64 {
    (1.0 - (-f64::from(tau)).exp()).max(1e-3)
}

/// The baked heights averaged over a (2r + 1)² box of texels, opacity-weighted.
fn smoothed_heights(sheet: &BakedSheet, r: usize) -> Vec<f64> {
    let g = &sheet.grid;
    let w: Vec<f64> = sheet.tau.iter().map(|&t| weight(t)).collect();
    let wh: Vec<f64> = w.iter().zip(&sheet.height).map(|(w, h)| w * f64::from(*h)).collect();
    // Separable box sums: along s, then along t.
    let along_s = |v: &[f64]| -> Vec<f64> {
        (0..g.len())
            .map(|k| {
                let (i, j) = (k % g.nu, k / g.nu);
                (i.saturating_sub(r)..(i + r + 1).min(g.nu)).map(|a| v[j * g.nu + a]).sum()
            })
            .collect()
    };
    let along_t = |v: &[f64]| -> Vec<f64> {
        (0..g.len())
            .map(|k| {
                let (i, j) = (k % g.nu, k / g.nu);
                (j.saturating_sub(r)..(j + r + 1).min(g.nv)).map(|b| v[b * g.nu + i]).sum()
            })
            .collect()
    };
    let (sw, swh) = (along_t(&along_s(&w)), along_t(&along_s(&wh)));
    sw.iter().zip(&swh).map(|(w, wh)| wh / w).collect()
}

/// `n` values spread evenly over [lo, hi], the last exactly `hi`.
fn even(lo: f64, hi: f64, n: usize) -> Vec<f64> {
    (0..n).map(|k| if k + 1 >= n { hi } else { lo + (hi - lo) * k as f64 / (n - 1) as f64 }).collect()
}

/// Indices of the lines along an axis of `n` texels (`rows` of them across it, `at(i,
/// row)` the surface point): greedy, each line the farthest from the last (at most
/// `max_span` texels) for which the straight segment between them stays within `tol` of
/// every row's points.
fn relief_lines(
    n: usize,
    rows: usize,
    at: &(dyn Fn(usize, usize) -> DVec3 + Sync),
    tol: f64,
    max_span: usize,
) -> Vec<usize> {
    let holds = |a: usize, b: usize| {
        (0..rows).into_par_iter().all(|r| {
            let (pa, pb) = (at(a, r), at(b, r));
            (a + 1..b).all(|i| {
                let w = (i - a) as f64 / (b - a) as f64;
                let d = at(i, r).distance(pa.lerp(pb, w));
                // A non-finite point cannot be met by any segment: it needs its own line.
                d <= tol
            })
        })
    };
    let mut lines = vec![0];
    let mut start = 0;
    while start + 1 < n {
        // Grow the span by doubling while it holds, then bisect the last step.
        let mut good = start + 1;
        let mut step = 1;
        let end = start.saturating_add(max_span.max(1)).min(n - 1);
        while good + step <= end && holds(start, good + step) {
            good += step;
            step *= 2;
        }
        let mut bad = (good + step).min(end + 1);
        while bad - good > 1 {
            let mid = (good + bad) / 2;
            if holds(start, mid) {
                good = mid;
            } else {
                bad = mid;
            }
        }
        lines.push(good);
        start = good;
    }
    lines
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn relief_lines_follow_curvature_and_a_straight_axis_needs_two() {
        // A fold along i (a cosine), nothing along the rows: lines bunch where it bends.
        let n = 201;
        let at = |i: usize, _r: usize| {
            let x = i as f64 / (n - 1) as f64;
            DVec3::new(x, 0.0, 0.01 * (std::f64::consts::TAU * x).cos())
        };
        let lines = relief_lines(n, 3, &at, 1e-4, usize::MAX);
        assert_eq!(lines.first(), Some(&0));
        assert_eq!(lines.last(), Some(&(n - 1)));
        assert!(lines.len() > 5 && lines.len() < 60, "{} lines", lines.len());
        // Every span holds the tolerance.
        for w in lines.windows(2) {
            let (a, b) = (at(w[0], 0), at(w[1], 0));
            for i in w[0] + 1..w[1] {
                let f = (i - w[0]) as f64 / (w[1] - w[0]) as f64;
                assert!(at(i, 0).distance(a.lerp(b, f)) <= 1e-4);
            }
        }
        let flat = |i: usize, r: usize| DVec3::new(i as f64, r as f64, 0.0);
        assert_eq!(relief_lines(n, 4, &flat, 1e-6, usize::MAX), vec![0, n - 1]);
        // A field's node spacing bounds the span.
        let capped = relief_lines(n, 4, &flat, 1e-6, 30);
        assert_eq!(capped.len(), 8, "{capped:?}");
        assert!(capped.windows(2).all(|w| w[1] - w[0] <= 30));
        // A NaN point gets lines on both sides of it.
        let hole = |i: usize, _r: usize| if i == 50 { DVec3::NAN } else { DVec3::new(i as f64, 0.0, 0.0) };
        let lines = relief_lines(n, 1, &hole, 1e-6, usize::MAX);
        assert!(lines.contains(&49) && lines.contains(&50) && lines.contains(&51), "{lines:?}");
    }
}
