//! The arm plant's Newton systems (I - c J) x = b solved through their structure.
//!
//! With x = [q, q̇, a, l_m] (n coordinates, m muscles) the plant's Jacobian
//! ([`crate::models::arm_plant::ArmPlant::jacobian`]) couples the muscles only through the
//! mechanical states: a muscle's activation row has its diagonal alone, its fibre row the
//! activation and fibre diagonals and the mechanical columns (∂l̇_m/∂q through the path length,
//! and for a rigid tendon ∂l̇_m/∂q̇ through the lengthening speed), and the q̇ rows take the
//! fibre columns (∂q̈/∂l_m) and, for a rigid tendon, the activation columns (∂q̈/∂a).
//! Eliminating each muscle's two unknowns leaves the 2n x 2n Schur complement of the mechanical
//! states (the activation columns enter only the right-hand side: the activation rows have no
//! mechanical entries),
//!
//! ```text
//! S = A_mech - Σ_j B_j C_j / d_ll,j     (B_j: the q̇ rows of fibre column j, C_j: the
//!                                        mechanical columns of fibre row j, d_ll,j its diagonal)
//! ```
//!
//! factorised by dense LU with partial pivoting: O(m n² + n³) instead of O((n + m)³), and
//! the solves O(m n + n²). For arm26 (16 states) the factorisation is a 4 x 4 one, for the
//! shipped forearm (44 states) an 8 x 8 one.
//!
//! The structure is read off the matrix itself: n from the first row (its one off-diagonal
//! entry, -c at q̇_0), and every entry outside the pattern checked to be exactly zero. A matrix
//! that does not have the pattern, or whose muscle diagonals are not safely away from zero (the
//! elimination does not pivot there), is factorised densely instead, with the same partial
//! pivoting as diffsol's `NalgebraLU`.

use std::cell::{Cell, RefCell};

use diffsol::{LaError, LaLinearOp as LinearOp, Matrix, MatrixCommon, NalgebraContext, Vector};
use diffsol_la::error::LinearSolverError;
use diffsol_la::LinearSolver;

use crate::integration::dense_lu::{factor_small, lu_solve_transpose, solve_small};
use crate::integration::{Mat, Vect};

/// A muscle diagonal smaller than this (relative to 1, the identity's) is not eliminated
/// without pivoting.
const SMALLEST_MUSCLE_PIVOT: f64 = 1e-6;

/// Dense LU with partial pivoting of a column-major k x k matrix, in place.
#[derive(Debug, Clone, Default)]
struct Lu {
    k: usize,
    /// L (unit diagonal, below) and U (on and above), column-major.
    factors: Vec<f64>,
    /// Row i was swapped with row `pivots[i]` at elimination step i.
    pivots: Vec<usize>,
}

impl Lu {
    /// Factorises `factors` (column-major k x k); false at a zero or non-finite pivot.
    fn factor(&mut self) -> bool {
        let k = self.k;
        self.pivots.resize(k, 0);
        if let Some(factored) = factor_small(&mut self.factors, &mut self.pivots, k) {
            return factored;
        }
        for s in 0..k {
            let column = &self.factors[s * k..(s + 1) * k];
            let (mut p, mut largest) = (s, column[s].abs());
            for (i, v) in column.iter().enumerate().skip(s + 1) {
                if v.abs() > largest {
                    (p, largest) = (i, v.abs());
                }
            }
            self.pivots[s] = p;
            if largest == 0.0 || !largest.is_finite() {
                return false;
            }
            if p != s {
                for column in self.factors.chunks_exact_mut(k) {
                    column.swap(s, p);
                }
            }
            let (left, right) = self.factors.split_at_mut((s + 1) * k);
            let pivot_column = &mut left[s * k..];
            let inverse = 1.0 / pivot_column[s];
            for l in &mut pivot_column[s + 1..] {
                *l *= inverse;
            }
            let multipliers = &pivot_column[s + 1..];
            for column in right.chunks_exact_mut(k) {
                let a = column[s];
                if a != 0.0 {
                    for (x, l) in column[s + 1..].iter_mut().zip(multipliers) {
                        *x -= l * a;
                    }
                }
            }
        }
        true
    }

