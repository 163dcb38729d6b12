//! What a fit varies, and how: parameters θ → a displacement field on the sheet
//! (u_n only: a press or wind moves the fabric out of its plane; the in-plane part of
//! such loads is below a millimetre and the views barely constrain it), and the pullback
//! of the photometric gradient dL/d(node values) to dL/dθ.
//!
//! - [`GridBasis`]: u_n at every node of the sheet's own grid (the physics mesh's
//!   nodes), zero on edges that hold it (pinned, clamped). Many unknowns, so a prior: the
//!   sheet's bending energy, discretised by the 5-point Laplacian (`--basis grid`).
//! - [`ModeBasis`]: the K lowest transverse modes of the sheet (mass-normalised), u_n =
//!   Σ q_k φ_k: smooth and physically shaped by construction, but a fingertip's dent
//!   needs many of them (`--basis modes`).
//! - [`LoadBasis`]: one fingertip contact (position s, t and normal force f_n, fixed
//!   radius) through the static solver, so the result is an equilibrium of the sheet by
//!   construction; dL/dθ = λᵀ ∂f/∂θ with λ from one adjoint solve K λ = Eᵀ g (E the
//!   sampling of the solution at the field's nodes) (`--basis load`).

use selvedge_core::deform::NodalGradient;
use selvedge_physics::loads::PointLoad;
use selvedge_physics::mesh::DOFS_PER_NODE;
use selvedge_physics::sheet::{transverse_fix, EdgeFix};
use selvedge_physics::{LoadCase, ModalBasis, Sheet, SheetMesh, SheetSolver, DEFAULT_MESH};
use selvedge_types::scene::DisplacementField;

use crate::FitError;

/// Which basis a fit uses (`--basis`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum BasisKind {
    /// Nodal u_n with the bending prior.
    Grid,
    /// The sheet's lowest modes.
    Modes,
    /// A contact load through the solver.
    Load,
}

impl BasisKind {
    /// The `--basis` name.
    pub fn name(self) -> &'static str {
        match self {
            BasisKind::Grid => "grid",
            BasisKind::Modes => "modes",
            BasisKind::Load => "load",
        }
    }
}

/// Parameters → field, gradient → parameters (module docs).
pub trait Basis: Send + Sync {
    /// Which basis this is.
    fn kind(&self) -> BasisKind;
    /// The starting parameters (the sheet at rest, or a seeded load).
    fn initial(&self) -> Vec<f64>;
    /// The displacement field the parameters make.
    fn field(&self, params: &[f64]) -> Result<DisplacementField, FitError>;
    /// dL/dθ from dL/d(node values) of [`field`](Self::field)`(params)`.
    fn pullback(&self, params: &[f64], grad: &NodalGradient) -> Result<Vec<f64>, FitError>;
    /// The prior's value at `params`, its gradient added to `grad` (0 for none).
    fn prior(&self, _params: &[f64], _grad: &mut [f64]) -> f64 {
        0.0
    }
    /// The size of a sensible first step per parameter (Adam's step is this × the
    /// learning-rate factor): metres of peak displacement, or newtons.
    fn step_sizes(&self) -> Vec<f64>;
    /// Why the fitted parameters say nothing even where the loss's curvature is fine (e.g.
    /// a load whose force is within noise of zero leaves its position meaningless), from
    /// the parameters and their standard errors; `None` when there is no such reason.
    fn undetermined_reason(&self, _params: &[f64], _standard_errors: &[f64]) -> Option<String> {
        None
    }
    /// Keeps parameters admissible after a step (a load on the sheet, a force that
    /// pushes; nodes on held edges at zero).
    fn project(&self, _params: &mut [f64]) {}
}

/// The node grid fields are written on: the physics mesh's nodes for `DEFAULT_MESH`
/// elements along the longer side (what `physics solve` writes).
pub fn sheet_grid(sheet: &Sheet) -> [usize; 2] {
    SheetMesh::with_long_side(DEFAULT_MESH, sheet.size).nodes()
}

