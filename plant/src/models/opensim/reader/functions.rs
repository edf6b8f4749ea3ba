//! OpenSim function elements (`Constant`, `LinearFunction`, `PolynomialFunction`, `SimmSpline`,
//! `NaturalCubicSpline`, `PiecewiseLinearFunction`, `MultiplierFunction`) as [`Function`]s.

use super::dom::Element;
use super::{OsimError, Reader};
use crate::models::opensim::function::{CubicSpline, Function, SplineEnds};

impl Reader<'_> {
    /// A function element (the child of a property element such as `<x_location>`).
    pub(super) fn function(&self, e: &Element) -> Result<Function, OsimError> {
        let knots = |reader: &Self| -> Result<(Vec<f64>, Vec<f64>), OsimError> {
            let x = reader.numbers(e, "x")?;
            let y = reader.numbers(e, "y")?;
            if x.len() != y.len() || x.is_empty() {
                return Err(
                    reader.invalid(e, format!("{} x values, {} y values", x.len(), y.len()))
                );
            }
            if x.windows(2).any(|w| w[1] <= w[0]) {
                return Err(reader.invalid(e, "x values are not increasing"));
            }
            Ok((x, y))
        };
        Ok(match e.tag.as_str() {
            "Constant" => Function::Constant(self.number(e, "value")?),
            "LinearFunction" => {
                let c = self.numbers(e, "coefficients")?;
                if c.len() != 2 {
                    return Err(self.invalid(e, "LinearFunction needs 2 coefficients"));
                }
                Function::Linear {
                    slope: c[0],
                    intercept: c[1],
                }
            }
            "PolynomialFunction" => Function::Polynomial(self.numbers(e, "coefficients")?),
            "SimmSpline" | "NaturalCubicSpline" => {
                let (x, y) = knots(self)?;
                if x.len() < 2 {
                    return Err(self.invalid(e, "a spline needs at least 2 knots"));
                }
                let ends = if e.tag == "SimmSpline" {
                    SplineEnds::Simm
                } else {
                    SplineEnds::Natural
                };
                Function::Spline(CubicSpline::new(x, y, ends))
            }
            "PiecewiseLinearFunction" => {
                let (x, y) = knots(self)?;
                Function::PiecewiseLinear { x, y }
            }
            "MultiplierFunction" => {
                let scale = self.number_or(e, "scale", 1.0)?;
                let inner = e
                    .child("function")
                    .and_then(|f| f.children.first())
                    .or_else(|| e.children.iter().find(|c| c.tag != "scale"))
                    .ok_or_else(|| self.invalid(e, "MultiplierFunction without a function"))?;
                Function::Multiplier {
                    scale,
                    inner: Box::new(self.function(inner)?),
                }
            }
            other => return Err(self.invalid(e, format!("function type {other} is not supported"))),
        })
    }

    /// The function held in property element `e` (its only child).
    pub(super) fn function_in(&self, e: &Element) -> Result<Function, OsimError> {
        let inner = e
            .children
            .first()
            .ok_or_else(|| self.invalid(e, "no function given"))?;
        self.function(inner)
    }
}
