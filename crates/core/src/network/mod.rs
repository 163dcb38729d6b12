//! The paper's physically-aware deformation network: a light MLP on a smooth encoding of
//! the material coordinates (cubic B-spline feature grids, [`encoding`]), conditioned on
//! the material, that predicts the sheet's displacement u_n together with its bending
//! moments M, trained from physics alone:
//!
//! - L_mech (eq. 3): the equilibrium residual ∂²M_ab/∂a∂b − ∂_a(N_ab ∂_b w) − f at
//!   Monte-Carlo collocation points, sampled densely around the contact;
//! - L_hooke: stress–strain consistency, M = D [(1 − ν) κ + ν tr κ I] with κ = ∇∇w;
//! - L_normal: normal continuity, the mean squared rate of change of the surface normal
//!   (≈ |∇∇w|²), a small weight that keeps the surface free of wrinkling artefacts;
//! - boundary terms: M_nn = 0 on free and simply supported edges and the Kirchhoff
//!   shear V_n = ∂_n M_nn + 2 ∂_τ M_nτ − N_nn ∂_n w = 0 on free edges; w = 0 (and
//!   ∂_n w = 0 when clamped) is built into the output as a factor that vanishes there.
//!
//! The mixed form (w and M as outputs) keeps every loss at second order, so the
//! derivatives the losses need are exactly what [`jet::Jet`] carries; they are checked
//! against finite differences in the tests.

pub mod encoding;
pub mod jet;
mod local;
mod train;

pub use local::{LoadSupport, LocalUpdate, LocalUpdateReport};
pub use train::{learning_curve, relative_l2, Collocation, LearningPoint, NetworkTrainer, TrainReport};

use encoding::{LevelTap, SplineGridEncoding};
use jet::Jet;
use rand::{Rng, SeedableRng};

use selvedge_physics::mesh::DOFS_PER_NODE;
use selvedge_physics::{PhysicsError, Sheet, SheetDisplacement, SheetMesh};
use selvedge_types::scene::EdgeCondition;

/// Outputs: w, M_ss, M_tt, M_st (scaled).
pub const OUTPUTS: usize = 4;
/// Material conditioning inputs.
pub const CONDITIONING: usize = 3;

/// Sizes of the network.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NetworkConfig {
    /// Cells of the coarsest grid along the longer side.
    pub coarsest: usize,
    /// Grid levels (each twice as fine).
    pub levels: usize,
    /// Features per level.
    pub features: usize,
    /// Hidden tanh units.
    pub hidden: usize,
}

impl Default for NetworkConfig {
    fn default() -> Self {
        Self { coarsest: 4, levels: 5, features: 2, hidden: 32 }
    }
}

/// The network's parameters and the scales that make its outputs physical.
#[derive(Debug, Clone)]
pub struct DeformationNetwork {
    encoding: SplineGridEncoding,
    config: NetworkConfig,
    /// All parameters: [table | W (hidden × inputs) | b | V (outputs × hidden) | c].
    params: Vec<f64>,
    conditioning: [f64; CONDITIONING],
    /// Output scales: displacement (m) and moment (N).
    w_scale: f64,
    m_scale: f64,
    /// Edge exponents of the boundary factor (0 free, 1 pinned / simply supported, 2 clamped).
    edge_power: [u32; 4],
    size: [f64; 2],
}

/// Intermediate values of one forward pass, kept for the adjoint.
#[derive(Debug, Clone, Default)]
pub struct Tape {
    taps: Vec<LevelTap>,
    inputs: Vec<Jet>,
    pre: Vec<Jet>,
    hidden: Vec<Jet>,
    tanh: Vec<[f64; 4]>,
    outputs: [Jet; OUTPUTS],
    boundary: Jet,
}

/// Physical outputs at a point: w and the moments, as jets.
#[derive(Debug, Clone, Copy, Default)]
pub struct NetworkPoint {
    /// u_n, metres.
    pub w: Jet,
    /// (M_ss, M_tt, M_st), N.
    pub m: [Jet; 3],
}

