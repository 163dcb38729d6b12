//! Multiresolution hash encoding (Müller et al. 2022, §3): L levels of F-feature tables;
//! coarse levels whose (N_l + 1)³ vertices fit in T are indexed densely, finer levels
//! through the spatial hash `(x·1) ⊕ (y·2654435761) ⊕ (z·805459861) mod T`; features are
//! trilinearly interpolated from the 8 corners of the containing cell.
//!
//! Tables are stored level-major and entry-major (the F features of one vertex are
//! adjacent), so one corner lookup is one contiguous load.

use crate::config::HashGridConfig;
use rand::Rng;

/// Second and third primes of the spatial hash (the first is 1).
pub const HASH_PRIMES: [u32; 3] = [1, 2_654_435_761, 805_459_861];

/// One resolution level of the grid.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GridLevel {
    /// Cells along each axis of the unit cube.
    pub resolution: u32,
    /// Index of this level's first entry in the parameter vector (in entries, not floats).
    pub offset: u32,
    /// Number of entries of this level.
    pub size: u32,
    /// Whether the level is indexed densely (no hashing).
    pub dense: bool,
}

impl GridLevel {
    /// Entry index of grid vertex (x, y, z) within this level.
    #[inline(always)]
    pub fn index(&self, x: u32, y: u32, z: u32) -> u32 {
        if self.dense {
            let s = self.resolution + 1;
            x + s * (y + s * z)
        } else {
            (x ^ y.wrapping_mul(HASH_PRIMES[1]) ^ z.wrapping_mul(HASH_PRIMES[2])) & (self.size - 1)
        }
    }

    /// The containing cell of unit-cube point `p` at this level: the 8 corner entry
    /// indices (global, i.e. with the level offset), the fractional position in the cell,
    /// and the trilinear weights. Corner c has offsets (c & 1, c >> 1 & 1, c >> 2 & 1).
    #[inline(always)]
    pub fn cell(&self, p: [f32; 3]) -> ([u32; 8], [f32; 3], [f32; 8]) {
        let n = self.resolution as f32;
        let mut base = [0u32; 3];
        let mut frac = [0f32; 3];
        for a in 0..3 {
            // Clamp so points on or slightly past the faces stay in the outermost cell;
            // NaN clamps to 0 via max.
            let x = (p[a] * n).max(0.0).min(n);
            let i = (x as u32).min(self.resolution - 1);
            base[a] = i;
            frac[a] = x - i as f32;
        }
        // Per-axis terms of the two corner coordinates, combined per corner below.
        let (tx, ty, tz) = if self.dense {
            let s = self.resolution + 1;
            let (sy, sz) = (s, s * s);
            ([base[0], base[0] + 1], [base[1] * sy, (base[1] + 1) * sy], [base[2] * sz, (base[2] + 1) * sz])
        } else {
            (
                [base[0], base[0] + 1],
                [base[1].wrapping_mul(HASH_PRIMES[1]), (base[1] + 1).wrapping_mul(HASH_PRIMES[1])],
                [base[2].wrapping_mul(HASH_PRIMES[2]), (base[2] + 1).wrapping_mul(HASH_PRIMES[2])],
            )
        };
        let wx = [1.0 - frac[0], frac[0]];
        let wy = [1.0 - frac[1], frac[1]];
        let wz = [1.0 - frac[2], frac[2]];
        let mask = self.size.wrapping_sub(1);
        let mut idx = [0u32; 8];
        let mut w = [0f32; 8];
        for c in 0..8 {
            let (dx, dy, dz) = (c & 1, (c >> 1) & 1, (c >> 2) & 1);
            let local = if self.dense { tx[dx] + ty[dy] + tz[dz] } else { (tx[dx] ^ ty[dy] ^ tz[dz]) & mask };
            idx[c] = self.offset + local;
            w[c] = wx[dx] * wy[dy] * wz[dz];
        }
        (idx, frac, w)
    }
}

/// A set of touched table entries: a bitmap, so sparse optimisers update only what a step
/// used.
#[derive(Debug, Clone, Default)]
pub struct TouchedEntries {
    words: Vec<u64>,
}

