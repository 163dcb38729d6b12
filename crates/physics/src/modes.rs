//! Natural modes of the sheet's transverse motion: the lowest K solutions of
//! K φ = ω² M φ, by shift-invert Lanczos with full reorthogonalisation in the M inner
//! product (each step is one sparse Cholesky solve), Rayleigh–Ritz on the tridiagonal.
//!
//! In-plane modes are left out on purpose: the membrane stiffness E h is four to six
//! orders of magnitude above the prestress, so in-plane frequencies sit far above the
//! transverse ones the eye sees, and in-plane loads are answered quasi-statically.

use faer::{Mat, Side};
use rand::{Rng, SeedableRng};

use super::loads::{contact_points, LoadCase};
use super::mesh::{SheetMesh, DOFS_PER_NODE};
use super::solver::SheetSolver;
use super::sparse::SparseSym;
use super::PhysicsError;

/// Relative Lanczos residual at which a Ritz pair counts as converged.
const RITZ_TOLERANCE: f64 = 1e-10;

/// The lowest transverse modes of a sheet, mass-normalised (φᵀ M φ = 1).
#[derive(Debug, Clone)]
pub struct ModalBasis {
    mesh: SheetMesh,
    /// ω² per mode, ascending.
    eigenvalues: Vec<f64>,
    /// Hermite nodal values of u_n per mode (all dofs, fixed ones zero).
    shapes: Vec<Vec<f64>>,
    /// Modal damping ratio (the same for every mode).
    damping_ratio: f64,
    /// Areal density, for gravity loads.
    areal_density: f64,
    /// Node values of every mode, node-major: `node_values[node * K + k]`.
    node_values: Vec<f64>,
    /// ∫ φ_k dA per mode: the modal force of a unit uniform pressure.
    uniform: Vec<f64>,
}

impl ModalBasis {
    /// The lowest `count` modes of `solver`'s sheet.
    pub fn compute(solver: &SheetSolver, count: usize) -> Result<Self, PhysicsError> {
        let sys = solver.transverse_system();
        let sheet = solver.sheet();
        let mat = &sheet.material;
        let long = sheet.size[0].max(sheet.size[1]);
        let k1 = std::f64::consts::PI / long;
        let tension = sheet.prestress.max_tension(sheet.size);
        let reference = (mat.bending_rigidity() * k1.powi(4) + tension * k1 * k1) / mat.areal_density();
        let (eigenvalues, vectors) = lowest_eigenpairs(&sys.stiffness, &sys.mass, count, -0.01 * reference)?;
        let map = solver.transverse_dofs();
        let shapes: Vec<Vec<f64>> = vectors.iter().map(|v| map.expand(v)).collect();
        let mesh = solver.mesh().clone();
        let kk = shapes.len();
        let mut node_values = vec![0.0; mesh.node_count() * kk];
        for (k, s) in shapes.iter().enumerate() {
            for node in 0..mesh.node_count() {
                node_values[node * kk + k] = s[node * DOFS_PER_NODE];
            }
        }
        let unit = LoadCase { pressure: 1.0, ..Default::default() }.vectors(&mesh, mat.areal_density());
        let uniform = shapes.iter().map(|s| s.iter().zip(&unit.components[2]).map(|(a, b)| a * b).sum()).collect();
        Ok(Self {
            mesh,
            eigenvalues,
            shapes,
            damping_ratio: mat.damping_ratio(),
            areal_density: mat.areal_density(),
            node_values,
            uniform,
        })
    }

    /// Number of modes.
    pub fn len(&self) -> usize {
        self.eigenvalues.len()
    }

    /// Whether there are no modes.
    pub fn is_empty(&self) -> bool {
        self.eigenvalues.is_empty()
    }

    /// The mesh the shapes live on.
    pub fn mesh(&self) -> &SheetMesh {
        &self.mesh
    }

    /// Angular frequencies ω, rad/s (rigid modes of a free sheet give 0).
    pub fn angular_frequencies(&self) -> Vec<f64> {
        self.eigenvalues.iter().map(|&l| l.max(0.0).sqrt()).collect()
    }

    /// Frequencies in hertz.
    pub fn frequencies_hz(&self) -> Vec<f64> {
        self.angular_frequencies().iter().map(|w| w / std::f64::consts::TAU).collect()
    }

    /// Modal damping ratio.
    pub fn damping_ratio(&self) -> f64 {
        self.damping_ratio
    }

    /// Hermite nodal values of mode `k`.
    pub fn shape(&self, k: usize) -> &[f64] {
        &self.shapes[k]
    }

    /// Node values of all modes, node-major (`[node * len() + k]`).
    pub fn node_values(&self) -> &[f64] {
        &self.node_values
    }

