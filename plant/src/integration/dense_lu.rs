//! A dense LU linear solver for diffsol, for the small Newton systems of the plants.
//!
//! diffsol's `NalgebraLU` runs nalgebra's generic elimination steps on dynamically sized views,
//! which is slow for the elbow's 6 x 6 Newton matrix. This solver copies the matrix into one
//! column-major buffer and factorises and solves it with plain loops (partial pivoting, as
//! nalgebra and LAPACK's getrf), with the loops unrolled for the plants' sizes (2, 4, 6, 8, 10), so
//! that the compiler keeps them in registers. Checked against nalgebra's LU in the tests below.

use diffsol::{LaError, LaLinearOp as LinearOp, Matrix, MatrixCommon, NalgebraContext, Vector};
use diffsol_la::error::LinearSolverError;
use diffsol_la::LinearSolver;

use super::{Mat, Vect};

/// LU with partial pivoting of a dense square matrix (a single batch).
#[derive(Debug, Clone, Default)]
pub struct DenseLu {
    /// The matrix diffsol writes the Newton matrix into.
    matrix: Option<Mat>,
    /// L (unit diagonal, below) and U (on and above), column-major, n x n.
    factors: Vec<f64>,
    /// Row k was swapped with row `pivots[k]` at elimination step k.
    pivots: Vec<usize>,
    n: usize,
    /// The last factorisation met an exactly zero pivot.
    singular: bool,
}

impl DenseLu {
    /// Factorises `self.factors` in place (column-oriented, slices instead of indices so
    /// that the inner loops carry no bounds checks and vectorise).
    fn factor(&mut self) {
        self.singular = match factor_small(&mut self.factors, &mut self.pivots, self.n) {
            Some(factored) => !factored,
            None => {
                self.factor_any();
                self.singular
            }
        };
    }

    /// [`Self::factor`] for any n.
    fn factor_any(&mut self) {
        let n = self.n;
        self.singular = false;
        for k in 0..n {
            let (p, largest) = {
                let column = &self.factors[k * n..(k + 1) * n];
                column[k..]
                    .iter()
                    .enumerate()
                    .fold((k, -1.0), |(p, largest), (i, v)| {
                        if v.abs() > largest {
                            (k + i, v.abs())
                        } else {
                            (p, largest)
                        }
                    })
            };
            self.pivots[k] = p;
            if largest == 0.0 || !largest.is_finite() {
                self.singular = true;
                return;
            }
            if p != k {
                for column in self.factors.chunks_exact_mut(n) {
                    column.swap(k, p);
                }
            }
            let (left, right) = self.factors.split_at_mut((k + 1) * n);
            let pivot_column = &mut left[k * n..];
            let inverse_pivot = 1.0 / pivot_column[k];
            for l in &mut pivot_column[k + 1..] {
                *l *= inverse_pivot;
            }
            let multipliers = &pivot_column[k + 1..];
            for column in right.chunks_exact_mut(n) {
                let akj = column[k];
                if akj != 0.0 {
                    for (x, l) in column[k + 1..].iter_mut().zip(multipliers) {
                        *x -= l * akj;
                    }
                }
            }
        }
    }

    fn ready(&self, len: usize) -> Result<(), LaError> {
        if self.matrix.is_none() {
            return Err(LinearSolverError::LuNotInitialized.into());
        }
        if len != self.n {
            return Err(LinearSolverError::LinearSolverMatrixVectorNotCompatible.into());
        }
        if self.singular {
            return Err(LinearSolverError::LuSolveFailed.into());
        }
        Ok(())
    }

    /// Solves A x = b in place.
    fn solve_slice(&self, b: &mut [f64]) -> Result<(), LaError> {
        self.ready(b.len())?;
        solve_small(&self.factors, &self.pivots, self.n, b);
        Ok(())
    }

    /// Solves Aᵀ x = b in place: Uᵀ z = b, Lᵀ w = z, then the row swaps undone.
    fn solve_transpose_slice(&self, b: &mut [f64]) -> Result<(), LaError> {
        self.ready(b.len())?;
        lu_solve_transpose(&self.factors, &self.pivots, self.n, b);
        Ok(())
    }
}

/// Solves A x = b in place with a partial-pivoting LU of A: the row swaps, L y = b, U x = y.
/// `factors`: L (unit diagonal, below) and U (on and above), column-major n x n; row i was
/// swapped with row `pivots[i]` at elimination step i.
pub(crate) fn lu_solve(factors: &[f64], pivots: &[usize], n: usize, b: &mut [f64]) {
    for (k, &p) in pivots.iter().enumerate() {
        b.swap(k, p);
    }
    for (j, column) in factors.chunks_exact(n).enumerate() {
        let (head, tail) = b.split_at_mut(j + 1);
        let bj = head[j];
        if bj != 0.0 {
            for (x, l) in tail.iter_mut().zip(&column[j + 1..]) {
                *x -= l * bj;
            }
        }
    }
    for (j, column) in factors.chunks_exact(n).enumerate().rev() {
        let (head, tail) = b.split_at_mut(j);
        tail[0] /= column[j];
        let bj = tail[0];
        for (x, u) in head.iter_mut().zip(&column[..j]) {
            *x -= u * bj;
        }
    }
}

