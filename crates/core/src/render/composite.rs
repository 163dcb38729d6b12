//! Volume rendering's compositing law (paper eqs. 4–5), written once: each sample of
//! spacing δ absorbs α = 1 − exp(−σδ) of what is left, T_{i+1} = T_i (1 − α), and adds
//! w = T_i α of its colour; a ray stops once T < [`MIN_TRANSMITTANCE`] and the rest shows
//! the background. [`composite`] and its exact backward pass do it for a whole ray (the
//! trainer), [`Rounds`] for rays that advance together through batches of samples (the
//! renderer and the trainer's early-termination pass).

/// Transmittance below which a ray stops (nothing behind can change the pixel by more
/// than this fraction).
pub const MIN_TRANSMITTANCE: f32 = 1e-4;

/// One ray's composite.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Composite {
    /// Colour including the background seen through the remaining transmittance.
    pub rgb: [f32; 3],
    /// Accumulated opacity Σ w_i.
    pub opacity: f32,
    /// Samples that contributed before early termination.
    pub used: usize,
}

/// One sample of density `sigma` and spacing `dt` seen through transmittance `trans`:
/// its compositing weight, with `trans` reduced by what it absorbed; `None` (and `trans`
/// untouched) once the ray has terminated.
#[inline(always)]
pub fn absorb(trans: &mut f32, sigma: f32, dt: f32) -> Option<f32> {
    let t = *trans;
    if t < MIN_TRANSMITTANCE {
        return None;
    }
    let alpha = 1.0 - (-sigma * dt).exp();
    *trans = t * (1.0 - alpha);
    Some(t * alpha)
}

/// Composites samples of constant spacing `dt` (σ and rgb per sample) over background
/// `bg`.
pub fn composite(sigma: &[f32], rgb: &[f32], dt: f32, bg: [f32; 3]) -> Composite {
    let mut t = 1.0f32;
    let mut c = [0f32; 3];
    let mut used = 0;
    for (i, &s) in sigma.iter().enumerate() {
        let Some(w) = absorb(&mut t, s, dt) else { break };
        for k in 0..3 {
            c[k] += w * rgb[3 * i + k];
        }
        used = i + 1;
    }
    for k in 0..3 {
        c[k] += t * bg[k];
    }
    Composite { rgb: c, opacity: 1.0 - t, used }
}

/// Backward of [`composite`]: given dL/dC (`d_rgb_out`), writes dL/dσ and dL/dc per
/// sample (zero past early termination). With τ_k = σ_k δ:
/// dC/dτ_k = T_{k+1} c_k − (C − Σ_{i≤k} w_i c_i), where C includes the background.
pub fn composite_backward(
    sigma: &[f32],
    rgb: &[f32],
    dt: f32,
    out: &Composite,
    d_rgb_out: [f32; 3],
    d_sigma: &mut [f32],
    d_rgb: &mut [f32],
) {
    let mut t = 1.0f32;
    let mut acc = [0f32; 3];
    for i in 0..sigma.len() {
        if i >= out.used {
            d_sigma[i] = 0.0;
            d_rgb[3 * i..3 * i + 3].fill(0.0);
            continue;
        }
        let alpha = 1.0 - (-sigma[i] * dt).exp();
        let w = t * alpha;
        let t_next = t * (1.0 - alpha);
        let mut dtau = 0.0;
        for k in 0..3 {
            let c = rgb[3 * i + k];
            acc[k] += w * c;
            dtau += d_rgb_out[k] * (t_next * c - (out.rgb[k] - acc[k]));
            d_rgb[3 * i + k] = d_rgb_out[k] * w;
        }
        d_sigma[i] = dtau * dt;
        t = t_next;
    }
}

