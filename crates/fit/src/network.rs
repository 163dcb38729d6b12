//! `--basis network`: the paper's deformation network ([`DeformationNetwork`]) fitted to
//! the views and to the physics together. The network is first trained from the
//! mechanics alone for the load the station measured (what the paper's network learns),
//! then its weights θ are fitted to the photometric loss with the physics loss kept as a
//! term of the objective:
//!
//! L(θ) = L_photo(θ) + λ (L_phys(θ) − L_phys(θ₀)),
//!
//! where L_phys is the network's own training loss (the equilibrium residual L_mech, the
//! Hooke and normal-continuity terms, the natural boundary conditions and the weak-form
//! energy; `selvedge_core::network`) on a fresh draw of collocation points each step, and
//! θ₀ the mechanics-only weights (the offset only makes the reported prior start near
//! zero). The energy is what ties the dent's depth to the force: a fingertip's load is
//! narrower than the network's finest spline cells, so the strong-form residual alone
//! barely changes when the dent is scaled (4.8e-3 → 5.4e-3 for 0.7×, on the slab test),
//! while the energy's minimum is at the load's equilibrium. A fresh draw keeps the views
//! from deepening the dent between fixed points, where the Monte-Carlo energy cannot see. With
//! the right load and material the two terms agree; where they disagree (a force sensor
//! that reads low, a material that is not the scene's), λ says how far the views may pull
//! the answer off the measured load's equilibrium, and the fit reports how far it went.

use selvedge_core::deform::NodalGradient;
use std::sync::Mutex;

use selvedge_core::network::{
    Collocation, DeformationNetwork, NetworkConfig, NetworkPoint, NetworkTrainer, Tape, TrainReport,
};
use selvedge_physics::{LoadCase, Sheet};
use selvedge_types::scene::DisplacementField;

use crate::basis::{sheet_grid, Basis, BasisKind};
use crate::FitError;

/// Default weight λ of the physics loss against the photometric one (per-pixel mean
/// squared error). The physics loss is normalised by the load (order 1 when the network is
/// far from equilibrium, small at it), the photometric loss of a dent the views show is
/// of order 1e-3 (docs/benchmarks.md, "Fitting a deformation").
pub const DEFAULT_MECHANICS_WEIGHT: f64 = 1e-4;

/// How the network is made and weighed.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NetworkBasisOptions {
    /// Adam steps of mechanics-only training before the joint fit.
    pub pretrain_steps: usize,
    /// Collocation points per pretraining step (and in the fixed draw of the joint fit).
    pub batch: usize,
    /// λ (module docs).
    pub mechanics_weight: f64,
    /// The network's sizes.
    pub config: NetworkConfig,
    /// Seed of the initial weights and the collocation draws.
    pub seed: u64,
}

impl Default for NetworkBasisOptions {
    fn default() -> Self {
        NetworkBasisOptions {
            pretrain_steps: 1500,
            batch: 2048,
            mechanics_weight: DEFAULT_MECHANICS_WEIGHT,
            config: NetworkConfig::default(),
            seed: 0,
        }
    }
}

/// The deformation network's weights as the fitted parameters (module docs).
pub struct NetworkBasis {
    /// Draws the collocation points and weighs the physics (locked per step).
    trainer: Mutex<NetworkTrainer>,
    /// The trained network (its weights replaced by the parameters).
    template: DeformationNetwork,
    load: LoadCase,
    /// The mechanics-only weights θ₀.
    start: Vec<f64>,
    /// A fixed draw (sixteen batches) the reported physics loss is measured on.
    points: Collocation,
    reference: f64,
    weight: f64,
    nx: usize,
    ny: usize,
    size: [f64; 2],
}

impl NetworkBasis {
    /// Trains the network for `sheet` under `load` from the mechanics alone
    /// (`options.pretrain_steps`); the joint fit then starts from its weights.
    /// The load needs contact areas and normal forces (what the network models).
    pub fn new(sheet: &Sheet, load: LoadCase, options: &NetworkBasisOptions) -> Result<Self, FitError> {
        if !(options.mechanics_weight.is_finite() && options.mechanics_weight >= 0.0) {
            return Err(FitError::Views(format!(
                "--mechanics-weight must be a finite number ≥ 0, not {}",
                options.mechanics_weight
            )));
        }
        let mut trainer = NetworkTrainer::new(sheet.clone(), load, options.config, options.seed)?;
        trainer.set_batch(options.batch.max(64));
        if options.pretrain_steps > 0 {
            trainer.train(options.pretrain_steps, 1e-2);
        }
        let start = trainer.network().params().to_vec();
        let template = trainer.network().clone();
        let load = trainer.load().clone();
        trainer.set_batch(16 * options.batch.max(64));
        let points = trainer.draw_collocation();
        trainer.set_batch(options.batch.max(64));
        let (reference, _) = trainer.physics_loss(&template, &points);
        let [nx, ny] = sheet_grid(sheet);
        Ok(NetworkBasis {
            trainer: Mutex::new(trainer),
            template,
            load,
            start,
            points,
            reference: reference.total(),
            weight: options.mechanics_weight,
            nx,
            ny,
            size: sheet.size,
        })
    }

