//! The paper's local incremental update: when a large interaction event changes the load,
//! a bounded number of Adam steps of the training losses with collocation concentrated
//! in the support Ω_p of the change, updating only the grid entries whose B-spline
//! support meets Ω_p (and their neighbours) at the full rate and the MLP at a small one.
//! Coarse levels, whose supports span much of the sheet, carry the far field of the
//! change; fine levels change only near it. Every other parameter keeps its bits.

use rand::Rng;

use super::encoding::SplineGridEncoding;
use super::train::Sample;
use super::NetworkTrainer;
use selvedge_physics::sheet::Edge;
use selvedge_physics::{LoadCase, PhysicsError};
use selvedge_types::scene::EdgeCondition;
use selvedge_types::{Clock, MonotonicClock};

/// How much one local update may do.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LocalUpdate {
    /// Adam steps per update.
    pub steps: usize,
    /// Interior collocation points per step (plus the load's quadrature and an eighth more
    /// on the edges).
    pub batch: usize,
    /// Learning rate of the grid entries, decaying to a tenth over the steps.
    pub rate: f64,
    /// The MLP's rate as a fraction of `rate` (it is shared by the whole sheet).
    pub mlp_rate_fraction: f64,
    /// Ω_p: discs of the changed contacts' radius plus this margin, metres.
    pub support_margin_m: f64,
    /// Control points beyond those whose support meets Ω_p, per level and side.
    pub neighbours: usize,
}

impl Default for LocalUpdate {
    /// 64 steps of 384 points from 0.03 (MLP 0.003), Ω_p = contact + 10 cm, one neighbour.
    fn default() -> Self {
        LocalUpdate { steps: 64, batch: 384, rate: 0.03, mlp_rate_fraction: 0.1, support_margin_m: 0.10, neighbours: 1 }
    }
}

/// The support Ω_p of a change of load: discs on the sheet (centre, radius), metres.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct LoadSupport {
    /// The discs.
    pub discs: Vec<([f64; 2], f64)>,
}

impl LoadSupport {
    /// Where `to` differs from `from`: every contact of either that the other does not
    /// have bit for bit, as a disc of its contact radius plus `margin_m`; a changed
    /// uniform pressure or gravity covers the whole sheet (`size`).
    pub fn of_change(from: &LoadCase, to: &LoadCase, margin_m: f64, size: [f64; 2]) -> Self {
        let same = |a: &selvedge_physics::PointLoad, b: &selvedge_physics::PointLoad| {
            a.at == b.at && a.force == b.force && a.radius == b.radius
        };
        let mut discs = Vec::new();
        for (mine, other) in [(&to.points, &from.points), (&from.points, &to.points)] {
            for p in mine.iter().filter(|p| !other.iter().any(|q| same(p, q))) {
                discs.push((p.at, p.radius.max(0.0) + margin_m.max(0.0)));
            }
        }
        if from.pressure != to.pressure || from.gravity_change != to.gravity_change {
            let centre = [0.5 * size[0], 0.5 * size[1]];
            discs.push((centre, 0.5 * size[0].hypot(size[1])));
        }
        LoadSupport { discs }
    }

    /// Whether there is no change.
    pub fn is_empty(&self) -> bool {
        self.discs.is_empty()
    }

    /// Whether the rectangle `lo`..`hi` meets Ω_p.
    pub fn meets_rect(&self, lo: [f64; 2], hi: [f64; 2]) -> bool {
        self.discs.iter().any(|(c, r)| {
            let dx = (lo[0] - c[0]).max(c[0] - hi[0]).max(0.0);
            let dy = (lo[1] - c[1]).max(c[1] - hi[1]).max(0.0);
            dx.hypot(dy) <= *r
        })
    }
}

impl SplineGridEncoding {
    /// Table indices (every feature) of the control points whose B-spline support meets
    /// `support`, widened by `neighbours` control points on each side, coarse to fine.
    pub fn entries_meeting(&self, support: &LoadSupport, neighbours: usize) -> Vec<usize> {
        let mut out = Vec::new();
        let n = neighbours as f64;
        for lv in &self.levels {
            let stride = lv.cells[0] + 3;
            // Control point i of a level weights cells i − 3 … i: s ∈ [(i − 3) h, (i + 1) h].
            for iy in 0..lv.cells[1] + 3 {
                for ix in 0..lv.cells[0] + 3 {
                    let lo = [(ix as f64 - 3.0 - n) * lv.h[0], (iy as f64 - 3.0 - n) * lv.h[1]];
                    let hi = [(ix as f64 + 1.0 + n) * lv.h[0], (iy as f64 + 1.0 + n) * lv.h[1]];
                    if support.meets_rect(lo, hi) {
                        let first = lv.offset + (ix + iy * stride) * self.features;
                        out.extend(first..first + self.features);
                    }
                }
            }
        }
        out
    }
}

