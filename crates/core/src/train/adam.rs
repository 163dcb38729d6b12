//! Adam (Kingma & Ba 2015) with bias correction; dense for the MLPs, sparse for the hash
//! table (only entries a step touched are updated, as in instant-ngp, so the cost of a
//! step follows what it used, not the table size).

/// Adam hyper-parameters for one update.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AdamParams {
    /// Learning rate.
    pub lr: f32,
    /// First-moment decay.
    pub beta1: f32,
    /// Second-moment decay.
    pub beta2: f32,
    /// Denominator guard.
    pub epsilon: f32,
    /// L2 weight decay added to the gradient.
    pub weight_decay: f32,
    /// 1-based optimiser step (for bias correction).
    pub step: u32,
}

impl AdamParams {
    /// (lr / (1 − β1^t), 1 / (1 − β2^t)): the bias-corrected step factors.
    fn corrections(&self) -> (f32, f32) {
        let t = self.step.max(1) as i32;
        (self.lr / (1.0 - self.beta1.powi(t)), 1.0 / (1.0 - self.beta2.powi(t)))
    }
}

/// Moment estimates for a parameter vector.
#[derive(Debug, Clone)]
pub struct Adam {
    m: Vec<f32>,
    v: Vec<f32>,
}

#[inline(always)]
fn update_one(p: &mut f32, g: f32, m: &mut f32, v: &mut f32, hp: &AdamParams, lr_c: f32, v_c: f32) {
    // A non-finite gradient (a blown-up sample) must not poison the moments.
    let g = if g.is_finite() { g + hp.weight_decay * *p } else { 0.0 };
    *m = hp.beta1 * *m + (1.0 - hp.beta1) * g;
    *v = hp.beta2 * *v + (1.0 - hp.beta2) * g * g;
    *p -= lr_c * *m / ((*v * v_c).sqrt() + hp.epsilon);
}

impl Adam {
    /// Zero moments for `n` parameters.
    pub fn new(n: usize) -> Self {
        Adam { m: vec![0.0; n], v: vec![0.0; n] }
    }

    /// Updates every parameter from `grad`, then zeroes `grad`.
    pub fn update_dense(&mut self, params: &mut [f32], grad: &mut [f32], hp: &AdamParams) {
        let (lr_c, v_c) = hp.corrections();
        for i in 0..params.len() {
            update_one(&mut params[i], grad[i], &mut self.m[i], &mut self.v[i], hp, lr_c, v_c);
            grad[i] = 0.0;
        }
    }

    /// Sparse update of a table with `f` floats per entry: for every entry whose bit is set
    /// in `touched`, sums its gradient over `grads` (one buffer per task, summed in order so
    /// results do not depend on scheduling), updates it and zeroes those gradients.
    /// `entry0` is the entry index of `params[0]` (for updating a chunk of a table).
    pub fn update_entries(
        m: &mut [f32],
        v: &mut [f32],
        params: &mut [f32],
        grads: &mut [&mut [f32]],
        touched: &[u64],
        f: usize,
        hp: &AdamParams,
    ) {
        let (lr_c, v_c) = hp.corrections();
        for (w, &word) in touched.iter().enumerate() {
            let mut bits = word;
            while bits != 0 {
                let b = bits.trailing_zeros() as usize;
                bits &= bits - 1;
                let e = w * 64 + b;
                for k in e * f..(e + 1) * f {
                    if k >= params.len() {
                        break;
                    }
                    let mut g = 0.0;
                    for buf in grads.iter_mut() {
                        g += buf[k];
                        buf[k] = 0.0;
                    }
                    update_one(&mut params[k], g, &mut m[k], &mut v[k], hp, lr_c, v_c);
                }
            }
        }
    }

    /// The moment buffers (m, v), for chunked sparse updates.
    pub fn moments_mut(&mut self) -> (&mut [f32], &mut [f32]) {
        (&mut self.m, &mut self.v)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn hp(step: u32) -> AdamParams {
        AdamParams { lr: 0.1, beta1: 0.9, beta2: 0.99, epsilon: 1e-15, weight_decay: 0.0, step }
    }

    #[test]
    fn minimises_a_quadratic() {
        let mut p = vec![3.0f32, -2.0];
        let mut a = Adam::new(2);
        for t in 1..=500 {
            let mut g: Vec<f32> = p.iter().map(|x| 2.0 * x).collect();
            a.update_dense(&mut p, &mut g, &hp(t));
            assert!(g.iter().all(|v| *v == 0.0));
        }
        assert!(p.iter().all(|x| x.abs() < 1e-2), "{p:?}");
    }

    #[test]
    fn first_step_moves_by_lr_and_sparse_skips_untouched() {
        let mut p = vec![1.0f32; 8];
        let mut m = vec![0.0; 8];
        let mut v = vec![0.0; 8];
        let mut g1 = vec![0.5f32; 8];
        let mut g2 = vec![0.5f32; 8];
        // Entries of 2 floats; touch entry 1 only.
        Adam::update_entries(&mut m, &mut v, &mut p, &mut [&mut g1, &mut g2], &[0b10], 2, &hp(1));
        assert_eq!(p[0], 1.0);
        assert!((p[2] - 0.9).abs() < 1e-6 && (p[3] - 0.9).abs() < 1e-6);
        assert_eq!(g1[2], 0.0);
        assert_eq!(g1[0], 0.5, "untouched gradients are left alone");
        let mut bad = vec![f32::NAN; 8];
        Adam::update_entries(&mut m, &mut v, &mut p, &mut [&mut bad], &[0b1], 2, &hp(2));
        assert!(p.iter().all(|x| x.is_finite()));
    }
}