impl TouchedEntries {
    /// An empty set over `n` entries.
    pub fn new(n: usize) -> Self {
        TouchedEntries { words: vec![0; n.div_ceil(64)] }
    }
    /// Marks entry `e`.
    #[inline(always)]
    pub fn insert(&mut self, e: u32) {
        // Entries always come from a level's index(), which is < the table size.
        if let Some(w) = self.words.get_mut((e >> 6) as usize) {
            *w |= 1u64 << (e & 63);
        }
    }
    /// The bitmap words (bit e%64 of word e/64 is entry e).
    pub fn words(&self) -> &[u64] {
        &self.words
    }
    /// Mutable bitmap words, for merging and clearing.
    pub fn words_mut(&mut self) -> &mut [u64] {
        &mut self.words
    }
    /// Number of marked entries.
    pub fn count(&self) -> usize {
        self.words.iter().map(|w| w.count_ones() as usize).sum()
    }
}

/// The trainable multiresolution hash encoding of unit-cube positions.
#[derive(Debug, Clone)]
pub struct HashGrid {
    config: HashGridConfig,
    levels: Vec<GridLevel>,
    /// All feature entries: level-major, then entry, then feature.
    pub params: Vec<f32>,
}

impl HashGrid {
    /// A grid with features drawn uniformly from ±1e-4 (instant-ngp's initialisation).
    pub fn new(config: HashGridConfig, rng: &mut impl Rng) -> Self {
        let mut g = Self::zeroed(config);
        for v in g.params.iter_mut() {
            *v = rng.gen_range(-1e-4..1e-4);
        }
        g
    }

    /// A grid with all features zero (for loading parameters into).
    pub fn zeroed(config: HashGridConfig) -> Self {
        let t = 1u64 << config.log2_table_size;
        let mut levels = Vec::with_capacity(config.levels as usize);
        let mut offset = 0u64;
        for l in 0..config.levels {
            let resolution = config.resolution(l).max(1);
            let dense_size = (resolution as u64 + 1).pow(3);
            let (size, dense) = if dense_size <= t { (dense_size, true) } else { (t, false) };
            levels.push(GridLevel { resolution, offset: offset as u32, size: size as u32, dense });
            offset += size;
        }
        let params = vec![0.0; (offset * config.features_per_level as u64) as usize];
        HashGrid { config, levels, params }
    }

    /// The configuration this grid was built from.
    pub fn config(&self) -> &HashGridConfig {
        &self.config
    }
    /// The levels, coarsest first.
    pub fn levels(&self) -> &[GridLevel] {
        &self.levels
    }
    /// Total number of entries over all levels.
    pub fn entries(&self) -> usize {
        self.params.len() / self.features()
    }
    /// Features per level.
    pub fn features(&self) -> usize {
        self.config.features_per_level as usize
    }
    /// Width of one encoded position (L · F).
    pub fn output_dim(&self) -> usize {
        self.levels.len() * self.features()
    }

    /// Encodes one unit-cube position into `out` (length L · F).
    #[inline]
    pub fn encode(&self, p: [f32; 3], out: &mut [f32]) {
        let f = self.features();
        for (l, level) in self.levels.iter().enumerate() {
            let (idx, _, w) = level.cell(p);
            let o = &mut out[l * f..(l + 1) * f];
            o.fill(0.0);
            for c in 0..8 {
                let e = &self.params[idx[c] as usize * f..idx[c] as usize * f + f];
                for k in 0..f {
                    o[k] += w[c] * e[k];
                }
            }
        }
    }

    /// Encodes a block of positions; `out` is row-major `[n × L·F]`. Level-major: all
    /// samples of the block visit one level's table before the next, so that table stays
    /// in cache.
    pub fn encode_batch(&self, positions: &[[f32; 3]], out: &mut [f32]) {
        match self.features() {
            1 => self.encode_batch_f::<1>(positions, out),
            2 => self.encode_batch_f::<2>(positions, out),
            4 => self.encode_batch_f::<4>(positions, out),
            8 => self.encode_batch_f::<8>(positions, out),
            _ => {
                let d = self.output_dim();
                for (p, o) in positions.iter().zip(out.chunks_exact_mut(d)) {
                    self.encode(*p, o);
                }
            }
        }
    }

