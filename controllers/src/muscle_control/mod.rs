//! Muscle-level tracking control of the forward-dynamic arm ([`plant::models::arm_plant`]) in
//! the manner of OpenSim's computed muscle control (Thelen, Anderson and Delp 2003, "Generating
//! dynamic simulations of movement using computed muscle control", J. Biomech. 36), with the
//! exoskeleton's share given by the three-step allocation of Ueda et al. (seed 000, Steps 1-3).
//!
//! At each control instant t, from the reference (q_r, q̇_r, q̈_r), the measured q, q̇ and the
//! muscles' states (a, l_m), with horizon T:
//!
//! ```text
//! q̈_d  = q̈_r + k_v (q̇_r − q̇) + k_p (q_r − q)              desired accelerations (PD)
//! τ0   = M(q) q̈_d + C(q, q̇) q̇ + G(q) − τ_limit(q, q̇)       inverse dynamics
//! [F_j(0), F_j(1)]                                            forces muscle j can reach at t + T
//! Step 1: f0 = argmin Σ (f_j/PCSA_j)²  s.t. A f = τ0, F(0) ≤ f ≤ F(1)
//! Step 2: f_d = α ∘ f0;  p_d = argmin Σ (p_i/C_i)²  s.t. E p = τ0 − A f_d, 0 ≤ p ≤ p_max
//! Step 3: f̂ = argmin Σ (f_j/PCSA_j)²  s.t. A f = τ0 − E p, F(0) ≤ f ≤ F(1)
//!         (p = p_d, or the actuators' delivered forces where they are measured)
//! u_j  : F_j(u_j) = f̂_j                                      excitation per muscle
//! ```
//!
//! F_j(u) is the tendon force at t + T with u held, predicted by integrating the muscle's own
//! activation and fibre dynamics along the path length that the desired motion gives
//! ([`excitation`]). Bounding the allocation by the reachable forces (CMC bounds its
//! optimisation by what the actuators can reach in its time window) makes the passive and
//! still-active muscles part of the plan: a muscle that cannot relax in time is counted, and a
//! request no muscle can meet is reported, not discovered as a tracking error later. Without
//! actuators Steps 2 and 3 drop out (static optimisation: f̂ = f0).
//!
//! An unreachable request is not an error: the allocation's nearest admissible forces and each
//! muscle's nearest admissible excitation are used, and [`ControlOutput::feasible`] is false.

pub mod excitation;

use nalgebra::{DMatrix, DVector};
use plant::models::arm_plant::{ArmMuscle, ArmPlant};

use crate::allocation::{AllocationError, BodyAllocation, BodyAllocator, SavedWarmStarts};
use crate::error::ControllerError;
use excitation::{
    resting_activation, resting_force, Excitation, ForcePrediction, MuscleStart, ReachableForces,
};

/// A muscle's reachable range is kept at least this wide (relative to F0) for the allocation's
/// bounds, which must be strictly ordered.
const MIN_REACH_WIDTH: f64 = 1e-9;

/// The PD gains on the tracking error (CMC's kp and kv).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrackingGains {
    /// k_p [1/s²].
    pub position: f64,
    /// k_v [1/s].
    pub velocity: f64,
}

/// The desired motion at the control instant, per coordinate.
#[derive(Debug, Clone, Copy)]
pub struct Reference<'a> {
    pub q: &'a [f64],
    pub qd: &'a [f64],
    pub qdd: &'a [f64],
}

/// What the controller measures of the plant: x = [q, q̇, a, l_m] as the plant outputs it, and
/// where measured the forces the actuators deliver.
#[derive(Debug, Clone, Copy)]
pub struct Measurement<'a> {
    pub q: &'a [f64],
    pub qd: &'a [f64],
    pub activation: &'a [f64],
    pub fiber_length: &'a [f64],
    /// The actuators' delivered forces [N]: Step 3 then balances τ0 against E F (what the
    /// exoskeleton really applies, lagging behind p_d) instead of E p_d.
    pub assist: Option<&'a [f64]>,
}

impl<'a> Measurement<'a> {
    /// The whole state x = [q, q̇, a, l_m] of an arm plant with n coordinates, the assist not
    /// measured.
    pub fn of_state(x: &'a [f64], n: usize) -> Self {
        let m = (x.len() - 2 * n) / 2;
        Self {
            q: &x[..n],
            qd: &x[n..2 * n],
            activation: &x[2 * n..2 * n + m],
            fiber_length: &x[2 * n + m..],
            assist: None,
        }
    }
}

