//! Partial pole placement for a single-input linear system, and the paper's pole rule.
//!
//! The paper's rule (section 2.3) keeps every open-loop pole that is real and stable, moves a
//! pole with a nonnegative real part to about -5 on the real axis and projects a stable complex
//! pole onto the real axis (drops its imaginary part). [`PoleRule::slowest_pole`] optionally
//! also moves poles slower than a floor to it (see [`crate::servo`] for why the servo needs it). Only a few modes move, so the gain is
//! computed on those modes alone (partial, or modal, pole placement), which stays well
//! conditioned although the elbow's poles span five decades (tendons near -10⁴ 1/s):
//!
//! ```text
//! W A = Λ W        W (m × n): a real basis of the left invariant subspace of the moved modes
//! k_m = Ackermann(Λ, W b, desired poles)          K = k_m W
//! ```
//!
//! W (A - b K) = (Λ - W b k_m) W, so the moved modes get the desired poles; for a kept mode with
//! right eigenvector v, W v = 0, so (A - b K) v = λ v and that pole stays where it was. The
//! left eigenvectors come from inverse iteration in complex arithmetic.

use nalgebra::{Complex, DMatrix, DVector, Schur};

use crate::error::ControllerError;

/// The eigenvalues of `a`, or an error when they cannot be computed. nalgebra's
/// `complex_eigenvalues` iterates its Schur decomposition without a bound: on a matrix with a
/// NaN or an infinity (a linearisation at parameters far outside the model's numerical range)
/// it never returns. Here the iterations are capped.
pub(crate) fn eigenvalues(a: &DMatrix<f64>) -> Result<Vec<Complex<f64>>, ControllerError> {
    if !a.iter().all(|x| x.is_finite()) {
        return Err(ControllerError::Design {
            message: "the linearised model has a non-finite entry (parameters outside the \
                      model's numerical range)"
                .into(),
        });
    }
    let max_iterations = 1000 * a.nrows().max(1);
    Schur::try_new(a.clone(), f64::EPSILON, max_iterations)
        .map(|schur| schur.complex_eigenvalues().iter().copied().collect())
        .filter(|e: &Vec<Complex<f64>>| e.iter().all(|p| p.re.is_finite() && p.im.is_finite()))
        .ok_or_else(|| ControllerError::Design {
            message: format!(
                "the eigenvalues of the linearised model did not converge in {max_iterations} Schur iterations"
            ),
        })
}

/// The pole rule of section 2.3, with an optional floor on the slowest closed-loop pole.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PoleRule {
    /// Where poles with Re p ≥ 0 go [1/s] (the paper: about -5).
    pub unstable_pole: f64,
    /// If set, every pole the rule leaves slower than this (Re p > slowest_pole, e.g. a
    /// projected lightly damped pair) is moved to it as well [1/s]. `None` is the paper's rule
    /// unchanged.
    pub slowest_pole: Option<f64>,
}

impl PoleRule {
    /// The paper's rule with unstable poles sent to `unstable_pole` and nothing else added.
    pub fn paper(unstable_pole: f64) -> Self {
        Self {
            unstable_pole,
            slowest_pole: None,
        }
    }

    fn validate(&self) -> Result<(), ControllerError> {
        for (name, value) in [
            ("unstable_pole", Some(self.unstable_pole)),
            ("slowest_pole", self.slowest_pole),
        ] {
            if let Some(v) = value {
                if !(v.is_finite() && v < 0.0) {
                    return Err(ControllerError::InvalidParameter {
                        name: name.into(),
                        value: v,
                        expected: "a negative real pole [1/s]".into(),
                    });
                }
            }
        }
        Ok(())
    }

    /// The closed-loop pole for open-loop pole `p`, or `None` to keep it. `zero_tolerance` is
    /// the distance from the imaginary axis below which a real part counts as zero (a
    /// structural zero pole, like the integrator's, is computed as ±round-off).
    pub fn target(&self, p: Complex<f64>, zero_tolerance: f64) -> Option<f64> {
        let projected = if p.re >= -zero_tolerance {
            Some(self.unstable_pole)
        } else if p.im != 0.0 {
            Some(p.re)
        } else {
            None
        };
        match (projected, self.slowest_pole) {
            (Some(t), Some(floor)) => Some(t.min(floor)),
            (None, Some(floor)) if p.re > floor => Some(floor),
            (t, _) => t,
        }
    }
}

