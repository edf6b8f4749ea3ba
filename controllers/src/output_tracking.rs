//! Asymptotic output tracking (section 2.2.2): input-output linearisation of the elbow with
//! output y = h(x) = α and relative degree r = 3, the feedback law (16).
//!
//! The elbow is input-affine, dx/dt = f(x) + g(x) u (eq. 13), and only the activation rows of g
//! are nonzero, so with f_ω(x) the joint acceleration (eq. 1):
//!
//! ```text
//! L_f h = ω                 L_g h = g_α = 0
//! L_f² h = f_ω(x)           L_g L_f h = g_ω = 0
//! L_f³ h = ∇f_ω(x) · f(x)   L_g L_f² h = ∇f_ω(x) · g(x) = ∂f_ω/∂q_χ · g_qχ   (χ = f, e)
//! ```
//!
//! ∇f_ω · v is the ω entry of the plant's exact Jacobian-vector product J(x, 0) v (f_ω does not
//! depend on u), so every Lie derivative is exact, with no finite differences. L_g L_f² h is
//! positive for the flexor and negative for the extensor wherever the muscle produces active
//! force (FL · FV > 0), which makes the relative degree 3 for each SISO part
//! ([`relative_degree`] checks it numerically).
//!
//! The law (16) for r = 3, with e = y - y_R:
//!
//! ```text
//! v = y_R''' - L_f³ h - c_2 (L_f² h - y_R'') - c_1 (L_f h - y_R') - c_0 (h - y_R)
//! u = v / L_g L_f² h
//! ```
//!
//! gives e''' + c_2 e'' + c_1 e' + c_0 e = 0 (17). Defaults c_0 = 5e5, c_1 = 1e5, c_2 = 5e3
//! (section 2.3): s³ + 5000 s² + 1e5 s + 5e5 has a fast root near -4980 and a nearly critically
//! damped pair near -10 1/s.
//!
//! **Switching rule.** v is the jerk y''' - L_f³ h the muscles must add. The flexor's gain
//! b_f = L_{g_f} L_f² h is positive and the extensor's b_e negative, so exactly one part can
//! produce a given sign of v with a nonnegative excitation: v ≥ 0 activates the flexor part
//! (u_f = v / b_f, u_e = 0), v < 0 the extensor part (u_e = v / b_e, u_f = 0). In terms of the
//! net excitation of [`crate::switching`], μ = v / b_f for v ≥ 0 and μ = v / |b_e| otherwise.
//! Excitations are clipped to [0, 1]; while clipped, the error dynamics (17) do not hold.
//!
//! **Sampling.** (16) is a continuous-time law. Held constant over a sampling interval h, its
//! fast loop (the c_2 term acting on the acceleration, whose derivative the input sets directly)
//! behaves like e''_{k+1} ≈ (1 - c_2 h) e''_k, which diverges once c_2 h > 2 (h > 0.4 ms with the
//! defaults). [`TrackingDiscretization::SampleAndHold`] therefore uses, by default, the exact
//! sample-and-hold equivalent: the error chain (e, e', e'') driven by a held jerk w is a triple
//! integrator, and the held w = -k_d · (e, e', e'') places its discrete poles at exp(s_i h), s_i
//! the roots of (17). As h → 0, k_d → (c_0, c_1, c_2), i.e. the law becomes (16).
//! [`TrackingDiscretization::Continuous`] applies (16) unchanged.

use nalgebra::{Complex, Matrix3, RowVector3, Schur, Vector3};
use plant::elbow::{
    ElbowPlant, ANGLE, ANGULAR_VELOCITY, FLEXOR_TENDON_LENGTH, FLEXOR_TENDON_VELOCITY,
};
use plant::joint::RangeLimit;
use plant::muscle_tendon::{
    JointTrig, MuscleTendonCurves, MuscleTendonEvaluation, MuscleTendonParameters,
    MuscleTendonState,
};

use crate::error::{check_finite, ControllerError};
use crate::switching::{excitations_from_net, ActiveMuscle};

