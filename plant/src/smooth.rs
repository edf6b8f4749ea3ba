//! Smooth (C∞) replacements of `max(x, 0)` and of the unit step, used where the paper's model
//! needs a one-sided law but the implicit integrators' Newton iterations need continuous
//! Jacobians.
//!
//! ```text
//! softplus(x) = ln(1 + exp(x))      d softplus/dx = sigmoid(x) = 1 / (1 + exp(-x))
//! ```

/// `ln(1 + e)` for `0 <= e <= 1`. Far from the switch `e` is tiny, and there the series
/// e (1 - e (1/2 - e (1/3 - e/4))) is exact to e⁴/5 < 2e-21 relative, below rounding, and
/// several times cheaper than `ln_1p`.
fn ln_1p_of_small(e: f64) -> f64 {
    if e < 1e-5 {
        e * (1.0 - e * (0.5 - e * (1.0 / 3.0 - 0.25 * e)))
    } else {
        e.ln_1p()
    }
}

/// `ln(1 + exp(x))`, evaluated without overflow for large `|x|`.
pub fn softplus(x: f64) -> f64 {
    x.max(0.0) + ln_1p_of_small((-x.abs()).exp())
}

/// (softplus(x), sigmoid(x)) from one exponential, bit-identical to the two functions.
pub fn softplus_and_sigmoid(x: f64) -> (f64, f64) {
    let e = (-x.abs()).exp();
    let sigmoid = if x >= 0.0 {
        1.0 / (1.0 + e)
    } else {
        e / (1.0 + e)
    };
    (x.max(0.0) + ln_1p_of_small(e), sigmoid)
}

/// `1 / (1 + exp(-x))`, evaluated without overflow for large `|x|`.
pub fn sigmoid(x: f64) -> f64 {
    if x >= 0.0 {
        1.0 / (1.0 + (-x).exp())
    } else {
        let e = x.exp();
        e / (1.0 + e)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn softplus_is_stable_and_its_derivative_is_sigmoid() {
        assert_eq!(softplus(800.0), 800.0);
        assert!(softplus(-800.0) >= 0.0 && softplus(-800.0) < 1e-300);
        assert!((softplus(0.0) - 2f64.ln()).abs() < 1e-15);
        for x in [-3.0, -0.2, 0.0, 0.7, 5.0] {
            let e = 1e-6;
            let fd = (softplus(x + e) - softplus(x - e)) / (2.0 * e);
            assert!((fd - sigmoid(x)).abs() < 1e-9, "x = {x}");
        }
        for x in [-800.0, -3.0, -0.2, 0.0, 0.7, 5.0, 800.0] {
            let (sp, sg) = softplus_and_sigmoid(x);
            assert_eq!(
                (sp.to_bits(), sg.to_bits()),
                (softplus(x).to_bits(), sigmoid(x).to_bits())
            );
        }
        // The series branch agrees with ln_1p to rounding.
        for e in [1e-30, 1e-12, 3e-8, 9.99e-6] {
            let (series, exact) = (ln_1p_of_small(e), f64::ln_1p(e));
            assert!((series - exact).abs() <= f64::EPSILON * exact, "e = {e}");
        }
        assert_eq!(sigmoid(-1000.0), 0.0);
        assert_eq!(sigmoid(1000.0), 1.0);
    }
}
