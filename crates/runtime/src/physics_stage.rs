//! The physics stage: the fabric's 1 kHz modal dynamics under the loads interaction
//! sends, with the quasi-static part (static correction and in-plane response) refreshed
//! when a contact lands, lifts, moves on the fabric or changes its force by more than the
//! configured amounts, and every press scaled down to the configured deepest static dent.
//! The static response comes from the sheet solver, or with `deformation = "network"`
//! from the deformation network ([`crate::network_deformer`]).

use selvedge_physics::{LoadCase, PhysicsError, SheetSolver, Simulation, SimulationConfig};
use selvedge_types::DeformationState;

use crate::config::{DeformationSource, ForceConfig, PhysicsConfig};
use crate::network_deformer::{NetworkCounts, NetworkDeformer};

/// Counts of what the stage did.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize)]
pub struct PhysicsCounts {
    /// Steps taken (one per tick).
    pub steps: u64,
    /// Static solves (the held load refreshed).
    pub refreshes: u64,
    /// Loads scaled down to the deepest allowed dent.
    pub clamped: u64,
    /// States whose ringing overshot the deepest allowed dent, shown scaled down to it.
    pub states_clamped: u64,
    /// Loads refused (not finite, or a solve that failed): the last good one was kept.
    pub refused: u64,
}

/// The physics stage (see the module docs).
#[derive(Debug)]
pub struct PhysicsStage {
    solver: SheetSolver,
    network: Option<NetworkDeformer>,
    sim: Simulation,
    held: LoadCase,
    asked: LoadCase,
    p: PhysicsConfig,
    max_depth_m: f64,
    counts: PhysicsCounts,
    /// Step of the last refresh.
    refreshed_at: Option<u64>,
}

impl PhysicsStage {
    /// The sheet of `solver` at rest, with `p.modes` modes (and the deformation network
    /// trained, with `deformation = "network"`).
    pub fn new(solver: SheetSolver, p: PhysicsConfig, force: &ForceConfig) -> Result<Self, PhysicsError> {
        let sim = Simulation::new(&solver, &SimulationConfig { modes: p.modes, ..Default::default() })?;
        let network = match p.deformation {
            DeformationSource::Modal => None,
            DeformationSource::Network => Some(NetworkDeformer::new(&solver, p.network)?),
        };
        Ok(PhysicsStage {
            solver,
            network,
            sim,
            held: LoadCase::default(),
            asked: LoadCase::default(),
            p,
            max_depth_m: force.max_depth_m,
            counts: PhysicsCounts::default(),
            refreshed_at: None,
        })
    }

    /// The load held now (after refresh and clamping).
    pub fn held(&self) -> &LoadCase {
        &self.held
    }

    /// What the stage did so far.
    pub fn counts(&self) -> PhysicsCounts {
        self.counts
    }

    /// What the deformation network did (`None`: the solver path).
    pub fn network_counts(&self) -> Option<NetworkCounts> {
        self.network.as_ref().map(NetworkDeformer::counts)
    }

    /// Simulated time, seconds.
    pub fn time_s(&self) -> f64 {
        self.sim.time_s()
    }

    /// One 1 ms step under `load`.
    pub fn step(&mut self, load: &LoadCase) {
        let interval = (self.p.refresh_min_interval_s / selvedge_physics::simulate::STEP_S).round() as u64;
        let due = self.refreshed_at.is_none_or(|at| self.counts.steps >= at + interval);
        let landed_or_lifted = load.points.len() != self.asked.points.len();
        if (due || landed_or_lifted) && !same_bits(load, &self.asked) && self.differs(load) {
            self.refreshed_at = Some(self.counts.steps);
            if let Err(e) = self.refresh(load) {
                // Refused once: the same bad load is not retried every tick.
                self.asked = load.clone();
                self.counts.refused += 1;
                tracing::warn!(error = %e, "physics: load refused, keeping the last one");
            }
        }
        self.sim.step();
        self.counts.steps += 1;
    }

    /// The state now (the region that moved since the last call marked dirty). A state
    /// that rings beyond the deepest allowed dent (a light sheet overshoots a sudden load
    /// up to twice its static dent) is scaled down to it as a whole, so its shape is kept
    /// and the fabric stays inside the band the renderer maps.
    pub fn state(&mut self) -> Result<DeformationState, PhysicsError> {
        let mut state = self.sim.state()?;
        let f = &state.displacement;
        let mut values = f.u_s().iter().chain(f.u_t()).chain(f.u_n());
        if !values.all(|v| v.is_finite()) {
            return Err(PhysicsError::Numerical("the simulated displacement is not finite".into()));
        }
        let peak = f.u_s().iter().chain(f.u_t()).chain(f.u_n()).fold(0.0f64, |m, v| m.max(v.abs()));
        if peak > self.max_depth_m {
            let k = self.max_depth_m / peak;
            let mut scaled = f.clone();
            for j in 0..f.ny() {
                for i in 0..f.nx() {
                    scaled.set_node(i, j, f.node(i, j).map(|v| v * k));
                }
            }
            state.displacement = scaled;
            self.counts.states_clamped += 1;
        }
        Ok(state)
    }

