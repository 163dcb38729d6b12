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

/// A regular grid of `cells[0]` × `cells[1]` rectangles over the sheet.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SheetMesh {
    /// Rectangles along s and t.
    pub cells: [usize; 2],
    /// Sheet extent (W, H), metres.
    pub size: [f64; 2],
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
    /// A mesh of `cells` rectangles over a `size` sheet.
    pub fn new(cells: [usize; 2], size: [f64; 2]) -> Self {
        Self { cells: [cells[0].max(1), cells[1].max(1)], size }
    }

    /// A mesh with `n` rectangles along the sheet's longer side and square-ish cells.
    pub fn with_long_side(n: usize, size: [f64; 2]) -> Self {
        let n = n.max(1) as f64;
        let long = size[0].max(size[1]);
        let c = |l: f64| ((n * l / long).round() as usize).max(2);
        Self::new([c(size[0]), c(size[1])], size)
    }

    /// Cell size (h_s, h_t).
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
        let h = self.spacing();
        [i as f64 * h[0], j as f64 * h[1]]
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
        let h = self.spacing();
        let loc = |x: f64, h: f64, n: usize| {
            let x = if x.is_finite() { x } else { 0.0 };
            let f = (x / h).clamp(0.0, n as f64);
            let e = (f.floor() as usize).min(n - 1);
            (e, (f - e as f64).clamp(0.0, 1.0))
        };
        let (ei, xi) = loc(s, h[0], self.cells[0]);
        let (ej, eta) = loc(t, h[1], self.cells[1]);
        (ei, ej, xi, eta)
    }

    /// The 16 element shape functions at (s, t) with their derivatives, and the element's
    /// global dofs: `(dofs, value, d/ds, d/dt, d²/ds², d²/dt², d²/dsdt)`.
    pub fn shape(&self, s: f64, t: f64) -> ShapeAt {
        let (ei, ej, xi, eta) = self.locate(s, t);
        let h = self.spacing();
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
    fn locate_clamps_outside_and_non_finite_points() {
        let mesh = SheetMesh::new([4, 4], [1.0, 1.0]);
        assert_eq!(mesh.locate(-1.0, 2.0), (0, 3, 0.0, 1.0));
        assert_eq!(mesh.locate(f64::NAN, 0.5).0, 0);
        let (ei, _, xi, _) = mesh.locate(1.0, 0.0);
        assert_eq!((ei, xi), (3, 1.0));
    }
}
