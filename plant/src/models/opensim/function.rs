//! OpenSim's one-argument functions: Constant, LinearFunction, PolynomialFunction, SimmSpline,
//! NaturalCubicSpline, PiecewiseLinearFunction and MultiplierFunction.
//!
//! SimmSpline is the Forsythe-Malcolm-Moler cubic spline that SIMM and OpenSim use: the end
//! conditions match the third derivative of the cubic through the first (last) four points; with
//! three points the end second derivatives are zero; with two points it is the straight line.
//! NaturalCubicSpline has zero second derivatives at both ends. Both, and the piecewise linear
//! function, extrapolate outside the knots along the end slope.
//!
//! [`Function::derivatives`] gives the value with the first and second derivatives, as OpenSim's
//! `calcDerivative` does: inside the knots a spline's polynomial piece differentiated (at the end
//! knots the end piece's), outside them the end slope and a second derivative of 0; a piecewise
//! linear function's slope of the interval its value uses and a second derivative of 0 (its
//! kinks' impulses are left out).

/// A function of one real argument, as OpenSim evaluates it.
#[derive(Debug, Clone, PartialEq)]
pub enum Function {
    /// `value`.
    Constant(f64),
    /// `slope * x + intercept`.
    Linear { slope: f64, intercept: f64 },
    /// Coefficients from the highest power down (OpenSim's order).
    Polynomial(Vec<f64>),
    /// A cubic spline through knots `x`, `y` with per-interval coefficients.
    Spline(CubicSpline),
    /// Linear interpolation between knots, end slopes outside.
    PiecewiseLinear { x: Vec<f64>, y: Vec<f64> },
    /// `scale * inner(x)`.
    Multiplier { scale: f64, inner: Box<Function> },
}

/// Which end conditions a cubic spline uses.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SplineEnds {
    /// SimmSpline: third derivatives from divided differences of the end points.
    Simm,
    /// NaturalCubicSpline: zero second derivatives at the ends.
    Natural,
}

/// y = y_k + b_k d + c_k d^2 + e_k d^3 on [x_k, x_{k+1}], d = x - x_k.
#[derive(Debug, Clone, PartialEq)]
pub struct CubicSpline {
    x: Vec<f64>,
    y: Vec<f64>,
    b: Vec<f64>,
    c: Vec<f64>,
    e: Vec<f64>,
}

const TINY: f64 = 1e-7;
const ROUNDOFF: f64 = 2e-13;

impl CubicSpline {
    /// Fits the spline; `x` strictly increasing with at least two knots (checked by the caller).
    pub fn new(x: Vec<f64>, y: Vec<f64>, ends: SplineEnds) -> Self {
        let n = x.len();
        let mut b = vec![0.0; n];
        let mut c = vec![0.0; n];
        let mut d = vec![0.0; n];
        if n == 2 {
            let slope = (y[1] - y[0]) / (x[1] - x[0]).max(TINY);
            return Self {
                x,
                y,
                b: vec![slope; 2],
                c: vec![0.0; 2],
                e: vec![0.0; 2],
            };
        }
        let nm1 = n - 1;
        let nm2 = n - 2;
        // Tridiagonal system: b diagonal, d off-diagonal, c right-hand side.
        d[0] = (x[1] - x[0]).max(TINY);
        c[1] = (y[1] - y[0]) / d[0];
        for i in 1..nm1 {
            d[i] = (x[i + 1] - x[i]).max(TINY);
            b[i] = 2.0 * (d[i - 1] + d[i]);
            c[i + 1] = (y[i + 1] - y[i]) / d[i];
            c[i] = c[i + 1] - c[i];
        }
        match ends {
            SplineEnds::Simm => {
                b[0] = -d[0];
                b[nm1] = -d[nm2];
                c[0] = 0.0;
                c[nm1] = 0.0;
                if n > 3 {
                    let d31 = (x[3] - x[1]).max(TINY);
                    let d20 = (x[2] - x[0]).max(TINY);
                    let d1 = (x[nm1] - x[n - 3]).max(TINY);
                    let d2 = (x[nm2] - x[n - 4]).max(TINY);
                    let d30 = (x[3] - x[0]).max(TINY);
                    let d3 = (x[nm1] - x[n - 4]).max(TINY);
                    c[0] = c[2] / d31 - c[1] / d20;
                    c[nm1] = c[nm2] / d1 - c[n - 3] / d2;
                    c[0] = c[0] * d[0] * d[0] / d30;
                    c[nm1] = -c[nm1] * d[nm2] * d[nm2] / d3;
                }
                for i in 1..n {
                    let t = d[i - 1] / b[i - 1];
                    b[i] -= t * d[i - 1];
                    c[i] -= t * c[i - 1];
                }
                c[nm1] /= b[nm1];
                for i in (0..nm1).rev() {
                    c[i] = (c[i] - d[i] * c[i + 1]) / b[i];
                }
            }
            SplineEnds::Natural => {
                // Zero second derivative at both ends: solve for the interior sigmas only.
                c[0] = 0.0;
                c[nm1] = 0.0;
                let mut diag: Vec<f64> = (0..n).map(|i| b[i]).collect();
                let mut rhs: Vec<f64> = c.clone();
                for i in 2..nm1 {
                    let t = d[i - 1] / diag[i - 1];
                    diag[i] -= t * d[i - 1];
                    rhs[i] -= t * rhs[i - 1];
                }
                let mut sigma = vec![0.0; n];
                for i in (1..nm1).rev() {
                    let next = if i + 1 < nm1 { sigma[i + 1] } else { 0.0 };
                    sigma[i] = (rhs[i] - d[i] * next) / diag[i];
                }
                c = sigma;
            }
        }
        // Polynomial coefficients (c holds sigma = y''/6 here).
        let mut e = vec![0.0; n];
        b[nm1] = (y[nm1] - y[nm2]) / d[nm2] + d[nm2] * (c[nm2] + 2.0 * c[nm1]);
        for i in 0..nm1 {
            b[i] = (y[i + 1] - y[i]) / d[i] - d[i] * (c[i + 1] + 2.0 * c[i]);
            e[i] = (c[i + 1] - c[i]) / d[i];
            c[i] *= 3.0;
        }
        c[nm1] *= 3.0;
        e[nm1] = e[nm2];
        Self { x, y, b, c, e }
    }