    fn refresh(&mut self, load: &LoadCase) -> Result<(), PhysicsError> {
        let finite =
            load.points.iter().all(|p| p.at.iter().chain(&p.force).all(|v| v.is_finite()) && p.radius.is_finite())
                && load.gravity_change.iter().all(|v| v.is_finite())
                && load.pressure.is_finite();
        if !finite {
            return Err(PhysicsError::Numerical("a load value is not finite".into()));
        }
        let asked = load.clone();
        let mut load = load.clone();
        let mut full = match &mut self.network {
            None => self.solver.solve(&load)?,
            Some(net) => net.static_response(&load, &self.solver)?,
        };
        let points: Vec<[f64; 2]> = load.points.iter().map(|p| p.at).collect();
        let (peak, _) = full.max_abs_normal(&points);
        if peak > self.max_depth_m {
            let k = self.max_depth_m / peak;
            for p in &mut load.points {
                p.force = p.force.map(|f| f * k);
            }
            load.pressure *= k;
            load.gravity_change = load.gravity_change.map(|g| g * k);
            full = full.scaled(k);
            self.counts.clamped += 1;
        }
        self.sim.hold_load(&load, &full)?;
        self.held = load;
        // What was asked for (unscaled) is what the next load is compared with, so an
        // unchanged hard press does not re-solve every tick.
        self.asked = asked;
        self.counts.refreshes += 1;
        Ok(())
    }

    /// Whether `load` differs from the one asked for last by more than the refresh
    /// thresholds (a NaN anywhere counts as a difference).
    fn differs(&self, load: &LoadCase) -> bool {
        let (a, b) = (&self.asked.points, &load.points);
        if a.len() != b.len() {
            return true;
        }
        let within = |d: f64, tol: f64| d.abs() <= tol;
        let tol_f = self.p.refresh_force_fraction;
        let moved = a.iter().zip(b).any(|(x, y)| {
            let (fx, fy) = (norm(x.force), norm(y.force));
            let same = within((x.at[0] - y.at[0]).hypot(x.at[1] - y.at[1]), self.p.refresh_distance_m)
                && within(fx - fy, tol_f * fx.max(fy))
                && within(x.radius - y.radius, 0.1 * x.radius.max(y.radius));
            !same
        });
        let dg = norm([0, 1, 2].map(|k| self.asked.gravity_change[k] - load.gravity_change[k]));
        moved || !within(dg, 0.01 * 9.81) || load.pressure != self.asked.pressure
    }
}

/// Bit-for-bit equality (so a NaN load equals itself and is refused only once).
fn same_bits(a: &LoadCase, b: &LoadCase) -> bool {
    let bits = |l: &LoadCase| -> Vec<u64> {
        let mut v: Vec<u64> =
            l.points.iter().flat_map(|p| p.at.iter().chain(&p.force).chain([&p.radius])).map(|x| x.to_bits()).collect();
        v.extend(l.gravity_change.iter().chain([&l.pressure]).map(|x| x.to_bits()));
        v
    };
    a.points.len() == b.points.len() && bits(a) == bits(b)
}