impl DeformationNetwork {
    /// A freshly initialised network for `sheet`; `w_scale` and `m_scale` set the output
    /// units (the trainer derives them from the load).
    pub fn new(sheet: &Sheet, config: NetworkConfig, w_scale: f64, m_scale: f64, seed: u64) -> Self {
        let encoding = SplineGridEncoding::new(sheet.size, config.coarsest, config.levels, config.features);
        let inputs = encoding.width() + CONDITIONING;
        let h = config.hidden;
        let n = encoding.table_len + h * inputs + h + OUTPUTS * h + OUTPUTS;
        let mut rng = rand_pcg::Pcg64::seed_from_u64(seed);
        let mut params = vec![0.0; n];
        for p in params[..encoding.table_len].iter_mut() {
            *p = rng.gen_range(-1e-2..1e-2);
        }
        let wb = (6.0 / (inputs + h) as f64).sqrt();
        let off = encoding.table_len;
        for p in params[off..off + h * inputs].iter_mut() {
            *p = rng.gen_range(-wb..wb);
        }
        let vb = (6.0 / (h + OUTPUTS) as f64).sqrt();
        let off = encoding.table_len + h * inputs + h;
        for p in params[off..off + OUTPUTS * h].iter_mut() {
            *p = rng.gen_range(-vb..vb);
        }
        let b = &sheet.boundary;
        let power = |c: EdgeCondition| match c {
            EdgeCondition::Free => 0,
            EdgeCondition::Pinned | EdgeCondition::SimplySupported => 1,
            EdgeCondition::Clamped => 2,
        };
        let m = &sheet.material;
        let conditioning = [
            (m.bending_rigidity().log10() + 5.0) / 3.0,
            (m.areal_density().log10() + 1.0) / 2.0,
            ((sheet.prestress.max_tension(sheet.size) + 1e-6).log10()) / 3.0,
        ];
        Self {
            encoding,
            config,
            params,
            conditioning,
            w_scale,
            m_scale,
            edge_power: [power(b.s_min), power(b.s_max), power(b.t_min), power(b.t_max)],
            size: sheet.size,
        }
    }

    /// Trainable parameters.
    pub fn parameter_count(&self) -> usize {
        self.params.len()
    }

    /// The configuration.
    pub fn config(&self) -> NetworkConfig {
        self.config
    }

    fn inputs(&self) -> usize {
        self.encoding.width() + CONDITIONING
    }

    /// The factor that makes w vanish on held edges: per held edge (distance / extent),
    /// squared when clamped, and ×4 (×16 clamped) when both edges of an axis are held, so
    /// the factor is at most 1 and of order 1 inside the sheet.
    fn boundary_factor(&self, s: f64, t: f64) -> Jet {
        let mut g = Jet::constant(1.0);
        for axis in 0..2 {
            let (x, ext) = if axis == 0 { (s, self.size[0]) } else { (t, self.size[1]) };
            let (p_lo, p_hi) = (self.edge_power[2 * axis], self.edge_power[2 * axis + 1]);
            for (p, d, dd) in [(p_lo, x / ext, 1.0 / ext), (p_hi, (ext - x) / ext, -1.0 / ext)] {
                if p == 0 {
                    continue;
                }
                let mut f = Jet::constant(d);
                if axis == 0 {
                    f.s = dd;
                } else {
                    f.t = dd;
                }
                if p == 2 {
                    f = Jet::mul(&f, &f);
                }
                g = Jet::mul(&g, &f);
            }
            if p_lo > 0 && p_hi > 0 {
                g = g.scaled(4f64.powi(p_lo.min(p_hi) as i32));
            }
        }
        g
    }

    /// Forward pass at (s, t), keeping what the adjoint needs in `tape`.
    pub fn forward(&self, s: f64, t: f64, tape: &mut Tape) -> NetworkPoint {
        let e = &self.encoding;
        let (ni, h) = (self.inputs(), self.config.hidden);
        e.taps(s, t, &mut tape.taps);
        tape.inputs.resize(ni, Jet::default());
        e.encode(&self.params, &tape.taps, &mut tape.inputs[..e.width()]);
        for (k, c) in self.conditioning.iter().enumerate() {
            tape.inputs[e.width() + k] = Jet::constant(*c);
        }
        let w_off = e.table_len;
        let b_off = w_off + h * ni;
        let v_off = b_off + h;
        let c_off = v_off + OUTPUTS * h;
        tape.pre.resize(h, Jet::default());
        tape.hidden.resize(h, Jet::default());
        tape.tanh.resize(h, [0.0; 4]);
        for j in 0..h {
            let mut a = Jet::constant(self.params[b_off + j]);
            let row = &self.params[w_off + j * ni..w_off + (j + 1) * ni];
            for (wji, x) in row.iter().zip(&tape.inputs) {
                a.add_scaled(*wji, x);
            }
            let (hj, d) = Jet::tanh(&a);
            tape.pre[j] = a;
            tape.hidden[j] = hj;
            tape.tanh[j] = d;
        }
        for k in 0..OUTPUTS {
            let mut o = Jet::constant(self.params[c_off + k]);
            for j in 0..h {
                o.add_scaled(self.params[v_off + k * h + j], &tape.hidden[j]);
            }
            tape.outputs[k] = o;
        }
        tape.boundary = self.boundary_factor(s, t);
        NetworkPoint {
            w: Jet::mul(&tape.boundary, &tape.outputs[0]).scaled(self.w_scale),
            m: [
                tape.outputs[1].scaled(self.m_scale),
                tape.outputs[2].scaled(self.m_scale),
                tape.outputs[3].scaled(self.m_scale),
            ],
        }
    }

