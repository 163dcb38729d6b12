//! A ray's *signature*: the features of the coarsest hash-grid levels at the point where
//! the ray's largest weight was read, interpolated from the entries those levels address.
//! The cosine of two signatures says whether two points read the same part of the field.

use selvedge_core::field::HashGrid;

/// Hash-grid levels in a signature, coarsest first: the features interpolated from the
/// entries a point's coarse encoding reads, which change only when the point moves by a
/// good part of a coarse cell, so the cosine tells "the same place of the field" from
/// "somewhere else" without reacting to sub-pixel motion. (In the trained tapestry,
/// levels 0–3 have cells of 9–2.3 cm: the cosine stays above 0.99 for 99 % of surface
/// points moved by 2 mm, about half a pixel footprint at 512², and falls below 0.98 for
/// a tenth of them at 8 mm and for half of them at 3 cm.)
pub const SIGNATURE_LEVELS: usize = 4;
/// Features per level kept in a signature (a model with more keeps its first ones).
pub const SIGNATURE_MAX_FEATURES: usize = 8;
/// Longest signature.
pub(crate) const SIGNATURE_MAX: usize = SIGNATURE_LEVELS * SIGNATURE_MAX_FEATURES;

/// Length of a signature of `grid` (at least 1, so the per-pixel stride is never 0; a
/// grid without levels has the zero signature).
pub(crate) fn signature_len(grid: &HashGrid) -> usize {
    (grid.levels().len().min(SIGNATURE_LEVELS) * grid.features().min(SIGNATURE_MAX_FEATURES)).max(1)
}

/// The signature of unit-cube point `p`: the features of the coarsest
/// [`SIGNATURE_LEVELS`] levels, interpolated from the 8 entries each level addresses.
pub(crate) fn signature(grid: &HashGrid, p: [f32; 3], out: &mut [f32]) {
    let f = grid.features();
    let fk = f.min(SIGNATURE_MAX_FEATURES);
    for (l, level) in grid.levels().iter().take(SIGNATURE_LEVELS).enumerate() {
        let (idx, _, w) = level.cell(p);
        let o = &mut out[l * fk..(l + 1) * fk];
        o.fill(0.0);
        for c in 0..8 {
            let base = idx[c] as usize * f;
            if let Some(e) = grid.params.get(base..base + fk) {
                for k in 0..fk {
                    o[k] += w[c] * e[k];
                }
            }
        }
    }
}

/// Cosine of two signatures (1 for two zero ones, 0 for one zero one).
pub(crate) fn cosine(a: &[f32], b: &[f32]) -> f32 {
    let (mut ab, mut aa, mut bb) = (0f64, 0f64, 0f64);
    for (x, y) in a.iter().zip(b) {
        let (x, y) = (f64::from(*x), f64::from(*y));
        ab += x * y;
        aa += x * x;
        bb += y * y;
    }
    if aa < 1e-30 && bb < 1e-30 {
        return 1.0;
    }
    if aa < 1e-30 || bb < 1e-30 {
        return 0.0;
    }
    (ab / (aa * bb).sqrt()) as f32
}