/// What one local update did.
#[derive(Debug, Clone, Copy, PartialEq, Default, serde::Serialize)]
pub struct LocalUpdateReport {
    /// Adam steps taken.
    pub steps: usize,
    /// Collocation points per step (interior and edge).
    pub points_per_step: usize,
    /// Grid entries updated, of `table_entries`.
    pub entries_updated: usize,
    /// All grid entries.
    pub table_entries: usize,
    /// MLP parameters (all updated, at the small rate).
    pub mlp_parameters: usize,
    /// The losses (mechanics + Hooke + normal + boundary + potential energy) on the first
    /// step's points before the update …
    pub loss_before: f64,
    /// … and on the same points after it.
    pub loss_after: f64,
    /// Wall time of the update, seconds.
    pub seconds: f64,
    /// When the new load was k times the old one: k (the outputs were scaled, no step
    /// was needed); 0 otherwise.
    pub scaled: f64,
}

/// k when `to` is k times `from` (same contacts at the same places and radii, every force,
/// the pressure and the gravity change scaled by one finite k ≠ 0, 1).
fn proportion(from: &LoadCase, to: &LoadCase) -> Option<f64> {
    if from.points.len() != to.points.len() {
        return None;
    }
    let pairs = from
        .points
        .iter()
        .zip(&to.points)
        .flat_map(|(a, b)| a.force.into_iter().zip(b.force))
        .chain([(from.pressure, to.pressure)])
        .chain(from.gravity_change.into_iter().zip(to.gravity_change));
    let placed = from.points.iter().zip(&to.points).all(|(a, b)| a.at == b.at && a.radius == b.radius);
    let mut k = None;
    for (a, b) in pairs {
        match (a == 0.0, b == 0.0) {
            (true, true) => continue,
            (true, false) | (false, true) => return None,
            (false, false) => {
                let r = b / a;
                match k {
                    None => k = Some(r),
                    Some(k0) if (r - k0).abs() <= 1e-12 * k0.abs() => {}
                    Some(_) => return None,
                }
            }
        }
    }
    k.filter(|k: &f64| placed && k.is_finite() && *k != 0.0 && *k != 1.0)
}