    /// Encodes a block of positions on the first `levels` levels only (clamped to L):
    /// `out` is row-major `[n × levels·F]`. The hierarchical query's coarse pass reads the
    /// coarse levels (small, dense tables that stay in cache) and nothing finer.
    pub fn encode_levels_batch(&self, positions: &[[f32; 3]], levels: usize, out: &mut [f32]) {
        let levels = levels.min(self.levels.len());
        match self.features() {
            1 => self.encode_levels_f::<1>(positions, levels, out),
            2 => self.encode_levels_f::<2>(positions, levels, out),
            4 => self.encode_levels_f::<4>(positions, levels, out),
            8 => self.encode_levels_f::<8>(positions, levels, out),
            f => {
                let mut full = vec![0f32; self.output_dim()];
                for (p, o) in positions.iter().zip(out.chunks_exact_mut(levels * f)) {
                    self.encode(*p, &mut full);
                    o.copy_from_slice(&full[..levels * f]);
                }
            }
        }
    }

    fn encode_batch_f<const F: usize>(&self, positions: &[[f32; 3]], out: &mut [f32]) {
        self.encode_levels_f::<F>(positions, self.levels.len(), out);
    }

    fn encode_levels_f<const F: usize>(&self, positions: &[[f32; 3]], levels: usize, out: &mut [f32]) {
        let d = levels * F;
        let table: &[[f32; F]] = self.params.as_chunks::<F>().0;
        for (l, level) in self.levels[..levels].iter().enumerate() {
            for (p, o) in positions.iter().zip(out.chunks_exact_mut(d)) {
                let (idx, _, w) = level.cell(*p);
                let mut acc = [0f32; F];
                for c in 0..8 {
                    let e = &table[idx[c] as usize];
                    for k in 0..F {
                        acc[k] += w[c] * e[k];
                    }
                }
                o[l * F..(l + 1) * F].copy_from_slice(&acc);
            }
        }
    }

    /// Accumulates dL/d(table) for a block: `d_out` is `[n × L·F]`; gradients are added to
    /// `grad` (same layout as `params`) and touched entries are marked. Level-major, like
    /// [`encode_batch`](Self::encode_batch).
    pub fn backward_batch(
        &self,
        positions: &[[f32; 3]],
        d_out: &[f32],
        grad: &mut [f32],
        touched: &mut TouchedEntries,
    ) {
        match self.features() {
            1 => self.backward_batch_f::<1>(positions, d_out, grad, touched),
            2 => self.backward_batch_f::<2>(positions, d_out, grad, touched),
            4 => self.backward_batch_f::<4>(positions, d_out, grad, touched),
            8 => self.backward_batch_f::<8>(positions, d_out, grad, touched),
            f => {
                let d = self.output_dim();
                for (p, g) in positions.iter().zip(d_out.chunks_exact(d)) {
                    for (l, level) in self.levels.iter().enumerate() {
                        let (idx, _, w) = level.cell(*p);
                        for c in 0..8 {
                            let base = idx[c] as usize * f;
                            for k in 0..f {
                                grad[base + k] += w[c] * g[l * f + k];
                            }
                            touched.insert(idx[c]);
                        }
                    }
                }
            }
        }
    }

    fn backward_batch_f<const F: usize>(
        &self,
        positions: &[[f32; 3]],
        d_out: &[f32],
        grad: &mut [f32],
        touched: &mut TouchedEntries,
    ) {
        let d = self.output_dim();
        let g_entries: &mut [[f32; F]] = grad.as_chunks_mut::<F>().0;
        for (l, level) in self.levels.iter().enumerate() {
            for (p, g) in positions.iter().zip(d_out.chunks_exact(d)) {
                let mut gl = [0f32; F];
                gl.copy_from_slice(&g[l * F..(l + 1) * F]);
                let (idx, _, w) = level.cell(*p);
                for c in 0..8 {
                    let dst = &mut g_entries[idx[c] as usize];
                    for k in 0..F {
                        dst[k] += w[c] * gl[k];
                    }
                    touched.insert(idx[c]);
                }
            }
        }
    }

