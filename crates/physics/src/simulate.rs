//! The 1 kHz stepping loop: modal dynamics driven by a constant load and an optional
//! gust model, read out as [`DeformationState`]s with the region that moved since the
//! last one (DESIGN §2, §7). The `physics simulate` command and the station both run it.

use selvedge_types::scene::DisplacementField;
use selvedge_types::{DeformationState, MaterialRegion, SheetChange, Timestamp};

use crate::dynamics::ModalDynamics;
use crate::loads::LoadCase;
use crate::mesh::DOFS_PER_NODE;
use crate::modes::ModalBasis;
use crate::solver::{SheetDisplacement, SheetSolver};
use crate::wind::{add_wind_forces, Wind};
use crate::PhysicsError;

/// The physics rate of the station: one step every millisecond.
pub const STEP_S: f64 = 1e-3;

/// Default threshold below which a node's displacement change is not "dirty": 10 µm, far
/// below a pixel's footprint on the fabric (~2 mm at 512²) and far above f64 rounding.
pub const DIRTY_EPSILON_M: f64 = 1e-5;

/// How a [`Simulation`] is set up.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SimulationConfig {
    /// Modes kept in the modal basis.
    pub modes: usize,
    /// Step, seconds ([`STEP_S`] at the station).
    pub step_s: f64,
    /// A node whose displacement moved by more than this (metres, Euclidean) since the
    /// last published state marks the region around it dirty.
    pub dirty_epsilon_m: f64,
}

impl Default for SimulationConfig {
    fn default() -> Self {
        SimulationConfig { modes: 64, step_s: STEP_S, dirty_epsilon_m: DIRTY_EPSILON_M }
    }
}

/// The sheet in motion: modal oscillators advanced one fixed step at a time under a
/// constant load plus wind, and the displacement field read out on demand.
///
/// ```
/// use selvedge_physics::{LoadCase, Material, PointLoad, Prestress, Sheet, SheetMesh, SheetSolver};
/// use selvedge_physics::{Simulation, SimulationConfig};
/// use selvedge_types::materials::MaterialValues;
/// use selvedge_types::scene::{BoundarySpec, EdgeCondition};
/// use selvedge_types::SheetChange;
/// // A 0.5 × 0.7 m silk hanging from its top edge, on a coarse mesh.
/// let silk = MaterialValues {
///     young_modulus_pa: 5e7, poisson_ratio: 0.3, areal_density_kg_m2: 0.07, thickness_m: 1e-4,
///     bending_rigidity_n_m: Some(2e-6), damping_ratio: 0.03,
/// };
/// let boundary = BoundarySpec { t_max: EdgeCondition::Pinned, ..Default::default() };
/// let mut sheet = Sheet { size: [0.5, 0.7], boundary, material: Material::new(silk)?, prestress: Prestress::NONE };
/// sheet.prestress = sheet.gravity_prestress([0.0, 0.0], [0.0, -9.81]);
/// let solver = SheetSolver::new(sheet.clone(), SheetMesh::with_long_side(8, sheet.size))?;
/// let mut sim = Simulation::new(&solver, &SimulationConfig { modes: 8, ..Default::default() })?;
/// let press = PointLoad { at: [0.25, 0.35], force: [0.0, 0.0, -0.2], radius: 0.02 };
/// sim.set_constant_load(&LoadCase { points: vec![press], ..Default::default() });
/// let rest = sim.state()?; // the first state: the whole sheet counts as changed
/// for _ in 0..33 {
///     sim.step(); // 1 ms each
/// }
/// let now = sim.state()?;
/// assert_eq!(rest.dirty, SheetChange::Everywhere);
/// assert!(matches!(now.dirty, SheetChange::Within(r) if r.contains(0.25, 0.35)));
/// assert!(now.displacement.max_abs() > 0.0);
/// # Ok::<(), selvedge_physics::PhysicsError>(())
/// ```
#[derive(Debug, Clone)]
pub struct Simulation {
    basis: ModalBasis,
    dynamics: ModalDynamics,
    constant: Vec<f64>,
    wind: Option<(Wind, Vec<[f64; 3]>)>,
    forces: Vec<f64>,
    /// Node values (u_s, u_t, u_n) of the quasi-static part of the held load's response
    /// that the kept modes miss ([`Simulation::hold_load`]); empty when none is held.
    quasi_static: [Vec<f64>; 3],
    steps: u64,
    field: DisplacementField,
    published: Option<DisplacementField>,
    epsilon: f64,
}