    /// Modal forces φ_kᵀ f of the transverse part of `load`, per unit modal mass: touches
    /// by evaluating the modes at their contact quadrature points, pressure and gravity
    /// change through the precomputed ∫ φ_k (cheap enough for ten contacts at 1 kHz).
    /// Non-finite inputs contribute nothing.
    pub fn modal_forces(&self, load: &LoadCase, out: &mut [f64]) {
        let kk = self.len();
        let uniform = load.pressure + self.areal_density * load.gravity_change[2];
        for (k, o) in out.iter_mut().enumerate().take(kk) {
            *o = if uniform.is_finite() { uniform * self.uniform[k] } else { 0.0 };
        }
        for p in &load.points {
            if !(p.at.iter().all(|x| x.is_finite()) && p.force[2].is_finite()) || p.force[2] == 0.0 {
                continue;
            }
            for (pos, w) in contact_points(p, &self.mesh) {
                let sh = self.mesh.shape(pos[0], pos[1]);
                let f = w * p.force[2];
                for (k, o) in out.iter_mut().enumerate().take(kk) {
                    let shape = &self.shapes[k];
                    let mut v = 0.0;
                    for c in 0..16 {
                        v += sh.n[c] * shape[sh.dofs[c]];
                    }
                    *o += f * v;
                }
            }
        }
    }

    /// dω_k²/dD per mode: how each frequency moves with the bending rigidity D, exactly
    /// φ_kᵀ K_B φ_k (Hellmann–Feynman: the modes are M-normalised and K = K_T + D K_B is
    /// linear in D, the prestress part K_T not depending on it). `solver` must be the one
    /// the basis was computed from; K_B is assembled from a copy of its sheet with D
    /// doubled, K_B = (K(2D) − K(D)) / D, which is exact by that linearity. ω_k² − D·(this)
    /// is the part of the stiffness the prestress gives: how much of a mode bending holds.
    pub fn bending_sensitivities(&self, solver: &SheetSolver) -> Result<Vec<f64>, PhysicsError> {
        let sheet = solver.sheet();
        if solver.mesh() != &self.mesh {
            return Err(PhysicsError::Unsupported(
                "bending_sensitivities: the solver's mesh is not the basis's".into(),
            ));
        }
        let d = sheet.material.bending_rigidity();
        let mut values = *sheet.material.values();
        values.bending_rigidity_n_m = Some(2.0 * d);
        let mut doubled = sheet.clone();
        doubled.material = super::Material::new(values)?;
        let map = solver.transverse_dofs();
        let stiff = super::assembly::assemble_transverse(&doubled, &self.mesh, map).stiffness;
        let base = &solver.transverse_system().stiffness;
        let (mut a, mut b) = (vec![0.0; map.equations()], vec![0.0; map.equations()]);
        Ok(self
            .shapes
            .iter()
            .map(|shape| {
                let x = map.restrict(shape);
                stiff.mul(&x, &mut a);
                base.mul(&x, &mut b);
                x.iter().zip(a.iter().zip(&b)).map(|(xi, (ai, bi))| xi * (ai - bi)).sum::<f64>() / d
            })
            .collect())
    }

    /// Mode `k`'s value at (s, t).
    pub fn shape_at(&self, k: usize, s: f64, t: f64) -> f64 {
        self.mesh.evaluate(&self.shapes[k], s, t).value
    }
}