    /// The network with weights `params`.
    pub fn network(&self, params: &[f64]) -> DeformationNetwork {
        let mut net = self.template.clone();
        net.params_mut().copy_from_slice(params);
        net
    }

    /// The physics loss L_phys at `params` on a fixed draw of collocation points (its
    /// terms; [`TrainReport::total`] is what the fit weighs).
    pub fn physics_loss(&self, params: &[f64]) -> TrainReport {
        self.with_trainer(|t| t.physics_loss(&self.network(params), &self.points).0)
    }

    /// The load the network was trained for.
    pub fn load(&self) -> &LoadCase {
        &self.load
    }

    fn with_trainer<R>(&self, f: impl FnOnce(&mut NetworkTrainer) -> R) -> R {
        // A panic elsewhere cannot leave the trainer half-updated: it is only read and
        // its point generator advanced.
        let mut guard = self.trainer.lock().unwrap_or_else(|poisoned| poisoned.into_inner());
        f(&mut guard)
    }

    /// λ (L_phys(θ) − L_phys(θ₀)) on `points`, its gradient added to `grad`.
    fn prior_on(&self, params: &[f64], points: &Collocation, grad: &mut [f64]) -> f64 {
        let (report, g) = self.with_trainer(|t| t.physics_loss(&self.network(params), points));
        for (a, b) in grad.iter_mut().zip(&g) {
            *a += self.weight * b;
        }
        self.weight * (report.total() - self.reference)
    }

    fn node_coords(&self, field: &DisplacementField, node: usize) -> (f64, f64) {
        (field.node_s(node % self.nx), field.node_t(node / self.nx))
    }
}

impl Basis for NetworkBasis {
    fn kind(&self) -> BasisKind {
        BasisKind::Network
    }

    fn initial(&self) -> Vec<f64> {
        self.start.clone()
    }

    fn field(&self, params: &[f64]) -> Result<DisplacementField, FitError> {
        let net = self.network(params);
        let mut f = DisplacementField::zeros(self.nx, self.ny, self.size[0], self.size[1])?;
        let mut tape = Tape::default();
        let coords: Vec<(f64, f64)> = (0..self.nx * self.ny).map(|k| self.node_coords(&f, k)).collect();
        for (u, (s, t)) in f.component_mut(2).iter_mut().zip(coords) {
            *u = net.displacement(s, t, &mut tape);
        }
        Ok(f)
    }

    fn pullback(&self, params: &[f64], grad: &NodalGradient) -> Result<Vec<f64>, FitError> {
        let net = self.network(params);
        let grid = DisplacementField::zeros(self.nx, self.ny, self.size[0], self.size[1])?;
        let mut out = vec![0.0; params.len()];
        let mut tape = Tape::default();
        for (node, &g) in grad.components[2].iter().enumerate() {
            if g == 0.0 || !g.is_finite() {
                continue;
            }
            let (s, t) = self.node_coords(&grid, node);
            net.forward(s, t, &mut tape);
            let mut adj = NetworkPoint::default();
            adj.w.v = g;
            net.backward(&tape, &adj, &mut out);
        }
        Ok(out)
    }

    fn prior(&self, params: &[f64], grad: &mut [f64]) -> f64 {
        if self.weight == 0.0 {
            return 0.0;
        }
        let points = self.with_trainer(|t| t.draw_collocation());
        self.prior_on(params, &points, grad)
    }

