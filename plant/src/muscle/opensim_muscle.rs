//! What OpenSim's muscle classes share in this crate: the checks of the properties every
//! `Muscle` has (its size and architecture, `MuscleFixedWidthPennationModel`'s and the
//! first-order activation model's time constants), as OpenSim's `extendFinalizeFromProperties`
//! accepts them, and the one error message a refused property gets; the first-order activation
//! dynamics and the clamps of the activation and fibre-length states; SimTK's `clamp`, `sign` and
//! SignificantReal as OpenSim's code uses them.

/// SimTK::clamp(low, v, high).
pub(crate) fn clamp(low: f64, v: f64, high: f64) -> f64 {
    if v < low {
        low
    } else if v > high {
        high
    } else {
        v
    }
}

/// SimTK::sign for doubles: -1, 0 or 1.
pub(crate) fn sign(x: f64) -> f64 {
    if x > 0.0 {
        1.0
    } else if x < 0.0 {
        -1.0
    } else {
        0.0
    }
}

/// â = clamp(a_min, a, 1), as OpenSim's `getActivation` clamps the state, with dâ/da (0 outside
/// [a_min, 1]).
pub(crate) fn clamped_activation(minimum_activation: f64, activation: f64) -> (f64, f64) {
    let d = if activation < minimum_activation || activation > 1.0 {
        0.0
    } else {
        1.0
    };
    (clamp(minimum_activation, activation, 1.0), d)
}

/// The fibre length state as used, max(l_m, l_min) (`clampFiberLength`), with its derivative
/// (0 at or below l_min).
pub(crate) fn clamped_fiber_length(minimum_fiber_length: f64, fiber_length: f64) -> (f64, f64) {
    let d = if fiber_length > minimum_fiber_length {
        1.0
    } else {
        0.0
    };
    (fiber_length.max(minimum_fiber_length), d)
}

/// A compliant tendon's force F0 f_T(l_t/l_s) [N] and its partial in the fibre-length state, at
/// (l_m, l_mt): the fibre length clamped at l_min ([`clamped_fiber_length`]), (α, dα/dl_m) =
/// `pennation(l_m)`, l_t = l_mt - l_m cos α, and (f_T, df_T/dl̃_t) = `tendon_force_length(l̃_t)`.
pub(crate) fn compliant_tendon_force(
    max_isometric_force: f64,
    tendon_slack_length: f64,
    min_fiber_length: f64,
    pennation: impl Fn(f64) -> Pennation,
    tendon_force_length: impl Fn(f64) -> (f64, f64),
    fiber_length: f64,
    muscle_tendon_length: f64,
) -> (f64, f64) {
    let (lce, dlce) = clamped_fiber_length(min_fiber_length, fiber_length);
    let phi = pennation(lce);
    let tl = muscle_tendon_length - lce * phi.cos;
    let (fse, dfse) = tendon_force_length(tl / tendon_slack_length);
    let dtl_dlce = lce * phi.sin * phi.d_angle - phi.cos;
    let dfse_dtl = dfse / tendon_slack_length;
    (
        fse * max_isometric_force,
        max_isometric_force * dfse_dtl * dtl_dlce * dlce,
    )
}

/// da/dt of the first-order activation dynamics and its partials with respect to a and u.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ActivationRate {
    /// da/dt [1/s].
    pub rate: f64,
    /// ∂(da/dt)/∂a [1/s].
    pub d_activation: f64,
    /// ∂(da/dt)/∂u [1/s]: 1/τ of the branch u is on.
    pub d_excitation: f64,
}

/// `MuscleFirstOrderActivationDynamicModel`: a_min and the two time constants [s].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FirstOrderActivation {
    pub minimum_activation: f64,
    pub activation_time_constant: f64,
    pub deactivation_time_constant: f64,
}

impl FirstOrderActivation {
    /// `calcDerivative`: da/dt at excitation u and activation a, and ∂(da/dt)/∂a.
    pub fn rate(&self, excitation: f64, activation: f64) -> (f64, f64) {
        let r = self.rate_partials(excitation, activation);
        (r.rate, r.d_activation)
    }