    fn solve(&self, b: &mut [f64]) {
        solve_small(&self.factors, &self.pivots, self.k, b);
    }

    /// Solves Aᵀ x = b: Uᵀ z = b, Lᵀ w = z, then the row swaps undone.
    fn solve_transpose(&self, b: &mut [f64]) {
        lu_solve_transpose(&self.factors, &self.pivots, self.k, b);
    }
}

/// How the last matrix was factorised.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
enum Form {
    /// Through the muscles' elimination, with n coordinates and m muscles.
    Structured { n: usize, m: usize },
    /// Densely (the matrix lacks the pattern).
    #[default]
    Dense,
}

/// A factorisation of the Newton matrix.
#[derive(Debug, Clone, Default)]
struct Factors {
    form: Form,
    /// Structured: the Schur complement's LU; dense: the whole matrix's.
    lu: Lu,
    /// Structured, per muscle: the activation diagonal, the fibre row's activation entry and
    /// its diagonal.
    muscle_diagonals: Vec<[f64; 3]>,
    /// Structured, per muscle: the q̇ rows of its activation column (n) and of its fibre column
    /// (B_j, n), and the mechanical columns of its fibre row (C_j, 2n), muscle after muscle.
    coupling: Vec<f64>,
    /// The factorisation met a zero pivot.
    singular: bool,
    /// The entries outside the pattern of the last shape.
    mask: PatternMask,
}

/// The linear solver of the arm plant's Newton systems (see the module docs).
///
/// The factorisation is made at the first solve after a new matrix, not when diffsol sets
/// it: after every accepted step diffsol refreshes the Newton matrix for the next step size,
/// and a co-simulation call that ends there never solves with it (the next call starts from
/// a new Jacobian).
#[derive(Debug, Clone, Default)]
pub struct ArmLu {
    /// The matrix diffsol writes the Newton matrix into.
    matrix: Option<Mat>,
    size: usize,
    /// The factorisation of `matrix`, once a solve has asked for it.
    factors: RefCell<Factors>,
    /// Whether `factors` are of an older matrix.
    stale: Cell<bool>,
    /// The whole matrix's dense LU, made when a transposed solve first asks for it.
    transpose: RefCell<Option<Lu>>,
}

/// Whether entry (r, c) may be nonzero in the Newton matrix of n coordinates and m muscles
/// (rows and columns ordered q, q̇, a, l_m).
fn in_pattern(n: usize, m: usize, r: usize, c: usize) -> bool {
    let p = 2 * n;
    let speed_row = (n..p).contains(&r);
    if c < n {
        // A q column: its own q row, the q̇ rows and the fibre rows.
        r == c || speed_row || r >= p + m
    } else if c < p {
        // A q̇ column: dq/dt = q̇, the q̇ rows and the fibre rows.
        r == c - n || speed_row || r >= p + m
    } else if c < p + m {
        // An activation column: the q̇ rows, its own activation and fibre rows.
        speed_row || r == c || r == c + m
    } else {
        // A fibre column: the q̇ rows and its own fibre row.
        speed_row || r == c
    }
}

/// The entries outside the pattern of one shape, as masks of an f64's bits but the sign (so
/// that ±0 pass): a matrix fits where no masked bit is set.
#[derive(Debug, Clone, Default)]
struct PatternMask {
    /// (size, n) the mask is for.
    shape: (usize, usize),
    /// Column-major, one per entry: all bits but the sign outside the pattern, 0 inside.
    bits: Vec<u64>,
}