/// The Lie derivatives of h(x) = α along the elbow's f and g, at one state.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LieDerivatives {
    /// h = α.
    pub output: f64,
    /// L_f h = ω.
    pub first: f64,
    /// L_f² h = f_ω(x).
    pub second: f64,
    /// L_f³ h = ∇f_ω · f.
    pub third: f64,
    /// [L_{g_f} h, L_{g_e} h] (zero for relative degree 3).
    pub input_gain_0: [f64; 2],
    /// [L_{g_f} L_f h, L_{g_e} L_f h] (zero for relative degree 3).
    pub input_gain_1: [f64; 2],
    /// [L_{g_f} L_f² h, L_{g_e} L_f² h].
    pub input_gain_2: [f64; 2],
}

/// The exact Lie derivatives at `x` (see the module docs). For many states, build a
/// [`LieDerivativeModel`] once (the controller does) and call [`LieDerivativeModel::evaluate`].
pub fn lie_derivatives(plant: &ElbowPlant, x: &[f64; 8]) -> LieDerivatives {
    LieDerivativeModel::new(plant).evaluate(x)
}

/// The elbow as its Lie derivatives need it, with every constant that depends only on the
/// parameters evaluated once: the two units, their passive-curve constants, the range limit,
/// m l_com g and Θ + m l_com².
///
/// [`Self::evaluate`] evaluates each muscle once (one sin/cos of α, one range-limit torque) and
/// takes f(x), g(x) and the three products ∇f_ω · f, ∇f_ω · g_f, ∇f_ω · g_e from that one
/// evaluation. It does, operation for operation, what [`ElbowPlant::drift`],
/// [`ElbowPlant::input_jacobian`] and the ω row of three
/// [`ElbowPlant::jacobian_vector_product`] calls at u = 0 do (`SingleJointPlant`'s
/// `mechanical_derivatives` and `mechanical_jacobian_vector_product` for N = 2), so the results
/// are the same numbers, without their allocations and repeated muscle evaluations. Along a
/// column g_k of g only q_k moves, so its product reduces to ∂F_k/∂q_k g_k r_k / Θ_axis.
#[derive(Debug, Clone, PartialEq)]
pub struct LieDerivativeModel {
    /// [flexor, extensor], in state order.
    units: [MuscleTendonParameters; 2],
    /// The units' curve constants.
    curves: [MuscleTendonCurves; 2],
    limit: RangeLimit,
    /// m l_com g [N m]: the gravity torque is this times sin α.
    gravity_coefficient: f64,
    /// Θ + m l_com² [kg m²].
    inertia: f64,
}

impl LieDerivativeModel {
    pub fn new(plant: &ElbowPlant) -> Self {
        let p = plant.parameters();
        let units = [p.flexor, p.extensor];
        let joint = &p.joint;
        Self {
            units,
            curves: units.map(|u| u.passive_curve()),
            limit: joint.limit,
            // HingeJoint::gravity_torque_from_sin's product, ((m l_com) g) sin α, with its
            // constant factor taken out: the same rounding.
            gravity_coefficient: joint.segment_mass * joint.centre_of_mass_distance * joint.gravity,
            inertia: joint.inertia_about_axis(),
        }
    }