/// One control instant's result.
#[derive(Debug, Clone, PartialEq)]
pub struct ControlOutput {
    /// q̈_d [rad/s² or m/s²].
    pub desired_accelerations: DVector<f64>,
    /// τ0 [N m or N].
    pub torque: DVector<f64>,
    /// Step 1's f0 [N].
    pub nominal_forces: DVector<f64>,
    /// f̂ [N]: the forces the muscles are asked for (Step 3; f0 without actuators).
    pub desired_forces: DVector<f64>,
    /// p_d [N]: the actuators' driving forces (empty without actuators).
    pub actuation: DVector<f64>,
    /// u in [0, 1].
    pub excitations: DVector<f64>,
    /// F(u) [N]: the forces predicted at t + T.
    pub predicted_forces: DVector<f64>,
    /// The reachable forces [F(0), F(1)] of every muscle [N].
    pub reachable: Vec<ReachableForces>,
    /// The largest torque residual of the allocation's nearest admissible answer [N m], 0
    /// when every step was feasible.
    pub residual: f64,
    /// Every step feasible and every muscle's force within its reach.
    pub feasible: bool,
}

/// The state and desired acceleration at the end of the horizon, t + T, which the forces are
/// planned for: the reference by its Taylor expansion (q̈_r held), the tracking error e = q_r − q
/// by the error dynamics the PD asks for, ë = −k_v ė − k_p e.
struct Target {
    q: Vec<f64>,
    qd: Vec<f64>,
    qdd: Vec<f64>,
}

impl Target {
    fn at_horizon(r: &Reference, x: &Measurement, gains: TrackingGains, t: f64) -> Self {
        let n = r.q.len();
        let (mut q, mut qd, mut qdd) = (vec![0.0; n], vec![0.0; n], vec![0.0; n]);
        for i in 0..n {
            let (e, de) = (r.q[i] - x.q[i], r.qd[i] - x.qd[i]);
            let dde = -gains.velocity * de - gains.position * e;
            let (e_t, de_t) = (e + de * t + 0.5 * dde * t * t, de + dde * t);
            let q_ref = r.q[i] + r.qd[i] * t + 0.5 * r.qdd[i] * t * t;
            let qd_ref = r.qd[i] + r.qdd[i] * t;
            q[i] = q_ref - e_t;
            qd[i] = qd_ref - de_t;
            qdd[i] = r.qdd[i] + gains.velocity * de_t + gains.position * e_t;
        }
        Self { q, qd, qdd }
    }
}

/// The controller of one arm plant model: immutable model, plus the allocation's warm starts.
pub struct MuscleController {
    plant: ArmPlant,
    allocator: BodyAllocator,
    /// The exoskeleton's actuators (none without one), for the assist's checks.
    actuator_names: Vec<String>,
}

impl MuscleController {
    /// The controller of `plant` (its body's muscles and actuators).
    pub fn new(plant: ArmPlant) -> Result<Self, ControllerError> {
        let body = plant.body();
        let names: Vec<String> = body
            .free_coordinates()
            .into_iter()
            .map(|c| c.name)
            .collect();
        if names != plant.coordinate_names() {
            return Err(ControllerError::Design {
                message: format!(
                    "the body's free coordinates {names:?} are not the dynamics' {:?}",
                    plant.coordinate_names()
                ),
            });
        }
        let allocator = BodyAllocator::new(body, 0.0).map_err(design)?;
        let actuator_names = if allocator.has_actuators() {
            body.actuator_names()
        } else {
            Vec::new()
        };
        Ok(Self {
            plant,
            allocator,
            actuator_names,
        })
    }

    pub fn plant(&self) -> &ArmPlant {
        &self.plant
    }

    /// True when the body has exoskeleton actuators (all three steps run).
    pub fn has_actuators(&self) -> bool {
        self.allocator.has_actuators()
    }

    /// The actuators' names (none for a body without an exoskeleton).
    pub fn actuator_names(&self) -> &[String] {
        &self.actuator_names
    }