impl PatternMask {
    fn for_shape(&mut self, size: usize, n: usize) -> &[u64] {
        if self.shape != (size, n) {
            let m = (size - 2 * n) / 2;
            self.shape = (size, n);
            self.bits = (0..size * size)
                .map(|k| match in_pattern(n, m, k % size, k / size) {
                    true => 0,
                    false => !0 >> 1,
                })
                .collect();
        }
        &self.bits
    }
}

/// n and m if the column-major N x N matrix `a` has the arm's pattern, with muscle diagonals
/// safely away from zero.
fn arm_pattern(a: &[f64], size: usize, mask: &mut PatternMask) -> Option<(usize, usize)> {
    let at = |r: usize, c: usize| a[c * size + r];
    // Row 0 is [1, 0 .., -c at q̇_0, 0 ..]: its one off-diagonal entry is column n.
    let mut off = (1..size).filter(|&c| at(0, c) != 0.0);
    let n = off.next()?;
    if off.next().is_some() || 2 * n > size || !(size - 2 * n).is_multiple_of(2) {
        return None;
    }
    let m = (size - 2 * n) / 2;
    // Every entry at once, without an early exit, so that the loop vectorises.
    let outside = a
        .iter()
        .zip(mask.for_shape(size, n))
        .fold(0, |bits, (v, mask)| bits | (v.to_bits() & mask));
    if outside != 0 {
        return None;
    }
    let (activation, fibre) = (|j: usize| 2 * n + j, |j: usize| 2 * n + m + j);
    let safe = |v: f64| v.is_finite() && v.abs() >= SMALLEST_MUSCLE_PIVOT;
    (0..m)
        .all(|j| safe(at(activation(j), activation(j))) && safe(at(fibre(j), fibre(j))))
        .then_some((n, m))
}

impl Factors {
    /// Factorises the column-major `size` x `size` matrix `a`.
    fn factor(&mut self, a: &[f64], size: usize) {
        self.form = match arm_pattern(a, size, &mut self.mask) {
            Some((n, m)) => Form::Structured { n, m },
            None => Form::Dense,
        };
        let at = |r: usize, c: usize| a[c * size + r];
        match self.form {
            Form::Dense => {
                self.lu.k = size;
                self.lu.factors.clear();
                self.lu.factors.extend_from_slice(a);
            }
            Form::Structured { n, m } => {
                let p = 2 * n;
                self.lu.k = p;
                self.lu.factors.clear();
                for c in 0..p {
                    self.lu
                        .factors
                        .extend_from_slice(&a[c * size..c * size + p]);
                }
                self.muscle_diagonals.clear();
                self.coupling.resize(4 * n * m, 0.0);
                for (j, block) in self.coupling.chunks_exact_mut(4 * n).enumerate() {
                    let (ra, rl) = (p + j, p + m + j);
                    let diagonals = [at(ra, ra), at(rl, ra), at(rl, rl)];
                    self.muscle_diagonals.push(diagonals);
                    let (speed_rows, fibre_row) = block.split_at_mut(p);
                    speed_rows[..n].copy_from_slice(&a[ra * size + n..ra * size + p]);
                    speed_rows[n..].copy_from_slice(&a[rl * size + n..rl * size + p]);
                    for (c, v) in fibre_row.iter_mut().enumerate() {
                        *v = a[c * size + rl];
                    }
                    let (b, cc) = (&block[n..p], &block[p..]);
                    // S[q̇ rows, mechanical columns] -= B_j C_j / d_ll,j.
                    for (c, &cj) in cc.iter().enumerate() {
                        let scale = cj / diagonals[2];
                        if scale != 0.0 {
                            let column = &mut self.lu.factors[c * p + n..c * p + p];
                            for (s, &bj) in column.iter_mut().zip(b) {
                                *s -= bj * scale;
                            }
                        }
                    }
                }
            }
        }
        self.singular = !self.lu.factor();
    }