    /// The exact Lie derivatives at `x`.
    pub fn evaluate(&self, x: &[f64; 8]) -> LieDerivatives {
        const TENDON_LENGTH: usize = FLEXOR_TENDON_LENGTH;
        const TENDON_VELOCITY: usize = FLEXOR_TENDON_VELOCITY;
        let (angle, angular_velocity) = (x[ANGLE], x[ANGULAR_VELOCITY]);
        let (sin, cos) = angle.sin_cos();
        let trig = JointTrig { sin, cos };
        let muscles: [MuscleTendonEvaluation; 2] = std::array::from_fn(|i| {
            let state = MuscleTendonState {
                angular_velocity,
                activation: x[i],
                tendon_length: x[TENDON_LENGTH + i],
                tendon_velocity: x[TENDON_VELOCITY + i],
            };
            self.curves[i].evaluate(&self.units[i], trig, state)
        });
        let limit = self.limit.torque(angle, angular_velocity);

        // f(x) = dx/dt at u = 0.
        let mut f = [0.0; 8];
        let mut torque = 0.0;
        for (i, (unit, e)) in self.units.iter().zip(&muscles).enumerate() {
            let (lt, vt) = (x[TENDON_LENGTH + i], x[TENDON_VELOCITY + i]);
            f[i] = unit.activation.derivative(x[i], 0.0);
            f[TENDON_LENGTH + i] = vt;
            f[TENDON_VELOCITY + i] = unit.tendon.acceleration(lt, vt, e.force);
            torque += e.force * e.moment_arm;
        }
        f[ANGLE] = angular_velocity;
        f[ANGULAR_VELOCITY] =
            (torque + limit.torque + self.gravity_coefficient * sin) / self.inertia;

        // ∇f_ω · f: the ω row of the mechanical Jacobian-vector product along f.
        let d_torque_d_angle = limit.d_angle + self.gravity_coefficient * cos;
        let d_torque_d_velocity = limit.d_velocity;
        let (d_angle, d_velocity) = (f[ANGLE], f[ANGULAR_VELOCITY]);
        let mut d_torque = 0.0;
        for (i, e) in muscles.iter().enumerate() {
            let (d_lt, d_vt) = (f[TENDON_LENGTH + i], f[TENDON_VELOCITY + i]);
            let d_fibre_length = -e.moment_arm * d_angle - d_lt;
            let d_shortening =
                d_vt + e.d_moment_arm * angular_velocity * d_angle + e.moment_arm * d_velocity;
            let d_force = e.d_force_d_activation * f[i]
                + e.d_force_d_fibre_length * d_fibre_length
                + e.d_force_d_shortening_velocity * d_shortening;
            d_torque += d_force * e.moment_arm + e.force * e.d_moment_arm * d_angle;
        }
        let third = (d_torque + d_torque_d_angle * d_angle + d_torque_d_velocity * d_velocity)
            / self.inertia;

        // g(x): one entry per muscle, in its activation row; ∇f_ω · g_k.
        let g: [f64; 2] =
            std::array::from_fn(|k| self.units[k].activation.d_derivative_d_excitation(x[k]));
        let input_gain_2: [f64; 2] = std::array::from_fn(|k| {
            muscles[k].d_force_d_activation * g[k] * muscles[k].moment_arm / self.inertia
        });
        LieDerivatives {
            output: x[ANGLE],
            first: f[ANGLE],
            second: f[ANGULAR_VELOCITY],
            third,
            input_gain_0: [0.0; 2],
            input_gain_1: [0.0; 2],
            input_gain_2,
        }
    }
}

/// The relative degree of y = α for input `muscle` at `x`: the smallest r with
/// L_g L_f^{r-1} h ≠ 0 (`None` if it is above 3). `tolerance` is the threshold for "≠ 0",
/// relative to the scale |L_f² h| + 1.
pub fn relative_degree(
    plant: &ElbowPlant,
    x: &[f64; 8],
    muscle: ActiveMuscle,
    tolerance: f64,
) -> Option<usize> {
    let d = lie_derivatives(plant, x);
    let k = muscle.input_index();
    let threshold = tolerance * (d.second.abs() + 1.0);
    [d.input_gain_0[k], d.input_gain_1[k], d.input_gain_2[k]]
        .iter()
        .position(|v| v.abs() > threshold)
        .map(|i| i + 1)
}

/// The reference y_R and its first three time derivatives.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ReferenceDerivatives {
    /// y_R [rad].
    pub value: f64,
    /// y_R' [rad/s].
    pub first: f64,
    /// y_R'' [rad/s²].
    pub second: f64,
    /// y_R''' [rad/s³].
    pub third: f64,
}

/// How the continuous law (16) is applied with inputs held over sampling intervals.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum TrackingDiscretization {
    /// (16) unchanged: w = -c_0 e - c_1 e' - c_2 e''.
    Continuous,
    /// The sample-and-hold equivalent of (17) for the given sampling interval [s].
    SampleAndHold { interval: f64 },
}

/// Design parameters of the tracking controller.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrackingGains {
    /// c_0 [1/s³].
    pub c0: f64,
    /// c_1 [1/s²].
    pub c1: f64,
    /// c_2 [1/s].
    pub c2: f64,
}

impl Default for TrackingGains {
    /// Section 2.3: c_0 = 5e5, c_1 = 1e5, c_2 = 5e3.
    fn default() -> Self {
        Self {
            c0: 5e5,
            c1: 1e5,
            c2: 5e3,
        }
    }
}