    /// Adds to `grad` (same layout as the parameters) the gradient of a loss whose
    /// derivatives with respect to the physical outputs at this point are `g`.
    pub fn backward(&self, tape: &Tape, g: &NetworkPoint, grad: &mut [f64]) {
        let e = &self.encoding;
        let (ni, h) = (self.inputs(), self.config.hidden);
        let w_off = e.table_len;
        let b_off = w_off + h * ni;
        let v_off = b_off + h;
        let c_off = v_off + OUTPUTS * h;
        let mut go = [Jet::default(); OUTPUTS];
        go[0] = Jet::mul_adjoint(&tape.boundary, &g.w.scaled(self.w_scale));
        for k in 0..3 {
            go[k + 1] = g.m[k].scaled(self.m_scale);
        }
        let mut gh = vec![Jet::default(); h];
        for k in 0..OUTPUTS {
            grad[c_off + k] += go[k].v;
            for j in 0..h {
                grad[v_off + k * h + j] += go[k].dot(&tape.hidden[j]);
                gh[j].add_scaled(self.params[v_off + k * h + j], &go[k]);
            }
        }
        let mut gi = vec![Jet::default(); ni];
        for j in 0..h {
            let ga = Jet::tanh_adjoint(&tape.pre[j], tape.tanh[j], &gh[j]);
            grad[b_off + j] += ga.v;
            let row = w_off + j * ni;
            for i in 0..ni {
                grad[row + i] += ga.dot(&tape.inputs[i]);
                gi[i].add_scaled(self.params[row + i], &ga);
            }
        }
        e.backward(&tape.taps, &gi[..e.width()], &mut grad[..e.table_len]);
    }

    /// u_n at (s, t).
    pub fn displacement(&self, s: f64, t: f64, tape: &mut Tape) -> f64 {
        self.forward(s, t, tape).w.v
    }

    /// The network's u_n on `mesh` as a sheet displacement (Hermite nodal values from
    /// the output's value and derivatives; no in-plane part), for the physics that takes
    /// a static response.
    pub fn static_response(&self, mesh: &SheetMesh) -> Result<SheetDisplacement, PhysicsError> {
        let [ni, nj] = mesh.nodes();
        let mut u_n = vec![0.0; mesh.node_count() * DOFS_PER_NODE];
        let mut tape = Tape::default();
        for j in 0..nj {
            for i in 0..ni {
                let [s, t] = mesh.node_position(i, j);
                let w = self.forward(s, t, &mut tape).w;
                u_n[mesh.node(i, j) * DOFS_PER_NODE..][..DOFS_PER_NODE].copy_from_slice(&[w.v, w.s, w.t, w.st]);
            }
        }
        let zero = vec![0.0; u_n.len()];
        SheetDisplacement::from_nodal(mesh.clone(), [zero.clone(), zero, u_n])
    }

    /// Multiplies every output (w and the moments) by `k`: the network of k times the
    /// load, by linearity.
    pub fn scale_outputs(&mut self, k: f64) {
        let h = self.config.hidden;
        let v_off = self.encoding.table_len + h * self.inputs() + h;
        for p in &mut self.params[v_off..] {
            *p *= k;
        }
    }

    /// Parameters (read-only).
    pub fn params(&self) -> &[f64] {
        &self.params
    }

    /// Parameters (for the optimiser).
    pub fn params_mut(&mut self) -> &mut [f64] {
        &mut self.params
    }
}

#[cfg(test)]
mod tests;