/// Nodal u_n on the sheet's grid with the bending prior λ Σ (h² Δ_h u)² / N.
#[derive(Debug, Clone)]
pub struct GridBasis {
    nx: usize,
    ny: usize,
    size: [f64; 2],
    /// Whether each node is free (not on an edge that holds u_n).
    free: Vec<bool>,
    /// Weight of the prior.
    pub prior_weight: f64,
}

impl GridBasis {
    /// The sheet's grid, nodes on held edges fixed at zero.
    pub fn new(sheet: &Sheet, prior_weight: f64) -> Self {
        let [nx, ny] = sheet_grid(sheet);
        let b = &sheet.boundary;
        let held = |c| !matches!(transverse_fix(c), EdgeFix::None);
        let mut free = vec![true; nx * ny];
        for j in 0..ny {
            for i in 0..nx {
                let on = (i == 0 && held(b.s_min))
                    || (i + 1 == nx && held(b.s_max))
                    || (j == 0 && held(b.t_min))
                    || (j + 1 == ny && held(b.t_max));
                free[j * nx + i] = !on;
            }
        }
        GridBasis { nx, ny, size: sheet.size, free, prior_weight }
    }

    /// Nodes along s and t.
    pub fn nodes(&self) -> [usize; 2] {
        [self.nx, self.ny]
    }
}

impl Basis for GridBasis {
    fn kind(&self) -> BasisKind {
        BasisKind::Grid
    }

    fn initial(&self) -> Vec<f64> {
        vec![0.0; self.nx * self.ny]
    }

    fn field(&self, params: &[f64]) -> Result<DisplacementField, FitError> {
        let mut f = DisplacementField::zeros(self.nx, self.ny, self.size[0], self.size[1])?;
        f.component_mut(2).copy_from_slice(params);
        Ok(f)
    }

    fn pullback(&self, _params: &[f64], grad: &NodalGradient) -> Result<Vec<f64>, FitError> {
        Ok(grad.components[2].iter().zip(&self.free).map(|(g, f)| if *f { *g } else { 0.0 }).collect())
    }

    /// λ/N Σ_interior (h² Δ_h u)² with h² Δ_h u = u_E + u_W + u_N + u_S − 4 u_C on a
    /// square-ish grid (each direction scaled to the mean spacing): a discrete bending
    /// energy in metres², zero for any plane, so it bends nothing the views demand.
    fn prior(&self, params: &[f64], grad: &mut [f64]) -> f64 {
        let (nx, ny) = (self.nx, self.ny);
        let hs = self.size[0] / (nx - 1) as f64;
        let ht = self.size[1] / (ny - 1) as f64;
        let h2 = hs * ht;
        let (ks, kt) = (h2 / (hs * hs), h2 / (ht * ht));
        let interior = ((nx.saturating_sub(2)) * (ny.saturating_sub(2))).max(1) as f64;
        let w = self.prior_weight / interior;
        let mut e = 0.0;
        for j in 1..ny.saturating_sub(1) {
            for i in 1..nx.saturating_sub(1) {
                let c = j * nx + i;
                let l = ks * (params[c - 1] + params[c + 1] - 2.0 * params[c])
                    + kt * (params[c - nx] + params[c + nx] - 2.0 * params[c]);
                e += w * l * l;
                let d = 2.0 * w * l;
                grad[c - 1] += d * ks;
                grad[c + 1] += d * ks;
                grad[c - nx] += d * kt;
                grad[c + nx] += d * kt;
                grad[c] -= d * 2.0 * (ks + kt);
            }
        }
        for (g, f) in grad.iter_mut().zip(&self.free) {
            if !f {
                *g = 0.0;
            }
        }
        e
    }

    fn step_sizes(&self) -> Vec<f64> {
        vec![1e-3; self.nx * self.ny]
    }