/// Solves Aᵀ x = b in place with the factors of [`lu_solve`]: Uᵀ z = b, Lᵀ w = z, then the
/// row swaps undone.
pub(crate) fn lu_solve_transpose(factors: &[f64], pivots: &[usize], n: usize, b: &mut [f64]) {
    for (j, column) in factors.chunks_exact(n).enumerate() {
        let (head, tail) = b.split_at_mut(j);
        let s: f64 = head.iter().zip(&column[..j]).map(|(x, u)| x * u).sum();
        tail[0] = (tail[0] - s) / column[j];
    }
    for (j, column) in factors.chunks_exact(n).enumerate().rev() {
        let (head, tail) = b.split_at_mut(j + 1);
        let s: f64 = tail.iter().zip(&column[j + 1..]).map(|(x, l)| x * l).sum();
        head[j] -= s;
    }
    for (k, &p) in pivots.iter().enumerate().rev() {
        b.swap(k, p);
    }
}

/// LU of an N x N column-major matrix with partial pivoting; the sizes are compile-time
/// constants, so the loops unroll (the small systems are dominated by loop overhead
/// otherwise). Returns false at an exactly zero or non-finite pivot.
// Index loops over compile-time bounds: the form LLVM unrolls.
#[allow(clippy::needless_range_loop)]
fn factor_fixed<const N: usize>(factors: &mut [f64], pivots: &mut [usize]) -> bool {
    let a: &mut [[f64; N]] = as_columns_mut(factors);
    for k in 0..N {
        let mut p = k;
        let mut largest = a[k][k].abs();
        for i in k + 1..N {
            if a[k][i].abs() > largest {
                largest = a[k][i].abs();
                p = i;
            }
        }
        pivots[k] = p;
        if largest == 0.0 || !largest.is_finite() {
            return false;
        }
        if p != k {
            for column in a.iter_mut() {
                column.swap(k, p);
            }
        }
        let inverse_pivot = 1.0 / a[k][k];
        for i in k + 1..N {
            a[k][i] *= inverse_pivot;
        }
        let multipliers = a[k];
        for column in a[k + 1..].iter_mut() {
            let akj = column[k];
            for i in k + 1..N {
                column[i] -= multipliers[i] * akj;
            }
        }
    }
    true
}

/// Solves with the factors of [`factor_fixed`].
#[allow(clippy::needless_range_loop)]
fn solve_fixed<const N: usize>(factors: &[f64], pivots: &[usize], b: &mut [f64]) {
    let a: &[[f64; N]] = as_columns(factors);
    let mut x = [0.0; N];
    x.copy_from_slice(b);
    for (k, &p) in pivots.iter().enumerate() {
        x.swap(k, p);
    }
    for j in 0..N {
        for i in j + 1..N {
            x[i] -= a[j][i] * x[j];
        }
    }
    for j in (0..N).rev() {
        x[j] /= a[j][j];
        for i in 0..j {
            x[i] -= a[j][i] * x[j];
        }
    }
    b.copy_from_slice(&x);
}

/// LU with partial pivoting of the column-major n x n `factors` in place, unrolled for the
/// small sizes the plants' Schur complements have (2, 4, 6, 8, 10); `None` for other sizes
/// (factorise those with loops over n), else whether every pivot was non-zero and finite.
pub(crate) fn factor_small(factors: &mut [f64], pivots: &mut [usize], n: usize) -> Option<bool> {
    match n {
        2 => Some(factor_fixed::<2>(factors, pivots)),
        4 => Some(factor_fixed::<4>(factors, pivots)),
        6 => Some(factor_fixed::<6>(factors, pivots)),
        8 => Some(factor_fixed::<8>(factors, pivots)),
        10 => Some(factor_fixed::<10>(factors, pivots)),
        _ => None,
    }
}

/// Solves with factors of [`factor_small`] (or of any LU in its layout, for other sizes).
pub(crate) fn solve_small(factors: &[f64], pivots: &[usize], n: usize, b: &mut [f64]) {
    match n {
        2 => solve_fixed::<2>(factors, pivots, b),
        4 => solve_fixed::<4>(factors, pivots, b),
        6 => solve_fixed::<6>(factors, pivots, b),
        8 => solve_fixed::<8>(factors, pivots, b),
        10 => solve_fixed::<10>(factors, pivots, b),
        n => lu_solve(factors, pivots, n, b),
    }
}