impl Simulation {
    /// The sheet of `solver` at rest, with `config.modes` modes.
    pub fn new(solver: &SheetSolver, config: &SimulationConfig) -> Result<Self, PhysicsError> {
        if config.modes == 0 {
            return Err(PhysicsError::Unsupported("a simulation needs at least one mode".into()));
        }
        if !(config.dirty_epsilon_m.is_finite() && config.dirty_epsilon_m >= 0.0) {
            return Err(PhysicsError::Numerical(format!(
                "dirty threshold must be finite and >= 0 (found {})",
                config.dirty_epsilon_m
            )));
        }
        let basis = ModalBasis::compute(solver, config.modes)?;
        let dynamics = ModalDynamics::new(&basis, config.step_s)?;
        let [ni, nj] = basis.mesh().nodes();
        let size = basis.mesh().size;
        let field = DisplacementField::zeros(ni, nj, size[0], size[1])?;
        let n = basis.len();
        Ok(Simulation {
            basis,
            dynamics,
            constant: vec![0.0; n],
            wind: None,
            forces: vec![0.0; n],
            quasi_static: [Vec::new(), Vec::new(), Vec::new()],
            steps: 0,
            field,
            published: None,
            epsilon: config.dirty_epsilon_m,
        })
    }

    /// Holds `load` on the sheet from now on (replacing the previous constant load), felt
    /// by the kept modes only.
    pub fn set_constant_load(&mut self, load: &LoadCase) {
        self.basis.modal_forces(load, &mut self.constant);
        self.quasi_static.iter_mut().for_each(Vec::clear);
    }

    /// Holds `load` from now on, with `full` its static solution on this simulation's
    /// mesh (`SheetSolver::solve` of the solver the simulation was made from). The modes
    /// feel its modal forces; what they miss follows the load at once: the transverse
    /// mode-acceleration correction ([`crate::static_correction`]) and the in-plane
    /// response, whose membrane modes ring far above any frame rate. The settled dent
    /// under a press is then the static one, not ~25 % short of it. Call it when the load
    /// changes (a contact lands, moves or lifts), not every step: it costs a sum over the
    /// modes per node.
    pub fn hold_load(&mut self, load: &LoadCase, full: &SheetDisplacement) -> Result<(), PhysicsError> {
        if full.mesh() != self.basis.mesh() {
            return Err(PhysicsError::Unsupported(
                "hold_load: the static solution is on another mesh than the modal basis".into(),
            ));
        }
        self.basis.modal_forces(load, &mut self.constant);
        let omega = self.basis.angular_frequencies();
        let kk = self.basis.len();
        let vals = self.basis.node_values();
        let nodes = self.basis.mesh().node_count();
        let mut qs: [Vec<f64>; 3] =
            std::array::from_fn(|c| full.component(c).iter().step_by(DOFS_PER_NODE).copied().collect());
        for (node, un) in qs[2].iter_mut().enumerate().take(nodes) {
            let row = &vals[node * kk..(node + 1) * kk];
            for k in 0..kk {
                if omega[k] > 0.0 {
                    *un -= self.constant[k] / (omega[k] * omega[k]) * row[k];
                }
            }
        }
        if qs.iter().flatten().any(|v| !v.is_finite()) {
            return Err(PhysicsError::Numerical("hold_load: the quasi-static response is not finite".into()));
        }
        self.quasi_static = qs;
        Ok(())
    }

