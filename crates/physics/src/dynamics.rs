//! Modal dynamics: every mode is a damped oscillator q̈ + 2ζω q̇ + ω² q = F(t), advanced
//! over each step by its exact solution for a force held constant over the step
//! (zero-order hold). The update is the matrix exponential of the oscillator, so it is
//! stable for any stiffness and step and conserves an undamped mode's energy to rounding.

use selvedge_types::scene::DisplacementField;

use super::modes::ModalBasis;
use super::PhysicsError;

/// The exact one-step map of one damped oscillator: [q, q̇] ← Φ [q, q̇] + Γ F.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OscillatorStep {
    /// Φ row-major.
    pub phi: [f64; 4],
    /// Γ (response to a unit constant force over the step).
    pub gamma: [f64; 2],
}

impl OscillatorStep {
    /// The exact map over `dt` for natural frequency `omega` (rad/s) and damping ratio `zeta`.
    pub fn new(omega: f64, zeta: f64, dt: f64) -> Self {
        let w = if omega.is_finite() { omega.max(0.0) } else { 0.0 };
        let z = if zeta.is_finite() { zeta.max(0.0) } else { 0.0 };
        let x = w * dt;
        if x < 0.5 {
            return Self::series(w, z, dt);
        }
        let decay = (-z * x).exp();
        let (p00, p01, p10, p11);
        if z < 1.0 {
            let wd = w * (1.0 - z * z).sqrt();
            let (s, c) = (wd * dt).sin_cos();
            // s/wd computed as dt·sinc to stay exact near critical damping.
            let s_over_wd = if wd * dt > 1e-8 { s / wd } else { dt };
            p00 = decay * (c + z * w * s_over_wd);
            p01 = decay * s_over_wd;
            p10 = -decay * w * w * s_over_wd;
            p11 = decay * (c - z * w * s_over_wd);
        } else {
            let wh = w * (z * z - 1.0).sqrt();
            // e^{-ζx} cosh/sinh combined as decaying exponentials to avoid overflow.
            let (ep, em) = ((-(z * w - wh) * dt).exp(), (-(z * w + wh) * dt).exp());
            let ch = 0.5 * (ep + em);
            let sh_over_wh = if wh * dt > 1e-8 { 0.5 * (ep - em) / wh } else { dt * decay };
            p00 = ch + z * w * sh_over_wh;
            p01 = sh_over_wh;
            p10 = -w * w * sh_over_wh;
            p11 = ch - z * w * sh_over_wh;
        }
        Self { phi: [p00, p01, p10, p11], gamma: [(1.0 - p00) / (w * w), p01] }
    }

    /// Φ and Γ from the power series of the solution for ω·dt < 0.5 (exact for ω = 0,
    /// where the closed forms divide by ω²).
    fn series(w: f64, z: f64, dt: f64) -> Self {
        let (q0, v0) = series_solution(w, z, dt, 1.0, 0.0, 0.0);
        let (q1, v1) = series_solution(w, z, dt, 0.0, 1.0, 0.0);
        let (g0, g1) = series_solution(w, z, dt, 0.0, 0.0, 1.0);
        Self { phi: [q0, q1, v0, v1], gamma: [g0, g1] }
    }

    /// Advances (q, q̇) by one step under constant force `f`.
    #[inline]
    pub fn apply(&self, q: &mut f64, qd: &mut f64, f: f64) {
        let (a, b) = (*q, *qd);
        *q = self.phi[0] * a + self.phi[1] * b + self.gamma[0] * f;
        *qd = self.phi[2] * a + self.phi[3] * b + self.gamma[1] * f;
    }
}

/// (q, q̇) at `dt` of q̈ + 2ζω q̇ + ω² q = f from (q0, v0), summing the power series
/// q = Σ a_k t^k with a_{k+2} = (f δ_k0 − 2ζω (k+1) a_{k+1} − ω² a_k) / ((k+2)(k+1));
/// 40 terms at ω·dt < 0.5 leave a remainder far below rounding.
fn series_solution(w: f64, z: f64, dt: f64, q0: f64, v0: f64, f: f64) -> (f64, f64) {
    let (mut a_prev, mut a_cur) = (q0, v0);
    let (mut q, mut qd) = (q0 + v0 * dt, v0);
    let mut pow = dt; // dt^(k+1)
    for k in 0..40 {
        let kf = k as f64;
        let forcing = if k == 0 { f } else { 0.0 };
        let a_next = (forcing - 2.0 * z * w * (kf + 1.0) * a_cur - w * w * a_prev) / ((kf + 2.0) * (kf + 1.0));
        qd += (kf + 2.0) * a_next * pow;
        pow *= dt;
        q += a_next * pow;
        a_prev = a_cur;
        a_cur = a_next;
    }
    (q, qd)
}

/// The sheet's transverse motion as modal amplitudes, advanced a fixed step at a time.
#[derive(Debug, Clone)]
pub struct ModalDynamics {
    steps: Vec<OscillatorStep>,
    omega: Vec<f64>,
    q: Vec<f64>,
    qd: Vec<f64>,
    dt: f64,
    overflows: u64,
}

