//! ArmPlant's variables, declared once from the plant's coordinates and muscles: by coordinate
//! `<c>` and muscle `<m>` the inputs `u_<m>`, `tau_ext_<c>`, the parameters `q0_<c>`,
//! `qd0_<c>`, `a0_<m>`, `rtol`, `atol`, the state outputs `q_<c>`, `qd_<c>`, `a_<m>`,
//! `l_m_<m>`, `a0_from_u`, and the outputs computed when read: `qdd_<c>`, `tau_muscle_<c>`, `f_<m>`,
//! `v_m_<m>`, `l_mt_<m>`, `r_<c>_<m>`.

use fmu::{Boolean, Declaration, Handle, Real, Values, VariableId};
use plant::models::arm_plant::{ArmOutputs, ArmPlant};

/// The start value of every excitation, and so of every initial activation.
const START_EXCITATION: f64 = 0.05;

/// The units of a coordinate, its speed, acceleration and generalized force.
struct Units {
    value: &'static str,
    speed: &'static str,
    acceleration: &'static str,
    force: &'static str,
}

const ROTATION: Units = Units {
    value: "rad",
    speed: "rad/s",
    acceleration: "rad/s2",
    force: "N.m",
};
const TRANSLATION: Units = Units {
    value: "m",
    speed: "m/s",
    acceleration: "m/s2",
    force: "N",
};

struct CoordinateVars {
    external: Real,
    q0: Real,
    qd0: Real,
    q: Real,
    qd: Real,
    qdd: Real,
    muscle_torque: Real,
}

struct MuscleVars {
    excitation: Real,
    a0: Real,
    activation: Real,
    fiber_length: Real,
    force: Real,
    fiber_velocity: Real,
    length: Real,
    /// r_<c>_<m>, one per coordinate.
    moment_arms: Vec<Real>,
}

pub(crate) struct Variables {
    coordinates: Vec<CoordinateVars>,
    muscles: Vec<MuscleVars>,
    /// a0_from_u: every activation starts at its excitation u_<m>, not at a0_<m>.
    a0_from_u: Boolean,
    rtol: Real,
    atol: Real,
}

fn declare_coordinate(d: &mut Declaration, plant: &ArmPlant, c: usize) -> [Real; 3] {
    let free = &plant.body().free_coordinates()[c];
    let name = &free.name;
    let units = if plant.dynamics().is_translation(c) {
        &TRANSLATION
    } else {
        &ROTATION
    };
    let external: Real = d
        .real(
            &format!("tau_ext_{name}"),
            &format!("External (exoskeleton) generalized force on {name}"),
        )
        .input()
        .unit(units.force)
        .start(0.0)
        .into();
    let mut q0 = d
        .real(
            &format!("q0_{name}"),
            &format!(
                "Initial value of {name} (range {} to {})",
                free.range[0], free.range[1]
            ),
        )
        .parameter()
        .unit(units.value)
        .start(free.default);
    if free.bounded && free.range[0] <= free.range[1] {
        q0 = q0.range(
            free.range[0].min(free.default),
            free.range[1].max(free.default),
        );
    }
    let q0: Real = q0.into();
    let qd0: Real = d
        .real(&format!("qd0_{name}"), &format!("Initial speed of {name}"))
        .parameter()
        .unit(units.speed)
        .start(0.0)
        .into();
    [external, q0, qd0]
}

