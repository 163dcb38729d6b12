//! The sheet's finite-element mesh: a regular grid of rectangles over [0, W] × [0, H]
//! carrying Bogner–Fox–Schmit (bicubic Hermite) fields.
//!
//! Every node holds four values of a scalar field f: f, ∂f/∂s, ∂f/∂t and ∂²f/∂s∂t. On
//! each rectangle f is the tensor product of 1-D cubic Hermite polynomials, so f and its
//! first derivatives are continuous across elements (C¹): the element is conforming for
//! plate bending, and second derivatives exist everywhere inside an element. For a
//! smooth solution the displacement error falls as O(h⁴) and the bending energy as O(h⁴)
//! (measured in the convergence tests).

/// Values per node of a Hermite field: f, f_s, f_t, f_st.
pub const DOFS_PER_NODE: usize = 4;

/// A tensor-product grid of `cells[0]` × `cells[1]` rectangles over the sheet: uniform,
/// or graded towards points where concentrated loads act.
#[derive(Debug, Clone, PartialEq)]
pub struct SheetMesh {
    /// Rectangles along s and t.
    pub cells: [usize; 2],
    /// Sheet extent (W, H), metres.
    pub size: [f64; 2],
    /// Grid-line coordinates along s and t, ascending, from 0 to the extent.
    lines: [Vec<f64>; 2],
}

/// Value and derivatives of a Hermite field at one point.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct FieldPoint {
    /// f
    pub value: f64,
    /// (∂f/∂s, ∂f/∂t)
    pub gradient: [f64; 2],
    /// (∂²f/∂s², ∂²f/∂t², ∂²f/∂s∂t)
    pub hessian: [f64; 3],
}

/// The four 1-D cubic Hermite functions on [0, h] in order (value at 0, slope at 0,
/// value at h, slope at h), with their first and second derivatives, at ξ = x / h.
/// Slope functions carry the factor h so that nodal slopes are physical.
pub fn hermite_1d(xi: f64, h: f64) -> [[f64; 4]; 3] {
    let (x, x2) = (xi, xi * xi);
    let x3 = x2 * x;
    let v = [1.0 - 3.0 * x2 + 2.0 * x3, h * (x - 2.0 * x2 + x3), 3.0 * x2 - 2.0 * x3, h * (x3 - x2)];
    let d = [(-6.0 * x + 6.0 * x2) / h, 1.0 - 4.0 * x + 3.0 * x2, (6.0 * x - 6.0 * x2) / h, 3.0 * x2 - 2.0 * x];
    let dd = [(-6.0 + 12.0 * x) / (h * h), (-4.0 + 6.0 * x) / h, (6.0 - 12.0 * x) / (h * h), (6.0 * x - 2.0) / h];
    [v, d, dd]
}

/// 1-D function index along s and t of local dof `k` (0..16) of an element: local node
/// `k / 4` is (a, b) = (node % 2, node / 2); within a node, dof 1 and 3 carry an s
/// derivative, dof 2 and 3 a t derivative.
#[inline]
pub fn local_basis(k: usize) -> (usize, usize) {
    let (node, d) = (k / DOFS_PER_NODE, k % DOFS_PER_NODE);
    let (a, b) = (node % 2, node / 2);
    (2 * a + (d & 1), 2 * b + (d >> 1))
}

impl SheetMesh {
    /// A uniform mesh of `cells` rectangles over a `size` sheet.
    pub fn new(cells: [usize; 2], size: [f64; 2]) -> Self {
        let cells = [cells[0].max(1), cells[1].max(1)];
        let lines = std::array::from_fn(|a| (0..=cells[a]).map(|i| size[a] * i as f64 / cells[a] as f64).collect());
        Self { cells, size, lines }
    }