impl TrackingGains {
    /// Roots of s³ + c_2 s² + c_1 s + c_0, the error poles of (17); an error when the Schur
    /// iteration does not converge (gains far outside any useful range).
    pub fn error_poles(&self) -> Result<[Complex<f64>; 3], ControllerError> {
        let companion = Matrix3::new(
            0.0, 1.0, 0.0, //
            0.0, 0.0, 1.0, //
            -self.c0, -self.c1, -self.c2,
        );
        // Capped: nalgebra's `complex_eigenvalues` iterates without a bound.
        let e = Schur::try_new(companion, f64::EPSILON, 3000)
            .map(|schur| schur.complex_eigenvalues())
            .filter(|e| e.iter().all(|p| p.re.is_finite() && p.im.is_finite()))
            .ok_or_else(|| ControllerError::Design {
                message: format!(
                    "the roots of s^3 + {} s^2 + {} s + {} did not converge",
                    self.c2, self.c1, self.c0
                ),
            })?;
        Ok([e[0], e[1], e[2]])
    }

    fn validate(&self) -> Result<(), ControllerError> {
        for (name, value) in [("c0", self.c0), ("c1", self.c1), ("c2", self.c2)] {
            if !(value.is_finite() && value > 0.0) {
                return Err(ControllerError::InvalidParameter {
                    name: name.into(),
                    value,
                    expected: "a positive finite gain".into(),
                });
            }
        }
        // Routh-Hurwitz for a cubic: all roots stable iff c_i > 0 and c_2 c_1 > c_0.
        if self.c2 * self.c1 <= self.c0 {
            return Err(ControllerError::InvalidParameter {
                name: "c0".into(),
                value: self.c0,
                expected: format!(
                    "c0 < c1 c2 = {} so that the error dynamics (17) are stable",
                    self.c1 * self.c2
                ),
            });
        }
        Ok(())
    }
}

/// Gains k_d of the held jerk w = -k_d · (e, e', e'') that give the triple integrator sampled
/// with interval `h` the discrete poles exp(s_i h) (Ackermann's formula on the exact
/// discretisation). An error where that is not computable in floating point: h³ underflows
/// (h below about 1e-100 s) or the gains overflow.
fn sample_and_hold_gains(
    gains: &TrackingGains,
    h: f64,
) -> Result<RowVector3<f64>, ControllerError> {
    let phi = Matrix3::new(1.0, h, h * h / 2.0, 0.0, 1.0, h, 0.0, 0.0, 1.0);
    let gamma = Vector3::new(h * h * h / 6.0, h * h / 2.0, h);
    let z: Vec<Complex<f64>> = gains.error_poles()?.iter().map(|s| (s * h).exp()).collect();
    // Desired characteristic polynomial Π (λ - z_i) = λ³ + a2 λ² + a1 λ + a0 (real).
    let a2 = -(z[0] + z[1] + z[2]).re;
    let a1 = (z[0] * z[1] + z[0] * z[2] + z[1] * z[2]).re;
    let a0 = -(z[0] * z[1] * z[2]).re;
    let phi_of = phi * phi * phi + phi * phi * a2 + phi * a1 + Matrix3::identity() * a0;
    let controllability = Matrix3::from_columns(&[gamma, phi * gamma, phi * phi * gamma]);
    let not_computable = || ControllerError::InvalidParameter {
        name: "sampling interval".into(),
        value: h,
        expected: "a step whose sample-and-hold gains are finite (about 1e-100 s to 1e100 s)"
            .into(),
    };
    // Controllable for every h > 0 in exact arithmetic; h³ / 6 underflows for tiny h.
    let inverse = controllability.try_inverse().ok_or_else(not_computable)?;
    let k = RowVector3::new(0.0, 0.0, 1.0) * inverse * phi_of;
    if k.iter().all(|x| x.is_finite()) {
        Ok(k)
    } else {
        Err(not_computable())
    }
}

/// The asymptotic output tracking controller: law (16) and the switching rule.
#[derive(Debug, Clone)]
pub struct OutputTrackingController {
    plant: ElbowPlant,
    /// The plant's constants for the Lie derivatives, evaluated once.
    lie: LieDerivativeModel,
    gains: TrackingGains,
    discretization: TrackingDiscretization,
    feedback: RowVector3<f64>,
}

