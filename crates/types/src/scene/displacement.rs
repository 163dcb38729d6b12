//! Displacement fields on the sheet: a vector per node of a regular grid, bilinear
//! between nodes, with derivatives (its CSV form is in `csv`).

use super::error::positive;
use super::SceneError;

/// A vector field on the sheet, sampled on a regular grid of nodes over
/// [0, width] × [0, height] (DESIGN §8): one (u_s, u_t, u_n) per node in the sheet frame,
/// bilinear between nodes. Used for rest-shape offsets and for deformations.
#[derive(Debug, Clone, PartialEq)]
pub struct DisplacementField {
    nx: usize,
    ny: usize,
    width: f64,
    height: f64,
    u_s: Vec<f64>,
    u_t: Vec<f64>,
    u_n: Vec<f64>,
}

/// Value of a field at a point together with its derivatives along s and t.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FieldSample {
    /// (u_s, u_t, u_n) at the point.
    pub value: [f64; 3],
    /// ∂u/∂s (each component).
    pub d_ds: [f64; 3],
    /// ∂u/∂t (each component).
    pub d_dt: [f64; 3],
}

impl DisplacementField {
    /// A zero field on an `nx` × `ny` node grid over `width` × `height` metres
    /// (at least 2 nodes per axis, positive finite extent).
    pub fn zeros(nx: usize, ny: usize, width: f64, height: f64) -> Result<Self, SceneError> {
        check_grid(nx, ny, width, height)?;
        let n = nx * ny;
        Ok(DisplacementField { nx, ny, width, height, u_s: vec![0.0; n], u_t: vec![0.0; n], u_n: vec![0.0; n] })
    }

    /// A field whose node (i, j) holds `f(s_i, t_j)`; same grid rules as
    /// [`DisplacementField::zeros`].
    pub fn from_fn(
        nx: usize,
        ny: usize,
        width: f64,
        height: f64,
        mut f: impl FnMut(f64, f64) -> [f64; 3],
    ) -> Result<Self, SceneError> {
        let mut field = Self::zeros(nx, ny, width, height)?;
        for j in 0..ny {
            let t = field.node_t(j);
            for i in 0..nx {
                let u = f(field.node_s(i), t);
                field.set_node(i, j, u);
            }
        }
        Ok(field)
    }

    /// Number of nodes along s.
    pub fn nx(&self) -> usize {
        self.nx
    }
    /// Number of nodes along t.
    pub fn ny(&self) -> usize {
        self.ny
    }
    /// Extent along s, metres.
    pub fn width(&self) -> f64 {
        self.width
    }
    /// Extent along t, metres.
    pub fn height(&self) -> f64 {
        self.height
    }
    /// u_s per node, s varying fastest.
    pub fn u_s(&self) -> &[f64] {
        &self.u_s
    }
    /// u_t per node, s varying fastest.
    pub fn u_t(&self) -> &[f64] {
        &self.u_t
    }
    /// u_n per node, s varying fastest.
    pub fn u_n(&self) -> &[f64] {
        &self.u_n
    }

    /// Material coordinate s of node column `i` (exactly `width` for the last one).
    pub fn node_s(&self, i: usize) -> f64 {
        grid_coord(i, self.nx, self.width)
    }
    /// Material coordinate t of node row `j` (exactly `height` for the last one).
    pub fn node_t(&self, j: usize) -> f64 {
        grid_coord(j, self.ny, self.height)
    }

    /// The vector at node (i, j). Panics when the node is outside the grid.
    pub fn node(&self, i: usize, j: usize) -> [f64; 3] {
        let k = self.index(i, j);
        [self.u_s[k], self.u_t[k], self.u_n[k]]
    }

    /// Sets the vector at node (i, j). Panics when the node is outside the grid.
    pub fn set_node(&mut self, i: usize, j: usize, u: [f64; 3]) {
        let k = self.index(i, j);
        self.u_s[k] = u[0];
        self.u_t[k] = u[1];
        self.u_n[k] = u[2];
    }

    fn index(&self, i: usize, j: usize) -> usize {
        assert!(i < self.nx && j < self.ny, "node ({i}, {j}) outside a {}x{} grid", self.nx, self.ny);
        j * self.nx + i
    }

    /// Checks that the field spans `width` × `height` (relative tolerance 1e-6), e.g. the
    /// sheet of the scene it is used with; errors name `origin_name`.
    pub fn check_extent(&self, width: f64, height: f64, origin_name: &str) -> Result<(), SceneError> {
        let close = |a: f64, b: f64| (a - b).abs() <= 1e-6 * a.abs().max(b.abs());
        if !close(self.width, width) {
            return Err(SceneError::invalid(
                origin_name,
                "s_m",
                format!("grid spans width {} m but the sheet is {width} m wide", self.width),
            ));
        }
        if !close(self.height, height) {
            return Err(SceneError::invalid(
                origin_name,
                "t_m",
                format!("grid spans height {} m but the sheet is {height} m high", self.height),
            ));
        }
        Ok(())
    }

    /// Bilinear interpolation at (s, t), clamped to the grid's domain.
    pub fn sample(&self, s: f64, t: f64) -> [f64; 3] {
        self.sample_with_gradient(s, t).value
    }