    /// One control instant with force ratios α (one per muscle), gains and horizon T > 0 [s].
    pub fn control(
        &mut self,
        reference: Reference,
        measured: Measurement,
        ratios: &[f64],
        gains: TrackingGains,
        horizon: f64,
    ) -> Result<ControlOutput, ControllerError> {
        self.check(&reference, &measured, ratios, horizon)?;
        let m = self.plant.n_muscles();
        let target = Target::at_horizon(&reference, &measured, gains, horizon);
        let torque = self.torque(&target);
        let qdd_d = DVector::from_column_slice(&target.qdd);
        // The paths at the posture the forces are for; at the measured posture to first order
        // (over one horizon the posture moves by about q̇ T): l(q) = l(q_T) + Aᵀ (q_T − q).
        let then = self.plant.geometry(&target.q)?;
        let a = &then.moment_arms;
        let shift = DVector::from_iterator(
            target.q.len(),
            target.q.iter().zip(measured.q).map(|(t, q)| t - q),
        );
        let lengths_now = &then.lengths + a.tr_mul(&shift);
        let e = self.actuator_moment_arms(&target.q);
        let qd = DVector::from_column_slice(measured.qd);
        let starts: Vec<MuscleStart> = (0..m)
            .map(|j| {
                let speed = -a.column(j).dot(&qd);
                MuscleStart {
                    activation: measured.activation[j],
                    fiber_length: measured.fiber_length[j],
                    length: lengths_now[j],
                    // r = −∂l/∂q: l̇ = −rᵀ q̇; l̈ such that l(T) is the length at the target.
                    lengthening_speed: speed,
                    lengthening_acceleration: 2.0
                        * (then.lengths[j] - lengths_now[j] - speed * horizon)
                        / (horizon * horizon),
                }
            })
            .collect();
        let muscles = self.plant.muscles();
        let predictions: Vec<ForcePrediction> = (0..m)
            .map(|j| ForcePrediction::new(&muscles[j], starts[j], horizon))
            .collect();
        let reachable: Vec<ReachableForces> = predictions.iter().map(|p| p.reachable()).collect();
        let assist = measured.assist.filter(|_| self.allocator.has_actuators());
        let allocation = Self::allocate(
            &mut self.allocator,
            muscles,
            a,
            &e,
            &torque,
            &reachable,
            ratios,
            assist,
        )?;
        let chosen: Vec<Excitation> = (0..m)
            .map(|j| predictions[j].excitation_for(allocation.controlled[j], reachable[j]))
            .collect();
        Ok(output(qdd_d, torque, allocation, reachable, &chosen))
    }

    /// The excitations that hold the measured posture at rest: τ0 at the horizon's start (T = 0)
    /// met by muscles in static equilibrium (ȧ = 0, so u = a; fibres at rest), each within the
    /// resting forces of activations 0 and 1. A plant started with these activations (ArmPlant's
    /// `a0_from_u`) begins balanced; the measured activations, fibre lengths and assist are not
    /// used (settled actuators deliver p_d).
    pub fn hold(
        &mut self,
        reference: Reference,
        measured: Measurement,
        ratios: &[f64],
        gains: TrackingGains,
    ) -> Result<ControlOutput, ControllerError> {
        self.check(&reference, &measured, ratios, 1.0)?;
        let target = Target::at_horizon(&reference, &measured, gains, 0.0);
        let torque = self.torque(&target);
        let geometry = self.plant.geometry(measured.q)?;
        let e = self.actuator_moment_arms(measured.q);
        let muscles = self.plant.muscles();
        let names = self.plant.muscle_names();
        let no_rest = |j: usize| {
            move |message: String| ControllerError::Design {
                message: format!("muscle {} has no resting state: {message}", names[j]),
            }
        };
        let reachable = (0..muscles.len())
            .map(|j| {
                let l = geometry.lengths[j];
                Ok(ReachableForces {
                    min: resting_force(&muscles[j], 0.0, l).map_err(no_rest(j))?,
                    max: resting_force(&muscles[j], 1.0, l).map_err(no_rest(j))?,
                    slopes: [f64::NAN; 2],
                    activations: [(f64::NAN, f64::NAN); 2],
                })
            })
            .collect::<Result<Vec<_>, ControllerError>>()?;
        let allocation = Self::allocate(
            &mut self.allocator,
            muscles,
            &geometry.moment_arms,
            &e,
            &torque,
            &reachable,
            ratios,
            None,
        )?;
        let chosen = (0..muscles.len())
            .map(|j| {
                let (f, l) = (allocation.controlled[j], geometry.lengths[j]);
                resting_activation(&muscles[j], f, l).map_err(no_rest(j))
            })
            .collect::<Result<Vec<_>, ControllerError>>()?;
        let qdd_d = DVector::from_column_slice(&target.qdd);
        Ok(output(qdd_d, torque, allocation, reachable, &chosen))
    }

    /// The allocation with the muscles' bounds from their reachable forces (Step 3 against the
    /// delivered `assist` where given).
    #[allow(clippy::too_many_arguments)]
    fn allocate(
        allocator: &mut BodyAllocator,
        muscles: &[ArmMuscle],
        a: &DMatrix<f64>,
        e: &DMatrix<f64>,
        torque: &DVector<f64>,
        reachable: &[ReachableForces],
        ratios: &[f64],
        assist: Option<&[f64]>,
    ) -> Result<BodyAllocation, ControllerError> {
        let m = muscles.len();
        let lower = DVector::from_fn(m, |j, _| reachable[j].min.max(0.0));
        let upper = DVector::from_fn(m, |j, _| {
            let width = MIN_REACH_WIDTH * muscles[j].max_isometric_force();
            reachable[j].max.max(lower[j] + width)
        });
        allocator
            .set_muscle_bounds(&lower, &upper)
            .map_err(design)?;
        let ratios = DVector::from_column_slice(ratios);
        let assist = assist.map(DVector::from_column_slice);
        allocator
            .solve_with_assist(a, e, torque, &ratios, assist.as_ref())
            .map_err(design)
    }