    fn project(&self, params: &mut [f64]) {
        for (p, f) in params.iter_mut().zip(&self.free) {
            if !f {
                *p = 0.0;
            }
        }
    }
}

/// u_n = Σ q_k φ_k over the sheet's lowest modes, sampled on the sheet's grid.
#[derive(Debug, Clone)]
pub struct ModeBasis {
    nx: usize,
    ny: usize,
    size: [f64; 2],
    /// Mode values at the grid nodes, node-major: `[node * K + k]`.
    values: Vec<f64>,
    count: usize,
    /// Largest |φ_k| over the nodes, per mode.
    peaks: Vec<f64>,
    frequencies_hz: Vec<f64>,
}

impl ModeBasis {
    /// The `count` lowest modes of `sheet` on the default mesh.
    pub fn new(sheet: &Sheet, count: usize) -> Result<Self, FitError> {
        let solver = SheetSolver::new(sheet.clone(), SheetMesh::with_long_side(DEFAULT_MESH, sheet.size))?;
        let modes = ModalBasis::compute(&solver, count)?;
        let [nx, ny] = sheet_grid(sheet);
        let k = modes.len();
        let grid = DisplacementField::zeros(nx, ny, sheet.size[0], sheet.size[1])?;
        let mut values = vec![0.0; nx * ny * k];
        let mut peaks = vec![0.0f64; k];
        for j in 0..ny {
            for i in 0..nx {
                let node = j * nx + i;
                for (m, peak) in peaks.iter_mut().enumerate() {
                    let v = modes.shape_at(m, grid.node_s(i), grid.node_t(j));
                    values[node * k + m] = v;
                    *peak = peak.max(v.abs());
                }
            }
        }
        Ok(ModeBasis { nx, ny, size: sheet.size, values, count: k, peaks, frequencies_hz: modes.frequencies_hz() })
    }

    /// Number of modes.
    pub fn len(&self) -> usize {
        self.count
    }

    /// Whether there are no modes.
    pub fn is_empty(&self) -> bool {
        self.count == 0
    }

    /// The modes' frequencies, Hz.
    pub fn frequencies_hz(&self) -> &[f64] {
        &self.frequencies_hz
    }
}

impl Basis for ModeBasis {
    fn kind(&self) -> BasisKind {
        BasisKind::Modes
    }

    fn initial(&self) -> Vec<f64> {
        vec![0.0; self.count]
    }

    fn field(&self, params: &[f64]) -> Result<DisplacementField, FitError> {
        let mut f = DisplacementField::zeros(self.nx, self.ny, self.size[0], self.size[1])?;
        let k = self.count;
        for (node, u) in f.component_mut(2).iter_mut().enumerate() {
            *u = (0..k).map(|m| params[m] * self.values[node * k + m]).sum();
        }
        Ok(f)
    }

    fn pullback(&self, _params: &[f64], grad: &NodalGradient) -> Result<Vec<f64>, FitError> {
        let k = self.count;
        let mut g = vec![0.0; k];
        for (node, gn) in grad.components[2].iter().enumerate() {
            for (m, gm) in g.iter_mut().enumerate() {
                *gm += gn * self.values[node * k + m];
            }
        }
        Ok(g)
    }

    fn step_sizes(&self) -> Vec<f64> {
        self.peaks.iter().map(|p| 1e-3 / p.max(1e-12)).collect()
    }
}

/// One fingertip contact through the static solver: θ = (s, t, f_n).
#[derive(Debug)]
pub struct LoadBasis {
    solver: SheetSolver,
    nx: usize,
    ny: usize,
    radius: f64,
    start: [f64; 3],
    /// Peak |u_n| per newton at the start position (sets the force's step size).
    compliance: f64,
}

