//! The curves of [`MillardMuscle`](super::MillardMuscle): quintic Bézier
//! `SmoothSegmentedFunction`s.
//!
//! Each curve is a chain of quintic Bézier "corners" (`calcQuinticBezierCornerControlPoints`:
//! between two points with given slopes, control points at the fraction c = 0.1 + 0.8 curviness
//! towards the tangents' intersection) and continues linearly outside [x0, x1] with the end
//! slopes. y(x) is evaluated by solving x(u) = x for u by Newton's method to
//! |x(u) - x| ≤ 100 ε (`SegmentedQuinticBezierToolkit::calcU`; OpenSim starts it from a spline of
//! u(x), this module from the cubic Hermite interpolant of a table of u(x) and du/dx at 65
//! points evenly spaced in x per segment, so that one Newton step usually meets the tolerance;
//! the two u differ by at most that tolerance over dx/du), then y = y(u),
//! dy/dx = (dy/du)/(dx/du), exact derivatives of the curve as evaluated. Newton's iterations
//! evaluate x(u) by Horner's rule on its power-basis coefficients (equal to OpenSim's Bernstein
//! form to round-off); y(u), dy/du and dx/du are OpenSim's Bernstein expressions (exact at the
//! ends, and free of the power basis's cancellation where dx/du is small).
//!
//! - f_L, active force-length (`createFiberActiveForceLengthCurve`): five corners through
//!   l̃_min, the shallow-ascending transition, 1 and l̃_max, minimum value y_low. The damped
//!   model forces y_low = 0, the undamped one y_low ≥ 0.1 (`Millard::extendFinalizeFromProperties`).
//! - f_V, force-velocity (`createFiberForceVelocityCurve`): four corners through (-1, 0),
//!   (-0.9, ·), (0, 1), (0.9, ·), (1, F_ecc,max). The damped model sets the slopes at ±v_max to 0
//!   when they are positive; the undamped one raises them to half the slopes near v_max.
//!   f_V⁻¹ (`createFiberForceVelocityInverseCurve`) is the same control points with x and y swapped,
//!   with end slopes half the near ones.
//! - f_PE, fibre force-length (`createFiberForceLengthCurve`): two corners from 1 + ε_0 (zero
//!   force, zero slope) to 1 + ε_iso (force 1, slope k_iso); when the file leaves the optional
//!   stiffnesses and curviness empty, k_iso = 2/(ε_iso - ε_0), k_low = 0.2, curviness 0.75.
//! - f_T, tendon force-length (`createTendonForceLengthCurve`): two corners from (1, 0) to the
//!   toe end; when the optional properties are empty, k_iso = 1.375/ε_iso, F_toe = 2/3,
//!   curviness 0.5.

// The shape checks are written `!(x >= bound)` so that NaN fails them, as OpenSim's do.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

use super::EPS;
use crate::muscle::opensim_muscle::{clamp, significant_real};

/// `UTOL` and `MAXITER` of SmoothSegmentedFunction.cpp.
const UTOL: f64 = f64::EPSILON * 1e2;
const UMAXITER: usize = 20;
/// Intervals of a curve segment's table of u(x), the start of the u(x) solve.
const U_TABLE: usize = 64;

/// A segment's u(x) at U_TABLE + 1 points evenly spaced in x, with du/dx there: the cubic
/// Hermite interpolant of these starts Newton's method on x(u) = x within about 1e-9 of the
/// root, so that one step usually meets the tolerance.
#[derive(Debug, Clone, PartialEq)]
struct UTable {
    x_start: f64,
    /// U_TABLE / (x(1) - x(0)).
    scale: f64,
    /// The spacing in x, 1 / scale.
    spacing: f64,
    /// (u, du/dx) at each point (du/dx NaN where x(u) is flat).
    nodes: Vec<[f64; 2]>,
}

impl UTable {
    fn new(powers: &[f64; 6]) -> Self {
        let (x_start, x_end) = (horner(0.0, powers).0, horner(1.0, powers).0);
        let spacing = (x_end - x_start) / U_TABLE as f64;
        let nodes = (0..=U_TABLE)
            .map(|k| {
                let x = if k == U_TABLE {
                    x_end
                } else {
                    x_start + k as f64 * spacing
                };
                // The ends exactly: x(0) and x(1) are the segment's first and last x.
                let u = match k {
                    0 => 0.0,
                    U_TABLE => 1.0,
                    _ => bisect_u(x, powers),
                };
                let slope = horner(u, powers).1;
                [u, if slope > 0.0 { 1.0 / slope } else { f64::NAN }]
            })
            .collect();
        Self {
            x_start,
            scale: 1.0 / spacing,
            spacing,
            nodes,
        }
    }

