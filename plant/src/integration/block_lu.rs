//! The Newton systems of the N-muscle single-joint plant, solved in O(N) by block elimination.
//!
//! The mechanical states are y = [α, ω, l_T_1 .. l_T_N, v_T_1 .. v_T_N]. Muscle i's rows depend
//! only on the joint (α, ω) and on its own (l_T_i, v_T_i); the joint's rows depend on everything.
//! The Newton matrix A = I - h γ J is therefore a block arrowhead: with the joint block J = {α, ω}
//! and the muscle blocks m_i = {l_T_i, v_T_i}, every 2 x 2 block A[m_i, m_k] with i != k is zero.
//! Eliminating the muscles onto the joint (a Schur complement) gives
//!
//! ```text
//! (A_JJ - Σ_i A_Jm_i A_m_i^-1 A_m_iJ) x_J = b_J - Σ_i A_Jm_i A_m_i^-1 b_m_i
//! x_m_i = A_m_i^-1 (b_m_i - A_m_iJ x_J)
//! ```
//!
//! in O(N) per factorisation and solve instead of dense LU's O(N³) and O(N²). The 2 x 2 blocks
//! are inverted explicitly; the blocks are diagonally dominant for this plant (1 on the diagonal
//! plus h γ times the tendon's stiffness and damping, see [`crate::muscle::tendon`]), and a block whose
//! determinant is small against its entries, or a matrix with an entry outside the pattern, is
//! handed to [`DenseLu`] instead. Systems of fewer than [`MIN_MUSCLES`] muscles (the elbow has
//! two) go to [`DenseLu`] and its fixed-size loops.

use diffsol::{LaError, LaLinearOp as LinearOp, Matrix, MatrixCommon, NalgebraContext, Vector};
use diffsol_la::error::LinearSolverError;
use diffsol_la::LinearSolver;

use super::dense_lu::DenseLu;
use super::{Mat, Vect};

/// From this many muscles on, block elimination is used.
pub const MIN_MUSCLES: usize = 4;

/// A 2 x 2 matrix [[a, b], [c, d]] stored row-major.
type Block = [f64; 4];

fn inverse(m: &Block) -> Option<Block> {
    let det = m[0] * m[3] - m[1] * m[2];
    let scale = m.iter().fold(0.0f64, |s, v| s.max(v.abs()));
    // Relative to its entries, a determinant this small would amplify round-off: pivot densely.
    if !(det.is_finite() && det.abs() > 1e-12 * scale * scale) {
        return None;
    }
    Some([m[3] / det, -m[1] / det, -m[2] / det, m[0] / det])
}

fn mul(a: &Block, b: &Block) -> Block {
    [
        a[0] * b[0] + a[1] * b[2],
        a[0] * b[1] + a[1] * b[3],
        a[2] * b[0] + a[3] * b[2],
        a[2] * b[1] + a[3] * b[3],
    ]
}

fn apply(a: &Block, x: [f64; 2]) -> [f64; 2] {
    [a[0] * x[0] + a[1] * x[1], a[2] * x[0] + a[3] * x[1]]
}

fn transpose(a: &Block) -> Block {
    [a[0], a[2], a[1], a[3]]
}

/// The factorisation of a block arrowhead matrix.
#[derive(Debug, Clone, Default)]
struct Arrow {
    muscles: usize,
    /// Per muscle: A_m^-1, A_Jm (joint rows, muscle columns), A_mJ (muscle rows, joint columns).
    inverse_muscle: Vec<Block>,
    joint_muscle: Vec<Block>,
    muscle_joint: Vec<Block>,
    /// The Schur complement's inverse, S^-1 = (A_JJ - Σ A_Jm A_m^-1 A_mJ)^-1.
    inverse_schur: Block,
}

impl Arrow {
    /// Reads and factorises the column-major n x n matrix `a`; `None` if it is not a block
    /// arrowhead or a pivot block is near-singular.
    fn factor(&mut self, a: &[f64], n: usize) -> Option<()> {
        let muscles = (n - 2) / 2;
        let at = |row: usize, col: usize| a[row + col * n];
        let index = |i: usize| [2 + i, 2 + muscles + i];
        // Every entry outside the joint rows/columns and the muscles' own blocks must be zero.
        for i in 0..muscles {
            for col in index(i) {
                for row in 2..n {
                    let own = row == index(i)[0] || row == index(i)[1];
                    if !own && at(row, col) != 0.0 {
                        return None;
                    }
                }
            }
        }
        self.muscles = muscles;
        self.inverse_muscle.clear();
        self.joint_muscle.clear();
        self.muscle_joint.clear();
        let block = |rows: [usize; 2], cols: [usize; 2]| -> Block {
            [
                at(rows[0], cols[0]),
                at(rows[0], cols[1]),
                at(rows[1], cols[0]),
                at(rows[1], cols[1]),
            ]
        };
        let joint = [0, 1];
        let mut schur = block(joint, joint);
        for i in 0..muscles {
            let m = index(i);
            let inverse_m = inverse(&block(m, m))?;
            let joint_m = block(joint, m);
            let m_joint = block(m, joint);
            let update = mul(&joint_m, &mul(&inverse_m, &m_joint));
            for (s, u) in schur.iter_mut().zip(update) {
                *s -= u;
            }
            self.inverse_muscle.push(inverse_m);
            self.joint_muscle.push(joint_m);
            self.muscle_joint.push(m_joint);
        }
        self.inverse_schur = inverse(&schur)?;
        Some(())
    }

