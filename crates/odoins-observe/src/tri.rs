//! A stacked matrix kept as its upper-triangular factor.
//!
//! Rows are folded into `R` (`N×N`, upper triangular) by Givens rotations, so
//! that `RᵀR = AᵀA` for the stack `A` of every row folded so far, without ever
//! forming `AᵀA`: the singular values and right singular vectors of `R` are
//! those of `A` to the backward stability of the orthogonal updates (the
//! relative accuracy of an SVD of `A` itself), and memory is `N²` whatever the
//! number of rows.

#[cfg(test)]
use nalgebra::SMatrix;

/// The triangular factor of a growing stack of `N`-column rows.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct TriFactor<const N: usize> {
    /// Row-major upper triangle (`r[k][j]`, `j ≥ k`): the row operations of a
    /// Givens update then walk contiguous memory.
    r: [[f64; N]; N],
    rows: usize,
}

impl<const N: usize> Default for TriFactor<N> {
    fn default() -> Self {
        Self {
            r: [[0.0; N]; N],
            rows: 0,
        }
    }
}

impl<const N: usize> TriFactor<N> {
    /// Folds one row into the factor.
    pub fn fold_row(&mut self, mut row: [f64; N]) {
        self.rows += 1;
        for k in 0..N {
            let x = row[k];
            if x == 0.0 {
                continue;
            }
            let rk = &mut self.r[k];
            let h = (rk[k] * rk[k] + x * x).sqrt();
            let (c, s) = (rk[k] / h, x / h);
            rk[k] = h;
            for j in (k + 1)..N {
                let (a, b) = (rk[j], row[j]);
                rk[j] = c * a + s * b;
                row[j] = c * b - s * a;
            }
        }
    }

    #[cfg(test)]
    /// Folds every row of another factor into this one (the stack of both).
    pub fn merge(&mut self, other: &Self) {
        let rows = self.rows;
        for row in &other.r {
            self.fold_row(*row);
        }
        self.rows = rows + other.rows;
    }

    /// Number of rows folded in.
    pub fn rows(&self) -> usize {
        self.rows
    }

    #[cfg(test)]
    /// `R` as a matrix.
    pub fn matrix(&self) -> SMatrix<f64, N, N> {
        SMatrix::<f64, N, N>::from_fn(|i, j| self.r[i][j])
    }

    /// The rows of `R` (the stack `A` has the same singular values and right
    /// singular vectors).
    pub fn rows_of_r(&self) -> &[[f64; N]; N] {
        &self.r
    }
}