    /// `base` refined towards each of `focus` (material points): around a focus the
    /// cells shrink geometrically (ratio 1.5) down to `h_min` at the point, which becomes
    /// a grid line. Resolves the steep dent under a point force in a tensioned sheet,
    /// whose width is the bending length √(D/N), without refining the whole sheet.
    pub fn graded(base: &SheetMesh, focus: &[[f64; 2]], h_min: f64) -> Self {
        let mut lines = base.lines.clone();
        for a in 0..2 {
            let h = base.size[a] / base.cells[a] as f64;
            let hm = h_min.clamp(h / 256.0, h);
            for p in focus {
                let c = p[a];
                if !(c.is_finite() && (0.0..=base.size[a]).contains(&c)) {
                    continue;
                }
                // Drop uniform lines within one cell, then grade outward from the point.
                lines[a].retain(|&x| (x - c).abs() >= h || x == 0.0 || x == base.size[a]);
                let mut offsets = vec![0.0];
                let (mut d, mut step) = (0.0, hm);
                while d + step < h {
                    d += step;
                    offsets.push(d);
                    step *= 1.5;
                }
                for o in offsets {
                    for x in [c - o, c + o] {
                        if x > 0.0 && x < base.size[a] {
                            lines[a].push(x);
                        }
                    }
                }
            }
            lines[a].sort_by(f64::total_cmp);
            let tol = 1e-3 * hm;
            lines[a].dedup_by(|x, y| (*x - *y).abs() < tol);
            if let Some(last) = lines[a].last_mut() {
                *last = base.size[a];
            }
        }
        Self { cells: [lines[0].len() - 1, lines[1].len() - 1], size: base.size, lines }
    }

    /// Grid-line coordinates along axis `a` (0 = s, 1 = t).
    pub fn lines(&self, a: usize) -> &[f64] {
        &self.lines[a]
    }

    /// Whether every cell has the same size.
    pub fn is_uniform(&self) -> bool {
        (0..2).all(|a| {
            let h = self.size[a] / self.cells[a] as f64;
            self.lines[a].iter().enumerate().all(|(i, &x)| (x - i as f64 * h).abs() < 1e-9 * self.size[a])
        })
    }

    /// Lower corner and size of element (ei, ej).
    pub fn element(&self, ei: usize, ej: usize) -> ([f64; 2], [f64; 2]) {
        let (s0, s1) = (self.lines[0][ei], self.lines[0][ei + 1]);
        let (t0, t1) = (self.lines[1][ej], self.lines[1][ej + 1]);
        ([s0, t0], [s1 - s0, t1 - t0])
    }

    /// A mesh with `n` rectangles along the sheet's longer side and square-ish cells.
    pub fn with_long_side(n: usize, size: [f64; 2]) -> Self {
        let n = n.max(1) as f64;
        let long = size[0].max(size[1]);
        let c = |l: f64| ((n * l / long).round() as usize).max(2);
        Self::new([c(size[0]), c(size[1])], size)
    }

    /// Mean cell size (h_s, h_t) (the cell size of a uniform mesh).
    pub fn spacing(&self) -> [f64; 2] {
        [self.size[0] / self.cells[0] as f64, self.size[1] / self.cells[1] as f64]
    }

    /// Nodes along s and t.
    pub fn nodes(&self) -> [usize; 2] {
        [self.cells[0] + 1, self.cells[1] + 1]
    }

    /// Total node count.
    pub fn node_count(&self) -> usize {
        (self.cells[0] + 1) * (self.cells[1] + 1)
    }

    /// Index of node (i, j), s fastest.
    #[inline]
    pub fn node(&self, i: usize, j: usize) -> usize {
        i + j * (self.cells[0] + 1)
    }

    /// Material coordinates of node (i, j).
    pub fn node_position(&self, i: usize, j: usize) -> [f64; 2] {
        [self.lines[0][i], self.lines[1][j]]
    }

    /// Global dof (node-major, [`DOFS_PER_NODE`] per node) of local dof `k` of element (ei, ej).
    #[inline]
    pub fn element_dof(&self, ei: usize, ej: usize, k: usize) -> usize {
        let node = k / DOFS_PER_NODE;
        self.node(ei + node % 2, ej + node / 2) * DOFS_PER_NODE + k % DOFS_PER_NODE
    }

    /// The element containing (s, t) (clamped to the sheet) and the local coordinates
    /// (ξ, η) ∈ [0, 1]² in it.
    pub fn locate(&self, s: f64, t: f64) -> (usize, usize, f64, f64) {
        let loc = |x: f64, lines: &[f64]| {
            let n = lines.len() - 1;
            let x = if x.is_finite() { x } else { 0.0 };
            let e = lines.partition_point(|&l| l <= x).saturating_sub(1).min(n - 1);
            let (a, b) = (lines[e], lines[e + 1]);
            (e, ((x - a) / (b - a)).clamp(0.0, 1.0))
        };
        let (ei, xi) = loc(s, &self.lines[0]);
        let (ej, eta) = loc(t, &self.lines[1]);
        (ei, ej, xi, eta)
    }

