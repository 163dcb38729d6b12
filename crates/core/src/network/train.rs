//! Training the deformation network from physics alone (see the module docs for the
//! losses): Adam on Monte-Carlo collocation batches, half uniform over the sheet and
//! half concentrated around the contacts, plus points on the edges with natural
//! boundary conditions.

use rand::{Rng, SeedableRng};
use rayon::prelude::*;

use super::{DeformationNetwork, NetworkConfig, NetworkPoint, Tape};
use selvedge_physics::loads::{contact_points, contact_pressure};
use selvedge_physics::sheet::Edge;
use selvedge_physics::SheetMesh;
use selvedge_physics::{LoadCase, PhysicsError, Sheet};
use selvedge_types::scene::EdgeCondition;

/// Relative weight of the normal-continuity term.
const NORMAL_WEIGHT: f64 = 1e-4;

/// What a training run did: the final value of every loss term.
#[derive(Debug, Clone, Copy, Default, serde::Serialize)]
pub struct TrainReport {
    /// Optimiser steps.
    pub steps: usize,
    /// Equilibrium residual (L_mech), normalised.
    pub mechanics: f64,
    /// Stress–strain consistency (L_hooke), normalised.
    pub hooke: f64,
    /// Normal continuity.
    pub normal: f64,
    /// Natural boundary conditions.
    pub boundary: f64,
    /// Total potential energy (weak form), in units of P·w_scale; negative at the solution.
    pub energy: f64,
}

impl TrainReport {
    /// The loss trained on: the sum of the terms.
    pub fn total(&self) -> f64 {
        self.strong_form() + self.energy
    }

    /// The residual terms alone (all but the energy): zero at the equilibrium.
    pub fn strong_form(&self) -> f64 {
        self.mechanics + self.hooke + self.normal + self.boundary
    }
}

/// A fixed set of collocation points ([`NetworkTrainer::draw_collocation`]).
#[derive(Debug, Clone)]
pub struct Collocation {
    samples: Vec<Sample>,
}

impl Collocation {
    /// Number of points.
    pub fn len(&self) -> usize {
        self.samples.len()
    }

    /// Whether there are none.
    pub fn is_empty(&self) -> bool {
        self.samples.is_empty()
    }
}

/// One collocation point: interior or on an edge.
#[derive(Debug, Clone, Copy)]
pub(super) enum Sample {
    /// (point, its share of the area in the strain-energy estimate, m²: the area over
    /// the number of points drawn uniformly there; 0 for points drawn elsewhere)
    Interior([f64; 2], f64),
    /// A point of the contact quadrature with its weight (load work).
    Load([f64; 2], f64),
    /// (point, axis of the edge normal, free edge?)
    Edge([f64; 2], usize, bool),
}

/// Trains a [`DeformationNetwork`] for one sheet and load.
pub struct NetworkTrainer {
    pub(super) sheet: Sheet,
    load: LoadCase,
    pub(super) network: DeformationNetwork,
    pub(super) rng: rand_pcg::Pcg64,
    m1: Vec<f64>,
    m2: Vec<f64>,
    step: usize,
    pub(super) terms: LoadTerms,
    batch: usize,
}

/// What the losses need to know of a load: its contact quadrature and scales.
#[derive(Debug, Clone)]
pub(super) struct LoadTerms {
    pub(super) contact_radius: f64,
    load_density: f64,
    total_force: f64,
    pub(super) load_points: Vec<([f64; 2], f64)>,
}

