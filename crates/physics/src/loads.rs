//! External loads on the sheet and their consistent nodal load vectors: point forces
//! (a touch, spread over its contact disc), uniform pressure, and a change of gravity
//! (tilting the station moves gravity relative to the sheet).

use selvedge_types::load::LoadSpec;

use super::mesh::{gauss4, SheetMesh, DOFS_PER_NODE};

/// A force at a point of the sheet, optionally spread over a contact disc with the smooth
/// pressure profile of a fingertip pad, p(ρ) = 4F / (π r²) · (1 − ρ²/r²)³ (see
/// [`contact_pressure`]): it peaks at the centre and falls to zero at the rim with two
/// continuous derivatives, so the load has no edge that no smooth field could follow.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PointLoad {
    /// Material coordinates (s, t), metres.
    pub at: [f64; 2],
    /// Force (f_s, f_t, f_n), newtons, in the sheet frame.
    pub force: [f64; 3],
    /// Contact radius, metres; 0 is a point.
    pub radius: f64,
}

/// Everything pushing on the sheet at one instant, beyond the rest state.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct LoadCase {
    /// Point and contact forces.
    pub points: Vec<PointLoad>,
    /// Uniform pressure along +n, Pa.
    pub pressure: f64,
    /// Change of gravity from the rest state, sheet frame (s, t, n), m/s²; acts as the
    /// body force ρ_A Δg (the rest shape already balances the rest gravity).
    pub gravity_change: [f64; 3],
}

/// Nodal load vectors of the three displacement components (all dofs, fixed ones
/// included; the solver drops those).
#[derive(Debug, Clone, PartialEq)]
pub struct LoadVectors {
    /// Per component (u_s, u_t, u_n): one entry per dof of the mesh.
    pub components: [Vec<f64>; 3],
}

impl LoadVectors {
    /// Whether the in-plane components carry any load.
    pub fn has_in_plane(&self) -> bool {
        self.components[..2].iter().any(|c| c.iter().any(|&x| x != 0.0))
    }
}

impl LoadCase {
    /// The loads of a `load.toml`.
    pub fn from_spec(spec: &LoadSpec) -> Self {
        LoadCase {
            points: spec
                .point
                .iter()
                .map(|p| PointLoad { at: p.at_m, force: p.force_n, radius: p.radius_m.unwrap_or(0.0) })
                .collect(),
            pressure: spec.pressure.iter().map(|p| p.normal_pa).sum(),
            gravity_change: [0.0; 3],
        }
    }

    /// Consistent load vectors on `mesh` for a sheet of areal density `rho`. Non-finite
    /// forces are dropped (a device may send anything; nothing becomes NaN).
    pub fn vectors(&self, mesh: &SheetMesh, rho: f64) -> LoadVectors {
        let n = mesh.node_count() * DOFS_PER_NODE;
        let mut c = [vec![0.0; n], vec![0.0; n], vec![0.0; n]];
        for p in &self.points {
            if !(p.at.iter().chain(&p.force).all(|x| x.is_finite())) {
                continue;
            }
            for (pos, w) in contact_points(p, mesh) {
                let sh = mesh.shape(pos[0], pos[1]);
                for k in 0..16 {
                    for (comp, f) in p.force.iter().enumerate() {
                        c[comp][sh.dofs[k]] += w * f * sh.n[k];
                    }
                }
            }
        }
        let body =
            [rho * self.gravity_change[0], rho * self.gravity_change[1], rho * self.gravity_change[2] + self.pressure];
        if body.iter().any(|&b| b != 0.0 && b.is_finite()) {
            for ([s, t], wa) in mesh.quadrature() {
                let sh = mesh.shape(s, t);
                for k in 0..16 {
                    for comp in 0..3 {
                        if body[comp].is_finite() {
                            c[comp][sh.dofs[k]] += wa * body[comp] * sh.n[k];
                        }
                    }
                }
            }
        }
        LoadVectors { components: c }
    }
}

impl PointLoad {
    /// The derivatives of this load's transverse load vector (all dofs of `mesh`) with
    /// respect to its position s, its position t and its normal force f_n: what an
    /// adjoint solve contracts against to fit a contact load to observations. The contact
    /// quadrature moves rigidly with the load (its rule depends only on the radius and the
    /// element size at the centre, constant on a uniform mesh), so
    /// ∂f/∂s = f_n Σ w_q ∂N/∂s(p_q), ∂f/∂t likewise and ∂f/∂f_n = Σ w_q N(p_q).
    pub fn normal_load_gradients(&self, mesh: &SheetMesh) -> [Vec<f64>; 3] {
        let n = mesh.node_count() * DOFS_PER_NODE;
        let mut g = [vec![0.0; n], vec![0.0; n], vec![0.0; n]];
        if !(self.at.iter().all(|x| x.is_finite()) && self.force[2].is_finite()) {
            return g;
        }
        let f = self.force[2];
        for (pos, w) in contact_points(self, mesh) {
            let sh = mesh.shape(pos[0], pos[1]);
            for k in 0..16 {
                g[0][sh.dofs[k]] += w * f * sh.ns[k];
                g[1][sh.dofs[k]] += w * f * sh.nt[k];
                g[2][sh.dofs[k]] += w * sh.n[k];
            }
        }
        g
    }
}

/// The contact pressure per unit force at distance `rho` from the centre of a contact of
/// radius `r` (integrates to 1 over the disc).
pub fn contact_pressure(rho: f64, r: f64) -> f64 {
    if r.is_nan() || r <= 0.0 || rho >= r {
        return 0.0;
    }
    let x = 1.0 - (rho * rho) / (r * r);
    4.0 / (std::f64::consts::PI * r * r) * x * x * x
}

/// Quadrature points and weights (summing to 1) of a load's contact disc: the point
/// itself for radius 0, else a polar Gauss rule, fine enough for the mesh, weighted by
/// the contact profile.
pub fn contact_points(p: &PointLoad, mesh: &SheetMesh) -> Vec<([f64; 2], f64)> {
    let r = if p.radius.is_finite() { p.radius.max(0.0) } else { 0.0 };
    if r == 0.0 {
        return vec![(p.at, 1.0)];
    }
    let (ei, ej, _, _) = mesh.locate(p.at[0], p.at[1]);
    let (_, h) = mesh.element(ei, ej);
    let rings = ((2.0 * r / h[0].min(h[1])).ceil() as usize).clamp(1, 64);
    let (x, w) = gauss4();
    let angles = 16;
    let mut out = Vec::with_capacity(rings * 4 * angles);
    for ring in 0..rings {
        for g in 0..4 {
            let rho = r * (ring as f64 + x[g]) / rings as f64;
            let wr = w[g] * r / rings as f64 * rho;
            for a in 0..angles {
                let th = std::f64::consts::TAU * (a as f64 + 0.5) / angles as f64;
                let wt = std::f64::consts::TAU / angles as f64;
                out.push(([p.at[0] + rho * th.cos(), p.at[1] + rho * th.sin()], wr * wt * contact_pressure(rho, r)));
            }
        }
    }
    out
}