    /// Accumulates dL/d(position) for a block: `d_out` is dL/d(encoding) `[n × L·F]`, the
    /// gradient w.r.t. each unit-cube position is added to `d_pos`. The derivative of the
    /// trilinear interpolant actually sampled (per cell), as
    /// [`encode_with_jacobian`](Self::encode_with_jacobian); what a fit of the deformation
    /// needs to move a sample's canonical point.
    pub fn position_gradient_batch(&self, positions: &[[f32; 3]], d_out: &[f32], d_pos: &mut [[f32; 3]]) {
        let f = self.features();
        let d = self.output_dim();
        for (l, level) in self.levels.iter().enumerate() {
            let n = level.resolution as f32;
            for ((p, g), dp) in positions.iter().zip(d_out.chunks_exact(d)).zip(d_pos.iter_mut()) {
                let gl = &g[l * f..(l + 1) * f];
                let (idx, frac, _) = level.cell(*p);
                for c in 0..8 {
                    let e = &self.params[idx[c] as usize * f..idx[c] as usize * f + f];
                    let ge: f32 = e.iter().zip(gl).map(|(a, b)| a * b).sum();
                    if ge == 0.0 {
                        continue;
                    }
                    let mut lin = [0f32; 3];
                    let mut dlin = [0f32; 3];
                    for a in 0..3 {
                        if (c >> a) & 1 == 1 {
                            lin[a] = frac[a];
                            dlin[a] = n;
                        } else {
                            lin[a] = 1.0 - frac[a];
                            dlin[a] = -n;
                        }
                    }
                    dp[0] += ge * dlin[0] * lin[1] * lin[2];
                    dp[1] += ge * lin[0] * dlin[1] * lin[2];
                    dp[2] += ge * lin[0] * lin[1] * dlin[2];
                }
            }
        }
    }