impl LoadTerms {
    /// The terms of `load` on `sheet`, whose forces must have a contact area and act
    /// normal to the sheet.
    fn new(sheet: &Sheet, load: &LoadCase) -> Result<Self, PhysicsError> {
        let mut radius = f64::INFINITY;
        let mut total = load.pressure.abs() * sheet.size[0] * sheet.size[1];
        for p in &load.points {
            if !(p.radius.is_finite() && p.radius > 0.0) {
                return Err(PhysicsError::Unsupported(
                    "the deformation network needs every touch to have a contact radius > 0".into(),
                ));
            }
            if p.force[0] != 0.0 || p.force[1] != 0.0 {
                return Err(PhysicsError::Unsupported("the deformation network models normal forces only".into()));
            }
            radius = radius.min(p.radius);
            total += p.force[2].abs();
        }
        if !(total > 0.0 && total.is_finite()) {
            return Err(PhysicsError::Unsupported("the load is zero or not finite".into()));
        }
        if !radius.is_finite() {
            radius = 0.1 * sheet.size[0].min(sheet.size[1]);
        }
        // The load's work −∫ f w uses the contact quadrature on a fine reference mesh
        // (weights are force × quadrature weight), plus uniform pressure by a grid rule.
        let fine = SheetMesh::new([64, 64], sheet.size);
        let mut load_points = Vec::new();
        for p in &load.points {
            for (x, wt) in contact_points(p, &fine) {
                load_points.push((x, wt * p.force[2]));
            }
        }
        if load.pressure != 0.0 {
            let n = 32;
            let cell = sheet.size[0] * sheet.size[1] / (n * n) as f64;
            for j in 0..n {
                for i in 0..n {
                    let x = [sheet.size[0] * (i as f64 + 0.5) / n as f64, sheet.size[1] * (j as f64 + 0.5) / n as f64];
                    load_points.push((x, load.pressure * cell));
                }
            }
        }
        Ok(LoadTerms {
            contact_radius: radius,
            load_density: total * contact_pressure(0.0, radius),
            total_force: total,
            load_points,
        })
    }
}

impl NetworkTrainer {
    /// A trainer for `sheet` under `load`, whose forces must have a contact area (a
    /// collocation method cannot see a point force) and act normal to the sheet.
    pub fn new(sheet: Sheet, load: LoadCase, config: NetworkConfig, seed: u64) -> Result<Self, PhysicsError> {
        let terms = LoadTerms::new(&sheet, &load)?;
        let l = sheet.size[0].max(sheet.size[1]);
        let d = sheet.material.bending_rigidity();
        let tension = 0.5 * sheet.prestress.max_tension(sheet.size);
        let log = (l / terms.contact_radius).ln().max(1.0);
        let w_scale = terms.total_force / (2.0 * std::f64::consts::PI * tension / log + 86.0 * d / (l * l));
        let m_scale = terms.total_force / (4.0 * std::f64::consts::PI);
        let network = DeformationNetwork::new(&sheet, config, w_scale, m_scale, seed);
        let n = network.parameter_count();
        Ok(Self {
            sheet,
            load,
            network,
            rng: rand_pcg::Pcg64::seed_from_u64(seed ^ 0xc011),
            m1: vec![0.0; n],
            m2: vec![0.0; n],
            step: 0,
            terms,
            batch: 2048,
        })
    }

    /// Trains for `load` from now on (same rules as [`NetworkTrainer::new`]); the
    /// network keeps its parameters and output units, so what it learnt is the start.
    pub fn set_load(&mut self, load: LoadCase) -> Result<(), PhysicsError> {
        self.terms = LoadTerms::new(&self.sheet, &load)?;
        self.load = load;
        Ok(())
    }

    /// The load trained for.
    pub fn load(&self) -> &LoadCase {
        &self.load
    }

    /// The sheet.
    pub fn sheet(&self) -> &Sheet {
        &self.sheet
    }

    /// Collocation points per step (interior; edges get an eighth more).
    pub fn set_batch(&mut self, batch: usize) {
        self.batch = batch.max(16);
    }

    /// The network.
    pub fn network(&self) -> &DeformationNetwork {
        &self.network
    }

    /// The load density f_n at (s, t), Pa.
    pub fn load_density(&self, s: f64, t: f64) -> f64 {
        let mut f = self.load.pressure;
        for p in &self.load.points {
            let rho = (s - p.at[0]).hypot(t - p.at[1]);
            f += p.force[2] * contact_pressure(rho, p.radius);
        }
        f
    }