impl ModalDynamics {
    /// At rest, stepping `dt` seconds at a time (1 ms at the station's physics rate).
    pub fn new(basis: &ModalBasis, dt: f64) -> Result<Self, PhysicsError> {
        if !(dt.is_finite() && dt > 0.0) {
            return Err(PhysicsError::Numerical(format!("time step must be positive and finite (found {dt})")));
        }
        let omega = basis.angular_frequencies();
        let zeta = basis.damping_ratio();
        Ok(Self::from_frequencies(&omega, zeta, dt))
    }

    /// At rest, for oscillators of angular frequencies `omega` and damping ratio `zeta`.
    pub fn from_frequencies(omega: &[f64], zeta: f64, dt: f64) -> Self {
        Self {
            steps: omega.iter().map(|&w| OscillatorStep::new(w, zeta, dt)).collect(),
            omega: omega.to_vec(),
            q: vec![0.0; omega.len()],
            qd: vec![0.0; omega.len()],
            dt,
            overflows: 0,
        }
    }

    /// The step, seconds.
    pub fn dt(&self) -> f64 {
        self.dt
    }

    /// Modal amplitudes q.
    pub fn amplitudes(&self) -> &[f64] {
        &self.q
    }

    /// Modal velocities q̇.
    pub fn velocities(&self) -> &[f64] {
        &self.qd
    }

    /// Sets the state (e.g. an initial displacement in modal coordinates).
    pub fn set_state(&mut self, q: &[f64], qd: &[f64]) {
        for (d, s) in self.q.iter_mut().zip(q) {
            *d = *s;
        }
        for (d, s) in self.qd.iter_mut().zip(qd) {
            *d = *s;
        }
    }

    /// Advances one step with modal forces `f` (φᵀ f per unit modal mass) held constant;
    /// non-finite forces count as zero so a bad input cannot poison the state, and a mode
    /// that a finite but enormous force drove past f64's range starts again from rest
    /// (counted in [`ModalDynamics::overflows`]).
    pub fn step(&mut self, f: &[f64]) {
        for k in 0..self.steps.len() {
            let fk = f.get(k).copied().filter(|x| x.is_finite()).unwrap_or(0.0);
            self.steps[k].apply(&mut self.q[k], &mut self.qd[k], fk);
            if !(self.q[k].is_finite() && self.qd[k].is_finite()) {
                (self.q[k], self.qd[k]) = (0.0, 0.0);
                self.overflows += 1;
            }
        }
    }

    /// How many times a mode left f64's range and was restarted from rest.
    pub fn overflows(&self) -> u64 {
        self.overflows
    }

    /// Mechanical energy per unit modal mass, Σ ½ (q̇² + ω² q²).
    pub fn energy(&self) -> f64 {
        self.q.iter().zip(&self.qd).zip(&self.omega).map(|((q, qd), w)| 0.5 * (qd * qd + w * w * q * q)).sum()
    }

    /// Writes u_n at the mesh nodes (u_s = u_t = 0) into `field`, which must have the
    /// basis mesh's node grid.
    pub fn displacement_into(&self, basis: &ModalBasis, field: &mut DisplacementField) -> Result<(), PhysicsError> {
        let [ni, nj] = basis.mesh().nodes();
        if field.nx() != ni || field.ny() != nj {
            return Err(PhysicsError::Numerical(format!(
                "displacement field is {}×{} nodes, the modal mesh {ni}×{nj}",
                field.nx(),
                field.ny()
            )));
        }
        let kk = basis.len();
        let vals = basis.node_values();
        for j in 0..nj {
            for i in 0..ni {
                let node = i + j * ni;
                let row = &vals[node * kk..(node + 1) * kk];
                let un: f64 = row.iter().zip(&self.q).map(|(a, b)| a * b).sum();
                field.set_node(i, j, [0.0, 0.0, un]);
            }
        }
        Ok(())
    }
}

/// The quasi-static part of the response that the kept modes miss (the
/// mode-acceleration correction): r = K⁻¹ f − Σ_k φ_k (φ_kᵀ f) / ω_k². Added to the modal
/// displacement it makes the settled response under a press exact instead of ~25 % short
/// right under the finger with K = 64. It costs one transverse back-substitution per
/// load shape, so a station recomputes it when a contact moves, not every tick.
pub fn static_correction(
    solver: &super::SheetSolver,
    basis: &ModalBasis,
    load: &super::LoadCase,
) -> Result<Vec<f64>, PhysicsError> {
    let full = solver.solve(load)?;
    let mut f = vec![0.0; basis.len()];
    basis.modal_forces(load, &mut f);
    let omega = basis.angular_frequencies();
    let mut r = full.component(2).to_vec();
    for k in 0..basis.len() {
        if omega[k] > 0.0 {
            let c = f[k] / (omega[k] * omega[k]);
            for (x, p) in r.iter_mut().zip(basis.shape(k)) {
                *x -= c * p;
            }
        }
    }
    // Node values only (what the renderer's field needs).
    Ok(r.iter().step_by(super::mesh::DOFS_PER_NODE).copied().collect())
}