/// The open-loop poles of `a`, the poles the rule assigns and the state-feedback gain.
#[derive(Debug, Clone, PartialEq)]
pub struct PolePlacement {
    /// Eigenvalues of A.
    pub open_loop_poles: Vec<Complex<f64>>,
    /// Eigenvalues of A - b K as designed: the kept poles and the moved ones.
    pub closed_loop_poles: Vec<f64>,
    /// K (1 × n), u = -K x.
    pub gain: DVector<f64>,
}

/// A left eigenvector of `a` for the eigenvalue `lambda`, by inverse iteration.
fn left_eigenvector(a: &DMatrix<f64>, lambda: Complex<f64>) -> DVector<Complex<f64>> {
    let n = a.nrows();
    let scale = a.amax().max(1.0);
    let shift = lambda + Complex::new(1e-10 * scale, 1e-10 * scale);
    let mut m: DMatrix<Complex<f64>> = a.transpose().map(|v| Complex::new(v, 0.0));
    for i in 0..n {
        m[(i, i)] -= shift;
    }
    let lu = m.lu();
    let mut w = DVector::from_fn(n, |i, _| Complex::new(1.0 + 0.1 * i as f64, 0.0));
    for _ in 0..4 {
        if let Some(next) = lu.solve(&w) {
            let norm = next.norm();
            if norm.is_finite() && norm > 0.0 {
                w = next.unscale(norm);
            }
        }
    }
    // Fix the phase so that the largest entry is real (then a real eigenvalue gives a real w).
    let (imax, _) =
        w.iter().enumerate().fold(
            (0, 0.0),
            |(i, m), (j, v)| if v.norm() > m { (j, v.norm()) } else { (i, m) },
        );
    let phase = w[imax] / w[imax].norm();
    w.map(|v| v / phase)
}

/// Ackermann's formula for a single-input system of small dimension: the k with
/// eig(A - b k) = `poles`.
fn ackermann(
    a: &DMatrix<f64>,
    b: &DVector<f64>,
    poles: &[f64],
) -> Result<DVector<f64>, ControllerError> {
    let m = a.nrows();
    let mut controllability = DMatrix::<f64>::zeros(m, m);
    let mut column = b.clone();
    for j in 0..m {
        controllability.set_column(j, &column);
        column = a * &column;
    }
    // φ(A) = Π (A - p_i I).
    let mut phi = DMatrix::<f64>::identity(m, m);
    for &p in poles {
        phi = &phi * (a - DMatrix::<f64>::identity(m, m) * p);
    }
    let inverse = controllability
        .clone()
        .try_inverse()
        .ok_or_else(|| ControllerError::Design {
            message: "the moved modes are not controllable from this input".into(),
        })?;
    let mut last = DVector::<f64>::zeros(m);
    last[m - 1] = 1.0;
    let k = (last.transpose() * inverse * phi).transpose();
    if k.iter().all(|v| v.is_finite()) {
        Ok(k)
    } else {
        Err(ControllerError::Design {
            message: "the pole-placement gain is not finite".into(),
        })
    }
}

