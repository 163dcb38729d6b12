//! The texel lattice of a baked sheet: nodes over the sheet's material rectangle grown by
//! its edge strip, values bilinear between nodes (the same rule the WGSL fragment stage
//! uses, `shaders/surface/sheet.wgsl`).

use serde::{Deserialize, Serialize};

/// Texel nodes `nu` × `nv` over [s_min, s_max] × [t_min, t_max] (material coordinates,
/// metres), node (i, j) at s_min + i·Δs, t_min + j·Δt; s varies fastest in every texture.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct TexelGrid {
    /// Nodes along s (≥ 2).
    pub nu: usize,
    /// Nodes along t (≥ 2).
    pub nv: usize,
    /// First node's s, metres.
    pub s_min: f64,
    /// Last node's s, metres.
    pub s_max: f64,
    /// First node's t, metres.
    pub t_min: f64,
    /// Last node's t, metres.
    pub t_max: f64,
}

/// The four nodes around a point and their bilinear weights.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Bilinear {
    /// Node indices (i, j), (i+1, j), (i, j+1), (i+1, j+1) as `j·nu + i`.
    pub nodes: [usize; 4],
    /// Their weights (sum 1).
    pub weights: [f64; 4],
}

impl TexelGrid {
    /// A grid with nodes about `spacing_m` apart over the rectangle (at least 2 per axis,
    /// at most `max_nodes` per axis).
    pub fn covering(s: [f64; 2], t: [f64; 2], spacing_m: f64, max_nodes: usize) -> Self {
        let count = |extent: f64| {
            let n = (extent / spacing_m).ceil();
            if n.is_finite() {
                (n as usize + 1).clamp(2, max_nodes.max(2))
            } else {
                max_nodes.max(2)
            }
        };
        TexelGrid { nu: count(s[1] - s[0]), nv: count(t[1] - t[0]), s_min: s[0], s_max: s[1], t_min: t[0], t_max: t[1] }
    }

    /// Number of nodes.
    pub fn len(&self) -> usize {
        self.nu * self.nv
    }

    /// Whether the grid has no nodes (never, for a checked grid).
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Node spacing along s and t, metres.
    pub fn spacing(&self) -> [f64; 2] {
        [(self.s_max - self.s_min) / (self.nu - 1) as f64, (self.t_max - self.t_min) / (self.nv - 1) as f64]
    }

    /// Material coordinates of node (i, j) (exactly the maximum for the last one).
    pub fn node(&self, i: usize, j: usize) -> [f64; 2] {
        let at = |k: usize, n: usize, lo: f64, hi: f64| {
            if k + 1 >= n {
                hi
            } else {
                lo + (hi - lo) * k as f64 / (n - 1) as f64
            }
        };
        [at(i, self.nu, self.s_min, self.s_max), at(j, self.nv, self.t_min, self.t_max)]
    }

    /// The nodes and weights of the bilinear interpolant at (s, t), clamped to the grid
    /// (a NaN coordinate reads the first cell).
    pub fn bilinear(&self, s: f64, t: f64) -> Bilinear {
        let (i, a) = axis(s, self.nu, self.s_min, self.s_max);
        let (j, b) = axis(t, self.nv, self.t_min, self.t_max);
        let k = j * self.nu + i;
        Bilinear {
            nodes: [k, k + 1, k + self.nu, k + self.nu + 1],
            weights: [(1.0 - a) * (1.0 - b), a * (1.0 - b), (1.0 - a) * b, a * b],
        }
    }

    /// Checks the grid's shape (≥ 2 nodes per axis, finite increasing extents); the error
    /// names the field at fault.
    pub fn check(&self) -> Result<(), String> {
        if self.nu < 2 || self.nv < 2 {
            return Err(format!("texel grid nu × nv = {} × {}: at least 2 × 2", self.nu, self.nv));
        }
        for (name, lo, hi) in [("s", self.s_min, self.s_max), ("t", self.t_min, self.t_max)] {
            if !(lo.is_finite() && hi.is_finite() && hi > lo) {
                return Err(format!("texel grid {name} range [{lo}, {hi}] must be finite and increasing"));
            }
        }
        Ok(())
    }
}

/// Cell index and fraction of coordinate `x` on `n` nodes over [lo, hi], clamped.
fn axis(x: f64, n: usize, lo: f64, hi: f64) -> (usize, f64) {
    let cells = (n - 1) as f64;
    let g = ((x - lo) / (hi - lo) * cells).clamp(0.0, cells);
    if g.is_nan() {
        return (0, 0.0);
    }
    let i = (g.floor() as usize).min(n - 2);
    (i, g - i as f64)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bilinear_weights_reproduce_nodes_and_clamp_outside() {
        let g = TexelGrid { nu: 5, nv: 3, s_min: -0.1, s_max: 0.9, t_min: 0.0, t_max: 0.5 };
        let [s, t] = g.node(2, 1);
        let b = g.bilinear(s, t);
        let w: f64 = b.weights.iter().sum();
        assert!((w - 1.0).abs() < 1e-12);
        let k = b.nodes.iter().zip(b.weights).fold(0.0, |acc, (n, w)| acc + *n as f64 * w);
        assert!((k - (g.nu + 2) as f64).abs() < 1e-9, "node (2, 1) is texel {}: {k}", g.nu + 2);
        // The far corner and beyond read the last node; NaN reads a valid cell.
        let far = g.bilinear(5.0, 5.0);
        assert_eq!(far.nodes[3], g.len() - 1);
        assert!((far.weights[3] - 1.0).abs() < 1e-12);
        let nan = g.bilinear(f64::NAN, 0.2);
        assert!(nan.nodes.iter().all(|&n| n < g.len()));
        assert_eq!(g.node(4, 2), [0.9, 0.5]);
    }

    #[test]
    fn covering_spaces_nodes_and_rejects_bad_shapes() {
        let g = TexelGrid::covering([0.0, 1.0], [0.0, 0.5], 0.01, 4096);
        assert_eq!((g.nu, g.nv), (101, 51));
        assert!(g.spacing()[0] <= 0.01 + 1e-12);
        assert_eq!(TexelGrid::covering([0.0, 1.0], [0.0, 1.0], 0.0, 64).nu, 64);
        let bad = TexelGrid { nu: 1, ..g };
        assert!(bad.check().unwrap_err().contains("nu"));
        let bad = TexelGrid { t_max: f64::NAN, ..g };
        assert!(bad.check().unwrap_err().contains("t range"));
    }
}