    fn samples(&mut self) -> Vec<Sample> {
        let [w, h] = self.sheet.size;
        let mut out = Vec::with_capacity(self.batch + self.batch / 8);
        let contacts: Vec<([f64; 2], f64)> = self.load.points.iter().map(|p| (p.at, p.radius)).collect();
        for i in 0..self.batch {
            if i % 2 == 1 && !contacts.is_empty() {
                let (c, r) = contacts[(i / 2) % contacts.len()];
                // Gaussian around the contact, σ = 2r, kept on the sheet.
                let (u1, u2): (f64, f64) = (self.rng.gen_range(1e-12..1.0), self.rng.gen_range(0.0..1.0));
                let rad = 2.0 * r * (-2.0 * u1.ln()).sqrt();
                let th = std::f64::consts::TAU * u2;
                out.push(Sample::Interior(
                    [(c[0] + rad * th.cos()).clamp(0.0, w), (c[1] + rad * th.sin()).clamp(0.0, h)],
                    0.0,
                ));
            } else {
                out.push(Sample::Interior([self.rng.gen_range(0.0..w), self.rng.gen_range(0.0..h)], 1.0));
            }
        }
        let uniform = out.iter().filter(|s| matches!(s, Sample::Interior(_, a) if *a > 0.0)).count().max(1);
        let share = w * h / uniform as f64;
        for s in &mut out {
            if let Sample::Interior(_, a) = s {
                *a *= share;
            }
        }
        for (x, wt) in &self.terms.load_points {
            out.push(Sample::Load(*x, *wt));
        }
        let per_edge = self.batch / 32;
        for e in Edge::ALL {
            let c = e.condition(&self.sheet.boundary);
            if c == EdgeCondition::Clamped {
                continue;
            }
            let free = c == EdgeCondition::Free;
            for _ in 0..per_edge {
                let p = match e {
                    Edge::SMin => Sample::Edge([0.0, self.rng.gen_range(0.0..h)], 0, free),
                    Edge::SMax => Sample::Edge([w, self.rng.gen_range(0.0..h)], 0, free),
                    Edge::TMin => Sample::Edge([self.rng.gen_range(0.0..w), 0.0], 1, free),
                    Edge::TMax => Sample::Edge([self.rng.gen_range(0.0..w), h], 1, free),
                };
                out.push(p);
            }
        }
        out
    }

    /// Loss terms and their gradient for one batch.
    pub(super) fn batch_loss(&self, samples: &[Sample]) -> (TrainReport, Vec<f64>) {
        self.batch_loss_of(&self.network, samples)
    }

    /// A fixed draw of collocation points (one training batch's), to weigh many
    /// parameter vectors on the same points (a joint fit's physics term).
    pub fn draw_collocation(&mut self) -> Collocation {
        Collocation { samples: self.samples() }
    }

    /// The loss terms of `network` (this trainer's, with other weights) on `points`, and
    /// the gradient of their sum ([`TrainReport::total`]) with respect to its parameters.
    pub fn physics_loss(&self, network: &DeformationNetwork, points: &Collocation) -> (TrainReport, Vec<f64>) {
        self.batch_loss_of(network, &points.samples)
    }

