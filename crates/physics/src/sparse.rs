//! Sparse symmetric matrices assembled from element contributions, and their sparse
//! direct (supernodal Cholesky, via faer) factorisation.

use faer::linalg::solvers::Solve;
use faer::sparse::{SparseColMat, Triplet};
use faer::{MatMut, Side};

use super::PhysicsError;

/// Collects (row, column, value) contributions; duplicates are summed.
#[derive(Debug, Default, Clone)]
pub struct TripletBuilder {
    n: usize,
    entries: Vec<(u32, u32, f64)>,
}

impl TripletBuilder {
    /// An empty `n` × `n` matrix.
    pub fn new(n: usize) -> Self {
        Self { n, entries: Vec::new() }
    }

    /// Adds `v` at (r, c).
    #[inline]
    pub fn add(&mut self, r: usize, c: usize, v: f64) {
        self.entries.push((r as u32, c as u32, v));
    }

    /// Sums duplicates into a compressed-row matrix.
    pub fn build(mut self) -> SparseSym {
        self.entries.sort_unstable_by_key(|&(r, c, _)| (r, c));
        let mut row_start = vec![0usize; self.n + 1];
        let mut cols = Vec::with_capacity(self.entries.len() / 4);
        let mut vals: Vec<f64> = Vec::with_capacity(self.entries.len() / 4);
        let mut last = None;
        for &(r, c, v) in &self.entries {
            if last == Some((r, c)) {
                if let Some(x) = vals.last_mut() {
                    *x += v;
                }
            } else {
                cols.push(c);
                vals.push(v);
                row_start[r as usize + 1] += 1;
                last = Some((r, c));
            }
        }
        for i in 0..self.n {
            row_start[i + 1] += row_start[i];
        }
        SparseSym { n: self.n, row_start, cols, vals }
    }
}

/// A symmetric matrix stored in full (both triangles) compressed rows.
#[derive(Debug, Clone)]
pub struct SparseSym {
    n: usize,
    row_start: Vec<usize>,
    cols: Vec<u32>,
    vals: Vec<f64>,
}

impl SparseSym {
    /// Rows (= columns).
    pub fn dim(&self) -> usize {
        self.n
    }

    /// Stored entries.
    pub fn nnz(&self) -> usize {
        self.vals.len()
    }

    /// y = A x.
    pub fn mul(&self, x: &[f64], y: &mut [f64]) {
        for r in 0..self.n {
            let mut acc = 0.0;
            for k in self.row_start[r]..self.row_start[r + 1] {
                acc += self.vals[k] * x[self.cols[k] as usize];
            }
            y[r] = acc;
        }
    }

    /// xᵀ A y.
    pub fn inner(&self, x: &[f64], y: &[f64]) -> f64 {
        let mut tmp = vec![0.0; self.n];
        self.mul(y, &mut tmp);
        x.iter().zip(&tmp).map(|(a, b)| a * b).sum()
    }

    /// The diagonal.
    pub fn diagonal(&self) -> Vec<f64> {
        (0..self.n)
            .map(|r| {
                (self.row_start[r]..self.row_start[r + 1])
                    .find(|&k| self.cols[k] as usize == r)
                    .map_or(0.0, |k| self.vals[k])
            })
            .collect()
    }

    /// A + a·B (same size).
    pub fn add_scaled(&self, a: f64, b: &SparseSym) -> SparseSym {
        let mut t = TripletBuilder::new(self.n);
        for (m, s) in [(self, 1.0), (b, a)] {
            for r in 0..m.n {
                for k in m.row_start[r]..m.row_start[r + 1] {
                    t.add(r, m.cols[k] as usize, s * m.vals[k]);
                }
            }
        }
        t.build()
    }

    /// Cholesky factorisation (fill-reducing ordering, supernodal) of this matrix,
    /// which must be symmetric positive definite.
    pub fn factor(&self) -> Result<Factor, PhysicsError> {
        let mut lower = Vec::with_capacity(self.nnz() / 2 + self.n);
        for r in 0..self.n {
            for k in self.row_start[r]..self.row_start[r + 1] {
                let c = self.cols[k] as usize;
                if r >= c {
                    lower.push(Triplet::new(r, c, self.vals[k]));
                }
            }
        }
        let m = SparseColMat::<usize, f64>::try_new_from_triplets(self.n, self.n, &lower)
            .map_err(|e| PhysicsError::Numerical(format!("assembling the sparse matrix: {e:?}")))?;
        let llt = m.sp_cholesky(Side::Lower).map_err(|e| {
            PhysicsError::Numerical(format!(
                "the stiffness matrix is not positive definite ({e:?}): the sheet is not held against \
                 rigid motion, or the material values are degenerate"
            ))
        })?;
        Ok(Factor { n: self.n, llt })
    }
}

/// A sparse Cholesky factor; solves A x = b.
pub struct Factor {
    n: usize,
    llt: faer::sparse::linalg::solvers::Llt<usize, f64>,
}

impl std::fmt::Debug for Factor {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "Factor({}×{})", self.n, self.n)
    }
}

impl Factor {
    /// Overwrites `b` with A⁻¹ b.
    pub fn solve_in_place(&self, b: &mut [f64]) {
        let m = MatMut::from_column_major_slice_mut(b, self.n, 1);
        self.llt.solve_in_place(m);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn duplicates_sum_and_cholesky_solves() {
        // 1-D Laplacian with a unit diagonal shift, built from overlapping 2×2 blocks.
        let n = 50;
        let mut t = TripletBuilder::new(n);
        for i in 0..n {
            t.add(i, i, 1.0);
        }
        for i in 0..n - 1 {
            t.add(i, i, 1.0);
            t.add(i + 1, i + 1, 1.0);
            t.add(i, i + 1, -1.0);
            t.add(i + 1, i, -1.0);
        }
        let a = t.build();
        assert_eq!(a.nnz(), n + 2 * (n - 1));
        let x: Vec<f64> = (0..n).map(|i| (i as f64 * 0.3).sin()).collect();
        let mut b = vec![0.0; n];
        a.mul(&x, &mut b);
        let f = a.factor().unwrap_or_else(|e| panic!("{e}"));
        f.solve_in_place(&mut b);
        for (u, v) in b.iter().zip(&x) {
            assert!((u - v).abs() < 1e-12);
        }
    }

    #[test]
    fn indefinite_matrix_is_a_clear_error() {
        let mut t = TripletBuilder::new(2);
        t.add(0, 0, 1.0);
        t.add(1, 1, -1.0);
        let e = t.build().factor().err().map(|e| e.to_string()).unwrap_or_default();
        assert!(e.contains("not positive definite"), "{e}");
    }
}
