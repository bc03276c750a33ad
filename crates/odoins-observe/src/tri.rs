//! A stacked matrix kept as its upper-triangular factor.
//!
//! Rows are folded into `R` (`N×N`, upper triangular) by orthogonal
//! transformations, so that `RᵀR = AᵀA` for the stack `A` of every row folded
//! so far, without ever forming `AᵀA`: the singular values and right singular
//! vectors of `R` are those of `A` to the backward stability of the orthogonal
//! updates (the relative accuracy of an SVD of `A` itself), and memory is
//! `N² + B·N` whatever the number of rows.
//!
//! Rows are buffered `B` at a time and folded by one Householder reflection
//! per column of `[R; rows]` (only row `k` of `R` and the new rows are non-zero
//! in column `k` below the diagonal): one square root per column per batch
//! instead of one per row and column for Givens rotations.

#[cfg(test)]
use nalgebra::SMatrix;

/// Rows buffered before a fold.
const B: usize = 16;

/// The triangular factor of a growing stack of `N`-column rows.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct TriFactor<const N: usize> {
    /// Row-major upper triangle (`r[k][j]`, `j ≥ k`).
    r: [[f64; N]; N],
    buf: [[f64; N]; B],
    len: usize,
    rows: usize,
}

impl<const N: usize> Default for TriFactor<N> {
    fn default() -> Self {
        Self {
            r: [[0.0; N]; N],
            buf: [[0.0; N]; B],
            len: 0,
            rows: 0,
        }
    }
}

impl<const N: usize> TriFactor<N> {
    /// Folds one row into the factor (buffered).
    pub fn fold_row(&mut self, row: [f64; N]) {
        self.rows += 1;
        self.buf[self.len] = row;
        self.len += 1;
        if self.len == B {
            self.flush();
        }
    }

    /// Folds the buffered rows into `R`.
    fn flush(&mut self) {
        let m = self.len;
        self.len = 0;
        let rows = &mut self.buf[..m];
        for k in 0..N {
            let tail: f64 = rows.iter().map(|r| r[k] * r[k]).sum();
            if tail == 0.0 {
                continue;
            }
            let x0 = self.r[k][k];
            let norm = (x0 * x0 + tail).sqrt();
            // H x = α e₁ with α = −sign(x₀)‖x‖ (no cancellation in v₀ = x₀ − α).
            let alpha = if x0 >= 0.0 { -norm } else { norm };
            let v0 = x0 - alpha;
            let beta = 1.0 / (norm * (norm + x0.abs())); // 2/vᵀv
            for j in (k + 1)..N {
                let s = beta * (v0 * self.r[k][j] + rows.iter().map(|r| r[k] * r[j]).sum::<f64>());
                self.r[k][j] -= s * v0;
                for r in rows.iter_mut() {
                    r[j] -= s * r[k];
                }
            }
            self.r[k][k] = alpha;
            for r in rows.iter_mut() {
                r[k] = 0.0;
            }
        }
    }

    /// Folds every row of another factor into this one (the stack of both).
    #[cfg(test)]
    pub fn merge(&mut self, other: &Self) {
        let mut other = other.clone();
        other.flush();
        let rows = self.rows;
        for row in &other.r {
            self.fold_row(*row);
        }
        self.flush();
        self.rows = rows + other.rows;
    }

    /// Number of rows folded in.
    pub fn rows(&self) -> usize {
        self.rows
    }

    /// `R` as a matrix.
    #[cfg(test)]
    pub fn matrix(&self) -> SMatrix<f64, N, N> {
        let mut t = self.clone();
        t.flush();
        SMatrix::<f64, N, N>::from_fn(|i, j| t.r[i][j])
    }

    /// The rows of `R` (the stack `A` has the same singular values and right
    /// singular vectors).
    pub fn rows_of_r(&mut self) -> &[[f64; N]; N] {
        self.flush();
        &self.r
    }
}
