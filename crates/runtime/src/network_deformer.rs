//! `deformation = "network"`: the static response of a refreshed load from the paper's
//! deformation network instead of the sheet solver. The network is trained once at
//! start-up for a press at the sheet's centre; each new load then runs the local
//! incremental update (`selvedge_core::network::LocalUpdate`: a bounded number of steps,
//! only the grid entries whose support meets where the load changed, the MLP at a small
//! rate) before the network is sampled on the physics mesh. The network models the
//! contacts' normal forces; the rest of a load (a drag's friction, a tilt's change of
//! gravity) is still solved by the sheet solver and added (linear theory).

use selvedge_core::network::{LocalUpdateReport, NetworkConfig, NetworkTrainer};
use selvedge_physics::{LoadCase, PhysicsError, PointLoad, SheetDisplacement, SheetSolver};

use selvedge_types::{Clock, MonotonicClock};

use crate::config::NetworkDeformationConfig;

/// What the network path did.
#[derive(Debug, Clone, Copy, PartialEq, Default, serde::Serialize)]
pub struct NetworkCounts {
    /// Local incremental updates run.
    pub updates: u64,
    /// Their total wall time, seconds.
    pub update_s: f64,
    /// The start-up training's wall time, seconds.
    pub pretrain_s: f64,
    /// The last update's report.
    pub last: LocalUpdateReport,
}

/// The deformation network and its trainer, kept adapted to the load (module docs).
pub struct NetworkDeformer {
    trainer: NetworkTrainer,
    config: NetworkDeformationConfig,
    counts: NetworkCounts,
}

impl std::fmt::Debug for NetworkDeformer {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("NetworkDeformer").field("counts", &self.counts).finish()
    }
}

impl NetworkDeformer {
    /// Trains the network for `solver`'s sheet under the start-up press of `config`.
    pub fn new(solver: &SheetSolver, config: NetworkDeformationConfig) -> Result<Self, PhysicsError> {
        let clock = MonotonicClock::new();
        let started = clock.now();
        let sheet = solver.sheet().clone();
        let press = LoadCase {
            points: vec![PointLoad {
                at: [0.5 * sheet.size[0], 0.5 * sheet.size[1]],
                force: [0.0, 0.0, -config.pretrain_force_n],
                radius: config.pretrain_radius_m,
            }],
            ..Default::default()
        };
        let mut trainer = NetworkTrainer::new(sheet, press, NetworkConfig::default(), 0)?;
        trainer.set_batch(config.pretrain_batch);
        trainer.train(config.pretrain_steps, 1e-2);
        let counts = NetworkCounts { pretrain_s: clock.now().seconds_since(started), ..Default::default() };
        tracing::info!(
            steps = config.pretrain_steps,
            seconds = counts.pretrain_s,
            "physics: deformation network trained"
        );
        Ok(NetworkDeformer { trainer, config, counts })
    }

    /// What it did so far.
    pub fn counts(&self) -> NetworkCounts {
        self.counts
    }

    /// The static response to `load` on `solver`'s mesh: the contacts' normal forces by
    /// the network after a local update, the rest by `solver`.
    pub fn static_response(
        &mut self,
        load: &LoadCase,
        solver: &SheetSolver,
    ) -> Result<SheetDisplacement, PhysicsError> {
        let contacts = LoadCase {
            points: load
                .points
                .iter()
                .filter(|p| p.force[2] != 0.0)
                .map(|p| PointLoad { force: [0.0, 0.0, p.force[2]], ..*p })
                .collect(),
            ..Default::default()
        };
        let rest = LoadCase {
            points: load
                .points
                .iter()
                .filter(|p| p.force[0] != 0.0 || p.force[1] != 0.0)
                .map(|p| PointLoad { force: [p.force[0], p.force[1], 0.0], ..*p })
                .collect(),
            ..load.clone()
        };
        let mut full = solver.solve(&rest)?;
        if !contacts.points.is_empty() {
            let _span = tracing::info_span!("network_update").entered();
            let report = self.trainer.local_update(contacts, &self.config.update)?;
            if report.steps > 0 {
                self.counts.updates += 1;
                self.counts.update_s += report.seconds;
                self.counts.last = report;
                tracing::debug!(
                    seconds = report.seconds,
                    entries = report.entries_updated,
                    of = report.table_entries,
                    "physics: local incremental update"
                );
            }
            full = full.plus(&self.trainer.network().static_response(solver.mesh())?)?;
        }
        Ok(full)
    }
}