impl LoadBasis {
    /// A contact of `radius` on `sheet`, solved on a uniform mesh of the default size,
    /// starting at `at` with the force that presses it `start_depth_m` deep.
    pub fn new(sheet: &Sheet, radius: f64, at: [f64; 2], start_depth_m: f64) -> Result<Self, FitError> {
        let solver = SheetSolver::new(sheet.clone(), SheetMesh::with_long_side(DEFAULT_MESH, sheet.size))?;
        let [nx, ny] = sheet_grid(sheet);
        let at = [at[0].clamp(0.0, sheet.size[0]), at[1].clamp(0.0, sheet.size[1])];
        let unit = solver.solve(&LoadCase {
            points: vec![PointLoad { at, force: [0.0, 0.0, -1.0], radius }],
            ..Default::default()
        })?;
        let (peak, _) = unit.max_abs_normal(&[at]);
        let compliance = peak.max(1e-12);
        let start = [at[0], at[1], -start_depth_m / compliance];
        Ok(LoadBasis { solver, nx, ny, radius, start, compliance })
    }

    /// The contact the parameters describe.
    pub fn load(&self, params: &[f64]) -> PointLoad {
        PointLoad { at: [params[0], params[1]], force: [0.0, 0.0, params[2]], radius: self.radius }
    }

    /// The contact radius, metres.
    pub fn radius(&self) -> f64 {
        self.radius
    }

    fn node_coords(&self, i: usize, j: usize) -> [f64; 2] {
        let [w, h] = self.solver.sheet().size;
        let s = if i + 1 == self.nx { w } else { w * i as f64 / (self.nx - 1) as f64 };
        let t = if j + 1 == self.ny { h } else { h * j as f64 / (self.ny - 1) as f64 };
        [s, t]
    }
}

impl Basis for LoadBasis {
    fn kind(&self) -> BasisKind {
        BasisKind::Load
    }

    fn initial(&self) -> Vec<f64> {
        self.start.to_vec()
    }

    fn field(&self, params: &[f64]) -> Result<DisplacementField, FitError> {
        let u = self.solver.solve(&LoadCase { points: vec![self.load(params)], ..Default::default() })?;
        let mut f = u.to_field([self.nx, self.ny])?;
        // u_n only (module docs): the in-plane part of a normal load is zero anyway.
        f.component_mut(0).fill(0.0);
        f.component_mut(1).fill(0.0);
        Ok(f)
    }

    fn pullback(&self, params: &[f64], grad: &NodalGradient) -> Result<Vec<f64>, FitError> {
        let mesh = self.solver.mesh();
        let mut g_dofs = vec![0.0; mesh.node_count() * DOFS_PER_NODE];
        for j in 0..self.ny {
            for i in 0..self.nx {
                let g = grad.components[2][j * self.nx + i];
                if g == 0.0 {
                    continue;
                }
                let [s, t] = self.node_coords(i, j);
                let sh = mesh.shape(s, t);
                for k in 0..16 {
                    g_dofs[sh.dofs[k]] += g * sh.n[k];
                }
            }
        }
        let lambda = self.solver.solve_transverse(&g_dofs)?;
        let df = self.load(params).normal_load_gradients(mesh);
        Ok(df.iter().map(|d| d.iter().zip(&lambda).map(|(a, b)| a * b).sum()).collect())
    }

    fn step_sizes(&self) -> Vec<f64> {
        vec![5e-3, 5e-3, 2e-3 / self.compliance]
    }

    fn undetermined_reason(&self, params: &[f64], standard_errors: &[f64]) -> Option<String> {
        let (f, e) = (params[2].abs(), standard_errors[2]);
        (f < 3.0 * e).then(|| {
            format!(
                "the fitted force {:.3e} N is within 3 standard errors ({e:.1e} N) of none: the views show no press",
                params[2]
            )
        })
    }

    fn project(&self, params: &mut [f64]) {
        let [w, h] = self.solver.sheet().size;
        params[0] = params[0].clamp(0.0, w);
        params[1] = params[1].clamp(0.0, h);
    }
}