    /// Lets go of `load` now: the sheet starts where `load` held it at rest (each kept
    /// mode at its static amplitude F_k / ω_k², at rest) and from here on nothing holds it,
    /// so it rings down freely (a released press). The held part the kept modes miss is
    /// let go too: it lives in modes above the kept band, which ring out within a few
    /// of their short periods.
    pub fn release(&mut self, load: &LoadCase) {
        let mut f = vec![0.0; self.basis.len()];
        self.basis.modal_forces(load, &mut f);
        let omega = self.basis.angular_frequencies();
        let q: Vec<f64> = f.iter().zip(&omega).map(|(fk, w)| if *w > 0.0 { fk / (w * w) } else { 0.0 }).collect();
        self.dynamics.set_state(&q, &vec![0.0; q.len()]);
        self.constant.iter_mut().for_each(|c| *c = 0.0);
        self.quasi_static.iter_mut().for_each(Vec::clear);
    }

    /// Blows `wind` on the sheet from now on (`None`: still air).
    pub fn set_wind(&mut self, wind: Option<Wind>) {
        self.wind = wind.map(|w| {
            let patterns = w.modal_patterns(&self.basis);
            (w, patterns)
        });
    }

    /// The modal basis the motion is expressed in.
    pub fn basis(&self) -> &ModalBasis {
        &self.basis
    }

    /// Steps taken so far.
    pub fn steps(&self) -> u64 {
        self.steps
    }

    /// Simulated time, seconds since the start.
    pub fn time_s(&self) -> f64 {
        self.steps as f64 * self.dynamics.dt()
    }

    /// Advances one step; the wind's force is held over the step at its midpoint value.
    pub fn step(&mut self) {
        self.forces.copy_from_slice(&self.constant);
        if let Some((w, p)) = &self.wind {
            add_wind_forces(w, p, self.time_s() + 0.5 * self.dynamics.dt(), &mut self.forces);
        }
        self.dynamics.step(&self.forces);
        self.steps += 1;
    }

    /// The displacement now (on the modal mesh's nodes), without publishing it.
    pub fn displacement(&mut self) -> Result<&DisplacementField, PhysicsError> {
        self.read_out()?;
        Ok(&self.field)
    }

    /// The modal displacement plus the held quasi-static part, into `self.field`.
    fn read_out(&mut self) -> Result<(), PhysicsError> {
        self.dynamics.displacement_into(&self.basis, &mut self.field)?;
        if self.quasi_static[2].is_empty() {
            return Ok(());
        }
        let ni = self.field.nx();
        for j in 0..self.field.ny() {
            for i in 0..ni {
                let node = self.basis.mesh().node(i, j);
                let un = self.field.u_n()[i + j * ni];
                let [a, b, c] = [&self.quasi_static[0], &self.quasi_static[1], &self.quasi_static[2]];
                self.field.set_node(i, j, [a[node], b[node], un + c[node]]);
            }
        }
        Ok(())
    }

    /// The state now, stamped with the simulated time, and with the region whose
    /// displacement moved by more than the dirty threshold since the last state this
    /// returned (the whole sheet the first time).
    pub fn state(&mut self) -> Result<DeformationState, PhysicsError> {
        self.read_out()?;
        let dirty = match &self.published {
            None => SheetChange::Everywhere,
            Some(old) => changed_region(old, &self.field, self.epsilon),
        };
        self.published = Some(self.field.clone());
        Ok(DeformationState { time: Timestamp::from_secs_f64(self.time_s()), displacement: self.field.clone(), dirty })
    }
}