    /// [`Self::rate`] with ∂(da/dt)/∂u = 1/τ (τ does not depend on u within a branch).
    /// â = clamp(a_min, a, 1) (the partials in a are 0 outside); u is used as given (OpenSim
    /// does not clamp controls); τ = τ_act (0.5 + 1.5 â) when u > â, else τ_deact / (0.5 +
    /// 1.5 â) (at u = â the deactivation branch), and da/dt = (u - â)/τ.
    pub fn rate_partials(&self, excitation: f64, activation: f64) -> ActivationRate {
        let (a, da) = clamped_activation(self.minimum_activation, activation);
        let factor = 0.5 + 1.5 * a;
        let (rate, d, tau) = if excitation > a {
            let tau = self.activation_time_constant * factor;
            let rate = (excitation - a) / tau;
            // d/da [(u - a) / (τ_act (0.5 + 1.5 a))]
            (rate, -1.0 / tau - rate * 1.5 / factor, tau)
        } else {
            let tau = self.deactivation_time_constant / factor;
            let rate = (excitation - a) / tau;
            // d/da [(u - a) (0.5 + 1.5 a) / τ_deact]
            let d = (-factor + 1.5 * (excitation - a)) / self.deactivation_time_constant;
            (rate, d, tau)
        };
        ActivationRate {
            rate,
            d_activation: d * da,
            d_excitation: 1.0 / tau,
        }
    }
}

/// `MuscleFixedWidthPennationModel`'s geometry: the fibre at constant height h = l_opt sin α_opt.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct FixedWidthPennation {
    /// False for α_opt = 0: the angle is then always 0.
    pub pennated: bool,
    pub height: f64,
    pub max_sin_pennation: f64,
    pub max_pennation_angle: f64,
    /// The fibre length below which the angle is held at its maximum.
    pub min_fiber_length: f64,
}

/// A pennation angle α by its cosine and sine, with dα/dl.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Pennation {
    /// dα/dl [1/m].
    pub d_angle: f64,
    pub cos: f64,
    pub sin: f64,
}

impl Pennation {
    /// α [rad].
    pub fn angle(&self) -> f64 {
        self.sin.atan2(self.cos)
    }

    /// (cos α, sin α, dα/dl).
    pub fn cos_sin_slope(&self) -> (f64, f64, f64) {
        (self.cos, self.sin, self.d_angle)
    }
}

impl FixedWidthPennation {
    /// `calcPennationAngle` at fibre length l, as cos α and sin α, with dα/dl
    /// (`calc_DPennationAngle_DfiberLength`; 0 where the angle is constant). Where α follows
    /// the fibre, sin α = h / l and cos α = √(1 - sin² α) (which dα/dl needs too): the muscle
    /// equations need only these, not α = asin(h / l) itself.
    pub(crate) fn angle(&self, fiber_length: f64) -> Pennation {
        if !self.pennated {
            return Pennation {
                d_angle: 0.0,
                cos: 1.0,
                sin: 0.0,
            };
        }
        if fiber_length > self.min_fiber_length {
            let sin_phi = self.height / fiber_length;
            if sin_phi < self.max_sin_pennation {
                let cos_phi = (1.0 - sin_phi * sin_phi).sqrt();
                return Pennation {
                    d_angle: (-sin_phi / fiber_length) / cos_phi,
                    cos: cos_phi,
                    sin: sin_phi,
                };
            }
        }
        let phi = self.max_pennation_angle;
        Pennation {
            d_angle: 0.0,
            cos: phi.cos(),
            sin: phi.sin(),
        }
    }
}

/// SimTK::SignificantReal = ε^(7/8) (`RTraits<double>::getSignificant`).
pub(crate) fn significant_real() -> f64 {
    f64::EPSILON.powf(0.875)
}

/// One property check: (field, value, whether it is admissible, the range it must be in).
pub(crate) type Check = (&'static str, f64, bool, &'static str);

