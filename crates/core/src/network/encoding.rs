//! A smooth encoding of the material coordinates: multiresolution grids of features
//! interpolated by uniform cubic B-splines. Like a hash grid it is a table lookup, but a
//! cubic B-spline is C² — its second derivatives exist and are continuous everywhere —
//! whereas trilinear interpolation has zero second derivatives inside a cell and
//! undefined ones on its faces, which would leave the equilibrium residual blind.
//! The sheet is 2-D and small, so the grids are dense (no hashing needed).

use super::jet::Jet;

/// One resolution level.
#[derive(Debug, Clone)]
pub struct SplineLevel {
    /// Cells along s and t.
    pub cells: [usize; 2],
    /// Cell size, metres.
    pub h: [f64; 2],
    /// Offset of the level's first feature in the table.
    pub offset: usize,
}

/// Dense multiresolution cubic B-spline feature grids over a W × H sheet.
#[derive(Debug, Clone)]
pub struct SplineGridEncoding {
    /// Levels, coarse to fine.
    pub levels: Vec<SplineLevel>,
    /// Features per level.
    pub features: usize,
    /// Total table entries (features included).
    pub table_len: usize,
}

/// The 16 control points and weight jets of one level at one point.
#[derive(Debug, Clone, Copy)]
pub struct LevelTap {
    /// Table index of each control point's first feature.
    pub index: [usize; 16],
    /// Weight jets of each control point.
    pub weight: [Jet; 16],
}

/// Uniform cubic B-spline basis at local u ∈ [0, 1): values, first and second
/// derivatives (per unit u).
fn bspline(u: f64) -> [[f64; 4]; 3] {
    let (u2, u3) = (u * u, u * u * u);
    let om = 1.0 - u;
    [
        [om * om * om / 6.0, (3.0 * u3 - 6.0 * u2 + 4.0) / 6.0, (-3.0 * u3 + 3.0 * u2 + 3.0 * u + 1.0) / 6.0, u3 / 6.0],
        [-0.5 * om * om, 0.5 * (3.0 * u2 - 4.0 * u), 0.5 * (-3.0 * u2 + 2.0 * u + 1.0), 0.5 * u2],
        [om, 3.0 * u - 2.0, 1.0 - 3.0 * u, u],
    ]
}

impl SplineGridEncoding {
    /// Levels with `finest / 2^k` cells along the longer side (k = levels−1 … 0).
    pub fn new(size: [f64; 2], coarsest: usize, levels: usize, features: usize) -> Self {
        let long = size[0].max(size[1]);
        let mut out = Vec::with_capacity(levels);
        let mut offset = 0;
        for l in 0..levels {
            let n = coarsest << l;
            let cells = [
                ((n as f64 * size[0] / long).round() as usize).max(1),
                ((n as f64 * size[1] / long).round() as usize).max(1),
            ];
            let h = [size[0] / cells[0] as f64, size[1] / cells[1] as f64];
            out.push(SplineLevel { cells, h, offset });
            offset += (cells[0] + 3) * (cells[1] + 3) * features;
        }
        Self { levels: out, features, table_len: offset }
    }

    /// Output width (levels × features).
    pub fn width(&self) -> usize {
        self.levels.len() * self.features
    }

    /// Control points and weights of every level at (s, t) (clamped to the sheet).
    pub fn taps(&self, s: f64, t: f64, out: &mut Vec<LevelTap>) {
        out.clear();
        for lv in &self.levels {
            let loc = |x: f64, h: f64, n: usize| {
                let f = (x / h).clamp(0.0, n as f64 - 1e-12);
                let c = f.floor().max(0.0) as usize;
                (c.min(n - 1), f - c.min(n - 1) as f64)
            };
            let (cx, u) = loc(s, lv.h[0], lv.cells[0]);
            let (cy, v) = loc(t, lv.h[1], lv.cells[1]);
            let (bx, by) = (bspline(u), bspline(v));
            let stride = lv.cells[0] + 3;
            let mut tap = LevelTap { index: [0; 16], weight: [Jet::default(); 16] };
            for j in 0..4 {
                for i in 0..4 {
                    let k = i + 4 * j;
                    tap.index[k] = lv.offset + ((cx + i) + (cy + j) * stride) * self.features;
                    tap.weight[k] = Jet {
                        v: bx[0][i] * by[0][j],
                        s: bx[1][i] * by[0][j] / lv.h[0],
                        t: bx[0][i] * by[1][j] / lv.h[1],
                        ss: bx[2][i] * by[0][j] / (lv.h[0] * lv.h[0]),
                        tt: bx[0][i] * by[2][j] / (lv.h[1] * lv.h[1]),
                        st: bx[1][i] * by[1][j] / (lv.h[0] * lv.h[1]),
                    };
                }
            }
            out.push(tap);
        }
    }

    /// Feature jets at the taps: `out[level * features + f]`.
    pub fn encode(&self, table: &[f64], taps: &[LevelTap], out: &mut [Jet]) {
        let f = self.features;
        for (l, tap) in taps.iter().enumerate() {
            for k in 0..f {
                let mut j = Jet::default();
                for c in 0..16 {
                    j.add_scaled(table[tap.index[c] + k], &tap.weight[c]);
                }
                out[l * f + k] = j;
            }
        }
    }

    /// Adds dL/dtable given dL/dfeature jets `grad` at the taps.
    pub fn backward(&self, taps: &[LevelTap], grad: &[Jet], table_grad: &mut [f64]) {
        let f = self.features;
        for (l, tap) in taps.iter().enumerate() {
            for k in 0..f {
                let g = &grad[l * f + k];
                for c in 0..16 {
                    table_grad[tap.index[c] + k] += g.dot(&tap.weight[c]);
                }
            }
        }
    }
}