    /// The start of Newton's method for x(u) = x.
    fn start(&self, x: f64) -> f64 {
        if !(self.spacing > 0.0) {
            // A segment of no width in x (the curves' checks rule it out): its middle.
            return 0.5;
        }
        let t = ((x - self.x_start) * self.scale).clamp(0.0, U_TABLE as f64);
        let k = (t as usize).min(U_TABLE - 1);
        let s = t - k as f64;
        let ([u0, d0], [u1, d1]) = (self.nodes[k], self.nodes[k + 1]);
        let linear = u0 + s * (u1 - u0);
        if !(d0.is_finite() && d1.is_finite()) {
            return linear.clamp(0.0, 1.0);
        }
        // The cubic Hermite basis on [0, 1], the slopes scaled by the spacing.
        let s2 = s * s;
        let s3 = s2 * s;
        let h00 = 2.0 * s3 - 3.0 * s2 + 1.0;
        let h10 = s3 - 2.0 * s2 + s;
        let h01 = -2.0 * s3 + 3.0 * s2;
        let h11 = s3 - s2;
        let u = h00 * u0 + h10 * self.spacing * d0 + h01 * u1 + h11 * self.spacing * d1;
        if u.is_finite() {
            u.clamp(0.0, 1.0)
        } else {
            linear.clamp(0.0, 1.0)
        }
    }
}