    fn batch_loss_of(&self, net: &DeformationNetwork, samples: &[Sample]) -> (TrainReport, Vec<f64>) {
        let n_int = samples.iter().filter(|s| matches!(s, Sample::Interior(..))).count().max(1) as f64;
        let n_edge = samples.iter().filter(|s| matches!(s, Sample::Edge(..))).count().max(1) as f64;
        let np = net.parameter_count();
        // Chunks of a fixed size summed in order: the same batch gives the same bits
        // whatever the thread count or the pool's scheduling (a replay is repeatable).
        let chunk = 64;
        let parts: Vec<(TrainReport, Vec<f64>)> = samples
            .par_chunks(chunk)
            .map(|part| {
                let mut grad = vec![0.0; np];
                let mut rep = TrainReport::default();
                let mut tape = Tape::default();
                for s in part {
                    let g = self.point_loss(net, s, [n_int, n_edge], &mut tape, &mut rep);
                    net.backward(&tape, &g, &mut grad);
                }
                (rep, grad)
            })
            .collect();
        parts.into_iter().fold((TrainReport::default(), vec![0.0; np]), |(mut ra, mut ga), (rb, gb)| {
            ra.mechanics += rb.mechanics;
            ra.hooke += rb.hooke;
            ra.normal += rb.normal;
            ra.boundary += rb.boundary;
            ra.energy += rb.energy;
            ga.iter_mut().zip(&gb).for_each(|(a, b)| *a += b);
            (ra, ga)
        })
    }