    /// The 16 element shape functions at (s, t) with their derivatives, and the element's
    /// global dofs: `(dofs, value, d/ds, d/dt, d²/ds², d²/dt², d²/dsdt)`.
    pub fn shape(&self, s: f64, t: f64) -> ShapeAt {
        let (ei, ej, xi, eta) = self.locate(s, t);
        let (_, h) = self.element(ei, ej);
        let bx = hermite_1d(xi, h[0]);
        let by = hermite_1d(eta, h[1]);
        let mut out = ShapeAt::default();
        for k in 0..16 {
            let (px, py) = local_basis(k);
            out.dofs[k] = self.element_dof(ei, ej, k);
            out.n[k] = bx[0][px] * by[0][py];
            out.ns[k] = bx[1][px] * by[0][py];
            out.nt[k] = bx[0][px] * by[1][py];
            out.nss[k] = bx[2][px] * by[0][py];
            out.ntt[k] = bx[0][px] * by[2][py];
            out.nst[k] = bx[1][px] * by[1][py];
        }
        out
    }

    /// Evaluates the Hermite field with nodal values `dofs` (length 4 × nodes) at (s, t).
    pub fn evaluate(&self, dofs: &[f64], s: f64, t: f64) -> FieldPoint {
        let sh = self.shape(s, t);
        let mut p = FieldPoint::default();
        for k in 0..16 {
            let v = dofs.get(sh.dofs[k]).copied().unwrap_or(0.0);
            p.value += sh.n[k] * v;
            p.gradient[0] += sh.ns[k] * v;
            p.gradient[1] += sh.nt[k] * v;
            p.hessian[0] += sh.nss[k] * v;
            p.hessian[1] += sh.ntt[k] * v;
            p.hessian[2] += sh.nst[k] * v;
        }
        p
    }
}

impl SheetMesh {
    /// Every Gauss point of the sheet (4 × 4 per element) with its weight (area
    /// included): `∫ f dA ≈ Σ w f(p)`, exact for bicubic integrands on each element.
    pub fn quadrature(&self) -> impl Iterator<Item = ([f64; 2], f64)> + '_ {
        let (x, w) = gauss4();
        (0..self.cells[1]).flat_map(move |ej| {
            (0..self.cells[0]).flat_map(move |ei| {
                let (o, h) = self.element(ei, ej);
                (0..16).map(move |g| {
                    let (gx, gy) = (g % 4, g / 4);
                    ([o[0] + x[gx] * h[0], o[1] + x[gy] * h[1]], w[gx] * w[gy] * h[0] * h[1])
                })
            })
        })
    }
}

/// Shape functions of one element at one point (see [`SheetMesh::shape`]).
#[derive(Debug, Clone, Copy, Default)]
pub struct ShapeAt {
    /// Global dof of each local function.
    pub dofs: [usize; 16],
    /// Values.
    pub n: [f64; 16],
    /// ∂/∂s.
    pub ns: [f64; 16],
    /// ∂/∂t.
    pub nt: [f64; 16],
    /// ∂²/∂s².
    pub nss: [f64; 16],
    /// ∂²/∂t².
    pub ntt: [f64; 16],
    /// ∂²/∂s∂t.
    pub nst: [f64; 16],
}