    /// The spline's value at `t` (end slopes outside the knots).
    pub fn value(&self, t: f64) -> f64 {
        let n = self.x.len();
        if t < self.x[0] {
            return self.y[0] + (t - self.x[0]) * self.b[0];
        }
        if t > self.x[n - 1] {
            return self.y[n - 1] + (t - self.x[n - 1]) * self.b[n - 1];
        }
        if (t - self.x[0]).abs() <= ROUNDOFF {
            return self.y[0];
        }
        if (t - self.x[n - 1]).abs() <= ROUNDOFF {
            return self.y[n - 1];
        }
        let k = interval(&self.x, t);
        let dx = t - self.x[k];
        self.y[k] + dx * (self.b[k] + dx * (self.c[k] + dx * self.e[k]))
    }

    /// [value, first derivative, second derivative] at `t`; the value is [`Self::value`]'s.
    pub fn derivatives(&self, t: f64) -> [f64; 3] {
        let n = self.x.len();
        if t < self.x[0] {
            return [self.value(t), self.b[0], 0.0];
        }
        if t > self.x[n - 1] {
            return [self.value(t), self.b[n - 1], 0.0];
        }
        if (t - self.x[0]).abs() <= ROUNDOFF {
            return [self.y[0], self.b[0], 2.0 * self.c[0]];
        }
        if (t - self.x[n - 1]).abs() <= ROUNDOFF {
            return [self.y[n - 1], self.b[n - 1], 2.0 * self.c[n - 1]];
        }
        let k = interval(&self.x, t);
        let dx = t - self.x[k];
        let (b, c, e) = (self.b[k], self.c[k], self.e[k]);
        [
            self.y[k] + dx * (b + dx * (c + dx * e)),
            b + dx * (2.0 * c + 3.0 * dx * e),
            2.0 * c + 6.0 * dx * e,
        ]
    }
}

/// Index k with x[k] <= t <= x[k+1] (t inside the knot range).
fn interval(x: &[f64], t: f64) -> usize {
    let n = x.len();
    if n < 3 {
        return 0;
    }
    let (mut lo, mut hi) = (0usize, n);
    loop {
        let k = (lo + hi) / 2;
        if t < x[k] {
            hi = k;
        } else if k + 1 < n && t > x[k + 1] {
            lo = k;
        } else {
            return k.min(n - 2);
        }
    }
}