    fn step_sizes(&self) -> Vec<f64> {
        // Adam's step on every weight: a tenth of the pretraining's starting rate.
        vec![1e-3; self.start.len()]
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use selvedge_physics::loads::PointLoad;
    use selvedge_physics::{Material, Prestress};
    use selvedge_types::materials::MaterialValues;
    use selvedge_types::scene::{BoundarySpec, EdgeCondition};

    fn try_basis(weight: f64) -> Result<NetworkBasis, FitError> {
        let material = Material::new(MaterialValues {
            young_modulus_pa: 5e6,
            poisson_ratio: 0.3,
            areal_density_kg_m2: 0.2,
            thickness_m: 5e-4,
            bending_rigidity_n_m: None,
            damping_ratio: 0.02,
        })
        .unwrap_or_else(|e| panic!("{e}"));
        let p = EdgeCondition::Pinned;
        let sheet = Sheet {
            size: [0.6, 0.5],
            boundary: BoundarySpec { s_min: p, s_max: p, t_min: p, t_max: EdgeCondition::Free },
            material,
            prestress: Prestress::uniform([10.0, 10.0]),
        };
        let load = LoadCase {
            points: vec![PointLoad { at: [0.25, 0.3], force: [0.0, 0.0, -0.2], radius: 0.02 }],
            ..Default::default()
        };
        let options = NetworkBasisOptions {
            pretrain_steps: 40,
            batch: 256,
            mechanics_weight: weight,
            config: NetworkConfig { hidden: 8, levels: 3, ..Default::default() },
            seed: 5,
        };
        NetworkBasis::new(&sheet, load, &options)
    }

    fn basis(weight: f64) -> NetworkBasis {
        try_basis(weight).unwrap_or_else(|e| panic!("{e}"))
    }

    /// The pullback is the transpose of the field's Jacobian (checked against central
    /// differences of ⟨g, field(θ)⟩), and the prior's gradient matches its differences.
    #[test]
    fn the_network_pullback_and_physics_prior_match_finite_differences() {
        let b = basis(0.3);
        let theta = b.initial();
        let n = theta.len();
        let field = b.field(&theta).unwrap_or_else(|e| panic!("{e}"));
        let peak = field.u_n().iter().fold(0.0f64, |m, v| m.max(v.abs()));
        assert!(peak > 1e-4, "the pretrained network presses {peak} m");
        let mut g = NodalGradient::zeros_like(&field);
        for (k, v) in g.components[2].iter_mut().enumerate() {
            *v = ((k * 37) % 11) as f64 - 5.0;
        }
        let pulled = b.pullback(&theta, &g).unwrap_or_else(|e| panic!("{e}"));
        let project = |p: &[f64]| -> f64 {
            let f = b.field(p).unwrap_or_else(|e| panic!("{e}"));
            g.components[2].iter().zip(f.u_n()).map(|(a, b)| a * b).sum()
        };
        let mut grad = vec![0.0; n];
        let base = b.prior_on(&theta, &b.points, &mut grad);
        assert!(base.abs() < 1e-12, "the prior starts at zero: {base}");
        let mut checked = 0;
        for k in (0..n).step_by(n / 29 + 1) {
            let h = 1e-5 * (1.0 + theta[k].abs());
            let (mut up, mut dn) = (theta.clone(), theta.clone());
            up[k] += h;
            dn[k] -= h;
            let fd = (project(&up) - project(&dn)) / (2.0 * h);
            assert!((fd - pulled[k]).abs() < 1e-5 * (1.0 + fd.abs()), "field θ[{k}]: {fd} vs {}", pulled[k]);
            let (mut s1, mut s2) = (vec![0.0; n], vec![0.0; n]);
            let fd = (b.prior_on(&up, &b.points, &mut s1) - b.prior_on(&dn, &b.points, &mut s2)) / (2.0 * h);
            assert!((fd - grad[k]).abs() < 1e-5 * (1.0 + fd.abs()), "prior θ[{k}]: {fd} vs {}", grad[k]);
            checked += (pulled[k] != 0.0) as usize;
        }
        assert!(checked > 5, "only {checked} parameters move the field");
    }

    /// A weight of zero leaves the physics out; a bad weight is refused by name.
    #[test]
    fn the_weight_is_checked() {
        let b = basis(0.0);
        let mut grad = vec![0.0; b.initial().len()];
        assert_eq!(b.prior(&b.initial(), &mut grad), 0.0);
        assert!(grad.iter().all(|g| *g == 0.0));
        for bad in [f64::NAN, -1.0, f64::INFINITY] {
            let e = try_basis(bad).err().map(|e| e.to_string()).unwrap_or_default();
            assert!(e.contains("--mechanics-weight"), "{bad}: {e:?}");
        }
    }
}