    /// Solves A x = b (or Aᵀ x = b) in place.
    fn solve(&self, b: &mut [f64], transposed: bool) {
        let n = self.muscles;
        let index = |i: usize| [2 + i, 2 + n + i];
        let pick = |a: &Block| if transposed { transpose(a) } else { *a };
        // In Aᵀ the joint-row blocks become A_mJᵀ and the muscle-row blocks A_Jmᵀ.
        let (joint_rows, muscle_rows) = if transposed {
            (&self.muscle_joint, &self.joint_muscle)
        } else {
            (&self.joint_muscle, &self.muscle_joint)
        };
        let mut rhs_joint = [b[0], b[1]];
        for (i, (inverse_m, joint_m)) in self.inverse_muscle.iter().zip(joint_rows).enumerate() {
            let m = index(i);
            let c = apply(&pick(inverse_m), [b[m[0]], b[m[1]]]);
            let d = apply(&pick(joint_m), c);
            rhs_joint[0] -= d[0];
            rhs_joint[1] -= d[1];
        }
        let x_joint = apply(&pick(&self.inverse_schur), rhs_joint);
        b[0] = x_joint[0];
        b[1] = x_joint[1];
        for (i, (inverse_m, m_joint)) in self.inverse_muscle.iter().zip(muscle_rows).enumerate() {
            let m = index(i);
            let coupling = apply(&pick(m_joint), x_joint);
            let x = apply(
                &pick(inverse_m),
                [b[m[0]] - coupling[0], b[m[1]] - coupling[1]],
            );
            b[m[0]] = x[0];
            b[m[1]] = x[1];
        }
    }
}

/// The linear solver of the single-joint simulations: block elimination where the matrix has
/// the plant's arrowhead pattern and enough muscles, [`DenseLu`] otherwise.
#[derive(Debug, Clone, Default)]
pub struct SingleJointLu {
    dense: DenseLu,
    arrow: Arrow,
    /// The last factorisation is `arrow`'s (else `dense`'s).
    use_arrow: bool,
    /// `dense` has been given the sparsity (its matrix is allocated).
    dense_ready: bool,
    matrix: Option<Mat>,
    n: usize,
}

impl SingleJointLu {
    fn arrow_candidate(n: usize) -> bool {
        n >= 2 + 2 * MIN_MUSCLES && n.is_multiple_of(2)
    }
}

impl LinearSolver<Mat> for SingleJointLu {
    fn set_linearisation<C>(&mut self, op: &C)
    where
        C: LinearOp<V = Vect, T = f64, M = Mat, C = NalgebraContext>,
    {
        if let Some(matrix) = self.matrix.as_mut() {
            op.matrix_inplace(matrix);
            self.use_arrow = self
                .arrow
                .factor(matrix.inner().as_slice(), self.n)
                .is_some();
            if self.use_arrow {
                return;
            }
        }
        // Small systems, and the rare matrix the block elimination refuses.
        if !self.dense_ready {
            self.dense.set_sparsity(op);
            self.dense_ready = true;
        }
        self.dense.set_linearisation(op);
    }

    fn set_sparsity<C>(&mut self, op: &C)
    where
        C: LinearOp<V = Vect, T = f64, M = Mat, C = NalgebraContext>,
    {
        let (rows, cols) = (op.nrows(), op.ncols());
        self.n = if rows == cols { rows } else { 0 };
        self.matrix = Self::arrow_candidate(self.n)
            .then(|| Mat::new_from_sparsity(rows, cols, op.sparsity(), *op.context()));
        // The dense solver is set up only when it is needed (BDF builds a solver in every call).
        self.dense_ready = self.matrix.is_none();
        if self.dense_ready {
            self.dense.set_sparsity(op);
        }
        self.use_arrow = false;
    }

    fn solve_in_place(&self, b: &mut Vect) -> Result<(), LaError> {
        if !self.use_arrow {
            return self.dense.solve_in_place(b);
        }
        self.solve_arrow(b, false)
    }