/// The material rectangle covering every node of `new` that moved by more than
/// `epsilon` from `old` (same grid), widened by one node spacing each way because the
/// field is bilinear between nodes; non-finite changes count as moved.
pub fn changed_region(old: &DisplacementField, new: &DisplacementField, epsilon: f64) -> SheetChange {
    if old.nx() != new.nx() || old.ny() != new.ny() {
        return SheetChange::Everywhere;
    }
    let (nx, ny) = (new.nx(), new.ny());
    let mut bounds: Option<[usize; 4]> = None;
    for j in 0..ny {
        for i in 0..nx {
            let (a, b) = (old.node(i, j), new.node(i, j));
            let d = ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt();
            if d > epsilon || !d.is_finite() {
                let r = bounds.get_or_insert([i, i, j, j]);
                *r = [r[0].min(i), r[1].max(i), r[2].min(j), r[3].max(j)];
            }
        }
    }
    match bounds {
        None => SheetChange::Nowhere,
        Some([i0, i1, j0, j1]) => SheetChange::Within(MaterialRegion {
            s_min: new.node_s(i0.saturating_sub(1)),
            s_max: new.node_s((i1 + 1).min(nx - 1)),
            t_min: new.node_t(j0.saturating_sub(1)),
            t_max: new.node_t((j1 + 1).min(ny - 1)),
        }),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::tests::{hanging, material};
    use crate::PointLoad;

    /// A 0.6 × 0.8 m silk-like sheet pinned along its top edge, on a coarse mesh.
    fn press_solver() -> SheetSolver {
        hanging([0.6, 0.8], material(1e8, 0.3, 0.06, 2e-4, Some(1e-5), 0.05), 10)
    }

    #[test]
    fn a_press_rings_and_the_dirty_region_follows_it() {
        let solver = press_solver();
        let config = SimulationConfig { modes: 12, ..Default::default() };
        let mut sim = Simulation::new(&solver, &config).unwrap_or_else(|e| panic!("{e}"));
        let first = sim.state().unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(first.dirty, SheetChange::Everywhere);
        assert_eq!(first.displacement.max_abs(), 0.0);
        // At rest with no load nothing moves: the next state is clean.
        sim.step();
        assert_eq!(sim.state().unwrap_or_else(|e| panic!("{e}")).dirty, SheetChange::Nowhere);
        let size = solver.sheet().size;
        let at = [0.5 * size[0], 0.5 * size[1]];
        let load =
            LoadCase { points: vec![PointLoad { at, force: [0.0, 0.0, -1.0], radius: 0.02 }], ..Default::default() };
        sim.set_constant_load(&load);
        for _ in 0..20 {
            sim.step();
        }
        let pressed = sim.state().unwrap_or_else(|e| panic!("{e}"));
        assert!(pressed.displacement.max_abs() > 0.0);
        assert!((pressed.time.as_secs_f64() - 0.021).abs() < 1e-9, "{:?}", pressed.time);
        match pressed.dirty {
            SheetChange::Within(r) => assert!(r.contains(0.5 * size[0], 0.5 * size[1]), "{r:?}"),
            other => panic!("expected a dirty region, got {other:?}"),
        }
    }

    #[test]
    fn a_held_load_settles_on_the_static_solution_and_in_plane_follows_at_once() {
        // Heavily damped, so 20 s of steps settle every kept mode.
        let solver = hanging([0.6, 0.8], material(1e8, 0.3, 0.06, 2e-4, Some(1e-5), 0.9), 10);
        let mut sim = Simulation::new(&solver, &SimulationConfig { modes: 12, ..Default::default() })
            .unwrap_or_else(|e| panic!("{e}"));
        let at = [0.3, 0.4];
        let load =
            LoadCase { points: vec![PointLoad { at, force: [0.3, 0.0, -1.0], radius: 0.03 }], ..Default::default() };
        let full = solver.solve(&load).unwrap_or_else(|e| panic!("{e}"));
        sim.hold_load(&load, &full).unwrap_or_else(|e| panic!("{e}"));
        // At once: the in-plane part is the static one, the transverse part only what the
        // modes miss (the modes start at rest).
        let nodes = solver.mesh().nodes();
        let want = full.to_field(nodes).unwrap_or_else(|e| panic!("{e}"));
        let now = sim.displacement().unwrap_or_else(|e| panic!("{e}")).clone();
        let diff = |a: &[f64], b: &[f64]| a.iter().zip(b).map(|(x, y)| (x - y).abs()).fold(0.0, f64::max);
        let peak_s = want.u_s().iter().fold(0.0f64, |m, v| m.max(v.abs()));
        assert!(peak_s > 0.0);
        assert!(diff(now.u_s(), want.u_s()) <= 1e-9 * peak_s, "in-plane is not the static response");
        let peak_n = want.u_n().iter().fold(0.0f64, |m, v| m.max(v.abs()));
        assert!(diff(now.u_n(), want.u_n()) > 0.1 * peak_n, "the modes should not have responded yet");
        for _ in 0..20_000 {
            sim.step();
        }
        let settled = sim.displacement().unwrap_or_else(|e| panic!("{e}")).clone();
        let err = diff(settled.u_n(), want.u_n());
        assert!(err <= 1e-6 * peak_n, "settled dent off the static one by {err:e} m of {peak_n:e} m");
        // Another mesh's solution is refused; a modal-only load clears the correction.
        let other = hanging([0.6, 0.8], material(1e8, 0.3, 0.06, 2e-4, Some(1e-5), 0.9), 8);
        assert!(sim.hold_load(&load, &other.solve(&load).unwrap_or_else(|e| panic!("{e}"))).is_err());
        sim.set_constant_load(&LoadCase::default());
        assert_eq!(
            sim.displacement().unwrap_or_else(|e| panic!("{e}")).u_s().iter().fold(0.0f64, |m, v| m.max(v.abs())),
            0.0
        );
    }

    #[test]
    fn a_released_press_starts_at_its_modal_dent_and_rings_down() {
        let solver = press_solver();
        let mut sim = Simulation::new(&solver, &SimulationConfig { modes: 12, ..Default::default() })
            .unwrap_or_else(|e| panic!("{e}"));
        let size = solver.sheet().size;
        let load = LoadCase {
            points: vec![PointLoad { at: [0.5 * size[0], 0.5 * size[1]], force: [0.0, 0.0, -1.0], radius: 0.03 }],
            ..Default::default()
        };
        sim.release(&load);
        let start = sim.displacement().unwrap_or_else(|e| panic!("{e}")).clone();
        let peak = start.max_abs();
        assert!(peak > 0.0);
        // The start is the modal static solution: F_k / ω_k² per mode.
        let mut f = vec![0.0; sim.basis().len()];
        sim.basis().modal_forces(&load, &mut f);
        let omega = sim.basis().angular_frequencies();
        let (i, j) = (start.nx() / 2, start.ny() / 2);
        let node = sim.basis().mesh().node(i, j);
        let want: f64 =
            (0..f.len()).map(|k| f[k] / (omega[k] * omega[k]) * sim.basis().node_values()[node * f.len() + k]).sum();
        assert!((start.node(i, j)[2] - want).abs() <= 1e-12 * peak.max(1e-30), "{} vs {want}", start.node(i, j)[2]);
        // Free and damped (ζ = 0.05): the energy falls and never grows.
        let mut last = f64::INFINITY;
        let mut energies = Vec::new();
        for _ in 0..20 {
            for _ in 0..100 {
                sim.step();
            }
            let e = sim.dynamics.energy();
            assert!(e <= last * (1.0 + 1e-12), "energy grew: {e} after {last}");
            last = e;
            energies.push(e);
        }
        assert!(energies[19] < 0.5 * energies[0], "{energies:?}");
    }

    #[test]
    fn changed_region_pads_by_a_node_and_flags_non_finite() {
        let old = DisplacementField::zeros(5, 4, 1.0, 0.6).unwrap_or_else(|e| panic!("{e}"));
        let mut new = old.clone();
        assert_eq!(changed_region(&old, &new, 1e-5), SheetChange::Nowhere);
        new.set_node(2, 1, [0.0, 0.0, 2e-5]);
        let want = MaterialRegion { s_min: 0.25, s_max: 0.75, t_min: 0.0, t_max: 0.4 };
        match changed_region(&old, &new, 1e-5) {
            SheetChange::Within(r) => {
                for (a, b) in
                    [(r.s_min, want.s_min), (r.s_max, want.s_max), (r.t_min, want.t_min), (r.t_max, want.t_max)]
                {
                    assert!((a - b).abs() < 1e-12, "{r:?} vs {want:?}");
                }
            }
            other => panic!("{other:?}"),
        }
        // Below the threshold: clean.
        assert_eq!(changed_region(&old, &new, 1e-4), SheetChange::Nowhere);
        new.set_node(4, 3, [f64::NAN, 0.0, 0.0]);
        match changed_region(&old, &new, 1e-4) {
            SheetChange::Within(r) => assert!(r.contains(1.0, 0.6) && !r.contains(0.5, 0.1), "{r:?}"),
            other => panic!("{other:?}"),
        }
        let other_grid = DisplacementField::zeros(3, 3, 1.0, 0.6).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(changed_region(&old, &other_grid, 1e-5), SheetChange::Everywhere);
    }
}