    /// τ0 = M q̈_d + C q̇ + G − τ_limit at the target's state.
    fn torque(&self, target: &Target) -> DVector<f64> {
        let n = self.plant.n_coordinates();
        let mut tau = vec![0.0; n];
        self.plant
            .dynamics()
            .inverse_dynamics(&target.q, &target.qd, &target.qdd, &mut tau);
        let mut limits = vec![0.0; n];
        self.plant
            .limits()
            .add_torques(&target.q, &target.qd, &mut limits);
        DVector::from_fn(n, |i, _| tau[i] - limits[i])
    }

    /// E(q), coordinates x actuators (no columns without actuators).
    fn actuator_moment_arms(&self, q: &[f64]) -> DMatrix<f64> {
        match self.plant.body().arm().filter(|_| self.has_actuators()) {
            Some(arm) => arm.actuator_moment_arms(q),
            None => DMatrix::zeros(self.plant.n_coordinates(), 0),
        }
    }

    fn check(
        &self,
        reference: &Reference,
        measured: &Measurement,
        ratios: &[f64],
        horizon: f64,
    ) -> Result<(), ControllerError> {
        let coordinates = self.plant.coordinate_names();
        let muscles = self.plant.muscle_names();
        let groups: [(&str, &[f64], &[String]); 8] = [
            ("q_ref", reference.q, coordinates),
            ("qd_ref", reference.qd, coordinates),
            ("qdd_ref", reference.qdd, coordinates),
            ("q", measured.q, coordinates),
            ("qd", measured.qd, coordinates),
            ("a", measured.activation, muscles),
            ("l_m", measured.fiber_length, muscles),
            ("alpha", ratios, muscles),
        ];
        for (prefix, values, names) in groups {
            if values.len() != names.len() {
                return Err(ControllerError::Design {
                    message: format!(
                        "{prefix}: {} values for {} names",
                        values.len(),
                        names.len()
                    ),
                });
            }
            if let Some((name, v)) = names.iter().zip(values).find(|(_, v)| !v.is_finite()) {
                return Err(ControllerError::InvalidMeasurement {
                    name: format!("{prefix}_{name}"),
                    value: *v,
                    expected: "a finite value".into(),
                });
            }
        }
        if let Some(assist) = measured.assist {
            let names = &self.actuator_names;
            if assist.len() != names.len() {
                return Err(ControllerError::Design {
                    message: format!("F: {} values for {} actuators", assist.len(), names.len()),
                });
            }
            if let Some((name, v)) = names
                .iter()
                .zip(assist)
                .find(|(_, v)| !(**v >= 0.0 && v.is_finite()))
            {
                return Err(ControllerError::InvalidMeasurement {
                    name: format!("F_{name}"),
                    value: *v,
                    expected: "a finite pulling force >= 0 N".into(),
                });
            }
        }
        if !(horizon > 0.0 && horizon.is_finite()) {
            return Err(ControllerError::InvalidParameter {
                name: "horizon".into(),
                value: horizon,
                expected: "a positive time (s)".into(),
            });
        }
        Ok(())
    }

    /// The allocation's warm starts: the only state carried from one instant to the next.
    pub fn warm_starts(&self) -> SavedWarmStarts {
        self.allocator.warm_starts()
    }

    /// Restores warm starts saved by [`Self::warm_starts`].
    pub fn set_warm_starts(&mut self, saved: &SavedWarmStarts) -> Result<(), ControllerError> {
        self.allocator.set_warm_starts(saved).map_err(design)
    }

    /// Forgets the warm starts (a new run starts as a new controller does).
    pub fn reset_warm_starts(&mut self) {
        self.allocator.reset_warm_starts();
    }
}

fn output(
    desired_accelerations: DVector<f64>,
    torque: DVector<f64>,
    allocation: BodyAllocation,
    reachable: Vec<ReachableForces>,
    chosen: &[Excitation],
) -> ControlOutput {
    let m = chosen.len();
    let feasible = allocation.residual == 0.0 && chosen.iter().all(|c| c.reachable);
    ControlOutput {
        desired_accelerations,
        torque,
        nominal_forces: allocation.nominal,
        excitations: DVector::from_fn(m, |j, _| chosen[j].excitation),
        predicted_forces: DVector::from_fn(m, |j, _| chosen[j].predicted_force),
        desired_forces: allocation.controlled,
        actuation: allocation.actuation,
        reachable,
        residual: allocation.residual,
        feasible,
    }
}

fn design(e: AllocationError) -> ControllerError {
    ControllerError::Design {
        message: e.to_string(),
    }
}