    fn solve_transpose_in_place(&self, b: &mut Vect) -> Result<(), LaError> {
        if !self.use_arrow {
            return self.dense.solve_transpose_in_place(b);
        }
        self.solve_arrow(b, true)
    }
}

impl SingleJointLu {
    /// Solves with the block factors (transposed if asked), after checking the length.
    fn solve_arrow(&self, b: &mut Vect, transpose: bool) -> Result<(), LaError> {
        let x = b.inner_mut().as_mut_slice();
        if x.len() != self.n {
            return Err(LinearSolverError::LinearSolverMatrixVectorNotCompatible.into());
        }
        self.arrow.solve(x, transpose);
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::integration::test_numbers;
    use nalgebra::{DMatrix, DVector};

    /// A block arrowhead matrix like I - h γ J of a plant with `muscles` muscles.
    fn arrowhead(muscles: usize, seed: u64) -> DMatrix<f64> {
        let n = 2 + 2 * muscles;
        let mut r = test_numbers(seed);
        let mut a = DMatrix::zeros(n, n);
        let joint = [0, 1];
        for &i in &joint {
            for j in 0..n {
                a[(i, j)] = r() * 50.0;
                a[(j, i)] = r() * 50.0;
            }
        }
        for k in 0..muscles {
            let m = [2 + k, 2 + muscles + k];
            // 1 - h γ ∂v̇/∂v (large), - h γ (dl/dt = v), - h γ ∂v̇/∂l (large).
            a[(m[0], m[0])] = 1.0;
            a[(m[0], m[1])] = -3e-4;
            a[(m[1], m[0])] = 70.0 + 10.0 * r();
            a[(m[1], m[1])] = 4.0 + r();
        }
        a[(0, 0)] += 5.0;
        a[(1, 1)] += 50.0;
        a
    }

    #[test]
    fn block_elimination_agrees_with_dense_lu() {
        for (muscles, seed) in [(4, 1), (10, 2), (50, 3)] {
            let a = arrowhead(muscles, seed);
            let n = a.nrows();
            let mut arrow = Arrow::default();
            arrow.factor(a.as_slice(), n).expect("an arrowhead");
            let b = DVector::from_fn(n, |i, _| (i as f64 * 0.37).sin() + 0.1);
            for transposed in [false, true] {
                let mut x = b.as_slice().to_vec();
                arrow.solve(&mut x, transposed);
                let m = if transposed { a.transpose() } else { a.clone() };
                let residual = &m * DVector::from_vec(x) - &b;
                assert!(
                    residual.amax() < 1e-10 * b.amax(),
                    "muscles {muscles}, transposed {transposed}: residual {}",
                    residual.amax()
                );
            }
        }
    }

    #[test]
    fn the_plants_newton_matrix_is_an_arrowhead() {
        use crate::models::single_joint::{SingleJointParameters, SingleJointPlant};
        let parameters = SingleJointParameters::alternating(6, |i, m| {
            m.path.insertion_distance = 0.04 + 0.003 * i as f64;
        });
        let activations = [0.3, 0.1, 0.5, 0.05, 0.2, 0.4];
        let plant = SingleJointPlant::new(parameters).unwrap();
        let mut x = plant.static_state(1.1, &activations).unwrap();
        x[7] = 0.8; // ω
        let jacobian = plant.jacobian(&x, &activations);
        // The mechanical block (the activations are exact, not BDF states), as diffsol sees it.
        let mechanical = jacobian.view((6, 6), (14, 14)).into_owned();
        for h_gamma in [1e-5, 1e-3, 0.1] {
            let a = DMatrix::identity(14, 14) - mechanical.clone() * h_gamma;
            let mut arrow = Arrow::default();
            arrow.factor(a.as_slice(), 14).expect("the plant's pattern");
            let b = DVector::from_fn(14, |i, _| 1.0 + i as f64);
            let mut x = b.as_slice().to_vec();
            arrow.solve(&mut x, false);
            let residual = &a * DVector::from_vec(x) - &b;
            assert!(residual.amax() < 1e-9 * b.amax(), "h γ = {h_gamma}");
        }
    }

    #[test]
    fn other_patterns_are_refused() {
        let mut a = arrowhead(5, 4);
        let n = a.nrows();
        a[(3, 4)] = 1e-3; // muscle 1's row in muscle 2's column
        assert!(Arrow::default().factor(a.as_slice(), n).is_none());
        let mut singular = arrowhead(5, 5);
        for j in 0..n {
            singular[(2, j)] = 0.0;
            singular[(2 + 5, j)] = 0.0;
        }
        assert!(Arrow::default().factor(singular.as_slice(), n).is_none());
    }
}