    /// Solves A x = b in place.
    fn solve(&self, b: &mut [f64]) -> Result<(), LaError> {
        if self.singular {
            return Err(LinearSolverError::LuSolveFailed.into());
        }
        let Form::Structured { n, m } = self.form else {
            self.lu.solve(b);
            return Ok(());
        };
        // The mechanical part in registers for the usual few coordinates.
        match n {
            1 => self.solve_structured::<1>(m, b),
            2 => self.solve_structured::<2>(m, b),
            3 => self.solve_structured::<3>(m, b),
            4 => self.solve_structured::<4>(m, b),
            _ => self.solve_structured_any(n, m, b),
        }
        Ok(())
    }

    /// [`Factors::solve`] of the structured form with N coordinates.
    fn solve_structured<const N: usize>(&self, m: usize, b: &mut [f64]) {
        let (mechanical, muscles) = b.split_at_mut(2 * N);
        let (activations, fibres) = muscles.split_at_mut(m);
        let mut speeds = [0.0; N];
        speeds.copy_from_slice(&mechanical[N..]);
        let blocks = self.coupling.chunks_exact(4 * N);
        for (j, ([d_aa, d_la, d_ll], block)) in self.muscle_diagonals.iter().zip(blocks).enumerate()
        {
            let x_a = activations[j] / d_aa;
            activations[j] = x_a;
            // r_j = (b_l - d_la x_a) / d_ll, then b_mech -= (q̇ rows of a_j) x_a + B_j r_j.
            let r = (fibres[j] - d_la * x_a) / d_ll;
            fibres[j] = r;
            for i in 0..N {
                speeds[i] -= block[i] * x_a + block[N + i] * r;
            }
        }
        mechanical[N..].copy_from_slice(&speeds);
        self.lu.solve(mechanical);
        let blocks = self.coupling.chunks_exact(4 * N);
        for (j, ([_, _, d_ll], block)) in self.muscle_diagonals.iter().zip(blocks).enumerate() {
            let mut cx = 0.0;
            for (c, x) in block[2 * N..].iter().zip(&mechanical[..]) {
                cx += c * x;
            }
            fibres[j] -= cx / d_ll;
        }
    }

    /// [`Factors::solve`] of the structured form with any number of coordinates.
    fn solve_structured_any(&self, n: usize, m: usize, b: &mut [f64]) {
        let p = 2 * n;
        let (mechanical, muscles) = b.split_at_mut(p);
        let (activations, fibres) = muscles.split_at_mut(m);
        for (j, [d_aa, d_la, d_ll]) in self.muscle_diagonals.iter().enumerate() {
            activations[j] /= d_aa;
            // r_j = (b_l - d_la x_a) / d_ll, then b_mech -= (q̇ rows of a_j) x_a + B_j r_j.
            fibres[j] = (fibres[j] - d_la * activations[j]) / d_ll;
            let block = &self.coupling[4 * n * j..4 * n * j + 2 * n];
            let (b_a, b_l) = block.split_at(n);
            for ((x, &ba), &bl) in mechanical[n..].iter_mut().zip(b_a).zip(b_l) {
                *x -= ba * activations[j] + bl * fibres[j];
            }
        }
        self.lu.solve(mechanical);
        for (j, [_, _, d_ll]) in self.muscle_diagonals.iter().enumerate() {
            let c_j = &self.coupling[4 * n * j + 2 * n..4 * n * (j + 1)];
            let cx: f64 = c_j.iter().zip(&mechanical[..]).map(|(c, x)| c * x).sum();
            fibres[j] -= cx / d_ll;
        }
    }
}

impl ArmLu {
    fn ready(&self, len: usize) -> Result<&Mat, LaError> {
        let Some(matrix) = self.matrix.as_ref() else {
            return Err(LinearSolverError::LuNotInitialized.into());
        };
        if len != self.size {
            return Err(LinearSolverError::LinearSolverMatrixVectorNotCompatible.into());
        }
        Ok(matrix)
    }