/// The checks of the properties every OpenSim muscle has, on a parameter struct `$p` that
/// names them as OpenSim does ([`ThelenParameters`](super::thelen::ThelenParameters),
/// [`MillardParameters`](super::millard::MillardParameters)): F0, l_opt, l_s and v_max positive,
/// the pennation at optimal in [0, π/2), the time constants at least SimTK's SignificantReal.
/// A macro because the two structs share these fields by name, not by a type.
macro_rules! common_checks {
    ($p:expr) => {{
        let p = $p;
        let significant = $crate::muscle::opensim_muscle::significant_real();
        let half_pi = std::f64::consts::FRAC_PI_2;
        let checks: [$crate::muscle::opensim_muscle::Check; 7] = [
            (
                "max_isometric_force",
                p.max_isometric_force,
                p.max_isometric_force > 0.0,
                "> 0 N",
            ),
            (
                "optimal_fiber_length",
                p.optimal_fiber_length,
                p.optimal_fiber_length > 0.0,
                "> 0 m",
            ),
            (
                "tendon_slack_length",
                p.tendon_slack_length,
                p.tendon_slack_length > 0.0,
                "> 0 m",
            ),
            (
                "pennation_angle_at_optimal",
                p.pennation_angle_at_optimal,
                p.pennation_angle_at_optimal >= 0.0
                    && p.pennation_angle_at_optimal <= half_pi - significant,
                "in [0, π/2) rad",
            ),
            (
                "max_contraction_velocity",
                p.max_contraction_velocity,
                p.max_contraction_velocity > 0.0,
                "> 0 l_opt/s",
            ),
            (
                "activation_time_constant",
                p.activation_time_constant,
                p.activation_time_constant >= significant,
                "> 0 s",
            ),
            (
                "deactivation_time_constant",
                p.deactivation_time_constant,
                p.deactivation_time_constant >= significant,
                "> 0 s",
            ),
        ];
        checks
    }};
}
pub(crate) use common_checks;

/// The first check that fails, as "<class> muscle parameter <field> = <value> is invalid: it must
/// be finite and <range>".
pub(crate) fn run_checks(
    class: &str,
    checks: impl IntoIterator<Item = Check>,
) -> Result<(), String> {
    for (field, value, ok, range) in checks {
        if !value.is_finite() || !ok {
            return Err(format!(
                "{class} muscle parameter {field} = {value} is invalid: it must be finite and \
                 {range}"
            ));
        }
    }
    Ok(())
}

/// What the Thelen and Millard tests share.
#[cfg(test)]
pub(crate) mod test_support {
    use crate::muscle::thelen::FiberDynamics;

    /// The fibre velocity's and the tendon force's partials in l_m and in l_mt of `d`, the
    /// dynamics `at` gives at `(a, l_m, l_mt)`, each checked by `close(analytic, numeric,
    /// scale, what)` against central differences of step `h` in that length, on the scales
    /// `(velocity, force)` per metre; pairs of evaluations that `usable` rejects (straddling a
    /// branch point) are skipped.
    pub(crate) fn check_length_partials(
        d: &FiberDynamics,
        at: &dyn Fn(f64, f64, f64) -> FiberDynamics,
        (a, lm, lmt): (f64, f64, f64),
        h: f64,
        (velocity_scale, force_scale): (f64, f64),
        close: &dyn Fn(f64, f64, f64, &str),
        usable: &dyn Fn(&FiberDynamics, &FiberDynamics) -> bool,
    ) {
        for (length, (x, y), d_velocity, d_force) in [
            (
                "l_m",
                (at(a, lm + h, lmt), at(a, lm - h, lmt)),
                d.d_velocity_d_fiber_length,
                d.d_force_d_fiber_length,
            ),
            (
                "l_mt",
                (at(a, lm, lmt + h), at(a, lm, lmt - h)),
                d.d_velocity_d_mt_length,
                d.d_force_d_mt_length,
            ),
        ] {
            if usable(&x, &y) {
                close(
                    d_velocity,
                    (x.fiber_velocity - y.fiber_velocity) / (2.0 * h),
                    velocity_scale,
                    &format!("dv/d{length} at {a} {lm} {lmt}"),
                );
                close(
                    d_force,
                    (x.tendon_force - y.tendon_force) / (2.0 * h),
                    force_scale,
                    &format!("dF/d{length} at {a} {lm} {lmt}"),
                );
            }
        }
    }
}