impl NetworkTrainer {
    /// Adapts the network to `load` by the local incremental update (see the module
    /// docs): Ω_p is where `load` differs from the load trained for so far. The load
    /// must be one [`NetworkTrainer::new`] accepts; an unchanged load does nothing.
    pub fn local_update(&mut self, load: LoadCase, update: &LocalUpdate) -> Result<LocalUpdateReport, PhysicsError> {
        let clock = MonotonicClock::new();
        let started = clock.now();
        if !(update.rate.is_finite() && update.rate > 0.0 && update.mlp_rate_fraction.is_finite()) {
            return Err(PhysicsError::Unsupported("local update: rate must be positive and finite".into()));
        }
        let support = LoadSupport::of_change(self.load(), &load, update.support_margin_m, self.sheet.size);
        let scale = proportion(self.load(), &load);
        self.set_load(load)?;
        let table = self.network.encoding.table_len;
        let mlp = self.network.parameter_count() - table;
        let mut report = LocalUpdateReport { table_entries: table, mlp_parameters: mlp, ..Default::default() };
        if let Some(k) = scale.filter(|_| !support.is_empty()) {
            // Linear theory: k times the load is k times the response, w and M alike;
            // the output layer scaled by k gives it exactly, at no cost.
            self.network.scale_outputs(k);
            report.scaled = k;
            report.seconds = clock.now().seconds_since(started);
            return Ok(report);
        }
        if support.is_empty() || update.steps == 0 {
            report.seconds = clock.now().seconds_since(started);
            return Ok(report);
        }
        let entries = self.network.encoding.entries_meeting(&support, update.neighbours);
        report.entries_updated = entries.len();
        // Adam on the updated parameters only, fresh moments per update.
        let updated: Vec<(usize, f64)> = entries
            .iter()
            .map(|&k| (k, 1.0))
            .chain((table..table + mlp).map(|k| (k, update.mlp_rate_fraction)))
            .collect();
        let (b1, b2, eps) = (0.9f64, 0.999f64, 1e-12);
        let (mut m1, mut m2) = (vec![0.0; updated.len()], vec![0.0; updated.len()]);
        let first = self.local_samples(&support, update.batch);
        report.points_per_step = first.len();
        for step in 0..update.steps {
            let samples = if step == 0 { first.clone() } else { self.local_samples(&support, update.batch) };
            let (rep, grad) = self.batch_loss(&samples);
            if step == 0 {
                report.loss_before = rep.mechanics + rep.hooke + rep.normal + rep.boundary + rep.energy;
            }
            let rate = update.rate * 0.1f64.powf(step as f64 / update.steps as f64);
            let (c1, c2) = (1.0 - b1.powi(step as i32 + 1), 1.0 - b2.powi(step as i32 + 1));
            let params = self.network.params_mut();
            for (slot, &(k, scale)) in updated.iter().enumerate() {
                let g = grad[k];
                if !g.is_finite() {
                    continue;
                }
                m1[slot] = b1 * m1[slot] + (1.0 - b1) * g;
                m2[slot] = b2 * m2[slot] + (1.0 - b2) * g * g;
                params[k] -= rate * scale * (m1[slot] / c1) / ((m2[slot] / c2).sqrt() + eps);
            }
            report.steps += 1;
        }
        let (rep, _) = self.batch_loss(&first);
        report.loss_after = rep.mechanics + rep.hooke + rep.normal + rep.boundary + rep.energy;
        report.seconds = clock.now().seconds_since(started);
        Ok(report)
    }

    /// Collocation points: half Gaussian around Ω_p's discs in turn (σ = twice the
    /// contact radius, where the residual is largest), half uniform over the sheet with
    /// its share of the strain energy, the new load's quadrature for its work, and points
    /// on the natural-condition edges. The total potential energy is an integral over
    /// the whole sheet: measured, points in Ω_p alone left the error against the solver
    /// where it was (docs/physics.md), while restricting the parameters to Ω_p costs
    /// nothing.
    fn local_samples(&mut self, support: &LoadSupport, batch: usize) -> Vec<Sample> {
        let [w, h] = self.sheet.size;
        let sigma = 2.0 * self.terms.contact_radius;
        let batch = batch.max(16);
        let mut out = Vec::with_capacity(batch + batch / 8 + self.terms.load_points.len());
        let share = w * h / (batch / 2).max(1) as f64;
        for i in 0..batch {
            if i % 2 == 0 {
                let (c, r) = support.discs[(i / 2) % support.discs.len()];
                let (u1, u2): (f64, f64) = (self.rng.gen_range(1e-12..1.0), self.rng.gen_range(0.0..1.0));
                let rad = (sigma * (-2.0 * u1.ln()).sqrt()).min(r);
                let th = std::f64::consts::TAU * u2;
                let p = [(c[0] + rad * th.cos()).clamp(0.0, w), (c[1] + rad * th.sin()).clamp(0.0, h)];
                out.push(Sample::Interior(p, 0.0));
            } else {
                out.push(Sample::Interior([self.rng.gen_range(0.0..w), self.rng.gen_range(0.0..h)], share));
            }
        }
        for (x, wt) in &self.terms.load_points {
            out.push(Sample::Load(*x, *wt));
        }
        let per_edge = (batch / 32).max(1);
        for e in Edge::ALL {
            let cond = e.condition(&self.sheet.boundary);
            if cond == EdgeCondition::Clamped {
                continue;
            }
            let free = cond == EdgeCondition::Free;
            for _ in 0..per_edge {
                out.push(match e {
                    Edge::SMin => Sample::Edge([0.0, self.rng.gen_range(0.0..h)], 0, free),
                    Edge::SMax => Sample::Edge([w, self.rng.gen_range(0.0..h)], 0, free),
                    Edge::TMin => Sample::Edge([self.rng.gen_range(0.0..w), 0.0], 1, free),
                    Edge::TMax => Sample::Edge([self.rng.gen_range(0.0..w), h], 1, free),
                });
            }
        }
        out
    }
}