    /// Solves A x = b in place, factorising A first if it is new.
    fn solve_slice(&self, b: &mut [f64]) -> Result<(), LaError> {
        let matrix = self.ready(b.len())?;
        if self.stale.get() {
            self.factors
                .borrow_mut()
                .factor(matrix.inner().as_slice(), self.size);
            self.stale.set(false);
        }
        self.factors.borrow().solve(b)
    }

    /// Solves Aᵀ x = b in place (densely: only adjoint solves ask for it).
    fn solve_transpose_slice(&self, b: &mut [f64]) -> Result<(), LaError> {
        let matrix = self.ready(b.len())?;
        let mut dense = self.transpose.borrow_mut();
        if dense.is_none() {
            let mut lu = Lu {
                k: self.size,
                factors: matrix.inner().as_slice().to_vec(),
                pivots: Vec::new(),
            };
            if !lu.factor() {
                return Err(LinearSolverError::LuSolveFailed.into());
            }
            *dense = Some(lu);
        }
        dense.as_ref().expect("just made").solve_transpose(b);
        Ok(())
    }
}

impl LinearSolver<Mat> for ArmLu {
    fn set_linearisation<C>(&mut self, op: &C)
    where
        C: LinearOp<V = Vect, T = f64, M = Mat, C = NalgebraContext>,
    {
        let Some(matrix) = self.matrix.as_mut() else {
            // diffsol always sets the sparsity first; a solve will report the missing setup.
            return;
        };
        op.matrix_inplace(matrix);
        self.stale.set(true);
        *self.transpose.get_mut() = None;
    }