impl Variables {
    pub(crate) fn declare(d: &mut Declaration, plant: &ArmPlant) -> Self {
        let n = plant.n_coordinates();
        let coordinate_inputs: Vec<[Real; 3]> =
            (0..n).map(|c| declare_coordinate(d, plant, c)).collect();
        let muscle_inputs: Vec<[Real; 2]> = plant
            .muscle_names()
            .iter()
            .map(|m| {
                let u: Real = d
                    .real(&format!("u_{m}"), &format!("Excitation of {m}"))
                    .input()
                    .unit("1")
                    .range(0.0, 1.0)
                    .start(START_EXCITATION)
                    .into();
                let a0: Real = d
                    .real(
                        &format!("a0_{m}"),
                        &format!("Initial activation of {m} (starts as u_{m} does)"),
                    )
                    .parameter()
                    .unit("1")
                    .range(0.0, 1.0)
                    .start(START_EXCITATION)
                    .into();
                [u, a0]
            })
            .collect();
        let (rtol, atol) = d.integrator_tolerances(1e-6, 1e-6, "q, qd, a, l_m in their units");
        let a0_from_u: Boolean = d
            .boolean(
                "a0_from_u",
                "Start every activation at its excitation u_<m> as set at initialization (a muscle at rest when a controller's initial excitations hold the posture), not at a0_<m>",
            )
            .parameter()
            .start(false)
            .into();
        let initial: Vec<VariableId> = coordinate_inputs
            .iter()
            .flat_map(|[_, q0, qd0]| [q0.id(), qd0.id()])
            .chain(muscle_inputs.iter().flat_map(|[u, a0]| [u.id(), a0.id()]))
            .chain([a0_from_u.id()])
            .collect();
        let state = |d: &mut Declaration, name: String, unit: &str, what: String| -> Real {
            d.real(&name, &what)
                .output()
                .unit(unit)
                .initial_dependencies(&initial)
                .into()
        };
        let derived = |d: &mut Declaration, name: String, unit: &str, what: String| -> Real {
            d.real(&name, &what)
                .output()
                .unit(unit)
                .initial_dependencies(&initial)
                .on_demand()
                .into()
        };
        let names = plant.coordinate_names();
        let coordinates = coordinate_inputs
            .into_iter()
            .enumerate()
            .map(|(c, [external, q0, qd0])| {
                let name = &names[c];
                let u = if plant.dynamics().is_translation(c) {
                    &TRANSLATION
                } else {
                    &ROTATION
                };
                CoordinateVars {
                    external,
                    q0,
                    qd0,
                    q: state(
                        d,
                        format!("q_{name}"),
                        u.value,
                        format!("Coordinate {name}"),
                    ),
                    qd: state(d, format!("qd_{name}"), u.speed, format!("Speed of {name}")),
                    qdd: derived(
                        d,
                        format!("qdd_{name}"),
                        u.acceleration,
                        format!("Acceleration of {name}"),
                    ),
                    muscle_torque: derived(
                        d,
                        format!("tau_muscle_{name}"),
                        u.force,
                        format!("Generalized force of the muscles on {name} (A f_T)"),
                    ),
                }
            })
            .collect();
        let muscles = plant
            .muscle_names()
            .iter()
            .zip(muscle_inputs)
            .map(|(m, [excitation, a0])| MuscleVars {
                excitation,
                a0,
                activation: state(d, format!("a_{m}"), "1", format!("Activation of {m}")),
                fiber_length: state(d, format!("l_m_{m}"), "m", format!("Fibre length of {m}")),
                force: derived(d, format!("f_{m}"), "N", format!("Tendon force of {m}")),
                fiber_velocity: derived(
                    d,
                    format!("v_m_{m}"),
                    "m/s",
                    format!("Fibre velocity of {m} (lengthening positive)"),
                ),
                length: derived(
                    d,
                    format!("l_mt_{m}"),
                    "m",
                    format!("Muscle-tendon length of {m}"),
                ),
                moment_arms: names
                    .iter()
                    .map(|c| {
                        derived(
                            d,
                            format!("r_{c}_{m}"),
                            "m",
                            format!("Moment arm of {m} about {c} (-dl_mt/dq)"),
                        )
                    })
                    .collect(),
            })
            .collect();
        Self {
            coordinates,
            muscles,
            a0_from_u,
            rtol,
            atol,
        }
    }

    /// (q0, q̇0, a0) from the parameters (a0 from the excitations with a0_from_u).
    pub(crate) fn initial_state(&self, v: &Values) -> (Vec<f64>, Vec<f64>, Vec<f64>) {
        let from_u = v[self.a0_from_u];
        (
            self.coordinates.iter().map(|c| v[c.q0]).collect(),
            self.coordinates.iter().map(|c| v[c.qd0]).collect(),
            self.muscles
                .iter()
                .map(|m| if from_u { v[m.excitation] } else { v[m.a0] })
                .collect(),
        )
    }

    pub(crate) fn tolerances(&self, v: &Values) -> (f64, f64) {
        (v[self.rtol], v[self.atol])
    }

    /// (u, τ_ext) from the inputs into `u` and `tau` (their storage reused).
    pub(crate) fn inputs_into(&self, v: &Values, u: &mut Vec<f64>, tau: &mut Vec<f64>) {
        u.clear();
        u.extend(self.muscles.iter().map(|m| v[m.excitation]));
        tau.clear();
        tau.extend(self.coordinates.iter().map(|c| v[c.external]));
    }

    /// The state outputs from x = [q, q̇, a, l_m].
    pub(crate) fn write_states(&self, v: &mut Values, x: &[f64]) {
        let (n, m) = (self.coordinates.len(), self.muscles.len());
        for (c, vars) in self.coordinates.iter().enumerate() {
            v[vars.q] = x[c];
            v[vars.qd] = x[n + c];
        }
        for (j, vars) in self.muscles.iter().enumerate() {
            v[vars.activation] = x[2 * n + j];
            v[vars.fiber_length] = x[2 * n + m + j];
        }
    }

    /// The outputs computed when read.
    pub(crate) fn write_derived(&self, v: &mut Values, o: &ArmOutputs) {
        for (c, vars) in self.coordinates.iter().enumerate() {
            v[vars.qdd] = o.accelerations[c];
            v[vars.muscle_torque] = o.muscle_torques[c];
        }
        for (j, vars) in self.muscles.iter().enumerate() {
            let fiber = &o.fibers[j];
            v[vars.force] = fiber.tendon_force;
            v[vars.fiber_velocity] = fiber.fiber_velocity;
            v[vars.length] = o.geometry.lengths[j];
            for (c, r) in vars.moment_arms.iter().enumerate() {
                v[*r] = o.geometry.moment_arms[(c, j)];
            }
        }
    }
}
