//! Small bias-free ReLU MLPs (as in tiny-cuda-nn's fully fused networks), evaluated on
//! blocks of samples as matrix products with `matrixmultiply`'s f32 kernel.
//!
//! Layout: activations are row-major `[n × width]`; layer weights are row-major
//! `[out × in]`, concatenated in `params`.

use rand::Rng;

/// A row-major strided view of a matrix for [`gemm`]: (slice, row stride, column stride).
type View<'a> = (&'a [f32], usize, usize);

/// C = A·B + beta·C for an m×k A and k×n B given as strided views (bounds-checked, so the
/// unsafe kernel call can never read or write out of range).
#[allow(clippy::too_many_arguments)]
pub fn gemm(m: usize, k: usize, n: usize, a: View, b: View, beta: f32, c: &mut [f32], rsc: usize, csc: usize) {
    if m == 0 || n == 0 {
        return;
    }
    let span = |rows: usize, cols: usize, rs: usize, cs: usize| (rows - 1) * rs + (cols - 1) * cs;
    if k > 0 {
        assert!(span(m, k, a.1, a.2) < a.0.len(), "gemm: A out of range");
        assert!(span(k, n, b.1, b.2) < b.0.len(), "gemm: B out of range");
    }
    assert!(span(m, n, rsc, csc) < c.len(), "gemm: C out of range");
    // SAFETY: every index the kernel touches lies inside the slices (checked above), and
    // C does not alias A or B (it is a distinct &mut).
    unsafe {
        matrixmultiply::sgemm(
            m,
            k,
            n,
            1.0,
            a.0.as_ptr(),
            a.1 as isize,
            a.2 as isize,
            b.0.as_ptr(),
            b.1 as isize,
            b.2 as isize,
            beta,
            c.as_mut_ptr(),
            rsc as isize,
            csc as isize,
        );
    }
}

/// A bias-free MLP with ReLU hidden layers and a linear output layer.
#[derive(Debug, Clone)]
pub struct Mlp {
    dims: Vec<usize>,
    offsets: Vec<usize>,
    /// All layer weights, layer by layer, each `[out × in]` row-major.
    pub params: Vec<f32>,
}

/// Per-layer outputs of a forward pass (post-ReLU for hidden layers, linear for the last),
/// kept for the backward pass. Reused across calls to avoid allocation.
#[derive(Debug, Clone, Default)]
pub struct MlpActivations {
    /// `layers[i]` is the output of layer i, `[n × dims[i+1]]`.
    pub layers: Vec<Vec<f32>>,
    scratch: [Vec<f32>; 2],
}

impl MlpActivations {
    /// The output of the last layer.
    pub fn output(&self) -> &[f32] {
        self.layers.last().map(|v| v.as_slice()).unwrap_or(&[])
    }
    /// Mutable output of the last layer (callers apply their output activation in place).
    pub fn output_mut(&mut self) -> &mut [f32] {
        self.layers.last_mut().map(|v| v.as_mut_slice()).unwrap_or(&mut [])
    }
}

impl Mlp {
    /// An MLP with layer widths `dims` (input first, output last), He-uniform initialised.
    pub fn new(dims: &[usize], rng: &mut impl Rng) -> Self {
        let mut m = Self::zeroed(dims);
        for l in 0..m.layers() {
            let fan_in = m.dims[l] as f32;
            let bound = (6.0 / fan_in).sqrt();
            let (o, n) = (m.offsets[l], m.dims[l] * m.dims[l + 1]);
            for w in &mut m.params[o..o + n] {
                *w = rng.gen_range(-bound..bound);
            }
        }
        m
    }

    /// An MLP of the given widths with all weights zero (for loading into).
    pub fn zeroed(dims: &[usize]) -> Self {
        let mut offsets = Vec::with_capacity(dims.len());
        let mut o = 0;
        for w in dims.windows(2) {
            offsets.push(o);
            o += w[0] * w[1];
        }
        Mlp { dims: dims.to_vec(), offsets, params: vec![0.0; o] }
    }

    /// Layer widths, input first.
    pub fn dims(&self) -> &[usize] {
        &self.dims
    }
    /// Number of weight layers.
    pub fn layers(&self) -> usize {
        self.dims.len() - 1
    }
    /// Input width.
    pub fn input_dim(&self) -> usize {
        self.dims[0]
    }
    /// Output width.
    pub fn output_dim(&self) -> usize {
        self.dims[self.dims.len() - 1]
    }
    /// Weights of layer `l`, `[out × in]`.
    pub fn weights(&self, l: usize) -> &[f32] {
        &self.params[self.offsets[l]..self.offsets[l] + self.dims[l] * self.dims[l + 1]]
    }

    /// Forward pass on `n` rows of `x` (`[n × in]`), keeping every layer's output in `acts`.
    pub fn forward(&self, x: &[f32], n: usize, acts: &mut MlpActivations) {
        acts.layers.resize_with(self.layers(), Vec::new);
        for l in 0..self.layers() {
            let (din, dout) = (self.dims[l], self.dims[l + 1]);
            let (before, rest) = acts.layers.split_at_mut(l);
            let input: &[f32] = if l == 0 { x } else { &before[l - 1] };
            let y = &mut rest[0];
            y.resize(n * dout, 0.0);
            gemm(n, din, dout, (input, din, 1), (self.weights(l), 1, din), 0.0, y, dout, 1);
            if l + 1 < self.layers() {
                for v in y.iter_mut() {
                    *v = v.max(0.0);
                }
            }
        }
    }