    fn set_sparsity<C>(&mut self, op: &C)
    where
        C: LinearOp<V = Vect, T = f64, M = Mat, C = NalgebraContext>,
    {
        let (rows, cols) = (op.nrows(), op.ncols());
        let matrix = Mat::new_from_sparsity(rows, cols, op.sparsity(), *op.context());
        // A non-square or batched operator is refused at the first solve.
        self.size = if rows == cols && matrix.inner().ncols() == cols {
            rows
        } else {
            usize::MAX
        };
        self.matrix = Some(matrix);
        self.stale.set(true);
        *self.transpose.get_mut() = None;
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

    /// A Newton matrix I - c J of the arm's pattern with random entries, every other muscle
    /// with a rigid tendon's entries (∂q̈/∂a, ∂l̇_m/∂q̇, a zero fibre diagonal).
    fn arm_matrix(n: usize, m: usize, seed: u64) -> DMatrix<f64> {
        let size = 2 * (n + m);
        let mut random = test_numbers(seed);
        let c = 4e-4;
        let mut j = DMatrix::zeros(size, size);
        for r in 0..n {
            j[(r, n + r)] = 1.0;
            for col in 0..2 * n {
                j[(n + r, col)] = 1e3 * random();
            }
            for k in 0..m {
                j[(n + r, 2 * n + m + k)] = 1e5 * random();
            }
        }
        for k in 0..m {
            let (ra, rl) = (2 * n + k, 2 * n + m + k);
            j[(ra, ra)] = -50.0 - 10.0 * random();
            j[(rl, ra)] = 3.0 * random();
            j[(rl, rl)] = -1e3 * (1.0 + random());
            for col in 0..n {
                j[(rl, col)] = 0.05 * random();
            }
            if k % 2 == 1 {
                j[(rl, rl)] = 0.0;
                j[(rl, ra)] = 0.0;
                for r in 0..n {
                    j[(rl, n + r)] = 0.05 * random();
                    j[(n + r, ra)] = 1e4 * random();
                    j[(n + r, rl)] = 0.0;
                }
            }
        }
        DMatrix::identity(size, size) - j * c
    }

    fn factored(m: &DMatrix<f64>) -> ArmLu {
        let size = m.nrows();
        let mut lu = ArmLu {
            matrix: Some(Mat::zeros(size, size, Default::default())),
            size,
            ..ArmLu::default()
        };
        lu.matrix
            .as_mut()
            .unwrap()
            .inner_mut()
            .copy_from_slice(m.as_slice());
        lu.stale.set(true);
        lu
    }

    #[test]
    fn solves_agree_with_nalgebra_structured_and_dense() {
        for (n, m, seed, structured) in [
            (2, 6, 1, true),
            (4, 18, 2, true),
            (1, 1, 3, true),
            (3, 0, 4, true),
            (2, 6, 5, false),
        ] {
            let mut a = arm_matrix(n, m, seed);
            if !structured {
                // An entry outside the pattern: a dense factorisation.
                a[(2 * n, 0)] = 0.3;
            }
            let size = a.nrows();
            let b = DVector::from_fn(size, |i, _| (i as f64 * 0.37).sin() + 0.1);
            let lu = factored(&a);
            for transposed in [false, true] {
                let mut x = b.as_slice().to_vec();
                let matrix = if transposed {
                    lu.solve_transpose_slice(&mut x).unwrap();
                    a.transpose()
                } else {
                    lu.solve_slice(&mut x).unwrap();
                    a.clone()
                };
                let expected = matrix.clone().lu().solve(&b).unwrap();
                if !transposed {
                    assert_eq!(
                        matches!(lu.factors.borrow().form, Form::Structured { .. }),
                        structured,
                        "n {n}, m {m}"
                    );
                }
                let error = (DVector::from_vec(x) - &expected).amax();
                assert!(
                    error <= 1e-12 * expected.amax(),
                    "n {n}, m {m}, transposed {transposed}: {error:e}"
                );
            }
        }
    }

    /// Any one entry outside the pattern (tiny, NaN or infinite), and only such an entry,
    /// makes the factorisation dense; -0 counts as zero. One factorisation serves shapes in
    /// turn, so its mask is made anew for each.
    #[test]
    fn each_entry_outside_the_pattern_is_found() {
        let mut factors = Factors::default();
        for (n, m, seed) in [(2, 3, 8), (1, 2, 9), (2, 3, 10)] {
            let base = arm_matrix(n, m, seed);
            let size = base.nrows();
            for r in 0..size {
                for c in 0..size {
                    let inside = in_pattern(n, m, r, c);
                    assert!(inside || base[(r, c)] == 0.0, "the arm's entry ({r}, {c})");
                    for stray in [1e-300, f64::NAN, f64::INFINITY] {
                        let mut a = base.clone();
                        if a[(r, c)] == 0.0 {
                            a[(r, c)] = stray;
                        }
                        factors.factor(a.as_slice(), size);
                        let structured = matches!(factors.form, Form::Structured { .. });
                        assert_eq!(structured, inside, "{stray} at ({r}, {c}) of n {n}, m {m}");
                    }
                    if !inside {
                        let mut a = base.clone();
                        a[(r, c)] = -0.0;
                        factors.factor(a.as_slice(), size);
                        assert_eq!(factors.form, Form::Structured { n, m }, "-0 at ({r}, {c})");
                    }
                }
            }
        }
    }

    #[test]
    fn a_tiny_muscle_diagonal_falls_back_to_pivoting() {
        let mut a = arm_matrix(2, 3, 7);
        let rl = 2 * 2 + 3 + 1;
        a[(rl, rl)] = 1e-9;
        let lu = factored(&a);
        let b = DVector::from_element(a.nrows(), 1.0);
        let mut x = b.as_slice().to_vec();
        lu.solve_slice(&mut x).unwrap();
        assert_eq!(lu.factors.borrow().form, Form::Dense);
        let x = DVector::from_vec(x);
        let residual = (&a * &x - b).amax();
        let scale = a.abs().row_sum().amax() * x.amax();
        assert!(residual <= 1e-14 * scale, "{residual:e} of {scale:e}");
    }

    #[test]
    fn a_singular_matrix_is_an_error() {
        let a = DMatrix::<f64>::zeros(4, 4);
        let lu = factored(&a);
        assert!(lu.solve_slice(&mut [1.0; 4]).is_err());
    }
}
