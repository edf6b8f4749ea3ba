//! MuscleController's variables, declared once from the plant's coordinates, muscles and the
//! body's actuators: by coordinate `<c>` the inputs `q_ref_<c>`, `qd_ref_<c>`, `qdd_ref_<c>`,
//! `q_<c>`, `qd_<c>` and the outputs `qdd_d_<c>`, `tau_<c>`; by muscle `<m>` the inputs `a_<m>`,
//! `l_m_<m>` (named as ArmPlant's outputs), `alpha_<m>` and the outputs `u_<m>`, `f0_<m>`,
//! `fd_<m>`; by actuator `<a>` the input `F_<a>` and the output `pd_<a>`; `feasible`,
//! `residual`; the parameters `kp`, `kv`, `T_lookahead`, `assist_measured`.

use controllers::muscle_control::{ControlOutput, TrackingGains};
use export_settings::arm::coordinate_units;
use fmu::{Boolean, Declaration, Handle, Real, Values, VariableId};
use plant::models::arm_plant::ArmPlant;

/// T_lookahead's largest value [s], and the longest horizon a prediction looks ahead: a
/// communication step longer than it is predicted over it (the reference's and the paths' Taylor
/// extrapolations, and the muscles' response, mean nothing further ahead).
pub(crate) const LONGEST_LOOKAHEAD: f64 = 1.0;

/// The activation the measured-state inputs start at (ArmPlant's start excitation).
pub(crate) const START_ACTIVATION: f64 = 0.05;

struct CoordinateVars {
    q_ref: Real,
    qd_ref: Real,
    qdd_ref: Real,
    q: Real,
    qd: Real,
    desired_acceleration: Real,
    torque: Real,
}

struct MuscleVars {
    activation: Real,
    fiber_length: Real,
    ratio: Real,
    excitation: Real,
    nominal: Real,
    desired: Real,
}

/// One exoskeleton actuator: its Step 2 driving force and its measured delivered force.
struct ActuatorVars {
    driving_force: Real,
    delivered: Real,
}

pub(crate) struct Variables {
    coordinates: Vec<CoordinateVars>,
    muscles: Vec<MuscleVars>,
    actuators: Vec<ActuatorVars>,
    /// assist_measured: Step 3 against the F_<a> inputs instead of p_d.
    assist_measured: Boolean,
    kp: Real,
    kv: Real,
    lookahead: Real,
    feasible: Boolean,
    residual: Real,
}

/// The controller's inputs at one instant, gathered from the values.
#[derive(Debug, Default)]
pub(crate) struct Inputs {
    pub q_ref: Vec<f64>,
    pub qd_ref: Vec<f64>,
    pub qdd_ref: Vec<f64>,
    pub q: Vec<f64>,
    pub qd: Vec<f64>,
    pub activation: Vec<f64>,
    pub fiber_length: Vec<f64>,
    pub ratios: Vec<f64>,
    /// F_<a> when assist_measured.
    pub assist: Option<Vec<f64>>,
}

fn input(d: &mut Declaration, name: String, unit: &str, start: f64, what: String) -> Real {
    d.real(&name, &what).input().unit(unit).start(start).into()
}

fn declare_coordinates(d: &mut Declaration, plant: &ArmPlant) -> Vec<[Real; 5]> {
    let free = plant.body().free_coordinates();
    free.iter()
        .enumerate()
        .map(|(c, f)| {
            let (name, units) = (&f.name, coordinate_units(plant, c));
            [
                input(
                    d,
                    format!("q_ref_{name}"),
                    units.value,
                    f.default,
                    format!("Desired {name}"),
                ),
                input(
                    d,
                    format!("qd_ref_{name}"),
                    units.speed,
                    0.0,
                    format!("Desired speed of {name}"),
                ),
                input(
                    d,
                    format!("qdd_ref_{name}"),
                    units.acceleration,
                    0.0,
                    format!("Desired acceleration of {name}"),
                ),
                input(
                    d,
                    format!("q_{name}"),
                    units.value,
                    f.default,
                    format!("Measured {name} (the plant's q_{name})"),
                ),
                input(
                    d,
                    format!("qd_{name}"),
                    units.speed,
                    0.0,
                    format!("Measured speed of {name} (the plant's qd_{name})"),
                ),
            ]
        })
        .collect()
}

