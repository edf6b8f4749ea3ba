//! `Exoskeleton.fmu`: the exoskeleton's kinematics on the shipped right-forearm model: from the
//! posture q and the actuators' pulling forces F, the assist torques E(q) F of eq. (1) of Ueda
//! et al. and the actuators' lengths l(q), which the pneumatic model needs (Step 4).
//! See [`plant::arm`].

use fmu::{
    Context, Declaration, DefaultExperiment, Handle, Model, ModelError, ModelInfo, Real, Values,
    VariableId,
};
use nalgebra::DVector;
use plant::arm::ArmModel;

/// How far beyond a coordinate's range q_ is accepted [rad]: a forward-dynamic arm's range stops
/// (ArmPlant) are stiff springs, not constraints, so the arm it measures passes its range by a
/// little; the wire geometry holds there.
const RANGE_MARGIN: f64 = 0.1;

pub struct Exoskeleton {
    model: ArmModel,
    /// q_<coordinate> [rad].
    angles: Vec<Real>,
    /// F_<actuator> [N]: pulling force of each actuator.
    forces: Vec<Real>,
    /// tau_assist_<coordinate> [N m] = (E(q) F)_i.
    assist_torques: Vec<Real>,
    /// l_<actuator> [m].
    lengths: Vec<Real>,
}

const DOCUMENTATION: &str = "\
The exoskeleton of Ueda, Ming, Hyodo, Shimada and Oya, 'Individual muscle control using an
exoskeleton robot for muscle function testing': pneumatic actuators modelled as massless wires
between cuffs (section II), on the shipped right-forearm model plant/models/forearm.toml
(coordinates elbow_flexion, pronation, wrist_flexion, wrist_deviation; 8 actuators).

  l_j(q)           length of actuator j: the polyline through its attachment points, each fixed
                   in a segment, by forward kinematics of the segment chain
  E(q)_ij = -dl_j/dq_i   actuator moment arms (exact derivative, OpenSim's sign)
  tau_assist = E(q) F    the actuators' part of eq. (1), tau = A f + E p, for the pulling
                   forces F (N) the actuators deliver (PneumaticActuators.F_<actuator>)

The sign: an actuator pulling with F >= 0 does virtual work -F dl, so its generalized force on
q_i is -F dl/dq_i; a positive tau_assist_<coordinate> turns the coordinate positive (flexion,
pronation, wrist flexion, radial deviation).

Attachment geometry (source key [EXO] of the model file): the elbow actuators lie on the lateral
exoskeleton bars from the upper-arm cuff near the shoulder to short levers at the hinge; the
wrist actuators run from the proximal forearm cuff to the hand cuff at the base of the palm; the
pronation pair is helical between the forearm cuffs. Over the workspace the actuators shorten by
at most 19 % of their rest length (rated stroke 20 %, [McKibben]) and E(q) has rank 4.

Outputs follow the inputs at once (declared feedthrough: l_ on q_, tau_assist_ on q_ and F_)
and are recomputed at initialization and after each doStep. q_ inputs are limited to the
model's coordinate ranges widened by 0.1 rad (an arm's stiff range stops let it pass them a little), F_ to [0, infinity) (an actuator only pulls).";

impl Exoskeleton {
    fn compute(&self, v: &mut Values) {
        let q: Vec<f64> = self.angles.iter().map(|h| v[*h]).collect();
        let f = DVector::from_iterator(self.forces.len(), self.forces.iter().map(|h| v[*h]));
        let (lengths, moment_arms) = self.model.actuator_geometry(&q);
        let torque = moment_arms * f;
        for (h, l) in self.lengths.iter().zip(lengths.iter()) {
            v[*h] = *l;
        }
        for (h, t) in self.assist_torques.iter().zip(torque.iter()) {
            v[*h] = *t;
        }
    }
}

impl Model for Exoskeleton {
    type Snapshot = ();

    fn info() -> ModelInfo {
        ModelInfo::new(
            "Exoskeleton",
            "Exoskeleton kinematics (Ueda et al.): assist torques E(q) F and actuator lengths l(q) on the right-forearm model",
            DOCUMENTATION,
            DefaultExperiment::until(1.0, 1e-3),
        )
    }

    fn declare(d: &mut Declaration) -> Self {
        let model = ArmModel::default_forearm();
        let coordinates: Vec<(String, [f64; 2])> = model
            .coordinate_names()
            .iter()
            .map(|s| s.to_string())
            .zip(model.coordinate_ranges())
            .collect();
        let actuators: Vec<String> = model
            .actuator_names()
            .iter()
            .map(|s| s.to_string())
            .collect();
        let angles: Vec<Real> = coordinates
            .iter()
            .map(|(c, r)| {
                d.real(&format!("q_{c}"), &format!("Coordinate {c}"))
                    .input()
                    .unit("rad")
                    .range(r[0] - RANGE_MARGIN, r[1] + RANGE_MARGIN)
                    .start(0.0f64.clamp(r[0], r[1]))
                    .into()
            })
            .collect();
        let forces: Vec<Real> = actuators
            .iter()
            .map(|a| {
                d.pulling_force_input(&format!("F_{a}"), &format!("Pulling force of actuator {a}"))
            })
            .collect();
        let angle_inputs: Vec<VariableId> = angles.iter().map(Handle::id).collect();
        let all_inputs: Vec<VariableId> = angle_inputs
            .iter()
            .copied()
            .chain(forces.iter().map(Handle::id))
            .collect();
        let assist_torques = coordinates
            .iter()
            .map(|(c, _)| {
                d.real(
                    &format!("tau_assist_{c}"),
                    &format!("Assist torque (E(q) F) about {c}"),
                )
                .output()
                .unit("N.m")
                .feedthrough(&all_inputs)
                .into()
            })
            .collect();
        let lengths = actuators
            .iter()
            .map(|a| {
                d.real(&format!("l_{a}"), &format!("Length of actuator {a}"))
                    .output()
                    .unit("m")
                    .feedthrough(&angle_inputs)
                    .into()
            })
            .collect();
        Self {
            model,
            angles,
            forces,
            assist_torques,
            lengths,
        }
    }

    fn initialize(&mut self, v: &mut Values, _: &Context) -> Result<(), ModelError> {
        self.compute(v);
        Ok(())
    }

    fn do_step(&mut self, v: &mut Values, _t: f64, _h: f64, _: &Context) -> Result<(), ModelError> {
        self.compute(v);
        Ok(())
    }

    fn update_outputs(&mut self, v: &mut Values) -> Result<(), ModelError> {
        self.compute(v);
        Ok(())
    }

    fn snapshot(&self) {}

    fn restore(&mut self, _: &Values, _: &()) -> Result<(), ModelError> {
        Ok(())
    }
}

fmu::export_fmu!(Exoskeleton);