/// Gauss–Legendre points and weights on [0, 1], 4 points (exact to degree 7, which
/// covers every product of bicubic functions and their derivatives in the element
/// matrices, including a prestress linear in position).
pub fn gauss4() -> ([f64; 4], [f64; 4]) {
    let a = ((3.0 - 2.0 * (6.0f64 / 5.0).sqrt()) / 7.0).sqrt();
    let b = ((3.0 + 2.0 * (6.0f64 / 5.0).sqrt()) / 7.0).sqrt();
    let wa = (18.0 + 30f64.sqrt()) / 72.0;
    let wb = (18.0 - 30f64.sqrt()) / 72.0;
    ([0.5 * (1.0 - b), 0.5 * (1.0 - a), 0.5 * (1.0 + a), 0.5 * (1.0 + b)], [wb, wa, wa, wb])
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Nodal Hermite values of a function given with its derivatives.
    fn interpolate(mesh: &SheetMesh, f: impl Fn(f64, f64) -> [f64; 4]) -> Vec<f64> {
        let [ni, nj] = mesh.nodes();
        let mut d = vec![0.0; mesh.node_count() * 4];
        for j in 0..nj {
            for i in 0..ni {
                let [s, t] = mesh.node_position(i, j);
                d[mesh.node(i, j) * 4..][..4].copy_from_slice(&f(s, t));
            }
        }
        d
    }

    #[test]
    fn bicubics_are_reproduced_exactly() {
        let mesh = SheetMesh::new([3, 4], [1.2, 0.9]);
        // f = s³ t² − 2 s t³ + s² + t, with its derivatives.
        let f = |s: f64, t: f64| {
            [
                s.powi(3) * t * t - 2.0 * s * t.powi(3) + s * s + t,
                3.0 * s * s * t * t - 2.0 * t.powi(3) + 2.0 * s,
                2.0 * s.powi(3) * t - 6.0 * s * t * t + 1.0,
                6.0 * s * s * t - 6.0 * t * t,
            ]
        };
        let d = interpolate(&mesh, f);
        for &(s, t) in &[(0.13, 0.77), (0.6, 0.45), (1.2, 0.9), (0.0, 0.0), (0.99, 0.01)] {
            let p = mesh.evaluate(&d, s, t);
            let e = f(s, t);
            assert!((p.value - e[0]).abs() < 1e-12, "{} vs {}", p.value, e[0]);
            assert!((p.gradient[0] - e[1]).abs() < 1e-11);
            assert!((p.gradient[1] - e[2]).abs() < 1e-11);
            assert!((p.hessian[2] - e[3]).abs() < 1e-10);
            assert!((p.hessian[0] - (6.0 * s * t * t + 2.0)).abs() < 1e-10);
            assert!((p.hessian[1] - (2.0 * s.powi(3) - 12.0 * s * t)).abs() < 1e-10);
        }
    }

    #[test]
    fn gauss_rule_is_exact_to_degree_seven() {
        let (x, w) = gauss4();
        for p in 0..=7 {
            let q: f64 = (0..4).map(|i| w[i] * x[i].powi(p)).sum();
            assert!((q - 1.0 / (p as f64 + 1.0)).abs() < 1e-14, "degree {p}: {q}");
        }
    }

    #[test]
    fn graded_mesh_refines_around_the_focus_and_keeps_exactness() {
        let base = SheetMesh::new([8, 8], [1.0, 1.0]);
        let m = SheetMesh::graded(&base, &[[0.43, 0.5]], 0.002);
        assert!(m.lines(0).contains(&0.43) && m.lines(1).contains(&0.5));
        assert!(m.cells[0] > 8 && !m.is_uniform() && base.is_uniform());
        let (_, h) = m.element(m.locate(0.4305, 0.5).0, 0);
        assert!((h[0] - 0.002).abs() < 1e-9, "{h:?}");
        for w in m.lines(0).windows(2) {
            assert!(w[1] > w[0] && w[1] - w[0] <= 0.125 + 1e-12);
        }
        // A cubic is still reproduced exactly on the graded grid.
        let f = |s: f64, t: f64| [s * s * s - t * t, 3.0 * s * s, -2.0 * t, 0.0];
        let d = interpolate(&m, f);
        for &(s, t) in &[(0.431, 0.77), (0.2, 0.45)] {
            assert!((m.evaluate(&d, s, t).value - f(s, t)[0]).abs() < 1e-12);
        }
    }

    #[test]
    fn locate_clamps_outside_and_non_finite_points() {
        let mesh = SheetMesh::new([4, 4], [1.0, 1.0]);
        assert_eq!(mesh.locate(-1.0, 2.0), (0, 3, 0.0, 1.0));
        assert_eq!(mesh.locate(f64::NAN, 0.5).0, 0);
        let (ei, _, xi, _) = mesh.locate(1.0, 0.0);
        assert_eq!((ei, xi), (3, 1.0));
    }
}