/// The `count` smallest eigenpairs of K x = λ M x (K, M symmetric, M positive definite,
/// K − σM positive definite), M-orthonormal eigenvectors.
pub fn lowest_eigenpairs(
    k: &SparseSym,
    m: &SparseSym,
    count: usize,
    shift: f64,
) -> Result<(Vec<f64>, Vec<Vec<f64>>), PhysicsError> {
    let n = k.dim();
    let count = count.min(n);
    if count == 0 {
        return Ok((Vec::new(), Vec::new()));
    }
    let factor = k.add_scaled(-shift, m).factor()?;
    let mut rng = rand_pcg::Pcg64::seed_from_u64(0x5e1fed6e);
    let mut q: Vec<Vec<f64>> = Vec::new();
    let mut mq: Vec<Vec<f64>> = Vec::new();
    let (mut alpha, mut beta) = (Vec::<f64>::new(), Vec::<f64>::new());
    let mut r: Vec<f64> = (0..n).map(|_| rng.gen_range(-1.0..1.0)).collect();
    let mut target = (2 * count + 20).min(n);
    let mut tmp = vec![0.0; n];
    loop {
        // Normalise r in the M inner product (after orthogonalising it against q).
        for _ in 0..2 {
            orthogonalise(&mut r, &q, &mq);
        }
        m.mul(&r, &mut tmp);
        let b = r.iter().zip(&tmp).map(|(a, b)| a * b).sum::<f64>().max(0.0).sqrt();
        if !q.is_empty() {
            beta.push(b);
        }
        if b <= f64::EPSILON * 1e3 || !b.is_finite() {
            // Invariant subspace: restart with a fresh direction (beta = 0 decouples it).
            if let Some(last) = beta.last_mut() {
                *last = 0.0;
            }
            r = (0..n).map(|_| rng.gen_range(-1.0..1.0)).collect();
            for _ in 0..2 {
                orthogonalise(&mut r, &q, &mq);
            }
            m.mul(&r, &mut tmp);
            let b2 = r.iter().zip(&tmp).map(|(a, b)| a * b).sum::<f64>().max(0.0).sqrt();
            if !(b2 > 0.0 && b2.is_finite()) {
                break;
            }
            r.iter_mut().for_each(|x| *x /= b2);
            tmp.iter_mut().for_each(|x| *x /= b2);
        } else {
            r.iter_mut().for_each(|x| *x /= b);
            tmp.iter_mut().for_each(|x| *x /= b);
        }
        q.push(std::mem::take(&mut r));
        mq.push(tmp.clone());
        // w = (K − σM)⁻¹ M q_j
        let mut w = tmp.clone();
        factor.solve_in_place(&mut w);
        let j = q.len() - 1;
        let a: f64 = mq[j].iter().zip(&w).map(|(x, y)| x * y).sum();
        alpha.push(a);
        r = w;
        if q.len() >= target || q.len() == n {
            // Residual of the current step is r (not yet orthogonalised); do it now so the
            // convergence test uses the true next beta.
            for _ in 0..2 {
                orthogonalise(&mut r, &q, &mq);
            }
            m.mul(&r, &mut tmp);
            let bnext = r.iter().zip(&tmp).map(|(a, b)| a * b).sum::<f64>().max(0.0).sqrt();
            let (theta, s) = tridiagonal_eigen(&alpha, &beta)?;
            let len = theta.len();
            let converged = (0..count).all(|i| {
                let idx = len - 1 - i;
                let res = (bnext * s[(len - 1, idx)]).abs();
                res <= RITZ_TOLERANCE * theta[idx].abs()
            });
            if converged || q.len() == n || q.len() >= 8 * count + 200 {
                if !converged && q.len() < n {
                    return Err(PhysicsError::Numerical(format!(
                        "the eigen-solver did not converge for {count} modes in {} Lanczos steps",
                        q.len()
                    )));
                }
                let mut values = Vec::with_capacity(count);
                let mut vectors = Vec::with_capacity(count);
                for i in 0..count {
                    let idx = len - 1 - i;
                    values.push(shift + 1.0 / theta[idx]);
                    let mut v = vec![0.0; n];
                    for (jj, qj) in q.iter().enumerate() {
                        let c = s[(jj, idx)];
                        v.iter_mut().zip(qj).for_each(|(a, b)| *a += c * b);
                    }
                    vectors.push(v);
                }
                return Ok((values, vectors));
            }
            target = (target + count.max(20)).min(n);
        }
    }
    Err(PhysicsError::Numerical("the eigen-solver found no invariant subspace".into()))
}

/// r ← r − Σ q_i (M q_i · r).
fn orthogonalise(r: &mut [f64], q: &[Vec<f64>], mq: &[Vec<f64>]) {
    for (qi, mqi) in q.iter().zip(mq) {
        let c: f64 = mqi.iter().zip(r.iter()).map(|(a, b)| a * b).sum();
        r.iter_mut().zip(qi).for_each(|(a, b)| *a -= c * b);
    }
}

/// Eigenvalues (ascending) and eigenvectors (columns) of the symmetric tridiagonal
/// matrix with diagonal `alpha` and off-diagonal `beta`.
fn tridiagonal_eigen(alpha: &[f64], beta: &[f64]) -> Result<(Vec<f64>, Mat<f64>), PhysicsError> {
    let m = alpha.len();
    let t = Mat::<f64>::from_fn(m, m, |i, j| {
        if i == j {
            alpha[i]
        } else if i == j + 1 {
            beta.get(j).copied().unwrap_or(0.0)
        } else if j == i + 1 {
            beta.get(i).copied().unwrap_or(0.0)
        } else {
            0.0
        }
    });
    let evd = t
        .self_adjoint_eigen(Side::Lower)
        .map_err(|e| PhysicsError::Numerical(format!("tridiagonal eigen-decomposition failed: {e:?}")))?;
    let s = evd.S().column_vector();
    let values: Vec<f64> = (0..m).map(|i| s[i]).collect();
    Ok((values, evd.U().to_owned()))
}
