//! What a fit varies, and how: parameters θ → a displacement field on the sheet
//! (u_n, unless a grid fits the in-plane part too: a press moves the fabric out of its
//! plane, and the in-plane part of a touch is below a millimetre), and the pullback
//! of the photometric gradient dL/d(node values) to dL/dθ.
//!
//! - [`GridBasis`]: u_n at every node of the sheet's own grid (the physics mesh's
//!   nodes), zero on edges that hold it (pinned, clamped). Many unknowns, so a prior: the
//!   sheet's bending energy, discretised by the 5-point Laplacian (`--basis grid`; with
//!   `--in-plane`, u_s and u_t too).
//! - [`ModeBasis`]: the K lowest transverse modes of the sheet (mass-normalised), u_n =
//!   Σ q_k φ_k: smooth and physically shaped by construction, but a fingertip's dent
//!   needs many of them (`--basis modes`).
//! - [`LoadBasis`]: one fingertip contact (position s, t and normal force f_n, fixed
//!   radius) through the static solver, so the result is an equilibrium of the sheet by
//!   construction; dL/dθ = λᵀ ∂f/∂θ with λ from one adjoint solve K λ = Eᵀ g (E the
//!   sampling of the solution at the field's nodes) (`--basis load`).
//! - [`NetworkBasis`](crate::network::NetworkBasis): the paper's deformation network,
//!   trained from the mechanics for a measured load, then fitted to the views with its
//!   physics loss kept in the objective (`--basis network`).

use selvedge_core::deform::NodalGradient;
use selvedge_physics::loads::PointLoad;
use selvedge_physics::mesh::DOFS_PER_NODE;
use selvedge_physics::sheet::{in_plane_fix, transverse_fix, EdgeFix};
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
    /// The deformation network's weights, with its physics loss (`network`).
    Network,
}