fn norm(v: [f64; 3]) -> f64 {
    (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt()
}

#[cfg(test)]
mod tests {
    use super::*;
    use selvedge_physics::{builtin_materials, PointLoad, Sheet, SheetMesh};
    use selvedge_types::scene::SceneSpec;

    const SCENE: &str = r#"format = "selvedge-scene/1"
[sheet]
width_m = 1.0
height_m = 1.4
origin_m = [-0.5, -0.7, 0.0]
s_axis = [1.0, 0.0, 0.0]
t_axis = [0.0, 1.0, 0.0]
band_m = 0.02
[boundary]
s_min = "pinned"
s_max = "pinned"
t_min = "pinned"
t_max = "pinned"
[material]
preset = "silk"
[prestress]
tension_n_m = [5.0, 5.0]
"#;

    fn solver(mesh: usize) -> SheetSolver {
        let scene = SceneSpec::from_toml_str(SCENE, "scene.toml").unwrap_or_else(|e| panic!("{e}"));
        let library = builtin_materials().unwrap_or_else(|e| panic!("{e}"));
        let sheet = Sheet::from_scene(&scene, &library, "scene.toml").unwrap_or_else(|e| panic!("{e}"));
        SheetSolver::new(sheet.clone(), SheetMesh::with_long_side(mesh, sheet.size)).unwrap_or_else(|e| panic!("{e}"))
    }

    fn stage() -> PhysicsStage {
        let p = PhysicsConfig { mesh: 12, modes: 8, ..PhysicsConfig::default() };
        PhysicsStage::new(solver(12), p, &ForceConfig::default()).unwrap_or_else(|e| panic!("{e}"))
    }

    fn press(force: f64) -> LoadCase {
        LoadCase {
            points: vec![PointLoad { at: [0.5, 0.7], force: [0.0, 0.0, -force], radius: 0.01 }],
            ..Default::default()
        }
    }

    fn peak(s: &DeformationState) -> f64 {
        s.displacement.u_n().iter().fold(0.0f64, |m, v| m.max(v.abs()))
    }

    #[test]
    fn a_huge_press_is_held_at_the_deepest_dent_and_a_nan_load_is_refused_once() {
        let mut p = stage();
        let max = ForceConfig::default().max_depth_m;
        // 10 kN on a silk: scaled to the deepest allowed dent, and every state within it.
        for _ in 0..500 {
            p.step(&press(1e4));
            let s = p.state().unwrap_or_else(|e| panic!("{e}"));
            assert!(peak(&s) <= max * (1.0 + 1e-12), "{} m", peak(&s));
        }
        assert_eq!((p.counts().refreshes, p.counts().clamped), (1, 1), "{:?}", p.counts());
        assert!(p.counts().states_clamped > 0);
        let held = p.held().clone();
        // NaN force: refused once (not every tick), the last good load kept.
        for _ in 0..100 {
            p.step(&press(f64::NAN));
        }
        assert_eq!(p.counts().refused, 1, "{:?}", p.counts());
        assert_eq!(p.held(), &held);
        assert!(p.state().map(|s| peak(&s).is_finite()).unwrap_or(false));
        // A moving contact re-solves at most every 20 ms; a lift at once.
        let before = p.counts().refreshes;
        for k in 0..40 {
            let mut l = press(0.5);
            l.points[0].at[0] = 0.3 + 0.001 * k as f64 * 5.0;
            p.step(&l);
        }
        let moved = p.counts().refreshes - before;
        assert!((2..=3).contains(&moved), "{moved} refreshes over 40 ms of motion");
        p.step(&LoadCase::default());
        assert!(p.held().points.is_empty());
    }

    /// Relative L2 difference of u_n between two displacements on a 41² grid.
    fn relative_l2(a: &selvedge_physics::SheetDisplacement, b: &selvedge_physics::SheetDisplacement) -> f64 {
        let [w, h] = a.mesh().size;
        let (mut num, mut den) = (0.0, 0.0);
        for j in 0..=40 {
            for i in 0..=40 {
                let (s, t) = (w * i as f64 / 40.0, h * j as f64 / 40.0);
                let (x, y) = (a.sample(s, t)[2], b.sample(s, t)[2]);
                num += (x - y) * (x - y);
                den += y * y;
            }
        }
        (num / den).sqrt()
    }

    #[test]
    fn the_network_path_follows_a_moved_press_by_local_updates() {
        use crate::config::{DeformationSource, NetworkDeformationConfig};
        let network = NetworkDeformationConfig { pretrain_steps: 400, pretrain_batch: 512, ..Default::default() };
        let solver = solver(16);
        let mut net = NetworkDeformer::new(&solver, network).unwrap_or_else(|e| panic!("{e}"));
        let press = |at: [f64; 2]| LoadCase {
            points: vec![PointLoad { at, force: [0.0, 0.0, -1.0], radius: 0.03 }],
            ..Default::default()
        };
        // Trained for the centre; a press at (0.3, 0.45) is what a visitor does next.
        let exact = solver.solve(&press([0.3, 0.45])).unwrap_or_else(|e| panic!("{e}"));
        let centre = solver.solve(&press([0.5, 0.7])).unwrap_or_else(|e| panic!("{e}"));
        let trained = net.static_response(&press([0.5, 0.7]), &solver).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(net.counts().updates, 0, "the start-up press needs no update");
        let before = relative_l2(&trained, &exact);
        let moved = net.static_response(&press([0.3, 0.45]), &solver).unwrap_or_else(|e| panic!("{e}"));
        let after = relative_l2(&moved, &exact);
        eprintln!(
            "network: start-up press {:.3}; moved press {before:.3} → {after:.3}",
            relative_l2(&trained, &centre)
        );
        assert!(after < 0.4 * before && after < 0.3, "error vs solver {before:.3} → {after:.3}");
        let c = net.counts();
        assert_eq!(c.updates, 1);
        assert!(c.last.entries_updated < c.last.table_entries, "{c:?}");
        // The stage: a press refreshes through the network, the dent lands at the press.
        let p = PhysicsConfig {
            mesh: 16,
            modes: 8,
            deformation: DeformationSource::Network,
            network,
            ..PhysicsConfig::default()
        };
        let mut stage = PhysicsStage::new(solver, p, &ForceConfig::default()).unwrap_or_else(|e| panic!("{e}"));
        for _ in 0..50 {
            stage.step(&press([0.3, 0.45]));
        }
        let state = stage.state().unwrap_or_else(|e| panic!("{e}"));
        let f = &state.displacement;
        let (mut best, mut at) = (0.0, [0.0, 0.0]);
        for j in 0..f.ny() {
            for i in 0..f.nx() {
                let v = f.node(i, j)[2].abs();
                if v > best {
                    best = v;
                    at = [f.node_s(i), f.node_t(j)];
                }
            }
        }
        assert!((at[0] - 0.3).hypot(at[1] - 0.45) < 0.1, "deepest at {at:?}");
        assert_eq!(stage.network_counts().map(|c| c.updates), Some(1));
    }
}