/// The u in [0, 1] with x(u) = x for an increasing x(u), by bisection to the last bit.
fn bisect_u(x: f64, powers: &[f64; 6]) -> f64 {
    let (mut lo, mut hi) = (0.0f64, 1.0f64);
    for _ in 0..80 {
        let mid = 0.5 * (lo + hi);
        if mid <= lo || mid >= hi {
            break;
        }
        if horner(mid, powers).0 < x {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    0.5 * (lo + hi)
}

/// The control points of one quintic Bézier corner
/// (`SegmentedQuinticBezierToolkit::calcQuinticBezierCornerControlPoints`).
fn corner(
    x0: f64,
    y0: f64,
    dydx0: f64,
    x1: f64,
    y1: f64,
    dydx1: f64,
    curviness: f64,
) -> Result<([f64; 6], [f64; 6]), String> {
    let root_eps = EPS.sqrt();
    let xc = if (dydx0 - dydx1).abs() > root_eps {
        (y1 - y0 - x1 * dydx1 + x0 * dydx0) / (dydx0 - dydx1)
    } else {
        (x1 + x0) / 2.0
    };
    let yc = (xc - x1) * dydx1 + y1;
    let (xcx0, ycy0, xcx1, ycy1) = (xc - x0, yc - y0, xc - x1, yc - y1);
    let (x0x1, y0y1) = (x1 - x0, y1 - y0);
    let a = xcx0 * xcx0 + ycy0 * ycy0;
    let b = xcx1 * xcx1 + ycy1 * ycy1;
    let c = x0x1 * x0x1 + y0y1 * y0y1;
    if !(c > a && c > b) {
        return Err(format!(
            "the corner from ({x0}, {y0}) slope {dydx0} to ({x1}, {y1}) slope {dydx1} is not \
             C shaped"
        ));
    }
    let x0_mid = x0 + curviness * xcx0;
    let y0_mid = y0 + curviness * ycy0;
    let x1_mid = x1 + curviness * xcx1;
    let y1_mid = y1 + curviness * ycy1;
    Ok((
        [x0, x0_mid, x0_mid, x1_mid, x1_mid, x1],
        [y0, y0_mid, y0_mid, y1_mid, y1_mid, y1],
    ))
}

/// `SmoothSegmentedFunctionFactory::scaleCurviness`.
fn scale_curviness(curviness: f64) -> f64 {
    0.1 + 0.8 * curviness
}

/// `SegmentedQuinticBezierToolkit::calcQuinticBezierCurveDerivU`, orders 0 and 1, in OpenSim's
/// operations.
/// The coefficients c_k of Σ p_i B_i,5(u) = Σ c_k u^k:
/// c_k = C(5, k) Σ_{i ≤ k} (-1)^(k-i) C(k, i) p_i.
fn power_coefficients(p: &[f64; 6]) -> [f64; 6] {
    const BINOMIAL: [[f64; 6]; 6] = [
        [1.0, 0.0, 0.0, 0.0, 0.0, 0.0],
        [1.0, 1.0, 0.0, 0.0, 0.0, 0.0],
        [1.0, 2.0, 1.0, 0.0, 0.0, 0.0],
        [1.0, 3.0, 3.0, 1.0, 0.0, 0.0],
        [1.0, 4.0, 6.0, 4.0, 1.0, 0.0],
        [1.0, 5.0, 10.0, 10.0, 5.0, 1.0],
    ];
    std::array::from_fn(|k| {
        let sum: f64 = (0..=k)
            .map(|i| {
                let sign = if (k - i) % 2 == 0 { 1.0 } else { -1.0 };
                sign * BINOMIAL[k][i] * p[i]
            })
            .sum();
        BINOMIAL[5][k] * sum
    })
}

/// (x(u), dx/du) from power-basis coefficients by Horner's rule.
fn horner(u: f64, c: &[f64; 6]) -> (f64, f64) {
    let (mut value, mut slope) = (c[5], 0.0);
    for &ck in c[..5].iter().rev() {
        slope = slope * u + value;
        value = value * u + ck;
    }
    (value, slope)
}

/// The Bernstein form of a quintic Bézier coordinate (order 0) or its u-derivative (order 1),
/// in OpenSim's operations (`SegmentedQuinticBezierToolkit::calcQuinticBezierCurveVal` and
/// `calcQuinticBezierCurveDerivU`): exact at the ends.
fn bezier(u: f64, p: &[f64; 6], order: usize) -> f64 {
    let [p0, p1, p2, p3, p4, p5] = *p;
    if order == 0 {
        let u5 = 1.0;
        let u4 = u;
        let u3 = u4 * u;
        let u2 = u3 * u;
        let u1 = u2 * u;
        let u0 = u1 * u;
        let t2 = u1 * 0.5e1;
        let t3 = u2 * 0.10e2;
        let t4 = u3 * 0.10e2;
        let t5 = u4 * 0.5e1;
        let t9 = u0 * 0.5e1;
        let t10 = u1 * 0.20e2;
        let t11 = u2 * 0.30e2;
        let t15 = u0 * 0.10e2;
        p0 * (-u0 + t2 - t3 + t4 - t5 + u5 * 0.1e1)
            + p1 * (t9 - t10 + t11 + u3 * (-0.20e2) + t5)
            + p2 * (-t15 + u1 * 0.30e2 - t11 + t4)
            + p3 * (t15 - t10 + t3)
            + p4 * (-t9 + t2)
            + p5 * u0 * 0.1e1
    } else {
        let t1 = u * u;
        let t2 = t1 * t1;
        let t4 = t1 * u;
        let t5 = t4 * 0.20e2;
        let t6 = t1 * 0.30e2;
        let t7 = u * 0.20e2;
        let t10 = t2 * 0.25e2;
        let t11 = t4 * 0.80e2;
        let t12 = t1 * 0.90e2;
        let t16 = t2 * 0.50e2;
        p0 * (t2 * (-0.5e1) + t5 - t6 + t7 - 0.5e1)
            + p1 * (t10 - t11 + t12 + u * (-0.40e2) + 0.5e1)
            + p2 * (-t16 + t4 * 0.120e3 - t12 + t7)
            + p3 * (t16 - t11 + t6)
            + p4 * (-t10 + t5)
            + p5 * t2 * 0.5e1
    }
}

/// A `SmoothSegmentedFunction`: Bézier sections in x and y, linear beyond [x0, x1].
#[derive(Debug, Clone, PartialEq)]
pub(super) struct Curve {
    x: Vec<[f64; 6]>,
    y: Vec<[f64; 6]>,
    /// Per segment, u(x) tabulated: where Newton's method on u starts.
    u_tables: Vec<UTable>,
    /// Per segment, x(u)'s coefficients in powers of u, for Newton's iterations.
    x_powers: Vec<[f64; 6]>,
    x0: f64,
    x1: f64,
    y0: f64,
    y1: f64,
    dydx0: f64,
    dydx1: f64,
}

impl Curve {
    /// y(x) and dy/dx (`SmoothSegmentedFunction::calcValueAndDerivative`).
    pub(super) fn eval(&self, x: f64) -> (f64, f64) {
        self.evaluate::<true>(x)
    }

    /// The x where the curve's segments start and end, in order (tests probe them).
    #[cfg(test)]
    pub(super) fn segment_ends(&self) -> Vec<f64> {
        let mut ends: Vec<f64> = self.x.iter().map(|p| p[0]).collect();
        ends.extend(self.x.last().map(|p| p[5]));
        ends
    }

    /// y(x) alone (`calcValue`), bit for bit [`Curve::eval`]'s.
    pub(super) fn value(&self, x: f64) -> f64 {
        self.evaluate::<false>(x).0
    }

    /// y(x), and dy/dx where `SLOPE` (NaN otherwise inside [x0, x1]).
    fn evaluate<const SLOPE: bool>(&self, x: f64) -> (f64, f64) {
        if x < self.x0 {
            return (self.y0 + self.dydx0 * (x - self.x0), self.dydx0);
        }
        if x > self.x1 {
            return (self.y1 + self.dydx1 * (x - self.x1), self.dydx1);
        }
        if x.is_nan() {
            return (f64::NAN, f64::NAN);
        }
        // calcIndex
        let n = self.x.len();
        let idx = self
            .x
            .iter()
            .position(|p| x >= p[0] && x < p[5])
            .unwrap_or(n - 1);
        let u = Self::solve_u(x, &self.x_powers[idx], &self.u_tables[idx]);
        // The derivatives in the Bernstein form: the power basis cancels where dx/du is small.
        let (px, py) = (&self.x[idx], &self.y[idx]);
        let y = bezier(u, py, 0);
        if !SLOPE {
            return (y, f64::NAN);
        }
        (y, bezier(u, py, 1) / bezier(u, px, 1))
    }

    /// `SegmentedQuinticBezierToolkit::calcU`: x(u) = x by Newton's method to |x(u) - x| ≤ UTOL,
    /// u clamped to [0, 1]; started from the segment's table of u(x) (OpenSim starts from a
    /// spline of u(x)). Its iterations evaluate x(u) and dx/du together from the power-basis
    /// coefficients (Horner), which agree with the Bernstein form to round-off.
    fn solve_u(x: f64, powers: &[f64; 6], table: &UTable) -> f64 {
        let mut u = table.start(x);
        let (value, mut df) = horner(u, powers);
        let mut f = value - x;
        let mut iter = 0;
        while f.abs() > UTOL && iter < UMAXITER {
            if df.abs() > 0.0 {
                u = clamp(0.0, u - f / df, 1.0);
                let (value, slope) = horner(u, powers);
                (f, df) = (value - x, slope);
            } else {
                break;
            }
            iter += 1;
        }
        u
    }

    fn from_corners(corners: Vec<([f64; 6], [f64; 6])>, ends: [f64; 6], swap: bool) -> Self {
        let (mut x, mut y): (Vec<_>, Vec<_>) = corners.into_iter().unzip();
        if swap {
            std::mem::swap(&mut x, &mut y);
        }
        let [x0, x1, y0, y1, dydx0, dydx1] = ends;
        let x_powers: Vec<[f64; 6]> = x.iter().map(power_coefficients).collect();
        let u_tables = x_powers.iter().map(UTable::new).collect();
        Self {
            x,
            y,
            u_tables,
            x_powers,
            x0,
            x1,
            y0,
            y1,
            dydx0,
            dydx1,
        }
    }

    /// `createFiberActiveForceLengthCurve(x0, x1, 1, x3, ylow, dydx, curviness 1)`.
    pub(super) fn active_force_length(
        x0: f64,
        x1: f64,
        x2: f64,
        x3: f64,
        ylow: f64,
        dydx: f64,
        curviness: f64,
    ) -> Result<Self, String> {
        let root_eps = EPS.sqrt();
        if !(x0 >= 0.0 && x1 > x0 + root_eps && x2 > x1 + root_eps && x3 > x2 + root_eps) {
            return Err("ActiveForceLengthCurve: the lengths must increase".into());
        }
        if !(ylow >= 0.0) {
            return Err("ActiveForceLengthCurve: minimum_value must be ≥ 0".into());
        }
        let upper = (1.0 - ylow) / (x2 - x1);
        if !(dydx >= 0.0 && dydx < upper) {
            return Err(format!(
                "ActiveForceLengthCurve: shallow_ascending_slope must be in [0, {upper})"
            ));
        }
        let c = scale_curviness(curviness);
        let x_delta = 0.05 * x2;
        let xs = x2 - x_delta;
        let y0 = 0.0;
        let dydx0 = 0.0;
        let y1 = 1.0 - dydx * (xs - x1);
        let dydx01 = 1.25 * (y1 - y0) / (x1 - x0);
        let x01 = x0 + 0.5 * (x1 - x0);
        let y01 = y0 + 0.5 * (y1 - y0);
        let x1s = x1 + 0.5 * (xs - x1);
        let y1s = y1 + 0.5 * (1.0 - y1);
        let dydx1s = dydx;
        let y2 = 1.0;
        let dydx2 = 0.0;
        let y3 = 0.0;
        let dydx3 = 0.0;
        let x23 = (x2 + x_delta) + 0.5 * (x3 - (x2 + x_delta));
        let y23 = y2 + 0.5 * (y3 - y2);
        let dydx23 = (y3 - y2) / ((x3 - x_delta) - (x2 + x_delta));
        let corners = vec![
            corner(x0, ylow, dydx0, x01, y01, dydx01, c)?,
            corner(x01, y01, dydx01, x1s, y1s, dydx1s, c)?,
            corner(x1s, y1s, dydx1s, x2, y2, dydx2, c)?,
            corner(x2, y2, dydx2, x23, y23, dydx23, c)?,
            corner(x23, y23, dydx23, x3, ylow, dydx3, c)?,
        ];
        Ok(Self::from_corners(
            corners,
            [x0, x3, ylow, ylow, 0.0, 0.0],
            false,
        ))
    }

    /// `createFiberForceVelocityCurve` (inverse = false) and
    /// `createFiberForceVelocityInverseCurve` (inverse = true).
    #[allow(clippy::too_many_arguments)]
    pub(super) fn force_velocity(
        fmax_e: f64,
        dydx_c: f64,
        dydx_near_c: f64,
        dydx_iso: f64,
        dydx_e: f64,
        dydx_near_e: f64,
        conc_curviness: f64,
        ecc_curviness: f64,
        inverse: bool,
    ) -> Result<Self, String> {
        let low = if inverse { significant_real() } else { 0.0 };
        let ok = fmax_e > 1.0
            && (if inverse {
                dydx_c > low && dydx_c < 1.0
            } else {
                (0.0..1.0).contains(&dydx_c)
            })
            && dydx_near_c > dydx_c
            && (if inverse {
                dydx_near_c < 1.0
            } else {
                dydx_near_c <= 1.0
            })
            && dydx_iso > 1.0
            && (if inverse { dydx_e > low } else { dydx_e >= 0.0 })
            && dydx_e < fmax_e - 1.0
            && dydx_near_e >= dydx_e
            && dydx_near_e < fmax_e - 1.0
            && (0.0..=1.0).contains(&conc_curviness)
            && (0.0..=1.0).contains(&ecc_curviness);
        if !ok {
            return Err(format!(
                "ForceVelocityCurve{}: invalid shape (F_ecc,max {fmax_e}, slopes {dydx_c}, \
                 {dydx_near_c}, {dydx_iso}, {dydx_e}, {dydx_near_e}, curviness \
                 {conc_curviness}, {ecc_curviness})",
                if inverse { " (inverse)" } else { "" }
            ));
        }
        let cc = scale_curviness(conc_curviness);
        let ce = scale_curviness(ecc_curviness);
        let xc = -1.0;
        let yc = 0.0;
        let x_near_c = -0.9;
        let y_near_c = yc + 0.5 * dydx_near_c * (x_near_c - xc) + 0.5 * dydx_c * (x_near_c - xc);
        let x_iso = 0.0;
        let y_iso = 1.0;
        let xe = 1.0;
        let ye = fmax_e;
        let x_near_e = 0.9;
        let y_near_e = ye + 0.5 * dydx_near_e * (x_near_e - xe) + 0.5 * dydx_e * (x_near_e - xe);
        let corners = vec![
            corner(xc, yc, dydx_c, x_near_c, y_near_c, dydx_near_c, cc)?,
            corner(x_near_c, y_near_c, dydx_near_c, x_iso, y_iso, dydx_iso, cc)?,
            corner(x_iso, y_iso, dydx_iso, x_near_e, y_near_e, dydx_near_e, ce)?,
            corner(x_near_e, y_near_e, dydx_near_e, xe, ye, dydx_e, ce)?,
        ];
        Ok(if inverse {
            Self::from_corners(corners, [yc, ye, xc, xe, 1.0 / dydx_c, 1.0 / dydx_e], true)
        } else {
            Self::from_corners(corners, [xc, xe, yc, ye, dydx_c, dydx_e], false)
        })
    }

    /// `createFiberForceLengthCurve`.
    pub(super) fn fiber_force_length(
        e_zero: f64,
        e_iso: f64,
        k_low: f64,
        k_iso: f64,
        curviness: f64,
    ) -> Result<Self, String> {
        if !(e_iso > e_zero
            && k_iso > 1.0 / (e_iso - e_zero)
            && k_low > 0.0
            && k_low < 1.0 / (e_iso - e_zero)
            && (0.0..=1.0).contains(&curviness))
        {
            return Err(format!(
                "FiberForceLengthCurve: invalid shape (strains {e_zero}, {e_iso}, stiffnesses \
                 {k_low}, {k_iso}, curviness {curviness})"
            ));
        }
        let c = scale_curviness(curviness);
        let x_zero = 1.0 + e_zero;
        let y_zero = 0.0;
        let x_iso = 1.0 + e_iso;
        let y_iso = 1.0;
        let delta_x = (0.1 * (1.0 / k_iso)).min(0.1 * (x_iso - x_zero));
        let x_low = x_zero + delta_x;
        let x_foot = x_zero + 0.5 * (x_low - x_zero);
        let y_foot = 0.0;
        let y_low = y_foot + k_low * (x_low - x_foot);
        let corners = vec![
            corner(x_zero, y_zero, 0.0, x_low, y_low, k_low, c)?,
            corner(x_low, y_low, k_low, x_iso, y_iso, k_iso, c)?,
        ];
        Ok(Self::from_corners(
            corners,
            [x_zero, x_iso, y_zero, y_iso, 0.0, k_iso],
            false,
        ))
    }

    /// `createTendonForceLengthCurve`.
    pub(super) fn tendon_force_length(
        e_iso: f64,
        k_iso: f64,
        f_toe: f64,
        curviness: f64,
    ) -> Result<Self, String> {
        if !(e_iso > 0.0
            && f_toe > 0.0
            && f_toe < 1.0
            && k_iso > 1.0 / e_iso
            && (0.0..=1.0).contains(&curviness))
        {
            return Err(format!(
                "TendonForceLengthCurve: invalid shape (strain {e_iso}, stiffness {k_iso}, toe \
                 force {f_toe}, curviness {curviness})"
            ));
        }
        let c = scale_curviness(curviness);
        let x0 = 1.0;
        let y0 = 0.0;
        let dydx0 = 0.0;
        let x_iso = 1.0 + e_iso;
        let y_iso = 1.0;
        let dydx_iso = k_iso;
        let y_toe = f_toe;
        let x_toe = (y_toe - 1.0) / k_iso + x_iso;
        let x_foot = 1.0 + (x_toe - 1.0) / 10.0;
        let y_foot = 0.0;
        let y_toe_mid = y_toe * 0.5;
        let x_toe_mid = (y_toe_mid - y_iso) / k_iso + x_iso;
        let dydx_toe_mid = (y_toe_mid - y_foot) / (x_toe_mid - x_foot);
        let x_toe_ctrl = x_foot + 0.5 * (x_toe_mid - x_foot);
        let y_toe_ctrl = y_foot + dydx_toe_mid * (x_toe_ctrl - x_foot);
        let corners = vec![
            corner(x0, y0, dydx0, x_toe_ctrl, y_toe_ctrl, dydx_toe_mid, c)?,
            corner(
                x_toe_ctrl,
                y_toe_ctrl,
                dydx_toe_mid,
                x_toe,
                y_toe,
                dydx_iso,
                c,
            )?,
        ];
        Ok(Self::from_corners(
            corners,
            [x0, x_toe, y0, y_toe, dydx0, dydx_iso],
            false,
        ))
    }
}
