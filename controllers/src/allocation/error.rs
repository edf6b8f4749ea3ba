//! Why an allocation could not be computed: every variant names the step, the muscle or
//! actuator, and the value seen. An unreachable torque is [`AllocationError::Infeasible`] with
//! the residual of the least-violating solution, never a NaN.

use std::fmt;

use super::qp::BoxQpSolution;

/// One of the quadratic programs of the three-step algorithm (section III.B), or the small
/// program of section IV.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum AllocationStep {
    /// Step 1, eq. (3): nominal muscle forces f0 with p = 0.
    NominalForces,
    /// Step 2, eqs. (4)-(5): actuator driving forces p_d for f = f_d.
    ActuatorForces,
    /// Step 3, eq. (6): re-estimated muscle forces with p = p_d.
    ControlledForces,
    /// Section IV: the nearest desired-force ratio in the feasible set of eq. (19).
    NearestFeasibleRatio,
}

impl fmt::Display for AllocationStep {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            AllocationStep::NominalForces => "Step 1 (nominal muscle forces, eq. 3)",
            AllocationStep::ActuatorForces => "Step 2 (actuator driving forces, eq. 5)",
            AllocationStep::ControlledForces => "Step 3 (re-estimated muscle forces, eq. 6)",
            AllocationStep::NearestFeasibleRatio => {
                "section IV (nearest feasible force ratio, eq. 19)"
            }
        })
    }
}

/// Why an allocation failed.
#[derive(Debug, Clone, PartialEq)]
pub enum AllocationError {
    /// A matrix or vector has the wrong size.
    DimensionMismatch {
        /// What was passed (e.g. "moment-arm matrix A (rows = coordinates)").
        what: String,
        expected: usize,
        found: usize,
    },
    /// An entry is NaN, infinite or outside its admissible range.
    InvalidValue {
        /// What the entry is, with the muscle or actuator name (e.g. "alpha of muscle BRA").
        what: String,
        value: f64,
        expected: String,
    },
    /// No point satisfies the equality and the bounds: the requested torque is unreachable.
    /// `least_violating` is the nearest admissible answer ([`super::qp`]): its `x` (N) lies
    /// within the bounds and minimises ||G x - b|| (regularised by `regularisation` times the
    /// cost), its multipliers are those of that least-squares problem; `residual` is its
    /// ||G x - b|| (N m).
    Infeasible {
        step: AllocationStep,
        residual: f64,
        least_violating: Box<BoxQpSolution>,
        /// δ of the least-squares problem min ||G x − b||² + δ Σ w x².
        regularisation: f64,
    },
    /// A solver could not be set up or stopped without an answer (not returned by
    /// [`super::qp::BoxQp::solve`], which always ends in a solution or the nearest admissible
    /// answer; section IV's small program can return it).
    Solver {
        step: AllocationStep,
        status: String,
    },
}

impl fmt::Display for AllocationError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            AllocationError::DimensionMismatch {
                what,
                expected,
                found,
            } => write!(f, "{what}: expected {expected}, found {found}"),
            AllocationError::InvalidValue {
                what,
                value,
                expected,
            } => write!(f, "invalid {what} = {value}: expected {expected}"),
            AllocationError::Infeasible { step, residual, .. } => write!(
                f,
                "{step} is infeasible: the least-violating solution within the force bounds \
                 misses the joint torques by {residual:.6e} N m"
            ),
            AllocationError::Solver { step, status } => {
                write!(f, "{step}: the QP solver stopped with status {status}")
            }
        }
    }
}

impl std::error::Error for AllocationError {}

/// Checks a length.
pub(crate) fn check_len(what: &str, expected: usize, found: usize) -> Result<(), AllocationError> {
    if expected == found {
        Ok(())
    } else {
        Err(AllocationError::DimensionMismatch {
            what: what.into(),
            expected,
            found,
        })
    }
}

/// Checks that every entry of a vector is finite; `name(i)` says what entry i is.
pub(crate) fn check_finite_entries(
    values: &[f64],
    name: impl Fn(usize) -> String,
) -> Result<(), AllocationError> {
    match values.iter().position(|v| !v.is_finite()) {
        None => Ok(()),
        Some(i) => Err(AllocationError::InvalidValue {
            what: name(i),
            value: values[i],
            expected: "a finite number".into(),
        }),
    }
}