impl Function {
    /// The function's value at `t`.
    pub fn value(&self, t: f64) -> f64 {
        match self {
            Function::Constant(v) => *v,
            Function::Linear { slope, intercept } => slope * t + intercept,
            Function::Polynomial(coefficients) => {
                coefficients.iter().fold(0.0, |acc, c| acc * t + c)
            }
            Function::Spline(spline) => spline.value(t),
            Function::PiecewiseLinear { x, y } => {
                let n = x.len();
                if n == 1 {
                    return y[0];
                }
                let slope = |k: usize| (y[k + 1] - y[k]) / (x[k + 1] - x[k]);
                if t < x[0] {
                    return y[0] + (t - x[0]) * slope(0);
                }
                if t > x[n - 1] {
                    return y[n - 1] + (t - x[n - 1]) * slope(n - 2);
                }
                let k = interval(x, t);
                y[k] + (t - x[k]) * slope(k)
            }
            Function::Multiplier { scale, inner } => scale * inner.value(t),
        }
    }

    /// [value, first derivative, second derivative] at `t` (see the module doc at knots and
    /// outside them); the value is bit-identical to [`Self::value`]'s.
    pub fn derivatives(&self, t: f64) -> [f64; 3] {
        match self {
            Function::Constant(v) => [*v, 0.0, 0.0],
            Function::Linear { slope, intercept } => [slope * t + intercept, *slope, 0.0],
            Function::Polynomial(coefficients) => {
                // Horner's scheme for p, p' and p'' together.
                let (mut p, mut d1, mut d2) = (0.0, 0.0, 0.0);
                for c in coefficients {
                    d2 = d2 * t + 2.0 * d1;
                    d1 = d1 * t + p;
                    p = p * t + c;
                }
                [p, d1, d2]
            }
            Function::Spline(spline) => spline.derivatives(t),
            Function::PiecewiseLinear { x, y } => {
                let n = x.len();
                if n == 1 {
                    return [y[0], 0.0, 0.0];
                }
                let slope = |k: usize| (y[k + 1] - y[k]) / (x[k + 1] - x[k]);
                let k = if t < x[0] {
                    0
                } else if t > x[n - 1] {
                    n - 2
                } else {
                    interval(x, t)
                };
                [self.value(t), slope(k), 0.0]
            }
            Function::Multiplier { scale, inner } => {
                let [v, d1, d2] = inner.derivatives(t);
                [scale * v, scale * d1, scale * d2]
            }
        }
    }

    /// The first derivative at `t`.
    pub fn derivative(&self, t: f64) -> f64 {
        self.derivatives(t)[1]
    }

    /// The second derivative at `t` (0 for a piecewise linear function).
    pub fn second_derivative(&self, t: f64) -> f64 {
        self.derivatives(t)[2]
    }