fn declare_muscles(d: &mut Declaration, plant: &ArmPlant, start_lengths: &[f64]) -> Vec<[Real; 3]> {
    plant
        .muscle_names()
        .iter()
        .zip(start_lengths)
        .map(|(m, &l0)| {
            let activation: Real = d
                .real(
                    &format!("a_{m}"),
                    &format!("Measured activation state of {m} (the plant's a_{m}; the muscle clamps it to [a_min, 1])"),
                )
                .input()
                .unit("1")
                .start(START_ACTIVATION)
                .into();
            let fiber_length: Real = d
                .real(
                    &format!("l_m_{m}"),
                    &format!("Measured fibre length of {m} (the plant's l_m_{m})"),
                )
                .input()
                .unit("m")
                .min(0.0)
                .start(l0)
                .into();
            let ratio: Real = d
                .real(
                    &format!("alpha_{m}"),
                    &format!("Force ratio f_d / f0 of {m} (eq. 4)"),
                )
                .input()
                .unit("1")
                .range(0.0, 100.0)
                .start(1.0)
                .into();
            [activation, fiber_length, ratio]
        })
        .collect()
}

impl Variables {
    /// Declares every variable; `start_lengths` are the fibre lengths the `l_m_` inputs start at.
    pub(crate) fn declare(
        d: &mut Declaration,
        plant: &ArmPlant,
        actuator_names: &[String],
        start_lengths: &[f64],
    ) -> Self {
        let kp: Real = d
            .real("kp", "Position gain of the tracking error (CMC's kp)")
            .parameter()
            .unit("1/s2")
            .min(0.0)
            .start(100.0)
            .into();
        let kv: Real = d
            .real("kv", "Velocity gain of the tracking error (CMC's kv)")
            .parameter()
            .unit("1/s")
            .min(0.0)
            .start(20.0)
            .into();
        let lookahead: Real = d
            .real(
                "T_lookahead",
                "Shortest horizon at whose end the muscles deliver the desired forces: min(max(T_lookahead, step), 1 s) (CMC's time window)",
            )
            .parameter()
            .unit("s")
            .range(1e-4, LONGEST_LOOKAHEAD)
            .start(0.005)
            .into();
        let assist_measured: Boolean = d
            .boolean(
                "assist_measured",
                "Step 3 balances tau0 against the actuators' delivered forces F_<a> (connected from PneumaticActuators) instead of the driving forces pd_<a>",
            )
            .parameter()
            .start(false)
            .into();
        let coordinate_inputs = declare_coordinates(d, plant);
        let muscle_inputs = declare_muscles(d, plant, start_lengths);
        let delivered: Vec<Real> = actuator_names
            .iter()
            .map(|a| {
                d.pulling_force_input(
                    &format!("F_{a}"),
                    &format!("Force actuator {a} delivers (PneumaticActuators' F_{a}; used with assist_measured)"),
                )
            })
            .collect();
        let inputs: Vec<VariableId> = coordinate_inputs
            .iter()
            .flatten()
            .chain(muscle_inputs.iter().flatten())
            .chain(&delivered)
            .map(|h| h.id())
            .collect();
        let mut out =
            |name: String, unit: &str, what: String| d.real_output(&name, &what, unit, &inputs);
        let names = plant.coordinate_names();
        let coordinates = coordinate_inputs
            .into_iter()
            .enumerate()
            .map(|(c, [q_ref, qd_ref, qdd_ref, q, qd])| {
                let (name, units) = (&names[c], coordinate_units(plant, c));
                CoordinateVars {
                    q_ref,
                    qd_ref,
                    qdd_ref,
                    q,
                    qd,
                    desired_acceleration: out(
                        format!("qdd_d_{name}"),
                        units.acceleration,
                        format!("Desired acceleration of {name}: qdd_ref + kv (qd_ref - qd) + kp (q_ref - q)"),
                    ),
                    torque: out(
                        format!("tau_{name}"),
                        units.force,
                        format!("Generalized force tau0 on {name} that muscles and actuators supply"),
                    ),
                }
            })
            .collect();
        let muscles = plant
            .muscle_names()
            .iter()
            .zip(muscle_inputs)
            .map(|(m, [activation, fiber_length, ratio])| MuscleVars {
                activation,
                fiber_length,
                ratio,
                excitation: out(format!("u_{m}"), "1", format!("Excitation of {m}, in [0, 1]")),
                nominal: out(format!("f0_{m}"), "N", format!("Step 1 nominal force of {m}")),
                desired: out(
                    format!("fd_{m}"),
                    "N",
                    format!("Force {m} is to deliver at the horizon's end (Step 3; Step 1 without actuators)"),
                ),
            })
            .collect();
        let actuators = actuator_names
            .iter()
            .zip(delivered)
            .map(|(a, delivered)| ActuatorVars {
                driving_force: out(
                    format!("pd_{a}"),
                    "N",
                    format!("Step 2 driving force of actuator {a}"),
                ),
                delivered,
            })
            .collect();
        let residual = out(
            "residual".into(),
            "N.m",
            "Torque residual of the allocation's nearest admissible forces; 0 when feasible".into(),
        );
        let feasible = d.flag_output(
            "feasible",
            "Whether the allocation met its torque balance and every muscle can deliver its force",
            &inputs,
        );
        Self {
            coordinates,
            muscles,
            actuators,
            assist_measured,
            kp,
            kv,
            lookahead,
            feasible,
            residual,
        }
    }