    /// Loss contributions of one point and the adjoint of the outputs.
    fn point_loss(
        &self,
        net: &DeformationNetwork,
        sample: &Sample,
        counts: [f64; 2],
        tape: &mut Tape,
        rep: &mut TrainReport,
    ) -> NetworkPoint {
        let mat = &self.sheet.material;
        let (d, nu) = (mat.bending_rigidity(), mat.poisson_ratio());
        let ms = net.m_scale;
        let [n_int, n_edge] = counts;
        let mut g = NetworkPoint::default();
        // Energy terms are in units of the load's work scale P·w_scale.
        let e_scale = self.terms.total_force * net.w_scale;
        match *sample {
            Sample::Load([s, t], weight) => {
                let p = net.forward(s, t, tape);
                // −∫ f w dA over the contact, by its quadrature (weights sum to the force).
                rep.energy -= weight * p.w.v / e_scale;
                g.w.v -= weight / e_scale;
                g
            }
            Sample::Interior([s, t], area) => {
                let p = net.forward(s, t, tape);
                let [nss, ntt, _] = self.sheet.prestress.at(s, t);
                // ∂N/∂s and ∂N/∂t by central differences of the (piecewise linear) prestress.
                let e = 1e-6 * self.sheet.size[0].max(self.sheet.size[1]);
                let dnss = (self.sheet.prestress.at(s + e, t)[0] - self.sheet.prestress.at(s - e, t)[0]) / (2.0 * e);
                let dntt = (self.sheet.prestress.at(s, t + e)[1] - self.sheet.prestress.at(s, t - e)[1]) / (2.0 * e);
                let f = self.load_density(s, t);
                let f0 = self.terms.load_density;
                let (w, m) = (p.w, p.m);
                let r =
                    (m[0].ss + 2.0 * m[2].st + m[1].tt - (nss * w.ss + ntt * w.tt + dnss * w.s + dntt * w.t) - f) / f0;
                rep.mechanics += r * r / n_int;
                let c = 2.0 * r / f0 / n_int;
                g.m[0].ss += c;
                g.m[2].st += 2.0 * c;
                g.m[1].tt += c;
                g.w.ss -= c * nss;
                g.w.tt -= c * ntt;
                g.w.s -= c * dnss;
                g.w.t -= c * dntt;
                // Hooke: M = D [(1 − ν) κ + ν tr κ I].
                let h = [d * (w.ss + nu * w.tt), d * (w.tt + nu * w.ss), d * (1.0 - nu) * w.st];
                let rh = [(m[0].v - h[0]) / ms, (m[1].v - h[1]) / ms, (m[2].v - h[2]) / ms];
                rep.hooke += (rh[0] * rh[0] + rh[1] * rh[1] + rh[2] * rh[2]) / n_int;
                let ch = rh.map(|x| 2.0 * x / ms / n_int);
                g.m[0].v += ch[0];
                g.m[1].v += ch[1];
                g.m[2].v += ch[2];
                g.w.ss -= d * (ch[0] + nu * ch[1]);
                g.w.tt -= d * (ch[1] + nu * ch[0]);
                g.w.st -= d * (1.0 - nu) * ch[2];
                // Normal continuity, in units of the contact: (r²/w_scale)² |∇∇w|².
                let k = (self.terms.contact_radius * self.terms.contact_radius / net.w_scale).powi(2) * NORMAL_WEIGHT;
                rep.normal += k * (w.ss * w.ss + w.tt * w.tt + 2.0 * w.st * w.st) / n_int;
                g.w.ss += 2.0 * k * w.ss / n_int;
                g.w.tt += 2.0 * k * w.tt / n_int;
                g.w.st += 4.0 * k * w.st / n_int;
                if area > 0.0 {
                    // Strain energy ½∫ [D(κ_ss² + κ_tt² + 2ν κ_ss κ_tt + 2(1−ν) κ_st²) + N_ab w_a w_b],
                    // estimated from the uniform samples (weight area / count).
                    let a = area / e_scale;
                    let (ks, kt, kst) = (w.ss, w.tt, w.st);
                    let u = 0.5 * d * (ks * ks + kt * kt + 2.0 * nu * ks * kt + 2.0 * (1.0 - nu) * kst * kst)
                        + 0.5 * (nss * w.s * w.s + ntt * w.t * w.t);
                    rep.energy += a * u;
                    g.w.ss += a * d * (ks + nu * kt);
                    g.w.tt += a * d * (kt + nu * ks);
                    g.w.st += a * d * 2.0 * (1.0 - nu) * kst;
                    g.w.s += a * nss * w.s;
                    g.w.t += a * ntt * w.t;
                }
                g
            }
            Sample::Edge([s, t], axis, free) => {
                let p = net.forward(s, t, tape);
                let (w, m) = (p.w, p.m);
                let mnn = if axis == 0 { m[0] } else { m[1] };
                let rm = mnn.v / ms;
                rep.boundary += rm * rm / n_edge;
                let cm = 2.0 * rm / ms / n_edge;
                if axis == 0 {
                    g.m[0].v += cm;
                } else {
                    g.m[1].v += cm;
                }
                if free {
                    let [nss, ntt, _] = self.sheet.prestress.at(s, t);
                    let vscale = self.terms.load_density * self.terms.contact_radius;
                    let v =
                        if axis == 0 { m[0].s + 2.0 * m[2].t - nss * w.s } else { m[1].t + 2.0 * m[2].s - ntt * w.t };
                    let rv = v / vscale;
                    rep.boundary += rv * rv / n_edge;
                    let cv = 2.0 * rv / vscale / n_edge;
                    if axis == 0 {
                        g.m[0].s += cv;
                        g.m[2].t += 2.0 * cv;
                        g.w.s -= cv * nss;
                    } else {
                        g.m[1].t += cv;
                        g.m[2].s += 2.0 * cv;
                        g.w.t -= cv * ntt;
                    }
                }
                g
            }
        }
    }

    /// The loss terms and gradient at a fixed set of points (for tests).
    pub fn loss_and_gradient_at(&self, points: &[[f64; 2]]) -> (f64, Vec<f64>) {
        let share = self.sheet.size[0] * self.sheet.size[1] / points.len().div_ceil(2).max(1) as f64;
        let samples: Vec<Sample> = points
            .iter()
            .enumerate()
            .map(|(i, &p)| Sample::Interior(p, if i % 2 == 0 { share } else { 0.0 }))
            .collect();
        let (r, g) = self.batch_loss(&samples);
        (r.total(), g)
    }

    /// Mutable network (for tests that perturb parameters).
    pub fn network_mut(&mut self) -> &mut DeformationNetwork {
        &mut self.network
    }

    /// Runs `steps` Adam steps with the learning rate decaying from `lr` to `lr / 100`.
    pub fn train(&mut self, steps: usize, lr: f64) -> TrainReport {
        self.train_range(steps, lr, 0.01 * lr)
    }