/// Places the poles of (A, b) by `rule`; see the module docs.
pub fn place_by_rule(
    a: &DMatrix<f64>,
    b: &DVector<f64>,
    rule: &PoleRule,
) -> Result<PolePlacement, ControllerError> {
    rule.validate()?;
    let n = a.nrows();
    let zero_tolerance = 1e-9 * a.amax().max(1.0);
    let open_loop_poles = eigenvalues(a)?;
    let mut rows: Vec<DVector<f64>> = Vec::new();
    let mut targets: Vec<f64> = Vec::new();
    let mut closed_loop_poles = Vec::new();
    for &p in &open_loop_poles {
        match rule.target(p, zero_tolerance) {
            None => closed_loop_poles.push(p.re),
            Some(target) => {
                closed_loop_poles.push(target);
                if p.im < 0.0 {
                    // Its conjugate (im > 0) contributes both real basis rows.
                    targets.push(target);
                    continue;
                }
                let w = left_eigenvector(a, p);
                rows.push(w.map(|v| v.re));
                if p.im > 0.0 {
                    rows.push(w.map(|v| v.im));
                }
                targets.push(target);
            }
        }
    }
    if rows.is_empty() {
        return Ok(PolePlacement {
            open_loop_poles,
            closed_loop_poles,
            gain: DVector::zeros(n),
        });
    }
    let m = rows.len();
    let w = DMatrix::from_fn(m, n, |i, j| rows[i][j]);
    let gram = (&w * w.transpose())
        .try_inverse()
        .ok_or_else(|| ControllerError::Design {
            message: "the moved modes' left eigenvectors are linearly dependent".into(),
        })?;
    let reduced = &w * a * w.transpose() * gram;
    let reduced_input = &w * b;
    debug_assert_eq!(targets.len(), m);
    let k_m = ackermann(&reduced, &reduced_input, &targets)?;
    let gain = (k_m.transpose() * &w).transpose();
    Ok(PolePlacement {
        open_loop_poles,
        closed_loop_poles,
        gain,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sorted_real(mut v: Vec<Complex<f64>>) -> Vec<(f64, f64)> {
        v.sort_by(|x, y| {
            x.re.partial_cmp(&y.re)
                .unwrap()
                .then(x.im.partial_cmp(&y.im).unwrap())
        });
        v.into_iter().map(|c| (c.re, c.im)).collect()
    }

    #[test]
    fn rule_moves_unstable_and_complex_poles_and_keeps_the_rest() {
        // Poles: 2 (unstable), -1 ± 3i (complex), -1000 (fast, kept), 0 (integrator).
        let a = DMatrix::from_row_slice(
            5,
            5,
            &[
                2.0, 1.0, 0.0, 0.0, 0.0, //
                0.0, -1.0, 3.0, 0.0, 0.0, //
                0.0, -3.0, -1.0, 1.0, 0.0, //
                0.0, 0.0, 0.0, -1000.0, 0.0, //
                -1.0, 0.0, 0.0, 0.0, 0.0,
            ],
        );
        let b = DVector::from_vec(vec![0.0, 0.0, 0.0, 500.0, 0.0]);
        let design = place_by_rule(&a, &b, &PoleRule::paper(-5.0)).unwrap();
        assert_eq!(design.closed_loop_poles.len(), 5);
        let closed = &a - &b * design.gain.transpose();
        let got = sorted_real(closed.complex_eigenvalues().iter().copied().collect());
        let want = [-1000.0, -5.0, -5.0, -1.0, -1.0];
        for (g, w) in got.iter().zip(want) {
            // Repeated poles split by about sqrt(round-off) relative to the matrix scale.
            assert!((g.0 - w).abs() < 1e-3 && g.1.abs() < 1e-3, "{got:?}");
        }
    }

    #[test]
    fn a_model_with_a_nan_or_an_infinity_is_refused_not_iterated_forever() {
        // nalgebra's complex_eigenvalues never returns on such a matrix (found by make fuzz).
        let b = DVector::from_element(2, 1.0);
        for bad in [f64::NAN, f64::INFINITY] {
            let a = DMatrix::from_row_slice(2, 2, &[0.0, 1.0, bad, -1.0]);
            let e = place_by_rule(&a, &b, &PoleRule::paper(-5.0)).unwrap_err();
            assert!(e.to_string().contains("non-finite entry"), "{e}");
        }
    }

    #[test]
    fn refuses_a_nonnegative_target() {
        let a = DMatrix::<f64>::identity(2, 2);
        let b = DVector::from_vec(vec![1.0, 1.0]);
        assert!(place_by_rule(&a, &b, &PoleRule::paper(0.0)).is_err());
    }
}

#[cfg(test)]
mod rule_tests {
    use super::*;

    #[test]
    fn floor_moves_slow_poles_and_zero_counts_as_unstable() {
        let rule = PoleRule {
            unstable_pole: -5.0,
            slowest_pole: Some(-2.0),
        };
        assert_eq!(rule.target(Complex::new(-1e-12, 0.0), 1e-9), Some(-5.0));
        assert_eq!(rule.target(Complex::new(-0.5, 1.0), 1e-9), Some(-2.0));
        assert_eq!(rule.target(Complex::new(-3.0, 1.0), 1e-9), Some(-3.0));
        assert_eq!(rule.target(Complex::new(-0.5, 0.0), 1e-9), Some(-2.0));
        assert_eq!(rule.target(Complex::new(-40.0, 0.0), 1e-9), None);
        assert_eq!(
            PoleRule::paper(-5.0).target(Complex::new(-0.5, 0.0), 1e-9),
            None
        );
    }
}