    /// Bilinear value and its derivatives ∂u/∂s, ∂u/∂t at (s, t). The derivative is that
    /// of the interpolant actually sampled: piecewise (per cell), and zero along an axis
    /// where (s, t) lies outside the domain (the clamped field is constant there).
    pub fn sample_with_gradient(&self, s: f64, t: f64) -> FieldSample {
        let (i, a, ds_scale) = cell_of(s, self.nx, self.width);
        let (j, b, dt_scale) = cell_of(t, self.ny, self.height);
        let k00 = j * self.nx + i;
        let (k10, k01, k11) = (k00 + 1, k00 + self.nx, k00 + self.nx + 1);
        let mut out = FieldSample { value: [0.0; 3], d_ds: [0.0; 3], d_dt: [0.0; 3] };
        for (c, comp) in [&self.u_s, &self.u_t, &self.u_n].into_iter().enumerate() {
            let (v00, v10, v01, v11) = (comp[k00], comp[k10], comp[k01], comp[k11]);
            let lo = v00 + a * (v10 - v00);
            let hi = v01 + a * (v11 - v01);
            out.value[c] = lo + b * (hi - lo);
            out.d_ds[c] = ((v10 - v00) * (1.0 - b) + (v11 - v01) * b) * ds_scale;
            out.d_dt[c] = (hi - lo) * dt_scale;
        }
        out
    }

    /// The bilinear stencil at (s, t): the four nodes the sample reads and their weights
    /// with the weights' derivatives, the linear map from node values to the value,
    /// gradient and mixed derivative of [`sample_with_gradient`](Self::sample_with_gradient)'s
    /// interpolant. What a fit needs to carry a gradient at a point back to the nodes.
    pub fn stencil(&self, s: f64, t: f64) -> Stencil {
        let (i, a, ds_scale) = cell_of(s, self.nx, self.width);
        let (j, b, dt_scale) = cell_of(t, self.ny, self.height);
        let k00 = j * self.nx + i;
        Stencil {
            nodes: [k00, k00 + 1, k00 + self.nx, k00 + self.nx + 1],
            weight: [(1.0 - a) * (1.0 - b), a * (1.0 - b), (1.0 - a) * b, a * b],
            d_ds: [-(1.0 - b) * ds_scale, (1.0 - b) * ds_scale, -b * ds_scale, b * ds_scale],
            d_dt: [-(1.0 - a) * dt_scale, -a * dt_scale, (1.0 - a) * dt_scale, a * dt_scale],
            d_dsdt: [ds_scale * dt_scale, -ds_scale * dt_scale, -ds_scale * dt_scale, ds_scale * dt_scale],
        }
    }

    /// The node values of component `c` (0 = u_s, 1 = u_t, 2 = u_n), s varying fastest.
    pub fn component(&self, c: usize) -> &[f64] {
        match c {
            0 => &self.u_s,
            1 => &self.u_t,
            _ => &self.u_n,
        }
    }

    /// Mutable node values of component `c` (as [`component`](Self::component)).
    pub fn component_mut(&mut self, c: usize) -> &mut [f64] {
        match c {
            0 => &mut self.u_s,
            1 => &mut self.u_t,
            _ => &mut self.u_n,
        }
    }

    /// Largest |component| over all nodes (0 for a zero field).
    pub fn max_abs(&self) -> f64 {
        self.u_s.iter().chain(&self.u_t).chain(&self.u_n).fold(0.0f64, |m, v| m.max(v.abs()))
    }
}

/// The four nodes a bilinear sample at one point reads (flat indices, s fastest) and the
/// weights of their values in the sample's value, ∂/∂s, ∂/∂t and ∂²/∂s∂t (zero along an
/// axis where the point lies outside the domain, as the clamped field is constant there).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Stencil {
    /// Flat node indices: (i, j), (i+1, j), (i, j+1), (i+1, j+1).
    pub nodes: [usize; 4],
    /// Weight of each node in the value.
    pub weight: [f64; 4],
    /// Weight of each node in ∂u/∂s.
    pub d_ds: [f64; 4],
    /// Weight of each node in ∂u/∂t.
    pub d_dt: [f64; 4],
    /// Weight of each node in ∂²u/∂s∂t (constant over a cell).
    pub d_dsdt: [f64; 4],
}

impl Stencil {
    /// Σ_k w_k v[node_k] for one of the weight rows and one component's node values.
    pub fn apply(&self, weights: &[f64; 4], values: &[f64]) -> f64 {
        (0..4).map(|k| weights[k] * values[self.nodes[k]]).sum()
    }
}

fn check_grid(nx: usize, ny: usize, width: f64, height: f64) -> Result<(), SceneError> {
    let o = "displacement field";
    if nx < 2 {
        return Err(SceneError::invalid(o, "nx", format!("must be at least 2 (found {nx})")));
    }
    if ny < 2 {
        return Err(SceneError::invalid(o, "ny", format!("must be at least 2 (found {ny})")));
    }
    positive(o, "width", width)?;
    positive(o, "height", height)
}

/// Coordinate of node `i` of `n` over [0, extent], exact at both ends.
fn grid_coord(i: usize, n: usize, extent: f64) -> f64 {
    if i + 1 >= n {
        extent
    } else {
        extent * i as f64 / (n - 1) as f64
    }
}

/// Cell index, fraction within the cell and d(fraction)/d(coordinate) for coordinate `x`
/// on an `n`-node grid over [0, extent]; clamped (derivative 0) outside.
fn cell_of(x: f64, n: usize, extent: f64) -> (usize, f64, f64) {
    let cells = (n - 1) as f64;
    let scale = cells / extent;
    let inside = (0.0..=extent).contains(&x);
    let g = (x.clamp(0.0, extent) * scale).clamp(0.0, cells);
    // NaN input clamps to NaN; map it to cell 0 so indices stay in range.
    let i = if g.is_nan() { 0 } else { (g.floor() as usize).min(n - 2) };
    (i, g - i as f64, if inside { scale } else { 0.0 })
}