    /// Runs `steps` Adam steps with the learning rate decaying geometrically from
    /// `lr_from` to `lr_to` (a long schedule can be run in pieces this way).
    pub fn train_range(&mut self, steps: usize, lr_from: f64, lr_to: f64) -> TrainReport {
        let (b1, b2, eps) = (0.9f64, 0.999f64, 1e-12);
        let mut last = TrainReport::default();
        for i in 0..steps {
            let samples = self.samples();
            let (rep, grad) = self.batch_loss(&samples);
            last = rep;
            self.step += 1;
            let rate = lr_from * (lr_to / lr_from).powf(i as f64 / steps.max(1) as f64);
            let (c1, c2) = (1.0 - b1.powi(self.step as i32), 1.0 - b2.powi(self.step as i32));
            let params = self.network.params_mut();
            for k in 0..params.len() {
                let gk = grad[k];
                if !gk.is_finite() {
                    continue;
                }
                self.m1[k] = b1 * self.m1[k] + (1.0 - b1) * gk;
                self.m2[k] = b2 * self.m2[k] + (1.0 - b2) * gk * gk;
                params[k] -= rate * (self.m1[k] / c1) / ((self.m2[k] / c2).sqrt() + eps);
            }
        }
        last.steps = self.step;
        last
    }
}

/// Relative L2 difference of u_n between the network and `reference` on a regular grid.
pub fn relative_l2(net: &DeformationNetwork, reference: impl Fn(f64, f64) -> f64, size: [f64; 2], n: usize) -> f64 {
    let mut tape = Tape::default();
    let (mut num, mut den) = (0.0, 0.0);
    for j in 0..=n {
        for i in 0..=n {
            let (s, t) = (size[0] * i as f64 / n as f64, size[1] * j as f64 / n as f64);
            let a = net.displacement(s, t, &mut tape);
            let b = reference(s, t);
            num += (a - b) * (a - b);
            den += b * b;
        }
    }
    (num / den.max(f64::MIN_POSITIVE)).sqrt()
}

/// One point of a [`learning_curve`]: the network after `steps` steps.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct LearningPoint {
    /// Adam steps so far.
    pub steps: usize,
    /// Wall time of the training so far, seconds.
    pub seconds: f64,
    /// Relative L2 difference of u_n from the reference (the solver's).
    pub relative_l2: f64,
    /// The physics loss of the last batch.
    pub loss: f64,
}

/// Trains `trainer` for `steps` Adam steps (the learning rate decaying from `lr` to
/// `lr / 100` over the whole run) in `checkpoints` equal pieces, scoring u_n against
/// `reference` on an `n × n` grid after each piece: the network's speed against its
/// error, for the network-against-solver curve. Time comes from `clock`; the scoring is
/// not counted in it.
pub fn learning_curve(
    trainer: &mut NetworkTrainer,
    steps: usize,
    checkpoints: usize,
    lr: f64,
    reference: impl Fn(f64, f64) -> f64,
    n: usize,
    clock: &dyn selvedge_types::Clock,
) -> Vec<LearningPoint> {
    let pieces = checkpoints.clamp(1, steps.max(1));
    let rate = |done: usize| lr * 0.01f64.powf(done as f64 / steps.max(1) as f64);
    let size = trainer.sheet().size;
    let (mut done, mut seconds) = (0usize, 0.0);
    let mut out = Vec::with_capacity(pieces);
    for k in 0..pieces {
        let next = steps * (k + 1) / pieces;
        let t0 = clock.now();
        let report = trainer.train_range(next - done, rate(done), rate(next));
        seconds += clock.now().seconds_since(t0);
        done = next;
        let relative_l2 = relative_l2(trainer.network(), &reference, size, n);
        out.push(LearningPoint { steps: done, seconds, relative_l2, loss: report.total() });
    }
    out
}