impl BasisKind {
    /// The `--basis` name.
    pub fn name(self) -> &'static str {
        match self {
            BasisKind::Grid => "grid",
            BasisKind::Modes => "modes",
            BasisKind::Load => "load",
            BasisKind::Network => "network",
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

/// Nodal values on the sheet's grid with the bending prior λ Σ (h² Δ_h u)² / N per
/// component: u_n only, or (`with_in_plane`) u_s, u_t and u_n (a wind's sway has a few
/// millimetres in plane, which a fine weave shows).
#[derive(Debug, Clone)]
pub struct GridBasis {
    nx: usize,
    ny: usize,
    size: [f64; 2],
    /// The components fitted (2 = u_n; 0, 1 the in-plane ones).
    components: Vec<usize>,
    /// Per component fitted, whether each node is free (not on an edge that holds it).
    free: Vec<Vec<bool>>,
    /// Weight of the prior.
    pub prior_weight: f64,
}

impl GridBasis {
    /// The sheet's grid, u_n only, nodes on held edges fixed at zero.
    pub fn new(sheet: &Sheet, prior_weight: f64) -> Self {
        Self::with_components(sheet, prior_weight, false)
    }

    /// As [`new`](Self::new), with u_s and u_t fitted too when `with_in_plane` (zero on
    /// edges that hold in-plane motion).
    pub fn with_components(sheet: &Sheet, prior_weight: f64, with_in_plane: bool) -> Self {
        let [nx, ny] = sheet_grid(sheet);
        let b = &sheet.boundary;
        let mask = |fix: fn(selvedge_types::scene::EdgeCondition) -> EdgeFix| {
            let held = |c| !matches!(fix(c), EdgeFix::None);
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
            free
        };
        let components = if with_in_plane { vec![0, 1, 2] } else { vec![2] };
        let free = components.iter().map(|&c| if c == 2 { mask(transverse_fix) } else { mask(in_plane_fix) }).collect();
        GridBasis { nx, ny, size: sheet.size, components, free, prior_weight }
    }

    /// Nodes along s and t.
    pub fn nodes(&self) -> [usize; 2] {
        [self.nx, self.ny]
    }

    fn nodes_total(&self) -> usize {
        self.nx * self.ny
    }
}

impl Basis for GridBasis {
    fn kind(&self) -> BasisKind {
        BasisKind::Grid
    }

    fn initial(&self) -> Vec<f64> {
        vec![0.0; self.components.len() * self.nodes_total()]
    }

    fn field(&self, params: &[f64]) -> Result<DisplacementField, FitError> {
        let mut f = DisplacementField::zeros(self.nx, self.ny, self.size[0], self.size[1])?;
        let n = self.nodes_total();
        for (k, &c) in self.components.iter().enumerate() {
            f.component_mut(c).copy_from_slice(&params[k * n..(k + 1) * n]);
        }
        Ok(f)
    }

    fn pullback(&self, _params: &[f64], grad: &NodalGradient) -> Result<Vec<f64>, FitError> {
        let mut out = Vec::with_capacity(self.components.len() * self.nodes_total());
        for (k, &c) in self.components.iter().enumerate() {
            out.extend(grad.components[c].iter().zip(&self.free[k]).map(|(g, f)| if *f { *g } else { 0.0 }));
        }
        Ok(out)
    }

    /// λ/N Σ_interior (h² Δ_h u)² per component, h² Δ_h u = u_E + u_W + u_N + u_S − 4 u_C
    /// on a square-ish grid (each direction scaled to the mean spacing): a discrete bending
    /// energy in metres², zero for any plane, so it bends nothing the views demand.
    fn prior(&self, params: &[f64], grad: &mut [f64]) -> f64 {
        let (nx, ny) = (self.nx, self.ny);
        let n = self.nodes_total();
        let hs = self.size[0] / (nx - 1) as f64;
        let ht = self.size[1] / (ny - 1) as f64;
        let h2 = hs * ht;
        let (ks, kt) = (h2 / (hs * hs), h2 / (ht * ht));
        let interior = ((nx.saturating_sub(2)) * (ny.saturating_sub(2))).max(1) as f64;
        let w = self.prior_weight / interior;
        let mut e = 0.0;
        for k in 0..self.components.len() {
            let (u, g) = (&params[k * n..(k + 1) * n], &mut grad[k * n..(k + 1) * n]);
            for j in 1..ny.saturating_sub(1) {
                for i in 1..nx.saturating_sub(1) {
                    let c = j * nx + i;
                    let l = ks * (u[c - 1] + u[c + 1] - 2.0 * u[c]) + kt * (u[c - nx] + u[c + nx] - 2.0 * u[c]);
                    e += w * l * l;
                    let d = 2.0 * w * l;
                    g[c - 1] += d * ks;
                    g[c + 1] += d * ks;
                    g[c - nx] += d * kt;
                    g[c + nx] += d * kt;
                    g[c] -= d * 2.0 * (ks + kt);
                }
            }
            for (gv, f) in g.iter_mut().zip(&self.free[k]) {
                if !f {
                    *gv = 0.0;
                }
            }
        }
        e
    }

    fn step_sizes(&self) -> Vec<f64> {
        // A millimetre of u_n per step; in plane a tenth of that (millimetres at most).
        self.components
            .iter()
            .flat_map(|&c| std::iter::repeat_n(if c == 2 { 1e-3 } else { 1e-4 }, self.nodes_total()))
            .collect()
    }

    fn project(&self, params: &mut [f64]) {
        let n = self.nodes_total();
        for k in 0..self.components.len() {
            for (p, f) in params[k * n..(k + 1) * n].iter_mut().zip(&self.free[k]) {
                if !f {
                    *p = 0.0;
                }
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

/// Elements along the longer side of a load fit's mesh: uniform (the load moves, so no
/// grading around it), the default size. Twice as fine changed nothing measurable (a
/// press 8 cm from the pinned edge: force −26 % at 48 and at 96; docs/benchmarks.md).
pub const LOAD_MESH: usize = DEFAULT_MESH;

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
    /// A contact of `radius` on `sheet`, solved on a uniform mesh of [`LOAD_MESH`]
    /// elements along the longer side, starting at `at` with the force that presses it
    /// `start_depth_m` deep.
    pub fn new(sheet: &Sheet, radius: f64, at: [f64; 2], start_depth_m: f64) -> Result<Self, FitError> {
        let solver = SheetSolver::new(sheet.clone(), SheetMesh::with_long_side(LOAD_MESH, sheet.size))?;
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

#[cfg(test)]
mod tests {
    use super::*;
    use selvedge_physics::{Material, Prestress};
    use selvedge_types::materials::MaterialValues;
    use selvedge_types::scene::{BoundarySpec, EdgeCondition};

    fn sheet() -> Sheet {
        let material = Material::new(MaterialValues {
            young_modulus_pa: 5e6,
            poisson_ratio: 0.3,
            areal_density_kg_m2: 0.2,
            thickness_m: 5e-4,
            bending_rigidity_n_m: None,
            damping_ratio: 0.02,
        })
        .unwrap_or_else(|e| panic!("{e}"));
        let boundary = BoundarySpec { t_max: EdgeCondition::Pinned, ..Default::default() };
        Sheet { size: [1.0, 1.4], boundary, material, prestress: Prestress::uniform([5.0, 5.0]) }
    }

    /// The pullback is the adjoint of the field map (⟨pullback(g), δθ⟩ = ⟨g, field(δθ)⟩
    /// for a linear basis), held nodes stay at zero, and the prior's gradient matches
    /// central differences — with and without the in-plane components.
    #[test]
    fn grid_pullback_is_the_adjoint_and_the_prior_gradient_is_exact() {
        for in_plane in [false, true] {
            let b = GridBasis::with_components(&sheet(), 1e-2, in_plane);
            let n = b.initial().len();
            assert_eq!(n, if in_plane { 3 } else { 1 } * b.nodes()[0] * b.nodes()[1]);
            let theta: Vec<f64> = (0..n).map(|k| 1e-3 * ((k * 7919 % 101) as f64 / 50.0 - 1.0)).collect();
            let mut projected = theta.clone();
            b.project(&mut projected);
            let field = b.field(&projected).unwrap_or_else(|e| panic!("{e}"));
            let [nx, ny] = b.nodes();
            // The pinned top row holds every fitted component at zero.
            for c in if in_plane { vec![0, 1, 2] } else { vec![2] } {
                assert!((0..nx).all(|i| field.component(c)[(ny - 1) * nx + i] == 0.0), "component {c}");
            }
            let mut g = NodalGradient::zeros_like(&field);
            for (c, comp) in g.components.iter_mut().enumerate() {
                for (k, v) in comp.iter_mut().enumerate() {
                    *v = ((k * 31 + c * 17) % 13) as f64 - 6.0;
                }
            }
            let pulled = b.pullback(&projected, &g).unwrap_or_else(|e| panic!("{e}"));
            let lhs: f64 = pulled.iter().zip(&projected).map(|(a, b)| a * b).sum();
            let rhs: f64 =
                (0..3).map(|c| g.components[c].iter().zip(field.component(c)).map(|(a, b)| a * b).sum::<f64>()).sum();
            assert!((lhs - rhs).abs() < 1e-12 * (1.0 + rhs.abs()), "in-plane {in_plane}: {lhs} vs {rhs}");
            let mut grad = vec![0.0; n];
            b.prior(&projected, &mut grad);
            for k in (0..n).step_by(n / 23 + 1).filter(|&k| grad[k] != 0.0) {
                let h = 1e-6;
                let (mut up, mut dn) = (projected.clone(), projected.clone());
                up[k] += h;
                dn[k] -= h;
                let (mut s1, mut s2) = (vec![0.0; n], vec![0.0; n]);
                let fd = (b.prior(&up, &mut s1) - b.prior(&dn, &mut s2)) / (2.0 * h);
                assert!(
                    (fd - grad[k]).abs() < 1e-6 * (1.0 + fd.abs()),
                    "in-plane {in_plane}, θ[{k}]: {fd} vs {}",
                    grad[k]
                );
            }
        }
    }
}