    /// True when the value does not depend on the argument.
    pub fn is_constant(&self) -> bool {
        match self {
            Function::Constant(_) => true,
            Function::Linear { slope, .. } => *slope == 0.0,
            Function::Polynomial(c) => c.len() <= 1,
            Function::Multiplier { scale, inner } => *scale == 0.0 || inner.is_constant(),
            _ => false,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn splines_interpolate_their_knots_and_extrapolate_linearly() {
        let x = vec![0.0, 0.5, 1.2, 2.0, 3.0];
        let y = vec![0.0, 0.3, 0.2, 0.9, 1.0];
        for ends in [SplineEnds::Simm, SplineEnds::Natural] {
            let s = CubicSpline::new(x.clone(), y.clone(), ends);
            for (xi, yi) in x.iter().zip(&y) {
                assert!((s.value(*xi) - yi).abs() < 1e-12);
            }
            let slope = (s.value(3.0) - s.value(3.0 - 1e-7)) / 1e-7;
            assert!((s.value(3.5) - (1.0 + 0.5 * slope)).abs() < 1e-5);
        }
    }

    #[test]
    fn simm_spline_reproduces_a_cubic() {
        let x: Vec<f64> = vec![0.0, 0.4, 1.0, 1.7, 2.5];
        let f = |t: f64| 1.0 - 2.0 * t + 0.5 * t * t - 0.3 * t * t * t;
        let s = CubicSpline::new(
            x.clone(),
            x.iter().map(|&t| f(t)).collect(),
            SplineEnds::Simm,
        );
        for t in [0.1, 0.77, 1.3, 2.2] {
            assert!((s.value(t) - f(t)).abs() < 1e-10, "{t}");
        }
    }

    /// One function of every kind, with knots at 0.0, 0.5, 1.2, 2.0, 3.0 where it has them.
    fn every_kind() -> Vec<(&'static str, Function)> {
        let x = vec![0.0, 0.5, 1.2, 2.0, 3.0];
        let y = vec![0.0, 0.3, 0.2, 0.9, 1.0];
        vec![
            ("constant", Function::Constant(0.7)),
            (
                "linear",
                Function::Linear {
                    slope: -1.3,
                    intercept: 0.2,
                },
            ),
            (
                "polynomial",
                Function::Polynomial(vec![0.4, -1.0, 0.5, 2.0, -0.3]),
            ),
            (
                "simm spline",
                Function::Spline(CubicSpline::new(x.clone(), y.clone(), SplineEnds::Simm)),
            ),
            (
                "simm spline of 3 knots",
                Function::Spline(CubicSpline::new(
                    vec![-0.174533, 0.0, 0.436332],
                    vec![-0.261799, 0.0, 0.436332],
                    SplineEnds::Simm,
                )),
            ),
            (
                "simm spline of 2 knots",
                Function::Spline(CubicSpline::new(
                    vec![-1.6, 1.6],
                    vec![-0.8, 0.8],
                    SplineEnds::Simm,
                )),
            ),
            (
                "natural spline",
                Function::Spline(CubicSpline::new(x.clone(), y.clone(), SplineEnds::Natural)),
            ),
            (
                "piecewise linear",
                Function::PiecewiseLinear {
                    x: x.clone(),
                    y: y.clone(),
                },
            ),
            (
                "multiplier",
                Function::Multiplier {
                    scale: -2.5,
                    inner: Box::new(Function::Spline(CubicSpline::new(x, y, SplineEnds::Simm))),
                },
            ),
        ]
    }

    #[test]
    fn derivatives_match_central_differences() {
        // Off the knots (where a piecewise linear function has no derivative), inside, and
        // outside the knot range on both sides.
        let points = [-0.7, 0.13, 0.31, 0.77, 1.5, 1.99, 2.4, 2.93, 3.6];
        let h = 1e-5;
        for (name, f) in every_kind() {
            for &t in &points {
                let [v, d1, d2] = f.derivatives(t);
                assert_eq!(v.to_bits(), f.value(t).to_bits(), "{name} at {t}");
                let fd1 = (f.value(t + h) - f.value(t - h)) / (2.0 * h);
                let fd2 = (f.derivative(t + h) - f.derivative(t - h)) / (2.0 * h);
                assert!(
                    (d1 - fd1).abs() < 1e-8 * (1.0 + d1.abs()),
                    "{name}' at {t}: {d1} {fd1}"
                );
                assert!(
                    (d2 - fd2).abs() < 1e-6 * (1.0 + d2.abs()),
                    "{name}'' at {t}: {d2} {fd2}"
                );
                assert_eq!(f.second_derivative(t), d2);
            }
        }
    }

    #[test]
    fn derivatives_at_and_beyond_the_end_knots() {
        let s = CubicSpline::new(
            vec![0.0, 0.5, 1.2, 2.0, 3.0],
            vec![0.0, 0.3, 0.2, 0.9, 1.0],
            SplineEnds::Simm,
        );
        for (knot, outside) in [(0.0, -0.5), (3.0, 3.5)] {
            let [v, d1, d2] = s.derivatives(knot);
            assert_eq!(v, s.value(knot));
            // Continuous first derivative into the extrapolation; its second derivative is 0.
            let [_, d1_out, d2_out] = s.derivatives(outside);
            assert!((d1 - d1_out).abs() < 1e-12);
            assert_eq!(d2_out, 0.0);
            // The end piece's curvature at the knot itself, as OpenSim's calcDerivative.
            let inside = if knot == 0.0 { 1e-7 } else { 3.0 - 1e-7 };
            assert!((d2 - s.derivatives(inside)[2]).abs() < 1e-5, "{d2}");
        }
        let plf = Function::PiecewiseLinear {
            x: vec![0.0, 1.0, 3.0],
            y: vec![0.0, 2.0, 1.0],
        };
        assert_eq!(plf.derivatives(0.5), [1.0, 2.0, 0.0]);
        assert_eq!(plf.derivatives(2.0), [1.5, -0.5, 0.0]);
        assert_eq!(plf.derivatives(-1.0)[1], 2.0);
        assert_eq!(plf.derivatives(4.0)[1], -0.5);
    }

    #[test]
    fn natural_spline_has_zero_end_curvature() {
        let s = CubicSpline::new(
            vec![0.0, 1.0, 2.0, 3.0],
            vec![0.0, 1.0, 0.0, 1.0],
            SplineEnds::Natural,
        );
        let h = 1e-4;
        let curvature = (s.value(2.0 * h) - 2.0 * s.value(h) + s.value(0.0)) / (h * h);
        assert!(curvature.abs() < 1e-2, "{curvature}");
    }
}