/// One evaluation of the tracking law.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrackingCommand {
    /// [u_f, u_e] in [0, 1].
    pub excitations: [f64; 2],
    /// μ before clipping (positive: flexor part).
    pub net_excitation: f64,
    /// v, the jerk the muscles must add.
    pub jerk_demand: f64,
    /// The Lie derivatives at the measured state.
    pub lie: LieDerivatives,
}

impl OutputTrackingController {
    pub fn new(
        plant: ElbowPlant,
        gains: TrackingGains,
        discretization: TrackingDiscretization,
    ) -> Result<Self, ControllerError> {
        gains.validate()?;
        let feedback = match discretization {
            TrackingDiscretization::Continuous => RowVector3::new(gains.c0, gains.c1, gains.c2),
            TrackingDiscretization::SampleAndHold { interval } => {
                if !(interval.is_finite() && interval > 0.0) {
                    return Err(ControllerError::InvalidParameter {
                        name: "sampling interval".into(),
                        value: interval,
                        expected: "a positive time [s]".into(),
                    });
                }
                sample_and_hold_gains(&gains, interval)?
            }
        };
        Ok(Self {
            lie: LieDerivativeModel::new(&plant),
            plant,
            gains,
            discretization,
            feedback,
        })
    }

    pub fn gains(&self) -> TrackingGains {
        self.gains
    }

    pub fn discretization(&self) -> TrackingDiscretization {
        self.discretization
    }

    /// The feedback actually applied to (e, e', e'') (c_0, c_1, c_2 when continuous).
    pub fn feedback_gains(&self) -> [f64; 3] {
        [self.feedback[0], self.feedback[1], self.feedback[2]]
    }

    pub fn plant(&self) -> &ElbowPlant {
        &self.plant
    }

    /// The excitations for measured state `x` and reference `reference`.
    pub fn command(
        &self,
        x: &[f64; 8],
        reference: &ReferenceDerivatives,
    ) -> Result<TrackingCommand, ControllerError> {
        let named = [
            ("alpha_ref", reference.value),
            ("alpha_ref_d1", reference.first),
            ("alpha_ref_d2", reference.second),
            ("alpha_ref_d3", reference.third),
        ];
        // One test for the usual case; the named checks find the bad value.
        if !named.iter().all(|(_, v)| v.is_finite()) {
            for (name, v) in named {
                check_finite(name, v)?;
            }
        }
        self.plant.check_state(x)?;
        let lie = self.lie.evaluate(x);
        let error = Vector3::new(
            lie.output - reference.value,
            lie.first - reference.first,
            lie.second - reference.second,
        );
        let jerk_demand = reference.third - lie.third - (self.feedback * error)[0];
        let (b_f, b_e) = (lie.input_gain_2[0], lie.input_gain_2[1]);
        let net_excitation = if jerk_demand >= 0.0 {
            positive_ratio(jerk_demand, b_f)
        } else {
            -positive_ratio(jerk_demand, b_e)
        };
        Ok(TrackingCommand {
            excitations: excitations_from_net(net_excitation),
            net_excitation,
            jerk_demand,
            lie,
        })
    }
}