    /// The encoding of `p` and its Jacobian w.r.t. the unit-cube position: `jac` is
    /// row-major `[L·F × 3]` (∂out_k/∂p_a). Used for normals and deformation.
    pub fn encode_with_jacobian(&self, p: [f32; 3], out: &mut [f32], jac: &mut [f32]) {
        let f = self.features();
        out.fill(0.0);
        jac.fill(0.0);
        for (l, level) in self.levels.iter().enumerate() {
            let (idx, frac, _) = level.cell(p);
            let n = level.resolution as f32;
            for c in 0..8 {
                let bits = [(c & 1) as u32, ((c >> 1) & 1) as u32, ((c >> 2) & 1) as u32];
                let mut lin = [0f32; 3];
                let mut dlin = [0f32; 3];
                for a in 0..3 {
                    if bits[a] == 1 {
                        lin[a] = frac[a];
                        dlin[a] = n;
                    } else {
                        lin[a] = 1.0 - frac[a];
                        dlin[a] = -n;
                    }
                }
                let w = lin[0] * lin[1] * lin[2];
                let dw = [dlin[0] * lin[1] * lin[2], lin[0] * dlin[1] * lin[2], lin[0] * lin[1] * dlin[2]];
                let e = &self.params[idx[c] as usize * f..idx[c] as usize * f + f];
                for k in 0..f {
                    let row = l * f + k;
                    out[row] += w * e[k];
                    for a in 0..3 {
                        jac[row * 3 + a] += dw[a] * e[k];
                    }
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_pcg::Pcg64;

    fn cfg() -> HashGridConfig {
        HashGridConfig {
            levels: 6,
            features_per_level: 2,
            log2_table_size: 12,
            base_resolution: 4,
            finest_resolution: 64,
        }
    }

    fn grid(seed: u64) -> HashGrid {
        let mut rng = Pcg64::seed_from_u64(seed);
        let mut g = HashGrid::new(cfg(), &mut rng);
        // Larger features than the init so finite differences are well above round-off.
        for v in g.params.iter_mut() {
            *v = rng.gen_range(-1.0..1.0);
        }
        g
    }

    #[test]
    fn levels_switch_from_dense_to_hashed() {
        let g = grid(1);
        let lv = g.levels();
        assert!(lv[0].dense, "level 0 ({}³ cells) must be dense", lv[0].resolution);
        assert!(!lv[lv.len() - 1].dense, "finest level must be hashed");
        assert_eq!(lv[0].resolution, 4);
        assert_eq!(lv[5].resolution, 64);
        for w in lv.windows(2) {
            assert_eq!(w[1].offset, w[0].offset + w[0].size);
        }
    }

    #[test]
    fn hash_matches_the_formula() {
        let l = GridLevel { resolution: 100, offset: 0, size: 1 << 12, dense: false };
        let (x, y, z) = (7u32, 9u32, 11u32);
        let expect = (x ^ y.wrapping_mul(2_654_435_761) ^ z.wrapping_mul(805_459_861)) % (1 << 12);
        assert_eq!(l.index(x, y, z), expect);
    }

    #[test]
    fn interpolation_reproduces_vertex_values() {
        let g = grid(2);
        let mut out = vec![0.0; g.output_dim()];
        let lv0 = g.levels()[0];
        // A vertex of level 0: (1,2,3)/4.
        g.encode([0.25, 0.5, 0.75], &mut out);
        let e = lv0.index(1, 2, 3) as usize * 2;
        assert!((out[0] - g.params[e]).abs() < 1e-6);
        assert!((out[1] - g.params[e + 1]).abs() < 1e-6);
    }

    #[test]
    fn table_gradient_matches_finite_differences() {
        let mut g = grid(3);
        let pts = [[0.31f32, 0.52, 0.77], [0.9, 0.1, 0.45]];
        let d = g.output_dim();
        let upstream: Vec<f32> = (0..2 * d).map(|i| ((i * 7 % 11) as f32 - 5.0) * 0.1).collect();
        let loss = |g: &HashGrid| -> f64 {
            let mut out = vec![0.0; 2 * d];
            g.encode_batch(&pts, &mut out);
            out.iter().zip(&upstream).map(|(a, b)| (*a as f64) * (*b as f64)).sum()
        };
        let mut grad = vec![0.0; g.params.len()];
        let mut touched = TouchedEntries::new(g.entries());
        g.backward_batch(&pts, &upstream, &mut grad, &mut touched);
        assert!(touched.count() > 0 && touched.count() <= 2 * 6 * 8);
        let mut checked = 0;
        for e in 0..g.entries() {
            let marked = touched.words()[e / 64] >> (e % 64) & 1 == 1;
            for k in 0..2 {
                let i = e * 2 + k;
                if !marked {
                    assert_eq!(grad[i], 0.0, "untouched entry {e} has a gradient");
                    continue;
                }
                let h = 1e-2;
                let old = g.params[i];
                g.params[i] = old + h;
                let lp = loss(&g);
                g.params[i] = old - h;
                let lm = loss(&g);
                g.params[i] = old;
                let fd = (lp - lm) / (2.0 * h as f64);
                assert!((fd - grad[i] as f64).abs() < 1e-4, "entry {e}.{k}: fd {fd} vs {}", grad[i]);
                checked += 1;
            }
        }
        assert!(checked > 10);
    }

    #[test]
    fn position_jacobian_matches_finite_differences() {
        let g = grid(4);
        let d = g.output_dim();
        let p = [0.4137f32, 0.2871, 0.6219];
        let mut out = vec![0.0; d];
        let mut jac = vec![0.0; d * 3];
        g.encode_with_jacobian(p, &mut out, &mut jac);
        let mut plain = vec![0.0; d];
        g.encode(p, &mut plain);
        for k in 0..d {
            assert!((out[k] - plain[k]).abs() < 1e-5);
        }
        let h = 1e-4f32;
        for a in 0..3 {
            let (mut pp, mut pm) = (p, p);
            pp[a] += h;
            pm[a] -= h;
            let (mut op, mut om) = (vec![0.0; d], vec![0.0; d]);
            g.encode(pp, &mut op);
            g.encode(pm, &mut om);
            for k in 0..d {
                let fd = (op[k] - om[k]) / (2.0 * h);
                let tol = 2e-2 * (1.0 + jac[k * 3 + a].abs());
                assert!((fd - jac[k * 3 + a]).abs() < tol, "out {k} axis {a}: fd {fd} vs {}", jac[k * 3 + a]);
            }
        }
    }

    #[test]
    fn out_of_range_and_nan_positions_stay_in_the_table() {
        let g = grid(5);
        let mut out = vec![0.0; g.output_dim()];
        for p in [[-1.0, 2.0, 0.5], [f32::NAN, 0.5, f32::INFINITY], [1.0, 1.0, 1.0]] {
            g.encode(p, &mut out);
            assert!(out.iter().all(|v| v.is_finite()));
        }
    }
}