    /// The inputs into `i`, reusing its storage.
    pub(crate) fn inputs_into(&self, v: &Values, i: &mut Inputs) {
        let c = &self.coordinates;
        gather(v, c, &mut i.q_ref, |x| x.q_ref);
        gather(v, c, &mut i.qd_ref, |x| x.qd_ref);
        gather(v, c, &mut i.qdd_ref, |x| x.qdd_ref);
        gather(v, c, &mut i.q, |x| x.q);
        gather(v, c, &mut i.qd, |x| x.qd);
        let m = &self.muscles;
        gather(v, m, &mut i.activation, |x| x.activation);
        gather(v, m, &mut i.fiber_length, |x| x.fiber_length);
        gather(v, m, &mut i.ratios, |x| x.ratio);
        if v[self.assist_measured] {
            let assist = i.assist.get_or_insert_with(Vec::new);
            assist.clear();
            assist.extend(self.actuators.iter().map(|a| v[a.delivered]));
        } else {
            i.assist = None;
        }
    }

    pub(crate) fn gains(&self, v: &Values) -> TrackingGains {
        TrackingGains {
            position: v[self.kp],
            velocity: v[self.kv],
        }
    }

    pub(crate) fn lookahead(&self, v: &Values) -> f64 {
        v[self.lookahead]
    }

    pub(crate) fn write(&self, v: &mut Values, o: &ControlOutput) {
        for (i, c) in self.coordinates.iter().enumerate() {
            v[c.desired_acceleration] = o.desired_accelerations[i];
            v[c.torque] = o.torque[i];
        }
        for (j, m) in self.muscles.iter().enumerate() {
            v[m.excitation] = o.excitations[j];
            v[m.nominal] = o.nominal_forces[j];
            v[m.desired] = o.desired_forces[j];
        }
        for (k, a) in self.actuators.iter().enumerate() {
            v[a.driving_force] = o.actuation[k];
        }
        v[self.residual] = o.residual;
        v[self.feasible] = o.feasible;
    }
}

/// `out` = the values of `f` of each of `items`, its storage reused.
fn gather<T>(v: &Values, items: &[T], out: &mut Vec<f64>, f: fn(&T) -> Real) {
    out.clear();
    out.extend(items.iter().map(|x| v[f(x)]));
}