/// v / b when it is nonnegative; a muscle with no active force (b = 0) or the wrong sign of b
/// can only be driven fully, so the demand saturates it.
fn positive_ratio(v: f64, b: f64) -> f64 {
    let r = v / b;
    if r.is_finite() && r >= 0.0 {
        r
    } else if v == 0.0 {
        0.0
    } else {
        f64::INFINITY
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::operating_point::holding_point;
    use crate::reference::PiecewiseReference;
    use plant::activation::ActivationDynamics;
    use plant::contractile::ContractileElement;
    use plant::elbow::{ElbowParameters, ElbowSimulation};
    use plant::geometry::MusclePath;
    use plant::joint::HingeJoint;
    use plant::passive::PassiveElement;
    use plant::single_joint::MechanicalLinearisation;
    use plant::tendon::Tendon;
    use std::f64::consts::PI;

    #[test]
    fn a_sampling_interval_too_small_for_the_gains_is_an_error_not_a_panic() {
        // h = 1e-200 s: h³ underflows and the controllability matrix is singular (found by
        // make fuzz through OutputTracking.fmu's doStep).
        let plant = ElbowPlant::new(ElbowParameters::default()).unwrap();
        for interval in [1e-200, 5e-324] {
            let e = OutputTrackingController::new(
                plant.clone(),
                TrackingGains::default(),
                TrackingDiscretization::SampleAndHold { interval },
            )
            .unwrap_err();
            assert!(e.to_string().contains("sampling interval"), "{e}");
        }
    }

    /// The Lie derivatives as the plant's generic API gives them: f from `drift`, g from
    /// `input_jacobian`, the three products from one linearisation and three mechanical JVPs
    /// (the implementation [`LieDerivativeModel`] replaced).
    fn through_the_plant(plant: &ElbowPlant, x: &[f64; 8]) -> LieDerivatives {
        let f = plant.drift(x);
        let g = plant.input_jacobian(x);
        let joint = plant.single_joint();
        let n = joint.muscle_count();
        let mut point = MechanicalLinearisation::default();
        joint.linearise_mechanics(|i| x[i], &x[n..], &mut point);
        let omega_row = |v: &[f64; 8]| {
            let mut out = [0.0; 8];
            joint.mechanical_jacobian_vector_product(&point, |i| v[i], &v[n..], &mut out[n..]);
            out[ANGULAR_VELOCITY]
        };
        let column = |k: usize| -> [f64; 8] { std::array::from_fn(|i| g[(i, k)]) };
        LieDerivatives {
            output: x[ANGLE],
            first: f[ANGLE],
            second: f[ANGULAR_VELOCITY],
            third: omega_row(&f),
            input_gain_0: [g[(ANGLE, 0)], g[(ANGLE, 1)]],
            input_gain_1: [g[(ANGULAR_VELOCITY, 0)], g[(ANGULAR_VELOCITY, 1)]],
            input_gain_2: [omega_row(&column(0)), omega_row(&column(1))],
        }
    }

    /// Every number of `d`, as bits (so 0.0 and -0.0 differ). The pattern names every field:
    /// a new field is a compile error here until it is compared too.
    fn bits(d: &LieDerivatives) -> [u64; 10] {
        let LieDerivatives {
            output,
            first,
            second,
            third,
            input_gain_0,
            input_gain_1,
            input_gain_2,
        } = *d;
        [
            output,
            first,
            second,
            third,
            input_gain_0[0],
            input_gain_0[1],
            input_gain_1[0],
            input_gain_1[1],
            input_gain_2[0],
            input_gain_2[1],
        ]
        .map(f64::to_bits)
    }

    /// Bit for bit the numbers of the plant's generic path.
    fn assert_same(model: &LieDerivativeModel, plant: &ElbowPlant, x: &[f64; 8], set: usize) {
        let (fast, generic) = (model.evaluate(x), through_the_plant(plant, x));
        assert_eq!(
            bits(&fast),
            bits(&generic),
            "parameter set {set}, x = {x:?}:\n model {fast:?}\n plant {generic:?}\n \
             parameters {:?}",
            plant.parameters()
        );
    }

    /// A small LCG (Knuth's MMIX constants): reproducible draws.
    struct Lcg(u64);

    impl Lcg {
        /// Uniform in [lo, hi).
        fn uniform(&mut self, lo: f64, hi: f64) -> f64 {
            self.0 = self
                .0
                .wrapping_mul(6_364_136_223_846_793_005)
                .wrapping_add(1_442_695_040_888_963_407);
            lo + (hi - lo) * ((self.0 >> 11) as f64 / (1u64 << 53) as f64)
        }

        /// `value` times a factor in [0.7, 1.3).
        fn scaled(&mut self, value: f64) -> f64 {
            value * self.uniform(0.7, 1.3)
        }
    }

    /// `unit` with every scalar scaled by its own factor in [0.7, 1.3). The fixed path length
    /// is scaled from the one that makes the new fibre optimal with a slack tendon at α = π/2
    /// (the default's construction), so the geometry stays consistent. The struct patterns and
    /// literals name every field: a new parameter does not compile until it is perturbed.
    fn perturbed_unit(rng: &mut Lcg, unit: &MuscleTendonParameters) -> MuscleTendonParameters {
        let MuscleTendonParameters {
            activation:
                ActivationDynamics {
                    activation_time_constant,
                    deactivation_ratio,
                },
            contractile:
                ContractileElement {
                    max_isometric_force,
                    optimal_fibre_length,
                    force_length_shape,
                },
            passive:
                PassiveElement {
                    max_force_ratio,
                    strain_at_unit_force,
                    shape_factor,
                    smoothing_strain,
                },
            tendon:
                Tendon {
                    slack_length,
                    stiffness,
                    damping,
                    inertia,
                },
            path:
                MusclePath {
                    origin_distance,
                    insertion_distance,
                    fixed_length: _,
                    side,
                },
        } = *unit;
        let contractile = ContractileElement {
            max_isometric_force: rng.scaled(max_isometric_force),
            optimal_fibre_length: rng.scaled(optimal_fibre_length),
            force_length_shape: rng.scaled(force_length_shape),
        };
        let tendon = Tendon {
            slack_length: rng.scaled(slack_length),
            stiffness: rng.scaled(stiffness),
            damping: rng.scaled(damping),
            inertia: rng.scaled(inertia),
        };
        let (origin_distance, insertion_distance) =
            (rng.scaled(origin_distance), rng.scaled(insertion_distance));
        let line_at_right_angle = origin_distance.hypot(insertion_distance);
        let consistent_fixed_length =
            contractile.optimal_fibre_length + tendon.slack_length - line_at_right_angle;
        MuscleTendonParameters {
            activation: ActivationDynamics {
                activation_time_constant: rng.scaled(activation_time_constant),
                deactivation_ratio: rng.scaled(deactivation_ratio),
            },
            contractile,
            passive: PassiveElement {
                max_force_ratio: rng.scaled(max_force_ratio),
                strain_at_unit_force: rng.scaled(strain_at_unit_force),
                shape_factor: rng.scaled(shape_factor),
                smoothing_strain: rng.scaled(smoothing_strain),
            },
            tendon,
            path: MusclePath {
                origin_distance,
                insertion_distance,
                fixed_length: rng.scaled(consistent_fixed_length),
                side,
            },
        }
    }

    /// The default elbow with every parameter perturbed (the two muscles independently); the
    /// upper stop's margin π - α_hi is scaled rather than α_hi, which keeps it below π. Drawn
    /// again until [`ElbowParameters::validate`] accepts it.
    fn perturbed_parameters(rng: &mut Lcg) -> ElbowParameters {
        let ElbowParameters {
            flexor,
            extensor,
            joint:
                HingeJoint {
                    segment_mass,
                    centre_of_mass_distance,
                    inertia_about_centre_of_mass,
                    gravity,
                    limit:
                        RangeLimit {
                            lower_angle,
                            upper_angle,
                            stiffness,
                            damping,
                            transition_width,
                        },
                },
        } = ElbowParameters::default();
        loop {
            let p = ElbowParameters {
                flexor: perturbed_unit(rng, &flexor),
                extensor: perturbed_unit(rng, &extensor),
                joint: HingeJoint {
                    segment_mass: rng.scaled(segment_mass),
                    centre_of_mass_distance: rng.scaled(centre_of_mass_distance),
                    inertia_about_centre_of_mass: rng.scaled(inertia_about_centre_of_mass),
                    gravity: rng.scaled(gravity),
                    limit: RangeLimit {
                        lower_angle: rng.scaled(lower_angle),
                        upper_angle: PI - rng.scaled(PI - upper_angle),
                        stiffness: rng.scaled(stiffness),
                        damping: rng.scaled(damping),
                        transition_width: rng.scaled(transition_width),
                    },
                },
            };
            if p.validate().is_ok() {
                return p;
            }
        }
    }

    /// The default elbow, a hand-picked variant and 20 with every parameter perturbed.
    fn parameter_sets(rng: &mut Lcg) -> Vec<ElbowParameters> {
        let mut other = ElbowParameters::default();
        other.flexor.contractile.max_isometric_force = 1300.0;
        other.extensor.tendon.damping = 3e3;
        other.flexor.activation.deactivation_ratio = 0.3;
        other.joint.segment_mass = 1.6;
        other.joint.limit.lower_angle = 0.2;
        let mut sets = vec![ElbowParameters::default(), other];
        sets.extend((0..20).map(|_| perturbed_parameters(rng)));
        sets
    }

    /// For each parameter set, 150 angles (a third in and near each stop, a third over the
    /// whole range), each at a static state and at a moving one (ω, stretched or slack tendons,
    /// moving tendons): every Lie derivative the model gives is the plant's, bit for bit.
    #[test]
    fn the_model_gives_the_plants_numbers_over_the_state_space_and_parameters() {
        let mut rng = Lcg(0x2545_f491_4f6c_dd1d);
        let sets = parameter_sets(&mut rng);
        for (set, parameters) in sets.into_iter().enumerate() {
            let plant = ElbowPlant::new(parameters).unwrap();
            let model = LieDerivativeModel::new(&plant);
            let limit = plant.parameters().joint.limit;
            let (lo, hi, w) = (limit.lower_angle, limit.upper_angle, limit.transition_width);
            for k in 0..150 {
                let angle = match k % 3 {
                    // From deep in the lower stop (α = 0.1 α_lo) to 5 widths clear of it.
                    0 => rng.uniform(0.1 * lo, lo + 5.0 * w),
                    // From 5 widths clear of the upper stop to 90 % of the way to π.
                    1 => rng.uniform(hi - 5.0 * w, hi + 0.9 * (PI - hi)),
                    _ => rng.uniform(0.0, PI),
                };
                // Now and then an inactive and a fully active muscle.
                let q = if k % 10 == 0 {
                    [0.0, 1.0]
                } else {
                    [rng.uniform(0.0, 1.0), rng.uniform(0.0, 1.0)]
                };
                let mut x = plant.static_state(angle, q).unwrap();
                assert_same(&model, &plant, &x, set);
                x[ANGULAR_VELOCITY] = rng.uniform(-8.0, 8.0);
                for i in 0..2 {
                    x[FLEXOR_TENDON_LENGTH + i] *= rng.uniform(0.995, 1.005);
                    x[FLEXOR_TENDON_VELOCITY + i] = rng.uniform(-0.05, 0.05);
                }
                assert_same(&model, &plant, &x, set);
            }
        }
    }

    /// The tracking loops of the examples (Fig. 2 and Fig. 4 references, 1 ms sample and
    /// hold): at every sample the Lie derivatives (both gains included) and the excitations
    /// equal those of the law on the plant's generic Lie derivatives.
    #[test]
    fn the_tracking_loops_command_what_the_plants_derivatives_give() {
        const STEP: f64 = 1e-3;
        let plant = ElbowPlant::new(ElbowParameters::default()).unwrap();
        let controller = OutputTrackingController::new(
            plant.clone(),
            TrackingGains::default(),
            TrackingDiscretization::SampleAndHold { interval: STEP },
        )
        .unwrap();
        for reference in [
            PiecewiseReference::figure_2(),
            PiecewiseReference::figure_4(),
        ] {
            let x0 = holding_point(&plant, 0.5).unwrap().state;
            let mut sim =
                ElbowSimulation::new(ElbowParameters::default(), x0, 0.0, 1e-6, 1e-8).unwrap();
            for k in 0..2500 {
                let t = k as f64 * STEP;
                let x = sim.state();
                let r = reference.evaluate(t);
                let command = controller.command(&x, &r).unwrap();
                let lie = through_the_plant(&plant, &x);
                assert_eq!(command.lie, lie, "t = {t}");
                let e = Vector3::new(
                    lie.output - r.value,
                    lie.first - r.first,
                    lie.second - r.second,
                );
                let v = r.third - lie.third - (controller.feedback * e)[0];
                let net = if v >= 0.0 {
                    positive_ratio(v, lie.input_gain_2[0])
                } else {
                    -positive_ratio(v, lie.input_gain_2[1])
                };
                assert_eq!(command.excitations, excitations_from_net(net), "t = {t}");
                sim.advance_to(t + STEP, command.excitations).unwrap();
            }
        }
    }

    #[test]
    fn a_bad_reference_is_named() {
        let plant = ElbowPlant::new(ElbowParameters::default()).unwrap();
        let controller = OutputTrackingController::new(
            plant.clone(),
            TrackingGains::default(),
            TrackingDiscretization::Continuous,
        )
        .unwrap();
        let x = plant.static_state(0.5, [0.1, 0.1]).unwrap();
        let reference = ReferenceDerivatives {
            value: 0.5,
            second: f64::NAN,
            ..Default::default()
        };
        let message = controller.command(&x, &reference).unwrap_err().to_string();
        assert!(message.contains("alpha_ref_d2"), "{message}");
    }
}