/// Rays advancing together through their samples in rounds, so the samples behind an
/// opaque surface are never evaluated: each round takes up to `per_round` more samples of
/// every ray still open, the caller evaluates their densities in one batch and
/// [`Rounds::absorb`]s them in order. Ray `r`'s samples are the index range `spans[r]`
/// of the caller's sample list.
#[derive(Debug, Clone, Default)]
pub struct Rounds {
    spans: Vec<(usize, usize)>,
    next: Vec<usize>,
    trans: Vec<f32>,
}

impl Rounds {
    /// Starts every ray of `spans` at its first sample with transmittance 1.
    pub fn reset(&mut self, spans: impl IntoIterator<Item = (usize, usize)>) {
        self.spans.clear();
        self.spans.extend(spans);
        self.next.clear();
        self.next.extend(self.spans.iter().map(|s| s.0));
        self.trans.clear();
        self.trans.resize(self.spans.len(), 1.0);
    }

    /// Calls `take(ray, sample)` for the next up to `per_round` samples of every open ray
    /// (ray by ray, samples in order) and returns how many it took; 0 when every ray has
    /// terminated or run out of samples.
    pub fn round(&mut self, per_round: usize, mut take: impl FnMut(usize, usize)) -> usize {
        let mut taken = 0;
        for r in 0..self.spans.len() {
            if self.trans[r] < MIN_TRANSMITTANCE {
                continue;
            }
            let (from, to) = (self.next[r], self.spans[r].1.min(self.next[r] + per_round));
            for k in from..to {
                take(r, k);
            }
            taken += to - from;
            self.next[r] = to;
        }
        taken
    }

    /// Ray `ray`'s next sample of density `sigma` ([`absorb`]): its weight, or `None` when
    /// the ray terminated earlier in this round.
    #[inline(always)]
    pub fn absorb(&mut self, ray: usize, sigma: f32, dt: f32) -> Option<f32> {
        absorb(&mut self.trans[ray], sigma, dt)
    }

    /// Ray `ray`'s transmittance now.
    pub fn transmittance(&self, ray: usize) -> f32 {
        self.trans[ray]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rounds_stop_each_ray_where_it_turns_opaque_and_match_composite() {
        // Ray 0: thin then opaque at its 5th sample; ray 1: thin throughout; ray 2: none.
        let sigma = [0.1f32, 0.1, 0.1, 0.1, 1e4, 0.1, 0.1, 0.2, 0.2, 0.2, 0.2, 0.2, 0.2, 0.2];
        let spans = [(0, 7), (7, 14), (14, 14)];
        let dt = 0.05;
        let mut rounds = Rounds::default();
        rounds.reset(spans);
        let mut evaluated = [0usize; 3];
        let mut weights = [Vec::new(), Vec::new(), Vec::new()];
        let mut per_round = Vec::new();
        loop {
            let mut batch = Vec::new();
            let taken = rounds.round(3, |r, k| batch.push((r, k)));
            if taken == 0 {
                break;
            }
            per_round.push(taken);
            for (r, k) in batch {
                evaluated[r] += 1;
                if let Some(w) = rounds.absorb(r, sigma[k], dt) {
                    weights[r].push(w);
                }
            }
        }
        // Ray 0 is opaque after sample 5 of round 2: it takes no third round.
        assert_eq!(per_round, [6, 6, 1]);
        assert_eq!(evaluated, [6, 7, 0]);
        assert_eq!(weights[0].len(), 5, "the sample after the opaque one is not absorbed");
        assert!(rounds.transmittance(0) < MIN_TRANSMITTANCE && rounds.transmittance(2) == 1.0);
        // The same weights as compositing each ray whole.
        for (r, &(a, b)) in spans.iter().enumerate() {
            let rgb: Vec<f32> = (a..b).flat_map(|_| [1.0, 0.0, 0.0]).collect();
            let whole = composite(&sigma[a..b], &rgb, dt, [0.0; 3]);
            assert_eq!(whole.used, weights[r].len());
            let sum: f32 = weights[r].iter().sum();
            assert!((whole.rgb[0] - sum).abs() < 1e-6 && (whole.opacity - sum).abs() < 1e-5, "ray {r}");
        }
    }
}