    /// Backward pass: `d_out` is dL/d(output) `[n × out]`; weight gradients are added to
    /// `grad` (layout of `params`); dL/dx is written to `d_x` when given.
    pub fn backward(
        &self,
        x: &[f32],
        n: usize,
        acts: &mut MlpActivations,
        d_out: &[f32],
        grad: &mut [f32],
        d_x: Option<&mut [f32]>,
    ) {
        let layers = self.layers();
        let [mut cur, mut next] = std::mem::take(&mut acts.scratch);
        cur.clear();
        cur.extend_from_slice(&d_out[..n * self.output_dim()]);
        let mut d_x = d_x;
        for l in (0..layers).rev() {
            let (din, dout) = (self.dims[l], self.dims[l + 1]);
            if l + 1 < layers {
                // ReLU: the gradient passes where the output was positive.
                for (g, y) in cur.iter_mut().zip(&acts.layers[l]) {
                    if *y <= 0.0 {
                        *g = 0.0;
                    }
                }
            }
            let input: &[f32] = if l == 0 { x } else { &acts.layers[l - 1] };
            let o = self.offsets[l];
            gemm(dout, n, din, (&cur, 1, dout), (input, din, 1), 1.0, &mut grad[o..o + din * dout], din, 1);
            if l > 0 {
                next.resize(n * din, 0.0);
                gemm(n, dout, din, (&cur, dout, 1), (self.weights(l), din, 1), 0.0, &mut next, din, 1);
                std::mem::swap(&mut cur, &mut next);
            } else if let Some(dx) = d_x.take() {
                gemm(n, dout, din, (&cur, dout, 1), (self.weights(l), din, 1), 0.0, &mut dx[..n * din], din, 1);
            }
        }
        acts.scratch = [cur, next];
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_pcg::Pcg64;

    #[test]
    fn forward_matches_a_naive_loop() {
        let mut rng = Pcg64::seed_from_u64(1);
        let mlp = Mlp::new(&[5, 7, 3], &mut rng);
        let n = 4;
        let x: Vec<f32> = (0..n * 5).map(|_| rng.gen_range(-1.0..1.0)).collect();
        let mut acts = MlpActivations::default();
        mlp.forward(&x, n, &mut acts);
        for s in 0..n {
            let h: Vec<f32> = (0..7)
                .map(|j| (0..5).map(|i| mlp.weights(0)[j * 5 + i] * x[s * 5 + i]).sum::<f32>().max(0.0))
                .collect();
            for o in 0..3 {
                let y: f32 = (0..7).map(|j| mlp.weights(1)[o * 7 + j] * h[j]).sum();
                assert!((y - acts.output()[s * 3 + o]).abs() < 1e-5);
            }
        }
    }

    #[test]
    fn gradients_match_finite_differences() {
        let mut rng = Pcg64::seed_from_u64(2);
        let mut mlp = Mlp::new(&[6, 8, 8, 4], &mut rng);
        let n = 5;
        let x: Vec<f32> = (0..n * 6).map(|_| rng.gen_range(-1.0..1.0)).collect();
        let up: Vec<f32> = (0..n * 4).map(|_| rng.gen_range(-1.0..1.0)).collect();
        let loss = |m: &Mlp, x: &[f32]| -> f64 {
            let mut a = MlpActivations::default();
            m.forward(x, n, &mut a);
            a.output().iter().zip(&up).map(|(o, u)| *o as f64 * *u as f64).sum()
        };
        let mut acts = MlpActivations::default();
        mlp.forward(&x, n, &mut acts);
        let mut grad = vec![0.0; mlp.params.len()];
        let mut dx = vec![0.0; n * 6];
        mlp.backward(&x, n, &mut acts, &up, &mut grad, Some(&mut dx));
        let h = 1e-3;
        for i in 0..mlp.params.len() {
            let old = mlp.params[i];
            mlp.params[i] = old + h;
            let lp = loss(&mlp, &x);
            mlp.params[i] = old - h;
            let lm = loss(&mlp, &x);
            mlp.params[i] = old;
            let fd = (lp - lm) / (2.0 * h as f64);
            assert!((fd - grad[i] as f64).abs() < 2e-3 * (1.0 + fd.abs()), "weight {i}: fd {fd} vs {}", grad[i]);
        }
        let mut xx = x.clone();
        for i in 0..xx.len() {
            let old = xx[i];
            xx[i] = old + h;
            let lp = loss(&mlp, &xx);
            xx[i] = old - h;
            let lm = loss(&mlp, &xx);
            xx[i] = old;
            let fd = (lp - lm) / (2.0 * h as f64);
            assert!((fd - dx[i] as f64).abs() < 2e-3 * (1.0 + fd.abs()), "input {i}: fd {fd} vs {}", dx[i]);
        }
    }
}