fn as_columns<const N: usize>(factors: &[f64]) -> &[[f64; N]] {
    let (columns, rest) = factors.as_chunks::<N>();
    debug_assert!(rest.is_empty() && columns.len() == N);
    columns
}

fn as_columns_mut<const N: usize>(factors: &mut [f64]) -> &mut [[f64; N]] {
    let (columns, rest) = factors.as_chunks_mut::<N>();
    debug_assert!(rest.is_empty() && columns.len() == N);
    columns
}

impl LinearSolver<Mat> for DenseLu {
    fn set_linearisation<C>(&mut self, op: &C)
    where
        C: LinearOp<V = Vect, T = f64, M = Mat, C = NalgebraContext>,
    {
        let Some(matrix) = self.matrix.as_mut() else {
            // diffsol always sets the sparsity first; a solve will report the missing setup.
            return;
        };
        op.matrix_inplace(matrix);
        self.factors.copy_from_slice(matrix.inner().as_slice());
        self.factor();
    }

    fn set_sparsity<C>(&mut self, op: &C)
    where
        C: LinearOp<V = Vect, T = f64, M = Mat, C = NalgebraContext>,
    {
        let (rows, cols) = (op.nrows(), op.ncols());
        let matrix = Mat::new_from_sparsity(rows, cols, op.sparsity(), *op.context());
        // A non-square or batched operator is refused at the first solve.
        self.n = if rows == cols && matrix.inner().ncols() == cols {
            rows
        } else {
            usize::MAX
        };
        self.factors = vec![0.0; rows * cols];
        self.pivots = vec![0; rows.min(cols)];
        self.matrix = Some(matrix);
        self.singular = self.n == usize::MAX;
    }

    fn solve_in_place(&self, b: &mut Vect) -> Result<(), LaError> {
        self.solve_slice(b.inner_mut().as_mut_slice())
    }

    fn solve_transpose_in_place(&self, b: &mut Vect) -> Result<(), LaError> {
        self.solve_transpose_slice(b.inner_mut().as_mut_slice())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::integration::test_numbers;
    use nalgebra::{DMatrix, DVector};

    fn factored(m: &DMatrix<f64>) -> DenseLu {
        let n = m.nrows();
        let mut lu = DenseLu {
            matrix: Some(Mat::zeros(n, n, Default::default())),
            factors: m.as_slice().to_vec(),
            pivots: vec![0; n],
            n,
            singular: false,
        };
        lu.factor();
        lu
    }

    fn test_matrix(n: usize, seed: u64) -> DMatrix<f64> {
        let mut random = test_numbers(seed);
        DMatrix::from_fn(n, n, |i, j| {
            let r = random();
            // Scaled like a Newton matrix I - h γ J: large and small entries, pivoting needed.
            r * 10f64.powi(((i * 7 + j * 3) % 9) as i32 - 4) + if i == j { 1e-3 } else { 0.0 }
        })
    }

    #[test]
    fn solves_agree_with_nalgebra() {
        for (n, seed) in [
            (1, 1),
            (2, 2),
            (4, 3),
            (6, 4),
            (6, 5),
            (8, 6),
            (10, 7),
            (11, 8),
            (30, 9),
        ] {
            let m = test_matrix(n, seed);
            let b = DVector::from_fn(n, |i, _| (i as f64 * 0.37).sin() + 0.1);
            let lu = factored(&m);
            for transposed in [false, true] {
                let mut x = b.as_slice().to_vec();
                let a = if transposed {
                    lu.solve_transpose_slice(&mut x).unwrap();
                    m.transpose()
                } else {
                    lu.solve_slice(&mut x).unwrap();
                    m.clone()
                };
                let reference = a.lu().solve(&b).unwrap();
                let scale = reference.amax();
                for i in 0..n {
                    assert!(
                        (x[i] - reference[i]).abs() <= 1e-10 * scale,
                        "n {n} row {i}, transposed {transposed}"
                    );
                }
            }
        }
    }

    #[test]
    fn singular_and_unset_matrices_are_errors() {
        let m = DMatrix::from_row_slice(2, 2, &[1.0, 2.0, 2.0, 4.0]);
        let lu = factored(&m);
        assert!(lu.solve_slice(&mut [1.0, 1.0]).is_err());
        assert!(DenseLu::default().solve_slice(&mut [1.0]).is_err());
        let ok = factored(&DMatrix::identity(2, 2));
        assert!(ok.solve_slice(&mut [1.0, 2.0, 3.0]).is_err());
    }
}
